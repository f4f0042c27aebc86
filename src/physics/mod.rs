//! A batched 2-D rigid-body layer: Box2D 2.3's algorithms (the version Gymnasium's `box2d`
//! package wraps) for what the Box2D envs use, one world per instance in fixed-size arrays.
//!
//! What it covers: dynamic convex polygons on one static body of edges (the terrain),
//! revolute joints with limits and motors, polygon-edge contacts (Box2D's `b2EPCollider`,
//! two-point manifolds, feature ids for warm starting), the island solve (velocity iterations
//! with friction, restitution and the two-point block solver, integration with Box2D's
//! translation and rotation caps, Baumgarte position iterations), sleeping, continuous
//! collision (`b2TimeOfImpact`, `SolveTOI`), and the broad phase's fat AABBs (they decide when
//! a contact exists, which decides the order in which the solver visits contacts). The order
//! of every floating-point operation follows Box2D's source, so that a world started from the
//! same state as Gymnasium's takes the same steps. What it leaves out is in `docs/PHYSICS.md`.
//!
//! The layer is a set of functions over slices: an env owns the arrays (in its `State`) and
//! the shapes (constants), and calls [`step`]. `shaders/physics/physics.wgsl` mirrors it
//! function for function; [`wgsl_consts`] and [`Polygon::wgsl_const`] give it the same bits.

// Index loops as Box2D writes them, so the port reads against its source.
#![allow(clippy::needless_range_loop)]

use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};

pub const LINEAR_SLOP: f32 = 0.005;
pub const ANGULAR_SLOP: f32 = 2.0 / 180.0 * PI;
pub const POLYGON_RADIUS: f32 = 2.0 * LINEAR_SLOP;
/// `b2_pi` (3.14159265359f, the same f32).
const PI: f32 = std::f32::consts::PI;
const AABB_EXTENSION: f32 = 0.1;
const AABB_MULTIPLIER: f32 = 2.0;
const VELOCITY_THRESHOLD: f32 = 1.0;
const MAX_LINEAR_CORRECTION: f32 = 0.2;
const MAX_ANGULAR_CORRECTION: f32 = 8.0 / 180.0 * PI;
const MAX_TRANSLATION: f32 = 2.0;
const MAX_ROTATION: f32 = 0.5 * PI;
const BAUMGARTE: f32 = 0.2;
const TIME_TO_SLEEP: f32 = 0.5;
const LINEAR_SLEEP_TOLERANCE: f32 = 0.01;
const ANGULAR_SLEEP_TOLERANCE: f32 = 2.0 / 180.0 * PI;
const EPSILON: f32 = f32::EPSILON;
/// Most vertices of a polygon here (Box2D allows 8 or 16; the envs need 6).
pub const MAX_VERTICES: usize = 8;

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct V2 {
    pub x: f32,
    pub y: f32,
}

#[inline(always)]
pub const fn v2(x: f32, y: f32) -> V2 {
    V2 { x, y }
}

impl std::ops::Add for V2 {
    type Output = V2;
    #[inline(always)]
    fn add(self, o: V2) -> V2 {
        v2(self.x + o.x, self.y + o.y)
    }
}
impl std::ops::Sub for V2 {
    type Output = V2;
    #[inline(always)]
    fn sub(self, o: V2) -> V2 {
        v2(self.x - o.x, self.y - o.y)
    }
}
impl std::ops::Neg for V2 {
    type Output = V2;
    #[inline(always)]
    fn neg(self) -> V2 {
        v2(-self.x, -self.y)
    }
}
impl std::ops::Mul<V2> for f32 {
    type Output = V2;
    #[inline(always)]
    fn mul(self, v: V2) -> V2 {
        v2(self * v.x, self * v.y)
    }
}

#[inline(always)]
pub fn dot(a: V2, b: V2) -> f32 {
    a.x * b.x + a.y * b.y
}
#[inline(always)]
pub fn cross(a: V2, b: V2) -> f32 {
    a.x * b.y - a.y * b.x
}
/// `b2Cross(v, s)`.
#[inline(always)]
fn cross_vs(v: V2, s: f32) -> V2 {
    v2(s * v.y, -s * v.x)
}
/// `b2Cross(s, v)`.
#[inline(always)]
fn cross_sv(s: f32, v: V2) -> V2 {
    v2(-s * v.y, s * v.x)
}
#[inline(always)]
fn vmin(a: V2, b: V2) -> V2 {
    v2(a.x.min(b.x), a.y.min(b.y))
}
#[inline(always)]
fn vmax(a: V2, b: V2) -> V2 {
    v2(a.x.max(b.x), a.y.max(b.y))
}
#[inline(always)]
fn length(v: V2) -> f32 {
    (v.x * v.x + v.y * v.y).sqrt()
}
/// `b2Vec2::Normalize`.
#[inline(always)]
fn normalize(v: V2) -> V2 {
    let l = length(v);
    if l < EPSILON {
        return v;
    }
    let inv = 1.0 / l;
    v2(v.x * inv, v.y * inv)
}
#[inline(always)]
fn clamp(a: f32, lo: f32, hi: f32) -> f32 {
    lo.max(a.min(hi))
}

/// A rotation as Box2D keeps it: sine and cosine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rot {
    pub s: f32,
    pub c: f32,
}

impl Rot {
    /// `b2Rot::Set`: `sinf` and `cosf`.
    #[inline(always)]
    pub fn new(angle: f32) -> Rot {
        let (s, c) = angle.sin_cos();
        Rot { s, c }
    }
    #[inline(always)]
    fn mul(self, v: V2) -> V2 {
        v2(self.c * v.x - self.s * v.y, self.s * v.x + self.c * v.y)
    }
    #[inline(always)]
    fn mul_t(self, v: V2) -> V2 {
        v2(self.c * v.x + self.s * v.y, -self.s * v.x + self.c * v.y)
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Xf {
    pub p: V2,
    pub q: Rot,
}

impl Xf {
    const IDENTITY: Xf = Xf { p: v2(0.0, 0.0), q: Rot { s: 0.0, c: 1.0 } };
    #[inline(always)]
    fn mul(self, v: V2) -> V2 {
        let x = (self.q.c * v.x - self.q.s * v.y) + self.p.x;
        let y = (self.q.s * v.x + self.q.c * v.y) + self.p.y;
        v2(x, y)
    }
    #[inline(always)]
    fn mul_t(self, v: V2) -> V2 {
        let px = v.x - self.p.x;
        let py = v.y - self.p.y;
        v2(self.q.c * px + self.q.s * py, -self.q.s * px + self.q.c * py)
    }
    /// `b2MulT(A, B)`.
    #[inline(always)]
    fn mul_t_xf(self, b: Xf) -> Xf {
        let q = Rot { s: self.q.c * b.q.s - self.q.s * b.q.c, c: self.q.c * b.q.c + self.q.s * b.q.s };
        Xf { q, p: self.q.mul_t(b.p - self.p) }
    }
}

/// A convex polygon with its mass properties, as `b2PolygonShape` and `b2Body::ResetMassData`
/// compute them (one fixture per body).
#[derive(Clone, Debug, PartialEq)]
pub struct Polygon {
    pub count: usize,
    pub vertices: [V2; MAX_VERTICES],
    pub normals: [V2; MAX_VERTICES],
    pub centroid: V2,
    pub friction: f32,
    pub restitution: f32,
    /// The body's mass properties: mass, inverse mass, rotational inertia about the centre of
    /// mass, its inverse, and the centre of mass in body coordinates.
    pub mass: f32,
    pub inv_mass: f32,
    pub inertia: f32,
    pub inv_inertia: f32,
    pub local_center: V2,
}

impl Polygon {
    /// `b2PolygonShape::Set` (the gift-wrapping hull, in its vertex order) then the body's
    /// mass from `density`.
    pub fn from_points(points: &[V2], density: f32, friction: f32, restitution: f32) -> Polygon {
        let n = points.len();
        assert!((3..=MAX_VERTICES).contains(&n), "a polygon needs 3 to {MAX_VERTICES} points");
        let ps = points;
        let mut i0 = 0;
        let mut x0 = ps[0].x;
        for (i, p) in ps.iter().enumerate().skip(1) {
            if p.x > x0 || (p.x == x0 && p.y < ps[i0].y) {
                i0 = i;
                x0 = p.x;
            }
        }
        let mut hull = [0usize; MAX_VERTICES];
        let mut m = 0;
        let mut ih = i0;
        loop {
            hull[m] = ih;
            let mut ie = 0;
            for j in 1..n {
                if ie == ih {
                    ie = j;
                    continue;
                }
                let r = ps[ie] - ps[hull[m]];
                let v = ps[j] - ps[hull[m]];
                let c = cross(r, v);
                if c < 0.0 {
                    ie = j;
                }
                if c == 0.0 && dot(v, v) > dot(r, r) {
                    ie = j;
                }
            }
            m += 1;
            ih = ie;
            if ie == i0 {
                break;
            }
        }
        let mut vertices = [V2::default(); MAX_VERTICES];
        for i in 0..m {
            vertices[i] = ps[hull[i]];
        }
        let mut normals = [V2::default(); MAX_VERTICES];
        for i in 0..m {
            let i2 = if i + 1 < m { i + 1 } else { 0 };
            normals[i] = normalize(cross_vs(vertices[i2] - vertices[i], 1.0));
        }
        // ComputeCentroid, with the reference point at the origin.
        let mut c = V2::default();
        let mut area = 0.0f32;
        let inv3 = 1.0f32 / 3.0;
        for i in 0..m {
            let p1 = V2::default();
            let p2 = vertices[i];
            let p3 = if i + 1 < m { vertices[i + 1] } else { vertices[0] };
            let d = cross(p2 - p1, p3 - p1);
            let t = 0.5 * d;
            area += t;
            c = c + (t * inv3) * (p1 + p2 + p3);
        }
        let centroid = (1.0 / area) * c;
        Self::with_mass(m, vertices, normals, centroid, density, friction, restitution)
    }

    /// `b2PolygonShape::SetAsBox(hx, hy)`.
    pub fn boxed(hx: f32, hy: f32, density: f32, friction: f32, restitution: f32) -> Polygon {
        let mut vertices = [V2::default(); MAX_VERTICES];
        let mut normals = [V2::default(); MAX_VERTICES];
        vertices[..4].copy_from_slice(&[v2(-hx, -hy), v2(hx, -hy), v2(hx, hy), v2(-hx, hy)]);
        normals[..4].copy_from_slice(&[v2(0.0, -1.0), v2(1.0, 0.0), v2(0.0, 1.0), v2(-1.0, 0.0)]);
        Self::with_mass(4, vertices, normals, V2::default(), density, friction, restitution)
    }

    fn with_mass(
        count: usize,
        vertices: [V2; MAX_VERTICES],
        normals: [V2; MAX_VERTICES],
        centroid: V2,
        density: f32,
        friction: f32,
        restitution: f32,
    ) -> Polygon {
        // b2PolygonShape::ComputeMass.
        let mut center = V2::default();
        let mut area = 0.0f32;
        let mut inertia = 0.0f32;
        let mut s = V2::default();
        for v in &vertices[..count] {
            s = s + *v;
        }
        s = (1.0 / count as f32) * s;
        let k_inv3 = 1.0f32 / 3.0;
        for i in 0..count {
            let e1 = vertices[i] - s;
            let e2 = if i + 1 < count { vertices[i + 1] - s } else { vertices[0] - s };
            let d = cross(e1, e2);
            let t = 0.5 * d;
            area += t;
            center = center + (t * k_inv3) * (e1 + e2);
            let (ex1, ey1, ex2, ey2) = (e1.x, e1.y, e2.x, e2.y);
            let intx2 = ex1 * ex1 + ex2 * ex1 + ex2 * ex2;
            let inty2 = ey1 * ey1 + ey2 * ey1 + ey2 * ey2;
            inertia += (0.25 * k_inv3 * d) * (intx2 + inty2);
        }
        let md_mass = density * area;
        center = (1.0 / area) * center;
        let md_center = center + s;
        let mut md_i = density * inertia;
        md_i += md_mass * (dot(md_center, md_center) - dot(center, center));
        // b2Body::ResetMassData with this one fixture.
        let mass = 0.0 + md_mass;
        let mut local_center = V2::default() + md_mass * md_center;
        let mut i_body = 0.0 + md_i;
        let inv_mass = 1.0 / mass;
        local_center = inv_mass * local_center;
        i_body -= mass * dot(local_center, local_center);
        Polygon {
            count,
            vertices,
            normals,
            centroid,
            friction,
            restitution,
            mass,
            inv_mass,
            inertia: i_body,
            inv_inertia: 1.0 / i_body,
            local_center,
        }
    }

    /// `b2PolygonShape::ComputeAABB`: (lower, upper).
    fn aabb(&self, xf: Xf) -> (V2, V2) {
        let mut lower = xf.mul(self.vertices[0]);
        let mut upper = lower;
        for v in &self.vertices[1..self.count] {
            let w = xf.mul(*v);
            lower = vmin(lower, w);
            upper = vmax(upper, w);
        }
        let r = v2(POLYGON_RADIUS, POLYGON_RADIUS);
        (lower - r, upper + r)
    }
}

impl Polygon {
    /// A WGSL `const` of the polygon (`shaders/physics/physics.wgsl` `Polygon`), every float
    /// with its exact bits.
    pub fn wgsl_const(&self, name: &str) -> String {
        let f = crate::shaders::f32_literal;
        let vs = |vs: &[V2; MAX_VERTICES]| {
            let items: Vec<String> = vs.iter().map(|v| format!("vec2<f32>({}, {})", f(v.x), f(v.y))).collect();
            format!("array<vec2<f32>, {MAX_VERTICES}>({})", items.join(", "))
        };
        format!(
            "const {name} = Polygon({}u, {}, {}, vec2<f32>({}, {}), {}, {}, {}, {}, {}, {}, vec2<f32>({}, {}));\n",
            self.count,
            vs(&self.vertices),
            vs(&self.normals),
            f(self.centroid.x),
            f(self.centroid.y),
            f(self.friction),
            f(self.restitution),
            f(self.mass),
            f(self.inv_mass),
            f(self.inertia),
            f(self.inv_inertia),
            f(self.local_center.x),
            f(self.local_center.y),
        )
    }
}

/// The layer's constants for `shaders/physics/physics.wgsl`, with the bits Rust computes
/// them to (a WGSL constant expression would fold in higher precision).
pub fn wgsl_consts() -> String {
    let f = crate::shaders::f32_literal;
    let consts = [
        ("LINEAR_SLOP", LINEAR_SLOP),
        ("ANGULAR_SLOP", ANGULAR_SLOP),
        ("POLYGON_RADIUS", POLYGON_RADIUS),
        ("B2_PI", PI),
        ("AABB_EXTENSION", AABB_EXTENSION),
        ("AABB_MULTIPLIER", AABB_MULTIPLIER),
        ("VELOCITY_THRESHOLD", VELOCITY_THRESHOLD),
        ("MAX_LINEAR_CORRECTION", MAX_LINEAR_CORRECTION),
        ("MAX_ANGULAR_CORRECTION", MAX_ANGULAR_CORRECTION),
        ("MAX_TRANSLATION", MAX_TRANSLATION),
        ("MAX_ROTATION", MAX_ROTATION),
        ("BAUMGARTE", BAUMGARTE),
        ("TIME_TO_SLEEP", TIME_TO_SLEEP),
        ("LINEAR_SLEEP_TOLERANCE", LINEAR_SLEEP_TOLERANCE),
        ("ANGULAR_SLEEP_TOLERANCE", ANGULAR_SLEEP_TOLERANCE),
        ("EPSILON", EPSILON),
        ("F32_MAX", f32::MAX),
        ("TOI_BAUMGARTE", TOI_BAUMGARTE),
    ];
    let mut out = String::new();
    for (name, v) in consts {
        out += &format!("const {name}: f32 = {};\n", f(v));
    }
    out += &format!(
        "const MAX_VERTICES: u32 = {MAX_VERTICES}u;\nconst B2_MAX_POLYGON_VERTICES: u32 = {B2_MAX_POLYGON_VERTICES}u;\nconst MAX_SUB_STEPS: u32 = {MAX_SUB_STEPS}u;\n"
    );
    out
}

/// A terrain edge on a static body (at the origin, angle 0), without ghost vertices.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    pub v1: V2,
    pub v2: V2,
    pub friction: f32,
    pub restitution: f32,
    /// The static body it is a fixture of (below [`MAX_GROUNDS`]): LunarLander's edges share
    /// one, BipedalWalker's are a body each. Box2D keeps a sweep time per body, which the
    /// time of impact reads ([`solve_toi`]).
    pub ground: u32,
}

impl Edge {
    /// The broad phase's fat AABB of a static edge: its AABB (with the skin) plus the
    /// extension, as `b2DynamicTree::CreateProxy` makes it.
    pub fn fat_aabb(&self) -> [f32; 4] {
        let r = POLYGON_RADIUS;
        let (lo, hi) = (vmin(self.v1, self.v2), vmax(self.v1, self.v2));
        let (lo, hi) = (v2(lo.x - r, lo.y - r), v2(hi.x + r, hi.y + r));
        [lo.x - AABB_EXTENSION, lo.y - AABB_EXTENSION, hi.x + AABB_EXTENSION, hi.y + AABB_EXTENSION]
    }
}

/// `b2EdgeShape::RayCast` for an edge on a static body at the origin: the fraction along
/// `p1 -> p2` at which the segment meets the edge, where it does within `max_fraction`.
pub fn ray_cast_edge(e: &Edge, p1: V2, p2: V2, max_fraction: f32) -> Option<f32> {
    let d = p2 - p1;
    let (v1, v2_) = (e.v1, e.v2);
    let ev = v2_ - v1;
    let normal = normalize(v2(ev.y, -ev.x));
    let numerator = dot(normal, v1 - p1);
    let denominator = dot(normal, d);
    if denominator == 0.0 {
        return None;
    }
    let t = numerator / denominator;
    if t < 0.0 || max_fraction < t {
        return None;
    }
    let q = p1 + t * d;
    let r = v2_ - v1;
    let rr = dot(r, r);
    if rr == 0.0 {
        return None;
    }
    let s = dot(q - v1, r) / rr;
    #[allow(clippy::manual_range_contains)] // Box2D's test, NaN passing as there
    if s < 0.0 || 1.0 < s {
        return None;
    }
    Some(t)
}

/// `b2PolygonShape::RayCast` for a polygon in world coordinates: the fraction along
/// `p1 -> p2` at which the segment enters it, where it does within `max_fraction` (a segment
/// starting inside does not count).
pub fn ray_cast_polygon(p: &Polygon, p1: V2, p2: V2, max_fraction: f32) -> Option<f32> {
    let d = p2 - p1;
    let (mut lower, mut upper) = (0.0f32, max_fraction);
    let mut index = None;
    for i in 0..p.count {
        let numerator = dot(p.normals[i], p.vertices[i] - p1);
        let denominator = dot(p.normals[i], d);
        if denominator == 0.0 {
            if numerator < 0.0 {
                return None;
            }
        } else if denominator < 0.0 && numerator < lower * denominator {
            lower = numerator / denominator;
            index = Some(i);
        } else if denominator > 0.0 && numerator < upper * denominator {
            upper = numerator / denominator;
        }
        if upper < lower {
            return None;
        }
    }
    index.map(|_| lower)
}

/// `b2World::RayCast` from `p1` to `p2` with Gymnasium's lidar callback (every terrain
/// fixture reports, each report clips the ray): the fraction of the closest static polygon
/// or edge hit, or 1 where none is. The tree's visiting order cannot change it: each later
/// report is closer.
pub fn ray_cast_closest(polygons: &[StaticPolygon], edges: &[Edge], p1: V2, p2: V2) -> f32 {
    // An edge wholly to one side of the ray's x range cannot be met: skipped, with the fat
    // AABB's margin as Box2D's tree skips it (so that rounding at a shared vertex cannot
    // tell the two apart).
    let (lo_x, hi_x) = (p1.x.min(p2.x) - AABB_EXTENSION, p1.x.max(p2.x) + AABB_EXTENSION);
    let mut fraction = 1.0f32;
    for p in polygons {
        let f = p.fat_aabb();
        if f[2] < lo_x || f[0] > hi_x {
            continue;
        }
        if let Some(t) = ray_cast_polygon(&p.shape, p1, p2, fraction) {
            fraction = t;
        }
    }
    for e in edges {
        if e.v1.x.max(e.v2.x) < lo_x || e.v1.x.min(e.v2.x) > hi_x {
            continue;
        }
        if let Some(t) = ray_cast_edge(e, p1, p2, fraction) {
            fraction = t;
        }
    }
    fraction
}

/// A static polygon of the terrain (a body of its own at the origin, angle 0; BipedalWalker's
/// stumps, stairs and pit walls): `shape` in world coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct StaticPolygon {
    pub shape: Polygon,
    /// The static body it is (see [`Edge::ground`]).
    pub ground: u32,
}

