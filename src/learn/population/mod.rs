//! A population of policies evaluated on the batch, shared by the neuroevolution trainers
//! (ES, NEAT): a generation is one batch run in which instance `i` plays member
//! `i / per` until every instance has finished one episode; a member's fitness is the mean
//! return (or the env's metric) of its episodes. Instances that finished are held
//! (`VecEnv::step_holding`), so they neither step nor cost a forward pass. The networks run
//! in plain Rust on the host (rayon over groups of members).

pub mod gpu;
pub mod network;

use crate::envs::ActionSpace;
use crate::error::{Error, Result};
use crate::learn::core::obs::read_obs;
use crate::learn::core::stats::episode_charts;
use crate::learn::nets::fast_tanh;
use crate::sim::VecEnv;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// What a member's fitness is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fitness {
    /// The episode return.
    #[default]
    Return,
    /// The env's own metric (moon hits, lander landings).
    Metric,
}

/// How a network's outputs become a box action.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoxOutput {
    /// Raw outputs, tanh-squashed into [-1, 1] (ES's MLPs end in a linear layer).
    Tanh,
    /// Outputs already activated (NEAT's output nodes), clamped to [-1, 1].
    Clamp,
}

/// Networks, one per member, that map observation rows to output rows.
pub trait Population: Sync {
    /// Buffers one task reuses across its members' forward passes.
    type Scratch: Default;
    fn members(&self) -> usize;
    /// `y [n, outputs]` for `n` observation rows `obs [n, obs_dim]` of member `m`.
    fn forward(&self, m: usize, obs: &[f32], n: usize, y: &mut [f32], s: &mut Self::Scratch);
    fn box_output(&self) -> BoxOutput;
}

/// One standard normal draw (Box-Muller on two open-interval uniforms).
pub fn normal(rng: &mut rand::rngs::StdRng) -> f64 {
    use rand::RngExt;
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Members one parallel task evaluates in a row, sharing its buffers. A member's forward for
/// one step takes tens of nanoseconds: with a few dozen members per task the pool's wake-ups
/// cost more than the work; with a few large tasks the finished (skipped) members leave the
/// threads unevenly loaded (BENCHMARKS.md, NEAT throughput, has the sizes tried).
const MEMBERS_PER_TASK: usize = 256;

/// Network outputs to env actions: argmax (discrete), or [-1, 1] scaled into the box.
pub fn to_actions(space: &ActionSpace, y: &[f32], out: &mut [f32], squash: BoxOutput) {
    match space {
        ActionSpace::Discrete(k) => {
            for (row, a) in y.chunks_exact(*k as usize).zip(out.iter_mut()) {
                let best = row.iter().enumerate().fold(0, |b, (i, &v)| if v > row[b] { i } else { b });
                *a = best as f32;
            }
        }
        ActionSpace::Box { low, high } => {
            let d = low.len();
            for (row, a) in y.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
                for j in 0..d {
                    let u = match squash {
                        BoxOutput::Tanh => fast_tanh(row[j]),
                        BoxOutput::Clamp => row[j].clamp(-1.0, 1.0),
                    };
                    a[j] = low[j] + (high[j] - low[j]) * 0.5 * (u + 1.0);
                }
            }
        }
    }
}

/// Outputs a policy network needs for the action space: one per action (discrete: logits
/// or scores, argmax), one per box dimension.
pub fn output_width(space: &ActionSpace) -> usize {
    match space {
        ActionSpace::Discrete(k) => *k as usize,
        ActionSpace::Box { low, .. } => low.len(),
    }
}

/// What a generation measured.
#[derive(Clone, Debug, Default)]
pub struct Generation {
    /// Per member.
    pub fitness: Vec<f64>,
    /// Per instance: its first episode's return, length (physics steps) and metric.
    pub returns: Vec<f64>,
    pub lengths: Vec<f64>,
    pub metrics: Vec<f64>,
    /// Decisions taken (instances still playing, summed over batch steps).
    pub decisions: u64,
}

