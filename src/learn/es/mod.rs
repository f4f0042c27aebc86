//! Evolution strategies on fixed-shape MLP policies, evaluated on the batch: a generation is
//! one batch run in which instance `i` plays member `i / episodes_per_member` until every
//! instance has finished one episode; a member's fitness is the mean return (or the env's
//! metric) of its episodes. Instances that finished are held (`VecEnv::step_holding`), so
//! they neither step nor cost a forward pass. The population's networks run in plain Rust
//! on the host (rayon over members).
//!
//! Read top to bottom: [`Es::open`] (fresh, or from a checkpoint: the search state), then
//! [`Es::iterate`] (ask, evaluate, tell, metrics).

pub mod config;
pub mod strategy;

use crate::envs::{ActionSpace, ObsMode};
use crate::error::{Error, Result};
use crate::learn::checkpoint::{Checkpoint, LearnerState};
use crate::learn::config::{AlgoConfig, TrainConfig};
use crate::learn::dist::Sampling;
use crate::learn::nets::{Activation, dense_into, fast_tanh};
use crate::learn::obs::read_obs;
use crate::learn::policy::Policy;
use crate::learn::run::Metrics;
use crate::learn::trainer::{SimBackend, Trainer};
use crate::sim::VecEnv;
use config::{EsConfig, Fitness};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use strategy::Search;

/// The policy network's shape: widths from the observation to the output.
#[derive(Clone, Debug, PartialEq)]
pub struct MlpShape {
    pub widths: Vec<usize>,
}

impl MlpShape {
    /// Parameters: per layer, a weight `[in, out]` row-major, then a bias `[out]`.
    pub fn params(&self) -> usize {
        self.widths.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
    }

    /// Forward `n` observations `[n, in]` through the parameters `p`: `[n, out]`, tanh
    /// between layers.
    pub fn forward(&self, p: &[f32], x: &[f32], n: usize, out: &mut [f32]) {
        self.forward_with(p, x, n, out, &mut Scratch::default());
    }

    /// [`MlpShape::forward`] with reusable buffers (no allocation once they have grown).
    pub fn forward_with(&self, p: &[f32], x: &[f32], n: usize, out: &mut [f32], s: &mut Scratch) {
        let mut off = 0;
        let layers = self.widths.len() - 1;
        s.a.clear();
        s.a.extend_from_slice(x);
        for (l, w) in self.widths.windows(2).enumerate() {
            let (din, dout) = (w[0], w[1]);
            let (wt, b) = (&p[off..off + din * dout], &p[off + din * dout..off + din * dout + dout]);
            off += din * dout + dout;
            let act = (l + 1 < layers).then_some(Activation::Tanh);
            if l + 1 == layers {
                dense_into(&s.a, n, wt, b, din, dout, act, out);
            } else {
                s.b.resize(n * dout, 0.0);
                dense_into(&s.a, n, wt, b, din, dout, act, &mut s.b);
                std::mem::swap(&mut s.a, &mut s.b);
            }
        }
    }
}

/// Buffers a forward pass reuses between calls.
#[derive(Default)]
pub struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
    y: Vec<f32>,
}

/// Members one parallel task evaluates in a row, sharing its buffers.
const MEMBERS_PER_TASK: usize = 32;

/// Network outputs to env actions: argmax (discrete), or tanh scaled into the box.
fn to_actions(space: &ActionSpace, y: &[f32], out: &mut [f32]) {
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
                    a[j] = low[j] + (high[j] - low[j]) * 0.5 * (fast_tanh(row[j]) + 1.0);
                }
            }
        }
    }
}

