//! The teacher of `[ppo.distill]`: an on-policy state policy restored from its run directory
//! (or trained first from its config), labelling the pixel student's observations with its
//! action distribution from the env's state at the same step.

use crate::config::EnvConfig;
use crate::envs::{ActionSpace, ObsMode};
use crate::error::{Error, Result};
use crate::learn::config::TrainConfig;
use crate::learn::core::device::SimBackend;
use crate::learn::ppo::Ppo;
use crate::learn::ppo::policy::{Infer, log_std};
use crate::learn::run::RunDir;
use crate::learn::trainer::read_checkpoint;
use burn::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

const KEY: &str = "ppo.distill.teacher";

/// A restored teacher: its network on the host, for labelling whole rollouts.
pub struct Teacher {
    infer: Infer,
    /// A Gaussian teacher's log std per component.
    pub log_std: Option<Vec<f32>>,
    state_dim: usize,
    device: Device,
}

/// What the student is, that its teacher must agree with.
pub struct Student<'a> {
    pub env: &'a EnvConfig,
    pub action_space: &'a ActionSpace,
    pub state_dim: usize,
    pub seed: u64,
}

impl Teacher {
    /// The teacher `teacher` names for a student whose run directory is `home`: a run
    /// directory as it is, or a config (`*.toml`) trained into `home/teacher` first (or
    /// trained on from there until its budget is spent, after an interruption). Returns
    /// it with a line saying which it is.
    pub fn prepare(teacher: &str, student: &Student<'_>, home: &Path) -> Result<(Self, String)> {
        let given = PathBuf::from(teacher);
        if given.extension().is_some_and(|e| e == "toml") {
            let dir = home.join("teacher");
            let started = Instant::now();
            let updates = train_teacher(&given, student.seed, &dir)?;
            let t = Self::open(student, &dir)?;
            let secs = started.elapsed().as_secs_f64();
            // The config as the working directory sees it (a config file's teacher path was
            // made absolute when it was loaded).
            let cwd = std::env::current_dir().unwrap_or_default();
            let shown = given.strip_prefix(&cwd).unwrap_or(&given);
            let what = format!(
                "distillation teacher: {} in {} ({updates} updates, {secs:.1} s)",
                shown.display(),
                dir.display()
            );
            return Ok((t, what));
        }
        let t = Self::open(student, &given)?;
        Ok((t, format!("distillation teacher: {}", given.display())))
    }

    /// The teacher in run directory `dir`, checked against `student`: an on-policy run on
    /// the same env, observing its state, with the same action space.
    pub fn open(student: &Student<'_>, dir: &Path) -> Result<Self> {
        let bad = |m: String| Error::invalid(KEY, format!("{}: {m}", dir.display()));
        let (run, cfg) = RunDir::open(dir).map_err(|e| bad(e.to_string()))?;
        if cfg.algo.on_policy().is_none() {
            return Err(bad(format!(
                "trained by `{}`; a teacher is a ppo, a2c or reinforce run (an actor-critic)",
                cfg.algo.name()
            )));
        }
        let (t, s) = (&cfg.env, student.env);
        if t.env != s.env {
            return Err(bad(format!("trained on `{}`, the student on `{}`; expected the same env", t.env, s.env)));
        }
        let ck = read_checkpoint(&cfg, &run).map_err(|e| bad(e.to_string()))?;
        let device = Device::flex().autodiff();
        let ppo = Ppo::open(&cfg, &SimBackend::cpu(), &device, Some(&ck)).map_err(|e| bad(e.to_string()))?;
        if ppo.env.obs_mode() != ObsMode::State {
            return Err(bad(format!(
                "observes {:?}; a teacher observes the env's state (env.obs = \"state\")",
                ppo.env.obs_mode().name()
            )));
        }
        if ppo.env.action_space() != student.action_space {
            return Err(bad(format!(
                "acts in {:?}, the student in {:?}; expected the same action space",
                ppo.env.action_space(),
                student.action_space
            )));
        }
        if ppo.env.obs_dim() != student.state_dim {
            return Err(bad(format!(
                "observes {} state floats, the student's env {}",
                ppo.env.obs_dim(),
                student.state_dim
            )));
        }
        for (field, tv, sv) in [
            ("preset", format!("{:?}", t.preset), format!("{:?}", s.preset)),
            ("action_repeat", format!("{}", t.action_repeat.unwrap_or(1)), format!("{}", s.action_repeat.unwrap_or(1))),
            ("params", format!("{}", t.params), format!("{}", s.params)),
        ] {
            if tv != sv {
                return Err(bad(format!(
                    "its env.{field} is {tv:?}, the student's {sv:?}; expected the same env, observed otherwise"
                )));
            }
        }
        Ok(Self {
            infer: Infer::new(&ppo.model)?,
            log_std: log_std(&ppo.model)?,
            state_dim: ppo.env.obs_dim(),
            device: Device::flex(),
        })
    }

    /// The teacher's policy outputs (logits or means) `[n, outputs]` for `n` states `[n,
    /// state_dim]`.
    pub fn outputs(&self, states: &[f32], n: usize) -> Result<Vec<f32>> {
        if states.len() != n * self.state_dim {
            return Err(Error::invalid(
                "teacher states",
                format!("{} floats; expected {n} x {}", states.len(), self.state_dim),
            ));
        }
        Ok(self.infer.forward(states, n, self.state_dim, &self.device)?.0)
    }
}

/// Train the teacher config at `path` into `dir` with the student's `seed`, or on from its
/// checkpoint there; returns its updates.
fn train_teacher(path: &Path, seed: u64, dir: &Path) -> Result<usize> {
    let bad = |m: String| Error::invalid(KEY, format!("{}: {m}", path.display()));
    let device = Device::flex().autodiff();
    let sim = SimBackend::cpu();
    let (mut run, cfg, resume) = if dir.join("checkpoint.bin").exists() {
        let (run, cfg) = RunDir::open(dir)?;
        (run, cfg, true)
    } else {
        let seed_set = format!("run.seed={seed}");
        let cfg = TrainConfig::load(path, &[seed_set]).map_err(|e| bad(e.to_string()))?;
        if cfg.algo.on_policy().is_none() {
            return Err(bad(format!(
                "trains with `{}`; a teacher is a ppo, a2c or reinforce run (an actor-critic)",
                cfg.algo.name()
            )));
        }
        (RunDir::create(Some(dir.to_path_buf()), &cfg)?, cfg, false)
    };
    let mut trainer = crate::learn::open_trainer(&cfg, &run, &device, &sim, resume)?;
    if !trainer.finished() {
        crate::learn::train(trainer.as_mut(), &cfg, &mut run, |_| {})?;
    }
    Ok(trainer.iteration())
}
