//! NEAT genomes as neat-python defines them (`neat/genome.py`, `genes.py`, `attributes.py`,
//! `graphs.py`): node genes (bias, response, activation, aggregation) keyed by node id, and
//! connection genes (weight, enabled) keyed by `(input, output)` with an innovation number.
//! Inputs are the ids `-1 ..= -num_inputs`, outputs `0 .. num_outputs`, hidden nodes above.
//! Feed-forward only: a mutation that would close a cycle is skipped.

use super::config::{FloatKnobs, InitialConnection, NeatConfig, Resolved};
use crate::learn::population::normal;
use rand::RngExt;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet, HashMap};

pub use super::config::{Aggregation, NodeActivation};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeGene {
    pub key: i64,
    pub bias: f64,
    pub response: f64,
    pub activation: NodeActivation,
    pub aggregation: Aggregation,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConnGene {
    pub input: i64,
    pub output: i64,
    pub innovation: u64,
    pub weight: f64,
    pub enabled: bool,
}

/// A genome: its genes, and its fitness once evaluated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "GenomeFile", into = "GenomeFile")]
pub struct Genome {
    pub key: u64,
    pub nodes: BTreeMap<i64, NodeGene>,
    pub conns: BTreeMap<(i64, i64), ConnGene>,
    pub fitness: Option<f64>,
}

/// A genome as JSON stores it (maps keyed by pairs become lists).
#[derive(Serialize, Deserialize)]
struct GenomeFile {
    key: u64,
    fitness: Option<f64>,
    nodes: Vec<NodeGene>,
    connections: Vec<ConnGene>,
}

impl From<GenomeFile> for Genome {
    fn from(f: GenomeFile) -> Self {
        Genome {
            key: f.key,
            fitness: f.fitness,
            nodes: f.nodes.into_iter().map(|n| (n.key, n)).collect(),
            conns: f.connections.into_iter().map(|c| ((c.input, c.output), c)).collect(),
        }
    }
}

impl From<Genome> for GenomeFile {
    fn from(g: Genome) -> Self {
        GenomeFile {
            key: g.key,
            fitness: g.fitness,
            nodes: g.nodes.into_values().collect(),
            connections: g.conns.into_values().collect(),
        }
    }
}

/// A split connection's new node and the innovations of its two new connections.
pub type Split = (i64, u64, u64);

/// The innovation history (neat-python's `InnovationTracker`, after Stanley and Miikkulainen
/// 2002): a global counter, and this generation's structural mutations, so that the same
/// mutation arising twice in one generation gets the same numbers (and a split, the same
/// new node id).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Innovations {
    pub counter: u64,
    /// The next hidden node id (neat-python's node indexer, global to the run).
    pub next_node: i64,
    /// `(input, output, kind)` -> innovation; kind 0 = initial, 1 = added connection.
    pub connections: Vec<((i64, i64, u8), u64)>,
    /// `(input, output)` of a split connection -> (new node, its in- and out-innovations).
    pub splits: Vec<((i64, i64), Split)>,
    #[serde(skip)]
    index: HashMap<(i64, i64, u8), u64>,
    #[serde(skip)]
    split_index: HashMap<(i64, i64), Split>,
}

impl Innovations {
    pub fn new(num_outputs: usize) -> Self {
        Self { next_node: num_outputs as i64, ..Self::default() }
    }

    /// Rebuild the lookups after a checkpoint was read.
    pub fn reindex(&mut self) {
        self.index = self.connections.iter().copied().collect();
        self.split_index = self.splits.iter().copied().collect();
    }

    pub fn connection(&mut self, input: i64, output: i64, kind: u8) -> u64 {
        if let Some(&i) = self.index.get(&(input, output, kind)) {
            return i;
        }
        self.counter += 1;
        self.index.insert((input, output, kind), self.counter);
        self.connections.push(((input, output, kind), self.counter));
        self.counter
    }

    pub fn split(&mut self, input: i64, output: i64) -> Split {
        if let Some(&s) = self.split_index.get(&(input, output)) {
            return s;
        }
        let node = self.new_node();
        let s = (node, self.counter + 1, self.counter + 2);
        self.counter += 2;
        self.split_index.insert((input, output), s);
        self.splits.push(((input, output), s));
        s
    }

    pub fn new_node(&mut self) -> i64 {
        self.next_node += 1;
        self.next_node - 1
    }

