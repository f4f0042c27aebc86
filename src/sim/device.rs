//! The device side of a GPU batch: what a learner sharing its device, or a benchmark, can
//! do with it beyond the host contract.

use super::context::GpuContext;
use crate::error::Result;
use crate::sim::outputs::StepOutputs;
use std::sync::Arc;

/// A GPU pixel batch's frame ring and bookkeeping buffers (`[N, 5, 64, 64]` u8 frames as
/// words, `[N]` [`crate::sim::outputs::Meta`] holding each ring position), current after every step.
pub struct DeviceFrames<'a> {
    pub ctx: &'a Arc<GpuContext>,
    pub ring: &'a wgpu::Buffer,
    pub meta: &'a wgpu::Buffer,
    pub num_envs: usize,
}

/// A batch whose buffers live on a GPU: what it offers beyond `VecEnv` (which hands it out
/// through `VecEnv::device`).
pub trait DeviceBatch {
    /// The GPU context the batch runs on.
    fn context(&self) -> &Arc<GpuContext>;
    /// `[num_envs, action_dim]`: the shape of the actions it steps with.
    fn action_shape(&self) -> [usize; 2];
    /// Where a pixel batch keeps its frames, for on-device copies into a learner's tensors
    /// (`learn::core::device`); `None` in state mode.
    fn frames(&self) -> Option<DeviceFrames<'_>>;
    /// The buffer holding a state batch's observations `[N, obs_dim]` f32 after each step
    /// (a handle to it: the batch keeps writing it); `None` in pixel mode.
    fn state_obs(&self) -> Option<wgpu::Buffer>;
    /// Step with actions that are already on the device: `[N, action_dim]` f32 at `offset`
    /// bytes into `src`, a buffer of this batch's [`GpuContext`] (a learner's tensor, see
    /// `learn::core::device::step_with_tensor`); the copy into the batch's action buffer and the
    /// step go in one submission. The actions are not checked (they never reach the host):
    /// the caller guarantees they are in range, as the learner's device samplers do.
    fn step_device_actions(&mut self, src: &wgpu::Buffer, offset: u64) -> Result<()>;
    /// Keep the outputs of the next `steps` steps on the device (no readback, no wait per
    /// step) until [`DeviceBatch::end_deferred`] reads them all back at once.
    fn begin_deferred(&mut self, steps: usize) -> Result<()>;
    /// The outputs of every step since `begin_deferred`, in order, read back in one
    /// transfer; the getters then return the last step's.
    fn end_deferred(&mut self) -> Result<Vec<StepOutputs>>;
    /// Step `steps` times with uniformly random actions drawn on the device, in one
    /// submission, without readback (the benchmark mode).
    fn step_random(&mut self, steps: usize) -> Result<()>;
    /// Whether `step` copies its outputs back to the host (default on). Off, the getters
    /// keep their last values and the batch stays on the device.
    fn set_readback(&mut self, on: bool);
    /// Wait until all submitted work has finished.
    fn sync(&mut self) -> Result<()>;
}
