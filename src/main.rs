//! The `gpugym` command line: the only place that picks a backend.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use gpugym::envs::{ObsMode, REGISTRY};
use gpugym::render::{FRAME_PIXELS, FRAME_SIDE};
use gpugym::sim::gpu::GpuContext;
use gpugym::sim::{Backend, VecEnv};
use gpugym::{Env, EnvConfig};
use rand::SeedableRng;
use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Parser)]
#[command(name = "gpugym", version, about = "Thousands of small RL environments at once, on the GPU or the CPU")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// List the environments with their spaces.
    Envs {
        #[arg(long)]
        json: bool,
    },
    /// Measure env steps per second.
    Bench(BenchArgs),
    /// Transition oracle: JSON lines {"state": {...}, "action": a} in, next state out.
    Step {
        #[command(flatten)]
        env: EnvArgs,
        #[arg(long, value_enum, default_value = "cpu")]
        backend: Backend,
    },
    /// Train an agent with PPO (configs/ppo_<env>.toml); writes a run directory.
    Train(TrainArgs),
    /// Evaluate a run's deterministic policy (or with --sample its stochastic one).
    Eval {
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
    },
    /// Write a strip of the 64x64 frames an agent sees under random actions.
    Render {
        #[command(flatten)]
        env: EnvArgs,
        #[arg(long, default_value_t = 0)]
        seed: u32,
        /// Frames after the first.
        #[arg(long, default_value_t = 7)]
        steps: usize,
        /// Pixel scale of the PNG.
        #[arg(long, default_value_t = 2)]
        scale: usize,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, value_enum, default_value = "auto")]
        backend: Backend,
    },
}

