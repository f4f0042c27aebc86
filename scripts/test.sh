#!/usr/bin/env bash
# Every test: the layer check (no import circle in src/), the Rust suite (one release
# build), then the Python package's (pytest).
#
# A virtual environment in target/test-python holds what the tests need from PyPI: numpy,
# gymnasium and pytest for the package's tests, TensorBoard for the Rust test that reads a
# run's event files with TensorBoard's own reader. The package is built from python/ with
# maturin (pip fetches it) in this workspace's target directory, so the simulator's
# dependencies compile once for both.
#
# A failing Rust test does not stop the run: `--no-fail-fast` runs every test binary, and
# the Python suite still runs after it, so that one run shows every failure. The script
# exits non-zero if any part failed.
set -uo pipefail
cd "$(dirname "$0")/.."
venv="$PWD/target/test-python"
if [ ! -x "$venv/bin/python" ]; then
  mkdir -p target
  python3 -m venv "$venv" || exit 1
fi
"$venv/bin/pip" install -q --disable-pip-version-check tensorboard numpy "gymnasium>=1.0,<2" pytest "box2d==2.3.10" pygame || exit 1
export GPUGYM_PYTHON="${GPUGYM_PYTHON:-$venv/bin/python}"

failed=()
python3 scripts/check_layers.py || failed+=("layer check")

cargo test --release --no-fail-fast || failed+=("cargo test")

# The package (the simulator and the learners' inference, for `load_policy`); its oracle and
# policy tests run the CLI that cargo just built.
start=$SECONDS
if "$venv/bin/pip" install -q --disable-pip-version-check ./python; then
  echo "scripts/test.sh: the Python package built and installed in $((SECONDS - start)) s"
  (export GPUGYM_REQUIRE_BIN=1; cd python && "$venv/bin/pytest" -q -p no:cacheprovider) || failed+=("pytest")
else
  failed+=("the Python package's build")
fi

if [ "${#failed[@]}" -gt 0 ]; then
  printf 'scripts/test.sh: failed: %s\n' "$(IFS=,; echo "${failed[*]}" | sed 's/,/, /g')" >&2
  exit 1
fi
