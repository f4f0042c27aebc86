//! PPO (Schulman et al. 2017), as CleanRL's `ppo.py` / `ppo_continuous_action.py` write it,
//! read top to bottom: config, rollout into preallocated `[steps, envs, ...]` storage, GAE as
//! an explicit reversed loop, shuffled minibatch epochs, logging under CleanRL's metric keys.
//!
//! Choices that differ from CleanRL, each on purpose:
//! - truncated episodes are bootstrapped from the value of their final observation,
//!   `r += gamma V(s_final)` (SB3's `OnPolicyAlgorithm.collect_rollouts`);
//! - continuous actions are sampled from the diagonal Gaussian, stored unclipped, and
//!   *clipped* to the Box before they reach the env (as CleanRL's `ClipAction` wrapper);
//! - gradient clipping is by the *global* norm over all parameters (PyTorch's
//!   `clip_grad_norm_`), not burn's per-tensor clipping.
//!
//! Two rollout paths, the same algorithm. On the host (the CPU learner, state policies):
//! actions are sampled from the network's outputs with a host RNG and stepped from host
//! memory. On a GPU pixel batch with the learner on burn's wgpu backend (the same device):
//! frames are gathered into tensors, actions are sampled on the device (`learn::device`,
//! noise from the simulator's counter-based RNG keyed by seed, update and step) and copied
//! into the batch's action buffer, and the batch's outputs are logged on the device, so the
//! rollout queues without waiting for the host; actions, log-probabilities, values, rewards
//! and done flags come back once per rollout (a few floats per step per instance) for GAE
//! and the metrics.

use crate::envs::{ActionSpace, ObsMode};
use crate::error::{Error, Result};
use crate::learn::device::{FrameGather, NoiseFill};
use crate::learn::nets::{ActorCritic, CnnArch, HostMlp, PIXEL_OBS};
use crate::sim::{StepOutputs, VecEnv};
use burn::module::{ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use burn::tensor::activation::{log_softmax, softmax};
use rand::{RngExt, SeedableRng, rngs::StdRng};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// PPO hyperparameters; defaults are CleanRL's `ppo.py`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Environment steps to train for (all instances together).
    pub total_timesteps: u64,
    /// Parallel instances.
    pub num_envs: usize,
    /// Steps per instance per rollout.
    pub num_steps: usize,
    pub learning_rate: f64,
    /// Anneal the learning rate linearly to 0.
    pub anneal_lr: bool,
    pub gamma: f32,
    pub gae_lambda: f32,
    pub num_minibatches: usize,
    pub update_epochs: usize,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
    pub clip_coef: f32,
    /// Clip the value loss as the policy loss.
    pub clip_vloss: bool,
    pub ent_coef: f32,
    pub vf_coef: f32,
    /// Global gradient-norm clip.
    pub max_grad_norm: f32,
    /// Stop an update's epochs early past this approximate KL (0 = never).
    pub target_kl: f32,
    /// Hidden layer widths of the actor and the critic MLPs.
    pub hidden: Vec<usize>,
    /// Bootstrap truncated episodes from V(final observation) (SB3; CleanRL does not).
    pub bootstrap_truncated: bool,
    /// The convolutional torso of pixel policies: `nature` (CleanRL's `ppo_atari.py`) or
    /// `fine` (a first stride of 2 for small objects, see [`CnnArch`]).
    pub cnn: CnnArch,
    /// Divide rewards by the running std of the discounted return (SB3's
    /// `VecNormalize(norm_reward=True)`, gymnasium's `NormalizeReward`), then clip to
    /// +-10: values and value losses stay O(1) whatever the env's reward scale.
    pub norm_reward: bool,
    /// Weight of an auxiliary loss on pixel policies (UNREAL's reward prediction, Jaderberg
    /// et al. 2016): a linear head on the shared CNN features regresses the reward of the
    /// step that produced each observation (standardised over the rollout), which the frames
    /// show: the torso gets a dense, low-noise target besides the returns. 0 = off (CleanRL).
    pub aux_reward_coef: f32,
    /// Pixel policies: one CNN torso for actor and critic (CleanRL's `ppo_atari.py`, SB3's
    /// default) or, with `false`, one each (twice the CNN cost). State policies always have
    /// separate actor and critic MLPs.
    pub share_features_extractor: bool,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            total_timesteps: 500_000,
            num_envs: 4,
            num_steps: 128,
            learning_rate: 2.5e-4,
            anneal_lr: true,
            gamma: 0.99,
            gae_lambda: 0.95,
            num_minibatches: 4,
            update_epochs: 4,
            norm_adv: true,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.01,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: 0.0,
            hidden: vec![64, 64],
            bootstrap_truncated: true,
            cnn: CnnArch::Nature,
            norm_reward: false,
            aux_reward_coef: 0.0,
            share_features_extractor: true,
        }
    }
}

impl PpoConfig {
    pub fn batch_size(&self) -> usize {
        self.num_envs * self.num_steps
    }
    pub fn minibatch_size(&self) -> usize {
        self.batch_size() / self.num_minibatches.max(1)
    }
    pub fn num_updates(&self) -> usize {
        (self.total_timesteps / self.batch_size().max(1) as u64) as usize
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |f: &str, m: String| Err(Error::invalid(format!("ppo.{f}"), m));
        if self.num_envs == 0 || self.num_steps == 0 {
            return bad("num_envs / num_steps", "expected >= 1".into());
        }
        if self.num_minibatches == 0 || !self.batch_size().is_multiple_of(self.num_minibatches) {
            return bad(
                "num_minibatches",
                format!("{}; expected a divisor of num_envs * num_steps = {}", self.num_minibatches, self.batch_size()),
            );
        }
        if self.num_updates() == 0 {
            return bad(
                "total_timesteps",
                format!("{}; expected at least one batch of {}", self.total_timesteps, self.batch_size()),
            );
        }
        for (f, v) in [
            ("learning_rate", self.learning_rate as f32),
            ("gamma", self.gamma),
            ("gae_lambda", self.gae_lambda),
            ("clip_coef", self.clip_coef),
            ("max_grad_norm", self.max_grad_norm),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, format!("{v}; expected a finite value > 0"));
            }
        }
        for (f, v) in [
            ("ent_coef", self.ent_coef),
            ("vf_coef", self.vf_coef),
            ("target_kl", self.target_kl),
            ("aux_reward_coef", self.aux_reward_coef),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, format!("{v}; expected a finite value >= 0"));
            }
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad("hidden", format!("{:?}; expected one or more widths >= 1", self.hidden));
        }
        Ok(())
    }
}

