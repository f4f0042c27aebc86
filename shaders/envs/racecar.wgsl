// racecar: mirror of src/envs/racecar.rs (the track's geometry comes from
// src/envs/track.rs, computed on the host).

const MAX_TRACK_POINTS: u32 = 128u;
const MAX_RAYS: u32 = 6u;
const FAR: f32 = 3.0e38;

struct Track {
    n: u32,
    width: f32,
    cx: array<f32, MAX_TRACK_POINTS>,
    cy: array<f32, MAX_TRACK_POINTS>,
    lx: array<f32, MAX_TRACK_POINTS>,
    ly: array<f32, MAX_TRACK_POINTS>,
    rx: array<f32, MAX_TRACK_POINTS>,
    ry: array<f32, MAX_TRACK_POINTS>,
}

struct Rays {
    count: u32,
    angle: array<f32, MAX_RAYS>,
}

struct Params {
    track: Track,
    // 0 discrete, 1 continuous, 2 pair
    action_mode: u32,
    // 0 start, 1 fixed17, 2 anywhere
    spawn: u32,
    max_speed: f32,
    accel: f32,
    turn_rate: f32,
    car_radius: f32,
    ray_range: f32,
    ray_angles: Rays,
    wall_reward: f32,
    checkpoint_reward: f32,
    finish_reward: f32,
    step_reward: f32,
    laps: u32,
    view: f32,
    max_episode_steps: u32,
}

struct State {
    x: f32,
    y: f32,
    heading: f32,
    speed: f32,
    next: u32,
    passed: u32,
}

fn center(i: u32) -> vec2<f32> {
    return vec2<f32>(params.track.cx[i], params.track.cy[i]);
}
fn left_edge(i: u32) -> vec2<f32> {
    return vec2<f32>(params.track.lx[i], params.track.ly[i]);
}
fn right_edge(i: u32) -> vec2<f32> {
    return vec2<f32>(params.track.rx[i], params.track.ry[i]);
}

fn cross2(ax: f32, ay: f32, bx: f32, by: f32) -> f32 {
    return ax * by - ay * bx;
}

fn dist2_to_segment(px: f32, py: f32, a: vec2<f32>, b: vec2<f32>) -> f32 {
    let ex = b.x - a.x;
    let ey = b.y - a.y;
    let wx = px - a.x;
    let wy = py - a.y;
    let t = clamp((wx * ex + wy * ey) / (ex * ex + ey * ey), 0.0, 1.0);
    let dx = wx - t * ex;
    let dy = wy - t * ey;
    return dx * dx + dy * dy;
}

fn ray_hit(ox: f32, oy: f32, ux: f32, uy: f32, a: vec2<f32>, b: vec2<f32>) -> f32 {
    let ex = b.x - a.x;
    let ey = b.y - a.y;
    let den = cross2(ux, uy, ex, ey);
    if (den == 0.0) {
        return FAR;
    }
    let wx = a.x - ox;
    let wy = a.y - oy;
    // The ray's line meets the segment by its end points' sides (as racecar.rs, which says why).
    let side_a = cross2(ux, uy, wx, wy);
    let side_b = cross2(ux, uy, b.x - ox, b.y - oy);
    let t = cross2(wx, wy, ex, ey) / den;
    let meets = (side_a <= 0.0 && side_b >= 0.0) || (side_a >= 0.0 && side_b <= 0.0);
    return select(FAR, t, t >= 0.0 && meets);
}

fn crosses_gate(p: vec2<f32>, q: vec2<f32>, l: vec2<f32>, r: vec2<f32>) -> bool {
    let mx = q.x - p.x;
    let my = q.y - p.y;
    let ex = r.x - l.x;
    let ey = r.y - l.y;
    let wx = l.x - p.x;
    let wy = l.y - p.y;
    let den = cross2(mx, my, ex, ey);
    let cw = cross2(wx, wy, ex, ey);
    let cu = cross2(wx, wy, mx, my);
    return den < 0.0 && cw < 0.0 && cw >= den && cu <= 0.0 && cu >= den;
}

fn steering(action: vec4<f32>) -> f32 {
    if (params.action_mode == 0u) {
        return action.x - 2.0;
    }
    if (params.action_mode == 1u) {
        return action.x;
    }
    return action.y - action.x;
}

fn hits_wall(x: f32, y: f32) -> bool {
    let n = params.track.n;
    var d2 = FAR;
    for (var i = 0u; i < n; i = i + 1u) {
        let j = select(i + 1u, 0u, i + 1u == n);
        d2 = min(d2, dist2_to_segment(x, y, left_edge(i), left_edge(j)));
        d2 = min(d2, dist2_to_segment(x, y, right_edge(i), right_edge(j)));
    }
    return d2 < params.car_radius * params.car_radius;
}

