//! `gpugym eval`: a run's policy from its checkpoint, over fresh episodes; a GIF on request.

use super::{learner_device, sim_backend};
use anyhow::{Result, bail};
use clap::Args;
use gpugym::learn::run::RunDir;
use gpugym::sim::Backend;
use std::path::PathBuf;

#[derive(Args)]
pub struct EvalArgs {
    #[arg(long)]
    run: PathBuf,
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    #[arg(long, value_enum, default_value = "cpu")]
    backend: Backend,
    /// One JSON object: episodes, mean_return, std_return, mean_length, the env's metric.
    #[arg(long)]
    json: bool,
    /// Also write an animated GIF of the policy (64x64 frames scaled by 4).
    #[arg(long)]
    gif: Option<PathBuf>,
    /// Episodes in the GIF, one after another (at most 1000 frames in all: long episodes
    /// show every k-th frame).
    #[arg(long, default_value_t = 1)]
    gif_episodes: usize,
    /// Sample actions from the policy (as in training) instead of taking its mode.
    #[arg(long)]
    sample: bool,
    /// Evaluate on a changed env (`track=test`, `spawn=anywhere`), after the run's own
    /// `run.eval_set`; the observation and action spaces must stay the policy's.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

pub fn run(a: EvalArgs) -> Result<()> {
    let (run, mut cfg) = RunDir::open(&a.run)?;
    let sim = sim_backend(a.backend)?;
    let (device, _) = learner_device(Backend::Cpu, &sim)?;
    let trainer = gpugym::learn::open_trainer(&cfg, &run, &device, &sim, true)?;
    let policy = trainer.policy()?;
    cfg.run.eval_set.extend(a.sets);
    if let Some(path) = &a.gif {
        if a.gif_episodes == 0 {
            bail!("--gif-episodes 0: expected >= 1");
        }
        let n = gpugym::learn::record_gif(policy.as_ref(), &cfg, path, a.gif_episodes, 4, 1000, a.sample)?;
        eprintln!("wrote {n} frames of {} episode(s) to {}", a.gif_episodes, path.display());
    }
    let report = gpugym::learn::evaluate(policy.as_ref(), &cfg, &sim, a.episodes, a.sample)?;
    if a.json {
        println!("{}", report.to_json()?);
    } else {
        println!("{}", report.summary());
    }
    Ok(())
}
