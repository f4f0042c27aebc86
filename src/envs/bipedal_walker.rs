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
use crate::physics::{self, Body, Contact, Edge, Joint, JointDef, Polygon, StaticPolygon, V2, World, v2};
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
/// Most obstacle polygons a hardcore course holds: from point 20 on, each obstacle follows at
/// least 5 grass points; a staircase (up to 4 polygons) spans 12-16 points, a pit (2) 5-6, a
/// stump (1) 1-2: staircases give the most, 4 per 17 points, 44 begun in 180.
pub const MAX_OBSTACLES: usize = 48;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BipedalWalkerParams {
    /// The hardcore course (`BipedalWalkerHardcore-v3`): stumps, stairs and pits.
    pub hardcore: bool,
    /// Box2D's iteration counts per step (Gymnasium: 6 * 30 and 2 * 30).
    pub velocity_iterations: u32,
    pub position_iterations: u32,
    /// Truncation; 0: the course's own (1600, hardcore 2000: Gymnasium's TimeLimits).
    pub max_episode_steps: u32,
}

impl Default for BipedalWalkerParams {
    fn default() -> Self {
        Self { hardcore: false, velocity_iterations: 180, position_iterations: 60, max_episode_steps: 0 }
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
    #[serde(with = "big_array")]
    pub terrain: [f32; TERRAIN_LENGTH],
    /// The hardcore course's obstacle polygons, four points (x, y) each, in creation order.
    #[serde(with = "big_array")]
    pub obstacles: [[f32; 8]; MAX_OBSTACLES],
    pub n_obstacles: u32,
    /// The lidar's fractions after the last step.
    pub lidar: [f32; 10],
    pub next_stamp: u32,
    /// Gymnasium's previous shaping (an f64) as the sum of two f32s.
    pub prev_shaping: [f32; 2],
    /// 1 before Gymnasium's first shaping exists (the reset step).
    pub first: u32,
    /// Each lower leg's `ground_contact`, as the contact listener leaves it.
    pub leg_contact: [u32; 2],
    pub _pad: [u32; 2],
}

/// serde for arrays longer than 32 (the course) as sequences.
mod big_array {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    pub fn serialize<S: Serializer, T: Serialize, const N: usize>(a: &[T; N], s: S) -> Result<S::Ok, S::Error> {
        a.as_slice().serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>, T: Deserialize<'de>, const N: usize>(
        d: D,
    ) -> Result<[T; N], D::Error> {
        let v = Vec::<T>::deserialize(d)?;
        let n = v.len();
        v.try_into().map_err(|_| serde::de::Error::custom(format!("{n} entries; expected {N}")))
    }
}

/// The draws a reset takes: the course's heights (Gymnasium's `terrain_y`), the hardcore
/// course's obstacle polygons (four points each, in creation order) and the first push.
#[derive(Clone, Debug, PartialEq)]
pub struct ResetDraws {
    pub terrain: Vec<f64>,
    pub obstacles: Vec<[[f64; 2]; 4]>,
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
        let knee = |upper: usize| JointDef {
            body_a: upper,
            body_b: upper + 1,
            local_anchor_a: v2(0.0, (-LEG_H / 2.0) as f32),
            local_anchor_b: v2(0.0, (LEG_H / 2.0) as f32),
            // The two parts of a leg start at the same angle.
            reference_angle: 0.0,
            enable_limit: true,
            lower_angle: -1.6,
            upper_angle: -0.1,
            enable_motor: true,
            max_motor_torque: MOTORS_TORQUE,
        };
        Shapes { hull, leg, lower, joints: [hip(1, -1.0), knee(1), hip(3, 1.0), knee(3)] }
    })
}

/// The course's fixtures in Gymnasium's creation order, each a static body of its own: the
/// obstacle polygons (friction 2.5), then the edges (friction 2.5).
pub fn terrain_fixtures(s: &BipedalWalkerState) -> (Vec<StaticPolygon>, [Edge; EDGES]) {
    let n = s.n_obstacles as usize;
    let polygons: Vec<StaticPolygon> = s.obstacles[..n]
        .iter()
        .enumerate()
        .map(|(k, o)| {
            let pts: [V2; 4] = std::array::from_fn(|j| v2(o[2 * j], o[2 * j + 1]));
            StaticPolygon { shape: Polygon::from_points(&pts, 0.0, FRICTION, 0.0), ground: k as u32 }
        })
        .collect();
    let edges = std::array::from_fn(|i| Edge {
        v1: v2(terrain_x(i), s.terrain[i]),
        v2: v2(terrain_x(i + 1), s.terrain[i + 1]),
        friction: FRICTION,
        restitution: 0.0,
        ground: (n + i) as u32,
    });
    (polygons, edges)
}

