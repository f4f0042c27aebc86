//! Run directories: the resolved config, `metrics.csv`, and one checkpoint file written
//! atomically (a temp file, then a rename), so a run stopped at any moment keeps its last
//! complete checkpoint.
//!
//! ```text
//! runs/<env>-<unix time>/
//!   config.toml      the resolved TrainConfig
//!   metrics.csv      global_step, update, then one column per metric key
//!   curve.png        episodic return against steps, redrawn at every checkpoint
//!   checkpoint.bin   "GPUGYMCK", then three length-prefixed parts: JSON state, model, optimizer
//! ```

use super::ppo::{Metrics, PpoConfig};
use crate::config::EnvConfig;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Run-level settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Seeds the env batch, the network init and the action sampler.
    pub seed: u64,
    /// Episodes of the deterministic evaluation at the end.
    pub eval_episodes: usize,
    /// Write a checkpoint every this many updates (and at the end).
    pub checkpoint_every: usize,
    /// Env overrides for evaluation (`params.crash_penalty=0`, `preset=source`): train on a
    /// shaped or randomised task, measure on the reference one.
    pub eval_set: Vec<String>,
    /// Overrides (`ppo.num_envs=256`) applied when the simulator runs on a hardware GPU, so
    /// that one config is sized for 2 CPU cores and scales up where a GPU is. The run
    /// directory's `config.toml` holds the values after they were applied.
    pub gpu_set: Vec<String>,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self { seed: 1, eval_episodes: 100, checkpoint_every: 10, eval_set: Vec::new(), gpu_set: Vec::new() }
    }
}

/// What `gpugym train --config` reads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub env: EnvConfig,
    #[serde(default)]
    pub ppo: PpoConfig,
    #[serde(default)]
    pub run: RunConfig,
}

impl TrainConfig {
    /// Parse TOML, apply `key=value` overrides by dotted path (`ppo.learning_rate=1e-3`,
    /// `env.params.gravity=9.81`, `run.seed=3`), and check every key.
    pub fn from_toml(text: &str, sets: &[String]) -> Result<Self> {
        let mut table: toml::Table = toml::from_str(text).map_err(|e| Error::Config(e.message().to_string()))?;
        for s in sets {
            let (key, raw) = s.split_once('=').ok_or_else(|| Error::invalid(s, "expected key=value"))?;
            let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {}", raw.trim()))
                .ok()
                .and_then(|mut t| t.remove("v"))
                .unwrap_or_else(|| toml::Value::String(raw.trim().to_string()));
            let parts: Vec<&str> = key.trim().split('.').collect();
            let mut at = &mut table;
            for p in &parts[..parts.len() - 1] {
                at = at
                    .entry(p.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                    .as_table_mut()
                    .ok_or_else(|| Error::invalid(key, format!("`{p}` is not a table")))?;
            }
            at.insert(parts[parts.len() - 1].to_string(), value);
        }
        let cfg: TrainConfig = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| Error::Config(e.message().to_string()))?;
        crate::envs::info(&cfg.env.env)?;
        cfg.ppo.validate()?;
        if cfg.run.eval_episodes == 0 {
            return Err(Error::invalid("run.eval_episodes", "0; expected >= 1"));
        }
        Ok(cfg)
    }

    /// Apply `run.gpu_set` (and empty it, so that a resumed run does not apply it twice).
    pub fn apply_gpu_set(&mut self) -> Result<()> {
        if self.run.gpu_set.is_empty() {
            return Ok(());
        }
        let sets = std::mem::take(&mut self.run.gpu_set);
        *self = Self::from_toml(&self.to_toml(), &sets).map_err(|e| Error::Config(format!("run.gpu_set: {e}")))?;
        Ok(())
    }

