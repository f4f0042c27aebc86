//! `gpugym bench`: env steps per second for every env in both observation modes.

use super::gpu_for;
use anyhow::Result;
use clap::Args;
use gpugym::EnvConfig;
use gpugym::envs::{ObsMode, REGISTRY};
use gpugym::sim::Backend;

#[derive(Args)]
pub struct BenchArgs {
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

pub fn run(a: BenchArgs) -> Result<()> {
    let list: Vec<&str> = if a.env == "all" { REGISTRY.iter().map(|e| e.name).collect() } else { vec![a.env.as_str()] };
    let modes = a.obs.map_or(vec![ObsMode::State, ObsMode::Pixels], |o| vec![o]);
    let ctx = gpu_for(a.backend)?;
    let backend = if ctx.is_some() { Backend::Gpu } else { Backend::Cpu };
    for (obs, name) in modes.iter().flat_map(|&o| list.iter().map(move |&n| (o, n))) {
        let mut cfg = EnvConfig::new(name)?;
        for s in &a.sets {
            cfg.set(s)?;
        }
        cfg.obs = Some(obs);
        let n = a.num_envs.unwrap_or(match (&ctx, obs) {
            (None, _) => 4096,
            (Some(_), ObsMode::State) => 65536,
            (Some(_), ObsMode::Pixels | ObsMode::Hybrid) => 16384,
        });
        let mut env = match gpugym::sim::make(&cfg, n, a.seed, backend, ctx.clone()) {
            Ok((env, _)) => env,
            // Over every env, one that does not fit (a rigid-body world's state at a million
            // instances exceeds a device's binding limit) is reported and the rest still run.
            Err(e) if a.env == "all" => {
                eprintln!("gpugym bench: {name} skipped: {e}");
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        let mode = gpugym::bench::BenchMode { readback: a.readback, device_steps_per_submit: a.steps_per_submit };
        let label = if ctx.is_some() { "gpu" } else { "cpu" };
        let r = gpugym::bench::run(env.as_mut(), label, a.steps, a.warmup, a.seed as u64, mode)?;
        if a.json {
            println!("{}", serde_json::to_string(&r)?);
            continue;
        }
        let frac = match (r.fraction_of_bandwidth, r.fraction_of_stream_bandwidth) {
            (Some(f), Some(s)) => format!(
                "  ({:.0}% of {:.1} GB/s write bandwidth, {:.0}% of {:.1} GB/s streamed, at 4 KiB/step)",
                100.0 * f,
                r.write_bandwidth_gbs.unwrap_or(0.0),
                100.0 * s,
                r.stream_bandwidth_gbs.unwrap_or(0.0)
            ),
            _ => String::new(),
        };
        let how =
            if r.backend == "gpu" { format!(" actions={} readback={}", r.actions, r.readback) } else { String::new() };
        let obs = format!("{:?}", r.obs).to_lowercase();
        println!(
            "{:<13} {obs:<6} {:<4} N={:<8} {:>10.2} M steps/s{how}{frac}",
            r.env,
            r.backend,
            r.num_envs,
            r.steps_per_sec / 1e6
        );
    }
    Ok(())
}
