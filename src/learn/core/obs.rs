//! Observation collection for every learner: a batch's observations as the networks take
//! them (host floats; on a shared GPU device, tensors gathered by `learn::core::device`), and the
//! final observations of instances whose episodes ended, for bootstrapping truncations.

use crate::error::Result;
use crate::learn::nets::PIXEL_OBS;
use crate::sim::{StepOutputs, VecEnv};

/// Floats per instance the networks take: the state vector, or a flattened `[4, 64, 64]`
/// (in `pixels+state` mode followed by the env's scalars).
pub fn obs_len(env: &dyn VecEnv) -> usize {
    if env.obs_mode().pixels() { PIXEL_OBS + env.scalar_dim() } else { env.obs_dim() }
}

/// The batch's observations as floats into `out` (pixels keep their 0..255 values; the CNN
/// scales them; `pixels+state`: each stack followed by its scalars).
pub fn read_obs(env: &dyn VecEnv, out: &mut Vec<f32>) -> Result<()> {
    out.clear();
    if env.obs_mode().pixels() {
        let mut px = vec![0u8; env.num_envs() * PIXEL_OBS];
        env.pixels_into(&mut px)?;
        pixel_rows(&px, env.obs(), out);
    } else {
        out.extend_from_slice(env.obs());
    }
    Ok(())
}

/// Stacks `[n, 4 * 64 * 64]` as float rows into `out`, each followed by its `scalars`
/// (`[n, k]`, `pixels+state`; empty for pixels alone).
pub fn pixel_rows(px: &[u8], scalars: &[f32], out: &mut Vec<f32>) {
    let n = px.len() / PIXEL_OBS;
    let k = scalars.len() / n.max(1);
    out.clear();
    if k == 0 {
        out.extend(px.iter().map(|&p| p as f32));
        return;
    }
    out.reserve(n * (PIXEL_OBS + k));
    for (stack, s) in px.chunks_exact(PIXEL_OBS).zip(scalars.chunks_exact(k)) {
        out.extend(stack.iter().map(|&p| p as f32));
        out.extend_from_slice(s);
    }
}

/// The final observations of instances `idx` (which finished in the last step), `[idx.len(),
/// obs_len]`.
pub fn final_obs(env: &dyn VecEnv, idx: &[usize]) -> Result<Vec<f32>> {
    let mut out = Vec::with_capacity(idx.len() * obs_len(env));
    let mut px = vec![0u8; PIXEL_OBS];
    for &i in idx {
        if env.obs_mode().pixels() {
            env.final_pixels_into(i, &mut px)?;
            out.extend(px.iter().map(|&p| p as f32));
            out.extend_from_slice(env.final_obs(i));
        } else {
            out.extend_from_slice(env.final_obs(i));
        }
    }
    Ok(out)
}

/// Instances that were truncated (not terminated) in a step: their returns are bootstrapped
/// from the value of their final observation.
pub fn truncations(out: &StepOutputs) -> Vec<usize> {
    (0..out.rewards.len()).filter(|&i| out.truncated[i] != 0 && out.terminated[i] == 0).collect()
}
