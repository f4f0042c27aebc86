//! The rasteriser: an env's `draw` lists up to [`MAX_SHAPES`] filled shapes (rectangles,
//! discs, triangles) in a [`Scene`]; [`rasterize`] turns the scene into one 64x64 u8 frame.
//! `shaders/render/raster.wgsl` mirrors it function for function.
//!
//! Shapes are given in *world* coordinates and mapped to pixels by the scene's [`View`] (an
//! axis-aligned scale and offset, so a world disc becomes an ellipse when the world is not
//! square). A pixel shows the level of the *last* shape that covers its centre
//! `(px + 0.5, py + 0.5)`, or 0. Coverage is a predicate per shape ([`Shape::covers`]):
//! rectangles are half-open `[min, max)`, discs and triangles closed. The CPU visits each
//! shape's bounding box (a superset of the pixels the predicate accepts); the GPU evaluates
//! the predicates per pixel, in the same order, so both produce the same frame.

/// Side of a frame in pixels.
pub const FRAME_SIDE: usize = 64;
/// Pixels (bytes) in one frame.
pub const FRAME_PIXELS: usize = FRAME_SIDE * FRAME_SIDE;
/// Most shapes one scene holds (`bipedal_walker` draws up to 57, `lunar_lander` 30, most envs under 10).
pub const MAX_SHAPES: usize = 64;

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
        Self { sx: SIDE / w, sy: SIDE / h, ox: 0.0, oy: 0.0 }
    }

    /// A world window `[x0, x1) x [y0, y1)` with y pointing up (row 0 shows `y1`).
    pub fn y_up(x0: f32, x1: f32, y0: f32, y1: f32) -> Self {
        let sx = SIDE / (x1 - x0);
        let sy = SIDE / (y1 - y0);
        Self { sx, sy: -sy, ox: -x0 * sx, oy: y1 * sy }
    }

    #[inline(always)]
    pub fn map(&self, x: f32, y: f32) -> (f32, f32) {
        (x * self.sx + self.ox, y * self.sy + self.oy)
    }
}

/// One filled shape in pixel coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// `[x0, x1) x [y0, y1)`, `x0 <= x1`, `y0 <= y1`.
    Rect { x0: f32, y0: f32, x1: f32, y1: f32 },
    /// Ellipse of centre `(cx, cy)` and radii `(rx, ry)`.
    Disc { cx: f32, cy: f32, rx: f32, ry: f32 },
    /// Counter-clockwise (in pixel space) triangle `a, b, c`.
    Tri { ax: f32, ay: f32, bx: f32, by: f32, cx: f32, cy: f32 },
}

/// Edge function: twice the signed area of (a, b, p).
#[inline(always)]
fn edge(ax: f32, ay: f32, bx: f32, by: f32, px: f32, py: f32) -> f32 {
    (bx - ax) * (py - ay) - (by - ay) * (px - ax)
}

impl Shape {
    /// Does the shape cover the point `(x, y)` (a pixel centre)?
    #[inline(always)]
    pub fn covers(&self, x: f32, y: f32) -> bool {
        match *self {
            // `&`, not `&&`: no branch per comparison, so the pixel loops vectorise.
            Shape::Rect { x0, y0, x1, y1 } => (x >= x0) & (x < x1) & (y >= y0) & (y < y1),
            Shape::Disc { cx, cy, rx, ry } => {
                let (dx, dy) = (x - cx, y - cy);
                let (rx2, ry2) = (rx * rx, ry * ry);
                dx * dx * ry2 + dy * dy * rx2 <= rx2 * ry2
            }
            Shape::Tri { ax, ay, bx, by, cx, cy } => {
                (edge(ax, ay, bx, by, x, y) >= 0.0)
                    & (edge(bx, by, cx, cy, x, y) >= 0.0)
                    & (edge(cx, cy, ax, ay, x, y) >= 0.0)
            }
        }
    }

