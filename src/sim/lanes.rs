//! The CPU's SIMD step for state observations: [`LANES`] instances at once.
//!
//! A block of instances is transposed into structure-of-arrays form (field `j` of every
//! instance side by side), stepped by a loop over the lanes that calls the env's own scalar
//! code ([`Env::advance`]: the step without its rare random part), and transposed back; an
//! instance whose rare part is due (a moon hit's respawn) is stepped again from its state
//! before the step, by `Env::step`, one at a time. The loop body is the reference code
//! itself, so the results are the scalar path's bit for bit (IEEE arithmetic is exact
//! whatever the vector width, and Rust never contracts a product and a sum into an FMA);
//! what changes is that the compiler, seeing the same branch-free code applied to 16
//! adjacent floats, runs it as vector instructions. [`with_simd`] compiles that loop for
//! AVX-512 and for AVX2 and picks one at run time (the build itself targets baseline x86-64).
//!
//! Under AVX-512 LLVM vectorises a per-lane or predicated load as a masked gather; under
//! AVX2 it uses no gathers, so two things keep the AVX2 loop scalar. One is a load made in
//! one branch of the step only (a wall the rocket hit, the far side of a `||`) from memory
//! LLVM cannot prove readable: the caller hands [`step_block`] a copy of the parameters on
//! its own stack frame. The other is a table read at a per-lane index (or a chain of
//! integer `==`, which LLVM turns into a switch and a table): moon's `controls` is selects
//! on comparisons. With both in place the AVX2 loop vectorises too (BENCHMARKS.md has the
//! lane step against the scalar one).
//! Two more things keep AVX2 code scalar: Rust's saturating float-to-integer `as`, which it
//! converts lane by lane (`math::sin_cos`'s quadrant, an action index), and a `match` on an
//! integer (a switch); the envs compare the float action and select instead.
//!
//! An env opts in with [`Env::LANE_STEP`] where that measured faster; all of them do now.
//! The dino runner's observation chooses its two nearest obstacles by selects on their
//! values rather than by slot index (an index read per lane is a gather), and its rare
//! obstacle spawn is split off like moon's respawn; the 1-D quadcopter touches 2 of its 6
//! fields, and still gains from the lanes once its action is a select.

use crate::envs::Env;
use crate::rng::Rng;
use crate::sim::Meta;
use std::mem::MaybeUninit;

/// Instances per block: one AVX-512 register of f32, two AVX2 ones.
pub const LANES: usize = 16;
/// The most 4-byte fields a state may have to take the lane path.
const MAX_WORDS: usize = 24;
/// The most action floats per instance on the lane path.
pub const MAX_ACTION_DIM: usize = 4;

/// The most observation floats per instance on the lane path.
pub const MAX_OBS_DIM: usize = 8;

/// `$body` with `$N` a constant equal to `$n` (1..=8; 0 does nothing), so that loops over
/// `$N` unroll.
macro_rules! by_width {
    ($n:expr, $N:ident => $body:expr) => {
        match $n {
            0 => Default::default(),
            1 => {
                const $N: usize = 1;
                $body
            }
            2 => {
                const $N: usize = 2;
                $body
            }
            3 => {
                const $N: usize = 3;
                $body
            }
            4 => {
                const $N: usize = 4;
                $body
            }
            5 => {
                const $N: usize = 5;
                $body
            }
            6 => {
                const $N: usize = 6;
                $body
            }
            7 => {
                const $N: usize = 7;
                $body
            }
            _ => {
                const $N: usize = 8;
                $body
            }
        }
    };
}

/// What the lane step needs to know about the batch besides the block's slices.
pub struct BlockCtx<'a, P> {
    /// Best a local copy of the batch's parameters (see the module comment: with AVX2, a
    /// parameter read in one branch only, through a shared reference, keeps the loop scalar).
    pub params: &'a P,
    pub seed: u32,
    pub max_steps: u32,
    /// Index of the block's first instance (keys its random streams).
    pub first: u32,
    /// Action floats per instance (<= [`MAX_ACTION_DIM`]).
    pub ad: usize,
    /// Observation floats per instance (<= [`MAX_OBS_DIM`]).
    pub od: usize,
}

