//! Inference of PPO's actor-critic outside the update: rollouts, evaluation and GIFs.

use crate::error::Result;
use crate::learn::core::dist::{ActionDist, Sampling};
use crate::learn::core::policy::Policy;
use crate::learn::nets::fused::{MlpLayout, MlpScratch, read_params};
use crate::learn::nets::{floats, on_host};
use crate::learn::ppo::nets::{ActorCritic, HostActorCritic};
use burn::prelude::*;

/// The network for inference, taken once per rollout, after the last optimiser step: host
/// copies of its layers (for state policies a dozen burn ops per step cost more than the
/// arithmetic; for pixel policies on the CPU, see `HostCnn`), or the burn model itself for a
/// pixel policy on a GPU learner (its observations stay on the device).
pub enum Infer {
    Burn(Box<ActorCritic>),
    Host(Box<HostActorCritic>),
    /// A state policy trained by the fused update: its flat parameters through the same
    /// kernels as the update.
    Flat(Box<FlatActorCritic>),
}

/// An MLP actor-critic's flat parameters (`learn::nets::fused`) for inference.
pub struct FlatActorCritic {
    params: Vec<f32>,
    actor: MlpLayout,
    critic: MlpLayout,
}

impl FlatActorCritic {
    fn forward(&self, obs: &[f32], n: usize) -> (Vec<f32>, Vec<f32>) {
        let (pa, pc) = self.params.split_at(self.actor.len());
        let (mut sa, mut sc) = (MlpScratch::default(), MlpScratch::default());
        self.actor.forward(pa, obs, n, &mut sa);
        self.critic.forward(&pc[..self.critic.len()], obs, n, &mut sc);
        (sa.output().to_vec(), sc.output().to_vec())
    }
}

impl Infer {
    pub fn new(model: &ActorCritic) -> Result<Self> {
        let valid = model.valid();
        let on_gpu = valid.cnn.as_ref().is_some_and(|_| !on_host(&valid.actor.device()));
        Ok(if on_gpu { Infer::Burn(Box::new(valid)) } else { Infer::Host(Box::new(HostActorCritic::new(&valid)?)) })
    }

    /// For the fused update's rollouts: a state policy on the host through its kernels.
    pub fn flat(model: &ActorCritic) -> Result<Self> {
        let (params, _) = read_params(model)?;
        Ok(Infer::Flat(Box::new(FlatActorCritic {
            params,
            actor: MlpLayout::of(&model.actor)?,
            critic: MlpLayout::of(&model.critic)?,
        })))
    }

    /// `[n, outputs]` policy outputs and `[n]` values of observations already in a tensor
    /// `[n, obs_len]` (without autodiff).
    pub fn forward_tensor(&self, obs: Tensor<2>) -> Result<(Vec<f32>, Vec<f32>)> {
        match self {
            Infer::Burn(m) => outputs(m.policy_value(obs)),
            Infer::Host(m) => {
                let n = obs.dims()[0];
                Ok(m.forward(&floats(obs, "the rollout's observations")?, n))
            }
            Infer::Flat(m) => {
                let n = obs.dims()[0];
                Ok(m.forward(&floats(obs, "the rollout's observations")?, n))
            }
        }
    }

    /// The same for `n` host observations `[n, od]`.
    pub fn forward(&self, obs: &[f32], n: usize, od: usize, device: &Device) -> Result<(Vec<f32>, Vec<f32>)> {
        match self {
            Infer::Burn(m) => {
                outputs(m.policy_value(Tensor::from_data(TensorData::new(obs.to_vec(), [n, od]), device)))
            }
            Infer::Host(m) => Ok(m.forward(obs, n)),
            Infer::Flat(m) => Ok(m.forward(obs, n)),
        }
    }
}

fn outputs((p, v): (Tensor<2>, Tensor<1>)) -> Result<(Vec<f32>, Vec<f32>)> {
    Ok((floats(p, "the policy's outputs")?, floats(v, "the values")?))
}

/// The log std of a continuous policy on the host.
pub fn log_std(model: &ActorCritic) -> Result<Option<Vec<f32>>> {
    model.log_std.as_ref().map(|p| floats(p.val(), "the policy's log std")).transpose()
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
    pub fn new(model: &ActorCritic, dist: ActionDist, obs_len: usize, device: &Device) -> Result<Self> {
        Ok(Self { infer: Infer::new(model)?, dist, log_std: log_std(model)?, obs_len, device: device.clone() })
    }
}

impl Policy for ActorCriticPolicy {
    fn act(&self, obs: &[f32], n: usize, mode: Sampling<'_>) -> Result<Vec<f32>> {
        let (out, _) = self.infer.forward(obs, n, self.obs_len, &self.device)?;
        Ok(self.dist.act(&out, self.log_std.as_deref(), n, mode).env)
    }
}
