//! The interface every algorithm implements for `gpugym train`, and what a trainer is built
//! with: where the simulator runs, the learner's GPU device, the run's checkpoint.

use super::checkpoint::{Checkpoint, LearnerState};
use super::config::TrainConfig;
use super::policy::Policy;
use super::run::{Metrics, RunDir};
use crate::config::EnvConfig;
use crate::error::{Error, Result};
use crate::sim::gpu::GpuContext;
use crate::sim::{Backend, VecEnv};
use burn::prelude::Device;
use std::sync::Arc;

/// What `gpugym train` drives, whatever the algorithm.
pub trait Trainer {
    /// The algorithm's config table (`ppo`), recorded in checkpoints.
    fn algorithm(&self) -> &'static str;
    /// One iteration (PPO: a rollout and an update), with its metrics.
    fn iterate(&mut self) -> Result<Metrics>;
    /// Iterations done.
    fn iteration(&self) -> usize;
    /// Env decisions taken, all instances together (the progress bar's position).
    fn global_step(&self) -> u64;
    /// Whether the config's budget is spent.
    fn finished(&self) -> bool;
    /// The state a checkpoint keeps; the algorithm's constructor restores it.
    fn save(&self) -> Result<LearnerState>;
    /// Write what the run needs beside the checkpoint to resume (an off-policy learner's
    /// replay buffer) to `path`, atomically; `config` is the resolved config's TOML.
    fn save_replay(&self, _path: &std::path::Path, _config: &str) -> Result<()> {
        Ok(())
    }
    /// The current policy, for evaluation and GIFs.
    fn policy(&self) -> Box<dyn Policy + '_>;
    /// Sample actions on the host and read every step back, where the rollout would stay
    /// on the device (`--host-actions`, to compare the two loops).
    fn sample_on_host(&mut self) -> Result<()> {
        Ok(())
    }
    /// Load what only training needs, before the first iteration (an off-policy run's replay
    /// buffer on `--resume`; evaluation never calls it), with a line saying what was loaded.
    /// Without the call the first `iterate` loads it.
    fn prepare_training(&mut self) -> Result<Vec<String>> {
        Ok(Vec::new())
    }
    /// The budget in env decisions where the config alone cannot say it (ES: generations x
    /// instances x the longest episode, an upper bound); else the config's.
    fn total_steps(&self) -> Option<u64> {
        None
    }
    /// Write what a person looks at besides the curve into the run directory (NEAT: the
    /// best genome's `network.png` and `best_genome.json`), beside each checkpoint; returns
    /// the files written.
    fn write_artifacts(&self, _dir: &std::path::Path) -> Result<Vec<std::path::PathBuf>> {
        Ok(Vec::new())
    }
    /// Lines saying how the rollout runs (where observations and actions live).
    fn notes(&self) -> Vec<String> {
        Vec::new()
    }
}

/// Where the simulator runs during training and evaluation.
#[derive(Clone)]
pub struct SimBackend {
    pub backend: Backend,
    pub ctx: Option<Arc<GpuContext>>,
}

impl SimBackend {
    pub fn cpu() -> Self {
        Self { backend: Backend::Cpu, ctx: None }
    }

    pub fn make(&self, env: &EnvConfig, n: usize, seed: u32) -> Result<Box<dyn VecEnv>> {
        Ok(crate::sim::make(env, n, seed, self.backend, self.ctx.clone())?.0)
    }
}

/// burn's wgpu backend on the simulator's own adapter, device and queue (one GPU context
/// for the env batch and the networks), autodiff-wrapped for training. burn compiles its
/// kernels to WGSL here (no SPIR-V passthrough, no fusion), so the device needs no
/// features beyond the ones `GpuContext` opens.
pub fn wgpu_learner_device(ctx: &GpuContext) -> Result<Device> {
    let setup = burn::tensor::wgpu::WgpuSetup {
        instance: ctx.instance.clone(),
        adapter: ctx.adapter.clone(),
        device: ctx.device.clone(),
        queue: ctx.queue.clone(),
        backend: ctx.info.backend,
    };
    let device = Device::wgpu_options()
        .setup(setup)
        .init()
        .map_err(|e| Error::Gpu(format!("burn's wgpu runtime on {}: {e}", ctx.describe())))?;
    Ok(device.autodiff())
}

/// The run's checkpoint, read, checked, and refused unless the config's algorithm wrote it.
pub fn read_checkpoint(cfg: &TrainConfig, run: &RunDir) -> Result<Checkpoint> {
    let path = run.checkpoint_path();
    let ck = Checkpoint::read(&path)?;
    if ck.algorithm != cfg.algo.name() {
        return Err(Error::Config(format!(
            "{}: written by the `{}` trainer, but the run's config trains with `{}`",
            path.display(),
            ck.algorithm,
            cfg.algo.name()
        )));
    }
    Ok(ck)
}