impl StaticPolygon {
    /// Its fat AABB: `b2PolygonShape::ComputeAABB` with the skin, plus the extension.
    pub fn fat_aabb(&self) -> [f32; 4] {
        let p = &self.shape;
        let (mut lo, mut hi) = (p.vertices[0], p.vertices[0]);
        for &v in &p.vertices[1..p.count] {
            lo = vmin(lo, v);
            hi = vmax(hi, v);
        }
        let r = POLYGON_RADIUS;
        [lo.x - r - AABB_EXTENSION, lo.y - r - AABB_EXTENSION, hi.x + r + AABB_EXTENSION, hi.y + r + AABB_EXTENSION]
    }
}

/// One dynamic body's changing state (`b2Body`'s transform, sweep, velocities, forces, sleep
/// clock, and its proxy's fat AABB). GPU mirror: `shaders/physics/physics.wgsl` `Body`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Body {
    /// `m_xf`: origin and rotation (sine, cosine).
    pub px: f32,
    pub py: f32,
    pub qs: f32,
    pub qc: f32,
    /// `m_sweep`: centre of mass and angle, now and at the start of the step.
    pub cx: f32,
    pub cy: f32,
    pub a: f32,
    pub c0x: f32,
    pub c0y: f32,
    pub a0: f32,
    pub vx: f32,
    pub vy: f32,
    pub w: f32,
    pub fx: f32,
    pub fy: f32,
    pub torque: f32,
    pub sleep_time: f32,
    /// 1 awake, 0 asleep.
    pub awake: u32,
    /// The proxy's fat AABB: lower x, lower y, upper x, upper y.
    pub fat: [f32; 4],
    /// 1 when the proxy moved in this step's broad phase (`m_moveBuffer`).
    pub moved: u32,
    pub _pad: u32,
}

impl Body {
    /// `b2World::CreateBody` then `CreateFixture`: at rest at `position`, `angle`.
    pub fn new(position: V2, angle: f32, shape: &Polygon) -> Body {
        let q = Rot::new(angle);
        let xf = Xf { p: position, q };
        let c = xf.mul(shape.local_center);
        let (lo, hi) = shape.aabb(xf);
        Body {
            px: position.x,
            py: position.y,
            qs: q.s,
            qc: q.c,
            cx: c.x,
            cy: c.y,
            a: angle,
            c0x: c.x,
            c0y: c.y,
            a0: angle,
            awake: 1,
            fat: [lo.x - AABB_EXTENSION, lo.y - AABB_EXTENSION, hi.x + AABB_EXTENSION, hi.y + AABB_EXTENSION],
            moved: 1,
            ..Body::default()
        }
    }
    #[inline(always)]
    pub fn xf(&self) -> Xf {
        Xf { p: v2(self.px, self.py), q: Rot { s: self.qs, c: self.qc } }
    }
    #[inline(always)]
    pub fn c(&self) -> V2 {
        v2(self.cx, self.cy)
    }
    #[inline(always)]
    pub fn v(&self) -> V2 {
        v2(self.vx, self.vy)
    }
    /// `b2Body::ApplyForceToCenter(force, wake = true)`.
    pub fn apply_force_to_center(&mut self, f: V2) {
        self.set_awake();
        self.fx += f.x;
        self.fy += f.y;
    }
    /// `b2Body::ApplyTorque(torque, wake = true)`.
    pub fn apply_torque(&mut self, t: f32) {
        self.set_awake();
        self.torque += t;
    }
    /// `b2Body::ApplyLinearImpulse(impulse, point, wake = true)`.
    pub fn apply_linear_impulse(&mut self, imp: V2, point: V2, shape: &Polygon) {
        self.set_awake();
        self.vx += shape.inv_mass * imp.x;
        self.vy += shape.inv_mass * imp.y;
        self.w += shape.inv_inertia * cross(point - self.c(), imp);
    }
    /// `b2Body::SetAwake(true)`: an asleep body wakes with its sleep clock at 0 (an awake
    /// one keeps its clock). pybox2d's `motorSpeed` setter wakes both bodies of the joint.
    pub fn set_awake(&mut self) {
        if self.awake == 0 {
            self.awake = 1;
            self.sleep_time = 0.0;
        }
    }
    fn sleep(&mut self) {
        self.awake = 0;
        self.sleep_time = 0.0;
        (self.vx, self.vy, self.w) = (0.0, 0.0, 0.0);
        (self.fx, self.fy, self.torque) = (0.0, 0.0, 0.0);
    }
    fn synchronize_transform(&mut self, lc: V2) {
        let q = Rot::new(self.a);
        let p = self.c() - q.mul(lc);
        (self.px, self.py, self.qs, self.qc) = (p.x, p.y, q.s, q.c);
    }
}

/// A revolute joint between two dynamic bodies (`b2RevoluteJointDef` with a limit and a
/// motor; the bodies do not collide with each other).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointDef {
    pub body_a: usize,
    pub body_b: usize,
    pub local_anchor_a: V2,
    pub local_anchor_b: V2,
    /// Body B's angle minus body A's at which the joint angle is 0 (pybox2d's joint
    /// definitions set it to the bodies' angles when they are created).
    pub reference_angle: f32,
    pub enable_limit: bool,
    pub lower_angle: f32,
    pub upper_angle: f32,
    pub enable_motor: bool,
    pub max_motor_torque: f32,
}

/// The joint's changing state: its accumulated impulses (warm starting), limit state and motor
/// speed.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Joint {
    pub impulse: [f32; 3],
    pub motor_impulse: f32,
    pub motor_speed: f32,
    /// 0 inactive, 1 at the lower limit, 2 at the upper limit, 3 equal limits.
    pub limit_state: u32,
}

