#!/usr/bin/env bash
# The main job's learning result over seeds: `configs/ppo_pixel_lander.toml` (with any
# `--set` overrides given) trained on seeds 1, 2 and 3 one after the other on the CPU, each
# run's training time (`time/time_elapsed`) and its closing evaluations (the config's
# `run.eval_episodes`, 128: the deterministic and the sampled policy). About 13-17 minutes
# per seed on 2 cores; nothing else should run meanwhile when the times matter. One run at a
# time is also the fastest way through several: three side by side on 2 cores made about a
# third of one run's decisions/s together (their threads spin against each other).
#
#   benches/pixel_lander_seeds.sh                                  # the shipped config
#   benches/pixel_lander_seeds.sh ppo.distill.coef=0               # without the teacher
#   benches/pixel_lander_seeds.sh ppo.aux_state_coef=0 ppo.anneal_ent=false   # an ablation
#   SEEDS="1 2" OUT=/tmp/pl benches/pixel_lander_seeds.sh          # other seeds, kept runs
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
seeds=${SEEDS:-1 2 3}
out=${OUT:-$(mktemp -d)}
mkdir -p "$out"
sets=()
for s in "$@"; do sets+=(--set "$s"); done
for seed in $seeds; do
  run="$out/seed$seed"
  rm -rf "$run"
  target/release/gpugym train --config configs/ppo_pixel_lander.toml --backend cpu --learner cpu \
    "${sets[@]}" --set run.seed="$seed" --out "$run" --quiet >"$run.log" 2>&1 || { cat "$run.log" >&2; exit 1; }
  python3 - "$run/metrics.csv" "$seed" <<'PY'
import csv, sys
last = list(csv.DictReader(open(sys.argv[1])))[-1]
print(f"seed {sys.argv[2]}: {int(last['global_step'])} decisions, {float(last['time/time_elapsed']) / 60:.1f} min of training")
PY
  grep 'evaluation:' "$run.log" | sed 's/^ */  /'
done
echo "runs: $out"
