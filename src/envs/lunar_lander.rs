//! `lunar_lander`: Gymnasium's LunarLander-v3 on the rigid-body layer ([`crate::physics`]).
//!
//! Source: Gymnasium `gymnasium/envs/box2d/lunar_lander.py` (Oleg Klimov), on Box2D 2.3.
//! Lengths in Box2D units (`SCALE` = 30 pixels each): the world is 20 x 13.33, the helipad
//! between x = 8 and 12 at y = 3.33.
//!
//! * Actions: `Discrete(4)` (nothing, left engine, main engine, right engine), or
//!   `action_mode = "continuous"`: `Box(-1, 1, (2,))`: main throttle (off at <= 0, 50-100 %
//!   above) and side engines (left below -0.5, right above 0.5, power |a| clipped to 0.5-1).
//! * Observation (8), Gymnasium's normalisation: x and y of the lander's origin relative to
//!   the pad, the velocities, the angle, the angular velocity, and each leg's ground contact.
//! * Reward: the change of Gymnasium's shaping (distance, speed, tilt, legs), minus 0.3 per
//!   step of full main engine and 0.03 of side engine; -100 on a crash (the body touches the
//!   ground) or leaving the screen (|x obs| >= 1), +100 when the lander falls asleep.
//! * Start: 11 terrain chunks from 12 uniform heights in [0, H/2] (the pad's five flattened),
//!   smoothed; the lander at the top centre with its legs, pushed by a uniform random force in
//!   [-1000, 1000]^2 for the first step; Gymnasium's reset steps once with no action.
//! * Terminated as above (and when a body's state stops being finite). Truncated: 1000 steps.
//!   Metric: `landings`, 1 when the episode ends asleep with both legs down between the flags.
//! * Differences: the engines' dispersion draws come from gpugym's RNG (`dispersion = 0`
//!   turns them off); pixels are 64x64 grays: sky 0, ground 128, flags 192, lander 255. The
//!   WGSL mirror runs Gymnasium's f64 arithmetic in f32 (docs/PHYSICS.md, "On the GPU").

use super::{ActionMode, ActionSpace, Env, StepOut};
use crate::error::{Error, Result};
use crate::physics::{self, Body, Contact, Edge, Joint, JointDef, Polygon, V2, World, v2};
use crate::render::{Scene, View};
use crate::rng::Rng;
use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

pub const FPS: f64 = 50.0;
pub const SCALE: f64 = 30.0;
const MAIN_ENGINE_POWER: f64 = 13.0;
const SIDE_ENGINE_POWER: f64 = 0.6;
const INITIAL_RANDOM: f32 = 1000.0;
const LANDER_POLY: [(f64, f64); 6] =
    [(-14.0, 17.0), (-17.0, 0.0), (-17.0, -10.0), (17.0, -10.0), (17.0, 0.0), (14.0, 17.0)];
const LEG_AWAY: f64 = 20.0;
const LEG_DOWN: f64 = 18.0;
const LEG_W: f64 = 2.0;
const LEG_H: f64 = 8.0;
const LEG_SPRING_TORQUE: f32 = 40.0;
const SIDE_ENGINE_HEIGHT: f64 = 14.0;
const SIDE_ENGINE_AWAY: f64 = 12.0;
const MAIN_ENGINE_Y_LOCATION: f64 = 4.0;
const VIEWPORT_W: f64 = 600.0;
const VIEWPORT_H: f64 = 400.0;
const W: f64 = VIEWPORT_W / SCALE;
const H: f64 = VIEWPORT_H / SCALE;
pub const CHUNKS: usize = 11;
/// The terrain's edges: the floor, then one per chunk gap.
pub const EDGES: usize = CHUNKS;
/// Contact slots per world: each body's fat AABB meets at most three edges at the speeds the
/// lander reaches; a world that runs out ends its episode (terminated).
pub const SLOTS: usize = 16;
const HELIPAD_X1: f64 = W / (CHUNKS - 1) as f64 * (CHUNKS / 2 - 1) as f64;
const HELIPAD_X2: f64 = W / (CHUNKS - 1) as f64 * (CHUNKS / 2 + 1) as f64;
const HELIPAD_Y: f64 = H / 4.0;
/// Box2D's body list, newest first: leg 1, leg 0, lander.
const BODY_ORDER: [usize; 3] = [2, 1, 0];

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LunarLanderParams {
    /// "discrete" (Discrete(4), LunarLander-v3) or "continuous" (Box(-1, 1, (2,))).
    pub action_mode: ActionMode,
    /// Gravity along y, in (-12, 0) as Gymnasium requires.
    pub gravity: f32,
    pub enable_wind: bool,
    /// Wind force magnitude, in [0, 20].
    pub wind_power: f32,
    /// Rotational turbulence magnitude, in [0, 2].
    pub turbulence_power: f32,
    /// Scales the engines' random dispersion (1 = Gymnasium's, 0 = none).
    pub dispersion: f32,
    /// Box2D's iteration counts per step (Gymnasium: 6 * 30 and 2 * 30).
    pub velocity_iterations: u32,
    pub position_iterations: u32,
    pub max_episode_steps: u32,
}

