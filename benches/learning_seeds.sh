#!/usr/bin/env bash
# A learning test's margin on other seeds: runs the named release-mode tests once per seed
# (`GPUGYM_TEST_SEED`, which tests/common/mod.rs puts before each test's own `--set`s) and
# prints each run's result lines and whether it passed, then a summary. The shipped configs
# are seed 1; a claim that a config is robust is this script on five seeds on both kinds of
# CPU (docs/TRAINING.md has the table).
#
#   benches/learning_seeds.sh "1 2 3 4 5" offpolicy sac_flies_the_planar_quadcopter_without_a_crash
#   CARGO_FLAGS="--no-default-features --features cli,mimalloc" benches/learning_seeds.sh ...   # portable kernels
#
# Arguments: the seeds (one word, space-separated), the test binary (tests/NAME.rs), then
# test names (exact; ignored ones run too: the documented learning runs). Exits non-zero if any run failed. Runs one test at a time: learning
# tests spin their threads, and two at once on 2 cores slow each other down.
set -uo pipefail
cd "$(dirname "$0")/.."
seeds=${1:?usage: learning_seeds.sh "SEEDS" TEST_BINARY TEST_NAME...}
bin=${2:?usage: learning_seeds.sh "SEEDS" TEST_BINARY TEST_NAME...}
shift 2
[ $# -gt 0 ] || { echo "learning_seeds.sh: name at least one test of tests/$bin.rs" >&2; exit 2; }
# shellcheck disable=SC2086
cargo test --release ${CARGO_FLAGS:-} --test "$bin" --no-run -q || exit 1
failed=0
summary=()
for t in "$@"; do
  for s in $seeds; do
    log=$(mktemp)
    start=$(date +%s)
    # shellcheck disable=SC2086
    if GPUGYM_TEST_SEED=$s cargo test --release ${CARGO_FLAGS:-} -q --test "$bin" -- --exact "$t" --include-ignored --nocapture >"$log" 2>&1; then
      verdict=passed
    else
      verdict=FAILED
      failed=1
    fi
    secs=$(($(date +%s) - start))
    # The tests' own result lines (eprintln'd), and the assertion where one failed.
    lines=$(grep -vE '^(running|test |successes|failures|note:|$|---- )|test result|Finished|Running|Compiling|SKIPPED|gpu tests on' "$log" | tr '\n' ' ')
    printf '%s seed %s: %s in %s s: %s\n' "$t" "$s" "$verdict" "$secs" "$lines"
    summary+=("$t seed $s: $verdict")
    rm -f "$log"
  done
done
printf '%s\n' "${summary[@]}"
exit $failed
