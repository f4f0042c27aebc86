//! `gpugym neat-config`: a neat-python config file as a `gpugym train` config, printed as
//! TOML (`> configs/neat_mine.toml`): the file's knobs in a `[neat]` table, the env and the
//! budget from the flags.

use anyhow::{Context, Result};
use clap::Args;
use gpugym::learn::config::neat::NeatConfig;
use gpugym::learn::config::{AlgoConfig, RunConfig, TrainConfig};
use gpugym::learn::population::output_width;
use std::path::PathBuf;

#[derive(Args)]
pub struct NeatConfigArgs {
    /// The neat-python config file (`config-feedforward`).
    file: PathBuf,
    /// The env to train on (see `gpugym envs`).
    #[arg(long)]
    env: String,
    #[arg(long, default_value_t = 50)]
    generations: usize,
    /// Episodes each genome plays per generation (fitness is their mean).
    #[arg(long, default_value_t = 1)]
    episodes_per_genome: usize,
}

pub fn run(a: NeatConfigArgs) -> Result<()> {
    let text = std::fs::read_to_string(&a.file).with_context(|| format!("reading {}", a.file.display()))?;
    let mut neat = NeatConfig::from_neat_python(&text).with_context(|| a.file.display().to_string())?;
    neat.generations = a.generations;
    neat.episodes_per_genome = a.episodes_per_genome;
    neat.validate()?;
    let env = gpugym::EnvConfig::new(&a.env)?;
    let batch = gpugym::sim::make_cpu(&env, 1, 0)?;
    neat.check_pins((batch.obs_dim(), output_width(batch.action_space())), &a.env)?;
    let cfg = TrainConfig { env, algo: AlgoConfig::Neat(Box::new(neat)), run: RunConfig::default() };
    println!("# From the neat-python config {} (gpugym neat-config).", a.file.display());
    print!("{}", cfg.to_toml()?);
    Ok(())
}
