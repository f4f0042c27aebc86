// The rigid-body layer, mirror of src/physics/mod.rs (Box2D 2.3's algorithms, in Box2D's
// float order): same structs, same functions, same loops. One world per invocation, held in
// private arrays while it steps: the env copies its state's bodies, joints and contacts in
// (`pw_bodies`, `pw_joints`, `pw_contacts`), sets the world's constants (`pw_shapes`,
// `pw_edges`, `pw_jdefs`, `pw_order`, `pw`), calls `world_step` and copies them back. The env
// declares the array sizes: NB bodies, NJ joints, NC contact slots, NE edges. The float
// constants come from `physics::wgsl_consts` (exact bits).

struct Rot {
    s: f32,
    c: f32,
}

struct Xf {
    p: vec2<f32>,
    q: Rot,
}

struct Polygon {
    count: u32,
    vertices: array<vec2<f32>, 8>,
    normals: array<vec2<f32>, 8>,
    centroid: vec2<f32>,
    friction: f32,
    restitution: f32,
    mass: f32,
    inv_mass: f32,
    inertia: f32,
    inv_inertia: f32,
    local_center: vec2<f32>,
}

struct Edge {
    v1: vec2<f32>,
    v2: vec2<f32>,
    friction: f32,
    restitution: f32,
}

struct Body {
    px: f32,
    py: f32,
    qs: f32,
    qc: f32,
    cx: f32,
    cy: f32,
    a: f32,
    c0x: f32,
    c0y: f32,
    a0: f32,
    vx: f32,
    vy: f32,
    w: f32,
    fx: f32,
    fy: f32,
    torque: f32,
    sleep_time: f32,
    awake: u32,
    fat: array<f32, 4>,
    moved: u32,
    _pad: u32,
}

struct JointDef {
    body_a: u32,
    body_b: u32,
    local_anchor_a: vec2<f32>,
    local_anchor_b: vec2<f32>,
    reference_angle: f32,
    enable_limit: bool,
    lower_angle: f32,
    upper_angle: f32,
    enable_motor: bool,
    max_motor_torque: f32,
}

struct Joint {
    impulse: array<f32, 3>,
    motor_impulse: f32,
    motor_speed: f32,
    limit_state: u32,
}

const LIMIT_INACTIVE: u32 = 0u;
const LIMIT_LOWER: u32 = 1u;
const LIMIT_UPPER: u32 = 2u;
const LIMIT_EQUAL: u32 = 3u;

struct Contact {
    live: u32,
    edge: u32,
    body: u32,
    stamp: u32,
    touching: u32,
    count: u32,
    id: array<u32, 2>,
    normal_impulse: array<f32, 2>,
    tangent_impulse: array<f32, 2>,
}

struct Manifold {
    count: u32,
    face_b: bool,
    local_normal: vec2<f32>,
    local_point: vec2<f32>,
    points: array<vec2<f32>, 2>,
    ids: array<u32, 2>,
}

struct StepEvents {
    begin: u32,
    touch: u32,
    touch_set: u32,
    overflow: bool,
}

struct WorldConst {
    gravity: vec2<f32>,
    dt: f32,
    velocity_iterations: u32,
    position_iterations: u32,
    continuous: bool,
}

struct ContactConstraint {
    slot: u32,
    body: u32,
    m: Manifold,
    friction: f32,
    restitution: f32,
    point_count: u32,
    normal: vec2<f32>,
    ra: array<vec2<f32>, 2>,
    rb: array<vec2<f32>, 2>,
    normal_impulse: array<f32, 2>,
    tangent_impulse: array<f32, 2>,
    normal_mass: array<f32, 2>,
    tangent_mass: array<f32, 2>,
    velocity_bias: array<f32, 2>,
    k: array<f32, 4>,
    k_inv: array<f32, 4>,
}

struct JointSolver {
    ra: vec2<f32>,
    rb: vec2<f32>,
    mass: array<f32, 9>,
    motor_mass: f32,
}

struct Pv {
    c: vec2<f32>,
    a: f32,
    v: vec2<f32>,
    w: f32,
}

// The world being stepped.
var<private> pw: WorldConst;
var<private> pw_shapes: array<Polygon, NB>;
var<private> pw_edges: array<Edge, NE>;
var<private> pw_jdefs: array<JointDef, NJ>;
// Box2D's body list order (newest first).
var<private> pw_order: array<u32, NB>;
var<private> pw_bodies: array<Body, NB>;
var<private> pw_joints: array<Joint, NJ>;
var<private> pw_contacts: array<Contact, NC>;
var<private> pw_next_stamp: u32;
var<private> pw_events: StepEvents;
// The solver's scratch: one step's manifolds, the contacts by age, the island, its
// constraints, positions and velocities.
var<private> pw_manifolds: array<Manifold, NC>;
var<private> pw_age: array<u32, NC>;
var<private> pw_ib: array<u32, NB>;
var<private> pw_ic: array<u32, NC>;
var<private> pw_ij: array<u32, NJ>;
var<private> pw_cc: array<ContactConstraint, NC>;
var<private> pw_js: array<JointSolver, NJ>;
var<private> pw_pv: array<Pv, NB>;

fn v2(x: f32, y: f32) -> vec2<f32> {
    return vec2<f32>(x, y);
}

fn dot2(a: vec2<f32>, b: vec2<f32>) -> f32 {
    return a.x * b.x + a.y * b.y;
}

fn cross2(a: vec2<f32>, b: vec2<f32>) -> f32 {
    return a.x * b.y - a.y * b.x;
}

fn cross_vs(v: vec2<f32>, s: f32) -> vec2<f32> {
    return v2(s * v.y, -s * v.x);
}

fn cross_sv(s: f32, v: vec2<f32>) -> vec2<f32> {
    return v2(-s * v.y, s * v.x);
}

fn vlength(v: vec2<f32>) -> f32 {
    return sqrt(v.x * v.x + v.y * v.y);
}

fn vnormalize(v: vec2<f32>) -> vec2<f32> {
    let l = vlength(v);
    if (l < EPSILON) {
        return v;
    }
    let inv = 1.0 / l;
    return v2(v.x * inv, v.y * inv);
}

fn clampf(a: f32, lo: f32, hi: f32) -> f32 {
    return max(lo, min(a, hi));
}

fn rot_new(angle: f32) -> Rot {
    return Rot(sin(angle), cos(angle));
}

fn rot_mul(q: Rot, v: vec2<f32>) -> vec2<f32> {
    return v2(q.c * v.x - q.s * v.y, q.s * v.x + q.c * v.y);
}

fn rot_mul_t(q: Rot, v: vec2<f32>) -> vec2<f32> {
    return v2(q.c * v.x + q.s * v.y, -q.s * v.x + q.c * v.y);
}

fn xf_mul(xf: Xf, v: vec2<f32>) -> vec2<f32> {
    let x = (xf.q.c * v.x - xf.q.s * v.y) + xf.p.x;
    let y = (xf.q.s * v.x + xf.q.c * v.y) + xf.p.y;
    return v2(x, y);
}

fn xf_mul_t(xf: Xf, v: vec2<f32>) -> vec2<f32> {
    let px = v.x - xf.p.x;
    let py = v.y - xf.p.y;
    return v2(xf.q.c * px + xf.q.s * py, -xf.q.s * px + xf.q.c * py);
}

fn xf_mul_t_xf(a: Xf, b: Xf) -> Xf {
    let q = Rot(a.q.c * b.q.s - a.q.s * b.q.c, a.q.c * b.q.c + a.q.s * b.q.s);
    return Xf(rot_mul_t(a.q, b.p - a.p), q);
}

const XF_IDENTITY = Xf(vec2<f32>(0.0, 0.0), Rot(0.0, 1.0));

// b2PolygonShape::ComputeAABB of body b's shape: (lower, upper).
fn poly_aabb(b: u32, xf: Xf) -> vec4<f32> {
    var lower = xf_mul(xf, pw_shapes[b].vertices[0]);
    var upper = lower;
    for (var i = 1u; i < pw_shapes[b].count; i = i + 1u) {
        let w = xf_mul(xf, pw_shapes[b].vertices[i]);
        lower = min(lower, w);
        upper = max(upper, w);
    }
    let r = v2(POLYGON_RADIUS, POLYGON_RADIUS);
    return vec4<f32>(lower - r, upper + r);
}

fn edge_fat(e: Edge) -> array<f32, 4> {
    let r = POLYGON_RADIUS;
    let lo = min(e.v1, e.v2);
    let hi = max(e.v1, e.v2);
    let l = v2(lo.x - r, lo.y - r);
    let h = v2(hi.x + r, hi.y + r);
    return array<f32, 4>(l.x - AABB_EXTENSION, l.y - AABB_EXTENSION, h.x + AABB_EXTENSION, h.y + AABB_EXTENSION);
}

// b2World::CreateBody then CreateFixture, with body b's shape.
fn body_new(position: vec2<f32>, angle: f32, b: u32) -> Body {
    let q = rot_new(angle);
    let xf = Xf(position, q);
    let c = xf_mul(xf, pw_shapes[b].local_center);
    let ab = poly_aabb(b, xf);
    var body: Body;
    body.px = position.x;
    body.py = position.y;
    body.qs = q.s;
    body.qc = q.c;
    body.cx = c.x;
    body.cy = c.y;
    body.a = angle;
    body.c0x = c.x;
    body.c0y = c.y;
    body.a0 = angle;
    body.awake = 1u;
    body.fat = array<f32, 4>(ab.x - AABB_EXTENSION, ab.y - AABB_EXTENSION, ab.z + AABB_EXTENSION, ab.w + AABB_EXTENSION);
    body.moved = 1u;
    return body;
}

fn body_xf(b: u32) -> Xf {
    let body = pw_bodies[b];
    return Xf(v2(body.px, body.py), Rot(body.qs, body.qc));
}

fn body_c(b: u32) -> vec2<f32> {
    return v2(pw_bodies[b].cx, pw_bodies[b].cy);
}

fn body_v(b: u32) -> vec2<f32> {
    return v2(pw_bodies[b].vx, pw_bodies[b].vy);
}

fn body_set_awake(b: u32) {
    if (pw_bodies[b].awake == 0u) {
        pw_bodies[b].awake = 1u;
        pw_bodies[b].sleep_time = 0.0;
    }
}

fn body_apply_force_to_center(b: u32, f: vec2<f32>) {
    body_set_awake(b);
    pw_bodies[b].fx = pw_bodies[b].fx + f.x;
    pw_bodies[b].fy = pw_bodies[b].fy + f.y;
}

