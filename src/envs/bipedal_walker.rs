//! `bipedal_walker`: Gymnasium's BipedalWalker-v3 on the rigid-body layer ([`crate::physics`]).
//!
//! Source: Gymnasium `gymnasium/envs/box2d/bipedal_walker.py` (Oleg Klimov), on Box2D 2.3.
//! Lengths in Box2D units (`SCALE` = 30 pixels each): the course is 200 terrain points 14/30
//! apart, its ground about 3.33 up.
//!
//! * Actions: `Box(-1, 1, (4,))`, the hip and knee motors of each leg: motor speed = the
//!   action's sign times 4 (hips) or 6 (knees), maximum torque = 80 |action| (clipped to 1).
//! * Observation (24), Gymnasium's: the hull's angle, angular velocity (2 w / 50) and
//!   velocity (0.3 v 20 / 50, 0.3 v 13.33 / 50), each leg's hip angle and speed / 4, knee
//!   angle + 1 and speed / 6, lower leg's ground contact; 10 lidar fractions (rays of length
//!   160/30 from the hull, at 1.5 i / 10 radians from straight down toward the front).
//! * Reward: the change of Gymnasium's shaping (130 x / 30 - 5 |hull angle|), minus 0.00035 *
//!   80 |action| per motor; -100 when the hull touches the ground or the walker leaves the
//!   course to the left.
//! * Start: Gymnasium's terrain (a 20-point start pad, then grass whose slope drifts by a
//!   uniform draw each point; a flat point after every 5-9), the walker standing at x = 4.67,
//!   its hull pushed by a uniform force in [-5, 5] along x for the first step; Gymnasium's
//!   reset steps once with no action.
//! * Terminated as above, or past x = 190 * 14/30 (the course's end), or when a body's state
//!   stops being finite. Truncated: 1600 steps. Metric `distance`: the hull's progress from
//!   its start toward the course's end, as a fraction in [0, 1].
//! * Not yet: the hardcore course (stumps, stairs and pits need polygon-polygon contacts) and
//!   the GPU port. Pixels: a 10 x 10 window that follows the hull (sky 0, ground 128, legs
//!   192, hull 255).

use super::{ActionSpace, Env, StepOut};
use crate::error::{Error, Result};
use crate::physics::{self, Body, Contact, Edge, Joint, JointDef, Polygon, V2, World, v2};
use crate::render::{Scene, View};
use crate::rng::Rng;
use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

pub const FPS: f64 = 50.0;
pub const SCALE: f64 = 30.0;
const MOTORS_TORQUE: f32 = 80.0;
const SPEED_HIP: f32 = 4.0;
const SPEED_KNEE: f32 = 6.0;
const LIDAR_RANGE: f64 = 160.0 / SCALE;
const INITIAL_RANDOM: f32 = 5.0;
const HULL_POLY: [(f64, f64); 5] = [(-30.0, 9.0), (6.0, 9.0), (34.0, 1.0), (34.0, -8.0), (-30.0, -8.0)];
const LEG_DOWN: f64 = -8.0 / SCALE;
const LEG_W: f64 = 8.0 / SCALE;
const LEG_H: f64 = 34.0 / SCALE;
const VIEWPORT_W: f64 = 600.0;
const VIEWPORT_H: f64 = 400.0;
pub const TERRAIN_STEP: f64 = 14.0 / SCALE;
/// Terrain points; the course has one edge fewer.
pub const TERRAIN_LENGTH: usize = 200;
const EDGES: usize = TERRAIN_LENGTH - 1;
const TERRAIN_HEIGHT: f64 = VIEWPORT_H / SCALE / 4.0;
const TERRAIN_GRASS: u32 = 10;
const TERRAIN_STARTPAD: usize = 20;
const FRICTION: f32 = 2.5;
const INIT_X: f64 = TERRAIN_STEP * TERRAIN_STARTPAD as f64 / 2.0;
const INIT_Y: f64 = TERRAIN_HEIGHT + 2.0 * LEG_H;
/// The x past which the course is finished.
const FINISH_X: f64 = (TERRAIN_LENGTH - TERRAIN_GRASS as usize) as f64 * TERRAIN_STEP;
/// Contact slots per world (the layer's most): the hull and four leg parts, each meeting a
/// few edges at a time.
pub const SLOTS: usize = physics::MAX_CONTACTS;
/// Box2D's body list, newest first: leg 1's lower and upper parts, leg 0's, the hull.
const BODY_ORDER: [usize; 5] = [4, 3, 2, 1, 0];
/// The lower legs' bodies, whose ground contact the observation reports.
const LOWER: [usize; 2] = [2, 4];

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BipedalWalkerParams {
    /// Box2D's iteration counts per step (Gymnasium: 6 * 30 and 2 * 30).
    pub velocity_iterations: u32,
    pub position_iterations: u32,
    pub max_episode_steps: u32,
}