    pub fn load(path: &Path, sets: &[String]) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
        Self::from_toml(&text, sets).map_err(|e| match e {
            Error::Config(m) => Error::Config(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io { path: path.display().to_string(), source }
}

/// Write `bytes` to `path` atomically: a sibling temp file, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    let mut f = std::fs::File::create(&tmp).map_err(io(&tmp))?;
    f.write_all(bytes).map_err(io(&tmp))?;
    f.sync_all().map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// The learner state a checkpoint restores besides the weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointState {
    pub update: usize,
    pub global_step: u64,
    /// The per-update sampler RNG is derived from (seed, update): this is all of its state.
    pub seed: u64,
    /// Moments of the discounted return (`ppo.norm_reward`); absent in older checkpoints.
    #[serde(default)]
    pub return_rms: Option<crate::learn::ppo::RunningMeanStd>,
}

const MAGIC: &[u8; 8] = b"GPUGYMCK";

/// Pack a checkpoint: magic, then (u64 length, bytes) for state JSON, model, optimizer.
pub fn pack_checkpoint(state: &CheckpointState, model: &[u8], optim: &[u8]) -> Vec<u8> {
    let json = serde_json::to_vec(state).unwrap_or_default();
    let mut out = MAGIC.to_vec();
    for part in [&json[..], model, optim] {
        out.extend_from_slice(&(part.len() as u64).to_le_bytes());
        out.extend_from_slice(part);
    }
    out
}

/// Unpack what [`pack_checkpoint`] wrote; a truncated or foreign file is an error.
pub fn unpack_checkpoint(bytes: &[u8], path: &Path) -> Result<(CheckpointState, Vec<u8>, Vec<u8>)> {
    let bad = |why: &str| Error::Config(format!("{}: not a gpugym checkpoint ({why})", path.display()));
    if bytes.len() < 8 || &bytes[..8] != MAGIC {
        return Err(bad("wrong magic"));
    }
    let mut at = 8;
    let mut parts = Vec::new();
    for _ in 0..3 {
        let len = bytes.get(at..at + 8).ok_or_else(|| bad("truncated"))?;
        let len = u64::from_le_bytes(len.try_into().unwrap_or([0; 8])) as usize;
        at += 8;
        parts.push(bytes.get(at..at + len).ok_or_else(|| bad("truncated"))?.to_vec());
        at += len;
    }
    let state: CheckpointState = serde_json::from_slice(&parts[0]).map_err(|e| bad(&e.to_string()))?;
    let optim = parts.pop().unwrap_or_default();
    let model = parts.pop().unwrap_or_default();
    Ok((state, model, optim))
}

/// A run directory being written.
pub struct RunDir {
    pub path: PathBuf,
    columns: Option<Vec<&'static str>>,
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
        std::fs::create_dir_all(&path).map_err(io(&path))?;
        write_atomic(&path.join("config.toml"), cfg.to_toml().as_bytes())?;
        Ok(Self { path, columns: None })
    }

    /// Reopen an existing run (for `--resume`): metrics are appended.
    pub fn open(path: &Path) -> Result<(Self, TrainConfig)> {
        let cfg = TrainConfig::load(&path.join("config.toml"), &[])?;
        Ok((Self { path: path.to_path_buf(), columns: None }, cfg))
    }

    pub fn checkpoint_path(&self) -> PathBuf {
        self.path.join("checkpoint.bin")
    }

    /// Append one row to `metrics.csv` (header first when the file is new).
    pub fn log(&mut self, m: &Metrics) -> Result<()> {
        let file = self.path.join("metrics.csv");
        let new = !file.exists();
        let cols = self.columns.get_or_insert_with(|| m.values.iter().map(|(k, _)| *k).collect());
        let mut f = std::fs::OpenOptions::new().create(true).append(true).open(&file).map_err(io(&file))?;
        let mut line = String::new();
        if new {
            line.push_str("global_step,update");
            for c in cols.iter() {
                line.push(',');
                line.push_str(c);
            }
            line.push('\n');
        }
        line.push_str(&format!("{},{}", m.global_step, m.update));
        for c in cols.iter() {
            line.push_str(&format!(",{}", m.get(c).unwrap_or(f64::NAN)));
        }
        line.push('\n');
        f.write_all(line.as_bytes()).map_err(io(&file))
    }
}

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
    write_atomic(path, &bytes)
}

impl RunDir {
    /// Redraw `curve.png` (episodic return against steps) from `metrics.csv`.
    pub fn plot(&self) -> Result<()> {
        let file = self.path.join("metrics.csv");
        let text = std::fs::read_to_string(&file).map_err(io(&file))?;
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
        let col = header.iter().position(|h| *h == "charts/episodic_return").unwrap_or(usize::MAX);
        let pts: Vec<(f64, f64)> = lines
            .filter_map(|l| {
                let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect();
                Some((*v.first()?, *v.get(col)?))
            })
            .collect();
        write_curve(&self.path.join("curve.png"), &pts)
    }
}