fn body_apply_torque(b: u32, t: f32) {
    body_set_awake(b);
    pw_bodies[b].torque = pw_bodies[b].torque + t;
}

fn body_apply_linear_impulse(b: u32, imp: vec2<f32>, point: vec2<f32>) {
    body_set_awake(b);
    let inv_mass = pw_shapes[b].inv_mass;
    pw_bodies[b].vx = pw_bodies[b].vx + inv_mass * imp.x;
    pw_bodies[b].vy = pw_bodies[b].vy + inv_mass * imp.y;
    pw_bodies[b].w = pw_bodies[b].w + pw_shapes[b].inv_inertia * cross2(point - body_c(b), imp);
}

fn body_sleep(b: u32) {
    pw_bodies[b].awake = 0u;
    pw_bodies[b].sleep_time = 0.0;
    pw_bodies[b].vx = 0.0;
    pw_bodies[b].vy = 0.0;
    pw_bodies[b].w = 0.0;
    pw_bodies[b].fx = 0.0;
    pw_bodies[b].fy = 0.0;
    pw_bodies[b].torque = 0.0;
}

fn synchronize_transform(b: u32) {
    let q = rot_new(pw_bodies[b].a);
    let p = body_c(b) - rot_mul(q, pw_shapes[b].local_center);
    pw_bodies[b].px = p.x;
    pw_bodies[b].py = p.y;
    pw_bodies[b].qs = q.s;
    pw_bodies[b].qc = q.c;
}

fn event(body: u32, began: bool) {
    let bit = 1u << body;
    if (began) {
        pw_events.begin = pw_events.begin | bit;
        pw_events.touch = pw_events.touch | bit;
    } else {
        pw_events.touch = pw_events.touch & ~bit;
    }
    pw_events.touch_set = pw_events.touch_set | bit;
}

fn overlap(a: array<f32, 4>, b: array<f32, 4>) -> bool {
    let d1 = v2(b[0] - a[2], b[1] - a[3]);
    let d2 = v2(a[0] - b[2], a[1] - b[3]);
    return !(d1.x > 0.0 || d1.y > 0.0 || d2.x > 0.0 || d2.y > 0.0);
}

fn empty_contact() -> Contact {
    return Contact(0u, 0u, 0u, 0u, 0u, 0u, array<u32, 2>(0u, 0u), array<f32, 2>(0.0, 0.0), array<f32, 2>(0.0, 0.0));
}

// b2ContactManager::FindNewContacts (see the Rust side for the order).
fn find_new_contacts() -> bool {
    var ok = true;
    for (var e = 0u; e < NE; e = e + 1u) {
        let fe = edge_fat(pw_edges[e]);
        for (var b = 0u; b < NB; b = b + 1u) {
            if (pw_bodies[b].moved == 0u || !overlap(fe, pw_bodies[b].fat)) {
                continue;
            }
            var exists = false;
            for (var c = 0u; c < NC; c = c + 1u) {
                if (pw_contacts[c].live == 1u && pw_contacts[c].edge == e && pw_contacts[c].body == b) {
                    exists = true;
                    break;
                }
            }
            if (exists) {
                continue;
            }
            var slot = NC;
            for (var c = 0u; c < NC; c = c + 1u) {
                if (pw_contacts[c].live == 0u) {
                    slot = c;
                    break;
                }
            }
            if (slot < NC) {
                var nc = empty_contact();
                nc.live = 1u;
                nc.edge = e;
                nc.body = b;
                nc.stamp = pw_next_stamp;
                pw_contacts[slot] = nc;
                pw_next_stamp = pw_next_stamp + 1u;
            } else {
                ok = false;
            }
        }
    }
    for (var b = 0u; b < NB; b = b + 1u) {
        pw_bodies[b].moved = 0u;
    }
    return ok;
}

// The live contacts' slots into pw_age, newest first; returns how many.
fn by_age() -> u32 {
    var n = 0u;
    for (var i = 0u; i < NC; i = i + 1u) {
        if (pw_contacts[i].live == 1u) {
            pw_age[n] = i;
            n = n + 1u;
        }
    }
    for (var i = 1u; i < n; i = i + 1u) {
        var j = i;
        while (j > 0u && pw_contacts[pw_age[j - 1u]].stamp < pw_contacts[pw_age[j]].stamp) {
            let t = pw_age[j - 1u];
            pw_age[j - 1u] = pw_age[j];
            pw_age[j] = t;
            j = j - 1u;
        }
    }
    return n;
}

const VERTEX: u32 = 0u;
const FACE: u32 = 1u;

fn feature(index_a: u32, index_b: u32, type_a: u32, type_b: u32) -> u32 {
    return index_a | (index_b << 8u) | (type_a << 16u) | (type_b << 24u);
}

fn swap_feature(k: u32) -> u32 {
    return feature((k >> 8u) & 0xffu, k & 0xffu, k >> 24u, (k >> 16u) & 0xffu);
}

struct Clip {
    ok: bool,
    v: array<vec2<f32>, 2>,
    id: array<u32, 2>,
}

// b2ClipSegmentToLine; `ok` when two points remain.
fn clip_segment_to_line(vin: Clip, normal: vec2<f32>, offset: f32, vertex_index_a: u32) -> Clip {
    var out: Clip;
    var n = 0u;
    let d0 = dot2(normal, vin.v[0]) - offset;
    let d1 = dot2(normal, vin.v[1]) - offset;
    if (d0 <= 0.0) {
        out.v[n] = vin.v[0];
        out.id[n] = vin.id[0];
        n = n + 1u;
    }
    if (d1 <= 0.0) {
        out.v[n] = vin.v[1];
        out.id[n] = vin.id[1];
        n = n + 1u;
    }
    if (d0 * d1 < 0.0) {
        let interp = d0 / (d0 - d1);
        let v = vin.v[0] + interp * (vin.v[1] - vin.v[0]);
        let index_b = (vin.id[0] >> 8u) & 0xffu;
        out.v[n] = v;
        out.id[n] = feature(vertex_index_a, index_b, VERTEX, FACE);
        n = n + 1u;
    }
    out.ok = n == 2u;
    return out;
}

fn empty_manifold() -> Manifold {
    var m: Manifold;
    m.count = 0u;
    m.face_b = false;
    m.local_normal = v2(0.0, 0.0);
    m.local_point = v2(0.0, 0.0);
    m.points = array<vec2<f32>, 2>(v2(0.0, 0.0), v2(0.0, 0.0));
    m.ids = array<u32, 2>(0u, 0u);
    return m;
}

// b2CollideEdgeAndPolygon for an edge without neighbours, against body b's shape.
fn collide_edge_polygon(edge: Edge, b: u32, xf_b: Xf) -> Manifold {
    var m = empty_manifold();
    let xf = xf_mul_t_xf(XF_IDENTITY, xf_b);
    let centroid_b = xf_mul(xf, pw_shapes[b].centroid);
    let v1 = edge.v1;
    let v2_ = edge.v2;
    let e1 = vnormalize(v2_ - v1);
    let normal1 = v2(e1.y, -e1.x);
    let offset1 = dot2(normal1, centroid_b - v1);
    let front = offset1 >= 0.0;
    var normal = -normal1;
    var lower_limit = normal1;
    var upper_limit = normal1;
    if (front) {
        normal = normal1;
        lower_limit = -normal1;
        upper_limit = -normal1;
    }
    let n = pw_shapes[b].count;
    var pv: array<vec2<f32>, 8>;
    var pn: array<vec2<f32>, 8>;
    for (var i = 0u; i < n; i = i + 1u) {
        pv[i] = xf_mul(xf, pw_shapes[b].vertices[i]);
        pn[i] = rot_mul(xf.q, pw_shapes[b].normals[i]);
    }
    let radius = 2.0 * POLYGON_RADIUS;
    var edge_sep = F32_MAX;
    for (var i = 0u; i < n; i = i + 1u) {
        let s = dot2(normal, pv[i] - v1);
        if (s < edge_sep) {
            edge_sep = s;
        }
    }
    if (edge_sep > radius) {
        return m;
    }
    var poly_known = false;
    var poly_index = 0u;
    var poly_sep = -F32_MAX;
    let perp = v2(-normal.y, normal.x);
    for (var i = 0u; i < n; i = i + 1u) {
        let nn = -pn[i];
        let s1 = dot2(nn, pv[i] - v1);
        let s2 = dot2(nn, pv[i] - v2_);
        let s = min(s1, s2);
        if (s > radius) {
            poly_known = true;
            poly_index = i;
            poly_sep = s;
            break;
        }
        if (dot2(nn, perp) >= 0.0) {
            if (dot2(nn - upper_limit, normal) < -ANGULAR_SLOP) {
                continue;
            }
        } else if (dot2(nn - lower_limit, normal) < -ANGULAR_SLOP) {
            continue;
        }
        if (s > poly_sep) {
            poly_known = true;
            poly_index = i;
            poly_sep = s;
        }
    }
    if (poly_known && poly_sep > radius) {
        return m;
    }
    let use_edge = !(poly_known && poly_sep > 0.98 * edge_sep + 0.001);
    var ie: Clip;
    var rf_i1: u32;
    var rf_i2: u32;
    var rf_v1: vec2<f32>;
    var rf_v2: vec2<f32>;
    var rf_normal: vec2<f32>;
    if (use_edge) {
        m.face_b = false;
        var best = 0u;
        var best_value = dot2(normal, pn[0]);
        for (var i = 1u; i < n; i = i + 1u) {
            let value = dot2(normal, pn[i]);
            if (value < best_value) {
                best_value = value;
                best = i;
            }
        }
        let i1 = best;
        let i2 = select(0u, i1 + 1u, i1 + 1u < n);
        ie.v[0] = pv[i1];
        ie.id[0] = feature(0u, i1, FACE, VERTEX);
        ie.v[1] = pv[i2];
        ie.id[1] = feature(0u, i2, FACE, VERTEX);
        if (front) {
            rf_i1 = 0u;
            rf_i2 = 1u;
            rf_v1 = v1;
            rf_v2 = v2_;
            rf_normal = normal1;
        } else {
            rf_i1 = 1u;
            rf_i2 = 0u;
            rf_v1 = v2_;
            rf_v2 = v1;
            rf_normal = -normal1;
        }
    } else {
        m.face_b = true;
        ie.v[0] = v1;
        ie.id[0] = feature(0u, poly_index, VERTEX, FACE);
        ie.v[1] = v2_;
        ie.id[1] = feature(0u, poly_index, VERTEX, FACE);
        let i1 = poly_index;
        let i2 = select(0u, i1 + 1u, i1 + 1u < n);
        rf_i1 = i1;
        rf_i2 = i2;
        rf_v1 = pv[i1];
        rf_v2 = pv[i2];
        rf_normal = pn[i1];
    }
    let side_normal1 = v2(rf_normal.y, -rf_normal.x);
    let side_normal2 = -side_normal1;
    let side_offset1 = dot2(side_normal1, rf_v1);
    let side_offset2 = dot2(side_normal2, rf_v2);
    let clip1 = clip_segment_to_line(ie, side_normal1, side_offset1, rf_i1);
    if (!clip1.ok) {
        return m;
    }
    let clip2 = clip_segment_to_line(clip1, side_normal2, side_offset2, rf_i2);
    if (!clip2.ok) {
        return m;
    }
    if (use_edge) {
        m.local_normal = rf_normal;
        m.local_point = rf_v1;
    } else {
        m.local_normal = pw_shapes[b].normals[rf_i1];
        m.local_point = pw_shapes[b].vertices[rf_i1];
    }
    var count = 0u;
    for (var k = 0u; k < 2u; k = k + 1u) {
        let v = clip2.v[k];
        let id = clip2.id[k];
        let separation = dot2(rf_normal, v - rf_v1);
        if (separation <= radius) {
            if (use_edge) {
                m.points[count] = xf_mul_t(xf, v);
                m.ids[count] = id;
            } else {
                m.points[count] = v;
                m.ids[count] = swap_feature(id);
            }
            count = count + 1u;
        }
    }
    m.count = count;
    return m;
}

