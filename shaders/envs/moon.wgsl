// moon (and pixel_lander): mirror of src/envs/moon.rs.

struct Params {
    width: f32,
    height: f32,
    gravity: f32,
    thrust: f32,
    rotation_speed: f32,
    max_speed: f32,
    rocket_radius: f32,
    moon_radius: f32,
    reward_scale: f32,
    shaped: u32,
    // 0 continuous, 1 discrete
    action_mode: u32,
    slow_speed: f32,
    slow_steps_limit: u32,
    min_spawn_dist: f32,
    spawn_margin: f32,
    rocket_draw_length: f32,
    max_episode_steps: u32,
}

struct State {
    x: f32,
    y: f32,
    vx: f32,
    vy: f32,
    angle: f32,
    ang_vel: f32,
    moon_x: f32,
    moon_y: f32,
    spawn_dist: f32,
    steps_since_spawn: u32,
    slow_steps: u32,
    hits: u32,
}

fn spawn_moon(s: ptr<function, State>, rng: ptr<function, Rng>) {
    let m = params.spawn_margin;
    for (var k = 0u; k < 8u; k = k + 1u) {
        (*s).moon_x = rng_range(rng, m, params.width - m);
        (*s).moon_y = rng_range(rng, m, params.height - m);
        if (length2((*s).moon_x - (*s).x, (*s).moon_y - (*s).y) >= params.min_spawn_dist) {
            break;
        }
    }
    (*s).spawn_dist = length2((*s).moon_x - (*s).x, (*s).moon_y - (*s).y);
    (*s).steps_since_spawn = 0u;
}

const THRUST_LEVELS = array<f32, 4>(0.0, 0.3, 0.6, 1.0);
const ROT_LEVELS = array<f32, 3>(0.0, 0.5, 1.0);

// (right rotation, left rotation, thrust) levels.
fn controls(a: vec4<f32>) -> vec3<f32> {
    if (params.action_mode == 1u) {
        let i = u32(a.x);
        let rot = i / 4u;
        return vec3<f32>(select(0.0, 1.0, rot == 2u), select(0.0, 1.0, rot == 1u), THRUST_LEVELS[i % 4u]);
    }
    let r = ROT_LEVELS[u32(a.x > 0.1) + u32(a.x > 0.5)];
    let l = ROT_LEVELS[u32(a.y > 0.1) + u32(a.y > 0.5)];
    return vec3<f32>(r, l, THRUST_LEVELS[u32(a.z > 0.0) + u32(a.z > 0.3) + u32(a.z > 0.7)]);
}

fn reset(rng: ptr<function, Rng>) -> State {
    let m = params.spawn_margin;
    var s: State;
    s.x = rng_range(rng, m, params.width - m);
    s.y = rng_range(rng, m, params.height - m);
    spawn_moon(&s, rng);
    return s;
}

fn step(s: ptr<function, State>, action: vec4<f32>, rng: ptr<function, Rng>) -> StepOut {
    let p = params;
    let c = controls(action);
    let right = c.x;
    let left = c.y;
    let thrust = c.z;
    (*s).steps_since_spawn = (*s).steps_since_spawn + 1u;
    let d_prev = length2((*s).moon_x - (*s).x, (*s).moon_y - (*s).y);

    (*s).ang_vel = p.rotation_speed * (left - right);
    (*s).angle = wrap180((*s).angle + (*s).ang_vel);
    let n = nose((*s).angle);
    (*s).vx = (*s).vx + n.x * p.thrust * thrust;
    (*s).vy = (*s).vy + (n.y * p.thrust * thrust + p.gravity);
    // Clamp the speed (the CPU's max / 0 = inf, min 1 is the select here).
    let spd = length2((*s).vx, (*s).vy);
    let k = select(1.0, min(p.max_speed / spd, 1.0), spd > 0.0);
    (*s).vx = (*s).vx * k;
    (*s).vy = (*s).vy * k;
    (*s).x = (*s).x + (*s).vx;
    (*s).y = (*s).y + (*s).vy;
    let r = p.rocket_radius;
    if ((*s).x < r) {
        (*s).x = r;
        (*s).vx = abs((*s).vx);
    } else if ((*s).x > p.width - r) {
        (*s).x = p.width - r;
        (*s).vx = -abs((*s).vx);
    }
    if ((*s).y < r) {
        (*s).y = r;
        (*s).vy = abs((*s).vy);
    } else if ((*s).y > p.height - r) {
        (*s).y = p.height - r;
        (*s).vy = -abs((*s).vy);
    }

    let d = length2((*s).moon_x - (*s).x, (*s).moon_y - (*s).y);
    let err = abs(wrap180((*s).angle - heading_to((*s).x, (*s).y, (*s).moon_x, (*s).moon_y)));
    var reward = -0.1;
    if (p.shaped != 0u) {
        reward = reward + (5.0 * (d_prev - d) + 10.0 * min(d_prev - d, 0.0));
        reward = reward + (90.0 - err) * (1.0 / 9.0);
        reward = reward - 5.0 * f32(thrust > 0.0 && err > 90.0);
        let lag = f32((*s).steps_since_spawn) - (*s).spawn_dist * (1.0 / p.max_speed);
        reward = reward + clamp(-0.01 * lag, -1.0, 0.0);
    }
    if (d < p.rocket_radius + p.moon_radius) {
        reward = reward + (1000.0 + max(2000.0 - 2.0 * f32((*s).steps_since_spawn), 0.0));
        (*s).hits = (*s).hits + 1u;
        spawn_moon(s, rng);
    }
    let moving = length2((*s).vx, (*s).vy) >= p.slow_speed;
    (*s).slow_steps = select((*s).slow_steps + 1u, 0u, moving);
    let terminated = (*s).slow_steps > p.slow_steps_limit;
    if (terminated && p.shaped != 0u) {
        reward = reward - 100.0;
    }
    return StepOut(reward * p.reward_scale, terminated);
}

fn observe(s: State) -> Obs {
    let p = params;
    let err = wrap180(s.angle - heading_to(s.x, s.y, s.moon_x, s.moon_y));
    let iw = 1.0 / p.width;
    let ih = 1.0 / p.height;
    let iv = 1.0 / p.max_speed;
    var o: Obs;
    o.v[0] = (s.moon_x - s.x) * iw;
    o.v[1] = (s.moon_y - s.y) * ih;
    o.v[2] = err * (1.0 / 180.0);
    o.v[3] = s.vx * iv;
    o.v[4] = s.vy * iv;
    o.v[5] = s.ang_vel / p.rotation_speed;
    o.v[6] = min(s.x, p.width - s.x) * iw;
    o.v[7] = min(s.y, p.height - s.y) * ih;
    return o;
}

fn draw(s: State) -> Scene {
    var sc = scene_new(view_screen(params.width, params.height));
    scene_disc(&sc, s.moon_x, s.moon_y, params.moon_radius, 128u);
    draw_rocket(&sc, s.x, s.y, s.angle, params.rocket_draw_length, 255u);
    return sc;
}
