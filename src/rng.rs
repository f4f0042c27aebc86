//! Counter-based random numbers shared bit for bit by the CPU reference and the WGSL shaders.
//!
//! Every random draw an env makes is a pure function of
//! `(seed, env index, episode, stream, draw number)`:
//!
//! * `key = pcg(pcg(pcg(seed) ^ env_index) ^ episode)` names one episode of one instance;
//! * the *stream* is the step number within the episode (0 for the reset, `t + 1` for the
//!   step that takes the episode from `t` to `t + 1` steps);
//! * draw `i` of a stream is `pcg(pcg(key ^ stream) ^ i)`.
//!
//! `pcg` is the 32-bit PCG-RXS-M-XS hash recommended by Jarzynski & Olano, "Hash Functions
//! for GPU Rendering" (JCGT 2020). It uses only 32-bit integer multiply, add, xor and
//! shifts, so `shaders/common/rng.wgsl` computes exactly the same values. A uniform float
//! keeps the top 24 bits, so it is exact in f32 on both sides.
//!
//! `rand` is used only on the host (benchmark actions, learner sampling), never for physics.

/// PCG-RXS-M-XS 32-bit hash (Jarzynski & Olano 2020).
#[inline(always)]
pub fn pcg(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// The key of one episode of one instance.
#[inline(always)]
pub fn episode_key(seed: u32, env_index: u32, episode: u32) -> u32 {
    pcg(pcg(pcg(seed) ^ env_index) ^ episode)
}

/// A stream of draws: one per (episode, step). Copy it, draw from it, drop it.
///
/// The stream's base hash is computed at the first draw, so a step that draws nothing (most
/// steps of most envs) costs no hashing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rng {
    /// `[seed, env_index, episode]`, or `[key, 0, 0]` for a stream made from a key.
    parts: [u32; 3],
    from_parts: bool,
    stream: u32,
    base: Option<u32>,
    counter: u32,
}

impl Rng {
    /// The stream `stream` (0 = reset, `t + 1` = the step out of step count `t`) of `key`.
    #[inline(always)]
    pub fn new(key: u32, stream: u32) -> Self {
        Self { parts: [key, 0, 0], from_parts: false, stream, base: None, counter: 0 }
    }

    /// `Rng::new(episode_key(seed, env_index, episode), stream)`, hashed only when drawn from.
    #[inline(always)]
    pub fn for_episode(seed: u32, env_index: u32, episode: u32, stream: u32) -> Self {
        Self { parts: [seed, env_index, episode], from_parts: true, stream, base: None, counter: 0 }
    }

    #[inline(always)]
    fn base(&mut self) -> u32 {
        match self.base {
            Some(b) => b,
            None => {
                let [a, b, c] = self.parts;
                let key = if self.from_parts { episode_key(a, b, c) } else { a };
                let base = pcg(key ^ self.stream);
                self.base = Some(base);
                base
            }
        }
    }

    /// Next raw 32-bit draw.
    #[inline(always)]
    pub fn next_u32(&mut self) -> u32 {
        let v = pcg(self.base() ^ self.counter);
        self.counter = self.counter.wrapping_add(1);
        v
    }

    /// Uniform in `[0, 1)`, 24 bits of resolution (exact in f32).
    #[inline(always)]
    pub fn uniform(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// Uniform in `[lo, hi)`.
    #[inline(always)]
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.uniform()
    }
}

/// Element `index` of the uniform noise keyed `key`, in the open interval (0, 1): the
/// learner's device samplers draw from it (`shaders/learn/core/noise.wgsl` is the GPU mirror).
#[inline(always)]
pub fn open_uniform(key: u32, index: u32) -> f32 {
    ((Rng::new(key, index).next_u32() >> 8) as f32 + 0.5) * (1.0 / 16_777_216.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lazy_and_eager_streams_agree() {
        let mut a = Rng::for_episode(3, 4, 5, 6);
        let mut b = Rng::new(episode_key(3, 4, 5), 6);
        for _ in 0..10 {
            assert_eq!(a.next_u32(), b.next_u32());
        }
    }

    #[test]
    fn uniform_is_in_unit_interval() {
        let mut r = Rng::new(episode_key(1, 2, 3), 4);
        for _ in 0..10_000 {
            let u = r.uniform();
            assert!((0.0..1.0).contains(&u));
        }
    }
}