// b2Contact::Update for slot ci: the new manifold, impulses carried over by feature id, the
// touching flag and the begin / end event.
fn update_contact(ci: u32) -> Manifold {
    let b = pw_contacts[ci].body;
    let m = collide_edge_polygon(pw_edges[pw_contacts[ci].edge], b, body_xf(b));
    let was_touching = pw_contacts[ci].touching == 1u;
    let touching = m.count > 0u;
    var ni = array<f32, 2>(0.0, 0.0);
    var ti = array<f32, 2>(0.0, 0.0);
    for (var j = 0u; j < m.count; j = j + 1u) {
        for (var k = 0u; k < pw_contacts[ci].count; k = k + 1u) {
            if (pw_contacts[ci].id[k] == m.ids[j]) {
                ni[j] = pw_contacts[ci].normal_impulse[k];
                ti[j] = pw_contacts[ci].tangent_impulse[k];
                break;
            }
        }
    }
    pw_contacts[ci].count = m.count;
    pw_contacts[ci].id = m.ids;
    pw_contacts[ci].normal_impulse = ni;
    pw_contacts[ci].tangent_impulse = ti;
    if (touching != was_touching) {
        body_set_awake(b);
    }
    pw_contacts[ci].touching = u32(touching);
    if (touching != was_touching) {
        event(b, touching);
    }
    return m;
}

// b2World::Step for the world in the private arrays; the events are in pw_events.
fn world_step(dt_ratio: f32) {
    pw_events = StepEvents(0u, 0u, 0u, false);
    for (var i = 0u; i < NC; i = i + 1u) {
        pw_manifolds[i] = empty_manifold();
    }
    let n = by_age();
    for (var k = 0u; k < n; k = k + 1u) {
        let i = pw_age[k];
        let b = pw_contacts[i].body;
        if (pw_bodies[b].awake == 0u) {
            continue;
        }
        if (!overlap(edge_fat(pw_edges[pw_contacts[i].edge]), pw_bodies[b].fat)) {
            if (pw_contacts[i].touching == 1u) {
                event(b, false);
            }
            pw_contacts[i] = empty_contact();
            continue;
        }
        pw_manifolds[i] = update_contact(i);
    }
    solve(dt_ratio);
    let found = find_new_contacts();
    pw_events.overflow = !found;
    if (pw.continuous) {
        let toi_ok = solve_toi();
        pw_events.overflow = pw_events.overflow || !toi_ok;
    }
    for (var b = 0u; b < NB; b = b + 1u) {
        pw_bodies[b].fx = 0.0;
        pw_bodies[b].fy = 0.0;
        pw_bodies[b].torque = 0.0;
    }
}

// b2World::Solve: the islands by Box2D's depth-first search, then the proxies.
fn solve(dt_ratio: f32) {
    var in_island: array<bool, NB>;
    var joint_done: array<bool, NJ>;
    var contact_done: array<bool, NC>;
    let n_live = by_age();
    for (var k = 0u; k < NB; k = k + 1u) {
        let seed = pw_order[k];
        if (in_island[seed] || pw_bodies[seed].awake == 0u) {
            continue;
        }
        var nib = 0u;
        var nic = 0u;
        var nij = 0u;
        var stack: array<u32, NB>;
        var ns = 0u;
        stack[ns] = seed;
        ns = ns + 1u;
        in_island[seed] = true;
        while (ns > 0u) {
            ns = ns - 1u;
            let b = stack[ns];
            pw_ib[nib] = b;
            nib = nib + 1u;
            body_set_awake(b);
            for (var q = 0u; q < n_live; q = q + 1u) {
                let i = pw_age[q];
                if (pw_contacts[i].body != b || contact_done[i] || pw_contacts[i].touching == 0u) {
                    continue;
                }
                pw_ic[nic] = i;
                nic = nic + 1u;
                contact_done[i] = true;
            }
            for (var jj = NJ; jj > 0u; jj = jj - 1u) {
                let j = jj - 1u;
                let jd = pw_jdefs[j];
                if (joint_done[j] || (jd.body_a != b && jd.body_b != b)) {
                    continue;
                }
                pw_ij[nij] = j;
                nij = nij + 1u;
                joint_done[j] = true;
                let other = select(jd.body_a, jd.body_b, jd.body_a == b);
                if (in_island[other]) {
                    continue;
                }
                stack[ns] = other;
                ns = ns + 1u;
                in_island[other] = true;
            }
        }
        solve_island(nib, nic, nij, dt_ratio);
    }
    for (var b = 0u; b < NB; b = b + 1u) {
        if (!in_island[b]) {
            continue;
        }
        synchronize_fixtures(b);
    }
}

// b2Body::SynchronizeFixtures.
fn synchronize_fixtures(b: u32) {
    let q1 = rot_new(pw_bodies[b].a0);
    let p1 = v2(pw_bodies[b].c0x, pw_bodies[b].c0y) - rot_mul(q1, pw_shapes[b].local_center);
    let ab1 = poly_aabb(b, Xf(p1, q1));
    let xf2 = body_xf(b);
    let ab2 = poly_aabb(b, xf2);
    let lo = min(ab1.xy, ab2.xy);
    let hi = max(ab1.zw, ab2.zw);
    let f = pw_bodies[b].fat;
    if (f[0] <= lo.x && f[1] <= lo.y && hi.x <= f[2] && hi.y <= f[3]) {
        return;
    }
    let d = AABB_MULTIPLIER * (xf2.p - p1);
    var fat = array<f32, 4>(lo.x - AABB_EXTENSION, lo.y - AABB_EXTENSION, hi.x + AABB_EXTENSION, hi.y + AABB_EXTENSION);
    if (d.x < 0.0) {
        fat[0] = fat[0] + d.x;
    } else {
        fat[2] = fat[2] + d.x;
    }
    if (d.y < 0.0) {
        fat[1] = fat[1] + d.y;
    } else {
        fat[3] = fat[3] + d.y;
    }
    pw_bodies[b].fat = fat;
    pw_bodies[b].moved = 1u;
}

// b2Island::Solve over pw_ib[..nib], pw_ic[..nic], pw_ij[..nij].
fn solve_island(nib: u32, nic: u32, nij: u32, dt_ratio: f32) {
    let h = pw.dt;
    for (var k = 0u; k < nib; k = k + 1u) {
        let b = pw_ib[k];
        pw_bodies[b].c0x = pw_bodies[b].cx;
        pw_bodies[b].c0y = pw_bodies[b].cy;
        pw_bodies[b].a0 = pw_bodies[b].a;
        var v = body_v(b);
        var wv = pw_bodies[b].w;
        v = v + h * (v2(1.0 * pw.gravity.x, 1.0 * pw.gravity.y) + pw_shapes[b].inv_mass * v2(pw_bodies[b].fx, pw_bodies[b].fy));
        wv = wv + h * pw_shapes[b].inv_inertia * pw_bodies[b].torque;
        pw_pv[b] = Pv(body_c(b), pw_bodies[b].a, v, wv);
    }
    for (var k = 0u; k < nic; k = k + 1u) {
        let i = pw_ic[k];
        pw_cc[k] = new_constraint(i, pw_manifolds[i], dt_ratio);
        init_velocity_constraint(k);
    }
    // WarmStart.
    for (var k = 0u; k < nic; k = k + 1u) {
        let con = pw_cc[k];
        let b = con.body;
        let mb = pw_shapes[b].inv_mass;
        let ibb = pw_shapes[b].inv_inertia;
        var vb = pw_pv[b].v;
        var wb = pw_pv[b].w;
        let normal = con.normal;
        let tangent = cross_vs(normal, 1.0);
        for (var j = 0u; j < con.point_count; j = j + 1u) {
            let p = con.normal_impulse[j] * normal + con.tangent_impulse[j] * tangent;
            wb = wb + ibb * cross2(con.rb[j], p);
            vb = vb + mb * p;
        }
        pw_pv[b].v = vb;
        pw_pv[b].w = wb;
    }
    for (var k = 0u; k < nij; k = k + 1u) {
        let j = pw_ij[k];
        pw_js[j] = joint_init(j, dt_ratio);
    }
    for (var it = 0u; it < pw.velocity_iterations; it = it + 1u) {
        for (var k = 0u; k < nij; k = k + 1u) {
            joint_solve_velocity(pw_ij[k]);
        }
        for (var k = 0u; k < nic; k = k + 1u) {
            contact_solve_velocity(k);
        }
    }
    // StoreImpulses.
    for (var k = 0u; k < nic; k = k + 1u) {
        let slot = pw_cc[k].slot;
        for (var j = 0u; j < pw_cc[k].point_count; j = j + 1u) {
            pw_contacts[slot].normal_impulse[j] = pw_cc[k].normal_impulse[j];
            pw_contacts[slot].tangent_impulse[j] = pw_cc[k].tangent_impulse[j];
        }
    }
    for (var k = 0u; k < nib; k = k + 1u) {
        integrate(pw_ib[k], h);
    }
    var position_solved = false;
    for (var it = 0u; it < pw.position_iterations; it = it + 1u) {
        let contacts_okay = contact_solve_positions_with(nic, BAUMGARTE, -3.0 * LINEAR_SLOP);
        var joints_okay = true;
        for (var k = 0u; k < nij; k = k + 1u) {
            let ok = joint_solve_positions(pw_ij[k]);
            joints_okay = joints_okay && ok;
        }
        if (contacts_okay && joints_okay) {
            position_solved = true;
            break;
        }
    }
    for (var k = 0u; k < nib; k = k + 1u) {
        let b = pw_ib[k];
        let p = pw_pv[b];
        pw_bodies[b].cx = p.c.x;
        pw_bodies[b].cy = p.c.y;
        pw_bodies[b].a = p.a;
        pw_bodies[b].vx = p.v.x;
        pw_bodies[b].vy = p.v.y;
        pw_bodies[b].w = p.w;
        synchronize_transform(b);
    }
    // Sleep.
    var min_sleep_time = F32_MAX;
    let lin_tol_sqr = LINEAR_SLEEP_TOLERANCE * LINEAR_SLEEP_TOLERANCE;
    let ang_tol_sqr = ANGULAR_SLEEP_TOLERANCE * ANGULAR_SLEEP_TOLERANCE;
    for (var k = 0u; k < nib; k = k + 1u) {
        let b = pw_ib[k];
        let v = body_v(b);
        if (pw_bodies[b].w * pw_bodies[b].w > ang_tol_sqr || dot2(v, v) > lin_tol_sqr) {
            pw_bodies[b].sleep_time = 0.0;
            min_sleep_time = 0.0;
        } else {
            pw_bodies[b].sleep_time = pw_bodies[b].sleep_time + h;
            min_sleep_time = min(min_sleep_time, pw_bodies[b].sleep_time);
        }
    }
    if (min_sleep_time >= TIME_TO_SLEEP && position_solved) {
        for (var k = 0u; k < nib; k = k + 1u) {
            body_sleep(pw_ib[k]);
        }
    }
}

