// Rocket helpers shared by moon and lander, mirror of the same functions in
// src/envs/rocket.rs.

// Nose direction at `angle` degrees (y down, 0 = up, + = left).
fn nose(angle: f32) -> vec2<f32> {
    let t = sin_cos(radians_(angle));
    return vec2<f32>(-t.x, -t.y);
}

fn heading_to(x: f32, y: f32, tx: f32, ty: f32) -> f32 {
    return degrees_(atan2_(-(tx - x), -(ty - y)));
}

// The rocket as a triangle of length `len` along its nose (shared with lander).
fn draw_rocket(sc: ptr<function, Scene>, x: f32, y: f32, angle: f32, len: f32, level: u32) {
    let n = nose(angle);
    let pp = vec2<f32>(-n.y, n.x);
    let front = 0.6 * len;
    let back = 0.4 * len;
    let half = len / 3.0;
    let tip = vec2<f32>(x + n.x * front, y + n.y * front);
    let l = vec2<f32>(x - n.x * back + pp.x * half, y - n.y * back + pp.y * half);
    let r = vec2<f32>(x - n.x * back - pp.x * half, y - n.y * back - pp.y * half);
    scene_triangle(sc, tip, l, r, level);
}

