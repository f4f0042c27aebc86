#!/usr/bin/env bash
# Pixel PPO end to end, two gpugym binaries on the same cores: `configs/ppo_pixel_lander.toml`
# for 30,720 decisions (30 updates) on the CPU (simulator and burn flex), the binaries
# alternating for ROUNDS rounds (default 2), nothing else should run meanwhile. Prints each
# run's decisions/s from `time/time_elapsed` at the last update (training only: without the
# network's construction and the closing evaluation) and the ratio NEW / OLD per round.
#
#   benches/pixel_ppo_speed.sh /tmp/gpugym-before target/release/gpugym [ROUNDS]
set -euo pipefail
cd "$(dirname "$0")/.."
before=${1:?usage: pixel_ppo_speed.sh OLD_GPUGYM NEW_GPUGYM [ROUNDS]}
after=${2:?usage: pixel_ppo_speed.sh OLD_GPUGYM NEW_GPUGYM [ROUNDS]}
rounds=${3:-2}
decisions=30720
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# Decisions per second of one run of binary $1 into directory $2.
rate() {
  "$1" train --config configs/ppo_pixel_lander.toml --backend cpu --learner cpu \
    --set ppo.total_timesteps=$decisions --set run.eval_episodes=1 --out "$2" --quiet >"$2.log" 2>&1 ||
    { cat "$2.log" >&2; return 1; }
  python3 - "$2/metrics.csv" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
last = rows[-1]
print(f"{int(last['global_step']) / float(last['time/time_elapsed']):.0f}")
PY
}

for r in $(seq 1 "$rounds"); do
  old=$(rate "$before" "$work/old$r")
  new=$(rate "$after" "$work/new$r")
  python3 -c "print(f'round $r: before $old, after $new decisions/s: {$new / $old:.2f}x')"
done
