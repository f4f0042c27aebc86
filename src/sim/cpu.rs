//! The CPU reference backend: the batch pipeline of [`crate::sim`] on plain Rust, split over
//! all cores with `rayon::join` (contiguous chunks, so each core streams its own memory).

use super::lanes;
use super::outputs::{Meta, StepOutputs};
use super::vec_env::{BatchConfig, BatchSpec, HOLD, VecEnv, check_actions, hold_actions};
use crate::envs::Env;
use crate::error::{Error, Result};
use crate::render::raster::{FrameBuf, stream_fence, stream_frame};
use crate::render::{FRAME_PIXELS, RING_SLOTS, STACK, StackView};
use crate::rng::{Rng, episode_key};
use bytemuck::Zeroable;

/// Bytes of one instance's frame ring.
const RING_BYTES: usize = RING_SLOTS * FRAME_PIXELS;
/// Frame rings at least this large (all instances together) are written with non-temporal
/// stores: past the last-level cache of the machines we measure.
const STREAM_RING_BYTES: usize = 64 << 20;

/// N instances of env `E` on the CPU.
pub struct CpuVecEnv<E: Env> {
    spec: BatchSpec,
    params: E::Params,
    states: Vec<E::State>,
    meta: Vec<Meta>,
    ring: Vec<u8>,
    out: StepOutputs,
    final_states: Vec<E::State>,
}

/// Mutable views of a contiguous range of instances: what one core works on.
struct Lanes<'a, S> {
    first: usize,
    states: &'a mut [S],
    meta: &'a mut [Meta],
    obs: &'a mut [f32],
    ring: &'a mut [u8],
    rewards: &'a mut [f32],
    terminated: &'a mut [u8],
    truncated: &'a mut [u8],
    final_states: &'a mut [S],
    final_obs: &'a mut [f32],
    final_meta: &'a mut [Meta],
    final_metric: &'a mut [f32],
    actions: &'a [f32],
}

impl<'a, S> Lanes<'a, S> {
    fn len(&self) -> usize {
        self.states.len()
    }

    /// Split after `n` instances; `od` floats of obs, `ad` of actions, `rb` ring bytes each.
    fn split(self, n: usize, od: usize, ad: usize, rb: usize) -> (Self, Self) {
        let (s0, s1) = self.states.split_at_mut(n);
        let (m0, m1) = self.meta.split_at_mut(n);
        let (o0, o1) = self.obs.split_at_mut((n * od).min(self.obs.len()));
        let (g0, g1) = self.ring.split_at_mut((n * rb).min(self.ring.len()));
        let (r0, r1) = self.rewards.split_at_mut(n);
        let (t0, t1) = self.terminated.split_at_mut(n);
        let (u0, u1) = self.truncated.split_at_mut(n);
        let (fs0, fs1) = self.final_states.split_at_mut(n);
        let (fo0, fo1) = self.final_obs.split_at_mut((n * od).min(self.final_obs.len()));
        let (fm0, fm1) = self.final_meta.split_at_mut(n);
        let (fx0, fx1) = self.final_metric.split_at_mut(n);
        let (a0, a1) = self.actions.split_at((n * ad).min(self.actions.len()));
        (
            Lanes {
                first: self.first,
                states: s0,
                meta: m0,
                obs: o0,
                ring: g0,
                rewards: r0,
                terminated: t0,
                truncated: u0,
                final_states: fs0,
                final_obs: fo0,
                final_meta: fm0,
                final_metric: fx0,
                actions: a0,
            },
            Lanes {
                first: self.first + n,
                states: s1,
                meta: m1,
                obs: o1,
                ring: g1,
                rewards: r1,
                terminated: t1,
                truncated: u1,
                final_states: fs1,
                final_obs: fo1,
                final_meta: fm1,
                final_metric: fx1,
                actions: a1,
            },
        )
    }
}