impl Default for BipedalWalkerParams {
    fn default() -> Self {
        Self { velocity_iterations: 180, position_iterations: 60, max_episode_steps: 1600 }
    }
}

/// One world: the hull (body 0), leg 0's upper and lower parts (1, 2), leg 1's (3, 4), the
/// hip and knee joints (0, 1 for leg 0; 2, 3 for leg 1), the contact slots, the course and
/// the game's flags.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BipedalWalkerState {
    pub bodies: [Body; 5],
    pub joints: [Joint; 4],
    pub contacts: [Contact; SLOTS],
    /// The course's heights at x = 14/30 i.
    #[serde(with = "serde_big_array")]
    pub terrain: [f32; TERRAIN_LENGTH],
    /// The lidar's fractions after the last step.
    pub lidar: [f32; 10],
    pub next_stamp: u32,
    /// Gymnasium's previous shaping (an f64) as the sum of two f32s.
    pub prev_shaping: [f32; 2],
    /// 1 before Gymnasium's first shaping exists (the reset step).
    pub first: u32,
    /// Each lower leg's `ground_contact`, as the contact listener leaves it.
    pub leg_contact: [u32; 2],
    pub _pad: [u32; 3],
}

/// serde for arrays longer than 32 (the course's heights) as sequences.
mod serde_big_array {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    pub fn serialize<S: Serializer>(a: &[f32; super::TERRAIN_LENGTH], s: S) -> Result<S::Ok, S::Error> {
        a.as_slice().serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[f32; super::TERRAIN_LENGTH], D::Error> {
        let v = Vec::<f32>::deserialize(d)?;
        let n = v.len();
        v.try_into()
            .map_err(|_| serde::de::Error::custom(format!("{n} terrain heights; expected {}", super::TERRAIN_LENGTH)))
    }
}

/// The draws a reset takes: the course's heights (Gymnasium's `terrain_y`) and the first push.
#[derive(Clone, Debug, PartialEq)]
pub struct ResetDraws {
    pub terrain: Vec<f64>,
    pub initial_force: f32,
}

/// The shapes, built once with Box2D's own hull and mass code.
pub struct Shapes {
    pub hull: Polygon,
    pub leg: Polygon,
    pub lower: Polygon,
    pub joints: [JointDef; 4],
}

pub fn shapes() -> &'static Shapes {
    static S: OnceLock<Shapes> = OnceLock::new();
    S.get_or_init(|| {
        let pts: Vec<V2> = HULL_POLY.iter().map(|&(x, y)| v2((x / SCALE) as f32, (y / SCALE) as f32)).collect();
        let hull = Polygon::from_points(&pts, 5.0, 0.1, 0.0);
        // fixtureDef's default friction is 0.2.
        let leg = Polygon::boxed((LEG_W / 2.0) as f32, (LEG_H / 2.0) as f32, 1.0, 0.2, 0.0);
        let lower = Polygon::boxed((0.8 * LEG_W / 2.0) as f32, (LEG_H / 2.0) as f32, 1.0, 0.2, 0.0);
        let hip = |body: usize, i: f64| JointDef {
            body_a: 0,
            body_b: body,
            local_anchor_a: v2(0.0, LEG_DOWN as f32),
            local_anchor_b: v2(0.0, (LEG_H / 2.0) as f32),
            // The leg's angle minus the hull's (0) when pybox2d builds the definition.
            reference_angle: (i * 0.05) as f32 - 0.0,
            enable_limit: true,
            lower_angle: -0.8,
            upper_angle: 1.1,
            enable_motor: true,
            max_motor_torque: MOTORS_TORQUE,
        };
        let knee = |upper: usize, i: f64| JointDef {
            body_a: upper,
            body_b: upper + 1,
            local_anchor_a: v2(0.0, (-LEG_H / 2.0) as f32),
            local_anchor_b: v2(0.0, (LEG_H / 2.0) as f32),
            reference_angle: (i * 0.05) as f32 - (i * 0.05) as f32,
            enable_limit: true,
            lower_angle: -1.6,
            upper_angle: -0.1,
            enable_motor: true,
            max_motor_torque: MOTORS_TORQUE,
        };
        Shapes { hull, leg, lower, joints: [hip(1, -1.0), knee(1, -1.0), hip(3, 1.0), knee(3, 1.0)] }
    })
}

