//! PPO's rollout: `num_steps` steps of the whole batch into `[steps, envs, ...]` storage, in
//! one of three modes ([`RolloutMode`]), the same algorithm in each.
//!
//! - `Host`: observations read to the host, actions sampled there from the network's
//!   outputs and stepped from host memory (the CPU learner; state policies anywhere).
//! - `DeviceObservations`: a GPU pixel batch and the learner on burn's wgpu backend share a
//!   device: frames are gathered into the learner's tensors on the GPU (`learn::core::device`);
//!   actions are still sampled on the host and every step is read back.
//! - `Device`: besides, actions are sampled on the device (noise from the simulator's
//!   counter-based RNG keyed by seed, update and step) and copied into the batch's action
//!   buffer, and the batch's outputs are logged on the device: the rollout queues without
//!   waiting for the host; actions, log-probabilities, values, rewards and done flags come
//!   back once per rollout (a few floats per step per instance) for GAE and the metrics.

use super::Ppo;
use super::policy::{Infer, log_std};
use crate::error::{Error, Result};
use crate::learn::core::device::{FrameGather, NoiseFill, step_with_tensor};
use crate::learn::core::dist::Sampling;
use crate::learn::core::obs::{final_obs, obs_len, read_obs, truncations};
use crate::learn::nets::floats;
use crate::sim::StepOutputs;
use burn::prelude::*;
use rand::rngs::StdRng;

/// Where a rollout's observations and actions live.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RolloutMode {
    /// Observations on the host, actions sampled on the host.
    Host,
    /// Frames gathered into tensors on the shared GPU device; actions sampled on the host.
    DeviceObservations,
    /// Frames gathered, actions sampled and stepped, outputs logged: all on the device.
    Device,
}

/// Each mode with what it needs, so that no invalid combination can be built.
pub(super) enum Loop {
    /// The current observations `[n, obs_len]` on the host.
    Host { obs: Vec<f32> },
    /// The current observations as a tensor on the learner's device (without autodiff).
    DeviceObservations { gather: FrameGather, obs: Tensor<2> },
    /// Besides, the device samplers' noise pipeline.
    Device { gather: FrameGather, noise: NoiseFill, obs: Tensor<2> },
}

impl Loop {
    pub(super) fn mode(&self) -> RolloutMode {
        match self {
            Loop::Host { .. } => RolloutMode::Host,
            Loop::DeviceObservations { .. } => RolloutMode::DeviceObservations,
            Loop::Device { .. } => RolloutMode::Device,
        }
    }

    fn gather(&self) -> Option<&FrameGather> {
        match self {
            Loop::Host { .. } => None,
            Loop::DeviceObservations { gather, .. } | Loop::Device { gather, .. } => Some(gather),
        }
    }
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
pub(super) struct Rollout {
    /// Host observations (empty when they stay on the device)...
    pub obs_b: Vec<f32>,
    /// ... or per step a device tensor `[n, od]`.
    pub obs_steps: Vec<Tensor<2>>,
    pub act_b: Vec<f32>,
    pub logp_b: Vec<f32>,
    pub rew_b: Vec<f32>,
    pub done_b: Vec<f32>,
    pub val_b: Vec<f32>,
    /// The reward that led to each observation (auxiliary target; masked at episode starts).
    pub prev_rew_b: Vec<f32>,
    /// The env's state observation at each observation (`[steps, envs, state_dim]`, the
    /// privileged targets; empty without `aux_state_coef`).
    pub state_b: Vec<f32>,
    pub ep_returns: Vec<f64>,
    pub ep_lengths: Vec<f64>,
    pub ep_metrics: Vec<f64>,
    /// Values of the observations after the last step.
    pub next_value: Vec<f32>,
}

impl Ppo {
    /// The rollout loop for `mode` on the current batch, observing its current state; an
    /// error says why the batch or the learner cannot run that mode.
    pub(super) fn build_loop(&self, mode: RolloutMode) -> Result<Loop> {
        let need = |what: &str| {
            Error::invalid(
                format!("rollout mode {mode:?}"),
                format!("needs {what} (a GPU pixel batch and the learner on burn's wgpu backend on the same device)"),
            )
        };
        if mode == RolloutMode::Device && self.cfg.reads_state() {
            return Err(Error::invalid(
                "rollout mode Device",
                "needs ppo.aux_state_coef = 0 and no ppo.distill (the state is read from the batch every step)",
            ));
        }
        if mode == RolloutMode::Host {
            let mut obs = Vec::new();
            read_obs(self.env.as_ref(), &mut obs)?;
            return Ok(Loop::Host { obs });
        }
        let dev = self.env.device().ok_or_else(|| need("a GPU batch"))?;
        let frames = dev.frames().ok_or_else(|| need("a pixel batch"))?;
        if !FrameGather::supports(&self.device) {
            return Err(need("the learner on burn's wgpu backend"));
        }
        let gather = FrameGather::new(dev.context().clone())?;
        let obs = gather.gather(&frames, &self.device, false)?;
        Ok(match mode {
            RolloutMode::DeviceObservations => Loop::DeviceObservations { gather, obs },
            _ => Loop::Device { noise: NoiseFill::new(dev.context().clone())?, gather, obs },
        })
    }

