//! PPO (Schulman et al. 2017), as CleanRL's `ppo.py` / `ppo_continuous_action.py` write it,
//! read top to bottom in [`Ppo::iterate`]: a rollout into preallocated `[steps, envs, ...]`
//! storage ([`rollout`]), GAE as an explicit reversed loop, shuffled minibatch epochs of the
//! clipped surrogate, logging under CleanRL's metric keys. Hyperparameters in [`config`],
//! inference outside the update in [`policy`].
//!
//! Choices that differ from CleanRL, each on purpose:
//! - truncated episodes are bootstrapped from the value of their final observation,
//!   `r += gamma V(s_final)` (SB3's `OnPolicyAlgorithm.collect_rollouts`);
//! - continuous actions are sampled from the diagonal Gaussian, stored unclipped, and
//!   *clipped* to the Box before they reach the env (as CleanRL's `ClipAction` wrapper);
//! - gradient clipping is by the *global* norm over all parameters (PyTorch's
//!   `clip_grad_norm_`), not burn's per-tensor clipping;
//! - two options, off by default: reward normalisation (SB3's `VecNormalize`) and UNREAL's
//!   auxiliary reward prediction on the pixel torso; besides, a privileged state head on the
//!   pixel torso and the entropy coefficient annealed to 0.
//!
//! A2C and REINFORCE are this learner with their own tables (`config::a2c`,
//! `config::reinforce`, mapped onto [`PpoConfig`] with [`OnPolicy`] saying which): one
//! gradient step per rollout; A2C with RMSprop, REINFORCE on the Monte-Carlo returns of the
//! episodes that ended in the rollout ([`monte_carlo`]).

use crate::learn::config::ppo as config;
pub mod fused;
pub mod nets;
pub mod policy;
pub mod rollout;
pub mod teacher;

pub use config::{OnPolicy, PpoConfig};
pub use rollout::{RolloutLog, RolloutMode};

use crate::config::EnvConfig;
use crate::envs::ObsMode;
use crate::error::{Error, Result};
use crate::learn::config::TrainConfig;
use crate::learn::core::device::SimBackend;
use crate::learn::core::dist::ActionDist;
use crate::learn::core::obs::obs_len;
use crate::learn::core::optim::clip_global_norm;
use crate::learn::core::policy::Policy;
use crate::learn::core::seed::iteration_rng;
use crate::learn::core::stats::{RunningMeanStd, episode_charts};
use crate::learn::offpolicy::augment;
use crate::learn::ppo::nets::ActorCritic;
use crate::learn::run::checkpoint::{
    Checkpoint, LearnerState, load_module, load_optimizer, module_bytes, optimizer_part,
};
use crate::learn::run::{Metrics, RunDir};
use crate::learn::trainer::{Trainer, read_checkpoint};
use crate::sim::VecEnv;
use fused::{FusedActorCritic, LossCfg};

use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use policy::{ActorCriticPolicy, Infer};
use rand::{RngExt, rngs::StdRng};
use rayon::prelude::*;
use rollout::{Loop, Rollout, rows};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The training state: model, optimiser, the env batch and the step counters.
pub struct Ppo {
    pub cfg: PpoConfig,
    pub device: Device,
    pub model: ActorCritic,
    pub optim: ModuleOptimizer,
    /// The fused update's flat copy of `model` with its Adam state (`ppo.fused` where it
    /// applies); `model` is written back after every update. `None`: burn's `optim` trains.
    pub fused: Option<FusedActorCritic>,
    pub env: Box<dyn VecEnv>,
    pub seed: u64,
    pub update: usize,
    pub global_step: u64,
    /// Running moments of the discounted return (`norm_reward`), kept in checkpoints.
    pub return_rms: RunningMeanStd,
    dist: ActionDist,
    /// Per instance discounted return so far (`norm_reward`).
    disc_return: Vec<f64>,
    /// Per instance the (normalised) reward of its last step: the auxiliary target of the
    /// current observation.
    last_reward: Vec<f32>,
    /// Per instance whether its last step ended an episode (CleanRL's `next_done`).
    done: Vec<f32>,
    /// The rollout mode with its state (current observations, device pipelines).
    rollout_loop: Loop,
    last_rollout: RolloutLog,
    /// `[ppo.distill]`'s teacher, loaded before the first update of a training run.
    teacher: Option<teacher::Teacher>,
    /// The run directory (`learn::open_trainer` sets it): where a teacher config trains.
    home: Option<std::path::PathBuf>,
    /// The env config the batch was made from (`Ppo::open`), that a teacher's must match.
    env_cfg: Option<EnvConfig>,
}

/// PPO's part of a checkpoint besides the weights: the per-update sampler RNG is derived
/// from (seed, update), so the counters are all of its state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct PpoState {
    update: usize,
    global_step: u64,
    seed: u64,
    return_rms: RunningMeanStd,
}

/// What an update trains on: per rollout row the advantage and the return, and the rows
/// that train (all of them but for REINFORCE).
struct Targets<'a> {
    adv: &'a [f32],
    ret: &'a [f32],
    used: &'a [usize],
    /// The teacher's outputs per rollout row, and the distillation weight (empty, 0: off).
    teacher: &'a [f32],
    distill_coef: f32,
}

