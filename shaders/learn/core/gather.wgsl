// Frame stacks out of the simulator's frame ring, into a learner's f32 tensor, on the
// device: the [N, 4, 64, 64] observation (oldest frame first) as floats 0..255, or with
// `final_stacks` the stack each instance's last finished episode ended with.
// Composed after ring.wgsl (Meta, the ring's packing: `stack_slot`, `stack_final`).

struct Gather {
    num_envs: u32,
    final_stacks: u32,
    // Invocations per row of the 2-D dispatch (x groups * 64).
    row: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> g: Gather;
@group(0) @binding(1) var<storage, read> metas: array<Meta>;
@group(0) @binding(2) var<storage, read> ring: array<u32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

// One invocation per ring word read: instance, frame j, word w of the frame.
@compute @workgroup_size(64)
fn gather_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.y * g.row + gid.x;
    let per_instance = STACK_FRAMES * FRAME_WORDS;
    if (k >= g.num_envs * per_instance) {
        return;
    }
    let i = k / per_instance;
    let j = (k % per_instance) / FRAME_WORDS;
    let w = k % FRAME_WORDS;
    var v = metas[i].stack;
    if (g.final_stacks != 0u) {
        v = stack_final(v);
    }
    let word = ring[(i * RING_SLOTS + stack_slot(v, j)) * FRAME_WORDS + w];
    let o = ((i * STACK_FRAMES + j) * FRAME_WORDS + w) * 4u;
    out[o] = f32(word & 0xFFu);
    out[o + 1u] = f32((word >> 8u) & 0xFFu);
    out[o + 2u] = f32((word >> 16u) & 0xFFu);
    out[o + 3u] = f32(word >> 24u);
}