    /// Read the batch's current observations, on the device or the host.
    fn observe(&mut self) -> Result<()> {
        match &mut self.rollout_loop {
            Loop::Host { obs } => read_obs(self.env.as_ref(), obs),
            Loop::DeviceObservations { gather, obs } | Loop::Device { gather, obs, .. } => {
                let dev = self.env.device().ok_or_else(|| Error::Gpu("the batch left the GPU".into()))?;
                let frames = dev.frames().ok_or_else(|| Error::Gpu("the batch lost its device frames".into()))?;
                *obs = gather.gather(&frames, &self.device, false)?;
                Ok(())
            }
        }
    }

    /// Values of the final observations of instances `idx` (which finished in the last step).
    fn final_values(&self, policy: &Infer, idx: &[usize]) -> Result<Vec<f32>> {
        if let (Some(g), Some(frames)) = (self.rollout_loop.gather(), self.env.device().and_then(|d| d.frames())) {
            let all = g.gather(&frames, &self.device, true)?;
            let at = rows(idx, &all.device());
            return Ok(policy.forward_tensor(all.select(0, at))?.1);
        }
        let fin = final_obs(self.env.as_ref(), idx)?;
        Ok(policy.forward(&fin, idx.len(), obs_len(self.env.as_ref()), &self.device)?.1)
    }

    fn empty_rollout(&self) -> Rollout {
        let (n, t_max) = (self.cfg.num_envs, self.cfg.num_steps);
        let on_device = self.rollout_loop.gather().is_some();
        let od = obs_len(self.env.as_ref());
        let ad = self.dist.action_dim();
        Rollout {
            obs_b: vec![0.0; if on_device { 0 } else { t_max * n * od }],
            obs_steps: Vec::with_capacity(if on_device { t_max } else { 0 }),
            act_b: vec![0.0; t_max * n * ad],
            logp_b: vec![0.0; t_max * n],
            rew_b: vec![0.0; t_max * n],
            done_b: vec![0.0; t_max * n],
            val_b: vec![0.0; t_max * n],
            prev_rew_b: vec![0.0; t_max * n],
            state_b: vec![0.0; if self.cfg.reads_state() { t_max * n * self.env.obs_dim() } else { 0 }],
            ep_returns: Vec::new(),
            ep_lengths: Vec::new(),
            ep_metrics: Vec::new(),
            next_value: Vec::new(),
        }
    }

    fn reset_log(&mut self) {
        let (n, t_max) = (self.cfg.num_envs, self.cfg.num_steps);
        let ad = self.dist.action_dim();
        self.last_rollout =
            RolloutLog { actions: vec![0.0; t_max * n * ad], rewards: vec![0.0; t_max * n], dones: vec![0; t_max * n] };
    }

