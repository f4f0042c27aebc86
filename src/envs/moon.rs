//! `moon` (and `pixel_lander`): a rocket chases the moon; each touch moves the moon.
//!
//! Source: the second rocket game of the blog series in `docs/ENVS.md` (chase the moon),
//! trained there with NEAT, PPO and SAC; `pixel_lander` is the same env observed through
//! `pixels`, the series' 64x64 "Pixel Lander".
//!
//! * World 800 x 600, y down. The nose points along `(-sin a, -cos a)`: angle 0 is up,
//!   positive angles turn left (counter-clockwise on screen).
//! * Actions: `Box(-1, 1, (3,))` (default) — `a0` right rotation (> 0.5 strong, > 0.1 weak),
//!   `a1` left rotation (same levels), `a2` thrust (above 0.7 strong 1.0, above 0.3
//!   medium 0.6, above 0 weak 0.3); or `action_mode = "discrete"`: `Discrete(12)`, index = rotation * 4 +
//!   thrust with rotation 0 none / 1 left / 2 right and thrust 0 none / 1 weak / 2 medium /
//!   3 strong (strong rotation).
//! * Observation (8):
//!
//!   | index | meaning | bounds |
//!   |---|---|---|
//!   | 0 | (moon.x - x) / W | [-1, 1] |
//!   | 1 | (moon.y - y) / H | [-1, 1] |
//!   | 2 | wrap180(angle - angle_to_moon) / 180 | [-1, 1] |
//!   | 3, 4 | vx / max_speed, vy / max_speed | [-1, 1] |
//!   | 5 | angular velocity / rotation_speed | [-1, 1] |
//!   | 6 | min(x, W - x) / W | [0, 0.5] |
//!   | 7 | min(y, H - y) / H | [0, 0.5] |
//!
//! * Reward (times `reward_scale`): `5 (d_prev - d)`, plus `10 (d_prev - d)` more when the
//!   distance grew; alignment `(90 - |err|) / 9`; -5 for thrusting with `|err| > 90`; -0.1 time
//!   penalty; path efficiency `-0.01 (steps since spawn - spawn distance / max_speed)`
//!   clamped to [-1, 0]; a touch gives `1000 + max(0, 2000 - 2 steps since spawn)`.
//!   `shaped = false` keeps only the touch reward and the time penalty.
//! * Start: rocket uniform in the world (away from the edges by `spawn_margin`), at rest,
//!   pointing up; moon uniform, at least `min_spawn_dist` from the rocket (up to 8 draws).
//! * Terminated: speed < 0.1 for more than 300 consecutive steps (-100, shaped only).
//!   Truncated: 2000 steps. Metric: `hits` (moon touches per episode).
//! * Differences from the source: our reading of its alignment formula (`docs/ENVS.md`); rewards scaled
//!   by 0.01 (`source` preset: 1.0). Pixels: background 0, moon 128, rocket 255 (a triangle
//!   `rocket_draw_length` long, larger than its collision radius so that its heading shows).

use super::rocket::{draw_rocket, heading_to, nose};
use super::{ActionMode, ActionSpace, Env, StepOut, wrap180};
use crate::error::{Error, Result};
use crate::math;
use crate::render::{Scene, View};
use crate::rng::Rng;
use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoonParams {
    pub width: f32,
    pub height: f32,
    /// Added to vy every step.
    pub gravity: f32,
    /// Velocity added along the nose per step at full thrust.
    pub thrust: f32,
    /// Degrees per step at full rotation.
    pub rotation_speed: f32,
    pub max_speed: f32,
    pub rocket_radius: f32,
    pub moon_radius: f32,
    /// Multiplies every reward term.
    pub reward_scale: f32,
    /// false: only the touch reward and the time penalty.
    pub shaped: bool,
    /// "continuous" (Box(-1, 1, (3,))) or "discrete" (Discrete(12)).
    pub action_mode: ActionMode,
    /// Below this speed a step counts as stationary.
    pub slow_speed: f32,
    /// More stationary steps than this in a row terminate the episode.
    pub slow_steps_limit: u32,
    /// A new moon is drawn at least this far from the rocket (up to 8 tries).
    pub min_spawn_dist: f32,
    /// Spawn points keep this distance from the edges.
    pub spawn_margin: f32,
    /// Length of the rocket's triangle in pixel observations (world units).
    pub rocket_draw_length: f32,
    pub max_episode_steps: u32,
}

