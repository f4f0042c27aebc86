//! Soft Actor-Critic on the whole batch, for both kinds of action space:
//!
//! - **continuous** (Haarnoja et al. 2018, CleanRL's `sac_continuous_action.py`): twin
//!   `Q(s, a)` critics with Polyak-averaged targets, a tanh-squashed Gaussian actor
//!   ([`TanhGaussian`]: state-dependent log std in CleanRL's bounds, the change-of-variables
//!   correction), the entropy coefficient learned against `-dim(A)`, the actor updated every
//!   `policy_frequency` critic updates (`policy_frequency` times);
//! - **discrete** (Christodoulou 2019, CleanRL's `sac_atari.py`): a categorical actor, critics
//!   that output every action's Q, expectations over the policy's probabilities in the target,
//!   the actor loss and the alpha loss, target entropy `target_entropy_scale * ln |A|`; on
//!   pixels the actor and each critic have their own CNN torso, or with `encoder = "shared"`
//!   the critics share one that the actor reads, detached (DrQ's layout).
//!
//! Transitions come from [`Collector`] (uniform random actions for `learning_starts`);
//! `gradient_steps` updates run every `train_freq` batch steps. A truncated episode
//! bootstraps from its final observation (only termination stops the bootstrap). Where
//! CleanRL's discrete losses take `.mean()` over the batch *and* the actions, these sum over
//! the actions (the expectation) and average over the batch: the same gradient direction,
//! `|A|` times larger.

use crate::learn::config::sac as config;

pub mod fused;

pub use config::{Encoder, SacConfig};

use crate::envs::{ActionSpace, ObsMode};
use crate::error::{Error, Result};
use crate::learn::config::{AlgoConfig, TrainConfig};
use crate::learn::core::device::SimBackend;
use crate::learn::core::dist::{ActionDist, Sampling, TanhGaussian};
use crate::learn::core::obs::obs_len;
use crate::learn::core::policy::Policy;
use crate::learn::nets::{Cnn, Infer, TorsoNet, seeded};
use crate::learn::offpolicy::{Collector, Counters, OffPolicy, Schedule, polyak, run_iteration, tensor1, tensor2};
use crate::learn::run::Metrics;
use crate::learn::run::checkpoint::{Checkpoint, load_module, load_optimizer, module_bytes, optimizer_part};

use burn::module::{Module, Param};
use burn::nn::Initializer;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use burn::tensor::activation::{log_softmax, softmax};
use rand::rngs::StdRng;
use std::path::PathBuf;

/// A network of SAC: the actor outputs `2 dim(A)` (means, raw log stds) or `|A|` logits; a
/// critic takes `obs ++ action` to one Q (continuous) or `obs` to every action's Q (discrete).
pub type Net = TorsoNet;

/// The twin critics, and with `encoder = "shared"` the pixel torso under both heads.
#[derive(Module, Debug)]
pub struct Critics {
    pub qf1: Net,
    pub qf2: Net,
    pub torso: Option<Cnn>,
}

impl Critics {
    /// What the heads read: the shared torso's features, or the observations.
    fn features(&self, obs: Tensor<2>) -> Tensor<2> {
        match &self.torso {
            Some(t) => t.forward(obs),
            None => obs,
        }
    }

    /// The network that acts: the actor, or on a shared torso the torso and the actor's head.
    fn acting(&self, actor: &Net) -> Net {
        match &self.torso {
            Some(t) => Net { cnn: Some(t.clone()), mlp: actor.mlp.clone() },
            None => actor.clone(),
        }
    }
}

/// `log alpha`, learned with `autotune`.
#[derive(Module, Debug)]
pub struct LogAlpha {
    pub log_alpha: Param<Tensor<1>>,
}

/// Continuous or discrete.
#[derive(Clone, Debug)]
enum Kind {
    Continuous(TanhGaussian),
    Discrete(usize),
}

/// The actor for acting.
type ActorInfer = Infer<Net>;

fn act(kind: &Kind, out: &[f32], n: usize, mode: Sampling<'_>) -> Vec<f32> {
    match kind {
        Kind::Continuous(tg) => tg.act_host(out, n, mode),
        Kind::Discrete(k) => ActionDist::Categorical { k: *k }.act(out, None, n, mode).env,
    }
}

