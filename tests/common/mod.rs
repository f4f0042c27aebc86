//! Helpers shared by the integration tests.

use gpugym::sim::gpu::GpuContext;
use std::sync::Arc;

/// The GPU context the GPU-path tests run on (a real GPU, or lavapipe in CI), or `None`
/// when there is no adapter: those tests print `SKIPPED` and pass, unless
/// `GPUGYM_REQUIRE_GPU=1` (CI sets it) makes the missing adapter a failure.
#[allow(dead_code)]
pub fn gpu_context() -> Option<Arc<GpuContext>> {
    match GpuContext::new() {
        Ok(ctx) => {
            eprintln!("gpu tests on {}", ctx.describe());
            Some(ctx)
        }
        Err(e) if std::env::var("GPUGYM_REQUIRE_GPU").is_ok_and(|v| v == "1") => panic!("GPUGYM_REQUIRE_GPU=1 but {e}"),
        Err(e) => {
            eprintln!("SKIPPED: no GPU adapter: {e}");
            None
        }
    }
}

/// What the learners' tests share: burn's CPU device, a shipped config with `--set`s, a fresh
/// temporary directory.
#[cfg(feature = "learn")]
#[allow(dead_code)]
pub mod learn {
    use burn::prelude::*;
    use gpugym::learn::config::TrainConfig;

    pub fn device() -> Device {
        Device::flex().autodiff()
    }

    /// `configs/<name>` with `key=value` overrides.
    pub fn config(name: &str, sets: &[&str]) -> TrainConfig {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").join(name);
        TrainConfig::load(&path, &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap()
    }

    /// A path in the temp dir for this process, removed if it exists.
    pub fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("gpugym-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }
}
