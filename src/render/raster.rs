//! The CPU reference rasteriser: filled rectangles, discs and triangles into one 64x64 u8
//! frame. `shaders/render/raster.wgsl` is its mirror, function for function.
//!
//! Shapes are given in *world* coordinates and mapped to pixels by a [`View`] (an
//! axis-aligned scale and offset, so a world disc may become an ellipse when the world is
//! not square). A pixel is covered when its centre `(px + 0.5, py + 0.5)` lies inside the
//! shape: rectangles are half-open `[min, max)`, discs and triangles closed. Each shape
//! touches only the pixels of its bounding box.

/// Side of a frame in pixels.
pub const FRAME_SIDE: usize = 64;
/// Pixels (bytes) in one frame.
pub const FRAME_PIXELS: usize = FRAME_SIDE * FRAME_SIDE;

const SIDE: f32 = FRAME_SIDE as f32;

/// World-to-pixel mapping: `px = x * sx + ox`, `py = y * sy + oy`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub sx: f32,
    pub sy: f32,
    pub ox: f32,
    pub oy: f32,
}

impl View {
    /// A screen-style world `[0, w) x [0, h)` with y pointing down.
    pub fn screen(w: f32, h: f32) -> Self {
        Self {
            sx: SIDE / w,
            sy: SIDE / h,
            ox: 0.0,
            oy: 0.0,
        }
    }

    /// A world window `[x0, x1) x [y0, y1)` with y pointing up (row 0 shows `y1`).
    pub fn y_up(x0: f32, x1: f32, y0: f32, y1: f32) -> Self {
        let sx = SIDE / (x1 - x0);
        let sy = SIDE / (y1 - y0);
        Self {
            sx,
            sy: -sy,
            ox: -x0 * sx,
            oy: y1 * sy,
        }
    }

    #[inline(always)]
    pub fn map(&self, x: f32, y: f32) -> (f32, f32) {
        (x * self.sx + self.ox, y * self.sy + self.oy)
    }
}

/// First pixel whose centre is >= `a`, clamped to the frame.
#[inline(always)]
fn first_px(a: f32) -> i32 {
    (crate::math::ceil(a - 0.5) as i32).clamp(0, FRAME_SIDE as i32)
}

/// Fill the whole frame with `level`.
#[inline]
pub fn clear(frame: &mut [u8], level: u8) {
    frame[..FRAME_PIXELS].fill(level);
}

/// Fill the world rectangle `[x0, x1) x [y0, y1)` (corners in any order).
#[inline]
pub fn fill_rect(frame: &mut [u8], view: &View, x0: f32, y0: f32, x1: f32, y1: f32, level: u8) {
    let (ax, ay) = view.map(x0, y0);
    let (bx, by) = view.map(x1, y1);
    let (px0, px1) = (first_px(ax.min(bx)), first_px(ax.max(bx)));
    let (py0, py1) = (first_px(ay.min(by)), first_px(ay.max(by)));
    for py in py0..py1 {
        let row = py as usize * FRAME_SIDE;
        frame[row + px0 as usize..row + px1 as usize].fill(level);
    }
}

/// Fill the world disc of centre `(cx, cy)` and radius `r` (an ellipse in pixels when the
/// view's scales differ).
#[inline]
pub fn fill_disc(frame: &mut [u8], view: &View, cx: f32, cy: f32, r: f32, level: u8) {
    let (pcx, pcy) = view.map(cx, cy);
    let rx = r * view.sx.abs();
    let ry = r * view.sy.abs();
    let (rx2, ry2) = (rx * rx, ry * ry);
    let lim = rx2 * ry2;
    let (px0, px1) = (first_px(pcx - rx), first_px(pcx + rx + 1.0));
    let (py0, py1) = (first_px(pcy - ry), first_px(pcy + ry + 1.0));
    for py in py0..py1 {
        let dy = py as f32 + 0.5 - pcy;
        let row = py as usize * FRAME_SIDE;
        for px in px0..px1 {
            let dx = px as f32 + 0.5 - pcx;
            if dx * dx * ry2 + dy * dy * rx2 <= lim {
                frame[row + px as usize] = level;
            }
        }
    }
}

/// Edge function: twice the signed area of (a, b, p).
#[inline(always)]
fn edge(ax: f32, ay: f32, bx: f32, by: f32, px: f32, py: f32) -> f32 {
    (bx - ax) * (py - ay) - (by - ay) * (px - ax)
}

