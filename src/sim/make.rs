//! Building a batch: the backend a user asks for (`cpu`, `gpu`, `auto`), resolved by one
//! rule ([`choose_gpu`]), and the env type a name registers ([`crate::with_env!`]).

use crate::config::EnvConfig;
use crate::error::Result;
use crate::sim::gpu::GpuContext;
use crate::sim::{BatchConfig, CpuVecEnv, VecEnv};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Where the batch is stepped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// A hardware GPU if one exists, else the CPU (software adapters such as lavapipe are
    /// passed over: they are slower than the CPU reference).
    #[default]
    Auto,
    Cpu,
    Gpu,
}

/// The one rule for what a backend choice runs on. `Cpu`: nothing. `Gpu`: the best adapter
/// there is, software ones included (an error if there is none). `Auto`: a hardware GPU if
/// there is one, else nothing (software adapters such as lavapipe are slower than the CPU
/// reference). With the context, a note saying why `Auto` passed over a GPU (empty
/// otherwise).
pub fn choose_gpu(backend: Backend) -> Result<(Option<Arc<GpuContext>>, String)> {
    Ok(match backend {
        Backend::Cpu => (None, String::new()),
        Backend::Gpu => (Some(GpuContext::new()?), String::new()),
        Backend::Auto => match GpuContext::new() {
            Ok(ctx) if ctx.is_software() => (
                None,
                format!(" (the only adapter, {}, is a software rasteriser; --backend gpu uses it)", ctx.describe()),
            ),
            Ok(ctx) => (Some(ctx), String::new()),
            Err(_) => (None, " (no GPU adapter found)".into()),
        },
    })
}

/// Build the CPU reference batch for a config.
pub fn make_cpu(cfg: &EnvConfig, num_envs: usize, seed: u32) -> Result<Box<dyn VecEnv>> {
    let batch = BatchConfig { num_envs, seed, obs: cfg.obs_mode(), action_repeat: cfg.action_repeat() };
    crate::with_env!(cfg.env.as_str(), E => {
        let params = cfg.params::<E>()?;
        Box::new(CpuVecEnv::<E>::new(&cfg.env, params, batch)?) as Box<dyn VecEnv>
    })
}

/// Build a batch on `backend` ([`choose_gpu`]'s rule); `ctx` reuses an open GPU context
/// (unless `backend` is `Cpu`). Returns the batch and a line saying what runs it.
pub fn make(
    cfg: &EnvConfig,
    num_envs: usize,
    seed: u32,
    backend: Backend,
    ctx: Option<Arc<GpuContext>>,
) -> Result<(Box<dyn VecEnv>, String)> {
    let info = crate::envs::info(&cfg.env)?;
    if !info.gpu && backend == Backend::Gpu {
        return Err(crate::Error::invalid(
            "backend",
            format!("gpu: {} has no GPU port yet (its WGSL is not written); use the cpu or auto backend", cfg.env),
        ));
    }
    let (gpu, note) = match (backend, ctx) {
        (Backend::Cpu, _) => (None, String::new()),
        (_, _) if !info.gpu => (None, format!(" ({} has no GPU port yet)", cfg.env)),
        (_, Some(ctx)) => (Some(ctx), String::new()),
        (b, None) => choose_gpu(b)?,
    };
    let Some(ctx) = gpu else {
        let env = make_cpu(cfg, num_envs, seed)?;
        let what = format!("{}{note}", env.describe());
        return Ok((env, what));
    };
    let batch = BatchConfig { num_envs, seed, obs: cfg.obs_mode(), action_repeat: cfg.action_repeat() };
    let env = crate::with_env!(cfg.env.as_str(), E => {
        let params = cfg.params::<E>()?;
        Box::new(crate::sim::gpu::GpuVecEnv::<E>::new(ctx, &cfg.env, params, batch)?) as Box<dyn VecEnv>
    })?;
    let what = env.describe();
    Ok((env, what))
}