fn terrain_x(i: usize) -> f32 {
    (i as f64 * TERRAIN_STEP) as f32
}

/// `np_random.integers(lo, hi)` from gpugym's draws.
fn integers(rng: &mut Rng, lo: u32, hi: u32) -> u32 {
    lo + rng.next_u32() % (hi - lo)
}

/// Gymnasium's `_generate_terrain`, with gpugym's draws: the course's heights and (hardcore)
/// its obstacle polygons. From the start pad on, the grass's slope relaxes toward the mean
/// height and drifts by a uniform draw in [-1, 1] / 30 a point; after each stretch of 5-9
/// points the normal course keeps a point level, the hardcore one builds a stump (1-2 steps
/// square), a staircase (3-4 steps of 4, up or down) or a pit (3-4 steps wide, 4 deep, with
/// walls), then grass again.
pub fn generate_terrain(rng: &mut Rng, hardcore: bool) -> (Vec<f64>, Vec<[[f64; 2]; 4]>) {
    const GRASS: u32 = 0;
    const STUMP: u32 = 1;
    const STAIRS: u32 = 2;
    const PIT: u32 = 3;
    const STATES: u32 = 4;
    let ts = TERRAIN_STEP;
    let mut state = GRASS;
    let mut velocity = 0.0f64;
    let mut y = TERRAIN_HEIGHT;
    let mut counter = TERRAIN_STARTPAD as u32;
    let mut oneshot = false;
    let (mut stair_steps, mut stair_width, mut stair_height) = (0u32, 0u32, 0.0f64);
    let mut original_y = 0.0f64;
    let mut out = Vec::with_capacity(TERRAIN_LENGTH);
    let mut polys = Vec::new();
    for i in 0..TERRAIN_LENGTH {
        let x = i as f64 * ts;
        if state == GRASS && !oneshot {
            let sign = if TERRAIN_HEIGHT - y > 0.0 {
                1.0
            } else if TERRAIN_HEIGHT - y < 0.0 {
                -1.0
            } else {
                0.0
            };
            velocity = 0.8 * velocity + 0.01 * sign;
            if i > TERRAIN_STARTPAD {
                velocity += rng.range(-1.0, 1.0) as f64 / SCALE;
            }
            y += velocity;
        } else if state == PIT && oneshot {
            counter = integers(rng, 3, 5);
            let poly = [[x, y], [x + ts, y], [x + ts, y - 4.0 * ts], [x, y - 4.0 * ts]];
            polys.push(poly);
            polys.push(poly.map(|[px, py]| [px + ts * counter as f64, py]));
            counter += 2;
            original_y = y;
        } else if state == PIT && !oneshot {
            y = original_y;
            if counter > 1 {
                y -= 4.0 * ts;
            }
        } else if state == STUMP && oneshot {
            counter = integers(rng, 1, 3);
            let c = counter as f64;
            polys.push([[x, y], [x + c * ts, y], [x + c * ts, y + c * ts], [x, y + c * ts]]);
        } else if state == STAIRS && oneshot {
            stair_height = if rng.uniform() > 0.5 { 1.0 } else { -1.0 };
            stair_width = integers(rng, 4, 5);
            stair_steps = integers(rng, 3, 5);
            original_y = y;
            let w = stair_width as f64;
            for k in 0..stair_steps {
                let k = k as f64;
                polys.push([
                    [x + (k * w) * ts, y + (k * stair_height) * ts],
                    [x + ((1.0 + k) * w) * ts, y + (k * stair_height) * ts],
                    [x + ((1.0 + k) * w) * ts, y + (-1.0 + k * stair_height) * ts],
                    [x + (k * w) * ts, y + (-1.0 + k * stair_height) * ts],
                ]);
            }
            counter = stair_steps * stair_width;
        } else if state == STAIRS && !oneshot {
            let s = (stair_steps * stair_width) as f64 - counter as f64 - stair_height;
            let n = s / stair_width as f64;
            y = original_y + (n * stair_height) * ts;
        }
        oneshot = false;
        out.push(y);
        counter -= 1;
        if counter == 0 {
            counter = integers(rng, TERRAIN_GRASS / 2, TERRAIN_GRASS);
            if state == GRASS && hardcore {
                state = integers(rng, 1, STATES);
            } else {
                state = GRASS;
            }
            oneshot = true;
        }
    }
    (out, polys)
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
        for (o, poly) in s.obstacles.iter_mut().zip(&d.obstacles) {
            for (j, [x, y]) in poly.iter().enumerate() {
                (o[2 * j], o[2 * j + 1]) = (*x as f32, *y as f32);
            }
        }
        s.n_obstacles = d.obstacles.len().min(MAX_OBSTACLES) as u32;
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
        let (polygons, edges) = terrain_fixtures(&s);
        let joints = sh.joints;
        let world = world(&polygons, &edges, &joints, p);
        let BipedalWalkerState { bodies, contacts, next_stamp, .. } = &mut s;
        physics::find_new_contacts(&world, bodies, contacts, next_stamp);
        advance(&mut s, &[0.0; 4], p, 0.0);
        s
    }

    /// Gymnasium's draws from gpugym's RNG (f32 uniforms).
    pub fn draws(rng: &mut Rng, p: &BipedalWalkerParams) -> ResetDraws {
        let (terrain, obstacles) = generate_terrain(rng, p.hardcore);
        ResetDraws { terrain, obstacles, initial_force: rng.range(-INITIAL_RANDOM, INITIAL_RANDOM) }
    }
}

