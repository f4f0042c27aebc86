//! TD3 (Fujimoto et al. 2018, CleanRL's `td3_continuous_action.py`) and DDPG (Lillicrap et
//! al. 2016, CleanRL's `ddpg_continuous_action.py`) on the whole batch, for `Box` action
//! spaces:
//!
//! - a deterministic actor `tanh(mlp(s)) * scale + bias` onto the Box; exploration adds
//!   Gaussian noise of std `exploration_noise * scale` and clips to the Box;
//! - TD3: twin `Q(s, a)` critics, the TD target from the minimum of the two target critics at
//!   the target actor's action plus clipped noise (`policy_noise`, `noise_clip`, in units of
//!   the action scale); DDPG: one critic, the target action without noise;
//! - every `policy_frequency` critic updates, one actor step on `-Q1(s, actor(s))` and a
//!   Polyak update of every target network (as CleanRL: the targets move with the actor).
//!
//! Transitions come from [`Collector`] (uniform random actions for `learning_starts`);
//! `gradient_steps` updates run every `train_freq` batch steps. A truncated episode
//! bootstraps from its final observation. On pixels each network has its own CNN torso
//! (`td3.cnn`): the actor a linear head on it, the critics the action joined to its features
//! through `hidden`.

use crate::learn::config::td3 as config;

pub mod fused;

pub use config::{Td3Config, Variant};

use crate::envs::{ActionSpace, ObsMode};
use crate::error::{Error, Result};
use crate::learn::config::{AlgoConfig, TrainConfig};
use crate::learn::core::device::SimBackend;
use crate::learn::core::dist::{Sampling, TanhGaussian};
use crate::learn::core::obs::obs_len;
use crate::learn::core::policy::Policy;
use crate::learn::nets::{Infer, TorsoNet, seeded};
use crate::learn::offpolicy::{Collector, Counters, OffPolicy, Schedule, polyak, run_iteration, tensor1, tensor2};
use crate::learn::run::Metrics;
use crate::learn::run::checkpoint::{Checkpoint, load_module, load_optimizer, module_bytes, optimizer_part};

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use rand::rngs::StdRng;
use std::path::PathBuf;

/// The critics: `qf2` only with TD3's twin.
#[derive(Module, Debug)]
pub struct Critics {
    pub qf1: TorsoNet,
    pub qf2: Option<TorsoNet>,
}

/// The actor's map onto the Box, and its exploration noise.
#[derive(Clone, Debug)]
struct Acting {
    box_map: TanhGaussian,
    low: Vec<f32>,
    high: Vec<f32>,
    /// The exploration noise's std per component (`exploration_noise * scale`).
    noise_std: Vec<f32>,
}

impl Acting {
    /// Env actions from `n` rows of actor outputs: `tanh(out) * scale + bias`, with
    /// [`Sampling::Sample`] plus the exploration noise, clipped to the Box.
    fn act(&self, out: &[f32], n: usize, mut mode: Sampling<'_>) -> Vec<f32> {
        let d = self.low.len();
        let (scale, bias) = (self.box_map.scale(), self.box_map.bias());
        let eps = match &mut mode {
            Sampling::Sample(rng) => Some(self.box_map.host_normals(n, rng)),
            Sampling::Mode => None,
        };
        (0..n * d)
            .map(|i| {
                let j = i % d;
                let a = out[i].tanh() * scale[j] + bias[j];
                match &eps {
                    Some(e) => (a + e[i] * self.noise_std[j]).clamp(self.low[j], self.high[j]),
                    None => a,
                }
            })
            .collect()
    }

