//! The learner: PPO (discrete and continuous) on burn, consuming the batched simulator.
//! Networks in [`nets`], the algorithm in [`ppo`] (one file, read top to bottom, CleanRL's
//! names), run directories, metrics and checkpoints in [`run`]. The device is chosen by the
//! caller (the binary): library code never picks one.

pub mod device;
pub mod nets;
pub mod ppo;
pub mod run;

use crate::error::{Error, Result};
use crate::sim::gpu::GpuContext;
use crate::sim::{Backend, VecEnv};
use burn::module::Module;
use burn::prelude::Device;
use ppo::{Metrics, Ppo};
use run::{CheckpointState, RunDir, TrainConfig};
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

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

    fn make(&self, cfg: &TrainConfig, n: usize, seed: u32) -> Result<Box<dyn VecEnv>> {
        Ok(crate::sim::make(&cfg.env, n, seed, self.backend, self.ctx.clone())?.0)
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

/// Build the learner for a config, fresh or from the run's checkpoint.
pub fn learner(cfg: &TrainConfig, run: &RunDir, device: &Device, sim: &SimBackend, resume: bool) -> Result<Ppo> {
    let seed = cfg.run.seed;
    let mut state = None;
    let mut weights = None;
    if resume {
        let path = run.checkpoint_path();
        let bytes = std::fs::read(&path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
        let (s, model, optim) = run::unpack_checkpoint(&bytes, &path)?;
        state = Some(s);
        weights = Some((model, optim));
    }
    // A resumed run starts new episodes (the env keys differ from the first run's).
    let env_seed = (seed as u32).wrapping_add(state.as_ref().map_or(0, |s| s.update as u32));
    let env = sim.make(cfg, cfg.ppo.num_envs, env_seed)?;
    let mut ppo = Ppo::new(cfg.ppo.clone(), env, device.clone(), seed)?;
    if let (Some(s), Some((model, optim))) = (state, weights) {
        let bad = |e: burn::store::RecordError| Error::Config(format!("{}: {e}", run.checkpoint_path().display()));
        let record = burn::store::ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(model)).map_err(bad)?;
        ppo.model = ppo.model.clone().try_load_record(record).map_err(bad)?;
        ppo.optim = ppo.optim.clone().from_bytes(burn::tensor::Bytes::from_bytes_vec(optim)).map_err(bad)?;
        ppo.update = s.update;
        ppo.global_step = s.global_step;
        ppo.return_rms = s.return_rms.unwrap_or_default();
    }
    Ok(ppo)
}

/// Write the learner's checkpoint atomically.
pub fn save_checkpoint(ppo: &Ppo, run: &RunDir) -> Result<()> {
    let gpu = |e: burn::store::RecordError| Error::Config(format!("serialising the checkpoint: {e}"));
    let model = ppo.model.clone().into_record().into_bytes().map_err(gpu)?;
    let optim = ppo.optim.into_bytes().map_err(gpu)?;
    let state = CheckpointState {
        update: ppo.update,
        global_step: ppo.global_step,
        seed: ppo.seed,
        return_rms: Some(ppo.return_rms.clone()),
    };
    run::write_atomic(&run.checkpoint_path(), &run::pack_checkpoint(&state, &model, &optim))
}

/// Train to the end of the config's budget, logging and checkpointing as it goes.
pub fn train(ppo: &mut Ppo, cfg: &TrainConfig, run: &mut RunDir, on_update: impl FnMut(&Metrics)) -> Result<()> {
    train_until(ppo, cfg, run, &AtomicBool::new(false), on_update).map(|_| ())
}

/// [`train`], stopping after the update during which `stop` was set (Ctrl-C in the CLI):
/// the checkpoint is then written at once, so `--resume` continues from that update.
/// Returns whether the budget was reached (false: stopped early).
pub fn train_until(
    ppo: &mut Ppo,
    cfg: &TrainConfig,
    run: &mut RunDir,
    stop: &AtomicBool,
    mut on_update: impl FnMut(&Metrics),
) -> Result<bool> {
    while !ppo.finished() {
        let m = ppo.iterate()?;
        run.log(&m)?;
        on_update(&m);
        let stopping = stop.load(Ordering::SeqCst);
        if stopping || ppo.update.is_multiple_of(cfg.run.checkpoint_every.max(1)) || ppo.finished() {
            save_checkpoint(ppo, run)?;
            run.plot()?;
        }
        if stopping {
            return Ok(false);
        }
    }
    run.plot()?;
    Ok(true)
}

/// The evaluation report (`gpugym eval --json`).
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    pub env: String,
    /// `deterministic` (the distribution's mode) or `sampled`.
    pub policy: &'static str,
    pub episodes: usize,
    pub mean_return: f64,
    pub std_return: f64,
    pub mean_length: f64,
    /// Fraction of episodes that ran to the step limit (truncated, not terminated).
    pub full_length_rate: f64,
    /// The env's own metric (`hits`, `landings`), if it has one.
    pub metric: Option<&'static str>,
    pub mean_metric: Option<f64>,
    /// Returns of each episode.
    pub returns: Vec<f64>,
}

/// Run the deterministic policy for `episodes` episodes (one per instance).
pub fn evaluate(ppo: &Ppo, cfg: &TrainConfig, sim: &SimBackend, episodes: usize) -> Result<EvalReport> {
    evaluate_policy(ppo, cfg, sim, episodes, false)
}

