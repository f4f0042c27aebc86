#!/usr/bin/env bash
# TD3's update and A2C's training against Stable-Baselines3 on the same cores, one after the
# other in each of ROUNDS rounds (default 2): `cargo bench --bench offpolicy -- td3_flex`
# (CleanRL's sizes: 256x256, batch 256; the fused update and burn's ops) then SB3's TD3 `train` at the same sizes;
# `configs/a2c_cartpole.toml` trained by gpugym (500k decisions, its `time/time_elapsed`)
# then SB3's A2C on CartPole-v1 with 8 envs (benches/sb3_peers.py). SB3 runs where
# `python3 -c "import stable_baselines3"` works (or PYTHON=... names an interpreter that has
# it: `pip install torch stable-baselines3`).
#
#   benches/sb3_vs_ours.sh            # ROUNDS=3 benches/sb3_vs_ours.sh
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-python3}
rounds=${ROUNDS:-2}
have_sb3=0
"$py" -c "import stable_baselines3" 2>/dev/null && have_sb3=1
cargo build --release --quiet
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for r in $(seq "$rounds"); do
  cargo bench --quiet --bench offpolicy -- td3_flex 2>/dev/null | awk -v r="$r" '
    /^td3_flex\// { path = ($1 ~ /burn_ops/) ? "burn ops" : "fused" }
    /thrpt:/ && /elem\/s/ { printf "round %s: gpugym td3 update batch256 256x256 (%s): %.0f updates/s\n", r, path, $4 }'
  rm -rf "$out/a2c"
  target/release/gpugym train --config configs/a2c_cartpole.toml --backend cpu --learner cpu --out "$out/a2c" \
    --quiet >"$out/a2c.log" 2>&1 || { cat "$out/a2c.log" >&2; exit 1; }
  python3 - "$out/a2c/metrics.csv" "$r" <<'PY'
import csv, sys
last = list(csv.DictReader(open(sys.argv[1])))[-1]
print(f"round {sys.argv[2]}: gpugym a2c cartpole 8 envs: {int(last['global_step']) / float(last['time/time_elapsed']):.0f} decisions/s")
PY
  if [ "$have_sb3" = 1 ]; then
    "$py" benches/sb3_peers.py 2>/dev/null | grep -E "updates/s|decisions/s" | sed "s/^/round $r: /"
  fi
done
[ "$have_sb3" = 1 ] || echo "SB3: not importable (pip install torch stable-baselines3); skipped"
