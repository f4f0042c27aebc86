//! gpugym: thousands of small RL environments stepped and rendered at once.
//!
//! Data flows one way: [`envs`] (pure specifications) -> [`render`] (64x64 frames and the
//! frame stack) -> [`sim`] (the batch layer, CPU reference and GPU backends) -> [`learn`]
//! (the learners on burn) -> the CLI.
//! See `ARCHITECTURE.md`.

/// See the `mimalloc` feature in `Cargo.toml`: burn's CPU backend allocates large blocks per op.
#[cfg(feature = "mimalloc")]
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

pub mod bench;
pub mod config;
pub mod envs;
pub mod error;
#[cfg(feature = "learn")]
pub mod learn;
pub mod math;
pub mod memory;
pub mod oracle;
pub mod physics;
pub mod render;
pub mod rng;
pub mod shaders;
pub mod sim;

pub use config::EnvConfig;
pub use envs::{ActionSpace, Env, ObsMode};
pub use error::{Error, Result};
pub use sim::{Backend, BatchConfig, CpuVecEnv, VecEnv};
