//! Observations that never leave the GPU: a pixel batch's frame stacks are gathered from the
//! simulator's frame ring straight into the buffer of a burn tensor on the same device (one
//! WGSL dispatch, `shaders/sim/gather.wgsl`), instead of a ring download, a host gather and
//! a tensor upload (16 KiB per instance per step, each way).
//!
//! This needs the learner on burn's wgpu backend registered on the simulator's own
//! `GpuContext` ([`super::wgpu_learner_device`]) and burn without `fusion` (with it, a
//! tensor's primitive is a fusion handle, not the cubecl buffer written here). The tensor is
//! allocated by burn (`zeros`), its storage is reached through
//! `Tensor::try_into_primitive::<Wgpu>` and the cubecl client's `get_resource`, written by
//! our pass on the shared queue, and handed back with `Tensor::from_primitive`. cubecl
//! flushes its pending work in `get_resource`, and every later burn submission goes to the
//! same queue after ours, so no extra synchronisation is needed.

use crate::error::{Error, Result};
use crate::learn::nets::PIXEL_OBS;
use crate::sim::DeviceFrames;
use crate::sim::gpu::GpuContext;
use burn::backend::Wgpu;
use burn::prelude::*;
use cubecl::wgpu::{AutoCompiler, WgpuServer};
use std::sync::Arc;

/// The gather pipeline, built once per learner.
pub struct FrameGather {
    ctx: Arc<GpuContext>,
    layout: wgpu::BindGroupLayout,
    pipeline: wgpu::ComputePipeline,
    uniform: wgpu::Buffer,
}

const WORKGROUP: u32 = 64;
/// Ring words read per instance: 4 frames of 1024 words.
const WORDS_PER_STACK: u64 = (PIXEL_OBS / 4) as u64;

impl FrameGather {
    pub fn new(ctx: Arc<GpuContext>) -> Result<Self> {
        let dev = &ctx.device;
        let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("gather"),
            source: wgpu::ShaderSource::Wgsl(crate::shaders::GATHER.into()),
        });
        let entry = crate::sim::gpu::context::buffer_entry;
        let ro = wgpu::BufferBindingType::Storage { read_only: true };
        let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("gather"),
            entries: &[
                entry(0, wgpu::BufferBindingType::Uniform),
                entry(1, ro),
                entry(2, ro),
                entry(3, wgpu::BufferBindingType::Storage { read_only: false }),
            ],
        });
        let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("gather"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("gather_main"),
            layout: Some(&pl),
            module: &module,
            entry_point: Some("gather_main"),
            compilation_options: Default::default(),
            cache: None,
        });
        let uniform = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("gather uniform"),
            size: 16,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ctx.wait().map_err(|e| Error::Gpu(format!("building the frame-gather pipeline: {e}")))?;
        Ok(Self { ctx, layout, pipeline, uniform })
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
        let inner = device.clone().without_autodiff();
        let t = Tensor::<2>::zeros([n, PIXEL_OBS], &inner);
        let prim = t.try_into_primitive::<Wgpu>().map_err(|e| {
            Error::Gpu(format!("on-device observations need the learner on burn's wgpu backend: {e:?}"))
        })?;
        let res = prim
            .client
            .get_resource::<WgpuServer<AutoCompiler>>(prim.handle.clone())
            .map_err(|e| Error::Gpu(format!("the observation tensor's buffer: {e:?}")))?;
        let out = res.resource();
        let bytes = (n * PIXEL_OBS * 4) as u64;
        if out.size < bytes {
            return Err(Error::Gpu(format!(
                "the observation tensor's buffer holds {} bytes, {bytes} needed",
                out.size
            )));
        }
        let dev = &self.ctx.device;
        let invocations = n as u64 * WORDS_PER_STACK;
        let groups = invocations.div_ceil(WORKGROUP as u64);
        let max = dev.limits().max_compute_workgroups_per_dimension as u64;
        let x = groups.clamp(1, max);
        let y = groups.div_ceil(x).max(1);
        if y > max {
            return Err(Error::invalid("num_envs", format!("{n} instances exceed the frame-gather dispatch limit")));
        }
        let uniform = [n as u32, final_stacks as u32, (x * WORKGROUP as u64) as u32, 0];
        self.ctx.queue.write_buffer(&self.uniform, 0, bytemuck::cast_slice(&uniform));
        let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("gather"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.uniform.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: frames.meta.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: frames.ring.as_entire_binding() },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &out.buffer,
                        offset: out.offset,
                        size: std::num::NonZeroU64::new(bytes),
                    }),
                },
            ],
        });
        let mut enc = dev.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(x as u32, y as u32, 1);
        }
        self.ctx.queue.submit([enc.finish()]);
        self.ctx.check()?;
        drop(res);
        Ok(Tensor::from_primitive::<Wgpu>(prim))
    }
}
