//! Evolution strategies on fixed-shape MLP policies, evaluated on the batch
//! ([`population::play`]: instance `i` plays member `i / episodes_per_member`, one episode
//! each, finished instances held; the networks run on the host).
//!
//! Read top to bottom: [`Es::open`] (fresh, or from a checkpoint: the search state), then
//! [`Es::iterate`] (ask, evaluate, tell, metrics).

use crate::learn::config::es as config;
pub mod strategy;

use crate::envs::ActionSpace;
use crate::error::{Error, Result};
use crate::learn::config::{AlgoConfig, TrainConfig};
use crate::learn::core::device::SimBackend;
use crate::learn::core::dist::Sampling;
use crate::learn::core::policy::Policy;
use crate::learn::core::seed::{generation_env_seed, iteration_rng};
use crate::learn::nets::{Activation, dense_into};
use crate::learn::population::gpu::{DeviceNetworks, MAX_SLOTS, play_device};
use crate::learn::population::network::{Aggregation, Network, NodeActivation, NodeEval};
use crate::learn::population::{self, BoxOutput, Generation, Population, output_width, to_actions};
use crate::learn::run::Metrics;
use crate::learn::run::checkpoint::{Checkpoint, LearnerState};
use crate::learn::trainer::Trainer;
use crate::sim::VecEnv;
use config::{EsConfig, Fitness};

use rand::SeedableRng;
use rand::rngs::StdRng;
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
}

/// The population a search asked for: `[members, D]` parameters of one MLP shape.
pub struct MlpPopulation<'a> {
    pub shape: &'a MlpShape,
    pub params: &'a [f32],
}

impl Population for MlpPopulation<'_> {
    type Scratch = Scratch;
    fn members(&self) -> usize {
        self.params.len() / self.shape.params()
    }
    fn forward(&self, m: usize, obs: &[f32], n: usize, y: &mut [f32], s: &mut Scratch) {
        let d = self.shape.params();
        self.shape.forward_with(&self.params[m * d..(m + 1) * d], obs, n, y, s);
    }
    fn box_output(&self) -> BoxOutput {
        BoxOutput::Tanh
    }
}