/// What one update's epochs measured.
struct UpdateStats {
    pg_loss: f32,
    v_loss: f32,
    entropy: f32,
    approx_kl: f32,
    clipfrac: f32,
    aux_loss: f32,
    aux_state_loss: f32,
    distill_kl: f32,
}

impl Ppo {
    /// A fresh learner on `device` (an autodiff device) for the batch `env`.
    pub fn new(mut cfg: PpoConfig, env: Box<dyn VecEnv>, device: Device, seed: u64) -> Result<Self> {
        // A2C's and REINFORCE's settings were checked by their own tables, naming their keys.
        if cfg.algo == OnPolicy::Ppo {
            cfg.validate()?;
        }
        // A distillation weight of 0 is no distillation: no teacher, no state read.
        if cfg.distill.as_ref().is_some_and(|d| d.coef == 0.0) {
            cfg.distill = None;
        }
        let table = cfg.algo.table();
        if env.num_envs() != cfg.num_envs {
            return Err(Error::invalid(
                format!("{table}.num_envs"),
                format!("{} but the env batch has {}", cfg.num_envs, env.num_envs()),
            ));
        }
        // Monte-Carlo returns need whole episodes: every instance ends one in every rollout.
        if matches!(cfg.algo, OnPolicy::Reinforce { .. }) && cfg.num_steps < env.max_episode_steps() as usize {
            return Err(Error::invalid(
                "reinforce.num_steps",
                format!(
                    "{}; expected at least the env's max_episode_steps ({}), so that every rollout ends an episode per instance",
                    cfg.num_steps,
                    env.max_episode_steps()
                ),
            ));
        }
        let space = env.action_space().clone();
        let dist = ActionDist::new(&space);
        let pixels = env.obs_mode().pixels().then_some(cfg.cnn);
        // The auxiliary heads read a CNN torso's features.
        for (key, coef, head) in [
            (
                "ppo.aux_reward_coef",
                cfg.aux_reward_coef,
                "the auxiliary head needs pixel observations (a shared CNN torso)",
            ),
            (
                "ppo.aux_state_coef",
                cfg.aux_state_coef,
                "the privileged state head needs pixel observations (state policies observe the state)",
            ),
        ] {
            if coef > 0.0 && pixels.is_none() {
                return Err(Error::invalid(key, format!("{coef}; {head}, expected 0")));
            }
        }
        if cfg.distill.is_some() && pixels.is_none() {
            return Err(Error::invalid(
                "ppo.distill",
                "the student observes the env's state; distillation trains a pixel policy (env.obs = \"pixels\" or \"pixels+state\") from a state teacher",
            ));
        }
        if cfg.random_shift > 0 && env.obs_mode() == ObsMode::Hybrid {
            return Err(Error::invalid(
                format!("{table}.random_shift"),
                format!(
                    "{}; it shifts pixel stacks alone, not env.obs = \"pixels+state\"'s rows, expected 0",
                    cfg.random_shift
                ),
            ));
        }
        if cfg.random_shift > 0 && pixels.is_none() {
            return Err(Error::invalid(
                format!("{table}.random_shift"),
                format!("{}; it shifts pixel stacks, and the observations are states, expected 0", cfg.random_shift),
            ));
        }
        // The rollout storage, `[num_steps, num_envs, ...]` on the host: observations (unless
        // they stay on a GPU), actions, the privileged state targets, and six floats per step
        // (log-prob, reward, done, value, auxiliary target, advantage), sized before anything
        // is allocated.
        let obs_floats = if env.device().is_some() { 0 } else { obs_len(env.as_ref()) };
        let state_floats = if cfg.reads_state() { env.obs_dim() } else { 0 };
        let teacher_floats = if cfg.distill.is_some() { dist.outputs() } else { 0 };
        let per_step = 4 * (obs_floats + state_floats + teacher_floats + dist.action_dim() + 6) as u128;
        crate::memory::check_host_bytes(
            &format!("{table}.num_steps"),
            &format!("a rollout of {} steps x {} envs", cfg.num_steps, cfg.num_envs),
            per_step * cfg.num_steps as u128 * cfg.num_envs as u128,
        )?;
        let model = ActorCritic::seeded(seed, &device, |d| {
            let (od, k) = (env.obs_dim(), env.scalar_dim());
            let m = ActorCritic::hybrid(od, &cfg.hidden, dist.outputs(), !space.is_discrete(), pixels, k, d);
            let m = if cfg.aux_reward_coef > 0.0 { m.with_aux_head(d) } else { m };
            let m = if cfg.aux_state_coef > 0.0 { m.with_state_head(env.obs_dim(), d) } else { m };
            if cfg.share_features_extractor { m } else { m.with_critic_torso(d) }
        });
        let optim = cfg.optimizer.burn();
        let fused = if cfg.fused && fused::applies(&model) {
            Some(FusedActorCritic::new(&model, dist.clone(), cfg.optimizer)?)
        } else {
            None
        };
        let n = cfg.num_envs;
        let mut ppo = Self {
            cfg,
            device,
            model,
            optim,
            fused,
            env,
            seed,
            update: 0,
            global_step: 0,
            return_rms: RunningMeanStd::default(),
            dist,
            disc_return: vec![0.0; n],
            last_reward: vec![0.0; n],
            // The first observations start episodes (GAE never reads this first row; the
            // auxiliary loss masks it).
            done: vec![1.0; n],
            rollout_loop: Loop::Host { obs: Vec::new() },
            last_rollout: RolloutLog::default(),
            teacher: None,
            home: None,
            env_cfg: None,
        };
        // The rollout stays on the device wherever the batch's frames and the learner's
        // tensors share one.
        // (The privileged state targets are read every step: a deferred rollout cannot.)
        ppo.rollout_loop = match ppo.build_loop(RolloutMode::Device) {
            Ok(l) => l,
            Err(_) => match ppo.build_loop(RolloutMode::DeviceObservations) {
                Ok(l) => l,
                Err(_) => ppo.build_loop(RolloutMode::Host)?,
            },
        };
        Ok(ppo)
    }