    /// `[1, d]` of `v`, expanded to `[b, d]`, without autodiff.
    fn row(v: &[f32], b: usize, device: &Device) -> Tensor<2> {
        Tensor::<2>::from_data(TensorData::new(v.to_vec(), [1, v.len()]), device).inner().expand([b, v.len()])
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
}

/// The training state.
pub struct Td3 {
    pub cfg: Td3Config,
    device: Device,
    pub actor: TorsoNet,
    pub critics: Critics,
    /// Without autodiff.
    target_actor: TorsoNet,
    target: Critics,
    actor_optim: ModuleOptimizer,
    q_optim: ModuleOptimizer,
    col: Collector,
    pub counters: Counters,
    acting: Acting,
    od: usize,
    infer: Infer<TorsoNet>,
    last: Last,
    /// The fused update's flat networks and Adam states (`td3.fused = true` where it
    /// applies); the modules above are then as they were at the start and are written from
    /// it where they are read (checkpoints, the evaluation policy).
    pub fused: Option<fused::FusedTd3>,
}

/// The actor and critics, built under one seeding (see [`seeded`]).
#[derive(Module, Debug)]
struct Nets {
    actor: TorsoNet,
    critics: Critics,
}

impl Td3 {
    /// The learner for a run config, fresh or from a checkpoint (`replay`: the replay file to
    /// restore before the first step).
    pub fn open(
        cfg: &TrainConfig,
        sim: &SimBackend,
        device: &Device,
        ck: Option<&Checkpoint>,
        replay: Option<PathBuf>,
    ) -> Result<Self> {
        let AlgoConfig::Td3(c) = &cfg.algo else {
            return Err(Error::Config(format!("[{}] is not TD3's or DDPG's table", cfg.algo.name())));
        };
        let table = c.variant.table();
        let (counters, env) = Counters::open_run(cfg, ck, sim, c.num_envs, table)?;
        let ActionSpace::Box { low, high } = env.action_space().clone() else {
            return Err(Error::Config(format!(
                "[{table}] takes a continuous (Box) action space; {}'s is {} (env.params.action_mode = \"continuous\", where the env has one)",
                cfg.env.env,
                env.action_space().describe()
            )));
        };
        let box_map =
            TanhGaussian::new(env.action_space()).ok_or_else(|| Error::Config("a Box without bounds".into()))?;
        let noise_std = box_map.scale().iter().map(|s| s * c.exploration_noise).collect();
        let acting = Acting { box_map, low, high, noise_std };
        let pixels = (env.obs_mode() == ObsMode::Pixels).then_some(c.cnn);
        crate::learn::offpolicy::refuse_hybrid(env.as_ref(), cfg.algo.name())?;
        let (od, obs_dim, d) = (obs_len(env.as_ref()), env.obs_dim(), acting.low.len());
        let Nets { actor, critics } = seeded(cfg.run.seed, device, |dev| {
            let q = || TorsoNet::q(obs_dim, d, &c.hidden, pixels, dev);
            let actor = TorsoNet::new(obs_dim, &c.hidden, d, pixels, dev);
            let qf1 = q();
            Nets { actor, critics: Critics { qf1, qf2: c.twin().then(q) } }
        });
        let col = Collector::for_learner(
            env,
            &format!("{table}.buffer_size"),
            c.buffer_size,
            device,
            cfg.run.replay_on_device,
        )?;
        let adam = || AdamConfig::new().with_epsilon(c.adam_eps as f32).init();
        let mut td3 = Self {
            cfg: c.clone(),
            device: device.clone(),
            target_actor: actor.valid(),
            target: critics.valid(),
            infer: Infer::new(&actor)?,
            actor,
            critics,
            actor_optim: adam(),
            q_optim: adam(),
            col,
            counters,
            acting,
            od,
            last: Last::default(),
            fused: None,
        };
        if let Some(ck) = ck {
            let s = &ck.learner;
            td3.actor = load_module(td3.actor.clone(), s, "actor")?;
            td3.critics = load_module(td3.critics.clone(), s, "critics")?;
            td3.target_actor = load_module(td3.target_actor.clone(), s, "target_actor")?;
            td3.target = load_module(td3.target.clone(), s, "target")?;
            td3.infer = Infer::new(&td3.actor)?;
        }
        if c.fused && fused::applies(&td3.actor, &td3.critics) {
            let nets = (&td3.actor, &td3.critics, &td3.target_actor, &td3.target);
            td3.fused = Some(fused::FusedTd3::new(nets, c.adam_eps as f32)?);
        }
        if let Some(ck) = ck {
            let (s, key) = (&ck.learner, format!("{table}.fused"));
            let (a, q) = match td3.fused.as_mut() {
                Some(f) => (Some(&mut f.actor_adam), Some(&mut f.q_adam)),
                None => (None, None),
            };
            td3.actor_optim = load_optimizer(s, &key, "actor_", a, td3.actor_optim.clone())?;
            td3.q_optim = load_optimizer(s, &key, "q_", q, td3.q_optim.clone())?;
        }
        if let Some(path) = replay {
            td3.col.restore_later(path);
        }
        Ok(td3)
    }

    /// Transitions in the replay buffer.
    pub fn replay_len(&self) -> usize {
        self.col.replay.len()
    }

    /// The modules as the fused update's flat buffers have them (or as they are).
    fn modules(&self) -> (TorsoNet, Critics, TorsoNet, Critics) {
        let now = (self.actor.clone(), self.critics.clone(), self.target_actor.clone(), self.target.clone());
        match &self.fused {
            Some(f) => f.write_to(now.0, now.1, now.2, now.3),
            None => now,
        }
    }

