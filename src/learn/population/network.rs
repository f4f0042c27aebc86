//! A feed-forward network as flat arrays: nodes in evaluation order and their incoming links
//! (neat-python's `FeedForwardNetwork`, laid out as TensorNEAT lays a genome out), and the
//! population of them that [`population::play`](crate::learn::population::play) evaluates.
//! NEAT compiles its genomes into it (`neat::phenotype`), ES its MLPs (`es`), so both run
//! on the host and in the device kernel ([`super::gpu`]) alike.

use crate::envs::ActionSpace;
use crate::error::Result;
use crate::learn::core::dist::Sampling;
use crate::learn::core::policy::Policy;
use crate::learn::population::{BoxOutput, Population, output_width, to_actions};
use serde::{Deserialize, Serialize};

/// A node's activation in a padded network: neat-python's set (its sigmoid and tanh scale
/// their input by 5 and 2.5 and clamp it to +-60), and the ES MLPs' plain tanh.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeActivation {
    Sigmoid,
    Tanh,
    Relu,
    Identity,
    Clamped,
    Gauss,
    Sin,
    Abs,
    /// Plain tanh (the host MLPs' one-`exp` form, not neat-python's 2.5x): the layers of an
    /// ES policy run as a padded network on the device ([`Network::from_mlp`]). Not a
    /// `[neat]` option.
    ///
    /// [`Network::from_mlp`]: crate::learn::population::network::Network::from_mlp
    #[serde(skip)]
    MlpTanh,
}

impl NodeActivation {
    pub fn apply(self, z: f32) -> f32 {
        match self {
            NodeActivation::Sigmoid => 1.0 / (1.0 + (-(5.0 * z).clamp(-60.0, 60.0)).exp()),
            NodeActivation::Tanh => (2.5 * z).clamp(-60.0, 60.0).tanh(),
            NodeActivation::Relu => z.max(0.0),
            NodeActivation::Identity => z,
            NodeActivation::Clamped => z.clamp(-1.0, 1.0),
            NodeActivation::Gauss => (-5.0 * z.clamp(-3.4, 3.4).powi(2)).exp(),
            NodeActivation::Sin => (5.0 * z).clamp(-60.0, 60.0).sin(),
            NodeActivation::Abs => z.abs(),
            NodeActivation::MlpTanh => crate::learn::nets::fast_tanh(z),
        }
    }
}

/// A node's aggregation of its weighted inputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Aggregation {
    Sum,
    Product,
    Max,
    Min,
    Maxabs,
    Mean,
}

impl Aggregation {
    /// Over `xs` (neat-python: an empty max/min/maxabs is 0, an empty product 1).
    pub fn apply(self, xs: impl Iterator<Item = f32>) -> f32 {
        match self {
            Aggregation::Sum => xs.sum(),
            Aggregation::Product => xs.product(),
            Aggregation::Max => xs.reduce(f32::max).unwrap_or(0.0),
            Aggregation::Min => xs.reduce(f32::min).unwrap_or(0.0),
            Aggregation::Maxabs => xs.reduce(|a, b| if b.abs() > a.abs() { b } else { a }).unwrap_or(0.0),
            Aggregation::Mean => {
                let (s, n) = xs.fold((0.0, 0u32), |(s, n), x| (s + x, n + 1));
                if n == 0 { 0.0 } else { s / n as f32 }
            }
        }
    }
}

/// One node's evaluation: `value = act(bias + response * agg(w * source for each link))`.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeEval {
    pub activation: NodeActivation,
    pub aggregation: Aggregation,
    pub bias: f32,
    pub response: f32,
    /// Its incoming links: `links[first..first + count]`.
    pub first: u32,
    pub count: u32,
}

/// Value slots: the inputs `0 .. num_inputs`, then evaluated node `j` at `num_inputs + j`.
#[derive(Clone, Debug, PartialEq)]
pub struct Network {
    pub num_inputs: usize,
    pub nodes: Vec<NodeEval>,
    /// `(source slot, weight)`.
    pub links: Vec<(u32, f32)>,
    /// Each output's slot; `None` (never evaluated: no path) reads 0, as in neat-python.
    pub outputs: Vec<Option<u32>>,
}

impl Network {
    /// `y [n, outputs]` for `x [n, num_inputs]`; `v` is the value buffer, reused.
    pub fn forward(&self, x: &[f32], n: usize, y: &mut [f32], v: &mut Vec<f32>) {
        let (ni, no) = (self.num_inputs, self.outputs.len());
        v.resize(ni + self.nodes.len(), 0.0);
        for (row, out) in x.chunks_exact(ni).zip(y.chunks_exact_mut(no)).take(n) {
            v[..ni].copy_from_slice(row);
            for (j, node) in self.nodes.iter().enumerate() {
                let links = &self.links[node.first as usize..(node.first + node.count) as usize];
                let s = match node.aggregation {
                    // The common case without the iterator adaptor's indirection.
                    Aggregation::Sum => links.iter().map(|&(s, w)| v[s as usize] * w).sum(),
                    agg => agg.apply(links.iter().map(|&(s, w)| v[s as usize] * w)),
                };
                v[ni + j] = node.activation.apply(node.bias + node.response * s);
            }
            for (o, s) in out.iter_mut().zip(&self.outputs) {
                *o = s.map_or(0.0, |s| v[s as usize]);
            }
        }
    }
}

/// A generation's networks, genome `m` for batch member `m`.
pub struct Networks(pub Vec<Network>);

impl Population for Networks {
    type Scratch = Vec<f32>;
    fn members(&self) -> usize {
        self.0.len()
    }
    fn forward(&self, m: usize, obs: &[f32], n: usize, y: &mut [f32], s: &mut Vec<f32>) {
        self.0[m].forward(obs, n, y, s);
    }
    fn box_output(&self) -> BoxOutput {
        BoxOutput::Clamp
    }
}

/// A genome's network as a policy: outputs to actions as in training (argmax; a box action
/// from outputs clamped to [-1, 1]); deterministic either way.
pub struct NetworkPolicy {
    pub net: Network,
    pub space: ActionSpace,
}

impl Policy for NetworkPolicy {
    fn act(&self, obs: &[f32], n: usize, _mode: Sampling<'_>) -> Result<Vec<f32>> {
        let mut y = vec![0.0f32; n * output_width(&self.space)];
        self.net.forward(obs, n, &mut y, &mut Vec::new());
        let mut a = vec![0.0f32; n * self.space.dim()];
        to_actions(&self.space, &y, &mut a, BoxOutput::Clamp);
        Ok(a)
    }
}
