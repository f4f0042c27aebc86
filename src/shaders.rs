//! The WGSL sources, composed into one module per env: shared code once, then the env's
//! files, then the batch layer. `shaders/` mirrors `src/`: `common/`, `render/`, `envs/`,
//! `sim/` (the batch layer), `learn/core/` and `learn/population/` (the learners' kernels).

pub const RNG: &str = include_str!("../shaders/common/rng.wgsl");
pub const MATH: &str = include_str!("../shaders/common/math.wgsl");
pub const ROCKET: &str = include_str!("../shaders/common/rocket.wgsl");
pub const RASTER: &str = include_str!("../shaders/render/raster.wgsl");
/// Bookkeeping and the frame ring's packing, shared by the batch and the gather kernels.
pub const RING: &str = include_str!("../shaders/sim/ring.wgsl");
pub const BATCH: &str = include_str!("../shaders/sim/batch.wgsl");
/// Frame stacks from a pixel batch's ring into a learner's tensor (composed after [`RING`]).
pub const GATHER: &str = include_str!("../shaders/learn/core/gather.wgsl");
/// Uniform noise for the learner's device samplers (composed after [`RNG`]).
pub const NOISE: &str = include_str!("../shaders/learn/core/noise.wgsl");
/// A population's NEAT networks, one invocation per batch row; composed with
/// [`NEAT_FORWARD`] (their outputs) or [`NEAT_ACT`] (env actions).
pub const NEAT_NETWORK: &str = include_str!("../shaders/learn/population/network.wgsl");
pub const NEAT_FORWARD: &str = include_str!("../shaders/learn/population/forward.wgsl");
pub const NEAT_ACT: &str = include_str!("../shaders/learn/population/act.wgsl");

pub const CARTPOLE: &str = include_str!("../shaders/envs/cartpole.wgsl");
pub const MOON: &str = include_str!("../shaders/envs/moon.wgsl");
pub const LANDER: &str = include_str!("../shaders/envs/lander.wgsl");
pub const QUADCOPTER: &str = include_str!("../shaders/envs/quadcopter.wgsl");
pub const DINO: &str = include_str!("../shaders/envs/dino.wgsl");
pub const PONG: &str = include_str!("../shaders/envs/pong.wgsl");
pub const RACECAR: &str = include_str!("../shaders/envs/racecar.wgsl");
/// The rigid-body layer (before the env that uses it; its constants are generated).
pub const PHYSICS: &str = include_str!("../shaders/physics/physics.wgsl");
pub const ASSAULT: &str = include_str!("../shaders/envs/assault.wgsl");
pub const LUNAR_LANDER: &str = include_str!("../shaders/envs/lunar_lander.wgsl");

/// The whole module of an env whose own sources are `env` (in order): its scene holds
/// `max_shapes` shapes, its observation `obs_max` floats, and `consts` (generated
/// declarations) follow its sources.
pub fn compose(env: &[&str], max_shapes: usize, obs_max: usize, consts: &str) -> String {
    let shapes = format!("const MAX_SHAPES: u32 = {max_shapes}u;\nconst OBS_MAX: u32 = {obs_max}u;");
    let mut parts = vec![RNG, MATH, shapes.as_str(), RASTER];
    parts.extend_from_slice(env);
    parts.push(consts);
    parts.push(RING);
    parts.push(BATCH);
    parts.join("\n")
}

/// A WGSL literal with exactly the bits of `v` (naga reads the shortest round-trip form back).
pub fn f32_literal(v: f32) -> String {
    assert!(v.is_finite(), "WGSL has no literal for {v}");
    format!("{v:?}f")
}
