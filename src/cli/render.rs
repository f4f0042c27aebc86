//! `gpugym render`: a strip of the 64x64 frames an agent sees under random actions.

use super::{EnvArgs, gpu_for};
use anyhow::{Context, Result, bail};
use clap::Args;
use gpugym::envs::ObsMode;
use gpugym::render::{FRAME_PIXELS, FRAME_SIDE};
use gpugym::sim::{Backend, VecEnv};
use rand::SeedableRng;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct RenderArgs {
    #[command(flatten)]
    env: EnvArgs,
    #[arg(long, default_value_t = 0)]
    seed: u32,
    /// Frames after the first.
    #[arg(long, default_value_t = 7)]
    steps: usize,
    /// Pixel scale of the PNG.
    #[arg(long, default_value_t = 2)]
    scale: usize,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, value_enum, default_value = "auto")]
    backend: Backend,
}

pub fn run(a: RenderArgs) -> Result<()> {
    let RenderArgs { env, seed, steps, scale, out, backend } = a;
    let mut cfg = env.resolve()?;
    if !(1..=16).contains(&scale) {
        bail!("--scale {scale}: expected 1..=16");
    }
    if steps > 4096 {
        bail!("--steps {steps}: expected at most 4096 frames in one strip");
    }
    cfg.obs = Some(ObsMode::Pixels);
    let ctx = gpu_for(backend)?;
    let on = if ctx.is_some() { Backend::Gpu } else { Backend::Cpu };
    let (mut env, _) = gpugym::sim::make(&cfg, 1, seed, on, ctx)?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed as u64);
    let mut frames = vec![newest_frame(env.as_ref())?];
    let mut a = vec![0.0; env.action_space().dim()];
    for _ in 0..steps {
        env.action_space().sample(&mut rng, &mut a);
        env.step(&a)?;
        frames.push(newest_frame(env.as_ref())?);
    }
    write_strip(&frames, scale, &out)?;
    eprintln!("wrote {} frames of {} to {}", frames.len(), cfg.env, out.display());
    Ok(())
}

/// The newest 64x64 frame of instance 0.
fn newest_frame(env: &dyn VecEnv) -> Result<Vec<u8>> {
    let mut stack = vec![0u8; 4 * FRAME_PIXELS];
    env.pixels_into(&mut stack)?;
    Ok(stack[3 * FRAME_PIXELS..].to_vec())
}

/// Frames side by side, each scaled by `scale`, with a 2-pixel gray gap.
fn write_strip(frames: &[Vec<u8>], scale: usize, out: &Path) -> Result<()> {
    let side = FRAME_SIDE * scale;
    let gap = 2;
    let w = frames.len() * (side + gap) - gap;
    let mut img = vec![96u8; w * side];
    for (k, f) in frames.iter().enumerate() {
        for y in 0..side {
            for x in 0..side {
                img[y * w + k * (side + gap) + x] = f[(y / scale) * FRAME_SIDE + x / scale];
            }
        }
    }
    let file = std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, side as u32);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(&img)?;
    Ok(())
}