impl Default for LunarLanderParams {
    fn default() -> Self {
        Self {
            action_mode: ActionMode::Discrete,
            gravity: -10.0,
            enable_wind: false,
            wind_power: 15.0,
            turbulence_power: 1.5,
            dispersion: 1.0,
            velocity_iterations: 180,
            position_iterations: 60,
            max_episode_steps: 1000,
        }
    }
}

/// One world: the lander (body 0) and its legs (1, 2), their joints, the contact slots, the
/// terrain, and the game's flags. GPU mirror: `shaders/envs/lunar_lander.wgsl` `State`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LunarLanderState {
    pub bodies: [Body; 3],
    pub joints: [Joint; 2],
    pub contacts: [Contact; SLOTS],
    /// The smoothed terrain heights at x = 0, 2, ..., 20.
    pub terrain: [f32; CHUNKS],
    pub next_stamp: u32,
    pub prev_shaping: f32,
    /// 1 before Gymnasium's first shaping exists (the reset step).
    pub first: u32,
    /// Each leg's `ground_contact`, as the contact listener leaves it.
    pub leg_contact: [u32; 2],
    pub wind_idx: i32,
    pub torque_idx: i32,
    /// 1 when the episode ended in a landing (the metric).
    pub landed: u32,
    pub _pad: [u32; 3],
}

/// The draws a reset takes (Gymnasium's order): 12 terrain heights, the first push, and the
/// wind's phases. Python's `reset(options=...)` passes Gymnasium's own.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResetDraws {
    pub heights: [f64; CHUNKS + 1],
    pub initial_force: [f32; 2],
    pub wind_idx: i32,
    pub torque_idx: i32,
}

/// The shapes, built once with Box2D's own hull and mass code.
pub struct Shapes {
    pub lander: Polygon,
    pub leg: Polygon,
    pub joints: [JointDef; 2],
}

pub fn shapes() -> &'static Shapes {
    static S: OnceLock<Shapes> = OnceLock::new();
    S.get_or_init(|| {
        let pts: Vec<V2> = LANDER_POLY.iter().map(|&(x, y)| v2((x / SCALE) as f32, (y / SCALE) as f32)).collect();
        let lander = Polygon::from_points(&pts, 5.0, 0.1, 0.0);
        // fixtureDef's default friction is 0.2.
        let leg = Polygon::boxed((LEG_W / SCALE) as f32, (LEG_H / SCALE) as f32, 1.0, 0.2, 0.0);
        let joint = |i: f64, body: usize| JointDef {
            body_a: 0,
            body_b: body,
            local_anchor_a: v2(0.0, 0.0),
            local_anchor_b: v2((i * LEG_AWAY / SCALE) as f32, (LEG_DOWN / SCALE) as f32),
            // The leg's angle minus the lander's (0) when pybox2d builds the definition.
            reference_angle: (i * 0.05) as f32 - 0.0,
            enable_limit: true,
            lower_angle: if i < 0.0 { (0.9 - 0.5) as f32 } else { -0.9 },
            upper_angle: if i < 0.0 { 0.9 } else { (-0.9 + 0.5) as f32 },
            enable_motor: true,
            max_motor_torque: LEG_SPRING_TORQUE,
        };
        Shapes { lander, leg, joints: [joint(-1.0, 1), joint(1.0, 2)] }
    })
}

