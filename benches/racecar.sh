#!/usr/bin/env bash
# The race car's learners, each shipped config (`configs/{ppo,dqn,neat,ppo_pixel}_racecar.toml`)
# trained on the `train` track on seeds 1, 2 and 3 one after the other on the CPU; per run
# the decisions, the training time (`time/time_elapsed`) and the deterministic policy's mean
# checkpoints (48 = a lap) on `train` from the start gate, on the unseen `test` track from
# its start gate, and on `train` from 100 random points (`spawn=anywhere`; a lap from
# there ends the episode too). From the start gate an episode is the same for every
# evaluation instance: it says whether the policy drives the lap. Nothing else should run
# meanwhile when the times matter (about 15 minutes on 2 cores).
#
#   benches/racecar.sh
#   SEEDS="1" ALGOS="ppo neat" benches/racecar.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
seeds=${SEEDS:-1 2 3}
algos=${ALGOS:-ppo dqn neat ppo_pixel}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
metric() { sed -n 's/.*mean checkpoints \([0-9.]*\).*/\1/p' | tail -1; }
printf '%-10s %-5s %10s %8s %8s %8s %14s\n' config seed decisions seconds train test "train-anywhere"
for algo in $algos; do
  for seed in $seeds; do
    run="$out/$algo-$seed"
    target/release/gpugym train --config "configs/${algo}_racecar.toml" --backend cpu --learner cpu \
      --set run.seed="$seed" --out "$run" --quiet >"$run.log" 2>&1 || { cat "$run.log" >&2; exit 1; }
    train=$(grep "deterministic policy" "$run.log" | metric)
    test=$(target/release/gpugym eval --run "$run" --episodes 16 --set track=test 2>/dev/null | metric)
    anywhere=$(target/release/gpugym eval --run "$run" --episodes 100 --set spawn=anywhere 2>/dev/null | metric)
    python3 - "$run/metrics.csv" "$algo" "$seed" "$train" "$test" "$anywhere" <<'PY'
import csv, sys
last = list(csv.DictReader(open(sys.argv[1])))[-1]
print(f"{sys.argv[2]:<10} {sys.argv[3]:<5} {int(last['global_step']):>10} {float(last['time/time_elapsed']):>8.1f} "
      f"{float(sys.argv[4]):>8.2f} {float(sys.argv[5]):>8.2f} {float(sys.argv[6]):>14.2f}")
PY
  done
done