fn output_width(space: &ActionSpace) -> usize {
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

/// Play one episode per instance: instance `i` acts with member `i / per` of `params`
/// (`[members, D]`), from the batch's reset. Finished instances are held.
pub fn play_population(
    env: &mut dyn VecEnv,
    shape: &MlpShape,
    params: &[f32],
    per: usize,
    fitness: Fitness,
) -> Result<Generation> {
    let n = env.num_envs();
    let d = shape.params();
    if !params.len().is_multiple_of(d) || params.len() / d * per != n {
        return Err(Error::Shape {
            what: "population".into(),
            expected: format!("{n} instances = members x {per} episodes, {d} parameters each"),
            got: format!("{} parameters", params.len()),
        });
    }
    let space = env.action_space().clone();
    let (od, ad, yw) = (env.obs_dim(), space.dim(), output_width(&space));
    env.reset()?;
    let mut obs = Vec::new();
    let mut done = vec![0u8; n];
    let mut g =
        Generation { returns: vec![0.0; n], lengths: vec![0.0; n], metrics: vec![0.0; n], ..Generation::default() };
    let mut actions = vec![0.0f32; n * ad];
    let mut left = n;
    // A cap in case an env never ends (every env truncates; this is a guard, not a rule).
    let cap = env.max_episode_steps() as usize + 1;
    for _ in 0..cap {
        read_obs(env, &mut obs)?;
        let g_ = MEMBERS_PER_TASK;
        actions
            .par_chunks_mut(g_ * per * ad)
            .zip(obs.par_chunks(g_ * per * od))
            .zip(params.par_chunks(g_ * d))
            .zip(done.par_chunks(g_ * per))
            .for_each(|(((a, o), p), dn)| {
                let mut s = Scratch::default();
                let members = a.chunks_mut(per * ad).zip(o.chunks(per * od)).zip(p.chunks(d)).zip(dn.chunks(per));
                for (((a, o), p), dn) in members {
                    if dn.iter().all(|&x| x != 0) {
                        continue;
                    }
                    let mut y = std::mem::take(&mut s.y);
                    y.resize(per * yw, 0.0);
                    shape.forward_with(p, o, per, &mut y, &mut s);
                    to_actions(&space, &y, a);
                    s.y = y;
                }
            });
        g.decisions += left as u64;
        env.step_holding(&actions, &done)?;
        for ep in env.episodes() {
            let i = ep.env_index;
            if done[i] == 0 {
                done[i] = 1;
                left -= 1;
                g.returns[i] = ep.ret as f64;
                g.lengths[i] = ep.length as f64;
                g.metrics[i] = ep.metric as f64;
            }
        }
        if left == 0 {
            break;
        }
    }
    if left > 0 {
        return Err(Error::Config(format!("{left} instances did not finish an episode in {cap} steps")));
    }
    let score = if fitness == Fitness::Metric { &g.metrics } else { &g.returns };
    g.fitness = score.chunks_exact(per).map(|c| c.iter().sum::<f64>() / per as f64).collect();
    Ok(g)
}

/// Counters a checkpoint keeps besides the search state.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct Counters {
    iteration: usize,
    global_step: u64,
    seed: u64,
    /// The best member's fitness so far, as f64 bits (exact, and -inf before the first).
    best_fitness_bits: u64,
}

/// The ES trainer.
pub struct Es {
    cfg: EsConfig,
    env: Box<dyn VecEnv>,
    shape: MlpShape,
    space: ActionSpace,
    search: Search,
    counters: Counters,
    run_seed: u32,
}

impl Es {
    pub fn open(cfg: &TrainConfig, sim: &SimBackend, ck: Option<&Checkpoint>) -> Result<Self> {
        let AlgoConfig::Es(c) = &cfg.algo else {
            return Err(Error::Config(format!("[{}] is not the ES table", cfg.algo.name())));
        };
        let env = sim.make(&cfg.env, c.num_envs(), cfg.run.seed as u32)?;
        if env.obs_mode() == ObsMode::Pixels {
            return Err(Error::Config(format!(
                "[es] evolves MLP policies on state observations; {} runs in pixel mode (env.obs = \"state\")",
                cfg.env.env
            )));
        }
        if c.fitness == Fitness::Metric && env.metric_name().is_none() {
            return Err(Error::invalid(
                "es.fitness",
                format!("\"metric\", but {} has no metric; use \"return\"", cfg.env.env),
            ));
        }
        let space = env.action_space().clone();
        let mut widths = vec![env.obs_dim()];
        widths.extend(&c.hidden);
        widths.push(output_width(&space));
        let shape = MlpShape { widths };
        let (search, counters) = match ck {
            Some(ck) => {
                let st = &ck.learner.state;
                let counters: Counters = serde_json::from_value(st["counters"].clone())
                    .map_err(|e| Error::Config(format!("the checkpoint's ES counters: {e}")))?;
                let scalars: strategy::Scalars = serde_json::from_value(st["search"].clone())
                    .map_err(|e| Error::Config(format!("the checkpoint's ES search state: {e}")))?;
                let path = std::path::Path::new("checkpoint.bin");
                let search = Search::restore(scalars, |n| ck.learner.part(n, path).map(|b| b.to_vec()))?;
                if search.dim() != shape.params() || search.strategy != c.strategy {
                    return Err(Error::Config(format!(
                        "the checkpoint's ES state ({:?}, {} parameters) does not fit this config ({:?}, {})",
                        search.strategy,
                        search.dim(),
                        c.strategy,
                        shape.params()
                    )));
                }
                (search, counters)
            }
            None => {
                let mut rng = StdRng::seed_from_u64(cfg.run.seed ^ 0xE5);
                let mean = init_mean(&shape, &mut rng);
                (
                    Search::new(c, mean),
                    Counters {
                        seed: cfg.run.seed,
                        best_fitness_bits: f64::NEG_INFINITY.to_bits(),
                        ..Counters::default()
                    },
                )
            }
        };
        Ok(Self { cfg: c.clone(), env, shape, space, search, counters, run_seed: cfg.run.seed as u32 })
    }

