//! What `gpugym train --config` reads: an `[env]` table, one algorithm table (`[ppo]`,
//! `[a2c]`, `[reinforce]`, `[sac]`, `[dqn]`, `[td3]`, `[ddpg]`, `[es]`, `[neat]`) that picks
//! the trainer, and a `[run]` table.

pub mod a2c;
pub mod dqn;
pub mod es;
pub mod neat;
pub mod ppo;
pub mod reinforce;
pub mod sac;
pub mod td3;

use crate::config::EnvConfig;
use crate::error::{Error, Result};
use crate::learn::config::a2c::A2cConfig;
use crate::learn::config::dqn::DqnConfig;
use crate::learn::config::es::EsConfig;
use crate::learn::config::neat::NeatConfig;
use crate::learn::config::ppo::PpoConfig;
use crate::learn::config::reinforce::ReinforceConfig;
use crate::learn::config::sac::SacConfig;
use crate::learn::config::td3::{Td3Config, Variant};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Run-level settings, the same for every algorithm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Seeds the env batch, the network init and the action sampler.
    pub seed: u64,
    /// Episodes of the deterministic evaluation at the end.
    pub eval_episodes: usize,
    /// Write a checkpoint every this many iterations (and at the end).
    pub checkpoint_every: usize,
    /// Env overrides for evaluation (`params.crash_penalty=0`, `preset=source`): train on a
    /// shaped or randomised task, measure on the reference one.
    pub eval_set: Vec<String>,
    /// Overrides (`ppo.num_envs=256`) applied when the simulator runs on a hardware GPU, so
    /// that one config is sized for 2 CPU cores and scales up where a GPU is. The run
    /// directory's `config.toml` holds the values after they were applied.
    pub gpu_set: Vec<String>,
    /// Off-policy learners: write the replay buffer beside each checkpoint (`replay.bin`), so
    /// that `--resume` continues with it (SB3's `save_replay_buffer`, separate there too).
    pub save_replay: bool,
    /// Off-policy learners on a GPU (burn's wgpu backend): keep a pixel replay buffer's frames
    /// on the device too and gather minibatches there (`false`: sample on the host and upload
    /// each minibatch, which takes no device memory for the buffer). The same minibatches
    /// either way.
    pub replay_on_device: bool,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            eval_episodes: 100,
            checkpoint_every: 10,
            eval_set: Vec::new(),
            gpu_set: Vec::new(),
            save_replay: true,
            replay_on_device: true,
        }
    }
}

/// The algorithm a config trains with: its table's name and its hyperparameters. Adding an
/// algorithm adds a variant here, its name to [`ALGORITHMS`] (and its arm in `from_table`),
/// and its trainer to `learn::open_trainer`.
#[derive(Clone, Debug, PartialEq)]
pub enum AlgoConfig {
    Ppo(PpoConfig),
    /// A2C and REINFORCE train on PPO's learner (`AlgoConfig::on_policy`).
    A2c(A2cConfig),
    Reinforce(ReinforceConfig),
    Sac(SacConfig),
    Dqn(DqnConfig),
    /// TD3 or DDPG (`variant`: the table's name).
    Td3(Td3Config),
    Es(EsConfig),
    /// Boxed: neat-python's knobs make it five times the size of the others.
    Neat(Box<NeatConfig>),
}

/// Every algorithm table a config may hold (exactly one of them).
pub const ALGORITHMS: &[&str] = &["ppo", "a2c", "reinforce", "sac", "dqn", "td3", "ddpg", "es", "neat"];