    /// Pixel rectangle `[px0, px1) x [py0, py1)` that holds every covered pixel.
    #[inline(always)]
    fn bbox(&self) -> (usize, usize, usize, usize) {
        let (x0, y0, x1, y1) = match *self {
            // Exact: pixel px is covered iff x0 <= px + 0.5 < x1.
            Shape::Rect { x0, y0, x1, y1 } => return (first_px(x0), first_px(y0), first_px(x1), first_px(y1)),
            Shape::Disc { cx, cy, rx, ry } => (cx - rx - 1.0, cy - ry - 1.0, cx + rx + 1.0, cy + ry + 1.0),
            Shape::Tri { ax, ay, bx, by, cx, cy } => {
                (ax.min(bx).min(cx) - 1.0, ay.min(by).min(cy) - 1.0, ax.max(bx).max(cx) + 1.0, ay.max(by).max(cy) + 1.0)
            }
        };
        (first_px(x0), first_px(y0), first_px(x1), first_px(y1))
    }
}

/// First pixel whose centre is >= `a`, clamped to the frame.
#[inline(always)]
fn first_px(a: f32) -> usize {
    (crate::math::ceil(a - 0.5).clamp(0.0, SIDE)) as usize
}

/// What one frame shows: shapes with their gray levels, drawn in order over background 0.
#[derive(Clone, Copy, Debug)]
pub struct Scene {
    pub view: View,
    shapes: [(Shape, u8); MAX_SHAPES],
    len: usize,
}

impl Scene {
    pub fn new(view: View) -> Self {
        Self { view, shapes: [(Shape::Rect { x0: 0.0, y0: 0.0, x1: 0.0, y1: 0.0 }, 0); MAX_SHAPES], len: 0 }
    }

    pub fn shapes(&self) -> &[(Shape, u8)] {
        &self.shapes[..self.len]
    }

    /// Add a shape; more than [`MAX_SHAPES`] is a programming error in an env's `draw`.
    #[inline(always)]
    fn push(&mut self, shape: Shape, level: u8) {
        assert!(self.len < MAX_SHAPES, "a scene holds at most {MAX_SHAPES} shapes");
        self.shapes[self.len] = (shape, level);
        self.len += 1;
    }

    /// The world rectangle between corners `(x0, y0)` and `(x1, y1)` (any order).
    #[inline]
    pub fn rect(&mut self, x0: f32, y0: f32, x1: f32, y1: f32, level: u8) {
        let (ax, ay) = self.view.map(x0, y0);
        let (bx, by) = self.view.map(x1, y1);
        self.push(Shape::Rect { x0: ax.min(bx), y0: ay.min(by), x1: ax.max(bx), y1: ay.max(by) }, level);
    }

    /// The world disc of centre `(cx, cy)` and radius `r`.
    #[inline]
    pub fn disc(&mut self, cx: f32, cy: f32, r: f32, level: u8) {
        let (pcx, pcy) = self.view.map(cx, cy);
        self.push(Shape::Disc { cx: pcx, cy: pcy, rx: r * self.view.sx.abs(), ry: r * self.view.sy.abs() }, level);
    }

    /// The world triangle `a, b, c` (either winding).
    #[inline]
    pub fn triangle(&mut self, a: [f32; 2], b: [f32; 2], c: [f32; 2], level: u8) {
        let (ax, ay) = self.view.map(a[0], a[1]);
        let (mut bx, mut by) = self.view.map(b[0], b[1]);
        let (mut cx, mut cy) = self.view.map(c[0], c[1]);
        if edge(ax, ay, bx, by, cx, cy) < 0.0 {
            std::mem::swap(&mut bx, &mut cx);
            std::mem::swap(&mut by, &mut cy);
        }
        self.push(Shape::Tri { ax, ay, bx, by, cx, cy }, level);
    }

