//! Learning curves as PNG files, drawn with `plotters` into an RGB buffer (encoded by `png`)
//! with the DejaVu Sans font shipped in `assets/fonts/` (a machine without system fonts draws
//! the same text). One function draws every chart: a run's `curve.png` and `gpugym plot`'s
//! comparisons of several runs.

use crate::error::{Error, Result};
use crate::learn::run::metrics::MetricsFile;
use plotters::prelude::*;
use std::path::Path;

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// Register the embedded font once, as plotters' `sans-serif`.
pub fn font() -> Result<()> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = DONE.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    if *ok { Ok(()) } else { Err(Error::Config("the embedded plot font does not load".into())) }
}

/// One line of a chart: a mean (or single run) line, raw points beneath it, and for a group
/// of runs the min-max band.
#[derive(Clone, Debug, Default)]
pub struct Curve {
    pub label: String,
    pub line: Vec<(f64, f64)>,
    pub raw: Vec<(f64, f64)>,
    /// `(x, min, max)` over the group's runs.
    pub band: Vec<(f64, f64, f64)>,
}

/// One panel of a chart: a y axis and its curves.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    pub y_label: String,
    pub curves: Vec<Curve>,
}

/// A second x axis along the top of the first panel, labelled by interpolating `at`'s
/// `(x, value)` pairs (wall-clock seconds at each decision count, for a run's curve).
#[derive(Clone, Debug, Default)]
pub struct TopAxis {
    pub label: String,
    pub at: Vec<(f64, f64)>,
}

impl TopAxis {
    /// Wall-clock time against `x`, from a run's rows.
    pub fn wall_time(x: &[f64], seconds: &[f64]) -> Self {
        let at: Vec<(f64, f64)> =
            x.iter().zip(seconds).map(|(&a, &b)| (a, b)).filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
        Self { label: "wall-clock time".into(), at }
    }

    fn value(&self, x: f64) -> f64 {
        let i = self.at.partition_point(|p| p.0 < x);
        match (i.checked_sub(1).and_then(|j| self.at.get(j)), self.at.get(i)) {
            (Some(a), Some(b)) if b.0 > a.0 => a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0),
            (Some(a), None) => a.1,
            (_, Some(b)) => b.1 * (x / b.0).clamp(0.0, 1.0),
            _ => f64::NAN,
        }
    }
}

/// A clock reading for axis labels: `42 s`, `3.5 min`, `1.25 h`.
pub fn clock_label(seconds: f64) -> String {
    if !seconds.is_finite() {
        String::new()
    } else if seconds < 10.0 {
        format!("{seconds:.1} s")
    } else if seconds < 120.0 {
        format!("{seconds:.0} s")
    } else if seconds < 7200.0 {
        format!("{:.1} min", seconds / 60.0)
    } else {
        format!("{:.2} h", seconds / 3600.0)
    }
}

/// An axis tick: `250k`, `1.5M`, `0.25`, `-120`, without trailing zeros.
pub fn tick(v: f64) -> String {
    let trim = |s: String| if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s };
    let a = v.abs();
    if a >= 1e6 {
        format!("{}M", trim(format!("{:.2}", v / 1e6)))
    } else if a >= 1e3 {
        format!("{}k", trim(format!("{:.1}", v / 1e3)))
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        let t = trim(format!("{v:.3}"));
        if t == "-0" { "0".into() } else { t }
    }
}

/// A moving average over `window` points (centred), for the line drawn over raw points.
pub fn smooth(points: &[(f64, f64)], window: usize) -> Vec<(f64, f64)> {
    let pts: Vec<(f64, f64)> = points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
    let h = window / 2;
    (0..pts.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(h), (i + h + 1).min(pts.len()));
            (pts[i].0, pts[a..b].iter().map(|p| p.1).sum::<f64>() / (b - a) as f64)
        })
        .collect()
}