    /// A new generation: same-generation deduplication starts over; the counter goes on.
    pub fn reset_generation(&mut self) {
        self.connections.clear();
        self.splits.clear();
        self.index.clear();
        self.split_index.clear();
    }
}

/// What genome operations read: the config, its parsed knobs, the pins.
pub struct GenomeCtx<'a> {
    pub cfg: &'a NeatConfig,
    pub r: &'a Resolved,
    pub inputs: Vec<i64>,
    pub outputs: Vec<i64>,
}

impl<'a> GenomeCtx<'a> {
    pub fn new(cfg: &'a NeatConfig, r: &'a Resolved, num_inputs: usize, num_outputs: usize) -> Self {
        Self {
            cfg,
            r,
            inputs: (0..num_inputs as i64).map(|i| -i - 1).collect(),
            outputs: (0..num_outputs as i64).collect(),
        }
    }
    fn is_output(&self, k: i64) -> bool {
        (0..self.outputs.len() as i64).contains(&k)
    }
}

fn clamp(x: f64, k: &FloatKnobs) -> f64 {
    x.max(k.min_value).min(k.max_value)
}

/// neat-python's `FloatAttribute.init_value`.
fn float_init(k: &FloatKnobs, rng: &mut StdRng) -> f64 {
    if k.init_uniform {
        let lo = k.min_value.max(k.init_mean - 2.0 * k.init_stdev);
        let hi = k.max_value.min(k.init_mean + 2.0 * k.init_stdev);
        if hi > lo { rng.random_range(lo..hi) } else { lo }
    } else {
        clamp(k.init_mean + k.init_stdev * normal(rng), k)
    }
}

/// neat-python's `FloatAttribute.mutate_value`: perturb with probability `mutate_rate`, else
/// redraw with probability `replace_rate`.
fn float_mutate(v: f64, k: &FloatKnobs, rng: &mut StdRng) -> f64 {
    let r: f64 = rng.random();
    if r < k.mutate_rate {
        clamp(v + k.mutate_power * normal(rng), k)
    } else if r < k.mutate_rate + k.replace_rate {
        float_init(k, rng)
    } else {
        v
    }
}

fn choose<T: Copy>(v: &[T], rng: &mut StdRng) -> T {
    v[rng.random_range(0..v.len())]
}

impl NodeGene {
    fn new(key: i64, c: &GenomeCtx, rng: &mut StdRng) -> Self {
        let r = c.r;
        NodeGene {
            key,
            bias: float_init(&r.bias, rng),
            response: float_init(&r.response, rng),
            activation: r.activation_default.unwrap_or_else(|| choose(&r.activation_options, rng)),
            aggregation: r.aggregation_default.unwrap_or_else(|| choose(&r.aggregation_options, rng)),
        }
    }

    fn mutate(&mut self, c: &GenomeCtx, rng: &mut StdRng) {
        self.bias = float_mutate(self.bias, &c.r.bias, rng);
        self.response = float_mutate(self.response, &c.r.response, rng);
        if c.cfg.activation_mutate_rate > 0.0 && rng.random::<f64>() < c.cfg.activation_mutate_rate {
            self.activation = choose(&c.r.activation_options, rng);
        }
        if c.cfg.aggregation_mutate_rate > 0.0 && rng.random::<f64>() < c.cfg.aggregation_mutate_rate {
            self.aggregation = choose(&c.r.aggregation_options, rng);
        }
    }

    fn distance(&self, o: &NodeGene, c: &GenomeCtx) -> f64 {
        let mut d = (self.bias - o.bias).abs() + (self.response - o.response).abs();
        d += f64::from(u8::from(self.activation != o.activation))
            + f64::from(u8::from(self.aggregation != o.aggregation));
        d * c.cfg.compatibility_weight_coefficient
    }

    /// Each attribute from either parent, by a coin flip.
    fn crossover(&self, o: &NodeGene, rng: &mut StdRng) -> NodeGene {
        let mut pick = || rng.random::<f64>() > 0.5;
        NodeGene {
            key: self.key,
            bias: if pick() { self.bias } else { o.bias },
            response: if pick() { self.response } else { o.response },
            activation: if pick() { self.activation } else { o.activation },
            aggregation: if pick() { self.aggregation } else { o.aggregation },
        }
    }
}

