//! `cartpole`: Gymnasium's CartPole-v1, transition for transition.
//!
//! Source: Gymnasium `gymnasium/envs/classic_control/cartpole.py` (Barto, Sutton & Anderson
//! 1983), which the quadcopter thesis also used. Its transitions are checked against Gymnasium's in
//! `tests/cartpole_gymnasium.rs` (fixture made by `tests/fixtures/make_cartpole_fixture.py`).
//!
//! * Actions: `Discrete(2)`: 0 pushes the cart left, 1 right, with `force_mag`.
//! * Observation (4):
//!
//!   | index | meaning | bounds |
//!   |---|---|---|
//!   | 0 | cart position x | [-4.8, 4.8] |
//!   | 1 | cart velocity | unbounded (stated as [-inf, inf]) |
//!   | 2 | pole angle theta (rad) | [-0.419, 0.419] |
//!   | 3 | pole angular velocity | unbounded |
//!
//! * Reward: 1 every step, the terminating step included.
//! * Start: every state component uniform in `[-0.05, 0.05]`.
//! * Terminated: `|x| > 2.4` or `|theta| > 12 deg`. Truncated: 500 steps.
//! * Differences: Gymnasium computes in f64 and stores f32 observations; this env computes in
//!   f32 (agreement within 1e-5 relative, checked). Pixels: cart 255, pole 192, track 64.

use super::{ActionSpace, Env, StepOut};
use crate::error::{Error, Result};
use crate::math;
use crate::render::{Scene, View};
use crate::rng::Rng;
use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CartPoleParams {
    /// Gravity (m/s^2).
    pub gravity: f32,
    pub masscart: f32,
    pub masspole: f32,
    /// Half the pole's length (m).
    pub length: f32,
    pub force_mag: f32,
    /// Seconds between state updates.
    pub tau: f32,
    /// Termination angle in radians (12 degrees).
    pub theta_threshold_radians: f32,
    pub x_threshold: f32,
    /// Half-width of the uniform reset distribution.
    pub reset_bound: f32,
    pub max_episode_steps: u32,
}

impl Default for CartPoleParams {
    fn default() -> Self {
        Self {
            gravity: 9.8,
            masscart: 1.0,
            masspole: 0.1,
            length: 0.5,
            force_mag: 10.0,
            tau: 0.02,
            theta_threshold_radians: 12.0 * 2.0 * std::f32::consts::PI / 360.0,
            x_threshold: 2.4,
            reset_bound: 0.05,
            max_episode_steps: 500,
        }
    }
}

/// GPU mirror: `shaders/envs/cartpole.wgsl` `State`, 16 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CartPoleState {
    pub x: f32,
    pub x_dot: f32,
    pub theta: f32,
    pub theta_dot: f32,
}
const _: () = assert!(std::mem::size_of::<CartPoleState>() == 16);

pub struct CartPole;

impl Env for CartPole {
    const NAME: &'static str = "cartpole";
    const WGSL: &'static [&'static str] = &[crate::shaders::CARTPOLE];
    type Params = CartPoleParams;
    type State = CartPoleState;
    const LANE_STEP: bool = true;

    fn validate(p: &CartPoleParams) -> Result<()> {
        super::check_positive(&[
            ("gravity", p.gravity),
            ("masscart", p.masscart),
            ("masspole", p.masspole),
            ("length", p.length),
            ("tau", p.tau),
            ("theta_threshold_radians", p.theta_threshold_radians),
            ("x_threshold", p.x_threshold),
        ])?;
        if !(p.reset_bound.is_finite() && p.reset_bound >= 0.0) {
            return Err(Error::invalid("reset_bound", format!("{}; expected >= 0", p.reset_bound)));
        }
        if !p.force_mag.is_finite() {
            return Err(Error::invalid("force_mag", "expected a finite value"));
        }
        super::check_steps(p.max_episode_steps)
    }

    fn max_episode_steps(p: &CartPoleParams) -> u32 {
        p.max_episode_steps
    }

    fn action_space(_: &CartPoleParams) -> ActionSpace {
        ActionSpace::Discrete(2)
    }

    fn obs_bounds(p: &CartPoleParams) -> (Vec<f32>, Vec<f32>) {
        let (x, t) = (2.0 * p.x_threshold, 2.0 * p.theta_threshold_radians);
        (vec![-x, f32::NEG_INFINITY, -t, f32::NEG_INFINITY], vec![x, f32::INFINITY, t, f32::INFINITY])
    }

    fn reset(rng: &mut Rng, p: &CartPoleParams) -> CartPoleState {
        let b = p.reset_bound;
        CartPoleState {
            x: rng.range(-b, b),
            x_dot: rng.range(-b, b),
            theta: rng.range(-b, b),
            theta_dot: rng.range(-b, b),
        }
    }

    #[inline(always)]
    fn step(s: &mut CartPoleState, action: &[f32], _rng: &mut Rng, p: &CartPoleParams) -> StepOut {
        // Gymnasium's CartPoleEnv.step, Euler integration, line for line.
        let force = if action[0] >= 0.5 { p.force_mag } else { -p.force_mag };
        // Divisions by the constant total mass become products with its reciprocal (within
        // an ulp of Gymnasium's; the fixture test holds us to 1e-5 relative).
        let inv_total_mass = 1.0 / (p.masspole + p.masscart);
        let polemass_length = p.masspole * p.length;
        let (sintheta, costheta) = math::sin_cos(s.theta);
        let temp = (force + polemass_length * s.theta_dot * s.theta_dot * sintheta) * inv_total_mass;
        let thetaacc = (p.gravity * sintheta - costheta * temp)
            / (p.length * (4.0 / 3.0 - p.masspole * costheta * costheta * inv_total_mass));
        let xacc = temp - polemass_length * thetaacc * costheta * inv_total_mass;
        s.x += p.tau * s.x_dot;
        s.x_dot += p.tau * xacc;
        s.theta += p.tau * s.theta_dot;
        s.theta_dot += p.tau * thetaacc;
        let terminated = s.x < -p.x_threshold
            || s.x > p.x_threshold
            || s.theta < -p.theta_threshold_radians
            || s.theta > p.theta_threshold_radians;
        StepOut { reward: 1.0, terminated }
    }

    #[inline(always)]
    fn observe(s: &CartPoleState, _: &CartPoleParams, out: &mut [f32]) {
        out[..4].copy_from_slice(&[s.x, s.x_dot, s.theta, s.theta_dot]);
    }

    fn draw(s: &CartPoleState, p: &CartPoleParams) -> Scene {
        // World window: x in [-2.4 * 1.25, 2.4 * 1.25], y up in [-1, 2].
        let half = p.x_threshold * 1.25;
        let mut sc = Scene::new(View::y_up(-half, half, -1.0, 2.0));
        sc.rect(-half, -0.05, half, 0.0, 64);
        sc.rect(s.x - 0.25, 0.0, s.x + 0.25, 0.15, 255);
        let (sin, cos) = math::sin_cos(s.theta);
        let pole = 2.0 * p.length;
        // Pole: a box from the cart top along the angle (theta = 0 is upright, + leans right).
        sc.rotated_box(s.x + 0.5 * pole * sin, 0.15 + 0.5 * pole * cos, 0.04, 0.5 * pole, cos, -sin, 192);
        sc
    }
}