/// The terrain edges of a world: the floor (friction 0.2, the default), then the chunks (0.1).
pub fn edges(terrain: &[f32; CHUNKS]) -> [Edge; EDGES] {
    let mut e = [Edge { v1: v2(0.0, 0.0), v2: v2(W as f32, 0.0), friction: 0.2, restitution: 0.0, ground: 0 }; EDGES];
    for i in 0..CHUNKS - 1 {
        let x1 = (W / (CHUNKS - 1) as f64 * i as f64) as f32;
        let x2 = (W / (CHUNKS - 1) as f64 * (i + 1) as f64) as f32;
        e[i + 1] =
            Edge { v1: v2(x1, terrain[i]), v2: v2(x2, terrain[i + 1]), friction: 0.1, restitution: 0.0, ground: 0 };
    }
    e
}

/// Gymnasium's terrain: the pad's heights flattened, then each chunk the mean of three
/// (index -1 wraps to the last height, as Python's does), in f64.
pub fn terrain(heights: &[f64; CHUNKS + 1]) -> [f32; CHUNKS] {
    let mut h = *heights;
    h[CHUNKS / 2 - 2..=CHUNKS / 2 + 2].fill(HELIPAD_Y);
    let mut out = [0.0f32; CHUNKS];
    for (i, o) in out.iter_mut().enumerate() {
        let prev = if i == 0 { h[CHUNKS] } else { h[i - 1] };
        *o = (0.33 * (prev + h[i] + h[i + 1])) as f32;
    }
    out
}

pub struct LunarLander;

/// Leg `i` (-1 or 1) at the start: its x, its angle and its joint's motor speed.
fn leg_x(i: f64) -> f32 {
    (VIEWPORT_W / SCALE / 2.0 - i * LEG_AWAY / SCALE) as f32
}
fn leg_angle(i: f64) -> f32 {
    (i * 0.05) as f32
}
fn leg_motor_speed(i: f64) -> f32 {
    (0.3 * i) as f32
}

impl LunarLander {
    /// A fresh world from explicit draws, after Gymnasium's reset step (no action).
    pub fn reset_with(d: &ResetDraws, rng: &mut Rng, p: &LunarLanderParams) -> LunarLanderState {
        let sh = shapes();
        let initial_y = (VIEWPORT_H / SCALE) as f32;
        let initial_x = (VIEWPORT_W / SCALE / 2.0) as f32;
        let mut s = LunarLanderState::zeroed();
        s.terrain = terrain(&d.heights);
        s.bodies[0] = Body::new(v2(initial_x, initial_y), 0.0, &sh.lander);
        s.bodies[0].apply_force_to_center(v2(d.initial_force[0], d.initial_force[1]));
        for (k, i) in [-1.0f64, 1.0].into_iter().enumerate() {
            s.bodies[1 + k] = Body::new(v2(leg_x(i), initial_y), leg_angle(i), &sh.leg);
            s.joints[k].motor_speed = leg_motor_speed(i);
        }
        s.wind_idx = d.wind_idx;
        s.torque_idx = d.torque_idx;
        s.first = 1;
        // The world's first step finds the new fixtures' pairs (none touch at this height).
        let edges = edges(&s.terrain);
        let world = world(&edges, p);
        let LunarLanderState { bodies, contacts, next_stamp, .. } = &mut s;
        physics::find_new_contacts(&world, bodies, contacts, next_stamp);
        advance(&mut s, &[0.0, 0.0], rng, p, 0.0);
        s
    }

