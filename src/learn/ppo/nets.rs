//! PPO's networks: CleanRL's actor-critic on the shared layers of [`crate::learn::nets`],
//! and its host copy for inference outside the update.

use crate::error::Result;
use crate::learn::nets::{CNN_FEATURES, Cnn, CnnArch, HostCnn, HostMlp, Mlp, layer_init, seeded};
use burn::module::Param;
use burn::nn::{Initializer, Linear};
use burn::prelude::*;

/// CleanRL's agents. State observations: separate actor and critic MLPs (`ppo.py`).
/// Pixel observations: a shared Nature-CNN torso with linear actor and critic heads
/// (`ppo_atari.py`). A state-independent log std for continuous actions.
#[derive(Module, Debug)]
pub struct ActorCritic {
    /// Pixel torso: `[b, 4 * 64 * 64]` -> `[b, 512]`; `None` for state observations.
    pub cnn: Option<Cnn>,
    /// The critic's own pixel torso (`ppo.share_features_extractor = false`, SB3's name);
    /// `None`: the critic reads `cnn`'s features.
    pub critic_cnn: Option<Cnn>,
    pub actor: Mlp,
    pub critic: Mlp,
    /// `[action_dim]`, continuous actions only.
    pub log_std: Option<Param<Tensor<1>>>,
    /// Auxiliary head on the torso features, `[b, 512] -> [b, 1]`: predicts the reward of the
    /// step that produced the observation (`ppo.aux_reward_coef`); `None` without it.
    pub aux: Option<Linear>,
    /// Privileged head on the torso features, `[b, 512] -> [b, state_dim]`: predicts the env's
    /// state observation (`ppo.aux_state_coef`); `None` without it.
    pub aux_state: Option<Linear>,
}

impl ActorCritic {
    /// `outputs`: logits (discrete) or means (continuous). `pixels`: take `[4, 64, 64]`
    /// stacks (flattened) through that CNN, else `obs_dim` state floats.
    pub fn new(
        obs_dim: usize,
        hidden: &[usize],
        outputs: usize,
        continuous: bool,
        pixels: Option<CnnArch>,
        device: &Device,
    ) -> Self {
        Self::hybrid(obs_dim, hidden, outputs, continuous, pixels, 0, device)
    }

    /// [`ActorCritic::new`] whose pixel rows carry `scalars` floats after each stack
    /// (`pixels+state`): the heads read the CNN's features and those scalars.
    pub fn hybrid(
        obs_dim: usize,
        hidden: &[usize],
        outputs: usize,
        continuous: bool,
        pixels: Option<CnnArch>,
        scalars: usize,
        device: &Device,
    ) -> Self {
        let (cnn, d_in, hidden) = match pixels {
            Some(arch) => (Some(Cnn::new(arch, device).with_scalars(scalars)), CNN_FEATURES + scalars, &[][..]),
            None => (None, obs_dim, hidden),
        };
        Self {
            cnn,
            actor: Mlp::new(d_in, hidden, outputs, 0.01, device),
            critic: Mlp::new(d_in, hidden, 1, 1.0, device),
            log_std: continuous.then(|| Initializer::Zeros.init([outputs], device)),
            aux: None,
            aux_state: None,
            critic_cnn: None,
        }
    }

    /// Give the critic a pixel torso of its own (same architecture, fresh weights).
    pub fn with_critic_torso(mut self, device: &Device) -> Self {
        self.critic_cnn = self.cnn.as_ref().map(|c| Cnn::new(c.arch(), device).with_scalars(c.scalars()));
        self
    }

    /// Add the auxiliary reward head (orthogonal, gain 1) on the torso's features.
    pub fn with_aux_head(mut self, device: &Device) -> Self {
        let d = self.critic.input_width();
        self.aux = Some(layer_init(d, 1, 1.0, device));
        self
    }

    /// Add the privileged state head (orthogonal, gain 1) on the torso's features.
    pub fn with_state_head(mut self, state_dim: usize, device: &Device) -> Self {
        let d = self.critic.input_width();
        self.aux_state = Some(layer_init(d, state_dim, 1.0, device));
        self
    }

    /// `build` (e.g. [`ActorCritic::new`] and its `with_*` heads) with the device's RNG seeded
    /// first. burn's RNG is per device and process-wide, so the seeding and the
    /// initialisation hold one lock: another thread building a network through this
    /// function cannot draw in between (the same seed gives the same weights when several
    /// learners start at once, as the tests do). burn initialises parameters lazily, at
    /// their first use; every parameter is forced here, under the lock, in the module's
    /// field order (the order a first `valid()` would have used), so that no draw happens
    /// later, beside another thread's.
    pub fn seeded(seed: u64, device: &Device, build: impl FnOnce(&Device) -> Self) -> Self {
        seeded(seed, device, build)
    }

    /// Floats per observation of a state-observation agent.
    pub fn actor_input(&self) -> usize {
        self.actor.input_width()
    }

