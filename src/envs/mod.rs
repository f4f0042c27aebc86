//! The environments: the [`Env`] trait every env implements, the spaces, and the registry
//! that maps a name to an env.
//!
//! An env is a *specification in code*: a params struct (constants, serde, `Default` = the
//! values of `docs/ENVS.md`), a `#[repr(C)]` state struct that WGSL mirrors, and pure
//! `reset` / `step` / `observe` / `draw` functions. Everything shared by all envs
//! (batching, auto-reset, truncation, episode statistics, frame stacking) lives in
//! [`crate::sim`], written once.

pub mod assault;
pub mod bipedal_walker;
pub mod cartpole;
pub mod dino;
pub mod lander;
pub mod lunar_lander;
pub mod moon;
pub mod pong;
pub mod quadcopter;
pub mod racecar;
pub mod rocket;
pub mod track;

use crate::error::{Error, Result};
use crate::render::Scene;
use crate::rng::Rng;
use serde::{Serialize, de::DeserializeOwned};
use std::fmt::Debug;

/// The action space of an env, as Gymnasium names them.
#[derive(Clone, Debug, PartialEq)]
pub enum ActionSpace {
    /// One integer action in `0..n`, passed to `step` as a single `f32`.
    Discrete(u32),
    /// A vector of `low.len()` floats, each in `[low[i], high[i]]`.
    Box { low: Vec<f32>, high: Vec<f32> },
}

impl ActionSpace {
    /// Floats per instance in an action buffer.
    pub fn dim(&self) -> usize {
        match self {
            ActionSpace::Discrete(_) => 1,
            ActionSpace::Box { low, .. } => low.len(),
        }
    }

    pub fn is_discrete(&self) -> bool {
        matches!(self, ActionSpace::Discrete(_))
    }

    /// Gymnasium-style description: `Discrete(2)`, `Box(-1.0, 1.0, (3,))`.
    pub fn describe(&self) -> String {
        match self {
            ActionSpace::Discrete(n) => format!("Discrete({n})"),
            ActionSpace::Box { low, high } => {
                let same = low.iter().all(|&l| l == low[0]) && high.iter().all(|&h| h == high[0]);
                if same {
                    format!("Box({:?}, {:?}, ({},))", low[0], high[0], low.len())
                } else {
                    format!("Box({low:?}, {high:?})")
                }
            }
        }
    }

    /// Check one instance's action: length, finiteness, range.
    pub fn check(&self, index: usize, a: &[f32]) -> Result<()> {
        let bad = |component: String, message: String| Err(Error::Action { index, component, message });
        match self {
            ActionSpace::Discrete(n) => {
                let v = a[0];
                if !(v.is_finite() && v >= 0.0 && v < *n as f32 && v as u32 as f32 == v) {
                    return bad(String::new(), format!("{v} is not an integer in 0..{n} (Discrete({n}))"));
                }
            }
            ActionSpace::Box { low, high } => {
                for (i, &v) in a.iter().enumerate() {
                    if v.is_nan() {
                        return bad(format!(" component {i}"), "NaN".into());
                    }
                    if v < low[i] || v > high[i] {
                        return bad(format!(" component {i}"), format!("{v} is outside [{}, {}]", low[i], high[i]));
                    }
                }
            }
        }
        Ok(())
    }
}

/// Which action space an env that offers both uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ActionMode {
    #[default]
    Continuous,
    Discrete,
}

/// What one step of one instance returns besides the new state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOut {
    pub reward: f32,
    pub terminated: bool,
}

