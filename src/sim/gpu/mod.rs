//! The GPU backend: the batch of [`crate::sim`] in wgpu buffers, stepped by WGSL compute
//! shaders (`shaders/`), checked against the CPU reference by `tests/gpu_parity.rs`.
//!
//! What only a device batch can do (step with actions already on the device, keep its
//! outputs there, expose its frame ring) is the [`DeviceBatch`] extension trait, which a
//! learner asks a batch for with [`crate::sim::VecEnv::device`]: the batch contract itself
//! holds no GPU type.

pub mod vec_env;
pub mod words;

pub use crate::sim::context::GpuContext;
pub use crate::sim::device::{DeviceBatch, DeviceFrames};
pub use vec_env::{BatchUniform, GpuVecEnv};
