//! Helpers shared by the integration tests.

use gpugym::sim::gpu::GpuContext;
use std::sync::Arc;

/// The GPU context the GPU-path tests run on (a real GPU, or lavapipe in CI), or `None`
/// when there is no adapter: those tests print `SKIPPED` and pass, unless
/// `GPUGYM_REQUIRE_GPU=1` (CI sets it) makes the missing adapter a failure.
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
