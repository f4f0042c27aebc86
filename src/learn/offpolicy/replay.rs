//! The replay buffer of the off-policy learners (SAC, DQN), sized for a whole batch: each
//! batch step adds one transition per instance, `[slot, instance]` in a ring of
//! `buffer_size / num_envs` slots.
//!
//! State observations are stored as floats, the observation and the next one (the final
//! observation where an episode ended, so that a truncated episode bootstraps from it).
//!
//! Pixel observations are stored as u8 and **each 64x64 frame once**: every instance has a
//! ring of frames holding its episodes' frames in order (the reset frame, then one new frame
//! per step, the final one included), and a transition keeps the index of its observation's
//! newest frame and how many earlier frames of its episode exist (0-3). The stack of four is
//! rebuilt at sampling time, padded with the episode's first frame as the env pads it; the
//! next observation's stack is the same window one frame later. A 1M-transition pixel
//! buffer takes about 4.3 GiB instead of the 30.5 GiB of two stacks per transition. An episode
//! adds one frame more than it has steps (its reset frame), so the frame ring has an eighth
//! more room than the transition ring; where very short episodes overrun even that, the
//! oldest transitions whose frames were overwritten are skipped by the sampler.
//!
//! Sampling is uniform over the transitions held, from the caller's seeded RNG.
//!
//! n-step returns ([`Replay::set_returns`], Stable-Baselines3's `n_steps`): a sampled
//! transition's reward is the discounted sum of up to `n` rewards of its episode, from it on,
//! and its next observation the one after the last of them; the sum stops early where the
//! episode ended (terminated: no bootstrap; truncated: bootstrap from the final observation)
//! or at the newest transition held. Each sample carries the discount of its bootstrap,
//! `gamma^m` for the `m` rewards summed. With `n = 1` this is the one-step transition.
//!
//! `pixels+state` observations store their frames as pixel ones do, and beside each frame
//! the scalars the batch gave with it: a sample's row is its stack then the scalars of its
//! newest frame (the next observation's likewise).
//!
//! On a GPU learner the frames are also kept on the device ([`Replay::keep_frames_on`],
//! `offpolicy::mirror`): each batch step uploads the frames it added, and a minibatch's stacks
//! are gathered there ([`Replay::minibatch`]); the host ring stays the buffer's record (what
//! `replay.bin` saves and restores), and the minibatches are the host sampler's exactly.

use crate::error::{Error, Result};
use crate::learn::nets::PIXEL_OBS;
use crate::learn::offpolicy::mirror::FrameMirror;
use crate::learn::run::checkpoint::LearnerState;
use crate::render::{FRAME_PIXELS as FRAME, STACK};
use burn::prelude::*;
use rand::RngExt;
use rand::rngs::StdRng;

/// What the observations are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObsKind {
    /// State vectors of this many floats.
    State(usize),
    /// `[4, 64, 64]` u8 stacks.
    Pixels,
    /// Stacks and this many scalars after each (`pixels+state`).
    Hybrid(usize),
}

/// A sampled minibatch, as floats the networks take (pixels as 0..255).
#[derive(Clone, Debug, Default)]
pub struct HostSample {
    pub obs: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// `[b, action_dim]`: env actions (a discrete action as its index).
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    /// 1 where the episode terminated (truncations bootstrap: 0).
    pub terminated: Vec<f32>,
    /// The discount of the next observation's value: `gamma^m`, `m` the rewards summed.
    pub discounts: Vec<f32>,
}

enum Store {
    State { dim: usize, obs: Vec<f32>, next: Vec<f32> },
    Frames(Box<Frames>),
}

struct Frames {
    /// Frames per instance.
    ring: usize,
    /// `[ring, n, FRAME]`.
    frames: Vec<u8>,
    /// Scalars per frame (`pixels+state`; 0 for pixels alone), and `[ring, n, k]` of them:
    /// those of the observation whose newest frame that is.
    k: usize,
    scalars: Vec<f32>,
    /// Frames written per instance (absolute count).
    written: Vec<u64>,
    /// Per transition: absolute index of its observation's newest frame, and how many earlier
    /// frames of its episode there are (at most 3).
    last: Vec<u64>,
    back: Vec<u8>,
    /// The current observation of each instance, as (newest frame, earlier frames).
    cur: Vec<(u64, u8)>,
    /// The frames on the learner's device, and the rows written since they were last updated.
    mirror: Option<FrameMirror>,
    dirty: Vec<usize>,
}

impl Frames {
    fn append(&mut self, i: usize, n: usize, frame: &[u8], scalars: &[f32]) -> u64 {
        let idx = self.written[i];
        let row = self.row(i, n, idx);
        self.frames[row * FRAME..(row + 1) * FRAME].copy_from_slice(frame);
        let k = self.k;
        self.scalars[row * k..(row + 1) * k].copy_from_slice(&scalars[..k]);
        self.written[i] += 1;
        if self.mirror.is_some() {
            self.dirty.push(row);
        }
        idx
    }

    /// The ring row of instance `i`'s frame `idx`.
    fn row(&self, i: usize, n: usize, idx: u64) -> usize {
        (idx % self.ring as u64) as usize * n + i
    }

    fn frame(&self, i: usize, n: usize, idx: u64) -> &[u8] {
        let row = self.row(i, n, idx);
        &self.frames[row * FRAME..(row + 1) * FRAME]
    }

    /// Bring the device's frames up to date with the host ring.
    fn sync(&mut self) {
        let Some(mirror) = &mut self.mirror else { return };
        let rows = std::mem::take(&mut self.dirty);
        let frames = &self.frames;
        mirror.write(&rows, |r| &frames[r * FRAME..(r + 1) * FRAME])
    }

    /// Whether every frame transition `k` (instance `i`) needs is still in the ring.
    fn alive(&self, k: usize, i: usize) -> bool {
        let oldest = self.last[k] - self.back[k] as u64;
        oldest + self.ring as u64 >= self.written[i]
    }