/// Play one episode per instance: instance `i` acts with member `i / per` of `pop`, from the
/// batch's reset. Finished instances are held.
pub fn play<P: Population>(env: &mut dyn VecEnv, pop: &P, per: usize, fitness: Fitness) -> Result<Generation> {
    let n = env.num_envs();
    if pop.members() * per != n {
        return Err(Error::Shape {
            what: "population".into(),
            expected: format!("{n} instances = members x {per} episodes"),
            got: format!("{} members", pop.members()),
        });
    }
    let space = env.action_space().clone();
    let (od, ad, yw) = (env.obs_dim(), space.dim(), output_width(&space));
    let squash = pop.box_output();
    env.reset()?;
    let mut obs = Vec::new();
    let mut first = FirstEpisodes::new(n);
    let mut actions = vec![0.0f32; n * ad];
    // A cap in case an env never ends (every env truncates; this is a guard, not a rule).
    let cap = env.max_episode_steps() as usize + 1;
    let t = MEMBERS_PER_TASK;
    for _ in 0..cap {
        read_obs(env, &mut obs)?;
        actions
            .par_chunks_mut(t * per * ad)
            .zip(obs.par_chunks(t * per * od))
            .zip(first.done.par_chunks(t * per))
            .enumerate()
            .for_each_init(
                || (P::Scratch::default(), vec![0.0f32; per * yw]),
                |(s, y), (task, ((a, o), dn))| {
                    let members = a.chunks_mut(per * ad).zip(o.chunks(per * od)).zip(dn.chunks(per));
                    for (k, ((a, o), dn)) in members.enumerate() {
                        if dn.iter().all(|&x| x != 0) {
                            continue;
                        }
                        pop.forward(task * t + k, o, per, y, s);
                        to_actions(&space, y, a, squash);
                    }
                },
            );
        env.step_holding(&actions, &first.done)?;
        if first.record(&env.episodes()) {
            break;
        }
    }
    first.finish(per, fitness, cap)
}

/// A generation's bookkeeping: which instances finished their first episode, what it
/// scored, and the decisions taken by those still playing.
pub struct FirstEpisodes {
    /// Per instance: 1 once its first episode ended (it is then held).
    pub done: Vec<u8>,
    left: usize,
    g: Generation,
}

impl FirstEpisodes {
    pub fn new(n: usize) -> Self {
        let g =
            Generation { returns: vec![0.0; n], lengths: vec![0.0; n], metrics: vec![0.0; n], ..Generation::default() };
        Self { done: vec![0; n], left: n, g }
    }

    /// One batch step's finished episodes (every instance not yet done took a decision);
    /// returns whether every instance has now finished one.
    pub fn record(&mut self, episodes: &[crate::sim::EpisodeStat]) -> bool {
        self.g.decisions += self.left as u64;
        for ep in episodes {
            let i = ep.env_index;
            if self.done[i] == 0 {
                self.done[i] = 1;
                self.left -= 1;
                self.g.returns[i] = ep.ret as f64;
                self.g.lengths[i] = ep.length as f64;
                self.g.metrics[i] = ep.metric as f64;
            }
        }
        self.left == 0
    }

    pub fn all_done(&self) -> bool {
        self.left == 0
    }

    /// The generation, each member's fitness the mean over its `per` instances; an error if
    /// some instance never finished in `cap` steps.
    pub fn finish(mut self, per: usize, fitness: Fitness, cap: usize) -> Result<Generation> {
        if self.left > 0 {
            return Err(Error::Config(format!("{} instances did not finish an episode in {cap} steps", self.left)));
        }
        let score = if fitness == Fitness::Metric { &self.g.metrics } else { &self.g.returns };
        self.g.fitness = score.chunks_exact(per).map(|c| c.iter().sum::<f64>() / per as f64).collect();
        Ok(self.g)
    }
}

/// The metrics every neuroevolution generation reports, CleanRL's chart keys first.
pub fn chart_values(g: &Generation, secs: f64) -> Vec<(&'static str, f64)> {
    let mut v = episode_charts(&g.returns, &g.lengths, &g.metrics).to_vec();
    v.push(("charts/SPS", g.decisions as f64 / secs.max(1e-9)));
    v
}

/// A neuroevolution run's budget in decisions, an upper bound: every generation's instances
/// playing the longest episode the env allows.
pub fn budget(env: &dyn VecEnv, generations: usize) -> u64 {
    let per_episode = env.max_episode_steps().div_ceil(env.spec().batch.action_repeat) as u64;
    generations as u64 * env.num_envs() as u64 * per_episode
}