    /// The learner for a run config, fresh or (with a checkpoint of this algorithm) restored.
    /// A resumed run starts new episodes (the env keys move on with the update count).
    pub fn open(cfg: &TrainConfig, sim: &SimBackend, device: &Device, ck: Option<&Checkpoint>) -> Result<Self> {
        let p = cfg.algo.on_policy().ok_or_else(|| {
            Error::Config(format!("[{}] is not an on-policy table (ppo, a2c, reinforce)", cfg.algo.name()))
        })?;
        let seed = cfg.run.seed;
        let state: Option<PpoState> = match ck {
            Some(ck) => Some(
                serde_json::from_value(ck.learner.state.clone())
                    .map_err(|e| Error::Config(format!("the checkpoint's {} state: {e}", p.algo.table())))?,
            ),
            None => None,
        };
        let env_seed = (seed as u32).wrapping_add(state.as_ref().map_or(0, |s| s.update as u32));
        let env = sim.make(&cfg.env, p.num_envs, env_seed)?;
        let mut ppo = Ppo::new(p.clone(), env, device.clone(), seed)?;
        ppo.env_cfg = Some(cfg.env.clone());
        if let (Some(s), Some(ck)) = (state, ck) {
            ppo.model = load_module(ppo.model.clone(), &ck.learner, "model")?;
            if let Some(f) = ppo.fused.as_mut() {
                *f = FusedActorCritic::new(&ppo.model, ppo.dist.clone(), ppo.cfg.optimizer)?;
            }
            let flat = ppo.fused.as_mut().map(|f| &mut f.flat_optim);
            let key = format!("{}.fused", ppo.cfg.algo.table());
            ppo.optim = load_optimizer(&ck.learner, &key, "", flat, ppo.optim.clone())?;
            ppo.update = s.update;
            ppo.global_step = s.global_step;
            ppo.return_rms = s.return_rms;
        }
        Ok(ppo)
    }

    /// [`Ppo::open`] for a run directory: with `resume`, from its checkpoint.
    pub fn open_run(cfg: &TrainConfig, run: &RunDir, device: &Device, sim: &SimBackend, resume: bool) -> Result<Self> {
        let ck = if resume { Some(read_checkpoint(cfg, run)?) } else { None };
        let mut ppo = Self::open(cfg, sim, device, ck.as_ref())?;
        ppo.set_run_dir(&run.path);
        Ok(ppo)
    }

    /// The run directory the learner trains in: where a `[ppo.distill]` teacher config is
    /// trained (`teacher/`).
    pub fn set_run_dir(&mut self, path: &std::path::Path) {
        self.home = Some(path.to_path_buf());
    }

    /// Load (or first train) the `[ppo.distill]` teacher, if there is one and it is not
    /// loaded; a line saying what was loaded.
    fn load_teacher(&mut self) -> Result<Option<String>> {
        let Some(d) = self.cfg.distill.clone() else { return Ok(None) };
        if self.teacher.is_some() {
            return Ok(None);
        }
        let (home, env) = match (&self.home, &self.env_cfg) {
            (Some(h), Some(e)) => (h.clone(), e.clone()),
            _ => {
                return Err(Error::invalid(
                    "ppo.distill",
                    "the learner has no run directory; open it with learn::open_trainer",
                ));
            }
        };
        let student = teacher::Student {
            env: &env,
            action_space: self.env.action_space(),
            state_dim: self.env.obs_dim(),
            seed: self.seed,
        };
        let (t, note) = teacher::Teacher::prepare(&d.teacher, &student, &home)?;
        self.teacher = Some(t);
        Ok(Some(note))
    }

    pub fn mode(&self) -> RolloutMode {
        self.rollout_loop.mode()
    }

    /// Run rollouts in `mode`; asking for a device mode where the batch or the learner
    /// cannot run it is an error naming what is missing.
    pub fn set_mode(&mut self, mode: RolloutMode) -> Result<()> {
        if mode != self.mode() {
            self.rollout_loop = self.build_loop(mode)?;
        }
        Ok(())
    }

