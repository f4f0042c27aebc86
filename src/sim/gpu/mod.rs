//! The GPU backend: the batch of [`crate::sim`] in wgpu buffers, stepped by WGSL compute
//! shaders (`shaders/`), checked against the CPU reference by `tests/gpu_parity.rs`.

pub mod context;
pub mod vec_env;
pub mod words;

pub use context::GpuContext;
pub use vec_env::{BatchUniform, GpuVecEnv};