impl ConnGene {
    fn new(input: i64, output: i64, innovation: u64, c: &GenomeCtx, rng: &mut StdRng) -> Self {
        let enabled = c.r.enabled_default.unwrap_or_else(|| rng.random::<f64>() < 0.5);
        ConnGene { input, output, innovation, weight: float_init(&c.r.weight, rng), enabled }
    }

    fn mutate(&mut self, c: &GenomeCtx, rng: &mut StdRng) {
        self.weight = float_mutate(self.weight, &c.r.weight, rng);
        let cfg = c.cfg;
        let rate = cfg.enabled_mutate_rate
            + if self.enabled { cfg.enabled_rate_to_false_add } else { cfg.enabled_rate_to_true_add };
        if rate > 0.0 && rng.random::<f64>() < rate {
            self.enabled = rng.random::<f64>() < 0.5;
        }
    }

    fn distance(&self, o: &ConnGene, c: &GenomeCtx) -> f64 {
        let mut d = (self.weight - o.weight).abs();
        if self.enabled != o.enabled {
            d += c.cfg.compatibility_enable_penalty;
        }
        d * c.cfg.compatibility_weight_coefficient
    }

    /// Attributes by coin flips; a gene disabled in either parent is enabled with
    /// probability 0.25 (neat-python; the NEAT paper's rule).
    fn crossover(&self, o: &ConnGene, rng: &mut StdRng) -> ConnGene {
        let weight = if rng.random::<f64>() > 0.5 { self.weight } else { o.weight };
        let mut enabled = if rng.random::<f64>() > 0.5 { self.enabled } else { o.enabled };
        if !self.enabled || !o.enabled {
            enabled = rng.random::<f64>() >= 0.75;
        }
        ConnGene { weight, enabled, ..self.clone() }
    }
}

/// Whether adding `test` to the feed-forward graph `conns` closes a cycle.
pub fn creates_cycle(conns: &[(i64, i64)], test: (i64, i64)) -> bool {
    let (i, o) = test;
    if i == o {
        return true;
    }
    let mut visited = BTreeSet::from([o]);
    loop {
        let mut added = 0;
        for &(a, b) in conns {
            if visited.contains(&a) && !visited.contains(&b) {
                if b == i {
                    return true;
                }
                visited.insert(b);
                added += 1;
            }
        }
        if added == 0 {
            return false;
        }
    }
}

/// The nodes whose values can reach an output (outputs included, inputs not).
pub fn required_for_output(inputs: &[i64], outputs: &[i64], conns: &[(i64, i64)]) -> BTreeSet<i64> {
    let mut required: BTreeSet<i64> = outputs.iter().copied().collect();
    let mut s = required.clone();
    loop {
        let t: BTreeSet<i64> = conns.iter().filter(|(a, b)| s.contains(b) && !s.contains(a)).map(|c| c.0).collect();
        if t.is_empty() {
            break;
        }
        let layer: Vec<i64> = t.iter().copied().filter(|x| !inputs.contains(x)).collect();
        if layer.is_empty() {
            break;
        }
        required.extend(layer);
        s.extend(t);
    }
    required
}

/// The evaluation order: layers of required nodes, each computable from the inputs and the
/// layers before it; nodes without incoming connections (bias neurons) first.
pub fn feed_forward_layers(inputs: &[i64], outputs: &[i64], conns: &[(i64, i64)]) -> Vec<Vec<i64>> {
    let required = required_for_output(inputs, outputs, conns);
    let with_inputs: BTreeSet<i64> = conns.iter().map(|c| c.1).collect();
    let bias: Vec<i64> = required.iter().copied().filter(|n| !with_inputs.contains(n)).collect();
    let mut potential: BTreeSet<i64> = inputs.iter().copied().chain(bias.iter().copied()).collect();
    let mut layers = Vec::new();
    if !bias.is_empty() {
        layers.push(bias);
    }
    loop {
        let c: BTreeSet<i64> =
            conns.iter().filter(|(a, b)| potential.contains(a) && !potential.contains(b)).map(|c| c.1).collect();
        let next: Vec<i64> = c
            .into_iter()
            .filter(|n| {
                required.contains(n)
                    && conns.iter().filter(|(a, b)| b == n && required.contains(a)).all(|(a, _)| potential.contains(a))
            })
            .collect();
        if next.is_empty() {
            break;
        }
        potential.extend(next.iter().copied());
        layers.push(next);
    }
    layers
}