/// Which env, with which params.
#[derive(Args, Clone)]
struct EnvArgs {
    /// Registry name (see `gpugym envs`).
    #[arg(long)]
    env: Option<String>,
    /// An env config TOML (configs/envs/<env>.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override a config value: `params.gravity=9.81`, `obs=pixels`, `preset=source`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

impl EnvArgs {
    fn resolve(&self) -> Result<EnvConfig> {
        let mut cfg = match (&self.config, &self.env) {
            (Some(path), env) => {
                let cfg = EnvConfig::load(path)?;
                if let Some(e) = env.as_deref().filter(|&e| e != cfg.env) {
                    bail!("--env {e} disagrees with `env = \"{}\"` in {}", cfg.env, path.display());
                }
                cfg
            }
            (None, Some(env)) => EnvConfig::new(env)?,
            (None, None) => bail!("name an env with --env (one of: {}) or a config with --config", names()),
        };
        for s in &self.sets {
            cfg.set(s)?;
        }
        Ok(cfg)
    }
}

#[derive(Args)]
struct TrainArgs {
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
    /// No progress bar (one line per update on stderr instead).
    #[arg(long)]
    quiet: bool,
    /// Sample actions on the host and read every step back, even where the rollout could
    /// stay on the GPU (to compare the two loops).
    #[arg(long)]
    host_actions: bool,
}

#[derive(Args)]
struct BenchArgs {
    /// Registry name, or `all`.
    #[arg(long, default_value = "all")]
    env: String,
    /// Observation mode; both when left out.
    #[arg(long, value_enum)]
    obs: Option<ObsMode>,
    #[arg(long, value_enum, default_value = "auto")]
    backend: Backend,
    /// Instances (default: 4096 on the CPU; 65536 state / 16384 pixel instances on a GPU).
    #[arg(long)]
    num_envs: Option<usize>,
    #[arg(long, default_value_t = 1000)]
    steps: usize,
    #[arg(long, default_value_t = 20)]
    warmup: usize,
    #[arg(long, default_value_t = 0)]
    seed: u32,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// GPU: upload host actions and read every output back after each step (as a host-side
    /// training loop would). Without it, actions are drawn on the device and nothing is read back.
    #[arg(long)]
    readback: bool,
    /// GPU without --readback: steps encoded per submission.
    #[arg(long, default_value_t = 100)]
    steps_per_submit: usize,
    /// One JSON object per env instead of a table row.
    #[arg(long)]
    json: bool,
}

fn names() -> String {
    REGISTRY.iter().map(|e| e.name).collect::<Vec<_>>().join(", ")
}

/// The GPU context a backend choice asks for (`auto`: a hardware GPU if there is one), with
/// a line on stderr saying what runs.
fn gpu_for(backend: Backend) -> Result<Option<Arc<GpuContext>>> {
    let ctx = match backend {
        Backend::Cpu => None,
        Backend::Gpu => Some(GpuContext::new()?),
        Backend::Auto => GpuContext::new().ok().filter(|c| !c.is_software()),
    };
    match &ctx {
        Some(c) => eprintln!("backend: gpu: {}", c.describe()),
        None if backend == Backend::Auto => {
            eprintln!("backend: cpu ({} threads; no hardware GPU adapter)", rayon::current_num_threads())
        }
        None => {}
    }
    Ok(ctx)
}

/// Build the batch on the GPU context if there is one, else on the CPU.
fn make(
    cfg: &EnvConfig,
    n: usize,
    seed: u32,
    ctx: &Option<Arc<GpuContext>>,
) -> Result<(Box<dyn VecEnv>, &'static str)> {
    let backend = if ctx.is_some() { Backend::Gpu } else { Backend::Cpu };
    let (env, _) = gpugym::sim::make(cfg, n, seed, backend, ctx.clone())?;
    Ok((env, if ctx.is_some() { "gpu" } else { "cpu" }))
}

fn main() {
    if let Err(e) = run(Cli::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Envs { json } => envs(json),
        Cmd::Bench(a) => bench(a),
        Cmd::Step { env, backend } => step(env.resolve()?, backend),
        Cmd::Train(a) => train(a),
        Cmd::Eval { run, episodes, backend, json, gif, gif_episodes, sample } => {
            eval(&run, episodes, backend, json, gif.map(|g| (g, gif_episodes)), sample)
        }
        Cmd::Render { env, seed, steps, scale, out, backend } => {
            render(env.resolve()?, seed, steps, scale, &out, backend)
        }
    }
}

fn envs(json: bool) -> Result<()> {
    for info in REGISTRY {
        let env = gpugym::sim::make_cpu(&EnvConfig::new(info.name)?, 1, 0)?;
        let space = env.action_space().describe();
        if json {
            let v = serde_json::json!({"env": info.name, "obs": info.default_obs, "obs_dim": env.obs_dim(), "pixels": [4, 64, 64], "action_space": space, "max_episode_steps": env.max_episode_steps(), "metric": env.metric_name(), "summary": info.summary});
            println!("{v}");
        } else {
            println!(
                "{:<13} obs: state ({}) | pixels (4, 64, 64)   actions: {:<22} limit: {:>5}   {}",
                info.name,
                env.obs_dim(),
                space,
                env.max_episode_steps(),
                info.summary
            );
        }
    }
    Ok(())
}

fn bench(a: BenchArgs) -> Result<()> {
    let list: Vec<&str> = if a.env == "all" { REGISTRY.iter().map(|e| e.name).collect() } else { vec![a.env.as_str()] };
    let modes = a.obs.map_or(vec![ObsMode::State, ObsMode::Pixels], |o| vec![o]);
    let ctx = gpu_for(a.backend)?;
    for (obs, name) in modes.iter().flat_map(|&o| list.iter().map(move |&n| (o, n))) {
        let mut cfg = EnvConfig::new(name)?;
        for s in &a.sets {
            cfg.set(s)?;
        }
        cfg.obs = Some(obs);
        let n = a.num_envs.unwrap_or(match (&ctx, obs) {
            (None, _) => 4096,
            (Some(_), ObsMode::State) => 65536,
            (Some(_), ObsMode::Pixels) => 16384,
        });
        let (mut env, backend) = make(&cfg, n, a.seed, &ctx)?;
        let mode = gpugym::bench::BenchMode { readback: a.readback, device_steps_per_submit: a.steps_per_submit };
        let r = gpugym::bench::run(env.as_mut(), backend, a.steps, a.warmup, a.seed as u64, mode)?;
        if a.json {
            println!("{}", serde_json::to_string(&r)?);
        } else {
            let frac = r
                .fraction_of_bandwidth
                .map(|f| {
                    format!(
                        "  ({:.0}% of {:.1} GB/s write bandwidth at 4 KiB/step)",
                        100.0 * f,
                        r.write_bandwidth_gbs.unwrap_or(0.0)
                    )
                })
                .unwrap_or_default();
            let how = if r.backend == "gpu" {
                format!(" actions={} readback={}", r.actions, r.readback)
            } else {
                String::new()
            };
            let obs = format!("{:?}", r.obs).to_lowercase();
            println!(
                "{:<13} {obs:<6} {:<4} N={:<8} {:>10.2} M steps/s{how}{frac}",
                r.env,
                r.backend,
                r.num_envs,
                r.steps_per_sec / 1e6
            );
        }
    }
    Ok(())
}

fn step(cfg: EnvConfig, backend: Backend) -> Result<()> {
    let ctx = match backend {
        Backend::Cpu => None,
        Backend::Gpu => Some(gpugym::sim::gpu::GpuContext::new()?),
        Backend::Auto => gpugym::sim::gpu::GpuContext::new().ok().filter(|c| !c.is_software()),
    };
    if backend == Backend::Auto {
        eprintln!(
            "backend: {}",
            ctx.as_ref().map(|c| format!("gpu: {}", c.describe())).unwrap_or_else(|| "cpu".into())
        );
    }
    gpugym::with_env!(cfg.env.as_str(), E => step_lines::<E>(&cfg, ctx))??;
    Ok(())
}

fn step_lines<E: Env>(cfg: &EnvConfig, gpu: Option<Arc<GpuContext>>) -> Result<()> {
    let p = cfg.params::<E>()?;
    let mut oracle = match gpu {
        Some(ctx) => Some(gpugym::oracle::GpuOracle::<E>::new(ctx, &cfg.env, p.clone())?),
        None => None,
    };
    let stdin = std::io::stdin();
    let mut out = std::io::stdout().lock();
    for (k, line) in stdin.lock().lines().enumerate() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let req = gpugym::oracle::parse::<E>(&line, &p).with_context(|| format!("input line {}", k + 1))?;
        let answer = match oracle.as_mut() {
            Some(g) => g.answer(&req)?,
            None => gpugym::oracle::answer::<E>(&req, &p),
        };
        writeln!(out, "{answer}")?;
    }
    Ok(())
}

