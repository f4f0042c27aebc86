#!/usr/bin/env bash
# The pixel CNN against PyTorch on the same cores, one after the other: `cargo bench --bench
# learner` (Nature-CNN, batch 256 of [4, 64, 64]: train = forward + backward + Adam; infer =
# burn's forward and the host copy a CPU rollout runs), then benches/cnn_pytorch.py (the same
# network, loss and optimiser in PyTorch, as many threads as this machine has cores, or
# THREADS=...). PyTorch runs when `python3 -c "import torch"` works (or PYTHON=... names an
# interpreter that has it), else only gpugym's numbers are printed. Prints the ratios.
#
#   benches/cnn_vs_pytorch.sh
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-python3}
threads=${THREADS:-$(nproc)}
out=$(mktemp)
trap 'rm -f "$out"' EXIT
cargo bench --bench learner -- 'nature/' 2>/dev/null | tee "$out" | grep -E "^cnn_flex|thrpt:" | grep -v "%"
# criterion's middle estimate, in samples/s, of the benchmark named $1.
rate() {
  python3 - "$out" "$1" <<'PY'
import re, sys
text = open(sys.argv[1]).read()
m = re.search(re.escape(sys.argv[2]) + r"\s+time:.*?\n\s+thrpt:\s+\[\S+ \S+ (\S+) (\S+)", text)
v, unit = float(m.group(1)), m.group(2)
print(f"{v * {'elem/s': 1, 'Kelem/s': 1e3, 'Melem/s': 1e6}[unit]:.0f}")
PY
}
train=$(rate nature/train_batch256)
infer=$(rate nature/infer_batch256)
host=$(rate nature/infer_host_batch256)
echo "gpugym (burn flex): train $train samples/s, infer $infer (burn) / $host (host copy) samples/s"
if "$py" -c "import torch" 2>/dev/null; then
  line=$("$py" benches/cnn_pytorch.py --threads "$threads")
  echo "$line"
  python3 - "$line" "$train" "$infer" "$host" <<'PY'
import re, sys
tr, inf = map(float, re.findall(r"train (\d+) samples/s, infer (\d+)", sys.argv[1])[0])
t, i, h = map(float, sys.argv[2:])
print(f"ratio to PyTorch: train {t / tr:.2f}x, infer {i / inf:.2f}x (burn) / {h / inf:.2f}x (host copy)")
PY
else
  echo "PyTorch: not importable by $py (pip install torch); skipped"
fi