    /// Gymnasium's draws from gpugym's RNG (f32 uniforms).
    pub fn draws(rng: &mut Rng, p: &LunarLanderParams) -> ResetDraws {
        let mut heights = [0.0f64; CHUNKS + 1];
        for h in heights.iter_mut() {
            *h = rng.range(0.0, (H / 2.0) as f32) as f64;
        }
        let initial_force = [rng.range(-INITIAL_RANDOM, INITIAL_RANDOM), rng.range(-INITIAL_RANDOM, INITIAL_RANDOM)];
        let (wind_idx, torque_idx) = if p.enable_wind {
            let draw = |rng: &mut Rng| (rng.next_u32() % 19_998) as i32 - 9_999;
            (draw(rng), draw(rng))
        } else {
            (0, 0)
        };
        ResetDraws { heights, initial_force, wind_idx, torque_idx }
    }
}

fn world<'a>(edges: &'a [Edge; EDGES], p: &LunarLanderParams) -> World<'a> {
    static BODY_SHAPES: OnceLock<[&'static Polygon; 3]> = OnceLock::new();
    let sh = shapes();
    let body_shapes = BODY_SHAPES.get_or_init(|| [&sh.lander, &sh.leg, &sh.leg]);
    World {
        shapes: body_shapes,
        polygons: &[],
        edges,
        joints: &sh.joints,
        gravity: v2(0.0, p.gravity),
        dt: (1.0 / FPS) as f32,
        velocity_iterations: p.velocity_iterations,
        position_iterations: p.position_iterations,
        body_order: &BODY_ORDER,
        continuous: true,
    }
}

/// The observation as Gymnasium computes it (f64, then f32).
fn state_obs(s: &LunarLanderState) -> [f64; 8] {
    let b = &s.bodies[0];
    let (px, py) = (b.px as f64, b.py as f64);
    let (vx, vy) = (b.vx as f64, b.vy as f64);
    [
        (px - VIEWPORT_W / SCALE / 2.0) / (VIEWPORT_W / SCALE / 2.0),
        (py - (HELIPAD_Y + LEG_DOWN / SCALE)) / (VIEWPORT_H / SCALE / 2.0),
        vx * (VIEWPORT_W / SCALE / 2.0) / FPS,
        vy * (VIEWPORT_H / SCALE / 2.0) / FPS,
        b.a as f64,
        20.0 * b.w as f64 / FPS,
        s.leg_contact[0] as f64,
        s.leg_contact[1] as f64,
    ]
}

