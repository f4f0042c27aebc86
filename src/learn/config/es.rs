//! Evolution strategies' settings: the `[es]` table. OpenES's names follow Salimans et al.
//! (2017) and evosax's `OpenES`; the covariance-adapting method is separable CMA-ES (Ros and
//! Hansen 2008: CMA-ES with a diagonal covariance, linear in the parameter count).

use crate::error::{Error, Result};
pub use crate::learn::population::Fitness;
use serde::{Deserialize, Serialize};

/// Which strategy moves the search distribution.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    /// Isotropic Gaussian around a mean; antithetic pairs, centred-rank fitness shaping, Adam
    /// on the estimated gradient with weight decay.
    #[default]
    #[serde(rename = "openes")]
    OpenEs,
    /// Separable CMA-ES: mean, step size and a diagonal covariance adapted from the ranked
    /// population (weighted recombination, cumulative step-size adaptation).
    #[serde(rename = "sep_cmaes")]
    SepCmaEs,
}

/// `[es]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EsConfig {
    pub strategy: Strategy,
    /// Generations to run (one batch run of the whole population each).
    pub generations: usize,
    /// Members per generation (even for OpenES's antithetic pairs).
    pub population: usize,
    /// Episodes each member plays per generation, as that many instances of the batch
    /// (instance `i` plays member `i / episodes_per_member`); fitness is their mean.
    pub episodes_per_member: usize,
    pub fitness: Fitness,
    /// Hidden widths of the policy MLP (tanh); the output is the action logits (discrete:
    /// argmax) or tanh-squashed and scaled to the box.
    pub hidden: Vec<usize>,
    /// Initial (OpenES: fixed unless decayed) standard deviation of the search distribution.
    pub sigma_init: f64,
    /// OpenES: sigma is multiplied by this every generation, down to `sigma_limit`.
    pub sigma_decay: f64,
    pub sigma_limit: f64,
    /// OpenES: Adam's learning rate on the ES gradient.
    pub learning_rate: f64,
    /// OpenES: L2 weight decay added to the gradient (Salimans et al.: 0.005).
    pub weight_decay: f64,
    /// OpenES: mirrored samples (theta + eps, theta - eps).
    pub antithetic: bool,
}

impl Default for EsConfig {
    fn default() -> Self {
        Self {
            strategy: Strategy::OpenEs,
            generations: 100,
            population: 256,
            episodes_per_member: 1,
            fitness: Fitness::Return,
            hidden: vec![32, 32],
            sigma_init: 0.05,
            sigma_decay: 1.0,
            sigma_limit: 0.01,
            learning_rate: 0.01,
            weight_decay: 0.005,
            antithetic: true,
        }
    }
}

impl EsConfig {
    /// Instances of the batch: the population times its episodes.
    pub fn num_envs(&self) -> usize {
        self.population * self.episodes_per_member
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |f: &str, m: String| Err(Error::invalid(format!("es.{f}"), m));
        if self.generations == 0 {
            return bad("generations", "0; expected >= 1".into());
        }
        if self.population < 4 {
            return bad("population", format!("{}; expected >= 4", self.population));
        }
        if self.strategy == Strategy::OpenEs && self.antithetic && !self.population.is_multiple_of(2) {
            return bad("population", format!("{}; antithetic OpenES needs an even population", self.population));
        }
        if !(1..=1024).contains(&self.episodes_per_member) {
            return bad("episodes_per_member", format!("{}; expected 1 to 1024", self.episodes_per_member));
        }
        if self.population.checked_mul(self.episodes_per_member).is_none_or(|n| n > 1 << 24) {
            return bad("population", "times episodes_per_member: expected at most 16777216 instances".into());
        }
        if self.hidden.iter().any(|&h| h == 0 || h > 4096) || self.hidden.len() > 8 {
            return bad("hidden", format!("{:?}; expected up to 8 widths, each 1 to 4096", self.hidden));
        }
        for (f, v) in
            [("sigma_init", self.sigma_init), ("sigma_limit", self.sigma_limit), ("learning_rate", self.learning_rate)]
        {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, format!("{v}; expected a finite value > 0"));
            }
        }
        if !(self.sigma_decay.is_finite() && self.sigma_decay > 0.0 && self.sigma_decay <= 1.0) {
            return bad("sigma_decay", format!("{}; expected in (0, 1]", self.sigma_decay));
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return bad("weight_decay", format!("{}; expected a finite value >= 0", self.weight_decay));
        }
        Ok(())
    }
}
