//! `dino`: the offline-browser dinosaur runner.
//!
//! Source: the NEAT dinosaur game of the rocket-games blog series (after Chrome's offline
//! runner); see `docs/ENVS.md`.
//!
//! * World 600 x 150, y down, ground at `ground_y`; the player stands at `player_x`.
//!   Heights below are measured *up* from the ground.
//! * Actions: `Discrete(3)`: 0 nothing, 1 jump (only on the ground), 2 duck (only on the
//!   ground; holds while the action is repeated, stands up otherwise).
//! * Obstacles scroll from the right, at most 4 alive: `low` ones span heights
//!   `[0, low_height]` (jump them), `high` ones `[high_bottom, high_bottom + high_height]`
//!   (duck under them). A standing player is `player_height` tall, a ducking one
//!   `duck_height`. The defaults make both types avoidable and neither trick avoid both:
//!   ducking (20) passes under a high obstacle (from 25) but not a low one (35); a jump
//!   peaks near 88, above a low obstacle (35) but never over a high one (105), which a
//!   standing or jumping player hits. Obstacles come `gap_min_steps` steps of scrolling plus
//!   up to `gap_extra` units apart; the scroll speed starts at 6 units/step and rises by
//!   `speed_increase` per step up to `max_speed`.
//! * Observation (4, or 7 with `rich_obs`):
//!
//!   | index | meaning | bounds |
//!   |---|---|---|
//!   | 0 | player height / 100 | [0, 1] |
//!   | 1 | ducking flag | [0, 1] |
//!   | 2 | (next obstacle x - player's front) / W; 1 when none is ahead | [-0.1, 1] |
//!   | 3 | next obstacle type: 1 low, 0 high (1 when none is ahead) | [0, 1] |
//!   | 4 | (rich) scroll speed / max_speed | [0, 1] |
//!   | 5, 6 | (rich) the same two for the obstacle after the next | as 2, 3 |
//!
//! * Reward: +0.1 per step alive; -1 on the collision step, which terminates.
//! * Start: on the ground, speed 6, the first obstacle at x uniform in [300, 600).
//! * Truncated: 10000 steps (the source stopped at a fitness of 1000 = 10000 steps).
//! * Pixels: player 255, low obstacles 128, high obstacles 192, ground line 64.

use super::{ActionSpace, Env, StepOut};
use crate::error::{Error, Result};
use crate::render::{Scene, View};
use crate::rng::Rng;
use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};

/// Obstacle slots in the state.
pub const SLOTS: usize = 4;
const NONE: u32 = 0;
const LOW: u32 = 1;
const HIGH: u32 = 2;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DinoParams {
    pub width: f32,
    pub height: f32,
    pub ground_y: f32,
    pub player_x: f32,
    pub player_width: f32,
    pub player_height: f32,
    pub duck_height: f32,
    /// Upward velocity of a jump (units/step).
    pub jump_velocity: f32,
    /// Subtracted from the vertical velocity each step in the air.
    pub gravity: f32,
    pub start_speed: f32,
    pub speed_increase: f32,
    pub max_speed: f32,
    pub low_height: f32,
    pub low_width_min: f32,
    pub low_width_max: f32,
    pub high_bottom: f32,
    pub high_height: f32,
    pub high_width_min: f32,
    pub high_width_max: f32,
    /// Probability that a new obstacle is high.
    pub high_prob: f32,
    /// Minimum gap between obstacles, in steps of scrolling at the current speed.
    pub gap_min_steps: f32,
    /// Extra gap, uniform in [0, gap_extra) world units.
    pub gap_extra: f32,
    /// Add speed and the obstacle after the next to the observation (7 instead of 4).
    pub rich_obs: bool,
    pub max_episode_steps: u32,
}

impl Default for DinoParams {
    fn default() -> Self {
        Self {
            width: 600.0,
            height: 150.0,
            ground_y: 130.0,
            player_x: 50.0,
            player_width: 20.0,
            player_height: 40.0,
            duck_height: 20.0,
            jump_velocity: 10.0,
            gravity: 0.6,
            start_speed: 6.0,
            speed_increase: 0.001,
            max_speed: 13.0,
            low_height: 35.0,
            low_width_min: 15.0,
            low_width_max: 25.0,
            high_bottom: 25.0,
            high_height: 80.0,
            high_width_min: 20.0,
            high_width_max: 30.0,
            high_prob: 0.5,
            gap_min_steps: 40.0,
            gap_extra: 300.0,
            rich_obs: false,
            max_episode_steps: 10_000,
        }
    }
}

