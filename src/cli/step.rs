//! `gpugym step`: the transition oracle, JSON lines in, one line out per input.

use super::gpu_for;
use anyhow::{Context, Result};
use gpugym::sim::Backend;
use gpugym::sim::gpu::GpuContext;
use gpugym::{Env, EnvConfig};
use std::io::{BufRead, Write};
use std::sync::Arc;

pub fn run(cfg: EnvConfig, backend: Backend) -> Result<()> {
    let ctx = gpu_for(backend)?;
    gpugym::with_env!(cfg.env.as_str(), E => lines::<E>(&cfg, ctx))??;
    Ok(())
}

fn lines<E: Env>(cfg: &EnvConfig, gpu: Option<Arc<GpuContext>>) -> Result<()> {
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