/// One environment: a pure specification, stepped by the batch layer.
pub trait Env: Sized + Send + Sync + 'static {
    /// Registry name, also the name of the config and the WGSL file.
    const NAME: &'static str;
    /// The env's WGSL sources (`shaders/envs/<name>.wgsl`, after any shared file it uses),
    /// defining `Params`, `State`, `reset`, `step`, `observe` and `draw`.
    const WGSL: &'static [&'static str];
    /// Constants; `Default` is the specification (`docs/ENVS.md`).
    type Params: Clone + Default + Debug + Serialize + DeserializeOwned + Send + Sync;
    /// Changing fields; `#[repr(C)]`, 4-byte fields only, mirrored in WGSL.
    type State: bytemuck::Pod + Debug + PartialEq + Serialize + DeserializeOwned + Send + Sync;

    /// Named presets besides `default`: `source` where the specification deviates from the
    /// original game.
    fn preset(name: &str) -> Option<Self::Params> {
        (name == "default").then(Self::Params::default)
    }
    /// Range checks that serde cannot express; the error names the field.
    fn validate(p: &Self::Params) -> Result<()>;
    fn max_episode_steps(p: &Self::Params) -> u32;
    fn action_space(p: &Self::Params) -> ActionSpace;
    /// Lower and upper bounds of each state-observation component.
    fn obs_bounds(p: &Self::Params) -> (Vec<f32>, Vec<f32>);
    fn obs_dim(p: &Self::Params) -> usize {
        Self::obs_bounds(p).0.len()
    }
    /// Whether the CPU steps this env [`crate::sim::lanes::LANES`] instances at a time in
    /// vector registers (state observations): true where [`Env::advance`] is branch-free
    /// enough for the compiler to vectorise it (see [`crate::sim::lanes`]); the results are
    /// the same either way.
    const LANE_STEP: bool = false;
    /// Most instances one CPU task steps in state mode: 8192 suits steps of well under a
    /// microsecond; an env whose step costs tens of microseconds (a rigid-body world) sets
    /// fewer, so that a small batch still spreads over every core.
    const CPU_GRAIN: usize = 8192;
    /// Most shapes the env's `draw` lists: the size of the WGSL scene's array (the CPU's
    /// holds [`crate::render::MAX_SHAPES`]); small keeps the GPU's per-row scene in registers.
    const SCENE_SHAPES: usize = 8;
    /// Most floats of a state observation over the env's params: the size of the WGSL
    /// observation's array.
    const OBS_MAX: usize = 8;
    /// WGSL declarations generated on the Rust side and composed after [`Env::WGSL`]: values
    /// both backends must share to the bit (shapes built by Box2D's hull and mass code,
    /// constants Gymnasium computes in f64), written as exact f32 literals.
    fn wgsl_consts() -> String {
        String::new()
    }
    /// `step`, except for its rare part that draws random numbers (a respawn): when that
    /// part is due, `advance` returns `true` and may leave the state and the outputs
    /// unfinished, and the lane step runs `step` again on that instance from its state before
    /// the step. Splitting the rare part off lets the rest vectorise (see
    /// [`crate::sim::lanes`]). The default is the whole step, never due.
    #[inline(always)]
    fn advance(s: &mut Self::State, action: &[f32], rng: &mut Rng, p: &Self::Params) -> (StepOut, bool) {
        (Self::step(s, action, rng, p), false)
    }
    /// A fresh episode's start state. Draws come from stream 0 of the episode key.
    fn reset(rng: &mut Rng, p: &Self::Params) -> Self::State;
    /// A start state with some of the reset's draws given (Python's `reset(options=...)`):
    /// an env that follows a published one takes that one's draws, so that the same episode
    /// can be played in both. Unknown keys and bad values are errors naming them.
    fn reset_from_options(
        options: &serde_json::Map<String, serde_json::Value>,
        _rng: &mut Rng,
        _p: &Self::Params,
    ) -> Result<Self::State> {
        let keys: Vec<&String> = options.keys().collect();
        Err(Error::invalid("options", format!("{keys:?}: {} takes no reset options", Self::NAME)))
    }
    /// Advance one step in place. `action` has `action_space(p).dim()` floats, already checked.
    fn step(s: &mut Self::State, action: &[f32], rng: &mut Rng, p: &Self::Params) -> StepOut;
    /// Write the state observation (`obs_dim` floats).
    fn observe(s: &Self::State, p: &Self::Params, out: &mut [f32]);
    /// The scene of the 64x64 frame (rasterised by [`crate::render::rasterize`] on the CPU,
    /// per pixel on the GPU).
    fn draw(s: &Self::State, p: &Self::Params) -> Scene;
    /// Name of the env's own per-episode metric (`hits`, `landings`), if it has one.
    fn metric_name() -> Option<&'static str> {
        None
    }
    /// The metric's value for the episode so far.
    fn metric(_s: &Self::State) -> f32 {
        0.0
    }
    /// Names of the scalars that `obs = "pixels+state"` gives beside the frames: what a frame
    /// does not show (a cannon's heat, the lives left). Empty: the env has no hybrid mode.
    fn scalar_names(_p: &Self::Params) -> &'static [&'static str] {
        &[]
    }
    /// Lower and upper bounds of each scalar.
    fn scalar_bounds(p: &Self::Params) -> (Vec<f32>, Vec<f32>) {
        let k = Self::scalar_names(p).len();
        (vec![f32::NEG_INFINITY; k], vec![f32::INFINITY; k])
    }
    /// Write those scalars (`scalar_names(p).len()` floats, each scaled to about [-1, 1]).
    fn scalars(_s: &Self::State, _p: &Self::Params, _out: &mut [f32]) {}
}

