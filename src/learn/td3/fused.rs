//! TD3's and DDPG's update for state observations on the CPU learner as host steps over flat
//! parameter buffers (`td3.fused = true`, the default where it applies): the actor, the
//! critics (one or two) and their targets as [`MlpLayout`]s over one buffer each, the
//! deterministic actor's `tanh` onto the Box and the target smoothing by hand, Adam and the
//! Polyak targets on the flat buffers, the critics side by side on the two cores. The same
//! losses as [`super::Td3::update`]'s burn path (a test compares the gradients), in another
//! float order.

use super::{Acting, Critics};
use crate::error::Result;
use crate::learn::config::td3::Td3Config;
use crate::learn::core::optim::FlatAdam;
use crate::learn::nets::fused::{MlpLayout, MlpScratch, read_params, write_params};
use crate::learn::nets::{TorsoNet, on_host};
use crate::learn::offpolicy::critics::{CriticStats, concat_rows, forward_each, polyak_flat, td_gradients};
use crate::learn::offpolicy::replay::HostSample;

/// Whether the fused update can train these networks: state observations (no CNN torso),
/// the CPU learner.
pub fn applies(actor: &TorsoNet, critics: &Critics) -> bool {
    actor.cnn.is_none() && critics.qf1.cnn.is_none() && on_host(&actor.mlp.device())
}

/// The last update's losses and values (`qf2`: TD3's twin only).
#[derive(Clone, Copy, Debug, Default)]
pub struct Losses {
    pub qf1: CriticStats,
    pub qf2: CriticStats,
    pub actor_loss: Option<f32>,
}

/// The networks as flat buffers (`critics`, `target`: `qf1` then `qf2`, as [`read_params`]
/// lays out [`Critics`]), their Adam states and scratch.
pub struct FusedTd3 {
    pub actor: Vec<f32>,
    pub critics: Vec<f32>,
    pub target_actor: Vec<f32>,
    pub target: Vec<f32>,
    pub actor_adam: FlatAdam,
    pub q_adam: FlatAdam,
    actor_l: MlpLayout,
    q_l: MlpLayout,
    /// One scratch per critic (and per target critic).
    s_q: Vec<MlpScratch>,
    s_t: Vec<MlpScratch>,
    s_actor: MlpScratch,
    s_target_actor: MlpScratch,
    s_act: MlpScratch,
    q_in: Vec<f32>,
    t_in: Vec<f32>,
    /// Target actions; the actor's `tanh` outputs and actions `[rows, d]`.
    next_a: Vec<f32>,
    th: Vec<f32>,
    pi: Vec<f32>,
    y: Vec<f32>,
    d_q: [Vec<f32>; 2],
    dx: Vec<f32>,
    d_actor: Vec<f32>,
    g_actor: Vec<f32>,
    g_q: Vec<f32>,
    pub last: Losses,
}

impl FusedTd3 {
    pub fn new(
        (actor, critics, target_actor, target): (&TorsoNet, &Critics, &TorsoNet, &Critics),
        epsilon: f32,
    ) -> Result<Self> {
        let (a, _) = read_params(actor)?;
        let (q, _) = read_params(critics)?;
        let (ta, _) = read_params(target_actor)?;
        let (t, _) = read_params(target)?;
        let q_l = MlpLayout::of(&critics.qf1.mlp)?;
        let n = 1 + critics.qf2.is_some() as usize;
        assert_eq!(n * q_l.len(), q.len(), "the critics are MLPs of one layout");
        Ok(Self {
            actor_adam: FlatAdam::new(a.len(), epsilon),
            q_adam: FlatAdam::new(q.len(), epsilon),
            g_actor: vec![0.0; a.len()],
            g_q: vec![0.0; q.len()],
            actor_l: MlpLayout::of(&actor.mlp)?.threads(2),
            q_l,
            s_q: vec![MlpScratch::default(); n],
            s_t: vec![MlpScratch::default(); n],
            s_actor: MlpScratch::default(),
            s_target_actor: MlpScratch::default(),
            s_act: MlpScratch::default(),
            actor: a,
            critics: q,
            target_actor: ta,
            target: t,
            q_in: Vec::new(),
            t_in: Vec::new(),
            next_a: Vec::new(),
            th: Vec::new(),
            pi: Vec::new(),
            y: Vec::new(),
            d_q: Default::default(),
            dx: Vec::new(),
            d_actor: Vec::new(),
            last: Losses::default(),
        })
    }