fn new_constraint(i: u32, m: Manifold, dt_ratio: f32) -> ContactConstraint {
    let b = pw_contacts[i].body;
    let edge = pw_edges[pw_contacts[i].edge];
    var con: ContactConstraint;
    con.slot = i;
    con.body = b;
    con.m = m;
    con.friction = sqrt(edge.friction * pw_shapes[b].friction);
    con.restitution = max(edge.restitution, pw_shapes[b].restitution);
    con.point_count = m.count;
    con.normal = v2(0.0, 0.0);
    for (var j = 0u; j < 2u; j = j + 1u) {
        con.ra[j] = v2(0.0, 0.0);
        con.rb[j] = v2(0.0, 0.0);
        con.normal_impulse[j] = 0.0;
        con.tangent_impulse[j] = 0.0;
        con.normal_mass[j] = 0.0;
        con.tangent_mass[j] = 0.0;
        con.velocity_bias[j] = 0.0;
    }
    con.k = array<f32, 4>(0.0, 0.0, 0.0, 0.0);
    con.k_inv = array<f32, 4>(0.0, 0.0, 0.0, 0.0);
    for (var j = 0u; j < m.count; j = j + 1u) {
        con.normal_impulse[j] = dt_ratio * pw_contacts[i].normal_impulse[j];
        con.tangent_impulse[j] = dt_ratio * pw_contacts[i].tangent_impulse[j];
    }
    return con;
}

struct WorldManifold {
    normal: vec2<f32>,
    points: array<vec2<f32>, 2>,
}

fn world_manifold(m: Manifold, xfa: Xf, ra: f32, xfb: Xf, rb: f32) -> WorldManifold {
    var out: WorldManifold;
    out.points = array<vec2<f32>, 2>(v2(0.0, 0.0), v2(0.0, 0.0));
    if (!m.face_b) {
        let normal = rot_mul(xfa.q, m.local_normal);
        let plane_point = xf_mul(xfa, m.local_point);
        for (var i = 0u; i < m.count; i = i + 1u) {
            let clip_point = xf_mul(xfb, m.points[i]);
            let ca = clip_point + (ra - dot2(clip_point - plane_point, normal)) * normal;
            let cb = clip_point - rb * normal;
            out.points[i] = 0.5 * (ca + cb);
        }
        out.normal = normal;
    } else {
        let normal = rot_mul(xfb.q, m.local_normal);
        let plane_point = xf_mul(xfb, m.local_point);
        for (var i = 0u; i < m.count; i = i + 1u) {
            let clip_point = xf_mul(xfa, m.points[i]);
            let cb = clip_point + (rb - dot2(clip_point - plane_point, normal)) * normal;
            let ca = clip_point - ra * normal;
            out.points[i] = 0.5 * (ca + cb);
        }
        out.normal = -normal;
    }
    return out;
}

// b2ContactSolver::InitializeVelocityConstraints for pw_cc[k] (body A static).
fn init_velocity_constraint(k: u32) {
    var con = pw_cc[k];
    let b = con.body;
    let m = con.m;
    let ma = 0.0;
    let ia = 0.0;
    let mb = pw_shapes[b].inv_mass;
    let ibb = pw_shapes[b].inv_inertia;
    let ca = v2(0.0, 0.0);
    let p = pw_pv[b];
    let qb = rot_new(p.a);
    let xfb = Xf(p.c - rot_mul(qb, pw_shapes[b].local_center), qb);
    let wm = world_manifold(m, XF_IDENTITY, POLYGON_RADIUS, xfb, POLYGON_RADIUS);
    let normal = wm.normal;
    con.normal = normal;
    let va = v2(0.0, 0.0);
    let wa = 0.0;
    for (var j = 0u; j < con.point_count; j = j + 1u) {
        con.ra[j] = wm.points[j] - ca;
        con.rb[j] = wm.points[j] - p.c;
        let rna = cross2(con.ra[j], normal);
        let rnb = cross2(con.rb[j], normal);
        let kn = ma + mb + ia * rna * rna + ibb * rnb * rnb;
        con.normal_mass[j] = select(0.0, 1.0 / kn, kn > 0.0);
        let tangent = cross_vs(normal, 1.0);
        let rta = cross2(con.ra[j], tangent);
        let rtb = cross2(con.rb[j], tangent);
        let kt = ma + mb + ia * rta * rta + ibb * rtb * rtb;
        con.tangent_mass[j] = select(0.0, 1.0 / kt, kt > 0.0);
        let vrel = dot2(normal, p.v + cross_sv(p.w, con.rb[j]) - va - cross_sv(wa, con.ra[j]));
        con.velocity_bias[j] = select(0.0, -con.restitution * vrel, vrel < -VELOCITY_THRESHOLD);
    }
    if (con.point_count == 2u) {
        let rn1a = cross2(con.ra[0], normal);
        let rn1b = cross2(con.rb[0], normal);
        let rn2a = cross2(con.ra[1], normal);
        let rn2b = cross2(con.rb[1], normal);
        let k11 = ma + mb + ia * rn1a * rn1a + ibb * rn1b * rn1b;
        let k22 = ma + mb + ia * rn2a * rn2a + ibb * rn2b * rn2b;
        let k12 = ma + mb + ia * rn1a * rn2a + ibb * rn1b * rn2b;
        if (k11 * k11 < 1000.0 * (k11 * k22 - k12 * k12)) {
            con.k = array<f32, 4>(k11, k12, k12, k22);
            let a = k11;
            let bb = k12;
            let c_ = k12;
            let d = k22;
            var det = a * d - bb * c_;
            if (det != 0.0) {
                det = 1.0 / det;
            }
            con.k_inv = array<f32, 4>(det * d, -det * c_, -det * bb, det * a);
        } else {
            con.point_count = 1u;
        }
    }
    pw_cc[k] = con;
}

// Integrate body b's position over h with Box2D's caps on translation and rotation.
fn integrate(b: u32, h: f32) {
    var p = pw_pv[b];
    let translation = h * p.v;
    if (dot2(translation, translation) > MAX_TRANSLATION * MAX_TRANSLATION) {
        let ratio = MAX_TRANSLATION / vlength(translation);
        p.v = ratio * p.v;
    }
    let rotation = h * p.w;
    if (rotation * rotation > MAX_ROTATION * MAX_ROTATION) {
        let ratio = MAX_ROTATION / abs(rotation);
        p.w = p.w * ratio;
    }
    p.c = p.c + h * p.v;
    p.a = p.a + h * p.w;
    pw_pv[b] = p;
}

// The block solver's update with the new impulses x (old ones a).
fn block_apply(con: ptr<function, ContactConstraint>, x: vec2<f32>, a: vec2<f32>, va: ptr<function, vec2<f32>>, wa: ptr<function, f32>, vb: ptr<function, vec2<f32>>, wb: ptr<function, f32>, mb: f32, ibb: f32) {
    let ma = 0.0;
    let ia = 0.0;
    let d = x - a;
    let p1 = d.x * (*con).normal;
    let p2 = d.y * (*con).normal;
    *va = *va - ma * (p1 + p2);
    *wa = *wa - ia * (cross2((*con).ra[0], p1) + cross2((*con).ra[1], p2));
    *vb = *vb + mb * (p1 + p2);
    *wb = *wb + ibb * (cross2((*con).rb[0], p1) + cross2((*con).rb[1], p2));
    (*con).normal_impulse = array<f32, 2>(x.x, x.y);
}

