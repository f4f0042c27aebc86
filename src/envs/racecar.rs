//! `racecar`: a top-down car on a closed track, steering only, sensing the walls by ray casts.
//!
//! Source: a Unity racing game trained with PPO, NEAT, DDPG and DQN (`docs/ENVS.md`): the
//! car always accelerates and the agent only steers (5 discrete steering actions, or one
//! value in [-2, 2], or NEAT's two outputs, right minus left); 5 rays (front, left, right,
//! front-left, front-right) report the distance to the track's edge up to 35 units, or -1
//! when nothing is hit, with the car's velocity; -20 for hitting the wall (the episode
//! ends), +10 a checkpoint, +20 the end of the track, -0.05 every other step; a second track
//! for generalisation; a variant spawning at one of 17 places. The track geometry, the car's
//! kinematics and the pixel view are ours. World units, y up, headings in degrees
//! counter-clockwise from +x.
//!
//! * Actions, `action_mode`: `discrete` `Discrete(5)`, steering `a - 2` (0 = left by 2, 2 =
//!   straight, 4 = right by 2); `continuous` `Box(-2, 2, (1,))`, the steering itself;
//!   `pair` `Box(-1, 1, (2,))`, (left, right) with steering `right - left` (NEAT's two
//!   sigmoid outputs). Steering `s` turns the heading by `-s * turn_rate` degrees (positive
//!   is to the right).
//! * Car: from standstill, the speed grows by `accel` per step up to `max_speed`; it moves
//!   along its heading. A disc of `car_radius` for the walls.
//! * Checkpoints: the track's gates, one at each centre point ([`super::track`]). Passing
//!   the next one forwards: `checkpoint_reward`; the one that completes the last of `laps`
//!   laps: `finish_reward` instead, and the episode ends (terminated).
//! * Wall: the car's centre within `car_radius` of the road's edge: `wall_reward`,
//!   terminated. Rewards of one step add; a step with neither earns `step_reward`.
//! * Start, `spawn`: `start` at gate 0; `fixed17` at one of 17 gates spread evenly (uniform);
//!   `anywhere` at a uniform point of a uniformly drawn segment of the centre line (each gate
//!   the same share of starts, docs/ENVS.md). Heading along the centre line.
//!   Truncated: `max_episode_steps`.
//! * Observation (`len(ray_angles)` + 2): for each ray (angle relative to the heading, positive
//!   to the right) the distance to the first edge it meets, `/ ray_range`, or -1 beyond
//!   the range; then the velocity `(vx, vy) / max_speed`.
//! * Metric: checkpoints passed (a lap is the track's point count: 48 on the built-in ones).
//!
//! Pixels: a car-centred view turned with the car (its heading up), `view` units across,
//! the car a quarter of the frame from the bottom: the road pieces between the gate behind
//! the car and two gates ahead (128), the car (255), elsewhere 0.

use super::track::{MAX_TRACK_POINTS, Track};
use super::{ActionSpace, Env, StepOut};
use crate::error::{Error, Result};
use crate::math::{degrees, radians, sin_cos};
use crate::render::{Scene, View};
use crate::rng::Rng;
use bytemuck::{Pod, Zeroable};
use serde::ser::{SerializeStruct, Serializer};
use serde::{Deserialize, Deserializer, Serialize};

/// Most rays (the GPU's observation holds 8 floats: rays and the velocity).
pub const MAX_RAYS: usize = 6;

/// Which action space the car is steered through.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Steering {
    #[default]
    Discrete,
    Continuous,
    Pair,
}

/// Where an episode starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Spawn {
    #[default]
    Start,
    Fixed17,
    Anywhere,
}

/// The rays' angles in degrees relative to the heading (positive to the right): a list for
/// people, the count and a fixed array for the GPU (`shaders/envs/racecar.wgsl` `Rays`).
#[derive(Clone, Debug, PartialEq)]
pub struct RayAngles(pub Vec<f32>);

impl Serialize for RayAngles {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            return self.0.serialize(s);
        }
        let mut a = [0f32; MAX_RAYS];
        a.iter_mut().zip(&self.0).for_each(|(d, v)| *d = *v);
        let mut t = s.serialize_struct("Rays", 2)?;
        t.serialize_field("count", &(self.0.len() as u32))?;
        t.serialize_field("angle", &a)?;
        t.end()
    }
}

