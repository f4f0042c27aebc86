//! `gpugym train`: a run directory from a config (or `--resume` one), with a progress bar,
//! Ctrl-C that keeps the checkpoint, and the final evaluations and GIF.

use super::{learner_device, sim_backend};
use anyhow::{Result, bail};
use clap::Args;
use gpugym::learn::config::TrainConfig;
use gpugym::learn::run::RunDir;
use gpugym::sim::Backend;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Args)]
pub struct TrainArgs {
    /// A run config (see configs/ppo_cartpole.toml).
    #[arg(long, required_unless_present = "resume")]
    config: Option<PathBuf>,
    /// Where the simulator runs.
    #[arg(long, value_enum, default_value = "auto")]
    backend: Backend,
    /// Where the networks run: `cpu` = burn's flex backend; `gpu` = burn's wgpu backend
    /// on the simulator's GPU device (any adapter, lavapipe included); `auto` = the GPU
    /// when the simulator runs on a hardware GPU, else the CPU.
    #[arg(long, value_enum, default_value = "auto")]
    learner: Backend,
    /// Run directory (default: runs/<env>-<unix time>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override a config value: `ppo.learning_rate=1e-3`, `env.params.gravity=9.81`, `run.seed=2`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Continue the run in this directory from its last checkpoint.
    #[arg(long, conflicts_with_all = ["config", "out"])]
    resume: Option<PathBuf>,
    /// No progress bar (one line per iteration on stderr instead).
    #[arg(long)]
    quiet: bool,
    /// Sample actions on the host and read every step back, even where the rollout could
    /// stay on the GPU (to compare the two loops).
    #[arg(long)]
    host_actions: bool,
}

pub fn run(a: TrainArgs) -> Result<()> {
    let TrainArgs { config, backend, learner, out, sets, resume, quiet, host_actions } = a;
    let (mut run, cfg, resuming, sim) = match (&resume, &config) {
        (Some(dir), _) => {
            let (run, cfg) = RunDir::open(dir)?;
            (run, cfg, true, sim_backend(backend)?)
        }
        (None, Some(path)) => {
            let mut cfg = TrainConfig::load(path, &sets)?;
            let sim = sim_backend(backend)?;
            let hardware = sim.ctx.as_ref().is_some_and(|c| !c.is_software());
            if hardware && !cfg.run.gpu_set.is_empty() {
                eprintln!("simulator on a hardware GPU: applying run.gpu_set {:?}", cfg.run.gpu_set);
                cfg.apply_gpu_set()?;
            }
            (RunDir::create(out, &cfg)?, cfg, false, sim)
        }
        (None, None) => bail!("give --config FILE or --resume DIR"),
    };
    let (device, what) = learner_device(learner, &sim)?;
    eprintln!("learner: {what}; run directory: {}", run.path.display());
    let mut trainer = gpugym::learn::open_trainer(&cfg, &run, &device, &sim, resuming)?;
    if host_actions {
        trainer.sample_on_host()?;
    }
    for note in trainer.notes() {
        eprintln!("{note}");
    }
    let bar =
        if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(cfg.algo.total_steps()) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} steps  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_position(trainer.global_step());
    let mut recent = f64::NAN;
    // Ctrl-C: finish the current iteration, write the checkpoint, stop (a second Ctrl-C
    // exits at once; checkpoints are written atomically either way).
    static STOP: AtomicBool = AtomicBool::new(false);
    let _ = ctrlc::set_handler(|| {
        if STOP.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\ninterrupted: finishing this update and writing the checkpoint (Ctrl-C again to quit now)");
    });
    let done = gpugym::learn::train_until(trainer.as_mut(), &cfg, &mut run, &STOP, |m| {
        if let Some(r) = m.get("charts/episodic_return").filter(|r| r.is_finite()) {
            recent = r;
        }
        let sps = m.get("charts/SPS").unwrap_or(0.0);
        bar.set_position(m.global_step);
        bar.set_message(format!("{sps:.0} steps/s  return {recent:.2}"));
        if quiet {
            eprintln!("update {} step {} return {recent:.2} SPS {sps:.0}", m.update, m.global_step);
        }
    })?;
    bar.finish();
    if !done {
        println!(
            "stopped at update {} (step {}); checkpoint: {}",
            trainer.iteration(),
            trainer.global_step(),
            run.checkpoint_path().display()
        );
        println!("continue with: gpugym train --resume {}", run.path.display());
        std::process::exit(130);
    }
    let policy = trainer.policy();
    let report = gpugym::learn::evaluate(policy.as_ref(), &cfg, &sim, cfg.run.eval_episodes, false)?;
    std::fs::write(run.path.join("eval.json"), serde_json::to_string_pretty(&report)?)?;
    let gif = run.path.join("episode.gif");
    gpugym::learn::record_gif(policy.as_ref(), &cfg, &gif, 1, 4, 500, false)?;
    println!("run directory: {}", run.path.display());
    println!("  metrics:    {}", run.metrics_path().display());
    println!("  curve:      {}", run.path.join("curve.png").display());
    println!("  gif:        {} (one evaluation episode)", gif.display());
    println!("  checkpoint: {}", run.checkpoint_path().display());
    // The sampled policy too: it is what the training curve measures, and a pixel policy
    // can act well sampled before its argmax does.
    let sampled = gpugym::learn::evaluate(policy.as_ref(), &cfg, &sim, cfg.run.eval_episodes, true)?;
    for r in [&report, &sampled] {
        println!("  evaluation: {}", r.summary());
    }
    Ok(())
}