impl Genome {
    /// A new genome (neat-python's `configure_new`): output nodes, `num_hidden` hidden nodes,
    /// and the config's initial connections.
    pub fn new(key: u64, c: &GenomeCtx, inn: &mut Innovations, rng: &mut StdRng) -> Self {
        let mut g = Genome { key, nodes: BTreeMap::new(), conns: BTreeMap::new(), fitness: None };
        for &o in &c.outputs {
            g.nodes.insert(o, NodeGene::new(o, c, rng));
        }
        for _ in 0..c.cfg.num_hidden {
            let k = inn.new_node();
            g.nodes.insert(k, NodeGene::new(k, c, rng));
        }
        let hidden: Vec<i64> = g.nodes.keys().copied().filter(|&k| !c.is_output(k)).collect();
        let full = |direct: bool| {
            let mut pairs = Vec::new();
            if !hidden.is_empty() {
                pairs.extend(c.inputs.iter().flat_map(|&i| hidden.iter().map(move |&h| (i, h))));
                pairs.extend(hidden.iter().flat_map(|&h| c.outputs.iter().map(move |&o| (h, o))));
            }
            if direct || hidden.is_empty() {
                pairs.extend(c.inputs.iter().flat_map(|&i| c.outputs.iter().map(move |&o| (i, o))));
            }
            pairs
        };
        let pairs = match c.r.initial_connection {
            InitialConnection::Unconnected => Vec::new(),
            InitialConnection::FsNeat { hidden: with_hidden } => {
                let i = choose(&c.inputs, rng);
                let targets: Vec<i64> = if with_hidden { g.nodes.keys().copied().collect() } else { c.outputs.clone() };
                targets.into_iter().map(|o| (i, o)).collect()
            }
            InitialConnection::Full { direct } => full(direct),
            InitialConnection::Partial { direct, fraction } => {
                let mut all = full(direct);
                // Fisher-Yates, then the first round(len * fraction).
                for k in (1..all.len()).rev() {
                    all.swap(k, rng.random_range(0..=k));
                }
                all.truncate((all.len() as f64 * fraction).round() as usize);
                all
            }
        };
        for (i, o) in pairs {
            let innovation = inn.connection(i, o, 0);
            g.conns.insert((i, o), ConnGene::new(i, o, innovation, c, rng));
        }
        g
    }

    /// A child of two parents (neat-python's `configure_crossover`): connection genes lined
    /// up by innovation, matching ones mixed attribute by attribute, disjoint and excess ones
    /// from the fitter parent; node genes from the fitter parent, mixed where both have them.
    pub fn crossover(key: u64, a: &Genome, b: &Genome, rng: &mut StdRng) -> Genome {
        let (p1, p2) = if a.fitness.unwrap_or(f64::NEG_INFINITY) > b.fitness.unwrap_or(f64::NEG_INFINITY) {
            (a, b)
        } else {
            (b, a)
        };
        let by_innovation: HashMap<u64, &ConnGene> = p2.conns.values().map(|c| (c.innovation, c)).collect();
        let mut child = Genome { key, nodes: BTreeMap::new(), conns: BTreeMap::new(), fitness: None };
        let mut keys: Vec<(i64, i64)> = Vec::new();
        let mut genes: Vec<&ConnGene> = p1.conns.values().collect();
        genes.sort_by_key(|c| c.innovation);
        for c1 in genes {
            let gene = match by_innovation.get(&c1.innovation) {
                Some(c2) if (c2.input, c2.output) == (c1.input, c1.output) => c1.crossover(c2, rng),
                _ => c1.clone(),
            };
            let k = (gene.input, gene.output);
            if creates_cycle(&keys, k) {
                continue;
            }
            keys.push(k);
            child.conns.insert(k, gene);
        }
        for (k, n1) in &p1.nodes {
            let n = match p2.nodes.get(k) {
                Some(n2) => n1.crossover(n2, rng),
                None => n1.clone(),
            };
            child.nodes.insert(*k, n);
        }
        child
    }