// Edges farther than the range (and a unit to spare) cannot be hit within it: skipped.
fn ray_pass(s: State, a: vec2<f32>, b: vec2<f32>, dirs: ptr<function, array<vec2<f32>, MAX_RAYS>>,
            best: ptr<function, array<f32, MAX_RAYS>>) {
    let reach = params.ray_range + 1.0;
    if (dist2_to_segment(s.x, s.y, a, b) <= reach * reach) {
        for (var r = 0u; r < params.ray_angles.count; r = r + 1u) {
            (*best)[r] = min((*best)[r], ray_hit(s.x, s.y, (*dirs)[r].x, (*dirs)[r].y, a, b));
        }
    }
}

fn reset(rng: ptr<function, Rng>) -> State {
    let n = params.track.n;
    var g = 0u;
    var frac = 0.0;
    if (params.spawn == 1u) {
        let k = min(u32(rng_uniform(rng) * 17.0), 16u);
        g = k * n / 17u;
    } else if (params.spawn == 2u) {
        g = min(u32(rng_uniform(rng) * f32(n)), n - 1u);
        frac = rng_uniform(rng);
    }
    let a = center(g);
    let b = center((g + 1u) % n);
    var s: State;
    s.x = a.x + frac * (b.x - a.x);
    s.y = a.y + frac * (b.y - a.y);
    s.heading = degrees_(atan2_(b.y - a.y, b.x - a.x));
    s.speed = 0.0;
    s.next = (g + 1u) % n;
    s.passed = 0u;
    return s;
}

fn step(s: ptr<function, State>, action: vec4<f32>, rng: ptr<function, Rng>) -> StepOut {
    let n = params.track.n;
    (*s).heading = wrap180((*s).heading - steering(action) * params.turn_rate);
    (*s).speed = min((*s).speed + params.accel, params.max_speed);
    let sc = sin_cos(radians_((*s).heading));
    let start = vec2<f32>((*s).x, (*s).y);
    (*s).x = (*s).x + (*s).speed * sc.y;
    (*s).y = (*s).y + (*s).speed * sc.x;
    var reward = 0.0;
    var terminated = false;
    var event = false;
    let g = (*s).next;
    if (crosses_gate(start, vec2<f32>((*s).x, (*s).y), left_edge(g), right_edge(g))) {
        (*s).passed = (*s).passed + 1u;
        (*s).next = select((*s).next + 1u, 0u, (*s).next + 1u == n);
        event = true;
        if ((*s).passed >= params.laps * n) {
            reward = reward + params.finish_reward;
            terminated = true;
        } else {
            reward = reward + params.checkpoint_reward;
        }
    }
    if (hits_wall((*s).x, (*s).y)) {
        reward = reward + params.wall_reward;
        terminated = true;
        event = true;
    }
    if (!event) {
        reward = params.step_reward;
    }
    return StepOut(reward, terminated);
}

fn observe(s: State) -> Obs {
    var o: Obs;
    let k = params.ray_angles.count;
    var dirs: array<vec2<f32>, MAX_RAYS>;
    var best: array<f32, MAX_RAYS>;
    for (var r = 0u; r < k; r = r + 1u) {
        let sc = sin_cos(radians_(s.heading - params.ray_angles.angle[r]));
        dirs[r] = vec2<f32>(sc.y, sc.x);
        best[r] = FAR;
    }
    let n = params.track.n;
    for (var i = 0u; i < n; i = i + 1u) {
        let j = select(i + 1u, 0u, i + 1u == n);
        ray_pass(s, left_edge(i), left_edge(j), &dirs, &best);
        ray_pass(s, right_edge(i), right_edge(j), &dirs, &best);
    }
    for (var r = 0u; r < k; r = r + 1u) {
        o.v[r] = select(-1.0, best[r] / params.ray_range, best[r] <= params.ray_range);
    }
    let sc = sin_cos(radians_(s.heading));
    let v = s.speed / params.max_speed;
    o.v[k] = v * sc.y;
    o.v[k + 1u] = v * sc.x;
    return o;
}

// World to the car's frame (right, forward).
fn to_car(s: State, sn: f32, cs: f32, q: vec2<f32>) -> vec2<f32> {
    let dx = q.x - s.x;
    let dy = q.y - s.y;
    return vec2<f32>(dx * sn - dy * cs, dx * cs + dy * sn);
}

fn draw(s: State) -> Scene {
    let v = params.view;
    var sc = scene_new(view_y_up(-0.5 * v, 0.5 * v, -0.25 * v, 0.75 * v));
    let t = sin_cos(radians_(s.heading));
    let sn = t.x;
    let cs = t.y;
    let n = params.track.n;
    for (var k = 0u; k < 3u; k = k + 1u) {
        let i = (s.next + n - 1u + k) % n;
        let j = (i + 1u) % n;
        let l0 = to_car(s, sn, cs, left_edge(i));
        let r0 = to_car(s, sn, cs, right_edge(i));
        let r1 = to_car(s, sn, cs, right_edge(j));
        let l1 = to_car(s, sn, cs, left_edge(j));
        scene_triangle(&sc, l0, r0, r1, 128u);
        scene_triangle(&sc, l0, r1, l1, 128u);
    }
    let r = params.car_radius;
    scene_rect(&sc, -0.6 * r, -r, 0.6 * r, r, 255u);
    return sc;
}