/// Play one episode per instance: instance `i` acts with member `i / per` of `params`
/// (`[members, D]`), from the batch's reset ([`population::play`]).
pub fn play_population(
    env: &mut dyn VecEnv,
    shape: &MlpShape,
    params: &[f32],
    per: usize,
    fitness: Fitness,
) -> Result<Generation> {
    let (n, d) = (env.num_envs(), shape.params());
    if !params.len().is_multiple_of(d) || params.len() / d * per != n {
        return Err(Error::Shape {
            what: "population".into(),
            expected: format!("{n} instances = members x {per} episodes, {d} parameters each"),
            got: format!("{} parameters", params.len()),
        });
    }
    population::play(env, &MlpPopulation { shape, params }, per, fitness)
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
        if env.obs_mode().pixels() {
            return Err(Error::Config(format!(
                "[es] evolves MLP policies on state observations; {} runs in {} mode (env.obs = \"state\")",
                cfg.env.env,
                env.obs_mode().name()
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

    /// The batch's GPU when the members can run there (the device kernel holds up to
    /// `population::gpu::MAX_SLOTS` values a network: inputs and every layer's width).
    fn device_context(&self) -> Option<std::sync::Arc<crate::sim::gpu::GpuContext>> {
        let slots: usize = self.shape.widths.iter().sum();
        self.env.device().map(|d| d.context().clone()).filter(|_| slots <= MAX_SLOTS)
    }

    pub fn iterate(&mut self) -> Result<Metrics> {
        let start = std::time::Instant::now();
        let mut rng = iteration_rng(self.counters.seed, self.counters.iteration as u64 + 1);
        let params = self.search.ask(&self.cfg, &mut rng);
        self.env.reseed(generation_env_seed(self.run_seed, self.counters.iteration as u32));
        let per = self.cfg.episodes_per_member;
        let g = match self.device_context() {
            // On a GPU batch the members run there too, as padded networks in NEAT's kernel.
            Some(ctx) => {
                let squash = !self.space.is_discrete();
                let nets: Vec<Network> = params
                    .chunks_exact(self.shape.params())
                    .map(|p| Network::from_mlp(&self.shape, p, squash))
                    .collect();
                let device = DeviceNetworks::new(ctx, &nets, per, &self.space)?;
                play_device(self.env.as_mut(), &device, self.cfg.fitness)?
            }
            None => play_population(self.env.as_mut(), &self.shape, &params, per, self.cfg.fitness)?,
        };
        self.search.tell(&self.cfg, &g.fitness);
        self.counters.iteration += 1;
        self.counters.global_step += g.decisions;
        let best = g.fitness.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let best_ever = f64::from_bits(self.counters.best_fitness_bits).max(best);
        self.counters.best_fitness_bits = best_ever.to_bits();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let mut values = population::chart_values(&g, start.elapsed().as_secs_f64());
        values.extend([
            ("es/fitness_best", best),
            ("es/fitness_mean", mean(&g.fitness)),
            ("es/fitness_best_ever", best_ever),
            ("es/sigma", self.search.sigma),
            ("es/mean_norm", self.search.mean.iter().map(|x| x * x).sum::<f64>().sqrt()),
        ]);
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
    fn policy(&self) -> Result<Box<dyn Policy>> {
        Ok(Box::new(MlpPolicy {
            shape: self.shape.clone(),
            params: self.search.mean.iter().map(|&x| x as f32).collect(),
            space: self.space.clone(),
        }))
    }
    fn total_steps(&self) -> Option<u64> {
        Some(population::budget(self.env.as_ref(), self.cfg.generations))
    }
    fn notes(&self) -> Vec<String> {
        vec![format!(
            "es: {:?}, population {} x {} episodes = {} instances, MLP {:?} ({} parameters), policies {}",
            self.cfg.strategy,
            self.cfg.population,
            self.cfg.episodes_per_member,
            self.cfg.num_envs(),
            self.shape.widths,
            self.shape.params(),
            if self.device_context().is_some() {
                "on the batch's GPU (WGSL, between its steps)"
            } else {
                "on the host"
            }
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
        to_actions(&self.space, &y, &mut a, BoxOutput::Tanh);
        Ok(a)
    }
}

impl Network {
    /// An ES member's MLP (`shape`, parameters `p`: per layer `[in, out]` weights then the
    /// biases) as a network: tanh layers, and outputs that are the logits (`squash` false:
    /// argmax picks the same action) or tanh-squashed (a box). The device runs it with the
    /// NEAT kernel; its sums associate as neat-python's (bias + the links' sum), so it agrees
    /// with `MlpShape::forward` within float tolerance, not bit for bit.
    pub fn from_mlp(shape: &MlpShape, p: &[f32], squash: bool) -> Self {
        let ni = shape.widths[0];
        let layers = shape.widths.len() - 1;
        let mut net = Network { num_inputs: ni, nodes: Vec::new(), links: Vec::new(), outputs: Vec::new() };
        let (mut prev, mut off) = ((0..ni as u32).collect::<Vec<u32>>(), 0);
        for (l, w) in shape.widths.windows(2).enumerate() {
            let (din, dout) = (w[0], w[1]);
            let (wt, b) = (&p[off..off + din * dout], &p[off + din * dout..off + din * dout + dout]);
            off += din * dout + dout;
            let last = l + 1 == layers;
            let activation = if last && !squash { NodeActivation::Identity } else { NodeActivation::MlpTanh };
            let mut this = Vec::with_capacity(dout);
            for o in 0..dout {
                let first = net.links.len() as u32;
                net.links.extend((0..din).map(|k| (prev[k], wt[k * dout + o])));
                net.nodes.push(NodeEval {
                    activation,
                    aggregation: Aggregation::Sum,
                    bias: b[o],
                    response: 1.0,
                    first,
                    count: din as u32,
                });
                this.push((ni + net.nodes.len() - 1) as u32);
            }
            prev = this;
        }
        net.outputs = prev.into_iter().map(Some).collect();
        net
    }
}
