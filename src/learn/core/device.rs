//! A rollout that never waits for the host: a pixel batch's frame stacks are gathered from
//! the simulator's frame ring straight into the buffer of a burn tensor on the same device
//! (one WGSL dispatch, `shaders/learn/core/gather.wgsl`), instead of a ring download, a host gather
//! and a tensor upload (16 KiB per instance per step, each way); actions are sampled from the
//! policy's outputs on the device (`learn::dist`, with noise from [`NoiseFill`]) and copied
//! from their tensor into the batch's action buffer ([`step_with_tensor`]).
//!
//! This needs the learner on burn's wgpu backend registered on the simulator's own
//! `GpuContext` ([`wgpu_learner_device`]) and burn without `fusion` (with it, a
//! tensor's primitive is a fusion handle, not the cubecl buffer written here). The tensor is
//! allocated by burn (`empty`: the kernels write every element), its storage is reached through
//! `Tensor::try_into_primitive::<Wgpu>` and the cubecl client's `get_resource`, written by
//! our pass on the shared queue, and handed back with `Tensor::from_primitive`. cubecl
//! flushes its pending work in `get_resource`, and every later burn submission goes to the
//! same queue after ours, so no extra synchronisation is needed.

use crate::config::EnvConfig;
use crate::error::{Error, Result};
use crate::learn::nets::PIXEL_OBS;
use crate::sim::gpu::{DeviceBatch, DeviceFrames, GpuContext};
use crate::sim::{Backend, VecEnv};
use burn::backend::Wgpu;
use burn::prelude::*;
use cubecl::wgpu::{AutoCompiler, WgpuServer};
use std::sync::Arc;

/// One compute pipeline of ours that writes into a learner tensor: a 16-byte uniform at
/// binding 0, `inputs` read-only storage buffers at 1.., the output tensor's storage last.
pub(crate) struct Kernel {
    layout: wgpu::BindGroupLayout,
    pipeline: wgpu::ComputePipeline,
    uniform: wgpu::Buffer,
    inputs: u32,
}

const WORKGROUP: u32 = 64;

impl Kernel {
    pub(crate) fn new(ctx: &GpuContext, label: &str, source: String, entry_point: &str, inputs: u32) -> Result<Self> {
        let dev = &ctx.device;
        let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let entry = crate::sim::context::buffer_entry;
        let mut entries = vec![entry(0, wgpu::BufferBindingType::Uniform)];
        entries.extend((1..=inputs).map(|b| entry(b, wgpu::BufferBindingType::Storage { read_only: true })));
        entries.push(entry(inputs + 1, wgpu::BufferBindingType::Storage { read_only: false }));
        let layout =
            dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(label), entries: &entries });
        let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(label),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry_point),
            layout: Some(&pl),
            module: &module,
            entry_point: Some(entry_point),
            compilation_options: Default::default(),
            cache: None,
        });
        let uniform = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: 16,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ctx.wait().map_err(|e| Error::Gpu(format!("building the {label} pipeline: {e}")))?;
        Ok(Self { layout, pipeline, uniform, inputs })
    }

    /// Split `invocations` over a 2-D grid of 64-wide workgroups: (x groups, y groups).
    pub(crate) fn grid(ctx: &GpuContext, invocations: u64, what: &str) -> Result<(u32, u32)> {
        let groups = invocations.div_ceil(WORKGROUP as u64);
        let max = ctx.device.limits().max_compute_workgroups_per_dimension as u64;
        let x = groups.clamp(1, max);
        let y = groups.div_ceil(x).max(1);
        if y > max {
            return Err(Error::invalid(
                "num_envs",
                format!("{invocations} invocations exceed the {what} dispatch limit"),
            ));
        }
        Ok((x as u32, y as u32))
    }

    /// One dispatch of `grid` with `uniform` (its third word is overwritten with the
    /// invocations per grid row), `inputs` and the output range, in its own submission.
    pub(crate) fn run(
        &self,
        ctx: &GpuContext,
        mut uniform: [u32; 4],
        grid: (u32, u32),
        inputs: &[&wgpu::Buffer],
        out: (&wgpu::Buffer, u64, u64),
    ) -> Result<()> {
        debug_assert_eq!(inputs.len(), self.inputs as usize);
        uniform[2] = grid.0 * WORKGROUP;
        ctx.queue.write_buffer(&self.uniform, 0, bytemuck::cast_slice(&uniform));
        let mut entries = vec![wgpu::BindGroupEntry { binding: 0, resource: self.uniform.as_entire_binding() }];
        entries.extend(
            inputs
                .iter()
                .enumerate()
                .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32 + 1, resource: b.as_entire_binding() }),
        );
        let (buffer, offset, bytes) = out;
        entries.push(wgpu::BindGroupEntry {
            binding: self.inputs + 1,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer,
                offset,
                size: std::num::NonZeroU64::new(bytes),
            }),
        });
        let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &self.layout,
            entries: &entries,
        });
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(grid.0, grid.1, 1);
        }
        ctx.queue.submit([enc.finish()]);
        ctx.check()
    }
}

