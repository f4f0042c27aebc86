//! The interface every algorithm implements for `gpugym train`, and what a trainer is built
//! with: where the simulator runs, the learner's GPU device, the run's checkpoint.

use crate::error::{Error, Result};
use crate::learn::config::TrainConfig;
use crate::learn::core::policy::Policy;
use crate::learn::run::checkpoint::{Checkpoint, LearnerState};
use crate::learn::run::{Metrics, RunDir};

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
    fn policy(&self) -> Result<Box<dyn Policy>>;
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
