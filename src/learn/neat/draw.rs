//! The best genome's network as a picture (`network.png`): inputs on the left, outputs on
//! the right, hidden nodes in between by evaluation layer; enabled connections as lines,
//! blue for positive weights and red for negative, thicker for larger ones; nodes the
//! outputs do not use drawn hollow and grey.

use super::genome::{Genome, GenomeCtx, feed_forward_layers, required_for_output};
use crate::error::{Error, Result};
use crate::learn::run::plot::{font, write_png};
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

/// Draw `g` into a PNG at `path`, titled `title`.
pub fn draw_network(g: &Genome, c: &GenomeCtx, title: &str, path: &Path) -> Result<()> {
    font()?;
    let enabled: Vec<(i64, i64)> = g.conns.values().filter(|x| x.enabled).map(|x| (x.input, x.output)).collect();
    let layers = feed_forward_layers(&c.inputs, &c.outputs, &enabled);
    let required = required_for_output(&c.inputs, &c.outputs, &enabled);
    // Columns: inputs 0, each hidden layer 1.., outputs last; unused hidden nodes in the
    // middle column.
    let mut column: BTreeMap<i64, usize> = c.inputs.iter().map(|&k| (k, 0)).collect();
    for (l, layer) in layers.iter().enumerate() {
        for &k in layer {
            column.insert(k, l + 1);
        }
    }
    let hidden_columns = layers.iter().filter(|l| l.iter().any(|k| !c.outputs.contains(k))).count().max(1);
    let last = hidden_columns + 1;
    for &o in &c.outputs {
        column.insert(o, last);
    }
    for &k in g.nodes.keys() {
        column.entry(k).or_insert(last.div_ceil(2));
    }
    let mut columns: BTreeMap<usize, Vec<i64>> = BTreeMap::new();
    for (&k, &col) in &column {
        columns.entry(col.min(last)).or_default().push(k);
    }
    let (w, h) = (900u32, 120 + 60 * columns.values().map(Vec::len).max().unwrap_or(1).max(4) as u32);
    let mut pos: BTreeMap<i64, (i32, i32)> = BTreeMap::new();
    for (&col, keys) in &columns {
        let x = 90 + (col as f64 / last.max(1) as f64 * (w as f64 - 200.0)) as i32;
        // Inputs in order -1, -2, ...; others by id.
        let mut keys = keys.clone();
        keys.sort_by_key(|&k| if k < 0 { (0, -k) } else { (1, k) });
        for (r, &k) in keys.iter().enumerate() {
            let y = 80 + ((r as f64 + 0.5) / keys.len() as f64 * (h as f64 - 110.0)) as i32;
            pos.insert(k, (x, y));
        }
    }
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let err = |e: String| Error::Config(format!("drawing {}: {e}", path.display()));
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        let (nodes, conns) = g.size();
        let head = format!("{title}   ({nodes} nodes, {conns} enabled connections)");
        root.draw(&Text::new(head, (20, 20), ("sans-serif", 20))).map_err(|e| err(e.to_string()))?;
        let wmax = g.conns.values().map(|x| x.weight.abs()).fold(1e-9, f64::max);
        for x in g.conns.values().filter(|x| x.enabled) {
            let (Some(&a), Some(&b)) = (pos.get(&x.input), pos.get(&x.output)) else { continue };
            let t = (x.weight.abs() / wmax).sqrt();
            let colour = if x.weight >= 0.0 { RGBColor(40, 90, 200) } else { RGBColor(210, 50, 40) };
            let style = colour.mix(0.35 + 0.65 * t).stroke_width(1 + (4.0 * t).round() as u32);
            root.draw(&PathElement::new(vec![a, b], style)).map_err(|e| err(e.to_string()))?;
        }
        for (&k, &(x, y)) in &pos {
            let used = k < 0 || required.contains(&k);
            let fill = if k < 0 {
                RGBColor(230, 230, 230)
            } else if c.outputs.contains(&k) {
                RGBColor(255, 220, 150)
            } else {
                RGBColor(200, 235, 200)
            };
            let style = if used { fill.filled() } else { RGBColor(180, 180, 180).stroke_width(1) };
            root.draw(&Circle::new((x, y), 14, style)).map_err(|e| err(e.to_string()))?;
            root.draw(&Circle::new((x, y), 14, BLACK.stroke_width(1))).map_err(|e| err(e.to_string()))?;
            let label = if k < 0 {
                format!("obs {}", -k - 1)
            } else if c.outputs.contains(&k) {
                format!("out {k}")
            } else {
                format!("{k}")
            };
            let (lx, ly) = if k < 0 {
                (x - 80, y - 7)
            } else if c.outputs.contains(&k) {
                (x + 20, y - 7)
            } else {
                (x - 10, y + 16)
            };
            root.draw(&Text::new(label, (lx, ly), ("sans-serif", 14))).map_err(|e| err(e.to_string()))?;
        }
        root.present().map_err(|e| err(e.to_string()))?;
    }
    write_png(path, w, h, &buf)
}