    /// The burn modules with the flat parameters written back.
    pub fn write_to(
        &self,
        actor: TorsoNet,
        critics: Critics,
        target_actor: TorsoNet,
        target: Critics,
    ) -> (TorsoNet, Critics, TorsoNet, Critics) {
        (
            write_params(actor, &self.actor),
            write_params(critics, &self.critics),
            write_params(target_actor, &self.target_actor),
            write_params(target, &self.target),
        )
    }

    /// The actor's outputs `[n, d]` (before the `tanh`) for `n` observations.
    pub fn actor_out(&mut self, obs: &[f32], n: usize) -> &[f32] {
        self.actor_l.forward(&self.actor, obs, n, &mut self.s_act);
        self.s_act.output()
    }

    /// One critic step on `b`; `eps` (`[rows, d]` normals) smooths the target actions
    /// (TD3), none leaves them the target actor's (DDPG).
    pub(super) fn critic_step(&mut self, b: &HostSample, eps: Option<&[f32]>, acting: &Acting, c: &Td3Config) {
        self.critic_gradients(b, eps, acting, c);
        self.q_adam.step(c.learning_rate as f32, &mut self.critics, &self.g_q);
    }

    /// The critics' TD losses on `b` and their gradients into the gradient buffer; the
    /// losses and mean values into `self.last`.
    fn critic_gradients(&mut self, b: &HostSample, eps: Option<&[f32]>, acting: &Acting, c: &Td3Config) {
        let rows = b.rewards.len();
        let d = acting.low.len();
        let od = b.obs.len() / rows;
        let Self { actor_l, q_l, critics, target, target_actor, s_target_actor, s_q, s_t, q_in, t_in, next_a, .. } =
            self;
        let (q_l, actor_l) = (&*q_l, &*actor_l);
        rayon::join(
            || {
                // The target actions and the target critics' values of them.
                actor_l.forward(target_actor, &b.next_obs, rows, s_target_actor);
                let (scale, bias) = (acting.box_map.scale(), acting.box_map.bias());
                next_a.clear();
                next_a.extend(s_target_actor.output().iter().enumerate().map(|(i, o)| {
                    let j = i % d;
                    let a = o.tanh() * scale[j] + bias[j];
                    match eps {
                        Some(e) => {
                            let noise = (e[i] * c.policy_noise).clamp(-c.noise_clip, c.noise_clip) * scale[j];
                            (a + noise).max(acting.low[j]).min(acting.high[j])
                        }
                        None => a,
                    }
                }));
                concat_rows(&b.next_obs, od, next_a, d, rows, t_in);
                forward_each(q_l, target, t_in, rows, s_t);
            },
            || {
                concat_rows(&b.obs, od, &b.actions, d, rows, q_in);
                forward_each(q_l, critics, q_in, rows, s_q);
            },
        );
        let t1 = self.s_t[0].output();
        let y = &mut self.y;
        y.clear();
        y.extend((0..rows).map(|r| {
            let t = match self.s_t.get(1) {
                Some(t2) => t1[r].min(t2.output()[r]),
                None => t1[r],
            };
            b.rewards[r] + (1.0 - b.terminated[r]) * (t * c.gamma)
        }));
        let Self { critics, q_l, s_q, q_in, g_q, d_q, y, .. } = self;
        let [q1, q2] = td_gradients(q_l, critics, q_in, rows, y, s_q, d_q, g_q);
        self.last.qf1 = q1;
        self.last.qf2 = q2;
    }

