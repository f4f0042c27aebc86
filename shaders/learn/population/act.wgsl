// The networks' outputs as env actions `[rows, action_dim]`, written where the batch steps
// from (composed after network.wgsl): population/mod.rs's `to_actions` with outputs clamped
// to [-1, 1] for a box. A finished row gets the HOLD bits in its first component, so the
// batch leaves it as it is (sim/vec_env.rs's `HOLD`).

@group(0) @binding(6) var<storage, read> done: array<u32>;
// [kind (0 discrete, 1 box), dim, low[dim], high[dim]]
@group(0) @binding(7) var<storage, read> space: array<f32>;
@group(0) @binding(8) var<storage, read_write> actions: array<f32>;

const HOLD: u32 = 0xFFFFFFFFu;

@compute @workgroup_size(64)
fn act_main(@builtin(global_invocation_id) id: vec3<u32>) {
    let row = row_index(id);
    if (row >= params.rows) {
        return;
    }
    let no = params.pins >> 16u;
    let dim = u32(space[1]);
    if (done[row] != 0u) {
        actions[row * dim] = bitcast<f32>(HOLD);
        for (var j = 1u; j < dim; j++) {
            actions[row * dim + j] = space[2u + j];
        }
        return;
    }
    let g = evaluate(row);
    if (space[0] == 0.0) {
        // Argmax, the first of equal outputs.
        var best = 0u;
        var best_v = output(g, 0u);
        for (var o = 1u; o < no; o++) {
            let v = output(g, o);
            if (v > best_v) {
                best = o;
                best_v = v;
            }
        }
        actions[row] = f32(best);
    } else {
        for (var j = 0u; j < dim; j++) {
            let u = clamp(output(g, j), -1.0, 1.0);
            let low = space[2u + j];
            let high = space[2u + dim + j];
            actions[row * dim + j] = low + (high - low) * 0.5 * (u + 1.0);
        }
    }
}
