//! `GpuVecEnv<E>`: N instances of env `E` in GPU buffers. Pipelines, bind group and buffers
//! are created once; a step uploads the actions, dispatches `step_main` (and `render_main`
//! in pixel mode) and, when readback is on, copies the outputs back into host mirrors so
//! that the [`VecEnv`] getters behave exactly as on the CPU.

use crate::envs::{ActionSpace, Env, ObsMode};
use crate::error::{Error, Result};
use crate::render::{FRAME_PIXELS, RING_SLOTS, STACK, StackView};
use crate::sim::context::{GpuContext, align4};
use crate::sim::device::{DeviceBatch, DeviceFrames};
use crate::sim::outputs::{Meta, StepOutputs};
use crate::sim::vec_env::{BatchConfig, BatchSpec, VecEnv, check_actions};
use bytemuck::{Pod, Zeroable};
use std::sync::Arc;

/// Mirror of `shaders/sim/batch.wgsl` `Batch` (a uniform: 48 bytes, a multiple of 16).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable, serde::Serialize)]
pub struct BatchUniform {
    pub num_envs: u32,
    pub seed: u32,
    pub max_steps: u32,
    pub obs_dim: u32,
    pub act_dim: u32,
    /// n of Discrete(n), 0 for a Box.
    pub act_discrete: u32,
    pub act_low: f32,
    pub act_high: f32,
    pub pixels: u32,
    pub rand_seed: u32,
    /// Added to the instance index in RNG keys (a batch can be a slice of a larger one).
    pub index_base: u32,
    /// Physics steps per step (`BatchConfig::action_repeat`).
    pub action_repeat: u32,
}
const _: () = assert!(std::mem::size_of::<BatchUniform>() == 48);

const WORKGROUP: u32 = 64;
/// Words of one instance's frame ring.
const RING_WORDS: u64 = (RING_SLOTS * FRAME_PIXELS / 4) as u64;

struct Buffers {
    params: wgpu::Buffer,
    batch: wgpu::Buffer,
    states: wgpu::Buffer,
    meta: wgpu::Buffer,
    actions: wgpu::Buffer,
    obs: wgpu::Buffer,
    rewards: wgpu::Buffer,
    flags: wgpu::Buffer,
    final_states: wgpu::Buffer,
    final_obs: wgpu::Buffer,
    final_meta: wgpu::Buffer,
    ring: wgpu::Buffer,
}

/// Per-step copies of a step's outputs, `capacity` steps long, read back in one transfer
/// (`begin_deferred` / `end_deferred`).
struct Deferred {
    /// Between `begin_deferred` and `end_deferred` (the buffers are kept for the next).
    active: bool,
    capacity: usize,
    steps: usize,
    rewards: wgpu::Buffer,
    flags: wgpu::Buffer,
    final_meta: wgpu::Buffer,
    final_states: wgpu::Buffer,
    obs: wgpu::Buffer,
    final_obs: wgpu::Buffer,
}

struct Pipelines {
    reset: wgpu::ComputePipeline,
    step: wgpu::ComputePipeline,
    render: wgpu::ComputePipeline,
    random_actions: wgpu::ComputePipeline,
}

/// N instances of env `E` on the GPU.
pub struct GpuVecEnv<E: Env> {
    ctx: Arc<GpuContext>,
    spec: BatchSpec,
    params: E::Params,
    uniform: BatchUniform,
    buf: Buffers,
    pipes: Pipelines,
    bind: wgpu::BindGroup,
    readback: bool,
    // Host mirrors of the last step's outputs (filled when readback is on).
    out: StepOutputs,
    flags: Vec<u32>,
    final_states: Vec<E::State>,
    deferred: Option<Deferred>,
}

/// The shader's per-instance flags (bit 0 terminated, bit 1 truncated) into `out`, with the
/// env metric of each instance that finished (from its final state).
fn unpack_flags<E: Env>(out: &mut StepOutputs, flags: &[u32], final_states: &[E::State]) {
    for (i, f) in flags.iter().enumerate() {
        out.terminated[i] = (f & 1) as u8;
        out.truncated[i] = ((f >> 1) & 1) as u8;
        if f & 3 != 0 {
            out.final_metric[i] = E::metric(&final_states[i]);
        }
    }
}