impl AlgoConfig {
    /// The table's name.
    pub fn name(&self) -> &'static str {
        match self {
            AlgoConfig::Ppo(_) => "ppo",
            AlgoConfig::A2c(_) => "a2c",
            AlgoConfig::Reinforce(_) => "reinforce",
            AlgoConfig::Sac(_) => "sac",
            AlgoConfig::Dqn(_) => "dqn",
            AlgoConfig::Td3(c) => c.variant.table(),
            AlgoConfig::Es(_) => "es",
            AlgoConfig::Neat(_) => "neat",
        }
    }

    fn from_table(name: &str, value: toml::Value) -> Result<Self> {
        let err = |e: toml::de::Error| Error::Config(format!("[{name}]: {}", e.message()));
        let cfg = match name {
            "ppo" => AlgoConfig::Ppo(value.try_into().map_err(err)?),
            "a2c" => AlgoConfig::A2c(value.try_into().map_err(err)?),
            "reinforce" => AlgoConfig::Reinforce(value.try_into().map_err(err)?),
            "sac" => AlgoConfig::Sac(value.try_into().map_err(err)?),
            "dqn" => AlgoConfig::Dqn(value.try_into().map_err(err)?),
            "td3" => AlgoConfig::Td3(Td3Config::from_table(Variant::Td3, value)?),
            "ddpg" => AlgoConfig::Td3(Td3Config::from_table(Variant::Ddpg, value)?),
            "es" => AlgoConfig::Es(value.try_into().map_err(err)?),
            "neat" => AlgoConfig::Neat(Box::new(value.try_into().map_err(err)?)),
            other => return Err(Error::Config(format!("[{other}]: this build has no trainer for it"))),
        };
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<()> {
        match self {
            AlgoConfig::Ppo(c) => c.validate(),
            AlgoConfig::A2c(c) => c.validate(),
            AlgoConfig::Reinforce(c) => c.validate(),
            AlgoConfig::Sac(c) => c.validate(),
            AlgoConfig::Dqn(c) => c.validate(),
            AlgoConfig::Td3(c) => c.validate(),
            AlgoConfig::Es(c) => c.validate(),
            AlgoConfig::Neat(c) => c.validate(),
        }
    }

    /// Env instances the trainer steps at once.
    pub fn num_envs(&self) -> usize {
        match self {
            AlgoConfig::Ppo(c) => c.num_envs,
            AlgoConfig::A2c(c) => c.num_envs,
            AlgoConfig::Reinforce(c) => c.num_envs,
            AlgoConfig::Sac(c) => c.num_envs,
            AlgoConfig::Dqn(c) => c.num_envs,
            AlgoConfig::Td3(c) => c.num_envs,
            AlgoConfig::Es(c) => c.num_envs(),
            AlgoConfig::Neat(c) => c.num_envs(),
        }
    }

    /// The training budget in env decisions (all instances together), as the progress bar
    /// and `charts/SPS` count them.
    pub fn total_steps(&self) -> u64 {
        match self {
            AlgoConfig::Ppo(_) | AlgoConfig::A2c(_) | AlgoConfig::Reinforce(_) => {
                let c = self.on_policy().expect("an on-policy table");
                c.num_updates() as u64 * c.batch_size() as u64
            }
            AlgoConfig::Sac(c) => c.total_steps(),
            AlgoConfig::Dqn(c) => c.total_steps(),
            AlgoConfig::Td3(c) => c.total_steps(),
            // One decision per instance per generation at the least; the trainer knows the
            // episode length (`Trainer::total_steps`).
            AlgoConfig::Es(c) => c.generations as u64 * c.num_envs() as u64,
            AlgoConfig::Neat(c) => c.generations as u64 * c.num_envs() as u64,
        }
    }

    /// The generation budget of a neuroevolution method (ES, NEAT), whose budget in decisions
    /// depends on how long the episodes last.
    pub fn generations(&self) -> Option<usize> {
        match self {
            AlgoConfig::Es(c) => Some(c.generations),
            AlgoConfig::Neat(c) => Some(c.generations),
            _ => None,
        }
    }

    /// PPO's settings, if this is PPO.
    pub fn ppo(&self) -> Option<&PpoConfig> {
        match self {
            AlgoConfig::Ppo(c) => Some(c),
            _ => None,
        }
    }

    /// The settings of PPO's learner for PPO, A2C or REINFORCE (`algo` says which).
    pub fn on_policy(&self) -> Option<PpoConfig> {
        match self {
            AlgoConfig::Ppo(c) => Some(c.clone()),
            AlgoConfig::A2c(c) => Some(c.to_ppo()),
            AlgoConfig::Reinforce(c) => Some(c.to_ppo()),
            _ => None,
        }
    }
}

/// What `gpugym train --config` reads.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    pub env: EnvConfig,
    pub algo: AlgoConfig,
    pub run: RunConfig,
}

