//! Env steps per second for every env, state and pixel mode, N in {1, 64, 4096, 65536}, on
//! the CPU reference; and, when a GPU adapter exists, on the GPU with device-drawn actions
//! (100 steps per submission, no readback) at N up to 1M (state) and 65536 (pixels), and
//! with host actions and readback. Criterion reports elements/s = instance-steps/s; the
//! GPU/CPU ratio is read off the same run. On a software adapter (lavapipe) the GPU groups
//! are skipped unless GPUGYM_BENCH_SOFTWARE_GPU=1: its numbers are for correctness only.
//! Run: `cargo bench --bench env_step`.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use gpugym::bench::random_action_sets;
use gpugym::envs::REGISTRY;
use gpugym::sim::make_cpu;
use gpugym::{EnvConfig, ObsMode};
use std::time::Duration;

fn env_step(c: &mut Criterion) {
    for obs in [ObsMode::State, ObsMode::Pixels] {
        let mut group = c.benchmark_group(format!("cpu_{}", if obs == ObsMode::State { "state" } else { "pixels" }));
        group.sample_size(10).warm_up_time(Duration::from_millis(300)).measurement_time(Duration::from_secs(1));
        for info in REGISTRY {
            for n in [1usize, 64, 4096, 65536] {
                let mut cfg = EnvConfig::new(info.name).unwrap();
                cfg.obs = Some(obs);
                let mut env = make_cpu(&cfg, n, 0).unwrap();
                let sets = random_action_sets(env.as_ref(), 0);
                let mut k = 0;
                group.throughput(Throughput::Elements(n as u64));
                group.bench_function(BenchmarkId::new(info.name, n), |b| {
                    b.iter(|| {
                        env.step(&sets[k % sets.len()]).unwrap();
                        k += 1;
                    })
                });
            }
        }
        group.finish();
    }
}

fn gpu_env_step(c: &mut Criterion) {
    let Ok(ctx) = gpugym::sim::gpu::GpuContext::new() else {
        eprintln!("no GPU adapter: GPU benches skipped");
        return;
    };
    if ctx.is_software() && std::env::var("GPUGYM_BENCH_SOFTWARE_GPU").map_or(true, |v| v != "1") {
        eprintln!("{} is a software adapter: GPU benches skipped", ctx.describe());
        return;
    }
    const K: usize = 100;
    for (obs, sizes) in [(ObsMode::State, &[4096usize, 65536, 1 << 20][..]), (ObsMode::Pixels, &[4096usize, 65536][..])]
    {
        let mut group = c.benchmark_group(format!("gpu_{}", if obs == ObsMode::State { "state" } else { "pixels" }));
        group.sample_size(10).warm_up_time(Duration::from_millis(300)).measurement_time(Duration::from_secs(1));
        for info in REGISTRY {
            for &n in sizes {
                let mut cfg = EnvConfig::new(info.name).unwrap();
                cfg.obs = Some(obs);
                let Ok((mut env, _)) = gpugym::sim::make(&cfg, n, 0, gpugym::Backend::Gpu, Some(ctx.clone())) else {
                    eprintln!("{} N={n}: over this device's limits, skipped", info.name);
                    continue;
                };
                let dev = env.device_mut().expect("a GPU batch");
                dev.set_readback(false);
                group.throughput(Throughput::Elements((n * K) as u64));
                group.bench_function(BenchmarkId::new(format!("{}/device_actions", info.name), n), |b| {
                    b.iter(|| {
                        dev.step_random(K).unwrap();
                        dev.sync().unwrap();
                    })
                });
                dev.set_readback(true);
                let sets = random_action_sets(env.as_ref(), 0);
                let mut k = 0;
                group.throughput(Throughput::Elements(n as u64));
                group.bench_function(BenchmarkId::new(format!("{}/host_actions_readback", info.name), n), |b| {
                    b.iter(|| {
                        env.step(&sets[k % sets.len()]).unwrap();
                        k += 1;
                    })
                });
            }
        }
        group.finish();
    }
}

criterion_group!(benches, env_step, gpu_env_step);
criterion_main!(benches);
