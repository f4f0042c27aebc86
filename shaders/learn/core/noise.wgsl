// Uniform noise for the learner's device samplers, into an f32 tensor: element k of the
// draw keyed `key` is `rng::open_uniform(key, k)` (src/rng.rs), in (0, 1) (never 0 or 1, so
// the samplers' logarithms are finite). Composed after common/rng.wgsl.

struct Noise {
    count: u32,
    key: u32,
    // Invocations per row of the 2-D dispatch (x groups * 64).
    row: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> nz: Noise;
@group(0) @binding(1) var<storage, read_write> noise_out: array<f32>;

@compute @workgroup_size(64)
fn noise_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.y * nz.row + gid.x;
    if (k >= nz.count) {
        return;
    }
    var r = rng_new(nz.key, k);
    noise_out[k] = (f32(rng_next(&r) >> 8u) + 0.5) * (1.0 / 16777216.0);
}