/// One update's metrics, under CleanRL's keys.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Metrics {
    pub global_step: u64,
    pub update: usize,
    /// (key, value), CleanRL's names: `charts/episodic_return`, `losses/approx_kl`, ...
    pub values: Vec<(&'static str, f64)>,
}

impl Metrics {
    pub fn get(&self, key: &str) -> Option<f64> {
        self.values.iter().find(|(k, _)| *k == key).map(|(_, v)| *v)
    }
}

/// A policy's actions for a batch of observations (host side).
pub enum Policy<'a> {
    /// Sample from the distribution; `rng` is the host sampler.
    Sample(&'a mut StdRng),
    /// The distribution's mode (argmax / mean): deterministic evaluation.
    Mode,
}

/// Host-side distribution work for one batch of network outputs.
pub struct Acting {
    /// Actions to store (continuous: unclipped samples).
    pub raw: Vec<f32>,
    /// Actions for the env (continuous: clipped to the Box).
    pub env: Vec<f32>,
    pub logprob: Vec<f32>,
}

pub(crate) const LN_2PI: f32 = 1.837_877_1;

/// Turn network outputs `[n, k]` into actions: categorical over logits or diagonal Gaussian
/// around means with `log_std`.
pub fn act(space: &ActionSpace, out: &[f32], log_std: Option<&[f32]>, n: usize, mode: Policy<'_>) -> Acting {
    match space {
        ActionSpace::Discrete(k) => {
            let k = *k as usize;
            let (mut raw, mut logprob) = (Vec::with_capacity(n), Vec::with_capacity(n));
            let mut rng = match mode {
                Policy::Sample(r) => Some(r),
                Policy::Mode => None,
            };
            for row in out.chunks_exact(k) {
                let m = row.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
                let z: f32 = row.iter().map(|&l| (l - m).exp()).sum();
                let a = match rng.as_deref_mut() {
                    Some(r) => {
                        let mut u = r.random::<f32>() * z;
                        let mut pick = k - 1;
                        for (j, &l) in row.iter().enumerate() {
                            u -= (l - m).exp();
                            if u <= 0.0 {
                                pick = j;
                                break;
                            }
                        }
                        pick
                    }
                    None => row.iter().enumerate().fold(0, |b, (j, &l)| if l > row[b] { j } else { b }),
                };
                raw.push(a as f32);
                logprob.push(row[a] - m - z.ln());
            }
            Acting { env: raw.clone(), raw, logprob }
        }
        ActionSpace::Box { low, high } => {
            let d = low.len();
            let log_std = log_std.unwrap_or(&[]);
            let mut raw = out.to_vec();
            let mut logprob = vec![0.0; n];
            if let Policy::Sample(r) = mode {
                for (i, row) in raw.chunks_exact_mut(d).enumerate() {
                    for j in 0..d {
                        // Box-Muller: one standard normal per component.
                        let (u1, u2): (f32, f32) = (r.random::<f32>().max(1e-12), r.random());
                        let eps = (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos();
                        row[j] += log_std[j].exp() * eps;
                        logprob[i] += -0.5 * eps * eps - log_std[j] - 0.5 * LN_2PI;
                    }
                }
            }
            let env = raw
                .chunks_exact(d)
                .flat_map(|a| a.iter().enumerate().map(|(j, &v)| v.clamp(low[j], high[j])))
                .collect();
            Acting { raw, env, logprob }
        }
    }
}

/// Sum of squares of every gradient, then each scaled by `min(1, max / (norm + 1e-6))`
/// (PyTorch's `clip_grad_norm_`). All on the gradients' device, without a readback (a host
/// scalar per parameter tensor was a GPU sync each). Returns the norm before clipping, `[1]`.
fn clip_global_norm(model: &ActorCritic, grads: &mut GradientsParams, max: f32) -> Option<Tensor<1>> {
    struct SumSq<'a> {
        grads: &'a GradientsParams,
        total: Option<Tensor<1>>,
    }
    impl ModuleVisitor for SumSq<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.get::<D>(param.id) {
                let sq = g.powf_scalar(2.0).sum();
                self.total = Some(match self.total.take() {
                    Some(t) => t + sq,
                    None => sq,
                });
            }
        }
    }
    struct Scale<'a> {
        grads: &'a mut GradientsParams,
        k: Tensor<1>,
    }
    impl ModuleVisitor for Scale<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.remove::<D>(param.id) {
                let k: Tensor<D> = self.k.clone().reshape([1; D]);
                self.grads.register::<D>(param.id, g * k);
            }
        }
    }
    let mut s = SumSq { grads, total: None };
    model.visit(&mut s);
    let norm = s.total?.sqrt();
    let k = (Tensor::<1>::full([1], max, &norm.device()) / norm.clone().add_scalar(1e-6)).clamp_max(1.0);
    model.visit(&mut Scale { grads, k });
    Some(norm)
}

fn tensor2(data: Vec<f32>, shape: [usize; 2], device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(data, shape), device)
}

fn tensor1(data: Vec<f32>, device: &Device) -> Tensor<1> {
    let n = data.len();
    Tensor::from_data(TensorData::new(data, [n]), device)
}

fn host(t: Tensor<2>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}

fn host1(t: Tensor<1>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap_or_default()
}

/// The training state: model, optimizer, the env batch and the step counters.
pub struct Ppo {
    pub cfg: PpoConfig,
    pub device: Device,
    pub model: ActorCritic,
    pub optim: ModuleOptimizer,
    pub env: Box<dyn VecEnv>,
    pub seed: u64,
    pub update: usize,
    pub global_step: u64,
    /// Running moments of the discounted return (`norm_reward`), kept in checkpoints.
    pub return_rms: RunningMeanStd,
    /// Per instance discounted return so far (`norm_reward`).
    disc_return: Vec<f64>,
    /// Per instance the (normalised) reward of its last step: the auxiliary target of the
    /// current observation.
    last_reward: Vec<f32>,
    /// Current observations on the host (empty when they stay on the device).
    obs: Vec<f32>,
    /// Current observations as a tensor on the learner's device (without autodiff), when a
    /// GPU pixel batch and the learner share the device: frames never cross the host.
    obs_dev: Option<Tensor<2>>,
    gather: Option<FrameGather>,
    /// Sample actions on the device and copy them into the batch's action buffer (with
    /// device observations on a GPU batch): the rollout never waits for the host.
    device_actions: bool,
    /// The device samplers' noise pipeline (with device actions).
    noise: Option<NoiseFill>,
    done: Vec<f32>,
    last_rollout: RolloutLog,
}

