//! `assault`: the Atari write-up's second game: a cannon at the bottom against a mothership's
//! small ships, with a cannon that overheats.
//!
//! Source: the Atari write-up (its Assault section, `docs/ENVS.md`): the cannon moves left and
//! right along the bottom and shoots upwards; a mothership at the top deploys small ships that
//! descend, move and fire at the cannon; four lives; firing heats the cannon and overheating
//! costs a life; the score counts the small ships destroyed; difficulty grows with the
//! levels. The field, speeds and scripts are ours (not the ROM's): world units, y down, a
//! 160 x 160 field (the score area left out).
//!
//! * Actions: `Discrete(4)`: 0 NOOP, 1 FIRE (upwards), 2 RIGHT, 3 LEFT (the write-up's); with
//!   `full_actions = true`, `Discrete(6)` adds 4 RIGHTFIRE and 5 LEFTFIRE: a shot along the
//!   ground to that side, the only one that hits a crawler (below).
//! * Cannon: `cannon_speed` per step, inside the field. One upward shot (and one side shot) in
//!   flight at a time; a shot fired adds `heat_per_shot`, every step cools `cool_per_step`;
//!   heat reaching 1 costs a life and resets to 0.
//! * Mothership: sweeps along the top, invulnerable; every `spawn_interval` steps it deploys a
//!   small ship (up to 3 at once) on the first of 4 rows, heading a random way.
//! * Small ships: cross their row at `ship_speed` (+ `ship_speed_per_level` per level), turn
//!   at the sides, drop a row every `hop_interval` steps; each holds at most one bullet in
//!   flight and fires with probability `fire_prob` (+ `fire_prob_per_level` per level) a
//!   step; a bullet that meets the cannon costs a life. With `full_actions`, a ship that hops
//!   off the last row lands and crawls toward the cannon, and costs a life if it reaches it.
//! * Levels: every `ships_per_level` ships destroyed. Reward: +1 per ship destroyed (Atari
//!   gives points per ship; we count ships), plus `life_penalty` (0) per life lost. Terminated at 0 lives; truncated at
//!   `max_episode_steps`. Metric: `ships` destroyed.
//! * Observation (23): cannon x (centred, / 80), heat, lives / 4, mothership x (centred,
//!   / 80); per ship slot: alive, x relative to the cannon / 160, y / 160; per ship bullet slot:
//!   in flight, x relative to the cannon / 160, y / 160; the upward shot in flight.
//!
//! Pixels: background 0, mothership 128, ships 192, cannon and shots 255; heat and lives are
//! not drawn (the write-up's reason for its hybrid model).

use super::{ActionSpace, Env, StepOut};
use crate::error::{Error, Result};
use crate::render::{Scene, View};
use crate::rng::Rng;
use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};

/// The field's side, in world units (y down).
pub const FIELD: f32 = 160.0;
/// Ship slots (and their bullets).
pub const SHIPS: usize = 3;
const ROWS: [f32; 4] = [45.0, 70.0, 95.0, 120.0];
const CANNON_Y: f32 = 148.0;
const CANNON_HALF_W: f32 = 6.0;
const CANNON_HALF_H: f32 = 4.0;
const SHIP_HALF_W: f32 = 7.0;
const SHIP_HALF_H: f32 = 4.0;
const SHOT_HALF_W: f32 = 1.5;
const SHOT_HALF_H: f32 = 3.0;
const MOTHER_Y: f32 = 18.0;
const MOTHER_HALF_W: f32 = 16.0;
const MOTHER_HALF_H: f32 = 6.0;
const MOTHER_SPEED: f32 = 1.0;
const CRAWL_SPEED: f32 = 1.0;
const LIVES: u32 = 4;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AssaultParams {
    /// The six actions (side shots, crawling ships) instead of the write-up's four.
    pub full_actions: bool,
    pub cannon_speed: f32,
    /// The upward shot's speed (the side shot's too).
    pub shot_speed: f32,
    /// The ships' bullets' speed.
    pub bullet_speed: f32,
    pub heat_per_shot: f32,
    pub cool_per_step: f32,
    pub spawn_interval: u32,
    pub hop_interval: u32,
    pub ship_speed: f32,
    pub ship_speed_per_level: f32,
    pub fire_prob: f32,
    pub fire_prob_per_level: f32,
    pub ships_per_level: u32,
    /// Reward added when a life is lost (0: the game's own score; a negative value tells a
    /// learner what a life is worth, as Atari agents' episodic-life training does).
    pub life_penalty: f32,
    pub max_episode_steps: u32,
}