const LIMIT_INACTIVE: u32 = 0;
const LIMIT_LOWER: u32 = 1;
const LIMIT_UPPER: u32 = 2;
const LIMIT_EQUAL: u32 = 3;

/// A contact slot: a (terrain edge, body) pair whose fat AABBs overlap (a `b2Contact`), with
/// what persists between steps: the manifold's feature ids and impulses, and whether it
/// touches. `stamp` orders contacts as Box2D's lists do (newest first).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Contact {
    /// 1 when the slot holds a contact.
    pub live: u32,
    pub edge: u32,
    pub body: u32,
    pub stamp: u32,
    pub touching: u32,
    pub count: u32,
    pub id: [u32; 2],
    pub normal_impulse: [f32; 2],
    pub tangent_impulse: [f32; 2],
}

/// A contact's manifold for this step (`b2Manifold`, type `e_faceA` or `e_faceB`).
#[derive(Clone, Copy, Debug, Default)]
struct Manifold {
    count: usize,
    face_b: bool,
    local_normal: V2,
    local_point: V2,
    points: [V2; 2],
    ids: [u32; 2],
}

/// What a step reports: contacts that began and ended touching, per body (bit `i` of
/// `begin` / `end` is body `i`), in the order Box2D's listener would see them, as
/// the final flag each event leaves (see [`StepEvents::touch`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepEvents {
    /// Bodies that began a contact this step.
    pub begin: u32,
    /// For each body, the value the last begin (true) or end (false) event left, where
    /// `touch_set` has its bit.
    pub touch: u32,
    pub touch_set: u32,
    /// The world ran out of contact slots (a new pair was dropped).
    pub overflow: bool,
}

impl StepEvents {
    fn event(&mut self, body: usize, began: bool) {
        let bit = 1u32 << body;
        if began {
            self.begin |= bit;
            self.touch |= bit;
        } else {
            self.touch &= !bit;
        }
        self.touch_set |= bit;
    }
}

/// The constants of one world: shapes per body, the terrain's fixtures, joints, and the step's
/// settings. A contact's `edge` indexes the terrain's fixtures: the static polygons first, then
/// the edges (their creation order in Gymnasium, so Box2D's proxy order).
pub struct World<'a> {
    pub shapes: &'a [&'a Polygon],
    pub polygons: &'a [StaticPolygon],
    pub edges: &'a [Edge],
    pub joints: &'a [JointDef],
    pub gravity: V2,
    pub dt: f32,
    pub velocity_iterations: u32,
    pub position_iterations: u32,
    /// Box2D's body list order (newest first): the island's seed and search order.
    pub body_order: &'a [usize],
    /// Continuous collision against the terrain (`b2World::SolveTOI`), on in Box2D.
    pub continuous: bool,
}

/// A terrain fixture: a static polygon or an edge.
#[derive(Clone, Copy)]
enum Fixture<'a> {
    Polygon(&'a StaticPolygon),
    Edge(&'a Edge),
}

impl<'a> World<'a> {
    fn fixtures(&self) -> usize {
        self.polygons.len() + self.edges.len()
    }
    fn fixture(&self, f: u32) -> Fixture<'a> {
        let f = f as usize;
        match self.polygons.get(f) {
            Some(p) => Fixture::Polygon(p),
            None => Fixture::Edge(&self.edges[f - self.polygons.len()]),
        }
    }
    fn fat_aabb(&self, f: u32) -> [f32; 4] {
        match self.fixture(f) {
            Fixture::Polygon(p) => p.fat_aabb(),
            Fixture::Edge(e) => e.fat_aabb(),
        }
    }
    /// (friction, restitution, static body).
    fn material(&self, f: u32) -> (f32, f32, u32) {
        match self.fixture(f) {
            Fixture::Polygon(p) => (p.shape.friction, p.shape.restitution, p.ground),
            Fixture::Edge(e) => (e.friction, e.restitution, e.ground),
        }
    }
    /// Its vertices (a proxy for `b2Distance`).
    fn vertices(&self, f: u32) -> ([V2; MAX_VERTICES], usize) {
        let mut v = [V2::default(); MAX_VERTICES];
        match self.fixture(f) {
            Fixture::Polygon(p) => {
                v[..p.shape.count].copy_from_slice(&p.shape.vertices[..p.shape.count]);
                (v, p.shape.count)
            }
            Fixture::Edge(e) => {
                (v[0], v[1]) = (e.v1, e.v2);
                (v, 2)
            }
        }
    }
}

#[inline(always)]
fn overlap(a: &[f32; 4], b: &[f32; 4]) -> bool {
    let d1 = v2(b[0] - a[2], b[1] - a[3]);
    let d2 = v2(a[0] - b[2], a[1] - b[3]);
    !(d1.x > 0.0 || d1.y > 0.0 || d2.x > 0.0 || d2.y > 0.0)
}

/// `b2ContactManager::FindNewContacts` for the bodies whose proxies moved: a contact for every
/// new overlapping (edge, body) pair, in the order of Box2D's sorted pair buffer (edges were
/// created before bodies, and in index order, so their proxy ids are smaller). Returns false
/// when `contacts` has no free slot (the env's slot count is sized so that it cannot happen).
pub fn find_new_contacts(w: &World, bodies: &mut [Body], contacts: &mut [Contact], next_stamp: &mut u32) -> bool {
    let mut ok = true;
    for e in 0..w.fixtures() {
        let fe = w.fat_aabb(e as u32);
        for (b, body) in bodies.iter().enumerate() {
            if body.moved == 0 || !overlap(&fe, &body.fat) {
                continue;
            }
            if contacts.iter().any(|c| c.live == 1 && c.edge == e as u32 && c.body == b as u32) {
                continue;
            }
            match contacts.iter_mut().find(|c| c.live == 0) {
                Some(c) => {
                    *c = Contact { live: 1, edge: e as u32, body: b as u32, stamp: *next_stamp, ..Contact::default() };
                    *next_stamp += 1;
                }
                None => ok = false,
            }
        }
    }
    for b in bodies.iter_mut() {
        b.moved = 0;
    }
    ok
}

/// Slot indices of the live contacts, newest first (Box2D's contact lists).
fn by_age(contacts: &[Contact], out: &mut [usize]) -> usize {
    let mut n = 0;
    for (i, c) in contacts.iter().enumerate() {
        if c.live == 1 {
            out[n] = i;
            n += 1;
        }
    }
    let order = &mut out[..n];
    // Insertion sort, stamps descending: a handful of slots.
    for i in 1..n {
        let mut j = i;
        while j > 0 && contacts[order[j - 1]].stamp < contacts[order[j]].stamp {
            order.swap(j - 1, j);
            j -= 1;
        }
    }
    n
}

/// `b2CollideEdgeAndPolygon` for an edge without neighbours.
fn collide_edge_polygon(edge: &Edge, poly: &Polygon, xf_b: Xf) -> Manifold {
    let mut m = Manifold::default();
    let xf = Xf::IDENTITY.mul_t_xf(xf_b);
    let centroid_b = xf.mul(poly.centroid);
    let (v1, v2_) = (edge.v1, edge.v2);
    let e1 = normalize(v2_ - v1);
    let normal1 = v2(e1.y, -e1.x);
    let offset1 = dot(normal1, centroid_b - v1);
    let front = offset1 >= 0.0;
    let (normal, lower_limit, upper_limit) =
        if front { (normal1, -normal1, -normal1) } else { (-normal1, normal1, normal1) };
    let n = poly.count;
    let mut pv = [V2::default(); MAX_VERTICES];
    let mut pn = [V2::default(); MAX_VERTICES];
    for i in 0..n {
        pv[i] = xf.mul(poly.vertices[i]);
        pn[i] = xf.q.mul(poly.normals[i]);
    }
    let radius = 2.0 * POLYGON_RADIUS;
    // ComputeEdgeSeparation.
    let mut edge_sep = f32::MAX;
    for v in &pv[..n] {
        let s = dot(normal, *v - v1);
        if s < edge_sep {
            edge_sep = s;
        }
    }
    if edge_sep > radius {
        return m;
    }
    // ComputePolygonSeparation.
    let mut poly_known = false;
    let mut poly_index = 0usize;
    let mut poly_sep = -f32::MAX;
    let perp = v2(-normal.y, normal.x);
    for i in 0..n {
        let nn = -pn[i];
        let s1 = dot(nn, pv[i] - v1);
        let s2 = dot(nn, pv[i] - v2_);
        let s = s1.min(s2);
        if s > radius {
            poly_known = true;
            poly_index = i;
            poly_sep = s;
            break;
        }
        if dot(nn, perp) >= 0.0 {
            if dot(nn - upper_limit, normal) < -ANGULAR_SLOP {
                continue;
            }
        } else if dot(nn - lower_limit, normal) < -ANGULAR_SLOP {
            continue;
        }
        if s > poly_sep {
            poly_known = true;
            poly_index = i;
            poly_sep = s;
        }
    }
    if poly_known && poly_sep > radius {
        return m;
    }
    const K_RELATIVE_TOL: f32 = 0.98;
    const K_ABSOLUTE_TOL: f32 = 0.001;
    let use_edge = !(poly_known && poly_sep > K_RELATIVE_TOL * edge_sep + K_ABSOLUTE_TOL);
    // Incident points (position, id) and the reference face.
    let mut ie = [(V2::default(), 0u32); 2];
    let (rf_i1, rf_i2, rf_v1, rf_v2, rf_normal);
    if use_edge {
        m.face_b = false;
        let mut best = 0;
        let mut best_value = dot(normal, pn[0]);
        for (i, nrm) in pn.iter().enumerate().take(n).skip(1) {
            let value = dot(normal, *nrm);
            if value < best_value {
                best_value = value;
                best = i;
            }
        }
        let i1 = best;
        let i2 = if i1 + 1 < n { i1 + 1 } else { 0 };
        ie[0] = (pv[i1], feature(0, i1 as u32, FACE, VERTEX));
        ie[1] = (pv[i2], feature(0, i2 as u32, FACE, VERTEX));
        if front {
            (rf_i1, rf_i2, rf_v1, rf_v2, rf_normal) = (0u32, 1u32, v1, v2_, normal1);
        } else {
            (rf_i1, rf_i2, rf_v1, rf_v2, rf_normal) = (1, 0, v2_, v1, -normal1);
        }
    } else {
        m.face_b = true;
        ie[0] = (v1, feature(0, poly_index as u32, VERTEX, FACE));
        ie[1] = (v2_, feature(0, poly_index as u32, VERTEX, FACE));
        let i1 = poly_index;
        let i2 = if i1 + 1 < n { i1 + 1 } else { 0 };
        (rf_i1, rf_i2, rf_v1, rf_v2, rf_normal) = (i1 as u32, i2 as u32, pv[i1], pv[i2], pn[i1]);
    }
    let side_normal1 = v2(rf_normal.y, -rf_normal.x);
    let side_normal2 = -side_normal1;
    let side_offset1 = dot(side_normal1, rf_v1);
    let side_offset2 = dot(side_normal2, rf_v2);
    let Some(clip1) = clip_segment_to_line(&ie, side_normal1, side_offset1, rf_i1) else { return m };
    let Some(clip2) = clip_segment_to_line(&clip1, side_normal2, side_offset2, rf_i2) else { return m };
    if use_edge {
        m.local_normal = rf_normal;
        m.local_point = rf_v1;
    } else {
        m.local_normal = poly.normals[rf_i1 as usize];
        m.local_point = poly.vertices[rf_i1 as usize];
    }
    let mut count = 0;
    for (v, id) in clip2 {
        let separation = dot(rf_normal, v - rf_v1);
        if separation <= radius {
            if use_edge {
                m.points[count] = xf.mul_t(v);
                m.ids[count] = id;
            } else {
                m.points[count] = v;
                m.ids[count] = swap_feature(id);
            }
            count += 1;
        }
    }
    m.count = count;
    m
}

const VERTEX: u32 = 0;
const FACE: u32 = 1;

/// `b2EdgeSeparation` (Box2D 2.3.0's, which pybox2d 2.3.10 bundles): the separation of `p2`
/// from `p1`'s face `edge1`, at `p2`'s support vertex.
fn edge_separation(p1: &Polygon, xf1: Xf, edge1: usize, p2: &Polygon, xf2: Xf) -> f32 {
    let normal1_world = xf1.q.mul(p1.normals[edge1]);
    let normal1 = xf2.q.mul_t(normal1_world);
    let mut index = 0;
    let mut min_dot = f32::MAX;
    for i in 0..p2.count {
        let d = dot(p2.vertices[i], normal1);
        if d < min_dot {
            min_dot = d;
            index = i;
        }
    }
    let v1 = xf1.mul(p1.vertices[edge1]);
    let v2_ = xf2.mul(p2.vertices[index]);
    dot(v2_ - v1, normal1_world)
}

