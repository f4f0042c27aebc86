//! CartPole must match Gymnasium's CartPole-v1 transition for transition.
//!
//! The fixture (`fixtures/cartpole_gymnasium.csv`, made by `make_cartpole_fixture.py`
//! with gymnasium 1.4.0) holds 2000 random (state, action) -> (next state, terminated)
//! transitions over and past the termination region. Gymnasium computes in f64 and returns
//! f32; we compute in f32. Each step starts from the fixture's state (gymnax's habit), so an
//! error never compounds and a failure names one row.

#![allow(clippy::needless_range_loop)]

use gpugym::ObsMode;
use gpugym::envs::Env;
use gpugym::envs::cartpole::{CartPole, CartPoleParams, CartPoleState};
use gpugym::rng::Rng;
use gpugym::sim::{BatchConfig, CpuVecEnv, VecEnv};

struct Row {
    state: CartPoleState,
    action: u32,
    next: [f32; 4],
    terminated: bool,
}

fn rows() -> Vec<Row> {
    let text = include_str!("fixtures/cartpole_gymnasium.csv");
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            let f = |i: usize| v[i] as f32;
            Row {
                state: CartPoleState { x: f(0), x_dot: f(1), theta: f(2), theta_dot: f(3) },
                action: v[4] as u32,
                next: [f(5), f(6), f(7), f(8)],
                terminated: v[9] != 0.0,
            }
        })
        .collect()
}

/// |ours - gym| <= 1e-5 |gym| + 1e-7 (the absolute floor is one f32 ulp at 1: components
/// that cancel to ~0 cannot be compared relatively).
fn close(ours: f32, gym: f32) -> bool {
    (ours - gym).abs() <= 1e-5 * gym.abs() + 1e-7
}

fn near_threshold(s: &[f32; 4], p: &CartPoleParams) -> bool {
    (s[0].abs() - p.x_threshold).abs() < 1e-6 || (s[2].abs() - p.theta_threshold_radians).abs() < 1e-6
}

#[test]
fn cartpole_matches_gymnasium_step_for_step() {
    let p = CartPoleParams::default();
    let rows = rows();
    assert_eq!(rows.len(), 2000);
    let (mut terminated_rows, mut skipped) = (0, 0);
    for (k, r) in rows.iter().enumerate() {
        let mut s = r.state;
        let out = CartPole::step(&mut s, &[r.action as f32], &mut Rng::new(0, 1), &p);
        let got = [s.x, s.x_dot, s.theta, s.theta_dot];
        for j in 0..4 {
            assert!(
                close(got[j], r.next[j]),
                "row {k} component {j}: ours {} gymnasium {} (state {:?}, action {})",
                got[j],
                r.next[j],
                r.state,
                r.action
            );
        }
        assert_eq!(out.reward, 1.0);
        if near_threshold(&got, &p) {
            skipped += 1;
            continue;
        }
        assert_eq!(out.terminated, r.terminated, "row {k}: terminated differs (next {got:?})");
        terminated_rows += r.terminated as usize;
    }
    // The fixture must exercise both outcomes, and the threshold exemption must stay rare.
    assert!(terminated_rows > 100 && terminated_rows < 1900, "{terminated_rows} terminated rows");
    assert!(skipped < 5, "{skipped} rows within 1e-6 of a threshold");
}

#[test]
fn batch_layer_steps_cartpole_like_gymnasium() {
    // The same transitions through CpuVecEnv: one instance per row, states overwritten.
    let rows = rows();
    let n = rows.len();
    let mut env = CpuVecEnv::<CartPole>::new(
        "cartpole",
        CartPoleParams::default(),
        BatchConfig { num_envs: n, seed: 0, obs: ObsMode::State, action_repeat: 1 },
    )
    .unwrap();
    for (s, r) in env.states_mut().iter_mut().zip(&rows) {
        *s = r.state;
    }
    let actions: Vec<u32> = rows.iter().map(|r| r.action).collect();
    env.step_discrete(&actions).unwrap();
    for (i, r) in rows.iter().enumerate() {
        let done = env.terminated()[i] != 0;
        let obs = if done { env.final_obs(i) } else { &env.obs()[i * 4..i * 4 + 4] };
        for j in 0..4 {
            assert!(close(obs[j], r.next[j]), "instance {i} component {j}: {} vs {}", obs[j], r.next[j]);
        }
        if !near_threshold(&r.next, &CartPoleParams::default()) {
            assert_eq!(done, r.terminated, "instance {i}");
        }
    }
}