/// One block's slices: `LANES` instances (`LANES * ad` action and `LANES * od` obs floats).
pub struct Block<'a, S> {
    pub states: &'a mut [S],
    pub meta: &'a mut [Meta],
    pub actions: &'a [f32],
    pub rewards: &'a mut [f32],
    pub terminated: &'a mut [u8],
    pub truncated: &'a mut [u8],
    pub obs: &'a mut [f32],
}

/// Pass 1 of a step (see `sim::cpu`) for one block of `LANES` instances: step each (its
/// random stream keyed by its meta; [`Env::advance`] in the vector loop, `Env::step` again
/// for an instance whose rare part is due), advance its meta, write its reward, terminated
/// and truncated flags and its observation. Returns the lanes that finished an episode
/// (terminated or truncated), bit `i` for lane `i`: worked out from registers, since reading
/// the flags back from memory just after their byte stores stalls on store forwarding.
#[inline(always)]
pub fn step_block<E: Env>(c: &BlockCtx<'_, E::Params>, b: Block<'_, E::State>) -> u32 {
    // Only envs with `LANE_STEP` (and states of at most `MAX_WORDS` words) come here.
    let words = const {
        let size = std::mem::size_of::<E::State>();
        assert!(size % 4 == 0 && std::mem::align_of::<E::State>() >= 4);
        assert!(!E::LANE_STEP || size <= MAX_WORDS * 4, "a LANE_STEP env's state must fit a block");
        size / 4
    };
    assert!(words <= MAX_WORDS, "a state of {words} words does not fit a block ({MAX_WORDS})");
    let (ad, od) = (c.ad, c.od);
    assert!((1..=MAX_ACTION_DIM).contains(&ad) && od <= MAX_OBS_DIM);
    let aos: &mut [u32] = bytemuck::cast_slice_mut(&mut b.states[..LANES]);
    let meta: &mut [Meta; LANES] = (&mut b.meta[..LANES]).try_into().unwrap();
    // Field `j` of lane `i` at `soa[j][i]`; only the state's `words` rows are written and read.
    let mut soa = [[MaybeUninit::<u32>::uninit(); LANES]; MAX_WORDS];
    // SAFETY: `aos` is `LANES` rows of `words` fields, `soa` at least `words` rows of `LANES`.
    unsafe { transpose(aos.as_ptr(), words, soa.as_mut_ptr().cast(), LANES, LANES, words) };
    let act = by_width!(ad, AD => gather::<AD>(&b.actions[..LANES * ad]));
    let (mut reward, mut terminated, mut due) = ([0f32; LANES], [false; LANES], [false; LANES]);
    let mut obs = [[0f32; LANES]; MAX_OBS_DIM];
    for i in 0..LANES {
        let mut s = <E::State as bytemuck::Zeroable>::zeroed();
        let sp = &mut s as *mut E::State as *mut u32;
        for (j, field) in soa.iter().enumerate().take(words) {
            // SAFETY: `E::State` is `Pod`, 4-byte aligned and `words` 4-byte fields long
            // (checked above); rows `0..words` of `soa` were written above.
            unsafe { sp.add(j).write(field[i].assume_init()) };
        }
        let a = [act[0][i], act[1][i], act[2][i], act[3][i]];
        let mut rng = Rng::for_episode(c.seed, c.first + i as u32, meta[i].episode, meta[i].t + 1);
        let out;
        (out, due[i]) = E::advance(&mut s, &a[..], &mut rng, c.params);
        let mut o = [0f32; MAX_OBS_DIM];
        E::observe(&s, c.params, &mut o);
        for (j, field) in soa.iter_mut().enumerate().take(words) {
            // SAFETY: as above.
            field[i].write(unsafe { sp.add(j).read() });
        }
        for (j, v) in o.iter().enumerate() {
            obs[j][i] = *v;
        }
        reward[i] = out.reward;
        terminated[i] = out.terminated;
    }
    // A lane whose rare part is due is stepped again below from its state before the step:
    // those few states are put aside, so that the transpose back is the same for every lane
    // (a select per field on `due`, 17 fields for the dino, cost more than the copies).
    let mut before = [MaybeUninit::<E::State>::uninit(); LANES];
    let any_due = due.iter().any(|&d| d);
    if any_due {
        for i in (0..LANES).filter(|&i| due[i]) {
            before[i].write(b.states[i]);
        }
    }
    let aos: &mut [u32] = bytemuck::cast_slice_mut(&mut b.states[..LANES]);
    // SAFETY: rows `0..words` of `soa` were written above; `aos` holds `LANES * words`.
    unsafe { transpose(soa.as_ptr().cast(), LANES, aos.as_mut_ptr(), words, words, LANES) };
    by_width!(od, OD => scatter::<OD>(&obs, &mut b.obs[..LANES * od]));
    // The lanes whose rare part (a respawn) is due: the whole step again, one at a time.
    if any_due {
        for i in (0..LANES).filter(|&i| due[i]) {
            // SAFETY: written above for every lane that is due.
            b.states[i] = unsafe { before[i].assume_init() };
            let mut rng = Rng::for_episode(c.seed, c.first + i as u32, meta[i].episode, meta[i].t + 1);
            let out = E::step(&mut b.states[i], &b.actions[i * ad..(i + 1) * ad], &mut rng, c.params);
            E::observe(&b.states[i], c.params, &mut b.obs[i * od..(i + 1) * od]);
            (reward[i], terminated[i]) = (out.reward, out.terminated);
        }
    }
    let rewards: &mut [f32; LANES] = (&mut b.rewards[..LANES]).try_into().unwrap();
    let term: &mut [u8; LANES] = (&mut b.terminated[..LANES]).try_into().unwrap();
    let trunc: &mut [u8; LANES] = (&mut b.truncated[..LANES]).try_into().unwrap();
    // The meta fields read first, then written: LLVM then stores them lane by lane without
    // reading a vector back over stores still in flight (a store-forwarding stall).
    let (mut t, mut ret) = ([0u32; LANES], [0f32; LANES]);
    for i in 0..LANES {
        t[i] = meta[i].t + 1;
        ret[i] = meta[i].ep_return + reward[i];
    }
    let mut done = 0u32;
    for i in 0..LANES {
        (meta[i].t, meta[i].ep_return) = (t[i], ret[i]);
        rewards[i] = reward[i];
        let truncated = t[i] >= c.max_steps;
        term[i] = terminated[i] as u8;
        trunc[i] = truncated as u8;
        done |= ((terminated[i] | truncated) as u32) << i;
    }
    done
}

