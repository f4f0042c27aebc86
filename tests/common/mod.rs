//! Helpers shared by the integration tests.

use gpugym::sim::gpu::GpuContext;
use std::sync::Arc;

/// Every registered env's test variants: (env, `--set` overrides, the frames' gray levels).
#[allow(dead_code)]
pub fn variants() -> impl Iterator<Item = (&'static str, &'static [&'static str], &'static [u8])> {
    gpugym::envs::REGISTRY.iter().flat_map(|i| i.test_variants.iter().map(move |&sets| (i.name, sets, i.gray_levels)))
}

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

    /// `configs/<name>` with `key=value` overrides. `GPUGYM_TEST_SEED=S` in the environment
    /// sets `run.seed = S` before them: `benches/learning_seeds.sh` runs the learning tests
    /// so on other seeds (an explicit `run.seed` in `sets` still wins).
    pub fn config(name: &str, sets: &[&str]) -> TrainConfig {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").join(name);
        let mut all: Vec<String> = Vec::new();
        if let Ok(seed) = std::env::var("GPUGYM_TEST_SEED") {
            let seed: u64 = seed.parse().unwrap_or_else(|_| panic!("GPUGYM_TEST_SEED={seed:?}: expected an integer"));
            all.push(format!("run.seed={seed}"));
        }
        all.extend(sets.iter().map(|s| s.to_string()));
        TrainConfig::load(&path, &all).unwrap()
    }

    /// `configs/<name>` with `key=value` overrides, the error kept (the refusal tests).
    pub fn load(name: &str, sets: &[&str]) -> gpugym::Result<TrainConfig> {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").join(name);
        TrainConfig::load(&path, &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>())
    }

    /// Why opening a trainer for `cfg` fails ("" when it opens).
    pub fn open_error(cfg: &TrainConfig) -> String {
        use gpugym::learn::run::RunDir;
        let dir = tmp("refuse");
        let r = RunDir::create(Some(dir.clone()), cfg).unwrap();
        let e = gpugym::learn::open_trainer(cfg, &r, &device(), &gpugym::learn::SimBackend::cpu(), false).err();
        std::fs::remove_dir_all(&dir).ok();
        e.map(|e| e.to_string()).unwrap_or_default()
    }

    /// A path in the temp dir for this process, removed if it exists.
    pub fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("gpugym-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// Train `cfg` straight through, and again stopped after `split` iterations,
    /// checkpointed and resumed from the checkpoint: the rows of metrics (all but the
    /// timing) must be bit for bit the same. Returns (straight, resumed) at the end.
    pub fn assert_resumes_exactly(
        cfg: &TrainConfig,
        name: &str,
        split: usize,
    ) -> (Box<dyn gpugym::learn::Trainer>, Box<dyn gpugym::learn::Trainer>) {
        use gpugym::learn::run::{Metrics, RunDir};
        use gpugym::learn::{SimBackend, open_trainer, save_checkpoint};
        let mut run = RunDir::create(Some(tmp(name)), cfg).unwrap();
        let sim = SimBackend::cpu();
        let mut a = open_trainer(cfg, &run, &device(), &sim, false).unwrap();
        let mut rows_a = Vec::new();
        while !a.finished() {
            rows_a.push(a.iterate().unwrap());
        }
        let mut b = open_trainer(cfg, &run, &device(), &sim, false).unwrap();
        let mut rows_b = Vec::new();
        for _ in 0..split {
            let m = b.iterate().unwrap();
            run.log(&m).unwrap();
            rows_b.push(m);
        }
        save_checkpoint(b.as_ref(), cfg, &run).unwrap();
        let mut c = open_trainer(cfg, &run, &device(), &sim, true).unwrap();
        assert_eq!((c.iteration(), c.global_step()), (split, b.global_step()));
        while !c.finished() {
            rows_b.push(c.iterate().unwrap());
        }
        let strip = |rows: &[Metrics]| -> Vec<Vec<(&str, u64)>> {
            rows.iter()
                .map(|m| m.values.iter().filter(|(k, _)| *k != "charts/SPS").map(|(k, v)| (*k, v.to_bits())).collect())
                .collect()
        };
        assert_eq!(strip(&rows_a), strip(&rows_b), "{name}: a resumed run is the same run");
        std::fs::remove_dir_all(&run.path).ok();
        (a, c)
    }
}
