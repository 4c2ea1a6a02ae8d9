#!/usr/bin/env bash
# The default-budget runs, one at a time (resumable: a finished run is skipped).
#   nohup bash experiments/peers/queue.sh > results/peers/queue.log 2>&1 &
set -u
cd "$(dirname "$0")/../.."
PY=${PY:-/work/venv-peers/bin/python}
BUDGET=${BUDGET:-30000}
RUNS=${RUNS:-"qmix:11 vdn:11 qmix:12 vdn:12 iql:11 mappo:11 ippo:11 iql:12 mappo:12 ippo:12"}
for r in $RUNS; do
  algo=${r%%:*}; seed=${r##*:}
  out=results/peers/$algo-gru/s$seed-b$BUDGET
  mkdir -p "$out"
  echo "$(date -Is) start $algo seed $seed"
  "$PY" experiments/peers/run.py --algo "$algo" --seed "$seed" --budget "$BUDGET" --out "$out" > "$out/run.log" 2>&1
  echo "$(date -Is) end $algo seed $seed rc=$?"
done