    /// The actor's gradient of `-mean(Q1(obs, actor(obs)))` into the gradient buffer, the
    /// critic held fixed; returns the loss.
    fn actor_gradients(&mut self, obs: &[f32], acting: &Acting) -> f32 {
        let d = acting.low.len();
        let rows = obs.len() / (self.actor_l.d_in());
        let od = obs.len() / rows;
        self.actor_l.forward(&self.actor, obs, rows, &mut self.s_actor);
        let (scale, bias) = (acting.box_map.scale(), acting.box_map.bias());
        self.th.clear();
        self.th.extend(self.s_actor.output().iter().map(|o| o.tanh()));
        self.pi.clear();
        self.pi.extend(self.th.iter().enumerate().map(|(i, t)| t * scale[i % d] + bias[i % d]));
        concat_rows(obs, od, &self.pi, d, rows, &mut self.q_in);
        let half = self.q_l.len();
        let s1 = &mut self.s_q[0];
        self.q_l.forward(&self.critics[..half], &self.q_in, rows, s1);
        let inv_b = 1.0 / rows as f32;
        let loss = -s1.output().iter().sum::<f32>() * inv_b;
        let d1 = &mut self.d_q[0];
        d1.clear();
        d1.resize(rows, -inv_b);
        self.q_l.input_gradient(&self.critics[..half], rows, d1, s1, &mut self.dx);
        // The critic's input is obs ++ action: the action's columns, through the tanh.
        let w = od + d;
        self.d_actor.clear();
        self.d_actor.extend((0..rows * d).map(|i| {
            let (t, j) = (self.th[i], i % d);
            self.dx[(i / d) * w + od + j] * scale[j] * (1.0 - t * t)
        }));
        self.actor_l.backward(&self.actor, obs, rows, &self.d_actor, &mut self.s_actor, &mut self.g_actor);
        loss
    }

    /// One actor step on `obs`.
    pub(super) fn actor_step(&mut self, obs: &[f32], acting: &Acting, c: &Td3Config) {
        let loss = self.actor_gradients(obs, acting);
        self.actor_adam.step(c.learning_rate as f32, &mut self.actor, &self.g_actor);
        self.last.actor_loss = Some(loss);
    }

