//! DQN (Mnih et al. 2015) as CleanRL's `dqn.py` / `dqn_atari.py` write it, on the whole
//! batch: an epsilon-greedy policy fills the replay buffer (one transition per instance per
//! batch step), and every `train_frequency` batch steps `gradient_steps` minibatch updates
//! regress `Q(s, a)` on `r + gamma * max_a' Q_target(s', a')` (not bootstrapped where the
//! episode terminated; a truncated one bootstraps from its final observation). Options: Double
//! DQN (`double_q`), Huber loss, soft target updates (`tau < 1`), n-step returns (`n_steps`:
//! `r + gamma r' + ... + gamma^n max_a' Q_target(s_n, a')`, summed by the replay buffer),
//! DrQ's random shift of the sampled pixel stacks (`random_shift`, `learn::augment`).
//!
//! One iteration is `ceil(1000 / num_envs)` batch steps, one `metrics.csv` row.

use crate::learn::config::dqn as config;

pub mod fused;
pub use config::{DqnConfig, TdLoss};

use crate::envs::ActionSpace;
use crate::envs::ObsMode;
use crate::error::{Error, Result};
use crate::learn::config::TrainConfig;
use crate::learn::core::device::SimBackend;
use crate::learn::core::dist::Sampling;
use crate::learn::core::obs::obs_len;
use crate::learn::core::policy::Policy;
use crate::learn::nets::fused::write_params;
use crate::learn::nets::{CNN_FEATURES, Cnn, Infer, Mlp, TorsoMlp, seeded};
use crate::learn::offpolicy::augment;
use crate::learn::offpolicy::{Collector, Counters, OffPolicy, Schedule, polyak, run_iteration, tensor1};
use crate::learn::run::Metrics;
use crate::learn::run::checkpoint::{Checkpoint, load_module, load_optimizer, module_bytes, optimizer_part};

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use rand::RngExt;
use rand::rngs::StdRng;
use std::path::PathBuf;

/// The Q-network: `[b, obs] -> [b, |A|]`; pixels through a CNN torso and a linear head
/// (`pixels+state`: on the CNN's features and the scalars).
#[derive(Module, Debug)]
pub struct QNetwork {
    pub cnn: Option<Cnn>,
    pub head: Mlp,
}

impl QNetwork {
    pub fn new(
        obs_dim: usize,
        hidden: &[usize],
        actions: usize,
        pixels: Option<crate::learn::nets::CnnArch>,
        scalars: usize,
        device: &Device,
    ) -> Self {
        match pixels {
            Some(arch) => Self {
                cnn: Some(Cnn::new(arch, device).with_scalars(scalars)),
                head: Mlp::relu(CNN_FEATURES + scalars, &[], actions, device),
            },
            None => Self { cnn: None, head: Mlp::relu(obs_dim, hidden, actions, device) },
        }
    }

    pub fn forward(&self, obs: Tensor<2>) -> Tensor<2> {
        let x = match &self.cnn {
            Some(c) => c.forward(obs),
            None => obs,
        };
        self.head.forward(x)
    }
}

impl TorsoMlp for QNetwork {
    fn torso(&self) -> Option<&Cnn> {
        self.cnn.as_ref()
    }
    fn mlp(&self) -> &Mlp {
        &self.head
    }
    fn forward_obs(&self, obs: Tensor<2>) -> Tensor<2> {
        self.forward(obs)
    }
}

/// Q-values for acting.
type QInfer = Infer<QNetwork>;

fn argmax(row: &[f32]) -> usize {
    row.iter().enumerate().fold(0, |b, (j, &v)| if v > row[b] { j } else { b })
}

/// Epsilon-greedy actions for `n` rows of Q-values.
fn epsilon_greedy(q: &[f32], k: usize, eps: f64, rng: &mut StdRng) -> Vec<f32> {
    q.chunks_exact(k)
        .map(|row| if rng.random::<f64>() < eps { rng.random_range(0..k) } else { argmax(row) } as f32)
        .collect()
}

