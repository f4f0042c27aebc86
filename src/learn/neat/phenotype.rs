//! A genome's phenotype: neat-python's `FeedForwardNetwork.create`, the required nodes in
//! evaluation order as the shared [`Network`] layout that the host and the device kernel run.

use super::genome::{Genome, GenomeCtx, feed_forward_layers, required_for_output};
use crate::learn::population::network::{Network, NodeEval};
use std::collections::HashMap;

impl Network {
    /// The phenotype of `g`: enabled connections between required nodes.
    pub fn compile(g: &Genome, c: &GenomeCtx) -> Self {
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
}
