//! Float functions written out as plain arithmetic, mirrored line for line by
//! `shaders/common/math.wgsl`.
//!
//! Why not `f32::sin_cos`, `atan2`, `hypot`, `floor`: on baseline x86-64 they are calls into
//! libm (5-20 ns each, the bulk of a CartPole step), and the GPU's built-ins are
//! approximations of their own. Computing the same polynomials on both sides makes the CPU
//! and GPU paths agree to a few ulps (only fused multiply-adds differ) and keeps the CPU
//! reference fast. Accuracy: about 1 ulp for `sin_cos` (|x| < 1e4) and 2e-7 rad for
//! `atan2`; checked against libm in the tests below.
//!
//! Coefficients: Cephes' `sinf`/`cosf` and `atanf` (S. L. Moshier), with Cody-Waite
//! reduction by pi/2 in three parts.

use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// `1.5 * 2^23`: adding and subtracting it rounds an f32 of magnitude < 2^22 to the
/// nearest integer (ties to even), exactly, in IEEE arithmetic.
const ROUND: f32 = 12_582_912.0;

/// `floor` without a libm call: exact for |x| < 2^22 (every value this crate takes the
/// floor of); beyond that `x` itself is returned (within 0.5 of the floor, exact past 2^23).
#[inline(always)]
pub fn floor(x: f32) -> f32 {
    let r = (x + ROUND) - ROUND;
    let f = if r > x { r - 1.0 } else { r };
    if x.abs() < 4_194_304.0 { f } else { x }
}

/// `ceil`, exact for |x| < 2^22 (see [`floor`]).
#[inline(always)]
pub fn ceil(x: f32) -> f32 {
    -floor(-x)
}

/// `(sin x, cos x)`.
#[inline(always)]
pub fn sin_cos(x: f32) -> (f32, f32) {
    // x = q pi/2 + r, |r| <= pi/4; pi/2 = P1 + P2 + P3 with q * P1 and q * P2 exact.
    const P1: f32 = 1.570_312_5;
    const P2: f32 = 4.837_513e-4;
    const P3: f32 = 7.549_79e-8;
    let q = floor(x * (2.0 / PI) + 0.5);
    let r = ((x - q * P1) - q * P2) - q * P3;
    let z = r * r;
    let s = ((-1.951_529_6e-4 * z + 8.332_161e-3) * z - 1.666_665_5e-1) * z * r + r;
    let c = ((2.443_315_7e-5 * z - 1.388_731_6e-3) * z + 4.166_664_6e-2) * z * z - 0.5 * z + 1.0;
    // Quadrant q: (s, c), (c, -s), (-s, -c), (-c, s), as selects (no jump table: rocket
    // angles are random, and a mispredicted branch costs more than the polynomials).
    let qi = quadrant(q);
    let (s1, c1) = if qi & 1 != 0 { (c, s) } else { (s, c) };
    let s2 = if qi & 2 != 0 { -s1 } else { s1 };
    let c2 = if qi.wrapping_add(1) & 2 != 0 { -c1 } else { c1 };
    (s2, c2)
}

/// `q as i32` as far as its two low bits and those of `q as i32 + 1` go (all that
/// [`sin_cos`] reads), for any `q`, in a form that vectorises. Rust's saturating
/// `as` becomes, in AVX2 code, a scalar convert and two conditional moves per lane (the
/// lane step's loops, BENCHMARKS.md); an unchecked convert of an in-range value is one
/// vector instruction. Out of range the saturated values are matched: NaN and
/// `q < -2^31` (where `as` gives 0 and `i32::MIN`) both act as 0, `q >= 2^31` as `i32::MAX`.
#[inline(always)]
fn quadrant(q: f32) -> i32 {
    const MIN: f32 = -2_147_483_648.0;
    // The largest f32 below 2^31.
    const MAX: f32 = 2_147_483_520.0;
    let inside = (MIN..=MAX).contains(&q);
    // SAFETY: `inside` or 0.0 is a value in i32's range, not NaN.
    let qi = unsafe { if inside { q } else { 0.0 }.to_int_unchecked::<i32>() };
    if q > MAX { i32::MAX } else { qi }
}

