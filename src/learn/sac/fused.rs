//! Continuous SAC's update for state observations on the CPU learner as host steps over flat
//! parameter buffers (`sac.fused = true`, the default where it applies): the actor, both
//! critics and their targets as [`MlpLayout`]s over one buffer each, the tanh-Gaussian's
//! sample and log-probability with their gradients by hand, Adam and the Polyak targets on
//! the flat buffers. The twin critics run side by side on the two cores (`rayon::join`), and
//! the next actions with the target critics beside the critics' forward. The same losses as
//! [`super::continuous_q`] and [`super::continuous_actor_loss`] (a test compares the
//! gradients), in another float order.

use super::{Critics, LogAlpha, Net};
use crate::error::Result;
use crate::learn::config::sac::SacConfig;
use crate::learn::core::dist::{LN_2PI, TanhGaussian};
use crate::learn::core::optim::FlatAdam;
use crate::learn::nets::fused::{MlpLayout, MlpScratch, read_params, write_params};
use crate::learn::nets::on_host;
use crate::learn::offpolicy::critics::{concat_rows, polyak_flat, td_gradients};
use crate::learn::offpolicy::replay::HostSample;

/// Whether the fused update can train these networks: continuous actions, state
/// observations (no torso), the CPU learner.
pub fn applies(actor: &Net, critics: &Critics) -> bool {
    actor.cnn.is_none() && critics.torso.is_none() && critics.qf1.cnn.is_none() && on_host(&actor.mlp.device())
}

/// The last update's losses and values.
#[derive(Clone, Copy, Debug, Default)]
pub struct Losses {
    pub qf1_values: f32,
    pub qf2_values: f32,
    pub qf1_loss: f32,
    pub qf2_loss: f32,
    pub actor_loss: Option<f32>,
    pub alpha_loss: Option<f32>,
}

/// The actor's reparameterised samples of one batch and what their backward needs, per
/// `[rows, d]` element.
#[derive(Default)]
struct Squashed {
    /// Env actions `tanh(x) * scale + bias`.
    actions: Vec<f32>,
    /// `[rows]`.
    logp: Vec<f32>,
    /// `tanh(x)`, `exp(log_std)`, `tanh(raw log std)`.
    y: Vec<f32>,
    std: Vec<f32>,
    t: Vec<f32>,
}

/// The networks as flat buffers (`critics`: `qf1` then `qf2`, as [`read_params`] lays out
/// [`Critics`]), their Adam states and scratch.
pub struct FusedSac {
    pub actor: Vec<f32>,
    pub critics: Vec<f32>,
    pub target: Vec<f32>,
    pub log_alpha: [f32; 1],
    pub actor_adam: FlatAdam,
    pub q_adam: FlatAdam,
    pub alpha_adam: FlatAdam,
    tg: TanhGaussian,
    actor_l: MlpLayout,
    q_l: MlpLayout,
    s_actor: MlpScratch,
    s_act: MlpScratch,
    s_q: [MlpScratch; 2],
    s_t: [MlpScratch; 2],
    q_in: Vec<f32>,
    t_in: Vec<f32>,
    sq: Squashed,
    g_actor: Vec<f32>,
    g_q: Vec<f32>,
    d_q: [Vec<f32>; 2],
    dx: [Vec<f32>; 2],
    d_actor: Vec<f32>,
    /// The TD targets `[rows]`; the actor loss's gradient in the actions `[rows, d]`.
    y: Vec<f32>,
    da: Vec<f32>,
    pub last: Losses,
}

