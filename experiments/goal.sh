#!/usr/bin/env bash
# The runs of issue #9's goal table (docs/results.md, "Agents that learn to fly"): the
# learner and the same learner with its movement frozen, on the reported seeds 11-20 (the
# tuning seeds are 1 and 2), for one config. Each finished run is kept without its
# checkpoints, logs and figures in results/goal-NAME/{ar,frozen}-sSEED/; a kept run is
# skipped, so the script resumes where it stopped. The two series run side by side.
#
#   bash experiments/goal.sh NAME [CONFIG.toml]
#   SERIES=ar BIN=/path/to/armarl bash experiments/goal.sh NAME CONFIG.toml
#     (only the learner's series; a fixed binary, so that rebuilding the workspace while
#     the runs go on does not change what they run)
#   python3 experiments/tables/goal.py results/goal-NAME/ar-s* -- results/goal-NAME/frozen-s*
set -euo pipefail
cd "$(dirname "$0")/.."
name=${1:?usage: experiments/goal.sh NAME [CONFIG.toml]}
config=${2:-}
out="results/goal-$name"
mkdir -p "$out"
if [ -n "${BIN:-}" ]; then
  bin=$BIN
else
  cargo build --release --bin armarl
  bin=target/release/armarl
fi
if [ -n "$config" ]; then
  [ "$config" -ef "$out/learned.toml" ] || cp "$config" "$out/learned.toml"
else
  : > "$out/learned.toml"
fi
# The frozen twin: the same file with the movement frozen.
python3 - "$out/learned.toml" "$out/frozen.toml" <<'PY'
import sys, tomllib
text = open(sys.argv[1]).read()
table = tomllib.loads(text)
if "movement" in table.get("learning", {}):
    sys.exit("the config sets learning.movement itself")
if "learning" in table:
    text = text.replace("[learning]", '[learning]\nmovement = "straight"', 1)
else:
    text += '\n[learning]\nmovement = "straight"\n'
open(sys.argv[2], "w").write(text)
PY
series() {
  local kind=$1 file=$2
  for seed in 11 12 13 14 15 16 17 18 19 20; do
    local run="$out/$kind-s$seed"
    [ -f "$run/summary.txt" ] && continue
    "$bin" train --quiet --config "$file" --seed "$seed" --out "$run" --force \
      > "$out/$kind-s$seed.log" 2>&1
    rm -rf "$run/checkpoints" "$run/logs" "$run/processes" "$run/run_id" "$run/.lock" \
      "$run"/*.png "$run"/*.svg
    mv "$out/$kind-s$seed.log" "$run/train.log"
    echo "$kind seed $seed: $(grep '(this run)' "$run/summary.txt")"
  done
}
for kind in ${SERIES:-ar frozen}; do
  case $kind in
    ar) series ar "$out/learned.toml" & ;;
    frozen) series frozen "$out/frozen.toml" & ;;
    *) echo "SERIES names ar and frozen, not $kind" >&2; exit 2 ;;
  esac
done
wait