/// Split `groups` workgroups over x and y so that neither exceeds `max`.
fn dispatch_dims(groups: u32, max: u32) -> (u32, u32) {
    let x = groups.clamp(1, max);
    (x, groups.div_ceil(x).max(1))
}

impl<E: Env> GpuVecEnv<E> {
    pub fn new(ctx: Arc<GpuContext>, name: &str, params: E::Params, batch: BatchConfig) -> Result<Self> {
        let n = batch.num_envs;
        if n == 0 {
            return Err(Error::invalid("num_envs", "0; expected >= 1"));
        }
        if E::WGSL.is_empty() {
            return Err(Error::invalid("backend", format!("gpu: {name} has no GPU port yet; use the cpu backend")));
        }
        let space = E::action_space(&params);
        let obs_dim = E::obs_dim(&params);
        let pixels = batch.obs.pixels();
        let dev = &ctx.device;
        let limits = dev.limits();
        let (act_low, act_high, act_discrete) = match &space {
            ActionSpace::Discrete(k) => (0.0, *k as f32, *k),
            ActionSpace::Box { low, high } => (low[0], high[0], 0),
        };
        let uniform = BatchUniform {
            num_envs: u32::try_from(n)
                .map_err(|_| Error::invalid("num_envs", format!("{n}; the GPU backend takes at most {}", u32::MAX)))?,
            seed: batch.seed,
            max_steps: E::max_episode_steps(&params),
            obs_dim: obs_dim as u32,
            act_dim: space.dim() as u32,
            act_discrete,
            act_low,
            act_high,
            pixels: pixels as u32,
            rand_seed: batch.seed ^ 0x9E37_79B9,
            index_base: 0,
            action_repeat: batch.action_repeat,
        };

        // Every buffer must fit the device's binding limit: say which and by how much.
        let state_bytes = std::mem::size_of::<E::State>() as u64;
        let od = if pixels { 0 } else { obs_dim as u64 };
        let sizes = [
            ("states", n as u64 * state_bytes),
            ("obs", n as u64 * od * 4),
            ("frame ring", if pixels { n as u64 * RING_WORDS * 4 } else { 0 }),
            ("actions", n as u64 * space.dim() as u64 * 4),
        ];
        let max_bind = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
        for (what, bytes) in sizes {
            if bytes > max_bind {
                let per = (bytes / n as u64).max(1);
                return Err(Error::invalid(
                    "num_envs",
                    format!(
                        "{n} instances need a {bytes}-byte {what} buffer, over this device's limit of {max_bind} bytes ({}); use at most {} instances per batch",
                        ctx.info.name,
                        max_bind / per
                    ),
                ));
            }
        }
        let groups = (n as u32).div_ceil(WORKGROUP);
        let max_dim = limits.max_compute_workgroups_per_dimension;
        if (groups as u64) > (max_dim as u64) * (max_dim as u64)
            || (pixels && (n as u64) > (max_dim as u64) * (max_dim as u64))
        {
            return Err(Error::invalid(
                "num_envs",
                format!("{n} instances exceed the dispatch limit of {max_dim} x {max_dim} workgroups"),
            ));
        }

        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        let make = |label: &str, bytes: u64| {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: align4(bytes.max(4)),
                usage,
                mapped_at_creation: false,
            })
        };
        let words: Vec<u32> = super::words::to_words(&params)
            .map_err(|e| Error::Gpu(format!("params of {name}: {e}")))?
            .iter()
            .map(|w| w.bits)
            .collect();
        let params_buf = make("params", 4 * words.len() as u64);
        ctx.queue.write_buffer(&params_buf, 0, bytemuck::cast_slice(&words));
        let batch_buf = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("batch"),
            size: std::mem::size_of::<BatchUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ctx.queue.write_buffer(&batch_buf, 0, bytemuck::bytes_of(&uniform));
        let meta_bytes = std::mem::size_of::<Meta>() as u64;
        let buf = Buffers {
            params: params_buf,
            batch: batch_buf,
            states: make("states", n as u64 * state_bytes),
            meta: make("meta", n as u64 * meta_bytes),
            actions: make("actions", n as u64 * space.dim() as u64 * 4),
            obs: make("obs", n as u64 * od * 4),
            rewards: make("rewards", n as u64 * 4),
            flags: make("flags", n as u64 * 4),
            final_states: make("final_states", n as u64 * state_bytes),
            final_obs: make("final_obs", n as u64 * od * 4),
            final_meta: make("final_meta", n as u64 * meta_bytes),
            ring: make("ring", if pixels { n as u64 * RING_WORDS * 4 } else { 4 }),
        };

        let source = crate::shaders::compose(E::WGSL, E::SCENE_SHAPES, E::OBS_MAX, &E::wgsl_consts());
        let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(E::NAME),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let entry = crate::sim::context::buffer_entry;
        let rw = wgpu::BufferBindingType::Storage { read_only: false };
        let mut entries = vec![
            entry(0, wgpu::BufferBindingType::Storage { read_only: true }),
            entry(1, wgpu::BufferBindingType::Uniform),
        ];
        entries.extend((2..12).map(|b| entry(b, rw)));
        let layout =
            dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("batch"), entries: &entries });
        let all = [
            &buf.params,
            &buf.batch,
            &buf.states,
            &buf.meta,
            &buf.actions,
            &buf.obs,
            &buf.rewards,
            &buf.flags,
            &buf.final_states,
            &buf.final_obs,
            &buf.final_meta,
            &buf.ring,
        ];
        let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("batch"),
            layout: &layout,
            entries: &all
                .iter()
                .enumerate()
                .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() })
                .collect::<Vec<_>>(),
        });
        let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("batch"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipe = |entry: &str| {
            dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pl),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let pipes = Pipelines {
            reset: pipe("reset_main"),
            step: pipe("step_main"),
            render: pipe("render_main"),
            random_actions: pipe("random_actions_main"),
        };
        ctx.wait().map_err(|e| Error::Gpu(format!("building the {name} pipelines: {e}")))?;

        let spec = BatchSpec::of::<E>(name, &params, batch)?;
        // Host outputs: the state observations, or in `pixels+state` mode the scalars,
        // which the host computes from the states it reads back (the shaders write none).
        let host_od = if pixels { spec.scalar_names.len() } else { od as usize };
        let mut env = Self {
            ctx,
            spec,
            params,
            uniform,
            buf,
            pipes,
            bind,
            readback: true,
            out: StepOutputs::new(n, host_od),
            flags: vec![0; n],
            final_states: vec![E::State::zeroed(); n],
            deferred: None,
        };
        env.reset()?;
        Ok(env)
    }

    pub fn params(&self) -> &E::Params {
        &self.params
    }

    /// Key the RNG as `(seed, index_base + i, episode)` from now on.
    pub fn set_rng_key(&mut self, seed: u32, index_base: u32) {
        self.uniform.seed = seed;
        self.uniform.index_base = index_base;
        self.ctx.queue.write_buffer(&self.buf.batch, 0, bytemuck::bytes_of(&self.uniform));
    }

    /// The outputs of the last step as read back: (final states, final obs).
    pub fn final_states(&self) -> &[E::State] {
        &self.final_states
    }

    fn n(&self) -> usize {
        self.spec.batch.num_envs
    }

    fn pass(&self, enc: &mut wgpu::CommandEncoder, pipe: &wgpu::ComputePipeline, per_instance_groups: bool) {
        let max = self.ctx.device.limits().max_compute_workgroups_per_dimension;
        let groups = if per_instance_groups { self.n() as u32 } else { (self.n() as u32).div_ceil(WORKGROUP) };
        let (x, y) = dispatch_dims(groups, max);
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
        pass.set_pipeline(pipe);
        pass.set_bind_group(0, &self.bind, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Encode one step (and its frames in pixel mode); with `random`, actions are drawn on
    /// the device first.
    fn encode_step(&self, enc: &mut wgpu::CommandEncoder, random: bool) {
        if random {
            self.pass(enc, &self.pipes.random_actions, false);
        }
        self.pass(enc, &self.pipes.step, false);
        if self.spec.batch.obs.pixels() {
            self.pass(enc, &self.pipes.render, true);
        }
    }

    /// Read the instances' states and bookkeeping.
    pub fn download_states(&self) -> Result<(Vec<E::State>, Vec<Meta>)> {
        let n = self.n();
        let mut states = vec![E::State::zeroed(); n];
        let mut meta = vec![Meta::default(); n];
        self.ctx.read_many(&mut [
            (&self.buf.states, 0, bytemuck::cast_slice_mut(&mut states)),
            (&self.buf.meta, 0, bytemuck::cast_slice_mut(&mut meta)),
        ])?;
        Ok((states, meta))
    }

    /// Overwrite the instances' states and bookkeeping (parity tests start both backends
    /// from the same arbitrary states this way).
    pub fn upload_states(&mut self, states: &[E::State], meta: &[Meta]) -> Result<()> {
        let n = self.n();
        if states.len() != n || meta.len() != n {
            return Err(Error::Shape {
                what: "states / meta".into(),
                expected: format!("{n} each"),
                got: format!("{} / {}", states.len(), meta.len()),
            });
        }
        self.ctx.queue.write_buffer(&self.buf.states, 0, bytemuck::cast_slice(states));
        self.ctx.queue.write_buffer(&self.buf.meta, 0, bytemuck::cast_slice(meta));
        self.ctx.wait()
    }

    /// Draw each instance's current state into its ring head, as a step's render pass does
    /// (parity tests draw uploaded states this way; a pixel batch only).
    pub fn draw_heads(&mut self) -> Result<()> {
        if !self.spec.batch.obs.pixels() {
            return Err(Error::invalid("obs", "frames were asked for, but this batch runs in state mode"));
        }
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        self.pass(&mut enc, &self.pipes.render, true);
        self.ctx.queue.submit([enc.finish()]);
        self.ctx.wait()
    }

    /// Read the whole frame ring `[N, 5, 64, 64]` and each instance's ring position.
    pub fn download_ring(&self) -> Result<(Vec<u8>, Vec<Meta>)> {
        if !self.spec.batch.obs.pixels() {
            return Err(Error::invalid("obs", "pixels were asked for, but this batch runs in state mode"));
        }
        let n = self.n();
        let mut ring = vec![0u8; n * RING_SLOTS * FRAME_PIXELS];
        let mut meta = vec![Meta::default(); n];
        self.ctx.read_many(&mut [
            (&self.buf.ring, 0, &mut ring[..]),
            (&self.buf.meta, 0, bytemuck::cast_slice_mut(&mut meta)),
        ])?;
        Ok((ring, meta))
    }

    /// Bytes per step of each deferred output, in [`Deferred`]'s field order.
    fn output_bytes(&self) -> [u64; 6] {
        let n = self.n() as u64;
        let od = if self.spec.batch.obs.pixels() { 0 } else { self.spec.obs_dim as u64 };
        let state = std::mem::size_of::<E::State>() as u64;
        let meta = std::mem::size_of::<Meta>() as u64;
        [n * 4, n * 4, n * meta, n * state, n * od * 4, n * od * 4]
    }

    /// Submit a step encoded into `enc`: its outputs are logged on the device (deferred),
    /// read back (readback on) or left where they are.
    fn submit_step(&mut self, mut enc: wgpu::CommandEncoder) -> Result<()> {
        self.encode_step(&mut enc, false);
        if let Some(d) = self.deferred.as_ref().filter(|d| d.active) {
            if d.steps == d.capacity {
                return Err(Error::invalid(
                    "deferred steps",
                    format!("more than the {} steps begin_deferred was given", d.capacity),
                ));
            }
            let b = &self.buf;
            let srcs = [&b.rewards, &b.flags, &b.final_meta, &b.final_states, &b.obs, &b.final_obs];
            let dsts = [&d.rewards, &d.flags, &d.final_meta, &d.final_states, &d.obs, &d.final_obs];
            for ((src, dst), bytes) in srcs.iter().zip(dsts).zip(self.output_bytes()) {
                if bytes > 0 {
                    enc.copy_buffer_to_buffer(src, 0, dst, d.steps as u64 * bytes, bytes);
                }
            }
        }
        self.ctx.queue.submit([enc.finish()]);
        if let Some(d) = self.deferred.as_mut().filter(|d| d.active) {
            d.steps += 1;
            return self.ctx.check();
        }
        if self.readback { self.read_outputs() } else { self.ctx.check() }
    }

    fn read_outputs(&mut self) -> Result<()> {
        let hybrid = self.spec.batch.obs == ObsMode::Hybrid;
        let mut states = vec![E::State::zeroed(); if hybrid { self.n() } else { 0 }];
        let Self { ctx, buf, out, flags, final_states, params, .. } = self;
        let (obs, final_obs): (&mut [f32], &mut [f32]) =
            if hybrid { (&mut [], &mut []) } else { (&mut out.obs[..], &mut out.final_obs[..]) };
        ctx.read_many(&mut [
            (&buf.obs, 0, bytemuck::cast_slice_mut(obs)),
            (&buf.rewards, 0, bytemuck::cast_slice_mut(&mut out.rewards[..])),
            (&buf.flags, 0, bytemuck::cast_slice_mut(&mut flags[..])),
            (&buf.final_obs, 0, bytemuck::cast_slice_mut(final_obs)),
            (&buf.final_meta, 0, bytemuck::cast_slice_mut(&mut out.final_meta[..])),
            (&buf.final_states, 0, bytemuck::cast_slice_mut(&mut final_states[..])),
            (&buf.states, 0, bytemuck::cast_slice_mut(&mut states[..])),
        ])?;
        unpack_flags::<E>(out, flags, final_states);
        if hybrid {
            let k = self.spec.scalar_names.len();
            for (i, s) in states.iter().enumerate() {
                E::scalars(s, params, &mut out.obs[i * k..(i + 1) * k]);
                if out.done(i) {
                    E::scalars(&final_states[i], params, &mut out.final_obs[i * k..(i + 1) * k]);
                }
            }
        }
        Ok(())
    }
}

impl<E: Env> VecEnv for GpuVecEnv<E> {
    fn spec(&self) -> &BatchSpec {
        &self.spec
    }
    fn describe(&self) -> String {
        format!("gpu: {}", self.ctx.describe())
    }

    fn reset(&mut self) -> Result<()> {
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        self.pass(&mut enc, &self.pipes.reset, false);
        if self.spec.batch.obs.pixels() {
            self.pass(&mut enc, &self.pipes.render, true);
        }
        self.ctx.queue.submit([enc.finish()]);
        self.ctx.wait()?;
        self.read_outputs()
    }

    fn reseed(&mut self, seed: u32) {
        self.spec.batch.seed = seed;
        self.set_rng_key(seed, self.uniform.index_base);
    }

    fn frames_into(&self, out: &mut [u8]) -> Result<()> {
        let (states, _) = self.download_states()?;
        crate::sim::cpu::draw_frames::<E>(&states, &self.params, out)
    }

    fn state_obs_into(&self, out: &mut [f32]) -> Result<()> {
        let (states, _) = self.download_states()?;
        crate::sim::cpu::observe_states::<E>(&states, &self.params, out)
    }

    fn step_holding(&mut self, actions: &[f32], hold: &[u8]) -> Result<()> {
        let a = crate::sim::vec_env::hold_actions(&self.spec.space, self.spec.batch.num_envs, actions, hold)?;
        self.ctx.queue.write_buffer(&self.buf.actions, 0, bytemuck::cast_slice(&a));
        let enc = self.ctx.device.create_command_encoder(&Default::default());
        self.submit_step(enc)
    }

    fn step(&mut self, actions: &[f32]) -> Result<()> {
        check_actions(&self.spec.space, self.spec.batch.num_envs, actions)?;
        self.ctx.queue.write_buffer(&self.buf.actions, 0, bytemuck::cast_slice(actions));
        let enc = self.ctx.device.create_command_encoder(&Default::default());
        self.submit_step(enc)
    }

    fn device(&self) -> Option<&dyn DeviceBatch> {
        Some(self)
    }

    fn device_mut(&mut self) -> Option<&mut dyn DeviceBatch> {
        Some(self)
    }

    fn outputs(&self) -> &StepOutputs {
        &self.out
    }

    fn pixels_into(&self, out: &mut [u8]) -> Result<()> {
        let n = self.n();
        let stack = STACK * FRAME_PIXELS;
        if out.len() != n * stack {
            return Err(Error::Shape {
                what: "pixel buffer".into(),
                expected: format!("[{n}, 4, 64, 64] = {} bytes", n * stack),
                got: format!("{} bytes", out.len()),
            });
        }
        let (ring, meta) = self.download_ring()?;
        let rb = RING_SLOTS * FRAME_PIXELS;
        for i in 0..n {
            StackView(meta[i].stack).gather(&ring[i * rb..(i + 1) * rb], &mut out[i * stack..(i + 1) * stack]);
        }
        Ok(())
    }

    fn final_pixels_into(&self, i: usize, out: &mut [u8]) -> Result<()> {
        if out.len() != STACK * FRAME_PIXELS || i >= self.n() {
            return Err(Error::Shape {
                what: "final pixel buffer".into(),
                expected: format!("16384 bytes for an instance < {}", self.n()),
                got: format!("{} bytes for instance {i}", out.len()),
            });
        }
        if !self.spec.batch.obs.pixels() {
            return Err(Error::invalid("obs", "pixels were asked for, but this batch runs in state mode"));
        }
        // Only this instance's ring slots and bookkeeping cross to the host.
        let rb = RING_SLOTS * FRAME_PIXELS;
        let mut ring = vec![0u8; rb];
        let mut meta = [Meta::default()];
        let meta_bytes = std::mem::size_of::<Meta>() as u64;
        self.ctx.read_many(&mut [
            (&self.buf.ring, (i * rb) as u64, &mut ring[..]),
            (&self.buf.meta, i as u64 * meta_bytes, bytemuck::cast_slice_mut(&mut meta)),
        ])?;
        StackView(meta[0].stack).final_stack().gather(&ring, out);
        Ok(())
    }
}

impl<E: Env> DeviceBatch for GpuVecEnv<E> {
    fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    fn action_shape(&self) -> [usize; 2] {
        [self.n(), self.spec.space.dim()]
    }

    fn step_device_actions(&mut self, src: &wgpu::Buffer, offset: u64) -> Result<()> {
        let bytes = (self.n() * self.spec.space.dim() * 4) as u64;
        if !offset.is_multiple_of(4) || offset + bytes > src.size() {
            return Err(Error::Shape {
                what: "device actions".into(),
                expected: format!(
                    "{bytes} bytes ([{}, {}] f32) at a 4-byte aligned offset",
                    self.n(),
                    self.spec.space.dim()
                ),
                got: format!("offset {offset} into a {}-byte buffer", src.size()),
            });
        }
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(src, offset, &self.buf.actions, 0, bytes);
        self.submit_step(enc)
    }

    fn begin_deferred(&mut self, steps: usize) -> Result<()> {
        if steps == 0 {
            return Err(Error::invalid("deferred steps", "0; expected >= 1"));
        }
        if self.spec.batch.obs == ObsMode::Hybrid {
            return Err(Error::invalid(
                "obs",
                "\"pixels+state\": deferred outputs need obs = \"state\" or \"pixels\" (the host computes the scalars)",
            ));
        }
        let per = self.output_bytes();
        let max = self.ctx.device.limits().max_buffer_size;
        if let Some(bytes) = per.iter().map(|b| b * steps as u64).find(|&b| b > max) {
            return Err(Error::invalid(
                "deferred steps",
                format!("{steps} steps of outputs need a {bytes}-byte buffer, over this device's {max}"),
            ));
        }
        match &mut self.deferred {
            Some(d) if d.capacity == steps => {
                d.steps = 0;
                d.active = true;
            }
            _ => {
                let make = |label: &str, bytes: u64| {
                    self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some(label),
                        size: align4((bytes * steps as u64).max(4)),
                        usage: wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    })
                };
                self.deferred = Some(Deferred {
                    active: true,
                    capacity: steps,
                    steps: 0,
                    rewards: make("deferred rewards", per[0]),
                    flags: make("deferred flags", per[1]),
                    final_meta: make("deferred final_meta", per[2]),
                    final_states: make("deferred final_states", per[3]),
                    obs: make("deferred obs", per[4]),
                    final_obs: make("deferred final_obs", per[5]),
                });
            }
        }
        Ok(())
    }

    fn end_deferred(&mut self) -> Result<Vec<StepOutputs>> {
        let Some(d) = self.deferred.as_mut().filter(|d| d.active) else {
            return Err(Error::Gpu("end_deferred without begin_deferred".into()));
        };
        d.active = false;
        let d = self.deferred.as_ref().expect("checked above");
        let (n, steps) = (self.n(), d.steps);
        let od = if self.spec.batch.obs.pixels() { 0 } else { self.spec.obs_dim };
        let mut rewards = vec![0f32; steps * n];
        let mut flags = vec![0u32; steps * n];
        let mut final_meta = vec![Meta::default(); steps * n];
        let mut final_states = vec![E::State::zeroed(); steps * n];
        let mut obs = vec![0f32; steps * n * od];
        let mut final_obs = vec![0f32; steps * n * od];
        self.ctx.read_many(&mut [
            (&d.rewards, 0, bytemuck::cast_slice_mut(&mut rewards[..])),
            (&d.flags, 0, bytemuck::cast_slice_mut(&mut flags[..])),
            (&d.final_meta, 0, bytemuck::cast_slice_mut(&mut final_meta[..])),
            (&d.final_states, 0, bytemuck::cast_slice_mut(&mut final_states[..])),
            (&d.obs, 0, bytemuck::cast_slice_mut(&mut obs[..])),
            (&d.final_obs, 0, bytemuck::cast_slice_mut(&mut final_obs[..])),
        ])?;
        let mut all = Vec::with_capacity(steps);
        for t in 0..steps {
            let mut out = StepOutputs::new(n, od);
            out.rewards.copy_from_slice(&rewards[t * n..(t + 1) * n]);
            out.obs.copy_from_slice(&obs[t * n * od..(t + 1) * n * od]);
            out.final_obs.copy_from_slice(&final_obs[t * n * od..(t + 1) * n * od]);
            out.final_meta.copy_from_slice(&final_meta[t * n..(t + 1) * n]);
            let row = t * n..(t + 1) * n;
            unpack_flags::<E>(&mut out, &flags[row.clone()], &final_states[row]);
            all.push(out);
        }
        if steps > 0 {
            self.out = all[steps - 1].clone();
            self.flags.copy_from_slice(&flags[(steps - 1) * n..]);
            self.final_states.copy_from_slice(&final_states[(steps - 1) * n..]);
        }
        Ok(all)
    }

    fn step_random(&mut self, k: usize) -> Result<()> {
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        for _ in 0..k {
            self.encode_step(&mut enc, true);
        }
        self.ctx.queue.submit([enc.finish()]);
        self.ctx.check()
    }

    fn set_readback(&mut self, on: bool) {
        self.readback = on;
    }

    fn frames(&self) -> Option<DeviceFrames<'_>> {
        (self.spec.batch.obs == ObsMode::Pixels).then(|| DeviceFrames {
            ctx: &self.ctx,
            ring: &self.buf.ring,
            meta: &self.buf.meta,
            num_envs: self.n(),
        })
    }

    fn state_obs(&self) -> Option<wgpu::Buffer> {
        (self.spec.batch.obs == ObsMode::State).then(|| self.buf.obs.clone())
    }

    fn sync(&mut self) -> Result<()> {
        self.ctx.wait()
    }
}