    /// One rollout of `num_steps` steps in the current mode (`rng`: the host sampler).
    pub(super) fn rollout(&mut self, policy: &Infer, rng: &mut StdRng) -> Result<Rollout> {
        if self.rollout_loop.mode() == RolloutMode::Device {
            let r = self.rollout_device(policy);
            if r.is_err() {
                // Leave the batch stepping normally again.
                if let Some(d) = self.env.device_mut() {
                    d.end_deferred().ok();
                }
            }
            return r;
        }
        self.rollout_host(policy, rng)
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

    /// Policy outputs and values of the current observations.
    fn forward_current(&self, policy: &Infer) -> Result<(Vec<f32>, Vec<f32>)> {
        let n = self.cfg.num_envs;
        match &self.rollout_loop {
            Loop::Host { obs } => policy.forward(obs, n, obs_len(self.env.as_ref()), &self.device),
            Loop::DeviceObservations { obs, .. } | Loop::Device { obs, .. } => policy.forward_tensor(obs.clone()),
        }
    }

    /// A rollout with actions sampled on the host (`rng`) and stepped from host memory.
    fn rollout_host(&mut self, policy: &Infer, rng: &mut StdRng) -> Result<Rollout> {
        let (n, t_max) = (self.cfg.num_envs, self.cfg.num_steps);
        let od = obs_len(self.env.as_ref());
        let ad = self.dist.action_dim();
        let mut ro = self.empty_rollout();
        self.reset_log();
        let log_std = log_std(&self.model)?;
        let sd = if ro.state_b.is_empty() { 0 } else { self.env.obs_dim() };
        for t in 0..t_max {
            if sd > 0 {
                self.env.state_obs_into(&mut ro.state_b[t * n * sd..(t + 1) * n * sd])?;
            }
            match &self.rollout_loop {
                Loop::Host { obs } => ro.obs_b[t * n * od..(t + 1) * n * od].copy_from_slice(obs),
                Loop::DeviceObservations { obs, .. } | Loop::Device { obs, .. } => ro.obs_steps.push(obs.clone()),
            }
            let (out, value) = self.forward_current(policy)?;
            let a = self.dist.act(&out, log_std.as_deref(), n, Sampling::Sample(rng));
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
        ro.next_value = self.forward_current(policy)?.1;
        self.last_rollout.actions.copy_from_slice(&ro.act_b);
        Ok(ro)
    }

    /// A rollout that stays on the GPU: observations gathered from the simulator's frames,
    /// actions sampled on the device and copied into the batch's action buffer, the batch's
    /// outputs logged on the device; nothing waits for the host until the end, when the
    /// stored actions, log-probabilities, values and the outputs of all steps come back in
    /// one transfer each. Truncated episodes are bootstrapped from their final stacks
    /// (gathered every step, evaluated at the end).
    fn rollout_device(&mut self, policy: &Infer) -> Result<Rollout> {
        let (n, t_max) = (self.cfg.num_envs, self.cfg.num_steps);
        let mut ro = self.empty_rollout();
        self.reset_log();
        let Infer::Burn(model) = policy else {
            return Err(Error::Gpu("device actions need the CNN policy on burn's wgpu backend".into()));
        };
        let Loop::Device { gather, noise, obs } = &mut self.rollout_loop else {
            return Err(Error::Gpu("a device rollout outside the device mode".into()));
        };
        let dev = self.env.device_mut().ok_or_else(|| Error::Gpu("the batch left the GPU".into()))?;
        dev.begin_deferred(t_max)?;
        let log_std = model.log_std.as_ref().map(|p| p.val());
        let (mut raw, mut logp, mut val, mut fin) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let cols = self.dist.noise_cols();
        // Each (seed, update, step) keys its own noise: a resumed run draws the same.
        let seed = (self.seed ^ (self.seed >> 32)) as u32;
        for t in 0..t_max {
            let x = obs.clone();
            ro.obs_steps.push(x.clone());
            let (out, value) = model.policy_value(x);
            let key = crate::rng::episode_key(seed, self.update as u32, t as u32);
            let u = noise.noise(key, n, cols, &self.device)?;
            let a = self.dist.sample_device(out, log_std.clone(), u)?;
            raw.push(a.raw);
            logp.push(a.logprob);
            val.push(value);
            step_with_tensor(dev, a.env)?;
            let frames = dev.frames().ok_or_else(|| Error::Gpu("the batch lost its device frames".into()))?;
            if self.cfg.bootstrap_truncated {
                fin.push(gather.gather(&frames, &self.device, true)?);
            }
            *obs = gather.gather(&frames, &self.device, false)?;
        }
        let outs = dev.end_deferred()?;
        let next = obs.clone();
        ro.act_b = floats(Tensor::cat(raw, 0), "the rollout's actions")?;
        ro.logp_b = floats(Tensor::cat(logp, 0), "the rollout's log-probabilities")?;
        ro.val_b = floats(Tensor::cat(val, 0), "the rollout's values")?;
        // The final stacks of every truncation in the rollout through the critic at once.
        let truncs: Vec<Vec<usize>> =
            outs.iter().map(|o| if self.cfg.bootstrap_truncated { truncations(o) } else { Vec::new() }).collect();
        let picked: Vec<Tensor<2>> = truncs
            .iter()
            .zip(&fin)
            .filter(|(idx, _)| !idx.is_empty())
            .map(|(idx, f)| f.clone().select(0, rows(idx, &f.device())))
            .collect();
        let fin_values = if picked.is_empty() { Vec::new() } else { policy.forward_tensor(Tensor::cat(picked, 0))?.1 };
        let mut used = 0;
        for (t, out) in outs.iter().enumerate() {
            let k = truncs[t].len();
            self.record_step(t, out, &truncs[t], &fin_values[used..used + k], &mut ro);
            used += k;
        }
        ro.next_value = policy.forward_tensor(next)?.1;
        self.last_rollout.actions.copy_from_slice(&ro.act_b);
        Ok(ro)
    }
}

/// Row indices as an `Int` tensor for `select`.
pub(super) fn rows(idx: &[usize], device: &Device) -> Tensor<1, Int> {
    let rows: Vec<i64> = idx.iter().map(|&i| i as i64).collect();
    Tensor::<1, Int>::from_data(TensorData::new(rows, [idx.len()]), device)
}
