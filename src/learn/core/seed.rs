//! The one seeding rule of the learners: each iteration's host RNG, and each generation's
//! env seed, are pure functions of the run's seed and the iteration's number, so a resumed
//! run continues the same streams.

use rand::SeedableRng;
use rand::rngs::StdRng;

/// The host RNG of iteration `k` (counted from 1) of a run seeded `seed`.
pub fn iteration_rng(seed: u64, k: u64) -> StdRng {
    StdRng::seed_from_u64(seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// The env seed of generation `g` (counted from 0) of a neuroevolution run: fresh episodes
/// every generation, the same for every run of this seed.
pub fn generation_env_seed(run_seed: u32, g: u32) -> u32 {
    run_seed.wrapping_add(g.wrapping_mul(0x9E37_79B9))
}
