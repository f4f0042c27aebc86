//! `lander`: land the rocket on a platform; each landing respawns the rocket.
//!
//! Source: the first rocket game of the blog series in `docs/ENVS.md` (land on a platform).
//! The Box2D-free counterpart of LunarLander.
//!
//! * World 800 x 600, y down, the nose convention of [`super::rocket`] (0 = up, + = left).
//! * Actions: `Discrete(8)` (default), three switches as bits — 1 rotate_left, 2
//!   rotate_right, 4 thrust; or `action_mode = "continuous"`: `Box(-1, 1, (3,))`, switch `i`
//!   on when its value is > 0 (order: rotate_left, rotate_right, thrust).
//! * Observation (7):
//!
//!   | index | meaning | bounds |
//!   |---|---|---|
//!   | 0, 1 | x / W, y / H | [-0.05, 1.05] (beyond [0, 1] only on the crash step) |
//!   | 2, 3 | vx / max_speed, vy / max_speed | [-1, 1] |
//!   | 4 | angle / 360 | [-0.5, 0.5] |
//!   | 5, 6 | (platform centre - position) / (W, H) | [-1.05, 1.05] |
//!
//! * Reward (times `reward_scale`, default 1): `d_prev - d` to the platform centre; a
//!   landing (touching the platform with `|angle| < 15` and speed < 1.5) +1000 and the rocket
//!   respawns; a crash -100: leaving the screen, touching the platform too fast or too
//!   tilted, speed < 0.9 or `|vx| < 0.05` for more than 300 steps in a row.
//! * Start: platform `100 x 10` at a uniform x, top at `platform_y`; the rocket at rest,
//!   pointing up, placed by `spawn`: `left` (fixed, x = 100, y = 150), `random_x` (uniform x,
//!   y = 100) or `anywhere` (uniform x, y uniform in [50, platform_y - 100], so never on
//!   the platform).
//! * Terminated: a crash. Truncated: 1000 steps. Metric: `landings`.
//! * `source` preset: any touch lands (`max_landing_angle = 360`, `max_landing_speed = 10`).
//!   Pixels: background 0, platform 128, rocket 255 (triangle).

use super::rocket::{draw_rocket, nose};
use super::{ActionMode, ActionSpace, Env, StepOut, wrap180};
use crate::error::{Error, Result};
use crate::math;
use crate::render::{Scene, View};
use crate::rng::Rng;
use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};

/// Where the rocket (re)spawns: the source's curriculum.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SpawnMode {
    Left,
    #[default]
    RandomX,
    Anywhere,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LanderParams {
    pub width: f32,
    pub height: f32,
    pub gravity: f32,
    pub thrust: f32,
    /// Degrees per step.
    pub rotation_speed: f32,
    pub max_speed: f32,
    pub rocket_radius: f32,
    pub platform_width: f32,
    pub platform_height: f32,
    /// y of the platform's top edge.
    pub platform_y: f32,
    /// A touch lands when |angle| is below this (degrees) ...
    pub max_landing_angle: f32,
    /// ... and the speed below this.
    pub max_landing_speed: f32,
    /// Below this speed a step counts as slow.
    pub slow_speed: f32,
    /// Below this |vx| a step counts as not moving sideways.
    pub still_vx: f32,
    /// More slow (or still) steps in a row than this crash the rocket.
    pub stall_steps_limit: u32,
    /// "left", "random_x" or "anywhere".
    pub spawn: SpawnMode,
    /// "discrete" (Discrete(8)) or "continuous" (Box(-1, 1, (3,))).
    pub action_mode: ActionMode,
    pub reward_scale: f32,
    /// Length of the rocket's triangle in pixel observations (world units).
    pub rocket_draw_length: f32,
    pub max_episode_steps: u32,
}

impl Default for LanderParams {
    fn default() -> Self {
        Self {
            width: 800.0,
            height: 600.0,
            gravity: 0.1,
            thrust: 0.2,
            rotation_speed: 3.0,
            max_speed: 5.0,
            rocket_radius: 10.0,
            platform_width: 100.0,
            platform_height: 10.0,
            platform_y: 540.0,
            max_landing_angle: 15.0,
            max_landing_speed: 1.5,
            slow_speed: 0.9,
            still_vx: 0.05,
            stall_steps_limit: 300,
            spawn: SpawnMode::RandomX,
            action_mode: ActionMode::Discrete,
            reward_scale: 1.0,
            rocket_draw_length: 80.0,
            max_episode_steps: 1000,
        }
    }
}

