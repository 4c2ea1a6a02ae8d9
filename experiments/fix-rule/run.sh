#!/usr/bin/env bash
# The loss rule against the slot's own fix (`estimator.fix_gate_sigma`, issue #30): the
# reference policies (straight, heuristic, oracle, ...) on 100 episodes at each point, for
# each estimator and each value of the rule. Each point is `armarl train --algo straight`
# with 1 epoch of 2 episodes (nothing is learned; its references.csv is the measurement).
#
#   EPISODES=tune  bash experiments/fix-rule/run.sh   # eval_seed 2000001: the tuning episodes
#   EPISODES=final bash experiments/fix-rule/run.sh   # the reported final episodes (default eval_seed)
#   POINTS="s_line:15 ..." METHODS="imm tracker" SIGMAS="0 5 8" BIN=... bash ...
#   python3 experiments/fix-rule/table.py results/fix-rule/EPISODES
#
# A point whose references.csv exists is skipped: the script resumes where it stopped.
set -euo pipefail
cd "$(dirname "$0")/../.."
episodes=${EPISODES:?EPISODES=tune or EPISODES=final}
case $episodes in
  tune) eval_seed=2000001 ;;
  final) eval_seed=1000003 ;;
  *) echo "EPISODES is tune or final, not $episodes" >&2; exit 2 ;;
esac
bin=${BIN:-target/release/armarl}
points=${POINTS:-"c_line:5 c_line:10 c_line:15 uniform_circle:5 uniform_circle:10 uniform_circle:15 s_line:5 s_line:10 s_line:15"}
methods=${METHODS:-"imm tracker"}
sigmas=${SIGMAS:-"0 5 8"}
out=results/fix-rule/$episodes
mkdir -p "$out"
for p in $points; do
  path=${p%%:*}; speed=${p##*:}
  for m in $methods; do
    for k in $sigmas; do
      name="$path-$speed-$m-k$k"
      run="$out/$name"
      [ -f "$run/references.csv" ] && continue
      mkdir -p "$run"
      cat > "$run/point.toml" <<TOML
[target]
trajectory = "$path"
speed_mps = $speed
[estimator]
method = "$m"
fix_gate_sigma = $k
[seeds]
eval_seed = $eval_seed
[epochs]
count = 1
train_episodes = 2
eval_episodes = 2
TOML
      tmp=$(mktemp -d)
      "$bin" train --quiet --algo straight --seed 1 --config "$run/point.toml" --out "$tmp/run" > "$tmp/log" 2>&1 \
        || { echo "$name failed:"; tail -5 "$tmp/log"; rm -rf "$tmp"; continue; }
      cp "$tmp/run/references.csv" "$tmp/run/summary.txt" "$tmp/run/config.toml" "$run/"
      rm -rf "$tmp"
      echo "$name: $(grep -E '^  heuristic ' "$run/summary.txt")"
    done
  done
done