/// What the last rollout did, for inspection and replay: `[steps, envs, action_dim]` stored
/// actions (continuous: before clipping), `[steps, envs]` env rewards (before any
/// normalisation) and done flags.
#[derive(Clone, Debug, Default)]
pub struct RolloutLog {
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub dones: Vec<u8>,
}

/// Rollout storage, `[steps, envs, ...]` (CleanRL's layout).
struct Rollout {
    /// Host observations (empty when they stay on the device)...
    obs_b: Vec<f32>,
    /// ... or per step a device tensor `[n, od]`.
    obs_steps: Vec<Tensor<2>>,
    act_b: Vec<f32>,
    logp_b: Vec<f32>,
    rew_b: Vec<f32>,
    done_b: Vec<f32>,
    val_b: Vec<f32>,
    /// The reward that led to each observation (auxiliary target; masked at episode starts).
    prev_rew_b: Vec<f32>,
    ep_returns: Vec<f64>,
    ep_lengths: Vec<f64>,
    ep_metrics: Vec<f64>,
    /// Values of the observations after the last step.
    next_value: Vec<f32>,
}

/// Instances that were truncated (not terminated) in a step: their rewards are bootstrapped.
fn truncations(out: &StepOutputs) -> Vec<usize> {
    (0..out.rewards.len()).filter(|&i| out.truncated[i] != 0 && out.terminated[i] == 0).collect()
}

/// Running mean and variance over batches (Chan et al.'s parallel update, as SB3's and
/// gymnasium's `RunningMeanStd`, which start from count 1e-4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    pub mean: f64,
    pub var: f64,
    pub count: f64,
}

impl Default for RunningMeanStd {
    fn default() -> Self {
        Self { mean: 0.0, var: 1.0, count: 1e-4 }
    }
}

impl RunningMeanStd {
    pub fn update(&mut self, xs: &[f64]) {
        if xs.is_empty() {
            return;
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        let delta = mean - self.mean;
        let total = self.count + n;
        let m2 = self.var * self.count + var * n + delta * delta * self.count * n / total;
        self.mean += delta * n / total;
        self.var = m2 / total;
        self.count = total;
    }
}

/// Outputs per network evaluation: `[n, k]` policy outputs and `[n]` values.
fn forward(model: &ActorCritic, obs: &[f32], n: usize, od: usize, device: &Device) -> (Vec<f32>, Vec<f32>) {
    let (p, v) = model.policy_value(tensor2(obs.to_vec(), [n, od], device));
    (host(p), host1(v))
}

/// Rollout inference: the burn model, or for state policies host copies of its MLPs
/// (taken once per rollout, after the last optimizer step).
enum Infer {
    Burn(Box<ActorCritic>),
    Host(HostMlp, HostMlp),
}

impl Infer {
    fn new(model: &ActorCritic) -> Self {
        let valid = model.valid();
        if valid.cnn.is_some() {
            Infer::Burn(Box::new(valid))
        } else {
            Infer::Host(HostMlp::new(&valid.actor), HostMlp::new(&valid.critic))
        }
    }

    /// [`Infer::forward`] of observations already in a tensor `[n, od]` (without autodiff).
    fn forward_tensor(&self, obs: Tensor<2>) -> (Vec<f32>, Vec<f32>) {
        match self {
            Infer::Burn(m) => {
                let (p, v) = m.policy_value(obs);
                (host(p), host1(v))
            }
            Infer::Host(actor, critic) => {
                let n = obs.dims()[0];
                let x = host(obs);
                (actor.forward(&x, n), critic.forward(&x, n))
            }
        }
    }