    /// Input features: the observation itself, or the CNN's `[b, 512]` (and the scalars).
    fn features(&self, obs: Tensor<2>) -> Tensor<2> {
        match &self.cnn {
            Some(cnn) => cnn.forward(obs),
            None => obs,
        }
    }

    /// Logits or means `[b, outputs]`.
    pub fn policy(&self, obs: Tensor<2>) -> Tensor<2> {
        self.actor.forward(self.features(obs))
    }

    /// The critic's input: its own torso's features, else the shared ones `f`.
    fn critic_features(&self, obs: Tensor<2>, f: Tensor<2>) -> Tensor<2> {
        match &self.critic_cnn {
            Some(cnn) => cnn.forward(obs),
            None => f,
        }
    }

    /// Values `[b]`.
    pub fn value(&self, obs: Tensor<2>) -> Tensor<1> {
        self.policy_value(obs).1
    }

    /// Policy outputs, values and the auxiliary heads' predictions on the policy's torso, a
    /// shared torso run once.
    pub fn policy_value_aux(&self, obs: Tensor<2>) -> Heads {
        let f = self.features(obs.clone());
        let reward = self.aux.as_ref().map(|h| h.forward(f.clone()).flatten(0, 1));
        let state = self.aux_state.as_ref().map(|h| h.forward(f.clone()));
        let fc = self.critic_features(obs, f.clone());
        Heads { out: self.actor.forward(f), value: self.critic.forward(fc).flatten(0, 1), reward, state }
    }

    /// Both, a shared torso run once: (`[b, outputs]`, `[b]`).
    pub fn policy_value(&self, obs: Tensor<2>) -> (Tensor<2>, Tensor<1>) {
        let f = self.features(obs.clone());
        let fc = self.critic_features(obs, f.clone());
        (self.actor.forward(f), self.critic.forward(fc).flatten(0, 1))
    }
}

/// What [`ActorCritic::policy_value_aux`] computes.
pub struct Heads {
    /// Logits or means `[b, outputs]`.
    pub out: Tensor<2>,
    /// `[b]`.
    pub value: Tensor<1>,
    /// Reward predictions `[b]` (the auxiliary reward head).
    pub reward: Option<Tensor<1>>,
    /// State predictions `[b, state_dim]` (the privileged head).
    pub state: Option<Tensor<2>>,
}

/// An [`ActorCritic`] on the host for inference: its MLPs, and its pixel torsos as
/// [`HostCnn`]s. Same outputs as [`ActorCritic::policy_value`] within float rounding.
pub struct HostActorCritic {
    cnn: Option<HostCnn>,
    critic_cnn: Option<HostCnn>,
    actor: HostMlp,
    critic: HostMlp,
}

impl HostActorCritic {
    pub fn new(model: &ActorCritic) -> Result<Self> {
        Ok(Self {
            cnn: model.cnn.as_ref().map(HostCnn::new).transpose()?,
            critic_cnn: model.critic_cnn.as_ref().map(HostCnn::new).transpose()?,
            actor: HostMlp::new(&model.actor)?,
            critic: HostMlp::new(&model.critic)?,
        })
    }