/// `b2FindMaxSeparation` (2.3.0's, a local search from the face facing `p2`'s centroid).
fn find_max_separation(p1: &Polygon, xf1: Xf, p2: &Polygon, xf2: Xf) -> (usize, f32) {
    let n = p1.count;
    let d = xf2.mul(p2.centroid) - xf1.mul(p1.centroid);
    let d_local1 = xf1.q.mul_t(d);
    let mut edge = 0;
    let mut max_dot = -f32::MAX;
    for i in 0..n {
        let dd = dot(p1.normals[i], d_local1);
        if dd > max_dot {
            max_dot = dd;
            edge = i;
        }
    }
    let s = edge_separation(p1, xf1, edge, p2, xf2);
    let prev = if edge >= 1 { edge - 1 } else { n - 1 };
    let s_prev = edge_separation(p1, xf1, prev, p2, xf2);
    let next = if edge + 1 < n { edge + 1 } else { 0 };
    let s_next = edge_separation(p1, xf1, next, p2, xf2);
    let (increment_back, mut best_edge, mut best) = if s_prev > s && s_prev > s_next {
        (true, prev, s_prev)
    } else if s_next > s {
        (false, next, s_next)
    } else {
        return (edge, s);
    };
    loop {
        let e = if increment_back {
            if best_edge >= 1 { best_edge - 1 } else { n - 1 }
        } else if best_edge + 1 < n {
            best_edge + 1
        } else {
            0
        };
        let se = edge_separation(p1, xf1, e, p2, xf2);
        if se > best {
            best_edge = e;
            best = se;
        } else {
            break;
        }
    }
    (best_edge, best)
}

/// `b2CollidePolygons` (Box2D 2.3.0's) for a static polygon `a` at `xf_a` and a body's
/// polygon `b` at `xf_b`: the normal points from `a` to `b`.
fn collide_polygons(a: &Polygon, xf_a: Xf, b: &Polygon, xf_b: Xf) -> Manifold {
    let mut m = Manifold::default();
    let total_radius = 2.0 * POLYGON_RADIUS;
    let (edge_a, separation_a) = find_max_separation(a, xf_a, b, xf_b);
    if separation_a > total_radius {
        return m;
    }
    let (edge_b, separation_b) = find_max_separation(b, xf_b, a, xf_a);
    if separation_b > total_radius {
        return m;
    }
    const RELATIVE_TOL: f32 = 0.98;
    const ABSOLUTE_TOL: f32 = 0.001;
    let flip = separation_b > RELATIVE_TOL * separation_a + ABSOLUTE_TOL;
    let (p1, p2, xf1, xf2, edge1) = if flip { (b, a, xf_b, xf_a, edge_b) } else { (a, b, xf_a, xf_b, edge_a) };
    m.face_b = flip;
    // b2FindIncidentEdge.
    let normal1 = xf2.q.mul_t(xf1.q.mul(p1.normals[edge1]));
    let mut index = 0;
    let mut min_dot = f32::MAX;
    for i in 0..p2.count {
        let d = dot(normal1, p2.normals[i]);
        if d < min_dot {
            min_dot = d;
            index = i;
        }
    }
    let i1 = index;
    let i2 = if i1 + 1 < p2.count { i1 + 1 } else { 0 };
    let incident = [
        (xf2.mul(p2.vertices[i1]), feature(edge1 as u32, i1 as u32, FACE, VERTEX)),
        (xf2.mul(p2.vertices[i2]), feature(edge1 as u32, i2 as u32, FACE, VERTEX)),
    ];
    let iv1 = edge1;
    let iv2 = if edge1 + 1 < p1.count { edge1 + 1 } else { 0 };
    let (lv11, lv12) = (p1.vertices[iv1], p1.vertices[iv2]);
    let local_tangent = normalize(lv12 - lv11);
    let local_normal = cross_vs(local_tangent, 1.0);
    let plane_point = 0.5 * (lv11 + lv12);
    let tangent = xf1.q.mul(local_tangent);
    let normal = cross_vs(tangent, 1.0);
    let (v11, v12) = (xf1.mul(lv11), xf1.mul(lv12));
    let front_offset = dot(normal, v11);
    let side_offset1 = -dot(tangent, v11) + total_radius;
    let side_offset2 = dot(tangent, v12) + total_radius;
    let Some(clip1) = clip_segment_to_line(&incident, -tangent, side_offset1, iv1 as u32) else { return m };
    let Some(clip2) = clip_segment_to_line(&clip1, tangent, side_offset2, iv2 as u32) else { return m };
    m.local_normal = local_normal;
    m.local_point = plane_point;
    let mut count = 0;
    for (v, id) in clip2 {
        let separation = dot(normal, v) - front_offset;
        if separation <= total_radius {
            m.points[count] = xf2.mul_t(v);
            m.ids[count] = if flip { swap_feature(id) } else { id };
            count += 1;
        }
    }
    m.count = count;
    m
}

/// `b2ContactID::key` of `b2ContactFeature { indexA, indexB, typeA, typeB }`.
#[inline(always)]
fn feature(index_a: u32, index_b: u32, type_a: u32, type_b: u32) -> u32 {
    index_a | (index_b << 8) | (type_a << 16) | (type_b << 24)
}

#[inline(always)]
fn swap_feature(k: u32) -> u32 {
    let (ia, ib, ta, tb) = (k & 0xff, (k >> 8) & 0xff, (k >> 16) & 0xff, k >> 24);
    feature(ib, ia, tb, ta)
}

/// `b2ClipSegmentToLine`; `None` when fewer than two points remain.
fn clip_segment_to_line(vin: &[(V2, u32); 2], normal: V2, offset: f32, vertex_index_a: u32) -> Option<[(V2, u32); 2]> {
    let mut out = [(V2::default(), 0u32); 2];
    let mut n = 0;
    let d0 = dot(normal, vin[0].0) - offset;
    let d1 = dot(normal, vin[1].0) - offset;
    if d0 <= 0.0 {
        out[n] = vin[0];
        n += 1;
    }
    if d1 <= 0.0 {
        out[n] = vin[1];
        n += 1;
    }
    if d0 * d1 < 0.0 {
        let interp = d0 / (d0 - d1);
        let v = vin[0].0 + interp * (vin[1].0 - vin[0].0);
        let index_b = (vin[0].1 >> 8) & 0xff;
        out[n] = (v, feature(vertex_index_a, index_b, VERTEX, FACE));
        n += 1;
    }
    (n == 2).then_some(out)
}

/// `b2Contact::Update`: the new manifold, impulses carried over by feature id, the touching
/// flag and the begin / end event. Returns the manifold.
fn update_contact(w: &World, bodies: &mut [Body], c: &mut Contact, events: &mut StepEvents) -> Manifold {
    let b = c.body as usize;
    let m = match w.fixture(c.edge) {
        Fixture::Edge(e) => collide_edge_polygon(e, w.shapes[b], bodies[b].xf()),
        Fixture::Polygon(p) => collide_polygons(&p.shape, Xf::IDENTITY, w.shapes[b], bodies[b].xf()),
    };
    let was_touching = c.touching == 1;
    let touching = m.count > 0;
    let mut ni = [0.0f32; 2];
    let mut ti = [0.0f32; 2];
    for j in 0..m.count {
        for k in 0..c.count as usize {
            if c.id[k] == m.ids[j] {
                ni[j] = c.normal_impulse[k];
                ti[j] = c.tangent_impulse[k];
                break;
            }
        }
    }
    c.count = m.count as u32;
    c.id = m.ids;
    c.normal_impulse = ni;
    c.tangent_impulse = ti;
    if touching != was_touching {
        bodies[b].set_awake();
    }
    c.touching = touching as u32;
    if touching != was_touching {
        events.event(b, touching);
    }
    m
}

/// One contact's constraint in the island (`b2ContactVelocityConstraint` and
/// `b2ContactPositionConstraint`; body A is the static edge).
#[derive(Clone, Copy, Debug, Default)]
struct ContactConstraint {
    slot: usize,
    body: usize,
    m: Manifold,
    friction: f32,
    restitution: f32,
    point_count: usize,
    normal: V2,
    ra: [V2; 2],
    rb: [V2; 2],
    normal_impulse: [f32; 2],
    tangent_impulse: [f32; 2],
    normal_mass: [f32; 2],
    tangent_mass: [f32; 2],
    velocity_bias: [f32; 2],
    k: [f32; 4],
    k_inv: [f32; 4],
}

/// A joint's per-step solver data (`b2RevoluteJoint`'s `m_rA`, `m_rB`, `m_mass`, ...).
#[derive(Clone, Copy, Debug, Default)]
struct JointSolver {
    ra: V2,
    rb: V2,
    /// `m_mass` (3x3, column-major: ex, ey, ez).
    mass: [f32; 9],
    motor_mass: f32,
}

/// Positions and velocities of the island's bodies (`b2Position`, `b2Velocity`).
#[derive(Clone, Copy, Debug, Default)]
struct Pv {
    c: V2,
    a: f32,
    v: V2,
    w: f32,
}

/// Most contacts a world may hold (the slot arrays of the envs are at most this long).
pub const MAX_CONTACTS: usize = 32;
/// Most static bodies a world's edges belong to.
pub const MAX_GROUNDS: usize = 256;
/// Most bodies a world may hold.
pub const MAX_BODIES: usize = 8;
/// Most joints a world may hold.
pub const MAX_JOINTS: usize = 8;

/// `b2World::Step(dt, velocity_iterations, position_iterations)` for one world: the narrow
/// phase, the island solve, the broad phase and continuous collision. `dt_ratio` is
/// `m_inv_dt0 * dt` (0 on a new world's first step). Returns the contact events.
pub fn step(
    w: &World,
    bodies: &mut [Body],
    joints: &mut [Joint],
    contacts: &mut [Contact],
    dt_ratio: f32,
    next_stamp: &mut u32,
) -> StepEvents {
    let mut events = StepEvents::default();
    let mut manifolds = [Manifold::default(); MAX_CONTACTS];
    let mut order = [0usize; MAX_CONTACTS];
    // b2ContactManager::Collide, in the world's contact list order.
    let n = by_age(contacts, &mut order);
    for &i in &order[..n] {
        let c = &mut contacts[i];
        let b = c.body as usize;
        if bodies[b].awake == 0 {
            continue;
        }
        if !overlap(&w.fat_aabb(c.edge), &bodies[b].fat) {
            if c.touching == 1 {
                events.event(b, false);
            }
            *c = Contact::default();
            continue;
        }
        manifolds[i] = update_contact(w, bodies, c, &mut events);
    }
    solve(w, bodies, joints, contacts, &manifolds, dt_ratio);
    events.overflow = !find_new_contacts(w, bodies, contacts, next_stamp);
    if w.continuous {
        events.overflow |= !solve_toi(w, bodies, contacts, next_stamp, &mut events);
    }
    for b in bodies.iter_mut() {
        (b.fx, b.fy, b.torque) = (0.0, 0.0, 0.0);
    }
    events
}

/// `b2World::Solve`: build the island by Box2D's depth-first search, solve it, synchronise the
/// proxies. The envs here have one island (their bodies are joined).
fn solve(
    w: &World,
    bodies: &mut [Body],
    joints: &mut [Joint],
    contacts: &mut [Contact],
    manifolds: &[Manifold],
    dt_ratio: f32,
) {
    let nb = bodies.len();
    let mut in_island = [false; MAX_BODIES];
    let mut joint_done = [false; MAX_JOINTS];
    let mut contact_done = [false; MAX_CONTACTS];
    let mut order = [0usize; MAX_CONTACTS];
    let n_live = by_age(contacts, &mut order);
    for &seed in w.body_order {
        if in_island[seed] || bodies[seed].awake == 0 {
            continue;
        }
        let mut island_bodies = [0usize; MAX_BODIES];
        let mut nib = 0;
        let mut island_contacts = [0usize; MAX_CONTACTS];
        let mut nic = 0;
        let mut island_joints = [0usize; MAX_JOINTS];
        let mut nij = 0;
        let mut stack = [0usize; MAX_BODIES];
        let mut ns = 0;
        stack[ns] = seed;
        ns += 1;
        in_island[seed] = true;
        while ns > 0 {
            ns -= 1;
            let b = stack[ns];
            island_bodies[nib] = b;
            nib += 1;
            bodies[b].set_awake();
            // The body's contacts, newest first; the other body is the static terrain, which
            // joins no island search.
            for &i in &order[..n_live] {
                let c = &contacts[i];
                if c.body as usize != b || contact_done[i] || c.touching == 0 {
                    continue;
                }
                island_contacts[nic] = i;
                nic += 1;
                contact_done[i] = true;
            }
            // The body's joints, newest first.
            for j in (0..w.joints.len()).rev() {
                let jd = &w.joints[j];
                if joint_done[j] || (jd.body_a != b && jd.body_b != b) {
                    continue;
                }
                island_joints[nij] = j;
                nij += 1;
                joint_done[j] = true;
                let other = if jd.body_a == b { jd.body_b } else { jd.body_a };
                if in_island[other] {
                    continue;
                }
                stack[ns] = other;
                ns += 1;
                in_island[other] = true;
            }
        }
        solve_island(
            w,
            bodies,
            joints,
            contacts,
            manifolds,
            &island_bodies[..nib],
            &island_contacts[..nic],
            &island_joints[..nij],
            dt_ratio,
        );
    }
    // SynchronizeFixtures for the bodies that were in an island.
    for b in 0..nb {
        if !in_island[b] {
            continue;
        }
        synchronize_fixtures(w.shapes[b], &mut bodies[b]);
    }
}

