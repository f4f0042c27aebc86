//! `gpugym train`: a run directory from a config (or `--resume` one), with a progress bar,
//! Ctrl-C that keeps the checkpoint, and the final evaluations and GIF.

use super::{learner_device, sim_backend};
use anyhow::{Result, bail};
use clap::Args;
use gpugym::learn::config::TrainConfig;
use gpugym::learn::run::RunDir;
use gpugym::sim::Backend;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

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
            if !sets.is_empty() {
                bail!(
                    "--set {}: a resumed run keeps the config it was started with ({}); start a new run with --config to change it",
                    sets.join(" --set "),
                    dir.join("config.toml").display()
                );
            }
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
    for note in trainer.notes().into_iter().chain(trainer.prepare_training()?) {
        eprintln!("{note}");
    }
    let total = trainer.total_steps().unwrap_or_else(|| cfg.algo.total_steps());
    // A terminal gets the bar; a log file, nohup or a cluster job (stderr not a terminal, where
    // the bar hides itself) gets one plain line at the first iteration, then every 30 s.
    let log_lines = !quiet && !std::io::stderr().is_terminal();
    let bar = if quiet || log_lines { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(total) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} steps  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_position(trainer.global_step());
    let mut recent = f64::NAN;
    let mut recent_metric = f64::NAN;
    let metric = gpugym::with_env!(cfg.env.env.as_str(), E => <E as gpugym::Env>::metric_name()).ok().flatten();
    let started = Instant::now();
    let first_step = trainer.global_step();
    let mut last_line: Option<Instant> = None;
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
        if let Some(x) = m.get("charts/episodic_metric").filter(|x| x.is_finite()) {
            recent_metric = x;
        }
        let sps = m.get("charts/SPS").unwrap_or(0.0);
        bar.set_position(m.global_step);
        // Neuroevolution: the generation's best and mean fitness (and NEAT's species).
        let key = |k: &str| m.get(&format!("neat/{k}")).or_else(|| m.get(&format!("es/{k}")));
        let fitness = match (key("fitness_best"), key("fitness_mean")) {
            (Some(b), Some(mean)) => {
                let species = m.get("neat/species").map(|s| format!("  species {s:.0}")).unwrap_or_default();
                format!("  fitness best {b:.2} mean {mean:.2}{species}")
            }
            _ => String::new(),
        };
        bar.set_message(format!("{sps:.0} steps/s  return {recent:.2}{fitness}"));
        if quiet {
            eprintln!("update {} step {} return {recent:.2} SPS {sps:.0}", m.update, m.global_step);
        }
        if log_lines && last_line.is_none_or(|t| t.elapsed().as_secs() >= 30 || m.global_step >= total) {
            last_line = Some(Instant::now());
            let secs = started.elapsed().as_secs_f64();
            let done = m.global_step.saturating_sub(first_step) as f64;
            let eta = if done > 0.0 { total.saturating_sub(m.global_step) as f64 * secs / done } else { f64::NAN };
            // No episode has ended yet: `-`, not NaN.
            let num = |x: f64| if x.is_finite() { format!("{x:.2}") } else { "-".into() };
            let metric = metric.map(|k| format!(" {k} {}", num(recent_metric))).unwrap_or_default();
            eprintln!(
                "progress: {} step {}/{total} ({:.0}%) {sps:.0} steps/s return {}{metric}{fitness} eta {}",
                clock(secs),
                m.global_step,
                100.0 * m.global_step as f64 / total.max(1) as f64,
                num(recent),
                clock(eta)
            );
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
    let policy = trainer.policy()?;
    let report = gpugym::learn::evaluate(policy.as_ref(), &cfg, &sim, cfg.run.eval_episodes, false)?;
    std::fs::write(run.path.join("eval.json"), serde_json::to_string_pretty(&report)?)?;
    let gif = run.path.join("episode.gif");
    gpugym::learn::record_gif(policy.as_ref(), &cfg, &gif, 1, 4, 500, false)?;
    println!("run directory: {}", run.path.display());
    println!("  metrics:    {}", run.metrics_path().display());
    println!("  curve:      {}", run.path.join("curve.png").display());
    println!("  gif:        {} (one evaluation episode)", gif.display());
    println!("  checkpoint: {}", run.checkpoint_path().display());
    for path in trainer.write_artifacts(&run.path)? {
        println!(
            "  {:<11} {}",
            format!("{}:", path.file_stem().and_then(|s| s.to_str()).unwrap_or("file")),
            path.display()
        );
    }
    // The sampled policy too: it is what the training curve measures, and a pixel policy
    // can act well sampled before its argmax does.
    let sampled = gpugym::learn::evaluate(policy.as_ref(), &cfg, &sim, cfg.run.eval_episodes, true)?;
    let page = gpugym::learn::run::report::write_report(&run, &cfg, &[report.clone(), sampled.clone()])?;
    println!("  report:     {} (open it in a browser)", page.display());
    println!("  tensorboard: tensorboard --logdir {}", run.path.display());
    for r in [&report, &sampled] {
        println!("  evaluation: {}", r.summary());
    }
    Ok(())
}

/// `h:mm:ss` (or `m:ss`) of seconds; `?` when unknown.
fn clock(secs: f64) -> String {
    if !secs.is_finite() {
        return "?".into();
    }
    let s = secs.round() as u64;
    if s >= 3600 {
        format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
    } else {
        format!("{}:{:02}", s / 60, s % 60)
    }
}