/// The training state.
pub struct Dqn {
    pub cfg: DqnConfig,
    device: Device,
    pub q: QNetwork,
    /// Without autodiff.
    target: QNetwork,
    optim: ModuleOptimizer,
    col: Collector,
    pub counters: Counters,
    actions: usize,
    od: usize,
    infer: QInfer,
    /// The last update's TD loss and mean Q of the taken actions.
    last: Option<(Tensor<1>, Tensor<1>)>,
    /// The fused update's flat networks and Adam state (`dqn.fused = true` where it applies); `q`
    /// is written back after each round of updates, `target` when a checkpoint is taken.
    /// `None`: burn's `optim` trains.
    pub fused: Option<fused::FusedQ>,
    /// The fused update's last TD loss and mean Q.
    last_host: Option<(f32, f32)>,
}

impl Dqn {
    /// The learner for a run config, fresh or from a checkpoint (`replay`: the replay file to
    /// restore before the first step).
    pub fn open(
        cfg: &TrainConfig,
        sim: &SimBackend,
        device: &Device,
        ck: Option<&Checkpoint>,
        replay: Option<PathBuf>,
    ) -> Result<Self> {
        let crate::learn::config::AlgoConfig::Dqn(c) = &cfg.algo else {
            return Err(Error::Config(format!("[{}] is not DQN's table", cfg.algo.name())));
        };
        let (counters, env) = Counters::open_run(cfg, ck, sim, c.num_envs, "dqn")?;
        let actions = match env.action_space() {
            ActionSpace::Discrete(k) => *k as usize,
            other => {
                return Err(Error::Config(format!(
                    "[dqn] needs a discrete action space; {}'s is {} (a discrete mode of the env, e.g. env.params.action_mode = \"discrete\", where it has one)",
                    cfg.env.env,
                    other.describe()
                )));
            }
        };
        let od = obs_len(env.as_ref());
        let pixels = env.obs_mode().pixels().then_some(c.cnn);
        if env.obs_mode() == ObsMode::Hybrid && c.random_shift > 0 {
            return Err(Error::invalid(
                "dqn.random_shift",
                format!(
                    "{}; it shifts pixel stacks alone, not env.obs = \"pixels+state\"'s rows, expected 0",
                    c.random_shift
                ),
            ));
        }
        if pixels.is_none() && c.random_shift > 0 {
            return Err(Error::invalid(
                "dqn.random_shift",
                format!(
                    "{}; it shifts pixel stacks, and {}'s observations are states (env.obs = \"pixels\", or 0)",
                    c.random_shift, cfg.env.env
                ),
            ));
        }
        let q = seeded(cfg.run.seed, device, |d| {
            QNetwork::new(env.obs_dim(), &c.hidden, actions, pixels, env.scalar_dim(), d)
        });
        let mut col = Collector::for_learner(env, "dqn.buffer_size", c.buffer_size, device, cfg.run.replay_on_device)?;
        col.replay.set_returns(c.n_steps, c.gamma);
        let mut dqn = Self {
            cfg: c.clone(),
            device: device.clone(),
            target: q.valid(),
            infer: QInfer::new(&q)?,
            q,
            optim: AdamConfig::new().with_epsilon(c.adam_eps as f32).init(),
            col,
            counters,
            actions,
            od,
            last: None,
            fused: None,
            last_host: None,
        };
        if let Some(ck) = ck {
            dqn.q = load_module(dqn.q.clone(), &ck.learner, "q")?;
            dqn.target = load_module(dqn.target.clone(), &ck.learner, "target")?;
            dqn.infer = QInfer::new(&dqn.q)?;
        }
        let use_fused = c.fused && fused::applies(&dqn.q);
        if use_fused {
            dqn.fused = Some(fused::FusedQ::new(&dqn.q, &dqn.target, c.adam_eps as f32)?);
        }
        if let Some(ck) = ck {
            let flat = dqn.fused.as_mut().map(|f| &mut f.adam);
            dqn.optim = load_optimizer(&ck.learner, "dqn.fused", "", flat, dqn.optim.clone())?;
        }
        if let Some(path) = replay {
            dqn.col.restore_later(path);
        }
        Ok(dqn)
    }