impl<E: Env> CpuVecEnv<E> {
    pub fn new(name: &str, params: E::Params, batch: BatchConfig) -> Result<Self> {
        let spec = BatchSpec::of::<E>(name, &params, batch)?;
        let n = batch.num_envs;
        let pixels = batch.obs.pixels();
        // Host floats per instance: the state observation, or the scalars of `pixels+state`.
        let obs_dim = if pixels { spec.scalar_names.len() } else { spec.obs_dim };
        let ring_len = if pixels { RING_BYTES as u128 * n as u128 } else { 0 };
        crate::memory::check_host_bytes("num_envs", &format!("the frame rings of {n} pixel instances"), ring_len)?;
        let ring_len = ring_len as usize;
        let mut env = Self {
            spec,
            params,
            states: vec![E::State::zeroed(); n],
            meta: vec![Meta::default(); n],
            ring: vec![0; ring_len],
            out: StepOutputs::new(n, obs_dim),
            final_states: vec![E::State::zeroed(); n],
        };
        env.reset()?;
        Ok(env)
    }

    pub fn params(&self) -> &E::Params {
        &self.params
    }
    pub fn states(&self) -> &[E::State] {
        &self.states
    }
    pub fn states_mut(&mut self) -> &mut [E::State] {
        &mut self.states
    }
    pub fn meta(&self) -> &[Meta] {
        &self.meta
    }
    pub fn meta_mut(&mut self) -> &mut [Meta] {
        &mut self.meta
    }
    /// The states that instances ended their last episode with.
    pub fn final_states(&self) -> &[E::State] {
        &self.final_states
    }
    /// Zero-copy pixel access: `[N, RING_SLOTS, 64, 64]` frames; instance `i`'s stack is
    /// `StackView(meta()[i].stack)`.
    pub fn frame_ring(&self) -> &[u8] {
        &self.ring
    }

    /// Instances per task below which splitting further does not pay.
    fn grain(&self) -> usize {
        if self.spec.batch.obs.pixels() { E::CPU_GRAIN.min(512) } else { E::CPU_GRAIN }
    }

    fn run_parallel(&mut self, actions: &[f32], pass: Pass) {
        let (od, ad, grain) = (self.spec.obs_dim, self.spec.space.dim(), self.grain());
        let pixels = self.spec.batch.obs.pixels();
        let rb = if pixels { RING_BYTES } else { 0 };
        let od = if pixels { self.spec.scalar_names.len() } else { od };
        let ctx = LaneCtx::<E> {
            params: &self.params,
            seed: self.spec.batch.seed,
            max_steps: self.spec.max_steps,
            repeat: self.spec.batch.action_repeat,
            od,
            ad,
            rb,
            stream: self.ring.len() >= STREAM_RING_BYTES,
        };
        let lanes = Lanes {
            first: 0,
            states: &mut self.states,
            meta: &mut self.meta,
            obs: &mut self.out.obs,
            ring: &mut self.ring,
            rewards: &mut self.out.rewards,
            terminated: &mut self.out.terminated,
            truncated: &mut self.out.truncated,
            final_states: &mut self.final_states,
            final_obs: &mut self.out.final_obs,
            final_meta: &mut self.out.final_meta,
            final_metric: &mut self.out.final_metric,
            actions,
        };
        fn go<E: Env>(ctx: &LaneCtx<E>, lanes: Lanes<'_, E::State>, grain: usize, pass: Pass) {
            if lanes.len() > grain {
                let half = lanes.len() / 2;
                let (a, b) = lanes.split(half, ctx.od, ctx.ad, ctx.rb);
                rayon::join(|| go(ctx, a, grain, pass), || go(ctx, b, grain, pass));
            } else {
                match pass {
                    Pass::Reset => ctx.reset_lanes(lanes),
                    Pass::Step => ctx.step_lanes::<false>(lanes),
                    Pass::StepHolding => ctx.step_lanes::<true>(lanes),
                }
                if ctx.stream {
                    stream_fence();
                }
            }
        }
        go(&ctx, lanes, grain, pass);
    }
}