    /// neat-python's `mutate`: structural mutations (each with its probability, or one of
    /// them with `single_structural_mutation`), then every gene's attributes.
    pub fn mutate(&mut self, c: &GenomeCtx, inn: &mut Innovations, rng: &mut StdRng) {
        let cfg = c.cfg;
        if cfg.single_structural_mutation {
            let total = cfg.node_add_prob + cfg.node_delete_prob + cfg.conn_add_prob + cfg.conn_delete_prob;
            let div = total.max(1.0);
            let r: f64 = rng.random();
            if r < cfg.node_add_prob / div {
                self.add_node(c, inn, rng);
            } else if r < (cfg.node_add_prob + cfg.node_delete_prob) / div {
                self.delete_node(c, rng);
            } else if r < (cfg.node_add_prob + cfg.node_delete_prob + cfg.conn_add_prob) / div {
                self.add_connection(c, inn, rng);
            } else if r < total / div {
                self.delete_connection(c, rng);
            }
        } else {
            if rng.random::<f64>() < cfg.node_add_prob {
                self.add_node(c, inn, rng);
            }
            if rng.random::<f64>() < cfg.node_delete_prob {
                self.delete_node(c, rng);
            }
            if rng.random::<f64>() < cfg.conn_add_prob {
                self.add_connection(c, inn, rng);
            }
            if rng.random::<f64>() < cfg.conn_delete_prob {
                self.delete_connection(c, rng);
            }
        }
        for g in self.conns.values_mut() {
            g.mutate(c, rng);
        }
        for n in self.nodes.values_mut() {
            n.mutate(c, rng);
        }
    }

    /// Split a random connection: it is disabled, a new node (bias 0) takes its place, fed
    /// with weight 1 and feeding on with the old weight.
    fn add_node(&mut self, c: &GenomeCtx, inn: &mut Innovations, rng: &mut StdRng) {
        if self.conns.is_empty() {
            if c.r.structural_surer {
                self.add_connection(c, inn, rng);
            }
            return;
        }
        let keys: Vec<(i64, i64)> = self.conns.keys().copied().collect();
        let (i, o) = choose(&keys, rng);
        let (node, in_innovation, out_innovation) = inn.split(i, o);
        if self.nodes.contains_key(&node) {
            return;
        }
        let mut n = NodeGene::new(node, c, rng);
        n.bias = 0.0;
        self.nodes.insert(node, n);
        let old = self.conns.get_mut(&(i, o)).expect("the chosen connection exists");
        old.enabled = false;
        let w = old.weight;
        let mut a = ConnGene::new(i, node, in_innovation, c, rng);
        (a.weight, a.enabled) = (1.0, true);
        let mut b = ConnGene::new(node, o, out_innovation, c, rng);
        (b.weight, b.enabled) = (w, true);
        self.conns.insert((i, node), a);
        self.conns.insert((node, o), b);
    }

    /// A connection from any node or input to any non-input node, unless it exists (with
    /// the surer variant: then it is enabled), joins two outputs, or closes a cycle.
    fn add_connection(&mut self, c: &GenomeCtx, inn: &mut Innovations, rng: &mut StdRng) {
        let outs: Vec<i64> = self.nodes.keys().copied().collect();
        let o = choose(&outs, rng);
        let ins: Vec<i64> =
            self.nodes.keys().copied().filter(|&k| !c.is_output(k)).chain(c.inputs.iter().copied()).collect();
        let i = choose(&ins, rng);
        if let Some(g) = self.conns.get_mut(&(i, o)) {
            if c.r.structural_surer {
                g.enabled = true;
            }
            return;
        }
        if c.is_output(i) && c.is_output(o) {
            return;
        }
        let keys: Vec<(i64, i64)> = self.conns.keys().copied().collect();
        if creates_cycle(&keys, (i, o)) {
            return;
        }
        let innovation = inn.connection(i, o, 1);
        self.conns.insert((i, o), ConnGene::new(i, o, innovation, c, rng));
    }

    /// Delete a random hidden node and its connections.
    fn delete_node(&mut self, c: &GenomeCtx, rng: &mut StdRng) {
        let hidden: Vec<i64> = self.nodes.keys().copied().filter(|&k| !c.is_output(k)).collect();
        if hidden.is_empty() {
            return;
        }
        let k = choose(&hidden, rng);
        self.conns.retain(|&(i, o), _| i != k && o != k);
        self.nodes.remove(&k);
        self.prune(c);
    }