/// `b2Body::SynchronizeFixtures`: the proxy's AABB over the step's sweep; where it left its fat
/// AABB, a new fat AABB (extended along the displacement) and the proxy marked as moved.
fn synchronize_fixtures(shape: &Polygon, body: &mut Body) {
    let q1 = Rot::new(body.a0);
    let p1 = v2(body.c0x, body.c0y) - q1.mul(shape.local_center);
    let (lo1, hi1) = shape.aabb(Xf { p: p1, q: q1 });
    let xf2 = body.xf();
    let (lo2, hi2) = shape.aabb(xf2);
    let (lo, hi) = (vmin(lo1, lo2), vmax(hi1, hi2));
    let f = &body.fat;
    if f[0] <= lo.x && f[1] <= lo.y && hi.x <= f[2] && hi.y <= f[3] {
        return;
    }
    let d = AABB_MULTIPLIER * (xf2.p - p1);
    let mut fat = [lo.x - AABB_EXTENSION, lo.y - AABB_EXTENSION, hi.x + AABB_EXTENSION, hi.y + AABB_EXTENSION];
    if d.x < 0.0 {
        fat[0] += d.x;
    } else {
        fat[2] += d.x;
    }
    if d.y < 0.0 {
        fat[1] += d.y;
    } else {
        fat[3] += d.y;
    }
    body.fat = fat;
    body.moved = 1;
}

/// `b2Island::Solve`.
#[allow(clippy::too_many_arguments)]
fn solve_island(
    w: &World,
    bodies: &mut [Body],
    joints: &mut [Joint],
    contacts: &mut [Contact],
    manifolds: &[Manifold],
    ib: &[usize],
    ic: &[usize],
    ij: &[usize],
    dt_ratio: f32,
) {
    let h = w.dt;
    let mut pv = [Pv::default(); MAX_BODIES];
    for &b in ib {
        let body = &mut bodies[b];
        let shape = w.shapes[b];
        (body.c0x, body.c0y, body.a0) = (body.cx, body.cy, body.a);
        let mut v = body.v();
        let mut wv = body.w;
        v = v + h * (v2(1.0 * w.gravity.x, 1.0 * w.gravity.y) + shape.inv_mass * v2(body.fx, body.fy));
        wv += h * shape.inv_inertia * body.torque;
        // Damping 0: Box2D multiplies by clamp(1 - h * 0, 0, 1) = 1.
        pv[b] = Pv { c: body.c(), a: body.a, v, w: wv };
    }

    // The contact solver's constructor and InitializeVelocityConstraints.
    let mut cc = [ContactConstraint::default(); MAX_CONTACTS];
    let ncc = ic.len();
    for (k, &i) in ic.iter().enumerate() {
        cc[k] = new_constraint(w, &contacts[i], i, manifolds[i], dt_ratio);
        init_velocity_constraint(w, &mut cc[k], &pv);
    }
    // WarmStart.
    for con in &cc[..ncc] {
        let b = con.body;
        let (mb, ibb) = (w.shapes[b].inv_mass, w.shapes[b].inv_inertia);
        let mut vb = pv[b].v;
        let mut wb = pv[b].w;
        let normal = con.normal;
        let tangent = cross_vs(normal, 1.0);
        for j in 0..con.point_count {
            let p = con.normal_impulse[j] * normal + con.tangent_impulse[j] * tangent;
            wb += ibb * cross(con.rb[j], p);
            vb = vb + mb * p;
        }
        pv[b].v = vb;
        pv[b].w = wb;
    }
    let mut js = [JointSolver::default(); MAX_JOINTS];
    for &j in ij {
        js[j] = joint_init(w, &w.joints[j], &mut joints[j], &mut pv, dt_ratio);
    }
    for _ in 0..w.velocity_iterations {
        for &j in ij {
            joint_solve_velocity(w, &w.joints[j], &mut joints[j], &js[j], &mut pv);
        }
        for con in cc[..ncc].iter_mut() {
            contact_solve_velocity(w, con, &mut pv);
        }
    }
    // StoreImpulses.
    for con in &cc[..ncc] {
        let c = &mut contacts[con.slot];
        for j in 0..con.point_count {
            c.normal_impulse[j] = con.normal_impulse[j];
            c.tangent_impulse[j] = con.tangent_impulse[j];
        }
    }
    for &b in ib {
        integrate(&mut pv[b], h);
    }
    let mut position_solved = false;
    for _ in 0..w.position_iterations {
        let contacts_okay = contact_solve_positions(w, &cc[..ncc], &mut pv);
        let mut joints_okay = true;
        for &j in ij {
            let ok = joint_solve_positions(w, &w.joints[j], &joints[j], &mut pv);
            joints_okay = joints_okay && ok;
        }
        if contacts_okay && joints_okay {
            position_solved = true;
            break;
        }
    }
    for &b in ib {
        let body = &mut bodies[b];
        let p = pv[b];
        (body.cx, body.cy, body.a, body.vx, body.vy, body.w) = (p.c.x, p.c.y, p.a, p.v.x, p.v.y, p.w);
        body.synchronize_transform(w.shapes[b].local_center);
    }
    // Sleep.
    let mut min_sleep_time = f32::MAX;
    let lin_tol_sqr = LINEAR_SLEEP_TOLERANCE * LINEAR_SLEEP_TOLERANCE;
    let ang_tol_sqr = ANGULAR_SLEEP_TOLERANCE * ANGULAR_SLEEP_TOLERANCE;
    for &b in ib {
        let body = &mut bodies[b];
        if body.w * body.w > ang_tol_sqr || dot(body.v(), body.v()) > lin_tol_sqr {
            body.sleep_time = 0.0;
            min_sleep_time = 0.0;
        } else {
            body.sleep_time += h;
            min_sleep_time = min_sleep_time.min(body.sleep_time);
        }
    }
    if min_sleep_time >= TIME_TO_SLEEP && position_solved {
        for &b in ib {
            bodies[b].sleep();
        }
    }
}

/// The contact solver's constructor for one contact: the position-independent parts, the
/// impulses scaled by `dt_ratio` (0 when warm starting is off).
fn new_constraint(w: &World, c: &Contact, slot: usize, m: Manifold, dt_ratio: f32) -> ContactConstraint {
    let b = c.body as usize;
    let shape = w.shapes[b];
    let (friction, restitution, _) = w.material(c.edge);
    let mut con = ContactConstraint {
        slot,
        body: b,
        m,
        friction: (friction * shape.friction).sqrt(),
        restitution: restitution.max(shape.restitution),
        point_count: m.count,
        ..ContactConstraint::default()
    };
    for j in 0..m.count {
        con.normal_impulse[j] = dt_ratio * c.normal_impulse[j];
        con.tangent_impulse[j] = dt_ratio * c.tangent_impulse[j];
    }
    con
}

/// `b2ContactSolver::InitializeVelocityConstraints` for one contact (body A static).
fn init_velocity_constraint(w: &World, con: &mut ContactConstraint, pv: &[Pv]) {
    let b = con.body;
    let shape = w.shapes[b];
    let m = con.m;
    let (ma, ia) = (0.0f32, 0.0f32);
    let (mb, ibb) = (shape.inv_mass, shape.inv_inertia);
    let ca = v2(0.0, 0.0);
    let xfa = Xf::IDENTITY;
    let p = pv[b];
    let qb = Rot::new(p.a);
    let xfb = Xf { q: qb, p: p.c - qb.mul(shape.local_center) };
    let (normal, points) = world_manifold(&m, xfa, POLYGON_RADIUS, xfb, POLYGON_RADIUS);
    con.normal = normal;
    let va = v2(0.0, 0.0);
    let wa = 0.0f32;
    for j in 0..con.point_count {
        con.ra[j] = points[j] - ca;
        con.rb[j] = points[j] - p.c;
        let rna = cross(con.ra[j], normal);
        let rnb = cross(con.rb[j], normal);
        let kn = ma + mb + ia * rna * rna + ibb * rnb * rnb;
        con.normal_mass[j] = if kn > 0.0 { 1.0 / kn } else { 0.0 };
        let tangent = cross_vs(normal, 1.0);
        let rta = cross(con.ra[j], tangent);
        let rtb = cross(con.rb[j], tangent);
        let kt = ma + mb + ia * rta * rta + ibb * rtb * rtb;
        con.tangent_mass[j] = if kt > 0.0 { 1.0 / kt } else { 0.0 };
        let vrel = dot(normal, p.v + cross_sv(p.w, con.rb[j]) - va - cross_sv(wa, con.ra[j]));
        con.velocity_bias[j] = if vrel < -VELOCITY_THRESHOLD { -con.restitution * vrel } else { 0.0 };
    }
    if con.point_count == 2 {
        let rn1a = cross(con.ra[0], normal);
        let rn1b = cross(con.rb[0], normal);
        let rn2a = cross(con.ra[1], normal);
        let rn2b = cross(con.rb[1], normal);
        let k11 = ma + mb + ia * rn1a * rn1a + ibb * rn1b * rn1b;
        let k22 = ma + mb + ia * rn2a * rn2a + ibb * rn2b * rn2b;
        let k12 = ma + mb + ia * rn1a * rn2a + ibb * rn1b * rn2b;
        const K_MAX_CONDITION_NUMBER: f32 = 1000.0;
        if k11 * k11 < K_MAX_CONDITION_NUMBER * (k11 * k22 - k12 * k12) {
            con.k = [k11, k12, k12, k22];
            // b2Mat22::GetInverse of K = [ex = (k11, k12), ey = (k12, k22)], stored
            // column-major: ex = (k_inv[0], k_inv[1]), ey = (k_inv[2], k_inv[3]).
            let (a, bb, c_, d) = (k11, k12, k12, k22);
            let mut det = a * d - bb * c_;
            if det != 0.0 {
                det = 1.0 / det;
            }
            con.k_inv = [det * d, -det * c_, -det * bb, det * a];
        } else {
            con.point_count = 1;
        }
    }
}

/// Integrate one body's position over `h` with Box2D's caps on the step's translation (2
/// units) and rotation (pi/2), which also cap its velocities.
fn integrate(p: &mut Pv, h: f32) {
    let translation = h * p.v;
    if dot(translation, translation) > MAX_TRANSLATION * MAX_TRANSLATION {
        let ratio = MAX_TRANSLATION / length(translation);
        p.v = ratio * p.v;
    }
    let rotation = h * p.w;
    if rotation * rotation > MAX_ROTATION * MAX_ROTATION {
        let ratio = MAX_ROTATION / rotation.abs();
        p.w *= ratio;
    }
    p.c = p.c + h * p.v;
    p.a += h * p.w;
}

/// `b2WorldManifold::Initialize` for face manifolds: the world normal (from A to B) and
/// points.
fn world_manifold(m: &Manifold, xfa: Xf, ra: f32, xfb: Xf, rb: f32) -> (V2, [V2; 2]) {
    let mut points = [V2::default(); 2];
    if !m.face_b {
        let normal = xfa.q.mul(m.local_normal);
        let plane_point = xfa.mul(m.local_point);
        for i in 0..m.count {
            let clip_point = xfb.mul(m.points[i]);
            let ca = clip_point + (ra - dot(clip_point - plane_point, normal)) * normal;
            let cb = clip_point - rb * normal;
            points[i] = 0.5 * (ca + cb);
        }
        (normal, points)
    } else {
        let normal = xfb.q.mul(m.local_normal);
        let plane_point = xfb.mul(m.local_point);
        for i in 0..m.count {
            let clip_point = xfa.mul(m.points[i]);
            let cb = clip_point + (rb - dot(clip_point - plane_point, normal)) * normal;
            let ca = clip_point - ra * normal;
            points[i] = 0.5 * (ca + cb);
        }
        (-normal, points)
    }
}

