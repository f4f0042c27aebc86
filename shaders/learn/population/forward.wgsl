// The networks' outputs `[rows, outputs]` (composed after network.wgsl).

@group(0) @binding(6) var<storage, read_write> y: array<f32>;

@compute @workgroup_size(64)
fn forward_main(@builtin(global_invocation_id) id: vec3<u32>) {
    let row = row_index(id);
    if (row >= params.rows) {
        return;
    }
    let no = params.pins >> 16u;
    let g = evaluate(row);
    for (var o = 0u; o < no; o++) {
        y[row * no + o] = output(g, o);
    }
}