/// The last update's losses, read back once per iteration.
#[derive(Default)]
struct Last {
    qf1_values: Option<Tensor<1>>,
    qf2_values: Option<Tensor<1>>,
    qf1_loss: Option<Tensor<1>>,
    qf2_loss: Option<Tensor<1>>,
    actor_loss: Option<Tensor<1>>,
    alpha_loss: Option<Tensor<1>>,
}

/// The training state.
pub struct Sac {
    pub cfg: SacConfig,
    device: Device,
    pub actor: Net,
    pub critics: Critics,
    /// Without autodiff.
    target: Critics,
    pub log_alpha: LogAlpha,
    actor_optim: ModuleOptimizer,
    q_optim: ModuleOptimizer,
    alpha_optim: ModuleOptimizer,
    col: Collector,
    pub counters: Counters,
    kind: Kind,
    od: usize,
    target_entropy: f32,
    infer: ActorInfer,
    last: Last,
    /// The fused update's flat networks and Adam states (`sac.fused = true` where it
    /// applies); the burn modules above are written from them where something reads a
    /// model (checkpoints, evaluation).
    pub fused: Option<fused::FusedSac>,
}

impl Sac {
    /// The learner for a run config, fresh or from a checkpoint (`replay`: the replay file to
    /// restore before the first step).
    pub fn open(
        cfg: &TrainConfig,
        sim: &SimBackend,
        device: &Device,
        ck: Option<&Checkpoint>,
        replay: Option<PathBuf>,
    ) -> Result<Self> {
        let AlgoConfig::Sac(c) = &cfg.algo else {
            return Err(Error::Config(format!("[{}] is not SAC's table", cfg.algo.name())));
        };
        let (counters, env) = Counters::open_run(cfg, ck, sim, c.num_envs, "sac")?;
        let pixels = (env.obs_mode() == ObsMode::Pixels).then_some(c.cnn);
        crate::learn::offpolicy::refuse_hybrid(env.as_ref(), cfg.algo.name())?;
        if pixels.is_none() && c.encoder == Encoder::Shared {
            return Err(Error::invalid(
                "sac.encoder",
                format!(
                    "\"shared\" shares a pixel torso, and {}'s observations are state vectors here; expected \"separate\" (or env.obs = \"pixels\")",
                    cfg.env.env
                ),
            ));
        }
        let (kind, target_entropy) = match env.action_space() {
            ActionSpace::Discrete(k) => {
                (Kind::Discrete(*k as usize), (c.target_entropy_scale * (*k as f64).ln()) as f32)
            }
            space @ ActionSpace::Box { low, .. } => {
                if pixels.is_some() {
                    return Err(Error::Config(format!(
                        "[sac] on pixels takes a discrete action space (CleanRL's sac_atari.py); {}'s is {} (env.params.action_mode = \"discrete\", where the env has one)",
                        cfg.env.env,
                        space.describe()
                    )));
                }
                let tg = TanhGaussian::new(space).ok_or_else(|| Error::Config("a Box without bounds".into()))?;
                (Kind::Continuous(tg), -(low.len() as f32))
            }
        };
        let od = obs_len(env.as_ref());
        let obs_dim = env.obs_dim();
        let Nets { actor, critics } = seeded(cfg.run.seed, device, |d| {
            let (actor_out, q_in, q_out) = match &kind {
                Kind::Continuous(tg) => (2 * tg.action_dim(), obs_dim + tg.action_dim(), 1),
                Kind::Discrete(k) => (*k, obs_dim, *k),
            };
            if let (Some(arch), Encoder::Shared) = (pixels, c.encoder) {
                let torso = Some(Cnn::new(arch, d));
                let critics = Critics { qf1: Net::head(q_out, d), qf2: Net::head(q_out, d), torso };
                return Nets { actor: Net::head(actor_out, d), critics };
            }
            let actor = Net::new(obs_dim, &c.hidden, actor_out, pixels, d);
            let critics = Critics {
                qf1: Net::new(q_in, &c.hidden, q_out, pixels, d),
                qf2: Net::new(q_in, &c.hidden, q_out, pixels, d),
                torso: None,
            };
            Nets { actor, critics }
        });
        let log_alpha = LogAlpha { log_alpha: Initializer::Constant { value: c.alpha.ln() }.init([1], device) };
        let col = Collector::for_learner(env, "sac.buffer_size", c.buffer_size, device, cfg.run.replay_on_device)?;
        let adam = || AdamConfig::new().with_epsilon(c.adam_eps as f32).init();
        let mut sac = Self {
            cfg: c.clone(),
            device: device.clone(),
            target: critics.valid(),
            infer: ActorInfer::new(&critics.acting(&actor))?,
            actor,
            critics,
            log_alpha,
            actor_optim: adam(),
            q_optim: adam(),
            alpha_optim: adam(),
            col,
            counters,
            kind,
            od,
            target_entropy,
            last: Last::default(),
            fused: None,
        };
        if let Some(ck) = ck {
            let s = &ck.learner;
            sac.actor = load_module(sac.actor.clone(), s, "actor")?;
            sac.critics = load_module(sac.critics.clone(), s, "critics")?;
            sac.target = load_module(sac.target.clone(), s, "target")?;
            sac.log_alpha = load_module(sac.log_alpha.clone(), s, "log_alpha")?;
            sac.infer = ActorInfer::new(&sac.critics.acting(&sac.actor))?;
        }
        if let (true, Kind::Continuous(tg)) = (c.fused && fused::applies(&sac.actor, &sac.critics), &sac.kind) {
            let nets = (&sac.actor, &sac.critics, &sac.target, &sac.log_alpha);
            sac.fused = Some(fused::FusedSac::new(tg, nets, c.adam_eps as f32)?);
        }
        if let Some(ck) = ck {
            let (s, f) = (&ck.learner, sac.fused.as_mut());
            let (a, q, al) = match f {
                Some(f) => (Some(&mut f.actor_adam), Some(&mut f.q_adam), Some(&mut f.alpha_adam)),
                None => (None, None, None),
            };
            sac.actor_optim = load_optimizer(s, "sac.fused", "actor_", a, sac.actor_optim.clone())?;
            sac.q_optim = load_optimizer(s, "sac.fused", "q_", q, sac.q_optim.clone())?;
            sac.alpha_optim = load_optimizer(s, "sac.fused", "alpha_", al, sac.alpha_optim.clone())?;
        }
        if let Some(path) = replay {
            sac.col.restore_later(path);
        }
        Ok(sac)
    }

