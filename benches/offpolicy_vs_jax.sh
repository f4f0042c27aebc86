#!/usr/bin/env bash
# The off-policy updates against their jitted JAX peers, one after the other in each of
# ROUNDS rounds (default 2), on the same cores: SAC's continuous update (batch 256, 256x256,
# `cargo bench --bench offpolicy -- continuous_update`, fused and on burn's ops) then
# benches/sac_jax_update.py; DQN's (batch 128, 120x84, `-- dqn_flex`) then
# benches/dqn_jax_update.py. Updates/s; JAX's both as one jitted call per update and as 100
# updates per jitted lax.scan. JAX runs when `python3 -c "import jax, flax, optax"` works (or
# PYTHON=... names an interpreter that has them), else only gpugym's numbers are printed.
#
#   benches/offpolicy_vs_jax.sh            # ROUNDS=3 benches/offpolicy_vs_jax.sh
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-python3}
rounds=${ROUNDS:-2}
have_jax=0
"$py" -c "import jax, flax, optax" 2>/dev/null && have_jax=1
# "name updates/s" per criterion benchmark of a filter (the middle throughput estimate).
ours() {
  cargo bench --quiet --bench offpolicy -- "$1" 2>/dev/null | awk '
    /^[a-z_]+\/[^ ]+$/ { name = $1 }
    /^[a-z_]+\/[^ ]+ +time:/ { name = $1 }
    /thrpt:/ && name != "" { v = $4; if ($5 ~ /^K/) v *= 1000; printf "%s %.0f\n", name, v; name = "" }'
}
for r in $(seq "$rounds"); do
  ours continuous_update | sed "s/^/round $r: gpugym /; s/$/ updates\/s/"
  [ "$have_jax" = 1 ] && "$py" benches/sac_jax_update.py | grep updates | sed "s/^/round $r: /"
  ours dqn_flex | sed "s/^/round $r: gpugym /; s/$/ updates\/s/"
  [ "$have_jax" = 1 ] && "$py" benches/dqn_jax_update.py | grep updates | sed "s/^/round $r: /"
done
[ "$have_jax" = 1 ] || echo "JAX: not importable (pip install \"jax[cpu]\" flax optax); skipped"