    /// What the last rollout did (empty before the first).
    pub fn last_rollout(&self) -> &RolloutLog {
        &self.last_rollout
    }

    pub fn finished(&self) -> bool {
        self.update >= self.cfg.num_updates()
    }

    /// One PPO iteration: a rollout of `num_steps` steps, GAE, `update_epochs` epochs.
    pub fn iterate(&mut self) -> Result<Metrics> {
        self.load_teacher()?;
        let c = self.cfg.clone();
        let (n, t_max) = (c.num_envs, c.num_steps);
        self.update += 1;
        let frac = if c.anneal_lr { 1.0 - (self.update - 1) as f64 / c.num_updates() as f64 } else { 1.0 };
        let lr = frac * c.learning_rate;
        let ent_coef = c.ent_coef_at(self.update);
        // One RNG per update from (seed, update): a resumed run continues the same stream.
        let mut rng = iteration_rng(self.seed, self.update as u64);
        let start = Instant::now();

        let policy = if self.fused.is_some() { Infer::flat(&self.model)? } else { Infer::new(&self.model)? };
        let mut ro = self.rollout(&policy, &mut rng)?;
        self.global_step += (n * t_max) as u64;

        // The rows that train: all of them, but for REINFORCE only the steps whose episode
        // ended in this rollout (their return-to-go is complete).
        let (adv_b, ret_b, used): (Vec<f32>, Vec<f32>, Vec<usize>) = match c.algo {
            OnPolicy::Reinforce { baseline } => {
                let (ret_b, used) = monte_carlo(&ro, &self.done, n, t_max, c.gamma);
                let adv_b =
                    if baseline { ret_b.iter().zip(&ro.val_b).map(|(g, v)| g - v).collect() } else { ret_b.clone() };
                (adv_b, ret_b, used)
            }
            OnPolicy::Ppo | OnPolicy::A2c => {
                let adv_b = gae(&ro, &self.done, n, t_max, c.gamma, c.gae_lambda);
                let ret_b: Vec<f32> = adv_b.iter().zip(&ro.val_b).map(|(a, v)| a + v).collect();
                (adv_b, ret_b, (0..n * t_max).collect())
            }
        };

        // The auxiliary target standardised over the rollout (the normalised rewards of a
        // shaped env are a few hundredths: unscaled, the head would barely train the torso).
        if c.aux_reward_coef > 0.0 {
            let live: Vec<f32> =
                ro.prev_rew_b.iter().zip(&ro.done_b).filter(|(_, d)| **d == 0.0).map(|(r, _)| *r).collect();
            let m = live.iter().sum::<f32>() / live.len().max(1) as f32;
            let sd = (live.iter().map(|r| (r - m).powi(2)).sum::<f32>() / live.len().max(1) as f32).sqrt();
            ro.prev_rew_b.iter_mut().for_each(|r| *r = (*r - m) / (sd + 1e-8));
        }

        // The teacher labels every observation of the rollout from its state.
        let distill_coef = c.distill_coef_at(self.update);
        let teacher_b = match &self.teacher {
            Some(t) if distill_coef > 0.0 => t.outputs(&ro.state_b, n * t_max)?,
            _ => Vec::new(),
        };
        let targets = Targets { adv: &adv_b, ret: &ret_b, used: &used, teacher: &teacher_b, distill_coef };
        let s = if self.fused.is_some() {
            self.update_epochs_fused(&ro, &targets, lr, ent_coef, &mut rng)
        } else {
            self.update_epochs(&mut ro, &targets, lr, ent_coef, &mut rng)?
        };

        let var = |v: &[f32]| {
            let m = v.iter().sum::<f32>() / v.len() as f32;
            v.iter().map(|x| (x - m).powi(2)).sum::<f32>() / v.len() as f32
        };
        let ret_used: Vec<f32> = used.iter().map(|&j| ret_b[j]).collect();
        let resid: Vec<f32> = used.iter().map(|&j| ret_b[j] - ro.val_b[j]).collect();
        let var_y = var(&ret_used);
        let explained_var = if var_y == 0.0 { f32::NAN } else { 1.0 - var(&resid) / var_y };
        let secs = start.elapsed().as_secs_f64().max(1e-9);
        let (is_ppo, has_value) = match c.algo {
            OnPolicy::Ppo | OnPolicy::A2c => (c.algo == OnPolicy::Ppo, true),
            OnPolicy::Reinforce { baseline } => (false, baseline),
        };
        // Columns of the options that add them, only where they are on.
        let optional = [
            (c.anneal_ent, "charts/ent_coef", ent_coef as f64),
            (c.aux_state_coef > 0.0, "losses/aux_state_loss", s.aux_state_loss as f64),
            (c.distill.is_some(), "charts/distill_coef", distill_coef as f64),
            (c.distill.is_some(), "losses/distill_kl", s.distill_kl as f64),
            (
                matches!(c.algo, OnPolicy::Reinforce { .. }),
                "charts/trained_fraction",
                used.len() as f64 / (n * t_max) as f64,
            ),
        ];
        // PPO's columns, less those an algorithm does not have: one epoch of one minibatch
        // has no KL or clipping to report, REINFORCE without a baseline no value. A2C's and
        // REINFORCE's value loss is SB3's (the MSE; PPO's is CleanRL's 1/2 MSE).
        let v_loss = if is_ppo { s.v_loss as f64 } else { 2.0 * s.v_loss as f64 };
        let keep = |k: &str| match k {
            "losses/approx_kl" | "losses/clipfrac" | "losses/aux_reward_loss" => is_ppo,
            "losses/value_loss" | "losses/explained_variance" => has_value,
            _ => true,
        };
        Ok(Metrics {
            global_step: self.global_step,
            update: self.update,
            values: episode_charts(&ro.ep_returns, &ro.ep_lengths, &ro.ep_metrics)
                .into_iter()
                .chain([
                    ("charts/learning_rate", lr),
                    ("charts/SPS", (n * t_max) as f64 / secs),
                    ("losses/value_loss", v_loss),
                    ("losses/policy_loss", s.pg_loss as f64),
                    ("losses/entropy", s.entropy as f64),
                    ("losses/approx_kl", s.approx_kl as f64),
                    ("losses/clipfrac", s.clipfrac as f64),
                    ("losses/explained_variance", explained_var as f64),
                    // NaN without `aux_reward_coef`.
                    ("losses/aux_reward_loss", s.aux_loss as f64),
                ])
                .filter(|(k, _)| keep(k))
                .chain(optional.into_iter().filter(|o| o.0).map(|(_, k, v)| (k, v)))
                .collect(),
        })
    }