impl Default for AssaultParams {
    fn default() -> Self {
        Self {
            full_actions: false,
            cannon_speed: 3.0,
            shot_speed: 6.0,
            bullet_speed: 3.0,
            heat_per_shot: 0.12,
            cool_per_step: 0.01,
            spawn_interval: 40,
            hop_interval: 90,
            ship_speed: 1.0,
            ship_speed_per_level: 0.25,
            fire_prob: 0.01,
            fire_prob_per_level: 0.005,
            ships_per_level: 10,
            life_penalty: 0.0,
            max_episode_steps: 10_000,
        }
    }
}

/// GPU mirror: `shaders/envs/assault.wgsl` `State`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AssaultState {
    pub cannon_x: f32,
    pub heat: f32,
    pub lives: u32,
    pub level: u32,
    /// Ships destroyed this episode (the metric) and on this level.
    pub destroyed: u32,
    pub level_count: u32,
    pub mother_x: f32,
    pub mother_dir: f32,
    pub spawn_timer: u32,
    /// Per ship slot: 0 empty, 1 flying, 2 crawling.
    pub ship: [u32; SHIPS],
    pub ship_x: [f32; SHIPS],
    pub ship_y: [f32; SHIPS],
    pub ship_dir: [f32; SHIPS],
    pub ship_row: [u32; SHIPS],
    pub ship_timer: [u32; SHIPS],
    pub bullet: [u32; SHIPS],
    pub bullet_x: [f32; SHIPS],
    pub bullet_y: [f32; SHIPS],
    pub shot: u32,
    pub shot_x: f32,
    pub shot_y: f32,
    pub side: u32,
    pub side_x: f32,
    pub side_dir: f32,
}

pub struct Assault;

fn ship_speed(s: &AssaultState, p: &AssaultParams) -> f32 {
    p.ship_speed + p.ship_speed_per_level * s.level as f32
}

fn fire_prob(s: &AssaultState, p: &AssaultParams) -> f32 {
    (p.fire_prob + p.fire_prob_per_level * s.level as f32).min(1.0)
}

/// A ship destroyed: its slot frees, the counts and the level move on.
fn destroy(s: &mut AssaultState, k: usize, p: &AssaultParams) {
    s.ship[k] = 0;
    s.destroyed += 1;
    s.level_count += 1;
    if s.level_count >= p.ships_per_level {
        s.level += 1;
        s.level_count = 0;
    }
}