/// One of Gymnasium's `step`s: wind, engines, `world.Step`, observation and reward.
fn advance(s: &mut LunarLanderState, action: &[f32], rng: &mut Rng, p: &LunarLanderParams, dt_ratio: f32) -> StepOut {
    let sh = shapes();
    if p.enable_wind && s.leg_contact == [0, 0] {
        let phase = |k: i32| {
            let k = k as f64;
            ((0.02 * k).sin() + (std::f64::consts::PI * 0.01 * k).sin()).tanh()
        };
        let wind_mag = phase(s.wind_idx) * p.wind_power as f64;
        s.wind_idx = s.wind_idx.wrapping_add(1);
        s.bodies[0].apply_force_to_center(v2(wind_mag as f32, 0.0));
        let torque_mag = phase(s.torque_idx) * p.turbulence_power as f64;
        s.torque_idx = s.torque_idx.wrapping_add(1);
        s.bodies[0].apply_torque(torque_mag as f32);
    }
    let angle = s.bodies[0].a as f64;
    let tip = (angle.sin(), angle.cos());
    let side = (-tip.1, tip.0);
    let k = p.dispersion as f64;
    let dispersion = [k * rng.range(-1.0, 1.0) as f64 / SCALE, k * rng.range(-1.0, 1.0) as f64 / SCALE];
    let (main, lateral) = match p.action_mode {
        ActionMode::Discrete => {
            let a = action[0] as u32;
            let main = if a == 2 { 1.0 } else { 0.0 };
            let lateral = if a == 1 || a == 3 { Some((a as f64 - 2.0, 1.0)) } else { None };
            (main, lateral)
        }
        ActionMode::Continuous => {
            let (a0, a1) = (action[0] as f64, action[1] as f64);
            let main = if a0 > 0.0 { (a0.clamp(0.0, 1.0) + 1.0) * 0.5 } else { 0.0 };
            let lateral = (a1.abs() > 0.5).then(|| (a1.signum(), a1.abs().clamp(0.5, 1.0)));
            (main, lateral)
        }
    };
    let lander_pos = (s.bodies[0].px as f64, s.bodies[0].py as f64);
    let m_power = main;
    if m_power > 0.0 {
        let ox = tip.0 * (MAIN_ENGINE_Y_LOCATION / SCALE + 2.0 * dispersion[0]) + side.0 * dispersion[1];
        let oy = -tip.1 * (MAIN_ENGINE_Y_LOCATION / SCALE + 2.0 * dispersion[0]) - side.1 * dispersion[1];
        let pos = v2((lander_pos.0 + ox) as f32, (lander_pos.1 + oy) as f32);
        let imp = v2((-ox * MAIN_ENGINE_POWER * m_power) as f32, (-oy * MAIN_ENGINE_POWER * m_power) as f32);
        s.bodies[0].apply_linear_impulse(imp, pos, &sh.lander);
    }
    let mut s_power = 0.0;
    if let Some((direction, power)) = lateral {
        s_power = power;
        let ox = tip.0 * dispersion[0] + side.0 * (3.0 * dispersion[1] + direction * SIDE_ENGINE_AWAY / SCALE);
        let oy = -tip.1 * dispersion[0] - side.1 * (3.0 * dispersion[1] + direction * SIDE_ENGINE_AWAY / SCALE);
        let pos = v2(
            (lander_pos.0 + ox - tip.0 * 17.0 / SCALE) as f32,
            (lander_pos.1 + oy + tip.1 * SIDE_ENGINE_HEIGHT / SCALE) as f32,
        );
        let imp = v2((-ox * SIDE_ENGINE_POWER * s_power) as f32, (-oy * SIDE_ENGINE_POWER * s_power) as f32);
        s.bodies[0].apply_linear_impulse(imp, pos, &sh.lander);
    }

    let edges = edges(&s.terrain);
    let world = world(&edges, p);
    let LunarLanderState { bodies, joints, contacts, next_stamp, .. } = s;
    let events = physics::step(&world, bodies, joints, contacts, dt_ratio, next_stamp);
    let overflow = events.overflow;
    let game_over = events.begin & 1 != 0;
    for leg in 0..2 {
        let bit = 1 << (leg + 1);
        if events.touch_set & bit != 0 {
            s.leg_contact[leg] = (events.touch & bit != 0) as u32;
        }
    }

    let st = state_obs(s);
    let shaping = -100.0 * (st[0] * st[0] + st[1] * st[1]).sqrt()
        - 100.0 * (st[2] * st[2] + st[3] * st[3]).sqrt()
        - 100.0 * st[4].abs()
        + 10.0 * st[6]
        + 10.0 * st[7];
    let mut reward = if s.first == 1 { 0.0 } else { shaping - s.prev_shaping as f64 };
    s.prev_shaping = shaping as f32;
    s.first = 0;
    reward -= m_power * 0.30;
    reward -= s_power * 0.03;
    let finite = s.bodies.iter().all(|b| [b.px, b.py, b.a, b.vx, b.vy, b.w].iter().all(|v| v.is_finite()));
    let mut terminated = false;
    if game_over || st[0].abs() >= 1.0 || !finite || overflow {
        terminated = true;
        reward = -100.0;
    }
    if s.bodies[0].awake == 0 {
        terminated = true;
        reward = 100.0;
        let on_pad = |b: &Body| (HELIPAD_X1..=HELIPAD_X2).contains(&(b.px as f64));
        s.landed = (s.leg_contact == [1, 1] && on_pad(&s.bodies[1]) && on_pad(&s.bodies[2])) as u32;
    }
    StepOut { reward: reward as f32, terminated }
}

