// lunar_lander: mirror of src/envs/lunar_lander.rs, on shaders/physics/physics.wgsl. The
// shapes, joints and Gymnasium's f64 constants (as the f32 the CPU rounds them to) come from
// `LunarLander::wgsl_consts`. Gymnasium's own arithmetic (the engines' impulses, the
// observation, the shaping) runs in f64 on the CPU and in f32 here: the GPU parity test's
// tolerance covers the difference.

const NB: u32 = 3u;
const NJ: u32 = 2u;
const NC: u32 = 16u;
const NE: u32 = 11u;
const CHUNKS: u32 = 11u;

struct Params {
    // 0 continuous, 1 discrete
    action_mode: u32,
    gravity: f32,
    enable_wind: u32,
    wind_power: f32,
    turbulence_power: f32,
    dispersion: f32,
    velocity_iterations: u32,
    position_iterations: u32,
    max_episode_steps: u32,
}

struct State {
    bodies: array<Body, NB>,
    joints: array<Joint, NJ>,
    contacts: array<Contact, NC>,
    terrain: array<f32, CHUNKS>,
    next_stamp: u32,
    prev_shaping: f32,
    first: u32,
    leg_contact: array<u32, 2>,
    wind_idx: i32,
    torque_idx: i32,
    landed: u32,
    _pad: array<u32, 3>,
}

// The chunks' x (a private copy: a constant array is indexed at run time).
var<private> pw_chunk_x: array<f32, CHUNKS> = LL_CHUNK_X;

// The world's edges: the floor, then one per chunk gap.
fn ll_edges(terrain: array<f32, CHUNKS>) {
    pw_edges[0] = Edge(v2(0.0, 0.0), v2(LL_W, 0.0), 0.2, 0.0);
    for (var i = 0u; i < CHUNKS - 1u; i = i + 1u) {
        pw_edges[i + 1u] = Edge(v2(pw_chunk_x[i], terrain[i]), v2(pw_chunk_x[i + 1u], terrain[i + 1u]), 0.1, 0.0);
    }
}

fn ll_load(s: ptr<function, State>) {
    pw = WorldConst(v2(0.0, params.gravity), LL_DT, params.velocity_iterations, params.position_iterations, true);
    pw_shapes = array<Polygon, NB>(LL_LANDER, LL_LEG, LL_LEG);
    pw_jdefs = array<JointDef, NJ>(LL_JOINT_0, LL_JOINT_1);
    // Box2D's body list, newest first: leg 1, leg 0, lander.
    pw_order = array<u32, NB>(2u, 1u, 0u);
    ll_edges((*s).terrain);
    pw_bodies = (*s).bodies;
    pw_joints = (*s).joints;
    pw_contacts = (*s).contacts;
    pw_next_stamp = (*s).next_stamp;
}

fn ll_store(s: ptr<function, State>) {
    (*s).bodies = pw_bodies;
    (*s).joints = pw_joints;
    (*s).contacts = pw_contacts;
    (*s).next_stamp = pw_next_stamp;
}

// Gymnasium's terrain: the pad's heights flattened, then each chunk the mean of three.
fn ll_terrain(heights: array<f32, 12>) -> array<f32, CHUNKS> {
    var h = heights;
    for (var i = CHUNKS / 2u - 2u; i <= CHUNKS / 2u + 2u; i = i + 1u) {
        h[i] = LL_HELIPAD_Y;
    }
    var out: array<f32, CHUNKS>;
    for (var i = 0u; i < CHUNKS; i = i + 1u) {
        var prev = h[CHUNKS];
        if (i > 0u) {
            prev = h[i - 1u];
        }
        out[i] = 0.33 * (prev + h[i] + h[i + 1u]);
    }
    return out;
}

fn ll_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

fn ll_wind_phase(k: i32) -> f32 {
    let x = f32(k);
    return tanh(sin(0.02 * x) + sin(B2_PI * 0.01 * x));
}

fn ll_state_obs(s: State) -> array<f32, 8> {
    let b = s.bodies[0];
    return array<f32, 8>(
        (b.px - LL_HALF_W) / LL_HALF_W,
        (b.py - LL_PAD_OBS_Y) / LL_HALF_H,
        b.vx * LL_HALF_W / LL_FPS,
        b.vy * LL_HALF_H / LL_FPS,
        b.a,
        20.0 * b.w / LL_FPS,
        f32(s.leg_contact[0]),
        f32(s.leg_contact[1]),
    );
}

fn ll_on_pad(b: Body) -> bool {
    return b.px >= LL_HELIPAD_X1 && b.px <= LL_HELIPAD_X2;
}

