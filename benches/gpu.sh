#!/usr/bin/env bash
# Everything gpugym measures and checks on a GPU, in one script, for anyone with a GPU.
#
#   benches/gpu.sh run [OUT]       build (needs Rust 1.95+) and run it all; results in OUT
#   benches/gpu.sh package         build here, pack the binaries into .gpu/ (about 40 MB)
#   benches/gpu.sh run [OUT]       ...then on a GPU machine without Rust, with .gpu/ copied
#                                  into the checkout: the packed binaries are used
#
# Needs a Vulkan driver and loader on the GPU machine (NVIDIA's ships with its driver; or
# `apt-get install libvulkan1` beside the vendor's ICD). OUT defaults to ./gpu-results.
# It writes OUT/gpu.log (adapter, `gpugym bench` JSON lines, the main job at GPU scale with
# its evaluations, the GPU tests' results, criterion's GPU groups), the main job's
# metrics.csv, three more of the pixel lander: simulator and learner on the GPU with the
# rollout on the device, the same with --host-actions, and the same with the CPU learner
# (compare their charts/SPS); and two of pixel DQN on the GPU learner, its replay frames on
# the device and on the host. The run itself takes about 12 minutes
# (each section has its own timeout); a cold build, 20 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."

build() {
  cargo build --release
  cargo test --release --no-run --message-format=json 2>/dev/null |
    python3 -c 'import json,sys
for l in sys.stdin:
    m=json.loads(l)
    if m.get("reason")=="compiler-artifact" and m.get("executable") and m["target"]["name"] in ("train","gpu_parity","gpu_errors","neat","offpolicy"):
        print(m["target"]["name"], m["executable"])' >"$1/tests.txt"
  cargo bench --bench env_step --no-run
  cp target/release/gpugym "$1/gpugym"
  while read -r name path; do cp "$path" "$1/test_$name"; done <"$1/tests.txt"
  cp "$(ls -t target/release/deps/env_step-* | grep -v '\.d$' | head -1)" "$1/bench_env_step"
}

package() {
  grep -qx '/.gpu/' .git/info/exclude 2>/dev/null || echo '/.gpu/' >>.git/info/exclude
  rm -rf .gpu && mkdir -p .gpu
  build .gpu
  strip .gpu/gpugym .gpu/test_* .gpu/bench_env_step && xz -T0 -3 .gpu/gpugym .gpu/test_* .gpu/bench_env_step
  # The test binaries find configs/ through their compile-time CARGO_MANIFEST_DIR.
  pwd >.gpu/manifest_dir
  du -sh .gpu
}

