//! DQN's hyperparameters: the `[dqn]` table. Names and defaults are CleanRL's `dqn.py`;
//! `gradient_steps` is Stable-Baselines3's, `double_q` van Hasselt et al.'s Double DQN.

use crate::error::{Error, Result};
use crate::learn::nets::CnnArch;
use serde::{Deserialize, Serialize};

/// The TD loss.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TdLoss {
    /// Mean squared error (CleanRL's `dqn.py` and `dqn_atari.py`).
    #[default]
    Mse,
    /// Huber with delta 1 (SB3's `smooth_l1_loss`, the Nature DQN's error clipping).
    Huber,
}

/// DQN hyperparameters; defaults are CleanRL's `dqn.py`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DqnConfig {
    /// Environment steps to train for (all instances together).
    pub total_timesteps: u64,
    pub learning_rate: f64,
    /// Parallel instances; each batch step adds one transition per instance.
    pub num_envs: usize,
    /// Transitions the replay buffer holds (all instances together).
    pub buffer_size: usize,
    pub gamma: f32,
    /// Target smoothing coefficient (1 = hard copies, CleanRL's default).
    pub tau: f32,
    /// The target network is updated every this many gradient updates (CleanRL counts env
    /// steps: its 500 at `train_frequency` 10 are these 50).
    pub target_network_frequency: u64,
    pub batch_size: usize,
    /// Epsilon of the epsilon-greedy policy, from `start_e` to `end_e` linearly over
    /// `exploration_fraction` of `total_timesteps`.
    pub start_e: f64,
    pub end_e: f64,
    pub exploration_fraction: f64,
    /// Transitions collected before learning starts.
    pub learning_starts: u64,
    /// Batch steps between training phases.
    pub train_frequency: usize,
    /// Gradient updates per training phase (SB3).
    pub gradient_steps: usize,
    /// Double DQN: the online network picks the next action, the target network values it.
    pub double_q: bool,
    /// n-step returns (Stable-Baselines3's `n_steps`): the target sums up to this many rewards
    /// of the episode and bootstraps `gamma^n` from the observation after them (1: CleanRL's
    /// one-step target).
    pub n_steps: usize,
    /// Pixels: DrQ's random shift of every sampled stack by up to this many pixels (0: off,
    /// CleanRL's `dqn_atari.py`; DrQ used 4 on 84x84). See `learn::augment`.
    pub random_shift: usize,
    pub loss: TdLoss,
    /// Hidden widths of the Q-network (state observations).
    pub hidden: Vec<usize>,
    /// Pixel observations: the convolutional torso (`dqn_atari.py`).
    pub cnn: CnnArch,
    /// Adam's epsilon (PyTorch's default 1e-8, as CleanRL).
    pub adam_eps: f64,
    /// State observations on the CPU learner: each update as one host step over flat
    /// parameters, the batch's two halves on two cores (`learn::dqn::fused`). Pixels and the
    /// GPU learner always use burn's ops.
    pub fused: bool,
}

impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            total_timesteps: 500_000,
            learning_rate: 2.5e-4,
            num_envs: 1,
            buffer_size: 10_000,
            gamma: 0.99,
            tau: 1.0,
            target_network_frequency: 50,
            batch_size: 128,
            start_e: 1.0,
            end_e: 0.05,
            exploration_fraction: 0.5,
            learning_starts: 10_000,
            train_frequency: 10,
            gradient_steps: 1,
            double_q: false,
            n_steps: 1,
            random_shift: 0,
            loss: TdLoss::Mse,
            hidden: vec![120, 84],
            cnn: CnnArch::Nature,
            adam_eps: 1e-8,
            fused: true,
        }
    }
}

crate::learn::config::off_policy_sizes!(DqnConfig, train_frequency);

impl DqnConfig {
    /// Epsilon after `global_step` transitions.
    pub fn epsilon(&self, global_step: u64) -> f64 {
        let duration = self.exploration_fraction * self.total_timesteps as f64;
        linear_schedule(self.start_e, self.end_e, duration, global_step as f64)
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |f: &str, m: String| Err(Error::invalid(format!("dqn.{f}"), m));
        self.sizes().validate("dqn")?;
        crate::learn::config::require_nonzero(
            "dqn",
            &[
                ("train_frequency", self.train_frequency as u64),
                ("target_network_frequency", self.target_network_frequency),
                ("n_steps", self.n_steps as u64),
            ],
        )?;
        for (f, v) in [("learning_rate", self.learning_rate), ("adam_eps", self.adam_eps)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, format!("{v}; expected a finite value > 0"));
            }
        }
        for (f, v) in
            [("start_e", self.start_e), ("end_e", self.end_e), ("exploration_fraction", self.exploration_fraction)]
        {
            if !(0.0..=1.0).contains(&v) {
                return bad(f, format!("{v}; expected a value in [0, 1]"));
            }
        }
        if self.random_shift > MAX_SHIFT {
            let most = MAX_SHIFT;
            return bad("random_shift", format!("{}; expected pixels in 0..={most}", self.random_shift));
        }
        crate::learn::config::require_widths("dqn", &self.hidden)?;
        Ok(())
    }
}

/// The largest `dqn.random_shift` pad a config may ask for: a quarter of the frame.
pub const MAX_SHIFT: usize = crate::render::FRAME_SIDE / 4;

/// A linear schedule from `start` to `end` over `duration` steps, then `end` (CleanRL's
/// `linear_schedule`).
fn linear_schedule(start: f64, end: f64, duration: f64, t: f64) -> f64 {
    let slope = (end - start) / duration.max(1.0);
    (slope * t + start).max(end.min(start))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn n_steps_of_zero_and_a_shift_past_a_quarter_frame_are_refused_naming_the_field() {
        let c = DqnConfig { n_steps: 0, ..DqnConfig::default() };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("dqn.n_steps") && e.contains(">= 1"), "{e}");
        assert!(DqnConfig { n_steps: 3, ..DqnConfig::default() }.validate().is_ok());
        let e = DqnConfig { random_shift: 17, ..DqnConfig::default() }.validate().unwrap_err().to_string();
        assert!(e.contains("dqn.random_shift") && e.contains("0..=16"), "{e}");
        assert!(DqnConfig { random_shift: 16, ..DqnConfig::default() }.validate().is_ok());
    }
}