/// The block's actions (`[LANES, N]`) as rows `[MAX_ACTION_DIM][LANES]`, the unused rows zero.
#[inline(always)]
fn gather<const N: usize>(actions: &[f32]) -> [[f32; LANES]; MAX_ACTION_DIM] {
    let mut act = [[0f32; LANES]; MAX_ACTION_DIM];
    let (rows, _) = actions.as_chunks::<N>();
    for (i, a) in rows.iter().enumerate().take(LANES) {
        for j in 0..N.min(MAX_ACTION_DIM) {
            act[j][i] = a[j];
        }
    }
    act
}

/// Rows `[MAX_OBS_DIM][LANES]` back to `[LANES, N]` observations.
#[inline(always)]
fn scatter<const N: usize>(obs: &[[f32; LANES]; MAX_OBS_DIM], out: &mut [f32]) {
    let out = &mut out[..LANES * N];
    // SAFETY: `obs` has `N <= MAX_OBS_DIM` rows of `LANES`, `out` `LANES` rows of `N`.
    unsafe { transpose(obs.as_ptr().cast(), LANES, out.as_mut_ptr().cast(), N, N.min(MAX_OBS_DIM), LANES) };
}

/// `dst[c * dst_stride + r] = src[r * src_stride + c]` for `r < rows`, `c < cols`: a
/// `rows x cols` matrix of 4-byte values transposed, bit for bit. On x86-64, 4 x 4 tiles
/// through SSE shuffles (LLVM compiles the plain loop to one scalar store per value, about a
/// quarter of a CartPole step); the rest of the matrix value by value.
///
/// # Safety
/// `src` must be readable and `dst` writable at every index named above.
#[inline(always)]
unsafe fn transpose(src: *const u32, src_stride: usize, dst: *mut u32, dst_stride: usize, rows: usize, cols: usize) {
    let (r4, c4) = if cfg!(target_arch = "x86_64") { (rows / 4 * 4, cols / 4 * 4) } else { (0, 0) };
    #[cfg(target_arch = "x86_64")]
    for r in (0..r4).step_by(4) {
        for c in (0..c4).step_by(4) {
            // SAFETY: rows r..r + 4 and columns c..c + 4 are inside the matrix.
            unsafe { tile4(src.add(r * src_stride + c), src_stride, dst.add(c * dst_stride + r), dst_stride) };
        }
    }
    for r in 0..rows {
        for c in if r < r4 { c4 } else { 0 }..cols {
            // SAFETY: inside the matrix (the caller's contract).
            unsafe { *dst.add(c * dst_stride + r) = *src.add(r * src_stride + c) };
        }
    }
}

