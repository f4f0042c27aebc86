use crate::config::EnvConfig;
use crate::envs::{ActionSpace, Env, ObsMode};
use crate::error::{Error, Result};
use crate::sim::gpu::GpuContext;
use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Where the batch is stepped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// A hardware GPU if one exists, else the CPU (software adapters such as lavapipe are
    /// passed over: they are slower than the CPU reference).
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
    /// Physics steps per `step` call with the same action (EnvPool's `frame_skip`,
    /// Gymnasium's `MaxAndSkip` without the max): rewards are summed, the episode stops at
    /// the first end, observations and frames are those after the last physics step.
    /// Episode lengths and the step limit count physics steps. 1 = plain steps.
    pub action_repeat: u32,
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

/// A GPU pixel batch's frame ring and bookkeeping buffers (`[N, 5, 64, 64]` u8 frames as
/// words, `[N]` [`Meta`] holding each ring position), current after every `step`.
pub struct DeviceFrames<'a> {
    pub ctx: &'a Arc<GpuContext>,
    pub ring: &'a wgpu::Buffer,
    pub meta: &'a wgpu::Buffer,
    pub num_envs: usize,
}

/// What a batch is, whatever runs it.
#[derive(Clone, Debug)]
pub struct BatchSpec {
    pub env_name: String,
    pub batch: BatchConfig,
    pub space: ActionSpace,
    /// Floats per instance in state mode.
    pub obs_dim: usize,
    pub obs_bounds: (Vec<f32>, Vec<f32>),
    pub max_steps: u32,
    /// Name of the env's per-episode metric, if any.
    pub metric_name: Option<&'static str>,
}

impl BatchSpec {
    pub fn of<E: Env>(name: &str, p: &E::Params, batch: BatchConfig) -> Result<Self> {
        if batch.num_envs == 0 {
            return Err(Error::invalid("num_envs", "0; expected >= 1"));
        }
        if !(1..=64).contains(&batch.action_repeat) {
            return Err(Error::invalid("action_repeat", format!("{}; expected 1 to 64", batch.action_repeat)));
        }
        Ok(Self {
            env_name: name.to_string(),
            batch,
            space: E::action_space(p),
            obs_dim: E::obs_dim(p),
            obs_bounds: E::obs_bounds(p),
            max_steps: E::max_episode_steps(p),
            metric_name: E::metric_name(),
        })
    }
}

/// The host-side outputs of the last `reset` / `step`, the same for both backends (the GPU
/// fills them by readback).
#[derive(Clone, Debug, Default)]
pub struct StepOutputs {
    /// `[N, obs_dim]` state observations (empty in pixel mode).
    pub obs: Vec<f32>,
    pub rewards: Vec<f32>,
    pub terminated: Vec<u8>,
    pub truncated: Vec<u8>,
    /// `[N, obs_dim]`, valid where an instance finished in the last step (state mode).
    pub final_obs: Vec<f32>,
    /// Bookkeeping an instance finished its episode with (return, length).
    pub final_meta: Vec<Meta>,
    /// The env metric an instance finished its episode with.
    pub final_metric: Vec<f32>,
    obs_dim: usize,
}

impl StepOutputs {
    /// Buffers for `n` instances; `obs_dim` 0 in pixel mode.
    pub fn new(n: usize, obs_dim: usize) -> Self {
        Self {
            obs: vec![0.0; n * obs_dim],
            rewards: vec![0.0; n],
            terminated: vec![0; n],
            truncated: vec![0; n],
            final_obs: vec![0.0; n * obs_dim],
            final_meta: vec![Meta::default(); n],
            final_metric: vec![0.0; n],
            obs_dim,
        }
    }

    pub fn done(&self, i: usize) -> bool {
        self.terminated[i] != 0 || self.truncated[i] != 0
    }

    pub fn final_obs(&self, i: usize) -> &[f32] {
        &self.final_obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }

    /// Episodes that finished in the last step.
    pub fn episodes(&self) -> Vec<EpisodeStat> {
        (0..self.rewards.len())
            .filter(|&i| self.done(i))
            .map(|i| EpisodeStat {
                env_index: i,
                ret: self.final_meta[i].ep_return,
                length: self.final_meta[i].t,
                metric: self.final_metric[i],
                terminated: self.terminated[i] != 0,
                truncated: self.truncated[i] != 0,
            })
            .collect()
    }
}

/// A batch of N instances of one env. Implemented by the CPU reference and the GPU backend.
///
/// After `reset` or `step`, the getters return the outputs of that call.
pub trait VecEnv: Send {
    fn spec(&self) -> &BatchSpec;
    /// The last call's outputs; the getters below read them.
    fn outputs(&self) -> &StepOutputs;
    fn env_name(&self) -> &str {
        &self.spec().env_name
    }
    fn num_envs(&self) -> usize {
        self.spec().batch.num_envs
    }
    fn obs_mode(&self) -> ObsMode {
        self.spec().batch.obs
    }
    /// Floats per instance in state mode.
    fn obs_dim(&self) -> usize {
        self.spec().obs_dim
    }
    fn obs_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        self.spec().obs_bounds.clone()
    }
    fn action_space(&self) -> &ActionSpace {
        &self.spec().space
    }
    fn max_episode_steps(&self) -> u32 {
        self.spec().max_steps
    }
    /// Name of the env's per-episode metric, if any.
    fn metric_name(&self) -> Option<&'static str> {
        self.spec().metric_name
    }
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
    fn obs(&self) -> &[f32] {
        &self.outputs().obs
    }
    /// Copy the pixel observations `[N, 4, 64, 64]` into `out` (pixel mode only).
    fn pixels_into(&self, out: &mut [u8]) -> Result<()>;
    fn rewards(&self) -> &[f32] {
        &self.outputs().rewards
    }
    fn terminated(&self) -> &[u8] {
        &self.outputs().terminated
    }
    fn truncated(&self) -> &[u8] {
        &self.outputs().truncated
    }
    /// State observation that instance `i` ended its episode with (valid where it was done
    /// in the last step; state mode only).
    fn final_obs(&self, i: usize) -> &[f32] {
        self.outputs().final_obs(i)
    }
    /// The final `[4, 64, 64]` stack of instance `i` (valid where it was done in the last
    /// step; pixel mode only).
    fn final_pixels_into(&self, i: usize, out: &mut [u8]) -> Result<()>;
    /// Episodes that finished in the last step.
    fn episodes(&self) -> Vec<EpisodeStat> {
        self.outputs().episodes()
    }
    /// Step `steps` times with uniformly random actions drawn on the device, in one
    /// submission, without readback. Returns false where the backend has no device actions.
    fn step_device_random(&mut self, _steps: usize) -> Result<bool> {
        Ok(false)
    }
    /// Whether `step` copies its outputs back to the host (GPU; the CPU always has them).
    fn set_readback(&mut self, _on: bool) {}
    /// Where a GPU pixel batch keeps its frames, for on-device copies into a learner's
    /// tensors (`learn::device`); `None` on the CPU and in state mode.
    fn device_frames(&self) -> Option<DeviceFrames<'_>> {
        None
    }
    /// The GPU context a batch runs on (`None` on the CPU).
    fn gpu_context(&self) -> Option<&Arc<GpuContext>> {
        None
    }
    /// Step with actions that are already on the device: `[N, action_dim]` f32 at `offset`
    /// bytes into `src`, a buffer of this batch's [`GpuContext`] (a learner's tensor, see
    /// `learn::device::step_with_tensor`); the copy into the batch's action buffer and the
    /// step go in one submission. The actions are not checked (they never reach the host):
    /// the caller guarantees they are in range, as the learner's device samplers do.
    /// Returns false, doing nothing, where the backend has no device buffers.
    fn step_device_actions(&mut self, _src: &wgpu::Buffer, _offset: u64) -> Result<bool> {
        Ok(false)
    }
    /// Keep the outputs of the next `steps` steps on the device (no readback, no wait per
    /// step) until [`VecEnv::end_deferred`] reads them all back at once. Returns false where
    /// the backend has nothing to defer (the CPU).
    fn begin_deferred(&mut self, _steps: usize) -> Result<bool> {
        Ok(false)
    }
    /// The outputs of every step since `begin_deferred`, in order, read back in one
    /// transfer; the getters then return the last step's.
    fn end_deferred(&mut self) -> Result<Vec<StepOutputs>> {
        Err(Error::Gpu("end_deferred without begin_deferred on a device batch".into()))
    }
    /// Wait until all submitted work has finished (a no-op on the CPU).
    fn sync(&mut self) -> Result<()> {
        Ok(())
    }
}