/// The course's edges: one static body each (friction 2.5), in Gymnasium's creation order.
pub fn edges(terrain: &[f32; TERRAIN_LENGTH]) -> [Edge; EDGES] {
    std::array::from_fn(|i| Edge {
        v1: v2(terrain_x(i), terrain[i]),
        v2: v2(terrain_x(i + 1), terrain[i + 1]),
        friction: FRICTION,
        restitution: 0.0,
        ground: i as u32,
    })
}

fn terrain_x(i: usize) -> f32 {
    (i as f64 * TERRAIN_STEP) as f32
}

/// Gymnasium's `_generate_terrain` for the normal course, with gpugym's draws: from the
/// start pad on, the slope relaxes toward the mean height and drifts by a uniform draw in
/// [-1, 1] / 30 a point; a point after each 5-9 stays level.
pub fn generate_terrain(rng: &mut Rng) -> Vec<f64> {
    let mut velocity = 0.0f64;
    let mut y = TERRAIN_HEIGHT;
    let mut counter = TERRAIN_STARTPAD as u32;
    let mut oneshot = false;
    let mut out = Vec::with_capacity(TERRAIN_LENGTH);
    for i in 0..TERRAIN_LENGTH {
        if !oneshot {
            let sign = (TERRAIN_HEIGHT - y).signum() * ((TERRAIN_HEIGHT - y) != 0.0) as u32 as f64;
            velocity = 0.8 * velocity + 0.01 * sign;
            if i > TERRAIN_STARTPAD {
                velocity += rng.range(-1.0, 1.0) as f64 / SCALE;
            }
            y += velocity;
        }
        oneshot = false;
        out.push(y);
        counter -= 1;
        if counter == 0 {
            counter = TERRAIN_GRASS / 2 + rng.next_u32() % (TERRAIN_GRASS - TERRAIN_GRASS / 2);
            oneshot = true;
        }
    }
    out
}

pub struct BipedalWalker;

impl BipedalWalker {
    /// A fresh world from explicit draws, after Gymnasium's reset step (no action).
    pub fn reset_with(d: &ResetDraws, p: &BipedalWalkerParams) -> BipedalWalkerState {
        let sh = shapes();
        let mut s = BipedalWalkerState::zeroed();
        for (t, &y) in s.terrain.iter_mut().zip(&d.terrain) {
            *t = y as f32;
        }
        let (x, y) = (INIT_X as f32, INIT_Y as f32);
        s.bodies[0] = Body::new(v2(x, y), 0.0, &sh.hull);
        s.bodies[0].apply_force_to_center(v2(d.initial_force, 0.0));
        for (k, i) in [-1.0f64, 1.0].into_iter().enumerate() {
            let angle = (i * 0.05) as f32;
            let leg_y = (INIT_Y - LEG_H / 2.0 - LEG_DOWN) as f32;
            let lower_y = (INIT_Y - LEG_H * 3.0 / 2.0 - LEG_DOWN) as f32;
            s.bodies[1 + 2 * k] = Body::new(v2(x, leg_y), angle, &sh.leg);
            s.bodies[2 + 2 * k] = Body::new(v2(x, lower_y), angle, &sh.lower);
            s.joints[2 * k].motor_speed = i as f32;
            s.joints[2 * k + 1].motor_speed = 1.0;
        }
        s.first = 1;
        // The world's first step finds the new fixtures' pairs.
        let edges = edges(&s.terrain);
        let joints = sh.joints;
        let world = world(&edges, &joints, p);
        let BipedalWalkerState { bodies, contacts, next_stamp, .. } = &mut s;
        physics::find_new_contacts(&world, bodies, contacts, next_stamp);
        advance(&mut s, &[0.0; 4], p, 0.0);
        s
    }

