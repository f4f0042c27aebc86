//! The policy seam: what evaluation, GIF recording and `gpugym eval` need of a trained agent,
//! apart from the learner that trains it (burn-rl's `Policy` beside its `PolicyLearner`).

use crate::error::Result;
use crate::learn::core::dist::Sampling;

/// A policy acting on host observations.
pub trait Policy {
    /// Env actions `[n, action_dim]` for `n` observations `[n, obs_len]` (state floats, or
    /// flattened `[4, 64, 64]` stacks as 0..255 floats): the distribution's mode, or samples.
    fn act(&self, obs: &[f32], n: usize, mode: Sampling<'_>) -> Result<Vec<f32>>;
}
