//! PPO's hyperparameters: the `[ppo]` table of a run config. Names and defaults are
//! CleanRL's `ppo.py`; the options beyond CleanRL say whose they are.

use crate::error::{Error, Result};
use crate::learn::config::dqn::MAX_SHIFT;
use crate::learn::core::optim::Optimizer;
use crate::learn::nets::CnnArch;
use serde::{Deserialize, Serialize};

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
    /// Weight of a privileged auxiliary loss on pixel policies: a linear head on the shared
    /// CNN features regresses the env's state observation (positions, velocities, headings:
    /// what state mode observes) of each observation's step, read from the simulator during
    /// training only. The policy still acts from pixels alone; the torso learns features the
    /// policy needs from a dense supervised target (asymmetric / privileged training, as in
    /// Pinto et al. 2017). 0 = off.
    pub aux_state_coef: f32,
    /// Anneal `ent_coef` linearly to 0 over the run, as `anneal_lr` does the learning rate:
    /// the policy ends near-deterministic, so its greedy actions are the ones it learned
    /// rather than ones it relied on noise around.
    pub anneal_ent: bool,
    /// Pixel policies: RAD's / DrQ's random shift (Laskin et al. 2020) of every minibatch's
    /// stacks in the update by up to this many pixels (0: off, CleanRL). The rollout, its
    /// old log-probabilities and values, and evaluation see the frames as they are.
    pub random_shift: usize,
    /// Pixel policies: one CNN torso for actor and critic (CleanRL's `ppo_atari.py`, SB3's
    /// default) or, with `false`, one each (twice the CNN cost). State policies always have
    /// separate actor and critic MLPs.
    pub share_features_extractor: bool,
    /// State policies on the CPU learner: each minibatch's update as one host step over
    /// flat parameters (`learn::ppo::fused`), the actor on one core and the critic on the
    /// other. `false`: burn's autodiff ops, the reference it is tested against. Elsewhere
    /// (pixels, the GPU learner) burn's ops always.
    pub fused: bool,
    /// Teacher-student distillation (`[ppo.distill]`): a state policy's action
    /// distribution as a second target of this pixel policy. `None`: off.
    pub distill: Option<DistillConfig>,
    /// Which on-policy algorithm the learner runs: PPO, or A2C / REINFORCE mapped onto this
    /// table by their own (`[a2c]`, `[reinforce]`); not a key.
    #[serde(skip)]
    pub algo: OnPolicy,
    /// The optimiser (PPO: Adam, epsilon 1e-5, CleanRL's); set by A2C's table, not a key.
    #[serde(skip)]
    pub optimizer: Optimizer,
}

/// `[ppo.distill]`: kickstarting (Schmitt et al. 2018), DAgger's labelling (Ross et al.
/// 2011) on the student's own rollouts. A teacher trained from the env's state labels every
/// observation the pixel student meets with its action distribution; the student's loss
/// gains `coef` times the cross-entropy from the teacher's distribution to its own (for a
/// Gaussian policy, the KL divergence), beside PPO's. The student drives the rollouts, so
/// it learns on the states it visits; the teacher acts nowhere, and evaluation and the
/// checkpoint's policy see frames only.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DistillConfig {
    /// A run directory of an on-policy learner trained on this env's state (`checkpoint.bin`
    /// and `config.toml` in it), or a run config (`*.toml`) to train such a teacher first
    /// into the student's run directory (`teacher/`, with the student's `run.seed`). A
    /// relative path in a config file is read from that file's directory
    /// (`TrainConfig::load`), one given with `--set` from the working directory.
    pub teacher: String,
    /// The distillation loss's weight at the first update; 0 turns distillation off (no
    /// teacher is loaded: `--set ppo.distill.coef=0` runs a config without it).
    pub coef: f32,
    /// The share of the run over which `coef` falls linearly to 0, after which PPO alone
    /// trains (0: `coef` throughout).
    pub anneal_fraction: f32,
}

impl Default for DistillConfig {
    fn default() -> Self {
        Self { teacher: String::new(), coef: 1.0, anneal_fraction: 0.0 }
    }
}

/// The on-policy algorithms that share PPO's rollout, policies and update loop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum OnPolicy {
    /// Schulman et al. 2017: `update_epochs` of the clipped surrogate over minibatches.
    #[default]
    Ppo,
    /// Mnih et al. 2016 (synchronous, SB3's `A2C`): one gradient step per short rollout.
    A2c,
    /// Williams 1992: one gradient step per rollout on the Monte-Carlo returns of the
    /// episodes that ended in it, minus a learned value with `baseline`.
    Reinforce { baseline: bool },
}

impl OnPolicy {
    /// Its config table's name.
    pub fn table(self) -> &'static str {
        match self {
            OnPolicy::Ppo => "ppo",
            OnPolicy::A2c => "a2c",
            OnPolicy::Reinforce { .. } => "reinforce",
        }
    }
}