/// What one parallel pass over the lanes does.
#[derive(Clone, Copy)]
enum Pass {
    Reset,
    Step,
    /// A step in which instances whose action starts with [`HOLD`] are left as they are.
    StepHolding,
}

/// Everything a lane needs besides its slices.
struct LaneCtx<'a, E: Env> {
    params: &'a E::Params,
    seed: u32,
    max_steps: u32,
    /// Physics steps per step (`BatchConfig::action_repeat`).
    repeat: u32,
    od: usize,
    ad: usize,
    rb: usize,
    /// Write frames with non-temporal stores ([`stream_frame`]): when the rings are larger
    /// than the caches, so that a frame would leave the cache before it is read.
    stream: bool,
}

impl<E: Env> LaneCtx<'_, E> {
    #[inline(always)]
    fn draw(&self, s: &E::State, ring: &mut [u8], view: StackView) {
        let slot = &mut ring[view.head() as usize * FRAME_PIXELS..(view.head() as usize + 1) * FRAME_PIXELS];
        if self.stream {
            let mut frame = FrameBuf([0; FRAME_PIXELS]);
            crate::render::rasterize(&E::draw(s, self.params), &mut frame.0);
            stream_frame(&frame, slot);
        } else {
            crate::render::rasterize(&E::draw(s, self.params), slot);
        }
    }

    /// The scalars of `pixels+state` (`od` of them; none in pixel mode).
    #[inline(always)]
    fn scalars(&self, s: &E::State, out: &mut [f32]) {
        if !out.is_empty() {
            E::scalars(s, self.params, out);
        }
    }

    fn reset_lanes(&self, l: Lanes<'_, E::State>) {
        for k in 0..l.len() {
            let i = (l.first + k) as u32;
            let s = &mut l.states[k];
            *s = E::reset(&mut Rng::new(episode_key(self.seed, i, 0), 0), self.params);
            l.meta[k] = Meta { episode: 0, t: 0, ep_return: 0.0, stack: StackView::START.0 };
            l.rewards[k] = 0.0;
            l.terminated[k] = 0;
            l.truncated[k] = 0;
            if self.rb > 0 {
                self.draw(s, &mut l.ring[k * self.rb..(k + 1) * self.rb], StackView::START);
                self.scalars(s, &mut l.obs[k * self.od..(k + 1) * self.od]);
            } else {
                E::observe(s, self.params, &mut l.obs[k * self.od..(k + 1) * self.od]);
            }
        }
    }

    fn step_lanes<const HOLDING: bool>(&self, l: Lanes<'_, E::State>) {
        if self.rb > 0 { self.step_lanes_mode::<true, HOLDING>(l) } else { self.step_lanes_mode::<false, HOLDING>(l) }
    }

    /// The step loop, compiled once per observation mode so the hot path has no mode test.
    ///
    /// Pass 1 steps every instance and writes its observation (or frame) as if nothing
    /// finished: a short loop without a data-dependent branch, which the CPU overlaps across
    /// instances (in state mode, for an env with [`Env::LANE_STEP`], [`lanes::LANES`] at a
    /// time in vector registers). Pass 2 visits only the finished instances (rare): it keeps
    /// what pass 1 wrote as the final observation, resets, and writes the new episode's first
    /// one. On the lane path pass 2 runs block by block, right after each block's pass 1 and
    /// only for the lanes that block reports finished (its data still in L1). `HOLDING`: an instance whose action starts with [`HOLD`] is left as it is (reward
    /// 0, not done, its observation or frame stack unchanged).
    #[inline(always)]
    fn step_lanes_mode<const PIXELS: bool, const HOLDING: bool>(&self, mut l: Lanes<'_, E::State>) {
        let simd = !PIXELS
            && !HOLDING
            && E::LANE_STEP
            && self.repeat == 1
            && self.ad <= lanes::MAX_ACTION_DIM
            && self.od <= lanes::MAX_OBS_DIM;
        let blocked = if simd { l.len() / lanes::LANES * lanes::LANES } else { 0 };
        if blocked > 0 {
            lanes::with_simd(
                #[inline(always)]
                || self.step_blocks(&mut l, blocked),
            );
        }
        // The one-at-a-time loop and the resets compiled for the widest vectors too: the
        // rasteriser's pixel loops vectorise.
        lanes::with_simd(
            #[inline(always)]
            || {
                self.step_each::<PIXELS, HOLDING>(&mut l, blocked);
                self.finish::<PIXELS>(&mut l, blocked);
            },
        );
    }

    /// Pass 1 for instances `0..end` (a multiple of [`lanes::LANES`]), a block at a time.
    #[inline(always)]
    fn step_blocks(&self, l: &mut Lanes<'_, E::State>, end: usize) {
        const L: usize = lanes::LANES;
        let (od, ad) = (self.od, self.ad);
        // The block loop reads the env's parameters from a copy on this stack frame: LLVM knows
        // a local is there to be read, so it may load a parameter that only one branch of a
        // step uses (a wall the rocket hit, a `||` chain) in every lane, as a vector. Read
        // through the shared reference it may not: AVX-512 code then uses a masked gather,
        // and AVX2 code, which has none LLVM uses, stayed scalar (cartpole's, lander's, moon's).
        let params = self.params.clone();
        for b in (0..end).step_by(L) {
            let c = lanes::BlockCtx {
                params: &params,
                seed: self.seed,
                max_steps: self.max_steps,
                first: (l.first + b) as u32,
                ad,
                od,
            };
            let block = lanes::Block {
                states: &mut l.states[b..b + L],
                meta: &mut l.meta[b..b + L],
                actions: &l.actions[b * ad..(b + L) * ad],
                rewards: &mut l.rewards[b..b + L],
                terminated: &mut l.terminated[b..b + L],
                truncated: &mut l.truncated[b..b + L],
                obs: &mut l.obs[b * od..(b + L) * od],
            };
            let mut done = lanes::step_block::<E>(&c, block);
            // The block's finished instances restart here, while its states, meta and
            // observations are still in L1, rather than in a second pass over the batch.
            while done != 0 {
                self.restart::<false>(l, b + done.trailing_zeros() as usize);
                done &= done - 1;
            }
        }
    }

    /// Pass 1 for instances `from..`, one at a time.
    #[inline(always)]
    fn step_each<const PIXELS: bool, const HOLDING: bool>(&self, l: &mut Lanes<'_, E::State>, from: usize) {
        let (od, ad, rb) = (self.od, self.ad, self.rb);
        let rows = l.states[from..]
            .iter_mut()
            .zip(l.meta[from..].iter_mut())
            .zip(l.rewards[from..].iter_mut())
            .zip(l.terminated[from..].iter_mut())
            .zip(l.truncated[from..].iter_mut())
            .zip(l.actions[from * ad..].chunks_exact(ad));
        for (k, (((((s, m), reward), term), trunc), action)) in rows.enumerate() {
            let k = from + k;
            if HOLDING && action[0].to_bits() == HOLD {
                (*reward, *term, *trunc) = (0.0, 0, 0);
                continue;
            }
            let i = (l.first + k) as u32;
            let (mut r, mut ended) = (0.0, false);
            for _ in 0..self.repeat {
                let mut rng = Rng::for_episode(self.seed, i, m.episode, m.t + 1);
                let out = E::step(s, action, &mut rng, self.params);
                m.t += 1;
                m.ep_return += out.reward;
                r += out.reward;
                ended = out.terminated;
                if ended || m.t >= self.max_steps {
                    break;
                }
            }
            *reward = r;
            *term = ended as u8;
            *trunc = (m.t >= self.max_steps) as u8;
            if PIXELS {
                let view = StackView(m.stack).push();
                self.draw(s, &mut l.ring[k * rb..(k + 1) * rb], view);
                m.stack = view.0;
                self.scalars(s, &mut l.obs[k * od..(k + 1) * od]);
            } else {
                E::observe(s, self.params, &mut l.obs[k * od..(k + 1) * od]);
            }
        }
    }

    /// Pass 2 for instances `from..` (the blocks restart theirs in [`Self::step_blocks`]):
    /// the finished instances' final observations, then their resets.
    #[inline(always)]
    fn finish<const PIXELS: bool>(&self, l: &mut Lanes<'_, E::State>, from: usize) {
        let n = l.states.len();
        let flags = |f: &[u8], k: usize| u64::from_ne_bytes(f[k..k + 8].try_into().unwrap());
        let mut k = from;
        while k < n {
            // Eight instances' flags at a time: most steps finish few episodes.
            if k + 8 <= n && flags(l.terminated, k) | flags(l.truncated, k) == 0 {
                k += 8;
                continue;
            }
            if l.terminated[k] | l.truncated[k] != 0 {
                self.restart::<PIXELS>(l, k);
            }
            k += 1;
        }
    }

    /// Keep instance `k`'s final state, meta and observation, and start its next episode.
    #[inline(always)]
    fn restart<const PIXELS: bool>(&self, l: &mut Lanes<'_, E::State>, k: usize) {
        let (od, rb) = (self.od, self.rb);
        let i = (l.first + k) as u32;
        let (s, m) = (&mut l.states[k], &mut l.meta[k]);
        l.final_states[k] = *s;
        l.final_meta[k] = *m;
        l.final_metric[k] = E::metric(s);
        m.episode += 1;
        m.t = 0;
        m.ep_return = 0.0;
        *s = E::reset(&mut Rng::new(episode_key(self.seed, i, m.episode), 0), self.params);
        if PIXELS {
            let view = StackView(m.stack).restart();
            self.draw(s, &mut l.ring[k * rb..(k + 1) * rb], view);
            m.stack = view.0;
            if od > 0 {
                l.final_obs[k * od..(k + 1) * od].copy_from_slice(&l.obs[k * od..(k + 1) * od]);
                self.scalars(s, &mut l.obs[k * od..(k + 1) * od]);
            }
        } else {
            l.final_obs[k * od..(k + 1) * od].copy_from_slice(&l.obs[k * od..(k + 1) * od]);
            E::observe(s, self.params, &mut l.obs[k * od..(k + 1) * od]);
        }
    }
}

