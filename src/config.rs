//! Env configs: TOML files in `configs/envs/` and `--set key=value` overrides.
//!
//! ```toml
//! env = "cartpole"     # registry name
//! obs = "state"        # "state" | "pixels" | "pixels+state" (default: the env's own)
//! preset = "default"   # "default" | "source" where the env has one
//! [params]             # any field of the env's params struct; others keep the preset's value
//! gravity = 9.8
//! ```
//! Unknown keys anywhere are errors that name the key and list what was expected.

use crate::envs::{Env, ObsMode, info};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// A resolved-enough description of which env to build; params are checked when the env is
/// built (they need its type).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    pub env: String,
    #[serde(default)]
    pub obs: Option<ObsMode>,
    #[serde(default)]
    pub preset: Option<String>,
    /// Physics steps per agent step (see `BatchConfig::action_repeat`); default 1.
    #[serde(default)]
    pub action_repeat: Option<u32>,
    #[serde(default)]
    pub params: toml::Table,
}

impl EnvConfig {
    /// The default config of a registered env.
    pub fn new(env: &str) -> Result<Self> {
        info(env)?;
        Ok(Self { env: env.to_string(), obs: None, preset: None, action_repeat: None, params: toml::Table::new() })
    }

    pub fn from_toml(text: &str) -> Result<Self> {
        let cfg: EnvConfig = toml::from_str(text).map_err(|e| Error::Config(e.message().to_string()))?;
        info(&cfg.env)?;
        Ok(cfg)
    }

    pub fn load(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_toml(&text).map_err(|e| match e {
            Error::Config(m) => Error::Config(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// The observation mode: the config's, else the env's default.
    pub fn obs_mode(&self) -> ObsMode {
        self.obs.unwrap_or_else(|| info(&self.env).map(|i| i.default_obs).unwrap_or_default())
    }

    /// Physics steps per agent step: the config's, else 1.
    pub fn action_repeat(&self) -> u32 {
        self.action_repeat.unwrap_or(1)
    }

    /// Apply `key=value` (value in TOML syntax; bare words are strings). `obs`, `preset`,
    /// `action_repeat` or `params.<field>` / `<field>`.
    pub fn set(&mut self, assignment: &str) -> Result<()> {
        let (key, raw) = assignment.split_once('=').ok_or_else(|| Error::invalid(assignment, "expected key=value"))?;
        let (key, raw) = (key.trim(), raw.trim());
        let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(raw.to_string()));
        match key {
            "obs" => {
                self.obs = Some(
                    value
                        .try_into()
                        .map_err(|_| Error::invalid("obs", format!("`{raw}`; expected \"state\" or \"pixels\"")))?,
                )
            }
            "preset" => self.preset = Some(raw.trim_matches('"').to_string()),
            "action_repeat" => {
                self.action_repeat = Some(
                    value
                        .as_integer()
                        .and_then(|v| u32::try_from(v).ok())
                        .ok_or_else(|| Error::invalid("action_repeat", format!("`{raw}`; expected an integer >= 1")))?,
                )
            }
            "env" => {
                return Err(Error::invalid("env", "cannot be changed with --set; use --env or the config file"));
            }
            _ => {
                let field = key.strip_prefix("params.").unwrap_or(key);
                self.params.insert(field.to_string(), value);
            }
        }
        Ok(())
    }

    /// Resolve the params of env type `E`: the preset, overlaid with `[params]`, validated.
    pub fn params<E: Env>(&self) -> Result<E::Params> {
        let preset = self.preset.as_deref().unwrap_or("default");
        let base_params = E::preset(preset).ok_or_else(|| {
            Error::invalid(
                "preset",
                format!("`{preset}` for env {}; expected \"default\" or \"source\" (where the env has one)", self.env),
            )
        })?;
        let mut base = toml::Table::try_from(&base_params).map_err(|e| Error::Config(e.to_string()))?;
        for (k, v) in &self.params {
            if !base.contains_key(k) {
                let mut expected: Vec<&str> = base.keys().map(String::as_str).collect();
                expected.sort_unstable();
                return Err(Error::UnknownKey {
                    key: format!("params.{k}"),
                    expected: format!("(for env {}) {}", self.env, expected.join(", ")),
                });
            }
            base.insert(k.clone(), v.clone());
        }
        let p: E::Params = base
            .try_into()
            .map_err(|e: toml::de::Error| Error::Config(format!("[params] of env {}: {}", self.env, e.message())))?;
        E::validate(&p).map_err(|e| match e {
            Error::InvalidValue { field, message } => Error::InvalidValue { field: format!("params.{field}"), message },
            other => other,
        })?;
        Ok(p)
    }
}
