#!/usr/bin/env bash
# BipedalWalker steps/s: gpugym's `bipedal_walker` (the CPU reference, random actions, state
# observations, Gymnasium's iteration counts; the normal and the hardcore course) against
# Gymnasium's own env (pybox2d, one core) and EnvPool's C++ one (64 envs), in one sitting on
# the same cores. Run it on a quiet machine (each side spins every core it is given).
#
#   benches/bipedal_walker_vs_box2d.sh          # PYTHON=... names an interpreter with the peers
#
# The peers need `pip install gymnasium "box2d==2.3.10" pygame envpool` (benches/box2d_peers.py
# skips what is missing).
set -euo pipefail
cd "$(dirname "$0")/.."
py="${PYTHON:-python3}"
threads="$(nproc)"
cargo build --release -q
for course in false true; do
  for n in 4096 65536; do
    # About half a minute each at ~50k steps/s.
    steps=$((2000000 / n))
    target/release/gpugym bench --env bipedal_walker --backend cpu --obs state --num-envs "$n" --steps "$steps" \
      --set "hardcore=$course" --json |
      sed "s/^/{\"ours\": \"bipedal_walker\", \"hardcore\": $course, \"result\": /; s/\$/}/"
  done
done
"$py" benches/box2d_peers.py "$threads" bipedal
