//! Env steps per second for every env, state and pixel mode, N in {1, 64, 4096, 65536}
//! (CPU backend; the GPU backend adds its own group when an adapter exists).
//! Run: `cargo bench --bench env_step` (criterion reports elements/s = instance-steps/s).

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

criterion_group!(benches, env_step);
criterion_main!(benches);
