use crate::config::EnvConfig;
use crate::envs::{ActionSpace, ObsMode};
use crate::error::{Error, Result};
use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};

/// Where the batch is stepped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// The GPU if an adapter exists, else the CPU.
    #[default]
    Auto,
    Cpu,
    Gpu,
}

/// Batch-level settings (the env's own constants are in its params).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BatchConfig {
    pub num_envs: usize,
    /// Instance `i`'s episodes are keyed by `(seed, i, episode)`.
    pub seed: u32,
    pub obs: ObsMode,
}

/// Per-instance bookkeeping of the batch layer, the same for every env.
/// GPU mirror: `shaders/sim/batch.wgsl` `Meta`, 16 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Meta {
    /// Episodes finished so far by this instance (keys its RNG).
    pub episode: u32,
    /// Steps taken in the current episode.
    pub t: u32,
    /// Return of the current episode so far.
    pub ep_return: f32,
    /// Packed frame-ring position ([`crate::render::StackView`]).
    pub stack: u32,
}
const _: () = assert!(std::mem::size_of::<Meta>() == 16);

/// One finished episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EpisodeStat {
    pub env_index: usize,
    pub ret: f32,
    pub length: u32,
    /// The env's own metric (moon hits, landings); 0 where it has none.
    pub metric: f32,
    pub terminated: bool,
    pub truncated: bool,
}

/// A batch of N instances of one env. Implemented by the CPU reference and the GPU backend.
///
/// After `reset` or `step`, the getters return the outputs of that call.
pub trait VecEnv: Send {
    fn env_name(&self) -> &str;
    fn num_envs(&self) -> usize;
    fn obs_mode(&self) -> ObsMode;
    /// Floats per instance in state mode.
    fn obs_dim(&self) -> usize;
    fn obs_bounds(&self) -> (Vec<f32>, Vec<f32>);
    fn action_space(&self) -> &ActionSpace;
    fn max_episode_steps(&self) -> u32;
    /// Name of the env's per-episode metric, if any.
    fn metric_name(&self) -> Option<&'static str>;
    /// Which backend actually runs, and on what (`cpu (2 threads)`, the adapter name).
    fn describe(&self) -> String;

    /// Start every instance's first episode (episode counters back to 0).
    fn reset(&mut self) -> Result<()>;
    /// Step every instance. `actions` is `[N, action_dim]`; discrete actions are integral
    /// floats.
    fn step(&mut self, actions: &[f32]) -> Result<()>;
    /// `step` with integer actions, for discrete spaces.
    fn step_discrete(&mut self, actions: &[u32]) -> Result<()> {
        if !self.action_space().is_discrete() {
            return Err(Error::Shape {
                what: "actions".into(),
                expected: format!("continuous actions for {}", self.action_space().describe()),
                got: "discrete actions".into(),
            });
        }
        let a: Vec<f32> = actions.iter().map(|&a| a as f32).collect();
        self.step(&a)
    }

    /// State observations `[N, obs_dim]` (state mode only; empty in pixel mode).
    fn obs(&self) -> &[f32];
    /// Copy the pixel observations `[N, 4, 64, 64]` into `out` (pixel mode only).
    fn pixels_into(&self, out: &mut [u8]) -> Result<()>;
    fn rewards(&self) -> &[f32];
    fn terminated(&self) -> &[u8];
    fn truncated(&self) -> &[u8];
    /// State observation that instance `i` ended its episode with (valid where it was done
    /// in the last step; state mode only).
    fn final_obs(&self, i: usize) -> &[f32];
    /// The final `[4, 64, 64]` stack of instance `i` (valid where it was done in the last
    /// step; pixel mode only).
    fn final_pixels_into(&self, i: usize, out: &mut [u8]) -> Result<()>;
    /// Episodes that finished in the last step.
    fn episodes(&self) -> Vec<EpisodeStat>;
    /// Wait until all submitted work has finished (a no-op on the CPU).
    fn sync(&mut self) -> Result<()> {
        Ok(())
    }
}

/// Build the CPU reference batch for a config.
pub fn make_cpu(cfg: &EnvConfig, num_envs: usize, seed: u32) -> Result<Box<dyn VecEnv>> {
    let batch = BatchConfig { num_envs, seed, obs: cfg.obs_mode() };
    crate::with_env!(cfg.env.as_str(), E => {
        let params = cfg.params::<E>()?;
        Box::new(crate::sim::CpuVecEnv::<E>::new(&cfg.env, params, batch)?) as Box<dyn VecEnv>
    })
}
