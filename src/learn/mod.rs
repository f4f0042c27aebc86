//! The learning layer. Shared by every algorithm, bottom up:
//!
//! - [`dist`]: action distributions (categorical, diagonal Gaussian), sampled on the host
//!   and on the device, with log-probabilities, entropies and modes;
//! - [`nets`]: networks (MLPs, the Nature-CNN family, PPO's actor-critic) and their init;
//! - [`obs`]: a batch's observations as the networks take them, final observations;
//! - [`device`]: on-device frame gathers, noise and action copies, when the simulator and
//!   the learner share a GPU;
//! - [`optim`], [`stats`]: global-norm gradient clipping, running moments;
//! - [`policy`]: the [`Policy`] seam that [`eval`] (evaluation, GIFs) uses;
//! - [`config`]: the run config, whose algorithm table picks the trainer;
//! - [`checkpoint`], [`run`], [`plot`], [`tensorboard`], [`report`]: checkpoints, run
//!   directories and metrics, curves, TensorBoard event files, `report.html`;
//! - [`trainer`]: the [`Trainer`] interface `gpugym train` drives, where the simulator runs
//!   ([`SimBackend`]), burn's wgpu device on the simulator's GPU; here: [`open_trainer`] and
//!   [`train_until`], the loop that drives it;
//! - [`replay`], [`offpolicy`]: the replay buffer and what the off-policy learners share.
//!
//! - [`population`]: a population of networks evaluated on the batch, one genome or member
//!   per group of instances (the neuroevolution trainers').
//!
//! The algorithms are siblings on top: [`ppo`], [`sac`], [`dqn`], [`td3`] (and DDPG), [`es`],
//! [`neat`]. Adding one is a folder beside them, a variant of [`config::AlgoConfig`] and an
//! arm in [`open_trainer`] (see `ARCHITECTURE.md`). The device is chosen by the caller (the
//! binary): library code never picks one.

pub mod config;
pub mod core;
pub mod dqn;
pub mod es;
pub mod neat;
pub mod nets;
pub mod offpolicy;
pub mod population;
pub mod ppo;
pub mod run;
pub mod sac;
pub mod td3;
pub mod trainer;

pub use self::core::device::{SimBackend, wgpu_learner_device};
pub use self::core::policy::Policy;
pub use run::eval::{EvalReport, evaluate, record_gif};
pub use trainer::{Trainer, read_checkpoint};

use crate::error::Result;
use burn::prelude::Device;
use config::{AlgoConfig, TrainConfig};
use run::checkpoint::Checkpoint;
use run::{Metrics, RunDir};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The least training time between two redraws of a run's `curve.png`.
const PLOT_EVERY: Duration = Duration::from_secs(10);

/// The trainer a config's algorithm table names, fresh or (`resume`) from the run's
/// checkpoint.
pub fn open_trainer(
    cfg: &TrainConfig,
    run: &RunDir,
    device: &Device,
    sim: &SimBackend,
    resume: bool,
) -> Result<Box<dyn Trainer>> {
    let ck = if resume { Some(read_checkpoint(cfg, run)?) } else { None };
    let replay = resume.then(|| run.replay_path());
    Ok(match &cfg.algo {
        AlgoConfig::Ppo(_) | AlgoConfig::A2c(_) | AlgoConfig::Reinforce(_) => {
            let mut p = ppo::Ppo::open(cfg, sim, device, ck.as_ref())?;
            p.set_run_dir(&run.path);
            Box::new(p)
        }
        AlgoConfig::Sac(_) => Box::new(sac::Sac::open(cfg, sim, device, ck.as_ref(), replay)?),
        AlgoConfig::Dqn(_) => Box::new(dqn::Dqn::open(cfg, sim, device, ck.as_ref(), replay)?),
        AlgoConfig::Td3(_) => Box::new(td3::Td3::open(cfg, sim, device, ck.as_ref(), replay)?),
        AlgoConfig::Es(_) => Box::new(es::Es::open(cfg, sim, ck.as_ref())?),
        AlgoConfig::Neat(_) => Box::new(neat::Neat::open(cfg, sim, ck.as_ref())?),
    })
}

/// A run directory's policy, restored from its checkpoint by the learner that wrote it, for
/// acting outside gpugym's own loops (the Python package's `load_policy`): it acts as
/// `gpugym eval` does. Its networks run on burn's CPU backend.
pub struct LoadedPolicy {
    policy: Box<dyn Policy>,
    /// The run's config (its env, as trained, without `run.eval_set`).
    pub config: TrainConfig,
    /// The env's spaces.
    pub spec: crate::sim::BatchSpec,
    /// Floats per observation: the state's, or `4 * 64 * 64` for pixel stacks.
    pub obs_len: usize,
    rng: Option<rand::rngs::StdRng>,
}

