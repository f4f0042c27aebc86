//! Evaluation and GIF recording of any [`Policy`], whatever trained it.

use crate::envs::ObsMode;
use crate::error::{Error, Result};
use crate::learn::config::TrainConfig;
use crate::learn::core::device::SimBackend;
use crate::learn::core::dist::Sampling;
use crate::learn::core::obs::read_obs;
use crate::learn::core::policy::Policy;
use crate::sim::VecEnv;
use rand::SeedableRng;
use rand::rngs::StdRng;
use serde::Serialize;
use std::path::Path;

/// The evaluation report (`eval.json`, `gpugym eval --json`).
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    pub env: String,
    /// `deterministic` (the distribution's mode) or `sampled`.
    pub policy: &'static str,
    pub episodes: usize,
    pub mean_return: f64,
    pub std_return: f64,
    pub mean_length: f64,
    /// Fraction of episodes that ran to the step limit (truncated, not terminated).
    pub full_length_rate: f64,
    /// The env's own metric (`hits`, `landings`), if it has one.
    pub metric: Option<&'static str>,
    pub mean_metric: Option<f64>,
    /// Returns of each episode.
    pub returns: Vec<f64>,
}

impl EvalReport {
    /// One line for people: `16 episodes, sampled policy: mean return ... , mean hits 1.20`.
    pub fn summary(&self) -> String {
        format!(
            "{} episodes, {} policy: mean return {:.2} +- {:.2}, mean length {:.1}{}",
            self.episodes,
            self.policy,
            self.mean_return,
            self.std_return,
            self.mean_length,
            self.metric.map(|k| format!(", mean {k} {:.2}", self.mean_metric.unwrap_or(0.0))).unwrap_or_default()
        )
    }

    /// One JSON object for scripts: the report without the per-episode returns, plus
    /// `mean_<metric>`.
    pub fn to_json(&self) -> Result<serde_json::Value> {
        let mut v =
            serde_json::to_value(self).map_err(|e| Error::Learner(format!("the evaluation report as JSON: {e}")))?;
        if let (Some(k), Some(x)) = (self.metric, self.mean_metric) {
            v[format!("mean_{k}")] = serde_json::json!(x);
        }
        if let Some(o) = v.as_object_mut() {
            o.remove("returns");
        }
        Ok(v)
    }
}

/// What seeds the evaluation batch (`^` the run's seed): its instances' episodes.
pub const EVAL_ENV_SEED: u32 = 0x5EED_E7A1;
/// What seeds a sampled evaluation's action RNG (`^` the run's seed).
pub const EVAL_SAMPLE_SEED: u64 = 0xE7A1_5A3D;

/// The config's env with `run.eval_set` applied.
pub fn eval_config(cfg: &TrainConfig) -> Result<TrainConfig> {
    let mut eval_cfg = cfg.clone();
    for s in &cfg.run.eval_set {
        eval_cfg.env.set(s)?;
    }
    Ok(eval_cfg)
}

/// The evaluation env must offer the policy what it was trained on.
fn same_spaces(cfg: &TrainConfig, eval: &dyn VecEnv, sim: &SimBackend) -> Result<()> {
    let train = sim.make(&cfg.env, 1, 0)?;
    let (t, e) = (train.spec(), eval.spec());
    if (t.obs_dim, &t.space, t.batch.obs, &t.scalar_names) != (e.obs_dim, &e.space, e.batch.obs, &e.scalar_names) {
        return Err(Error::invalid(
            "run.eval_set",
            format!(
                "{:?} changes the env's spaces (observation {:?} {} floats, actions {} in training; {:?} {}, {} here); \
                 the policy takes only what it was trained on",
                cfg.run.eval_set,
                t.batch.obs,
                t.obs_dim,
                t.space.describe(),
                e.batch.obs,
                e.obs_dim,
                e.space.describe()
            ),
        ));
    }
    Ok(())
}

/// Run `policy` for `episodes` episodes (one per instance, on `run.eval_set`'s env): its mode,
/// or with `sampled` samples from it as in training (CleanRL's evaluation scripts sample),
/// seeded from the run's seed, so repeatable.
pub fn evaluate(
    policy: &dyn Policy,
    cfg: &TrainConfig,
    sim: &SimBackend,
    episodes: usize,
    sampled: bool,
) -> Result<EvalReport> {
    if episodes == 0 {
        return Err(Error::invalid("episodes", "0; expected >= 1"));
    }
    let eval_cfg = eval_config(cfg)?;
    let mut env = sim.make(&eval_cfg.env, episodes, (cfg.run.seed as u32) ^ EVAL_ENV_SEED)?;
    same_spaces(cfg, env.as_ref(), sim)?;
    let limit = env.max_episode_steps();
    let metric = env.metric_name();
    let mut rng = sampled.then(|| StdRng::seed_from_u64(cfg.run.seed ^ EVAL_SAMPLE_SEED));
    let n = env.num_envs();
    env.reset()?;
    let mut result: Vec<Option<(f64, u32, f64)>> = vec![None; n];
    let mut obs = Vec::new();
    for _ in 0..limit as usize + 1 {
        read_obs(env.as_ref(), &mut obs)?;
        let mode = match rng.as_mut() {
            Some(r) => Sampling::Sample(r),
            None => Sampling::Mode,
        };
        let a = policy.act(&obs, n, mode)?;
        env.step(&a)?;
        for ep in env.episodes() {
            result[ep.env_index].get_or_insert((ep.ret as f64, ep.length, ep.metric as f64));
        }
        if result.iter().all(Option::is_some) {
            break;
        }
    }
    let res: Vec<(f64, u32, f64)> = result.into_iter().flatten().collect();
    let k = res.len().max(1) as f64;
    let mean_return = res.iter().map(|r| r.0).sum::<f64>() / k;
    let std_return = (res.iter().map(|r| (r.0 - mean_return).powi(2)).sum::<f64>() / k).sqrt();
    Ok(EvalReport {
        env: cfg.env.env.clone(),
        policy: if sampled { "sampled" } else { "deterministic" },
        episodes: res.len(),
        mean_return,
        std_return,
        mean_length: res.iter().map(|r| r.1 as f64).sum::<f64>() / k,
        full_length_rate: res.iter().filter(|r| r.1 >= limit).count() as f64 / k,
        metric,
        mean_metric: metric.map(|_| res.iter().map(|r| r.2).sum::<f64>() / k),
        returns: res.iter().map(|r| r.0).collect(),
    })
}