/// The gather pipeline, built once per learner.
pub struct FrameGather {
    ctx: Arc<GpuContext>,
    kernel: Kernel,
}

/// Ring words read per instance: 4 frames of 1024 words.
const WORDS_PER_STACK: u64 = (PIXEL_OBS / 4) as u64;

impl FrameGather {
    pub fn new(ctx: Arc<GpuContext>) -> Result<Self> {
        let kernel = Kernel::new(
            &ctx,
            "frame-gather",
            [crate::shaders::RING, crate::shaders::GATHER].join("\n"),
            "gather_main",
            2,
        )?;
        Ok(Self { ctx, kernel })
    }

    /// Whether `device` is burn's (non-fusion) wgpu backend, the only one this can write to.
    pub fn supports(device: &Device) -> bool {
        let inner = device.clone().without_autodiff();
        Tensor::<1>::zeros([1], &inner).try_into_primitive::<Wgpu>().is_ok()
    }

    /// The batch's `[N, 4 * 64 * 64]` observations (floats 0..255, as the CNN takes them), or
    /// with `final_stacks` the stacks its last finished episodes ended with, as a tensor on
    /// `device` (without autodiff) that the simulator's frames were copied into on the GPU.
    pub fn gather(&self, frames: &DeviceFrames<'_>, device: &Device, final_stacks: bool) -> Result<Tensor<2>> {
        if !Arc::ptr_eq(frames.ctx, &self.ctx) {
            return Err(Error::Gpu("the frame batch runs on another GPU context than the learner".into()));
        }
        let n = frames.num_envs;
        let grid = Kernel::grid(&self.ctx, n as u64 * WORDS_PER_STACK, "frame-gather")?;
        // Every element is written by the kernel: no zero fill.
        let t = Tensor::<2>::empty([n, PIXEL_OBS], &device.clone().without_autodiff());
        let (t, ()) = with_storage(t, "observation", |buffer, offset, bytes| {
            let uniform = [n as u32, final_stacks as u32, 0, 0];
            self.kernel.run(&self.ctx, uniform, grid, &[frames.meta, frames.ring], (buffer, offset, bytes))
        })?;
        Ok(t)
    }
}

/// The most bytes one tensor's buffer may take on `device` where it is burn's wgpu backend:
/// the smaller of the adapter's storage-binding and buffer-size limits, as cubecl reads them.
/// `None` on other backends.
pub fn max_tensor_bytes(device: &Device) -> Option<u64> {
    let inner = device.clone().without_autodiff();
    let prim = Tensor::<1>::zeros([1], &inner).try_into_primitive::<Wgpu>().ok()?;
    Some(prim.client.properties().memory.max_page_size)
}

/// Uniform noise in (0, 1) for [`sample`], drawn on the GPU from the simulator's
/// counter-based RNG (`rng::open_uniform`, `shaders/learn/core/noise.wgsl`): a rollout's samples
/// depend on its key only, not on burn's global RNG or on other learners in the process.
pub struct NoiseFill {
    ctx: Arc<GpuContext>,
    kernel: Kernel,
}

impl NoiseFill {
    pub fn new(ctx: Arc<GpuContext>) -> Result<Self> {
        let source = [crate::shaders::RNG, crate::shaders::NOISE].join("\n");
        let kernel = Kernel::new(&ctx, "noise", source, "noise_main", 0)?;
        Ok(Self { ctx, kernel })
    }

    /// `[rows, cols]` noise keyed `key`: element `(r, c)` is `open_uniform(key, r * cols + c)`.
    pub fn noise(&self, key: u32, rows: usize, cols: usize, device: &Device) -> Result<Tensor<2>> {
        let count = rows * cols;
        let grid = Kernel::grid(&self.ctx, count as u64, "noise")?;
        let t = Tensor::<2>::empty([rows, cols], &device.clone().without_autodiff());
        let (t, ()) = with_storage(t, "noise", |buffer, offset, bytes| {
            self.kernel.run(&self.ctx, [count as u32, key, 0, 0], grid, &[], (buffer, offset, bytes))
        })?;
        Ok(t)
    }
}

/// The same noise on the host, as a tensor on `device` (CPU learners and tests).
pub fn host_noise(key: u32, rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    let data: Vec<f32> = (0..(rows * cols) as u32).map(|k| crate::rng::open_uniform(key, k)).collect();
    Tensor::from_data(TensorData::new(data, [rows, cols]), device)
}

