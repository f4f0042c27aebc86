//! SAC's hyperparameters: the `[sac]` table. Names and defaults are CleanRL's
//! `sac_continuous_action.py`; `train_freq` and `gradient_steps` are Stable-Baselines3's; the
//! discrete variant's `target_entropy_scale` is CleanRL's `sac_atari.py`.

use crate::error::{Error, Result};
use crate::learn::nets::CnnArch;
use serde::{Deserialize, Serialize};

/// Which networks own a pixel torso.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Encoder {
    /// One for the actor and one per critic, as `sac_atari.py`: the actor's torso learns only
    /// from the policy loss.
    #[default]
    Separate,
    /// One torso under both critics' heads, trained by their loss; the actor's head reads its
    /// features without passing gradients back (DrQ's and SAC-AE's layout). Each update runs
    /// the torso about 6 times in forward-pass units instead of about 14.
    Shared,
}

/// SAC hyperparameters; defaults are CleanRL's `sac_continuous_action.py`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Environment steps to train for (all instances together).
    pub total_timesteps: u64,
    /// Parallel instances; each batch step adds one transition per instance.
    pub num_envs: usize,
    /// Transitions the replay buffer holds (all instances together).
    pub buffer_size: usize,
    pub gamma: f32,
    /// Target smoothing coefficient (1 = hard copies).
    pub tau: f32,
    /// Minibatch size of each gradient update.
    pub batch_size: usize,
    /// Transitions of uniform random actions before learning starts.
    pub learning_starts: u64,
    pub policy_lr: f64,
    /// Learning rate of the critics (and of the entropy coefficient).
    pub q_lr: f64,
    /// The actor (and alpha) is updated every this many critic updates, this many times
    /// (TD3's delayed policy update, as CleanRL).
    pub policy_frequency: u64,
    /// The targets are updated every this many critic updates (CleanRL counts env steps; with
    /// one env and one update per step, as its defaults, the two are the same).
    pub target_network_frequency: u64,
    /// Batch steps between training phases (SB3's `train_freq`).
    pub train_freq: usize,
    /// Gradient updates per training phase (SB3's `gradient_steps`).
    pub gradient_steps: usize,
    /// Entropy coefficient (the initial one with `autotune`).
    pub alpha: f64,
    /// Learn alpha against a target entropy: `-dim(A)` for continuous actions,
    /// `target_entropy_scale * ln |A|` for discrete ones.
    pub autotune: bool,
    /// Discrete actions: the target entropy as a fraction of the uniform policy's (0.89, CleanRL's
    /// `sac_atari.py`).
    pub target_entropy_scale: f64,
    /// Hidden widths of the actor and critic MLPs (state observations).
    pub hidden: Vec<usize>,
    /// Pixel observations: the convolutional torso.
    pub cnn: CnnArch,
    /// Pixel observations: how many torsos (see [`Encoder`]).
    pub encoder: Encoder,
    /// Adam's epsilon (PyTorch's 1e-8; `sac_atari.py` uses 1e-4).
    pub adam_eps: f64,
    /// Continuous actions from state observations on the CPU learner: each update as host
    /// steps over flat parameters (`learn::sac::fused`), the twin critics on the two cores.
    /// Discrete actions, pixels and the GPU learner always use burn's ops.
    pub fused: bool,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            total_timesteps: 1_000_000,
            num_envs: 1,
            buffer_size: 1_000_000,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            learning_starts: 5_000,
            policy_lr: 3e-4,
            q_lr: 1e-3,
            policy_frequency: 2,
            target_network_frequency: 1,
            train_freq: 1,
            gradient_steps: 1,
            alpha: 0.2,
            autotune: true,
            target_entropy_scale: 0.89,
            hidden: vec![256, 256],
            cnn: CnnArch::Nature,
            encoder: Encoder::Separate,
            adam_eps: 1e-8,
            fused: true,
        }
    }
}

crate::learn::config::off_policy_sizes!(SacConfig, train_freq);

impl SacConfig {
    pub fn validate(&self) -> Result<()> {
        let bad = |f: &str, m: String| Err(Error::invalid(format!("sac.{f}"), m));
        self.sizes().validate("sac")?;
        crate::learn::config::require_nonzero(
            "sac",
            &[
                ("train_freq", self.train_freq as u64),
                ("policy_frequency", self.policy_frequency),
                ("target_network_frequency", self.target_network_frequency),
            ],
        )?;
        for (f, v) in
            [("policy_lr", self.policy_lr), ("q_lr", self.q_lr), ("adam_eps", self.adam_eps), ("alpha", self.alpha)]
        {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, format!("{v}; expected a finite value > 0"));
            }
        }
        if !(self.target_entropy_scale > 0.0 && self.target_entropy_scale <= 1.0) {
            return bad("target_entropy_scale", format!("{}; expected a value in (0, 1]", self.target_entropy_scale));
        }
        crate::learn::config::require_widths("sac", &self.hidden)?;
        Ok(())
    }
}
