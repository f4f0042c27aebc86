//! The pixel CNNs, Nature and Fine (the unfold + GEMM formulation of `learn::nets`) on burn's CPU backend (flex),
//! batch 256 of `[4, 64, 64]` stacks: training samples/s (forward + backward + Adam) and
//! inference samples/s, burn's and the host copy's (`HostActorCritic`, what a CPU rollout runs). Run: `cargo bench --bench learner`.

use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use gpugym::learn::nets::{CnnArch, PIXEL_OBS};
use gpugym::learn::ppo::nets::{ActorCritic, HostActorCritic};
use std::time::Duration;

fn cnn(c: &mut Criterion) {
    let device = Device::flex().autodiff();
    let b = 256;
    let data: Vec<f32> = (0..b * PIXEL_OBS).map(|i| [0.0, 128.0, 255.0][i % 7 % 3]).collect();
    let x = Tensor::<2>::from_data(TensorData::new(data.clone(), [b, PIXEL_OBS]), &device);
    let mut g = c.benchmark_group("cnn_flex");
    g.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(5));
    g.throughput(Throughput::Elements(b as u64));
    for (name, arch) in [("nature", CnnArch::Nature), ("fine", CnnArch::Fine)] {
        let mut model = ActorCritic::new(0, &[], 3, true, Some(arch), &device);
        let mut optim = AdamConfig::new().with_epsilon(1e-5).init();
        g.bench_function(format!("{name}/train_batch256"), |bench| {
            bench.iter(|| {
                let (p, v) = model.policy_value(x.clone());
                let loss = p.powf_scalar(2.0).mean() + v.powf_scalar(2.0).mean();
                let grads = GradientsParams::from_grads(loss.backward(), &model);
                model = optim.step(1e-4, model.clone(), grads);
            })
        });
        let valid = model.valid();
        // What rollouts and evaluation run on a CPU learner: the host copy of the network.
        let host = HostActorCritic::new(&valid).expect("host copy");
        g.bench_function(format!("{name}/infer_host_batch256"), |bench| bench.iter(|| host.forward(&data, b)));
        let xv = x.clone().inner();
        g.bench_function(format!("{name}/infer_batch256"), |bench| {
            bench.iter(|| {
                let (p, _) = valid.policy_value(xv.clone());
                p.into_data()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, cnn);
criterion_main!(benches);