/// GPU mirror: `shaders/envs/dino.wgsl` `State`, 68 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DinoState {
    /// Height of the player's feet above the ground.
    pub player_h: f32,
    /// Vertical velocity, up.
    pub vy: f32,
    pub ducking: u32,
    pub speed: f32,
    /// Scrolling left until the next obstacle spawns.
    pub next_gap: f32,
    pub obs_x: [f32; SLOTS],
    pub obs_w: [f32; SLOTS],
    /// 0 none, 1 low, 2 high.
    pub obs_kind: [u32; SLOTS],
}
const _: () = assert!(std::mem::size_of::<DinoState>() == 68);

pub struct Dino;

fn spawn(s: &mut DinoState, x: f32, rng: &mut Rng, p: &DinoParams) {
    let high = rng.uniform() < p.high_prob;
    let u = rng.uniform();
    let w = if high {
        p.high_width_min + u * (p.high_width_max - p.high_width_min)
    } else {
        p.low_width_min + u * (p.low_width_max - p.low_width_min)
    };
    if let Some(i) = s.obs_kind.iter().position(|&k| k == NONE) {
        s.obs_x[i] = x;
        s.obs_w[i] = w;
        s.obs_kind[i] = if high { HIGH } else { LOW };
    }
    s.next_gap = s.speed * p.gap_min_steps + p.gap_extra * rng.uniform();
}

/// One obstacle as the observation sees it.
#[derive(Clone, Copy)]
struct Ahead {
    found: bool,
    x: f32,
    kind: u32,
}

/// The next two obstacles ahead of the player's back edge, nearest first (the earlier slot
/// on a tie). Kept as values, not slot indices, and chosen by selects, so that the lane
/// step's loop reads no slot at a per-lane index (a gather, which AVX2 code does not use).
#[inline(always)]
fn ahead(s: &DinoState, p: &DinoParams) -> [Ahead; 2] {
    let none = Ahead { found: false, x: 0.0, kind: NONE };
    let (mut first, mut second) = (none, none);
    for i in 0..SLOTS {
        let here = Ahead { found: true, x: s.obs_x[i], kind: s.obs_kind[i] };
        let passed = s.obs_kind[i] == NONE || s.obs_x[i] + s.obs_w[i] <= p.player_x;
        let live = !passed;
        let nearest = live && (!first.found || here.x < first.x);
        let next = live && !nearest && (!second.found || here.x < second.x);
        second = if nearest {
            first
        } else if next {
            here
        } else {
            second
        };
        first = if nearest { here } else { first };
    }
    [first, second]
}

/// The dino's step; `SPAWN = false` leaves out the rare spawn of an obstacle (the only
/// draws) and reports whether it was due instead (see [`Env::advance`]).
#[inline(always)]
fn step_with<const SPAWN: bool>(s: &mut DinoState, action: &[f32], rng: &mut Rng, p: &DinoParams) -> (StepOut, bool) {
    // The (checked, whole) action compared as a float: as an integer it is a saturating
    // convert, which AVX2 code does lane by lane.
    let a = action[0];
    let on_ground = s.player_h <= 0.0;
    s.ducking = (on_ground && a == 2.0) as u32;
    if on_ground && a == 1.0 {
        s.vy = p.jump_velocity;
    }
    if s.vy != 0.0 || s.player_h > 0.0 {
        s.player_h += s.vy;
        s.vy -= p.gravity;
        if s.player_h <= 0.0 {
            s.player_h = 0.0;
            s.vy = 0.0;
        }
    }

    for i in 0..SLOTS {
        if s.obs_kind[i] != NONE {
            s.obs_x[i] -= s.speed;
            if s.obs_x[i] + s.obs_w[i] < 0.0 {
                s.obs_kind[i] = NONE;
            }
        }
    }
    s.next_gap -= s.speed;
    let due = s.next_gap <= 0.0;
    if SPAWN && due {
        spawn(s, p.width, rng, p);
    }
    s.speed = (s.speed + p.speed_increase).min(p.max_speed);

    let top = s.player_h + if s.ducking != 0 { p.duck_height } else { p.player_height };
    let (x0, x1) = (p.player_x, p.player_x + p.player_width);
    let mut hit = false;
    for i in 0..SLOTS {
        let (low, high) = (s.obs_kind[i] == LOW, s.obs_kind[i] == HIGH);
        let (b0, b1) = if low { (0.0, p.low_height) } else { (p.high_bottom, p.high_bottom + p.high_height) };
        hit |= (low || high) && s.obs_x[i] < x1 && s.obs_x[i] + s.obs_w[i] > x0 && s.player_h < b1 && b0 < top;
    }
    (StepOut { reward: if hit { -1.0 } else { 0.1 }, terminated: hit }, due && !SPAWN)
}

