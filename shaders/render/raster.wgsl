// The rasteriser, mirror of src/render/raster.rs: an env's `draw` fills a Scene with up to
// MAX_SHAPES shapes (pixel coordinates; `compose` declares it, the env's `SCENE_SHAPES`);
// `shade` gives the level of the last shape that covers a pixel centre, or 0. The predicates
// are the CPU's, term for term.

const SHAPE_RECT: u32 = 0u;
const SHAPE_DISC: u32 = 1u;
const SHAPE_TRI: u32 = 2u;

// World-to-pixel mapping: px = x * sx + ox, py = y * sy + oy.
struct View {
    sx: f32,
    sy: f32,
    ox: f32,
    oy: f32,
}

fn view_screen(w: f32, h: f32) -> View {
    return View(64.0 / w, 64.0 / h, 0.0, 0.0);
}

fn view_y_up(x0: f32, x1: f32, y0: f32, y1: f32) -> View {
    let sx = 64.0 / (x1 - x0);
    let sy = 64.0 / (y1 - y0);
    return View(sx, -sy, -x0 * sx, y1 * sy);
}

fn view_map(v: View, p: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(p.x * v.sx + v.ox, p.y * v.sy + v.oy);
}

// rect: a = (x0, y0, x1, y1); disc: a = (cx, cy, rx, ry); tri: a = (ax, ay, bx, by), b = (cx, cy).
struct Shape {
    kind: u32,
    level: u32,
    a: vec4<f32>,
    b: vec2<f32>,
}

struct Scene {
    view: View,
    len: u32,
    shapes: array<Shape, MAX_SHAPES>,
}

fn scene_new(view: View) -> Scene {
    var sc: Scene;
    sc.view = view;
    sc.len = 0u;
    return sc;
}

fn scene_push(sc: ptr<function, Scene>, shape: Shape) {
    if ((*sc).len < MAX_SHAPES) {
        (*sc).shapes[(*sc).len] = shape;
        (*sc).len = (*sc).len + 1u;
    }
}

fn scene_rect(sc: ptr<function, Scene>, x0: f32, y0: f32, x1: f32, y1: f32, level: u32) {
    let a = view_map((*sc).view, vec2<f32>(x0, y0));
    let b = view_map((*sc).view, vec2<f32>(x1, y1));
    scene_push(sc, Shape(SHAPE_RECT, level, vec4<f32>(min(a.x, b.x), min(a.y, b.y), max(a.x, b.x), max(a.y, b.y)), vec2<f32>(0.0)));
}

fn scene_disc(sc: ptr<function, Scene>, cx: f32, cy: f32, r: f32, level: u32) {
    let c = view_map((*sc).view, vec2<f32>(cx, cy));
    scene_push(sc, Shape(SHAPE_DISC, level, vec4<f32>(c.x, c.y, r * abs((*sc).view.sx), r * abs((*sc).view.sy)), vec2<f32>(0.0)));
}

// Twice the signed area of (a, b, p).
fn edge(a: vec2<f32>, b: vec2<f32>, p: vec2<f32>) -> f32 {
    return (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
}

fn scene_triangle(sc: ptr<function, Scene>, wa: vec2<f32>, wb: vec2<f32>, wc: vec2<f32>, level: u32) {
    let a = view_map((*sc).view, wa);
    var b = view_map((*sc).view, wb);
    var c = view_map((*sc).view, wc);
    if (edge(a, b, c) < 0.0) {
        let t = b;
        b = c;
        c = t;
    }
    scene_push(sc, Shape(SHAPE_TRI, level, vec4<f32>(a.x, a.y, b.x, b.y), c));
}

fn scene_rotated_box(sc: ptr<function, Scene>, cx: f32, cy: f32, hw: f32, hh: f32, cs: f32, sn: f32, level: u32) {
    let a = vec2<f32>(cx + (-hw) * cs - (-hh) * sn, cy + (-hw) * sn + (-hh) * cs);
    let b = vec2<f32>(cx + hw * cs - (-hh) * sn, cy + hw * sn + (-hh) * cs);
    let c = vec2<f32>(cx + hw * cs - hh * sn, cy + hw * sn + hh * cs);
    let d = vec2<f32>(cx + (-hw) * cs - hh * sn, cy + (-hw) * sn + hh * cs);
    scene_triangle(sc, a, b, c, level);
    scene_triangle(sc, a, c, d, level);
}

fn shape_covers(s: Shape, p: vec2<f32>) -> bool {
    if (s.kind == SHAPE_RECT) {
        return p.x >= s.a.x && p.x < s.a.z && p.y >= s.a.y && p.y < s.a.w;
    }
    if (s.kind == SHAPE_DISC) {
        let dx = p.x - s.a.x;
        let dy = p.y - s.a.y;
        let rx2 = s.a.z * s.a.z;
        let ry2 = s.a.w * s.a.w;
        return dx * dx * ry2 + dy * dy * rx2 <= rx2 * ry2;
    }
    let a = s.a.xy;
    let b = s.a.zw;
    let c = s.b;
    return edge(a, b, p) >= 0.0 && edge(b, c, p) >= 0.0 && edge(c, a, p) >= 0.0;
}

// Level shown at pixel (px, py).
fn shade(sc: ptr<function, Scene>, px: u32, py: u32) -> u32 {
    let p = vec2<f32>(f32(px) + 0.5, f32(py) + 0.5);
    var v = 0u;
    for (var k = 0u; k < (*sc).len; k = k + 1u) {
        let s = (*sc).shapes[k];
        if (shape_covers(s, p)) {
            v = s.level;
        }
    }
    return v;
}
