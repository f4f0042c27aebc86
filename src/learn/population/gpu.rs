//! A generation's networks on the device: the genomes padded into flat arrays (TensorNEAT's
//! layout: per genome a range of nodes in evaluation order, per node a range of links, per
//! genome its output slots), evaluated by `shaders/learn/population/network.wgsl`, one invocation
//! per batch row, with the arithmetic of [`Network::forward`], the CPU reference it is
//! tested against; and a generation played with them where the batch steps
//! ([`play_device`]).

use crate::envs::ActionSpace;
use crate::error::{Error, Result};
use crate::learn::core::device::Kernel;
use crate::learn::population::network::Network;
use crate::learn::population::{FirstEpisodes, Fitness, Generation};
use crate::sim::VecEnv;
use crate::sim::gpu::GpuContext;
use bytemuck::{Pod, Zeroable};
use std::sync::Arc;

/// Value slots a network may use on the device (`MAX_SLOTS` in the shader).
pub const MAX_SLOTS: usize = 256;
const NO_SLOT: u32 = u32::MAX;

/// WGSL's `NodeEval`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
struct NodeWords {
    activation: u32,
    aggregation: u32,
    bias: f32,
    response: f32,
    first: u32,
    count: u32,
    _pad: [u32; 2],
}
const _: () = assert!(std::mem::size_of::<NodeWords>() == 32);

/// WGSL's `GenomeRange`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
struct GenomeWords {
    first_node: u32,
    nodes: u32,
    first_output: u32,
    _pad: u32,
}
const _: () = assert!(std::mem::size_of::<GenomeWords>() == 16);

/// WGSL's `Link`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
struct LinkWords {
    src: u32,
    weight: f32,
}
const _: () = assert!(std::mem::size_of::<LinkWords>() == 8);

/// A population's networks as the shader's arrays (each at least one element long: a
/// storage binding cannot be empty).
#[derive(Clone, Debug)]
pub struct Padded {
    genomes: Vec<GenomeWords>,
    nodes: Vec<NodeWords>,
    links: Vec<LinkWords>,
    out_slots: Vec<u32>,
    pub num_inputs: usize,
    pub num_outputs: usize,
}

impl Padded {
    pub fn new(nets: &[Network]) -> Result<Self> {
        let first = nets.first().ok_or_else(|| Error::invalid("population", "empty; expected networks"))?;
        let (ni, no) = (first.num_inputs, first.outputs.len());
        let mut p = Padded {
            genomes: Vec::new(),
            nodes: Vec::new(),
            links: Vec::new(),
            out_slots: Vec::new(),
            num_inputs: ni,
            num_outputs: no,
        };
        for (m, net) in nets.iter().enumerate() {
            if (net.num_inputs, net.outputs.len()) != (ni, no) {
                return Err(Error::invalid("population", format!("network {m} has other pins than network 0")));
            }
            if ni + net.nodes.len() > MAX_SLOTS {
                return Err(Error::invalid(
                    "population",
                    format!(
                        "network {m} has {} inputs and evaluated nodes; the device kernel holds {MAX_SLOTS}",
                        ni + net.nodes.len()
                    ),
                ));
            }
            let link_base = p.links.len() as u32;
            p.genomes.push(GenomeWords {
                first_node: p.nodes.len() as u32,
                nodes: net.nodes.len() as u32,
                first_output: p.out_slots.len() as u32,
                _pad: 0,
            });
            p.nodes.extend(net.nodes.iter().map(|n| NodeWords {
                activation: n.activation as u32,
                aggregation: n.aggregation as u32,
                bias: n.bias,
                response: n.response,
                first: link_base + n.first,
                count: n.count,
                _pad: [0; 2],
            }));
            p.links.extend(net.links.iter().map(|&(src, weight)| LinkWords { src, weight }));
            p.out_slots.extend(net.outputs.iter().map(|s| s.unwrap_or(NO_SLOT)));
        }
        if p.nodes.is_empty() {
            p.nodes.push(NodeWords::default());
        }
        if p.links.is_empty() {
            p.links.push(LinkWords::default());
        }
        if p.out_slots.is_empty() {
            p.out_slots.push(NO_SLOT);
        }
        Ok(p)
    }
}

