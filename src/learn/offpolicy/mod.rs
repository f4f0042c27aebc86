//! What SAC and DQN share: stepping the batch with the learner's actions, filling the replay
//! buffer (the final observation as the next state where an episode ended), the episodes
//! that finished, random actions for `learning_starts`, the schedule of gradient updates
//! and target-network updates, the replay file beside the checkpoint, and the counters a
//! checkpoint keeps.

pub mod augment;
pub mod critics;
pub mod mirror;
pub mod replay;

use crate::envs::ObsMode;
use crate::error::{Error, Result};
use crate::learn::core::obs::{pixel_rows, read_obs};
use crate::learn::core::policy::Policy;
use crate::learn::core::seed::iteration_rng;
use crate::learn::core::stats::episode_charts;
use crate::learn::nets::PIXEL_OBS;
use crate::learn::offpolicy::replay::{ObsKind, Replay};
use crate::learn::run::Metrics;
use crate::learn::run::checkpoint::{Checkpoint, LearnerState};
use crate::learn::trainer::Trainer;
use crate::sim::VecEnv;
use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;
use rand::rngs::StdRng;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Transitions (all instances) an iteration covers at least: the metrics' row interval.
pub const ITERATION_TRANSITIONS: usize = 1000;

/// The counters of an off-policy run, as its checkpoint keeps them.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Counters {
    pub iteration: usize,
    pub global_step: u64,
    /// Gradient updates done (critic updates for SAC).
    pub updates: u64,
    pub seed: u64,
}

impl Counters {
    /// A run's counters (fresh, or from the checkpoint `ck`, written by `table`) and its env
    /// batch of `num_envs`, seeded `run.seed + iteration`: a resumed run starts new episodes.
    pub fn open_run(
        cfg: &crate::learn::config::TrainConfig,
        ck: Option<&Checkpoint>,
        sim: &crate::learn::core::device::SimBackend,
        num_envs: usize,
        table: &str,
    ) -> Result<(Self, Box<dyn VecEnv>)> {
        let counters: Counters = match ck {
            Some(ck) => serde_json::from_value(ck.learner.state.clone())
                .map_err(|e| Error::Config(format!("the checkpoint's {} state: {e}", table.to_uppercase())))?,
            None => Counters { seed: cfg.run.seed, ..Counters::default() },
        };
        let env_seed = (cfg.run.seed as u32).wrapping_add(counters.iteration as u32);
        let env = sim.make(&cfg.env, num_envs, env_seed)?;
        Ok((counters, env))
    }

    /// The RNG of an iteration, from (seed, iteration): a resumed run continues the stream.
    pub fn rng(&self) -> StdRng {
        iteration_rng(self.seed, self.iteration as u64 + 1)
    }
}

/// The env batch and the replay buffer it fills.
pub struct Collector {
    pub env: Box<dyn VecEnv>,
    pub replay: Replay,
    /// The current observations as the networks take them, `[n, obs_len]`.
    pub obs: Vec<f32>,
    px: Vec<u8>,
    /// Episodes finished since [`Collector::take_episodes`]: return, length, metric.
    episodes: Vec<(f64, f64, f64)>,
    /// A replay file to restore before the first step (`--resume`), read only when the
    /// run trains on: evaluating a checkpoint never loads a buffer of gigabytes.
    pending: Option<PathBuf>,
}

impl Collector {
    /// `field`: the config key that sizes the buffer (`sac.buffer_size`), named in errors.
    pub fn new(env: Box<dyn VecEnv>, field: &str, buffer_size: usize) -> Result<Self> {
        let n = env.num_envs();
        let kind = match env.obs_mode() {
            ObsMode::Pixels => ObsKind::Pixels,
            ObsMode::Hybrid => ObsKind::Hybrid(env.scalar_dim()),
            ObsMode::State => ObsKind::State(env.obs_dim()),
        };
        let replay = Replay::new(field, buffer_size, n, kind, env.action_space().dim())?;
        let mut c = Self { env, replay, obs: Vec::new(), px: Vec::new(), episodes: Vec::new(), pending: None };
        c.observe()?;
        if c.pixels() {
            c.replay.begin_pixels(&c.px, c.env.obs());
        }
        Ok(c)
    }