impl FusedSac {
    pub fn new(
        tg: &TanhGaussian,
        (actor, critics, target, log_alpha): (&Net, &Critics, &Critics, &LogAlpha),
        epsilon: f32,
    ) -> Result<Self> {
        let (a, _) = read_params(actor)?;
        let (q, _) = read_params(critics)?;
        let (t, _) = read_params(target)?;
        let (la, _) = read_params(log_alpha)?;
        let q_l = MlpLayout::of(&critics.qf1.mlp)?;
        assert_eq!(2 * q_l.len(), q.len(), "the critics are two MLPs of one layout");
        Ok(Self {
            actor_adam: FlatAdam::new(a.len(), epsilon),
            q_adam: FlatAdam::new(q.len(), epsilon),
            alpha_adam: FlatAdam::new(1, epsilon),
            g_actor: vec![0.0; a.len()],
            g_q: vec![0.0; q.len()],
            actor_l: MlpLayout::of(&actor.mlp)?.threads(2),
            q_l,
            tg: tg.clone(),
            actor: a,
            critics: q,
            target: t,
            log_alpha: [la[0]],
            s_actor: MlpScratch::default(),
            s_act: MlpScratch::default(),
            s_q: Default::default(),
            s_t: Default::default(),
            q_in: Vec::new(),
            t_in: Vec::new(),
            sq: Squashed::default(),
            d_q: Default::default(),
            dx: Default::default(),
            d_actor: Vec::new(),
            y: Vec::new(),
            da: Vec::new(),
            last: Losses::default(),
        })
    }

    /// The burn modules with the flat parameters written back.
    pub fn write_to(
        &self,
        actor: Net,
        critics: Critics,
        target: Critics,
        la: LogAlpha,
    ) -> (Net, Critics, Critics, LogAlpha) {
        (
            write_params(actor, &self.actor),
            write_params(critics, &self.critics),
            write_params(target, &self.target),
            write_params(la, &self.log_alpha),
        )
    }

    pub fn alpha(&self) -> f32 {
        self.log_alpha[0].exp()
    }

    /// The actor's outputs `[n, 2d]` (means, raw log stds) for `n` observations.
    pub fn actor_out(&mut self, obs: &[f32], n: usize) -> &[f32] {
        self.actor_l.forward(&self.actor, obs, n, &mut self.s_act);
        self.s_act.output()
    }

    /// One critic step on `b` (with `eps`, `[rows, d]` normals, for the next actions), at
    /// entropy coefficient `alpha`.
    pub fn critic_step(&mut self, b: &HostSample, eps: &[f32], alpha: f32, c: &SacConfig) {
        self.critic_gradients(b, eps, alpha, c.gamma);
        self.q_adam.step(c.q_lr as f32, &mut self.critics, &self.g_q);
    }

    /// Both critics' TD losses on `b` and their gradients into the gradient buffer; the
    /// losses and mean values into `self.last`.
    fn critic_gradients(&mut self, b: &HostSample, eps: &[f32], alpha: f32, gamma: f32) {
        let rows = b.rewards.len();
        let d = self.tg.action_dim();
        let od = b.obs.len() / rows;
        let half = self.q_l.len();
        let Self { actor, critics, target, tg, actor_l, q_l, s_actor, s_q, s_t, q_in, t_in, sq, .. } = self;
        let (q_l, actor_l, tg) = (&*q_l, &*actor_l, &*tg);
        let [sq1, sq2] = s_q;
        let [st1, st2] = s_t;
        let (c1, c2) = critics.split_at(half);
        let (t1, t2) = target.split_at(half);
        rayon::join(
            || {
                // The next actions and the target critics' values of them.
                actor_l.forward(actor, &b.next_obs, rows, s_actor);
                squash(tg, s_actor.output(), eps, rows, sq);
                concat_rows(&b.next_obs, od, &sq.actions, d, rows, t_in);
                let t_in = &*t_in;
                rayon::join(|| q_l.forward(t1, t_in, rows, st1), || q_l.forward(t2, t_in, rows, st2));
            },
            || {
                concat_rows(&b.obs, od, &b.actions, d, rows, q_in);
                let q_in = &*q_in;
                rayon::join(|| q_l.forward(c1, q_in, rows, sq1), || q_l.forward(c2, q_in, rows, sq2));
            },
        );
        let (t1, t2) = (self.s_t[0].output(), self.s_t[1].output());
        let y = &mut self.y;
        y.clear();
        y.extend((0..rows).map(|r| {
            let v = t1[r].min(t2[r]) - alpha * self.sq.logp[r];
            b.rewards[r] + (1.0 - b.terminated[r]) * (v * gamma)
        }));
        let Self { critics, q_l, s_q, q_in, g_q, d_q, y, .. } = self;
        let [q1, q2] = td_gradients(q_l, critics, q_in, rows, y, s_q, d_q, g_q);
        self.last.qf1_values = q1.values;
        self.last.qf2_values = q2.values;
        self.last.qf1_loss = q1.loss;
        self.last.qf2_loss = q2.loss;
    }

