// quadcopter: mirror of src/envs/quadcopter.rs.

struct Params {
    // 0 one_d, 1 planar
    mode: u32,
    dt: f32,
    gravity: f32,
    thrust: f32,
    reverse_thrust: f32,
    num_actions: u32,
    target_x: f32,
    target_y: f32,
    start_spread: f32,
    x_min: f32,
    x_max: f32,
    y_min: f32,
    y_max: f32,
    max_rotor_thrust: f32,
    arm: f32,
    inertia: f32,
    tilt_cost: f32,
    spin_cost: f32,
    max_tilt: f32,
    crash_penalty: f32,
    max_episode_steps: u32,
}

struct State {
    x: f32,
    y: f32,
    theta: f32,
    vx: f32,
    vy: f32,
    omega: f32,
}

fn reset(rng: ptr<function, Rng>) -> State {
    var s: State;
    s.y = params.target_y + params.start_spread * rng_range(rng, -1.0, 1.0);
    s.x = params.target_x;
    if (params.mode == 1u) {
        s.x = params.target_x + params.start_spread * rng_range(rng, -1.0, 1.0);
    }
    return s;
}

fn step(s: ptr<function, State>, action: vec4<f32>, rng: ptr<function, Rng>) -> StepOut {
    let p = params;
    if (p.mode == 0u) {
        let i = u32(action.x);
        var a = p.reverse_thrust;
        if (i == 0u) {
            a = 0.0;
        } else if (i == 1u) {
            a = p.thrust;
        }
        (*s).vy = (*s).vy + (a - p.gravity) * p.dt;
        (*s).y = (*s).y + (*s).vy * p.dt;
        let terminated = (*s).y > p.y_max || (*s).y < p.y_min;
        let reward = -abs((*s).y - p.target_y) / 100.0 + select(0.0, p.crash_penalty, terminated);
        return StepOut(reward, terminated);
    }
    let t1 = action.x;
    let t2 = action.y;
    let sc = sin_cos((*s).theta);
    (*s).vx = (*s).vx + (-(t1 + t2) * sc.x * p.dt);
    (*s).vy = (*s).vy + ((t1 + t2) * sc.y - p.gravity) * p.dt;
    (*s).omega = (*s).omega + p.arm * (t2 - t1) / p.inertia * p.dt;
    (*s).x = (*s).x + (*s).vx * p.dt;
    (*s).y = (*s).y + (*s).vy * p.dt;
    (*s).theta = (*s).theta + (*s).omega * p.dt;
    let dist = length2((*s).x - p.target_x, (*s).y - p.target_y);
    let out = (*s).x < p.x_min || (*s).x > p.x_max || (*s).y < p.y_min || (*s).y > p.y_max;
    let terminated = out || abs((*s).theta) > p.max_tilt;
    let reward = -dist / 100.0 - p.tilt_cost * abs((*s).theta) - p.spin_cost * abs((*s).omega)
        + select(0.0, p.crash_penalty, terminated);
    return StepOut(reward, terminated);
}

fn observe(s: State) -> Obs {
    let p = params;
    var o: Obs;
    if (p.mode == 0u) {
        o.v[0] = (s.y - p.target_y) / 300.0;
        o.v[1] = s.vy / 50.0;
        return o;
    }
    o.v[0] = (s.x - p.target_x) / 300.0;
    o.v[1] = (s.y - p.target_y) / 300.0;
    o.v[2] = s.theta / PI;
    o.v[3] = s.vx / 50.0;
    o.v[4] = s.vy / 50.0;
    o.v[5] = s.omega / 10.0;
    return o;
}

fn draw(s: State) -> Scene {
    let p = params;
    var sc = scene_new(view_y_up(0.0, 600.0, 50.0, 650.0));
    if (p.mode == 0u) {
        scene_rect(&sc, 0.0, p.target_y - 4.6875, 600.0, p.target_y + 4.6875, 128u);
    } else {
        scene_disc(&sc, p.target_x, p.target_y, 10.0, 128u);
    }
    let t = sin_cos(s.theta);
    scene_rotated_box(&sc, s.x, s.y, 40.0, 6.0, t.y, t.x, 255u);
    for (var k = 0u; k < 2u; k = k + 1u) {
        let side = select(34.0, -34.0, k == 0u);
        let cx = s.x + side * t.y - 12.0 * t.x;
        let cy = s.y + side * t.x + 12.0 * t.y;
        scene_rotated_box(&sc, cx, cy, 10.0, 6.0, t.y, t.x, 255u);
    }
    return sc;
}