    /// As [`Collector::new`], for a learner on `device`: on burn's wgpu backend, with
    /// `on_device` (`run.replay_on_device`), a pixel buffer keeps its frames there too, and
    /// minibatches are gathered there ([`Replay::keep_frames_on`]).
    pub fn for_learner(
        env: Box<dyn VecEnv>,
        field: &str,
        buffer_size: usize,
        device: &Device,
        on_device: bool,
    ) -> Result<Self> {
        let mut c = Self::new(env, field, buffer_size)?;
        if on_device && c.pixels() && crate::learn::core::device::FrameGather::supports(device) {
            c.replay.keep_frames_on(device);
        }
        Ok(c)
    }

    fn pixels(&self) -> bool {
        self.env.obs_mode().pixels()
    }

    fn observe(&mut self) -> Result<()> {
        if self.pixels() {
            self.px.resize(self.env.num_envs() * PIXEL_OBS, 0);
            self.env.pixels_into(&mut self.px)?;
            pixel_rows(&self.px, self.env.obs(), &mut self.obs);
            Ok(())
        } else {
            read_obs(self.env.as_ref(), &mut self.obs)
        }
    }

    /// Step the batch with `actions` and store the transitions.
    pub fn step(&mut self, actions: &[f32]) -> Result<()> {
        self.env.step(actions)?;
        let out = self.env.outputs().clone();
        let n = self.env.num_envs();
        let done: Vec<usize> = (0..n).filter(|&i| out.done(i)).collect();
        for ep in out.episodes() {
            self.episodes.push((ep.ret as f64, ep.length as f64, ep.metric as f64));
        }
        if self.pixels() {
            let mut finals = Vec::with_capacity(done.len());
            for &i in &done {
                let mut s = vec![0u8; PIXEL_OBS];
                self.env.final_pixels_into(i, &mut s)?;
                finals.push((i, s, self.env.final_obs(i).to_vec()));
            }
            self.observe()?;
            self.replay.push_pixels(&self.px, &out.obs, &finals, actions, &out.rewards, &out.terminated);
        } else {
            let d = self.env.obs_dim();
            let mut next = out.obs.clone();
            for &i in &done {
                next[i * d..(i + 1) * d].copy_from_slice(self.env.final_obs(i));
            }
            let mut ended = vec![0u8; n];
            for &i in &done {
                ended[i] = 1;
            }
            self.replay.push_state(&self.obs, &next, actions, &out.rewards, &out.terminated, &ended);
            self.obs.copy_from_slice(&out.obs);
        }
        Ok(())
    }

    /// Uniform random actions over the action space (`learning_starts`), `[n, action_dim]`.
    pub fn random_actions(&self, rng: &mut StdRng) -> Vec<f32> {
        let space = self.env.action_space();
        let mut a = vec![0.0; self.env.num_envs() * space.dim()];
        space.sample(rng, &mut a);
        a
    }

    /// The metrics of the episodes finished since the last call (CleanRL's `charts/` keys).
    pub fn take_episodes(&mut self) -> Vec<(&'static str, f64)> {
        let eps = std::mem::take(&mut self.episodes);
        let col = |k: usize| eps.iter().map(|e| [e.0, e.1, e.2][k]).collect::<Vec<f64>>();
        episode_charts(&col(0), &col(1), &col(2)).to_vec()
    }

    /// Restore the buffer from `path` before the next step (see `pending`).
    pub fn restore_later(&mut self, path: PathBuf) {
        self.pending = Some(path);
    }

    /// Load a pending replay file, if any: a missing file (a run with `run.save_replay =
    /// false`) leaves the buffer empty, to refill; a damaged one is an error naming it.
    pub fn load_pending(&mut self) -> Result<Option<String>> {
        let Some(path) = self.pending.take() else { return Ok(None) };
        if !path.exists() {
            return Ok(Some(format!("{}: none saved; the replay buffer fills again", path.display())));
        }
        let ck = Checkpoint::read(&path)?;
        if ck.algorithm != "replay" {
            return Err(Error::Config(format!("{}: not a replay buffer (`{}`)", path.display(), ck.algorithm)));
        }
        let held = self.replay.len();
        self.replay.restore(&ck.learner, &path)?;
        if self.pixels() {
            // The batch starts new episodes: their first frames go in after the restored ones.
            self.replay.begin_pixels(&self.px, self.env.obs());
        }
        Ok(Some(format!("{}: restored {} transitions (was {held})", path.display(), self.replay.len())))
    }