impl<'de> Deserialize<'de> for RayAngles {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        Vec::<f32>::deserialize(d).map(RayAngles)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RaceCarParams {
    /// `"train"`, `"test"`, a track file's path, or an inline `{ width, points }`.
    pub track: Track,
    pub action_mode: Steering,
    pub spawn: Spawn,
    /// Top speed, units per step (at most `car_radius`, so no step jumps a wall).
    pub max_speed: f32,
    /// Speed gained per step.
    pub accel: f32,
    /// Degrees of heading per step per unit of steering.
    pub turn_rate: f32,
    pub car_radius: f32,
    pub ray_range: f32,
    pub ray_angles: RayAngles,
    pub wall_reward: f32,
    pub checkpoint_reward: f32,
    pub finish_reward: f32,
    pub step_reward: f32,
    /// Laps to the end of the track.
    pub laps: u32,
    /// Width of the pixel view in world units.
    pub view: f32,
    pub max_episode_steps: u32,
}

impl Default for RaceCarParams {
    fn default() -> Self {
        Self {
            track: Track::default(),
            action_mode: Steering::Discrete,
            spawn: Spawn::Start,
            max_speed: 2.0,
            accel: 0.1,
            turn_rate: 3.0,
            car_radius: 2.5,
            ray_range: 35.0,
            ray_angles: RayAngles(vec![0.0, -90.0, 90.0, -45.0, 45.0]),
            wall_reward: -20.0,
            checkpoint_reward: 10.0,
            finish_reward: 20.0,
            step_reward: -0.05,
            laps: 1,
            view: 64.0,
            max_episode_steps: 3000,
        }
    }
}

/// GPU mirror: `shaders/envs/racecar.wgsl` `State`, 24 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RaceCarState {
    pub x: f32,
    pub y: f32,
    /// Degrees counter-clockwise from +x, in [-180, 180).
    pub heading: f32,
    pub speed: f32,
    /// The gate to pass next.
    pub next: u32,
    /// Gates passed this episode.
    pub passed: u32,
}
const _: () = assert!(std::mem::size_of::<RaceCarState>() == 24);

pub struct RaceCar;

#[inline(always)]
fn cross(ax: f32, ay: f32, bx: f32, by: f32) -> f32 {
    ax * by - ay * bx
}

