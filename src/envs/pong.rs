//! `pong`: two paddles and a ball on a 64 x 64 court, against a scripted opponent.
//!
//! Source: an Atari write-up training policy-gradient and actor-critic agents on Pong from
//! binarised stacked frames (`docs/ENVS.md`): +1 for a point won, -1 for a point lost, a game
//! over at 21 points, the actions collapsed to stay / up / down. The court and its physics
//! are ours (not the Atari ROM's): world units are the frame's pixels, y up.
//!
//! * Actions: `Discrete(3)`: 0 stay, 1 up, 2 down; the agent's paddle (right) moves
//!   `paddle_speed` per step, held inside the court.
//! * Opponent (left): moves toward the ball's height by at most `opponent_speed` per step
//!   (slower than the ball can travel vertically: it can be beaten).
//! * Ball: reflects off the top and bottom walls; a paddle it crosses while overlapping it
//!   sends it back, `speedup` times faster in x (up to `max_speed`), with a vertical speed set
//!   by where it met the paddle (`spin`: the paddle's edge gives `spin * |vx|`).
//! * Reward: +1 when the ball passes the opponent's edge, -1 when it passes the agent's; then
//!   a serve from the centre, toward a random side, `serve_speed` in x and a vertical speed
//!   uniform in `[-serve_speed / 2, serve_speed / 2]`.
//! * Start: paddles centred, a serve. Terminated: either side reaches `points_to_win` (21).
//!   Truncated: `max_episode_steps` (10,000).
//! * Observation (6): ball x, y (court-centred, / 32), ball vx, vy (/ max_speed), the agent's
//!   and the opponent's paddle heights (court-centred, / 32).
//! * Metric: the score difference, agent minus opponent.
//!
//! Pixels (binary, as the write-up's preprocessing): background 0; paddles and ball 255.

use super::{ActionSpace, Env, StepOut};
use crate::error::{Error, Result};
use crate::render::{Scene, View};
use crate::rng::Rng;
use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};

/// The court's side, in world units (the frame's pixels).
pub const COURT: f32 = 64.0;
/// Distance from a side to the outer edge of its paddle.
const PADDLE_INSET: f32 = 2.0;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PongParams {
    /// Half the paddles' height.
    pub paddle_half: f32,
    /// The paddles' width.
    pub paddle_width: f32,
    /// Half the ball's side.
    pub ball_half: f32,
    /// The agent's paddle speed (units per step).
    pub paddle_speed: f32,
    /// The opponent's speed cap (units per step).
    pub opponent_speed: f32,
    /// The ball's x speed at a serve.
    pub serve_speed: f32,
    /// Factor on the ball's x speed at each paddle hit.
    pub speedup: f32,
    /// Cap on the ball's x speed.
    pub max_speed: f32,
    /// The vertical speed a hit at a paddle's edge gives, in units of the x speed.
    pub spin: f32,
    /// Points that end the game.
    pub points_to_win: u32,
    pub max_episode_steps: u32,
}

impl Default for PongParams {
    fn default() -> Self {
        Self {
            paddle_half: 5.0,
            paddle_width: 2.0,
            ball_half: 1.0,
            paddle_speed: 2.0,
            opponent_speed: 1.0,
            serve_speed: 1.0,
            speedup: 1.1,
            max_speed: 2.5,
            spin: 1.0,
            points_to_win: 21,
            max_episode_steps: 10_000,
        }
    }
}

/// GPU mirror: `shaders/envs/pong.wgsl` `State`, 32 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PongState {
    pub ball_x: f32,
    pub ball_y: f32,
    pub ball_vx: f32,
    pub ball_vy: f32,
    /// The agent's paddle centre (right side).
    pub player_y: f32,
    /// The opponent's paddle centre (left side).
    pub opponent_y: f32,
    pub player_score: u32,
    pub opponent_score: u32,
}
const _: () = assert!(std::mem::size_of::<PongState>() == 32);

pub struct Pong;