impl TrainConfig {
    /// Parse TOML, apply `key=value` overrides by dotted path (`ppo.learning_rate=1e-3`,
    /// `env.params.gravity=9.81`, `run.seed=3`), and check every key.
    pub fn from_toml(text: &str, sets: &[String]) -> Result<Self> {
        let mut table: toml::Table = toml::from_str(text).map_err(|e| Error::Config(e.message().to_string()))?;
        for s in sets {
            let (key, raw) = s.split_once('=').ok_or_else(|| Error::invalid(s, "expected key=value"))?;
            let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {}", raw.trim()))
                .ok()
                .and_then(|mut t| t.remove("v"))
                .unwrap_or_else(|| toml::Value::String(raw.trim().to_string()));
            let parts: Vec<&str> = key.trim().split('.').collect();
            let mut at = &mut table;
            for p in &parts[..parts.len() - 1] {
                at = at
                    .entry(p.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                    .as_table_mut()
                    .ok_or_else(|| Error::invalid(key, format!("`{p}` is not a table")))?;
            }
            at.insert(parts[parts.len() - 1].to_string(), value);
        }
        let expected = || ["env", "run"].iter().chain(ALGORITHMS).copied().collect::<Vec<_>>().join(", ");
        if let Some(k) =
            table.keys().find(|k| !["env", "run"].contains(&k.as_str()) && !ALGORITHMS.contains(&k.as_str()))
        {
            return Err(Error::UnknownKey { key: k.clone(), expected: expected() });
        }
        let algos: Vec<&str> = ALGORITHMS.iter().copied().filter(|a| table.contains_key(*a)).collect();
        let name = match algos[..] {
            [one] => one,
            [] => {
                return Err(Error::Config(format!(
                    "no algorithm table; expected one of: {}",
                    ALGORITHMS.iter().map(|a| format!("[{a}]")).collect::<Vec<_>>().join(", ")
                )));
            }
            _ => return Err(Error::Config(format!("{} algorithm tables; expected one", algos.join(" and ")))),
        };
        let algo =
            AlgoConfig::from_table(name, table.remove(name).unwrap_or_else(|| toml::Value::Table(toml::Table::new())))?;
        let env: EnvConfig = table
            .remove("env")
            .ok_or_else(|| Error::Config("no [env] table".into()))?
            .try_into()
            .map_err(|e: toml::de::Error| Error::Config(format!("[env]: {}", e.message())))?;
        let run: RunConfig = match table.remove("run") {
            Some(v) => v.try_into().map_err(|e: toml::de::Error| Error::Config(format!("[run]: {}", e.message())))?,
            None => RunConfig::default(),
        };
        crate::envs::info(&env.env)?;
        if run.eval_episodes == 0 {
            return Err(Error::invalid("run.eval_episodes", "0; expected >= 1"));
        }
        Ok(Self { env, algo, run })
    }

    /// Apply `run.gpu_set` (and empty it, so that a resumed run does not apply it twice).
    pub fn apply_gpu_set(&mut self) -> Result<()> {
        if self.run.gpu_set.is_empty() {
            return Ok(());
        }
        let sets = std::mem::take(&mut self.run.gpu_set);
        *self = Self::from_toml(&self.to_toml()?, &sets).map_err(|e| Error::Config(format!("run.gpu_set: {e}")))?;
        Ok(())
    }

    pub fn load(path: &Path, sets: &[String]) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let mut cfg = Self::from_toml(&text, sets).map_err(|e| match e {
            Error::Config(m) => Error::Config(format!("{}: {m}", path.display())),
            other => other,
        })?;
        // A relative teacher path written in the file is read from the file's directory (so
        // the config works from any working directory); one given with `--set` from the
        // working directory, as other command-line paths.
        let from_set = sets.iter().any(|s| s.split_once('=').is_some_and(|(k, _)| k.trim() == "ppo.distill.teacher"));
        if let (AlgoConfig::Ppo(p), false) = (&mut cfg.algo, from_set)
            && let Some(d) = p.distill.as_mut()
            && Path::new(&d.teacher).is_relative()
        {
            let dir = path.parent().unwrap_or(Path::new(""));
            let joined = std::path::absolute(dir.join(&d.teacher)).map_err(|e| Error::io(path, e))?;
            d.teacher = joined.display().to_string();
        }
        Ok(cfg)
    }

    /// The resolved config as TOML: `[env]`, the algorithm's table, `[run]`, each in its
    /// struct's field order.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(|e| Error::Config(format!("the resolved config as TOML: {e}")))
    }
}

