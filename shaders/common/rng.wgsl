// Counter-based RNG, mirror of src/rng.rs (same hash, same key schedule, same draws).

// PCG-RXS-M-XS 32-bit hash (Jarzynski & Olano 2020).
fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn episode_key(seed: u32, env_index: u32, episode: u32) -> u32 {
    return pcg(pcg(pcg(seed) ^ env_index) ^ episode);
}

struct Rng {
    base: u32,
    counter: u32,
}

// Stream `stream` (0 = reset, t + 1 = the step out of step count t) of `key`.
fn rng_new(key: u32, stream: u32) -> Rng {
    return Rng(pcg(key ^ stream), 0u);
}

fn rng_next(r: ptr<function, Rng>) -> u32 {
    let v = pcg((*r).base ^ (*r).counter);
    (*r).counter = (*r).counter + 1u;
    return v;
}

// Uniform in [0, 1), top 24 bits: exact in f32.
fn rng_uniform(r: ptr<function, Rng>) -> f32 {
    return f32(rng_next(r) >> 8u) * (1.0 / 16777216.0);
}

fn rng_range(r: ptr<function, Rng>, lo: f32, hi: f32) -> f32 {
    return lo + (hi - lo) * rng_uniform(r);
}