/// A smoothing window for `n` points: about a twentieth of them.
pub fn window(n: usize) -> usize {
    (n / 20).max(1) | 1
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.filter(|v| v.is_finite()).fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    if lo > hi {
        return (0.0, 1.0);
    }
    // A flat or single-point series still gets a readable span around its value.
    let pad = ((hi - lo) * 0.05).max(lo.abs().max(hi.abs()) * 0.05).max(1e-3);
    (lo - pad, hi + pad)
}

/// Where a panel's legend covers the fewest points: the left or right half of the lower,
/// middle or upper third of its y range (lower right where they tie, then lower left...).
fn legend_position(panel: &Panel, (x0, x1): (f64, f64), (y0, y1): (f64, f64)) -> SeriesLabelPosition {
    let mut count = [[0usize; 2]; 3];
    let cell =
        |v: f64, lo: f64, hi: f64, n: f64| ((v - lo) / (hi - lo).max(1e-12) * n).floor().clamp(0.0, n - 1.0) as usize;
    for c in &panel.curves {
        for p in c.line.iter().chain(&c.raw).filter(|p| p.0.is_finite() && p.1.is_finite()) {
            count[cell(p.1, y0, y1, 3.0)][cell(p.0, x0, x1, 2.0)] += 1;
        }
    }
    use SeriesLabelPosition::*;
    let order = [
        (0, 1, LowerRight),
        (1, 1, MiddleRight),
        (2, 1, UpperRight),
        (0, 0, LowerLeft),
        (1, 0, MiddleLeft),
        (2, 0, UpperLeft),
    ];
    order.into_iter().min_by_key(|&(y, x, _)| count[y][x]).map_or(LowerRight, |(_, _, pos)| pos)
}

/// Draw `panels` stacked under `title`, sharing the x axis `x_label` (and `top`, along the
/// first panel's top), into a PNG at `path`.
pub fn draw(path: &Path, title: &str, x_label: &str, panels: &[Panel], top: Option<&TopAxis>) -> Result<()> {
    font()?;
    let (w, h) = (900u32, 300 + 260 * panels.len().max(1) as u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let err = |e: String| Error::Config(format!("drawing {}: {e}", path.display()));
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        let root = root.titled(title, ("sans-serif", 24)).map_err(|e| err(e.to_string()))?;
        let areas = root.split_evenly((panels.len().max(1), 1));
        let all_x =
            || panels.iter().flat_map(|p| p.curves.iter()).flat_map(|c| c.line.iter().chain(&c.raw).map(|p| p.0));
        let (x0, x1) = range(all_x());
        for (k, (panel, area)) in panels.iter().zip(&areas).enumerate() {
            let ys = panel
                .curves
                .iter()
                .flat_map(|c| c.line.iter().chain(&c.raw).map(|p| p.1).chain(c.band.iter().flat_map(|b| [b.1, b.2])));
            let (y0, y1) = range(ys);
            let top = top.filter(|_| k == 0);
            let mut chart = ChartBuilder::on(area)
                .margin(12)
                .x_label_area_size(if k + 1 == panels.len() { 44 } else { 28 })
                .top_x_label_area_size(if top.is_some() { 44 } else { 0 })
                .y_label_area_size(90)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| err(e.to_string()))?
                .set_secondary_coord(x0..x1, y0..y1);
            let fmt = |v: &f64| tick(*v);
            let mut mesh = chart.configure_mesh();
            mesh.y_desc(panel.y_label.as_str())
                .x_label_formatter(&fmt)
                .y_label_formatter(&fmt)
                .label_style(("sans-serif", 14))
                .axis_desc_style(("sans-serif", 16));
            if k + 1 == panels.len() {
                mesh.x_desc(x_label);
            }
            mesh.draw().map_err(|e| err(e.to_string()))?;
            if let Some(t) = top {
                let when = |v: &f64| clock_label(t.value(*v));
                chart
                    .configure_secondary_axes()
                    .x_desc(t.label.as_str())
                    .x_label_formatter(&when)
                    .y_labels(0)
                    .label_style(("sans-serif", 14))
                    .axis_desc_style(("sans-serif", 16))
                    .draw()
                    .map_err(|e| err(e.to_string()))?;
            }
            for (i, c) in panel.curves.iter().enumerate() {
                let color = Palette99::pick(i).to_rgba();
                if !c.band.is_empty() {
                    let upper = c.band.iter().map(|b| (b.0, b.2));
                    let lower = c.band.iter().rev().map(|b| (b.0, b.1));
                    chart
                        .draw_series(std::iter::once(Polygon::new(
                            upper.chain(lower).collect::<Vec<_>>(),
                            color.mix(0.2),
                        )))
                        .map_err(|e| err(e.to_string()))?;
                }
                let raw = c.raw.iter().filter(|p| p.0.is_finite() && p.1.is_finite());
                chart
                    .draw_series(raw.map(|&p| Circle::new(p, 2, color.mix(0.35).filled())))
                    .map_err(|e| err(e.to_string()))?;
                let line = c.line.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite());
                let drawn =
                    chart.draw_series(LineSeries::new(line, color.stroke_width(2))).map_err(|e| err(e.to_string()))?;
                if !c.label.is_empty() {
                    drawn
                        .label(c.label.as_str())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3)));
                }
            }
            if panel.curves.iter().any(|c| !c.label.is_empty()) {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK.mix(0.3))
                    .label_font(("sans-serif", 14))
                    .position(legend_position(panel, (x0, x1), (y0, y1)))
                    .draw()
                    .map_err(|e| err(e.to_string()))?;
            }
        }
        root.present().map_err(|e| err(e.to_string()))?;
    }
    write_png(path, w, h, &buf)
}

