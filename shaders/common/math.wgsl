// Float functions as plain arithmetic, mirror of src/math.rs (same polynomials, so the CPU
// and GPU agree to a few ulps; the built-in sin/cos/atan2 are approximations of their own).

const PI: f32 = 3.14159265358979;
const FRAC_PI_2: f32 = 1.57079632679490;
const FRAC_PI_4: f32 = 0.78539816339745;

// (sin x, cos x): Cody-Waite reduction by pi/2, Cephes polynomials.
fn sin_cos(x: f32) -> vec2<f32> {
    let q = floor(x * (2.0 / PI) + 0.5);
    let r = ((x - q * 1.5703125) - q * 4.837513e-4) - q * 7.54979e-8;
    let z = r * r;
    let s = ((-1.9515296e-4 * z + 8.332161e-3) * z - 1.6666655e-1) * z * r + r;
    let c = ((2.4433157e-5 * z - 1.3887316e-3) * z + 4.1666646e-2) * z * z - 0.5 * z + 1.0;
    let qi = i32(q);
    let swap = (qi & 1) != 0;
    let s1 = select(s, c, swap);
    let c1 = select(c, s, swap);
    return vec2<f32>(select(s1, -s1, (qi & 2) != 0), select(c1, -c1, ((qi + 1) & 2) != 0));
}

// atan t for t in [0, 1].
fn atan_unit(t: f32) -> f32 {
    let reduced = (t - 1.0) / (t + 1.0);
    let big = t > 0.41421357;
    let base = select(0.0, FRAC_PI_4, big);
    let u = select(t, reduced, big);
    let z = u * u;
    return base + (((8.0537445e-2 * z - 1.3877685e-1) * z + 1.9977711e-1) * z - 3.333295e-1) * z * u + u;
}

// atan2(y, x) in [-pi, pi]; atan2(0, 0) = 0.
fn atan2_(y: f32, x: f32) -> f32 {
    let ax = abs(x);
    let ay = abs(y);
    let steep = ay > ax;
    let num = select(ay, ax, steep);
    let den = select(ax, ay, steep);
    let t = select(0.0, num / den, den > 0.0);
    var a = atan_unit(t);
    a = select(a, FRAC_PI_2 - a, steep);
    a = select(a, PI - a, x < 0.0);
    return select(a, -a, y < 0.0);
}

fn length2(x: f32, y: f32) -> f32 {
    return sqrt(x * x + y * y);
}

fn radians_(deg: f32) -> f32 {
    return deg * (PI / 180.0);
}

fn degrees_(rad: f32) -> f32 {
    return rad * (180.0 / PI);
}

// Wrap degrees into [-180, 180).
fn wrap180(a: f32) -> f32 {
    return a - 360.0 * floor((a + 180.0) / 360.0);
}
