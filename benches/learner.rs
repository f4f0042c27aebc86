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

/// PPO's minibatch step on CleanRL's CartPole sizes (64x64 tanh actor and critic, 128 rows):
/// the fused host step (`ppo.fused`, what a CPU learner runs) and one MLP's forward and
/// backward alone.
fn ppo_mlp(c: &mut Criterion) {
    use gpugym::learn::core::dist::ActionDist;
    use gpugym::learn::nets::fused::{MlpLayout, MlpScratch, read_params};
    use gpugym::learn::ppo::fused::{FusedActorCritic, LossCfg, Minibatch};
    let device = Device::flex().autodiff();
    let b = 128;
    let model = ActorCritic::new(4, &[64, 64], 2, false, None, &device);
    let mut fused = FusedActorCritic::new(
        &model,
        ActionDist::Categorical { k: 2 },
        gpugym::learn::core::optim::Optimizer::Adam { epsilon: 1e-5 },
    )
    .expect("flat copy");
    let obs: Vec<f32> = (0..b * 4).map(|i| ((i * 37) % 19) as f32 / 9.0 - 1.0).collect();
    let act: Vec<f32> = (0..b).map(|i| (i % 2) as f32).collect();
    let logp = vec![-std::f32::consts::LN_2; b];
    let adv: Vec<f32> = (0..b).map(|i| ((i * 7) % 5) as f32 - 2.0).collect();
    let ret: Vec<f32> = (0..b).map(|i| (i % 11) as f32).collect();
    let val = vec![0.5; b];
    let loss = LossCfg { clip_coef: 0.2, clip_vloss: true, ent_coef: 0.01, vf_coef: 0.5, max_grad_norm: 0.5 };
    let mut g = c.benchmark_group("ppo_mlp");
    g.sample_size(20).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(b as u64));
    g.bench_function("minibatch128_fused_step", |bench| {
        bench.iter(|| {
            let mb = Minibatch { obs: &obs, act: &act, logp: &logp, adv: &adv, ret: &ret, val: &val };
            fused.step(&mb, &loss, 1e-6)
        })
    });
    let layout = MlpLayout::of(&model.actor).expect("the actor has biases");
    let (flat, _) = read_params(&model.actor).expect("actor");
    let mut s = MlpScratch::default();
    let mut grads = vec![0.0; flat.len()];
    let d_out = vec![0.01; b * 2];
    g.bench_function("minibatch128_actor_forward_backward", |bench| {
        bench.iter(|| {
            layout.forward(&flat, &obs, b, &mut s);
            layout.backward(&flat, &obs, b, &d_out, &mut s, &mut grads);
        })
    });
    g.finish();
}

criterion_group!(benches, cnn, ppo_mlp);
criterion_main!(benches);