impl Env for LunarLander {
    const NAME: &'static str = "lunar_lander";
    const WGSL: &'static [&'static str] = &[crate::shaders::PHYSICS, crate::shaders::LUNAR_LANDER];
    // Terrain (20 triangles), flags (4), lander (4) and legs (2).
    const SCENE_SHAPES: usize = 32;
    type Params = LunarLanderParams;
    type State = LunarLanderState;
    // A step is ~10-20 us (180 velocity iterations): 64 instances are a millisecond's task.
    const CPU_GRAIN: usize = 64;

    fn validate(p: &LunarLanderParams) -> Result<()> {
        if !(p.gravity > -12.0 && p.gravity < 0.0) {
            return Err(Error::invalid("gravity", format!("{}; expected a value in (-12, 0)", p.gravity)));
        }
        if !(0.0..=20.0).contains(&p.wind_power) {
            return Err(Error::invalid("wind_power", format!("{}; expected a value in [0, 20]", p.wind_power)));
        }
        if !(0.0..=2.0).contains(&p.turbulence_power) {
            return Err(Error::invalid(
                "turbulence_power",
                format!("{}; expected a value in [0, 2]", p.turbulence_power),
            ));
        }
        if !(p.dispersion.is_finite() && p.dispersion >= 0.0) {
            return Err(Error::invalid("dispersion", format!("{}; expected a finite value >= 0", p.dispersion)));
        }
        for (key, v) in [("velocity_iterations", p.velocity_iterations), ("position_iterations", p.position_iterations)]
        {
            if v == 0 || v > 10_000 {
                return Err(Error::invalid(key, format!("{v}; expected 1 to 10000")));
            }
        }
        super::check_steps(p.max_episode_steps)
    }

    fn max_episode_steps(p: &LunarLanderParams) -> u32 {
        p.max_episode_steps
    }

    fn action_space(p: &LunarLanderParams) -> ActionSpace {
        match p.action_mode {
            ActionMode::Discrete => ActionSpace::Discrete(4),
            ActionMode::Continuous => ActionSpace::Box { low: vec![-1.0; 2], high: vec![1.0; 2] },
        }
    }

    fn obs_bounds(_: &LunarLanderParams) -> (Vec<f32>, Vec<f32>) {
        let two_pi = 2.0 * std::f32::consts::PI;
        (vec![-2.5, -2.5, -10.0, -10.0, -two_pi, -10.0, 0.0, 0.0], vec![2.5, 2.5, 10.0, 10.0, two_pi, 10.0, 1.0, 1.0])
    }

    fn reset(rng: &mut Rng, p: &LunarLanderParams) -> LunarLanderState {
        let d = Self::draws(rng, p);
        Self::reset_with(&d, rng, p)
    }

    /// `heights`: Gymnasium's 12 terrain heights before the pad is flattened and the chunks
    /// smoothed; `initial_force`: its first push (fx, fy). What is not given is drawn.
    fn reset_from_options(
        options: &serde_json::Map<String, serde_json::Value>,
        rng: &mut Rng,
        p: &LunarLanderParams,
    ) -> Result<LunarLanderState> {
        let floats = |key: &str, n: usize| -> Result<Option<Vec<f64>>> {
            let Some(v) = options.get(key) else { return Ok(None) };
            let bad =
                || Error::invalid(format!("options.{key}"), format!("{v}; expected a list of {n} finite numbers"));
            let list = v.as_array().ok_or_else(bad)?;
            let xs: Vec<f64> =
                list.iter().map(|x| x.as_f64().filter(|x| x.is_finite())).collect::<Option<_>>().ok_or_else(bad)?;
            if xs.len() != n {
                return Err(bad());
            }
            Ok(Some(xs))
        };
        const KEYS: [&str; 4] = ["heights", "initial_force", "wind_idx", "torque_idx"];
        if let Some(k) = options.keys().find(|k| !KEYS.contains(&k.as_str())) {
            return Err(Error::invalid(
                format!("options.{k}"),
                format!("unknown key; expected one of {}", KEYS.join(", ")),
            ));
        }
        // The wind's phases: Gymnasium draws them in [-9999, 9999) when its wind is on.
        let phase = |key: &str| -> Result<Option<i32>> {
            let Some(v) = options.get(key) else { return Ok(None) };
            v.as_i64()
                .or_else(|| v.as_f64().filter(|x| x.fract() == 0.0 && x.abs() < 1e6).map(|x| x as i64))
                .filter(|x| (-9999..9999).contains(x))
                .map(|x| Some(x as i32))
                .ok_or_else(|| {
                    Error::invalid(format!("options.{key}"), format!("{v}; expected an integer in [-9999, 9999)"))
                })
        };
        let mut d = Self::draws(rng, p);
        if let Some(h) = floats("heights", CHUNKS + 1)? {
            d.heights.copy_from_slice(&h);
        }
        if let Some(i) = phase("wind_idx")? {
            d.wind_idx = i;
        }
        if let Some(i) = phase("torque_idx")? {
            d.torque_idx = i;
        }
        if let Some(f) = floats("initial_force", 2)? {
            d.initial_force = [f[0] as f32, f[1] as f32];
        }
        Ok(Self::reset_with(&d, rng, p))
    }

    fn step(s: &mut LunarLanderState, action: &[f32], rng: &mut Rng, p: &LunarLanderParams) -> StepOut {
        let dt = (1.0 / FPS) as f32;
        let dt_ratio = (1.0 / dt) * dt;
        advance(s, action, rng, p, dt_ratio)
    }

    fn observe(s: &LunarLanderState, _: &LunarLanderParams, out: &mut [f32]) {
        for (o, v) in out.iter_mut().zip(state_obs(s)) {
            *o = v as f32;
        }
    }

    fn draw(s: &LunarLanderState, _: &LunarLanderParams) -> Scene {
        let mut sc = Scene::new(View::y_up(0.0, W as f32, 0.0, H as f32));
        let e = edges(&s.terrain);
        for edge in &e[1..] {
            let (a, b) = (edge.v1, edge.v2);
            sc.triangle([a.x, 0.0], [b.x, 0.0], [b.x, b.y], 128);
            sc.triangle([a.x, 0.0], [b.x, b.y], [a.x, a.y], 128);
        }
        for x in [HELIPAD_X1 as f32, HELIPAD_X2 as f32] {
            let y = HELIPAD_Y as f32;
            sc.rect(x - 0.04, y, x + 0.04, y + 50.0 / SCALE as f32, 192);
            sc.triangle(
                [x, y + 50.0 / SCALE as f32],
                [x, y + 40.0 / SCALE as f32],
                [x + 25.0 / SCALE as f32, y + 45.0 / SCALE as f32],
                192,
            );
        }
        let sh = shapes();
        let b = &s.bodies[0];
        let xf = b.xf();
        let world_pt = |v: V2| v2(xf.q.c * v.x - xf.q.s * v.y + xf.p.x, xf.q.s * v.x + xf.q.c * v.y + xf.p.y);
        let poly = &sh.lander;
        let p0 = world_pt(poly.vertices[0]);
        for i in 1..poly.count - 1 {
            let (p1, p2) = (world_pt(poly.vertices[i]), world_pt(poly.vertices[i + 1]));
            sc.triangle([p0.x, p0.y], [p1.x, p1.y], [p2.x, p2.y], 255);
        }
        let (hx, hy) = ((LEG_W / SCALE) as f32, (LEG_H / SCALE) as f32);
        for leg in &s.bodies[1..] {
            sc.rotated_box(leg.px, leg.py, hx, hy, leg.qc, leg.qs, 255);
        }
        sc
    }

    fn metric_name() -> Option<&'static str> {
        Some("landings")
    }

    fn wgsl_consts() -> String {
        let f = crate::shaders::f32_literal;
        let sh = shapes();
        let mut out = physics::wgsl_consts();
        out += &sh.lander.wgsl_const("LL_LANDER");
        out += &sh.leg.wgsl_const("LL_LEG");
        for (k, j) in sh.joints.iter().enumerate() {
            out += &format!(
                "const LL_JOINT_{k} = JointDef({}u, {}u, vec2<f32>({}, {}), vec2<f32>({}, {}), {}, {}, {}, {}, {}, {});\n",
                j.body_a,
                j.body_b,
                f(j.local_anchor_a.x),
                f(j.local_anchor_a.y),
                f(j.local_anchor_b.x),
                f(j.local_anchor_b.y),
                f(j.reference_angle),
                j.enable_limit,
                f(j.lower_angle),
                f(j.upper_angle),
                j.enable_motor,
                f(j.max_motor_torque),
            );
        }
        let chunk_x: Vec<String> = (0..CHUNKS).map(|i| f((W / (CHUNKS - 1) as f64 * i as f64) as f32)).collect();
        out += &format!("const LL_CHUNK_X = array<f32, {CHUNKS}>({});\n", chunk_x.join(", "));
        let dt = (1.0 / FPS) as f32;
        let scalars: [(&str, f32); 30] = [
            ("LL_DT", dt),
            ("LL_DT_RATIO", (1.0 / dt) * dt),
            ("LL_FPS", FPS as f32),
            ("LL_SCALE", SCALE as f32),
            ("LL_W", W as f32),
            ("LL_H", H as f32),
            ("LL_H_HALF", (H / 2.0) as f32),
            ("LL_HELIPAD_X1", HELIPAD_X1 as f32),
            ("LL_HELIPAD_X2", HELIPAD_X2 as f32),
            ("LL_HELIPAD_Y", HELIPAD_Y as f32),
            ("LL_INITIAL_RANDOM", INITIAL_RANDOM),
            ("LL_INITIAL_X", (VIEWPORT_W / SCALE / 2.0) as f32),
            ("LL_INITIAL_Y", (VIEWPORT_H / SCALE) as f32),
            ("LL_LEG_X0", leg_x(-1.0)),
            ("LL_LEG_X1", leg_x(1.0)),
            ("LL_LEG_ANGLE0", leg_angle(-1.0)),
            ("LL_LEG_ANGLE1", leg_angle(1.0)),
            ("LL_MOTOR_SPEED0", leg_motor_speed(-1.0)),
            ("LL_MOTOR_SPEED1", leg_motor_speed(1.0)),
            ("LL_MAIN_Y", (MAIN_ENGINE_Y_LOCATION / SCALE) as f32),
            ("LL_MAIN_POWER", MAIN_ENGINE_POWER as f32),
            ("LL_SIDE_POWER", SIDE_ENGINE_POWER as f32),
            ("LL_SIDE_AWAY", (SIDE_ENGINE_AWAY / SCALE) as f32),
            ("LL_SIDE_X", (17.0 / SCALE) as f32),
            ("LL_SIDE_HEIGHT", (SIDE_ENGINE_HEIGHT / SCALE) as f32),
            ("LL_HALF_W", (VIEWPORT_W / SCALE / 2.0) as f32),
            ("LL_HALF_H", (VIEWPORT_H / SCALE / 2.0) as f32),
            ("LL_PAD_OBS_Y", (HELIPAD_Y + LEG_DOWN / SCALE) as f32),
            ("LL_LEG_HX", (LEG_W / SCALE) as f32),
            ("LL_LEG_HY", (LEG_H / SCALE) as f32),
        ];
        for (name, v) in scalars {
            out += &format!("const {name}: f32 = {};\n", f(v));
        }
        let s = SCALE as f32;
        for (name, v) in
            [("LL_FLAG_50", 50.0 / s), ("LL_FLAG_40", 40.0 / s), ("LL_FLAG_25", 25.0 / s), ("LL_FLAG_45", 45.0 / s)]
        {
            out += &format!("const {name}: f32 = {};\n", f(v));
        }
        out
    }

    fn metric(s: &LunarLanderState) -> f32 {
        s.landed as f32
    }
}