    /// Every target moves `tau` of the way to its network.
    pub fn update_targets(&mut self, tau: f32) {
        polyak_flat(&mut self.target_actor, &self.actor, tau);
        polyak_flat(&mut self.target, &self.critics, tau);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envs::ActionSpace;
    use crate::learn::core::dist::TanhGaussian;
    use crate::learn::nets::fused::read_grads;
    use crate::learn::nets::seeded;
    use crate::learn::offpolicy::critics::testing::{assert_close, sample, wave};
    use burn::module::Module;
    use burn::optim::GradientsParams;
    use burn::prelude::*;

    /// The fused critic and actor gradients are burn's autodiff of the burn path's losses on
    /// the same batch and noise, for TD3 (twin critics, smoothed targets) and DDPG (one
    /// critic): an action box that is not [-1, 1], terminations in the batch, targets away
    /// from the critics so that min(Q1', Q2') picks each somewhere, noise past the clip.
    #[test]
    fn fused_td3_and_ddpg_gradients_equal_burns_autodiff() {
        for twin in [true, false] {
            gradients_agree(&Device::flex().autodiff(), twin);
        }
    }

    /// The wgpu learner (lavapipe in CI) runs TD3's and DDPG's update on burn's ops: their
    /// gradients, from the same weights, are the fused CPU update's.
    #[test]
    fn the_wgpu_learners_td3_and_ddpg_gradients_equal_the_fused_update() {
        if let Some(device) = crate::learn::core::device::wgpu_learner_for_tests() {
            for twin in [true, false] {
                gradients_agree(&device, twin);
            }
        }
    }

    /// burn's autodiff on `device` against the fused host update from the same weights.
    fn gradients_agree(device: &Device, twin: bool) {
        let device = device.clone();
        let (b, od, d) = (37, 5, 2);
        let space = ActionSpace::Box { low: vec![-2.0, 0.0], high: vec![2.0, 1.0] };
        let box_map = TanhGaussian::new(&space).unwrap();
        let ActionSpace::Box { low, high } = space else { unreachable!() };
        let acting = Acting { noise_std: vec![0.1; d], box_map, low, high };
        let c = Td3Config { policy_noise: 0.4, noise_clip: 0.5, gamma: 0.99, ..Td3Config::default() };
        let super::super::Nets { actor, critics } = seeded(9, &device, |dev| super::super::Nets {
            actor: TorsoNet::new(od, &[16, 8], d, None, dev),
            critics: Critics {
                qf1: TorsoNet::q(od, d, &[16, 8], None, dev),
                qf2: twin.then(|| TorsoNet::q(od, d, &[16, 8], None, dev)),
            },
        });
        let shift = |m: &[f32], s: f32| -> Vec<f32> {
            m.iter().enumerate().map(|(i, v)| v + s * (((i * 7) % 5) as f32 - 2.0)).collect()
        };
        let target = write_params(critics.clone(), &shift(&read_params(&critics).unwrap().0, 0.05)).valid();
        let target_actor = write_params(actor.clone(), &shift(&read_params(&actor).unwrap().0, 0.1)).valid();
        let sample = sample(b, od, d);
        let eps = wave(b * d, 3, 2.0);
        let mut f = FusedTd3::new((&actor, &critics, &target_actor, &target), 1e-8).unwrap();
        let t2 = |v: &[f32], w: usize| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [b, w]), &device);
        let t1 = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v, [b]), &device).inner();
        let row =
            |v: &[f32]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [1, d]), &device).inner().expand([b, d]);

        // The burn path's critic loss, as `Td3::update` writes it.
        let box_map = &acting.box_map;
        let mut next_a = box_map.mode(target_actor.forward(t2(&sample.next_obs, od).inner(), None));
        if twin {
            let noise = t2(&eps, d).inner().mul_scalar(c.policy_noise).clamp(-c.noise_clip, c.noise_clip)
                * row(box_map.scale());
            next_a = (next_a + noise).max_pair(row(&acting.low)).min_pair(row(&acting.high));
        }
        let next = t2(&sample.next_obs, od).inner();
        let mut t = target.qf1.forward(next.clone(), Some(next_a.clone()));
        if let Some(q2) = &target.qf2 {
            t = t.min_pair(q2.forward(next, Some(next_a)));
        }
        let not_done = t1(sample.terminated.iter().map(|t| 1.0 - t).collect());
        let y = t1(sample.rewards.clone()) + not_done * t.reshape([b]).mul_scalar(c.gamma);
        let (obs, a) = (t2(&sample.obs, od), t2(&sample.actions, d));
        let q1 = critics.qf1.forward(obs.clone(), Some(a.clone())).reshape([b]);
        let l1 = (q1 - y.clone()).powf_scalar(2.0).mean();
        let want_l1 = l1.clone().into_scalar::<f32>();
        let loss = match &critics.qf2 {
            Some(q2) => l1 + (q2.forward(obs.clone(), Some(a)).reshape([b]) - y).powf_scalar(2.0).mean(),
            None => l1,
        };
        let want = read_grads(&critics, &GradientsParams::from_grads(loss.backward(), &critics));
        f.critic_gradients(&sample, twin.then_some(eps.as_slice()), &acting, &c);
        assert!((f.last.qf1.loss - want_l1).abs() <= 1e-4 * (1.0 + want_l1), "{} vs {want_l1}", f.last.qf1.loss);
        assert_close(&f.g_q, &want, "critic gradient");

        // The actor loss: -Q1 at the actor's action, the critic held fixed.
        let fixed = critics.clone().no_grad();
        let pi = box_map.mode(actor.forward(obs.clone(), None));
        let actor_loss = fixed.qf1.forward(obs, Some(pi)).mean().neg();
        let want_loss = actor_loss.clone().into_scalar::<f32>();
        let want = read_grads(&actor, &GradientsParams::from_grads(actor_loss.backward(), &actor));
        let got_loss = f.actor_gradients(&sample.obs, &acting);
        assert!((got_loss - want_loss).abs() <= 1e-4 * (1.0 + want_loss.abs()), "{got_loss} vs {want_loss}");
        assert_close(&f.g_actor, &want, "actor gradient");
    }
}
