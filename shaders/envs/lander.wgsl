// lander: mirror of src/envs/lander.rs (composed after common/rocket.wgsl).

struct Params {
    width: f32,
    height: f32,
    gravity: f32,
    thrust: f32,
    rotation_speed: f32,
    max_speed: f32,
    rocket_radius: f32,
    platform_width: f32,
    platform_height: f32,
    platform_y: f32,
    max_landing_angle: f32,
    max_landing_speed: f32,
    slow_speed: f32,
    still_vx: f32,
    stall_steps_limit: u32,
    // 0 left, 1 random_x, 2 anywhere
    spawn: u32,
    // 0 continuous, 1 discrete
    action_mode: u32,
    reward_scale: f32,
    rocket_draw_length: f32,
    max_episode_steps: u32,
}

struct State {
    x: f32,
    y: f32,
    vx: f32,
    vy: f32,
    angle: f32,
    platform_x: f32,
    slow_steps: u32,
    still_steps: u32,
    landings: u32,
    _pad: u32,
}

fn spawn_rocket(s: ptr<function, State>, rng: ptr<function, Rng>) {
    var x = 100.0;
    var y = 150.0;
    if (params.spawn == 1u) {
        x = rng_range(rng, 50.0, params.width - 50.0);
        y = 100.0;
    } else if (params.spawn == 2u) {
        x = rng_range(rng, 50.0, params.width - 50.0);
        y = rng_range(rng, 50.0, params.platform_y - 100.0);
    }
    (*s).x = x;
    (*s).y = y;
    (*s).vx = 0.0;
    (*s).vy = 0.0;
    (*s).angle = 0.0;
    (*s).slow_steps = 0u;
    (*s).still_steps = 0u;
}

fn reset(rng: ptr<function, Rng>) -> State {
    var s: State;
    s.platform_x = rng_range(rng, 0.0, params.width - params.platform_width);
    spawn_rocket(&s, rng);
    return s;
}

fn step(s: ptr<function, State>, a: vec4<f32>, rng: ptr<function, Rng>) -> StepOut {
    let p = params;
    var left = a.x > 0.0;
    var right = a.y > 0.0;
    var thrust = a.z > 0.0;
    if (p.action_mode == 1u) {
        let i = u32(a.x);
        left = (i & 1u) != 0u;
        right = (i & 2u) != 0u;
        thrust = (i & 4u) != 0u;
    }
    let cx = (*s).platform_x + 0.5 * p.platform_width;
    let cy = p.platform_y + 0.5 * p.platform_height;
    let d_prev = length2(cx - (*s).x, cy - (*s).y);
    (*s).angle = wrap180((*s).angle + p.rotation_speed * (f32(left) - f32(right)));
    if (thrust) {
        let n = nose((*s).angle);
        (*s).vx = (*s).vx + n.x * p.thrust;
        (*s).vy = (*s).vy + n.y * p.thrust;
    }
    (*s).vy = (*s).vy + p.gravity;
    var speed = length2((*s).vx, (*s).vy);
    if (speed > p.max_speed) {
        let k = p.max_speed / speed;
        (*s).vx = (*s).vx * k;
        (*s).vy = (*s).vy * k;
        speed = p.max_speed;
    }
    (*s).x = (*s).x + (*s).vx;
    (*s).y = (*s).y + (*s).vy;
    let d = length2(cx - (*s).x, cy - (*s).y);
    var reward = d_prev - d;

    let qx = clamp((*s).x, (*s).platform_x, (*s).platform_x + p.platform_width);
    let qy = clamp((*s).y, p.platform_y, p.platform_y + p.platform_height);
    let touch = ((*s).x - qx) * ((*s).x - qx) + ((*s).y - qy) * ((*s).y - qy) <= p.rocket_radius * p.rocket_radius;
    let off_screen = (*s).x < 0.0 || (*s).x > p.width || (*s).y < 0.0 || (*s).y > p.height;
    (*s).slow_steps = select(0u, (*s).slow_steps + 1u, speed < p.slow_speed);
    (*s).still_steps = select(0u, (*s).still_steps + 1u, abs((*s).vx) < p.still_vx);
    let stalled = (*s).slow_steps > p.stall_steps_limit || (*s).still_steps > p.stall_steps_limit;

    var crash = off_screen || stalled;
    if (touch && !crash) {
        if (abs((*s).angle) < p.max_landing_angle && speed < p.max_landing_speed) {
            reward = reward + 1000.0;
            (*s).landings = (*s).landings + 1u;
            spawn_rocket(s, rng);
        } else {
            crash = true;
        }
    }
    if (crash) {
        reward = reward - 100.0;
    }
    return StepOut(reward * p.reward_scale, crash);
}

fn observe(s: State) -> Obs {
    let p = params;
    let cx = s.platform_x + 0.5 * p.platform_width;
    let cy = p.platform_y + 0.5 * p.platform_height;
    var o: Obs;
    o.v[0] = s.x / p.width;
    o.v[1] = s.y / p.height;
    o.v[2] = s.vx / p.max_speed;
    o.v[3] = s.vy / p.max_speed;
    o.v[4] = s.angle / 360.0;
    o.v[5] = (cx - s.x) / p.width;
    o.v[6] = (cy - s.y) / p.height;
    return o;
}

fn draw(s: State) -> Scene {
    var sc = scene_new(view_screen(params.width, params.height));
    let x0 = s.platform_x;
    let y0 = params.platform_y;
    scene_rect(&sc, x0, y0, x0 + params.platform_width, y0 + params.platform_height, 128u);
    draw_rocket(&sc, s.x, s.y, s.angle, params.rocket_draw_length, 255u);
    return sc;
}