/// The population's networks uploaded once, and the kernels that run them: their outputs
/// (`forward`), or env actions written where the batch steps from (`act_into`).
pub struct DeviceNetworks {
    ctx: Arc<GpuContext>,
    forward: Kernel,
    act: Kernel,
    arrays: [wgpu::Buffer; 4],
    /// The action space as the act kernel reads it, the held flags, the actions.
    space: wgpu::Buffer,
    done: wgpu::Buffer,
    actions: wgpu::Buffer,
    members: usize,
    per: usize,
    pins: (usize, usize),
    action_dim: usize,
}

impl DeviceNetworks {
    /// `nets` for a batch of `nets.len() * per` rows acting in `space`.
    pub fn new(ctx: Arc<GpuContext>, nets: &[Network], per: usize, space: &ActionSpace) -> Result<Self> {
        let p = Padded::new(nets)?;
        if per == 0 {
            return Err(Error::invalid("episodes_per_genome", "0; expected >= 1"));
        }
        let (no, dim) = (p.num_outputs, space.dim());
        let words: Vec<f32> = match space {
            ActionSpace::Discrete(k) if *k as usize == no => vec![0.0, 1.0, 0.0, 0.0],
            ActionSpace::Box { low, high } if low.len() == no => {
                [1.0, dim as f32].into_iter().chain(low.iter().copied()).chain(high.iter().copied()).collect()
            }
            _ => {
                return Err(Error::invalid(
                    "population",
                    format!(
                        "networks with {no} outputs cannot act in {space:?} (one output per action or box dimension)"
                    ),
                ));
            }
        };
        let source = |entry: &str| [crate::shaders::NEAT_NETWORK, entry].join("\n");
        let forward = Kernel::new(&ctx, "neat-forward", source(crate::shaders::NEAT_FORWARD), "forward_main", 5)?;
        let act = Kernel::new(&ctx, "neat-act", source(crate::shaders::NEAT_ACT), "act_main", 7)?;
        let buffer = |label: &str, bytes: usize, usage: wgpu::BufferUsages| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes.max(4) as u64,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | usage,
                mapped_at_creation: false,
            })
        };
        let upload = |label: &str, bytes: &[u8]| {
            let b = buffer(label, bytes.len(), wgpu::BufferUsages::empty());
            ctx.queue.write_buffer(&b, 0, bytes);
            b
        };
        let arrays = [
            upload("neat-genomes", bytemuck::cast_slice(&p.genomes)),
            upload("neat-nodes", bytemuck::cast_slice(&p.nodes)),
            upload("neat-links", bytemuck::cast_slice(&p.links)),
            upload("neat-outputs", bytemuck::cast_slice(&p.out_slots)),
        ];
        let rows = nets.len() * per;
        let space_buf = upload("neat-space", bytemuck::cast_slice(&words));
        let done = buffer("neat-done", rows * 4, wgpu::BufferUsages::empty());
        let actions = buffer("neat-actions", rows * dim * 4, wgpu::BufferUsages::COPY_SRC);
        Ok(Self {
            ctx,
            forward,
            act,
            arrays,
            space: space_buf,
            done,
            actions,
            members: nets.len(),
            per,
            pins: (p.num_inputs, no),
            action_dim: dim,
        })
    }

    fn rows(&self) -> usize {
        self.members * self.per
    }

    fn check_obs(&self, obs: &wgpu::Buffer) -> Result<()> {
        let bytes = (self.rows() * self.pins.0 * 4) as u64;
        if obs.size() < bytes {
            return Err(Error::Shape {
                what: "device observations".into(),
                expected: format!("{bytes} bytes ([{}, {}] f32)", self.rows(), self.pins.0),
                got: format!("{} bytes", obs.size()),
            });
        }
        Ok(())
    }

    fn uniform(&self) -> [u32; 4] {
        [self.rows() as u32, self.per as u32, 0, (self.pins.0 | self.pins.1 << 16) as u32]
    }

    /// The outputs `[rows, outputs]` for host observations `[rows, inputs]` (row `r` played
    /// by genome `r / per`), read back: the kernel against its CPU reference.
    pub fn forward(&self, obs: &[f32]) -> Result<Vec<f32>> {
        let (ni, no) = self.pins;
        if obs.len() != self.rows() * ni {
            return Err(Error::Shape {
                what: "device network observations".into(),
                expected: format!("[{}, {ni}] floats ({} genomes x {})", self.rows(), self.members, self.per),
                got: format!("{} floats", obs.len()),
            });
        }
        let make = |label: &str, bytes: usize, usage: wgpu::BufferUsages| {
            self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes.max(4) as u64,
                usage: wgpu::BufferUsages::STORAGE | usage,
                mapped_at_creation: false,
            })
        };
        let input = make("neat-obs", obs.len() * 4, wgpu::BufferUsages::COPY_DST);
        self.ctx.queue.write_buffer(&input, 0, bytemuck::cast_slice(obs));
        let out = make("neat-y", self.rows() * no * 4, wgpu::BufferUsages::COPY_SRC);
        let grid = Kernel::grid(&self.ctx, self.rows() as u64, "neat-forward")?;
        let [g, n, l, o] = &self.arrays;
        self.forward.run(&self.ctx, self.uniform(), grid, &[g, n, l, o, &input], (&out, 0, out.size()))?;
        let mut y = vec![0.0f32; self.rows() * no];
        self.ctx.read_many(&mut [(&out, 0, bytemuck::cast_slice_mut(&mut y[..]))])?;
        Ok(y)
    }

    /// Write the actions for the batch observations in `obs` (a state batch's own buffer,
    /// [`DeviceBatch::state_obs`]) into [`DeviceNetworks::actions`], held rows (the `done`
    /// the last [`DeviceNetworks::set_done`] uploaded) marked to stay as they are.
    pub fn act_into(&self, obs: &wgpu::Buffer) -> Result<()> {
        self.check_obs(obs)?;
        let grid = Kernel::grid(&self.ctx, self.rows() as u64, "neat-act")?;
        let [g, n, l, o] = &self.arrays;
        let out = (&self.actions, 0, self.actions.size());
        self.act.run(&self.ctx, self.uniform(), grid, &[g, n, l, o, obs, &self.done, &self.space], out)
    }

    /// Which rows are held (finished their episode).
    pub fn set_done(&self, done: &[u8]) {
        let words: Vec<u32> = done.iter().map(|&d| u32::from(d != 0)).collect();
        self.ctx.queue.write_buffer(&self.done, 0, bytemuck::cast_slice(&words));
    }

    /// The actions `[rows, action_dim]` the act kernel writes.
    pub fn actions(&self) -> &wgpu::Buffer {
        &self.actions
    }

    /// Read the actions back (tests).
    pub fn read_actions(&self) -> Result<Vec<f32>> {
        let mut a = vec![0.0f32; self.rows() * self.action_dim];
        self.ctx.read_many(&mut [(&self.actions, 0, bytemuck::cast_slice_mut(&mut a[..]))])?;
        Ok(a)
    }
}

