#!/usr/bin/env bash
# Do a run's numbers depend on the kind of CPU? On an AVX-512 machine, trains the runs of
# benches/same_metrics.sh with one gpugym binary twice: natively, and under qemu-user
# emulating an AVX2 CPU (`-cpu EPYC-Milan`: AVX2 and FMA, no AVX-512; QEMU 7.2 or newer),
# whose kernels choose their AVX2 paths as on a real AVX2 machine. Equal metrics.csv (but
# timing) means the run gives the same numbers on both kinds of CPU; a difference names the
# first row and column where the floats part.
#
#   apt-get install qemu-user                                     # once
#   cargo build --release                                         # the default build
#   benches/cpu_kinds.sh target/release/gpugym [RUN...]           # RUN: names in same_metrics.sh
#
# Emulation is slow (30-100x), so name a few runs; every run of same_metrics.sh by default.
# `CPU_KINDS_QEMU_CPU` picks another emulated model. Equal files are evidence; a difference
# is a lead, not proof: under QEMU 7.2 PPO CartPole and SAC differed in the last bits with
# builds whose kernels give the same bits there in isolation (BENCHMARKS.md, machine D).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${1:?usage: cpu_kinds.sh GPUGYM_BINARY [RUN...]}")
shift
command -v qemu-x86_64 >/dev/null || { echo "cpu_kinds.sh: needs qemu-x86_64 (apt-get install qemu-user)" >&2; exit 2; }
grep -q avx512f /proc/cpuinfo || echo "cpu_kinds.sh: this CPU has no AVX-512: both sides run AVX2 kernels" >&2
wrap=$(mktemp)
trap 'rm -f "$wrap"' EXIT
printf '#!/bin/sh\nexec qemu-x86_64 -cpu %s %s "$@"\n' "${CPU_KINDS_QEMU_CPU:-EPYC-Milan}" "$bin" >"$wrap"
chmod +x "$wrap"
SAME_METRICS_RUNS="$*" benches/same_metrics.sh "$bin" "$wrap"
