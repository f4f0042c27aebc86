#!/usr/bin/env bash
# The CPU state step of every env against gymnax, and optionally against an earlier build,
# in one sitting: `gpugym bench --backend cpu --obs state` at N = 4096 and 65536 (best of
# REPEATS runs of STEPS steps, the binaries alternating run by run so that both see the same
# machine), then benches/gymnax_cartpole.py (jit + vmap + scan) when `import gymnax` works
# (PYTHON=... names an interpreter that has it). Prints a markdown table with the ratios.
#
#   benches/state_step.sh                         # this build (cargo build --release first)
#   BEFORE=/tmp/gpugym-old benches/state_step.sh  # and an earlier binary beside it
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-python3}
repeats=${REPEATS:-3}
steps=${STEPS:-1000}
now=${GPUGYM:-target/release/gpugym}
before=${BEFORE:-}
envs=${ENVS:-moon lander quadcopter dino cartpole pong racecar}
rate() { # binary env n -> steps/s
  "$1" bench --backend cpu --obs state --env "$2" --num-envs "$3" --steps "$steps" --json 2>/dev/null |
    python3 -c 'import json, sys; print(json.loads(sys.stdin.readline())["steps_per_sec"])'
}
best() { python3 -c 'import sys; print(max(map(float, sys.argv[1:])))' "$@"; }
declare -A gymnax
if "$py" -c "import gymnax" 2>/dev/null; then
  while read -r line; do
    n=$(python3 -c 'import json, sys; print(json.loads(sys.argv[1])["num_envs"])' "$line")
    gymnax[$n]=$(python3 -c 'import json, sys; print(json.loads(sys.argv[1])["steps_per_s"])' "$line")
  done < <("$py" benches/gymnax_cartpole.py "$steps" 4096 65536 2>/dev/null | grep '^{')
fi
echo "| env | N | this build | ${before:+before | ratio |} gymnax | ratio |"
echo "|---|---|---|${before:+---|---|}---|---|"
for env in $envs; do
  for n in 4096 65536; do
    a=() b=()
    for _ in $(seq "$repeats"); do
      [ -n "$before" ] && b+=("$(rate "$before" "$env" "$n")")
      a+=("$(rate "$now" "$env" "$n")")
    done
    ours=$(best "${a[@]}")
    row="| $env | $n | $(python3 -c "print(f'{$ours/1e6:.1f} M')") |"
    if [ -n "$before" ]; then
      old=$(best "${b[@]}")
      row+=" $(python3 -c "print(f'{$old/1e6:.1f} M | {$ours/$old:.2f}x')") |"
    fi
    if [ "$env" = cartpole ] && [ -n "${gymnax[$n]:-}" ]; then
      row+=" $(python3 -c "print(f'{${gymnax[$n]}/1e6:.1f} M | {$ours/${gymnax[$n]}:.1f}x')") |"
    else
      row+=" | |"
    fi
    echo "$row"
  done
done