impl Default for MoonParams {
    fn default() -> Self {
        Self {
            width: 800.0,
            height: 600.0,
            gravity: 0.05,
            thrust: 0.5,
            rotation_speed: 3.0,
            max_speed: 3.0,
            rocket_radius: 10.0,
            moon_radius: 20.0,
            reward_scale: 0.01,
            shaped: true,
            action_mode: ActionMode::Continuous,
            slow_speed: 0.1,
            slow_steps_limit: 300,
            min_spawn_dist: 150.0,
            spawn_margin: 40.0,
            rocket_draw_length: 80.0,
            max_episode_steps: 2000,
        }
    }
}

/// GPU mirror: `shaders/envs/moon.wgsl` `State`, 48 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoonState {
    pub x: f32,
    pub y: f32,
    pub vx: f32,
    pub vy: f32,
    /// Degrees in [-180, 180).
    pub angle: f32,
    /// Degrees turned in the last step.
    pub ang_vel: f32,
    pub moon_x: f32,
    pub moon_y: f32,
    /// Straight-line distance when the current moon spawned.
    pub spawn_dist: f32,
    pub steps_since_spawn: u32,
    pub slow_steps: u32,
    pub hits: u32,
}
const _: () = assert!(std::mem::size_of::<MoonState>() == 48);

pub struct Moon;

fn spawn_moon(s: &mut MoonState, rng: &mut Rng, p: &MoonParams) {
    let m = p.spawn_margin;
    for _ in 0..8 {
        s.moon_x = rng.range(m, p.width - m);
        s.moon_y = rng.range(m, p.height - m);
        if math::length(s.moon_x - s.x, s.moon_y - s.y) >= p.min_spawn_dist {
            break;
        }
    }
    s.spawn_dist = math::length(s.moon_x - s.x, s.moon_y - s.y);
    s.steps_since_spawn = 0;
}

/// The level of the highest step `(threshold, level)` that `a` is above (ascending
/// thresholds), 0 below them all or for NaN.
#[inline(always)]
fn staircase<const N: usize>(a: f32, steps: [(f32, f32); N]) -> f32 {
    let mut v = 0.0;
    for (threshold, level) in steps {
        if a > threshold {
            v = level;
        }
    }
    v
}

/// (right rotation, left rotation, thrust) levels of an action.
///
/// Selects on comparisons, not lookups in a table of levels: no branch on a (random) action
/// value, and nothing for the lane step to gather (a vector load from a table at per-lane
/// indices is a gather, which LLVM emits for AVX-512 and not for AVX2, where such a loop
/// stayed scalar). The discrete thrust index is compared as a float for the same reason: a
/// chain of integer equalities becomes a switch, which the vectoriser does not take either.
#[inline(always)]
fn controls(action: &[f32], mode: ActionMode) -> (f32, f32, f32) {
    let rotation = |a: f32| staircase(a, [(0.1, 0.5), (0.5, 1.0)]);
    match mode {
        ActionMode::Discrete => {
            let i = action[0] as u32;
            let (rot, thr) = (i / 4, i % 4);
            let right = if rot == 2 { 1.0 } else { 0.0 };
            let left = if rot == 1 { 1.0 } else { 0.0 };
            (right, left, staircase(thr as f32, [(0.5, 0.3), (1.5, 0.6), (2.5, 1.0)]))
        }
        ActionMode::Continuous => {
            (rotation(action[0]), rotation(action[1]), staircase(action[2], [(0.0, 0.3), (0.3, 0.6), (0.7, 1.0)]))
        }
    }
}

/// A hit: count it and put the moon somewhere new.
fn score_hit(s: &mut MoonState, rng: &mut Rng, p: &MoonParams) {
    s.hits += 1;
    spawn_moon(s, rng, p);
}