/// Run `f(buffer, offset, bytes)` on the wgpu storage of `t` (an f32, contiguous tensor on
/// burn's wgpu backend) and hand the tensor back. `get_resource` flushes burn's pending work
/// on the queue first, so `f`'s submissions see the tensor's values and later burn work sees
/// `f`'s writes.
fn with_storage<const D: usize, R>(
    t: Tensor<D>,
    what: &str,
    f: impl FnOnce(&wgpu::Buffer, u64, u64) -> Result<R>,
) -> Result<(Tensor<D>, R)> {
    let bytes = (t.shape().num_elements() * 4) as u64;
    let prim = t
        .try_into_primitive::<Wgpu>()
        .map_err(|e| Error::Gpu(format!("on-device {what}s need the learner on burn's wgpu backend: {e:?}")))?;
    if prim.dtype != burn::tensor::DType::F32 || !prim.is_contiguous() {
        return Err(Error::Gpu(format!(
            "the {what} tensor must be contiguous f32 (it is {:?}, contiguous: {})",
            prim.dtype,
            prim.is_contiguous()
        )));
    }
    let res = prim
        .client
        .get_resource::<WgpuServer<AutoCompiler>>(prim.handle.clone())
        .map_err(|e| Error::Gpu(format!("the {what} tensor's buffer: {e:?}")))?;
    let r = res.resource();
    if r.size < bytes {
        return Err(Error::Gpu(format!("the {what} tensor's buffer holds {} bytes, {bytes} needed", r.size)));
    }
    let out = f(&r.buffer, r.offset, bytes)?;
    drop(res);
    Ok((Tensor::from_primitive::<Wgpu>(prim), out))
}

/// Step `env` (a GPU batch on the learner's device) with `actions`, `[N, action_dim]` on
/// burn's wgpu backend, copied on the GPU into the batch's action buffer: they never reach
/// the host. They must be valid actions (`learn::dist`'s device samplers make them so).
pub fn step_with_tensor(env: &mut dyn DeviceBatch, actions: Tensor<2>) -> Result<()> {
    let want = env.action_shape();
    if actions.dims() != want {
        return Err(Error::Shape {
            what: "device actions".into(),
            expected: format!("{want:?}"),
            got: format!("{:?}", actions.dims()),
        });
    }
    with_storage(actions, "action", |buffer, offset, _| env.step_device_actions(buffer, offset)).map(|_| ())
}

/// Where the simulator runs during training and evaluation.
#[derive(Clone)]
pub struct SimBackend {
    pub backend: Backend,
    pub ctx: Option<Arc<GpuContext>>,
}

impl SimBackend {
    pub fn cpu() -> Self {
        Self { backend: Backend::Cpu, ctx: None }
    }

    pub fn make(&self, env: &EnvConfig, n: usize, seed: u32) -> Result<Box<dyn VecEnv>> {
        Ok(crate::sim::make(env, n, seed, self.backend, self.ctx.clone())?.0)
    }
}

/// burn's wgpu backend on the simulator's own adapter, device and queue (one GPU context
/// for the env batch and the networks), autodiff-wrapped for training. burn compiles its
/// kernels to WGSL here (no SPIR-V passthrough, no fusion), so the device needs no
/// features beyond the ones `GpuContext` opens.
pub fn wgpu_learner_device(ctx: &GpuContext) -> Result<Device> {
    let setup = burn::tensor::wgpu::WgpuSetup {
        instance: ctx.instance.clone(),
        adapter: ctx.adapter.clone(),
        device: ctx.device.clone(),
        queue: ctx.queue.clone(),
        backend: ctx.info.backend,
    };
    let device = Device::wgpu_options()
        .setup(setup)
        .init()
        .map_err(|e| Error::Gpu(format!("burn's wgpu runtime on {}: {e}", ctx.describe())))?;
    Ok(device.autodiff())
}

/// For the library's tests: the wgpu learner on a fresh GPU context, or `None` (said on
/// stderr) where there is no adapter; with `GPUGYM_REQUIRE_GPU=1` (CI, on lavapipe) a missing
/// adapter fails the test instead, as the integration tests' `gpu_context` does.
#[cfg(test)]
pub(crate) fn wgpu_learner_for_tests() -> Option<Device> {
    match GpuContext::new() {
        Ok(ctx) => Some(wgpu_learner_device(&ctx).expect("burn's wgpu runtime on the test adapter")),
        Err(e) if std::env::var("GPUGYM_REQUIRE_GPU").is_ok_and(|v| v == "1") => {
            panic!("GPUGYM_REQUIRE_GPU=1 but {e}")
        }
        Err(e) => {
            eprintln!("SKIPPED: no GPU adapter: {e}");
            None
        }
    }
}