run() {
  local out=${1:-${OUT:-gpu-results}}
  mkdir -p "$out"
  local bin=/tmp/gpugym-gpu
  rm -rf "$bin" && mkdir -p "$bin"
  if [ -d .gpu ] && ls .gpu/*.xz >/dev/null 2>&1; then
    for f in .gpu/*.xz; do xz -dc "$f" >"$bin/$(basename "$f" .xz)"; done
    local manifest
    manifest=$(cat .gpu/manifest_dir)
    if [ "$manifest" != "$PWD" ] && [ ! -e "$manifest" ]; then
      mkdir -p "$(dirname "$manifest")" && ln -s "$PWD" "$manifest"
    fi
  else
    build "$bin"
  fi
  chmod +x "$bin"/*
  export GPUGYM_REQUIRE_GPU=1
  {
    nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv 2>/dev/null || true
    echo "== gpugym bench, state, 1M instances"
    timeout 30 "$bin/gpugym" bench --backend gpu --obs state --num-envs 1048576 --steps 200 --json || true
    echo "== gpugym bench, pixels, 65536 instances"
    timeout 30 "$bin/gpugym" bench --backend gpu --obs pixels --num-envs 65536 --steps 50 --json || true
    # The rigid-body lander (180 solver iterations a step): its own sizes and step count.
    echo "== gpugym bench, lunar_lander, state, 65536 and 262144 instances"
    for n in 65536 262144; do
      timeout 60 "$bin/gpugym" bench --backend gpu --env lunar_lander --obs state --num-envs $n --steps 20 --json || true
    done
    # The main job at GPU scale (its run.gpu_set: more instances, more decisions), with its
    # evaluations; when the timeout stops it first, its last checkpoint is evaluated.
    echo "== the main job (pixel lander PPO), simulator and learner on the GPU (run.gpu_set), 180 s"
    rm -rf /tmp/gg-main /tmp/gg-pl /tmp/gg-plh /tmp/gg-plc
    timeout 180 "$bin/gpugym" train --config configs/ppo_pixel_lander.toml --out /tmp/gg-main || {
      "$bin/gpugym" eval --run /tmp/gg-main --episodes 128 --backend gpu || true
      "$bin/gpugym" eval --run /tmp/gg-main --episodes 128 --backend gpu --sample || true
    }
    cp /tmp/gg-main/metrics.csv "$out/pixel_lander_main_job_metrics.csv" 2>/dev/null || true
    # charts/SPS per update in each metrics.csv: the device loop (without the privileged state
    # head and the teacher, whose inputs each step reads back) against host sampling with
    # per-step readback, and against the CPU learner, on the same GPU simulator.
    echo "== pixel lander without the state head and the teacher, simulator and learner on the GPU, device loop, 60 s"
    timeout 60 "$bin/gpugym" train --config configs/ppo_pixel_lander.toml --out /tmp/gg-pl --quiet \
      --set ppo.aux_state_coef=0 --set ppo.distill.coef=0 || true
    cp /tmp/gg-pl/metrics.csv "$out/pixel_lander_metrics.csv" 2>/dev/null || true
    echo "== the same with --host-actions, 45 s"
    timeout 45 "$bin/gpugym" train --config configs/ppo_pixel_lander.toml --out /tmp/gg-plh --quiet --host-actions \
      --set ppo.aux_state_coef=0 --set ppo.distill.coef=0 || true
    cp /tmp/gg-plh/metrics.csv "$out/pixel_lander_host_actions_metrics.csv" 2>/dev/null || true
    echo "== the same with --learner cpu (burn flex on every core), 45 s"
    timeout 45 "$bin/gpugym" train --config configs/ppo_pixel_lander.toml --out /tmp/gg-plc --quiet --learner cpu \
      --set ppo.aux_state_coef=0 --set ppo.distill.coef=0 || true
    cp /tmp/gg-plc/metrics.csv "$out/pixel_lander_cpu_learner_metrics.csv" 2>/dev/null || true
    # Pixel DQN with the learner on the GPU: the replay frames on the device (minibatches
    # gathered there) against host sampling and a minibatch upload per update (charts/SPS).
    for on in true false; do
      echo "== DQN pixel lander, learner on the GPU, run.replay_on_device=$on, 60 s"
      rm -rf "/tmp/gg-dqn-$on"
      timeout 60 "$bin/gpugym" train --config configs/dqn_pixel_lander.toml --out "/tmp/gg-dqn-$on" --quiet \
        --learner gpu --set run.replay_on_device=$on || true
      cp "/tmp/gg-dqn-$on/metrics.csv" "$out/dqn_pixel_lander_replay_on_device_${on}_metrics.csv" 2>/dev/null || true
    done
    # NEAT with the networks on the GPU between its steps (learn/population/gpu.rs) against the same
    # population on the CPU: genome-steps/s = global_step / time/time_elapsed of the last row.
    for backend in gpu cpu; do
      for pop in 4096 65536; do
        echo "== NEAT CartPole, population $pop, one episode each, 20 generations, --backend $backend"
        rm -rf "/tmp/gg-neat-$backend-$pop"
        timeout 90 "$bin/gpugym" train --config configs/neat_cartpole.toml --backend "$backend" --quiet \
          --out "/tmp/gg-neat-$backend-$pop" --set neat.pop_size=$pop --set neat.episodes_per_genome=1 \
          --set neat.generations=20 --set neat.no_fitness_termination=true --set run.eval_episodes=1 >/dev/null || true
        tail -1 "/tmp/gg-neat-$backend-$pop/metrics.csv" 2>/dev/null | python3 -c 'import sys
h = open(sys.argv[1]).readline().strip().split(",")
r = dict(zip(h, sys.stdin.readline().strip().split(",")))
print("%.0f genome-steps/s" % (int(r["global_step"]) / float(r["time/time_elapsed"])))' "/tmp/gg-neat-$backend-$pop/metrics.csv" || true
      done
    done
    # The GPU tests only (the CPU training tests are the ordinary suite's).
    for t in "test_gpu_parity" "test_gpu_errors" "test_train device wgpu frame_stacks" "test_neat device gpu" "test_offpolicy wgpu"; do
      echo "== $t"
      # shellcheck disable=SC2086
      timeout 60 $bin/$t 2>&1 | grep -E "^test |test result" | tail -20 || true
    done
    echo "== criterion env_step, GPU groups (short measurement)"
    timeout 60 "$bin/bench_env_step" --bench gpu_ --warm-up-time 0.5 --measurement-time 1 2>&1 |
      grep -E 'time:|thrpt:|^[a-z_]+/' | head -80 || true
  } 2>&1 | tee "$out/gpu.log"
}

case "${1:-}" in
  package) package ;;
  run) shift; run "$@" ;;
  *) echo "usage: $0 run [OUT] | package" >&2; exit 2 ;;
esac
