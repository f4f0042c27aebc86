//! Run directories, for every algorithm: the resolved config, `metrics.csv`, the learning
//! curve and the checkpoint.
//!
//! ```text
//! runs/<env>-<unix time>/
//!   config.toml      the resolved TrainConfig
//!   metrics.csv      global_step, update, then one column per metric key ever logged
//!                    (and `time/time_elapsed`: wall-clock seconds of the run, resumes added)
//!   events.out.tfevents.*  the same rows for TensorBoard (`tensorboard --logdir runs`)
//!   curve.png        return and the env's metric against decisions, redrawn at checkpoints (at most every 10 s) and at the end
//!   checkpoint.bin   see `learn::checkpoint`
//!   replay.bin       the replay buffer of an off-policy run (`run.save_replay`)
//!   eval.json        the final evaluation
//!   episode.gif      one evaluation episode
//!   report.html      all of it on one self-contained page (see `learn::report`)
//! ```

pub mod checkpoint;
pub mod eval;
pub mod metrics;
pub mod plot;
pub mod report;
pub mod tensorboard;

use crate::error::{Error, Result};
use crate::learn::config::TrainConfig;
use std::io::Write;
use std::path::{Path, PathBuf};

use metrics::FIRST;
pub use metrics::{Metrics, MetricsFile, TIME_KEY, read_metrics};

/// A run directory being written.
pub struct RunDir {
    pub path: PathBuf,
    /// The metric columns of `metrics.csv` after its first two (read from the file on
    /// resume).
    columns: Option<Vec<String>>,
    /// Seconds the run had taken before this session (the last row's [`TIME_KEY`]).
    earlier_seconds: f64,
    started: std::time::Instant,
    events: Option<crate::learn::run::tensorboard::EventWriter>,
}

impl RunDir {
    /// Create `out` (or `runs/<env>-<unix seconds>`) and write the resolved config. A
    /// directory that already holds a run is refused: its metrics and checkpoint would mix
    /// with the new run's (`--resume` continues it instead).
    pub fn create(out: Option<PathBuf>, cfg: &TrainConfig) -> Result<Self> {
        let path = out.unwrap_or_else(|| {
            let t =
                std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
            PathBuf::from("runs").join(format!("{}-{t}", cfg.env.env))
        });
        if ["metrics.csv", "checkpoint.bin"].iter().any(|f| path.join(f).exists()) {
            return Err(Error::Config(format!(
                "--out {}: the directory already holds a run; continue it with `--resume {}` or choose another --out",
                path.display(),
                path.display()
            )));
        }
        std::fs::create_dir_all(&path).map_err(|e| Error::io(&path, e))?;
        crate::learn::run::checkpoint::write_atomic(&path.join("config.toml"), cfg.to_toml()?.as_bytes())?;
        Ok(Self::at(path))
    }

    /// Reopen an existing run (for `--resume` and `eval`): metrics are appended.
    pub fn open(path: &Path) -> Result<(Self, TrainConfig)> {
        if !path.is_dir() {
            return Err(Error::Config(format!("{}: no such run directory", path.display())));
        }
        let cfg = TrainConfig::load(&path.join("config.toml"), &[])?;
        Ok((Self::at(path.to_path_buf()), cfg))
    }

    fn at(path: PathBuf) -> Self {
        Self { path, columns: None, earlier_seconds: 0.0, started: std::time::Instant::now(), events: None }
    }

    pub fn checkpoint_path(&self) -> PathBuf {
        self.path.join("checkpoint.bin")
    }

    /// The replay buffer of an off-policy run (`run.save_replay`).
    pub fn replay_path(&self) -> PathBuf {
        self.path.join("replay.bin")
    }

    pub fn metrics_path(&self) -> PathBuf {
        self.path.join("metrics.csv")
    }