    /// [`Collector::load_pending`] as the `Trainer::prepare_training` line an off-policy
    /// learner hands the CLI.
    pub fn prepare_training(&mut self) -> Result<Vec<String>> {
        Ok(self.load_pending()?.map(|m| format!("replay: {m}")).into_iter().collect())
    }

    /// Write the buffer to `path` (atomically, checksummed), for `--resume`.
    pub fn save_replay(&self, path: &Path, config: &str) -> Result<()> {
        if self.pending.is_some() {
            // Not loaded yet (no step since the resume): the file on disk is the buffer.
            return Ok(());
        }
        let ck = Checkpoint { algorithm: "replay".into(), config: config.into(), learner: self.replay.to_state() };
        ck.write(path)
    }
}

/// When an off-policy learner trains: `gradient_steps` updates every `train_freq` batch
/// steps, once `learning_starts` transitions were collected and the buffer holds a minibatch;
/// `total` ends the run.
#[derive(Clone, Copy, Debug)]
pub struct Schedule {
    pub total: u64,
    pub learning_starts: u64,
    pub train_freq: usize,
    pub gradient_steps: usize,
    pub batch_size: usize,
}

/// [`OffPolicy`]'s four accessors for a learner that keeps its [`Collector`] in `col` and its
/// [`Counters`] in `counters`.
macro_rules! collector_and_counters {
    () => {
        fn collector(&mut self) -> &mut $crate::learn::offpolicy::Collector {
            &mut self.col
        }

        fn collector_ref(&self) -> &$crate::learn::offpolicy::Collector {
            &self.col
        }

        fn counters(&mut self) -> &mut $crate::learn::offpolicy::Counters {
            &mut self.counters
        }

        fn counters_ref(&self) -> &$crate::learn::offpolicy::Counters {
            &self.counters
        }
    };
}
pub(crate) use collector_and_counters;

impl Schedule {
    /// The schedule an off-policy table's sizes give.
    pub fn of(s: &crate::learn::config::CommonSizes) -> Self {
        Self {
            total: s.total_steps(),
            learning_starts: s.learning_starts,
            train_freq: s.train_freq,
            gradient_steps: s.gradient_steps,
            batch_size: s.batch_size,
        }
    }
}

/// An off-policy learner: what [`run_iteration`] needs of it, and what its [`Trainer`]
/// (written once, below, for every off-policy learner) needs besides.
pub trait OffPolicy {
    /// Its config table's name, recorded in checkpoints.
    fn table(&self) -> &'static str;
    fn collector(&mut self) -> &mut Collector;
    fn collector_ref(&self) -> &Collector;
    fn counters(&mut self) -> &mut Counters;
    fn counters_ref(&self) -> &Counters;
    fn schedule(&self) -> Schedule;
    /// Actions of the learned (exploring) policy for the collector's observations.
    fn act(&mut self, rng: &mut StdRng) -> Result<Vec<f32>>;
    /// One gradient update from a replay minibatch.
    fn update(&mut self, rng: &mut StdRng);
    /// After a batch step's updates: refresh the acting copy of the policy.
    fn refresh(&mut self) -> Result<()>;
    /// One iteration ([`run_iteration`]) with its metrics, the episodes' and the losses.
    fn learn_iteration(&mut self) -> Result<Metrics>;
    /// Its networks and optimisers as named checkpoint parts.
    fn parts(&self) -> Result<Vec<(String, Vec<u8>)>>;
    /// The current policy, for evaluation and GIFs.
    fn acting_policy(&self) -> Result<Box<dyn Policy>>;
    /// Lines describing the learner, before the replay buffer's.
    fn describe(&self) -> Vec<String> {
        Vec::new()
    }
}