/// One 4 x 4 tile of [`transpose`]: two rounds of SSE unpacks (moves of bits, no arithmetic,
/// so every value, NaN payloads included, is copied as it is).
///
/// # Safety
/// Four rows of four values must be readable at `src` (rows `src_stride` apart) and
/// writable at `dst` (rows `dst_stride` apart).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn tile4(src: *const u32, src_stride: usize, dst: *mut u32, dst_stride: usize) {
    use std::arch::x86_64::{
        _mm_loadu_ps, _mm_movehl_ps, _mm_movelh_ps, _mm_storeu_ps, _mm_unpackhi_ps, _mm_unpacklo_ps,
    };
    let (src, dst) = (src.cast::<f32>(), dst.cast::<f32>());
    // SAFETY: the caller's contract.
    unsafe {
        let [a, b, c, d] = [0, 1, 2, 3].map(|k| _mm_loadu_ps(src.add(k * src_stride)));
        let (ab_lo, cd_lo) = (_mm_unpacklo_ps(a, b), _mm_unpacklo_ps(c, d));
        let (ab_hi, cd_hi) = (_mm_unpackhi_ps(a, b), _mm_unpackhi_ps(c, d));
        _mm_storeu_ps(dst, _mm_movelh_ps(ab_lo, cd_lo));
        _mm_storeu_ps(dst.add(dst_stride), _mm_movehl_ps(cd_lo, ab_lo));
        _mm_storeu_ps(dst.add(2 * dst_stride), _mm_movelh_ps(ab_hi, cd_hi));
        _mm_storeu_ps(dst.add(3 * dst_stride), _mm_movehl_ps(cd_hi, ab_hi));
    }
}