    /// Transitions in the replay buffer.
    pub fn replay_len(&self) -> usize {
        self.col.replay.len()
    }

    /// The entropy coefficient now.
    pub fn alpha(&self) -> f32 {
        match &self.fused {
            Some(f) => f.alpha(),
            None => self.log_alpha.log_alpha.val().exp().into_scalar::<f32>(),
        }
    }

    /// The modules as the fused update's flat buffers have them (or as they are).
    fn modules(&self) -> (Net, Critics, Critics, LogAlpha) {
        let now = (self.actor.clone(), self.critics.clone(), self.target.clone(), self.log_alpha.clone());
        match &self.fused {
            Some(f) => f.write_to(now.0, now.1, now.2, now.3),
            None => now,
        }
    }

    /// [`Sac::update`] on the flat buffers, drawing from `rng` as the burn path does.
    fn fused_update(&mut self, rng: &mut StdRng) {
        let c = &self.cfg;
        let (Some(f), Kind::Continuous(tg)) = (self.fused.as_mut(), &self.kind) else {
            unreachable!("the fused update is built for continuous actions only")
        };
        let b = c.batch_size;
        let batch = self.col.replay.sample(b, rng);
        let alpha = f.alpha();
        let eps = tg.host_normals(b, rng);
        f.critic_step(&batch, &eps, alpha, c);
        self.counters.updates += 1;
        if self.counters.updates.is_multiple_of(c.policy_frequency) {
            for _ in 0..c.policy_frequency {
                let eps = tg.host_normals(b, rng);
                f.actor_step(&batch.obs, &eps, alpha, self.target_entropy, c);
            }
        }
        if self.counters.updates.is_multiple_of(c.target_network_frequency) {
            f.update_target(c.tau);
        }
    }