    /// `[n, obs]` -> (`[n, outputs]`, `[n]`).
    pub fn forward(&self, obs: &[f32], n: usize) -> (Vec<f32>, Vec<f32>) {
        let f = self.cnn.as_ref().map(|c| c.forward(obs, n));
        let f = f.as_deref().unwrap_or(obs);
        let fc = self.critic_cnn.as_ref().map(|c| c.forward(obs, n));
        (self.actor.forward(f, n), self.critic.forward(fc.as_deref().unwrap_or(f), n))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::nets::PIXEL_OBS;

    #[test]
    fn shapes_follow_the_comments() {
        let device = Device::flex();
        let ac = ActorCritic::new(4, &[64, 64], 2, false, None, &device);
        assert_eq!(ac.policy(Tensor::zeros([3, 4], &device)).dims(), [3, 2]);
        assert_eq!(ac.value(Tensor::zeros([3, 4], &device)).dims(), [3]);
        let px = ActorCritic::new(0, &[], 3, true, Some(CnnArch::Fine), &device);
        let (p, v) = px.policy_value(Tensor::zeros([2, PIXEL_OBS], &device));
        assert_eq!((p.dims(), v.dims()), ([2, 3], [2]));
    }

    /// The host copy gives burn's outputs: every architecture, with and without a critic
    /// torso of its own, nonzero biases, a batch that is not a multiple of the host's
    /// stacks per task.
    #[test]
    fn the_host_actor_critic_equals_burns() {
        let device = Device::flex();
        for arch in [CnnArch::Nature, CnnArch::Fine, CnnArch::Spatial] {
            let mut model = ActorCritic::new(0, &[], 3, false, Some(arch), &device).with_critic_torso(&device);
            for cnn in model.cnn.iter_mut().chain(model.critic_cnn.iter_mut()) {
                for l in cnn.convs.iter_mut().chain([&mut cnn.fc]) {
                    let bias = l.bias.take().unwrap().val();
                    l.bias = Some(Param::from_tensor(bias.add_scalar(0.05)));
                }
            }
            let b = 11;
            let pixels: Vec<f32> = (0..b * PIXEL_OBS).map(|i| ((i * 7919) % 251) as f32).collect();
            let x = Tensor::<2>::from_data(TensorData::new(pixels.clone(), [b, PIXEL_OBS]), &device);
            // The critic on its own torso, then on the policy's.
            for own_critic in [true, false] {
                if !own_critic {
                    model.critic_cnn = None;
                }
                let (p, v) = model.policy_value(x.clone());
                let (p, v) = (p.into_data().try_to_vec::<f32>().unwrap(), v.into_data().try_to_vec::<f32>().unwrap());
                let (hp, hv) = HostActorCritic::new(&model).unwrap().forward(&pixels, b);
                assert_eq!((hp.len(), hv.len()), (p.len(), v.len()));
                let scale = p.iter().chain(&v).fold(0.0f32, |m, x| m.max(x.abs()));
                assert!(scale > 1e-3, "{arch:?}: outputs not all zero");
                for (i, (g, w)) in hp.iter().chain(&hv).zip(p.iter().chain(&v)).enumerate() {
                    assert!((g - w).abs() <= 1e-4 * scale, "{arch:?} own critic {own_critic}, output {i}: {g} vs {w}");
                }
            }
        }
    }

    /// `pixels+state`: the torso passes each row's scalars beside its features, the heads read
    /// both (other scalars, other outputs), and the host copy gives burn's outputs.
    #[test]
    fn a_hybrid_actor_critic_reads_the_scalars_beside_the_cnn_features() {
        let device = Device::flex();
        let (b, k) = (5, 2);
        let row = PIXEL_OBS + k;
        let model = ActorCritic::hybrid(0, &[], 3, false, Some(CnnArch::Fine), k, &device).with_critic_torso(&device);
        let mut x: Vec<f32> = (0..b * row).map(|i| ((i * 7919) % 251) as f32).collect();
        for j in 0..b {
            x[j * row + PIXEL_OBS] = 0.25 * j as f32;
            x[j * row + PIXEL_OBS + 1] = -0.5;
        }
        let t = |v: &[f32]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [b, row]), &device);
        let host = |t: Tensor<2>| t.into_data().try_to_vec::<f32>().unwrap();
        let f = host(model.cnn.as_ref().unwrap().forward(t(&x)));
        assert_eq!(f.len(), b * (CNN_FEATURES + k));
        for j in 0..b {
            assert_eq!(
                &f[j * (CNN_FEATURES + k) + CNN_FEATURES..(j + 1) * (CNN_FEATURES + k)],
                &x[j * row + PIXEL_OBS..(j + 1) * row]
            );
        }
        let (p, v) = model.policy_value(t(&x));
        let (p, v) = (host(p), v.into_data().try_to_vec::<f32>().unwrap());
        let (hp, hv) = HostActorCritic::new(&model).unwrap().forward(&x, b);
        for (g, w) in hp.iter().chain(&hv).zip(p.iter().chain(&v)) {
            assert!((g - w).abs() <= 1e-4 * (1.0 + w.abs()), "host {g} vs burn {w}");
        }
        let mut y = x.clone();
        for j in 0..b {
            y[j * row + PIXEL_OBS + 1] = 0.5;
        }
        let (p2, v2) = model.policy_value(t(&y));
        let (p2, v2) = (host(p2), v2.into_data().try_to_vec::<f32>().unwrap());
        assert!(p.iter().zip(&p2).all(|(a, c)| a != c) && v.iter().zip(&v2).all(|(a, c)| a != c), "{p:?} vs {p2:?}");
    }

    /// A separate critic torso feeds the value only: changing its weights moves the values
    /// and leaves the policy as it was.
    #[test]
    fn a_separate_critic_torso_feeds_only_the_value() {
        let device = Device::flex();
        let x = Tensor::<2>::from_data(
            TensorData::new((0..2 * PIXEL_OBS).map(|i| ((i * 31) % 256) as f32).collect::<Vec<_>>(), [2, PIXEL_OBS]),
            &device,
        );
        let mut m = ActorCritic::new(0, &[], 3, false, Some(CnnArch::Nature), &device).with_critic_torso(&device);
        let (p0, v0) = m.policy_value(x.clone());
        let c = m.critic_cnn.as_mut().unwrap();
        let bias = c.fc.bias.take().unwrap().val();
        c.fc.bias = Some(Param::from_tensor(bias.add_scalar(1.0)));
        let (p1, v1) = m.policy_value(x);
        let host = |t: Tensor<2>| t.into_data().try_to_vec::<f32>().unwrap();
        let host1 = |t: Tensor<1>| t.into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(host(p0), host(p1), "the policy does not read the critic's torso");
        let (v0, v1) = (host1(v0), host1(v1));
        assert!(v0.iter().zip(&v1).all(|(a, b)| (a - b).abs() > 1e-4), "{v0:?} vs {v1:?}");
    }
}