/// `[env]`, then the algorithm's table under its name, then `[run]`.
impl Serialize for TrainConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut t = s.serialize_struct("TrainConfig", 3)?;
        t.serialize_field("env", &self.env)?;
        match &self.algo {
            AlgoConfig::Ppo(c) => t.serialize_field("ppo", c)?,
            AlgoConfig::A2c(c) => t.serialize_field("a2c", c)?,
            AlgoConfig::Reinforce(c) => t.serialize_field("reinforce", c)?,
            AlgoConfig::Sac(c) => t.serialize_field("sac", c)?,
            AlgoConfig::Dqn(c) => t.serialize_field("dqn", c)?,
            AlgoConfig::Td3(c) => {
                t.serialize_field(c.variant.table(), &c.to_table().map_err(serde::ser::Error::custom)?)?
            }
            AlgoConfig::Es(c) => t.serialize_field("es", c)?,
            AlgoConfig::Neat(c) => t.serialize_field("neat", c)?,
        }
        t.serialize_field("run", &self.run)?;
        t.end()
    }
}

/// What every off-policy table has, checked alike (errors name `<table>.<field>`).
pub struct CommonSizes {
    pub total_timesteps: u64,
    pub num_envs: usize,
    pub batch_size: usize,
    pub buffer_size: usize,
    pub gamma: f32,
    pub tau: f32,
    pub learning_starts: u64,
    /// Batch steps between training phases (DQN's `train_frequency`).
    pub train_freq: usize,
    pub gradient_steps: usize,
}

/// `sizes()` and `total_steps()` for an off-policy table with [`CommonSizes`]'s fields (the
/// second argument: the field of `train_freq`).
macro_rules! off_policy_sizes {
    ($table:ty, $train_freq:ident) => {
        impl $table {
            pub fn sizes(&self) -> crate::learn::config::CommonSizes {
                crate::learn::config::CommonSizes {
                    total_timesteps: self.total_timesteps,
                    num_envs: self.num_envs,
                    batch_size: self.batch_size,
                    buffer_size: self.buffer_size,
                    gamma: self.gamma,
                    tau: self.tau,
                    learning_starts: self.learning_starts,
                    train_freq: self.$train_freq,
                    gradient_steps: self.gradient_steps,
                }
            }

            /// The budget in decisions: whole batch steps.
            pub fn total_steps(&self) -> u64 {
                self.sizes().total_steps()
            }
        }
    };
}
pub(crate) use off_policy_sizes;

/// An error naming `<table>.<field>` for the first of `fields` that is 0.
pub fn require_nonzero(table: &str, fields: &[(&str, u64)]) -> Result<()> {
    match fields.iter().find(|(_, v)| *v == 0) {
        Some((f, _)) => Err(Error::invalid(format!("{table}.{f}"), "0; expected >= 1")),
        None => Ok(()),
    }
}

/// An error naming `<table>.hidden` unless it holds one or more widths >= 1.
pub fn require_widths(table: &str, hidden: &[usize]) -> Result<()> {
    if hidden.is_empty() || hidden.contains(&0) {
        return Err(Error::invalid(format!("{table}.hidden"), format!("{hidden:?}; expected one or more widths >= 1")));
    }
    Ok(())
}

impl CommonSizes {
    pub fn total_steps(&self) -> u64 {
        self.total_timesteps / self.num_envs.max(1) as u64 * self.num_envs as u64
    }

    pub fn validate(&self, table: &str) -> Result<()> {
        let bad = |f: &str, m: String| Err(Error::invalid(format!("{table}.{f}"), m));
        require_nonzero(table, &[("num_envs", self.num_envs as u64), ("batch_size", self.batch_size as u64)])?;
        if self.total_timesteps < self.num_envs as u64 {
            return bad(
                "total_timesteps",
                format!("{}; expected at least num_envs = {}", self.total_timesteps, self.num_envs),
            );
        }
        if self.buffer_size < self.batch_size.max(self.num_envs) {
            return bad(
                "buffer_size",
                format!(
                    "{}; expected at least batch_size ({}) and num_envs ({})",
                    self.buffer_size, self.batch_size, self.num_envs
                ),
            );
        }
        for (f, v) in [("gamma", self.gamma), ("tau", self.tau)] {
            if !(v > 0.0 && v <= 1.0) {
                return bad(f, format!("{v}; expected a value in (0, 1]"));
            }
        }
        Ok(())
    }
}
