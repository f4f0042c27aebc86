//! `metrics.csv`: one row per iteration, and its checked read-back (the curves and
//! `gpugym plot` read it).

use crate::error::{Error, Result};
use serde::Serialize;
use std::path::Path;

/// One iteration's metrics, under CleanRL's keys (`charts/episodic_return`, `charts/SPS`,
/// `losses/approx_kl`, ...).
#[derive(Clone, Debug, Default, Serialize)]
pub struct Metrics {
    pub global_step: u64,
    pub update: usize,
    /// (key, value) in the order the algorithm logs them.
    pub values: Vec<(&'static str, f64)>,
}

impl Metrics {
    pub fn get(&self, key: &str) -> Option<f64> {
        self.values.iter().find(|(k, _)| *k == key).map(|(_, v)| *v)
    }
}

pub(crate) const FIRST: &str = "global_step,update";

/// The wall-clock column every row gets: seconds since the run started, the time of earlier
/// sessions of a resumed run included (Stable-Baselines3's key).
pub const TIME_KEY: &str = "time/time_elapsed";

/// A `metrics.csv` read back and checked.
pub struct MetricsFile {
    /// Metric columns after `global_step,update`.
    pub columns: Vec<String>,
    /// Data rows as written.
    pub lines: Vec<String>,
}

impl MetricsFile {
    /// `(x, y)` of two columns (by name, `global_step` and `update` included), empty cells
    /// as NaN.
    pub fn series(&self, x: &str, y: &str) -> Vec<(f64, f64)> {
        let all: Vec<&str> =
            ["global_step", "update"].into_iter().chain(self.columns.iter().map(String::as_str)).collect();
        let (Some(xi), Some(yi)) = (all.iter().position(|c| *c == x), all.iter().position(|c| *c == y)) else {
            return Vec::new();
        };
        let cell = |v: &[&str], i: usize| v.get(i).and_then(|s| s.parse::<f64>().ok()).unwrap_or(f64::NAN);
        self.lines
            .iter()
            .map(|l| {
                let v: Vec<&str> = l.split(',').collect();
                (cell(&v, xi), cell(&v, yi))
            })
            .collect()
    }
}

/// Read `metrics.csv`, checking its header and that every row has one cell per column and
/// numbers (or nothing) in them; an error names the file and the line.
pub fn read_metrics(path: &Path) -> Result<MetricsFile> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or("");
    let bad = |line: usize, why: String| Error::Config(format!("{} line {line}: {why}", path.display()));
    let Some(rest) = header.strip_prefix(FIRST) else {
        return Err(bad(1, format!("expected a header starting with `{FIRST}`")));
    };
    let columns: Vec<String> = rest.split(',').skip(1).map(str::to_string).collect();
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        let cells: Vec<&str> = l.split(',').collect();
        if cells.len() != columns.len() + 2 {
            return Err(bad(i + 2, format!("{} cells, expected {}", cells.len(), columns.len() + 2)));
        }
        if let Some(c) = cells.iter().find(|c| !c.is_empty() && c.parse::<f64>().is_err()) {
            return Err(bad(i + 2, format!("`{c}` is not a number")));
        }
        rows.push(l.to_string());
    }
    Ok(MetricsFile { columns, lines: rows })
}
