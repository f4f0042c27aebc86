//! TD3's and DDPG's hyperparameters: the `[td3]` and `[ddpg]` tables. Names and defaults are
//! CleanRL's `td3_continuous_action.py` and `ddpg_continuous_action.py` (the two share every
//! default; DDPG has no `policy_noise` / `noise_clip`); `train_freq` and `gradient_steps` are
//! Stable-Baselines3's.

use crate::error::{Error, Result};
use crate::learn::nets::CnnArch;
use serde::{Deserialize, Serialize};

/// Which of the two algorithms a table trains.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Variant {
    /// Fujimoto et al. 2018: twin critics (the minimum in the target), target policy
    /// smoothing, the actor and the targets updated every `policy_frequency` critic updates.
    #[default]
    Td3,
    /// Lillicrap et al. 2016: one critic, the target action without noise.
    Ddpg,
}

impl Variant {
    /// The config table's name.
    pub fn table(self) -> &'static str {
        match self {
            Variant::Td3 => "td3",
            Variant::Ddpg => "ddpg",
        }
    }
}

/// The keys only TD3's table has.
pub const TD3_ONLY: &[&str] = &["policy_noise", "noise_clip"];

/// TD3 / DDPG hyperparameters; defaults are CleanRL's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Td3Config {
    /// Environment steps to train for (all instances together).
    pub total_timesteps: u64,
    /// Adam's learning rate, the actor's and the critics'.
    pub learning_rate: f64,
    /// Parallel instances; each batch step adds one transition per instance.
    pub num_envs: usize,
    /// Transitions the replay buffer holds (all instances together).
    pub buffer_size: usize,
    pub gamma: f32,
    /// Target smoothing coefficient (1 = hard copies).
    pub tau: f32,
    /// Minibatch size of each gradient update.
    pub batch_size: usize,
    /// TD3: the std of the target policy's smoothing noise, in units of the action scale.
    pub policy_noise: f32,
    /// TD3: the smoothing noise is clipped to `+-noise_clip` (action-scale units).
    pub noise_clip: f32,
    /// The std of the Gaussian exploration noise added to the actor's actions, in units of
    /// the action scale (`(high - low) / 2`); the sum is clipped to the Box.
    pub exploration_noise: f32,
    /// Transitions of uniform random actions before learning starts.
    pub learning_starts: u64,
    /// The actor and the target networks are updated every this many critic updates.
    pub policy_frequency: u64,
    /// Batch steps between training phases (SB3's `train_freq`).
    pub train_freq: usize,
    /// Gradient updates per training phase (SB3's `gradient_steps`).
    pub gradient_steps: usize,
    /// Hidden widths of the actor and critic MLPs (state observations).
    pub hidden: Vec<usize>,
    /// Pixel observations: the convolutional torso of each network.
    pub cnn: CnnArch,
    /// Adam's epsilon (PyTorch's 1e-8).
    pub adam_eps: f64,
    /// State observations on the CPU learner: the update as host steps over flat parameters
    /// (`learn::td3::fused`), the critics on the two cores; `false`: burn's ops. The same
    /// losses in another float order.
    pub fused: bool,
    /// TD3 or DDPG: set by the table's name, not a key.
    #[serde(skip)]
    pub variant: Variant,
}

impl Default for Td3Config {
    fn default() -> Self {
        Self {
            total_timesteps: 1_000_000,
            learning_rate: 3e-4,
            num_envs: 1,
            buffer_size: 1_000_000,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            policy_noise: 0.2,
            noise_clip: 0.5,
            exploration_noise: 0.1,
            learning_starts: 25_000,
            policy_frequency: 2,
            train_freq: 1,
            gradient_steps: 1,
            hidden: vec![256, 256],
            cnn: CnnArch::Nature,
            adam_eps: 1e-8,
            fused: true,
            variant: Variant::Td3,
        }
    }
}

crate::learn::config::off_policy_sizes!(Td3Config, train_freq);