fn world<'a>(
    polygons: &'a [StaticPolygon],
    edges: &'a [Edge; EDGES],
    joints: &'a [JointDef; 4],
    p: &BipedalWalkerParams,
) -> World<'a> {
    static BODY_SHAPES: OnceLock<[&'static Polygon; 5]> = OnceLock::new();
    let sh = shapes();
    let body_shapes = BODY_SHAPES.get_or_init(|| [&sh.hull, &sh.leg, &sh.lower, &sh.leg, &sh.lower]);
    World {
        shapes: body_shapes,
        polygons,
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

/// Gymnasium's lidar: 10 rays from the hull's origin, each clipped at the closest fixture.
fn lidar(s: &BipedalWalkerState, polygons: &[StaticPolygon], edges: &[Edge]) -> [f32; 10] {
    let (px, py) = (s.bodies[0].px, s.bodies[0].py);
    std::array::from_fn(|i| {
        let a = 1.5 * i as f64 / 10.0;
        let p2 = v2((px as f64 + a.sin() * LIDAR_RANGE) as f32, (py as f64 - a.cos() * LIDAR_RANGE) as f32);
        physics::ray_cast_closest(polygons, edges, v2(px, py), p2)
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
    let (polygons, edges) = terrain_fixtures(s);
    let world = world(&polygons, &edges, &joints, p);
    let BipedalWalkerState { bodies, joints: js, contacts, next_stamp, .. } = s;
    let events = physics::step(&world, bodies, js, contacts, dt_ratio, next_stamp);
    let game_over = events.begin & 1 != 0;
    for (leg, &b) in LOWER.iter().enumerate() {
        let bit = 1 << b;
        if events.touch_set & bit != 0 {
            s.leg_contact[leg] = (events.touch & bit != 0) as u32;
        }
    }
    s.lidar = lidar(s, &polygons, &edges);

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
    // The ground in view (19 edges, two triangles each), 6 obstacles (12), the legs (8) and
    // the hull (3).
    const SCENE_SHAPES: usize = 61;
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
        Ok(())
    }

    fn max_episode_steps(p: &BipedalWalkerParams) -> u32 {
        match (p.max_episode_steps, p.hardcore) {
            (0, false) => 1600,
            (0, true) => 2000,
            (n, _) => n,
        }
    }

    fn action_space(_: &BipedalWalkerParams) -> ActionSpace {
        ActionSpace::Box { low: vec![-1.0; 4], high: vec![1.0; 4] }
    }

    /// Gymnasium declares +-pi for the hull's angle and +-5 for the velocities and joint
    /// speeds, and its own env leaves those bounds (a falling hull turns past pi); nothing in
    /// the physics bounds them, so they are unbounded here. The joint angles stay near their
    /// limits, the contacts and lidar fractions in [0, 1].
    fn obs_bounds(_: &BipedalWalkerParams) -> (Vec<f32>, Vec<f32>) {
        let (pi, inf) = (std::f32::consts::PI, f32::INFINITY);
        let mut low = vec![-inf, -inf, -inf, -inf, -pi, -inf, -pi, -inf, -0.0, -pi, -inf, -pi, -inf, -0.0];
        let mut high = vec![inf, inf, inf, inf, pi, inf, pi, inf, 1.0, pi, inf, pi, inf, 1.0];
        low.extend([-1.0; 10]);
        high.extend([1.0; 10]);
        (low, high)
    }

    fn reset(rng: &mut Rng, p: &BipedalWalkerParams) -> BipedalWalkerState {
        Self::reset_with(&Self::draws(rng, p), p)
    }

    /// `terrain_y`: Gymnasium's 200 course heights; `obstacles`: the hardcore course's polygons
    /// (lists of four `[x, y]` points, in creation order); `initial_force`: its first push
    /// along x. What is not given is drawn.
    fn reset_from_options(
        options: &serde_json::Map<String, serde_json::Value>,
        rng: &mut Rng,
        p: &BipedalWalkerParams,
    ) -> Result<BipedalWalkerState> {
        const KEYS: [&str; 3] = ["terrain_y", "obstacles", "initial_force"];
        if let Some(k) = options.keys().find(|k| !KEYS.contains(&k.as_str())) {
            return Err(Error::invalid(
                format!("options.{k}"),
                format!("unknown key; expected one of {}", KEYS.join(", ")),
            ));
        }
        let mut d = Self::draws(rng, p);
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
        if let Some(v) = options.get("obstacles") {
            let bad = || {
                Error::invalid(
                    "options.obstacles",
                    format!("{v}; expected a list of at most {MAX_OBSTACLES} polygons of four [x, y] points"),
                )
            };
            let list = v.as_array().filter(|l| l.len() <= MAX_OBSTACLES).ok_or_else(bad)?;
            let mut polys = Vec::with_capacity(list.len());
            for poly in list {
                let pts = poly.as_array().filter(|p| p.len() == 4).ok_or_else(bad)?;
                let mut out = [[0.0f64; 2]; 4];
                for (o, pt) in out.iter_mut().zip(pts) {
                    let xy = pt.as_array().filter(|q| q.len() == 2).ok_or_else(bad)?;
                    for (c, q) in o.iter_mut().zip(xy) {
                        *c = q.as_f64().filter(|x| x.is_finite()).ok_or_else(bad)?;
                    }
                }
                polys.push(out);
            }
            d.obstacles = polys;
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
        // An 8 x 8 window, the hull a quarter from the left and 60 % up.
        let (hx, hy) = (s.bodies[0].px, s.bodies[0].py);
        let (x0, y0) = (hx - 2.0, hy - 4.8);
        let mut sc = Scene::new(View::y_up(x0, x0 + 8.0, y0, y0 + 8.0));
        let step = TERRAIN_STEP as f32;
        let first = ((x0 / step).floor().max(0.0) as usize).min(EDGES - 1);
        for i in first..(first + 19).min(EDGES) {
            let (ax, bx) = (terrain_x(i), terrain_x(i + 1));
            let (ay, by) = (s.terrain[i], s.terrain[i + 1]);
            sc.triangle([ax, y0], [bx, y0], [bx, by], 128);
            sc.triangle([ax, y0], [bx, by], [ax, ay], 128);
        }
        // The obstacles in view (at most 6 drawn: the scene's room).
        let in_view = |o: &&[f32; 8]| o.iter().step_by(2).any(|&x| x >= x0 - 2.0 && x <= x0 + 10.0);
        for o in s.obstacles[..s.n_obstacles as usize].iter().filter(in_view).take(6) {
            sc.triangle([o[0], o[1]], [o[2], o[3]], [o[4], o[5]], 128);
            sc.triangle([o[0], o[1]], [o[4], o[5]], [o[6], o[7]], 128);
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
        let (t, obstacles) = generate_terrain(&mut Rng::new(7, 0), false);
        assert!(obstacles.is_empty());
        assert_eq!(t.len(), TERRAIN_LENGTH);
        assert!(t[..=TERRAIN_STARTPAD].iter().all(|&y| (y - TERRAIN_HEIGHT).abs() < 1e-12), "{:?}", &t[..22]);
        assert!(t.iter().any(|&y| (y - TERRAIN_HEIGHT).abs() > 0.05), "the grass drifts");
        assert!(t.iter().all(|&y| (y - TERRAIN_HEIGHT).abs() < 3.0));
        let s = BipedalWalker::reset(&mut Rng::new(7, 0), &BipedalWalkerParams::default());
        let (_, e) = terrain_fixtures(&s);
        assert_eq!((e[0].ground, e[EDGES - 1].ground), (0, EDGES as u32 - 1));
        assert_eq!(e[5].v2, e[6].v1);
    }

    /// The hardcore course: obstacles on every course, never more than the state holds; a
    /// walker on it steps without a non-finite state.
    #[test]
    fn hardcore_courses_hold_their_obstacles() {
        let p = BipedalWalkerParams { hardcore: true, ..BipedalWalkerParams::default() };
        let mut most = 0;
        for seed in 0..300 {
            let (t, obstacles) = generate_terrain(&mut Rng::new(seed, 0), true);
            assert!(!obstacles.is_empty() && t.len() == TERRAIN_LENGTH);
            most = most.max(obstacles.len());
            assert!(t.iter().all(|y| y.is_finite()), "seed {seed}");
        }
        assert!((8..=MAX_OBSTACLES).contains(&most), "{most}");
        assert_eq!(BipedalWalker::max_episode_steps(&p), 2000);
        let mut s = BipedalWalker::reset(&mut Rng::new(3, 0), &p);
        assert!(s.n_obstacles > 0);
        let mut draws = Rng::new(9, 1);
        for _ in 0..300 {
            let a: Vec<f32> = (0..4).map(|_| draws.range(-1.0, 1.0)).collect();
            if BipedalWalker::step(&mut s, &a, &mut draws, &p).terminated {
                break;
            }
            assert!(s.bodies.iter().all(|b| b.px.is_finite() && b.py.is_finite()));
        }
    }

    /// A stump under the walker's feet: the lower legs stand on the polygon (their contacts are
    /// with fixture 0, the obstacle), the ground below is not touched, and the lidar straight
    /// down meets the stump's top.
    #[test]
    fn the_walker_stands_on_a_stump() {
        let p = BipedalWalkerParams { hardcore: true, ..BipedalWalkerParams::default() };
        // The ground half a unit below where the feet start, the stump's top there, wide
        // enough for the hull's drift as the unpowered legs fold.
        let (x0, x1, top, ground) = (INIT_X - 1.5, INIT_X + 2.5, TERRAIN_HEIGHT, TERRAIN_HEIGHT - 0.5);
        let stump = [[x0, ground], [x1, ground], [x1, top], [x0, top]];
        let d = ResetDraws { terrain: vec![ground; TERRAIN_LENGTH], obstacles: vec![stump], initial_force: 0.0 };
        let mut s = BipedalWalker::reset_with(&d, &p);
        let mut rng = Rng::new(0, 0);
        for _ in 0..80 {
            assert!(!BipedalWalker::step(&mut s, &[0.0; 4], &mut rng, &p).terminated);
        }
        assert_eq!(s.leg_contact, [1, 1]);
        let touching: Vec<(u32, u32)> =
            s.contacts.iter().filter(|c| c.live == 1 && c.touching == 1).map(|c| (c.edge, c.body)).collect();
        assert!(!touching.is_empty() && touching.iter().all(|&(f, _)| f == 0), "{touching:?}");
        let h = s.bodies[0].py as f64 - top;
        assert!(s.bodies[0].px < x1 as f32, "the hull is over the stump");
        assert!((s.lidar[0] as f64 - h / LIDAR_RANGE).abs() < 1e-4, "{} vs {}", s.lidar[0], h / LIDAR_RANGE);
    }

    /// Standing still on the start pad: the lidar sees the ground below and ahead at the
    /// distances its geometry gives, the lower legs touch it, and the hull does not fall.
    #[test]
    fn the_walker_stands_on_the_start_pad_and_its_lidar_sees_the_ground() {
        let p = BipedalWalkerParams::default();
        let d = ResetDraws { terrain: vec![TERRAIN_HEIGHT; TERRAIN_LENGTH], obstacles: Vec::new(), initial_force: 0.0 };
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
