//! Throughput measurement shared by `gpugym bench` and the criterion benches.

use crate::envs::ObsMode;
use crate::error::Result;
use crate::render::FRAME_PIXELS;
use crate::sim::VecEnv;
use rand::SeedableRng;
use serde::Serialize;
use std::time::Instant;

/// Action buffers cycled during a benchmark (random actions without timing `rand`).
const ACTION_SETS: usize = 8;

#[derive(Clone, Debug, Serialize)]
pub struct BenchResult {
    pub env: String,
    pub obs: ObsMode,
    pub backend: String,
    pub device: String,
    pub num_envs: usize,
    pub steps: usize,
    /// Outputs copied back to the host after every step.
    pub readback: bool,
    /// "host": random actions uploaded every step; "device": drawn on the device, `steps_per_submit` steps per submission.
    pub actions: &'static str,
    pub seconds: f64,
    /// Instance-steps per second: num_envs * steps / seconds.
    pub steps_per_sec: f64,
    /// Bytes the step writes per instance-step that must reach memory (pixel mode: the new frame).
    pub bytes_written_per_step: usize,
    /// Measured host memory write bandwidth (GB/s), pixel mode only.
    pub write_bandwidth_gbs: Option<f64>,
    /// steps_per_sec / (bandwidth / bytes per step): how close to the memory-write ceiling.
    pub fraction_of_bandwidth: Option<f64>,
    /// Measured host bandwidth (GB/s) of the non-temporal frame writes that a step makes when
    /// the frame rings outgrow the caches, pixel mode only: the ceiling for those frames (the
    /// plain writes of `write_bandwidth_gbs` also read each line first).
    pub stream_bandwidth_gbs: Option<f64>,
    /// steps_per_sec / (stream bandwidth / bytes per step).
    pub fraction_of_stream_bandwidth: Option<f64>,
}

/// Random actions for `env`, `ACTION_SETS` buffers of `[N, action_dim]`.
pub fn random_action_sets(env: &dyn VecEnv, seed: u64) -> Vec<Vec<f32>> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let n = env.num_envs() * env.action_space().dim();
    (0..ACTION_SETS)
        .map(|_| {
            let mut a = vec![0.0; n];
            env.action_space().sample(&mut rng, &mut a);
            a
        })
        .collect()
}

/// How a benchmark drives the batch.
#[derive(Clone, Copy, Debug)]
pub struct BenchMode {
    /// Copy the outputs back after every step (always true on the CPU).
    pub readback: bool,
    /// Draw actions on the device, this many steps per submission (GPU only; 0 = host actions).
    pub device_steps_per_submit: usize,
}

/// Step `env` `warmup + steps` times with random actions and time the last `steps`.
pub fn run(
    env: &mut dyn VecEnv,
    backend: &str,
    steps: usize,
    warmup: usize,
    seed: u64,
    mode: BenchMode,
) -> Result<BenchResult> {
    let k = mode.device_steps_per_submit;
    let device = !mode.readback && k > 0 && env.device().is_some();
    let sets = if device {
        Vec::new()
    } else {
        let floats = env.num_envs() as u128 * env.action_space().dim() as u128;
        crate::memory::check_host_bytes(
            "num_envs",
            "the benchmark's action buffers",
            floats * 4 * ACTION_SETS as u128,
        )?;
        random_action_sets(env, seed)
    };
    if let Some(d) = env.device_mut() {
        d.set_readback(mode.readback);
    }
    let go = |n: usize, env: &mut dyn VecEnv| -> Result<()> {
        match env.device_mut() {
            Some(d) if device => {
                let mut left = n;
                while left > 0 {
                    let chunk = left.min(k);
                    d.step_random(chunk)?;
                    left -= chunk;
                }
            }
            _ => {
                for i in 0..n {
                    env.step(&sets[i % ACTION_SETS])?;
                }
            }
        }
        Ok(())
    };
    let sync = |env: &mut dyn VecEnv| env.device_mut().map_or(Ok(()), |d| d.sync());
    go(warmup, env)?;
    sync(env)?;
    let start = Instant::now();
    go(steps, env)?;
    sync(env)?;
    let seconds = start.elapsed().as_secs_f64().max(1e-9);
    if let Some(d) = env.device_mut() {
        d.set_readback(true);
    }
    let steps_per_sec = (env.num_envs() * steps) as f64 / seconds;
    let pixels = env.obs_mode().pixels();
    let bytes = if pixels { FRAME_PIXELS } else { 0 };
    let probe = pixels && backend == "cpu";
    let bw = if probe { write_bandwidth_gbs() } else { None };
    let stream = if probe { stream_bandwidth_gbs() } else { None };
    let fraction = |gbs: f64| steps_per_sec / (gbs * 1e9 / bytes as f64);
    Ok(BenchResult {
        env: env.env_name().to_string(),
        obs: env.obs_mode(),
        backend: backend.to_string(),
        device: env.describe(),
        num_envs: env.num_envs(),
        steps,
        readback: backend == "cpu" || mode.readback,
        actions: if device { "device" } else { "host" },
        seconds,
        steps_per_sec,
        bytes_written_per_step: bytes,
        write_bandwidth_gbs: bw,
        fraction_of_bandwidth: bw.map(fraction),
        stream_bandwidth_gbs: stream,
        fraction_of_stream_bandwidth: stream.map(fraction),
    })
}