/// Build the CPU reference batch for a config.
pub fn make_cpu(cfg: &EnvConfig, num_envs: usize, seed: u32) -> Result<Box<dyn VecEnv>> {
    let batch = BatchConfig { num_envs, seed, obs: cfg.obs_mode(), action_repeat: cfg.action_repeat() };
    crate::with_env!(cfg.env.as_str(), E => {
        let params = cfg.params::<E>()?;
        Box::new(crate::sim::CpuVecEnv::<E>::new(&cfg.env, params, batch)?) as Box<dyn VecEnv>
    })
}

/// Check a whole batch of actions against `space` before anything is stepped: shape, NaN,
/// range (the detailed message comes from [`ActionSpace::check`]). Shared by both backends.
pub fn check_actions(space: &ActionSpace, n: usize, actions: &[f32]) -> Result<()> {
    let ad = space.dim();
    if actions.len() != n * ad {
        return Err(Error::Shape {
            what: "actions".into(),
            expected: format!("[{n}, {ad}] = {} floats for {}", n * ad, space.describe()),
            got: format!("{} floats", actions.len()),
        });
    }
    // A branch-free pass (it vectorises); the failing instance is looked for only on failure.
    let ok = match space {
        ActionSpace::Discrete(k) => {
            let k = *k as f32;
            actions.iter().fold(true, |ok, &a| ok & (a >= 0.0) & (a < k) & (a as u32 as f32 == a))
        }
        ActionSpace::Box { low, high } => actions.chunks_exact(ad).fold(true, |ok, a| {
            a.iter().zip(low.iter().zip(high)).fold(ok, |ok, (&v, (&l, &h))| ok & (v >= l) & (v <= h))
        }),
    };
    if !ok {
        for (i, a) in actions.chunks_exact(ad).enumerate() {
            space.check(i, a)?;
        }
    }
    Ok(())
}

/// Build a batch on `backend`. `Auto` takes a hardware GPU when one exists, else the CPU;
/// `ctx` reuses an open GPU context. Returns the batch and a line saying what runs it.
pub fn make(
    cfg: &EnvConfig,
    num_envs: usize,
    seed: u32,
    backend: Backend,
    ctx: Option<Arc<GpuContext>>,
) -> Result<(Box<dyn VecEnv>, String)> {
    // Auto passes over software adapters (lavapipe): they are slower than the CPU reference.
    let mut note = String::new();
    let gpu = match (backend, ctx) {
        (Backend::Cpu, _) => None,
        (_, Some(ctx)) => Some(ctx),
        (Backend::Gpu, None) => Some(GpuContext::new()?),
        (Backend::Auto, None) => match GpuContext::new() {
            Ok(ctx) if ctx.is_software() => {
                note =
                    format!(" (the only adapter, {}, is a software rasteriser; --backend gpu uses it)", ctx.describe());
                None
            }
            Ok(ctx) => Some(ctx),
            Err(_) => {
                note = " (no GPU adapter found)".into();
                None
            }
        },
    };
    let Some(ctx) = gpu else {
        let env = make_cpu(cfg, num_envs, seed)?;
        let what = format!("{}{note}", env.describe());
        return Ok((env, what));
    };
    let batch = BatchConfig { num_envs, seed, obs: cfg.obs_mode(), action_repeat: cfg.action_repeat() };
    let env = crate::with_env!(cfg.env.as_str(), E => {
        let params = cfg.params::<E>()?;
        Box::new(crate::sim::gpu::GpuVecEnv::<E>::new(ctx, &cfg.env, params, batch)?) as Box<dyn VecEnv>
    })?;
    let what = env.describe();
    Ok((env, what))
}