/// Draw `states` into `out` `[N, 64, 64]` with the CPU reference rasteriser (both cores).
pub(crate) fn draw_frames<E: Env>(states: &[E::State], params: &E::Params, out: &mut [u8]) -> Result<()> {
    if out.len() != states.len() * FRAME_PIXELS {
        return Err(Error::Shape {
            what: "frame buffer".into(),
            expected: format!("[{}, 64, 64] = {} bytes", states.len(), states.len() * FRAME_PIXELS),
            got: format!("{} bytes", out.len()),
        });
    }
    use rayon::prelude::*;
    out.par_chunks_mut(FRAME_PIXELS)
        .zip(states.par_iter())
        .with_min_len(64)
        .for_each(|(frame, s)| crate::render::rasterize(&E::draw(s, params), frame));
    Ok(())
}

/// Write `states`' state observations (`E::observe`) into `out` `[N, obs_dim]`.
pub(crate) fn observe_states<E: Env>(states: &[E::State], params: &E::Params, out: &mut [f32]) -> Result<()> {
    let od = E::obs_dim(params);
    if out.len() != states.len() * od {
        return Err(Error::Shape {
            what: "state observation buffer".into(),
            expected: format!("[{}, {od}] = {} floats", states.len(), states.len() * od),
            got: format!("{} floats", out.len()),
        });
    }
    out.chunks_exact_mut(od).zip(states).for_each(|(o, s)| E::observe(s, params, o));
    Ok(())
}

