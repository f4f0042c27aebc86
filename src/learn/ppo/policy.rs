//! Inference of PPO's actor-critic outside the update: rollouts, evaluation and GIFs.

use crate::error::Result;
use crate::learn::dist::{ActionDist, Sampling};
use crate::learn::nets::{ActorCritic, HostActorCritic, on_host};
use crate::learn::policy::Policy;
use burn::prelude::*;

pub(super) fn host2(t: Tensor<2>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}

pub(super) fn host1(t: Tensor<1>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}

/// The network for inference, taken once per rollout, after the last optimiser step: host
/// copies of its layers (for state policies a dozen burn ops per step cost more than the
/// arithmetic; for pixel policies on the CPU, see `HostCnn`), or the burn model itself for a
/// pixel policy on a GPU learner (its observations stay on the device).
pub enum Infer {
    Burn(Box<ActorCritic>),
    Host(Box<HostActorCritic>),
}

impl Infer {
    pub fn new(model: &ActorCritic) -> Self {
        let valid = model.valid();
        let on_gpu = valid.cnn.as_ref().is_some_and(|_| !on_host(&valid.actor.device()));
        if on_gpu { Infer::Burn(Box::new(valid)) } else { Infer::Host(Box::new(HostActorCritic::new(&valid))) }
    }

    /// `[n, outputs]` policy outputs and `[n]` values of observations already in a tensor
    /// `[n, obs_len]` (without autodiff).
    pub fn forward_tensor(&self, obs: Tensor<2>) -> (Vec<f32>, Vec<f32>) {
        match self {
            Infer::Burn(m) => {
                let (p, v) = m.policy_value(obs);
                (host2(p), host1(v))
            }
            Infer::Host(m) => {
                let n = obs.dims()[0];
                m.forward(&host2(obs), n)
            }
        }
    }

    /// The same for `n` host observations `[n, od]`.
    pub fn forward(&self, obs: &[f32], n: usize, od: usize, device: &Device) -> (Vec<f32>, Vec<f32>) {
        match self {
            Infer::Burn(m) => {
                let (p, v) = m.policy_value(Tensor::from_data(TensorData::new(obs.to_vec(), [n, od]), device));
                (host2(p), host1(v))
            }
            Infer::Host(m) => m.forward(obs, n),
        }
    }
}

/// The log std of a continuous policy on the host.
pub fn log_std(model: &ActorCritic) -> Option<Vec<f32>> {
    model.log_std.as_ref().map(|p| host1(p.val()))
}

/// PPO's trained policy as evaluation and GIFs see it.
pub struct ActorCriticPolicy {
    infer: Infer,
    dist: ActionDist,
    log_std: Option<Vec<f32>>,
    obs_len: usize,
    device: Device,
}

impl ActorCriticPolicy {
    pub fn new(model: &ActorCritic, dist: ActionDist, obs_len: usize, device: &Device) -> Self {
        Self { infer: Infer::new(model), dist, log_std: log_std(model), obs_len, device: device.clone() }
    }
}

impl Policy for ActorCriticPolicy {
    fn act(&self, obs: &[f32], n: usize, mode: Sampling<'_>) -> Result<Vec<f32>> {
        let (out, _) = self.infer.forward(obs, n, self.obs_len, &self.device);
        Ok(self.dist.act(&out, self.log_std.as_deref(), n, mode).env)
    }
}