/// `b2ContactSolver::SolveVelocityConstraints` for one contact (body A static).
fn contact_solve_velocity(w: &World, con: &mut ContactConstraint, pv: &mut [Pv]) {
    let b = con.body;
    let (ma, ia) = (0.0f32, 0.0f32);
    let (mb, ibb) = (w.shapes[b].inv_mass, w.shapes[b].inv_inertia);
    let mut va = v2(0.0, 0.0);
    let mut wa = 0.0f32;
    let mut vb = pv[b].v;
    let mut wb = pv[b].w;
    let normal = con.normal;
    let tangent = cross_vs(normal, 1.0);
    let friction = con.friction;
    for j in 0..con.point_count {
        let dv = vb + cross_sv(wb, con.rb[j]) - va - cross_sv(wa, con.ra[j]);
        let vt = dot(dv, tangent) - 0.0;
        let mut lambda = con.tangent_mass[j] * (-vt);
        let max_friction = friction * con.normal_impulse[j];
        let new_impulse = clamp(con.tangent_impulse[j] + lambda, -max_friction, max_friction);
        lambda = new_impulse - con.tangent_impulse[j];
        con.tangent_impulse[j] = new_impulse;
        let p = lambda * tangent;
        va = va - ma * p;
        wa -= ia * cross(con.ra[j], p);
        vb = vb + mb * p;
        wb += ibb * cross(con.rb[j], p);
    }
    if con.point_count == 1 {
        let dv = vb + cross_sv(wb, con.rb[0]) - va - cross_sv(wa, con.ra[0]);
        let vn = dot(dv, normal);
        let mut lambda = -con.normal_mass[0] * (vn - con.velocity_bias[0]);
        let new_impulse = (con.normal_impulse[0] + lambda).max(0.0);
        lambda = new_impulse - con.normal_impulse[0];
        con.normal_impulse[0] = new_impulse;
        let p = lambda * normal;
        va = va - ma * p;
        wa -= ia * cross(con.ra[0], p);
        vb = vb + mb * p;
        wb += ibb * cross(con.rb[0], p);
    } else {
        // The block solver (total enumeration of the 2x2 LCP).
        let a = v2(con.normal_impulse[0], con.normal_impulse[1]);
        let dv1 = vb + cross_sv(wb, con.rb[0]) - va - cross_sv(wa, con.ra[0]);
        let dv2 = vb + cross_sv(wb, con.rb[1]) - va - cross_sv(wa, con.ra[1]);
        let vn1 = dot(dv1, normal);
        let vn2 = dot(dv2, normal);
        let mut bv = v2(vn1 - con.velocity_bias[0], vn2 - con.velocity_bias[1]);
        // b -= K * a, K column-major [ex.x, ex.y, ey.x, ey.y].
        let k = con.k;
        bv = bv - v2(k[0] * a.x + k[2] * a.y, k[1] * a.x + k[3] * a.y);
        let ki = con.k_inv;
        let mut apply = |x: V2, va: &mut V2, wa: &mut f32, vb: &mut V2, wb: &mut f32| {
            let d = x - a;
            let p1 = d.x * normal;
            let p2 = d.y * normal;
            *va = *va - ma * (p1 + p2);
            *wa -= ia * (cross(con.ra[0], p1) + cross(con.ra[1], p2));
            *vb = *vb + mb * (p1 + p2);
            *wb += ibb * (cross(con.rb[0], p1) + cross(con.rb[1], p2));
            con.normal_impulse = [x.x, x.y];
        };
        'cases: {
            // Case 1: both points active, x = -inv(K) b.
            let x = -v2(ki[0] * bv.x + ki[2] * bv.y, ki[1] * bv.x + ki[3] * bv.y);
            if x.x >= 0.0 && x.y >= 0.0 {
                apply(x, &mut va, &mut wa, &mut vb, &mut wb);
                break 'cases;
            }
            // Case 2: the first point only.
            let x = v2(-con.normal_mass[0] * bv.x, 0.0);
            let vn2 = k[1] * x.x + bv.y;
            if x.x >= 0.0 && vn2 >= 0.0 {
                apply(x, &mut va, &mut wa, &mut vb, &mut wb);
                break 'cases;
            }
            // Case 3: the second point only.
            let x = v2(0.0, -con.normal_mass[1] * bv.y);
            let vn1 = k[2] * x.y + bv.x;
            if x.y >= 0.0 && vn1 >= 0.0 {
                apply(x, &mut va, &mut wa, &mut vb, &mut wb);
                break 'cases;
            }
            // Case 4: neither.
            let x = v2(0.0, 0.0);
            if bv.x >= 0.0 && bv.y >= 0.0 {
                apply(x, &mut va, &mut wa, &mut vb, &mut wb);
            }
        }
    }
    let _ = (va, wa);
    pv[b].v = vb;
    pv[b].w = wb;
}

/// `b2ContactSolver::SolvePositionConstraints` (body A static).
fn contact_solve_positions(w: &World, cc: &[ContactConstraint], pv: &mut [Pv]) -> bool {
    contact_solve_positions_with(w, cc, pv, BAUMGARTE, -3.0 * LINEAR_SLOP)
}

/// The position solver with its Baumgarte factor and the separation it accepts
/// (`SolveTOIPositionConstraints` uses 0.75 and -1.5 slop; body B is the TOI body).
fn contact_solve_positions_with(
    w: &World,
    cc: &[ContactConstraint],
    pv: &mut [Pv],
    baumgarte: f32,
    accept: f32,
) -> bool {
    let mut min_separation = 0.0f32;
    for con in cc {
        let b = con.body;
        let shape = w.shapes[b];
        let (ma, ia) = (0.0f32, 0.0f32);
        let (mb, ibb) = (shape.inv_mass, shape.inv_inertia);
        let mut ca = v2(0.0, 0.0);
        let mut aa = 0.0f32;
        let mut cb = pv[b].c;
        let mut ab = pv[b].a;
        // The position constraint keeps the manifold's own point count (the block solver's
        // reduction to one point applies to velocities only).
        for j in 0..con.m.count {
            let qa = Rot::new(aa);
            let qb = Rot::new(ab);
            let xfa = Xf { q: qa, p: ca - qa.mul(V2::default()) };
            let xfb = Xf { q: qb, p: cb - qb.mul(shape.local_center) };
            let m = &con.m;
            let (normal, point, separation) = if !m.face_b {
                let normal = xfa.q.mul(m.local_normal);
                let plane_point = xfa.mul(m.local_point);
                let clip_point = xfb.mul(m.points[j]);
                (normal, clip_point, dot(clip_point - plane_point, normal) - POLYGON_RADIUS - POLYGON_RADIUS)
            } else {
                let normal = xfb.q.mul(m.local_normal);
                let plane_point = xfb.mul(m.local_point);
                let clip_point = xfa.mul(m.points[j]);
                (-normal, clip_point, dot(clip_point - plane_point, normal) - POLYGON_RADIUS - POLYGON_RADIUS)
            };
            let ra = point - ca;
            let rb = point - cb;
            min_separation = min_separation.min(separation);
            let c = clamp(baumgarte * (separation + LINEAR_SLOP), -MAX_LINEAR_CORRECTION, 0.0);
            let rna = cross(ra, normal);
            let rnb = cross(rb, normal);
            let k = ma + mb + ia * rna * rna + ibb * rnb * rnb;
            let impulse = if k > 0.0 { -c / k } else { 0.0 };
            let p = impulse * normal;
            ca = ca - ma * p;
            aa -= ia * cross(ra, p);
            cb = cb + mb * p;
            ab += ibb * cross(rb, p);
        }
        pv[b].c = cb;
        pv[b].a = ab;
    }
    min_separation >= accept
}

/// `b2RevoluteJoint::InitVelocityConstraints` (warm starting on).
fn joint_init(w: &World, d: &JointDef, j: &mut Joint, pv: &mut [Pv], dt_ratio: f32) -> JointSolver {
    let (sa, sb) = (w.shapes[d.body_a], w.shapes[d.body_b]);
    let aa = pv[d.body_a].a;
    let mut va = pv[d.body_a].v;
    let mut wa = pv[d.body_a].w;
    let ab = pv[d.body_b].a;
    let mut vb = pv[d.body_b].v;
    let mut wb = pv[d.body_b].w;
    let (qa, qb) = (Rot::new(aa), Rot::new(ab));
    let ra = qa.mul(d.local_anchor_a - sa.local_center);
    let rb = qb.mul(d.local_anchor_b - sb.local_center);
    let (ma, mb) = (sa.inv_mass, sb.inv_mass);
    let (ia, ib) = (sa.inv_inertia, sb.inv_inertia);
    let fixed_rotation = ia + ib == 0.0;
    let mut m = [0.0f32; 9];
    m[0] = ma + mb + ra.y * ra.y * ia + rb.y * rb.y * ib; // ex.x
    m[3] = -ra.y * ra.x * ia - rb.y * rb.x * ib; // ey.x
    m[6] = -ra.y * ia - rb.y * ib; // ez.x
    m[1] = m[3]; // ex.y
    m[4] = ma + mb + ra.x * ra.x * ia + rb.x * rb.x * ib; // ey.y
    m[7] = ra.x * ia + rb.x * ib; // ez.y
    m[2] = m[6]; // ex.z
    m[5] = m[7]; // ey.z
    m[8] = ia + ib; // ez.z
    let mut motor_mass = ia + ib;
    if motor_mass > 0.0 {
        motor_mass = 1.0 / motor_mass;
    }
    if !d.enable_motor || fixed_rotation {
        j.motor_impulse = 0.0;
    }
    if d.enable_limit && !fixed_rotation {
        let joint_angle = ab - aa - d.reference_angle;
        if (d.upper_angle - d.lower_angle).abs() < 2.0 * ANGULAR_SLOP {
            j.limit_state = LIMIT_EQUAL;
        } else if joint_angle <= d.lower_angle {
            if j.limit_state != LIMIT_LOWER {
                j.impulse[2] = 0.0;
            }
            j.limit_state = LIMIT_LOWER;
        } else if joint_angle >= d.upper_angle {
            if j.limit_state != LIMIT_UPPER {
                j.impulse[2] = 0.0;
            }
            j.limit_state = LIMIT_UPPER;
        } else {
            j.limit_state = LIMIT_INACTIVE;
            j.impulse[2] = 0.0;
        }
    } else {
        j.limit_state = LIMIT_INACTIVE;
    }
    j.impulse = [dt_ratio * j.impulse[0], dt_ratio * j.impulse[1], dt_ratio * j.impulse[2]];
    j.motor_impulse *= dt_ratio;
    let p = v2(j.impulse[0], j.impulse[1]);
    va = va - ma * p;
    wa -= ia * (cross(ra, p) + j.motor_impulse + j.impulse[2]);
    vb = vb + mb * p;
    wb += ib * (cross(rb, p) + j.motor_impulse + j.impulse[2]);
    pv[d.body_a].v = va;
    pv[d.body_a].w = wa;
    pv[d.body_b].v = vb;
    pv[d.body_b].w = wb;
    JointSolver { ra, rb, mass: m, motor_mass }
}

/// `b2Mat33::Solve33`.
fn solve33(m: &[f32; 9], b: [f32; 3]) -> [f32; 3] {
    let ex = [m[0], m[1], m[2]];
    let ey = [m[3], m[4], m[5]];
    let ez = [m[6], m[7], m[8]];
    let cross3 =
        |a: [f32; 3], b: [f32; 3]| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let dot3 = |a: [f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let mut det = dot3(ex, cross3(ey, ez));
    if det != 0.0 {
        det = 1.0 / det;
    }
    [det * dot3(b, cross3(ey, ez)), det * dot3(ex, cross3(b, ez)), det * dot3(ex, cross3(ey, b))]
}

/// `b2Mat33::Solve22` (the upper-left 2x2 block).
fn solve22(m: &[f32; 9], b: V2) -> V2 {
    let (a11, a12, a21, a22) = (m[0], m[3], m[1], m[4]);
    let mut det = a11 * a22 - a12 * a21;
    if det != 0.0 {
        det = 1.0 / det;
    }
    v2(det * (a22 * b.x - a12 * b.y), det * (a11 * b.y - a21 * b.x))
}

/// `b2RevoluteJoint::SolveVelocityConstraints`.
fn joint_solve_velocity(w: &World, d: &JointDef, j: &mut Joint, s: &JointSolver, pv: &mut [Pv]) {
    let mut va = pv[d.body_a].v;
    let mut wa = pv[d.body_a].w;
    let mut vb = pv[d.body_b].v;
    let mut wb = pv[d.body_b].w;
    let (ma, mb) = (w.shapes[d.body_a].inv_mass, w.shapes[d.body_b].inv_mass);
    let (ia, ib) = (w.shapes[d.body_a].inv_inertia, w.shapes[d.body_b].inv_inertia);
    let fixed_rotation = ia + ib == 0.0;
    if d.enable_motor && j.limit_state != LIMIT_EQUAL && !fixed_rotation {
        let cdot = wb - wa - j.motor_speed;
        let mut impulse = -s.motor_mass * cdot;
        let old_impulse = j.motor_impulse;
        let max_impulse = w.dt * d.max_motor_torque;
        j.motor_impulse = clamp(j.motor_impulse + impulse, -max_impulse, max_impulse);
        impulse = j.motor_impulse - old_impulse;
        wa -= ia * impulse;
        wb += ib * impulse;
    }
    let (ra, rb) = (s.ra, s.rb);
    if d.enable_limit && j.limit_state != LIMIT_INACTIVE && !fixed_rotation {
        let cdot1 = vb + cross_sv(wb, rb) - va - cross_sv(wa, ra);
        let cdot2 = wb - wa;
        let x = solve33(&s.mass, [cdot1.x, cdot1.y, cdot2]);
        let mut impulse = [-x[0], -x[1], -x[2]];
        let add = |j: &mut Joint, i: [f32; 3]| {
            j.impulse = [j.impulse[0] + i[0], j.impulse[1] + i[1], j.impulse[2] + i[2]];
        };
        if j.limit_state == LIMIT_EQUAL {
            add(j, impulse);
        } else {
            let new_impulse = j.impulse[2] + impulse[2];
            let reduce = if j.limit_state == LIMIT_LOWER { new_impulse < 0.0 } else { new_impulse > 0.0 };
            if reduce {
                let rhs = -cdot1 + j.impulse[2] * v2(s.mass[6], s.mass[7]);
                let reduced = solve22(&s.mass, rhs);
                impulse = [reduced.x, reduced.y, -j.impulse[2]];
                j.impulse[0] += reduced.x;
                j.impulse[1] += reduced.y;
                j.impulse[2] = 0.0;
            } else {
                add(j, impulse);
            }
        }
        let p = v2(impulse[0], impulse[1]);
        va = va - ma * p;
        wa -= ia * (cross(ra, p) + impulse[2]);
        vb = vb + mb * p;
        wb += ib * (cross(rb, p) + impulse[2]);
    } else {
        let cdot = vb + cross_sv(wb, rb) - va - cross_sv(wa, ra);
        let impulse = solve22(&s.mass, -cdot);
        j.impulse[0] += impulse.x;
        j.impulse[1] += impulse.y;
        va = va - ma * impulse;
        wa -= ia * cross(ra, impulse);
        vb = vb + mb * impulse;
        wb += ib * cross(rb, impulse);
    }
    pv[d.body_a].v = va;
    pv[d.body_a].w = wa;
    pv[d.body_b].v = vb;
    pv[d.body_b].w = wb;
}

/// `b2RevoluteJoint::SolvePositionConstraints`.
fn joint_solve_positions(w: &World, d: &JointDef, j: &Joint, pv: &mut [Pv]) -> bool {
    let (sa, sb) = (w.shapes[d.body_a], w.shapes[d.body_b]);
    let mut ca = pv[d.body_a].c;
    let mut aa = pv[d.body_a].a;
    let mut cb = pv[d.body_b].c;
    let mut ab = pv[d.body_b].a;
    let mut angular_error = 0.0f32;
    let (ia, ib) = (sa.inv_inertia, sb.inv_inertia);
    let fixed_rotation = ia + ib == 0.0;
    if d.enable_limit && j.limit_state != LIMIT_INACTIVE && !fixed_rotation {
        let angle = ab - aa - d.reference_angle;
        let mut limit_impulse = 0.0f32;
        let motor_mass = {
            let mm = ia + ib;
            if mm > 0.0 { 1.0 / mm } else { mm }
        };
        if j.limit_state == LIMIT_EQUAL {
            let c = clamp(angle - d.lower_angle, -MAX_ANGULAR_CORRECTION, MAX_ANGULAR_CORRECTION);
            limit_impulse = -motor_mass * c;
            angular_error = c.abs();
        } else if j.limit_state == LIMIT_LOWER {
            let mut c = angle - d.lower_angle;
            angular_error = -c;
            c = clamp(c + ANGULAR_SLOP, -MAX_ANGULAR_CORRECTION, 0.0);
            limit_impulse = -motor_mass * c;
        } else if j.limit_state == LIMIT_UPPER {
            let mut c = angle - d.upper_angle;
            angular_error = c;
            c = clamp(c - ANGULAR_SLOP, 0.0, MAX_ANGULAR_CORRECTION);
            limit_impulse = -motor_mass * c;
        }
        aa -= ia * limit_impulse;
        ab += ib * limit_impulse;
    }
    let qa = Rot::new(aa);
    let qb = Rot::new(ab);
    let ra = qa.mul(d.local_anchor_a - sa.local_center);
    let rb = qb.mul(d.local_anchor_b - sb.local_center);
    let c = cb + rb - ca - ra;
    let position_error = length(c);
    let (ma, mb) = (sa.inv_mass, sb.inv_mass);
    let kexx = ma + mb + ia * ra.y * ra.y + ib * rb.y * rb.y;
    let kexy = -ia * ra.x * ra.y - ib * rb.x * rb.y;
    let keyx = kexy;
    let keyy = ma + mb + ia * ra.x * ra.x + ib * rb.x * rb.x;
    // b2Mat22::Solve.
    let (a11, a12, a21, a22) = (kexx, keyx, kexy, keyy);
    let mut det = a11 * a22 - a12 * a21;
    if det != 0.0 {
        det = 1.0 / det;
    }
    let x = v2(det * (a22 * c.x - a12 * c.y), det * (a11 * c.y - a21 * c.x));
    let impulse = -x;
    ca = ca - ma * impulse;
    aa -= ia * cross(ra, impulse);
    cb = cb + mb * impulse;
    ab += ib * cross(rb, impulse);
    pv[d.body_a].c = ca;
    pv[d.body_a].a = aa;
    pv[d.body_b].c = cb;
    pv[d.body_b].a = ab;
    position_error <= LINEAR_SLOP && angular_error <= ANGULAR_SLOP
}

// --- Continuous collision: b2Distance, b2TimeOfImpact and b2World::SolveTOI ---------------

/// pybox2d builds Box2D with 16 vertices per polygon; `b2TimeOfImpact`'s push-back loop is
/// bounded by it.
const B2_MAX_POLYGON_VERTICES: usize = 16;
const MAX_SUB_STEPS: u32 = 8;
const TOI_BAUMGARTE: f32 = 0.75;

/// A shape as `b2DistanceProxy` sees it: its vertices and skin radius.
#[derive(Clone, Copy)]
struct Proxy<'a> {
    vertices: &'a [V2],
    radius: f32,
}