    /// The frames of the stack whose newest frame is `newest`, in an episode whose first frame
    /// is `start` (padded with it, as the env pads), oldest first.
    fn stack_frames(newest: u64, start: u64) -> [u64; STACK] {
        std::array::from_fn(|s| (newest + s as u64).saturating_sub(STACK as u64 - 1).max(start))
    }

    /// Transition `k`'s instance, its observation's newest frame and its episode's first.
    fn of(&self, k: usize, n: usize) -> (usize, u64, u64) {
        let last = self.last[k];
        (k % n, last, last - self.back[k] as u64)
    }

    /// That stack as floats, then its newest frame's scalars.
    fn stack_into(&self, i: usize, n: usize, newest: u64, start: u64, out: &mut Vec<f32>) {
        for idx in Self::stack_frames(newest, start) {
            out.extend(self.frame(i, n, idx).iter().map(|&p| p as f32));
        }
        let (k, row) = (self.k, self.row(i, n, newest));
        out.extend_from_slice(&self.scalars[row * k..(row + 1) * k]);
    }
}

/// A sampled minibatch as the learners take it: the observations as tensors (`obs` on the
/// learner's device, `next_obs` on it without autodiff: targets are not differentiated).
pub struct Minibatch {
    pub obs: Tensor<2>,
    pub next_obs: Tensor<2>,
    /// `[b, action_dim]`: env actions (a discrete action as its index).
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    /// 1 where the episode terminated (truncations bootstrap: 0).
    pub terminated: Vec<f32>,
    /// The discount of `next_obs`'s value: `gamma^m`, `m` the rewards summed.
    pub discounts: Vec<f32>,
}

/// The buffer.
pub struct Replay {
    n: usize,
    slots: usize,
    /// Next slot to write; slots written (at most `slots`).
    pos: usize,
    len: usize,
    action_dim: usize,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<u8>,
    /// 1 where the episode ended at the transition (terminated or truncated), or where the
    /// run was cut there (a resume starts new episodes): n-step sums stop there.
    ended: Vec<u8>,
    /// n-step returns: rewards summed per sample, and their discount.
    n_steps: usize,
    gamma: f32,
    store: Store,
}

impl Replay {
    /// Bytes a buffer of `buffer_size` transitions over `n` instances takes.
    pub fn bytes_for(buffer_size: usize, n: usize, obs: ObsKind, action_dim: usize) -> u128 {
        let slots = buffer_size.div_ceil(n.max(1)) as u128;
        let n = n as u128;
        let per = 4 * action_dim as u128 + 4 + 1;
        match obs {
            ObsKind::State(d) => slots * n * (per + 8 * d as u128),
            ObsKind::Pixels => slots * n * (per + 9) + Self::ring(slots as usize) as u128 * n * FRAME as u128,
            ObsKind::Hybrid(k) => {
                Self::bytes_for(buffer_size, n as usize, ObsKind::Pixels, action_dim)
                    + Self::ring(slots as usize) as u128 * n * 4 * k as u128
            }
        }
    }

    fn ring(slots: usize) -> usize {
        slots + slots / 8 + 2 * STACK
    }

    /// A buffer of at least `buffer_size` transitions (a whole number of batch steps), or an
    /// error naming `field` when it cannot fit in the memory available.
    pub fn new(field: &str, buffer_size: usize, n: usize, obs: ObsKind, action_dim: usize) -> Result<Self> {
        if n == 0 || buffer_size < n {
            return Err(Error::invalid(field, format!("{buffer_size}; expected at least num_envs = {n} transitions")));
        }
        let bytes = Self::bytes_for(buffer_size, n, obs, action_dim);
        crate::memory::check_host_bytes(field, &format!("a replay buffer of {buffer_size} transitions"), bytes)?;
        let slots = buffer_size.div_ceil(n);
        let store = match obs {
            ObsKind::State(dim) => {
                Store::State { dim, obs: vec![0.0; slots * n * dim], next: vec![0.0; slots * n * dim] }
            }
            ObsKind::Pixels | ObsKind::Hybrid(_) => {
                let ring = Self::ring(slots);
                let k = if let ObsKind::Hybrid(k) = obs { k } else { 0 };
                Store::Frames(Box::new(Frames {
                    ring,
                    frames: vec![0; ring * n * FRAME],
                    k,
                    scalars: vec![0.0; ring * n * k],
                    written: vec![0; n],
                    last: vec![0; slots * n],
                    back: vec![0; slots * n],
                    cur: vec![(0, 0); n],
                    mirror: None,
                    dirty: Vec::new(),
                }))
            }
        };
        Ok(Self {
            n,
            slots,
            pos: 0,
            len: 0,
            action_dim,
            actions: vec![0.0; slots * n * action_dim],
            rewards: vec![0.0; slots * n],
            terminated: vec![0; slots * n],
            ended: vec![0; slots * n],
            n_steps: 1,
            gamma: 1.0,
            store,
        })
    }

    /// Sample n-step returns: up to `n_steps` rewards per sample, discounted by `gamma` (the
    /// learner's). A new buffer sums one reward with discount 1.
    pub fn set_returns(&mut self, n_steps: usize, gamma: f32) {
        self.n_steps = n_steps.max(1);
        self.gamma = gamma;
    }

    /// Transitions it holds at most.
    pub fn capacity(&self) -> usize {
        self.slots * self.n
    }

