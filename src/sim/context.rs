//! The long-lived GPU objects (instance, adapter, device, queue), created once and shared
//! (an `Arc<GpuContext>`) by every batch, and later by the learner. Device creation is split
//! from execution so that tests and the learner can pass in a device.

use crate::error::{Error, Result};
use std::sync::{Arc, Mutex};

pub struct GpuContext {
    pub instance: wgpu::Instance,
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    /// The first uncaptured wgpu error (validation, out of memory) or device loss, if any.
    fault: Arc<Mutex<Option<String>>>,
    /// The mappable buffer readbacks go through, kept between reads (and grown when a read
    /// needs more); the lock also serialises readbacks on this context.
    staging: Mutex<Option<wgpu::Buffer>>,
}

impl GpuContext {
    /// Pick the highest-performance adapter (a real GPU, else e.g. Mesa's lavapipe) and open
    /// a device with the adapter's own limits.
    pub fn new() -> Result<Arc<Self>> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            ..Default::default()
        }))
        .map_err(|e| {
            Error::Gpu(format!(
                "no GPU adapter found ({e}); install a Vulkan driver (on Debian without a GPU: `apt-get install mesa-vulkan-drivers libvulkan1`) or use --backend cpu"
            ))
        })?;
        Self::with_adapter(instance, adapter)
    }

    /// Open a device on a chosen adapter.
    pub fn with_adapter(instance: wgpu::Instance, adapter: wgpu::Adapter) -> Result<Arc<Self>> {
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("gpugym"),
            // Everything the adapter offers but mappable primary buffers, as burn's own wgpu
            // runtime asks for (its kernels use 64-bit integers): the learner shares this device.
            required_features: adapter.features().difference(wgpu::Features::MAPPABLE_PRIMARY_BUFFERS),
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| Error::Gpu(format!("could not open a device on {}: {e}", info.name)))?;
        let fault = Arc::new(Mutex::new(None::<String>));
        let f = fault.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let mut slot = f.lock().unwrap_or_else(|p| p.into_inner());
            slot.get_or_insert_with(|| e.to_string());
        }));
        let f = fault.clone();
        device.set_device_lost_callback(move |reason, msg| {
            let mut slot = f.lock().unwrap_or_else(|p| p.into_inner());
            slot.get_or_insert_with(|| format!("device lost ({reason:?}): {msg}"));
        });
        Ok(Arc::new(Self { instance, adapter, device, queue, info, fault, staging: Mutex::new(None) }))
    }

    /// `name (backend, device type)`.
    pub fn describe(&self) -> String {
        format!("{} ({:?}, {:?})", self.info.name, self.info.backend, self.info.device_type)
    }

    /// Is this a software rasteriser (lavapipe, SwiftShader)? Fine for correctness, never
    /// for speed claims.
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// The first recorded fault, as an error.
    pub fn check(&self) -> Result<()> {
        match self.fault.lock().unwrap_or_else(|p| p.into_inner()).as_ref() {
            Some(msg) => Err(Error::Gpu(msg.clone())),
            None => Ok(()),
        }
    }

    /// Block until all submitted work has finished; report any fault.
    pub fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::Gpu(format!("waiting for the GPU: {e}")))?;
        self.check()
    }

    /// Copy `size` bytes of `src` from `offset` into host memory.
    pub fn read(&self, src: &wgpu::Buffer, offset: u64, size: u64) -> Result<Vec<u8>> {
        let mut out = vec![0u8; size as usize];
        self.read_many(&mut [(src, offset, &mut out[..])])?;
        Ok(out)
    }

    /// Copy several buffer ranges into host slices with one submission and one wait.
    pub fn read_many(&self, parts: &mut [(&wgpu::Buffer, u64, &mut [u8])]) -> Result<()> {
        let total: u64 = parts.iter().map(|(_, _, d)| align4(d.len() as u64)).sum();
        if total == 0 {
            return Ok(());
        }
        let mut slot = self.staging.lock().unwrap_or_else(|p| p.into_inner());
        if slot.as_ref().is_none_or(|b| b.size() < total) {
            *slot = Some(self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: total,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        let staging = slot.as_ref().unwrap_or_else(|| unreachable!("created above"));
        let mut enc = self.device.create_command_encoder(&Default::default());
        let mut at = 0;
        for (src, offset, dst) in parts.iter() {
            let n = align4(dst.len() as u64);
            if n > 0 {
                enc.copy_buffer_to_buffer(src, *offset, staging, at, n);
            }
            at += n;
        }
        self.queue.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.slice(..total).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .map_err(|_| Error::Gpu("readback never completed".into()))?
            .map_err(|e| Error::Gpu(format!("mapping a readback buffer: {e}")))?;
        {
            let data = staging
                .slice(..total)
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("reading a readback buffer: {e}")))?;
            let mut at = 0usize;
            for (_, _, dst) in parts.iter_mut() {
                dst.copy_from_slice(&data[at..at + dst.len()]);
                at += align4(dst.len() as u64) as usize;
            }
        }
        staging.unmap();
        Ok(())
    }
}

/// A compute-stage buffer binding of a bind group layout.
pub fn buffer_entry(binding: u32, ty: wgpu::BufferBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
        count: None,
    }
}

/// Buffer copies move multiples of 4 bytes.
pub fn align4(n: u64) -> u64 {
    n.div_ceil(4) * 4
}