    fn delete_connection(&mut self, c: &GenomeCtx, rng: &mut StdRng) {
        if self.conns.is_empty() {
            return;
        }
        let keys: Vec<(i64, i64)> = self.conns.keys().copied().collect();
        self.conns.remove(&choose(&keys, rng));
        self.prune(c);
    }

    /// Remove hidden nodes that can no longer reach an output, with their connections.
    fn prune(&mut self, c: &GenomeCtx) {
        let enabled: Vec<(i64, i64)> = self.conns.values().filter(|g| g.enabled).map(|g| (g.input, g.output)).collect();
        let required = required_for_output(&c.inputs, &c.outputs, &enabled);
        let dead: Vec<i64> = self.nodes.keys().copied().filter(|k| !c.is_output(*k) && !required.contains(k)).collect();
        for k in dead {
            self.nodes.remove(&k);
            self.conns.retain(|&(i, o), _| i != k && o != k);
        }
    }

    /// neat-python's compatibility distance: node genes (disjoint count and attribute
    /// differences, over the larger genome's node count) plus connection genes by innovation
    /// (homologous differences, disjoint and excess counts, over the larger connection count).
    pub fn distance(&self, o: &Genome, c: &GenomeCtx) -> f64 {
        distance(&self.genes_by_innovation(), &o.genes_by_innovation(), self, o, c)
    }

    /// The connection genes sorted by innovation: what [`distance`] lines up (built once
    /// per genome when many distances are taken).
    pub fn genes_by_innovation(&self) -> Vec<&ConnGene> {
        let mut v: Vec<&ConnGene> = self.conns.values().collect();
        v.sort_unstable_by_key(|g| g.innovation);
        v
    }

    /// (nodes, enabled connections): neat-python's `size`.
    pub fn size(&self) -> (usize, usize) {
        (self.nodes.len(), self.conns.values().filter(|g| g.enabled).count())
    }
}

/// [`Genome::distance`] with each genome's connections already sorted by innovation
/// ([`Genome::genes_by_innovation`]): one merge, no allocation.
pub fn distance(a: &[&ConnGene], b: &[&ConnGene], ga: &Genome, gb: &Genome, c: &GenomeCtx) -> f64 {
    let cfg = c.cfg;
    let mut node_distance = 0.0;
    if cfg.compatibility_include_node_genes && !(ga.nodes.is_empty() && gb.nodes.is_empty()) {
        let mut disjoint = gb.nodes.keys().filter(|k| !ga.nodes.contains_key(k)).count() as f64;
        for (k, n1) in &ga.nodes {
            match gb.nodes.get(k) {
                Some(n2) => node_distance += n1.distance(n2, c),
                None => disjoint += 1.0,
            }
        }
        let max_nodes = ga.nodes.len().max(gb.nodes.len()) as f64;
        node_distance = (node_distance + cfg.compatibility_disjoint_coefficient * disjoint) / max_nodes;
    }
    if a.is_empty() && b.is_empty() {
        return node_distance;
    }
    let a_max = a.last().map_or(0, |g| g.innovation);
    let b_max = b.last().map_or(0, |g| g.innovation);
    // Homologous differences summed in `a`'s innovation order; the counts are whole numbers.
    let (mut homologous, mut disjoint, mut excess) = (0.0, 0.0, 0.0);
    let (mut i, mut j) = (0, 0);
    while i < a.len() || j < b.len() {
        match (a.get(i), b.get(j)) {
            (Some(x), Some(y)) if x.innovation == y.innovation => {
                if (x.input, x.output) == (y.input, y.output) {
                    homologous += x.distance(y, c);
                } else {
                    disjoint += 2.0;
                }
                (i, j) = (i + 1, j + 1);
            }
            (Some(x), y) if y.is_none_or(|y| x.innovation < y.innovation) => {
                if x.innovation > b_max {
                    excess += 1.0;
                } else {
                    disjoint += 1.0;
                }
                i += 1;
            }
            (_, Some(y)) => {
                if y.innovation > a_max {
                    excess += 1.0;
                } else {
                    disjoint += 1.0;
                }
                j += 1;
            }
            (_, None) => unreachable!("the loop runs while either side has genes"),
        }
    }
    let max_conn = a.len().max(b.len()) as f64;
    node_distance
        + (homologous + cfg.compatibility_disjoint_coefficient * disjoint + c.r.excess_coefficient * excess) / max_conn
}