/// Host memory write bandwidth in GB/s: all cores filling a buffer of [`probe_bytes`], best of
/// 5 (`None` where there is not the memory for one).
pub fn write_bandwidth_gbs() -> Option<f64> {
    best_gbs(|c, r| c.fill(r.wrapping_add(1)))
}

/// Host memory bandwidth in GB/s of non-temporal frame writes: all cores writing a buffer of
/// [`probe_bytes`] 4 KiB frame by 4 KiB frame with [`crate::render::raster::stream_frame`],
/// the stores a pixel step makes into rings past the caches, best of 5 (`None` as above).
pub fn stream_bandwidth_gbs() -> Option<f64> {
    use crate::render::raster::{FrameBuf, stream_fence, stream_frame};
    let frame = FrameBuf([1; FRAME_PIXELS]);
    best_gbs(|c, _| {
        for slot in c.chunks_exact_mut(FRAME_PIXELS) {
            stream_frame(&frame, slot);
        }
        stream_fence();
    })
}

/// Bytes of the write probes' buffer: 1 GiB, far past the caches, or where less than twice that
/// is free the largest power of two within half the free memory, down to 64 MiB; `None` below.
pub fn probe_bytes(available: Option<u64>) -> Option<usize> {
    let room = available.map_or(u64::MAX, |a| a / 2);
    let bytes = (1u64 << 30).min(if room == 0 { 0 } else { 1 << room.ilog2() });
    (bytes >= 64 << 20).then_some(bytes as usize)
}

/// GB/s of `write` over a buffer of [`probe_bytes`] in 1 MiB chunks on all cores
/// (`write(chunk, round)`), best of 5 rounds; `None` where the buffer does not fit.
fn best_gbs(write: impl Fn(&mut [u8], u8) + Sync) -> Option<f64> {
    use rayon::prelude::*;
    let mut buf = vec![0u8; probe_bytes(crate::memory::available_bytes())?];
    let mut best = f64::MAX;
    for r in 0..5u8 {
        let t = Instant::now();
        buf.par_chunks_mut(1 << 20).for_each(|c| write(c, r));
        best = best.min(t.elapsed().as_secs_f64());
        std::hint::black_box(&buf);
    }
    Some(buf.len() as f64 / best / 1e9)
}

#[cfg(test)]
mod tests {
    use super::probe_bytes;

    #[test]
    fn the_write_probes_fit_in_the_memory_that_is_free() {
        const MIB: u64 = 1 << 20;
        assert_eq!(probe_bytes(None), Some(1 << 30));
        assert_eq!(probe_bytes(Some(64 << 30)), Some(1 << 30));
        assert_eq!(probe_bytes(Some(1536 * MIB)), Some(512 << 20), "within half of 1.5 GiB");
        assert_eq!(probe_bytes(Some(200 * MIB)), Some(64 << 20));
        assert_eq!(probe_bytes(Some(100 * MIB)), None, "too little free for a buffer past the caches");
        assert_eq!(probe_bytes(Some(0)), None);
    }
}