impl Proxy<'_> {
    fn support(&self, d: V2) -> usize {
        let mut best = 0;
        let mut best_value = dot(self.vertices[0], d);
        for (i, v) in self.vertices.iter().enumerate().skip(1) {
            let value = dot(*v, d);
            if value > best_value {
                best = i;
                best_value = value;
            }
        }
        best
    }
}

/// `b2Sweep`: the motion of a body's centre of mass over the step.
#[derive(Clone, Copy, Debug, Default)]
struct Sweep {
    local_center: V2,
    c0: V2,
    c: V2,
    a0: f32,
    a: f32,
    alpha0: f32,
}

impl Sweep {
    fn transform(&self, beta: f32) -> Xf {
        let p = (1.0 - beta) * self.c0 + beta * self.c;
        let angle = (1.0 - beta) * self.a0 + beta * self.a;
        let q = Rot::new(angle);
        Xf { p: p - q.mul(self.local_center), q }
    }
    fn advance(&mut self, alpha: f32) {
        let beta = (alpha - self.alpha0) / (1.0 - self.alpha0);
        self.c0 = (1.0 - beta) * self.c0 + beta * self.c;
        self.a0 = (1.0 - beta) * self.a0 + beta * self.a;
        self.alpha0 = alpha;
    }
    fn normalize(&mut self) {
        let two_pi = 2.0 * PI;
        let d = two_pi * (self.a0 / two_pi).floor();
        self.a0 -= d;
        self.a -= d;
    }
}

#[derive(Clone, Copy, Default)]
struct SimplexCache {
    metric: f32,
    count: usize,
    index_a: [usize; 3],
    index_b: [usize; 3],
}

#[derive(Clone, Copy, Default)]
struct SimplexVertex {
    wa: V2,
    wb: V2,
    w: V2,
    a: f32,
    index_a: usize,
    index_b: usize,
}

struct Simplex {
    v: [SimplexVertex; 3],
    count: usize,
}

impl Simplex {
    fn metric(&self) -> f32 {
        match self.count {
            2 => length(self.v[0].w - self.v[1].w),
            3 => cross(self.v[1].w - self.v[0].w, self.v[2].w - self.v[0].w),
            _ => 0.0,
        }
    }
    fn solve2(&mut self) {
        let (w1, w2) = (self.v[0].w, self.v[1].w);
        let e12 = w2 - w1;
        let d12_2 = -dot(w1, e12);
        if d12_2 <= 0.0 {
            self.v[0].a = 1.0;
            self.count = 1;
            return;
        }
        let d12_1 = dot(w2, e12);
        if d12_1 <= 0.0 {
            self.v[1].a = 1.0;
            self.count = 1;
            self.v[0] = self.v[1];
            return;
        }
        let inv_d12 = 1.0 / (d12_1 + d12_2);
        self.v[0].a = d12_1 * inv_d12;
        self.v[1].a = d12_2 * inv_d12;
        self.count = 2;
    }
    fn solve3(&mut self) {
        let (w1, w2, w3) = (self.v[0].w, self.v[1].w, self.v[2].w);
        let e12 = w2 - w1;
        let d12_1 = dot(w2, e12);
        let d12_2 = -dot(w1, e12);
        let e13 = w3 - w1;
        let d13_1 = dot(w3, e13);
        let d13_2 = -dot(w1, e13);
        let e23 = w3 - w2;
        let d23_1 = dot(w3, e23);
        let d23_2 = -dot(w2, e23);
        let n123 = cross(e12, e13);
        let d123_1 = n123 * cross(w2, w3);
        let d123_2 = n123 * cross(w3, w1);
        let d123_3 = n123 * cross(w1, w2);
        if d12_2 <= 0.0 && d13_2 <= 0.0 {
            self.v[0].a = 1.0;
            self.count = 1;
            return;
        }
        if d12_1 > 0.0 && d12_2 > 0.0 && d123_3 <= 0.0 {
            let inv = 1.0 / (d12_1 + d12_2);
            self.v[0].a = d12_1 * inv;
            self.v[1].a = d12_2 * inv;
            self.count = 2;
            return;
        }
        if d13_1 > 0.0 && d13_2 > 0.0 && d123_2 <= 0.0 {
            let inv = 1.0 / (d13_1 + d13_2);
            self.v[0].a = d13_1 * inv;
            self.v[2].a = d13_2 * inv;
            self.count = 2;
            self.v[1] = self.v[2];
            return;
        }
        if d12_1 <= 0.0 && d23_2 <= 0.0 {
            self.v[1].a = 1.0;
            self.count = 1;
            self.v[0] = self.v[1];
            return;
        }
        if d13_1 <= 0.0 && d23_1 <= 0.0 {
            self.v[2].a = 1.0;
            self.count = 1;
            self.v[0] = self.v[2];
            return;
        }
        if d23_1 > 0.0 && d23_2 > 0.0 && d123_1 <= 0.0 {
            let inv = 1.0 / (d23_1 + d23_2);
            self.v[1].a = d23_1 * inv;
            self.v[2].a = d23_2 * inv;
            self.count = 2;
            self.v[0] = self.v[2];
            return;
        }
        let inv = 1.0 / (d123_1 + d123_2 + d123_3);
        self.v[0].a = d123_1 * inv;
        self.v[1].a = d123_2 * inv;
        self.v[2].a = d123_3 * inv;
        self.count = 3;
    }
}

/// `b2Distance` without radii: the distance between the two cores.
fn distance(cache: &mut SimplexCache, pa: &Proxy, xfa: Xf, pb: &Proxy, xfb: Xf) -> f32 {
    let vertex = |ia: usize, ib: usize| {
        let wa = xfa.mul(pa.vertices[ia]);
        let wb = xfb.mul(pb.vertices[ib]);
        SimplexVertex { wa, wb, w: wb - wa, a: 0.0, index_a: ia, index_b: ib }
    };
    // ReadCache.
    let mut s = Simplex { v: [SimplexVertex::default(); 3], count: cache.count };
    for i in 0..s.count {
        s.v[i] = vertex(cache.index_a[i], cache.index_b[i]);
    }
    if s.count > 1 {
        let metric1 = cache.metric;
        let metric2 = s.metric();
        if metric2 < 0.5 * metric1 || 2.0 * metric1 < metric2 || metric2 < EPSILON {
            s.count = 0;
        }
    }
    if s.count == 0 {
        s.v[0] = vertex(0, 0);
        s.v[0].a = 1.0;
        s.count = 1;
    }
    let mut iter = 0;
    while iter < 20 {
        let save_count = s.count;
        let mut save_a = [0usize; 3];
        let mut save_b = [0usize; 3];
        for i in 0..save_count {
            save_a[i] = s.v[i].index_a;
            save_b[i] = s.v[i].index_b;
        }
        match s.count {
            2 => s.solve2(),
            3 => s.solve3(),
            _ => {}
        }
        if s.count == 3 {
            break;
        }
        // GetSearchDirection.
        let d = if s.count == 1 {
            -s.v[0].w
        } else {
            let e12 = s.v[1].w - s.v[0].w;
            let sgn = cross(e12, -s.v[0].w);
            if sgn > 0.0 { cross_sv(1.0, e12) } else { cross_vs(e12, 1.0) }
        };
        if dot(d, d) < EPSILON * EPSILON {
            break;
        }
        let ia = pa.support(xfa.q.mul_t(-d));
        let ib = pb.support(xfb.q.mul_t(d));
        s.v[s.count] = vertex(ia, ib);
        iter += 1;
        if (0..save_count).any(|i| ia == save_a[i] && ib == save_b[i]) {
            break;
        }
        s.count += 1;
    }
    // GetWitnessPoints.
    let (pa_w, pb_w) = match s.count {
        1 => (s.v[0].wa, s.v[0].wb),
        2 => (s.v[0].a * s.v[0].wa + s.v[1].a * s.v[1].wa, s.v[0].a * s.v[0].wb + s.v[1].a * s.v[1].wb),
        _ => {
            let p = s.v[0].a * s.v[0].wa + s.v[1].a * s.v[1].wa + s.v[2].a * s.v[2].wa;
            (p, p)
        }
    };
    // WriteCache.
    cache.metric = s.metric();
    cache.count = s.count;
    for i in 0..s.count {
        cache.index_a[i] = s.v[i].index_a;
        cache.index_b[i] = s.v[i].index_b;
    }
    length(pa_w - pb_w)
}

#[derive(Clone, Copy, PartialEq)]
enum SepKind {
    Points,
    FaceA,
    FaceB,
}

/// `b2SeparationFunction`.
struct Separation<'a> {
    pa: Proxy<'a>,
    pb: Proxy<'a>,
    sa: Sweep,
    sb: Sweep,
    kind: SepKind,
    local_point: V2,
    axis: V2,
}

