//! `quadcopter`: hover at a target height (1-D, the thesis's model) or point (planar).
//!
//! Source: a master's thesis on hovering a quadcopter with REINFORCE, A2C and PPO (its model
//! and reward; `docs/ENVS.md`); planar mode is its stated future work.
//!
//! **1-D mode** (`mode = "one_d"`, default): height `y` (up) and velocity `v`, Euler step
//! `v' = v + (a - g) dt`, `y' = y + v' dt`, dt = 0.1, g = 9.8.
//! * Actions: `Discrete(2)`: 0 no thrust (a = 0), 1 thrust (a = 30); with `num_actions = 3`,
//!   2 is a = -10.
//! * Observation (2): `(y - 300) / 300` in [-1, 1.1], `v / 50` in [-3, 3].
//! * Reward: `-|y' - 300| / 100` (thesis eq. 1, rewards 7/10).
//! * Start: `y` uniform in `[300 - start_spread, 300 + start_spread]` (default spread 100;
//!   the `source` preset is the thesis's fixed start, spread 0), `v = 0`.
//! * Terminated: `y' > 590` or `y' < 100` (reward `+ crash_penalty`, default 0). Truncated: 500 steps.
//!
//! **Planar mode** (`mode = "planar"`): a 2-D quadrotor with two rotors `arm` from its
//! centre; state x, y (up), theta (rad, + = counter-clockwise), vx, vy, omega.
//! * Actions: `Box(0, max_rotor_thrust, (2,))`: left and right rotor thrust (accelerations).
//!   `ax = -(T1 + T2) sin(theta)`, `ay = (T1 + T2) cos(theta) - g`,
//!   `alpha = arm (T2 - T1) / inertia`, semi-implicit Euler with dt.
//! * Observation (6): `(x - tx) / 300`, `(y - ty) / 300` in [-1.2, 1.2], `theta / pi` in
//!   [-1, 1], `vx / 50`, `vy / 50` in [-3, 3], `omega / 10` in [-1, 1].
//! * Reward: `-dist / 100 - tilt_cost |theta| - spin_cost |omega|`.
//! * Start: x and y each uniform within `start_spread` of the target, at rest, level.
//! * Terminated: leaving `[x_min, x_max] x [y_min, y_max]` or `|theta| > max_tilt` (90 deg).
//!
//! Pixels (world 600 x 600, y up, shown from y = 50): the quadcopter 255 (a bar with two
//! rotor blocks, tilted in planar mode), the target 128 (a line at the target height in
//! 1-D mode, a disc at the target point in planar mode).

use super::{ActionSpace, Env, StepOut};
use crate::error::{Error, Result};
use crate::math;
use crate::render::{Scene, View};
use crate::rng::Rng;
use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum QuadMode {
    #[default]
    OneD,
    Planar,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuadcopterParams {
    /// "one_d" (the thesis's model) or "planar".
    pub mode: QuadMode,
    pub dt: f32,
    pub gravity: f32,
    /// 1-D: acceleration of action 1.
    pub thrust: f32,
    /// 1-D: acceleration of action 2 (only with num_actions = 3).
    pub reverse_thrust: f32,
    /// 1-D: 2 (the thesis's best) or 3.
    pub num_actions: u32,
    pub target_x: f32,
    pub target_y: f32,
    /// Start position: uniform within this distance of the target (per axis).
    pub start_spread: f32,
    pub x_min: f32,
    pub x_max: f32,
    pub y_min: f32,
    pub y_max: f32,
    /// Planar: maximum thrust (acceleration) of each rotor.
    pub max_rotor_thrust: f32,
    /// Planar: rotor distance from the centre.
    pub arm: f32,
    /// Planar: moment of inertia over mass.
    pub inertia: f32,
    /// Planar: reward cost per radian of tilt.
    pub tilt_cost: f32,
    /// Planar: reward cost per rad/s of spin.
    pub spin_cost: f32,
    /// Planar: tilting past this (radians) terminates.
    pub max_tilt: f32,
    /// Added to the reward of a terminating step (0 = the thesis's reward). Every step's
    /// reward is negative, so without a penalty ending early can look better than a poor
    /// hover: a learner may be trained with one and evaluated with 0.
    pub crash_penalty: f32,
    pub max_episode_steps: u32,
}

impl Default for QuadcopterParams {
    fn default() -> Self {
        Self {
            mode: QuadMode::OneD,
            dt: 0.1,
            gravity: 9.8,
            thrust: 30.0,
            reverse_thrust: -10.0,
            num_actions: 2,
            target_x: 300.0,
            target_y: 300.0,
            start_spread: 100.0,
            x_min: 0.0,
            x_max: 600.0,
            y_min: 100.0,
            y_max: 590.0,
            max_rotor_thrust: 15.0,
            arm: 0.5,
            inertia: 2.5,
            tilt_cost: 0.1,
            spin_cost: 0.01,
            max_tilt: std::f32::consts::FRAC_PI_2,
            crash_penalty: 0.0,
            max_episode_steps: 500,
        }
    }
}

/// GPU mirror: `shaders/envs/quadcopter.wgsl` `State`, 24 bytes. In 1-D mode only `y` and
/// `vy` change.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuadcopterState {
    pub x: f32,
    pub y: f32,
    pub theta: f32,
    pub vx: f32,
    pub vy: f32,
    pub omega: f32,
}
const _: () = assert!(std::mem::size_of::<QuadcopterState>() == 24);