    /// [`Td3::update`] on the flat buffers, drawing from `rng` as the burn path does.
    fn fused_update(&mut self, rng: &mut StdRng) {
        let c = &self.cfg;
        let Some(f) = self.fused.as_mut() else { unreachable!("called with the fused update built") };
        let batch = self.col.replay.sample(c.batch_size, rng);
        let eps = c.twin().then(|| self.acting.box_map.host_normals(c.batch_size, rng));
        f.critic_step(&batch, eps.as_deref(), &self.acting, c);
        self.counters.updates += 1;
        if self.counters.updates.is_multiple_of(c.policy_frequency) {
            f.actor_step(&batch.obs, &self.acting, c);
            f.update_targets(c.tau);
        }
    }

    /// One critic update from a replay minibatch, and the delayed actor and target updates
    /// when due (public for the benches).
    pub fn update(&mut self, rng: &mut StdRng) {
        if self.fused.is_some() {
            return self.fused_update(rng);
        }
        let (c, dev) = (self.cfg.clone(), self.device.clone());
        let (b, d) = (c.batch_size, self.acting.low.len());
        let batch = self.col.replay.minibatch(b, rng, &dev);
        let (obs, next) = (batch.obs, batch.next_obs);
        let not_done = tensor1(batch.terminated, &dev).inner().neg().add_scalar(1.0);
        let rewards = tensor1(batch.rewards, &dev).inner();
        let box_map = &self.acting.box_map;
        // The target action: the target actor's, smoothed with clipped noise (TD3).
        let mut next_a = box_map.mode(self.target_actor.forward(next.clone(), None));
        if c.twin() {
            let eps = tensor2(box_map.host_normals(b, rng), b, d, &dev).inner();
            let noise = eps.mul_scalar(c.policy_noise).clamp(-c.noise_clip, c.noise_clip)
                * Acting::row(box_map.scale(), b, &dev);
            next_a = (next_a + noise).max_pair(Acting::row(&self.acting.low, b, &dev)).min_pair(Acting::row(
                &self.acting.high,
                b,
                &dev,
            ));
        }
        let t1 = self.target.qf1.forward(next.clone(), Some(next_a.clone()));
        let t = match &self.target.qf2 {
            Some(q2) => t1.min_pair(q2.forward(next, Some(next_a))),
            None => t1,
        };
        let y = rewards + not_done * t.reshape([b]).mul_scalar(c.gamma);
        let a = tensor2(batch.actions, b, d, &dev);
        let q1 = self.critics.qf1.forward(obs.clone(), Some(a.clone())).reshape([b]);
        let l1 = (q1.clone() - y.clone()).powf_scalar(2.0).mean();
        self.last.qf1_values = Some(q1.detach().mean());
        self.last.qf1_loss = Some(l1.clone().detach());
        let loss = match &self.critics.qf2 {
            Some(qf2) => {
                let q2 = qf2.forward(obs.clone(), Some(a)).reshape([b]);
                let l2 = (q2.clone() - y).powf_scalar(2.0).mean();
                self.last.qf2_values = Some(q2.detach().mean());
                self.last.qf2_loss = Some(l2.clone().detach());
                l1 + l2
            }
            None => l1,
        };
        let grads = GradientsParams::from_grads(loss.backward(), &self.critics);
        self.critics = self.q_optim.step(c.learning_rate, self.critics.clone(), grads);
        self.counters.updates += 1;

        if self.counters.updates.is_multiple_of(c.policy_frequency) {
            // The critic held fixed; the gradient flows through it into the action.
            let critics = self.critics.clone().no_grad();
            let pi = box_map.mode(self.actor.forward(obs.clone(), None));
            let actor_loss = critics.qf1.forward(obs, Some(pi)).mean().neg();
            self.last.actor_loss = Some(actor_loss.clone().detach());
            let grads = GradientsParams::from_grads(actor_loss.backward(), &self.actor);
            self.actor = self.actor_optim.step(c.learning_rate, self.actor.clone(), grads);
            self.target_actor = polyak(self.target_actor.clone(), &self.actor, c.tau);
            self.target = polyak(self.target.clone(), &self.critics, c.tau);
        }
    }