    /// Transitions it holds now.
    pub fn len(&self) -> usize {
        self.len * self.n
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bytes it takes.
    pub fn bytes(&self) -> u128 {
        Self::bytes_for(self.capacity(), self.n, self.kind(), self.action_dim)
    }

    /// What it stores.
    pub fn kind(&self) -> ObsKind {
        match &self.store {
            Store::State { dim, .. } => ObsKind::State(*dim),
            Store::Frames(f) if f.k > 0 => ObsKind::Hybrid(f.k),
            Store::Frames(_) => ObsKind::Pixels,
        }
    }

    /// Floats per observation row of a sample.
    fn width(&self) -> usize {
        match &self.store {
            Store::State { dim, .. } => *dim,
            Store::Frames(f) => PIXEL_OBS + f.k,
        }
    }

    /// One line for the start of a run.
    pub fn describe(&self) -> String {
        let how = match &self.store {
            Store::State { .. } => "state floats, observation and next observation".to_string(),
            Store::Frames(f) if f.k > 0 => {
                format!("u8 frames stored once, {} per instance, each with its {} scalars", f.ring, f.k)
            }
            Store::Frames(f) => format!("u8 frames stored once, {} per instance", f.ring),
        };
        let device = match &self.store {
            Store::Frames(f) if f.mirror.is_some() => format!(
                ", and its frames, {}, on the learner's device (minibatches gathered there)",
                crate::memory::human(FrameMirror::bytes(f.frames.len() / FRAME))
            ),
            _ => String::new(),
        };
        format!(
            "replay buffer: {} transitions ({} per instance; {how}): {} of host memory{device}",
            self.capacity(),
            self.slots,
            crate::memory::human(self.bytes())
        )
    }

    /// Keep a pixel buffer's frames on `device` too, from now on (the frames held so far are
    /// copied there), so that [`Replay::minibatch`] gathers stacks there. State buffers:
    /// nothing to do (a minibatch of state floats is small).
    pub fn keep_frames_on(&mut self, device: &Device) {
        self.keep_frames_in_chunks(device, None)
    }

    /// As [`Replay::keep_frames_on`], with chunks of `chunk_rows` frames on the device (tests).
    /// A `pixels+state` buffer samples on the host (its rows carry scalars the device's
    /// frame gather does not).
    pub fn keep_frames_in_chunks(&mut self, device: &Device, chunk_rows: Option<usize>) {
        if let Store::Frames(f) = &mut self.store
            && f.k == 0
        {
            let rows = f.frames.len() / FRAME;
            f.mirror = Some(match chunk_rows {
                Some(c) => FrameMirror::with_chunk_rows(rows, device, c),
                None => FrameMirror::new(rows, device),
            });
            f.dirty = (0..rows).collect();
            f.sync();
        }
    }

    /// Pixel buffers: the batch's current stacks `[n, 4 * 64 * 64]` (and `pixels+state`'s
    /// scalars `[n, k]`; empty without) start episodes (at the start of a run, or of a
    /// resumed one). State buffers: nothing to do.
    pub fn begin_pixels(&mut self, stacks: &[u8], scalars: &[f32]) {
        let n = self.n;
        if let Store::Frames(f) = &mut self.store {
            let k = f.k;
            for i in 0..n {
                let newest = &stacks[i * PIXEL_OBS + (STACK - 1) * FRAME..(i + 1) * PIXEL_OBS];
                let idx = f.append(i, n, newest, &scalars[i * k..(i + 1) * k]);
                f.cur[i] = (idx, 0);
            }
            f.sync();
        }
    }

    fn common(&mut self, actions: &[f32], rewards: &[f32], terminated: &[u8], ended: &[u8]) -> usize {
        let (n, ad, slot) = (self.n, self.action_dim, self.pos);
        self.actions[slot * n * ad..(slot + 1) * n * ad].copy_from_slice(actions);
        self.rewards[slot * n..(slot + 1) * n].copy_from_slice(rewards);
        self.terminated[slot * n..(slot + 1) * n].copy_from_slice(terminated);
        self.ended[slot * n..(slot + 1) * n].copy_from_slice(ended);
        self.pos = (slot + 1) % self.slots;
        self.len = (self.len + 1).min(self.slots);
        slot
    }

    /// One batch step of state transitions: `obs` the observations acted on, `next` what
    /// followed (the final observation where an episode ended), `[n, dim]` each; `ended` 1
    /// where an episode ended (terminated or truncated).
    pub fn push_state(
        &mut self,
        obs: &[f32],
        next: &[f32],
        actions: &[f32],
        rewards: &[f32],
        terminated: &[u8],
        ended: &[u8],
    ) {
        let slot = self.common(actions, rewards, terminated, ended);
        let n = self.n;
        if let Store::State { dim, obs: o, next: x } = &mut self.store {
            let r = slot * n * *dim..(slot + 1) * n * *dim;
            o[r.clone()].copy_from_slice(obs);
            x[r].copy_from_slice(next);
        }
    }

    /// One batch step of pixel transitions: `stacks` the batch's stacks after the step
    /// `[n, 4 * 64 * 64]` (a reset stack where an episode ended) and `scalars` their
    /// `pixels+state` scalars `[n, k]` (empty without), `finals` the final stacks and
    /// scalars of the instances whose episodes ended.
    pub fn push_pixels(
        &mut self,
        stacks: &[u8],
        scalars: &[f32],
        finals: &[(usize, Vec<u8>, Vec<f32>)],
        actions: &[f32],
        rewards: &[f32],
        terminated: &[u8],
    ) {
        let mut ends = vec![0u8; self.n];
        for (i, _, _) in finals {
            ends[*i] = 1;
        }
        let slot = self.common(actions, rewards, terminated, &ends);
        let n = self.n;
        let Store::Frames(f) = &mut self.store else { return };
        let newest = |stack: &[u8]| stack[(STACK - 1) * FRAME..STACK * FRAME].to_vec();
        let mut ended = vec![None; n];
        for (i, s, x) in finals {
            ended[*i] = Some((newest(s), x));
        }
        let k = f.k;
        for (i, end) in ended.into_iter().enumerate() {
            let (last, back) = f.cur[i];
            f.last[slot * n + i] = last;
            f.back[slot * n + i] = back;
            let stack = &stacks[i * PIXEL_OBS..(i + 1) * PIXEL_OBS];
            let sc = &scalars[i * k..(i + 1) * k];
            match end {
                // The final frame closes the transition's next observation; the reset frame
                // starts the next episode.
                Some((final_frame, final_scalars)) => {
                    f.append(i, n, &final_frame, final_scalars);
                    let idx = f.append(i, n, &newest(stack), sc);
                    f.cur[i] = (idx, 0);
                }
                None => {
                    let idx = f.append(i, n, &newest(stack), sc);
                    f.cur[i] = (idx, (back + 1).min(STACK as u8 - 1));
                }
            }
        }
        f.sync();
    }

    /// `batch` transitions drawn uniformly from the ones held: their indices.
    fn draw(&self, batch: usize, rng: &mut StdRng) -> Vec<usize> {
        let n = self.n;
        if self.len == 0 {
            return Vec::new();
        }
        (0..batch)
            .map(|_| {
                let mut k = rng.random_range(0..self.len * n);
                if let Store::Frames(f) = &self.store {
                    // Skip transitions whose frames were overwritten (rare: see the module docs);
                    // the newest transition of an instance is always whole.
                    let mut tries = 0;
                    while !f.alive(k, k % n) && tries < 64 {
                        k = rng.random_range(0..self.len * n);
                        tries += 1;
                    }
                    if !f.alive(k, k % n) {
                        k = (self.pos + self.slots - 1) % self.slots * n + k % n;
                    }
                }
                k
            })
            .collect()
    }

    /// Transition `k`'s n-step return: the summed discounted rewards, whether the episode
    /// terminated within them, the discount of the bootstrap, and the last transition summed
    /// (whose next observation is the sample's).
    fn n_step(&self, k: usize) -> (f32, u8, f32, usize) {
        let (n, slots) = (self.n, self.slots);
        let (slot, i) = (k / n, k % n);
        let newest = (self.pos + slots - 1) % slots;
        // Transitions of this instance after `k` that are held.
        let ahead = (newest + slots - slot) % slots;
        let (mut ret, mut discount, mut last) = (0.0f32, 1.0f32, k);
        for j in 0..self.n_steps.min(ahead + 1) {
            last = (slot + j) % slots * n + i;
            ret += discount * self.rewards[last];
            discount *= self.gamma;
            if self.terminated[last] == 1 {
                return (ret, 1, discount, last);
            }
            if self.ended[last] == 1 {
                break;
            }
        }
        (ret, 0, discount, last)
    }

    /// Transitions `ks`' actions, n-step rewards, terminal flags and discounts into `b`, and
    /// the transitions whose next observations are the samples'.
    fn fill_scalars(&self, ks: &[usize], b: &mut HostSample) -> Vec<usize> {
        let ad = self.action_dim;
        let mut ends = Vec::with_capacity(ks.len());
        for &k in ks {
            b.actions.extend_from_slice(&self.actions[k * ad..(k + 1) * ad]);
            let (ret, term, discount, last) = self.n_step(k);
            b.rewards.push(ret);
            b.terminated.push(term as f32);
            b.discounts.push(discount);
            ends.push(last);
        }
        ends
    }

    /// `batch` transitions drawn uniformly from the ones held, on the host.
    pub fn sample(&self, batch: usize, rng: &mut StdRng) -> HostSample {
        let ks = self.draw(batch, rng);
        let mut b = HostSample::default();
        let ends = self.fill_scalars(&ks, &mut b);
        let n = self.n;
        match &self.store {
            Store::State { dim, obs, next } => {
                for (&k, &e) in ks.iter().zip(&ends) {
                    b.obs.extend_from_slice(&obs[k * dim..(k + 1) * dim]);
                    b.next_obs.extend_from_slice(&next[e * dim..(e + 1) * dim]);
                }
            }
            Store::Frames(f) => {
                b.obs.reserve(ks.len() * (PIXEL_OBS + f.k));
                b.next_obs.reserve(ks.len() * (PIXEL_OBS + f.k));
                for (&k, &e) in ks.iter().zip(&ends) {
                    let (i, last, start) = f.of(k, n);
                    f.stack_into(i, n, last, start, &mut b.obs);
                    let (i, last, start) = f.of(e, n);
                    f.stack_into(i, n, last + 1, start, &mut b.next_obs);
                }
            }
        }
        b
    }

    /// `batch` transitions drawn as [`Replay::sample`] draws them (the same ones for the same
    /// RNG), their observations as tensors on `device`: gathered on the device where the
    /// frames are kept there ([`Replay::keep_frames_on`]), else uploaded from the host sample.
    pub fn minibatch(&self, batch: usize, rng: &mut StdRng, device: &Device) -> Minibatch {
        let width = self.width();
        let upload = |v: Vec<f32>| {
            let b = v.len() / width.max(1);
            Tensor::<2>::from_data(TensorData::new(v, [b, width]), device)
        };
        let mirrored = match &self.store {
            Store::Frames(f) => f.mirror.as_ref().map(|m| (&**f, m)),
            Store::State { .. } => None,
        };
        let Some((f, mirror)) = mirrored else {
            let b = self.sample(batch, rng);
            return Minibatch {
                obs: upload(b.obs),
                next_obs: upload(b.next_obs).inner(),
                actions: b.actions,
                rewards: b.rewards,
                terminated: b.terminated,
                discounts: b.discounts,
            };
        };
        let ks = self.draw(batch, rng);
        let mut s = HostSample::default();
        let ends = self.fill_scalars(&ks, &mut s);
        let n = self.n;
        // Rows of every sample's stack, then of every sample's next stack.
        let mut rows = Vec::with_capacity(2 * STACK * ks.len());
        for (next, from) in [(0, &ks), (1, &ends)] {
            for &k in from {
                let (i, last, start) = f.of(k, n);
                rows.extend(Frames::stack_frames(last + next, start).map(|idx| f.row(i, n, idx)));
            }
        }
        let b = ks.len();
        let both = mirror.gather(&rows).reshape([2, b, PIXEL_OBS]);
        let obs = both.clone().narrow(0, 0, 1).reshape([b, PIXEL_OBS]);
        let next_obs = both.narrow(0, 1, 1).reshape([b, PIXEL_OBS]);
        Minibatch {
            obs: if device.is_autodiff() { obs.autodiff() } else { obs },
            next_obs,
            actions: s.actions,
            rewards: s.rewards,
            terminated: s.terminated,
            discounts: s.discounts,
        }
    }

    /// The buffer as checkpoint parts (`replay.bin`, written beside `checkpoint.bin`).
    pub fn to_state(&self) -> LearnerState {
        let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let mut parts = vec![
            ("actions".to_string(), f32s(&self.actions)),
            ("rewards".to_string(), f32s(&self.rewards)),
            ("terminated".to_string(), self.terminated.clone()),
            ("ended".to_string(), self.ended.clone()),
        ];
        let mut state = serde_json::json!({
            "num_envs": self.n, "slots": self.slots, "pos": self.pos, "len": self.len, "action_dim": self.action_dim,
        });
        match &self.store {
            Store::State { dim, obs, next } => {
                state["obs_dim"] = (*dim).into();
                parts.push(("obs".into(), f32s(obs)));
                parts.push(("next_obs".into(), f32s(next)));
            }
            Store::Frames(f) => {
                state["ring"] = f.ring.into();
                state["written"] = serde_json::json!(f.written);
                parts.push(("frames".into(), f.frames.clone()));
                parts.push(("last".into(), f.last.iter().flat_map(|x| x.to_le_bytes()).collect()));
                parts.push(("back".into(), f.back.clone()));
                if f.k > 0 {
                    state["scalars"] = f.k.into();
                    parts.push(("scalars".into(), f32s(&f.scalars)));
                }
            }
        }
        LearnerState { state, parts }
    }

    /// Restore a buffer from [`Replay::to_state`] into this one (same size and kind), checking
    /// every part's size; `path` names the file in errors.
    pub fn restore(&mut self, s: &LearnerState, path: &std::path::Path) -> Result<()> {
        let bad = |m: String| Error::Config(format!("{}: {m}", path.display()));
        let get = |k: &str| s.state[k].as_u64().map(|v| v as usize).ok_or_else(|| bad(format!("no `{k}`")));
        let (n, slots, ad) = (get("num_envs")?, get("slots")?, get("action_dim")?);
        if (n, slots, ad) != (self.n, self.slots, self.action_dim) {
            return Err(bad(format!(
                "a buffer of {slots} slots x {n} envs (action dim {ad}); the config makes {} x {} (action dim {})",
                self.slots, self.n, self.action_dim
            )));
        }
        let (pos, len) = (get("pos")?, get("len")?);
        if pos >= slots || len > slots {
            return Err(bad(format!("position {pos} / length {len} past {slots} slots")));
        }
        let part = |k: &str, bytes: usize| -> Result<&[u8]> {
            let p = s.part(k, path)?;
            if p.len() != bytes {
                return Err(bad(format!("part `{k}` has {} bytes, expected {bytes}", p.len())));
            }
            Ok(p)
        };
        let floats = |p: &[u8]| p.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        self.actions = floats(part("actions", self.actions.len() * 4)?);
        self.rewards = floats(part("rewards", self.rewards.len() * 4)?);
        self.terminated = part("terminated", self.terminated.len())?.to_vec();
        // A file of a version that did not keep episode ends: the terminations are the ends
        // it knows (one-step samples do not read them).
        self.ended = match s.parts.iter().any(|(k, _)| k == "ended") {
            true => part("ended", self.ended.len())?.to_vec(),
            false => self.terminated.clone(),
        };
        match &mut self.store {
            Store::State { dim, obs, next } => {
                if get("obs_dim")? != *dim {
                    return Err(bad(format!("observations of {} floats, expected {dim}", get("obs_dim")?)));
                }
                *obs = floats(part("obs", obs.len() * 4)?);
                *next = floats(part("next_obs", next.len() * 4)?);
            }
            Store::Frames(f) => {
                if get("ring")? != f.ring {
                    return Err(bad(format!("a frame ring of {}, expected {}", get("ring")?, f.ring)));
                }
                let written: Vec<u64> =
                    serde_json::from_value(s.state["written"].clone()).map_err(|e| bad(format!("`written`: {e}")))?;
                if written.len() != n {
                    return Err(bad(format!("`written` has {} entries, expected {n}", written.len())));
                }
                let frames = part("frames", f.frames.len())?.to_vec();
                let last: Vec<u64> = part("last", f.last.len() * 8)?
                    .chunks_exact(8)
                    .map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                    .collect();
                let back = part("back", f.back.len())?.to_vec();
                let k = s.state["scalars"].as_u64().unwrap_or(0) as usize;
                if k != f.k {
                    return Err(bad(format!("{k} scalars per frame, expected {} (env.obs changed?)", f.k)));
                }
                let scalars = if k > 0 { floats(part("scalars", f.scalars.len() * 4)?) } else { Vec::new() };
                // Every held transition's frames must lie below what was written.
                for k in 0..len * n {
                    if last[k] + 1 >= written[k % n] || back[k] >= STACK as u8 || back[k] as u64 > last[k] {
                        return Err(bad(format!("transition {k} points past its instance's frames")));
                    }
                }
                f.frames = frames;
                f.scalars = scalars;
                f.last = last;
                f.back = back;
                f.written = written;
                if f.mirror.is_some() {
                    f.dirty = (0..f.frames.len() / FRAME).collect();
                    f.sync();
                }
            }
        }
        self.pos = pos;
        self.len = len;
        // The run goes on with new episodes: the newest transitions end theirs.
        if len > 0 {
            let newest = (pos + slots - 1) % slots;
            self.ended[newest * n..(newest + 1) * n].fill(1);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// One instance's transitions in order: (observation, next observation, reward,
    /// terminated, episode ended).
    type Seq<O> = Vec<(O, O, f32, u8, u8)>;

    /// `pixels+state`: each sampled row is a stack followed by the scalars the batch gave with
    /// that observation (the final observation's where an episode ended), for the observation
    /// and the next one; a restore keeps them, and a pixel-only file is refused.
    #[test]
    fn hybrid_rows_carry_the_scalars_of_their_observation() {
        let (n, k) = (2, 2);
        let frame = |v: u8| vec![v; FRAME];
        let stacks = |v: &[u8]| v.iter().flat_map(|&x| (0..STACK).flat_map(move |_| frame(x))).collect::<Vec<u8>>();
        // Observation t of instance i: frames of byte 10 t + i, scalars (t, i); an episode ends
        // at every third step, its final observation's scalars (-t, i).
        let sc = |t: usize| (0..n).flat_map(|i| [t as f32, i as f32]).collect::<Vec<f32>>();
        let mut rb = Replay::new("x.buffer_size", 40, n, ObsKind::Hybrid(k), 1).unwrap();
        assert_eq!(rb.kind(), ObsKind::Hybrid(2));
        rb.begin_pixels(&stacks(&[0, 1]), &sc(0));
        for t in 1..15usize {
            let end = t % 3 == 0;
            let finals: Vec<(usize, Vec<u8>, Vec<f32>)> = if end {
                (0..n).map(|i| (i, stacks(&[(10 * t + i) as u8 | 0x80]), vec![-(t as f32), i as f32])).collect()
            } else {
                Vec::new()
            };
            let px: Vec<u8> = (0..n).map(|i| (10 * t + i) as u8).collect();
            rb.push_pixels(&stacks(&px), &sc(t), &finals, &[0.0, 0.0], &[t as f32; 2], &[end as u8; 2]);
        }
        let b = rb.sample(64, &mut StdRng::seed_from_u64(1));
        let row = PIXEL_OBS + k;
        assert_eq!(b.obs.len(), 64 * row);
        for j in 0..64 {
            let (o, x) = (&b.obs[j * row..(j + 1) * row], &b.next_obs[j * row..(j + 1) * row]);
            let t = b.rewards[j] as usize;
            let i = o[row - 1] as usize;
            assert_eq!(o[PIXEL_OBS..], [(t - 1) as f32, i as f32], "sample {j}: the observation acted on");
            assert_eq!(o[PIXEL_OBS - 1] as usize, 10 * (t - 1) + i, "its newest frame");
            let want = if t.is_multiple_of(3) { [-(t as f32), i as f32] } else { [t as f32, i as f32] };
            assert_eq!(x[PIXEL_OBS..], want, "sample {j}: the next observation (final where it ended)");
        }
        let mut again = Replay::new("x.buffer_size", 40, n, ObsKind::Hybrid(k), 1).unwrap();
        again.restore(&rb.to_state(), std::path::Path::new("replay.bin")).unwrap();
        assert_eq!(again.sample(64, &mut StdRng::seed_from_u64(1)).next_obs, b.next_obs);
        let mut pixels = Replay::new("x.buffer_size", 40, n, ObsKind::Pixels, 1).unwrap();
        let e = pixels.restore(&rb.to_state(), std::path::Path::new("replay.bin")).unwrap_err().to_string();
        assert!(e.contains("2 scalars per frame, expected 0"), "{e}");
    }

    /// A fake pixel batch: instance `i`'s frame at time `t` is filled with a byte that
    /// encodes (i, t); episodes end where `ends(i, t)`. Stacks are built as the env builds
    /// them (padded with the episode's first frame), and every sampled stack must be one of
    /// the stacks the batch really showed.
    #[test]
    fn pixel_stacks_rebuilt_from_single_frames_equal_the_batch_stacks() {
        let n = 3;
        let code = |i: usize, t: usize| (1 + i * 80 + t % 80) as u8;
        let frame = |v: u8| (0..FRAME).map(|p| v.wrapping_add((p % 251) as u8)).collect::<Vec<u8>>();
        let ends = |i: usize, t: usize| (t + i) % (5 + i) == 4;
        let mut rb = Replay::new("x.buffer_size", 60, n, ObsKind::Pixels, 1).unwrap();
        // The same buffer with its frames on a device from the start, in chunks of 7 frames
        // (so that a minibatch spans several).
        let device = Device::flex();
        let mut on_device = Replay::new("x.buffer_size", 60, n, ObsKind::Pixels, 1).unwrap();
        on_device.keep_frames_in_chunks(&device, Some(7));
        // Per instance, the frames of its current episode.
        let mut eps: Vec<Vec<u8>> = (0..n).map(|i| vec![code(i, 0)]).collect();
        let stack_of = |ep: &Vec<u8>| {
            let k = ep.len();
            (0..STACK).flat_map(|s| frame(ep[(k + s).saturating_sub(STACK).min(k - 1)])).collect::<Vec<u8>>()
        };
        let cat = |v: Vec<Vec<u8>>| v.concat();
        rb.begin_pixels(&cat(eps.iter().map(stack_of).collect()), &[]);
        on_device.begin_pixels(&cat(eps.iter().map(stack_of).collect()), &[]);
        // Every (obs, next) pair the batch showed, with its reward.
        let mut truth: Vec<(Vec<u8>, Vec<u8>, f32, u8)> = Vec::new();
        // Per instance, its transitions in order, with where its episodes ended.
        let mut seqs: Vec<Seq<Vec<u8>>> = vec![Vec::new(); n];
        for t in 1..40 {
            let mut finals = Vec::new();
            let mut terms = vec![0u8; n];
            let rewards: Vec<f32> = (0..n).map(|i| (t * 10 + i) as f32).collect();
            let before: Vec<Vec<u8>> = eps.iter().map(stack_of).collect();
            for i in 0..n {
                eps[i].push(code(i, t));
                if ends(i, t) {
                    finals.push((i, stack_of(&eps[i]), Vec::new()));
                    terms[i] = (t % 2) as u8;
                    truth.push((before[i].clone(), stack_of(&eps[i]), rewards[i], terms[i]));
                    eps[i] = vec![code(i, t + 1) ^ 0x80];
                } else {
                    truth.push((before[i].clone(), stack_of(&eps[i]), rewards[i], 0));
                }
                let (o, x, r, d) = truth[truth.len() - 1].clone();
                seqs[i].push((o, x, r, d, ends(i, t) as u8));
            }
            rb.push_pixels(&cat(eps.iter().map(stack_of).collect()), &[], &finals, &vec![1.0; n], &rewards, &terms);
            on_device.push_pixels(
                &cat(eps.iter().map(stack_of).collect()),
                &[],
                &finals,
                &vec![1.0; n],
                &rewards,
                &terms,
            );
        }
        assert_eq!(rb.len(), 60, "full: 20 slots x 3");
        let mut rng = StdRng::seed_from_u64(3);
        let b = rb.sample(200, &mut rng);
        let px = |v: &[f32]| v.iter().map(|&x| x as u8).collect::<Vec<u8>>();
        for j in 0..200 {
            let (o, x) =
                (px(&b.obs[j * PIXEL_OBS..(j + 1) * PIXEL_OBS]), px(&b.next_obs[j * PIXEL_OBS..(j + 1) * PIXEL_OBS]));
            let hit = truth.iter().find(|(to, tx, r, _)| *to == o && *tx == x && *r == b.rewards[j]);
            let (_, _, _, term) = hit.unwrap_or_else(|| panic!("sample {j} is no transition the batch showed"));
            assert_eq!(*term as f32, b.terminated[j]);
        }
        // Only the last 20 batch steps are held: no reward of the first 19 is sampled.
        assert!(b.rewards.iter().all(|&r| r >= 200.0), "{:?}", b.rewards);
        // The minibatches gathered on the device are the host's, sample for sample.
        let floats = |t: Tensor<2>| t.into_data().try_to_vec::<f32>().unwrap();
        let same_as_host = |buffer: &Replay, what: &str| {
            let m = buffer.minibatch(200, &mut StdRng::seed_from_u64(3), &device);
            assert_eq!(m.obs.dims(), [200, PIXEL_OBS], "{what}");
            assert!(floats(m.obs) == b.obs && floats(m.next_obs) == b.next_obs, "{what}: the host's stacks");
            assert_eq!(
                (m.rewards, m.terminated, m.actions),
                (b.rewards.clone(), b.terminated.clone(), b.actions.clone())
            );
        };
        same_as_host(&on_device, "frames kept on the device from the start");
        // Kept there from later on: the frames held so far are copied over.
        let mut late = Replay::new("x.buffer_size", 60, n, ObsKind::Pixels, 1).unwrap();
        late.restore(&rb.to_state(), std::path::Path::new("replay.bin")).unwrap();
        late.keep_frames_in_chunks(&device, Some(64));
        same_as_host(&late, "frames copied to the device after a restore, in one chunk");
        // Restored into a buffer whose frames are on the device: they follow.
        let mut restored = Replay::new("x.buffer_size", 60, n, ObsKind::Pixels, 1).unwrap();
        restored.keep_frames_in_chunks(&device, Some(5));
        restored.restore(&rb.to_state(), std::path::Path::new("replay.bin")).unwrap();
        same_as_host(&restored, "a restore into frames kept on the device");
        // A host buffer's minibatch is its sample, uploaded.
        let m = rb.minibatch(200, &mut StdRng::seed_from_u64(3), &device);
        assert!(floats(m.obs) == b.obs && floats(m.next_obs) == b.next_obs);
        // 3-step samples: the sums of the episodes' rewards and the stacks after them, on the
        // host and gathered on the device alike. The last 20 of 39 batch steps are held.
        rb.set_returns(3, 0.5);
        on_device.set_returns(3, 0.5);
        let b3 = rb.sample(200, &mut StdRng::seed_from_u64(4));
        let mut discounts = std::collections::BTreeSet::new();
        for j in 0..200 {
            let (o, x) =
                (px(&b3.obs[j * PIXEL_OBS..(j + 1) * PIXEL_OBS]), px(&b3.next_obs[j * PIXEL_OBS..(j + 1) * PIXEL_OBS]));
            let got = (x, b3.rewards[j], b3.terminated[j] as u8, b3.discounts[j]);
            let ok = (0..n)
                .flat_map(|i| (19..seqs[i].len()).map(move |t| (i, t)))
                .filter(|&(i, t)| seqs[i][t].0 == o)
                .any(|(i, t)| n_step_truth(&seqs[i][19..], t - 19, 3, 0.5) == got);
            assert!(ok, "sample {j} (reward {}, discount {}) is no 3-step sum the batch showed", got.1, got.3);
            discounts.insert(b3.discounts[j].to_bits());
        }
        assert_eq!(discounts.len(), 3, "sums of 1, 2 and 3 rewards: {discounts:?}");
        let m = on_device.minibatch(200, &mut StdRng::seed_from_u64(4), &device);
        assert!(m.rewards == b3.rewards && m.discounts == b3.discounts && m.terminated == b3.terminated);
        assert!(floats(m.obs) == b3.obs && floats(m.next_obs) == b3.next_obs, "the device's 3-step stacks");
        rb.set_returns(1, 1.0);
        // A save and restore gives the same samples.
        let state = rb.to_state();
        let mut again = Replay::new("x.buffer_size", 60, n, ObsKind::Pixels, 1).unwrap();
        again.restore(&state, std::path::Path::new("replay.bin")).unwrap();
        let b2 = again.sample(200, &mut StdRng::seed_from_u64(3));
        assert_eq!((b2.obs == b.obs, b2.next_obs == b.next_obs, b2.rewards == b.rewards), (true, true, true));
        // Another size is refused, naming the file.
        let mut other = Replay::new("x.buffer_size", 90, n, ObsKind::Pixels, 1).unwrap();
        let e = other.restore(&state, std::path::Path::new("replay.bin")).unwrap_err().to_string();
        assert!(e.contains("replay.bin") && e.contains("slots"), "{e}");
    }

    #[test]
    fn frames_are_stored_once_and_an_oversized_buffer_is_refused() {
        // 1M pixel transitions: about 4.3 GiB, not the 30.5 GiB of two u8 stacks each.
        let b = Replay::bytes_for(1_000_000, 16, ObsKind::Pixels, 1) as f64 / (1u64 << 30) as f64;
        assert!(b > 4.0 && b < 4.6, "{b} GiB");
        let e = Replay::new("sac.buffer_size", 1 << 40, 16, ObsKind::Pixels, 1).err().unwrap().to_string();
        assert!(e.contains("sac.buffer_size") && e.contains("available"), "{e}");
        let e = Replay::new("dqn.buffer_size", 3, 8, ObsKind::State(4), 1).err().unwrap().to_string();
        assert!(e.contains("dqn.buffer_size") && e.contains("num_envs"), "{e}");
    }

    #[test]
    fn state_transitions_come_back_whole() {
        let mut rb = Replay::new("x", 8, 2, ObsKind::State(2), 2).unwrap();
        for t in 0..6 {
            let t = t as f32;
            rb.push_state(
                &[t, t, t + 0.5, t + 0.5],
                &[t + 1.0, t + 1.0, -t, -t],
                &[t, 1.0, t, 2.0],
                &[t, t + 0.5],
                &[0, 1],
                &[0, 1],
            );
        }
        assert_eq!((rb.len(), rb.capacity()), (8, 8));
        let b = rb.sample(64, &mut StdRng::seed_from_u64(1));
        for j in 0..64 {
            let (o, x, a, r, d) = (
                &b.obs[2 * j..2 * j + 2],
                &b.next_obs[2 * j..2 * j + 2],
                &b.actions[2 * j..2 * j + 2],
                b.rewards[j],
                b.terminated[j],
            );
            if a[1] == 1.0 {
                assert_eq!((o[0], x[0], r, d), (a[0], a[0] + 1.0, a[0], 0.0));
            } else {
                assert_eq!((o[0], x[0], r, d), (a[0] + 0.5, -a[0], a[0] + 0.5, 1.0));
            }
            assert!(a[0] >= 2.0, "only the last 4 steps are held");
        }
    }

    /// The n-step sample of transition `t` of one instance's transitions in order
    /// `(obs, next, reward, terminated, ended)`, as the buffer must give it: (next observation,
    /// summed reward, terminated, discount).
    fn n_step_truth<O: Clone>(seq: &[(O, O, f32, u8, u8)], t: usize, n: usize, gamma: f32) -> (O, f32, u8, f32) {
        let (mut ret, mut discount) = (0.0f32, 1.0f32);
        let end = (t + n).min(seq.len());
        for (j, (_, next, r, term, ended)) in seq.iter().enumerate().take(end).skip(t) {
            ret += discount * r;
            discount *= gamma;
            if *term == 1 {
                return (next.clone(), ret, 1, discount);
            }
            if *ended == 1 || j + 1 == end {
                return (next.clone(), ret, 0, discount);
            }
        }
        unreachable!("t = {t} past the sequence")
    }

    /// State transitions of two instances (episodes of 4 and 5 steps, ending alternately
    /// terminated and truncated), sampled with 3-step returns: every sample is its
    /// transition's sum, stopped where the episode ended or the held transitions end; a resume
    /// cuts the sums at the transitions it restored.
    #[test]
    fn n_step_samples_sum_their_episodes_rewards_and_stop_at_its_end() {
        let (n, gamma, steps) = (2, 0.5f32, 3);
        let mut seqs: Vec<Seq<Vec<f32>>> = vec![Vec::new(); n];
        let mut rb = Replay::new("x", 24, n, ObsKind::State(1), 1).unwrap();
        rb.set_returns(steps, gamma);
        let mut obs: Vec<f32> = (0..n).map(|i| (i * 1000) as f32).collect();
        let push = |rb: &mut Replay, seqs: &mut Vec<Seq<Vec<f32>>>, obs: &mut Vec<f32>, t: usize, ends: bool| {
            let (mut next, mut after, mut rewards, mut terms, mut ended) =
                (vec![0.0; n], vec![0.0; n], vec![], vec![], vec![]);
            for i in 0..n {
                let end = ends && (t + 2 * i) % (4 + i) == 3;
                let term = (end && t.is_multiple_of(2)) as u8;
                next[i] = obs[i] + 1.0;
                // A reset observation no final one equals.
                after[i] = if end { (i * 1000 + 500 + t) as f32 + 0.5 } else { next[i] };
                rewards.push((t * 10 + i) as f32);
                terms.push(term);
                ended.push(end as u8);
                seqs[i].push((vec![obs[i]], vec![next[i]], rewards[i], term, end as u8));
            }
            rb.push_state(obs, &next, &vec![0.0; n], &rewards, &terms, &ended);
            *obs = after;
        };
        for t in 0..30 {
            push(&mut rb, &mut seqs, &mut obs, t, true);
        }
        // 12 slots: the last 12 batch steps are held.
        let check = |rb: &Replay, seqs: &[Seq<Vec<f32>>], from: usize| {
            let b = rb.sample(300, &mut StdRng::seed_from_u64(5));
            let mut discounts = std::collections::BTreeSet::new();
            for j in 0..300 {
                let (i, t) = (0..n)
                    .flat_map(|i| (from..seqs[i].len()).map(move |t| (i, t)))
                    .find(|&(i, t)| seqs[i][t].0[0] == b.obs[j])
                    .unwrap_or_else(|| panic!("sample {j}: no held transition observes {}", b.obs[j]));
                let (next, ret, term, discount) = n_step_truth(&seqs[i][from..], t - from, steps, gamma);
                assert_eq!(
                    (b.next_obs[j], b.rewards[j], b.terminated[j], b.discounts[j]),
                    (next[0], ret, term as f32, discount),
                    "sample {j}: instance {i}, step {t}"
                );
                discounts.insert(discount.to_bits());
            }
            // Sums of 1, 2 and 3 rewards were all drawn.
            assert_eq!(discounts.len(), 3, "{discounts:?}");
        };
        check(&rb, &seqs, 18);
        // A resumed run starts new episodes: the restored newest transitions end their sums.
        let mut again = Replay::new("x", 24, n, ObsKind::State(1), 1).unwrap();
        again.set_returns(steps, gamma);
        again.restore(&rb.to_state(), std::path::Path::new("replay.bin")).unwrap();
        for s in seqs.iter_mut() {
            s.last_mut().unwrap().4 = 1;
        }
        let mut obs: Vec<f32> = (0..n).map(|i| (i * 1000 + 900) as f32).collect();
        for t in 30..33 {
            push(&mut again, &mut seqs, &mut obs, t, false);
        }
        check(&again, &seqs, 21);
    }
}