    /// Actor outputs into (means, bounded log stds) for a continuous actor.
    fn gaussian(out: Tensor<2>, d: usize) -> (Tensor<2>, Tensor<2>) {
        let mean = out.clone().narrow(1, 0, d);
        (mean, TanhGaussian::bound_log_std(out.narrow(1, d, d)))
    }

    /// One critic update from a replay minibatch, and the delayed actor and alpha updates
    /// when due (public for the benches).
    pub fn update(&mut self, rng: &mut StdRng) {
        if self.fused.is_some() {
            return self.fused_update(rng);
        }
        let (c, dev) = (self.cfg.clone(), self.device.clone());
        let b = c.batch_size;
        let batch = self.col.replay.minibatch(b, rng, &dev);
        let alpha = self.alpha();
        let (obs, next) = (batch.obs, batch.next_obs);
        let not_done = tensor1(batch.terminated, &dev).inner().neg().add_scalar(1.0);
        let rewards = tensor1(batch.rewards, &dev).inner();
        let actor_now = self.actor.valid();
        // The soft value of the next states under the current policy and the target critics.
        let (q1, q2, y) = match &self.kind {
            Kind::Continuous(tg) => {
                let eps = tg.host_eps(b, rng, &dev).inner();
                let a = tensor2(batch.actions, b, tg.action_dim(), &dev);
                let targets = (&actor_now, &self.target);
                continuous_q(
                    tg,
                    targets,
                    &self.critics,
                    [obs.clone(), a],
                    next,
                    [rewards, not_done],
                    alpha,
                    c.gamma,
                    eps,
                )
            }
            Kind::Discrete(k) => {
                // On a shared torso the actor reads the current critics' features of `next`.
                let actor_in = match &self.critics.torso {
                    Some(t) => t.valid().forward(next.clone()),
                    None => next.clone(),
                };
                let logits = actor_now.forward(actor_in, None);
                let (p, logp) = (softmax(logits.clone(), 1), log_softmax(logits, 1));
                let tf = self.target.features(next);
                let t = self.target.qf1.forward(tf.clone(), None).min_pair(self.target.qf2.forward(tf, None));
                let v = (p * (t - logp.mul_scalar(alpha))).sum_dim(1).reshape([b]);
                let y = rewards + not_done * v.mul_scalar(c.gamma);
                let idx: Vec<i64> = batch.actions.iter().map(|&a| (a as i64).clamp(0, *k as i64 - 1)).collect();
                let idx = Tensor::<2, Int>::from_data(TensorData::new(idx, [b, 1]), &dev);
                let f = self.critics.features(obs.clone());
                let q1 = self.critics.qf1.forward(f.clone(), None).gather(1, idx.clone()).reshape([b]);
                let q2 = self.critics.qf2.forward(f, None).gather(1, idx).reshape([b]);
                (q1, q2, y)
            }
        };
        let l1 = (q1.clone() - y.clone()).powf_scalar(2.0).mean();
        let l2 = (q2.clone() - y).powf_scalar(2.0).mean();
        self.last.qf1_values = Some(q1.detach().mean());
        self.last.qf2_values = Some(q2.detach().mean());
        self.last.qf1_loss = Some(l1.clone().detach());
        self.last.qf2_loss = Some(l2.clone().detach());
        let grads = GradientsParams::from_grads((l1 + l2).backward(), &self.critics);
        self.critics = self.q_optim.step(c.q_lr, self.critics.clone(), grads);
        self.counters.updates += 1;

        if self.counters.updates.is_multiple_of(c.policy_frequency) {
            for _ in 0..c.policy_frequency {
                self.actor_step(&obs, alpha, rng);
            }
        }
        if self.counters.updates.is_multiple_of(c.target_network_frequency) {
            self.target = polyak(self.target.clone(), &self.critics, c.tau);
        }
    }