/// GPU mirror: `shaders/envs/lander.wgsl` `State`, 40 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LanderState {
    pub x: f32,
    pub y: f32,
    pub vx: f32,
    pub vy: f32,
    /// Degrees in [-180, 180).
    pub angle: f32,
    /// Left edge of the platform.
    pub platform_x: f32,
    pub slow_steps: u32,
    pub still_steps: u32,
    pub landings: u32,
    pub _pad: u32,
}
const _: () = assert!(std::mem::size_of::<LanderState>() == 40);

pub struct Lander;

fn spawn_rocket(s: &mut LanderState, rng: &mut Rng, p: &LanderParams) {
    let (x, y) = match p.spawn {
        SpawnMode::Left => (100.0, 150.0),
        SpawnMode::RandomX => (rng.range(50.0, p.width - 50.0), 100.0),
        SpawnMode::Anywhere => (rng.range(50.0, p.width - 50.0), rng.range(50.0, p.platform_y - 100.0)),
    };
    (s.x, s.y, s.vx, s.vy, s.angle) = (x, y, 0.0, 0.0, 0.0);
    s.slow_steps = 0;
    s.still_steps = 0;
}

/// (rotate_left, rotate_right, thrust) switches of an action.
#[inline(always)]
fn switches(action: &[f32], mode: ActionMode) -> (bool, bool, bool) {
    match mode {
        ActionMode::Discrete => {
            let i = action[0] as u32;
            (i & 1 != 0, i & 2 != 0, i & 4 != 0)
        }
        ActionMode::Continuous => (action[0] > 0.0, action[1] > 0.0, action[2] > 0.0),
    }
}

impl Lander {
    fn platform_centre(s: &LanderState, p: &LanderParams) -> (f32, f32) {
        (s.platform_x + 0.5 * p.platform_width, p.platform_y + 0.5 * p.platform_height)
    }
}

/// A landing: count it and start a new rocket.
fn score_landing(s: &mut LanderState, rng: &mut Rng, p: &LanderParams) {
    s.landings += 1;
    spawn_rocket(s, rng, p);
}