    /// `update_epochs` shuffled passes over the rollout in minibatches: the clipped surrogate,
    /// the (clipped) value loss, the entropy bonus (weight `ent_coef`) and the auxiliary
    /// losses, one Adam step each.
    fn update_epochs(
        &mut self,
        ro: &mut Rollout,
        tg: &Targets<'_>,
        lr: f64,
        ent_coef: f32,
        rng: &mut StdRng,
    ) -> Result<UpdateStats> {
        let c = PpoConfig { ent_coef, ..self.cfg.clone() };
        let sd = self.env.obs_dim();
        let batch = tg.used.len();
        let (od, ad) = (obs_len(self.env.as_ref()), self.dist.action_dim());
        let mb = c.minibatch_size();
        let mut inds = tg.used.to_vec();
        // Device observations `[steps * envs, od]`, row `t * n + i` as on the host.
        let obs_all = (!ro.obs_steps.is_empty()).then(|| Tensor::cat(std::mem::take(&mut ro.obs_steps), 0));
        // The last minibatch's losses and approx_kl, every minibatch's clipfrac (`[1]` each).
        let (mut pg_l, mut v_l, mut ent_l, mut kl, mut aux_l, mut aux_s) = (None, None, None, None, None, None);
        let mut distill_l = None;
        let teacher_log_std = self.teacher.as_ref().and_then(|t| t.log_std.clone());
        let mut clipfracs: Vec<Tensor<1>> = Vec::new();
        let d = &self.device.clone();
        let tensor1 = |data: Vec<f32>| {
            let n = data.len();
            Tensor::<1>::from_data(TensorData::new(data, [n]), d)
        };
        'epochs: for _ in 0..c.update_epochs {
            for i in (1..batch).rev() {
                inds.swap(i, rng.random_range(0..=i));
            }
            for chunk in inds.chunks(mb) {
                let take = |src: &[f32], w: usize| take_rows(src, w, chunk);
                let mut adv = take(tg.adv, 1);
                if c.norm_adv {
                    normalize(&mut adv);
                }
                let x = match &obs_all {
                    Some(all) => {
                        let x = all.clone().select(0, rows(chunk, &all.device()));
                        augment::random_shift(x, c.random_shift, rng).autodiff()
                    }
                    None => {
                        let x = Tensor::from_data(TensorData::new(take(&ro.obs_b, od), [chunk.len(), od]), d);
                        augment::random_shift(x, c.random_shift, rng)
                    }
                };
                let (act, logp, ret, val) =
                    (take(&ro.act_b, ad), take(&ro.logp_b, 1), take(tg.ret, 1), take(&ro.val_b, 1));
                let mb = fused::Minibatch { obs: &[], act: &act, logp: &logp, adv: &adv, ret: &ret, val: &val };
                let l = burn_loss(&self.model, &self.dist, x, &mb, &c, d)?;
                kl = Some(l.approx_kl);
                clipfracs.push(l.clipfrac);
                pg_l = Some(l.pg_loss);
                v_l = Some(l.v_loss);
                ent_l = Some(l.entropy);
                let (mut loss, aux) = (l.loss, l.aux);
                if tg.distill_coef > 0.0 && !tg.teacher.is_empty() {
                    let k = self.dist.outputs();
                    let log_std = self.model.log_std.as_ref().map(|p| p.val());
                    let kl_rows = self.dist.kl_from_teacher(
                        take(tg.teacher, k),
                        teacher_log_std.as_deref(),
                        l.out,
                        log_std,
                        d,
                    )?;
                    let distill = kl_rows.mean();
                    distill_l = Some(distill.clone().detach());
                    loss = loss + distill.mul_scalar(tg.distill_coef);
                }
                if let Some(pred) = l.aux_state {
                    // Every observation shows its state, episode starts included.
                    let target = Tensor::<2>::from_data(
                        TensorData::new(take_rows(&ro.state_b, sd, chunk), [chunk.len(), sd]),
                        d,
                    );
                    let se = (pred - target).powf_scalar(2.0);
                    let state_loss = se.sum().mul_scalar(0.5 / chunk.len() as f32);
                    aux_s = Some(state_loss.clone().detach());
                    loss = loss + state_loss.mul_scalar(c.aux_state_coef);
                }
                if let Some(pred) = aux {
                    // Observations that start an episode follow no step of theirs: masked.
                    let mask: Vec<f32> = chunk.iter().map(|&j| 1.0 - ro.done_b[j]).collect();
                    let count = mask.iter().sum::<f32>().max(1.0);
                    let target = tensor1(take(&ro.prev_rew_b, 1));
                    let se = (pred - target).powf_scalar(2.0) * tensor1(mask);
                    let aux_loss = se.sum().mul_scalar(0.5 / count);
                    aux_l = Some(aux_loss.clone().detach());
                    loss = loss + aux_loss.mul_scalar(c.aux_reward_coef);
                }
                let mut grads = GradientsParams::from_grads(loss.backward(), &self.model);
                clip_global_norm(&self.model, &mut grads, c.max_grad_norm);
                self.model = self.optim.step(lr, self.model.clone(), grads);
            }
            // Early stop reads the epoch's last approx_kl: one readback per epoch, only then.
            if c.target_kl > 0.0 && kl.clone().map_or(0.0, |t| t.into_scalar::<f32>()) > c.target_kl {
                break 'epochs;
            }
        }
        let scalar = |t: Option<Tensor<1>>| t.map_or(f32::NAN, |t| t.into_scalar::<f32>());
        Ok(UpdateStats {
            clipfrac: if clipfracs.is_empty() { 0.0 } else { scalar(Some(Tensor::cat(clipfracs, 0).mean())) },
            pg_loss: scalar(pg_l),
            v_loss: scalar(v_l),
            entropy: scalar(ent_l),
            approx_kl: scalar(kl),
            aux_loss: scalar(aux_l),
            aux_state_loss: scalar(aux_s),
            distill_kl: scalar(distill_l),
        })
    }
}