/// A serve from the centre: toward a random side, a random vertical speed.
fn serve(s: &mut PongState, rng: &mut Rng, p: &PongParams) {
    let side = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
    let vy = rng.range(-0.5 * p.serve_speed, 0.5 * p.serve_speed);
    s.ball_x = 0.5 * COURT;
    s.ball_y = 0.5 * COURT;
    s.ball_vx = side * p.serve_speed;
    s.ball_vy = vy;
}

/// The ball's new velocity after it meets a paddle centred at `paddle_y`, heading away in
/// `dir` (+1 right, -1 left).
fn bounce(s: &mut PongState, paddle_y: f32, dir: f32, p: &PongParams) {
    let speed = (s.ball_vx.abs() * p.speedup).min(p.max_speed);
    let offset = ((s.ball_y - paddle_y) / (p.paddle_half + p.ball_half)).clamp(-1.0, 1.0);
    s.ball_vx = dir * speed;
    s.ball_vy = offset * p.spin * speed;
}

impl Env for Pong {
    const NAME: &'static str = "pong";
    const WGSL: &'static [&'static str] = &[crate::shaders::PONG];
    type Params = PongParams;
    type State = PongState;

    fn validate(p: &PongParams) -> Result<()> {
        super::check_positive(&[
            ("paddle_half", p.paddle_half),
            ("paddle_width", p.paddle_width),
            ("ball_half", p.ball_half),
            ("paddle_speed", p.paddle_speed),
            ("opponent_speed", p.opponent_speed),
            ("serve_speed", p.serve_speed),
            ("speedup", p.speedup),
            ("max_speed", p.max_speed),
        ])?;
        if p.paddle_half >= 0.5 * COURT {
            return Err(Error::invalid("paddle_half", format!("{}; expected < {}", p.paddle_half, 0.5 * COURT)));
        }
        if p.ball_half >= 0.25 * COURT {
            return Err(Error::invalid("ball_half", format!("{}; expected < {}", p.ball_half, 0.25 * COURT)));
        }
        if p.paddle_width > 0.25 * COURT {
            return Err(Error::invalid("paddle_width", format!("{}; expected <= {}", p.paddle_width, 0.25 * COURT)));
        }
        // A ball faster than a paddle is wide could step over it unseen.
        if p.max_speed < p.serve_speed || p.max_speed > p.paddle_width + 2.0 * p.ball_half {
            return Err(Error::invalid(
                "max_speed",
                format!(
                    "{}; expected between serve_speed ({}) and paddle_width + 2 ball_half ({})",
                    p.max_speed,
                    p.serve_speed,
                    p.paddle_width + 2.0 * p.ball_half
                ),
            ));
        }
        // The fastest vertical speed a hit gives, `spin * max_speed`, must fit one wall
        // reflection inside the court, or the ball leaves it (and its observation bounds).
        let spin_max = (COURT - 2.0 * p.ball_half) / p.max_speed;
        if !(p.spin.is_finite() && p.spin >= 0.0 && p.spin <= spin_max) {
            return Err(Error::invalid(
                "spin",
                format!("{}; expected a finite value in [0, (court - 2 ball_half) / max_speed = {spin_max}]", p.spin),
            ));
        }
        if p.points_to_win == 0 {
            return Err(Error::invalid("points_to_win", "0; expected >= 1"));
        }
        super::check_steps(p.max_episode_steps)
    }

    fn max_episode_steps(p: &PongParams) -> u32 {
        p.max_episode_steps
    }

    fn action_space(_: &PongParams) -> ActionSpace {
        ActionSpace::Discrete(3)
    }

    fn obs_bounds(p: &PongParams) -> (Vec<f32>, Vec<f32>) {
        // The ball may end a step up to its half-side past an edge; a hit sends it up to
        // `spin` times its x speed vertically.
        let (x, vy) = (1.0 + p.ball_half / (0.5 * COURT), p.spin.max(1.0));
        (vec![-x, -1.0, -1.0, -vy, -1.0, -1.0], vec![x, 1.0, 1.0, vy, 1.0, 1.0])
    }

    fn reset(rng: &mut Rng, p: &PongParams) -> PongState {
        let mut s = PongState {
            ball_x: 0.0,
            ball_y: 0.0,
            ball_vx: 0.0,
            ball_vy: 0.0,
            player_y: 0.5 * COURT,
            opponent_y: 0.5 * COURT,
            player_score: 0,
            opponent_score: 0,
        };
        serve(&mut s, rng, p);
        s
    }

    fn step(s: &mut PongState, action: &[f32], rng: &mut Rng, p: &PongParams) -> StepOut {
        let (lo, hi) = (p.paddle_half, COURT - p.paddle_half);
        let dy = if action[0] == 1.0 {
            p.paddle_speed
        } else if action[0] == 2.0 {
            -p.paddle_speed
        } else {
            0.0
        };
        s.player_y = (s.player_y + dy).clamp(lo, hi);
        let chase = (s.ball_y - s.opponent_y).clamp(-p.opponent_speed, p.opponent_speed);
        s.opponent_y = (s.opponent_y + chase).clamp(lo, hi);

        let (prev_x, r) = (s.ball_x, p.ball_half);
        s.ball_x += s.ball_vx;
        s.ball_y += s.ball_vy;
        if s.ball_y < r {
            s.ball_y = 2.0 * r - s.ball_y;
            s.ball_vy = -s.ball_vy;
        }
        if s.ball_y > COURT - r {
            s.ball_y = 2.0 * (COURT - r) - s.ball_y;
            s.ball_vy = -s.ball_vy;
        }
        // A paddle's face: the ball's leading edge crossed it this step while the two overlap.
        let reach = p.paddle_half + r;
        let right_face = COURT - PADDLE_INSET - p.paddle_width;
        let left_face = PADDLE_INSET + p.paddle_width;
        if s.ball_vx > 0.0
            && prev_x + r <= right_face
            && s.ball_x + r > right_face
            && (s.ball_y - s.player_y).abs() <= reach
        {
            s.ball_x = right_face - r;
            bounce(s, s.player_y, -1.0, p);
        } else if s.ball_vx < 0.0
            && prev_x - r >= left_face
            && s.ball_x - r < left_face
            && (s.ball_y - s.opponent_y).abs() <= reach
        {
            s.ball_x = left_face + r;
            bounce(s, s.opponent_y, 1.0, p);
        }
        let mut reward = 0.0;
        if s.ball_x - r > COURT {
            s.opponent_score += 1;
            reward = -1.0;
            serve(s, rng, p);
        } else if s.ball_x + r < 0.0 {
            s.player_score += 1;
            reward = 1.0;
            serve(s, rng, p);
        }
        let terminated = s.player_score >= p.points_to_win || s.opponent_score >= p.points_to_win;
        StepOut { reward, terminated }
    }

    fn observe(s: &PongState, p: &PongParams, out: &mut [f32]) {
        let h = 0.5 * COURT;
        out[..6].copy_from_slice(&[
            (s.ball_x - h) / h,
            (s.ball_y - h) / h,
            s.ball_vx / p.max_speed,
            s.ball_vy / p.max_speed,
            (s.player_y - h) / h,
            (s.opponent_y - h) / h,
        ]);
    }

    fn draw(s: &PongState, p: &PongParams) -> Scene {
        let mut sc = Scene::new(View::y_up(0.0, COURT, 0.0, COURT));
        let (w, ph, r) = (p.paddle_width, p.paddle_half, p.ball_half);
        let right = COURT - PADDLE_INSET;
        sc.rect(right - w, s.player_y - ph, right, s.player_y + ph, 255);
        sc.rect(PADDLE_INSET, s.opponent_y - ph, PADDLE_INSET + w, s.opponent_y + ph, 255);
        sc.rect(s.ball_x - r, s.ball_y - r, s.ball_x + r, s.ball_y + r, 255);
        sc
    }

    fn metric_name() -> Option<&'static str> {
        Some("score")
    }

    fn metric(s: &PongState) -> f32 {
        s.player_score as f32 - s.opponent_score as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(ball: [f32; 4], player_y: f32, opponent_y: f32) -> PongState {
        let [ball_x, ball_y, ball_vx, ball_vy] = ball;
        PongState { ball_x, ball_y, ball_vx, ball_vy, player_y, opponent_y, player_score: 0, opponent_score: 0 }
    }

    /// A ball reaching the agent's paddle comes back faster, with spin from where it hit; one
    /// that misses scores for the opponent and a serve follows from the centre.
    #[test]
    fn paddles_return_the_ball_and_misses_score() {
        let p = PongParams::default();
        let mut rng = Rng::new(1, 1);
        let face = COURT - PADDLE_INSET - p.paddle_width;
        // Centre hit: straight back, 1.1x faster.
        let mut s = state([face - 1.5, 32.0, 1.0, 0.0], 32.0, 32.0);
        let out = Pong::step(&mut s, &[0.0], &mut rng, &p);
        assert_eq!(out.reward, 0.0);
        assert!((s.ball_vx + 1.1).abs() < 1e-6 && s.ball_vy.abs() < 1e-6, "{s:?}");
        assert_eq!(s.ball_x, face - p.ball_half);
        // Edge hit: vertical speed from the offset.
        let mut s = state([face - 1.5, 37.0, 1.0, 0.0], 32.0, 32.0);
        Pong::step(&mut s, &[0.0], &mut rng, &p);
        assert!(s.ball_vx < 0.0 && s.ball_vy > 0.9, "{s:?}");
        // A miss: the ball goes past the right side, the opponent scores, a serve follows.
        let mut s = state([COURT + 0.5, 10.0, 1.0, 0.0], 50.0, 32.0);
        let out = Pong::step(&mut s, &[0.0], &mut rng, &p);
        assert_eq!((out.reward, s.opponent_score, s.player_score), (-1.0, 1, 0));
        assert_eq!((s.ball_x, s.ball_y), (32.0, 32.0));
        assert_eq!(s.ball_vx.abs(), p.serve_speed);
        // Past the opponent: a point for the agent.
        let mut s = state([-0.5, 60.0, -1.0, 0.0], 32.0, 10.0);
        let out = Pong::step(&mut s, &[0.0], &mut rng, &p);
        assert_eq!((out.reward, s.player_score), (1.0, 1));
    }

    /// The opponent chases at its capped speed, the agent's paddle moves by its action and
    /// stays in the court, the walls reflect, and the game ends at `points_to_win`.
    #[test]
    fn the_opponent_is_capped_and_the_game_ends_at_its_points() {
        let p = PongParams::default();
        let mut rng = Rng::new(2, 1);
        let mut s = state([32.0, 62.5, 1.0, 1.0], p.paddle_half, 20.0);
        Pong::step(&mut s, &[2.0], &mut rng, &p);
        assert_eq!(s.player_y, p.paddle_half, "held inside the court");
        assert_eq!(s.opponent_y, 20.0 + p.opponent_speed);
        assert!(s.ball_vy < 0.0 && s.ball_y <= COURT - p.ball_half, "the top wall reflects: {s:?}");
        Pong::step(&mut s, &[1.0], &mut rng, &p);
        assert_eq!(s.player_y, p.paddle_half + p.paddle_speed);
        let mut s = state([-0.5, 60.0, -1.0, 0.0], 32.0, 10.0);
        s.player_score = p.points_to_win - 1;
        assert!(Pong::step(&mut s, &[0.0], &mut rng, &p).terminated);
        assert_eq!(Pong::metric(&s), 21.0);
    }

    #[test]
    fn params_out_of_range_name_the_key() {
        let err = |f: fn(&mut PongParams)| {
            let mut p = PongParams::default();
            f(&mut p);
            Pong::validate(&p).unwrap_err().to_string()
        };
        assert!(err(|p| p.max_speed = 10.0).contains("max_speed"));
        assert!(err(|p| p.paddle_half = 40.0).contains("paddle_half"));
        assert!(err(|p| p.points_to_win = 0).contains("points_to_win"));
        assert!(err(|p| p.spin = f32::NAN).contains("spin"));
        // Above the cap one wall reflection cannot keep the fastest ball inside the court.
        let mut p = PongParams::default();
        p.spin = (COURT - 2.0 * p.ball_half) / p.max_speed;
        Pong::validate(&p).unwrap();
        p.spin *= 1.01;
        assert!(Pong::validate(&p).unwrap_err().to_string().contains("(court - 2 ball_half) / max_speed"));
        Pong::validate(&PongParams::default()).unwrap();
    }
}