    /// A rectangle of half-extents `(hw, hh)` centred at `(cx, cy)`, rotated by `(cos, sin)`
    /// in world coordinates: two triangles.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub fn rotated_box(&mut self, cx: f32, cy: f32, hw: f32, hh: f32, cos: f32, sin: f32, level: u8) {
        let p = |u: f32, v: f32| [cx + u * cos - v * sin, cy + u * sin + v * cos];
        let (a, b, c, d) = (p(-hw, -hh), p(hw, -hh), p(hw, hh), p(-hw, hh));
        self.triangle(a, b, c, level);
        self.triangle(a, c, d, level);
    }

    /// The level the scene shows at pixel `(px, py)` (what the GPU computes per pixel).
    #[inline]
    pub fn shade(&self, px: usize, py: usize) -> u8 {
        let (x, y) = (px as f32 + 0.5, py as f32 + 0.5);
        self.shapes().iter().fold(0, |v, (s, l)| if s.covers(x, y) { *l } else { v })
    }
}

/// Draw `scene` into `frame` (`FRAME_PIXELS` bytes): background 0, then each shape over
/// its bounding box, testing each pixel centre with [`Shape::covers`]. The pixel loops are
/// branch-free (a select per pixel), so that under [`crate::sim::lanes::with_simd`] they
/// run 16 or 64 pixels at a time.
#[inline(always)]
pub fn rasterize(scene: &Scene, frame: &mut [u8]) {
    let frame = &mut frame[..FRAME_PIXELS];
    frame.fill(0);
    for &(shape, level) in scene.shapes() {
        let (px0, py0, px1, py1) = shape.bbox();
        match shape {
            Shape::Rect { .. } => {
                for py in py0..py1 {
                    frame[py * FRAME_SIDE + px0..py * FRAME_SIDE + px1].fill(level);
                }
            }
            // One loop per kind, so that the kind is not re-tested per pixel.
            // Discs over whole rows (through `fill`'s chunks was slower).
            Shape::Disc { .. } => fill_rows(frame, (py0, py1), level, |x, y| shape.covers(x, y)),
            Shape::Tri { .. } => fill(frame, (px0, py0, px1, py1), level, |x, y| shape.covers(x, y)),
        }
    }
}

/// Set the pixels of the box `[px0, px1) x [py0, py1)` whose centres `covers` accepts to
/// `level`, 16 pixels at a time. A box at most 16 (32) pixels wide is visited as one (two)
/// chunks of 16 per row starting at `px0`, a wider one as whole rows ([`fill_rows`]); a chunk that would
/// leave the row slides left, so two chunks may overlap (repainting the same pixels with the
/// same level). The chunk count is a constant of each loop, so LLVM turns a chunk into one
/// 16-lane test and blend with no per-row branch; a thin box (a pole, a rotor) costs one
/// chunk per row instead of four. No pixel outside the box is covered, so the frame is the
/// one the per-pixel predicate gives.
#[inline(always)]
fn fill(
    frame: &mut [u8],
    (px0, py0, px1, py1): (usize, usize, usize, usize),
    level: u8,
    covers: impl Fn(f32, f32) -> bool,
) {
    match px1.saturating_sub(px0) {
        0 => {}
        1..=CHUNK => fill_chunks::<1>(frame, px0, (py0, py1), level, covers),
        17..=32 => fill_chunks::<2>(frame, px0, (py0, py1), level, covers),
        _ => fill_rows(frame, (py0, py1), level, covers),
    }
}

/// Set the pixels of rows `[py0, py1)` whose centres `covers` accepts to `level`, over whole
/// rows: a fixed 64-pixel loop vectorises (faster than four chunks of [`fill_chunks`],
/// which LLVM compiles less well), and no pixel outside the
/// bounding box is covered, so the frame is the same.
#[inline(always)]
fn fill_rows(frame: &mut [u8], (py0, py1): (usize, usize), level: u8, covers: impl Fn(f32, f32) -> bool) {
    for py in py0..py1 {
        let y = py as f32 + 0.5;
        let row: &mut [u8; FRAME_SIDE] = (&mut frame[py * FRAME_SIDE..(py + 1) * FRAME_SIDE]).try_into().unwrap();
        for (px, p) in row.iter_mut().enumerate() {
            *p = if covers(px as f32 + 0.5, y) { level } else { *p };
        }
    }
}