/// The burn path's loss of one minibatch and its diagnostics (detached, `[1]` each).
pub(crate) struct BurnLoss {
    pub loss: Tensor<1>,
    pub pg_loss: Tensor<1>,
    pub v_loss: Tensor<1>,
    pub entropy: Tensor<1>,
    pub approx_kl: Tensor<1>,
    pub clipfrac: Tensor<1>,
    /// The auxiliary head's predictions `[b]`, for the caller's auxiliary loss.
    pub aux: Option<Tensor<1>>,
    /// The privileged head's state predictions `[b, state_dim]`, likewise.
    pub aux_state: Option<Tensor<2>>,
    /// The policy's outputs `[b, outputs]` (differentiable), for a distillation loss.
    pub out: Tensor<2>,
}

/// PPO's loss on burn's ops: the clipped surrogate, the (clipped) value loss and the entropy
/// bonus of `model` on observations `x` and the minibatch's host rows (`mb.obs` unused).
pub(crate) fn burn_loss(
    model: &ActorCritic,
    dist: &ActionDist,
    x: Tensor<2>,
    mb: &fused::Minibatch<'_>,
    c: &PpoConfig,
    d: &Device,
) -> Result<BurnLoss> {
    let tensor1 = |data: &[f32]| Tensor::<1>::from_data(TensorData::new(data.to_vec(), [data.len()]), d);
    let heads = model.policy_value_aux(x);
    let (out, newvalue) = (heads.out, heads.value); // [mb, k], [mb]
    let log_std = model.log_std.as_ref().map(|p| p.val()); // [ad]
    let (newlogprob, entropy) = dist.log_prob_entropy(out.clone(), log_std, mb.act.to_vec(), d)?;
    let logratio = newlogprob - tensor1(mb.logp);
    let ratio = logratio.clone().exp();
    // Diagnostics as device tensors, read once after the update (CleanRL's
    // approx_kl = mean((r - 1) - log r), clipfrac = share of |r - 1| > clip).
    let (lr_d, r_d) = (logratio.clone().detach(), ratio.clone().detach());
    let approx_kl = (r_d.clone().sub_scalar(1.0) - lr_d).mean();
    let clipfrac = r_d.sub_scalar(1.0).abs().greater_elem(c.clip_coef).float().mean();
    let adv_t = tensor1(mb.adv);
    let pg_loss1 = -adv_t.clone() * ratio.clone();
    let pg_loss2 = -adv_t * ratio.clamp(1.0 - c.clip_coef, 1.0 + c.clip_coef);
    let pg_loss = pg_loss1.max_pair(pg_loss2).mean();
    let returns = tensor1(mb.ret);
    let v_loss = if c.clip_vloss {
        let old = tensor1(mb.val);
        let unclipped = (newvalue.clone() - returns.clone()).powf_scalar(2.0);
        let clipped = old.clone() + (newvalue - old).clamp(-c.clip_coef, c.clip_coef);
        unclipped.max_pair((clipped - returns).powf_scalar(2.0)).mean().mul_scalar(0.5)
    } else {
        (newvalue - returns).powf_scalar(2.0).mean().mul_scalar(0.5)
    };
    let entropy_loss = entropy.mean();
    let loss = pg_loss.clone() - entropy_loss.clone().mul_scalar(c.ent_coef) + v_loss.clone().mul_scalar(c.vf_coef);
    Ok(BurnLoss {
        loss,
        pg_loss: pg_loss.detach(),
        v_loss: v_loss.detach(),
        entropy: entropy_loss.detach(),
        approx_kl,
        clipfrac,
        aux: heads.reward,
        aux_state: heads.state,
        out,
    })
}

