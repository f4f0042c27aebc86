//! The rocket shared by `moon` and `lander`: its nose direction, the heading towards a point,
//! and its triangle in a frame. Mirror of `shaders/common/rocket.wgsl` (same names).
//!
//! The worlds are y-down; an angle of 0 degrees points the nose up and positive angles turn
//! it left (counter-clockwise on screen).

use crate::math;
use crate::render::Scene;

/// Nose direction of a rocket at `angle` degrees.
#[inline(always)]
pub fn nose(angle: f32) -> (f32, f32) {
    let (s, c) = math::sin_cos(math::radians(angle));
    (-s, -c)
}

/// The heading (degrees) at which the nose points from `(x, y)` to `(tx, ty)`.
#[inline(always)]
pub fn heading_to(x: f32, y: f32, tx: f32, ty: f32) -> f32 {
    math::degrees(math::atan2(-(tx - x), -(ty - y)))
}

/// The rocket as a triangle of length `len` pointing along its nose: the tip 0.6 `len`
/// ahead of the centre, the base 0.4 `len` behind it and `2 len / 3` wide.
pub fn draw_rocket(sc: &mut Scene, x: f32, y: f32, angle: f32, len: f32, level: u8) {
    let (nx, ny) = nose(angle);
    let (px, py) = (-ny, nx);
    let (front, back, half) = (0.6 * len, 0.4 * len, len / 3.0);
    let tip = [x + nx * front, y + ny * front];
    let l = [x - nx * back + px * half, y - ny * back + py * half];
    let r = [x - nx * back - px * half, y - ny * back - py * half];
    sc.triangle(tip, l, r, level);
}