// One of Gymnasium's steps: wind, engines, world.Step, observation and reward.
fn ll_advance(s: ptr<function, State>, action: vec4<f32>, rng: ptr<function, Rng>, dt_ratio: f32) -> StepOut {
    ll_load(s);
    if (params.enable_wind != 0u && (*s).leg_contact[0] == 0u && (*s).leg_contact[1] == 0u) {
        let wind_mag = ll_wind_phase((*s).wind_idx) * params.wind_power;
        (*s).wind_idx = (*s).wind_idx + 1;
        body_apply_force_to_center(0u, v2(wind_mag, 0.0));
        let torque_mag = ll_wind_phase((*s).torque_idx) * params.turbulence_power;
        (*s).torque_idx = (*s).torque_idx + 1;
        body_apply_torque(0u, torque_mag);
    }
    let angle = pw_bodies[0].a;
    let tip = v2(sin(angle), cos(angle));
    let side = v2(-tip.y, tip.x);
    let k = params.dispersion;
    let d0 = k * rng_range(rng, -1.0, 1.0) / LL_SCALE;
    let d1 = k * rng_range(rng, -1.0, 1.0) / LL_SCALE;
    var m_power = 0.0;
    var lateral = false;
    var direction = 0.0;
    var power = 0.0;
    if (params.action_mode == 1u) {
        let a = u32(action.x);
        m_power = select(0.0, 1.0, a == 2u);
        if (a == 1u || a == 3u) {
            lateral = true;
            direction = f32(a) - 2.0;
            power = 1.0;
        }
    } else {
        if (action.x > 0.0) {
            m_power = (clamp(action.x, 0.0, 1.0) + 1.0) * 0.5;
        }
        if (abs(action.y) > 0.5) {
            lateral = true;
            direction = sign(action.y);
            power = clamp(abs(action.y), 0.5, 1.0);
        }
    }
    let lx = pw_bodies[0].px;
    let ly = pw_bodies[0].py;
    if (m_power > 0.0) {
        let ox = tip.x * (LL_MAIN_Y + 2.0 * d0) + side.x * d1;
        let oy = -tip.y * (LL_MAIN_Y + 2.0 * d0) - side.y * d1;
        let pos = v2(lx + ox, ly + oy);
        let imp = v2(-ox * LL_MAIN_POWER * m_power, -oy * LL_MAIN_POWER * m_power);
        body_apply_linear_impulse(0u, imp, pos);
    }
    var s_power = 0.0;
    if (lateral) {
        s_power = power;
        let ox = tip.x * d0 + side.x * (3.0 * d1 + direction * LL_SIDE_AWAY);
        let oy = -tip.y * d0 - side.y * (3.0 * d1 + direction * LL_SIDE_AWAY);
        let pos = v2(lx + ox - tip.x * LL_SIDE_X, ly + oy + tip.y * LL_SIDE_HEIGHT);
        let imp = v2(-ox * LL_SIDE_POWER * s_power, -oy * LL_SIDE_POWER * s_power);
        body_apply_linear_impulse(0u, imp, pos);
    }
    world_step(dt_ratio);
    let overflow = pw_events.overflow;
    let game_over = (pw_events.begin & 1u) != 0u;
    for (var leg = 0u; leg < 2u; leg = leg + 1u) {
        let bit = 1u << (leg + 1u);
        if ((pw_events.touch_set & bit) != 0u) {
            (*s).leg_contact[leg] = u32((pw_events.touch & bit) != 0u);
        }
    }
    ll_store(s);

    let st = ll_state_obs(*s);
    let shaping = -100.0 * sqrt(st[0] * st[0] + st[1] * st[1]) - 100.0 * sqrt(st[2] * st[2] + st[3] * st[3])
        - 100.0 * abs(st[4]) + 10.0 * st[6] + 10.0 * st[7];
    var reward = shaping - (*s).prev_shaping;
    if ((*s).first == 1u) {
        reward = 0.0;
    }
    (*s).prev_shaping = shaping;
    (*s).first = 0u;
    reward = reward - m_power * 0.30;
    reward = reward - s_power * 0.03;
    var finite = true;
    for (var b = 0u; b < NB; b = b + 1u) {
        let body = (*s).bodies[b];
        finite = finite && ll_finite(body.px) && ll_finite(body.py) && ll_finite(body.a) && ll_finite(body.vx)
            && ll_finite(body.vy) && ll_finite(body.w);
    }
    var terminated = false;
    if (game_over || abs(st[0]) >= 1.0 || !finite || overflow) {
        terminated = true;
        reward = -100.0;
    }
    if ((*s).bodies[0].awake == 0u) {
        terminated = true;
        reward = 100.0;
        let both = (*s).leg_contact[0] == 1u && (*s).leg_contact[1] == 1u;
        (*s).landed = u32(both && ll_on_pad((*s).bodies[1]) && ll_on_pad((*s).bodies[2]));
    }
    return StepOut(reward, terminated);
}