/// Pixels tested at a time by [`fill`].
const CHUNK: usize = 16;

/// [`fill`]'s loop: `N` chunks of [`CHUNK`] pixels per row, the k-th starting at
/// `min(px0 + 16 k, 48)`.
#[inline(always)]
fn fill_chunks<const N: usize>(
    frame: &mut [u8],
    px0: usize,
    (py0, py1): (usize, usize),
    level: u8,
    covers: impl Fn(f32, f32) -> bool,
) {
    for py in py0..py1 {
        let y = py as f32 + 0.5;
        for k in 0..N {
            let b = (px0 + k * CHUNK).min(FRAME_SIDE - CHUNK);
            let at = py * FRAME_SIDE + b;
            let chunk: &mut [u8; CHUNK] = (&mut frame[at..at + CHUNK]).try_into().unwrap();
            let x0 = b as f32 + 0.5;
            for (i, p) in chunk.iter_mut().enumerate() {
                *p = if covers(x0 + i as f32, y) { level } else { *p };
            }
        }
    }
}

/// A frame buffer on the stack, aligned to a cache line: where a frame is rasterised before
/// [`stream_frame`] moves it into its ring slot.
#[repr(C, align(64))]
pub struct FrameBuf(pub [u8; FRAME_PIXELS]);

/// Copy a finished frame into its ring slot (`FRAME_PIXELS` bytes) with non-temporal stores
/// on x86-64: a ring slot is written once per step and not read back by this core, so the
/// stores skip the read-for-ownership a plain store makes (half the memory traffic) and the
/// frames stop evicting the cache. A slot that is not 16-byte aligned gets a plain copy.
/// [`stream_fence`] must run before another thread reads the slots.
#[inline(always)]
pub fn stream_frame(src: &FrameBuf, dst: &mut [u8]) {
    let dst = &mut dst[..FRAME_PIXELS];
    #[cfg(target_arch = "x86_64")]
    if (dst.as_ptr() as usize).is_multiple_of(16) {
        use std::arch::x86_64::{__m128i, _mm_load_si128, _mm_stream_si128};
        for k in (0..FRAME_PIXELS).step_by(16) {
            // SAFETY: SSE2 is part of x86-64; `k + 16 <= FRAME_PIXELS` for both buffers, the
            // source is 64-byte aligned (`FrameBuf`) and the destination 16-byte aligned.
            unsafe {
                let v = _mm_load_si128(src.0.as_ptr().add(k) as *const __m128i);
                _mm_stream_si128(dst.as_mut_ptr().add(k) as *mut __m128i, v);
            }
        }
        return;
    }
    dst.copy_from_slice(&src.0);
}