/// Squared distance from `(px, py)` to the segment `a-b`.
#[inline(always)]
fn dist2_to_segment(px: f32, py: f32, a: [f32; 2], b: [f32; 2]) -> f32 {
    let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
    let (wx, wy) = (px - a[0], py - a[1]);
    let t = ((wx * ex + wy * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
    let (dx, dy) = (wx - t * ex, wy - t * ey);
    dx * dx + dy * dy
}

/// Distance along the unit ray `(ox, oy) + t (ux, uy)` to the segment `a-b`, or infinity.
/// Whether the ray's line meets the segment is decided by the sides its two end points lie
/// on, not by the segment parameter `s` in [0, 1]: two edge segments share their joint
/// point, and with it that point's side, so a ray through a joint meets one of them
/// (rounded, `s` could fall just outside [0, 1] on both).
#[inline(always)]
fn ray_hit(ox: f32, oy: f32, ux: f32, uy: f32, a: [f32; 2], b: [f32; 2]) -> f32 {
    let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
    let den = cross(ux, uy, ex, ey);
    if den == 0.0 {
        return f32::INFINITY;
    }
    let (wx, wy) = (a[0] - ox, a[1] - oy);
    let side_a = cross(ux, uy, wx, wy);
    let side_b = cross(ux, uy, b[0] - ox, b[1] - oy);
    let t = cross(wx, wy, ex, ey) / den;
    let meets = (side_a <= 0.0 && side_b >= 0.0) || (side_a >= 0.0 && side_b <= 0.0);
    if t >= 0.0 && meets { t } else { f32::INFINITY }
}

/// The smallest distance between two consecutive gates (segments that do not meet, so the
/// least of their end points' distances to the other), and the first gate of that pair.
fn gate_gap(t: &Track) -> (f32, usize) {
    let n = t.len();
    let mut best = (f32::INFINITY, 0);
    for g in 0..n {
        let (l0, r0, l1, r1) = (t.left[g], t.right[g], t.left[(g + 1) % n], t.right[(g + 1) % n]);
        let d2 = dist2_to_segment(l0[0], l0[1], l1, r1)
            .min(dist2_to_segment(r0[0], r0[1], l1, r1))
            .min(dist2_to_segment(l1[0], l1[1], l0, r0))
            .min(dist2_to_segment(r1[0], r1[1], l0, r0));
        if d2.sqrt() < best.0 {
            best = (d2.sqrt(), g);
        }
    }
    best
}

/// Does the move `p -> q` cross gate `g` (left to right edge point) forwards? Division-free,
/// so both backends take the same decision from the same inputs.
#[inline(always)]
fn crosses_gate(p: [f32; 2], q: [f32; 2], l: [f32; 2], r: [f32; 2]) -> bool {
    let (mx, my) = (q[0] - p[0], q[1] - p[1]);
    let (ex, ey) = (r[0] - l[0], r[1] - l[1]);
    let (wx, wy) = (l[0] - p[0], l[1] - p[1]);
    // Forwards: the gate runs from the left edge to the right one, so the move crosses it
    // with cross(m, e) < 0; then t = cross(w, e) / den in (0, 1] and u = cross(w, m) / den
    // in [0, 1].
    let den = cross(mx, my, ex, ey);
    let cw = cross(wx, wy, ex, ey);
    let cu = cross(wx, wy, mx, my);
    den < 0.0 && cw < 0.0 && cw >= den && cu <= 0.0 && cu >= den
}

fn steering(action: &[f32], p: &RaceCarParams) -> f32 {
    match p.action_mode {
        Steering::Discrete => action[0] - 2.0,
        Steering::Continuous => action[0],
        Steering::Pair => action[1] - action[0],
    }
}

/// The heading of centre segment `g -> g + 1`, in degrees.
fn segment_heading(t: &Track, g: usize) -> f32 {
    let (a, b) = (t.center[g], t.center[(g + 1) % t.len()]);
    degrees(crate::math::atan2(b[1] - a[1], b[0] - a[0]))
}

impl RaceCar {
    /// Does the car at `(x, y)` touch a wall?
    fn hits_wall(x: f32, y: f32, p: &RaceCarParams) -> bool {
        let t = &p.track;
        let n = t.len();
        let mut d2 = f32::INFINITY;
        for i in 0..n {
            let j = if i + 1 == n { 0 } else { i + 1 };
            d2 = d2.min(dist2_to_segment(x, y, t.left[i], t.left[j]));
            d2 = d2.min(dist2_to_segment(x, y, t.right[i], t.right[j]));
        }
        d2 < p.car_radius * p.car_radius
    }

    /// For each ray (`ray_angles`, degrees from the heading) the distance to the first edge
    /// it meets, `/ ray_range`, or -1, into `out`. One pass over the edges: those farther
    /// than the range (and a unit to spare) cannot be hit within it and skip the rays.
    fn rays(s: &RaceCarState, p: &RaceCarParams, out: &mut [f32]) {
        let angles = &p.ray_angles.0;
        let mut dirs = [(0.0f32, 0.0f32); MAX_RAYS];
        for (d, a) in dirs.iter_mut().zip(angles) {
            let (uy, ux) = sin_cos(radians(s.heading - a));
            *d = (ux, uy);
        }
        let dirs = &dirs[..angles.len()];
        let reach2 = (p.ray_range + 1.0) * (p.ray_range + 1.0);
        let mut best = [f32::INFINITY; MAX_RAYS];
        let t = &p.track;
        let n = t.len();
        for i in 0..n {
            let j = if i + 1 == n { 0 } else { i + 1 };
            for (a, b) in [(t.left[i], t.left[j]), (t.right[i], t.right[j])] {
                if dist2_to_segment(s.x, s.y, a, b) <= reach2 {
                    for (bst, &(ux, uy)) in best.iter_mut().zip(dirs) {
                        *bst = bst.min(ray_hit(s.x, s.y, ux, uy, a, b));
                    }
                }
            }
        }
        for (o, b) in out.iter_mut().zip(&best[..angles.len()]) {
            *o = if *b <= p.ray_range { b / p.ray_range } else { -1.0 };
        }
    }
}

impl Env for RaceCar {
    const NAME: &'static str = "racecar";
    const WGSL: &'static [&'static str] = &[crate::shaders::RACECAR];
    type Params = RaceCarParams;
    type State = RaceCarState;

    fn validate(p: &RaceCarParams) -> Result<()> {
        super::check_positive(&[
            ("max_speed", p.max_speed),
            ("accel", p.accel),
            ("turn_rate", p.turn_rate),
            ("car_radius", p.car_radius),
            ("ray_range", p.ray_range),
            ("view", p.view),
        ])?;
        super::check_finite(&[
            ("wall_reward", p.wall_reward),
            ("checkpoint_reward", p.checkpoint_reward),
            ("finish_reward", p.finish_reward),
            ("step_reward", p.step_reward),
        ])?;
        if p.max_speed > p.car_radius {
            return Err(Error::invalid(
                "max_speed",
                format!(
                    "{}; expected <= car_radius ({}): a faster car could pass through a wall",
                    p.max_speed, p.car_radius
                ),
            ));
        }
        if p.car_radius >= 0.5 * p.track.width {
            return Err(Error::invalid(
                "car_radius",
                format!("{}; expected < half the track's width ({})", p.car_radius, 0.5 * p.track.width),
            ));
        }
        let rays = &p.ray_angles.0;
        if rays.is_empty() || rays.len() > MAX_RAYS {
            return Err(Error::invalid("ray_angles", format!("{} angles; expected 1 to {MAX_RAYS}", rays.len())));
        }
        if let Some(a) = rays.iter().find(|a| !(a.is_finite() && (-180.0..=180.0).contains(*a))) {
            return Err(Error::invalid("ray_angles", format!("{a}; expected angles in [-180, 180] degrees")));
        }
        // The gates passed are counted in a u32 (both backends).
        if p.laps == 0 || p.laps.checked_mul(p.track.len() as u32).is_none() {
            return Err(Error::invalid(
                "laps",
                format!(
                    "{}; expected 1 to {} (laps times the track's {} gates must fit a u32)",
                    p.laps,
                    u32::MAX / p.track.len() as u32,
                    p.track.len()
                ),
            ));
        }
        // A step tests only the next gate, so it must not be able to cross two: consecutive
        // gates must lie farther apart than the car moves in a step.
        let (gap, g) = gate_gap(&p.track);
        if p.max_speed >= gap {
            return Err(Error::invalid(
                "max_speed",
                format!(
                    "{}; expected < {gap}, the gap between the track's gates {g} and {} (a faster car \
                     could cross both in one step)",
                    p.max_speed,
                    (g + 1) % p.track.len()
                ),
            ));
        }
        if p.spawn == Spawn::Fixed17 && p.track.len() < 17 {
            return Err(Error::invalid(
                "spawn",
                format!("\"fixed17\" needs a track of at least 17 points; this one has {}", p.track.len()),
            ));
        }
        debug_assert!(p.track.len() <= MAX_TRACK_POINTS);
        super::check_steps(p.max_episode_steps)
    }

    fn max_episode_steps(p: &RaceCarParams) -> u32 {
        p.max_episode_steps
    }

    fn action_space(p: &RaceCarParams) -> ActionSpace {
        match p.action_mode {
            Steering::Discrete => ActionSpace::Discrete(5),
            Steering::Continuous => ActionSpace::Box { low: vec![-2.0], high: vec![2.0] },
            Steering::Pair => ActionSpace::Box { low: vec![-1.0; 2], high: vec![1.0; 2] },
        }
    }

    fn obs_bounds(p: &RaceCarParams) -> (Vec<f32>, Vec<f32>) {
        let k = p.ray_angles.0.len() + 2;
        (vec![-1.0; k], vec![1.0; k])
    }

    fn reset(rng: &mut Rng, p: &RaceCarParams) -> RaceCarState {
        let t = &p.track;
        let n = t.len();
        let (g, frac) = match p.spawn {
            Spawn::Start => (0, 0.0),
            Spawn::Fixed17 => {
                let k = ((rng.uniform() * 17.0) as usize).min(16);
                (k * n / 17, 0.0)
            }
            Spawn::Anywhere => {
                let g = ((rng.uniform() * n as f32) as usize).min(n - 1);
                (g, rng.uniform())
            }
        };
        let (a, b) = (t.center[g], t.center[(g + 1) % n]);
        RaceCarState {
            x: a[0] + frac * (b[0] - a[0]),
            y: a[1] + frac * (b[1] - a[1]),
            heading: segment_heading(t, g),
            speed: 0.0,
            next: ((g + 1) % n) as u32,
            passed: 0,
        }
    }

    fn step(s: &mut RaceCarState, action: &[f32], _rng: &mut Rng, p: &RaceCarParams) -> StepOut {
        let t = &p.track;
        let n = t.len() as u32;
        s.heading = super::wrap180(s.heading - steering(action, p) * p.turn_rate);
        s.speed = (s.speed + p.accel).min(p.max_speed);
        let (sn, cs) = sin_cos(radians(s.heading));
        let from = [s.x, s.y];
        s.x += s.speed * cs;
        s.y += s.speed * sn;
        let (mut reward, mut terminated, mut event) = (0.0, false, false);
        let g = s.next as usize;
        if crosses_gate(from, [s.x, s.y], t.left[g], t.right[g]) {
            s.passed += 1;
            s.next = if s.next + 1 == n { 0 } else { s.next + 1 };
            event = true;
            if s.passed >= p.laps * n {
                reward += p.finish_reward;
                terminated = true;
            } else {
                reward += p.checkpoint_reward;
            }
        }
        if Self::hits_wall(s.x, s.y, p) {
            reward += p.wall_reward;
            terminated = true;
            event = true;
        }
        if !event {
            reward = p.step_reward;
        }
        StepOut { reward, terminated }
    }

    fn observe(s: &RaceCarState, p: &RaceCarParams, out: &mut [f32]) {
        let k = p.ray_angles.0.len();
        Self::rays(s, p, &mut out[..k]);
        let (sn, cs) = sin_cos(radians(s.heading));
        let v = s.speed / p.max_speed;
        out[k] = v * cs;
        out[k + 1] = v * sn;
    }

    fn scalar_names(_: &RaceCarParams) -> &'static [&'static str] {
        &["speed"]
    }

    fn scalar_bounds(_: &RaceCarParams) -> (Vec<f32>, Vec<f32>) {
        (vec![0.0], vec![1.0])
    }

    /// The speed over its maximum: a frame centred on the car shows it only as the track's
    /// motion between stacked frames.
    fn scalars(s: &RaceCarState, p: &RaceCarParams, out: &mut [f32]) {
        out[0] = s.speed / p.max_speed;
    }

    fn draw(s: &RaceCarState, p: &RaceCarParams) -> Scene {
        let v = p.view;
        let mut sc = Scene::new(View::y_up(-0.5 * v, 0.5 * v, -0.25 * v, 0.75 * v));
        let (sn, cs) = sin_cos(radians(s.heading));
        // World to the car's frame: (right, forward).
        let local = |q: [f32; 2]| {
            let (dx, dy) = (q[0] - s.x, q[1] - s.y);
            [dx * sn - dy * cs, dx * cs + dy * sn]
        };
        let t = &p.track;
        let n = t.len();
        for k in 0..3 {
            let i = (s.next as usize + n - 1 + k) % n;
            let j = (i + 1) % n;
            let (l0, r0, r1, l1) = (local(t.left[i]), local(t.right[i]), local(t.right[j]), local(t.left[j]));
            sc.triangle(l0, r0, r1, 128);
            sc.triangle(l0, r1, l1, 128);
        }
        let r = p.car_radius;
        sc.rect(-0.6 * r, -r, 0.6 * r, r, 255);
        sc
    }

    fn metric_name() -> Option<&'static str> {
        Some("checkpoints")
    }

    fn metric(s: &RaceCarState) -> f32 {
        s.passed as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on_straight() -> (RaceCarParams, RaceCarState) {
        // A long rectangle with cut corners: the car on its bottom side, heading +x, in the
        // middle of the road.
        let pts = [
            [0.0, 0.0],
            [100.0, 0.0],
            [200.0, 0.0],
            [230.0, 30.0],
            [230.0, 70.0],
            [200.0, 100.0],
            [100.0, 100.0],
            [0.0, 100.0],
            [-30.0, 70.0],
            [-30.0, 30.0],
        ];
        let p = RaceCarParams { track: Track::new(None, 20.0, &pts).unwrap(), ..Default::default() };
        let s = RaceCarState { x: 50.0, y: 0.0, heading: 0.0, speed: 2.0, next: 1, passed: 0 };
        (p, s)
    }

    /// The rays see the edges 10 units to each side, the 45-degree ones sqrt(2) x 10, the
    /// front one nothing within 35 units (-1); the velocity follows the heading.
    #[test]
    fn rays_measure_the_distance_to_the_edges() {
        let (p, s) = on_straight();
        let mut o = [0.0; 7];
        RaceCar::observe(&s, &p, &mut o);
        let d = 10.0 / 35.0;
        let want = [-1.0, d, d, d * std::f32::consts::SQRT_2, d * std::f32::consts::SQRT_2, 1.0, 0.0];
        for (g, w) in o.iter().zip(want) {
            assert!((g - w).abs() < 1e-5, "{o:?}");
        }
    }

    /// Driving straight passes the gate at x = 100 (+10, the next gate is 2), otherwise
    /// -0.05 a step; steering right by 2 for long enough meets the wall (-20, terminated).
    #[test]
    fn checkpoints_pay_and_walls_end_the_episode() {
        let (p, mut s) = on_straight();
        let mut rng = Rng::new(1, 0);
        let mut rewards = Vec::new();
        for _ in 0..30 {
            rewards.push(RaceCar::step(&mut s, &[2.0], &mut rng, &p).reward);
        }
        assert_eq!((s.next, s.passed), (2, 1));
        assert_eq!(rewards.iter().filter(|&&r| r == 10.0).count(), 1);
        assert!(rewards.iter().all(|&r| r == 10.0 || r == -0.05), "{rewards:?}");
        let mut end = None;
        for k in 0..40 {
            let out = RaceCar::step(&mut s, &[4.0], &mut rng, &p);
            if out.terminated {
                end = Some((k, out.reward));
                break;
            }
        }
        let (_, r) = end.expect("steering right hits the wall");
        assert!(r <= -20.0, "{r}");
        assert!(s.y < -10.0 + p.car_radius + 1e-3, "{s:?}");
    }

    /// A gate passed backwards does not count; the last gate of the last lap pays the finish
    /// reward and ends the episode; the continuous and pair forms steer the same way.
    #[test]
    fn laps_finish_and_backwards_gates_do_not_count() {
        let (mut p, _) = on_straight();
        let mut rng = Rng::new(1, 0);
        let mut s = RaceCarState { x: 102.0, y: 0.0, heading: -180.0, speed: 2.0, next: 1, passed: 0 };
        RaceCar::step(&mut s, &[2.0], &mut rng, &p);
        assert_eq!((s.next, s.passed), (1, 0), "backwards over gate 1");
        let n = p.track.len() as u32;
        let mut s = RaceCarState { x: 99.0, y: 0.0, heading: 0.0, speed: 2.0, next: 1, passed: n - 1 };
        let out = RaceCar::step(&mut s, &[2.0], &mut rng, &p);
        assert_eq!((out.reward, out.terminated, RaceCar::metric(&s)), (20.0, true, n as f32));
        p.laps = 2;
        let mut s = RaceCarState { x: 99.0, y: 0.0, heading: 0.0, speed: 2.0, next: 1, passed: n - 1 };
        let out = RaceCar::step(&mut s, &[2.0], &mut rng, &p);
        assert_eq!((out.reward, out.terminated), (10.0, false));
        let mut turned = Vec::new();
        for (mode, a) in
            [(Steering::Discrete, vec![3.0]), (Steering::Continuous, vec![1.0]), (Steering::Pair, vec![0.0, 1.0])]
        {
            p.action_mode = mode;
            let mut s = RaceCarState { x: 50.0, y: 0.0, heading: 0.0, speed: 2.0, next: 1, passed: 0 };
            RaceCar::step(&mut s, &a, &mut rng, &p);
            turned.push(s.heading);
        }
        assert_eq!(turned, [-3.0, -3.0, -3.0]);
    }

    /// A ray aimed at the joint of two edge segments, whose far points lie on either side of
    /// it, meets one of them: 200,000 random joints, none missed (deciding by the segment
    /// parameter `s` in [0, 1] missed about 1 % of them).
    #[test]
    fn a_ray_through_a_joint_of_two_edges_meets_one() {
        let mut rng = Rng::new(7, 0);
        let mut misses = 0;
        for _ in 0..200_000 {
            let j = [rng.range(-500.0, 500.0), rng.range(-500.0, 500.0)];
            let a = [j[0] + rng.range(-30.0, 30.0), j[1] + rng.range(-30.0, 30.0)];
            let c = [j[0] + rng.range(-30.0, 30.0), j[1] + rng.range(-30.0, 30.0)];
            let (angle, d) = (rng.range(0.0, std::f32::consts::TAU), rng.range(1.0, 35.0));
            let o = [j[0] - d * angle.cos(), j[1] - d * angle.sin()];
            let l = crate::math::length(j[0] - o[0], j[1] - o[1]);
            let (ux, uy) = ((j[0] - o[0]) / l, (j[1] - o[1]) / l);
            let sides = cross(ux, uy, a[0] - o[0], a[1] - o[1]) * cross(ux, uy, c[0] - o[0], c[1] - o[1]);
            if sides < 0.0 && ray_hit(o[0], o[1], ux, uy, a, j).min(ray_hit(o[0], o[1], ux, uy, j, c)) == f32::INFINITY
            {
                misses += 1;
            }
        }
        assert_eq!(misses, 0);
    }

    #[test]
    fn spawns_start_on_the_centre_line() {
        let mut p = RaceCarParams::default();
        let n = p.track.len();
        let s = RaceCar::reset(&mut Rng::new(3, 0), &p);
        assert_eq!((s.x, s.y, s.next, s.speed), (p.track.center[0][0], p.track.center[0][1], 1, 0.0));
        p.spawn = Spawn::Fixed17;
        let gates: std::collections::BTreeSet<u32> =
            (0..400).map(|k| RaceCar::reset(&mut Rng::new(k, 0), &p).next).collect();
        assert_eq!(gates.len(), 17, "{gates:?}");
        p.spawn = Spawn::Anywhere;
        for k in 0..200 {
            let s = RaceCar::reset(&mut Rng::new(k, 0), &p);
            assert!(!RaceCar::hits_wall(s.x, s.y, &p) && (s.next as usize) < n);
        }
    }

    /// A regular polygon of `n` points on a circle of radius `r`, counter-clockwise.
    fn polygon(n: usize, r: f32) -> Vec<[f32; 2]> {
        (0..n)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / n as f32;
                [r * a.cos(), r * a.sin()]
            })
            .collect()
    }

    #[test]
    fn params_out_of_range_name_the_key() {
        let err = |f: fn(&mut RaceCarParams)| {
            let mut p = RaceCarParams::default();
            f(&mut p);
            RaceCar::validate(&p).unwrap_err().to_string()
        };
        assert!(err(|p| p.ray_angles = RayAngles(vec![0.0; 7])).contains("ray_angles"));
        assert!(err(|p| p.ray_angles = RayAngles(vec![])).contains("ray_angles"));
        assert!(err(|p| p.ray_angles = RayAngles(vec![0.0, 200.0])).contains("ray_angles"));
        assert!(err(|p| p.max_speed = 5.0).contains("max_speed"));
        assert!(err(|p| p.ray_range = 0.0).contains("ray_range"));
        assert!(err(|p| p.car_radius = 20.0).contains("car_radius"));
        assert!(err(|p| p.laps = 0).contains("laps"));
        assert!(err(|p| p.laps = u32::MAX / 40).contains("laps times the track's 48 gates"));
        // A circle of 100 points 1.26 apart: a car at max_speed 2 could cross two gates a step.
        let e = err(|p| p.track = Track::new(None, 30.0, &polygon(100, 20.0)).unwrap());
        assert!(e.contains("max_speed") && e.contains("the gap between the track's gates"), "{e}");
        assert!(
            err(|p| {
                p.track = Track::new(None, 2.0, &polygon(6, 10.0)).unwrap();
                p.car_radius = 0.5;
                p.max_speed = 0.5;
                p.spawn = Spawn::Fixed17;
            })
            .contains("fixed17")
        );
        RaceCar::validate(&RaceCarParams::default()).unwrap();
    }
}