/// Batch steps a device generation runs between two looks from the host.
pub const STEPS_PER_CHUNK: usize = 32;

/// [`population::play`] with the networks on the batch's own GPU: each step the act kernel
/// reads the batch's observation buffer and writes its actions, and the batch steps from
/// them, with no copy to or from the host; the outputs are read back once every
/// [`STEPS_PER_CHUNK`] steps (deferred), when the instances that finished are marked held.
/// An instance that finishes inside a chunk plays on into a new episode until the chunk
/// ends; only its first episode counts, as do only its decisions up to that episode's end.
pub fn play_device(env: &mut dyn VecEnv, nets: &DeviceNetworks, fitness: Fitness) -> Result<Generation> {
    let n = env.num_envs();
    if n != nets.rows() {
        return Err(Error::Shape {
            what: "device population".into(),
            expected: format!("{n} instances"),
            got: format!("{} rows ({} genomes x {})", nets.rows(), nets.members, nets.per),
        });
    }
    env.reset()?;
    let cap = env.max_episode_steps() as usize + 1;
    let db = env.device_mut().ok_or_else(|| Error::Gpu("the device generation needs a batch on the GPU".into()))?;
    let obs =
        db.state_obs().ok_or_else(|| Error::invalid("obs", "pixels; the device networks take state observations"))?;
    if !Arc::ptr_eq(db.context(), &nets.ctx) {
        return Err(Error::Gpu("the batch runs on another GPU context than the networks".into()));
    }
    let mut first = FirstEpisodes::new(n);
    let mut steps = 0;
    while !first.all_done() && steps < cap {
        let k = STEPS_PER_CHUNK.min(cap - steps);
        nets.set_done(&first.done);
        db.begin_deferred(k)?;
        for _ in 0..k {
            nets.act_into(&obs)?;
            db.step_device_actions(nets.actions(), 0)?;
        }
        for out in db.end_deferred()? {
            if first.record(&out.episodes()) {
                break;
            }
        }
        steps += k;
    }
    first.finish(nets.per, fitness, cap)
}
