//! Learning curves as PNG files.

use crate::error::{Error, Result};
use std::path::Path;

/// 3x5 bitmap glyphs for axis labels: digits, '-', '.', 'k', 'M', 'e'.
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '-' => [0, 0, 7, 0, 0],
        '.' => [0, 0, 0, 0, 2],
        'k' => [4, 5, 6, 5, 5],
        'M' => [5, 7, 7, 5, 5],
        _ => [0; 5],
    }
}

/// A compact number for a label: 1.5M, 250k, -12.3.
fn label(v: f64) -> String {
    let a = v.abs();
    if a >= 1e6 {
        format!("{:.1}M", v / 1e6)
    } else if a >= 1e4 {
        format!("{:.0}k", v / 1e3)
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.1}")
    }
}

/// Write a learning curve (y against x) as a PNG: axes, the min and max of each axis as
/// labels, the points joined by a line. Hand-drawn with the `png` crate: a plotting library
/// would bring a font stack for four numbers.
pub fn write_curve(path: &Path, points: &[(f64, f64)]) -> Result<()> {
    const W: usize = 640;
    const H: usize = 320;
    const M: usize = 40;
    let pts: Vec<(f64, f64)> = points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
    let mut img = vec![255u8; W * H];
    let put = |img: &mut Vec<u8>, x: usize, y: usize, v: u8| {
        if x < W && y < H {
            img[y * W + x] = v;
        }
    };
    for x in M..W - 10 {
        put(&mut img, x, H - M, 0);
    }
    for y in 10..H - M {
        put(&mut img, M, y, 0);
    }
    if pts.len() >= 2 {
        let (x0, x1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
        let (y0, y1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
        let (xs, ys) = ((x1 - x0).max(1e-12), (y1 - y0).max(1e-12));
        let to_px = |p: (f64, f64)| {
            (M as f64 + (p.0 - x0) / xs * (W - M - 12) as f64, (H - M) as f64 - (p.1 - y0) / ys * (H - M - 12) as f64)
        };
        for w in pts.windows(2) {
            let (a, b) = (to_px(w[0]), to_px(w[1]));
            let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) as usize).max(1);
            for k in 0..=n {
                let t = k as f64 / n as f64;
                put(&mut img, (a.0 + t * (b.0 - a.0)) as usize, (a.1 + t * (b.1 - a.1)) as usize, 0);
            }
        }
        let text = |img: &mut Vec<u8>, s: &str, x: usize, y: usize| {
            for (i, c) in s.chars().enumerate() {
                for (r, bits) in glyph(c).iter().enumerate() {
                    for col in 0..3 {
                        if bits & (4 >> col) != 0 {
                            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                                put(img, x + i * 8 + col * 2 + dx, y + r * 2 + dy, 0);
                            }
                        }
                    }
                }
            }
        };
        text(&mut img, &label(y1), 2, 10);
        text(&mut img, &label(y0), 2, H - M - 10);
        text(&mut img, &label(x0), M, H - M + 8);
        let xl = label(x1);
        text(&mut img, &xl, W - 12 - 8 * xl.len(), H - M + 8);
    }
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, W as u32, H as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        let err = |e: png::EncodingError| Error::Config(format!("writing {}: {e}", path.display()));
        enc.write_header().map_err(err)?.write_image_data(&img).map_err(err)?;
    }
    super::checkpoint::write_atomic(path, &bytes)
}
