// Frame stacks out of the simulator's frame ring, into a learner's f32 tensor, on the
// device: the [N, 4, 64, 64] observation (oldest frame first) as floats 0..255, or with
// `final_stacks` the stack each instance's last finished episode ended with.
// The ring position in `Meta.stack` is `render::StackView` (bits 0-3 head, 4-7 len,
// 8-11 final_len); `slot` below is `StackView::slot`, `final_view` `StackView::final_stack`.

struct Gather {
    num_envs: u32,
    final_stacks: u32,
    // Invocations per row of the 2-D dispatch (x groups * 64).
    row: u32,
    _pad: u32,
}

struct Meta {
    episode: u32,
    t: u32,
    ep_return: f32,
    stack: u32,
}

const SLOTS: u32 = 5u;
const FRAME_WORDS: u32 = 1024u; // 64 * 64 u8 pixels, 4 per word
const STACK_FRAMES: u32 = 4u;

@group(0) @binding(0) var<uniform> g: Gather;
@group(0) @binding(1) var<storage, read> metas: array<Meta>;
@group(0) @binding(2) var<storage, read> ring: array<u32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

fn final_view(v: u32) -> u32 {
    let head = ((v & 0xFu) + SLOTS - 1u) % SLOTS;
    let len = max((v >> 8u) & 0xFu, 1u);
    return head | (len << 4u);
}

fn slot(v: u32, j: u32) -> u32 {
    let len = max((v >> 4u) & 0xFu, 1u);
    let age = min(STACK_FRAMES - 1u - j, len - 1u);
    return ((v & 0xFu) + SLOTS - age) % SLOTS;
}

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
        v = final_view(v);
    }
    let word = ring[(i * SLOTS + slot(v, j)) * FRAME_WORDS + w];
    let o = ((i * STACK_FRAMES + j) * FRAME_WORDS + w) * 4u;
    out[o] = f32(word & 0xFFu);
    out[o + 1u] = f32((word >> 8u) & 0xFFu);
    out[o + 2u] = f32((word >> 16u) & 0xFFu);
    out[o + 3u] = f32(word >> 24u);
}
