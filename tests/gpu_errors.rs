//! GPU faults give clear errors, never a hang or a panic.
#![cfg(feature = "cli")]

mod common;

use gpugym::ObsMode;
use gpugym::envs::cartpole::{CartPole, CartPoleParams};
use gpugym::envs::moon::{Moon, MoonParams};
use gpugym::sim::gpu::{DeviceBatch, GpuVecEnv};
use gpugym::sim::{BatchConfig, VecEnv};
use std::process::Command;

#[test]
fn a_batch_over_the_device_limits_says_what_the_limit_is() {
    let Some(ctx) = common::gpu_context() else { return };
    let batch = BatchConfig { num_envs: 50_000_000, seed: 0, obs: ObsMode::Pixels, action_repeat: 1 };
    let e =
        GpuVecEnv::<Moon>::new(ctx, "moon", MoonParams::default(), batch).err().expect("a 1 TB frame ring cannot fit");
    let m = e.to_string();
    assert!(m.contains("num_envs") && m.contains("limit of") && m.contains("use at most"), "{m}");
}

#[test]
fn a_rigid_body_batch_over_the_binding_limit_names_its_states_buffer() {
    // A LunarLander world is ~1.2 KB of bodies, joints and contact slots: 4M of them exceed
    // any device's binding limit at the states buffer, long before the observations.
    use gpugym::envs::lunar_lander::{LunarLander, LunarLanderParams};
    let Some(ctx) = common::gpu_context() else { return };
    let batch = BatchConfig { num_envs: 4 << 20, seed: 0, obs: ObsMode::State, action_repeat: 1 };
    let e = GpuVecEnv::<LunarLander>::new(ctx, "lunar_lander", LunarLanderParams::default(), batch)
        .err()
        .expect("a 5 GB states buffer cannot be bound");
    let m = e.to_string();
    assert!(m.contains("num_envs") && m.contains("states buffer") && m.contains("use at most"), "{m}");
}

#[test]
fn bad_actions_are_refused_before_upload() {
    let Some(ctx) = common::gpu_context() else { return };
    let batch = BatchConfig { num_envs: 8, seed: 0, obs: ObsMode::State, action_repeat: 1 };
    let mut env = GpuVecEnv::<CartPole>::new(ctx, "cartpole", CartPoleParams::default(), batch).unwrap();
    let before = env.obs().to_vec();
    let mut a = vec![0.0f32; 8];
    a[5] = f32::NAN;
    let m = env.step(&a).unwrap_err().to_string();
    assert!(m.contains("instance 5") && m.contains("NaN"), "{m}");
    let m = env.step(&[0.0; 3]).unwrap_err().to_string();
    assert!(m.contains("[8, 1]"), "{m}");
    env.step(&[1.0; 8]).unwrap();
    assert_ne!(env.obs(), before.as_slice(), "a good step after refused ones still runs");
}

#[test]
fn no_adapter_is_an_error_and_auto_falls_back_to_the_cpu() {
    // WGPU_BACKEND names a backend this build does not have, so no adapter can exist.
    let run = |backend: &str| {
        Command::new(env!("CARGO_BIN_EXE_gpugym"))
            .args(["bench", "--env", "cartpole", "--num-envs", "16", "--steps", "2", "--backend", backend])
            .env("WGPU_BACKEND", "metal")
            .output()
            .unwrap()
    };
    let out = run("gpu");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("no GPU adapter") && err.contains("--backend cpu") && !err.contains("panicked"), "{err}");
    let out = run("auto");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("backend: cpu"), "auto says which backend it chose: {err}");
}

#[test]
fn device_actions_and_deferred_outputs_refuse_bad_use() {
    use burn::prelude::*;
    use gpugym::learn::core::device::step_with_tensor;
    let Some(ctx) = common::gpu_context() else { return };
    let gpu = gpugym::learn::wgpu_learner_device(&ctx).unwrap().without_autodiff();
    let flex = Device::flex();
    let batch = BatchConfig { num_envs: 8, seed: 0, obs: ObsMode::State, action_repeat: 1 };
    let mut env = GpuVecEnv::<CartPole>::new(ctx, "cartpole", CartPoleParams::default(), batch).unwrap();
    let before = env.obs().to_vec();
    let m = step_with_tensor(&mut env, Tensor::<2>::ones([3, 1], &gpu)).unwrap_err().to_string();
    assert!(m.contains("device actions") && m.contains("[8, 1]") && m.contains("[3, 1]"), "{m}");
    let m = step_with_tensor(&mut env, Tensor::<2>::ones([8, 1], &flex)).unwrap_err().to_string();
    assert!(m.contains("wgpu backend"), "{m}");
    let mut cpu = gpugym::sim::make_cpu(&gpugym::EnvConfig::new("cartpole").unwrap(), 8, 0).unwrap();
    assert!(cpu.device_mut().is_none(), "a CPU batch has no device side to take device actions");
    assert_eq!(env.obs(), before.as_slice(), "nothing was stepped");
    step_with_tensor(&mut env, Tensor::<2>::ones([8, 1], &gpu)).unwrap();
    assert_ne!(env.obs(), before.as_slice(), "a good tensor steps the batch");
    let m = env.begin_deferred(0).unwrap_err().to_string();
    assert!(m.contains("deferred steps") && m.contains("expected >= 1"), "{m}");
    let m = env.end_deferred().unwrap_err().to_string();
    assert!(m.contains("without begin_deferred"), "{m}");
}