/// Write an animated GIF of `episodes` episodes of `policy` (its mode, or with `sampled`
/// seeded samples) from the 64x64 frames the env renders, scaled by `scale`, at most
/// `max_frames` frames (every k-th frame of long episodes). A state-observation policy
/// drives a state batch while a pixel batch of the same seed takes the same actions: same
/// keys, same episode, frames to watch. Returns the number of frames written.
#[allow(clippy::too_many_arguments)]
pub fn record_gif(
    policy: &dyn Policy,
    cfg: &TrainConfig,
    path: &Path,
    episodes: usize,
    scale: usize,
    max_frames: usize,
    sampled: bool,
) -> Result<usize> {
    use crate::render::FRAME_PIXELS;
    if episodes == 0 {
        return Err(Error::invalid("gif episodes", "0; expected >= 1"));
    }
    let eval_cfg = eval_config(cfg)?;
    let seed = (cfg.run.seed as u32) ^ 0x61F0;
    let mut pixel_cfg = eval_cfg.env.clone();
    pixel_cfg.obs = Some(ObsMode::Pixels);
    let mut view = crate::sim::make_cpu(&pixel_cfg, 1, seed)?;
    let mut driver = if eval_cfg.env.obs_mode() == ObsMode::Pixels {
        None
    } else {
        Some(crate::sim::make_cpu(&eval_cfg.env, 1, seed)?)
    };
    let stride = (view.max_episode_steps() as usize * episodes).div_ceil(max_frames.max(1)).max(1);
    let mut frames: Vec<Vec<u8>> = Vec::new();
    let mut stack = vec![0u8; 4 * FRAME_PIXELS];
    let (mut done, mut t) = (0, 0usize);
    let mut rng = StdRng::seed_from_u64(cfg.run.seed ^ 0x61F0_5A3D);
    while done < episodes {
        view.pixels_into(&mut stack)?;
        if t % stride == 0 {
            frames.push(stack[3 * FRAME_PIXELS..].to_vec());
        }
        let obs: Vec<f32> = match &driver {
            Some(d) => {
                let mut o = Vec::new();
                read_obs(d.as_ref(), &mut o)?;
                o
            }
            None => stack.iter().map(|&p| p as f32).collect(),
        };
        let mode = if sampled { Sampling::Sample(&mut rng) } else { Sampling::Mode };
        let a = policy.act(&obs, 1, mode)?;
        view.step(&a)?;
        if let Some(d) = driver.as_mut() {
            d.step(&a)?;
        }
        done += (view.terminated()[0] | view.truncated()[0]) as usize;
        t += 1;
    }
    write_gif(path, &frames, scale)?;
    Ok(frames.len())
}

/// 64x64 gray frames as an endless animated GIF, each pixel a `scale` x `scale` block.
fn write_gif(path: &Path, frames: &[Vec<u8>], scale: usize) -> Result<()> {
    use crate::render::FRAME_SIDE;
    let side = FRAME_SIDE * scale.clamp(1, 16);
    let palette: Vec<u8> = (0..=255u8).flat_map(|g| [g, g, g]).collect();
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let gif_err = |e: gif::EncodingError| Error::Config(format!("writing {}: {e}", path.display()));
    let mut enc =
        gif::Encoder::new(std::io::BufWriter::new(file), side as u16, side as u16, &palette).map_err(gif_err)?;
    enc.set_repeat(gif::Repeat::Infinite).map_err(gif_err)?;
    let k = side / FRAME_SIDE;
    for f in frames {
        let mut px = vec![0u8; side * side];
        for (i, p) in px.iter_mut().enumerate() {
            *p = f[(i / side / k) * FRAME_SIDE + (i % side) / k];
        }
        let mut frame = gif::Frame {
            width: side as u16,
            height: side as u16,
            buffer: std::borrow::Cow::Owned(px),
            delay: 3,
            ..Default::default()
        };
        frame.dispose = gif::DisposalMethod::Keep;
        enc.write_frame(&frame).map_err(gif_err)?;
    }
    Ok(())
}