impl Env for Moon {
    const NAME: &'static str = "moon";
    const WGSL: &'static [&'static str] = &[crate::shaders::ROCKET, crate::shaders::MOON];
    type Params = MoonParams;
    type State = MoonState;
    const LANE_STEP: bool = true;

    fn preset(name: &str) -> Option<MoonParams> {
        match name {
            "default" => Some(MoonParams::default()),
            "source" => Some(MoonParams { reward_scale: 1.0, ..MoonParams::default() }),
            _ => None,
        }
    }

    fn validate(p: &MoonParams) -> Result<()> {
        super::check_positive(&[
            ("width", p.width),
            ("height", p.height),
            ("rotation_speed", p.rotation_speed),
            ("max_speed", p.max_speed),
            ("rocket_radius", p.rocket_radius),
            ("moon_radius", p.moon_radius),
            ("rocket_draw_length", p.rocket_draw_length),
        ])?;
        super::check_finite(&[
            ("gravity", p.gravity),
            ("thrust", p.thrust),
            ("reward_scale", p.reward_scale),
            ("slow_speed", p.slow_speed),
            ("min_spawn_dist", p.min_spawn_dist),
        ])?;
        if !(p.spawn_margin >= 0.0 && 2.0 * p.spawn_margin < p.width.min(p.height)) {
            return Err(Error::invalid(
                "spawn_margin",
                format!("{}; expected 0 <= margin < min(width, height) / 2", p.spawn_margin),
            ));
        }
        super::check_steps(p.max_episode_steps)
    }

    fn max_episode_steps(p: &MoonParams) -> u32 {
        p.max_episode_steps
    }

    fn action_space(p: &MoonParams) -> ActionSpace {
        match p.action_mode {
            ActionMode::Continuous => ActionSpace::Box { low: vec![-1.0; 3], high: vec![1.0; 3] },
            ActionMode::Discrete => ActionSpace::Discrete(12),
        }
    }

    fn obs_bounds(_: &MoonParams) -> (Vec<f32>, Vec<f32>) {
        (vec![-1.0, -1.0, -1.0, -1.0, -1.0, -1.0, 0.0, 0.0], vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.5])
    }

    fn reset(rng: &mut Rng, p: &MoonParams) -> MoonState {
        let m = p.spawn_margin;
        let mut s = MoonState::zeroed();
        s.x = rng.range(m, p.width - m);
        s.y = rng.range(m, p.height - m);
        spawn_moon(&mut s, rng, p);
        s
    }

    #[inline(always)]
    fn step(s: &mut MoonState, action: &[f32], rng: &mut Rng, p: &MoonParams) -> StepOut {
        let (out, hit) = Self::advance(s, action, rng, p);
        if hit {
            score_hit(s, rng, p);
        }
        out
    }

    /// The step up to a moon hit; the hit's respawn (the only draws) is [`score_hit`].
    #[inline(always)]
    fn advance(s: &mut MoonState, action: &[f32], _rng: &mut Rng, p: &MoonParams) -> (StepOut, bool) {
        let (right, left, thrust) = controls(action, p.action_mode);
        s.steps_since_spawn += 1;
        let d_prev = math::length(s.moon_x - s.x, s.moon_y - s.y);

        s.ang_vel = p.rotation_speed * (left - right);
        s.angle = wrap180(s.angle + s.ang_vel);
        let (nx, ny) = nose(s.angle);
        s.vx += nx * p.thrust * thrust;
        s.vy += ny * p.thrust * thrust + p.gravity;
        // Clamp the speed: k = 1 below max_speed (and at rest, where max / 0 = inf).
        let k = (p.max_speed / math::length(s.vx, s.vy)).min(1.0);
        s.vx *= k;
        s.vy *= k;
        s.x += s.vx;
        s.y += s.vy;
        // Edges bounce: the velocity component into the wall is inverted, the position clamped.
        let r = p.rocket_radius;
        if s.x < r {
            s.x = r;
            s.vx = s.vx.abs();
        } else if s.x > p.width - r {
            s.x = p.width - r;
            s.vx = -s.vx.abs();
        }
        if s.y < r {
            s.y = r;
            s.vy = s.vy.abs();
        } else if s.y > p.height - r {
            s.y = p.height - r;
            s.vy = -s.vy.abs();
        }

        let d = math::length(s.moon_x - s.x, s.moon_y - s.y);
        let err = wrap180(s.angle - heading_to(s.x, s.y, s.moon_x, s.moon_y)).abs();
        let mut reward = -0.1;
        if p.shaped {
            // 5x the approach, 15x in all when the distance grew.
            reward += 5.0 * (d_prev - d) + 10.0 * (d_prev - d).min(0.0);
            reward += (90.0 - err) * (1.0 / 9.0);
            reward -= 5.0 * (thrust > 0.0 && err > 90.0) as u32 as f32;
            let lag = s.steps_since_spawn as f32 - s.spawn_dist * (1.0 / p.max_speed);
            reward += (-0.01 * lag).clamp(-1.0, 0.0);
        }
        let hit = d < p.rocket_radius + p.moon_radius;
        if hit {
            reward += 1000.0 + (2000.0 - 2.0 * s.steps_since_spawn as f32).max(0.0);
        }
        let moving = math::length(s.vx, s.vy) >= p.slow_speed;
        s.slow_steps = if moving { 0 } else { s.slow_steps + 1 };
        let terminated = s.slow_steps > p.slow_steps_limit;
        if terminated && p.shaped {
            reward -= 100.0;
        }
        (StepOut { reward: reward * p.reward_scale, terminated }, hit)
    }

    #[inline(always)]
    fn observe(s: &MoonState, p: &MoonParams, out: &mut [f32]) {
        let err = wrap180(s.angle - heading_to(s.x, s.y, s.moon_x, s.moon_y));
        // Products with reciprocals: one division per constant, not per component.
        let (iw, ih, iv) = (1.0 / p.width, 1.0 / p.height, 1.0 / p.max_speed);
        out[0] = (s.moon_x - s.x) * iw;
        out[1] = (s.moon_y - s.y) * ih;
        out[2] = err * (1.0 / 180.0);
        out[3] = s.vx * iv;
        out[4] = s.vy * iv;
        out[5] = s.ang_vel / p.rotation_speed;
        out[6] = s.x.min(p.width - s.x) * iw;
        out[7] = s.y.min(p.height - s.y) * ih;
    }

    fn draw(s: &MoonState, p: &MoonParams) -> Scene {
        let mut sc = Scene::new(View::screen(p.width, p.height));
        sc.disc(s.moon_x, s.moon_y, p.moon_radius, 128);
        draw_rocket(&mut sc, s.x, s.y, s.angle, p.rocket_draw_length, 255);
        sc
    }

    fn metric_name() -> Option<&'static str> {
        Some("hits")
    }

    fn metric(s: &MoonState) -> f32 {
        s.hits as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `controls` gives the levels of the action table: in continuous mode, how many of a
    /// component's thresholds it exceeds indexes its levels (rotation 0.1 / 0.5 -> 0, 0.5, 1;
    /// thrust 0 / 0.3 / 0.7 -> 0, 0.3, 0.6, 1), on and around every threshold, at +-0 and NaN;
    /// in discrete mode, index = rotation * 4 + thrust.
    #[test]
    fn controls_follow_the_level_tables() {
        const THRUST: [f32; 4] = [0.0, 0.3, 0.6, 1.0];
        const LEVEL: [f32; 3] = [0.0, 0.5, 1.0];
        let count = |a: f32, t: &[f32]| t.iter().filter(|&&x| a > x).count();
        let mut values = vec![-1.0, -0.0, 0.0, 1.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
        for t in [0.0f32, 0.1, 0.3, 0.5, 0.7] {
            values.extend([t, t.next_down(), t.next_up()]);
        }
        for &a in &values {
            for &b in &values {
                let (r, l, th) = controls(&[a, b, a], ActionMode::Continuous);
                let want =
                    (LEVEL[count(a, &[0.1, 0.5])], LEVEL[count(b, &[0.1, 0.5])], THRUST[count(a, &[0.0, 0.3, 0.7])]);
                assert_eq!(
                    (r.to_bits(), l.to_bits(), th.to_bits()),
                    (want.0.to_bits(), want.1.to_bits(), want.2.to_bits()),
                    "{a} {b}"
                );
            }
        }
        for i in 0..12u32 {
            let (r, l, th) = controls(&[i as f32], ActionMode::Discrete);
            let (rot, thr) = (i / 4, i % 4);
            assert_eq!(
                (r, l, th.to_bits()),
                ((rot == 2) as u32 as f32, (rot == 1) as u32 as f32, THRUST[thr as usize].to_bits()),
                "{i}"
            );
        }
    }
}