    /// Gymnasium's draws from gpugym's RNG (f32 uniforms).
    pub fn draws(rng: &mut Rng) -> ResetDraws {
        let terrain = generate_terrain(rng);
        ResetDraws { terrain, initial_force: rng.range(-INITIAL_RANDOM, INITIAL_RANDOM) }
    }
}

fn world<'a>(edges: &'a [Edge; EDGES], joints: &'a [JointDef; 4], p: &BipedalWalkerParams) -> World<'a> {
    static BODY_SHAPES: OnceLock<[&'static Polygon; 5]> = OnceLock::new();
    let sh = shapes();
    let body_shapes = BODY_SHAPES.get_or_init(|| [&sh.hull, &sh.leg, &sh.lower, &sh.leg, &sh.lower]);
    World {
        shapes: body_shapes,
        edges,
        joints,
        gravity: v2(0.0, -10.0),
        dt: (1.0 / FPS) as f32,
        velocity_iterations: p.velocity_iterations,
        position_iterations: p.position_iterations,
        body_order: &BODY_ORDER,
        continuous: true,
    }
}

/// `b2RevoluteJoint::GetJointAngle` and `GetJointSpeed`.
fn joint_angle_speed(s: &BipedalWalkerState, j: usize) -> (f32, f32) {
    let d = &shapes().joints[j];
    let (a, b) = (&s.bodies[d.body_a], &s.bodies[d.body_b]);
    (b.a - a.a - d.reference_angle, b.w - a.w)
}

/// The observation as Gymnasium computes it (f64, then f32).
fn state_obs(s: &BipedalWalkerState) -> [f64; 24] {
    let h = &s.bodies[0];
    let mut o = [0.0f64; 24];
    o[0] = h.a as f64;
    o[1] = 2.0 * h.w as f64 / FPS;
    o[2] = 0.3 * h.vx as f64 * (VIEWPORT_W / SCALE) / FPS;
    o[3] = 0.3 * h.vy as f64 * (VIEWPORT_H / SCALE) / FPS;
    for leg in 0..2 {
        let (hip, hip_speed) = joint_angle_speed(s, 2 * leg);
        let (knee, knee_speed) = joint_angle_speed(s, 2 * leg + 1);
        let b = 4 + 5 * leg;
        o[b] = hip as f64;
        o[b + 1] = hip_speed as f64 / SPEED_HIP as f64;
        o[b + 2] = knee as f64 + 1.0;
        o[b + 3] = knee_speed as f64 / SPEED_KNEE as f64;
        o[b + 4] = s.leg_contact[leg] as f64;
    }
    for (k, l) in s.lidar.iter().enumerate() {
        o[14 + k] = *l as f64;
    }
    o
}

/// Gymnasium's lidar: 10 rays from the hull's origin, each clipped at the closest edge.
fn lidar(s: &BipedalWalkerState, edges: &[Edge]) -> [f32; 10] {
    let (px, py) = (s.bodies[0].px, s.bodies[0].py);
    std::array::from_fn(|i| {
        let a = 1.5 * i as f64 / 10.0;
        let p2 = v2((px as f64 + a.sin() * LIDAR_RANGE) as f32, (py as f64 - a.cos() * LIDAR_RANGE) as f32);
        physics::ray_cast_closest(edges, v2(px, py), p2)
    })
}

/// One of Gymnasium's `step`s: the motors, `world.Step`, the lidar, observation and reward.
fn advance(s: &mut BipedalWalkerState, action: &[f32], p: &BipedalWalkerParams, dt_ratio: f32) -> StepOut {
    let sh = shapes();
    let mut joints = sh.joints;
    for (j, (def, &a)) in joints.iter_mut().zip(action).enumerate() {
        let speed = if j % 2 == 0 { SPEED_HIP } else { SPEED_KNEE };
        // `float(SPEED * np.sign(a))` and `float(MOTORS_TORQUE * np.clip(np.abs(a), 0, 1))`,
        // in float32 as NumPy computes them for a float32 action.
        s.joints[j].motor_speed = speed
            * if a > 0.0 {
                1.0
            } else if a < 0.0 {
                -1.0
            } else {
                0.0
            };
        def.max_motor_torque = MOTORS_TORQUE * a.abs().clamp(0.0, 1.0);
        // The motorSpeed setter wakes both bodies.
        s.bodies[def.body_a].set_awake();
        s.bodies[def.body_b].set_awake();
    }
    let edges = edges(&s.terrain);
    let world = world(&edges, &joints, p);
    let BipedalWalkerState { bodies, joints: js, contacts, next_stamp, .. } = s;
    let events = physics::step(&world, bodies, js, contacts, dt_ratio, next_stamp);
    let game_over = events.begin & 1 != 0;
    for (leg, &b) in LOWER.iter().enumerate() {
        let bit = 1 << b;
        if events.touch_set & bit != 0 {
            s.leg_contact[leg] = (events.touch & bit != 0) as u32;
        }
    }
    s.lidar = lidar(s, &edges);

    let st = state_obs(s);
    let x = s.bodies[0].px as f64;
    let shaping = 130.0 * x / SCALE - 5.0 * st[0].abs();
    let prev = s.prev_shaping[0] as f64 + s.prev_shaping[1] as f64;
    let reward = if s.first == 1 { 0.0 } else { shaping - prev };
    let hi = shaping as f32;
    s.prev_shaping = [hi, (shaping - hi as f64) as f32];
    s.first = 0;
    // `reward -= 0.00035 * MOTORS_TORQUE * np.clip(np.abs(a), 0, 1)` with a float32 action:
    // NumPy 2 takes the Python floats as float32 there, so the sum goes on in float32.
    let cost = (0.00035 * MOTORS_TORQUE as f64) as f32;
    let mut reward = reward as f32;
    for &a in action {
        reward -= cost * a.abs().clamp(0.0, 1.0);
    }
    let finite = s.bodies.iter().all(|b| [b.px, b.py, b.a, b.vx, b.vy, b.w].iter().all(|v| v.is_finite()));
    let mut terminated = false;
    if game_over || x < 0.0 || !finite || events.overflow {
        reward = -100.0;
        terminated = true;
    }
    if x > FINISH_X {
        terminated = true;
    }
    StepOut { reward, terminated }
}

impl Env for BipedalWalker {
    const NAME: &'static str = "bipedal_walker";
    const WGSL: &'static [&'static str] = &[];
    // The ground in view (23 edges, two triangles each), the legs (8) and the hull (3).
    const SCENE_SHAPES: usize = 58;
    const OBS_MAX: usize = 24;
    type Params = BipedalWalkerParams;
    type State = BipedalWalkerState;
    // A step is ~20-40 us (180 velocity iterations over five bodies).
    const CPU_GRAIN: usize = 32;

    fn validate(p: &BipedalWalkerParams) -> Result<()> {
        for (key, v) in [("velocity_iterations", p.velocity_iterations), ("position_iterations", p.position_iterations)]
        {
            if v == 0 || v > 10_000 {
                return Err(Error::invalid(key, format!("{v}; expected 1 to 10000")));
            }
        }
        super::check_steps(p.max_episode_steps)
    }

    fn max_episode_steps(p: &BipedalWalkerParams) -> u32 {
        p.max_episode_steps
    }

    fn action_space(_: &BipedalWalkerParams) -> ActionSpace {
        ActionSpace::Box { low: vec![-1.0; 4], high: vec![1.0; 4] }
    }

    fn obs_bounds(_: &BipedalWalkerParams) -> (Vec<f32>, Vec<f32>) {
        let pi = std::f32::consts::PI;
        let mut low = vec![-pi, -5.0, -5.0, -5.0, -pi, -5.0, -pi, -5.0, -0.0, -pi, -5.0, -pi, -5.0, -0.0];
        let mut high = vec![pi, 5.0, 5.0, 5.0, pi, 5.0, pi, 5.0, 5.0, pi, 5.0, pi, 5.0, 5.0];
        low.extend([-1.0; 10]);
        high.extend([1.0; 10]);
        (low, high)
    }

    fn reset(rng: &mut Rng, p: &BipedalWalkerParams) -> BipedalWalkerState {
        Self::reset_with(&Self::draws(rng), p)
    }

    /// `terrain_y`: Gymnasium's 200 course heights; `initial_force`: its first push along x.
    /// What is not given is drawn.
    fn reset_from_options(
        options: &serde_json::Map<String, serde_json::Value>,
        rng: &mut Rng,
        p: &BipedalWalkerParams,
    ) -> Result<BipedalWalkerState> {
        const KEYS: [&str; 2] = ["terrain_y", "initial_force"];
        if let Some(k) = options.keys().find(|k| !KEYS.contains(&k.as_str())) {
            return Err(Error::invalid(
                format!("options.{k}"),
                format!("unknown key; expected one of {}", KEYS.join(", ")),
            ));
        }
        let mut d = Self::draws(rng);
        if let Some(v) = options.get("terrain_y") {
            let bad = || {
                Error::invalid("options.terrain_y", format!("{v}; expected a list of {TERRAIN_LENGTH} finite numbers"))
            };
            let list = v.as_array().ok_or_else(bad)?;
            let ys: Vec<f64> =
                list.iter().map(|x| x.as_f64().filter(|x| x.is_finite())).collect::<Option<_>>().ok_or_else(bad)?;
            if ys.len() != TERRAIN_LENGTH {
                return Err(bad());
            }
            d.terrain = ys;
        }
        if let Some(v) = options.get("initial_force") {
            d.initial_force =
                v.as_f64().filter(|x| x.is_finite() && x.abs() <= INITIAL_RANDOM as f64).ok_or_else(|| {
                    Error::invalid("options.initial_force", format!("{v}; expected a number in [-5, 5]"))
                })? as f32;
        }
        Ok(Self::reset_with(&d, p))
    }

    fn step(s: &mut BipedalWalkerState, action: &[f32], _rng: &mut Rng, p: &BipedalWalkerParams) -> StepOut {
        let dt = (1.0 / FPS) as f32;
        advance(s, action, p, (1.0 / dt) * dt)
    }

    fn observe(s: &BipedalWalkerState, _: &BipedalWalkerParams, out: &mut [f32]) {
        for (o, v) in out.iter_mut().zip(state_obs(s)) {
            *o = v as f32;
        }
    }

    fn draw(s: &BipedalWalkerState, _: &BipedalWalkerParams) -> Scene {
        // A 10 x 10 window, the hull a quarter from the left and 60 % up.
        let (hx, hy) = (s.bodies[0].px, s.bodies[0].py);
        let (x0, y0) = (hx - 2.5, hy - 6.0);
        let mut sc = Scene::new(View::y_up(x0, x0 + 10.0, y0, y0 + 10.0));
        let step = TERRAIN_STEP as f32;
        let first = ((x0 / step).floor().max(0.0) as usize).min(EDGES - 1);
        for i in first..(first + 23).min(EDGES) {
            let (ax, bx) = (terrain_x(i), terrain_x(i + 1));
            let (ay, by) = (s.terrain[i], s.terrain[i + 1]);
            sc.triangle([ax, y0], [bx, y0], [bx, by], 128);
            sc.triangle([ax, y0], [bx, by], [ax, ay], 128);
        }
        let sh = shapes();
        let (lw, lh) = ((LEG_W / 2.0) as f32, (LEG_H / 2.0) as f32);
        for (k, b) in s.bodies[1..].iter().enumerate() {
            let w = if k % 2 == 0 { lw } else { 0.8 * lw };
            sc.rotated_box(b.px, b.py, w, lh, b.qc, b.qs, 192);
        }
        let b = &s.bodies[0];
        let xf = b.xf();
        let world_pt = |v: V2| v2(xf.q.c * v.x - xf.q.s * v.y + xf.p.x, xf.q.s * v.x + xf.q.c * v.y + xf.p.y);
        let poly = &sh.hull;
        let p0 = world_pt(poly.vertices[0]);
        for i in 1..poly.count - 1 {
            let (p1, p2) = (world_pt(poly.vertices[i]), world_pt(poly.vertices[i + 1]));
            sc.triangle([p0.x, p0.y], [p1.x, p1.y], [p2.x, p2.y], 255);
        }
        sc
    }

    fn metric_name() -> Option<&'static str> {
        Some("distance")
    }

    fn metric(s: &BipedalWalkerState) -> f32 {
        ((s.bodies[0].px as f64 - INIT_X) / (FINISH_X - INIT_X)).clamp(0.0, 1.0) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The heights the terrain generator makes: the start pad level, then a drift that stays
    /// near the mean height; every edge a static body of its own.
    #[test]
    fn the_course_starts_level_and_its_edges_are_bodies_of_their_own() {
        let t = generate_terrain(&mut Rng::new(7, 0));
        assert_eq!(t.len(), TERRAIN_LENGTH);
        assert!(t[..=TERRAIN_STARTPAD].iter().all(|&y| (y - TERRAIN_HEIGHT).abs() < 1e-12), "{:?}", &t[..22]);
        assert!(t.iter().any(|&y| (y - TERRAIN_HEIGHT).abs() > 0.05), "the grass drifts");
        assert!(t.iter().all(|&y| (y - TERRAIN_HEIGHT).abs() < 3.0));
        let s = BipedalWalker::reset(&mut Rng::new(7, 0), &BipedalWalkerParams::default());
        let e = edges(&s.terrain);
        assert_eq!((e[0].ground, e[EDGES - 1].ground), (0, EDGES as u32 - 1));
        assert_eq!(e[5].v2, e[6].v1);
    }

    /// Standing still on the start pad: the lidar sees the ground below and ahead at the
    /// distances its geometry gives, the lower legs touch it, and the hull does not fall.
    #[test]
    fn the_walker_stands_on_the_start_pad_and_its_lidar_sees_the_ground() {
        let p = BipedalWalkerParams::default();
        let d = ResetDraws { terrain: vec![TERRAIN_HEIGHT; TERRAIN_LENGTH], initial_force: 0.0 };
        let mut s = BipedalWalker::reset_with(&d, &p);
        let mut rng = Rng::new(0, 0);
        for _ in 0..60 {
            let out = BipedalWalker::step(&mut s, &[0.0; 4], &mut rng, &p);
            assert!(!out.terminated);
        }
        assert_eq!(s.leg_contact, [1, 1], "both feet down");
        let h = s.bodies[0].py as f64 - TERRAIN_HEIGHT;
        // Straight down: the height over the range; the steeper rays meet the flat ground
        // farther along.
        assert!((s.lidar[0] as f64 - h / LIDAR_RANGE).abs() < 1e-4, "{} vs {}", s.lidar[0], h / LIDAR_RANGE);
        for i in 1..10 {
            let a = 1.5 * i as f64 / 10.0;
            let want = (h / a.cos() / LIDAR_RANGE).min(1.0);
            assert!((s.lidar[i] as f64 - want).abs() < 1e-4, "ray {i}: {} vs {want}", s.lidar[i]);
        }
        assert!(s.lidar[9] == 1.0, "the last ray misses within its range");
    }
}
