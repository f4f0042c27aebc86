#!/usr/bin/env bash
# A refactor shows it changed nothing: train the same configs with two gpugym binaries (an
# older build and this one) on the CPU (simulator and burn flex) and compare their
# metrics.csv column by column, every column but the wall-clock ones (charts/SPS, time/time_elapsed).
#
#   cargo build --release && cp target/release/gpugym /tmp/gpugym-before   # on the old commit
#   cargo build --release                                                   # on the new one
#   benches/same_metrics.sh /tmp/gpugym-before target/release/gpugym
#
# Runs PPO on CartPole (500k steps), moon (state, 100k steps), the pixel lander (3,000
# decisions: two updates of its 1,024-decision batch), the dino runner and the 1-D
# quadcopter (200k steps each); SAC on the planar quadcopter (4,000 steps, 2,000 of them
# learning) and on moon (continuous, 7,000 steps, 2,000 learning); DQN on CartPole (30,000
# steps); ES (10 generations) and NEAT (5 generations) on CartPole; PPO on the race car
# (50k steps, from random points and from the start gate) and on lunar_lander (100k steps,
# the rigid-body layer): every env's state step and every algorithm. About 4 minutes on 2
# cores. A binary older than an env cannot run its line: leave it out with the filter. Exits non-zero, naming the run and the
# column, where the two differ. `SAME_METRICS_RUNS="cartpole sac_moon"` runs only those (by
# the names below); `benches/cpu_kinds.sh` uses it with an emulated CPU as the second side.
set -euo pipefail
cd "$(dirname "$0")/.."
before=${1:?usage: same_metrics.sh OLD_GPUGYM NEW_GPUGYM}
after=${2:?usage: same_metrics.sh OLD_GPUGYM NEW_GPUGYM}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

runs=(
  "cartpole configs/ppo_cartpole.toml ppo.total_timesteps=500000"
  "moon configs/ppo_moon.toml ppo.total_timesteps=100000"
  "pixel_lander configs/ppo_pixel_lander.toml ppo.total_timesteps=3000"
  "dino configs/ppo_dino.toml ppo.total_timesteps=200000"
  "quadcopter configs/ppo_quadcopter.toml ppo.total_timesteps=200000"
  "quadcopter_planar configs/sac_quadcopter_planar.toml sac.total_timesteps=4000"
  "sac_moon configs/sac_moon.toml sac.total_timesteps=7000 sac.learning_starts=5000"
  "dqn_cartpole configs/dqn_cartpole.toml dqn.total_timesteps=30000"
  "es_cartpole configs/es_cartpole.toml es.generations=10"
  "neat_cartpole configs/neat_cartpole.toml neat.generations=5 neat.no_fitness_termination=true"
  "racecar configs/ppo_racecar.toml ppo.total_timesteps=50000"
  "racecar_start configs/ppo_racecar.toml ppo.total_timesteps=50000 env.params.spawn=\"start\""
  "lunar_lander configs/ppo_lunar_lander.toml ppo.total_timesteps=100000"
)
status=0
only=" ${SAME_METRICS_RUNS:-} "
for r in "${runs[@]}"; do
  read -r name config sets <<<"$r"
  [ -z "${SAME_METRICS_RUNS:-}" ] || [[ "$only" == *" $name "* ]] || continue
  args=()
  for s in $sets; do args+=(--set "$s"); done
  for side in before after; do
    bin=${!side}
    "$bin" train --config "$config" --backend cpu --learner cpu --quiet --out "$work/$name-$side" \
      "${args[@]}" --set run.eval_episodes=1 >/dev/null 2>"$work/$name-$side.log" ||
      { echo "$name: $side failed:"; tail -5 "$work/$name-$side.log"; exit 1; }
  done
  if python3 - "$work/$name-before/metrics.csv" "$work/$name-after/metrics.csv" "$name" <<'PY'; then
import csv, sys
a, b, name = sys.argv[1:]
ra, rb = list(csv.DictReader(open(a))), list(csv.DictReader(open(b)))
if len(ra) != len(rb):
    sys.exit(f"{name}: {len(ra)} rows before, {len(rb)} after")
timing = {"charts/SPS", "time/time_elapsed"}
keys = [k for k in ra[0] if k not in timing]
missing = [k for k in keys if k not in rb[0]]
if missing:
    sys.exit(f"{name}: columns gone: {missing}")
for i, (x, y) in enumerate(zip(ra, rb)):
    for k in keys:
        if x[k] != y[k]:
            sys.exit(f"{name}: row {i + 1} column {k}: {x[k]} before, {y[k]} after")
print(f"{name}: {len(ra)} rows, {len(keys)} columns equal (timing left out)")
PY
  :
  else status=1; fi
done
exit $status
