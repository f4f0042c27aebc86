//! What a batch hands out after each step, whatever runs it: the host-side outputs, the
//! per-instance bookkeeping, the finished episodes.

use bytemuck::{Pod, Zeroable};
use serde::Serialize;

/// Per-instance bookkeeping of the batch layer, the same for every env.
/// GPU mirror: `shaders/sim/batch.wgsl` `Meta`, 16 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Meta {
    /// Episodes finished so far by this instance (keys its RNG).
    pub episode: u32,
    /// Steps taken in the current episode.
    pub t: u32,
    /// Return of the current episode so far.
    pub ep_return: f32,
    /// Packed frame-ring position ([`crate::render::StackView`]).
    pub stack: u32,
}
const _: () = assert!(std::mem::size_of::<Meta>() == 16);

/// One finished episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EpisodeStat {
    pub env_index: usize,
    pub ret: f32,
    pub length: u32,
    /// The env's own metric (moon hits, landings); 0 where it has none.
    pub metric: f32,
    pub terminated: bool,
    pub truncated: bool,
}

/// The host-side outputs of the last `reset` / `step`, the same for both backends (the GPU
/// fills them by readback).
#[derive(Clone, Debug, Default)]
pub struct StepOutputs {
    /// `[N, obs_dim]` state observations (empty in pixel mode).
    pub obs: Vec<f32>,
    pub rewards: Vec<f32>,
    pub terminated: Vec<u8>,
    pub truncated: Vec<u8>,
    /// `[N, obs_dim]`, valid where an instance finished in the last step (state mode).
    pub final_obs: Vec<f32>,
    /// Bookkeeping an instance finished its episode with (return, length).
    pub final_meta: Vec<Meta>,
    /// The env metric an instance finished its episode with.
    pub final_metric: Vec<f32>,
    obs_dim: usize,
}

impl StepOutputs {
    /// Buffers for `n` instances; `obs_dim` 0 in pixel mode.
    pub fn new(n: usize, obs_dim: usize) -> Self {
        Self {
            obs: vec![0.0; n * obs_dim],
            rewards: vec![0.0; n],
            terminated: vec![0; n],
            truncated: vec![0; n],
            final_obs: vec![0.0; n * obs_dim],
            final_meta: vec![Meta::default(); n],
            final_metric: vec![0.0; n],
            obs_dim,
        }
    }

    pub fn done(&self, i: usize) -> bool {
        self.terminated[i] != 0 || self.truncated[i] != 0
    }

    pub fn final_obs(&self, i: usize) -> &[f32] {
        &self.final_obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }

    /// Episodes that finished in the last step.
    pub fn episodes(&self) -> Vec<EpisodeStat> {
        (0..self.rewards.len())
            .filter(|&i| self.done(i))
            .map(|i| EpisodeStat {
                env_index: i,
                ret: self.final_meta[i].ep_return,
                length: self.final_meta[i].t,
                metric: self.final_metric[i],
                terminated: self.terminated[i] != 0,
                truncated: self.truncated[i] != 0,
            })
            .collect()
    }
}
