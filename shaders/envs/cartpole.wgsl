// cartpole: mirror of src/envs/cartpole.rs (Gymnasium CartPole-v1).

struct Params {
    gravity: f32,
    masscart: f32,
    masspole: f32,
    length: f32,
    force_mag: f32,
    tau: f32,
    theta_threshold_radians: f32,
    x_threshold: f32,
    reset_bound: f32,
    max_episode_steps: u32,
}

struct State {
    x: f32,
    x_dot: f32,
    theta: f32,
    theta_dot: f32,
}

fn reset(rng: ptr<function, Rng>) -> State {
    let b = params.reset_bound;
    let x = rng_range(rng, -b, b);
    let x_dot = rng_range(rng, -b, b);
    let theta = rng_range(rng, -b, b);
    let theta_dot = rng_range(rng, -b, b);
    return State(x, x_dot, theta, theta_dot);
}

fn step(s: ptr<function, State>, action: vec4<f32>, rng: ptr<function, Rng>) -> StepOut {
    let p = params;
    let force = select(-p.force_mag, p.force_mag, action.x >= 0.5);
    let inv_total_mass = 1.0 / (p.masspole + p.masscart);
    let polemass_length = p.masspole * p.length;
    let sc = sin_cos((*s).theta);
    let sintheta = sc.x;
    let costheta = sc.y;
    let temp = (force + polemass_length * (*s).theta_dot * (*s).theta_dot * sintheta) * inv_total_mass;
    let thetaacc = (p.gravity * sintheta - costheta * temp)
        / (p.length * (4.0 / 3.0 - p.masspole * costheta * costheta * inv_total_mass));
    let xacc = temp - polemass_length * thetaacc * costheta * inv_total_mass;
    (*s).x = (*s).x + p.tau * (*s).x_dot;
    (*s).x_dot = (*s).x_dot + p.tau * xacc;
    (*s).theta = (*s).theta + p.tau * (*s).theta_dot;
    (*s).theta_dot = (*s).theta_dot + p.tau * thetaacc;
    let terminated = (*s).x < -p.x_threshold || (*s).x > p.x_threshold
        || (*s).theta < -p.theta_threshold_radians || (*s).theta > p.theta_threshold_radians;
    return StepOut(1.0, terminated);
}

fn observe(s: State) -> Obs {
    var o: Obs;
    o.v[0] = s.x;
    o.v[1] = s.x_dot;
    o.v[2] = s.theta;
    o.v[3] = s.theta_dot;
    return o;
}

fn draw(s: State) -> Scene {
    let half = params.x_threshold * 1.25;
    var sc = scene_new(view_y_up(-half, half, -1.0, 2.0));
    scene_rect(&sc, -half, -0.05, half, 0.0, 64u);
    scene_rect(&sc, s.x - 0.25, 0.0, s.x + 0.25, 0.15, 255u);
    let t = sin_cos(s.theta);
    let pole = 2.0 * params.length;
    scene_rotated_box(&sc, s.x + 0.5 * pole * t.x, 0.15 + 0.5 * pole * t.y, 0.04, 0.5 * pole, t.y, -t.x, 192u);
    return sc;
}