// b2ContactSolver::SolveVelocityConstraints for pw_cc[k] (body A static).
fn contact_solve_velocity(k: u32) {
    var con = pw_cc[k];
    let b = con.body;
    let ma = 0.0;
    let ia = 0.0;
    let mb = pw_shapes[b].inv_mass;
    let ibb = pw_shapes[b].inv_inertia;
    var va = v2(0.0, 0.0);
    var wa = 0.0;
    var vb = pw_pv[b].v;
    var wb = pw_pv[b].w;
    let normal = con.normal;
    let tangent = cross_vs(normal, 1.0);
    let friction = con.friction;
    for (var j = 0u; j < con.point_count; j = j + 1u) {
        let dv = vb + cross_sv(wb, con.rb[j]) - va - cross_sv(wa, con.ra[j]);
        let vt = dot2(dv, tangent) - 0.0;
        var lambda = con.tangent_mass[j] * (-vt);
        let max_friction = friction * con.normal_impulse[j];
        let new_impulse = clampf(con.tangent_impulse[j] + lambda, -max_friction, max_friction);
        lambda = new_impulse - con.tangent_impulse[j];
        con.tangent_impulse[j] = new_impulse;
        let p = lambda * tangent;
        va = va - ma * p;
        wa = wa - ia * cross2(con.ra[j], p);
        vb = vb + mb * p;
        wb = wb + ibb * cross2(con.rb[j], p);
    }
    if (con.point_count == 1u) {
        let dv = vb + cross_sv(wb, con.rb[0]) - va - cross_sv(wa, con.ra[0]);
        let vn = dot2(dv, normal);
        var lambda = -con.normal_mass[0] * (vn - con.velocity_bias[0]);
        let new_impulse = max(con.normal_impulse[0] + lambda, 0.0);
        lambda = new_impulse - con.normal_impulse[0];
        con.normal_impulse[0] = new_impulse;
        let p = lambda * normal;
        va = va - ma * p;
        wa = wa - ia * cross2(con.ra[0], p);
        vb = vb + mb * p;
        wb = wb + ibb * cross2(con.rb[0], p);
    } else {
        let a = v2(con.normal_impulse[0], con.normal_impulse[1]);
        let dv1 = vb + cross_sv(wb, con.rb[0]) - va - cross_sv(wa, con.ra[0]);
        let dv2 = vb + cross_sv(wb, con.rb[1]) - va - cross_sv(wa, con.ra[1]);
        let vn1 = dot2(dv1, normal);
        let vn2 = dot2(dv2, normal);
        var bv = v2(vn1 - con.velocity_bias[0], vn2 - con.velocity_bias[1]);
        let kk = con.k;
        bv = bv - v2(kk[0] * a.x + kk[2] * a.y, kk[1] * a.x + kk[3] * a.y);
        let ki = con.k_inv;
        loop {
            // Case 1: both points active.
            var x = -v2(ki[0] * bv.x + ki[2] * bv.y, ki[1] * bv.x + ki[3] * bv.y);
            if (x.x >= 0.0 && x.y >= 0.0) {
                block_apply(&con, x, a, &va, &wa, &vb, &wb, mb, ibb);
                break;
            }
            // Case 2: the first point only.
            x = v2(-con.normal_mass[0] * bv.x, 0.0);
            let vn2b = kk[1] * x.x + bv.y;
            if (x.x >= 0.0 && vn2b >= 0.0) {
                block_apply(&con, x, a, &va, &wa, &vb, &wb, mb, ibb);
                break;
            }
            // Case 3: the second point only.
            x = v2(0.0, -con.normal_mass[1] * bv.y);
            let vn1b = kk[2] * x.y + bv.x;
            if (x.y >= 0.0 && vn1b >= 0.0) {
                block_apply(&con, x, a, &va, &wa, &vb, &wb, mb, ibb);
                break;
            }
            // Case 4: neither.
            x = v2(0.0, 0.0);
            if (bv.x >= 0.0 && bv.y >= 0.0) {
                block_apply(&con, x, a, &va, &wa, &vb, &wb, mb, ibb);
            }
            break;
        }
    }
    pw_pv[b].v = vb;
    pw_pv[b].w = wb;
    pw_cc[k] = con;
}

// The position solver over pw_cc[..n] with its Baumgarte factor and accepted separation.
fn contact_solve_positions_with(n: u32, baumgarte: f32, accept: f32) -> bool {
    var min_separation = 0.0;
    for (var k = 0u; k < n; k = k + 1u) {
        let b = pw_cc[k].body;
        let m = pw_cc[k].m;
        let ma = 0.0;
        let ia = 0.0;
        let mb = pw_shapes[b].inv_mass;
        let ibb = pw_shapes[b].inv_inertia;
        var ca = v2(0.0, 0.0);
        var aa = 0.0;
        var cb = pw_pv[b].c;
        var ab = pw_pv[b].a;
        for (var j = 0u; j < m.count; j = j + 1u) {
            let qa = rot_new(aa);
            let qb = rot_new(ab);
            let xfa = Xf(ca - rot_mul(qa, v2(0.0, 0.0)), qa);
            let xfb = Xf(cb - rot_mul(qb, pw_shapes[b].local_center), qb);
            var normal: vec2<f32>;
            var point: vec2<f32>;
            var separation: f32;
            if (!m.face_b) {
                normal = rot_mul(xfa.q, m.local_normal);
                let plane_point = xf_mul(xfa, m.local_point);
                let clip_point = xf_mul(xfb, m.points[j]);
                point = clip_point;
                separation = dot2(clip_point - plane_point, normal) - POLYGON_RADIUS - POLYGON_RADIUS;
            } else {
                let nb = rot_mul(xfb.q, m.local_normal);
                let plane_point = xf_mul(xfb, m.local_point);
                let clip_point = xf_mul(xfa, m.points[j]);
                normal = -nb;
                point = clip_point;
                separation = dot2(clip_point - plane_point, nb) - POLYGON_RADIUS - POLYGON_RADIUS;
            }
            let ra = point - ca;
            let rb = point - cb;
            min_separation = min(min_separation, separation);
            let c = clampf(baumgarte * (separation + LINEAR_SLOP), -MAX_LINEAR_CORRECTION, 0.0);
            let rna = cross2(ra, normal);
            let rnb = cross2(rb, normal);
            let kk = ma + mb + ia * rna * rna + ibb * rnb * rnb;
            let impulse = select(0.0, -c / kk, kk > 0.0);
            let p = impulse * normal;
            ca = ca - ma * p;
            aa = aa - ia * cross2(ra, p);
            cb = cb + mb * p;
            ab = ab + ibb * cross2(rb, p);
        }
        pw_pv[b].c = cb;
        pw_pv[b].a = ab;
    }
    return min_separation >= accept;
}

// b2RevoluteJoint::InitVelocityConstraints (warm starting on).
fn joint_init(j: u32, dt_ratio: f32) -> JointSolver {
    let d = pw_jdefs[j];
    let aa = pw_pv[d.body_a].a;
    var va = pw_pv[d.body_a].v;
    var wa = pw_pv[d.body_a].w;
    let ab = pw_pv[d.body_b].a;
    var vb = pw_pv[d.body_b].v;
    var wb = pw_pv[d.body_b].w;
    let qa = rot_new(aa);
    let qb = rot_new(ab);
    let ra = rot_mul(qa, d.local_anchor_a - pw_shapes[d.body_a].local_center);
    let rb = rot_mul(qb, d.local_anchor_b - pw_shapes[d.body_b].local_center);
    let ma = pw_shapes[d.body_a].inv_mass;
    let mb = pw_shapes[d.body_b].inv_mass;
    let ia = pw_shapes[d.body_a].inv_inertia;
    let ib = pw_shapes[d.body_b].inv_inertia;
    let fixed_rotation = ia + ib == 0.0;
    var m: array<f32, 9>;
    m[0] = ma + mb + ra.y * ra.y * ia + rb.y * rb.y * ib;
    m[3] = -ra.y * ra.x * ia - rb.y * rb.x * ib;
    m[6] = -ra.y * ia - rb.y * ib;
    m[1] = m[3];
    m[4] = ma + mb + ra.x * ra.x * ia + rb.x * rb.x * ib;
    m[7] = ra.x * ia + rb.x * ib;
    m[2] = m[6];
    m[5] = m[7];
    m[8] = ia + ib;
    var motor_mass = ia + ib;
    if (motor_mass > 0.0) {
        motor_mass = 1.0 / motor_mass;
    }
    var jt = pw_joints[j];
    if (!d.enable_motor || fixed_rotation) {
        jt.motor_impulse = 0.0;
    }
    if (d.enable_limit && !fixed_rotation) {
        let joint_angle = ab - aa - d.reference_angle;
        if (abs(d.upper_angle - d.lower_angle) < 2.0 * ANGULAR_SLOP) {
            jt.limit_state = LIMIT_EQUAL;
        } else if (joint_angle <= d.lower_angle) {
            if (jt.limit_state != LIMIT_LOWER) {
                jt.impulse[2] = 0.0;
            }
            jt.limit_state = LIMIT_LOWER;
        } else if (joint_angle >= d.upper_angle) {
            if (jt.limit_state != LIMIT_UPPER) {
                jt.impulse[2] = 0.0;
            }
            jt.limit_state = LIMIT_UPPER;
        } else {
            jt.limit_state = LIMIT_INACTIVE;
            jt.impulse[2] = 0.0;
        }
    } else {
        jt.limit_state = LIMIT_INACTIVE;
    }
    jt.impulse = array<f32, 3>(dt_ratio * jt.impulse[0], dt_ratio * jt.impulse[1], dt_ratio * jt.impulse[2]);
    jt.motor_impulse = jt.motor_impulse * dt_ratio;
    let p = v2(jt.impulse[0], jt.impulse[1]);
    va = va - ma * p;
    wa = wa - ia * (cross2(ra, p) + jt.motor_impulse + jt.impulse[2]);
    vb = vb + mb * p;
    wb = wb + ib * (cross2(rb, p) + jt.motor_impulse + jt.impulse[2]);
    pw_joints[j] = jt;
    pw_pv[d.body_a].v = va;
    pw_pv[d.body_a].w = wa;
    pw_pv[d.body_b].v = vb;
    pw_pv[d.body_b].w = wb;
    return JointSolver(ra, rb, m, motor_mass);
}

fn cross3(a: vec3<f32>, b: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}