/// Observation mode: a small f32 vector, the 4-frame stack of 64x64 u8 frames, or the stack
/// and a few named scalars of the env's choosing ([`Env::scalar_names`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum ObsMode {
    #[default]
    State,
    Pixels,
    /// `"pixels+state"`: the frames as in `Pixels`, and the env's scalars beside them.
    #[serde(rename = "pixels+state")]
    #[cfg_attr(feature = "cli", value(name = "pixels+state"))]
    Hybrid,
}

impl ObsMode {
    /// Whether the batch renders frames (`pixels` and `pixels+state`).
    pub fn pixels(self) -> bool {
        self != ObsMode::State
    }
    /// The name configs and Python use.
    pub fn name(self) -> &'static str {
        match self {
            ObsMode::State => "state",
            ObsMode::Pixels => "pixels",
            ObsMode::Hybrid => "pixels+state",
        }
    }
}

/// The env types, one per module; [`REGISTRY`] names them, [`crate::with_env!`] binds each
/// to its type (the compiler checks that every kind has its arm).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnvKind {
    Moon,
    Lander,
    Quadcopter,
    Dino,
    CartPole,
    Pong,
    RaceCar,
    LunarLander,
    BipedalWalker,
    Assault,
}

/// One registry entry: everything a consumer of the env list needs (the CLI, the Python
/// package's Gymnasium ids, the tests' variants).
pub struct EnvInfo {
    pub name: &'static str,
    pub kind: EnvKind,
    pub summary: &'static str,
    /// The observation mode its config uses unless told otherwise.
    pub default_obs: ObsMode,
    /// Its Gymnasium id, under the `gpugym/` namespace.
    pub gym_id: &'static str,
    /// The configurations the test suites step (parity, determinism, the lane step, the
    /// Python package), as `--set` overrides; the first is the default config.
    pub test_variants: &'static [&'static [&'static str]],
    /// The gray levels its frames may contain (what `draw` paints with).
    pub gray_levels: &'static [u8],
    /// Whether it has a WGSL port (`--backend gpu`); without one, `auto` runs it on the CPU.
    pub gpu: bool,
    /// More Gymnasium ids for it, each with one param set: (id, param, value).
    pub gym_aliases: &'static [(&'static str, &'static str, &'static str)],
}