impl Ppo {
    /// [`Ppo::update_epochs`] through the fused step: the same shuffles, minibatches and
    /// losses (without the auxiliary head, which needs pixels), on the flat parameters;
    /// `model` takes the result at the end.
    fn update_epochs_fused(
        &mut self,
        ro: &Rollout,
        tg: &Targets<'_>,
        lr: f64,
        ent_coef: f32,
        rng: &mut StdRng,
    ) -> UpdateStats {
        let c = &self.cfg;
        let batch = tg.used.len();
        let (od, ad) = (obs_len(self.env.as_ref()), self.dist.action_dim());
        let loss = LossCfg {
            clip_coef: c.clip_coef,
            clip_vloss: c.clip_vloss,
            ent_coef,
            vf_coef: c.vf_coef,
            max_grad_norm: c.max_grad_norm,
        };
        let f = self.fused.as_mut().expect("the fused update has its flat copy");
        let mut inds = tg.used.to_vec();
        let (mut last, mut clipfrac, mut steps) = (fused::StepStats::default(), 0.0f32, 0usize);
        'epochs: for _ in 0..c.update_epochs {
            for i in (1..batch).rev() {
                inds.swap(i, rng.random_range(0..=i));
            }
            for chunk in inds.chunks(c.minibatch_size()) {
                let take = |src: &[f32], w: usize| take_rows(src, w, chunk);
                let mut adv = take(tg.adv, 1);
                if c.norm_adv {
                    normalize(&mut adv);
                }
                let (obs, act, logp, ret, val) = (
                    take(&ro.obs_b, od),
                    take(&ro.act_b, ad),
                    take(&ro.logp_b, 1),
                    take(tg.ret, 1),
                    take(&ro.val_b, 1),
                );
                let mb = fused::Minibatch { obs: &obs, act: &act, logp: &logp, adv: &adv, ret: &ret, val: &val };
                last = f.step(&mb, &loss, lr as f32);
                clipfrac += last.clipfrac;
                steps += 1;
            }
            if c.target_kl > 0.0 && last.approx_kl > c.target_kl {
                break 'epochs;
            }
        }
        self.model = f.write_to(self.model.clone());
        UpdateStats {
            pg_loss: last.pg_loss,
            v_loss: last.v_loss,
            entropy: last.entropy,
            approx_kl: last.approx_kl,
            clipfrac: if steps == 0 { 0.0 } else { clipfrac / steps as f32 },
            aux_loss: f32::NAN,
            aux_state_loss: f32::NAN,
            distill_kl: f32::NAN,
        }
    }
}

/// Standardise a minibatch's advantages: mean 0, (sample) std 1 (CleanRL's `norm_adv`).
fn normalize(adv: &mut [f32]) {
    let mean = adv.iter().sum::<f32>() / adv.len() as f32;
    let std = (adv.iter().map(|a| (a - mean).powi(2)).sum::<f32>() / (adv.len() as f32 - 1.0).max(1.0)).sqrt();
    adv.iter_mut().for_each(|a| *a = (*a - mean) / (std + 1e-8));
}

/// Rows `idx` of the row-major `src` (rows of `w` floats), in that order. A minibatch of
/// frame stacks is 16 MB: the rows are copied whole, by both cores.
fn take_rows(src: &[f32], w: usize, idx: &[usize]) -> Vec<f32> {
    let len = idx.len() * w;
    let mut out = Vec::with_capacity(len);
    let rows = &mut out.spare_capacity_mut()[..len];
    if w >= 1024 {
        rows.par_chunks_mut(w).zip(idx).for_each(|(d, &j)| {
            d.write_copy_of_slice(&src[j * w..(j + 1) * w]);
        });
    } else {
        for (d, &j) in rows.chunks_exact_mut(w.max(1)).zip(idx) {
            d.write_copy_of_slice(&src[j * w..(j + 1) * w]);
        }
    }
    // SAFETY: each of the `idx.len()` rows of `w` floats was written above.
    unsafe { out.set_len(len) };
    out
}

