// The per-instance bookkeeping and the frame ring, shared by the batch kernels (batch.wgsl)
// and the learner's frame gather (gather.wgsl). Mirror of sim::Meta and render::StackView.

// Mirror of sim::Meta (16 bytes).
struct Meta {
    episode: u32,
    t: u32,
    ep_return: f32,
    stack: u32,
}

// [N, RING_SLOTS, 64, 64] u8 frames, four pixels per word (little-endian).
const RING_SLOTS: u32 = 5u;
const FRAME_WORDS: u32 = 1024u;
const STACK_FRAMES: u32 = 4u;

// The ring position in `Meta.stack`: head | len << 4 | final_len << 8 (render::StackView).
const STACK_START: u32 = 16u;

// StackView::push: the next slot becomes the head; the stack grows up to STACK_FRAMES.
fn stack_push(v: u32) -> u32 {
    let head = (v & 15u) + 1u;
    let len = min(((v >> 4u) & 15u) + 1u, STACK_FRAMES);
    return (head % RING_SLOTS) | (len << 4u) | (v & 0xF00u);
}

// StackView::restart: a new episode's first frame in the next slot; the ended episode's
// length is kept as final_len.
fn stack_restart(v: u32) -> u32 {
    return (((v & 15u) + 1u) % RING_SLOTS) | (1u << 4u) | (((v >> 4u) & 15u) << 8u);
}

// StackView::final_stack: the view of the stack the last finished episode ended with.
fn stack_final(v: u32) -> u32 {
    let head = ((v & 0xFu) + RING_SLOTS - 1u) % RING_SLOTS;
    let len = max((v >> 8u) & 0xFu, 1u);
    return head | (len << 4u);
}

// StackView::slot: the ring slot of frame j (0 oldest) of the stack, the first frame
// repeated while the episode is younger than the stack.
fn stack_slot(v: u32, j: u32) -> u32 {
    let len = max((v >> 4u) & 0xFu, 1u);
    let age = min(STACK_FRAMES - 1u - j, len - 1u);
    return ((v & 0xFu) + RING_SLOTS - age) % RING_SLOTS;
}
