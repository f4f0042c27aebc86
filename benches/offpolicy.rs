//! Gradient updates per second of SAC on burn's CPU backend (flex), from a filled replay
//! buffer: the continuous update of Stable-Baselines3's SAC benchmark (batch 256, 256x256
//! MLPs, twin critics + actor + alpha every update) on the planar quadcopter's 6 floats, fused
//! (`sac.fused = true`, the default) and on burn's ops, and
//! one discrete-SAC update on pixels (batch 64; Nature-CNN torsos for the actor and both
//! critics, and one torso the critics share and the actor reads); DQN's update at CleanRL's
//! `dqn.py` sizes (batch 128, 120x84 ReLU MLP, CartPole), fused (`dqn.fused = true`) and on burn's
//! ops (the default); TD3's update at CleanRL's sizes (batch 256, 256x256, twin critics, the
//! actor and the targets every update) on burn's ops. Run: `cargo bench --bench offpolicy`.

use burn::prelude::*;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use gpugym::learn::SimBackend;
use gpugym::learn::config::TrainConfig;
use gpugym::learn::sac::Sac;
use rand::SeedableRng;
use std::time::Duration;

fn filled(toml: &str) -> Sac {
    let cfg = TrainConfig::from_toml(toml, &[]).unwrap();
    let mut sac = Sac::open(&cfg, &SimBackend::cpu(), &Device::flex().autodiff(), None, None).unwrap();
    while sac.replay_len() < 2000 {
        sac.iterate().unwrap();
    }
    sac
}

fn sac(c: &mut Criterion) {
    let mut g = c.benchmark_group("sac_flex");
    g.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(5));
    g.throughput(Throughput::Elements(1));
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    for fused in [true, false] {
        let mut state = filled(&format!(
            "[env]\nenv = \"quadcopter\"\n[env.params]\nmode = \"planar\"\n[sac]\nnum_envs = 8\nlearning_starts = 1000000000\n\
             total_timesteps = 2000000000\nbatch_size = 256\nhidden = [256, 256]\npolicy_frequency = 1\nfused = {fused}\n",
        ));
        let name =
            if fused { "continuous_update/batch256_256x256_fused" } else { "continuous_update/batch256_256x256" };
        g.bench_function(name, |b| b.iter(|| state.update(&mut rng)));
    }
    let mut pixels = filled(
        "[env]\nenv = \"pixel_lander\"\nobs = \"pixels\"\naction_repeat = 4\n[env.params]\naction_mode = \"discrete\"\n\
         [sac]\nnum_envs = 16\nbuffer_size = 4000\nlearning_starts = 1000000000\ntotal_timesteps = 2000000000\nbatch_size = 64\n\
         policy_frequency = 1\n",
    );
    g.bench_function("discrete_pixel_update/batch64_nature", |b| b.iter(|| pixels.update(&mut rng)));
    drop(pixels);
    let mut shared = filled(
        "[env]\nenv = \"pixel_lander\"\nobs = \"pixels\"\naction_repeat = 4\n[env.params]\naction_mode = \"discrete\"\n\
         [sac]\nnum_envs = 16\nbuffer_size = 4000\nlearning_starts = 1000000000\ntotal_timesteps = 2000000000\nbatch_size = 64\n\
         policy_frequency = 1\nencoder = \"shared\"\n",
    );
    g.bench_function("discrete_pixel_update/batch64_nature_shared", |b| b.iter(|| shared.update(&mut rng)));
    g.finish();
}

fn dqn(c: &mut Criterion) {
    use gpugym::learn::dqn::Dqn;
    use gpugym::learn::offpolicy::OffPolicy;
    let mut g = c.benchmark_group("dqn_flex");
    g.sample_size(20).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(1));
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    for fused in [true, false] {
        let toml = format!(
            "[env]\nenv = \"cartpole\"\n[dqn]\nnum_envs = 4\nlearning_starts = 1000000000\ntotal_timesteps = 2000000000\n\
             batch_size = 128\nhidden = [120, 84]\nfused = {fused}\n"
        );
        let cfg = TrainConfig::from_toml(&toml, &[]).unwrap();
        let mut dqn = Dqn::open(&cfg, &SimBackend::cpu(), &Device::flex().autodiff(), None, None).unwrap();
        for _ in 0..3 {
            dqn.iterate().unwrap();
        }
        let name = if fused { "update/batch128_120x84_fused" } else { "update/batch128_120x84_burn_ops" };
        g.bench_function(name, |b| b.iter(|| OffPolicy::update(&mut dqn, &mut rng)));
    }
    g.finish();
}

fn td3(c: &mut Criterion) {
    use gpugym::learn::td3::Td3;
    let mut g = c.benchmark_group("td3_flex");
    g.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(5));
    g.throughput(Throughput::Elements(1));
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    // CleanRL's sizes; policy_frequency 1 puts an actor step and the target updates in every
    // measured update (at 2, every other one).
    for fused in [true, false] {
        let cfg = TrainConfig::from_toml(
            &format!(
                "[env]\nenv = \"quadcopter\"\n[env.params]\nmode = \"planar\"\n[td3]\nnum_envs = 8\n\
                 learning_starts = 1000000000\ntotal_timesteps = 2000000000\nbatch_size = 256\nhidden = [256, 256]\n\
                 policy_frequency = 1\nfused = {fused}\n"
            ),
            &[],
        )
        .unwrap();
        let mut td3 = Td3::open(&cfg, &SimBackend::cpu(), &Device::flex().autodiff(), None, None).unwrap();
        assert_eq!(td3.fused.is_some(), fused);
        while td3.replay_len() < 2000 {
            td3.iterate().unwrap();
        }
        let name = if fused { "update/batch256_256x256_fused" } else { "update/batch256_256x256_burn_ops" };
        g.bench_function(name, |b| b.iter(|| td3.update(&mut rng)));
    }
    g.finish();
}

criterion_group!(benches, sac, dqn, td3);
criterion_main!(benches);