/// REINFORCE's returns-to-go, `[steps, envs]`, and the rows whose episode ended within the
/// rollout (the others' returns are incomplete: they train nothing). `next_done` says whether
/// the rollout's last step ended an episode.
fn monte_carlo(ro: &Rollout, next_done: &[f32], n: usize, t_max: usize, gamma: f32) -> (Vec<f32>, Vec<usize>) {
    let mut ret_b = vec![0.0f32; t_max * n];
    let mut ended = vec![false; t_max * n];
    for i in 0..n {
        let (mut g, mut complete) = (0.0f32, next_done[i] == 1.0);
        for t in (0..t_max).rev() {
            if t + 1 < t_max && ro.done_b[(t + 1) * n + i] == 1.0 {
                (g, complete) = (0.0, true);
            }
            g = ro.rew_b[t * n + i] + gamma * g;
            ret_b[t * n + i] = g;
            ended[t * n + i] = complete;
        }
    }
    let used = (0..t_max * n).filter(|&j| ended[j]).collect();
    (ret_b, used)
}

/// Generalised advantage estimation (Schulman et al. 2016), the reversed loop of CleanRL:
/// `[steps, envs]` advantages from the rollout's rewards, values and done flags; `next_done`
/// and the rollout's `next_value` close the last step.
fn gae(ro: &Rollout, next_done: &[f32], n: usize, t_max: usize, gamma: f32, gae_lambda: f32) -> Vec<f32> {
    let mut adv_b = vec![0.0f32; t_max * n];
    for i in 0..n {
        let mut lastgaelam = 0.0;
        for t in (0..t_max).rev() {
            let (nextnonterminal, nextvalue) = if t == t_max - 1 {
                (1.0 - next_done[i], ro.next_value[i])
            } else {
                (1.0 - ro.done_b[(t + 1) * n + i], ro.val_b[(t + 1) * n + i])
            };
            let delta = ro.rew_b[t * n + i] + gamma * nextvalue * nextnonterminal - ro.val_b[t * n + i];
            lastgaelam = delta + gamma * gae_lambda * nextnonterminal * lastgaelam;
            adv_b[t * n + i] = lastgaelam;
        }
    }
    adv_b
}

impl Trainer for Ppo {
    fn algorithm(&self) -> &'static str {
        self.cfg.algo.table()
    }

    fn iterate(&mut self) -> Result<Metrics> {
        Ppo::iterate(self)
    }

    fn iteration(&self) -> usize {
        self.update
    }

    fn global_step(&self) -> u64 {
        self.global_step
    }

    fn finished(&self) -> bool {
        Ppo::finished(self)
    }

    fn save(&self) -> Result<LearnerState> {
        let state = PpoState {
            update: self.update,
            global_step: self.global_step,
            seed: self.seed,
            return_rms: self.return_rms.clone(),
        };
        Ok(LearnerState {
            state: serde_json::to_value(&state).map_err(|e| Error::Config(format!("the PPO state: {e}")))?,
            parts: vec![
                ("model".into(), module_bytes(&self.model)?),
                optimizer_part("", self.fused.as_ref().map(|f| &f.flat_optim), &self.optim)?,
            ],
        })
    }

    fn policy(&self) -> Result<Box<dyn Policy>> {
        Ok(Box::new(ActorCriticPolicy::new(&self.model, self.dist.clone(), obs_len(self.env.as_ref()), &self.device)?))
    }

    fn prepare_training(&mut self) -> Result<Vec<String>> {
        Ok(self.load_teacher()?.into_iter().collect())
    }

    fn sample_on_host(&mut self) -> Result<()> {
        if self.mode() == RolloutMode::Device { self.set_mode(RolloutMode::DeviceObservations) } else { Ok(()) }
    }

    fn notes(&self) -> Vec<String> {
        let mut notes = Vec::new();
        if self.mode() != RolloutMode::Host {
            notes.push(
                "observations: gathered from the simulator's frames into the learner's tensors on the GPU".into(),
            );
        }
        if self.mode() == RolloutMode::Device {
            notes.push(
                "actions: sampled on the GPU and copied into the simulator's action buffer; outputs read back once per rollout"
                    .into(),
            );
        }
        notes
    }
}

#[cfg(test)]
mod tests {
    use super::take_rows;

    /// Minibatch rows come out whole and in the order asked, for the threaded copy of frame
    /// stacks and the plain one of per-step scalars alike.
    #[test]
    fn take_rows_copies_the_rows_asked_in_order() {
        for w in [1, 3, 4096] {
            let src: Vec<f32> = (0..10 * w).map(|i| i as f32).collect();
            let idx = [7, 2, 2, 9, 0];
            let got = take_rows(&src, w, &idx);
            let want: Vec<f32> = idx.iter().flat_map(|&j| src[j * w..(j + 1) * w].to_vec()).collect();
            assert_eq!(got, want, "w = {w}");
        }
    }
}