    /// `[n, k]` policy outputs and `[n]` values.
    fn forward(&self, obs: &[f32], n: usize, od: usize, device: &Device) -> (Vec<f32>, Vec<f32>) {
        match self {
            Infer::Burn(m) => forward(m, obs, n, od, device),
            Infer::Host(actor, critic) => (actor.forward(obs, n), critic.forward(obs, n)),
        }
    }
}

/// One batch of observations (`[n, obs_len]`, n inferred) through the policy: host outputs.
pub fn forward_pub(model: &ActorCritic, obs: &[f32], device: &Device) -> (Vec<f32>, Vec<f32>) {
    let od = if model.cnn.is_some() { PIXEL_OBS } else { model.actor_input() };
    forward(model, obs, obs.len() / od.max(1), od, device)
}

/// Floats per instance the networks take: the state vector, or a flattened `[4, 64, 64]`.
fn obs_len(env: &dyn VecEnv) -> usize {
    if env.obs_mode() == ObsMode::Pixels { PIXEL_OBS } else { env.obs_dim() }
}

/// The batch's observations as floats (pixels keep their 0..255 values; the CNN scales them).
fn read_obs(env: &dyn VecEnv, out: &mut Vec<f32>) -> Result<()> {
    if env.obs_mode() == ObsMode::Pixels {
        let mut px = vec![0u8; env.num_envs() * PIXEL_OBS];
        env.pixels_into(&mut px)?;
        out.clear();
        out.extend(px.iter().map(|&p| p as f32));
    } else {
        out.clear();
        out.extend_from_slice(env.obs());
    }
    Ok(())
}

/// The final observations of instances `idx` (which finished in the last step).
fn final_obs(env: &dyn VecEnv, idx: &[usize]) -> Result<Vec<f32>> {
    let mut out = Vec::with_capacity(idx.len() * obs_len(env));
    let mut px = vec![0u8; PIXEL_OBS];
    for &i in idx {
        if env.obs_mode() == ObsMode::Pixels {
            env.final_pixels_into(i, &mut px)?;
            out.extend(px.iter().map(|&p| p as f32));
        } else {
            out.extend_from_slice(env.final_obs(i));
        }
    }
    Ok(out)
}

impl Ppo {
    /// A fresh learner on `device` (an autodiff device) for the state-mode batch `env`.
    pub fn new(cfg: PpoConfig, env: Box<dyn VecEnv>, device: Device, seed: u64) -> Result<Self> {
        cfg.validate()?;
        if env.num_envs() != cfg.num_envs {
            return Err(Error::invalid(
                "ppo.num_envs",
                format!("{} but the env batch has {}", cfg.num_envs, env.num_envs()),
            ));
        }
        let space = env.action_space().clone();
        let outputs = match &space {
            ActionSpace::Discrete(k) => *k as usize,
            ActionSpace::Box { low, .. } => low.len(),
        };
        let pixels = (env.obs_mode() == ObsMode::Pixels).then_some(cfg.cnn);
        if cfg.aux_reward_coef > 0.0 && pixels.is_none() {
            return Err(Error::invalid(
                "ppo.aux_reward_coef",
                format!(
                    "{}; the auxiliary head needs pixel observations (a shared CNN torso), expected 0",
                    cfg.aux_reward_coef
                ),
            ));
        }
        let model = ActorCritic::seeded(seed, &device, |d| {
            let m = ActorCritic::new(env.obs_dim(), &cfg.hidden, outputs, !space.is_discrete(), pixels, d);
            let m = if cfg.aux_reward_coef > 0.0 { m.with_aux_head(d) } else { m };
            if cfg.share_features_extractor { m } else { m.with_critic_torso(d) }
        });
        let optim = AdamConfig::new().with_epsilon(1e-5).init();
        // Frames stay on the device when the batch's frame ring and the learner's tensors
        // live on the same wgpu device.
        let gather = match env.device_frames() {
            Some(frames) if FrameGather::supports(&device) => Some(FrameGather::new(frames.ctx.clone())?),
            _ => None,
        };
        let mut obs = Vec::new();
        let obs_dev = match (&gather, env.device_frames()) {
            (Some(g), Some(frames)) => Some(g.gather(&frames, &device, false)?),
            _ => {
                read_obs(env.as_ref(), &mut obs)?;
                None
            }
        };
        let n = cfg.num_envs;
        let noise = match env.gpu_context() {
            Some(ctx) if gather.is_some() => Some(NoiseFill::new(ctx.clone())?),
            _ => None,
        };
        let device_actions = noise.is_some();
        Ok(Self {
            cfg,
            device,
            model,
            optim,
            env,
            seed,
            update: 0,
            global_step: 0,
            return_rms: RunningMeanStd::default(),
            disc_return: vec![0.0; n],
            last_reward: vec![0.0; n],
            obs,
            obs_dev,
            gather,
            device_actions,
            noise,
            last_rollout: RolloutLog::default(),
            // The first observations start episodes (GAE never reads this first row; the
            // auxiliary loss masks it).
            done: vec![1.0; n],
        })
    }

    /// `norm_reward`: update the discounted returns and their moments with this step's
    /// rewards, scale the rewards by the return's std and clip them to +-10; an instance
    /// whose episode ended starts its discounted return again (SB3's `VecNormalize`).
    fn normalize_rewards(&mut self, r: &mut [f32], out: &StepOutputs) {
        let gamma = self.cfg.gamma as f64;
        for (g, &x) in self.disc_return.iter_mut().zip(r.iter()) {
            *g = *g * gamma + x as f64;
        }
        self.return_rms.update(&self.disc_return);
        let scale = 1.0 / (self.return_rms.var + 1e-8).sqrt();
        for x in r.iter_mut() {
            *x = ((*x as f64 * scale).clamp(-10.0, 10.0)) as f32;
        }
        for (i, g) in self.disc_return.iter_mut().enumerate() {
            if out.done(i) {
                *g = 0.0;
            }
        }
    }

    /// Whether rollout observations stay on the device (see `learn::device`).
    pub fn observations_on_device(&self) -> bool {
        self.gather.is_some()
    }

    /// Keep rollout observations on the device (the default where possible) or read them
    /// through the host (to compare the two paths, or to debug). Asking for the device
    /// where the batch or the learner cannot do it is an error.
    pub fn set_device_observations(&mut self, on: bool) -> Result<()> {
        if on == self.gather.is_some() {
            return Ok(());
        }
        if on {
            let frames = self.env.device_frames().filter(|_| FrameGather::supports(&self.device)).ok_or_else(|| {
                Error::invalid(
                    "device observations",
                    "need a GPU pixel batch and the learner on burn's wgpu backend on the same device",
                )
            })?;
            self.gather = Some(FrameGather::new(frames.ctx.clone())?);
        } else {
            self.gather = None;
            self.obs_dev = None;
            self.device_actions = false;
        }
        self.observe()
    }

    /// Whether rollout actions are sampled on the device and copied into the batch's action
    /// buffer (the default with device observations on a GPU batch).
    pub fn actions_on_device(&self) -> bool {
        self.device_actions
    }

    /// Sample actions on the device (needs device observations) or on the host.
    pub fn set_device_actions(&mut self, on: bool) -> Result<()> {
        if on && self.gather.is_none() {
            return Err(Error::invalid(
                "device actions",
                "need device observations (a GPU pixel batch and the learner on burn's wgpu backend)",
            ));
        }
        if on && self.noise.is_none() {
            let ctx = self.env.gpu_context().ok_or_else(|| Error::invalid("device actions", "need a GPU batch"))?;
            self.noise = Some(NoiseFill::new(ctx.clone())?);
        }
        self.device_actions = on;
        Ok(())
    }

    /// What the last rollout did (empty before the first).
    pub fn last_rollout(&self) -> &RolloutLog {
        &self.last_rollout
    }

    /// Read the batch's current observations, on the device or the host.
    fn observe(&mut self) -> Result<()> {
        match (&self.gather, self.env.device_frames()) {
            (Some(g), Some(frames)) => self.obs_dev = Some(g.gather(&frames, &self.device, false)?),
            _ => read_obs(self.env.as_ref(), &mut self.obs)?,
        }
        Ok(())
    }

    /// Values of the final observations of instances `idx` (which finished in the last step).
    fn final_values(&self, policy: &Infer, idx: &[usize]) -> Result<Vec<f32>> {
        let v = match (&self.gather, self.env.device_frames()) {
            (Some(g), Some(frames)) => {
                let all = g.gather(&frames, &self.device, true)?;
                let rows: Vec<i64> = idx.iter().map(|&i| i as i64).collect();
                let rows = Tensor::<1, Int>::from_data(TensorData::new(rows, [idx.len()]), &all.device());
                policy.forward_tensor(all.select(0, rows)).1
            }
            _ => {
                let fin = final_obs(self.env.as_ref(), idx)?;
                policy.forward(&fin, idx.len(), obs_len(self.env.as_ref()), &self.device).1
            }
        };
        Ok(v)
    }