/// An RGB buffer `[h, w, 3]` as a PNG at `path`, written atomically.
pub fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<()> {
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        // A run redraws its curve at every checkpoint: the fast deflate, not the default.
        enc.set_compression(png::Compression::Fast);
        let e = |e: png::EncodingError| Error::Config(format!("writing {}: {e}", path.display()));
        enc.write_header().map_err(e)?.write_image_data(rgb).map_err(e)?;
    }
    crate::learn::run::checkpoint::write_atomic(path, &bytes)
}

/// Wall-clock seconds of the run at each row: its `time/time_elapsed` column; for a file
/// written before that column existed, rebuilt from `charts/SPS` (each iteration's decisions
/// over its rate).
pub fn wall_seconds(m: &MetricsFile) -> Vec<f64> {
    if m.columns.iter().any(|c| c == crate::learn::run::metrics::TIME_KEY) {
        return m.series("global_step", crate::learn::run::metrics::TIME_KEY).iter().map(|p| p.1).collect();
    }
    let steps = m.series("global_step", "charts/SPS");
    let mut prev = 0.0;
    let mut t = 0.0;
    steps
        .iter()
        .map(|&(step, sps)| {
            if sps.is_finite() && sps > 0.0 {
                t += (step - prev) / sps;
            }
            prev = step;
            t
        })
        .collect()
}

/// A run's `curve.png`: the episodic return and the env's metric (or, for an env without
/// one, the episode length) against decisions, raw points and a smoothed line.
pub fn write_run_curve(path: &Path, title: &str, metric: Option<&str>, m: &MetricsFile) -> Result<()> {
    let curve = |key: &str| {
        let raw = m.series("global_step", key);
        Curve { label: String::new(), line: smooth(&raw, window(raw.len())), raw, band: Vec::new() }
    };
    let second = match metric {
        Some(k) => Panel { y_label: format!("{k} per episode"), curves: vec![curve("charts/episodic_metric")] },
        None => Panel { y_label: "episode length".into(), curves: vec![curve("charts/episodic_length")] },
    };
    let panels = [Panel { y_label: "episodic return".into(), curves: vec![curve("charts/episodic_return")] }, second];
    let wall = wall_seconds(m);
    let steps: Vec<f64> = m.series("global_step", "update").iter().map(|p| p.0).collect();
    let top = TopAxis::wall_time(&steps, &wall);
    let x = format!("decisions (all instances; {} of training)", clock_label(wall.last().copied().unwrap_or(0.0)));
    draw(path, title, &x, &panels, Some(&top))
}