impl<E: Env> VecEnv for CpuVecEnv<E> {
    fn spec(&self) -> &BatchSpec {
        &self.spec
    }
    fn describe(&self) -> String {
        format!("cpu ({} threads)", rayon::current_num_threads())
    }

    fn reset(&mut self) -> Result<()> {
        self.run_parallel(&[], Pass::Reset);
        Ok(())
    }

    fn reset_with_options(&mut self, options: &serde_json::Map<String, serde_json::Value>) -> Result<()> {
        let seed = self.spec.batch.seed;
        let states = (0..self.states.len())
            .map(|i| E::reset_from_options(options, &mut Rng::new(episode_key(seed, i as u32, 0), 0), &self.params))
            .collect::<Result<Vec<_>>>()?;
        self.reset()?;
        let od = self.out.obs.len() / self.states.len();
        for (i, s) in states.into_iter().enumerate() {
            self.states[i] = s;
            if self.spec.batch.obs.pixels() {
                let head = StackView(self.meta[i].stack).head() as usize;
                let slot = &mut self.ring[i * RING_BYTES + head * FRAME_PIXELS..][..FRAME_PIXELS];
                crate::render::rasterize(&E::draw(&self.states[i], &self.params), slot);
                if od > 0 {
                    E::scalars(&self.states[i], &self.params, &mut self.out.obs[i * od..(i + 1) * od]);
                }
            } else {
                E::observe(&self.states[i], &self.params, &mut self.out.obs[i * od..(i + 1) * od]);
            }
        }
        Ok(())
    }