    pub fn finished(&self) -> bool {
        self.update >= self.cfg.num_updates()
    }

    fn log_std(model: &ActorCritic) -> Option<Vec<f32>> {
        model.log_std.as_ref().map(|p| host1(p.val()))
    }

    fn empty_rollout(&self, on_device: bool) -> Rollout {
        let (n, t_max) = (self.cfg.num_envs, self.cfg.num_steps);
        let od = obs_len(self.env.as_ref());
        let ad = self.env.action_space().dim();
        Rollout {
            obs_b: vec![0.0; if on_device { 0 } else { t_max * n * od }],
            obs_steps: Vec::with_capacity(if on_device { t_max } else { 0 }),
            act_b: vec![0.0; t_max * n * ad],
            logp_b: vec![0.0; t_max * n],
            rew_b: vec![0.0; t_max * n],
            done_b: vec![0.0; t_max * n],
            val_b: vec![0.0; t_max * n],
            prev_rew_b: vec![0.0; t_max * n],
            ep_returns: Vec::new(),
            ep_lengths: Vec::new(),
            ep_metrics: Vec::new(),
            next_value: Vec::new(),
        }
    }

    /// Record step `t`'s env outputs into the rollout: rewards (normalised with
    /// `norm_reward`; the truncated instances `trunc` bootstrapped with `trunc_values`, the
    /// values of their final observations), done flags, finished episodes.
    fn record_step(&mut self, t: usize, out: &StepOutputs, trunc: &[usize], trunc_values: &[f32], ro: &mut Rollout) {
        let n = self.cfg.num_envs;
        let row = t * n..(t + 1) * n;
        ro.done_b[row.clone()].copy_from_slice(&self.done);
        ro.prev_rew_b[row.clone()].copy_from_slice(&self.last_reward);
        self.last_rollout.rewards[row.clone()].copy_from_slice(&out.rewards);
        let mut r = out.rewards.clone();
        if self.cfg.norm_reward {
            self.normalize_rewards(&mut r, out);
        }
        self.last_reward.copy_from_slice(&r);
        for (&i, &v) in trunc.iter().zip(trunc_values) {
            r[i] += self.cfg.gamma * v;
        }
        ro.rew_b[row.clone()].copy_from_slice(&r);
        for i in 0..n {
            self.done[i] = out.done(i) as u8 as f32;
            self.last_rollout.dones[t * n + i] = out.done(i) as u8;
        }
        for ep in out.episodes() {
            ro.ep_returns.push(ep.ret as f64);
            ro.ep_lengths.push(ep.length as f64);
            ro.ep_metrics.push(ep.metric as f64);
        }
    }

    fn reset_log(&mut self) {
        let (n, t_max) = (self.cfg.num_envs, self.cfg.num_steps);
        let ad = self.env.action_space().dim();
        self.last_rollout =
            RolloutLog { actions: vec![0.0; t_max * n * ad], rewards: vec![0.0; t_max * n], dones: vec![0; t_max * n] };
    }

    /// A rollout with actions sampled on the host (`rng`) and stepped from host memory.
    fn rollout_host(&mut self, policy: &Infer, rng: &mut StdRng) -> Result<Rollout> {
        let (n, t_max) = (self.cfg.num_envs, self.cfg.num_steps);
        let od = obs_len(self.env.as_ref());
        let space = self.env.action_space().clone();
        let ad = space.dim();
        let mut ro = self.empty_rollout(self.obs_dev.is_some());
        self.reset_log();
        let log_std = Self::log_std(&self.model);
        for t in 0..t_max {
            let (out, value) = match &self.obs_dev {
                Some(x) => {
                    ro.obs_steps.push(x.clone());
                    policy.forward_tensor(x.clone())
                }
                None => {
                    ro.obs_b[t * n * od..(t + 1) * n * od].copy_from_slice(&self.obs);
                    policy.forward(&self.obs, n, od, &self.device)
                }
            };
            let a = act(&space, &out, log_std.as_deref(), n, Policy::Sample(rng));
            ro.val_b[t * n..(t + 1) * n].copy_from_slice(&value);
            ro.act_b[t * n * ad..(t + 1) * n * ad].copy_from_slice(&a.raw);
            ro.logp_b[t * n..(t + 1) * n].copy_from_slice(&a.logprob);
            self.env.step(&a.env)?;
            let out = self.env.outputs().clone();
            let trunc = if self.cfg.bootstrap_truncated { truncations(&out) } else { Vec::new() };
            let v = if trunc.is_empty() { Vec::new() } else { self.final_values(policy, &trunc)? };
            self.record_step(t, &out, &trunc, &v, &mut ro);
            self.observe()?;
        }
        ro.next_value = match &self.obs_dev {
            Some(x) => policy.forward_tensor(x.clone()).1,
            None => policy.forward(&self.obs, n, od, &self.device).1,
        };
        self.last_rollout.actions.copy_from_slice(&ro.act_b);
        Ok(ro)
    }