    pub fn iterate(&mut self) -> Result<Metrics> {
        let (steps, secs) = run_iteration(self)?;
        let scalar = |t: &Option<Tensor<1>>| t.as_ref().map_or(f64::NAN, |t| t.clone().into_scalar::<f32>() as f64);
        let l = &self.last;
        // [qf1 values, qf1 loss, actor loss, qf2 values, qf2 loss]; NaN before the first update.
        let [v1, l1, actor, v2, l2] = match &self.fused {
            Some(f) if self.counters.updates > 0 => {
                let f = &f.last;
                [f.qf1.values, f.qf1.loss, f.actor_loss.unwrap_or(f32::NAN), f.qf2.values, f.qf2.loss].map(f64::from)
            }
            Some(_) => [f64::NAN; 5],
            None => [&l.qf1_values, &l.qf1_loss, &l.actor_loss, &l.qf2_values, &l.qf2_loss].map(scalar),
        };
        let mut values = self.col.take_episodes();
        values.extend([("charts/SPS", steps as f64 / secs), ("losses/qf1_values", v1), ("losses/qf1_loss", l1)]);
        if self.cfg.twin() {
            // CleanRL logs the mean of the two.
            values.extend([("losses/qf2_values", v2), ("losses/qf2_loss", l2), ("losses/qf_loss", (l1 + l2) / 2.0)]);
        }
        values.push(("losses/actor_loss", actor));
        Ok(Metrics { global_step: self.counters.global_step, update: self.counters.iteration, values })
    }
}

impl OffPolicy for Td3 {
    fn table(&self) -> &'static str {
        self.cfg.variant.table()
    }

    crate::learn::offpolicy::collector_and_counters!();

    fn schedule(&self) -> Schedule {
        Schedule::of(&self.cfg.sizes())
    }

    fn act(&mut self, rng: &mut StdRng) -> Result<Vec<f32>> {
        let n = self.cfg.num_envs;
        if let Some(f) = self.fused.as_mut() {
            return Ok(self.acting.act(f.actor_out(&self.col.obs, n), n, Sampling::Sample(rng)));
        }
        let out = self.infer.forward(&self.col.obs, n, self.od, &self.device)?;
        Ok(self.acting.act(&out, n, Sampling::Sample(rng)))
    }

    fn update(&mut self, rng: &mut StdRng) {
        Td3::update(self, rng)
    }

    fn refresh(&mut self) -> Result<()> {
        // The fused update acts from its flat actor.
        if self.fused.is_none() {
            self.infer = Infer::new(&self.actor)?;
        }
        Ok(())
    }

    fn learn_iteration(&mut self) -> Result<Metrics> {
        self.iterate()
    }

    fn parts(&self) -> Result<Vec<(String, Vec<u8>)>> {
        let (actor, critics, target_actor, target) = self.modules();
        let f = self.fused.as_ref();
        Ok(vec![
            ("actor".into(), module_bytes(&actor)?),
            ("critics".into(), module_bytes(&critics)?),
            ("target_actor".into(), module_bytes(&target_actor)?),
            ("target".into(), module_bytes(&target)?),
            optimizer_part("actor_", f.map(|f| &f.actor_adam), &self.actor_optim)?,
            optimizer_part("q_", f.map(|f| &f.q_adam), &self.q_optim)?,
        ])
    }

    fn acting_policy(&self) -> Result<Box<dyn Policy>> {
        let (actor, ..) = self.modules();
        Ok(Box::new(Td3Policy {
            infer: Infer::new(&actor)?,
            acting: self.acting.clone(),
            od: self.od,
            device: self.device.clone(),
        }))
    }

    fn describe(&self) -> Vec<String> {
        let c = &self.cfg;
        let what = match c.variant {
            Variant::Td3 => {
                format!("twin critics, target smoothing noise {} clipped at {}", c.policy_noise, c.noise_clip)
            }
            Variant::Ddpg => "one critic".to_string(),
        };
        vec![format!(
            "{}: {what}, exploration noise {}, actor every {} critic updates",
            c.variant.table(),
            c.exploration_noise,
            c.policy_frequency
        )]
    }
}

/// A trained TD3 / DDPG actor as evaluation sees it: its action, or (sampled) with the
/// exploration noise it trained with.
pub struct Td3Policy {
    infer: Infer<TorsoNet>,
    acting: Acting,
    od: usize,
    device: Device,
}

impl Policy for Td3Policy {
    fn act(&self, obs: &[f32], n: usize, mode: Sampling<'_>) -> Result<Vec<f32>> {
        let out = self.infer.forward(obs, n, self.od, &self.device)?;
        Ok(self.acting.act(&out, n, mode))
    }
}
