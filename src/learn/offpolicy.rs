//! What SAC and DQN share: stepping the batch with the learner's actions, filling the replay
//! buffer (the final observation as the next state where an episode ended), the episodes
//! that finished, random actions for `learning_starts`, the schedule of gradient updates
//! and target-network updates, the replay file beside the checkpoint, and the counters a
//! checkpoint keeps.

use super::checkpoint::{Checkpoint, LearnerState};
use super::nets::PIXEL_OBS;
use super::obs::read_obs;
use super::replay::{ObsKind, Replay};
use super::stats::mean_or_nan;
use crate::envs::{ActionSpace, ObsMode};
use crate::error::{Error, Result};
use crate::sim::VecEnv;
use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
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
    /// The RNG of an iteration, from (seed, iteration): a resumed run continues the stream.
    pub fn rng(&self) -> StdRng {
        StdRng::seed_from_u64(self.seed ^ (self.iteration as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15))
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
        let kind = if env.obs_mode() == ObsMode::Pixels { ObsKind::Pixels } else { ObsKind::State(env.obs_dim()) };
        let replay = Replay::new(field, buffer_size, n, kind, env.action_space().dim())?;
        let mut c = Self { env, replay, obs: Vec::new(), px: Vec::new(), episodes: Vec::new(), pending: None };
        c.observe()?;
        if kind == ObsKind::Pixels {
            c.replay.begin_pixels(&c.px);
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
        if on_device && c.pixels() && super::device::FrameGather::supports(device) {
            c.replay.keep_frames_on(device);
        }
        Ok(c)
    }

    fn pixels(&self) -> bool {
        self.env.obs_mode() == ObsMode::Pixels
    }

    fn observe(&mut self) -> Result<()> {
        if self.pixels() {
            self.px.resize(self.env.num_envs() * PIXEL_OBS, 0);
            self.env.pixels_into(&mut self.px)?;
            self.obs.clear();
            self.obs.extend(self.px.iter().map(|&p| p as f32));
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
                finals.push((i, s));
            }
            self.observe()?;
            self.replay.push_pixels(&self.px, &finals, actions, &out.rewards, &out.terminated);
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
        let n = self.env.num_envs();
        match self.env.action_space() {
            ActionSpace::Discrete(k) => (0..n).map(|_| rng.random_range(0..*k) as f32).collect(),
            ActionSpace::Box { low, high } => (0..n)
                .flat_map(|_| low.iter().zip(high).map(|(l, h)| l + (h - l) * rng.random::<f32>()).collect::<Vec<_>>())
                .collect(),
        }
    }

    /// The metrics of the episodes finished since the last call (CleanRL's `charts/` keys).
    pub fn take_episodes(&mut self) -> Vec<(&'static str, f64)> {
        let eps = std::mem::take(&mut self.episodes);
        let col = |k: usize| eps.iter().map(|e| [e.0, e.1, e.2][k]).collect::<Vec<f64>>();
        vec![
            ("charts/episodic_return", mean_or_nan(&col(0))),
            ("charts/episodic_length", mean_or_nan(&col(1))),
            ("charts/episodes", eps.len() as f64),
            ("charts/episodic_metric", mean_or_nan(&col(2))),
        ]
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
            self.replay.begin_pixels(&self.px);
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

/// What every off-policy table has, checked alike (errors name `<table>.<field>`).
pub struct CommonSizes {
    pub total_timesteps: u64,
    pub num_envs: usize,
    pub batch_size: usize,
    pub buffer_size: usize,
    pub gamma: f32,
    pub tau: f32,
}

impl CommonSizes {
    pub fn validate(&self, table: &str) -> Result<()> {
        let bad = |f: &str, m: String| Err(Error::invalid(format!("{table}.{f}"), m));
        for (f, v) in [("num_envs", self.num_envs), ("batch_size", self.batch_size)] {
            if v == 0 {
                return bad(f, "0; expected >= 1".into());
            }
        }
        if self.total_timesteps < self.num_envs as u64 {
            return bad(
                "total_timesteps",
                format!("{}; expected at least num_envs = {}", self.total_timesteps, self.num_envs),
            );
        }
        if self.buffer_size < self.batch_size.max(self.num_envs) {
            return bad(
                "buffer_size",
                format!(
                    "{}; expected at least batch_size ({}) and num_envs ({})",
                    self.buffer_size, self.batch_size, self.num_envs
                ),
            );
        }
        for (f, v) in [("gamma", self.gamma), ("tau", self.tau)] {
            if !(v > 0.0 && v <= 1.0) {
                return bad(f, format!("{v}; expected a value in (0, 1]"));
            }
        }
        Ok(())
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

/// What [`run_iteration`] needs of a learner.
pub trait OffPolicy {
    fn collector(&mut self) -> &mut Collector;
    fn counters(&mut self) -> &mut Counters;
    fn schedule(&self) -> Schedule;
    /// Actions of the learned (exploring) policy for the collector's observations.
    fn act(&mut self, rng: &mut StdRng) -> Vec<f32>;
    /// One gradient update from a replay minibatch.
    fn update(&mut self, rng: &mut StdRng);
    /// After a batch step's updates: refresh the acting copy of the policy.
    fn refresh(&mut self);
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
        let actions = if step < s.learning_starts { l.collector().random_actions(&mut rng) } else { l.act(&mut rng) };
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
            l.refresh();
        }
    }
    l.counters().iteration += 1;
    Ok((l.counters().global_step - first, start.elapsed().as_secs_f64().max(1e-9)))
}

/// Every float parameter of a module, flattened and without autodiff, in visiting order.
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

/// A module's record as checkpoint bytes, and back.
pub fn module_bytes<M: Module>(m: &M) -> Result<Vec<u8>> {
    let err = |e: burn::store::RecordError| Error::Config(format!("serialising the checkpoint: {e}"));
    Ok(m.clone().into_record().into_bytes().map_err(err)?.to_vec())
}

pub fn load_module<M: Module>(m: M, state: &LearnerState, part: &str) -> Result<M> {
    let path = Path::new("checkpoint.bin");
    let bad = |e: burn::store::RecordError| Error::Config(format!("checkpoint.bin, part `{part}`: {e}"));
    let bytes = state.part(part, path)?.to_vec();
    let record = burn::store::ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes)).map_err(bad)?;
    m.try_load_record(record).map_err(bad)
}

/// A linear schedule from `start` to `end` over `duration` steps, then `end` (CleanRL's
/// `linear_schedule`).
pub fn linear_schedule(start: f64, end: f64, duration: f64, t: f64) -> f64 {
    let slope = (end - start) / duration.max(1.0);
    (slope * t + start).max(end.min(start))
}

/// `[b, k]` floats on `device`.
pub fn tensor2(data: Vec<f32>, b: usize, k: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(data, [b, k]), device)
}

pub fn tensor1(data: Vec<f32>, device: &Device) -> Tensor<1> {
    let n = data.len();
    Tensor::from_data(TensorData::new(data, [n]), device)
}