    /// The actor's gradient of `mean(alpha logp - min(Q1, Q2))` at `obs` (`eps`: the
    /// samples' normals) into the gradient buffer, the critics held fixed; returns the loss.
    /// The samples' log-probabilities stay in `self.sq`.
    fn actor_gradients(&mut self, obs: &[f32], eps: &[f32], alpha: f32) -> f32 {
        let d = self.tg.action_dim();
        let rows = eps.len() / d;
        let od = obs.len() / rows;
        let half = self.q_l.len();
        self.actor_l.forward(&self.actor, obs, rows, &mut self.s_actor);
        squash(&self.tg, self.s_actor.output(), eps, rows, &mut self.sq);
        concat_rows(obs, od, &self.sq.actions, d, rows, &mut self.q_in);
        let Self { critics, q_l, s_q, q_in, d_q, dx, .. } = self;
        let (q_l, q_in) = (&*q_l, &*q_in);
        let [sq1, sq2] = s_q;
        let (c1, c2) = critics.split_at(half);
        rayon::join(|| q_l.forward(c1, q_in, rows, sq1), || q_l.forward(c2, q_in, rows, sq2));
        // d loss / d Q_i: -1/b where Q_i is the smaller of the two (the first on a tie).
        let inv_b = 1.0 / rows as f32;
        let mut loss = 0.0f32;
        let [d1, d2] = d_q;
        d1.clear();
        d2.clear();
        for (r, (q1, q2)) in sq1.output().iter().zip(sq2.output()).enumerate() {
            let first = q1 <= q2;
            d1.push(if first { -inv_b } else { 0.0 });
            d2.push(if first { 0.0 } else { -inv_b });
            loss += alpha * self.sq.logp[r] - q1.min(*q2);
        }
        let [dx1, dx2] = dx;
        rayon::join(|| q_l.input_gradient(c1, rows, d1, sq1, dx1), || q_l.input_gradient(c2, rows, d2, sq2, dx2));
        // The critics' input is obs ++ action: the action's columns.
        let w = od + d;
        let [dx1, dx2] = &self.dx;
        self.da.clear();
        self.da.extend((0..rows * d).map(|i| dx1[(i / d) * w + od + i % d] + dx2[(i / d) * w + od + i % d]));
        squash_backward(&self.tg, &self.sq, eps, &self.da, alpha * inv_b, rows, &mut self.d_actor);
        self.actor_l.backward(&self.actor, obs, rows, &self.d_actor, &mut self.s_actor, &mut self.g_actor);
        loss * inv_b
    }

    /// One actor step and, with `autotune`, one step of `log alpha` on the same samples'
    /// log-probabilities (target entropy `target_entropy`).
    pub fn actor_step(&mut self, obs: &[f32], eps: &[f32], alpha: f32, target_entropy: f32, c: &SacConfig) {
        let loss = self.actor_gradients(obs, eps, alpha);
        self.actor_adam.step(c.policy_lr as f32, &mut self.actor, &self.g_actor);
        self.last.actor_loss = Some(loss);
        if c.autotune {
            let (loss, g) = self.alpha_gradient(target_entropy);
            self.alpha_adam.step(c.q_lr as f32, &mut self.log_alpha, &[g]);
            self.last.alpha_loss = Some(loss);
        }
    }

    /// `mean(-alpha (logp + target_entropy))` over the last samples, and its gradient in
    /// `log alpha`.
    fn alpha_gradient(&self, target_entropy: f32) -> (f32, f32) {
        let alpha = self.alpha();
        let n = self.sq.logp.len() as f32;
        let mean = self.sq.logp.iter().map(|l| l + target_entropy).sum::<f32>() / n;
        (-alpha * mean, -alpha * mean)
    }