/// Every registered env, in `docs/ENVS.md` order: the one list of names. Adding an env adds
/// its entry here (and, for a new type, an [`EnvKind`] and its arm in [`crate::with_env!`]).
pub const REGISTRY: &[EnvInfo] = &[
    EnvInfo {
        name: "moon",
        kind: EnvKind::Moon,
        summary: "rocket chases the moon (800x600, continuous or 12 discrete actions)",
        default_obs: ObsMode::State,
        gym_id: "gpugym/Moon-v0",
        test_variants: &[
            &[],
            &["action_mode=discrete"],
            // A large moon and a short limit: touches (the moon respawns from the RNG) and
            // truncations.
            &["moon_radius=120", "min_spawn_dist=100", "max_episode_steps=100"],
        ],
        gray_levels: &[0, 128, 255],
        gpu: true,
        gym_aliases: &[],
    },
    EnvInfo {
        name: "pixel_lander",
        kind: EnvKind::Moon,
        summary: "`moon` through 64x64 pixels, 3 gray levels: the headline",
        default_obs: ObsMode::Pixels,
        gym_id: "gpugym/PixelLander-v0",
        test_variants: &[&[], &["shaped=false"]],
        gray_levels: &[0, 128, 255],
        gpu: true,
        gym_aliases: &[],
    },
    EnvInfo {
        name: "lander",
        kind: EnvKind::Lander,
        summary: "land the rocket on a platform (8 discrete switch actions)",
        default_obs: ObsMode::State,
        gym_id: "gpugym/Lander-v0",
        test_variants: &[&[], &["action_mode=continuous", "spawn=anywhere"], &["spawn=left", "preset=source"]],
        gray_levels: &[0, 128, 255],
        gpu: true,
        gym_aliases: &[],
    },
    EnvInfo {
        name: "quadcopter",
        kind: EnvKind::Quadcopter,
        summary: "hover at a target height (1-D, discrete) or point (planar, continuous)",
        default_obs: ObsMode::State,
        gym_id: "gpugym/Quadcopter-v0",
        test_variants: &[&[], &["num_actions=3", "preset=source"], &["mode=planar"]],
        gray_levels: &[0, 128, 255],
        gpu: true,
        gym_aliases: &[],
    },
    EnvInfo {
        name: "dino",
        kind: EnvKind::Dino,
        summary: "the offline-browser dinosaur runner (jump / duck)",
        default_obs: ObsMode::State,
        gym_id: "gpugym/Dino-v0",
        test_variants: &[&[], &["rich_obs=true"]],
        gray_levels: &[0, 64, 128, 192, 255],
        gpu: true,
        gym_aliases: &[],
    },
    EnvInfo {
        name: "cartpole",
        kind: EnvKind::CartPole,
        summary: "Gymnasium CartPole-v1, transition for transition",
        default_obs: ObsMode::State,
        gym_id: "gpugym/CartPole-v1",
        test_variants: &[&[]],
        gray_levels: &[0, 64, 192, 255],
        gpu: true,
        gym_aliases: &[],
    },
    EnvInfo {
        name: "pong",
        kind: EnvKind::Pong,
        summary: "Pong against a speed-capped scripted opponent, a game to 21 points",
        default_obs: ObsMode::State,
        gym_id: "gpugym/Pong-v0",
        // Fast balls and short games: hits, points, serves and game ends within a rollout.
        test_variants: &[&[], &["serve_speed=2", "max_speed=3.5", "opponent_speed=0.5", "points_to_win=3"]],
        gray_levels: &[0, 255],
        gpu: true,
        gym_aliases: &[],
    },
    EnvInfo {
        name: "racecar",
        kind: EnvKind::RaceCar,
        summary: "a car on a closed track, steering by 5 ray casts (5 discrete, continuous or NEAT's pair)",
        default_obs: ObsMode::State,
        gym_id: "gpugym/RaceCar-v0",
        // Every action form, spawn mode and built-in track; random steering meets the walls.
        test_variants: &[
            &[],
            &["action_mode=continuous", "spawn=anywhere"],
            &["action_mode=pair", "spawn=fixed17", "track=test"],
        ],
        gray_levels: &[0, 128, 255],
        gpu: true,
        gym_aliases: &[],
    },
    EnvInfo {
        name: "lunar_lander",
        kind: EnvKind::LunarLander,
        summary: "Gymnasium's LunarLander-v3 on Box2D's algorithms (discrete or continuous)",
        default_obs: ObsMode::State,
        gym_id: "gpugym/LunarLander-v3",
        // Wind, turbulence and the continuous engines; engines off for the other.
        test_variants: &[&[], &["action_mode=continuous", "enable_wind=true"]],
        gray_levels: &[0, 128, 192, 255],
        gpu: true,
        gym_aliases: &[("gpugym/LunarLanderContinuous-v3", "action_mode", "continuous")],
    },
    EnvInfo {
        name: "bipedal_walker",
        kind: EnvKind::BipedalWalker,
        summary: "Gymnasium's BipedalWalker-v3 and its hardcore course on Box2D's algorithms",
        default_obs: ObsMode::State,
        gym_id: "gpugym/BipedalWalker-v3",
        test_variants: &[&[], &["hardcore=true"]],
        gray_levels: &[0, 128, 192, 255],
        gpu: false,
        gym_aliases: &[("gpugym/BipedalWalkerHardcore-v3", "hardcore", "true")],
    },
    EnvInfo {
        name: "assault",
        kind: EnvKind::Assault,
        summary: "the Atari write-up's Assault: a cannon against a mothership's ships, with heat and lives",
        default_obs: ObsMode::Pixels,
        gym_id: "gpugym/Assault-v0",
        // The six actions with crawlers; fast hops and fire: lives lost within a rollout.
        test_variants: &[&[], &["full_actions=true", "hop_interval=20", "fire_prob=0.05", "life_penalty=-5"]],
        gray_levels: &[0, 128, 192, 255],
        gpu: true,
        gym_aliases: &[],
    },
];