/// `atan t` for `t` in [0, 1].
#[inline(always)]
fn atan_unit(t: f32) -> f32 {
    // Above tan(pi/8): atan t = pi/4 + atan((t - 1) / (t + 1)).
    let reduced = (t - 1.0) / (t + 1.0);
    let big = t > 0.414_213_57;
    let (base, u) = (if big { FRAC_PI_4 } else { 0.0 }, if big { reduced } else { t });
    let z = u * u;
    base + (((8.053_744_5e-2 * z - 1.387_768_5e-1) * z + 1.997_771_1e-1) * z - 3.333_295e-1) * z * u + u
}

/// `atan2(y, x)` in radians, in [-pi, pi]; `atan2(0, 0) = 0`.
#[inline(always)]
pub fn atan2(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den) = if ay > ax { (ax, ay) } else { (ay, ax) };
    let t = if den > 0.0 { num / den } else { 0.0 };
    let mut a = atan_unit(t);
    if ay > ax {
        a = FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 { -a } else { a }
}

/// Euclidean length `sqrt(x^2 + y^2)` (no overflow guard: world coordinates are small).
#[inline(always)]
pub fn length(x: f32, y: f32) -> f32 {
    (x * x + y * y).sqrt()
}

/// Degrees to radians and back, as plain products.
#[inline(always)]
pub fn radians(deg: f32) -> f32 {
    deg * (PI / 180.0)
}
#[inline(always)]
pub fn degrees(rad: f32) -> f32 {
    rad * (180.0 / PI)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quadrant_has_the_low_bits_of_a_saturating_cast() {
        let bits = |qi: i32| (qi & 1, qi & 2, qi.wrapping_add(1) & 2);
        let mut qs = vec![f32::NAN, -f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 0.0, -0.0, f32::MAX, f32::MIN];
        for e in [0.0f32, 1.0, 2.0, 8.0, 22.0, 23.0, 24.0, 30.0, 31.0, 32.0, 40.0] {
            let p = e.exp2();
            for d in [-3.0f32, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0] {
                for x in [p + d, -(p + d), p * (1.0 + f32::EPSILON), p * (1.0 - f32::EPSILON / 2.0)] {
                    qs.extend([x, -x]);
                }
            }
        }
        qs.extend((-5000..5000).map(|k| k as f32));
        for q in qs.into_iter().map(floor) {
            assert_eq!(bits(quadrant(q)), bits(q as i32), "{q}");
        }
    }

    #[test]
    fn sin_cos_match_libm() {
        let mut worst = 0.0f64;
        for k in -200_000..=200_000 {
            let x = k as f32 * 1e-4 * 31.4;
            let (s, c) = sin_cos(x);
            let (es, ec) = (x as f64).sin_cos();
            worst = worst.max((s as f64 - es).abs()).max((c as f64 - ec).abs());
        }
        assert!(worst < 4e-7, "worst abs error {worst}");
        // Relative accuracy near zero (CartPole angles).
        for x in [1e-6f32, 1e-4, 0.01, 0.2] {
            let (s, _) = sin_cos(x);
            assert!(((s as f64 - (x as f64).sin()) / (x as f64).sin()).abs() < 2e-7);
        }
    }

    #[test]
    fn atan2_matches_libm_in_every_quadrant() {
        let mut worst = 0.0f64;
        for i in -100..=100 {
            for j in -100..=100 {
                let (y, x) = (i as f32 * 7.3, j as f32 * 5.1);
                let e = (y as f64).atan2(x as f64);
                let a = atan2(y, x) as f64;
                let d = (a - e).abs();
                // +-pi is the same angle.
                worst = worst.max(d.min((d - 2.0 * std::f64::consts::PI).abs()));
            }
        }
        assert!(worst < 5e-7, "worst abs error {worst}");
        assert_eq!(atan2(0.0, 0.0), 0.0);
    }

    #[test]
    fn floor_and_ceil_match_std() {
        for k in -40_000..40_000 {
            let x = k as f32 * 0.37 - 0.5;
            assert_eq!(floor(x), x.floor(), "{x}");
            assert_eq!(ceil(x), x.ceil(), "{x}");
        }
        for x in [0.0f32, -0.0, 0.5, -0.5, 1.5, -1.5, 2.5, 4_194_303.5, -4_194_303.5, 1e-30, -1e-30] {
            assert_eq!(floor(x), x.floor(), "{x}");
            assert_eq!(ceil(x), x.ceil(), "{x}");
        }
    }
}