impl<'a> Separation<'a> {
    fn new(cache: &SimplexCache, pa: Proxy<'a>, sa: Sweep, pb: Proxy<'a>, sb: Sweep, t1: f32) -> Self {
        let xfa = sa.transform(t1);
        let xfb = sb.transform(t1);
        let mut f =
            Separation { pa, pb, sa, sb, kind: SepKind::Points, local_point: V2::default(), axis: V2::default() };
        if cache.count == 1 {
            let point_a = xfa.mul(pa.vertices[cache.index_a[0]]);
            let point_b = xfb.mul(pb.vertices[cache.index_b[0]]);
            f.axis = normalize(point_b - point_a);
        } else if cache.index_a[0] == cache.index_a[1] {
            f.kind = SepKind::FaceB;
            let (b1, b2) = (pb.vertices[cache.index_b[0]], pb.vertices[cache.index_b[1]]);
            f.axis = normalize(cross_vs(b2 - b1, 1.0));
            let normal = xfb.q.mul(f.axis);
            f.local_point = 0.5 * (b1 + b2);
            let point_b = xfb.mul(f.local_point);
            let point_a = xfa.mul(pa.vertices[cache.index_a[0]]);
            if dot(point_a - point_b, normal) < 0.0 {
                f.axis = -f.axis;
            }
        } else {
            f.kind = SepKind::FaceA;
            let (a1, a2) = (pa.vertices[cache.index_a[0]], pa.vertices[cache.index_a[1]]);
            f.axis = normalize(cross_vs(a2 - a1, 1.0));
            let normal = xfa.q.mul(f.axis);
            f.local_point = 0.5 * (a1 + a2);
            let point_a = xfa.mul(f.local_point);
            let point_b = xfb.mul(pb.vertices[cache.index_b[0]]);
            if dot(point_b - point_a, normal) < 0.0 {
                f.axis = -f.axis;
            }
        }
        f
    }

    /// `FindMinSeparation`: (separation, index A, index B); an index of a face is unused.
    fn find_min(&self, t: f32) -> (f32, usize, usize) {
        let xfa = self.sa.transform(t);
        let xfb = self.sb.transform(t);
        match self.kind {
            SepKind::Points => {
                let ia = self.pa.support(xfa.q.mul_t(self.axis));
                let ib = self.pb.support(xfb.q.mul_t(-self.axis));
                let point_a = xfa.mul(self.pa.vertices[ia]);
                let point_b = xfb.mul(self.pb.vertices[ib]);
                (dot(point_b - point_a, self.axis), ia, ib)
            }
            SepKind::FaceA => {
                let normal = xfa.q.mul(self.axis);
                let point_a = xfa.mul(self.local_point);
                let ib = self.pb.support(xfb.q.mul_t(-normal));
                let point_b = xfb.mul(self.pb.vertices[ib]);
                (dot(point_b - point_a, normal), 0, ib)
            }
            SepKind::FaceB => {
                let normal = xfb.q.mul(self.axis);
                let point_b = xfb.mul(self.local_point);
                let ia = self.pa.support(xfa.q.mul_t(-normal));
                let point_a = xfa.mul(self.pa.vertices[ia]);
                (dot(point_a - point_b, normal), ia, 0)
            }
        }
    }

    fn evaluate(&self, ia: usize, ib: usize, t: f32) -> f32 {
        let xfa = self.sa.transform(t);
        let xfb = self.sb.transform(t);
        match self.kind {
            SepKind::Points => {
                let point_a = xfa.mul(self.pa.vertices[ia]);
                let point_b = xfb.mul(self.pb.vertices[ib]);
                dot(point_b - point_a, self.axis)
            }
            SepKind::FaceA => {
                let normal = xfa.q.mul(self.axis);
                let point_a = xfa.mul(self.local_point);
                let point_b = xfb.mul(self.pb.vertices[ib]);
                dot(point_b - point_a, normal)
            }
            SepKind::FaceB => {
                let normal = xfb.q.mul(self.axis);
                let point_b = xfb.mul(self.local_point);
                let point_a = xfa.mul(self.pa.vertices[ia]);
                dot(point_a - point_b, normal)
            }
        }
    }
}

/// `b2TimeOfImpact` with `tMax = 1`: `Some(t)` when the shapes come to touching distance
/// (`e_touching`), `None` for every other outcome.
fn time_of_impact(pa: Proxy, mut sa: Sweep, pb: Proxy, mut sb: Sweep) -> Option<f32> {
    let t_max = 1.0f32;
    sa.normalize();
    sb.normalize();
    let total_radius = pa.radius + pb.radius;
    let target = LINEAR_SLOP.max(total_radius - 3.0 * LINEAR_SLOP);
    let tolerance = 0.25 * LINEAR_SLOP;
    let mut t1 = 0.0f32;
    let mut cache = SimplexCache::default();
    let mut iter = 0;
    loop {
        let d = distance(&mut cache, &pa, sa.transform(t1), &pb, sb.transform(t1));
        if d <= 0.0 {
            return None; // e_overlapped
        }
        if d < target + tolerance {
            return Some(t1); // e_touching
        }
        let f = Separation::new(&cache, pa, sa, pb, sb, t1);
        let mut t2 = t_max;
        let mut push_back_iter = 0;
        loop {
            let (mut s2, ia, ib) = f.find_min(t2);
            if s2 > target + tolerance {
                return None; // e_separated
            }
            if s2 > target - tolerance {
                t1 = t2;
                break;
            }
            let mut s1 = f.evaluate(ia, ib, t1);
            if s1 < target - tolerance {
                return None; // e_failed
            }
            if s1 <= target + tolerance {
                return Some(t1);
            }
            let mut root_iter = 0;
            let (mut a1, mut a2) = (t1, t2);
            loop {
                let t = if root_iter & 1 != 0 { a1 + (target - s1) * (a2 - a1) / (s2 - s1) } else { 0.5 * (a1 + a2) };
                root_iter += 1;
                let s = f.evaluate(ia, ib, t);
                if (s - target).abs() < tolerance {
                    t2 = t;
                    break;
                }
                if s > target {
                    a1 = t;
                    s1 = s;
                } else {
                    a2 = t;
                    s2 = s;
                }
                if root_iter == 50 {
                    break;
                }
            }
            push_back_iter += 1;
            if push_back_iter == B2_MAX_POLYGON_VERTICES {
                break;
            }
        }
        iter += 1;
        if iter == 20 {
            return None; // e_failed
        }
    }
}

fn sweep_of(b: &Body, shape: &Polygon, alpha0: f32) -> Sweep {
    Sweep { local_center: shape.local_center, c0: v2(b.c0x, b.c0y), c: b.c(), a0: b.a0, a: b.a, alpha0 }
}

fn set_sweep(b: &mut Body, s: &Sweep) {
    (b.c0x, b.c0y, b.a0) = (s.c0.x, s.c0.y, s.a0);
    (b.cx, b.cy, b.a) = (s.c.x, s.c.y, s.a);
}

/// `b2World::SolveTOI`: find the earliest time of impact between a dynamic body and the
/// terrain over the step, move the body back to it, solve that contact (and the body's other
/// terrain contacts) over the rest of the step, and repeat until no impact is left.
fn solve_toi(
    w: &World,
    bodies: &mut [Body],
    contacts: &mut [Contact],
    next_stamp: &mut u32,
    events: &mut StepEvents,
) -> bool {
    let mut ok = true;
    // Sweep times, the static bodies' too: a static body's is shared by every contact of its
    // edges (Box2D's quirk kept).
    let mut alpha0 = [0.0f32; MAX_BODIES];
    let mut ground_alpha0 = [0.0f32; MAX_GROUNDS];
    let mut toi_count = [0u32; MAX_CONTACTS];
    let mut toi_valid = [false; MAX_CONTACTS];
    let mut toi = [1.0f32; MAX_CONTACTS];
    let mut enabled = [true; MAX_CONTACTS];
    let mut order = [0usize; MAX_CONTACTS];
    loop {
        let n = by_age(contacts, &mut order);
        let mut min_contact = None;
        let mut min_alpha = 1.0f32;
        for &i in &order[..n] {
            if !enabled[i] || toi_count[i] > MAX_SUB_STEPS {
                continue;
            }
            let alpha = if toi_valid[i] {
                toi[i]
            } else {
                let b = contacts[i].body as usize;
                if bodies[b].awake == 0 {
                    continue;
                }
                let shape = w.shapes[b];
                let g = w.material(contacts[i].edge).2 as usize;
                // Put the sweeps onto the same time interval.
                let mut a0 = ground_alpha0[g];
                if ground_alpha0[g] < alpha0[b] {
                    a0 = alpha0[b];
                    ground_alpha0[g] = a0;
                } else if alpha0[b] < ground_alpha0[g] {
                    a0 = ground_alpha0[g];
                    let mut s = sweep_of(&bodies[b], shape, alpha0[b]);
                    s.advance(a0);
                    set_sweep(&mut bodies[b], &s);
                    alpha0[b] = a0;
                }
                let (ev, count) = w.vertices(contacts[i].edge);
                let pa = Proxy { vertices: &ev[..count], radius: POLYGON_RADIUS };
                let pb = Proxy { vertices: &shape.vertices[..shape.count], radius: POLYGON_RADIUS };
                let sa = Sweep { alpha0: a0, ..Sweep::default() };
                let sb = sweep_of(&bodies[b], shape, alpha0[b]);
                let alpha = match time_of_impact(pa, sa, pb, sb) {
                    Some(beta) => (a0 + (1.0 - a0) * beta).min(1.0),
                    None => 1.0,
                };
                toi[i] = alpha;
                toi_valid[i] = true;
                alpha
            };
            if alpha < min_alpha {
                min_contact = Some(i);
                min_alpha = alpha;
            }
        }
        let Some(mi) = min_contact else { break };
        if 1.0 - 10.0 * EPSILON < min_alpha {
            break;
        }
        // Advance the bodies to the time of impact.
        let b = contacts[mi].body as usize;
        let shape = w.shapes[b];
        let g = w.material(contacts[mi].edge).2 as usize;
        let backup = (bodies[b], alpha0[b], ground_alpha0[g]);
        ground_alpha0[g] = min_alpha;
        let mut s = sweep_of(&bodies[b], shape, alpha0[b]);
        s.advance(min_alpha);
        s.c = s.c0;
        s.a = s.a0;
        set_sweep(&mut bodies[b], &s);
        alpha0[b] = min_alpha;
        bodies[b].synchronize_transform(shape.local_center);
        let mut manifolds = [Manifold::default(); MAX_CONTACTS];
        manifolds[mi] = update_contact(w, bodies, &mut contacts[mi], events);
        enabled[mi] = true;
        toi_valid[mi] = false;
        toi_count[mi] += 1;
        if contacts[mi].touching == 0 {
            enabled[mi] = false;
            (bodies[b], alpha0[b], ground_alpha0[g]) = backup;
            bodies[b].synchronize_transform(shape.local_center);
            continue;
        }
        bodies[b].set_awake();
        // The island: this contact, then the body's other touching terrain contacts. A static
        // body met first here is advanced to the time of impact (its sweep time only) and
        // kept there if its contact touches (Box2D's "other" body).
        let mut island = [0usize; MAX_CONTACTS];
        let mut ni = 0;
        island[ni] = mi;
        ni += 1;
        let mut in_island = [false; MAX_GROUNDS];
        in_island[g] = true;
        for &i in &order[..n] {
            if i == mi || contacts[i].body as usize != b {
                continue;
            }
            let gi = w.material(contacts[i].edge).2 as usize;
            let backup = ground_alpha0[gi];
            if !in_island[gi] {
                ground_alpha0[gi] = min_alpha;
            }
            manifolds[i] = update_contact(w, bodies, &mut contacts[i], events);
            enabled[i] = true;
            if contacts[i].touching == 0 {
                ground_alpha0[gi] = backup;
                continue;
            }
            in_island[gi] = true;
            island[ni] = i;
            ni += 1;
        }
        // b2Island::SolveTOI over the rest of the step, without warm starting.
        let h = (1.0 - min_alpha) * w.dt;
        let mut pv = [Pv::default(); MAX_BODIES];
        pv[b] = Pv { c: bodies[b].c(), a: bodies[b].a, v: bodies[b].v(), w: bodies[b].w };
        let mut cc = [ContactConstraint::default(); MAX_CONTACTS];
        for (k, &i) in island[..ni].iter().enumerate() {
            cc[k] = new_constraint(w, &contacts[i], i, manifolds[i], 0.0);
        }
        for _ in 0..20 {
            if contact_solve_positions_with(w, &cc[..ni], &mut pv, TOI_BAUMGARTE, -1.5 * LINEAR_SLOP) {
                break;
            }
        }
        (bodies[b].c0x, bodies[b].c0y, bodies[b].a0) = (pv[b].c.x, pv[b].c.y, pv[b].a);
        for con in cc[..ni].iter_mut() {
            init_velocity_constraint(w, con, &pv);
        }
        for _ in 0..w.velocity_iterations {
            for con in cc[..ni].iter_mut() {
                contact_solve_velocity(w, con, &mut pv);
            }
        }
        integrate(&mut pv[b], h);
        let p = &pv[b];
        let body = &mut bodies[b];
        (body.cx, body.cy, body.a, body.vx, body.vy, body.w) = (p.c.x, p.c.y, p.a, p.v.x, p.v.y, p.w);
        body.synchronize_transform(shape.local_center);
        synchronize_fixtures(shape, body);
        for i in 0..contacts.len() {
            if contacts[i].live == 1 && contacts[i].body as usize == b {
                toi_valid[i] = false;
            }
        }
        let before: [bool; MAX_CONTACTS] = std::array::from_fn(|i| i < contacts.len() && contacts[i].live == 1);
        ok &= find_new_contacts(w, bodies, contacts, next_stamp);
        for i in 0..contacts.len() {
            if contacts[i].live == 1 && !before[i] {
                (toi_count[i], toi_valid[i], toi[i], enabled[i]) = (0, false, 1.0, true);
            }
        }
    }
    ok
}