pub fn info(name: &str) -> Result<&'static EnvInfo> {
    REGISTRY.iter().find(|e| e.name == name).ok_or_else(|| Error::UnknownEnv {
        name: name.to_string(),
        expected: REGISTRY.iter().map(|e| e.name).collect::<Vec<_>>().join(", "),
    })
}

/// Call `$body` with `$E` bound to the env type registered as `$name`: `Ok(body)`, or the
/// unknown-env error.
#[macro_export]
macro_rules! with_env {
    ($name:expr, $E:ident => $body:expr) => {{
        match $crate::envs::info($name).map(|i| i.kind) {
            Ok($crate::envs::EnvKind::Moon) => {
                type $E = $crate::envs::moon::Moon;
                Ok($body)
            }
            Ok($crate::envs::EnvKind::Lander) => {
                type $E = $crate::envs::lander::Lander;
                Ok($body)
            }
            Ok($crate::envs::EnvKind::Quadcopter) => {
                type $E = $crate::envs::quadcopter::Quadcopter;
                Ok($body)
            }
            Ok($crate::envs::EnvKind::Dino) => {
                type $E = $crate::envs::dino::Dino;
                Ok($body)
            }
            Ok($crate::envs::EnvKind::CartPole) => {
                type $E = $crate::envs::cartpole::CartPole;
                Ok($body)
            }
            Ok($crate::envs::EnvKind::Pong) => {
                type $E = $crate::envs::pong::Pong;
                Ok($body)
            }
            Ok($crate::envs::EnvKind::RaceCar) => {
                type $E = $crate::envs::racecar::RaceCar;
                Ok($body)
            }
            Ok($crate::envs::EnvKind::LunarLander) => {
                type $E = $crate::envs::lunar_lander::LunarLander;
                Ok($body)
            }
            Ok($crate::envs::EnvKind::BipedalWalker) => {
                type $E = $crate::envs::bipedal_walker::BipedalWalker;
                Ok($body)
            }
            Ok($crate::envs::EnvKind::Assault) => {
                type $E = $crate::envs::assault::Assault;
                Ok($body)
            }
            Err(e) => Err::<_, $crate::Error>(e),
        }
    }};
}

/// Wrap an angle in degrees into `[-180, 180)`.
#[inline(always)]
pub fn wrap180(a: f32) -> f32 {
    a - 360.0 * crate::math::floor((a + 180.0) / 360.0)
}

/// `max_episode_steps` must be at least 1.
pub(crate) fn check_steps(n: u32) -> Result<()> {
    if n == 0 {
        return Err(Error::invalid("max_episode_steps", "0; expected >= 1"));
    }
    Ok(())
}

/// A finite, strictly positive parameter.
pub(crate) fn check_positive(fields: &[(&str, f32)]) -> Result<()> {
    for &(field, v) in fields {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::invalid(field, format!("{v}; expected a finite value > 0")));
        }
    }
    Ok(())
}

impl ActionSpace {
    /// Fill `out` (`[n, dim]`) with uniformly random valid actions (host-side `rand`).
    pub fn sample(&self, rng: &mut impl rand::RngExt, out: &mut [f32]) {
        match self {
            ActionSpace::Discrete(n) => out.iter_mut().for_each(|a| *a = rng.random_range(0..*n) as f32),
            // `low + (high - low) u`, u uniform in [0, 1): what the off-policy learners'
            // warm-up actions are (SB3's uniform box sampling).
            ActionSpace::Box { low, high } => {
                for a in out.chunks_exact_mut(low.len()) {
                    for ((v, l), h) in a.iter_mut().zip(low).zip(high) {
                        *v = l + (h - l) * rng.random::<f32>();
                    }
                }
            }
        }
    }
}

/// A finite parameter.
pub(crate) fn check_finite(fields: &[(&str, f32)]) -> Result<()> {
    for &(field, v) in fields {
        if !v.is_finite() {
            return Err(Error::invalid(field, format!("{v}; expected a finite value")));
        }
    }
    Ok(())
}
