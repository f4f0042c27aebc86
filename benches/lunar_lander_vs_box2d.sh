#!/usr/bin/env bash
# LunarLander steps/s: gpugym's `lunar_lander` (the CPU reference, random actions, state
# observations, Gymnasium's iteration counts) against Gymnasium's own env (pybox2d, one core)
# and EnvPool's C++ one (64 envs), in one sitting on the same cores. Run it on a quiet
# machine (each side spins every core it is given).
#
#   benches/lunar_lander_vs_box2d.sh            # PYTHON=... names an interpreter with the peers
#
# The peers need `pip install gymnasium "box2d==2.3.10" pygame envpool` (benches/box2d_peers.py
# skips what is missing).
set -euo pipefail
cd "$(dirname "$0")/.."
py="${PYTHON:-python3}"
threads="$(nproc)"
cargo build --release -q
for mode in discrete continuous; do
  for n in 4096 65536; do
    # About a minute each at ~100k steps/s.
    steps=$((6000000 / n))
    target/release/gpugym bench --env lunar_lander --backend cpu --obs state --num-envs "$n" --steps "$steps" \
      --set "params.action_mode=\"$mode\"" --json |
      sed "s/^/{\"ours\": \"lunar_lander $mode\", \"result\": /; s/\$/}/"
  done
done
"$py" benches/box2d_peers.py "$threads"