impl Env for Lander {
    const NAME: &'static str = "lander";
    const WGSL: &'static [&'static str] = &[crate::shaders::ROCKET, crate::shaders::LANDER];
    type Params = LanderParams;
    type State = LanderState;
    const LANE_STEP: bool = true;

    fn preset(name: &str) -> Option<LanderParams> {
        match name {
            "default" => Some(LanderParams::default()),
            "source" => {
                Some(LanderParams { max_landing_angle: 360.0, max_landing_speed: 10.0, ..LanderParams::default() })
            }
            _ => None,
        }
    }

    fn validate(p: &LanderParams) -> Result<()> {
        super::check_positive(&[
            ("width", p.width),
            ("height", p.height),
            ("rotation_speed", p.rotation_speed),
            ("max_speed", p.max_speed),
            ("rocket_radius", p.rocket_radius),
            ("platform_width", p.platform_width),
            ("platform_height", p.platform_height),
            ("rocket_draw_length", p.rocket_draw_length),
        ])?;
        super::check_finite(&[
            ("gravity", p.gravity),
            ("thrust", p.thrust),
            ("reward_scale", p.reward_scale),
            ("max_landing_angle", p.max_landing_angle),
            ("max_landing_speed", p.max_landing_speed),
            ("slow_speed", p.slow_speed),
            ("still_vx", p.still_vx),
        ])?;
        if p.width < 100.0 + p.platform_width {
            return Err(Error::invalid("platform_width", "expected at most width - 100"));
        }
        if !(p.platform_y > 150.0 && p.platform_y + p.platform_height <= p.height) {
            return Err(Error::invalid(
                "platform_y",
                format!("{}; expected 150 < platform_y <= height - platform_height", p.platform_y),
            ));
        }
        super::check_steps(p.max_episode_steps)
    }

    fn max_episode_steps(p: &LanderParams) -> u32 {
        p.max_episode_steps
    }

    fn action_space(p: &LanderParams) -> ActionSpace {
        match p.action_mode {
            ActionMode::Discrete => ActionSpace::Discrete(8),
            ActionMode::Continuous => ActionSpace::Box { low: vec![-1.0; 3], high: vec![1.0; 3] },
        }
    }

    fn obs_bounds(_: &LanderParams) -> (Vec<f32>, Vec<f32>) {
        (vec![-0.05, -0.05, -1.0, -1.0, -0.5, -1.05, -1.05], vec![1.05, 1.05, 1.0, 1.0, 0.5, 1.05, 1.05])
    }

    fn reset(rng: &mut Rng, p: &LanderParams) -> LanderState {
        let mut s = LanderState::zeroed();
        s.platform_x = rng.range(0.0, p.width - p.platform_width);
        spawn_rocket(&mut s, rng, p);
        s
    }

    #[inline(always)]
    fn step(s: &mut LanderState, action: &[f32], rng: &mut Rng, p: &LanderParams) -> StepOut {
        let (out, landed) = Self::advance(s, action, rng, p);
        if landed {
            score_landing(s, rng, p);
        }
        out
    }

    /// The step up to a landing; the landing's new rocket (the only draws) is [`score_landing`].
    #[inline(always)]
    fn advance(s: &mut LanderState, action: &[f32], _rng: &mut Rng, p: &LanderParams) -> (StepOut, bool) {
        let (left, right, thrust) = switches(action, p.action_mode);
        let (cx, cy) = Self::platform_centre(s, p);
        let d_prev = math::length(cx - s.x, cy - s.y);
        s.angle = wrap180(s.angle + p.rotation_speed * (left as u32 as f32 - right as u32 as f32));
        if thrust {
            let (nx, ny) = nose(s.angle);
            s.vx += nx * p.thrust;
            s.vy += ny * p.thrust;
        }
        s.vy += p.gravity;
        let mut speed = math::length(s.vx, s.vy);
        if speed > p.max_speed {
            let k = p.max_speed / speed;
            s.vx *= k;
            s.vy *= k;
            speed = p.max_speed;
        }
        s.x += s.vx;
        s.y += s.vy;
        let d = math::length(cx - s.x, cy - s.y);
        let mut reward = d_prev - d;

        // Circle-rectangle touch: nearest point of the platform to the rocket's centre.
        // WGSL's clamp (max, then min): `f32::clamp`'s bounds check would stop the lane step
        // from vectorising.
        let qx = s.x.max(s.platform_x).min(s.platform_x + p.platform_width);
        let qy = s.y.max(p.platform_y).min(p.platform_y + p.platform_height);
        let touch = (s.x - qx) * (s.x - qx) + (s.y - qy) * (s.y - qy) <= p.rocket_radius * p.rocket_radius;
        let off_screen = s.x < 0.0 || s.x > p.width || s.y < 0.0 || s.y > p.height;
        s.slow_steps = if speed < p.slow_speed { s.slow_steps + 1 } else { 0 };
        s.still_steps = if s.vx.abs() < p.still_vx { s.still_steps + 1 } else { 0 };
        let stalled = s.slow_steps > p.stall_steps_limit || s.still_steps > p.stall_steps_limit;

        let mut crash = off_screen || stalled;
        let mut landed = false;
        if touch && !crash {
            if s.angle.abs() < p.max_landing_angle && speed < p.max_landing_speed {
                reward += 1000.0;
                landed = true;
            } else {
                crash = true;
            }
        }
        if crash {
            reward -= 100.0;
        }
        (StepOut { reward: reward * p.reward_scale, terminated: crash }, landed)
    }

    fn observe(s: &LanderState, p: &LanderParams, out: &mut [f32]) {
        let (cx, cy) = Self::platform_centre(s, p);
        out[0] = s.x / p.width;
        out[1] = s.y / p.height;
        out[2] = s.vx / p.max_speed;
        out[3] = s.vy / p.max_speed;
        out[4] = s.angle / 360.0;
        out[5] = (cx - s.x) / p.width;
        out[6] = (cy - s.y) / p.height;
    }

    fn draw(s: &LanderState, p: &LanderParams) -> Scene {
        let mut sc = Scene::new(View::screen(p.width, p.height));
        let (x0, y0) = (s.platform_x, p.platform_y);
        sc.rect(x0, y0, x0 + p.platform_width, y0 + p.platform_height, 128);
        draw_rocket(&mut sc, s.x, s.y, s.angle, p.rocket_draw_length, 255);
        sc
    }

    fn metric_name() -> Option<&'static str> {
        Some("landings")
    }

    fn metric(s: &LanderState) -> f32 {
        s.landings as f32
    }
}