    /// One actor step (the critics held fixed) and, with `autotune`, one alpha step on the
    /// same log-probabilities.
    fn actor_step(&mut self, obs: &Tensor<2>, alpha: f32, rng: &mut StdRng) {
        let c = &self.cfg;
        let b = obs.dims()[0];
        let critics = self.critics.clone().no_grad();
        // On a shared torso the (just updated) critics' features, detached, feed both the
        // actor's head and the critics' heads; otherwise both read the observations.
        let x = critics.features(obs.clone()).detach();
        let out = self.actor.forward(if critics.torso.is_some() { x.clone() } else { obs.clone() }, None);
        // (actor loss, the log-probability term alpha's loss needs: [b] or, discrete, [b, k]
        // with the probabilities weighting it)
        let (actor_loss, logp, probs) = match &self.kind {
            Kind::Continuous(tg) => {
                let eps = tg.host_eps(b, rng, &self.device);
                let (loss, logp) = continuous_actor_loss(tg, out, &critics, obs, alpha, eps);
                (loss, logp.detach().reshape([b, 1]), None)
            }
            Kind::Discrete(_) => {
                let (p, logp) = (softmax(out.clone(), 1), log_softmax(out, 1));
                let q = critics.qf1.forward(x.clone(), None).min_pair(critics.qf2.forward(x, None)).detach();
                let loss = (p.clone() * (logp.clone().mul_scalar(alpha) - q)).sum_dim(1).mean();
                (loss, logp.detach(), Some(p.detach()))
            }
        };
        self.last.actor_loss = Some(actor_loss.clone().detach());
        let grads = GradientsParams::from_grads(actor_loss.backward(), &self.actor);
        self.actor = self.actor_optim.step(c.policy_lr, self.actor.clone(), grads);
        if c.autotune {
            let la = self.log_alpha.log_alpha.val(); // [1]
            let per = logp.add_scalar(self.target_entropy) * la.exp().reshape([1, 1]).neg(); // [b, 1 or k]
            let loss = match probs {
                Some(p) => (p * per).sum_dim(1).mean(),
                None => per.mean(),
            };
            self.last.alpha_loss = Some(loss.clone().detach());
            let grads = GradientsParams::from_grads(loss.backward(), &self.log_alpha);
            self.log_alpha = self.alpha_optim.step(c.q_lr, self.log_alpha.clone(), grads);
        }
    }

    pub fn iterate(&mut self) -> Result<Metrics> {
        let (steps, secs) = run_iteration(self)?;
        let scalar = |t: &Option<Tensor<1>>| t.as_ref().map_or(f64::NAN, |t| t.clone().into_scalar::<f32>() as f64);
        let l = &self.last;
        let [v1, v2, l1, l2, actor, alpha_loss] = match &self.fused {
            // Before the first update: NaN, as the burn path's.
            Some(f) if self.counters.updates > 0 => {
                let opt = |v: Option<f32>| v.map_or(f64::NAN, f64::from);
                let f = &f.last;
                [f.qf1_values, f.qf2_values, f.qf1_loss, f.qf2_loss]
                    .map(f64::from)
                    .into_iter()
                    .chain([opt(f.actor_loss), opt(f.alpha_loss)])
                    .collect::<Vec<_>>()
                    .try_into()
                    .expect("six values")
            }
            Some(_) => [f64::NAN; 6],
            None => [&l.qf1_values, &l.qf2_values, &l.qf1_loss, &l.qf2_loss, &l.actor_loss, &l.alpha_loss].map(scalar),
        };
        let mut values = self.col.take_episodes();
        values.extend([
            ("charts/SPS", steps as f64 / secs),
            ("losses/qf1_values", v1),
            ("losses/qf2_values", v2),
            ("losses/qf1_loss", l1),
            ("losses/qf2_loss", l2),
            // CleanRL logs the mean of the two.
            ("losses/qf_loss", (l1 + l2) / 2.0),
            ("losses/actor_loss", actor),
            ("losses/alpha", self.alpha() as f64),
            ("losses/alpha_loss", alpha_loss),
        ]);
        Ok(Metrics { global_step: self.counters.global_step, update: self.counters.iteration, values })
    }
}