impl Env for Dino {
    const NAME: &'static str = "dino";
    const WGSL: &'static [&'static str] = &[crate::shaders::DINO];
    type Params = DinoParams;
    type State = DinoState;
    const LANE_STEP: bool = true;

    fn validate(p: &DinoParams) -> Result<()> {
        super::check_positive(&[
            ("width", p.width),
            ("height", p.height),
            ("ground_y", p.ground_y),
            ("player_width", p.player_width),
            ("player_height", p.player_height),
            ("duck_height", p.duck_height),
            ("jump_velocity", p.jump_velocity),
            ("gravity", p.gravity),
            ("start_speed", p.start_speed),
            ("max_speed", p.max_speed),
            ("low_height", p.low_height),
            ("low_width_min", p.low_width_min),
            ("high_height", p.high_height),
            ("high_width_min", p.high_width_min),
            ("gap_min_steps", p.gap_min_steps),
        ])?;
        if p.low_width_max < p.low_width_min || p.high_width_max < p.high_width_min {
            return Err(Error::invalid("low_width_max / high_width_max", "expected max >= min"));
        }
        if !(0.0..=1.0).contains(&p.high_prob) {
            return Err(Error::invalid("high_prob", format!("{}; expected a probability in [0, 1]", p.high_prob)));
        }
        if !(p.speed_increase >= 0.0 && p.gap_extra >= 0.0 && p.high_bottom >= 0.0 && p.player_x >= 0.0) {
            return Err(Error::invalid("speed_increase / gap_extra / high_bottom / player_x", "expected values >= 0"));
        }
        if p.duck_height > p.player_height {
            return Err(Error::invalid("duck_height", "expected at most player_height"));
        }
        super::check_steps(p.max_episode_steps)
    }

    fn max_episode_steps(p: &DinoParams) -> u32 {
        p.max_episode_steps
    }

    fn action_space(_: &DinoParams) -> ActionSpace {
        ActionSpace::Discrete(3)
    }

    fn obs_bounds(p: &DinoParams) -> (Vec<f32>, Vec<f32>) {
        let (mut lo, mut hi) = (vec![0.0, 0.0, -0.1, 0.0], vec![1.0, 1.0, 1.0, 1.0]);
        if p.rich_obs {
            lo.extend([0.0, -0.1, 0.0]);
            hi.extend([1.0, 1.0, 1.0]);
        }
        (lo, hi)
    }

    fn obs_dim(p: &DinoParams) -> usize {
        if p.rich_obs { 7 } else { 4 }
    }

    fn reset(rng: &mut Rng, p: &DinoParams) -> DinoState {
        let mut s = DinoState::zeroed();
        s.speed = p.start_speed;
        let x = p.width * rng.range(0.5, 1.0);
        spawn(&mut s, x, rng, p);
        s
    }

    #[inline(always)]
    fn step(s: &mut DinoState, action: &[f32], rng: &mut Rng, p: &DinoParams) -> StepOut {
        step_with::<true>(s, action, rng, p).0
    }

    /// The step up to an obstacle's spawn (see [`step_with`]).
    #[inline(always)]
    fn advance(s: &mut DinoState, action: &[f32], rng: &mut Rng, p: &DinoParams) -> (StepOut, bool) {
        step_with::<false>(s, action, rng, p)
    }

    #[inline(always)]
    fn observe(s: &DinoState, p: &DinoParams, out: &mut [f32]) {
        let front = p.player_x + p.player_width;
        let describe = |o: Ahead| {
            if o.found { ((o.x - front) / p.width, (o.kind == LOW) as u32 as f32) } else { (1.0, 1.0) }
        };
        let [next, after] = ahead(s, p);
        out[0] = s.player_h / 100.0;
        out[1] = s.ducking as f32;
        (out[2], out[3]) = describe(next);
        if p.rich_obs {
            out[4] = s.speed / p.max_speed;
            (out[5], out[6]) = describe(after);
        }
    }

    fn draw(s: &DinoState, p: &DinoParams) -> Scene {
        let mut sc = Scene::new(View::screen(p.width, p.height));
        let g = p.ground_y;
        sc.rect(0.0, g, p.width, g + 3.0, 64);
        for i in 0..SLOTS {
            let (b0, b1, level) = match s.obs_kind[i] {
                LOW => (0.0, p.low_height, 128),
                HIGH => (p.high_bottom, p.high_bottom + p.high_height, 192),
                _ => continue,
            };
            sc.rect(s.obs_x[i], g - b1, s.obs_x[i] + s.obs_w[i], g - b0, level);
        }
        let h = if s.ducking != 0 { p.duck_height } else { p.player_height };
        sc.rect(p.player_x, g - s.player_h - h, p.player_x + p.player_width, g - s.player_h, 255);
        sc
    }
}