/// Run `f` compiled for the widest vector instructions this CPU has (AVX-512, AVX2, else the
/// build's baseline). `f` must be `#[inline(always)]` down to the loop that should vectorise.
#[inline(always)]
pub fn with_simd<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has the features the function is compiled for (checked).
            return unsafe { x86::avx512(f) };
        }
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: as above.
            return unsafe { x86::avx2(f) };
        }
    }
    f()
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    #[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vl,avx2,avx,sse4.1,sse4.2,bmi1,bmi2")]
    pub unsafe fn avx512<R>(f: impl FnOnce() -> R) -> R {
        f()
    }
    #[target_feature(enable = "avx2,avx,sse4.1,sse4.2,bmi1,bmi2")]
    pub unsafe fn avx2<R>(f: impl FnOnce() -> R) -> R {
        f()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envs::REGISTRY;
    use crate::rng::episode_key;

    /// For every env (whether or not it opts in): `step_block` on 16 instances equals 16
    /// scalar steps, state, reward, flags and the finished mask, bit for bit, over 300 steps
    /// of random actions (respawns and their draws included; finished instances carry on).
    fn block_equals_scalar<E: Env>(p: E::Params) {
        let ad = E::action_space(&p).dim();
        let mut states: Vec<E::State> =
            (0..LANES as u32).map(|i| E::reset(&mut Rng::new(episode_key(9, i, 0), 0), &p)).collect();
        let mut reference = states.clone();
        let mut meta: Vec<Meta> = (0..LANES).map(|_| Meta::default()).collect();
        let mut rng = Rng::new(77, 0);
        let mut actions = vec![0f32; LANES * ad];
        for t in 0..300 {
            match E::action_space(&p) {
                crate::envs::ActionSpace::Discrete(n) => {
                    actions.iter_mut().for_each(|a| *a = (rng.next_u32() % n) as f32)
                }
                crate::envs::ActionSpace::Box { low, high } => {
                    for (k, a) in actions.iter_mut().enumerate() {
                        *a = low[k % ad] + (high[k % ad] - low[k % ad]) * rng.uniform();
                    }
                }
            }
            let od = E::obs_dim(&p);
            // Instances are not restarted here, so from step 37 on every lane is truncated.
            let c = BlockCtx { params: &p, seed: 9, max_steps: 37, first: 0, ad, od };
            let before = meta.clone();
            let (mut reward, mut terminated, mut truncated) = ([0f32; LANES], [0u8; LANES], [0u8; LANES]);
            let mut obs = vec![0f32; LANES * od];
            let b = Block {
                states: &mut states,
                meta: &mut meta,
                actions: &actions,
                rewards: &mut reward,
                terminated: &mut terminated,
                truncated: &mut truncated,
                obs: &mut obs,
            };
            let done = step_block::<E>(&c, b);
            for i in 0..LANES {
                let m = before[i];
                let mut r = Rng::for_episode(9, i as u32, m.episode, m.t + 1);
                let out = E::step(&mut reference[i], &actions[i * ad..(i + 1) * ad], &mut r, &p);
                let name = E::NAME;
                assert_eq!(
                    bytemuck::bytes_of(&states[i]),
                    bytemuck::bytes_of(&reference[i]),
                    "{name} lane {i} step {t}"
                );
                assert_eq!(reward[i].to_bits(), out.reward.to_bits(), "{name} lane {i} step {t}: reward");
                assert_eq!(terminated[i], out.terminated as u8, "{name} lane {i} step {t}: terminated");
                assert_eq!(truncated[i], (m.t + 1 >= 37) as u8, "{name} lane {i} step {t}: truncated");
                let finished = out.terminated || m.t + 1 >= 37;
                assert_eq!(done >> i & 1 != 0, finished, "{name} lane {i} step {t}: the finished mask");
                assert_eq!(
                    (meta[i].t, meta[i].ep_return),
                    (m.t + 1, m.ep_return + out.reward),
                    "{name} lane {i}: meta"
                );
                let mut o = vec![0f32; od];
                E::observe(&reference[i], &p, &mut o);
                assert_eq!(
                    bytemuck::cast_slice::<f32, u32>(&obs[i * od..(i + 1) * od]),
                    bytemuck::cast_slice::<f32, u32>(&o)
                );
            }
        }
    }

    /// Lanes 3 and 7 start on the moon: their hit's respawn is due, so they are stepped
    /// again one at a time, and must end as the scalar step leaves them.
    #[test]
    fn a_hit_in_a_block_respawns_the_moon_as_the_scalar_step_does() {
        use crate::envs::moon::Moon;
        let p = <Moon as Env>::Params::default();
        let mut states: Vec<_> =
            (0..LANES as u32).map(|i| Moon::reset(&mut Rng::new(episode_key(4, i, 0), 0), &p)).collect();
        for i in [3, 7] {
            (states[i].moon_x, states[i].moon_y) = (states[i].x, states[i].y);
        }
        let mut reference = states.clone();
        let mut meta: Vec<Meta> = (0..LANES).map(|_| Meta::default()).collect();
        let actions = vec![0f32; LANES * 3];
        let c = BlockCtx { params: &p, seed: 4, max_steps: 2000, first: 0, ad: 3, od: 8 };
        let (mut r, mut term, mut trunc, mut obs) = ([0f32; LANES], [0u8; LANES], [0u8; LANES], vec![0f32; LANES * 8]);
        let b = Block {
            states: &mut states,
            meta: &mut meta,
            actions: &actions,
            rewards: &mut r,
            terminated: &mut term,
            truncated: &mut trunc,
            obs: &mut obs,
        };
        step_block::<Moon>(&c, b);
        for i in 0..LANES {
            Moon::step(&mut reference[i], &actions[..3], &mut Rng::for_episode(4, i as u32, 0, 1), &p);
            let mut o = [0f32; 8];
            Moon::observe(&reference[i], &p, &mut o);
            assert_eq!(states[i], reference[i], "lane {i}");
            assert_eq!(obs[i * 8..(i + 1) * 8], o, "lane {i}: observation");
        }
        assert_eq!((states[3].hits, states[7].hits, states[0].hits), (1, 1, 0));
    }

    /// Every shape the lane step uses (16 lanes by 1 to 24 fields, and back), plus odd ones
    /// whose tiles do not cover the matrix, with NaN payloads: the same bits as the plain loop.
    #[test]
    fn transpose_moves_every_value_as_the_plain_loop_does() {
        let mut rng = Rng::new(3, 0);
        for rows in 1..=24 {
            for cols in 1..=24 {
                let (sr, dr) = (cols + rows % 3, rows + cols % 2);
                let src: Vec<u32> = (0..rows * sr).map(|_| rng.next_u32() | 0x7f80_0001).collect();
                let mut dst = vec![0u32; cols * dr];
                // SAFETY: `src` is `rows` rows of `sr >= cols`, `dst` `cols` rows of `dr >= rows`.
                unsafe { transpose(src.as_ptr(), sr, dst.as_mut_ptr(), dr, rows, cols) };
                for r in 0..rows {
                    for c in 0..cols {
                        assert_eq!(dst[c * dr + r], src[r * sr + c], "{rows} x {cols}: ({r}, {c})");
                    }
                }
                let padding = (0..cols).flat_map(|c| (rows..dr).map(move |r| c * dr + r));
                assert!(padding.into_iter().all(|k| dst[k] == 0), "{rows} x {cols}: wrote past a row");
            }
        }
    }

    #[test]
    fn a_block_steps_as_sixteen_scalar_steps_for_every_env_variant() {
        for info in REGISTRY {
            // A state too large for a block never takes the lane step (its env's LANE_STEP is
            // false, which `step_block` checks when it compiles).
            let fits =
                crate::with_env!(info.name, E => std::mem::size_of::<<E as Env>::State>() <= MAX_WORDS * 4).unwrap();
            if !fits {
                continue;
            }
            for sets in info.test_variants {
                let mut cfg = crate::config::EnvConfig::new(info.name).unwrap();
                for s in *sets {
                    cfg.set(s).unwrap();
                }
                crate::with_env!(info.name, E => block_equals_scalar::<E>(cfg.params::<E>().unwrap())).unwrap();
            }
        }
    }
}