    /// `target = tau * critics + (1 - tau) * target`.
    pub fn update_target(&mut self, tau: f32) {
        polyak_flat(&mut self.target, &self.critics, tau);
    }
}

/// [`TanhGaussian::rsample`] on the host: `out` `[rows, 2d]` (means, raw log stds), `eps`
/// `[rows, d]`.
fn squash(tg: &TanhGaussian, out: &[f32], eps: &[f32], rows: usize, s: &mut Squashed) {
    let d = tg.action_dim();
    let span = TanhGaussian::LOG_STD_MAX - TanhGaussian::LOG_STD_MIN;
    for v in [&mut s.actions, &mut s.y, &mut s.std, &mut s.t, &mut s.logp] {
        v.clear();
    }
    for r in 0..rows {
        let mut logp = 0.0f32;
        for j in 0..d {
            let (mean, raw, e) = (out[r * 2 * d + j], out[r * 2 * d + d + j], eps[r * d + j]);
            let t = raw.tanh();
            let log_std = (t + 1.0) * (0.5 * span) + TanhGaussian::LOG_STD_MIN;
            let std = log_std.exp();
            let y = (mean + std * e).tanh();
            let scale = tg.scale()[j];
            logp += (-0.5 * e * e - log_std - 0.5 * LN_2PI) - (scale * (1.0 - y * y) + 1e-6).ln();
            s.actions.push(y * scale + tg.bias()[j]);
            s.y.push(y);
            s.std.push(std);
            s.t.push(t);
        }
        s.logp.push(logp);
    }
}

