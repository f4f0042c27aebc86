#!/usr/bin/env bash
# PPO on CartPole with CleanRL's settings (configs/ppo_cartpole_cleanrl.toml, 500k steps)
# against its jitted JAX peer (benches/ppo_jax.py: gymnax CartPole, the whole loop in one
# jax.jit, PureJaxRL's layout), one after the other in each of ROUNDS rounds (default 2), on
# the same cores: gpugym's fused update (the default), gpugym's burn-ops update
# (ppo.fused=false, the path before the fused one) and JAX. gpugym's time is the run's
# training wall (`time/time_elapsed` of its last row: rollouts, updates, logging and
# checkpoints); JAX's is its second call (compilation not counted; printed beside it).
# JAX runs when `python3 -c "import jax, gymnax, flax, optax"` works (or PYTHON=... names an
# interpreter that has them), else only gpugym's numbers are printed. Prints the ratios.
#
#   benches/ppo_vs_jax.sh            # ROUNDS=3 benches/ppo_vs_jax.sh
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-python3}
rounds=${ROUNDS:-2}
cargo build --release --quiet
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
have_jax=0
"$py" -c "import jax, gymnax, flax, optax" 2>/dev/null && have_jax=1
# The training wall of one gpugym run, in seconds, and its deterministic evaluation.
ours() {
  local out="$dir/run$RANDOM"
  local eval
  eval=$(target/release/gpugym train --config configs/ppo_cartpole_cleanrl.toml --out "$out" --quiet "$@" 2>&1 |
    grep "deterministic policy" | sed 's/.*mean return \([0-9.]*\).*/\1/')
  python3 - "$out/metrics.csv" "$eval" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
print(f"{float(rows[-1]['time/time_elapsed']):.2f} {sys.argv[2]}")
PY
}
fused_all=() burn_all=() jax_all=()
for r in $(seq "$rounds"); do
  read -r t e <<<"$(ours)"
  echo "round $r: gpugym fused: $t s (greedy return $e, 100 episodes)"
  fused_all+=("$t")
  read -r t e <<<"$(ours --set ppo.fused=false)"
  echo "round $r: gpugym burn ops (ppo.fused=false): $t s (greedy return $e)"
  burn_all+=("$t")
  if [ "$have_jax" = 1 ]; then
    line=$("$py" benches/ppo_jax.py)
    echo "round $r: $line"
    jax_all+=("$(echo "$line" | sed 's/.*run \([0-9.]*\) s.*/\1/')")
  fi
done
python3 - "${fused_all[*]}" "${burn_all[*]}" "${jax_all[*]:-}" <<'PY'
import statistics, sys
med = lambda s: statistics.median(map(float, s.split())) if s.strip() else None
f, b, j = (med(a) for a in sys.argv[1:4])
print(f"median training wall: gpugym fused {f:.2f} s, burn ops {b:.2f} s: fused is {b / f:.2f}x the burn ops")
if j is None:
    print("JAX: not importable (pip install \"jax[cpu]\" gymnax flax optax); skipped")
else:
    print(f"median JAX run (compilation not counted) {j:.2f} s: gpugym fused at {j / f:.2f}x JAX's speed")
PY