/// Fill the world triangle `a, b, c` (either winding).
#[inline]
pub fn fill_triangle(
    frame: &mut [u8],
    view: &View,
    a: [f32; 2],
    b: [f32; 2],
    c: [f32; 2],
    level: u8,
) {
    let (ax, ay) = view.map(a[0], a[1]);
    let (mut bx, mut by) = view.map(b[0], b[1]);
    let (mut cx, mut cy) = view.map(c[0], c[1]);
    if edge(ax, ay, bx, by, cx, cy) < 0.0 {
        std::mem::swap(&mut bx, &mut cx);
        std::mem::swap(&mut by, &mut cy);
    }
    let (px0, px1) = (
        first_px(ax.min(bx).min(cx)),
        first_px(ax.max(bx).max(cx) + 1.0),
    );
    let (py0, py1) = (
        first_px(ay.min(by).min(cy)),
        first_px(ay.max(by).max(cy) + 1.0),
    );
    for py in py0..py1 {
        let y = py as f32 + 0.5;
        let row = py as usize * FRAME_SIDE;
        for px in px0..px1 {
            let x = px as f32 + 0.5;
            if edge(ax, ay, bx, by, x, y) >= 0.0
                && edge(bx, by, cx, cy, x, y) >= 0.0
                && edge(cx, cy, ax, ay, x, y) >= 0.0
            {
                frame[row + px as usize] = level;
            }
        }
    }
}

/// Fill the world quadrilateral `a, b, c, d` (convex, in order) as two triangles.
#[inline]
pub fn fill_quad(
    frame: &mut [u8],
    view: &View,
    a: [f32; 2],
    b: [f32; 2],
    c: [f32; 2],
    d: [f32; 2],
    level: u8,
) {
    fill_triangle(frame, view, a, b, c, level);
    fill_triangle(frame, view, a, c, d, level);
}

/// Fill a rectangle of half-extents `(hw, hh)` centred at `(cx, cy)` and rotated by
/// `(cos, sin)` in world coordinates.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn fill_box(
    frame: &mut [u8],
    view: &View,
    cx: f32,
    cy: f32,
    hw: f32,
    hh: f32,
    cos: f32,
    sin: f32,
    level: u8,
) {
    let p = |u: f32, v: f32| [cx + u * cos - v * sin, cy + u * sin + v * cos];
    fill_quad(
        frame,
        view,
        p(-hw, -hh),
        p(hw, -hh),
        p(hw, hh),
        p(-hw, hh),
        level,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(frame: &[u8], level: u8) -> usize {
        frame.iter().filter(|&&p| p == level).count()
    }

    #[test]
    fn rect_covers_exactly_the_pixel_centres_inside() {
        let mut f = vec![0u8; FRAME_PIXELS];
        let v = View::screen(64.0, 64.0);
        fill_rect(&mut f, &v, 10.0, 20.0, 14.0, 23.0, 7);
        assert_eq!(count(&f, 7), 12);
        assert_eq!(f[20 * 64 + 10], 7);
        assert_eq!(f[22 * 64 + 13], 7);
        assert_eq!(f[23 * 64 + 13], 0);
        assert_eq!(f[20 * 64 + 14], 0);
    }

    #[test]
    fn shapes_outside_the_frame_are_clipped() {
        let mut f = vec![0u8; FRAME_PIXELS];
        let v = View::screen(64.0, 64.0);
        fill_rect(&mut f, &v, -100.0, -100.0, 200.0, 2.0, 1);
        assert_eq!(count(&f, 1), 128);
        fill_disc(&mut f, &v, -50.0, 30.0, 10.0, 2);
        fill_triangle(&mut f, &v, [100.0, 0.0], [120.0, 0.0], [110.0, 10.0], 3);
        assert_eq!(count(&f, 2) + count(&f, 3), 0);
    }

    #[test]
    fn disc_area_is_close_to_pi_r_squared() {
        let mut f = vec![0u8; FRAME_PIXELS];
        let v = View::screen(64.0, 64.0);
        fill_disc(&mut f, &v, 32.0, 32.0, 10.0, 9);
        let n = count(&f, 9) as f32;
        assert!((n - std::f32::consts::PI * 100.0).abs() < 12.0, "{n}");
    }

    #[test]
    fn triangle_winding_does_not_matter_and_half_square_is_half() {
        let v = View::screen(64.0, 64.0);
        let mut f1 = vec![0u8; FRAME_PIXELS];
        let mut f2 = vec![0u8; FRAME_PIXELS];
        fill_triangle(&mut f1, &v, [0.0, 0.0], [16.0, 0.0], [0.0, 16.0], 5);
        fill_triangle(&mut f2, &v, [0.0, 0.0], [0.0, 16.0], [16.0, 0.0], 5);
        assert_eq!(f1, f2);
        let n = count(&f1, 5);
        assert!((120..=136).contains(&n), "{n}");
    }

    #[test]
    fn y_up_view_puts_high_y_at_the_top() {
        let v = View::y_up(0.0, 100.0, 0.0, 100.0);
        let (_, top) = v.map(0.0, 100.0);
        let (_, bottom) = v.map(0.0, 0.0);
        assert_eq!(top, 0.0);
        assert_eq!(bottom, 64.0);
    }
}