impl OffPolicy for Sac {
    fn table(&self) -> &'static str {
        "sac"
    }

    crate::learn::offpolicy::collector_and_counters!();

    fn schedule(&self) -> Schedule {
        Schedule::of(&self.cfg.sizes())
    }

    fn act(&mut self, rng: &mut StdRng) -> Result<Vec<f32>> {
        let n = self.cfg.num_envs;
        if let Some(f) = self.fused.as_mut() {
            return Ok(act(&self.kind, f.actor_out(&self.col.obs, n), n, Sampling::Sample(rng)));
        }
        let out = self.infer.forward(&self.col.obs, n, self.od, &self.device)?;
        Ok(act(&self.kind, &out, n, Sampling::Sample(rng)))
    }

    fn update(&mut self, rng: &mut StdRng) {
        Sac::update(self, rng)
    }

    fn refresh(&mut self) -> Result<()> {
        // The fused update acts from its flat actor.
        if self.fused.is_none() {
            self.infer = ActorInfer::new(&self.critics.acting(&self.actor))?;
        }
        Ok(())
    }

    fn learn_iteration(&mut self) -> Result<Metrics> {
        self.iterate()
    }

    fn parts(&self) -> Result<Vec<(String, Vec<u8>)>> {
        let (actor, critics, target, log_alpha) = self.modules();
        let f = self.fused.as_ref();
        Ok(vec![
            ("actor".into(), module_bytes(&actor)?),
            ("critics".into(), module_bytes(&critics)?),
            ("target".into(), module_bytes(&target)?),
            ("log_alpha".into(), module_bytes(&log_alpha)?),
            optimizer_part("actor_", f.map(|f| &f.actor_adam), &self.actor_optim)?,
            optimizer_part("q_", f.map(|f| &f.q_adam), &self.q_optim)?,
            optimizer_part("alpha_", f.map(|f| &f.alpha_adam), &self.alpha_optim)?,
        ])
    }

    fn acting_policy(&self) -> Result<Box<dyn Policy>> {
        let (actor, critics, ..) = self.modules();
        Ok(Box::new(SacPolicy {
            infer: ActorInfer::new(&critics.acting(&actor))?,
            kind: self.kind.clone(),
            od: self.od,
            device: self.device.clone(),
        }))
    }

    fn describe(&self) -> Vec<String> {
        let what = match &self.kind {
            Kind::Continuous(_) => format!("continuous actions, target entropy {:.2}", self.target_entropy),
            Kind::Discrete(k) => format!(
                "discrete actions ({k}), target entropy {:.3}{}",
                self.target_entropy,
                if self.critics.torso.is_some() {
                    ", one pixel torso shared by the critics and read by the actor"
                } else {
                    ""
                }
            ),
        };
        vec![format!("sac: {what}")]
    }
}

/// Continuous SAC's critic values at the batch's `(obs, actions)` and their soft TD targets
/// `y` (each `[b]`, `y` without autodiff): the next actions sampled from `actor` (the valid
/// model) with the normals `eps`, valued by the `target` critics; `[rewards, not_done]` `[b]`
/// each.
#[allow(clippy::too_many_arguments)]
fn continuous_q(
    tg: &TanhGaussian,
    (actor, target): (&Net, &Critics),
    critics: &Critics,
    [obs, actions]: [Tensor<2>; 2],
    next: Tensor<2>,
    [rewards, not_done]: [Tensor<1>; 2],
    alpha: f32,
    gamma: f32,
    eps: Tensor<2>,
) -> (Tensor<1>, Tensor<1>, Tensor<1>) {
    let b = obs.dims()[0];
    let (mean, log_std) = Sac::gaussian(actor.forward(next.clone(), None), tg.action_dim());
    let (next_a, next_logp) = tg.rsample(mean, log_std, eps);
    let t1 = target.qf1.forward(next.clone(), Some(next_a.clone()));
    let t2 = target.qf2.forward(next, Some(next_a));
    let v = t1.min_pair(t2).reshape([b]) - next_logp.mul_scalar(alpha);
    let y = rewards + not_done * v.mul_scalar(gamma);
    let q1 = critics.qf1.forward(obs.clone(), Some(actions.clone())).reshape([b]);
    let q2 = critics.qf2.forward(obs, Some(actions)).reshape([b]);
    (q1, q2, y)
}