fn render(
    mut cfg: EnvConfig,
    seed: u32,
    steps: usize,
    scale: usize,
    out: &std::path::Path,
    backend: Backend,
) -> Result<()> {
    if !(1..=16).contains(&scale) {
        bail!("--scale {scale}: expected 1..=16");
    }
    if steps > 4096 {
        bail!("--steps {steps}: expected at most 4096 frames in one strip");
    }
    cfg.obs = Some(ObsMode::Pixels);
    let (mut env, _) = make(&cfg, 1, seed, &gpu_for(backend)?)?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed as u64);
    let mut frames = vec![newest_frame(env.as_ref())?];
    let mut a = vec![0.0; env.action_space().dim()];
    for _ in 0..steps {
        env.action_space().sample(&mut rng, &mut a);
        env.step(&a)?;
        frames.push(newest_frame(env.as_ref())?);
    }
    write_strip(&frames, scale, out)?;
    eprintln!("wrote {} frames of {} to {}", frames.len(), cfg.env, out.display());
    Ok(())
}

/// The newest 64x64 frame of instance 0.
fn newest_frame(env: &dyn VecEnv) -> Result<Vec<u8>> {
    let mut stack = vec![0u8; 4 * FRAME_PIXELS];
    env.pixels_into(&mut stack)?;
    Ok(stack[3 * FRAME_PIXELS..].to_vec())
}

/// Frames side by side, each scaled by `scale`, with a 2-pixel gray gap.
fn write_strip(frames: &[Vec<u8>], scale: usize, out: &std::path::Path) -> Result<()> {
    let side = FRAME_SIDE * scale;
    let gap = 2;
    let w = frames.len() * (side + gap) - gap;
    let mut img = vec![96u8; w * side];
    for (k, f) in frames.iter().enumerate() {
        for y in 0..side {
            for x in 0..side {
                img[y * w + k * (side + gap) + x] = f[(y / scale) * FRAME_SIDE + x / scale];
            }
        }
    }
    let file = std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, side as u32);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(&img)?;
    Ok(())
}

/// The learner's device: burn's CPU backend (flex) with autodiff, chosen here and only here.
/// The learner's device and a line saying what it is.
fn learner_device(choice: Backend, sim: &gpugym::learn::SimBackend) -> Result<(burn::prelude::Device, String)> {
    let cpu = || {
        (burn::prelude::Device::flex().autodiff(), format!("burn flex (CPU, {} threads)", rayon::current_num_threads()))
    };
    let ctx = match (choice, &sim.ctx) {
        (Backend::Cpu, _) => return Ok(cpu()),
        (Backend::Auto, Some(ctx)) if !ctx.is_software() => ctx.clone(),
        (Backend::Auto, _) => return Ok(cpu()),
        (Backend::Gpu, Some(ctx)) => ctx.clone(),
        (Backend::Gpu, None) => gpugym::sim::gpu::GpuContext::new()?,
    };
    let shared = if sim.ctx.is_some() { ", shared with the simulator" } else { "" };
    Ok((gpugym::learn::wgpu_learner_device(&ctx)?, format!("burn wgpu on {}{shared}", ctx.describe())))
}

fn sim_backend(backend: Backend) -> Result<gpugym::learn::SimBackend> {
    let ctx = gpu_for(backend)?;
    Ok(gpugym::learn::SimBackend { backend: if ctx.is_some() { Backend::Gpu } else { Backend::Cpu }, ctx })
}