    /// A rollout that stays on the GPU: observations gathered from the simulator's frames,
    /// actions sampled on the device (burn's RNG seeded from `(seed, update)`) and copied into
    /// the batch's action buffer, the batch's outputs logged on the device; nothing waits for
    /// the host until the end, when the stored actions, log-probabilities, values and the
    /// outputs of all steps come back in one transfer each. Truncated episodes are
    /// bootstrapped from their final stacks (gathered every step, evaluated at the end).
    fn rollout_device(&mut self, policy: &Infer) -> Result<Rollout> {
        let (n, t_max) = (self.cfg.num_envs, self.cfg.num_steps);
        let space = self.env.action_space().clone();
        let mut ro = self.empty_rollout(true);
        self.reset_log();
        let Infer::Burn(model) = policy else {
            return Err(Error::Gpu("device actions need the CNN policy on burn's wgpu backend".into()));
        };
        let gather =
            self.gather.as_ref().ok_or_else(|| Error::Gpu("device actions need device observations".into()))?;
        if !self.env.begin_deferred(t_max)? {
            return Err(Error::Gpu(format!("{} cannot defer its outputs", self.env.describe())));
        }
        let log_std = model.log_std.as_ref().map(|p| p.val());
        let (mut raw, mut logp, mut val, mut fin) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let noise = self.noise.as_ref().ok_or_else(|| Error::Gpu("device actions need the noise pipeline".into()))?;
        let cols = super::device::noise_cols(&space);
        // Each (seed, update, step) keys its own noise: a resumed run draws the same.
        let seed = (self.seed ^ (self.seed >> 32)) as u32;
        for t in 0..t_max {
            let x = self.obs_dev.clone().ok_or_else(|| Error::Gpu("no device observations".into()))?;
            ro.obs_steps.push(x.clone());
            let (out, value) = model.policy_value(x);
            let key = crate::rng::episode_key(seed, self.update as u32, t as u32);
            let u = noise.noise(key, n, cols, &self.device)?;
            let a = super::device::sample(&space, out, log_std.clone(), u)?;
            raw.push(a.raw);
            logp.push(a.logprob);
            val.push(value);
            super::device::step_with_tensor(self.env.as_mut(), a.env)?;
            let frames =
                self.env.device_frames().ok_or_else(|| Error::Gpu("the batch lost its device frames".into()))?;
            if self.cfg.bootstrap_truncated {
                fin.push(gather.gather(&frames, &self.device, true)?);
            }
            self.obs_dev = Some(gather.gather(&frames, &self.device, false)?);
        }
        let outs = self.env.end_deferred()?;
        ro.act_b = host(Tensor::cat(raw, 0));
        ro.logp_b = host1(Tensor::cat(logp, 0));
        ro.val_b = host1(Tensor::cat(val, 0));
        // The final stacks of every truncation in the rollout through the critic at once.
        let truncs: Vec<Vec<usize>> =
            outs.iter().map(|o| if self.cfg.bootstrap_truncated { truncations(o) } else { Vec::new() }).collect();
        let rows: Vec<Tensor<2>> = truncs
            .iter()
            .zip(&fin)
            .filter(|(idx, _)| !idx.is_empty())
            .map(|(idx, f)| {
                let rows: Vec<i64> = idx.iter().map(|&i| i as i64).collect();
                f.clone().select(0, Tensor::<1, Int>::from_data(TensorData::new(rows, [idx.len()]), &f.device()))
            })
            .collect();
        let fin_values = if rows.is_empty() { Vec::new() } else { policy.forward_tensor(Tensor::cat(rows, 0)).1 };
        let mut used = 0;
        for (t, out) in outs.iter().enumerate() {
            let k = truncs[t].len();
            self.record_step(t, out, &truncs[t], &fin_values[used..used + k], &mut ro);
            used += k;
        }
        let x = self.obs_dev.clone().ok_or_else(|| Error::Gpu("no device observations".into()))?;
        ro.next_value = policy.forward_tensor(x).1;
        self.last_rollout.actions.copy_from_slice(&ro.act_b);
        Ok(ro)
    }