    pub fn iterate(&mut self) -> Result<Metrics> {
        let start = std::time::Instant::now();
        let mut rng = StdRng::seed_from_u64(
            self.counters.seed ^ (self.counters.iteration as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        let params = self.search.ask(&self.cfg, &mut rng);
        // Fresh episodes every generation, the same for every run of this seed.
        self.env.reseed(self.run_seed.wrapping_add((self.counters.iteration as u32).wrapping_mul(0x9E37_79B9)));
        let g =
            play_population(self.env.as_mut(), &self.shape, &params, self.cfg.episodes_per_member, self.cfg.fitness)?;
        self.search.tell(&self.cfg, &g.fitness);
        self.counters.iteration += 1;
        self.counters.global_step += g.decisions;
        let best = g.fitness.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let best_ever = f64::from_bits(self.counters.best_fitness_bits).max(best);
        self.counters.best_fitness_bits = best_ever.to_bits();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let secs = start.elapsed().as_secs_f64().max(1e-9);
        let values = vec![
            ("charts/episodic_return", mean(&g.returns)),
            ("charts/episodic_length", mean(&g.lengths)),
            ("charts/episodes", g.returns.len() as f64),
            ("charts/episodic_metric", mean(&g.metrics)),
            ("charts/SPS", g.decisions as f64 / secs),
            ("es/fitness_best", best),
            ("es/fitness_mean", mean(&g.fitness)),
            ("es/fitness_best_ever", best_ever),
            ("es/sigma", self.search.sigma),
            ("es/mean_norm", self.search.mean.iter().map(|x| x * x).sum::<f64>().sqrt()),
        ];
        Ok(Metrics { global_step: self.counters.global_step, update: self.counters.iteration, values })
    }
}

/// The initial mean: PyTorch's default `Linear` init (uniform in +-1/sqrt(fan_in)) for the
/// weights, zero biases, the output layer scaled by 0.1.
fn init_mean(shape: &MlpShape, rng: &mut StdRng) -> Vec<f64> {
    use rand::RngExt;
    let mut p = Vec::with_capacity(shape.params());
    let layers = shape.widths.len() - 1;
    for (l, w) in shape.widths.windows(2).enumerate() {
        let bound = 1.0 / (w[0] as f64).sqrt() * if l + 1 == layers { 0.1 } else { 1.0 };
        p.extend((0..w[0] * w[1]).map(|_| rng.random_range(-bound..bound)));
        p.extend(std::iter::repeat_n(0.0, w[1]));
    }
    p
}

impl Trainer for Es {
    fn algorithm(&self) -> &'static str {
        "es"
    }
    fn iterate(&mut self) -> Result<Metrics> {
        Es::iterate(self)
    }
    fn iteration(&self) -> usize {
        self.counters.iteration
    }
    fn global_step(&self) -> u64 {
        self.counters.global_step
    }
    fn finished(&self) -> bool {
        self.counters.iteration >= self.cfg.generations
    }
    fn save(&self) -> Result<LearnerState> {
        let err = |e: serde_json::Error| Error::Config(format!("the ES state: {e}"));
        Ok(LearnerState {
            state: serde_json::json!({
                "counters": serde_json::to_value(&self.counters).map_err(err)?,
                "search": serde_json::to_value(self.search.scalars()).map_err(err)?,
            }),
            parts: self.search.vectors(),
        })
    }
    fn policy(&self) -> Box<dyn Policy + '_> {
        Box::new(MlpPolicy {
            shape: self.shape.clone(),
            params: self.search.mean.iter().map(|&x| x as f32).collect(),
            space: self.space.clone(),
        })
    }
    fn total_steps(&self) -> Option<u64> {
        let per_episode = self.env.max_episode_steps().div_ceil(self.env.spec().batch.action_repeat) as u64;
        Some(self.cfg.generations as u64 * self.cfg.num_envs() as u64 * per_episode)
    }
    fn notes(&self) -> Vec<String> {
        vec![format!(
            "es: {:?}, population {} x {} episodes = {} instances, MLP {:?} ({} parameters), policies on the host",
            self.cfg.strategy,
            self.cfg.population,
            self.cfg.episodes_per_member,
            self.cfg.num_envs(),
            self.shape.widths,
            self.shape.params()
        )]
    }
}

/// A fixed MLP as a policy (the search distribution's mean): deterministic either way.
pub struct MlpPolicy {
    pub shape: MlpShape,
    pub params: Vec<f32>,
    pub space: ActionSpace,
}

impl Policy for MlpPolicy {
    fn act(&self, obs: &[f32], n: usize, _mode: Sampling<'_>) -> Result<Vec<f32>> {
        let mut y = vec![0.0f32; n * output_width(&self.space)];
        self.shape.forward(&self.params, obs, n, &mut y);
        let mut a = vec![0.0f32; n * self.space.dim()];
        to_actions(&self.space, &y, &mut a);
        Ok(a)
    }
}