/// Continuous SAC's actor loss, `mean(alpha logp - min(Q1, Q2))` of reparameterised samples
/// (normals `eps`) from the actor's outputs `out`, and their log-probabilities `[b]`.
fn continuous_actor_loss(
    tg: &TanhGaussian,
    out: Tensor<2>,
    critics: &Critics,
    obs: &Tensor<2>,
    alpha: f32,
    eps: Tensor<2>,
) -> (Tensor<1>, Tensor<1>) {
    let b = obs.dims()[0];
    let (mean, log_std) = Sac::gaussian(out, tg.action_dim());
    let (pi, logp) = tg.rsample(mean, log_std, eps);
    let q = critics.qf1.forward(obs.clone(), Some(pi.clone())).min_pair(critics.qf2.forward(obs.clone(), Some(pi)));
    let loss = (logp.clone().mul_scalar(alpha) - q.reshape([b])).mean();
    (loss, logp)
}

/// The actor and critics, built under one seeding (see [`seeded`]).
#[derive(Module, Debug)]
struct Nets {
    actor: Net,
    critics: Critics,
}

/// A trained SAC actor as evaluation sees it: the mode (`tanh(mean)`, the argmax) or samples.
pub struct SacPolicy {
    infer: ActorInfer,
    kind: Kind,
    od: usize,
    device: Device,
}

impl Policy for SacPolicy {
    fn act(&self, obs: &[f32], n: usize, mode: Sampling<'_>) -> Result<Vec<f32>> {
        let out = self.infer.forward(obs, n, self.od, &self.device)?;
        Ok(act(&self.kind, &out, n, mode))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::offpolicy::params;
    use rand::SeedableRng;

    fn floats(m: &impl Module) -> Vec<f32> {
        params(m).into_iter().flat_map(|t| t.into_data().try_to_vec::<f32>().unwrap()).collect()
    }

    /// On a shared torso the critics' loss trains the torso and the actor's loss reaches only
    /// the actor's head; the acting network is that torso and head.
    #[test]
    fn a_shared_torso_learns_from_the_critics_only() {
        let cfg = TrainConfig::from_toml(
            "[env]\nenv = \"pixel_lander\"\nobs = \"pixels\"\naction_repeat = 4\n[env.params]\naction_mode = \"discrete\"\n\
             [sac]\nnum_envs = 4\nbuffer_size = 400\nlearning_starts = 1000000\ntotal_timesteps = 100000000\n\
             batch_size = 8\nencoder = \"shared\"\n",
            &[],
        )
        .unwrap();
        let mut sac = Sac::open(&cfg, &SimBackend::cpu(), &Device::flex().autodiff(), None, None).unwrap();
        assert!(sac.actor.cnn.is_none() && sac.critics.qf1.cnn.is_none() && sac.critics.torso.is_some());
        while sac.replay_len() < 64 {
            sac.iterate().unwrap();
        }
        let mut rng = StdRng::seed_from_u64(3);
        let torso = |s: &Sac| floats(s.critics.torso.as_ref().unwrap());
        let (t0, h0) = (torso(&sac), floats(&sac.actor));
        let obs = sac.col.replay.minibatch(8, &mut rng, &sac.device).obs;
        sac.actor_step(&obs, sac.alpha(), &mut rng);
        assert_eq!(torso(&sac), t0, "the actor's step leaves the torso");
        assert_ne!(floats(&sac.actor), h0, "and moves the actor's head");
        sac.update(&mut rng);
        assert_ne!(torso(&sac), t0, "a critic update moves the torso");
        // Acting reads the torso the critics train: after `refresh`, the host copy's logits
        // are the burn torso and head's.
        sac.refresh().unwrap();
        let x: Vec<f32> = (0..2 * crate::learn::nets::PIXEL_OBS).map(|i| (i * 37 % 256) as f32).collect();
        let host = sac.infer.forward(&x, 2, sac.od, &sac.device).unwrap();
        let feats = sac.critics.torso.as_ref().unwrap().valid().forward(tensor2(x, 2, sac.od, &sac.device).inner());
        let burn: Vec<f32> = sac.actor.valid().forward(feats, None).into_data().try_to_vec().unwrap();
        assert_eq!(host.len(), burn.len());
        assert!(host.iter().zip(&burn).all(|(a, b)| (a - b).abs() <= 1e-3 * (1.0 + b.abs())), "{host:?} vs {burn:?}");
    }
}