    /// Append one row to `metrics.csv`. The columns are the union of every key logged so
    /// far: a key seen for the first time adds a column (the file is rewritten with it, the
    /// earlier rows left empty there); a key a row lacks is left empty in that row. Each row
    /// gets [`TIME_KEY`] too, and goes to the TensorBoard event file as well.
    pub fn log(&mut self, m: &Metrics) -> Result<()> {
        let file = self.metrics_path();
        let exists = file.exists();
        if self.columns.is_none() {
            let old = if exists { Some(read_metrics(&file)?) } else { None };
            self.earlier_seconds = old
                .as_ref()
                .and_then(|m| m.series("global_step", TIME_KEY).last().map(|p| p.1))
                .filter(|t| t.is_finite())
                .unwrap_or(0.0);
            self.columns = Some(old.map(|m| m.columns).unwrap_or_default());
        }
        let mut m = m.clone();
        m.values.push((TIME_KEY, self.earlier_seconds + self.started.elapsed().as_secs_f64()));
        if self.events.is_none() {
            self.events = Some(crate::learn::run::tensorboard::EventWriter::create(&self.path)?);
        }
        if let Some(events) = self.events.as_mut() {
            events.scalars(m.global_step, &m.values)?;
        }
        let m = &m;
        let cols = self.columns.as_mut().unwrap_or_else(|| unreachable!("columns set above"));
        let fresh: Vec<String> = m.values.iter().map(|(k, _)| k.to_string()).filter(|k| !cols.contains(k)).collect();
        let grown = !fresh.is_empty();
        cols.extend(fresh);
        let mut row = format!("{},{}", m.global_step, m.update);
        for c in cols.iter() {
            row.push(',');
            if let Some(v) = m.get(c) {
                row.push_str(&v.to_string());
            }
        }
        row.push('\n');
        let header = format!("{FIRST}{}\n", cols.iter().map(|c| format!(",{c}")).collect::<String>());
        if !exists {
            return crate::learn::run::checkpoint::write_atomic(&file, format!("{header}{row}").as_bytes());
        }
        if grown {
            // Rewrite with the wider header; earlier rows get empty cells for the new keys.
            let old = read_metrics(&file)?;
            let pad = ",".repeat(cols.len() - old.columns.len());
            let mut text = header;
            for line in old.lines {
                text.push_str(&line);
                text.push_str(&pad);
                text.push('\n');
            }
            text.push_str(&row);
            return crate::learn::run::checkpoint::write_atomic(&file, text.as_bytes());
        }
        let mut f = std::fs::OpenOptions::new().append(true).open(&file).map_err(|e| Error::io(&file, e))?;
        f.write_all(row.as_bytes()).map_err(|e| Error::io(&file, e))
    }

    /// Redraw `curve.png` from `metrics.csv`: the return and the env's metric against
    /// decisions, titled with the env, the algorithm and the seed.
    pub fn plot(&self, cfg: &TrainConfig) -> Result<()> {
        let m = read_metrics(&self.metrics_path())?;
        let title = format!("{} · {} · seed {}", cfg.env.env, cfg.algo.name().to_uppercase(), cfg.run.seed);
        let metric = crate::with_env!(cfg.env.env.as_str(), E => <E as crate::Env>::metric_name())?;
        crate::learn::run::plot::write_run_curve(&self.path.join("curve.png"), &title, metric, &m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metric_columns_are_the_union_of_every_key_logged() {
        let dir = std::env::temp_dir().join(format!("gpugym-metrics-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut run = RunDir::at(dir.clone());
        let row = |step, values: Vec<(&'static str, f64)>| Metrics { global_step: step, update: step as usize, values };
        run.log(&row(1, vec![("a", 1.0), ("b", 2.0)])).unwrap();
        run.log(&row(2, vec![("a", 3.0), ("c", 4.5)])).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        run.log(&row(3, vec![("b", 5.0)])).unwrap();
        // Reopened (a resumed run), a new key still widens the file.
        let mut again = RunDir::at(dir.clone());
        again.log(&row(4, vec![("d", 6.0)])).unwrap();
        let text = std::fs::read_to_string(run.metrics_path()).unwrap();
        // Every row has the wall-clock column (the fifth, first seen in row 1); without it:
        let without: Vec<String> = text
            .lines()
            .map(|l| l.split(',').enumerate().filter(|(i, _)| *i != 4).map(|(_, c)| c).collect::<Vec<_>>().join(","))
            .collect();
        assert_eq!(without.join("\n"), "global_step,update,a,b,c,d\n1,1,1,2,,\n2,2,3,,4.5,\n3,3,,5,,\n4,4,,,,6");
        let m = read_metrics(&run.metrics_path()).unwrap();
        assert_eq!(m.columns[2], TIME_KEY);
        // Increasing, and the reopened run goes on from the time already taken (a fresh
        // clock would start near 0 again).
        let t: Vec<f64> = m.series("global_step", TIME_KEY).iter().map(|p| p.1).collect();
        assert!(t.windows(2).all(|w| w[1] >= w[0]) && t[3] >= 0.02, "{t:?}");
        assert_eq!(m.series("update", "c")[1], (2.0, 4.5));
        assert!(m.series("update", "c")[0].1.is_nan());
        // A damaged file is an error naming the file and the line.
        std::fs::write(run.metrics_path(), "global_step,update,a\n1,1,2\n2,2\n").unwrap();
        let e = read_metrics(&run.metrics_path()).err().unwrap().to_string();
        assert!(e.contains("metrics.csv line 3"), "{e}");
        std::fs::write(run.metrics_path(), "global_step,update,a\n1,1,x2\n").unwrap();
        assert!(read_metrics(&run.metrics_path()).err().unwrap().to_string().contains("`x2`"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