impl LoadedPolicy {
    /// The policy of the run directory `run`; with `sample` it draws its actions (as in
    /// training) from an RNG seeded by `seed` (default: the one `gpugym eval --sample` seeds),
    /// else it takes the distribution's mode.
    pub fn open(run: &std::path::Path, sample: bool, seed: Option<u64>) -> Result<Self> {
        use rand::SeedableRng;
        let (dir, config) = RunDir::open(run)?;
        let sim = SimBackend::cpu();
        let trainer = open_trainer(&config, &dir, &Device::flex().autodiff(), &sim, true)?;
        let policy = trainer.policy()?;
        let probe = sim.make(&config.env, 1, 0)?;
        Ok(Self {
            policy,
            obs_len: self::core::obs::obs_len(probe.as_ref()),
            spec: probe.spec().clone(),
            rng: sample.then(|| {
                rand::rngs::StdRng::seed_from_u64(seed.unwrap_or(config.run.seed ^ run::eval::EVAL_SAMPLE_SEED))
            }),
            config,
        })
    }

    /// The env `gpugym eval` plays the policy on: the run's, with its `run.eval_set` applied.
    pub fn eval_env(&self) -> Result<crate::EnvConfig> {
        Ok(run::eval::eval_config(&self.config)?.env)
    }

    /// What seeds the batch of `gpugym eval` (its instances' episodes).
    pub fn eval_seed(&self) -> u32 {
        (self.config.run.seed as u32) ^ run::eval::EVAL_ENV_SEED
    }

    /// Env actions `[n, action_dim]` for `n` observations `[n, obs_len]` (state floats, or
    /// flattened `[4, 64, 64]` stacks as 0..255 floats); the length and finiteness are checked.
    pub fn act(&mut self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        if n == 0 || obs.len() != n * self.obs_len {
            return Err(crate::error::Error::invalid(
                "obs",
                format!("{} floats for {n} observations; expected n >= 1 and {} floats each", obs.len(), self.obs_len),
            ));
        }
        if let Some(i) = obs.iter().position(|x| !x.is_finite()) {
            return Err(crate::error::Error::invalid(
                "obs",
                format!("{} in observation {}; expected finite values", obs[i], i / self.obs_len),
            ));
        }
        let mode = match self.rng.as_mut() {
            Some(r) => self::core::dist::Sampling::Sample(r),
            None => self::core::dist::Sampling::Mode,
        };
        self.policy.act(obs, n, mode)
    }
}

/// Write the trainer's checkpoint atomically, with its algorithm and config (and, for an
/// off-policy learner with `run.save_replay`, its replay buffer first, beside it).
pub fn save_checkpoint(trainer: &dyn Trainer, cfg: &TrainConfig, run: &RunDir) -> Result<()> {
    if cfg.run.save_replay {
        trainer.save_replay(&run.replay_path(), &cfg.to_toml()?)?;
    }
    let ck = Checkpoint { algorithm: trainer.algorithm().into(), config: cfg.to_toml()?, learner: trainer.save()? };
    ck.write(&run.checkpoint_path())
}

/// Train to the end of the config's budget, logging and checkpointing as it goes.
pub fn train(
    trainer: &mut dyn Trainer,
    cfg: &TrainConfig,
    run: &mut RunDir,
    on_update: impl FnMut(&Metrics),
) -> Result<()> {
    train_until(trainer, cfg, run, &AtomicBool::new(false), on_update).map(|_| ())
}

/// [`train`], stopping after the iteration during which `stop` was set (Ctrl-C in the CLI):
/// the checkpoint is then written at once, so `--resume` continues from that iteration.
/// Returns whether the budget was reached (false: stopped early).
pub fn train_until(
    trainer: &mut dyn Trainer,
    cfg: &TrainConfig,
    run: &mut RunDir,
    stop: &AtomicBool,
    mut on_update: impl FnMut(&Metrics),
) -> Result<bool> {
    let mut last_plot: Option<Instant> = None;
    while !trainer.finished() {
        let m = trainer.iterate()?;
        run.log(&m)?;
        on_update(&m);
        let stopping = stop.load(Ordering::SeqCst);
        if stopping || trainer.iteration().is_multiple_of(cfg.run.checkpoint_every.max(1)) || trainer.finished() {
            save_checkpoint(trainer, cfg, run)?;
            trainer.write_artifacts(&run.path)?;
            // Drawing the curve costs more than a small learner's ten updates: at most once
            // per PLOT_EVERY of training, and when the run stops.
            if stopping || trainer.finished() || last_plot.is_none_or(|t: Instant| t.elapsed() >= PLOT_EVERY) {
                run.plot(cfg)?;
                last_plot = Some(Instant::now());
            }
        }
        if stopping {
            return Ok(false);
        }
    }
    run.plot(cfg)?;
    Ok(true)
}
