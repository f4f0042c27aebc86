#!/usr/bin/env bash
# Re-measure the README's table of learning results on this machine: every cell's config
# trained on each seed, one run after another on the CPU, then its deterministic and
# sampled policies evaluated on fresh episodes. One line per (config, seed) with the CPU
# kind, the training time (`time/time_elapsed`), the mean return and the env's metric (and,
# for the race car, the unseen `test` track from its start gate), so that a new kind of
# machine is checked in one command and the README cells can say on how many seeds of which
# kind they hold.
#
#   benches/readme_table.sh                         # every cell, seeds 1-5 (many hours)
#   SEEDS="1 2 3" benches/readme_table.sh ppo_cartpole ppo_lunar_lander dqn_lunar_lander
#   QUICK=1 benches/readme_table.sh                 # only the configs that train in < 1 min
#
# Arguments are config names (`configs/<name>.toml`); without any, every config below.
# OUT=dir keeps the runs and writes OUT/table.tsv. Nothing else should run meanwhile when
# the times matter (each training spins both cores).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
seeds=${SEEDS:-1 2 3 4 5}
out=${OUT:-$(mktemp -d)}
mkdir -p "$out"

# Configs that train in under a minute on 2 cores, then the long ones (minutes each).
quick=(ppo_cartpole a2c_cartpole reinforce_cartpole dqn_cartpole es_cartpole neat_cartpole
  ppo_moon es_moon ppo_quadcopter a2c_quadcopter reinforce_quadcopter ppo_dino es_dino
  neat_dino neat_lander ppo_pong ppo_lunar_lander dqn_lunar_lander ppo_racecar dqn_racecar
  neat_racecar)
long=(sac_cartpole_discrete sac_moon td3_moon ddpg_moon sac_quadcopter_planar
  td3_quadcopter_planar sac_lunar_lander td3_lunar_lander ddpg_lunar_lander neat_lunar_lander
  ppo_pixel_racecar ppo_pixel_pong dqn_pixel_pong ppo_pixel_lander sac_pixel_lander
  dqn_pixel_lander)
if [ $# -gt 0 ]; then
  configs=("$@")
elif [ "${QUICK:-0}" = 1 ]; then
  configs=("${quick[@]}")
else
  configs=("${quick[@]}" "${long[@]}")
fi
for c in "${configs[@]}"; do
  [ -f "configs/$c.toml" ] || { echo "benches/readme_table.sh: no configs/$c.toml" >&2; exit 2; }
done

kind=$(grep -qw avx512f /proc/cpuinfo && echo AVX-512 || { grep -qw avx2 /proc/cpuinfo && echo AVX2 || echo other; })
table="$out/table.tsv"
printf 'config\tseed\tcpu\tseconds\treturn\tmetric\tfull_length\tsampled_return\tsampled_metric\ttest_track\n' | tee "$table"
for c in "${configs[@]}"; do
  for seed in $seeds; do
    run="$out/$c-$seed"
    rm -rf "$run"
    target/release/gpugym train --config "configs/$c.toml" --backend cpu --learner cpu \
      --set run.seed="$seed" --out "$run" --quiet >"$run.log" 2>&1 || { cat "$run.log" >&2; exit 1; }
    det=$(target/release/gpugym eval --run "$run" --episodes 100 --json)
    sam=$(target/release/gpugym eval --run "$run" --episodes 100 --sample --json)
    test_track=""
    if [[ $c == *racecar* ]]; then
      test_track=$(target/release/gpugym eval --run "$run" --episodes 4 --set track=test --json)
    fi
    python3 - "$run/metrics.csv" "$c" "$seed" "$kind" "$det" "$sam" "$test_track" <<'PY' | tee -a "$table"
import csv, json, sys
path, config, seed, kind, det, sam, test = sys.argv[1:]
rows = list(csv.DictReader(open(path)))
seconds = float(rows[-1]["time/time_elapsed"]) if rows and "time/time_elapsed" in rows[-1] else float("nan")
def metric(d):
    # The env's own metric (hits, landings, checkpoints...), where it has one.
    return f"{d['metric']} {d['mean_metric']:.2f}" if d.get("metric") else ""
d, s = json.loads(det), json.loads(sam)
t = metric(json.loads(test)) if test else ""
# The share of episodes that ran to the step limit (the dino's and the quadcopter's goal).
full = f"{100 * d['full_length_rate']:.0f} %" if d.get("full_length_rate") is not None else ""
print(f"{config}\t{seed}\t{kind}\t{seconds:.1f}\t{d['mean_return']:.2f} +- {d['std_return']:.2f}\t{metric(d)}"
      f"\t{full}\t{s['mean_return']:.2f}\t{metric(s)}\t{t}")
PY
  done
done
echo "benches/readme_table.sh: $table" >&2
