#!/usr/bin/env bash
# One prepared GPU session (a machine lent for a few minutes, without Rust): build here, run
# there, bring back one table.
#
#   benches/gpu_session.sh prepare   # here: release build, binaries stripped + xz into .gpu/
#   benches/gpu_session.sh run       # there (cwd = repo root, $OUT set): tests, benches, training
#
# Carry `.gpu` (and the Vulkan loader in `.gl`, see the device tool's README) with the run.
# The binaries are ~80 MB each unstripped; stripped and xz-compressed they are ~11 MB.
set -euo pipefail
cd "$(dirname "$0")/.."

prepare() {
  grep -qx '/.gpu/' .git/info/exclude 2>/dev/null || echo '/.gpu/' >>.git/info/exclude
  rm -rf .gpu && mkdir -p .gpu
  cargo build --release
  local tests
  tests=$(cargo test --release --no-run --message-format=json 2>/dev/null |
    python3 -c 'import json,sys
for l in sys.stdin:
    m=json.loads(l)
    if m.get("reason")=="compiler-artifact" and m.get("executable") and m["target"]["name"] in ("train","gpu_parity","gpu_errors"):
        print(m["target"]["name"], m["executable"])')
  cargo bench --bench env_step --no-run
  local bench
  bench=$(ls -t target/release/deps/env_step-* | grep -v '\.d$' | head -1)
  cp target/release/gpugym .gpu/gpugym
  echo "$tests" | while read -r name path; do cp "$path" ".gpu/test_$name"; done
  cp "$bench" .gpu/bench_env_step
  strip .gpu/* && xz -T0 -3 .gpu/*
  # The test binaries read configs/ through the compile-time CARGO_MANIFEST_DIR.
  pwd >.gpu/manifest_dir
  du -sh .gpu
}

run() {
  : "${OUT:?set OUT to the folder that comes back}"
  for f in .gl/*.deb; do [ -e "$f" ] && dpkg -x "$f" /; done
  ldconfig || true
  mkdir -p /tmp/gg && for f in .gpu/*.xz; do xz -dc "$f" >"/tmp/gg/$(basename "$f" .xz)"; done
  chmod +x /tmp/gg/*
  local manifest
  manifest=$(cat .gpu/manifest_dir)
  if [ "$manifest" != "$PWD" ] && [ ! -e "$manifest" ]; then
    mkdir -p "$(dirname "$manifest")" && ln -s "$PWD" "$manifest"
  fi
  export GPUGYM_REQUIRE_GPU=1
  local log="$OUT/session.log"
  # Sections in order of value, each under its own timeout: the whole fits the device
  # tool's 600 s per call (run it with timeout_s 600).
  {
    nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv || true
    echo "== gpugym bench, state, 1M instances"
    timeout 30 /tmp/gg/gpugym bench --backend gpu --obs state --num-envs 1048576 --steps 200 --json || true
    echo "== gpugym bench, pixels, 65536 instances"
    timeout 30 /tmp/gg/gpugym bench --backend gpu --obs pixels --num-envs 65536 --steps 50 --json || true
    # charts/SPS per update in each metrics.csv: the device loop against host sampling
    # with per-step readback, and against the CPU learner, on the same GPU simulator.
    echo "== pixel lander, sim + learner on the GPU (run.gpu_set), device loop, 150 s"
    timeout 150 /tmp/gg/gpugym train --config configs/ppo_pixel_lander.toml --out /tmp/pl --quiet || true
    cp /tmp/pl/metrics.csv "$OUT/pixel_lander_metrics.csv" 2>/dev/null || true
    echo "== the same with --host-actions, 45 s"
    timeout 45 /tmp/gg/gpugym train --config configs/ppo_pixel_lander.toml --out /tmp/plh --quiet --host-actions || true
    cp /tmp/plh/metrics.csv "$OUT/pixel_lander_host_actions_metrics.csv" 2>/dev/null || true
    echo "== the same with --learner cpu (burn flex on 16 cores), 45 s"
    timeout 45 /tmp/gg/gpugym train --config configs/ppo_pixel_lander.toml --out /tmp/plc --quiet --learner cpu || true
    cp /tmp/plc/metrics.csv "$OUT/pixel_lander_cpu_learner_metrics.csv" 2>/dev/null || true
    # The GPU tests only (train's CPU training tests are CI's): each binary's filters.
    for t in "test_gpu_parity" "test_gpu_errors" "test_train device wgpu frame_stacks"; do
      echo "== $t"
      # shellcheck disable=SC2086
      timeout 60 /tmp/gg/$t 2>&1 | grep -E "^test |test result" | tail -20 || true
    done
    echo "== criterion env_step, GPU groups (short measurement)"
    timeout 60 /tmp/gg/bench_env_step --bench gpu_ --warm-up-time 0.5 --measurement-time 1 2>&1 |
      grep -E 'time:|thrpt:|^[a-z_]+/' | head -80 || true
  } 2>&1 | tee "$log"
}

case "${1:-}" in
  prepare) prepare ;;
  run) run ;;
  *) echo "usage: $0 prepare|run" >&2; exit 2 ;;
esac
