// A population's feed-forward NEAT networks on the device, one invocation per batch row:
// row r plays genome r / per. The genomes are padded into flat arrays as TensorNEAT lays them
// out (src/learn/neat/gpu.rs builds them from network.rs's `Network`s): per genome a range of
// nodes in evaluation order, per node a range of incoming links, per genome its output slots.
// The arithmetic is network.rs's `Network::forward` (neat-python's activations). Composed
// with one entry file: forward.wgsl (the outputs) or act.wgsl (env actions).

struct Params {
    rows: u32,
    per: u32,
    // Invocations per grid row (the dispatch is 2-D when rows exceed one dimension).
    row_stride: u32,
    // num_inputs | num_outputs << 16
    pins: u32,
}

// 32 bytes: activation, aggregation, bias, response, first link, link count, padding.
struct NodeEval {
    activation: u32,
    aggregation: u32,
    bias: f32,
    response: f32,
    first: u32,
    count: u32,
    _pad0: u32,
    _pad1: u32,
}

// 16 bytes: the genome's first node, node count, first output slot, padding.
struct GenomeRange {
    first_node: u32,
    nodes: u32,
    first_output: u32,
    _pad: u32,
}

// A link: the source value slot and the weight's bits.
struct Link {
    src: u32,
    weight: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> genomes: array<GenomeRange>;
@group(0) @binding(2) var<storage, read> nodes: array<NodeEval>;
@group(0) @binding(3) var<storage, read> links: array<Link>;
@group(0) @binding(4) var<storage, read> out_slots: array<u32>;
@group(0) @binding(5) var<storage, read> obs: array<f32>;

// Value slots per network: inputs then evaluated nodes (gpu.rs refuses larger networks).
const MAX_SLOTS: u32 = 256u;
const NO_SLOT: u32 = 0xFFFFFFFFu;

var<private> values: array<f32, 256>;

fn activate(kind: u32, z: f32) -> f32 {
    switch kind {
        case 0u: { return 1.0 / (1.0 + exp(-clamp(5.0 * z, -60.0, 60.0))); } // sigmoid
        case 1u: { return tanh(clamp(2.5 * z, -60.0, 60.0)); }              // tanh
        case 2u: { return max(z, 0.0); }                                    // relu
        case 3u: { return z; }                                              // identity
        case 4u: { return clamp(z, -1.0, 1.0); }                            // clamped
        case 5u: { let c = clamp(z, -3.4, 3.4); return exp(-5.0 * c * c); } // gauss
        case 6u: { return sin(clamp(5.0 * z, -60.0, 60.0)); }               // sin
        case 7u: { return abs(z); }                                         // abs
        default: {                                  // an ES layer's tanh (nets.rs's fast_tanh)
            let x = clamp(z, -15.0, 15.0);
            return 1.0 - 2.0 / (exp(2.0 * x) + 1.0);
        }
    }
}

// The node's aggregation of its weighted inputs (an empty max / min / maxabs / mean is 0,
// an empty product 1, as on the host).
fn aggregate(node: NodeEval) -> f32 {
    let kind = node.aggregation;
    var acc = select(0.0, 1.0, kind == 1u);
    for (var k = 0u; k < node.count; k++) {
        let l = links[node.first + k];
        let x = values[l.src] * l.weight;
        if (k == 0u && kind >= 2u && kind <= 4u) {
            acc = x;
            continue;
        }
        switch kind {
            case 0u, 5u: { acc += x; }                                // sum, mean
            case 1u: { acc *= x; }                                    // product
            case 2u: { acc = max(acc, x); }                           // max
            case 3u: { acc = min(acc, x); }                           // min
            default: { acc = select(acc, x, abs(x) > abs(acc)); }     // maxabs
        }
    }
    if (kind == 5u && node.count > 0u) {
        acc /= f32(node.count);
    }
    return acc;
}

// Evaluate row `row`'s network into `values`; returns its genome's range.
fn evaluate(row: u32) -> GenomeRange {
    let ni = params.pins & 0xFFFFu;
    let g = genomes[row / params.per];
    for (var i = 0u; i < ni; i++) {
        values[i] = obs[row * ni + i];
    }
    for (var j = 0u; j < g.nodes; j++) {
        let node = nodes[g.first_node + j];
        values[ni + j] = activate(node.activation, node.bias + node.response * aggregate(node));
    }
    return g;
}

// Output `o` of the network `evaluate` last ran (0 for an output without a path).
fn output(g: GenomeRange, o: u32) -> f32 {
    let slot = out_slots[g.first_output + o];
    return select(values[min(slot, MAX_SLOTS - 1u)], 0.0, slot == NO_SLOT);
}

fn row_index(id: vec3<u32>) -> u32 {
    return id.x + id.y * params.row_stride;
}