/// [`evaluate`], or with `sampled` the stochastic policy as it acts in training (CleanRL's
/// evaluation scripts sample): seeded from the run's seed, so repeatable.
pub fn evaluate_policy(
    ppo: &Ppo,
    cfg: &TrainConfig,
    sim: &SimBackend,
    episodes: usize,
    sampled: bool,
) -> Result<EvalReport> {
    if episodes == 0 {
        return Err(Error::invalid("episodes", "0; expected >= 1"));
    }
    let mut eval_cfg = cfg.clone();
    for s in &cfg.run.eval_set {
        eval_cfg.env.set(s)?;
    }
    let mut env = sim.make(&eval_cfg, episodes, (cfg.run.seed as u32) ^ 0x5EED_E7A1)?;
    let limit = env.max_episode_steps();
    let metric = env.metric_name();
    let sample = sampled.then_some(cfg.run.seed ^ 0xE7A1_5A3D);
    let res = ppo::evaluate(&ppo.model, env.as_mut(), &ppo.device, sample)?;
    let n = res.len().max(1) as f64;
    let mean_return = res.iter().map(|r| r.0).sum::<f64>() / n;
    let std_return = (res.iter().map(|r| (r.0 - mean_return).powi(2)).sum::<f64>() / n).sqrt();
    Ok(EvalReport {
        env: cfg.env.env.clone(),
        policy: if sampled { "sampled" } else { "deterministic" },
        episodes: res.len(),
        mean_return,
        std_return,
        mean_length: res.iter().map(|r| r.1 as f64).sum::<f64>() / n,
        full_length_rate: res.iter().filter(|r| r.1 >= limit).count() as f64 / n,
        metric,
        mean_metric: metric.map(|_| res.iter().map(|r| r.2).sum::<f64>() / n),
        returns: res.iter().map(|r| r.0).collect(),
    })
}

/// Write an animated GIF of `episodes` episodes of the deterministic (or with `sampled`,
/// the stochastic, seeded) policy, from the
/// 64x64 frames the env renders, scaled by `scale`, at most `max_frames` frames (every
/// k-th frame of long episodes). A state-observation policy drives a state batch while a
/// pixel batch of the same seed takes the same actions: same keys, same episode, frames to
/// watch. Returns the number of frames written.
pub fn record_gif(
    ppo: &Ppo,
    cfg: &TrainConfig,
    path: &std::path::Path,
    episodes: usize,
    scale: usize,
    max_frames: usize,
    sampled: bool,
) -> Result<usize> {
    use crate::envs::ObsMode;
    use crate::render::{FRAME_PIXELS, FRAME_SIDE};
    let mut eval_cfg = cfg.clone();
    for s in &cfg.run.eval_set {
        eval_cfg.env.set(s)?;
    }
    let seed = (cfg.run.seed as u32) ^ 0x61F0;
    let mut pixel_cfg = eval_cfg.env.clone();
    pixel_cfg.obs = Some(ObsMode::Pixels);
    let mut view = crate::sim::make_cpu(&pixel_cfg, 1, seed)?;
    let mut driver = if eval_cfg.env.obs_mode() == ObsMode::Pixels {
        None
    } else {
        Some(crate::sim::make_cpu(&eval_cfg.env, 1, seed)?)
    };
    let policy = ppo.model.valid();
    let space = view.action_space().clone();
    let log_std = policy.log_std.as_ref().map(|p| p.val().into_data().try_to_vec::<f32>().unwrap_or_default());
    let stride = (view.max_episode_steps() as usize * episodes).div_ceil(max_frames.max(1)).max(1);
    let mut frames: Vec<Vec<u8>> = Vec::new();
    let mut stack = vec![0u8; 4 * FRAME_PIXELS];
    let (mut done, mut t) = (0, 0usize);
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(cfg.run.seed ^ 0x61F0_5A3D);
    while done < episodes {
        view.pixels_into(&mut stack)?;
        if t % stride == 0 {
            frames.push(stack[3 * FRAME_PIXELS..].to_vec());
        }
        let obs: Vec<f32> = match &driver {
            Some(d) => d.obs().to_vec(),
            None => stack.iter().map(|&p| p as f32).collect(),
        };
        let (out, _) = ppo::forward_pub(&policy, &obs, &ppo.device);
        let mode = if sampled { ppo::Policy::Sample(&mut rng) } else { ppo::Policy::Mode };
        let a = ppo::act(&space, &out, log_std.as_deref(), 1, mode);
        view.step(&a.env)?;
        if let Some(d) = driver.as_mut() {
            d.step(&a.env)?;
        }
        done += (view.terminated()[0] | view.truncated()[0]) as usize;
        t += 1;
    }
    let side = FRAME_SIDE * scale.clamp(1, 16);
    let palette: Vec<u8> = (0..=255u8).flat_map(|g| [g, g, g]).collect();
    let file = std::fs::File::create(path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
    let gif_err = |e: gif::EncodingError| Error::Config(format!("writing {}: {e}", path.display()));
    let mut enc =
        gif::Encoder::new(std::io::BufWriter::new(file), side as u16, side as u16, &palette).map_err(gif_err)?;
    enc.set_repeat(gif::Repeat::Infinite).map_err(gif_err)?;
    let k = side / FRAME_SIDE;
    for f in &frames {
        let mut px = vec![0u8; side * side];
        for (i, p) in px.iter_mut().enumerate() {
            *p = f[(i / side / k) * FRAME_SIDE + (i % side) / k];
        }
        let mut frame = gif::Frame {
            width: side as u16,
            height: side as u16,
            buffer: std::borrow::Cow::Owned(px),
            delay: 3,
            ..Default::default()
        };
        frame.dispose = gif::DisposalMethod::Keep;
        enc.write_frame(&frame).map_err(gif_err)?;
    }
    Ok(frames.len())
}