    fn reseed(&mut self, seed: u32) {
        self.spec.batch.seed = seed;
    }

    fn step(&mut self, actions: &[f32]) -> Result<()> {
        check_actions(&self.spec.space, self.spec.batch.num_envs, actions)?;
        self.run_parallel(actions, Pass::Step);
        Ok(())
    }

    fn step_holding(&mut self, actions: &[f32], hold: &[u8]) -> Result<()> {
        let a = hold_actions(&self.spec.space, self.spec.batch.num_envs, actions, hold)?;
        self.run_parallel(&a, Pass::StepHolding);
        Ok(())
    }

    fn frames_into(&self, out: &mut [u8]) -> Result<()> {
        draw_frames::<E>(&self.states, &self.params, out)
    }

    fn state_obs_into(&self, out: &mut [f32]) -> Result<()> {
        observe_states::<E>(&self.states, &self.params, out)
    }

    fn outputs(&self) -> &StepOutputs {
        &self.out
    }

    fn pixels_into(&self, out: &mut [u8]) -> Result<()> {
        let n = self.spec.batch.num_envs;
        let stack_bytes = STACK * FRAME_PIXELS;
        if !self.spec.batch.obs.pixels() {
            return Err(Error::invalid("obs", "pixels were asked for, but this batch runs in state mode"));
        }
        if out.len() != n * stack_bytes {
            return Err(Error::Shape {
                what: "pixel buffer".into(),
                expected: format!("[{n}, 4, 64, 64] = {} bytes", n * stack_bytes),
                got: format!("{} bytes", out.len()),
            });
        }
        use rayon::prelude::*;
        out.par_chunks_mut(stack_bytes)
            .zip(self.ring.par_chunks(RING_BYTES))
            .zip(self.meta.par_iter())
            .with_min_len(256)
            .for_each(|((o, r), m)| StackView(m.stack).gather(r, o));
        Ok(())
    }

    fn final_pixels_into(&self, i: usize, out: &mut [u8]) -> Result<()> {
        if !self.spec.batch.obs.pixels() {
            return Err(Error::invalid("obs", "final pixels were asked for, but this batch runs in state mode"));
        }
        if out.len() != STACK * FRAME_PIXELS || i >= self.spec.batch.num_envs {
            return Err(Error::Shape {
                what: "final pixel buffer".into(),
                expected: format!("16384 bytes for an instance < {}", self.spec.batch.num_envs),
                got: format!("{} bytes for instance {i}", out.len()),
            });
        }
        StackView(self.meta[i].stack).final_stack().gather(&self.ring[i * RING_BYTES..(i + 1) * RING_BYTES], out);
        Ok(())
    }
}