/// The gradient in the actor's outputs `[rows, 2d]` (into `d_out`) from `da`, the loss's
/// gradient in the actions `[rows, d]`, and `d_logp`, its gradient in every row's
/// log-probability; `eps` the samples' normals.
fn squash_backward(
    tg: &TanhGaussian,
    s: &Squashed,
    eps: &[f32],
    da: &[f32],
    d_logp: f32,
    rows: usize,
    d_out: &mut Vec<f32>,
) {
    let d = tg.action_dim();
    let half_span = 0.5 * (TanhGaussian::LOG_STD_MAX - TanhGaussian::LOG_STD_MIN);
    d_out.clear();
    d_out.resize(rows * 2 * d, 0.0);
    for r in 0..rows {
        for j in 0..d {
            let i = r * d + j;
            let (y, std, t) = (s.y[i], s.std[i], s.t[i]);
            let jac = tg.scale()[j] * (1.0 - y * y);
            // x = mean + std eps, a = tanh(x) scale + bias; logp holds
            // -ln(scale (1 - tanh(x)^2) + 1e-6), whose derivative in x is 2 y jac / (jac + 1e-6).
            let dx = da[i] * jac + d_logp * 2.0 * y * jac / (jac + 1e-6);
            // log_std moves x by std eps and logp by -1 (the normal's -log_std).
            let d_log_std = dx * std * eps[i] - d_logp;
            d_out[r * 2 * d + j] = dx;
            d_out[r * 2 * d + d + j] = d_log_std * half_span * (1.0 - t * t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envs::ActionSpace;
    use crate::learn::nets::fused::read_grads;
    use crate::learn::nets::seeded;
    use crate::learn::offpolicy::critics::testing::{assert_close, sample, wave};
    use burn::module::Module;
    use burn::nn::Initializer;
    use burn::optim::GradientsParams;
    use burn::prelude::*;

    /// The fused critic and actor gradients are burn's autodiff of the burn path's losses
    /// (`continuous_q`, `continuous_actor_loss`) on the same batch and normals: an action box
    /// that is not [-1, 1], terminations in the batch, raw log stds on both sides of zero.
    #[test]
    fn fused_sac_gradients_equal_burns_autodiff() {
        burn_and_fused_gradients_agree(&Device::flex().autodiff());
    }

    /// The wgpu learner (lavapipe in CI) runs SAC's update on burn's ops: its gradients, from
    /// the same weights, are the fused CPU update's (and so the CPU learner's).
    #[test]
    fn the_wgpu_learners_sac_gradients_equal_the_fused_update() {
        if let Some(device) = crate::learn::core::device::wgpu_learner_for_tests() {
            burn_and_fused_gradients_agree(&device);
        }
    }

    /// burn's autodiff on `device` against the fused host update from the same weights.
    fn burn_and_fused_gradients_agree(device: &Device) {
        let device = device.clone();
        let (b, od, d) = (37, 5, 2);
        let tg = TanhGaussian::new(&ActionSpace::Box { low: vec![-2.0, 0.0], high: vec![2.0, 1.0] }).unwrap();
        let super::super::Nets { actor, critics } = seeded(9, &device, |dev| super::super::Nets {
            actor: Net::new(od, &[16, 8], 2 * d, None, dev),
            critics: Critics {
                qf1: Net::new(od + d, &[16, 8], 1, None, dev),
                qf2: Net::new(od + d, &[16, 8], 1, None, dev),
                torso: None,
            },
        });
        // Targets away from the critics, so that min(Q1', Q2') picks each of them somewhere.
        let (tp, _) = read_params(&critics).unwrap();
        let moved: Vec<f32> = tp.iter().enumerate().map(|(i, v)| v + 0.05 * (((i * 7) % 5) as f32 - 2.0)).collect();
        let target = write_params(critics.clone(), &moved).valid();
        let log_alpha = LogAlpha { log_alpha: Initializer::Constant { value: 0.3f64.ln() }.init([1], &device) };
        let sample = sample(b, od, d);
        let eps_next = wave(b * d, 3, 1.5);
        let eps = wave(b * d, 13, 1.5);
        let (alpha, gamma) = (0.3f32, 0.99f32);
        let t2 = |v: &[f32], w: usize| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [b, w]), &device);
        let t1 = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [b]), &device).inner();
        let not_done: Vec<f32> = sample.terminated.iter().map(|t| 1.0 - t).collect();
        let mut f = FusedSac::new(&tg, (&actor, &critics, &target, &log_alpha), 1e-8).unwrap();

        let (q1, q2, y) = super::super::continuous_q(
            &tg,
            (&actor.valid(), &target),
            &critics,
            [t2(&sample.obs, od), t2(&sample.actions, d)],
            t2(&sample.next_obs, od).inner(),
            [t1(sample.rewards.clone()), t1(not_done)],
            alpha,
            gamma,
            t2(&eps_next, d).inner(),
        );
        let l1 = (q1 - y.clone()).powf_scalar(2.0).mean();
        let l2 = (q2 - y).powf_scalar(2.0).mean();
        let want_l1 = l1.clone().into_scalar::<f32>();
        let want = read_grads(&critics, &GradientsParams::from_grads((l1 + l2).backward(), &critics));
        f.critic_gradients(&sample, &eps_next, alpha, gamma);
        assert!((f.last.qf1_loss - want_l1).abs() <= 1e-4 * (1.0 + want_l1), "{} vs {want_l1}", f.last.qf1_loss);
        assert_close(&f.g_q, &want, "critic gradient");

        let out = actor.forward(t2(&sample.obs, od), None);
        let (loss, logp) = super::super::continuous_actor_loss(
            &tg,
            out,
            &critics.clone().no_grad(),
            &t2(&sample.obs, od),
            alpha,
            t2(&eps, d),
        );
        let want_loss = loss.clone().into_scalar::<f32>();
        let want_logp = logp.into_data().try_to_vec::<f32>().unwrap();
        let want = read_grads(&actor, &GradientsParams::from_grads(loss.backward(), &actor));
        let got_loss = f.actor_gradients(&sample.obs, &eps, alpha);
        assert!((got_loss - want_loss).abs() <= 1e-4 * (1.0 + want_loss.abs()), "{got_loss} vs {want_loss}");
        assert_close(&f.sq.logp, &want_logp, "log-probability");
        assert_close(&f.g_actor, &want, "actor gradient");
    }
}