fn dot3(a: vec3<f32>, b: vec3<f32>) -> f32 {
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

// b2Mat33::Solve33.
fn solve33(m: array<f32, 9>, b: vec3<f32>) -> vec3<f32> {
    let ex = vec3<f32>(m[0], m[1], m[2]);
    let ey = vec3<f32>(m[3], m[4], m[5]);
    let ez = vec3<f32>(m[6], m[7], m[8]);
    var det = dot3(ex, cross3(ey, ez));
    if (det != 0.0) {
        det = 1.0 / det;
    }
    return vec3<f32>(det * dot3(b, cross3(ey, ez)), det * dot3(ex, cross3(b, ez)), det * dot3(ex, cross3(ey, b)));
}

// b2Mat33::Solve22.
fn solve22(m: array<f32, 9>, b: vec2<f32>) -> vec2<f32> {
    let a11 = m[0];
    let a12 = m[3];
    let a21 = m[1];
    let a22 = m[4];
    var det = a11 * a22 - a12 * a21;
    if (det != 0.0) {
        det = 1.0 / det;
    }
    return v2(det * (a22 * b.x - a12 * b.y), det * (a11 * b.y - a21 * b.x));
}

// b2RevoluteJoint::SolveVelocityConstraints.
fn joint_solve_velocity(j: u32) {
    let d = pw_jdefs[j];
    let s = pw_js[j];
    var jt = pw_joints[j];
    var va = pw_pv[d.body_a].v;
    var wa = pw_pv[d.body_a].w;
    var vb = pw_pv[d.body_b].v;
    var wb = pw_pv[d.body_b].w;
    let ma = pw_shapes[d.body_a].inv_mass;
    let mb = pw_shapes[d.body_b].inv_mass;
    let ia = pw_shapes[d.body_a].inv_inertia;
    let ib = pw_shapes[d.body_b].inv_inertia;
    let fixed_rotation = ia + ib == 0.0;
    if (d.enable_motor && jt.limit_state != LIMIT_EQUAL && !fixed_rotation) {
        let cdot = wb - wa - jt.motor_speed;
        var impulse = -s.motor_mass * cdot;
        let old_impulse = jt.motor_impulse;
        let max_impulse = pw.dt * d.max_motor_torque;
        jt.motor_impulse = clampf(jt.motor_impulse + impulse, -max_impulse, max_impulse);
        impulse = jt.motor_impulse - old_impulse;
        wa = wa - ia * impulse;
        wb = wb + ib * impulse;
    }
    let ra = s.ra;
    let rb = s.rb;
    if (d.enable_limit && jt.limit_state != LIMIT_INACTIVE && !fixed_rotation) {
        let cdot1 = vb + cross_sv(wb, rb) - va - cross_sv(wa, ra);
        let cdot2 = wb - wa;
        let x = solve33(s.mass, vec3<f32>(cdot1.x, cdot1.y, cdot2));
        var impulse = vec3<f32>(-x.x, -x.y, -x.z);
        if (jt.limit_state == LIMIT_EQUAL) {
            jt.impulse = array<f32, 3>(jt.impulse[0] + impulse.x, jt.impulse[1] + impulse.y, jt.impulse[2] + impulse.z);
        } else {
            let new_impulse = jt.impulse[2] + impulse.z;
            let reduce = select(new_impulse > 0.0, new_impulse < 0.0, jt.limit_state == LIMIT_LOWER);
            if (reduce) {
                let rhs = -cdot1 + jt.impulse[2] * v2(s.mass[6], s.mass[7]);
                let reduced = solve22(s.mass, rhs);
                impulse = vec3<f32>(reduced.x, reduced.y, -jt.impulse[2]);
                jt.impulse[0] = jt.impulse[0] + reduced.x;
                jt.impulse[1] = jt.impulse[1] + reduced.y;
                jt.impulse[2] = 0.0;
            } else {
                jt.impulse = array<f32, 3>(jt.impulse[0] + impulse.x, jt.impulse[1] + impulse.y, jt.impulse[2] + impulse.z);
            }
        }
        let p = v2(impulse.x, impulse.y);
        va = va - ma * p;
        wa = wa - ia * (cross2(ra, p) + impulse.z);
        vb = vb + mb * p;
        wb = wb + ib * (cross2(rb, p) + impulse.z);
    } else {
        let cdot = vb + cross_sv(wb, rb) - va - cross_sv(wa, ra);
        let impulse = solve22(s.mass, -cdot);
        jt.impulse[0] = jt.impulse[0] + impulse.x;
        jt.impulse[1] = jt.impulse[1] + impulse.y;
        va = va - ma * impulse;
        wa = wa - ia * cross2(ra, impulse);
        vb = vb + mb * impulse;
        wb = wb + ib * cross2(rb, impulse);
    }
    pw_joints[j] = jt;
    pw_pv[d.body_a].v = va;
    pw_pv[d.body_a].w = wa;
    pw_pv[d.body_b].v = vb;
    pw_pv[d.body_b].w = wb;
}

// b2RevoluteJoint::SolvePositionConstraints.
fn joint_solve_positions(j: u32) -> bool {
    let d = pw_jdefs[j];
    let jt = pw_joints[j];
    var ca = pw_pv[d.body_a].c;
    var aa = pw_pv[d.body_a].a;
    var cb = pw_pv[d.body_b].c;
    var ab = pw_pv[d.body_b].a;
    var angular_error = 0.0;
    let ia = pw_shapes[d.body_a].inv_inertia;
    let ib = pw_shapes[d.body_b].inv_inertia;
    let fixed_rotation = ia + ib == 0.0;
    if (d.enable_limit && jt.limit_state != LIMIT_INACTIVE && !fixed_rotation) {
        let angle = ab - aa - d.reference_angle;
        var limit_impulse = 0.0;
        let mm = ia + ib;
        let motor_mass = select(mm, 1.0 / mm, mm > 0.0);
        if (jt.limit_state == LIMIT_EQUAL) {
            let c = clampf(angle - d.lower_angle, -MAX_ANGULAR_CORRECTION, MAX_ANGULAR_CORRECTION);
            limit_impulse = -motor_mass * c;
            angular_error = abs(c);
        } else if (jt.limit_state == LIMIT_LOWER) {
            var c = angle - d.lower_angle;
            angular_error = -c;
            c = clampf(c + ANGULAR_SLOP, -MAX_ANGULAR_CORRECTION, 0.0);
            limit_impulse = -motor_mass * c;
        } else if (jt.limit_state == LIMIT_UPPER) {
            var c = angle - d.upper_angle;
            angular_error = c;
            c = clampf(c - ANGULAR_SLOP, 0.0, MAX_ANGULAR_CORRECTION);
            limit_impulse = -motor_mass * c;
        }
        aa = aa - ia * limit_impulse;
        ab = ab + ib * limit_impulse;
    }
    let qa = rot_new(aa);
    let qb = rot_new(ab);
    let ra = rot_mul(qa, d.local_anchor_a - pw_shapes[d.body_a].local_center);
    let rb = rot_mul(qb, d.local_anchor_b - pw_shapes[d.body_b].local_center);
    let c = cb + rb - ca - ra;
    let position_error = vlength(c);
    let ma = pw_shapes[d.body_a].inv_mass;
    let mb = pw_shapes[d.body_b].inv_mass;
    let kexx = ma + mb + ia * ra.y * ra.y + ib * rb.y * rb.y;
    let kexy = -ia * ra.x * ra.y - ib * rb.x * rb.y;
    let keyx = kexy;
    let keyy = ma + mb + ia * ra.x * ra.x + ib * rb.x * rb.x;
    let a11 = kexx;
    let a12 = keyx;
    let a21 = kexy;
    let a22 = keyy;
    var det = a11 * a22 - a12 * a21;
    if (det != 0.0) {
        det = 1.0 / det;
    }
    let x = v2(det * (a22 * c.x - a12 * c.y), det * (a11 * c.y - a21 * c.x));
    let impulse = -x;
    ca = ca - ma * impulse;
    aa = aa - ia * cross2(ra, impulse);
    cb = cb + mb * impulse;
    ab = ab + ib * cross2(rb, impulse);
    pw_pv[d.body_a].c = ca;
    pw_pv[d.body_a].a = aa;
    pw_pv[d.body_b].c = cb;
    pw_pv[d.body_b].a = ab;
    return position_error <= LINEAR_SLOP && angular_error <= ANGULAR_SLOP;
}

// --- Continuous collision: b2Distance, b2TimeOfImpact and b2World::SolveTOI ---------------

struct Proxy {
    vertices: array<vec2<f32>, 8>,
    count: u32,
    radius: f32,
}

fn proxy_support(p: Proxy, d: vec2<f32>) -> u32 {
    var best = 0u;
    var best_value = dot2(p.vertices[0], d);
    for (var i = 1u; i < p.count; i = i + 1u) {
        let value = dot2(p.vertices[i], d);
        if (value > best_value) {
            best = i;
            best_value = value;
        }
    }
    return best;
}

struct Sweep {
    local_center: vec2<f32>,
    c0: vec2<f32>,
    c: vec2<f32>,
    a0: f32,
    a: f32,
    alpha0: f32,
}

fn sweep_transform(s: Sweep, beta: f32) -> Xf {
    let p = (1.0 - beta) * s.c0 + beta * s.c;
    let angle = (1.0 - beta) * s.a0 + beta * s.a;
    let q = rot_new(angle);
    return Xf(p - rot_mul(q, s.local_center), q);
}

fn sweep_advance(s: ptr<function, Sweep>, alpha: f32) {
    let beta = (alpha - (*s).alpha0) / (1.0 - (*s).alpha0);
    (*s).c0 = (1.0 - beta) * (*s).c0 + beta * (*s).c;
    (*s).a0 = (1.0 - beta) * (*s).a0 + beta * (*s).a;
    (*s).alpha0 = alpha;
}

fn sweep_normalize(s: ptr<function, Sweep>) {
    let two_pi = 2.0 * B2_PI;
    let d = two_pi * floor((*s).a0 / two_pi);
    (*s).a0 = (*s).a0 - d;
    (*s).a = (*s).a - d;
}

struct SimplexCache {
    metric: f32,
    count: u32,
    index_a: array<u32, 3>,
    index_b: array<u32, 3>,
}

struct SimplexVertex {
    wa: vec2<f32>,
    wb: vec2<f32>,
    w: vec2<f32>,
    a: f32,
    index_a: u32,
    index_b: u32,
}

struct Simplex {
    v: array<SimplexVertex, 3>,
    count: u32,
}

fn simplex_metric(s: ptr<function, Simplex>) -> f32 {
    if ((*s).count == 2u) {
        return vlength((*s).v[0].w - (*s).v[1].w);
    }
    if ((*s).count == 3u) {
        return cross2((*s).v[1].w - (*s).v[0].w, (*s).v[2].w - (*s).v[0].w);
    }
    return 0.0;
}

fn simplex_solve2(s: ptr<function, Simplex>) {
    let w1 = (*s).v[0].w;
    let w2 = (*s).v[1].w;
    let e12 = w2 - w1;
    let d12_2 = -dot2(w1, e12);
    if (d12_2 <= 0.0) {
        (*s).v[0].a = 1.0;
        (*s).count = 1u;
        return;
    }
    let d12_1 = dot2(w2, e12);
    if (d12_1 <= 0.0) {
        (*s).v[1].a = 1.0;
        (*s).count = 1u;
        (*s).v[0] = (*s).v[1];
        return;
    }
    let inv_d12 = 1.0 / (d12_1 + d12_2);
    (*s).v[0].a = d12_1 * inv_d12;
    (*s).v[1].a = d12_2 * inv_d12;
    (*s).count = 2u;
}

fn simplex_solve3(s: ptr<function, Simplex>) {
    let w1 = (*s).v[0].w;
    let w2 = (*s).v[1].w;
    let w3 = (*s).v[2].w;
    let e12 = w2 - w1;
    let d12_1 = dot2(w2, e12);
    let d12_2 = -dot2(w1, e12);
    let e13 = w3 - w1;
    let d13_1 = dot2(w3, e13);
    let d13_2 = -dot2(w1, e13);
    let e23 = w3 - w2;
    let d23_1 = dot2(w3, e23);
    let d23_2 = -dot2(w2, e23);
    let n123 = cross2(e12, e13);
    let d123_1 = n123 * cross2(w2, w3);
    let d123_2 = n123 * cross2(w3, w1);
    let d123_3 = n123 * cross2(w1, w2);
    if (d12_2 <= 0.0 && d13_2 <= 0.0) {
        (*s).v[0].a = 1.0;
        (*s).count = 1u;
        return;
    }
    if (d12_1 > 0.0 && d12_2 > 0.0 && d123_3 <= 0.0) {
        let inv = 1.0 / (d12_1 + d12_2);
        (*s).v[0].a = d12_1 * inv;
        (*s).v[1].a = d12_2 * inv;
        (*s).count = 2u;
        return;
    }
    if (d13_1 > 0.0 && d13_2 > 0.0 && d123_2 <= 0.0) {
        let inv = 1.0 / (d13_1 + d13_2);
        (*s).v[0].a = d13_1 * inv;
        (*s).v[2].a = d13_2 * inv;
        (*s).count = 2u;
        (*s).v[1] = (*s).v[2];
        return;
    }
    if (d12_1 <= 0.0 && d23_2 <= 0.0) {
        (*s).v[1].a = 1.0;
        (*s).count = 1u;
        (*s).v[0] = (*s).v[1];
        return;
    }
    if (d13_1 <= 0.0 && d23_1 <= 0.0) {
        (*s).v[2].a = 1.0;
        (*s).count = 1u;
        (*s).v[0] = (*s).v[2];
        return;
    }
    if (d23_1 > 0.0 && d23_2 > 0.0 && d123_1 <= 0.0) {
        let inv = 1.0 / (d23_1 + d23_2);
        (*s).v[1].a = d23_1 * inv;
        (*s).v[2].a = d23_2 * inv;
        (*s).count = 2u;
        (*s).v[0] = (*s).v[2];
        return;
    }
    let inv = 1.0 / (d123_1 + d123_2 + d123_3);
    (*s).v[0].a = d123_1 * inv;
    (*s).v[1].a = d123_2 * inv;
    (*s).v[2].a = d123_3 * inv;
    (*s).count = 3u;
}

fn simplex_vertex(pa: Proxy, xfa: Xf, pb: Proxy, xfb: Xf, ia: u32, ib: u32) -> SimplexVertex {
    let wa = xf_mul(xfa, pa.vertices[ia]);
    let wb = xf_mul(xfb, pb.vertices[ib]);
    return SimplexVertex(wa, wb, wb - wa, 0.0, ia, ib);
}

// b2Distance without radii: the distance between the two cores.
fn distance(cache: ptr<function, SimplexCache>, pa: Proxy, xfa: Xf, pb: Proxy, xfb: Xf) -> f32 {
    var s: Simplex;
    s.count = (*cache).count;
    for (var i = 0u; i < s.count; i = i + 1u) {
        s.v[i] = simplex_vertex(pa, xfa, pb, xfb, (*cache).index_a[i], (*cache).index_b[i]);
    }
    if (s.count > 1u) {
        let metric1 = (*cache).metric;
        let metric2 = simplex_metric(&s);
        if (metric2 < 0.5 * metric1 || 2.0 * metric1 < metric2 || metric2 < EPSILON) {
            s.count = 0u;
        }
    }
    if (s.count == 0u) {
        s.v[0] = simplex_vertex(pa, xfa, pb, xfb, 0u, 0u);
        s.v[0].a = 1.0;
        s.count = 1u;
    }
    var iter = 0u;
    while (iter < 20u) {
        let save_count = s.count;
        var save_a: array<u32, 3>;
        var save_b: array<u32, 3>;
        for (var i = 0u; i < save_count; i = i + 1u) {
            save_a[i] = s.v[i].index_a;
            save_b[i] = s.v[i].index_b;
        }
        if (s.count == 2u) {
            simplex_solve2(&s);
        } else if (s.count == 3u) {
            simplex_solve3(&s);
        }
        if (s.count == 3u) {
            break;
        }
        var d: vec2<f32>;
        if (s.count == 1u) {
            d = -s.v[0].w;
        } else {
            let e12 = s.v[1].w - s.v[0].w;
            let sgn = cross2(e12, -s.v[0].w);
            if (sgn > 0.0) {
                d = cross_sv(1.0, e12);
            } else {
                d = cross_vs(e12, 1.0);
            }
        }
        if (dot2(d, d) < EPSILON * EPSILON) {
            break;
        }
        let ia = proxy_support(pa, rot_mul_t(xfa.q, -d));
        let ib = proxy_support(pb, rot_mul_t(xfb.q, d));
        s.v[s.count] = simplex_vertex(pa, xfa, pb, xfb, ia, ib);
        iter = iter + 1u;
        var duplicate = false;
        for (var i = 0u; i < save_count; i = i + 1u) {
            if (ia == save_a[i] && ib == save_b[i]) {
                duplicate = true;
                break;
            }
        }
        if (duplicate) {
            break;
        }
        s.count = s.count + 1u;
    }
    var pa_w: vec2<f32>;
    var pb_w: vec2<f32>;
    if (s.count == 1u) {
        pa_w = s.v[0].wa;
        pb_w = s.v[0].wb;
    } else if (s.count == 2u) {
        pa_w = s.v[0].a * s.v[0].wa + s.v[1].a * s.v[1].wa;
        pb_w = s.v[0].a * s.v[0].wb + s.v[1].a * s.v[1].wb;
    } else {
        let p = s.v[0].a * s.v[0].wa + s.v[1].a * s.v[1].wa + s.v[2].a * s.v[2].wa;
        pa_w = p;
        pb_w = p;
    }
    (*cache).metric = simplex_metric(&s);
    (*cache).count = s.count;
    for (var i = 0u; i < s.count; i = i + 1u) {
        (*cache).index_a[i] = s.v[i].index_a;
        (*cache).index_b[i] = s.v[i].index_b;
    }
    return vlength(pa_w - pb_w);
}

const SEP_POINTS: u32 = 0u;
const SEP_FACE_A: u32 = 1u;
const SEP_FACE_B: u32 = 2u;

// b2SeparationFunction.
struct Separation {
    pa: Proxy,
    pb: Proxy,
    sa: Sweep,
    sb: Sweep,
    kind: u32,
    local_point: vec2<f32>,
    axis: vec2<f32>,
}

fn separation_new(cache: SimplexCache, pa: Proxy, sa: Sweep, pb: Proxy, sb: Sweep, t1: f32) -> Separation {
    let xfa = sweep_transform(sa, t1);
    let xfb = sweep_transform(sb, t1);
    var f = Separation(pa, pb, sa, sb, SEP_POINTS, v2(0.0, 0.0), v2(0.0, 0.0));
    if (cache.count == 1u) {
        let point_a = xf_mul(xfa, pa.vertices[cache.index_a[0]]);
        let point_b = xf_mul(xfb, pb.vertices[cache.index_b[0]]);
        f.axis = vnormalize(point_b - point_a);
    } else if (cache.index_a[0] == cache.index_a[1]) {
        f.kind = SEP_FACE_B;
        let b1 = pb.vertices[cache.index_b[0]];
        let b2 = pb.vertices[cache.index_b[1]];
        f.axis = vnormalize(cross_vs(b2 - b1, 1.0));
        let normal = rot_mul(xfb.q, f.axis);
        f.local_point = 0.5 * (b1 + b2);
        let point_b = xf_mul(xfb, f.local_point);
        let point_a = xf_mul(xfa, pa.vertices[cache.index_a[0]]);
        if (dot2(point_a - point_b, normal) < 0.0) {
            f.axis = -f.axis;
        }
    } else {
        f.kind = SEP_FACE_A;
        let a1 = pa.vertices[cache.index_a[0]];
        let a2 = pa.vertices[cache.index_a[1]];
        f.axis = vnormalize(cross_vs(a2 - a1, 1.0));
        let normal = rot_mul(xfa.q, f.axis);
        f.local_point = 0.5 * (a1 + a2);
        let point_a = xf_mul(xfa, f.local_point);
        let point_b = xf_mul(xfb, pb.vertices[cache.index_b[0]]);
        if (dot2(point_b - point_a, normal) < 0.0) {
            f.axis = -f.axis;
        }
    }
    return f;
}

struct MinSep {
    s: f32,
    ia: u32,
    ib: u32,
}

fn separation_find_min(f: Separation, t: f32) -> MinSep {
    let xfa = sweep_transform(f.sa, t);
    let xfb = sweep_transform(f.sb, t);
    if (f.kind == SEP_POINTS) {
        let ia = proxy_support(f.pa, rot_mul_t(xfa.q, f.axis));
        let ib = proxy_support(f.pb, rot_mul_t(xfb.q, -f.axis));
        let point_a = xf_mul(xfa, f.pa.vertices[ia]);
        let point_b = xf_mul(xfb, f.pb.vertices[ib]);
        return MinSep(dot2(point_b - point_a, f.axis), ia, ib);
    }
    if (f.kind == SEP_FACE_A) {
        let normal = rot_mul(xfa.q, f.axis);
        let point_a = xf_mul(xfa, f.local_point);
        let ib = proxy_support(f.pb, rot_mul_t(xfb.q, -normal));
        let point_b = xf_mul(xfb, f.pb.vertices[ib]);
        return MinSep(dot2(point_b - point_a, normal), 0u, ib);
    }
    let normal = rot_mul(xfb.q, f.axis);
    let point_b = xf_mul(xfb, f.local_point);
    let ia = proxy_support(f.pa, rot_mul_t(xfa.q, -normal));
    let point_a = xf_mul(xfa, f.pa.vertices[ia]);
    return MinSep(dot2(point_a - point_b, normal), ia, 0u);
}

fn separation_evaluate(f: Separation, ia: u32, ib: u32, t: f32) -> f32 {
    let xfa = sweep_transform(f.sa, t);
    let xfb = sweep_transform(f.sb, t);
    if (f.kind == SEP_POINTS) {
        let point_a = xf_mul(xfa, f.pa.vertices[ia]);
        let point_b = xf_mul(xfb, f.pb.vertices[ib]);
        return dot2(point_b - point_a, f.axis);
    }
    if (f.kind == SEP_FACE_A) {
        let normal = rot_mul(xfa.q, f.axis);
        let point_a = xf_mul(xfa, f.local_point);
        let point_b = xf_mul(xfb, f.pb.vertices[ib]);
        return dot2(point_b - point_a, normal);
    }
    let normal = rot_mul(xfb.q, f.axis);
    let point_b = xf_mul(xfb, f.local_point);
    let point_a = xf_mul(xfa, f.pa.vertices[ia]);
    return dot2(point_a - point_b, normal);
}

struct Toi {
    hit: bool,
    t: f32,
}

// b2TimeOfImpact with tMax = 1: a hit when the shapes come to touching distance.
fn time_of_impact(pa: Proxy, sa_in: Sweep, pb: Proxy, sb_in: Sweep) -> Toi {
    var sa = sa_in;
    var sb = sb_in;
    let t_max = 1.0;
    sweep_normalize(&sa);
    sweep_normalize(&sb);
    let total_radius = pa.radius + pb.radius;
    let tgt = max(LINEAR_SLOP, total_radius - 3.0 * LINEAR_SLOP);
    let tolerance = 0.25 * LINEAR_SLOP;
    var t1 = 0.0;
    var cache: SimplexCache;
    cache.metric = 0.0;
    cache.count = 0u;
    var iter = 0u;
    loop {
        let d = distance(&cache, pa, sweep_transform(sa, t1), pb, sweep_transform(sb, t1));
        if (d <= 0.0) {
            return Toi(false, 0.0);
        }
        if (d < tgt + tolerance) {
            return Toi(true, t1);
        }
        let f = separation_new(cache, pa, sa, pb, sb, t1);
        var t2 = t_max;
        var push_back_iter = 0u;
        loop {
            let ms = separation_find_min(f, t2);
            var s2 = ms.s;
            let ia = ms.ia;
            let ib = ms.ib;
            if (s2 > tgt + tolerance) {
                return Toi(false, 0.0);
            }
            if (s2 > tgt - tolerance) {
                t1 = t2;
                break;
            }
            var s1 = separation_evaluate(f, ia, ib, t1);
            if (s1 < tgt - tolerance) {
                return Toi(false, 0.0);
            }
            if (s1 <= tgt + tolerance) {
                return Toi(true, t1);
            }
            var root_iter = 0u;
            var a1 = t1;
            var a2 = t2;
            loop {
                var t: f32;
                if ((root_iter & 1u) != 0u) {
                    t = a1 + (tgt - s1) * (a2 - a1) / (s2 - s1);
                } else {
                    t = 0.5 * (a1 + a2);
                }
                root_iter = root_iter + 1u;
                let s = separation_evaluate(f, ia, ib, t);
                if (abs(s - tgt) < tolerance) {
                    t2 = t;
                    break;
                }
                if (s > tgt) {
                    a1 = t;
                    s1 = s;
                } else {
                    a2 = t;
                    s2 = s;
                }
                if (root_iter == 50u) {
                    break;
                }
            }
            push_back_iter = push_back_iter + 1u;
            if (push_back_iter == B2_MAX_POLYGON_VERTICES) {
                break;
            }
        }
        iter = iter + 1u;
        if (iter == 20u) {
            return Toi(false, 0.0);
        }
    }
    return Toi(false, 0.0);
}

fn sweep_of(b: u32, alpha0: f32) -> Sweep {
    let body = pw_bodies[b];
    return Sweep(pw_shapes[b].local_center, v2(body.c0x, body.c0y), v2(body.cx, body.cy), body.a0, body.a, alpha0);
}

fn set_sweep(b: u32, s: Sweep) {
    pw_bodies[b].c0x = s.c0.x;
    pw_bodies[b].c0y = s.c0.y;
    pw_bodies[b].a0 = s.a0;
    pw_bodies[b].cx = s.c.x;
    pw_bodies[b].cy = s.c.y;
    pw_bodies[b].a = s.a;
}

// b2World::SolveTOI (see the Rust side).
fn solve_toi() -> bool {
    var ok = true;
    var alpha0: array<f32, NB>;
    var ground_alpha0 = 0.0;
    var toi_count: array<u32, NC>;
    var toi_valid: array<bool, NC>;
    var toi: array<f32, NC>;
    var enabled: array<bool, NC>;
    for (var i = 0u; i < NC; i = i + 1u) {
        toi[i] = 1.0;
        enabled[i] = true;
    }
    loop {
        let n = by_age();
        var min_contact = NC;
        var min_alpha = 1.0;
        for (var k = 0u; k < n; k = k + 1u) {
            let i = pw_age[k];
            if (!enabled[i] || toi_count[i] > MAX_SUB_STEPS) {
                continue;
            }
            var alpha: f32;
            if (toi_valid[i]) {
                alpha = toi[i];
            } else {
                let b = pw_contacts[i].body;
                if (pw_bodies[b].awake == 0u) {
                    continue;
                }
                var a0 = ground_alpha0;
                if (ground_alpha0 < alpha0[b]) {
                    a0 = alpha0[b];
                    ground_alpha0 = a0;
                } else if (alpha0[b] < ground_alpha0) {
                    a0 = ground_alpha0;
                    var s = sweep_of(b, alpha0[b]);
                    sweep_advance(&s, a0);
                    set_sweep(b, s);
                    alpha0[b] = a0;
                }
                let edge = pw_edges[pw_contacts[i].edge];
                var pa: Proxy;
                pa.vertices[0] = edge.v1;
                pa.vertices[1] = edge.v2;
                pa.count = 2u;
                pa.radius = POLYGON_RADIUS;
                let pb = Proxy(pw_shapes[b].vertices, pw_shapes[b].count, POLYGON_RADIUS);
                let sa = Sweep(v2(0.0, 0.0), v2(0.0, 0.0), v2(0.0, 0.0), 0.0, 0.0, a0);
                let sb = sweep_of(b, alpha0[b]);
                let r = time_of_impact(pa, sa, pb, sb);
                alpha = 1.0;
                if (r.hit) {
                    alpha = min(a0 + (1.0 - a0) * r.t, 1.0);
                }
                toi[i] = alpha;
                toi_valid[i] = true;
            }
            if (alpha < min_alpha) {
                min_contact = i;
                min_alpha = alpha;
            }
        }
        if (min_contact == NC) {
            break;
        }
        let mi = min_contact;
        if (1.0 - 10.0 * EPSILON < min_alpha) {
            break;
        }
        let b = pw_contacts[mi].body;
        let backup_body = pw_bodies[b];
        let backup_alpha0 = alpha0[b];
        let backup_ground = ground_alpha0;
        ground_alpha0 = min_alpha;
        var s = sweep_of(b, alpha0[b]);
        sweep_advance(&s, min_alpha);
        s.c = s.c0;
        s.a = s.a0;
        set_sweep(b, s);
        alpha0[b] = min_alpha;
        synchronize_transform(b);
        pw_manifolds[mi] = update_contact(mi);
        enabled[mi] = true;
        toi_valid[mi] = false;
        toi_count[mi] = toi_count[mi] + 1u;
        if (pw_contacts[mi].touching == 0u) {
            enabled[mi] = false;
            pw_bodies[b] = backup_body;
            alpha0[b] = backup_alpha0;
            ground_alpha0 = backup_ground;
            synchronize_transform(b);
            continue;
        }
        body_set_awake(b);
        var ni = 0u;
        pw_ic[ni] = mi;
        ni = ni + 1u;
        for (var k = 0u; k < n; k = k + 1u) {
            let i = pw_age[k];
            if (i == mi || pw_contacts[i].body != b) {
                continue;
            }
            pw_manifolds[i] = update_contact(i);
            enabled[i] = true;
            if (pw_contacts[i].touching == 0u) {
                continue;
            }
            pw_ic[ni] = i;
            ni = ni + 1u;
        }
        // b2Island::SolveTOI over the rest of the step, without warm starting.
        let h = (1.0 - min_alpha) * pw.dt;
        pw_pv[b] = Pv(body_c(b), pw_bodies[b].a, body_v(b), pw_bodies[b].w);
        for (var k = 0u; k < ni; k = k + 1u) {
            let i = pw_ic[k];
            pw_cc[k] = new_constraint(i, pw_manifolds[i], 0.0);
        }
        for (var it = 0u; it < 20u; it = it + 1u) {
            if (contact_solve_positions_with(ni, TOI_BAUMGARTE, -1.5 * LINEAR_SLOP)) {
                break;
            }
        }
        pw_bodies[b].c0x = pw_pv[b].c.x;
        pw_bodies[b].c0y = pw_pv[b].c.y;
        pw_bodies[b].a0 = pw_pv[b].a;
        for (var k = 0u; k < ni; k = k + 1u) {
            init_velocity_constraint(k);
        }
        for (var it = 0u; it < pw.velocity_iterations; it = it + 1u) {
            for (var k = 0u; k < ni; k = k + 1u) {
                contact_solve_velocity(k);
            }
        }
        integrate(b, h);
        let p = pw_pv[b];
        pw_bodies[b].cx = p.c.x;
        pw_bodies[b].cy = p.c.y;
        pw_bodies[b].a = p.a;
        pw_bodies[b].vx = p.v.x;
        pw_bodies[b].vy = p.v.y;
        pw_bodies[b].w = p.w;
        synchronize_transform(b);
        synchronize_fixtures(b);
        for (var i = 0u; i < NC; i = i + 1u) {
            if (pw_contacts[i].live == 1u && pw_contacts[i].body == b) {
                toi_valid[i] = false;
            }
        }
        var before: array<bool, NC>;
        for (var i = 0u; i < NC; i = i + 1u) {
            before[i] = pw_contacts[i].live == 1u;
        }
        let found = find_new_contacts();
        ok = ok && found;
        for (var i = 0u; i < NC; i = i + 1u) {
            if (pw_contacts[i].live == 1u && !before[i]) {
                toi_count[i] = 0u;
                toi_valid[i] = false;
                toi[i] = 1.0;
                enabled[i] = true;
            }
        }
    }
    return ok;
}