    fn update(&mut self, rng: &mut StdRng) {
        if let Some(f) = self.fused.as_mut() {
            let batch = self.col.replay.sample(self.cfg.batch_size, rng);
            self.last_host = Some(f.step(&batch, &self.cfg));
            self.counters.updates += 1;
            if self.counters.updates.is_multiple_of(self.cfg.target_network_frequency) {
                f.update_target(self.cfg.tau);
            }
            return;
        }
        let (c, d) = (&self.cfg, &self.device);
        let batch = self.col.replay.minibatch(c.batch_size, rng, d);
        let obs = augment::random_shift(batch.obs, c.random_shift, rng);
        let next = augment::random_shift(batch.next_obs, c.random_shift, rng);
        let td = TdBatch {
            actions: &batch.actions,
            rewards: &batch.rewards,
            terminated: &batch.terminated,
            discounts: &batch.discounts,
        };
        let (loss, old) = td_loss(&self.q, &self.target, obs, next, &td, c, d);
        self.last = Some((loss.clone().detach(), old.detach().mean()));
        let grads = GradientsParams::from_grads(loss.backward(), &self.q);
        self.q = self.optim.step(c.learning_rate, self.q.clone(), grads);
        self.counters.updates += 1;
        if self.counters.updates.is_multiple_of(c.target_network_frequency) {
            self.target = polyak(self.target.clone(), &self.q, c.tau);
        }
    }

    pub fn iterate(&mut self) -> Result<Metrics> {
        let (steps, secs) = run_iteration(self)?;
        // Epsilon of the iteration's last batch step.
        let eps = self.cfg.epsilon(self.counters.global_step.saturating_sub(self.cfg.num_envs as u64));
        let scalar = |t: &Tensor<1>| t.clone().into_scalar::<f32>() as f64;
        let (td, qv) = match (&self.last_host, &self.last) {
            (Some((l, q)), _) => (*l as f64, *q as f64),
            (None, Some((l, q))) => (scalar(l), scalar(q)),
            (None, None) => (f64::NAN, f64::NAN),
        };
        let mut values = self.col.take_episodes();
        values.extend([
            ("charts/epsilon", eps),
            ("charts/SPS", steps as f64 / secs),
            ("losses/td_loss", td),
            ("losses/q_values", qv),
        ]);
        Ok(Metrics { global_step: self.counters.global_step, update: self.counters.iteration, values })
    }
}

/// A minibatch's actions (indices), rewards, termination flags and discounts, `[b]` each.
pub(crate) struct TdBatch<'a> {
    pub actions: &'a [f32],
    pub rewards: &'a [f32],
    pub terminated: &'a [f32],
    pub discounts: &'a [f32],
}

