//! The batch layer: N instances of one env stepped together, written once for every env
//! and both backends.
//!
//! One `step(actions)` does, for every instance `i` (the pipeline EnvPool documents):
//! 1. check the action against the env's space (an error names the instance and component);
//! 2. `E::step` with the draws of stream `t + 1` of key `(seed, i, episode)`;
//! 3. `truncated = t + 1 >= max_episode_steps` (Gymnasium's TimeLimit: it may be set
//!    together with `terminated`);
//! 4. when `terminated || truncated`: keep the final state, its observation (state mode) or
//!    its frame stack (pixel mode), and the episode's return, length and metric; then reset
//!    the instance *in the same step* (episode + 1) so that the returned observation is the
//!    new episode's first one;
//! 5. write the observation: the state vector, or one new frame into the instance's ring.
//!
//! Outputs are flat buffers: obs `[N, obs_dim]` f32, pixels `[N, 4, 64, 64]` u8 (oldest frame
//! first, via [`VecEnv::pixels_into`] or zero-copy via the ring), reward `[N]` f32,
//! terminated / truncated `[N]` u8.

pub mod context;
pub mod cpu;
pub mod device;
pub mod gpu;
pub mod lanes;
pub mod make;
pub mod outputs;
#[allow(clippy::module_inception)]
mod vec_env;

pub use cpu::CpuVecEnv;
pub use make::{Backend, choose_gpu, make, make_cpu};
pub use outputs::{EpisodeStat, Meta, StepOutputs};
pub use vec_env::{BatchConfig, BatchSpec, HOLD, VecEnv, check_actions, hold_actions};
