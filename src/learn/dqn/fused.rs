//! DQN's update for a state Q-network on the CPU learner as one host step (`dqn.fused =
//! true`, the default): per half of the batch's rows, on two cores ([`Pair`]), the target
//! network's (and with Double DQN the online network's) forward on the next observations,
//! the TD targets, the online forward, the TD loss's gradient at the taken actions by hand
//! and the backward (`learn::nets::fused`); then the halves' gradients summed and Adam over
//! the flat buffers; target updates mix the flat buffers. The same loss as
//! [`super::Dqn::update`]'s burn ops (a test compares the gradients), in another float order.

use crate::error::Result;
use crate::learn::config::dqn::{DqnConfig, TdLoss};
use crate::learn::core::optim::FlatAdam;
use crate::learn::core::pair::Pair;
use crate::learn::dqn::QNetwork;
use crate::learn::nets::fused::{MlpLayout, MlpScratch, read_params, write_params};
use crate::learn::nets::on_host;
use crate::learn::offpolicy::replay::HostSample;

/// Whether the fused update can train `q`: state observations on the CPU learner.
pub fn applies(q: &QNetwork) -> bool {
    q.cnn.is_none() && on_host(&q.head.device())
}

/// The online and target Q-networks as flat buffers, with the gradient buffer, Adam state
/// and each half batch's scratch.
pub struct FusedQ {
    pub q: Vec<f32>,
    pub target: Vec<f32>,
    grads: Vec<f32>,
    pub adam: FlatAdam,
    layout: MlpLayout,
    /// Acting's forward.
    s_act: MlpScratch,
    halves: [Half; 2],
    pair: Pair,
}

/// One half of a batch's rows: its forward and backward scratch and its share of the
/// gradient.
#[derive(Default)]
struct Half {
    s_q: MlpScratch,
    s_next: MlpScratch,
    d_out: Vec<f32>,
    grads: Vec<f32>,
    /// The TD loss and the taken actions' Q-values, summed over the half's rows.
    sums: (f32, f32),
}

impl FusedQ {
    pub fn new(q: &QNetwork, target: &QNetwork, epsilon: f32) -> Result<Self> {
        let (qp, _) = read_params(q)?;
        let (tp, _) = read_params(target)?;
        Ok(Self {
            grads: vec![0.0; qp.len()],
            adam: FlatAdam::new(qp.len(), epsilon),
            layout: MlpLayout::of(&q.head)?,
            q: qp,
            target: tp,
            s_act: MlpScratch::default(),
            halves: Default::default(),
            pair: Pair::new(),
        })
    }

    /// `q` and `target` with the flat parameters written back.
    pub fn write_to(&self, q: QNetwork, target: QNetwork) -> (QNetwork, QNetwork) {
        (write_params(q, &self.q), write_params(target, &self.target))
    }

    /// Q-values `[n, actions]` of the online network for `n` observations.
    pub fn q_values(&mut self, obs: &[f32], n: usize) -> Vec<f32> {
        self.layout.forward(&self.q, obs, n, &mut self.s_act);
        self.s_act.output().to_vec()
    }

    /// The TD loss of `b` and its gradient into the gradient buffer; returns the loss and the
    /// mean Q-value of the taken actions. The rows split in two halves, one per core (the
    /// same halves and sums on a machine with one); their gradients add.
    fn loss_and_gradients(&mut self, b: &HostSample, c: &DqnConfig) -> (f32, f32) {
        let rows = b.rewards.len();
        let split = rows.div_ceil(2);
        let inv_b = 1.0 / rows as f32;
        let (layout, q, target) = (&self.layout, &self.q, &self.target);
        let [h0, h1] = &mut self.halves;
        self.pair.join(
            || h0.loss_and_gradients(layout, q, target, b, 0..split, inv_b, c),
            || h1.loss_and_gradients(layout, q, target, b, split..rows, inv_b, c),
        );
        self.grads.clear();
        self.grads.extend(h0.grads.iter().zip(&h1.grads).map(|(a, b)| a + b));
        ((h0.sums.0 + h1.sums.0) * inv_b, (h0.sums.1 + h1.sums.1) * inv_b)
    }