/// CleanRL's Adam epsilon (`eps=1e-5`), PPO's and REINFORCE's optimiser.
pub const ADAM: Optimizer = Optimizer::Adam { epsilon: 1e-5 };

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
            aux_state_coef: 0.0,
            anneal_ent: false,
            random_shift: 0,
            share_features_extractor: true,
            fused: true,
            distill: None,
            algo: OnPolicy::Ppo,
            optimizer: ADAM,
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
    /// The entropy coefficient of update `update` (1-based): `ent_coef`, annealed with
    /// `anneal_ent` by the same fraction as the learning rate.
    pub fn ent_coef_at(&self, update: usize) -> f32 {
        if self.anneal_ent {
            self.ent_coef * (1.0 - (update - 1) as f32 / self.num_updates() as f32)
        } else {
            self.ent_coef
        }
    }
    /// The distillation loss's weight at update `update` (1-based); 0 without a teacher.
    pub fn distill_coef_at(&self, update: usize) -> f32 {
        let Some(d) = &self.distill else { return 0.0 };
        if d.anneal_fraction == 0.0 {
            return d.coef;
        }
        let done = (update - 1) as f32 / self.num_updates() as f32;
        d.coef * (1.0 - done / d.anneal_fraction).max(0.0)
    }
    /// Whether the rollout reads the env's state beside the pixels every step (the
    /// privileged head's targets, the teacher's inputs).
    pub fn reads_state(&self) -> bool {
        self.aux_state_coef > 0.0 || self.distill.is_some()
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
            ("aux_state_coef", self.aux_state_coef),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, format!("{v}; expected a finite value >= 0"));
            }
        }
        if self.random_shift > MAX_SHIFT {
            let most = MAX_SHIFT;
            return bad("random_shift", format!("{}; expected pixels in 0..={most}", self.random_shift));
        }
        crate::learn::config::require_widths("ppo", &self.hidden)?;
        if let Some(d) = &self.distill {
            if d.teacher.trim().is_empty() {
                return bad("distill.teacher", "empty; expected a run directory or a run config (*.toml)".into());
            }
            if !(d.coef.is_finite() && d.coef >= 0.0) {
                return bad("distill.coef", format!("{}; expected a finite value >= 0 (0: off)", d.coef));
            }
            if !(0.0..=1.0).contains(&d.anneal_fraction) {
                return bad(
                    "distill.anneal_fraction",
                    format!("{}; expected a share of the run in [0, 1]", d.anneal_fraction),
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{DistillConfig, PpoConfig};

    /// `anneal_ent` takes the entropy coefficient from its value at the first update down by
    /// the learning rate's fraction; without it the coefficient stays.
    #[test]
    fn the_entropy_coefficient_anneals_like_the_learning_rate() {
        let c = PpoConfig { total_timesteps: 4 * 512, ent_coef: 0.02, anneal_ent: true, ..PpoConfig::default() };
        assert_eq!(c.num_updates(), 4);
        let at: Vec<f32> = (1..=4).map(|u| c.ent_coef_at(u)).collect();
        assert_eq!(at, [0.02, 0.015, 0.01, 0.005]);
        let fixed = PpoConfig { anneal_ent: false, ..c };
        assert!((1..=4).all(|u| fixed.ent_coef_at(u) == 0.02));
    }

    /// The distillation weight falls linearly to 0 over `anneal_fraction` of the updates and
    /// stays there; with 0 it holds; without a teacher it is 0.
    #[test]
    fn the_distillation_weight_anneals_over_its_share_of_the_run() {
        let d = DistillConfig { teacher: "t".into(), coef: 2.0, anneal_fraction: 0.5 };
        let c = PpoConfig { total_timesteps: 8 * 512, distill: Some(d.clone()), ..PpoConfig::default() };
        assert_eq!(c.num_updates(), 8);
        let at: Vec<f32> = (1..=8).map(|u| c.distill_coef_at(u)).collect();
        assert_eq!(at, [2.0, 1.5, 1.0, 0.5, 0.0, 0.0, 0.0, 0.0]);
        let held = PpoConfig { distill: Some(DistillConfig { anneal_fraction: 0.0, ..d }), ..c.clone() };
        assert!((1..=8).all(|u| held.distill_coef_at(u) == 2.0));
        assert!((1..=8).all(|u| PpoConfig { distill: None, ..c.clone() }.distill_coef_at(u) == 0.0));
    }

    /// Each distillation key out of range is refused by name.
    #[test]
    fn bad_distillation_keys_are_refused_by_name() {
        let with = |d: DistillConfig| PpoConfig { distill: Some(d), ..PpoConfig::default() }.validate();
        let ok = DistillConfig { teacher: "runs/t".into(), ..DistillConfig::default() };
        assert!(with(ok.clone()).is_ok());
        for (bad, key) in [
            (DistillConfig { teacher: " ".into(), ..ok.clone() }, "ppo.distill.teacher"),
            (DistillConfig { coef: -1.0, ..ok.clone() }, "ppo.distill.coef"),
            (DistillConfig { coef: f32::NAN, ..ok.clone() }, "ppo.distill.coef"),
            (DistillConfig { anneal_fraction: 1.5, ..ok.clone() }, "ppo.distill.anneal_fraction"),
        ] {
            let e = with(bad).unwrap_err().to_string();
            assert!(e.contains(key), "{e}");
        }
    }
}