pub struct Quadcopter;

impl Env for Quadcopter {
    const NAME: &'static str = "quadcopter";
    const WGSL: &'static [&'static str] = &[crate::shaders::QUADCOPTER];
    type Params = QuadcopterParams;
    type State = QuadcopterState;
    const LANE_STEP: bool = true;

    fn preset(name: &str) -> Option<QuadcopterParams> {
        match name {
            "default" => Some(QuadcopterParams::default()),
            "source" => Some(QuadcopterParams { start_spread: 0.0, ..QuadcopterParams::default() }),
            _ => None,
        }
    }

    fn validate(p: &QuadcopterParams) -> Result<()> {
        super::check_positive(&[
            ("dt", p.dt),
            ("max_rotor_thrust", p.max_rotor_thrust),
            ("arm", p.arm),
            ("inertia", p.inertia),
            ("max_tilt", p.max_tilt),
        ])?;
        super::check_finite(&[
            ("gravity", p.gravity),
            ("thrust", p.thrust),
            ("reverse_thrust", p.reverse_thrust),
            ("tilt_cost", p.tilt_cost),
            ("crash_penalty", p.crash_penalty),
            ("spin_cost", p.spin_cost),
        ])?;
        if !(p.num_actions == 2 || p.num_actions == 3) {
            return Err(Error::invalid("num_actions", format!("{}; expected 2 or 3", p.num_actions)));
        }
        if !(p.y_min < p.target_y && p.target_y < p.y_max) {
            return Err(Error::invalid("target_y", format!("{}; expected y_min < target_y < y_max", p.target_y)));
        }
        if !(p.x_min < p.target_x && p.target_x < p.x_max) {
            return Err(Error::invalid("target_x", format!("{}; expected x_min < target_x < x_max", p.target_x)));
        }
        let room = (p.target_y - p.y_min).min(p.y_max - p.target_y);
        if !(p.start_spread >= 0.0 && p.start_spread < room) {
            return Err(Error::invalid(
                "start_spread",
                format!(
                    "{}; expected 0 <= spread < {room} (the distance from target_y to the nearest bound)",
                    p.start_spread
                ),
            ));
        }
        super::check_steps(p.max_episode_steps)
    }

    fn max_episode_steps(p: &QuadcopterParams) -> u32 {
        p.max_episode_steps
    }

    fn action_space(p: &QuadcopterParams) -> ActionSpace {
        match p.mode {
            QuadMode::OneD => ActionSpace::Discrete(p.num_actions),
            QuadMode::Planar => ActionSpace::Box { low: vec![0.0; 2], high: vec![p.max_rotor_thrust; 2] },
        }
    }

    fn obs_bounds(p: &QuadcopterParams) -> (Vec<f32>, Vec<f32>) {
        match p.mode {
            QuadMode::OneD => (vec![-1.0, -3.0], vec![1.1, 3.0]),
            QuadMode::Planar => (vec![-1.2, -1.2, -1.0, -3.0, -3.0, -1.0], vec![1.2, 1.2, 1.0, 3.0, 3.0, 1.0]),
        }
    }

    fn reset(rng: &mut Rng, p: &QuadcopterParams) -> QuadcopterState {
        let mut s = QuadcopterState::zeroed();
        s.y = p.target_y + p.start_spread * rng.range(-1.0, 1.0);
        s.x = match p.mode {
            QuadMode::OneD => p.target_x,
            QuadMode::Planar => p.target_x + p.start_spread * rng.range(-1.0, 1.0),
        };
        s
    }

    #[inline(always)]
    fn step(s: &mut QuadcopterState, action: &[f32], _rng: &mut Rng, p: &QuadcopterParams) -> StepOut {
        match p.mode {
            QuadMode::OneD => {
                // Selects on the (checked, whole) action as a float: a `match` on it as an
                // integer becomes a switch, which keeps the lane step's loop scalar.
                let a = if action[0] == 0.0 {
                    0.0
                } else if action[0] == 1.0 {
                    p.thrust
                } else {
                    p.reverse_thrust
                };
                s.vy += (a - p.gravity) * p.dt;
                s.y += s.vy * p.dt;
                let terminated = s.y > p.y_max || s.y < p.y_min;
                let reward = -(s.y - p.target_y).abs() / 100.0 + if terminated { p.crash_penalty } else { 0.0 };
                StepOut { reward, terminated }
            }
            QuadMode::Planar => {
                let (t1, t2) = (action[0], action[1]);
                let (sin, cos) = math::sin_cos(s.theta);
                s.vx += -(t1 + t2) * sin * p.dt;
                s.vy += ((t1 + t2) * cos - p.gravity) * p.dt;
                s.omega += p.arm * (t2 - t1) / p.inertia * p.dt;
                s.x += s.vx * p.dt;
                s.y += s.vy * p.dt;
                s.theta += s.omega * p.dt;
                let dist = math::length(s.x - p.target_x, s.y - p.target_y);
                let out = s.x < p.x_min || s.x > p.x_max || s.y < p.y_min || s.y > p.y_max;
                let terminated = out || s.theta.abs() > p.max_tilt;
                let reward = -dist / 100.0 - p.tilt_cost * s.theta.abs() - p.spin_cost * s.omega.abs()
                    + if terminated { p.crash_penalty } else { 0.0 };
                StepOut { reward, terminated }
            }
        }
    }

    #[inline(always)]
    fn observe(s: &QuadcopterState, p: &QuadcopterParams, out: &mut [f32]) {
        match p.mode {
            QuadMode::OneD => {
                out[0] = (s.y - p.target_y) / 300.0;
                out[1] = s.vy / 50.0;
            }
            QuadMode::Planar => {
                out[0] = (s.x - p.target_x) / 300.0;
                out[1] = (s.y - p.target_y) / 300.0;
                out[2] = s.theta / std::f32::consts::PI;
                out[3] = s.vx / 50.0;
                out[4] = s.vy / 50.0;
                out[5] = s.omega / 10.0;
            }
        }
    }

    fn draw(s: &QuadcopterState, p: &QuadcopterParams) -> Scene {
        let mut sc = Scene::new(View::y_up(0.0, 600.0, 50.0, 650.0));
        match p.mode {
            // One pixel row (600 / 64 world units) centred on the target height.
            QuadMode::OneD => sc.rect(0.0, p.target_y - 4.6875, 600.0, p.target_y + 4.6875, 128),
            QuadMode::Planar => sc.disc(p.target_x, p.target_y, 10.0, 128),
        }
        let (sin, cos) = math::sin_cos(s.theta);
        let at = |u: f32, v: f32| (s.x + u * cos - v * sin, s.y + u * sin + v * cos);
        // The bar, then a rotor block above each end.
        sc.rotated_box(s.x, s.y, 40.0, 6.0, cos, sin, 255);
        for side in [-34.0, 34.0] {
            let (cx, cy) = at(side, 12.0);
            sc.rotated_box(cx, cy, 10.0, 6.0, cos, sin, 255);
        }
        sc
    }
}
