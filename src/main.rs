//! The `gpugym` command line: the commands and their dispatch. Each command's code is in
//! `cli/<command>.rs`; the binary is the only place that picks a backend and a device.

mod cli;

use clap::{Parser, Subcommand};
use cli::{BenchArgs, EnvArgs, EvalArgs, PlotArgs, RenderArgs, TrainArgs};
use gpugym::sim::Backend;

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
    /// Train an agent (configs/<algorithm>_<env>.toml); writes a run directory.
    Train(TrainArgs),
    /// Evaluate a run's deterministic policy (or with --sample its stochastic one).
    Eval(EvalArgs),
    /// Write a strip of the 64x64 frames an agent sees under random actions.
    Render(RenderArgs),
    /// Draw runs' learning curves on one chart (seeds of one config as a mean and a band).
    Plot(PlotArgs),
    /// Print a neat-python config file as a `gpugym train` config (a `[neat]` table).
    NeatConfig(cli::neat_config::NeatConfigArgs),
}

fn main() {
    // Mesa's Vulkan driver, probed for adapters, asks libwayland for a display and prints
    // "error: XDG_RUNTIME_DIR is invalid or not set in the environment." where the variable is
    // unset (a machine without a display): nothing is wrong, so the first screen must not say
    // `error:`. Any directory silences it; a run needs none (`cargo run` sets it likewise in
    // .cargo/config.toml).
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        // SAFETY: the first statement of `main`, before any thread is started.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir()) };
    }
    let cli = Cli::parse();
    let result = match cli.cmd {
        Cmd::Envs { json } => cli::envs::run(json),
        Cmd::Bench(a) => cli::bench::run(a),
        Cmd::Step { env, backend } => env.resolve().and_then(|cfg| cli::step::run(cfg, backend)),
        Cmd::Train(a) => cli::train::run(a),
        Cmd::Eval(a) => cli::eval::run(a),
        Cmd::Render(a) => cli::render::run(a),
        Cmd::Plot(a) => cli::plot::run(a),
        Cmd::NeatConfig(a) => cli::neat_config::run(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(2);
    }
}
