//! `lunar_lander` replays Gymnasium's LunarLander-v3 episodes (the `box2d` 2.3.10 wheel).
//!
//! The fixture (`fixtures/lunar_lander_gymnasium.jsonl`, made by
//! `make_lunar_lander_fixture.py` with gymnasium 1.4.0) holds whole episodes: the reset's
//! draws, the actions, and every observation. Dispersion is off in both. Each episode starts
//! from the same draws and takes the same actions; the test reports, per episode, how many
//! steps the observations stay within 1e-4 and within 1e-2 of Gymnasium's.

use gpugym::envs::ActionMode;
use gpugym::envs::Env;
use gpugym::envs::lunar_lander::{CHUNKS, LunarLander, LunarLanderParams, ResetDraws};
use gpugym::rng::Rng;

struct Episode {
    continuous: bool,
    draws: ResetDraws,
    actions: Vec<Vec<f32>>,
    obs: Vec<[f32; 8]>,
    rewards: Vec<f32>,
    terminated: bool,
}

fn episodes() -> Vec<Episode> {
    let text = include_str!("fixtures/lunar_lander_gymnasium.jsonl");
    text.lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let f64s = |k: &serde_json::Value| -> Vec<f64> {
                k.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
            };
            let heights: [f64; CHUNKS + 1] = f64s(&v["heights"]).try_into().unwrap();
            let force = f64s(&v["force"]);
            Episode {
                continuous: v["continuous"].as_bool().unwrap(),
                draws: ResetDraws {
                    heights,
                    initial_force: [force[0] as f32, force[1] as f32],
                    wind_idx: 0,
                    torque_idx: 0,
                },
                actions: v["actions"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|a| f64s(a).iter().map(|&x| x as f32).collect())
                    .collect(),
                obs: v["obs"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|o| {
                        let o = f64s(o);
                        std::array::from_fn(|i| o[i] as f32)
                    })
                    .collect(),
                rewards: f64s(&v["rewards"]).iter().map(|&r| r as f32).collect(),
                terminated: v["terminated"].as_bool().unwrap(),
            }
        })
        .collect()
}

fn max_diff(a: &[f32], b: &[f32; 8]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// Replays one episode: (steps, steps within 1e-4, steps within 1e-2, whether it ended at the
/// same step, the largest observation and reward differences).
fn agreement(e: &Episode) -> (usize, usize, usize, bool, f32, f32) {
    let p = LunarLanderParams {
        action_mode: if e.continuous { ActionMode::Continuous } else { ActionMode::Discrete },
        dispersion: 0.0,
        ..LunarLanderParams::default()
    };
    let mut rng = Rng::new(1, 0);
    let mut s = LunarLander::reset_with(&e.draws, &mut rng, &p);
    let mut o = [0.0f32; 8];
    LunarLander::observe(&s, &p, &mut o);
    let mut max_obs = max_diff(&o, &e.obs[0]);
    let mut max_reward = 0.0f32;
    let (mut within4, mut within2) = (None, None);
    if max_obs > 1e-4 {
        within4 = Some(0);
    }
    if max_obs > 1e-2 {
        within2 = Some(0);
    }
    let mut ended_same = true;
    for (t, a) in e.actions.iter().enumerate() {
        let out = LunarLander::step(&mut s, a, &mut rng, &p);
        LunarLander::observe(&s, &p, &mut o);
        let d = max_diff(&o, &e.obs[t + 1]);
        max_obs = max_obs.max(d);
        max_reward = max_reward.max((out.reward - e.rewards[t]).abs());
        if within4.is_none() && d > 1e-4 {
            within4 = Some(t + 1);
        }
        if within2.is_none() && d > 1e-2 {
            within2 = Some(t + 1);
        }
        let last = t + 1 == e.actions.len();
        if out.terminated != (last && e.terminated) {
            ended_same = false;
            break;
        }
    }
    let n = e.actions.len();
    let steps = |w: Option<usize>| w.map_or(n, |t| t.saturating_sub(1));
    (n, steps(within4), steps(within2), ended_same, max_obs, max_reward)
}

/// Every episode of the fixture, discrete and continuous, agrees with Gymnasium's within 1e-4
/// at every step and ends at the same step (Box2D's algorithms in Box2D's float order).
#[test]
fn lunar_lander_replays_gymnasium_episodes() {
    let eps = episodes();
    assert!(eps.len() >= 20, "the fixture has {} episodes", eps.len());
    let (mut total, mut agreeing, mut worst_obs, mut worst_reward) = (0, 0, 0.0f32, 0.0f32);
    let mut failures = Vec::new();
    for (i, e) in eps.iter().enumerate() {
        let (n, w4, w2, same, dobs, drew) = agreement(e);
        total += n;
        agreeing += w4;
        worst_obs = worst_obs.max(dobs);
        worst_reward = worst_reward.max(drew);
        println!(
            "episode {i} ({}): {n} steps; within 1e-4 for {w4}, within 1e-2 for {w2}; same end: {same}; \
             largest differences: observation {dobs:.1e}, reward {drew:.1e}",
            if e.continuous { "continuous" } else { "discrete" }
        );
        if w4 < n || !same {
            failures.push(i);
        }
    }
    println!(
        "{} episodes, {total} steps: {agreeing} within 1e-4 of Gymnasium; largest observation difference {worst_obs:.1e}, \
         reward {worst_reward:.1e}",
        eps.len()
    );
    assert!(failures.is_empty(), "episodes {failures:?} leave Gymnasium's trajectory (see above)");
    assert!(worst_reward < 1e-3, "a reward differs from Gymnasium's by {worst_reward}");
}