/// DQN's TD loss on burn's ops for a sampled minibatch `batch` whose observations are `obs`
/// and `next` (after any augmentation): the loss, and `Q(s, a)` of the taken actions `[b]`.
pub(crate) fn td_loss(
    q: &QNetwork,
    target: &QNetwork,
    obs: Tensor<2>,
    next: Tensor<2>,
    batch: &TdBatch<'_>,
    c: &DqnConfig,
    d: &Device,
) -> (Tensor<1>, Tensor<1>) {
    let b = batch.rewards.len();
    let k = target.head.layers.last().map_or(0, |l| l.weight.val().dims()[1]);
    let target_q = target.forward(next.clone()); // [b, k]
    let next_value = if c.double_q {
        let pick = q.valid().forward(next).argmax(1); // [b, 1]
        target_q.gather(1, pick)
    } else {
        target_q.max_dim(1)
    }
    .reshape([b]);
    let not_done = tensor1(batch.terminated.to_vec(), d).inner().neg().add_scalar(1.0);
    let discount = not_done * tensor1(batch.discounts.to_vec(), d).inner();
    let y = tensor1(batch.rewards.to_vec(), d).inner() + next_value * discount;
    let idx: Vec<i64> = batch.actions.iter().map(|&a| (a as i64).clamp(0, k as i64 - 1)).collect();
    let idx = Tensor::<2, Int>::from_data(TensorData::new(idx, [b, 1]), d);
    let old = q.forward(obs).gather(1, idx).reshape([b]);
    let err = old.clone() - y;
    let loss = match c.loss {
        TdLoss::Mse => err.powf_scalar(2.0).mean(),
        TdLoss::Huber => {
            // 0.5 e^2 inside |e| < 1, |e| - 0.5 outside: with q = min(|e|, 1), 0.5 q^2 + (|e| - q).
            let a = err.abs();
            let q = a.clone().clamp_max(1.0);
            (q.clone().powf_scalar(2.0).mul_scalar(0.5) + (a - q)).mean()
        }
    };
    (loss, old)
}

impl OffPolicy for Dqn {
    fn table(&self) -> &'static str {
        "dqn"
    }

    crate::learn::offpolicy::collector_and_counters!();

    fn schedule(&self) -> Schedule {
        Schedule::of(&self.cfg.sizes())
    }

    fn act(&mut self, rng: &mut StdRng) -> Result<Vec<f32>> {
        let eps = self.cfg.epsilon(self.counters.global_step);
        let q = match self.fused.as_mut() {
            Some(f) => f.q_values(&self.col.obs, self.cfg.num_envs),
            None => self.infer.forward(&self.col.obs, self.cfg.num_envs, self.od, &self.device)?,
        };
        Ok(epsilon_greedy(&q, self.actions, eps, rng))
    }

    fn update(&mut self, rng: &mut StdRng) {
        Dqn::update(self, rng)
    }

    fn refresh(&mut self) -> Result<()> {
        match &self.fused {
            // Acting reads the flat network; `q` follows it for whoever reads the model.
            Some(f) => self.q = write_params(self.q.clone(), &f.q),
            None => self.infer = QInfer::new(&self.q)?,
        }
        Ok(())
    }

    fn learn_iteration(&mut self) -> Result<Metrics> {
        self.iterate()
    }

    fn parts(&self) -> Result<Vec<(String, Vec<u8>)>> {
        let (q, target) = match &self.fused {
            Some(f) => f.write_to(self.q.clone(), self.target.clone()),
            None => (self.q.clone(), self.target.clone()),
        };
        Ok(vec![
            ("q".into(), module_bytes(&q)?),
            ("target".into(), module_bytes(&target)?),
            optimizer_part("", self.fused.as_ref().map(|f| &f.adam), &self.optim)?,
        ])
    }

    fn acting_policy(&self) -> Result<Box<dyn Policy>> {
        let q = match &self.fused {
            Some(f) => write_params(self.q.clone(), &f.q),
            None => self.q.clone(),
        };
        Ok(Box::new(DqnPolicy {
            infer: QInfer::new(&q)?,
            actions: self.actions,
            od: self.od,
            eps: self.cfg.end_e,
            device: self.device.clone(),
        }))
    }
}

/// A trained Q-network as evaluation sees it: greedy, or (sampled) epsilon-greedy at `end_e`.
pub struct DqnPolicy {
    infer: QInfer,
    actions: usize,
    od: usize,
    eps: f64,
    device: Device,
}

impl Policy for DqnPolicy {
    fn act(&self, obs: &[f32], n: usize, mode: Sampling<'_>) -> Result<Vec<f32>> {
        let q = self.infer.forward(obs, n, self.od, &self.device)?;
        Ok(match mode {
            Sampling::Mode => q.chunks_exact(self.actions).map(|r| argmax(r) as f32).collect(),
            Sampling::Sample(rng) => epsilon_greedy(&q, self.actions, self.eps, rng),
        })
    }
}