fn train(a: TrainArgs) -> Result<()> {
    let TrainArgs { config, backend, learner, out, sets, resume, quiet, host_actions } = a;
    use gpugym::learn::run::{RunDir, TrainConfig};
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
    let mut ppo = gpugym::learn::learner(&cfg, &run, &device, &sim, resuming)?;
    if host_actions {
        ppo.set_device_actions(false)?;
    }
    if ppo.observations_on_device() {
        eprintln!("observations: gathered from the simulator's frames into the learner's tensors on the GPU");
    }
    if ppo.actions_on_device() {
        eprintln!(
            "actions: sampled on the GPU and copied into the simulator's action buffer; outputs read back once per rollout"
        );
    }
    let total = cfg.ppo.num_updates() as u64 * cfg.ppo.batch_size() as u64;
    let bar = if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(total) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} steps  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_position(ppo.global_step);
    let mut recent = f64::NAN;
    // Ctrl-C: finish the current update, write the checkpoint, stop (a second Ctrl-C exits
    // at once; checkpoints are written atomically either way).
    static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    let _ = ctrlc::set_handler(|| {
        if STOP.swap(true, std::sync::atomic::Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\ninterrupted: finishing this update and writing the checkpoint (Ctrl-C again to quit now)");
    });
    let done = gpugym::learn::train_until(&mut ppo, &cfg, &mut run, &STOP, |m| {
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
            ppo.update,
            ppo.global_step,
            run.checkpoint_path().display()
        );
        println!("continue with: gpugym train --resume {}", run.path.display());
        std::process::exit(130);
    }
    let report = gpugym::learn::evaluate(&ppo, &cfg, &sim, cfg.run.eval_episodes)?;
    std::fs::write(run.path.join("eval.json"), serde_json::to_string_pretty(&report)?)?;
    let gif = run.path.join("episode.gif");
    gpugym::learn::record_gif(&ppo, &cfg, &gif, 1, 4, 500, false)?;
    println!("run directory: {}", run.path.display());
    println!("  metrics:    {}", run.path.join("metrics.csv").display());
    println!("  curve:      {}", run.path.join("curve.png").display());
    println!("  gif:        {} (one evaluation episode)", gif.display());
    println!("  checkpoint: {}", run.checkpoint_path().display());
    // The sampled policy too: it is what the training curve measures, and a pixel policy
    // can act well sampled before its argmax does.
    let sampled = gpugym::learn::evaluate_policy(&ppo, &cfg, &sim, cfg.run.eval_episodes, true)?;
    for r in [&report, &sampled] {
        println!(
            "  evaluation: {} episodes, {} policy: mean return {:.2} +- {:.2}, mean length {:.1}{}",
            r.episodes,
            r.policy,
            r.mean_return,
            r.std_return,
            r.mean_length,
            r.metric.map(|k| format!(", mean {k} {:.2}", r.mean_metric.unwrap_or(0.0))).unwrap_or_default()
        );
    }
    Ok(())
}

fn eval(
    run_dir: &std::path::Path,
    episodes: usize,
    backend: Backend,
    json: bool,
    gif: Option<(PathBuf, usize)>,
    sample: bool,
) -> Result<()> {
    let (run, cfg) = gpugym::learn::run::RunDir::open(run_dir)?;
    let sim = sim_backend(backend)?;
    let (device, _) = learner_device(Backend::Cpu, &sim)?;
    let ppo = gpugym::learn::learner(&cfg, &run, &device, &sim, true)?;
    if let Some((path, k)) = &gif {
        if *k == 0 {
            bail!("--gif-episodes 0: expected >= 1");
        }
        let n = gpugym::learn::record_gif(&ppo, &cfg, path, *k, 4, 1000, sample)?;
        eprintln!("wrote {n} frames of {k} episode(s) to {}", path.display());
    }
    let report = gpugym::learn::evaluate_policy(&ppo, &cfg, &sim, episodes, sample)?;
    if json {
        let mut v = serde_json::to_value(&report)?;
        if let (Some(k), Some(x)) = (report.metric, report.mean_metric) {
            v[format!("mean_{k}")] = serde_json::json!(x);
        }
        if let Some(o) = v.as_object_mut() {
            o.remove("returns");
        }
        println!("{v}");
    } else {
        println!(
            "{} episodes, {} policy: mean return {:.2} +- {:.2}, mean length {:.1}{}",
            report.episodes,
            report.policy,
            report.mean_return,
            report.std_return,
            report.mean_length,
            report.metric.map(|k| format!(", mean {k} {:.2}", report.mean_metric.unwrap_or(0.0))).unwrap_or_default()
        );
    }
    Ok(())
}
