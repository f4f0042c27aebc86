// The batch layer on the GPU, mirror of src/sim/cpu.rs: one invocation per instance steps,
// auto-resets and observes (`step_main`); one workgroup per instance rasterises its frame
// into the 5-slot ring (`render_main`). Composed after the env's file, which defines
// Params, State, reset, step, observe (-> Obs) and draw (-> Scene), and after ring.wgsl
// (Meta, the ring's packing).

struct Batch {
    num_envs: u32,
    seed: u32,
    max_steps: u32,
    obs_dim: u32,
    act_dim: u32,
    // n of Discrete(n), 0 for a Box.
    act_discrete: u32,
    act_low: f32,
    act_high: f32,
    pixels: u32,
    rand_seed: u32,
    // Added to the instance index in RNG keys.
    index_base: u32,
    // Physics steps per step, same action, rewards summed, stop at the first end.
    action_repeat: u32,
}

struct StepOut {
    reward: f32,
    terminated: bool,
}

// OBS_MAX: the env's `Env::OBS_MAX`, declared by `compose`.
struct Obs {
    v: array<f32, OBS_MAX>,
}

@group(0) @binding(0) var<storage, read> params: Params;
@group(0) @binding(1) var<uniform> batch: Batch;
@group(0) @binding(2) var<storage, read_write> states: array<State>;
@group(0) @binding(3) var<storage, read_write> metas: array<Meta>;
@group(0) @binding(4) var<storage, read_write> actions: array<f32>;
@group(0) @binding(5) var<storage, read_write> obs: array<f32>;
@group(0) @binding(6) var<storage, read_write> rewards: array<f32>;
// bit 0 terminated, bit 1 truncated
@group(0) @binding(7) var<storage, read_write> flags: array<u32>;
@group(0) @binding(8) var<storage, read_write> final_states: array<State>;
@group(0) @binding(9) var<storage, read_write> final_obs: array<f32>;
@group(0) @binding(10) var<storage, read_write> final_meta: array<Meta>;
// [N, 5, 64, 64] u8 frames, four pixels per word (little-endian)
@group(0) @binding(11) var<storage, read_write> ring: array<u32>;

fn instance_index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 64u;
}

fn write_obs(i: u32, o: Obs) {
    for (var j = 0u; j < batch.obs_dim; j = j + 1u) {
        obs[i * batch.obs_dim + j] = o.v[j];
    }
}

@compute @workgroup_size(64)
fn reset_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = instance_index(gid, nwg);
    if (i >= batch.num_envs) {
        return;
    }
    var rng = rng_new(episode_key(batch.seed, batch.index_base + i, 0u), 0u);
    let s = reset(&rng);
    states[i] = s;
    metas[i] = Meta(0u, 0u, 0.0, STACK_START);
    rewards[i] = 0.0;
    flags[i] = 0u;
    if (batch.pixels == 0u) {
        write_obs(i, observe(s));
    }
}

@compute @workgroup_size(64)
fn step_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = instance_index(gid, nwg);
    if (i >= batch.num_envs) {
        return;
    }
    // An action whose first component has the HOLD bits (a NaN the host never passes
    // otherwise) leaves the instance as it is for this step (VecEnv::step_holding).
    if (bitcast<u32>(actions[i * batch.act_dim]) == 0xFFFFFFFFu) {
        rewards[i] = 0.0;
        flags[i] = 0u;
        return;
    }
    var s = states[i];
    var m = metas[i];
    var a = vec4<f32>(0.0);
    for (var j = 0u; j < batch.act_dim; j = j + 1u) {
        a[j] = actions[i * batch.act_dim + j];
    }
    var reward = 0.0;
    var terminated = false;
    for (var k = 0u; k < batch.action_repeat; k = k + 1u) {
        var rng = rng_new(episode_key(batch.seed, batch.index_base + i, m.episode), m.t + 1u);
        let out = step(&s, a, &rng);
        m.t = m.t + 1u;
        m.ep_return = m.ep_return + out.reward;
        reward = reward + out.reward;
        terminated = out.terminated;
        if (terminated || m.t >= batch.max_steps) {
            break;
        }
    }
    let truncated = m.t >= batch.max_steps;
    rewards[i] = reward;
    flags[i] = u32(terminated) | (u32(truncated) << 1u);
    var view = stack_push(m.stack);
    if (terminated || truncated) {
        final_states[i] = s;
        final_meta[i] = m;
        if (batch.pixels == 0u) {
            let o = observe(s);
            for (var j = 0u; j < batch.obs_dim; j = j + 1u) {
                final_obs[i * batch.obs_dim + j] = o.v[j];
            }
        }
        m.episode = m.episode + 1u;
        m.t = 0u;
        m.ep_return = 0.0;
        var r0 = rng_new(episode_key(batch.seed, batch.index_base + i, m.episode), 0u);
        s = reset(&r0);
        view = stack_restart(view);
    }
    if (batch.pixels != 0u) {
        m.stack = view;
    } else {
        write_obs(i, observe(s));
    }
    states[i] = s;
    metas[i] = m;
}

fn write_row(sc: ptr<function, Scene>, i: u32, slot: u32, row: u32) {
    let base = (i * RING_SLOTS + slot) * FRAME_WORDS + row * 16u;
    for (var w = 0u; w < 16u; w = w + 1u) {
        var word = 0u;
        for (var b = 0u; b < 4u; b = b + 1u) {
            word = word | (shade(sc, w * 4u + b, row) << (8u * b));
        }
        ring[base + w] = word;
    }
}

// One workgroup per instance, one invocation per row. After `step_main`, the new frame goes
// to the ring head; a finished instance also gets its terminal frame in the slot before.
@compute @workgroup_size(64)
fn render_main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = wg.x + wg.y * nwg.x;
    if (i >= batch.num_envs) {
        return;
    }
    let head = metas[i].stack & 15u;
    if ((flags[i] & 3u) != 0u) {
        var fin = draw(final_states[i]);
        write_row(&fin, i, (head + RING_SLOTS - 1u) % RING_SLOTS, lid.x);
    }
    var sc = draw(states[i]);
    write_row(&sc, i, head, lid.x);
}

// Uniform random valid actions from the counter RNG (benchmarks, fixed random policies).
@compute @workgroup_size(64)
fn random_actions_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = instance_index(gid, nwg);
    if (i >= batch.num_envs) {
        return;
    }
    let m = metas[i];
    var r = rng_new(episode_key(batch.rand_seed, batch.index_base + i, m.episode), m.t + 1u);
    for (var j = 0u; j < batch.act_dim; j = j + 1u) {
        let u = rng_uniform(&r);
        var v = batch.act_low + (batch.act_high - batch.act_low) * u;
        if (batch.act_discrete > 0u) {
            v = f32(min(u32(u * f32(batch.act_discrete)), batch.act_discrete - 1u));
        }
        actions[i * batch.act_dim + j] = v;
    }
}