// A fresh world from the reset's draws, after Gymnasium's reset step (no action).
fn reset(rng: ptr<function, Rng>) -> State {
    var heights: array<f32, 12>;
    for (var i = 0u; i < CHUNKS + 1u; i = i + 1u) {
        heights[i] = rng_range(rng, 0.0, LL_H_HALF);
    }
    let fx = rng_range(rng, -LL_INITIAL_RANDOM, LL_INITIAL_RANDOM);
    let fy = rng_range(rng, -LL_INITIAL_RANDOM, LL_INITIAL_RANDOM);
    var wind_idx = 0;
    var torque_idx = 0;
    if (params.enable_wind != 0u) {
        wind_idx = i32(rng_next(rng) % 19998u) - 9999;
        torque_idx = i32(rng_next(rng) % 19998u) - 9999;
    }
    var s: State;
    s.terrain = ll_terrain(heights);
    ll_load(&s);
    pw_bodies[0] = body_new(v2(LL_INITIAL_X, LL_INITIAL_Y), 0.0, 0u);
    body_apply_force_to_center(0u, v2(fx, fy));
    pw_bodies[1] = body_new(v2(LL_LEG_X0, LL_INITIAL_Y), LL_LEG_ANGLE0, 1u);
    pw_bodies[2] = body_new(v2(LL_LEG_X1, LL_INITIAL_Y), LL_LEG_ANGLE1, 2u);
    pw_joints[0].motor_speed = LL_MOTOR_SPEED0;
    pw_joints[1].motor_speed = LL_MOTOR_SPEED1;
    s.wind_idx = wind_idx;
    s.torque_idx = torque_idx;
    s.first = 1u;
    // The world's first step finds the new fixtures' pairs (none touch at this height).
    find_new_contacts();
    ll_store(&s);
    ll_advance(&s, vec4<f32>(0.0), rng, 0.0);
    return s;
}

fn step(s: ptr<function, State>, action: vec4<f32>, rng: ptr<function, Rng>) -> StepOut {
    return ll_advance(s, action, rng, LL_DT_RATIO);
}

fn observe(s: State) -> Obs {
    let st = ll_state_obs(s);
    var o: Obs;
    for (var j = 0u; j < 8u; j = j + 1u) {
        o.v[j] = st[j];
    }
    return o;
}

fn ll_world_pt(b: Body, v: vec2<f32>) -> vec2<f32> {
    return v2(b.qc * v.x - b.qs * v.y + b.px, b.qs * v.x + b.qc * v.y + b.py);
}

fn draw(s: State) -> Scene {
    var sc = scene_new(view_y_up(0.0, LL_W, 0.0, LL_H));
    for (var i = 1u; i < CHUNKS; i = i + 1u) {
        let a = v2(pw_chunk_x[i - 1u], s.terrain[i - 1u]);
        let b = v2(pw_chunk_x[i], s.terrain[i]);
        scene_triangle(&sc, v2(a.x, 0.0), v2(b.x, 0.0), v2(b.x, b.y), 128u);
        scene_triangle(&sc, v2(a.x, 0.0), v2(b.x, b.y), v2(a.x, a.y), 128u);
    }
    for (var f = 0u; f < 2u; f = f + 1u) {
        let x = select(LL_HELIPAD_X1, LL_HELIPAD_X2, f == 1u);
        let y = LL_HELIPAD_Y;
        scene_rect(&sc, x - 0.04, y, x + 0.04, y + LL_FLAG_50, 192u);
        scene_triangle(&sc, v2(x, y + LL_FLAG_50), v2(x, y + LL_FLAG_40), v2(x + LL_FLAG_25, y + LL_FLAG_45), 192u);
    }
    let body = s.bodies[0];
    var lander = LL_LANDER;
    let p0 = ll_world_pt(body, lander.vertices[0]);
    for (var i = 1u; i + 1u < lander.count; i = i + 1u) {
        let p1 = ll_world_pt(body, lander.vertices[i]);
        let p2 = ll_world_pt(body, lander.vertices[i + 1u]);
        scene_triangle(&sc, p0, p1, p2, 255u);
    }
    for (var l = 1u; l < 3u; l = l + 1u) {
        let leg = s.bodies[l];
        scene_rotated_box(&sc, leg.px, leg.py, LL_LEG_HX, LL_LEG_HY, leg.qc, leg.qs, 255u);
    }
    return sc;
}