impl Env for Assault {
    const NAME: &'static str = "assault";
    const WGSL: &'static [&'static str] = &[crate::shaders::ASSAULT];
    // Mothership, 3 ships, cannon, 2 shots, 3 bullets.
    const SCENE_SHAPES: usize = 10;
    const OBS_MAX: usize = 23;
    type Params = AssaultParams;
    type State = AssaultState;

    fn validate(p: &AssaultParams) -> Result<()> {
        super::check_positive(&[
            ("cannon_speed", p.cannon_speed),
            ("shot_speed", p.shot_speed),
            ("bullet_speed", p.bullet_speed),
            ("heat_per_shot", p.heat_per_shot),
            ("ship_speed", p.ship_speed),
        ])?;
        // A shot or bullet faster than a ship is tall could step over it unseen.
        for (key, v) in [("shot_speed", p.shot_speed), ("bullet_speed", p.bullet_speed)] {
            if v > 2.0 * (SHIP_HALF_H + SHOT_HALF_H) {
                return Err(Error::invalid(
                    key,
                    format!("{v}; expected at most {}", 2.0 * (SHIP_HALF_H + SHOT_HALF_H)),
                ));
            }
        }
        for (key, v) in [
            ("cool_per_step", p.cool_per_step),
            ("ship_speed_per_level", p.ship_speed_per_level),
            ("fire_prob", p.fire_prob),
            ("fire_prob_per_level", p.fire_prob_per_level),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(key, format!("{v}; expected a finite value >= 0")));
            }
        }
        if !(p.life_penalty.is_finite() && p.life_penalty <= 0.0) {
            return Err(Error::invalid("life_penalty", format!("{}; expected a finite value <= 0", p.life_penalty)));
        }
        if p.fire_prob > 1.0 {
            return Err(Error::invalid("fire_prob", format!("{}; expected a probability in [0, 1]", p.fire_prob)));
        }
        for (key, v) in [
            ("spawn_interval", p.spawn_interval),
            ("hop_interval", p.hop_interval),
            ("ships_per_level", p.ships_per_level),
        ] {
            if v == 0 {
                return Err(Error::invalid(key, "0; expected >= 1"));
            }
        }
        super::check_steps(p.max_episode_steps)
    }

    fn max_episode_steps(p: &AssaultParams) -> u32 {
        p.max_episode_steps
    }

    fn action_space(p: &AssaultParams) -> ActionSpace {
        ActionSpace::Discrete(if p.full_actions { 6 } else { 4 })
    }

    fn obs_bounds(_: &AssaultParams) -> (Vec<f32>, Vec<f32>) {
        let mut lo = vec![-1.0, 0.0, 0.0, -1.0];
        let mut hi = vec![1.0, 1.0, 1.0, 1.0];
        for _ in 0..2 * SHIPS {
            lo.extend([0.0, -1.0, 0.0]);
            hi.extend([1.0, 1.0, 1.1]);
        }
        lo.push(0.0);
        hi.push(1.0);
        (lo, hi)
    }

    fn reset(rng: &mut Rng, p: &AssaultParams) -> AssaultState {
        let mut s = AssaultState::zeroed();
        s.cannon_x = 0.5 * FIELD;
        s.lives = LIVES;
        s.mother_x = 0.5 * FIELD;
        s.mother_dir = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
        s.spawn_timer = p.spawn_interval - 1;
        s
    }

    fn step(s: &mut AssaultState, action: &[f32], rng: &mut Rng, p: &AssaultParams) -> StepOut {
        // The step's draws, always taken in this order: a deployed ship's heading, then each
        // slot's fire.
        let u_dir = rng.uniform();
        let mut u_fire = [0.0f32; SHIPS];
        for u in u_fire.iter_mut() {
            *u = rng.uniform();
        }
        let a = action[0] as u32;
        let mv = match a {
            2 => 1.0,
            3 => -1.0,
            _ => 0.0,
        };
        s.cannon_x = (s.cannon_x + mv * p.cannon_speed).clamp(CANNON_HALF_W, FIELD - CANNON_HALF_W);
        s.heat = (s.heat - p.cool_per_step).max(0.0);
        let mut lost = false;
        if a == 1 && s.shot == 0 {
            (s.shot, s.shot_x, s.shot_y) = (1, s.cannon_x, CANNON_Y - CANNON_HALF_H - SHOT_HALF_H);
            s.heat += p.heat_per_shot;
        }
        if (a == 4 || a == 5) && s.side == 0 {
            let dir = if a == 4 { 1.0 } else { -1.0 };
            (s.side, s.side_x, s.side_dir) = (1, s.cannon_x + dir * CANNON_HALF_W, dir);
            s.heat += p.heat_per_shot;
        }
        if s.heat >= 1.0 {
            lost = true;
        }
        let mut reward = 0.0;
        // The shots.
        if s.shot == 1 {
            s.shot_y -= p.shot_speed;
            if s.shot_y < -SHOT_HALF_H {
                s.shot = 0;
            }
            for k in 0..SHIPS {
                if s.shot == 1
                    && s.ship[k] == 1
                    && (s.shot_x - s.ship_x[k]).abs() <= SHIP_HALF_W + SHOT_HALF_W
                    && (s.shot_y - s.ship_y[k]).abs() <= SHIP_HALF_H + SHOT_HALF_H
                {
                    s.shot = 0;
                    destroy(s, k, p);
                    reward += 1.0;
                }
            }
        }
        if s.side == 1 {
            s.side_x += s.side_dir * p.shot_speed;
            if !(-SHOT_HALF_W..=FIELD + SHOT_HALF_W).contains(&s.side_x) {
                s.side = 0;
            }
            for k in 0..SHIPS {
                if s.side == 1 && s.ship[k] == 2 && (s.side_x - s.ship_x[k]).abs() <= SHIP_HALF_W + SHOT_HALF_W {
                    s.side = 0;
                    destroy(s, k, p);
                    reward += 1.0;
                }
            }
        }
        // The mothership and its deployments.
        s.mother_x += s.mother_dir * MOTHER_SPEED;
        if s.mother_x < MOTHER_HALF_W || s.mother_x > FIELD - MOTHER_HALF_W {
            s.mother_dir = -s.mother_dir;
            s.mother_x = s.mother_x.clamp(MOTHER_HALF_W, FIELD - MOTHER_HALF_W);
        }
        s.spawn_timer += 1;
        if s.spawn_timer >= p.spawn_interval
            && let Some(k) = (0..SHIPS).find(|&k| s.ship[k] == 0)
        {
            s.spawn_timer = 0;
            s.ship[k] = 1;
            (s.ship_x[k], s.ship_y[k], s.ship_row[k], s.ship_timer[k]) = (s.mother_x, ROWS[0], 0, 0);
            s.ship_dir[k] = if u_dir < 0.5 { -1.0 } else { 1.0 };
        }
        // The ships: their moves, hops, landings and fire.
        let speed = ship_speed(s, p);
        let prob = fire_prob(s, p);
        for k in 0..SHIPS {
            if s.ship[k] == 2 {
                let d = s.cannon_x - s.ship_x[k];
                s.ship_x[k] += d.clamp(-CRAWL_SPEED, CRAWL_SPEED);
                if (s.cannon_x - s.ship_x[k]).abs() <= CANNON_HALF_W + SHIP_HALF_W {
                    s.ship[k] = 0;
                    lost = true;
                }
                continue;
            }
            if s.ship[k] == 0 {
                continue;
            }
            s.ship_x[k] += s.ship_dir[k] * speed;
            if s.ship_x[k] < SHIP_HALF_W || s.ship_x[k] > FIELD - SHIP_HALF_W {
                s.ship_dir[k] = -s.ship_dir[k];
                s.ship_x[k] = s.ship_x[k].clamp(SHIP_HALF_W, FIELD - SHIP_HALF_W);
            }
            s.ship_timer[k] += 1;
            if s.ship_timer[k] >= p.hop_interval {
                s.ship_timer[k] = 0;
                if (s.ship_row[k] as usize) < ROWS.len() - 1 {
                    s.ship_row[k] += 1;
                    s.ship_y[k] = ROWS[s.ship_row[k] as usize];
                } else if p.full_actions {
                    s.ship[k] = 2;
                    s.ship_y[k] = CANNON_Y;
                }
            }
            if s.ship[k] == 1 && s.bullet[k] == 0 && u_fire[k] < prob {
                (s.bullet[k], s.bullet_x[k], s.bullet_y[k]) = (1, s.ship_x[k], s.ship_y[k] + SHIP_HALF_H);
            }
        }
        // The ships' bullets.
        for k in 0..SHIPS {
            if s.bullet[k] == 0 {
                continue;
            }
            s.bullet_y[k] += p.bullet_speed;
            if (s.bullet_x[k] - s.cannon_x).abs() <= CANNON_HALF_W + SHOT_HALF_W
                && (s.bullet_y[k] - CANNON_Y).abs() <= CANNON_HALF_H + SHOT_HALF_H
            {
                s.bullet[k] = 0;
                lost = true;
            } else if s.bullet_y[k] > FIELD + SHOT_HALF_H {
                s.bullet[k] = 0;
            }
        }
        // A life lost (at most one a step): the heat resets, the bullets in flight go.
        if lost {
            reward += p.life_penalty;
            s.lives -= 1;
            s.heat = 0.0;
            s.bullet = [0; SHIPS];
        }
        StepOut { reward, terminated: s.lives == 0 }
    }

    fn observe(s: &AssaultState, _: &AssaultParams, out: &mut [f32]) {
        let h = 0.5 * FIELD;
        out[0] = (s.cannon_x - h) / h;
        out[1] = s.heat;
        out[2] = s.lives as f32 / LIVES as f32;
        out[3] = (s.mother_x - h) / h;
        for k in 0..SHIPS {
            let alive = s.ship[k] != 0;
            out[4 + 3 * k] = alive as u32 as f32;
            out[5 + 3 * k] = if alive { (s.ship_x[k] - s.cannon_x) / FIELD } else { 0.0 };
            out[6 + 3 * k] = if alive { s.ship_y[k] / FIELD } else { 0.0 };
            let flying = s.bullet[k] != 0;
            out[13 + 3 * k] = flying as u32 as f32;
            out[14 + 3 * k] = if flying { (s.bullet_x[k] - s.cannon_x) / FIELD } else { 0.0 };
            out[15 + 3 * k] = if flying { s.bullet_y[k] / FIELD } else { 0.0 };
        }
        out[22] = s.shot as f32;
    }

    fn draw(s: &AssaultState, _: &AssaultParams) -> Scene {
        let mut sc = Scene::new(View::screen(FIELD, FIELD));
        let rect = |sc: &mut Scene, x: f32, y: f32, hw: f32, hh: f32, level: u8| {
            sc.rect(x - hw, y - hh, x + hw, y + hh, level)
        };
        rect(&mut sc, s.mother_x, MOTHER_Y, MOTHER_HALF_W, MOTHER_HALF_H, 128);
        for k in 0..SHIPS {
            if s.ship[k] != 0 {
                rect(&mut sc, s.ship_x[k], s.ship_y[k], SHIP_HALF_W, SHIP_HALF_H, 192);
            }
        }
        rect(&mut sc, s.cannon_x, CANNON_Y, CANNON_HALF_W, CANNON_HALF_H, 255);
        if s.shot == 1 {
            rect(&mut sc, s.shot_x, s.shot_y, SHOT_HALF_W, SHOT_HALF_H, 255);
        }
        if s.side == 1 {
            rect(&mut sc, s.side_x, CANNON_Y, SHOT_HALF_H, SHOT_HALF_W, 255);
        }
        for k in 0..SHIPS {
            if s.bullet[k] != 0 {
                rect(&mut sc, s.bullet_x[k], s.bullet_y[k], SHOT_HALF_W, SHOT_HALF_H, 255);
            }
        }
        sc
    }

    fn metric_name() -> Option<&'static str> {
        Some("ships")
    }

    fn metric(s: &AssaultState) -> f32 {
        s.destroyed as f32
    }

    fn scalar_names(_: &AssaultParams) -> &'static [&'static str] {
        &["lives", "heat"]
    }

    fn scalar_bounds(_: &AssaultParams) -> (Vec<f32>, Vec<f32>) {
        (vec![0.0; 2], vec![1.0; 2])
    }

    /// The write-up's hybrid model's inputs besides the frame: lives / 4 and the heat.
    fn scalars(s: &AssaultState, _: &AssaultParams, out: &mut [f32]) {
        out[0] = s.lives as f32 / LIVES as f32;
        out[1] = s.heat;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ship_at(s: &mut AssaultState, k: usize, x: f32, y: f32) {
        (s.ship[k], s.ship_x[k], s.ship_y[k], s.ship_dir[k], s.ship_row[k]) = (1, x, y, 1.0, 0);
    }

    /// An upward shot destroys the ship it meets (+1, the metric counts it); one shot in
    /// flight at a time; the heat a shot adds cools step by step.
    #[test]
    fn a_shot_destroys_a_ship_and_heats_the_cannon() {
        let p = AssaultParams { fire_prob: 0.0, ..AssaultParams::default() };
        let mut rng = Rng::new(1, 1);
        let mut s = Assault::reset(&mut rng, &p);
        s.spawn_timer = 0;
        ship_at(&mut s, 0, 80.0, 120.0);
        s.ship_dir[0] = 0.0;
        let out = Assault::step(&mut s, &[1.0], &mut rng, &p);
        assert_eq!((s.shot, out.reward), (1, 0.0));
        assert!((s.heat - (p.heat_per_shot - 0.0)).abs() < 1e-6, "{}", s.heat);
        let y = s.shot_y;
        Assault::step(&mut s, &[1.0], &mut rng, &p);
        assert_eq!(s.shot_y, y - p.shot_speed, "a second FIRE while a shot flies does nothing");
        assert!((s.heat - (p.heat_per_shot - p.cool_per_step)).abs() < 1e-6);
        let mut total = 0.0;
        for _ in 0..5 {
            total += Assault::step(&mut s, &[0.0], &mut rng, &p).reward;
        }
        assert_eq!((total, s.ship[0], Assault::metric(&s)), (1.0, 0, 1.0));
    }

    /// Firing too fast overheats the cannon: a life, and the heat back to 0; the fourth life
    /// lost ends the episode.
    #[test]
    fn overheating_costs_a_life_and_lives_end_the_episode() {
        let p = AssaultParams { fire_prob: 0.0, heat_per_shot: 0.6, shot_speed: 14.0, ..AssaultParams::default() };
        let mut rng = Rng::new(2, 1);
        let mut s = Assault::reset(&mut rng, &p);
        let mut steps = 0;
        while s.lives == LIVES {
            Assault::step(&mut s, &[1.0], &mut rng, &p);
            steps += 1;
            assert!(steps < 100);
        }
        assert_eq!((s.lives, s.heat), (LIVES - 1, 0.0));
        // With a life penalty the step that loses a life pays it.
        let q = AssaultParams { life_penalty: -5.0, ..p.clone() };
        let mut s2 = Assault::reset(&mut rng, &q);
        s2.heat = 0.995;
        s2.spawn_timer = 0;
        let out = Assault::step(&mut s2, &[1.0], &mut rng, &q);
        assert_eq!((out.reward, s2.lives), (-5.0, LIVES - 1));
        let mut ended = false;
        for _ in 0..1000 {
            if Assault::step(&mut s, &[1.0], &mut rng, &p).terminated {
                ended = true;
                break;
            }
        }
        assert!(ended && s.lives == 0);
    }

    /// A ship's bullet that reaches the cannon costs a life; ships hop down their rows; with
    /// the six actions a ship off the last row crawls, and only a side shot hits it.
    #[test]
    fn bullets_hops_and_crawlers() {
        let p = AssaultParams { fire_prob: 1.0, spawn_interval: 10_000, ..AssaultParams::default() };
        let mut rng = Rng::new(3, 1);
        let mut s = Assault::reset(&mut rng, &p);
        s.spawn_timer = 0;
        ship_at(&mut s, 0, 80.0, 120.0);
        s.ship_dir[0] = 0.0;
        s.ship_row[0] = 3;
        for _ in 0..20 {
            Assault::step(&mut s, &[0.0], &mut rng, &p);
        }
        assert!(s.lives < LIVES, "a bullet straight down hits the cannon");
        let p = AssaultParams { fire_prob: 0.0, full_actions: true, hop_interval: 2, spawn_interval: 10_000, ..p };
        let mut s = Assault::reset(&mut rng, &p);
        s.spawn_timer = 0;
        ship_at(&mut s, 0, 20.0, ROWS[0]);
        s.ship_dir[0] = 0.0;
        for _ in 0..8 {
            Assault::step(&mut s, &[0.0], &mut rng, &p);
        }
        assert_eq!((s.ship[0], s.ship_y[0]), (2, CANNON_Y), "landed after three hops");
        let mut got = 0.0;
        for _ in 0..20 {
            got += Assault::step(&mut s, &[5.0], &mut rng, &p).reward;
        }
        assert_eq!((got, s.ship[0], s.lives), (1.0, 0, LIVES), "a left side shot destroys the crawler");
    }

    #[test]
    fn params_out_of_range_name_the_key() {
        let err = |f: fn(&mut AssaultParams)| {
            let mut p = AssaultParams::default();
            f(&mut p);
            Assault::validate(&p).unwrap_err().to_string()
        };
        assert!(err(|p| p.shot_speed = 30.0).contains("shot_speed"));
        assert!(err(|p| p.fire_prob = 2.0).contains("fire_prob"));
        assert!(err(|p| p.hop_interval = 0).contains("hop_interval"));
        assert!(err(|p| p.cool_per_step = f32::NAN).contains("cool_per_step"));
        assert!(err(|p| p.life_penalty = 1.0).contains("life_penalty"));
        Assault::validate(&AssaultParams::default()).unwrap();
    }
}