    /// One gradient step on `b`; returns the TD loss and the mean Q of the taken actions.
    pub fn step(&mut self, b: &HostSample, c: &DqnConfig) -> (f32, f32) {
        let out = self.loss_and_gradients(b, c);
        self.adam.step(c.learning_rate as f32, &mut self.q, &self.grads);
        out
    }

    /// `target = tau * q + (1 - tau) * target` (a copy at `tau >= 1`).
    pub fn update_target(&mut self, tau: f32) {
        for (t, q) in self.target.iter_mut().zip(&self.q) {
            *t = if tau >= 1.0 { *q } else { q * tau + *t * (1.0 - tau) };
        }
    }

    #[cfg(test)]
    fn gradients(&mut self, b: &HostSample, c: &DqnConfig) -> ((f32, f32), Vec<f32>) {
        let out = self.loss_and_gradients(b, c);
        (out, self.grads.clone())
    }
}

impl Half {
    /// The TD loss's gradient over `rows` of `b` (each row weighted `inv_b`, the whole
    /// batch's mean) into this half's gradient buffer.
    #[allow(clippy::too_many_arguments)]
    fn loss_and_gradients(
        &mut self,
        layout: &MlpLayout,
        q_params: &[f32],
        target: &[f32],
        b: &HostSample,
        rows: std::ops::Range<usize>,
        inv_b: f32,
        c: &DqnConfig,
    ) {
        let (k, od, n) = (layout.d_out(), layout.d_in(), rows.len());
        self.grads.resize(q_params.len(), 0.0);
        self.sums = (0.0, 0.0);
        if n == 0 {
            self.grads.fill(0.0);
            return;
        }
        let obs = &b.obs[rows.start * od..rows.end * od];
        let next_obs = &b.next_obs[rows.start * od..rows.end * od];
        // max_a' Q_target(s', a'), or with Double DQN Q_target(s', argmax_a' Q(s', a')).
        layout.forward(target, next_obs, n, &mut self.s_next);
        let picks: Option<Vec<usize>> = c.double_q.then(|| {
            layout.forward(q_params, next_obs, n, &mut self.s_q);
            self.s_q.output().chunks_exact(k).map(super::argmax).collect()
        });
        layout.forward(q_params, obs, n, &mut self.s_q);
        let (q, target_q) = (self.s_q.output(), self.s_next.output());
        self.d_out.clear();
        self.d_out.resize(n * k, 0.0);
        let (mut loss, mut mean_q) = (0.0f32, 0.0f32);
        for (i, r) in rows.enumerate() {
            let row = &target_q[i * k..(i + 1) * k];
            let next = match &picks {
                Some(p) => row[p[i]],
                None => row.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v)),
            };
            let y = b.rewards[r] + next * ((1.0 - b.terminated[r]) * b.discounts[r]);
            let a = (b.actions[r] as usize).min(k - 1);
            let old = q[i * k + a];
            let err = old - y;
            mean_q += old;
            let (l, g) = match c.loss {
                TdLoss::Mse => (err * err, 2.0 * err),
                TdLoss::Huber => {
                    let e = err.abs();
                    if e < 1.0 { (0.5 * e * e, err) } else { (e - 0.5, err.signum()) }
                }
            };
            loss += l;
            self.d_out[i * k + a] = g * inv_b;
        }
        layout.backward(q_params, obs, n, &self.d_out, &mut self.s_q, &mut self.grads);
        self.sums = (loss, mean_q);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::dqn::{TdBatch, td_loss};
    use crate::learn::nets::fused::read_grads;
    use crate::learn::nets::seeded;
    use burn::optim::GradientsParams;
    use burn::prelude::*;

    /// The fused TD loss and its gradients are burn's autodiff of the burn path's loss: MSE
    /// and Huber (errors on both sides of 1), with and without Double DQN, terminations and
    /// n-step discounts in the batch.
    #[test]
    fn fused_td_gradients_equal_burns_autodiff() {
        let device = Device::flex().autodiff();
        let (b, od, k) = (29, 4, 3);
        let q = seeded(5, &device, |d| QNetwork::new(od, &[16, 8], k, None, 0, d));
        let (tp, _) = read_params(&q).unwrap();
        let moved: Vec<f32> = tp.iter().enumerate().map(|(i, v)| v + 0.1 * (((i * 7) % 5) as f32 - 2.0)).collect();
        let target = write_params(q.clone(), &moved).valid();
        let wave =
            |n: usize, m: usize, s: f32| -> Vec<f32> { (0..n).map(|i| ((i * m) % 17) as f32 / 8.0 * s - s).collect() };
        let sample = HostSample {
            obs: wave(b * od, 7, 1.0),
            next_obs: wave(b * od, 11, 1.0),
            actions: (0..b).map(|i| (i % k) as f32).collect(),
            rewards: wave(b, 5, 3.0),
            terminated: (0..b).map(|i| (i % 4 == 0) as u32 as f32).collect(),
            discounts: (0..b).map(|i| if i % 3 == 0 { 0.99f32.powi(3) } else { 0.99 }).collect(),
        };
        for (loss, double_q) in
            [(TdLoss::Mse, false), (TdLoss::Huber, false), (TdLoss::Mse, true), (TdLoss::Huber, true)]
        {
            let c = DqnConfig { loss, double_q, ..DqnConfig::default() };
            let t2 = |v: &[f32]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [b, od]), &device);
            let td = TdBatch {
                actions: &sample.actions,
                rewards: &sample.rewards,
                terminated: &sample.terminated,
                discounts: &sample.discounts,
            };
            let (l, old) = td_loss(&q, &target, t2(&sample.obs), t2(&sample.next_obs).inner(), &td, &c, &device);
            let want_loss = l.clone().into_scalar::<f32>();
            let want_q = old.mean().into_scalar::<f32>();
            let want = read_grads(&q, &GradientsParams::from_grads(l.backward(), &q));
            let mut f = FusedQ::new(&q, &target, 1e-8).unwrap();
            let ((got_loss, got_q), got) = f.gradients(&sample, &c);
            let what = format!("{loss:?}, double_q {double_q}");
            assert!(
                (got_loss - want_loss).abs() <= 1e-5 * (1.0 + want_loss.abs()),
                "{what}: loss {got_loss} vs {want_loss}"
            );
            assert!((got_q - want_q).abs() <= 1e-5 * (1.0 + want_q.abs()), "{what}: mean q {got_q} vs {want_q}");
            let scale = want.iter().fold(0.0f32, |m, g| m.max(g.abs()));
            assert!(scale > 1e-3, "{what}: gradients all zero");
            for (i, (a, w)) in got.iter().zip(&want).enumerate() {
                assert!((a - w).abs() <= 1e-4 * scale, "{what}: gradient {i}: {a} vs {w}");
            }
        }
    }

    #[test]
    fn target_updates_copy_or_mix_the_online_network() {
        let device = Device::flex().autodiff();
        let q = seeded(6, &device, |d| QNetwork::new(2, &[4], 2, None, 0, d));
        let mut f = FusedQ::new(&q, &q.valid(), 1e-8).unwrap();
        f.q.iter_mut().for_each(|v| *v += 1.0);
        let before = f.target.clone();
        f.update_target(0.25);
        for ((t, b), q) in f.target.iter().zip(&before).zip(&f.q) {
            assert!((t - (0.25 * q + 0.75 * b)).abs() < 1e-6);
        }
        f.update_target(1.0);
        assert_eq!(f.target, f.q);
    }
}