impl<L: OffPolicy> Trainer for L {
    fn algorithm(&self) -> &'static str {
        self.table()
    }

    fn prepare_training(&mut self) -> Result<Vec<String>> {
        self.collector().prepare_training()
    }

    fn iterate(&mut self) -> Result<Metrics> {
        self.learn_iteration()
    }

    fn iteration(&self) -> usize {
        self.counters_ref().iteration
    }

    fn global_step(&self) -> u64 {
        self.counters_ref().global_step
    }

    fn finished(&self) -> bool {
        self.counters_ref().global_step >= self.schedule().total
    }

    fn save(&self) -> Result<LearnerState> {
        let state = serde_json::to_value(self.counters_ref())
            .map_err(|e| Error::Learner(format!("the {} state: {e}", self.table().to_uppercase())))?;
        Ok(LearnerState { state, parts: self.parts()? })
    }

    fn save_replay(&self, path: &Path, config: &str) -> Result<()> {
        self.collector_ref().save_replay(path, config)
    }

    fn policy(&self) -> Result<Box<dyn Policy>> {
        self.acting_policy()
    }

    fn notes(&self) -> Vec<String> {
        let mut lines = self.describe();
        lines.push(self.collector_ref().replay.describe());
        lines
    }
}

/// One iteration of an off-policy learner: `ceil(ITERATION_TRANSITIONS / num_envs)` batch
/// steps (fewer at the end of the budget), uniform random actions before `learning_starts`,
/// the learner's after, and the updates the [`Schedule`] makes due. Returns the transitions
/// collected and the wall-clock seconds.
pub fn run_iteration<L: OffPolicy>(l: &mut L) -> Result<(u64, f64)> {
    l.collector().load_pending()?;
    let s = l.schedule();
    let mut rng = l.counters().rng();
    let n = l.collector().env.num_envs() as u64;
    let start = std::time::Instant::now();
    let first = l.counters().global_step;
    for _ in 0..ITERATION_TRANSITIONS.div_ceil(n as usize) {
        let step = l.counters().global_step;
        if step >= s.total {
            break;
        }
        let actions = if step < s.learning_starts { l.collector().random_actions(&mut rng) } else { l.act(&mut rng)? };
        l.collector().step(&actions)?;
        let step = step + n;
        l.counters().global_step = step;
        let due = step >= s.learning_starts
            && l.collector().replay.len() >= s.batch_size
            && (step / n).is_multiple_of(s.train_freq.max(1) as u64);
        if due && s.gradient_steps > 0 {
            for _ in 0..s.gradient_steps {
                l.update(&mut rng);
            }
            l.refresh()?;
        }
    }
    l.counters().iteration += 1;
    Ok((l.counters().global_step - first, start.elapsed().as_secs_f64().max(1e-9)))
}

/// Every float parameter of a module, flattened and without autodiff, in visiting order.
/// SAC's and TD3's networks take frames or a state vector, not both: `pixels+state` is
/// refused naming `env.obs` and the learners that take it.
pub(crate) fn refuse_hybrid(env: &dyn VecEnv, algo: &str) -> Result<()> {
    if env.obs_mode() != ObsMode::Hybrid {
        return Ok(());
    }
    Err(Error::invalid(
        "env.obs",
        format!(
            "\"pixels+state\": {algo}'s networks take \"pixels\" or \"state\" (ppo, a2c, reinforce and dqn take \"pixels+state\")"
        ),
    ))
}

pub(crate) fn params<M: Module>(m: &M) -> Vec<Tensor<1>> {
    struct Collect(Vec<Tensor<1>>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = param.val().inner();
            let n = t.shape().num_elements();
            self.0.push(t.reshape([n]));
        }
    }
    let mut c = Collect(Vec::new());
    m.visit(&mut c);
    c.0
}

/// Polyak averaging of a target network, `target <- tau * online + (1 - tau) * target`
/// (`tau = 1`: a copy), parameter by parameter, on the device; the two modules have one
/// architecture. Targets are kept without autodiff (`Module::valid`).
pub fn polyak<M: Module>(target: M, online: &M, tau: f32) -> M {
    struct Mix {
        online: std::vec::IntoIter<Tensor<1>>,
        tau: f32,
    }
    impl ModuleMapper for Mix {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let Some(src) = self.online.next() else { return param };
            let tau = self.tau;
            param.map(|t| {
                let o: Tensor<D> = src.reshape(t.dims());
                if tau >= 1.0 { o } else { o.mul_scalar(tau) + t.mul_scalar(1.0 - tau) }
            })
        }
    }
    target.map(&mut Mix { online: params(online).into_iter(), tau })
}

/// `[b, k]` floats on `device`.
pub fn tensor2(data: Vec<f32>, b: usize, k: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(data, [b, k]), device)
}

pub fn tensor1(data: Vec<f32>, device: &Device) -> Tensor<1> {
    let n = data.len();
    Tensor::from_data(TensorData::new(data, [n]), device)
}