impl Td3Config {
    /// The table `[td3]` or `[ddpg]` (`variant`) as read from a config: `[ddpg]` refuses TD3's
    /// smoothing keys.
    pub fn from_table(variant: Variant, value: toml::Value) -> Result<Self> {
        let name = variant.table();
        if variant == Variant::Ddpg
            && let Some(k) = value.as_table().and_then(|t| TD3_ONLY.iter().find(|k| t.contains_key(**k)))
        {
            return Err(Error::invalid(
                format!("ddpg.{k}"),
                "DDPG has no target policy smoothing; expected no such key (TD3 has it: [td3])",
            ));
        }
        let mut cfg: Self =
            value.try_into().map_err(|e: toml::de::Error| Error::Config(format!("[{name}]: {}", e.message())))?;
        cfg.variant = variant;
        Ok(cfg)
    }

    /// The table as a config writes it back: `[ddpg]` without TD3's keys.
    pub fn to_table(&self) -> std::result::Result<toml::Value, toml::ser::Error> {
        let mut v = toml::Value::try_from(self)?;
        if let (Variant::Ddpg, Some(t)) = (self.variant, v.as_table_mut()) {
            for k in TD3_ONLY {
                t.remove(*k);
            }
        }
        Ok(v)
    }

    /// Twin critics and target smoothing (TD3), or one critic (DDPG).
    pub fn twin(&self) -> bool {
        self.variant == Variant::Td3
    }

    pub fn validate(&self) -> Result<()> {
        let table = self.variant.table();
        let bad = |f: &str, m: String| Err(Error::invalid(format!("{table}.{f}"), m));
        self.sizes().validate(table)?;
        crate::learn::config::require_nonzero(
            table,
            &[("train_freq", self.train_freq as u64), ("policy_frequency", self.policy_frequency)],
        )?;
        for (f, v) in [("learning_rate", self.learning_rate), ("adam_eps", self.adam_eps)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, format!("{v}; expected a finite value > 0"));
            }
        }
        let mut noises = vec![("exploration_noise", self.exploration_noise)];
        if self.twin() {
            noises.extend([("policy_noise", self.policy_noise), ("noise_clip", self.noise_clip)]);
        }
        for (f, v) in noises {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, format!("{v}; expected a finite value >= 0"));
            }
        }
        crate::learn::config::require_widths(table, &self.hidden)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> toml::Value {
        toml::Value::Table(toml::from_str(text).unwrap())
    }

    #[test]
    fn a_ddpg_table_is_td3s_without_the_smoothing_keys() {
        let c = Td3Config::from_table(Variant::Ddpg, table("tau = 0.01")).unwrap();
        assert!(!c.twin() && c.tau == 0.01);
        let written = c.to_table().unwrap();
        let t = written.as_table().unwrap();
        assert!(
            t.contains_key("exploration_noise") && !t.contains_key("policy_noise") && !t.contains_key("noise_clip")
        );
        // What is written reads back as the same config.
        assert_eq!(Td3Config::from_table(Variant::Ddpg, written).unwrap(), c);
        let e = Td3Config::from_table(Variant::Ddpg, table("policy_noise = 0.2")).unwrap_err().to_string();
        assert!(e.contains("ddpg.policy_noise") && e.contains("[td3]"), "{e}");
        let td3 = Td3Config::from_table(Variant::Td3, table("policy_noise = 0.3")).unwrap();
        assert!(td3.twin() && td3.policy_noise == 0.3);
        assert!(td3.to_table().unwrap().as_table().unwrap().contains_key("noise_clip"));
    }

    #[test]
    fn errors_name_the_tables_key() {
        let bad = |v: Variant, f: fn(&mut Td3Config)| {
            let mut c = Td3Config { variant: v, ..Td3Config::default() };
            f(&mut c);
            c.validate().unwrap_err().to_string()
        };
        assert!(bad(Variant::Td3, |c| c.policy_noise = -1.0).contains("td3.policy_noise"));
        assert!(bad(Variant::Ddpg, |c| c.exploration_noise = f32::NAN).contains("ddpg.exploration_noise"));
        assert!(bad(Variant::Ddpg, |c| c.tau = 0.0).contains("ddpg.tau"));
        assert!(bad(Variant::Td3, |c| c.policy_frequency = 0).contains("td3.policy_frequency"));
        assert!(bad(Variant::Td3, |c| c.hidden = vec![]).contains("td3.hidden"));
        assert!(bad(Variant::Td3, |c| c.learning_rate = 0.0).contains("td3.learning_rate"));
    }
}
