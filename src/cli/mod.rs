//! The commands of the `gpugym` binary, one module each, and what they share: which env a
//! command means ([`EnvArgs`]), what runs the simulator and the learner (printed once on
//! stderr, so a log says which backend produced its numbers).

pub mod bench;
pub mod envs;
pub mod eval;
pub mod neat_config;
pub mod plot;
pub mod render;
pub mod step;
pub mod train;

pub use bench::BenchArgs;
pub use eval::EvalArgs;
pub use plot::PlotArgs;
pub use render::RenderArgs;
pub use train::TrainArgs;

use anyhow::{Result, bail};
use clap::Args;
use gpugym::EnvConfig;
use gpugym::envs::REGISTRY;
use gpugym::learn::SimBackend;
use gpugym::sim::Backend;
use gpugym::sim::gpu::GpuContext;
use std::path::PathBuf;
use std::sync::Arc;

/// Which env, with which params.
#[derive(Args, Clone)]
pub struct EnvArgs {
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
    pub fn resolve(&self) -> Result<EnvConfig> {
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

pub fn names() -> String {
    REGISTRY.iter().map(|e| e.name).collect::<Vec<_>>().join(", ")
}

/// The GPU context a backend choice asks for (`gpugym::sim::choose_gpu`'s rule), with a line
/// on stderr saying what runs.
pub fn gpu_for(backend: Backend) -> Result<Option<Arc<GpuContext>>> {
    let (ctx, note) = gpugym::sim::choose_gpu(backend)?;
    match &ctx {
        Some(c) => eprintln!("backend: gpu: {}", c.describe()),
        None if backend == Backend::Auto => {
            eprintln!("backend: cpu ({} threads){note}", rayon::current_num_threads())
        }
        None => {}
    }
    Ok(ctx)
}

/// Where the simulator of a training or evaluation run steps.
pub fn sim_backend(backend: Backend) -> Result<SimBackend> {
    let ctx = gpu_for(backend)?;
    Ok(SimBackend { backend: if ctx.is_some() { Backend::Gpu } else { Backend::Cpu }, ctx })
}

/// The learner's device, chosen here and only here, and a line saying what it is: burn's CPU
/// backend (flex), or its wgpu backend on the simulator's GPU (`auto`: when that GPU is a
/// hardware one), autodiff-wrapped.
pub fn learner_device(choice: Backend, sim: &SimBackend) -> Result<(burn::prelude::Device, String)> {
    let cpu = || {
        (burn::prelude::Device::flex().autodiff(), format!("burn flex (CPU, {} threads)", rayon::current_num_threads()))
    };
    let ctx = match (choice, &sim.ctx) {
        (Backend::Cpu, _) => return Ok(cpu()),
        (Backend::Auto, Some(ctx)) if !ctx.is_software() => ctx.clone(),
        (Backend::Auto, _) => return Ok(cpu()),
        (Backend::Gpu, Some(ctx)) => ctx.clone(),
        (Backend::Gpu, None) => GpuContext::new()?,
    };
    let shared = if sim.ctx.is_some() { ", shared with the simulator" } else { "" };
    Ok((gpugym::learn::wgpu_learner_device(&ctx)?, format!("burn wgpu on {}{shared}", ctx.describe())))
}