/// Make this thread's [`stream_frame`] writes visible to the others (x86's `sfence`: the
/// non-temporal stores are not ordered by the usual release / acquire).
#[inline(always)]
pub fn stream_fence() {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE is part of x86-64.
    unsafe {
        std::arch::x86_64::_mm_sfence()
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(frame: &[u8], level: u8) -> usize {
        frame.iter().filter(|&&p| p == level).count()
    }

    fn frame(scene: &Scene) -> Vec<u8> {
        let mut f = vec![0u8; FRAME_PIXELS];
        rasterize(scene, &mut f);
        f
    }

    #[test]
    fn rect_covers_exactly_the_pixel_centres_inside() {
        let mut s = Scene::new(View::screen(64.0, 64.0));
        s.rect(10.0, 20.0, 14.0, 23.0, 7);
        let f = frame(&s);
        assert_eq!(count(&f, 7), 12);
        assert_eq!(f[20 * 64 + 10], 7);
        assert_eq!(f[22 * 64 + 13], 7);
        assert_eq!(f[23 * 64 + 13], 0);
        assert_eq!(f[20 * 64 + 14], 0);
    }

    #[test]
    fn shapes_outside_the_frame_are_clipped() {
        let mut s = Scene::new(View::screen(64.0, 64.0));
        s.rect(-100.0, -100.0, 200.0, 2.0, 1);
        s.disc(-50.0, 30.0, 10.0, 2);
        s.triangle([100.0, 0.0], [120.0, 0.0], [110.0, 10.0], 3);
        let f = frame(&s);
        assert_eq!(count(&f, 1), 128);
        assert_eq!(count(&f, 2) + count(&f, 3), 0);
    }

    #[test]
    fn disc_area_is_close_to_pi_r_squared() {
        let mut s = Scene::new(View::screen(64.0, 64.0));
        s.disc(32.0, 32.0, 10.0, 9);
        let n = count(&frame(&s), 9) as f32;
        assert!((n - std::f32::consts::PI * 100.0).abs() < 12.0, "{n}");
    }

    #[test]
    fn triangle_winding_does_not_matter_and_half_square_is_half() {
        let v = View::screen(64.0, 64.0);
        let (mut s1, mut s2) = (Scene::new(v), Scene::new(v));
        s1.triangle([0.0, 0.0], [16.0, 0.0], [0.0, 16.0], 5);
        s2.triangle([0.0, 0.0], [0.0, 16.0], [16.0, 0.0], 5);
        let f1 = frame(&s1);
        assert_eq!(f1, frame(&s2));
        let n = count(&f1, 5);
        assert!((120..=136).contains(&n), "{n}");
    }

    #[test]
    fn later_shapes_paint_over_earlier_ones_and_shade_agrees() {
        let mut s = Scene::new(View::screen(800.0, 600.0));
        s.rect(0.0, 0.0, 400.0, 300.0, 64);
        s.disc(390.0, 290.0, 60.0, 128);
        s.rotated_box(420.0, 310.0, 80.0, 20.0, 0.8, 0.6, 255);
        s.triangle([100.0, 500.0], [300.0, 590.0], [50.0, 580.0], 192);
        let f = frame(&s);
        for py in 0..64 {
            for px in 0..64 {
                assert_eq!(f[py * 64 + px], s.shade(px, py), "pixel ({px}, {py})");
            }
        }
        assert!(count(&f, 64) > 0 && count(&f, 128) > 0 && count(&f, 255) > 0 && count(&f, 192) > 0);
    }

    #[test]
    fn random_scenes_rasterise_as_the_per_pixel_predicate_says() {
        // Boxes thin and wide, at the frame's edges and beyond, discs and triangles of every
        // size: the chunked box loops must paint exactly the pixels `shade` gives.
        let mut r = crate::rng::Rng::new(7, 0);
        let mut painted = 0;
        for scene in 0..400 {
            let mut s = Scene::new(View::screen(64.0, 64.0));
            let big = if scene % 2 == 0 { 40.0 } else { 6.0 };
            for k in 0..4u8 {
                let (cx, cy) = (r.range(-10.0, 74.0), r.range(-10.0, 74.0));
                let (w, h) = (r.range(0.1, big), r.range(0.1, big));
                let a = r.range(0.0, std::f32::consts::TAU);
                let level = 10 + 40 * k;
                match scene % 3 {
                    0 => s.rotated_box(cx, cy, w, h, a.cos(), a.sin(), level),
                    1 => s.disc(cx, cy, w, level),
                    _ => s.triangle([cx, cy], [cx + w, cy + r.range(-big, big)], [cx - h, cy + h], level),
                }
            }
            let f = frame(&s);
            for py in 0..64 {
                for px in 0..64 {
                    assert_eq!(f[py * 64 + px], s.shade(px, py), "scene {scene}, pixel ({px}, {py})");
                }
            }
            painted += f.iter().filter(|&&p| p != 0).count();
        }
        assert!(painted > 20_000, "{painted}");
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