    /// One PPO iteration: a rollout of `num_steps` steps, GAE, `update_epochs` epochs.
    pub fn iterate(&mut self) -> Result<Metrics> {
        let c = self.cfg.clone();
        let (n, t_max) = (c.num_envs, c.num_steps);
        let od = obs_len(self.env.as_ref());
        let space = self.env.action_space().clone();
        let ad = space.dim();
        let k = match &space {
            ActionSpace::Discrete(k) => *k as usize,
            ActionSpace::Box { low, .. } => low.len(),
        };
        self.update += 1;
        let frac = if c.anneal_lr { 1.0 - (self.update - 1) as f64 / c.num_updates() as f64 } else { 1.0 };
        let lr = frac * c.learning_rate;
        // One RNG per update from (seed, update): a resumed run continues the same stream.
        let mut rng = StdRng::seed_from_u64(self.seed ^ (self.update as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let start = Instant::now();

        let policy = Infer::new(&self.model);
        let ro = if self.device_actions {
            let r = self.rollout_device(&policy);
            if r.is_err() {
                self.env.end_deferred().ok();
            }
            r?
        } else {
            self.rollout_host(&policy, &mut rng)?
        };
        self.global_step += (n * t_max) as u64;
        let Rollout {
            obs_b,
            obs_steps,
            act_b,
            logp_b,
            rew_b,
            done_b,
            val_b,
            mut prev_rew_b,
            ep_returns,
            ep_lengths,
            ep_metrics,
            next_value,
        } = ro;

        // GAE (Schulman et al. 2016), the reversed loop of CleanRL.
        let mut adv_b = vec![0.0f32; t_max * n];
        for i in 0..n {
            let mut lastgaelam = 0.0;
            for t in (0..t_max).rev() {
                let (nextnonterminal, nextvalue) = if t == t_max - 1 {
                    (1.0 - self.done[i], next_value[i])
                } else {
                    (1.0 - done_b[(t + 1) * n + i], val_b[(t + 1) * n + i])
                };
                let delta = rew_b[t * n + i] + c.gamma * nextvalue * nextnonterminal - val_b[t * n + i];
                lastgaelam = delta + c.gamma * c.gae_lambda * nextnonterminal * lastgaelam;
                adv_b[t * n + i] = lastgaelam;
            }
        }
        let ret_b: Vec<f32> = adv_b.iter().zip(&val_b).map(|(a, v)| a + v).collect();

        // The auxiliary target standardised over the rollout (the normalised rewards of a
        // shaped env are a few hundredths: unscaled, the head would barely train the torso).
        if c.aux_reward_coef > 0.0 {
            let live: Vec<f32> = prev_rew_b.iter().zip(&done_b).filter(|(_, d)| **d == 0.0).map(|(r, _)| *r).collect();
            let m = live.iter().sum::<f32>() / live.len().max(1) as f32;
            let sd = (live.iter().map(|r| (r - m).powi(2)).sum::<f32>() / live.len().max(1) as f32).sqrt();
            prev_rew_b.iter_mut().for_each(|r| *r = (*r - m) / (sd + 1e-8));
        }

        // Minibatch epochs.
        let batch = n * t_max;
        let mb = c.minibatch_size();
        let mut inds: Vec<usize> = (0..batch).collect();
        // Device observations `[steps * envs, od]`, row `t * n + i` as on the host.
        let obs_all = (!obs_steps.is_empty()).then(|| Tensor::cat(obs_steps, 0));
        // The last minibatch's losses and approx_kl, every minibatch's clipfrac (`[1]` each).
        let (mut pg_l, mut v_l, mut ent_l, mut kl, mut aux_l) = (None, None, None, None, None);
        let mut clipfracs: Vec<Tensor<1>> = Vec::new();
        'epochs: for _ in 0..c.update_epochs {
            for i in (1..batch).rev() {
                inds.swap(i, rng.random_range(0..=i));
            }
            for chunk in inds.chunks(mb) {
                let take = |src: &[f32], w: usize| {
                    chunk.iter().flat_map(|&j| src[j * w..(j + 1) * w].iter().copied()).collect::<Vec<f32>>()
                };
                let mut adv = take(&adv_b, 1);
                if c.norm_adv {
                    let mean = adv.iter().sum::<f32>() / adv.len() as f32;
                    let std = (adv.iter().map(|a| (a - mean).powi(2)).sum::<f32>() / (adv.len() as f32 - 1.0).max(1.0))
                        .sqrt();
                    adv.iter_mut().for_each(|a| *a = (*a - mean) / (std + 1e-8));
                }
                let d = &self.device;
                let x = match &obs_all {
                    Some(all) => {
                        let rows: Vec<i64> = chunk.iter().map(|&j| j as i64).collect();
                        let rows = Tensor::<1, Int>::from_data(TensorData::new(rows, [chunk.len()]), &all.device());
                        all.clone().select(0, rows).autodiff()
                    }
                    None => tensor2(take(&obs_b, od), [chunk.len(), od], d),
                };
                let (out, newvalue, aux) = self.model.policy_value_aux(x); // [mb, k], [mb], [mb]
                let actions = take(&act_b, ad);
                let (newlogprob, entropy): (Tensor<1>, Tensor<1>) = match &space {
                    ActionSpace::Discrete(_) => {
                        let onehot: Vec<f32> = actions
                            .iter()
                            .flat_map(|&a| (0..k).map(move |j| (j == a as usize) as u32 as f32))
                            .collect();
                        let logp = log_softmax(out.clone(), 1); // [mb, k]
                        let lp = (logp.clone() * tensor2(onehot, [chunk.len(), k], d)).sum_dim(1).flatten(0, 1);
                        let ent = -(softmax(out, 1) * logp).sum_dim(1).flatten(0, 1);
                        (lp, ent)
                    }
                    ActionSpace::Box { .. } => {
                        let log_std = self.model.log_std.as_ref().expect("continuous policies have a log std").val(); // [ad]
                        let ls: Tensor<2> = log_std.clone().unsqueeze(); // [1, ad]
                        let z = (tensor2(actions, [chunk.len(), ad], d) - out) / ls.clone().exp(); // [mb, ad]
                        let lp = (z.powf_scalar(2.0).mul_scalar(-0.5) - ls - 0.5 * LN_2PI).sum_dim(1).flatten(0, 1);
                        let ent = (log_std.add_scalar(0.5 + 0.5 * LN_2PI)).sum().expand([chunk.len()]);
                        (lp, ent)
                    }
                };
                let logratio = newlogprob - tensor1(take(&logp_b, 1), d);
                let ratio = logratio.clone().exp();
                // Diagnostics as device tensors, read once after the update (CleanRL's
                // approx_kl = mean((r - 1) - log r), clipfrac = share of |r - 1| > clip).
                {
                    let (lr_d, r_d) = (logratio.clone().detach(), ratio.clone().detach());
                    kl = Some((r_d.clone().sub_scalar(1.0) - lr_d).mean());
                    clipfracs.push(r_d.sub_scalar(1.0).abs().greater_elem(c.clip_coef).float().mean());
                }
                let adv_t = tensor1(adv, d);
                let pg_loss1 = -adv_t.clone() * ratio.clone();
                let pg_loss2 = -adv_t * ratio.clamp(1.0 - c.clip_coef, 1.0 + c.clip_coef);
                let pg_loss = pg_loss1.max_pair(pg_loss2).mean();
                let returns = tensor1(take(&ret_b, 1), d);
                let v_loss = if c.clip_vloss {
                    let old = tensor1(take(&val_b, 1), d);
                    let unclipped = (newvalue.clone() - returns.clone()).powf_scalar(2.0);
                    let clipped = old.clone() + (newvalue - old).clamp(-c.clip_coef, c.clip_coef);
                    unclipped.max_pair((clipped - returns).powf_scalar(2.0)).mean().mul_scalar(0.5)
                } else {
                    (newvalue - returns).powf_scalar(2.0).mean().mul_scalar(0.5)
                };
                let entropy_loss = entropy.mean();
                pg_l = Some(pg_loss.clone().detach());
                v_l = Some(v_loss.clone().detach());
                ent_l = Some(entropy_loss.clone().detach());
                let mut loss = pg_loss - entropy_loss.mul_scalar(c.ent_coef) + v_loss.mul_scalar(c.vf_coef);
                if let Some(pred) = aux {
                    // Observations that start an episode follow no step of theirs: masked.
                    let mask: Vec<f32> = chunk.iter().map(|&j| 1.0 - done_b[j]).collect();
                    let count = mask.iter().sum::<f32>().max(1.0);
                    let target = tensor1(take(&prev_rew_b, 1), d);
                    let se = (pred - target).powf_scalar(2.0) * tensor1(mask, d);
                    let aux_loss = se.sum().mul_scalar(0.5 / count);
                    aux_l = Some(aux_loss.clone().detach());
                    loss = loss + aux_loss.mul_scalar(c.aux_reward_coef);
                }
                let mut grads = GradientsParams::from_grads(loss.backward(), &self.model);
                clip_global_norm(&self.model, &mut grads, c.max_grad_norm);
                self.model = self.optim.step(lr, self.model.clone(), grads);
            }
            // Early stop reads the epoch's last approx_kl: one readback per epoch, only then.
            if c.target_kl > 0.0 && kl.clone().map_or(0.0, |t| t.into_scalar::<f32>()) > c.target_kl {
                break 'epochs;
            }
        }
        let scalar = |t: Option<Tensor<1>>| t.map_or(f32::NAN, |t| t.into_scalar::<f32>());
        let clipfrac = if clipfracs.is_empty() { 0.0 } else { scalar(Some(Tensor::cat(clipfracs, 0).mean())) };
        let (pg_l, v_l, ent_l, kl, aux_l) = (scalar(pg_l), scalar(v_l), scalar(ent_l), scalar(kl), scalar(aux_l));
        let var = |v: &[f32]| {
            let m = v.iter().sum::<f32>() / v.len() as f32;
            v.iter().map(|x| (x - m).powi(2)).sum::<f32>() / v.len() as f32
        };
        let resid: Vec<f32> = ret_b.iter().zip(&val_b).map(|(r, v)| r - v).collect();
        let var_y = var(&ret_b);
        let explained_var = if var_y == 0.0 { f32::NAN } else { 1.0 - var(&resid) / var_y };
        let mean = |v: &[f64]| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
        let secs = start.elapsed().as_secs_f64().max(1e-9);
        Ok(Metrics {
            global_step: self.global_step,
            update: self.update,
            values: vec![
                ("charts/episodic_return", mean(&ep_returns)),
                ("charts/episodic_length", mean(&ep_lengths)),
                ("charts/episodes", ep_returns.len() as f64),
                // The env's own metric per episode (moon hits, landings; 0 where it has none).
                ("charts/episodic_metric", mean(&ep_metrics)),
                ("charts/learning_rate", lr),
                ("charts/SPS", batch as f64 / secs),
                ("losses/value_loss", v_l as f64),
                ("losses/policy_loss", pg_l as f64),
                ("losses/entropy", ent_l as f64),
                ("losses/approx_kl", kl as f64),
                ("losses/clipfrac", clipfrac as f64),
                ("losses/explained_variance", explained_var as f64),
                // NaN without `aux_reward_coef`.
                ("losses/aux_reward_loss", aux_l as f64),
            ],
        })
    }
}

/// Evaluation: the policy's mode (`sample = None`: deterministic) or samples from it (a
/// host RNG seeded with `sample`) on `env` until every instance has finished one episode.
/// Returns each instance's (return, length, metric).
pub fn evaluate(
    model: &ActorCritic,
    env: &mut dyn VecEnv,
    device: &Device,
    sample: Option<u64>,
) -> Result<Vec<(f64, u32, f64)>> {
    let mut rng = sample.map(StdRng::seed_from_u64);
    let policy = Infer::new(model);
    let n = env.num_envs();
    let od = obs_len(env);
    let space = env.action_space().clone();
    let log_std = Ppo::log_std(model);
    env.reset()?;
    let mut result: Vec<Option<(f64, u32, f64)>> = vec![None; n];
    let limit = env.max_episode_steps() as usize + 1;
    for _ in 0..limit {
        let mut obs = Vec::new();
        read_obs(env, &mut obs)?;
        let (out, _) = policy.forward(&obs, n, od, device);
        let mode = match rng.as_mut() {
            Some(r) => Policy::Sample(r),
            None => Policy::Mode,
        };
        let a = act(&space, &out, log_std.as_deref(), n, mode);
        env.step(&a.env)?;
        for ep in env.episodes() {
            result[ep.env_index].get_or_insert((ep.ret as f64, ep.length, ep.metric as f64));
        }
        if result.iter().all(Option::is_some) {
            break;
        }
    }
    Ok(result.into_iter().flatten().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every gradient of the model, flattened, in visiting order.
    fn all_grads(model: &ActorCritic, grads: &GradientsParams) -> Vec<f32> {
        struct Collect<'a>(&'a GradientsParams, Vec<f32>);
        impl ModuleVisitor for Collect<'_> {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                if let Some(g) = self.0.get::<D>(param.id) {
                    self.1.extend(g.into_data().try_to_vec::<f32>().unwrap());
                }
            }
        }
        let mut c = Collect(grads, Vec::new());
        model.visit(&mut c);
        c.1
    }

    /// The clip is by the norm over all parameters together (PyTorch's `clip_grad_norm_`):
    /// above `max` every gradient is scaled by the same factor, to a global norm of `max`;
    /// below it nothing changes.
    #[test]
    fn gradients_are_clipped_by_their_global_norm() {
        let device = Device::flex().autodiff();
        let model = ActorCritic::seeded(2, &device, |d| ActorCritic::new(3, &[8, 8], 2, false, None, d));
        let fresh = || {
            let x = Tensor::<2>::from_data(
                TensorData::new((0..12).map(|i| i as f32 * 0.3 - 1.0).collect::<Vec<_>>(), [4, 3]),
                &device,
            );
            let (p, v) = model.policy_value(x);
            GradientsParams::from_grads((p.powf_scalar(2.0).sum() + v.mul_scalar(3.0).sum()).backward(), &model)
        };
        let before = all_grads(&model, &fresh());
        let norm = before.iter().map(|g| g * g).sum::<f32>().sqrt();
        assert!(norm > 0.1, "{norm}");
        // Per-tensor clipping would scale each tensor by its own factor: the ratios differ.
        let mut g = fresh();
        let got = clip_global_norm(&model, &mut g, norm / 4.0).unwrap().into_scalar::<f32>();
        assert!((got - norm).abs() <= 1e-5 * norm, "returned norm {got} vs {norm}");
        let after = all_grads(&model, &g);
        let k = (norm / 4.0) / (norm + 1e-6);
        for (a, b) in after.iter().zip(&before) {
            assert!((a - b * k).abs() <= 1e-6 * (1.0 + b.abs()), "{a} vs {b} * {k}");
        }
        let n_after = after.iter().map(|g| g * g).sum::<f32>().sqrt();
        assert!((n_after - norm / 4.0).abs() <= 1e-4 * norm, "{n_after}");
        let mut g = fresh();
        clip_global_norm(&model, &mut g, norm * 2.0);
        assert_eq!(all_grads(&model, &g), before, "under the limit nothing changes");
    }

    /// Batched updates give the moments of everything seen, as one pass would.
    #[test]
    fn running_moments_equal_the_moments_of_all_the_data() {
        let data: Vec<f64> = (0..1000).map(|i| ((i * 37 % 101) as f64 * 0.3).sin() * 5.0 + 2.0).collect();
        let mut rms = RunningMeanStd { mean: 0.0, var: 1.0, count: 0.0 };
        for chunk in data.chunks(7) {
            rms.update(chunk);
        }
        let n = data.len() as f64;
        let mean = data.iter().sum::<f64>() / n;
        let var = data.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        assert!((rms.mean - mean).abs() < 1e-9, "{} vs {mean}", rms.mean);
        assert!((rms.var - var).abs() < 1e-9, "{} vs {var}", rms.var);
        assert_eq!(rms.count, n);
    }
}
