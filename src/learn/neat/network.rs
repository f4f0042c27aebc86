//! A genome's phenotype: its required nodes in evaluation order as flat arrays (neat-python's
//! `FeedForwardNetwork`, laid out as TensorNEAT lays a genome out: nodes and their incoming
//! links, topologically ordered once per generation), and the population of them that
//! [`population::play`](crate::learn::population::play) evaluates.

use super::genome::{Activation, Aggregation, Ctx, Genome, feed_forward_layers, required_for_output};
use crate::envs::ActionSpace;
use crate::error::Result;
use crate::learn::dist::Sampling;
use crate::learn::policy::Policy;
use crate::learn::population::{BoxOutput, Population, output_width, to_actions};
use std::collections::HashMap;

/// One node's evaluation: `value = act(bias + response * agg(w * source for each link))`.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeEval {
    pub activation: Activation,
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
    /// The phenotype of `g`: enabled connections between required nodes.
    pub fn compile(g: &Genome, c: &Ctx) -> Self {
        let enabled: Vec<(i64, i64)> = g.conns.values().filter(|x| x.enabled).map(|x| (x.input, x.output)).collect();
        let layers = feed_forward_layers(&c.inputs, &c.outputs, &enabled);
        let required = required_for_output(&c.inputs, &c.outputs, &enabled);
        let ni = c.inputs.len();
        let mut slot: HashMap<i64, u32> = c.inputs.iter().enumerate().map(|(s, &k)| (k, s as u32)).collect();
        let mut net = Network { num_inputs: ni, nodes: Vec::new(), links: Vec::new(), outputs: Vec::new() };
        for &k in layers.iter().flatten() {
            let first = net.links.len() as u32;
            for x in g.conns.values().filter(|x| x.enabled && x.output == k) {
                let from_required = required.contains(&x.input) || x.input < 0;
                if let (true, Some(&s)) = (from_required, slot.get(&x.input)) {
                    net.links.push((s, x.weight as f32));
                }
            }
            let n = &g.nodes[&k];
            net.nodes.push(NodeEval {
                activation: n.activation,
                aggregation: n.aggregation,
                bias: n.bias as f32,
                response: n.response as f32,
                first,
                count: net.links.len() as u32 - first,
            });
            slot.insert(k, (ni + net.nodes.len() - 1) as u32);
        }
        net.outputs = c.outputs.iter().map(|o| slot.get(o).copied()).collect();
        net
    }

    /// An ES member's MLP (`shape`, parameters `p`: per layer `[in, out]` weights then the
    /// biases) as a network: tanh layers, and outputs that are the logits (`squash` false:
    /// argmax picks the same action) or tanh-squashed (a box). The device runs it with the
    /// NEAT kernel; its sums associate as neat-python's (bias + the links' sum), so it agrees
    /// with `MlpShape::forward` within float tolerance, not bit for bit.
    pub fn from_mlp(shape: &crate::learn::es::MlpShape, p: &[f32], squash: bool) -> Self {
        let ni = shape.widths[0];
        let layers = shape.widths.len() - 1;
        let mut net = Network { num_inputs: ni, nodes: Vec::new(), links: Vec::new(), outputs: Vec::new() };
        let (mut prev, mut off) = ((0..ni as u32).collect::<Vec<u32>>(), 0);
        for (l, w) in shape.widths.windows(2).enumerate() {
            let (din, dout) = (w[0], w[1]);
            let (wt, b) = (&p[off..off + din * dout], &p[off + din * dout..off + din * dout + dout]);
            off += din * dout + dout;
            let last = l + 1 == layers;
            let activation = if last && !squash { Activation::Identity } else { Activation::MlpTanh };
            let mut this = Vec::with_capacity(dout);
            for o in 0..dout {
                let first = net.links.len() as u32;
                net.links.extend((0..din).map(|k| (prev[k], wt[k * dout + o])));
                net.nodes.push(NodeEval {
                    activation,
                    aggregation: Aggregation::Sum,
                    bias: b[o],
                    response: 1.0,
                    first,
                    count: din as u32,
                });
                this.push((ni + net.nodes.len() - 1) as u32);
            }
            prev = this;
        }
        net.outputs = prev.into_iter().map(Some).collect();
        net
    }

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
