// dino: mirror of src/envs/dino.rs.

struct Params {
    width: f32,
    height: f32,
    ground_y: f32,
    player_x: f32,
    player_width: f32,
    player_height: f32,
    duck_height: f32,
    jump_velocity: f32,
    gravity: f32,
    start_speed: f32,
    speed_increase: f32,
    max_speed: f32,
    low_height: f32,
    low_width_min: f32,
    low_width_max: f32,
    high_bottom: f32,
    high_height: f32,
    high_width_min: f32,
    high_width_max: f32,
    high_prob: f32,
    gap_min_steps: f32,
    gap_extra: f32,
    rich_obs: u32,
    max_episode_steps: u32,
}

const SLOTS: u32 = 4u;
const NONE: u32 = 0u;
const LOW: u32 = 1u;
const HIGH: u32 = 2u;

struct State {
    player_h: f32,
    vy: f32,
    ducking: u32,
    speed: f32,
    next_gap: f32,
    obs_x: array<f32, 4>,
    obs_w: array<f32, 4>,
    obs_kind: array<u32, 4>,
}

fn spawn(s: ptr<function, State>, x: f32, rng: ptr<function, Rng>) {
    let p = params;
    let high = rng_uniform(rng) < p.high_prob;
    let u = rng_uniform(rng);
    var w = p.low_width_min + u * (p.low_width_max - p.low_width_min);
    if (high) {
        w = p.high_width_min + u * (p.high_width_max - p.high_width_min);
    }
    for (var i = 0u; i < SLOTS; i = i + 1u) {
        if ((*s).obs_kind[i] == NONE) {
            (*s).obs_x[i] = x;
            (*s).obs_w[i] = w;
            (*s).obs_kind[i] = select(LOW, HIGH, high);
            break;
        }
    }
    (*s).next_gap = (*s).speed * p.gap_min_steps + p.gap_extra * rng_uniform(rng);
}

fn reset(rng: ptr<function, Rng>) -> State {
    var s: State;
    s.speed = params.start_speed;
    let x = params.width * rng_range(rng, 0.5, 1.0);
    spawn(&s, x, rng);
    return s;
}

fn step(s: ptr<function, State>, action: vec4<f32>, rng: ptr<function, Rng>) -> StepOut {
    let p = params;
    let a = u32(action.x);
    let on_ground = (*s).player_h <= 0.0;
    (*s).ducking = u32(on_ground && a == 2u);
    if (on_ground && a == 1u) {
        (*s).vy = p.jump_velocity;
    }
    if ((*s).vy != 0.0 || (*s).player_h > 0.0) {
        (*s).player_h = (*s).player_h + (*s).vy;
        (*s).vy = (*s).vy - p.gravity;
        if ((*s).player_h <= 0.0) {
            (*s).player_h = 0.0;
            (*s).vy = 0.0;
        }
    }
    for (var i = 0u; i < SLOTS; i = i + 1u) {
        if ((*s).obs_kind[i] != NONE) {
            (*s).obs_x[i] = (*s).obs_x[i] - (*s).speed;
            if ((*s).obs_x[i] + (*s).obs_w[i] < 0.0) {
                (*s).obs_kind[i] = NONE;
            }
        }
    }
    (*s).next_gap = (*s).next_gap - (*s).speed;
    if ((*s).next_gap <= 0.0) {
        spawn(s, p.width, rng);
    }
    (*s).speed = min((*s).speed + p.speed_increase, p.max_speed);

    let top = (*s).player_h + select(p.player_height, p.duck_height, (*s).ducking != 0u);
    let x0 = p.player_x;
    let x1 = p.player_x + p.player_width;
    var hit = false;
    for (var i = 0u; i < SLOTS; i = i + 1u) {
        let k = (*s).obs_kind[i];
        if (k == NONE) {
            continue;
        }
        var b0 = 0.0;
        var b1 = p.low_height;
        if (k == HIGH) {
            b0 = p.high_bottom;
            b1 = p.high_bottom + p.high_height;
        }
        hit = hit || ((*s).obs_x[i] < x1 && (*s).obs_x[i] + (*s).obs_w[i] > x0 && (*s).player_h < b1 && b0 < top);
    }
    return StepOut(select(0.1, -1.0, hit), hit);
}

fn observe(s: State) -> Obs {
    let p = params;
    // The next two obstacles ahead of the player's back edge, nearest first.
    var first = SLOTS;
    var second = SLOTS;
    for (var i = 0u; i < SLOTS; i = i + 1u) {
        if (s.obs_kind[i] == NONE || s.obs_x[i] + s.obs_w[i] <= p.player_x) {
            continue;
        }
        if (first == SLOTS || s.obs_x[i] < s.obs_x[first]) {
            second = first;
            first = i;
        } else if (second == SLOTS || s.obs_x[i] < s.obs_x[second]) {
            second = i;
        }
    }
    let front = p.player_x + p.player_width;
    var o: Obs;
    o.v[0] = s.player_h / 100.0;
    o.v[1] = f32(s.ducking);
    o.v[2] = 1.0;
    o.v[3] = 1.0;
    if (first < SLOTS) {
        o.v[2] = (s.obs_x[first] - front) / p.width;
        o.v[3] = f32(s.obs_kind[first] == LOW);
    }
    if (p.rich_obs != 0u) {
        o.v[4] = s.speed / p.max_speed;
        o.v[5] = 1.0;
        o.v[6] = 1.0;
        if (second < SLOTS) {
            o.v[5] = (s.obs_x[second] - front) / p.width;
            o.v[6] = f32(s.obs_kind[second] == LOW);
        }
    }
    return o;
}

fn draw(s: State) -> Scene {
    let p = params;
    var sc = scene_new(view_screen(p.width, p.height));
    let g = p.ground_y;
    scene_rect(&sc, 0.0, g, p.width, g + 3.0, 64u);
    for (var i = 0u; i < SLOTS; i = i + 1u) {
        let k = s.obs_kind[i];
        if (k == NONE) {
            continue;
        }
        var b0 = 0.0;
        var b1 = p.low_height;
        var level = 128u;
        if (k == HIGH) {
            b0 = p.high_bottom;
            b1 = p.high_bottom + p.high_height;
            level = 192u;
        }
        scene_rect(&sc, s.obs_x[i], g - b1, s.obs_x[i] + s.obs_w[i], g - b0, level);
    }
    let h = select(p.player_height, p.duck_height, s.ducking != 0u);
    scene_rect(&sc, p.player_x, g - s.player_h - h, p.player_x + p.player_width, g - s.player_h, 255u);
    return sc;
}
