use crate::envs::{ActionSpace, Env, ObsMode};
use crate::error::{Error, Result};
use crate::sim::device::DeviceBatch;
use crate::sim::outputs::{EpisodeStat, Meta, StepOutputs};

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
    /// Names of the scalars `pixels+state` gives beside the frames (empty in the other modes).
    pub scalar_names: Vec<&'static str>,
    /// Their lower and upper bounds.
    pub scalar_bounds: (Vec<f32>, Vec<f32>),
}

impl BatchSpec {
    pub fn of<E: Env>(name: &str, p: &E::Params, batch: BatchConfig) -> Result<Self> {
        if batch.num_envs == 0 {
            return Err(Error::invalid("num_envs", "0; expected >= 1"));
        }
        if !(1..=64).contains(&batch.action_repeat) {
            return Err(Error::invalid("action_repeat", format!("{}; expected 1 to 64", batch.action_repeat)));
        }
        // What every backend keeps on the host per instance (the GPU keeps these as
        // mirrors): state and final state, bookkeeping, observations, outputs; the CPU's
        // frame ring besides (checked by the CPU batch).
        let scalar_names = E::scalar_names(p);
        if batch.obs == ObsMode::Hybrid && scalar_names.is_empty() {
            let with: Vec<&str> = crate::envs::REGISTRY
                .iter()
                .filter(|i| {
                    crate::with_env!(i.name, E2 => !E2::scalar_names(&Default::default()).is_empty()).unwrap_or(false)
                })
                .map(|i| i.name)
                .collect();
            return Err(Error::invalid(
                "obs",
                format!(
                    "\"pixels+state\": {name} exposes no scalars beside its frames (envs that do: {})",
                    with.join(", ")
                ),
            ));
        }
        let obs = if batch.obs.pixels() { scalar_names.len() } else { E::obs_dim(p) };
        let per = 2 * std::mem::size_of::<E::State>() + 2 * std::mem::size_of::<Meta>() + 8 * obs + 14;
        crate::memory::check_host_bytes(
            "num_envs",
            &format!("a batch of {} {name} instances", batch.num_envs),
            per as u128 * batch.num_envs as u128,
        )?;
        Ok(Self {
            env_name: name.to_string(),
            batch,
            space: E::action_space(p),
            obs_dim: E::obs_dim(p),
            obs_bounds: E::obs_bounds(p),
            max_steps: E::max_episode_steps(p),
            metric_name: E::metric_name(),
            scalar_names: if batch.obs == ObsMode::Hybrid { scalar_names.to_vec() } else { Vec::new() },
            scalar_bounds: if batch.obs == ObsMode::Hybrid { E::scalar_bounds(p) } else { Default::default() },
        })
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
    /// Scalars per instance beside the frames (`pixels+state`; 0 in the other modes).
    fn scalar_dim(&self) -> usize {
        self.spec().scalar_names.len()
    }
    /// Which backend actually runs, and on what (`cpu (2 threads)`, the adapter name).
    fn describe(&self) -> String;

    /// Start every instance's first episode (episode counters back to 0).
    fn reset(&mut self) -> Result<()>;
    /// [`VecEnv::reset`], every instance started from the given reset draws
    /// ([`crate::envs::Env::reset_from_options`]); on an error nothing changed.
    fn reset_with_options(&mut self, options: &serde_json::Map<String, serde_json::Value>) -> Result<()> {
        let _ = options;
        Err(Error::invalid(
            "options",
            format!("reset options need the cpu backend ({} runs elsewhere)", self.describe()),
        ))
    }
    /// Key instance `i`'s episodes by `(seed, i, episode)` from the next [`VecEnv::reset`] on.
    fn reseed(&mut self, seed: u32);
    /// Step every instance. `actions` is `[N, action_dim]`; discrete actions are integral
    /// floats.
    fn step(&mut self, actions: &[f32]) -> Result<()>;
    /// `step`, but the instances with `hold[i] != 0` are left as they are: no physics step,
    /// reward 0, not done, the same observation (or frame stack) and RNG position; their
    /// actions are ignored. This is what Gymnasium's NEXT_STEP autoreset needs: the step
    /// after an episode ended returns the reset observation, which this batch reached in the
    /// ending step already.
    fn step_holding(&mut self, actions: &[f32], hold: &[u8]) -> Result<()>;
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

    /// State observations `[N, obs_dim]` in state mode; the scalars `[N, scalar_dim]` in
    /// `pixels+state` mode; empty in pixel mode.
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
    /// State observation (`pixels+state`: the scalars) that instance `i` ended its episode
    /// with (valid where it was done in the last step; empty in pixel mode).
    fn final_obs(&self, i: usize) -> &[f32] {
        self.outputs().final_obs(i)
    }
    /// Draw every instance's current state into `out` `[N, 64, 64]`, in either obs mode (in
    /// pixel mode: the newest frame of each stack). For viewers, not for the hot loop: the
    /// GPU backend reads the states back and draws them with the CPU reference.
    fn frames_into(&self, out: &mut [u8]) -> Result<()>;
    /// Write every instance's state observation (what state mode observes) into `out`
    /// `[N, obs_dim]`, in either obs mode: the privileged targets of a pixel learner's
    /// auxiliary loss. The GPU backend reads the states back.
    fn state_obs_into(&self, out: &mut [f32]) -> Result<()>;
    /// The final `[4, 64, 64]` stack of instance `i` (valid where it was done in the last
    /// step; pixel mode only).
    fn final_pixels_into(&self, i: usize, out: &mut [u8]) -> Result<()>;
    /// Episodes that finished in the last step.
    fn episodes(&self) -> Vec<EpisodeStat> {
        self.outputs().episodes()
    }
    /// The device side of a batch whose buffers live on a GPU (`None` on the CPU): frames,
    /// device actions, deferred outputs (see [`DeviceBatch`]).
    fn device(&self) -> Option<&dyn DeviceBatch> {
        None
    }
    fn device_mut(&mut self) -> Option<&mut dyn DeviceBatch> {
        None
    }
}

/// The bits of an action's first component that tell a backend to leave the instance as it
/// is for one step ([`VecEnv::step_holding`]). A NaN, which no caller can pass: NaN actions
/// are refused by [`check_actions`].
pub const HOLD: u32 = 0xFFFF_FFFF;

/// `actions` checked as [`check_actions`] does, except that the instances with `hold[i] != 0`
/// are not checked and get [`HOLD`] as their first component.
pub fn hold_actions(space: &ActionSpace, n: usize, actions: &[f32], hold: &[u8]) -> Result<Vec<f32>> {
    if hold.len() != n {
        return Err(Error::Shape {
            what: "hold".into(),
            expected: format!("{n} flags"),
            got: format!("{}", hold.len()),
        });
    }
    let ad = space.dim();
    let mut a = actions.to_vec();
    if a.len() == n * ad {
        // Held rows get a valid action for the check: the space's lowest.
        let valid: Vec<f32> = match space {
            ActionSpace::Discrete(_) => vec![0.0],
            ActionSpace::Box { low, .. } => low.clone(),
        };
        for (row, _) in a.chunks_exact_mut(ad).zip(hold).filter(|(_, h)| **h != 0) {
            row.copy_from_slice(&valid);
        }
    }
    check_actions(space, n, &a)?;
    for (row, _) in a.chunks_exact_mut(ad).zip(hold).filter(|(_, h)| **h != 0) {
        row[0] = f32::from_bits(HOLD);
    }
    Ok(a)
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
    let ok = crate::sim::lanes::with_simd(
        #[inline(always)]
        || match space {
            ActionSpace::Discrete(k) => {
                let k = *k as f32;
                actions.iter().fold(true, |ok, &a| ok & (a >= 0.0) & (a < k) & (a.trunc() == a))
            }
            ActionSpace::Box { low, high } => actions.chunks_exact(ad).fold(true, |ok, a| {
                a.iter().zip(low.iter().zip(high)).fold(ok, |ok, (&v, (&l, &h))| ok & (v >= l) & (v <= h))
            }),
        },
    );
    if !ok {
        for (i, a) in actions.chunks_exact(ad).enumerate() {
            space.check(i, a)?;
        }
    }
    Ok(())
}
