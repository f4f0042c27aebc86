#!/usr/bin/env bash
# NEAT throughput on CartPole, gpugym against neat-python in one sitting: genome-steps/s
# (env step + network, the whole generation), population 150 and 4096, one episode per
# genome, 30 generations, the knobs of configs/neat_cartpole.toml. neat-python runs when
# `python3 -c "import neat, gymnasium"` works (or PYTHON=... names an interpreter that has
# them), else only gpugym's numbers are printed.
#
#   cargo build --release && benches/neat_throughput.sh
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${GPUGYM:-target/release/gpugym}
py=${PYTHON:-python3}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
rate() { # metrics.csv -> decisions/s over the run
  python3 - "$1" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
print(f"{int(rows[-1]['global_step']) / float(rows[-1]['time/time_elapsed']):.0f}")
PY
}
for pop in 150 4096; do
  "$bin" train --config configs/neat_cartpole.toml --backend cpu --quiet --out "$work/p$pop" \
    --set neat.pop_size=$pop --set neat.episodes_per_genome=1 --set neat.generations=30 \
    --set neat.no_fitness_termination=true --set run.eval_episodes=1 >/dev/null 2>"$work/p$pop.log"
  echo "gpugym: population $pop, 30 generations: $(rate "$work/p$pop/metrics.csv") genome-steps/s"
done
if "$py" -c "import neat, gymnasium" 2>/dev/null; then
  "$py" benches/neat_python_cartpole.py --pop 150 --generations 30
else
  echo "neat-python: not importable by $py (pip install neat-python gymnasium); skipped"
fi
