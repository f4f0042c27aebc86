//! PPO's update for an MLP actor-critic on the CPU learner as one host step per minibatch
//! (`ppo.fused`, on by default where it applies): the actor's forward, the clipped surrogate
//! and entropy with their gradients by hand, its backward, and beside it on the other core
//! the critic's forward, (clipped) value loss and backward; then the global-norm clip and
//! Adam over one flat buffer. The same arithmetic as the burn path in [`super::Ppo`] (the
//! tests compare the gradients), in another float order.

use crate::error::{Error, Result};
use crate::learn::core::dist::ActionDist;
use crate::learn::core::optim::{FlatOptim, Optimizer, clip_global_norm_flat};
use crate::learn::core::pair::Pair;
use crate::learn::nets::fused::{MlpLayout, MlpScratch, read_params, write_params};
use crate::learn::nets::on_host;
use crate::learn::ppo::nets::ActorCritic;

/// Whether the fused update can train `model`: state observations (no pixel torso, no
/// auxiliary head) on the CPU learner.
pub fn applies(model: &ActorCritic) -> bool {
    model.cnn.is_none()
        && model.critic_cnn.is_none()
        && model.aux.is_none()
        && model.aux_state.is_none()
        && on_host(&model.actor.device())
}

/// The loss settings of a minibatch step.
#[derive(Clone, Copy, Debug)]
pub struct LossCfg {
    pub clip_coef: f32,
    pub clip_vloss: bool,
    pub ent_coef: f32,
    pub vf_coef: f32,
    pub max_grad_norm: f32,
}

/// One minibatch, host rows: observations `[b, od]`, stored actions `[b, ad]`, old
/// log-probabilities, (normalised) advantages, returns and old values `[b]`.
pub struct Minibatch<'a> {
    pub obs: &'a [f32],
    pub act: &'a [f32],
    pub logp: &'a [f32],
    pub adv: &'a [f32],
    pub ret: &'a [f32],
    pub val: &'a [f32],
}

/// What a minibatch step measured (CleanRL's diagnostics).
#[derive(Clone, Copy, Debug, Default)]
pub struct StepStats {
    pub pg_loss: f32,
    pub v_loss: f32,
    pub entropy: f32,
    pub approx_kl: f32,
    pub clipfrac: f32,
}

/// The actor-critic's parameters as one flat buffer (burn's visiting order: actor layers,
/// critic layers, log std) with its gradient buffer, optimiser state and scratch.
pub struct FusedActorCritic {
    pub params: Vec<f32>,
    grads: Vec<f32>,
    /// Adam (PPO, REINFORCE) or RMSprop (A2C) over `params`.
    pub flat_optim: FlatOptim,
    actor: MlpLayout,
    critic: MlpLayout,
    /// Floats of the log std (0 for a discrete policy); it follows the critic.
    log_std_len: usize,
    dist: ActionDist,
    s_actor: MlpScratch,
    s_critic: MlpScratch,
    d_out: Vec<f32>,
    d_val: Vec<f32>,
    /// The critic's core.
    pair: Pair,
}

impl FusedActorCritic {
    /// The flat copy of `model` with a fresh `optimizer`.
    pub fn new(model: &ActorCritic, dist: ActionDist, optimizer: Optimizer) -> Result<Self> {
        let (params, _) = read_params(model)?;
        let (actor, critic) = (MlpLayout::of(&model.actor)?, MlpLayout::of(&model.critic)?);
        let log_std_len = params.len() - actor.len() - critic.len();
        if log_std_len != if dist.has_log_std() { dist.action_dim() } else { 0 } {
            return Err(Error::Learner(format!(
                "the fused PPO update: {} floats after the actor and critic, expected the log std's {}",
                log_std_len,
                dist.action_dim()
            )));
        }
        Ok(Self {
            grads: vec![0.0; params.len()],
            flat_optim: optimizer.flat(params.len()),
            params,
            actor,
            critic,
            log_std_len,
            dist,
            s_actor: MlpScratch::default(),
            s_critic: MlpScratch::default(),
            d_out: Vec::new(),
            d_val: Vec::new(),
            pair: Pair::new(),
        })
    }

    /// `model` with the flat parameters written back.
    pub fn write_to(&self, model: ActorCritic) -> ActorCritic {
        write_params(model, &self.params)
    }

    /// The gradients of the last [`FusedActorCritic::step`] before clipping, in the flat
    /// layout (for the tests).
    #[cfg(test)]
    fn gradients(&mut self, mb: &Minibatch<'_>, loss: &LossCfg) -> Vec<f32> {
        self.loss_and_gradients(mb, loss);
        self.grads.clone()
    }

    /// The losses and their gradients into `grads`, the actor on this thread and the critic
    /// on the other core.
    fn loss_and_gradients(&mut self, mb: &Minibatch<'_>, c: &LossCfg) -> StepStats {
        let b = mb.adv.len();
        let Self { params, grads, actor, critic, log_std_len, dist, s_actor, s_critic, d_out, d_val, pair, .. } = self;
        let (pa, rest) = params.split_at(actor.len());
        let (pc, p_ls) = rest.split_at(critic.len());
        let (ga, rest) = grads.split_at_mut(actor.len());
        let (gc, g_ls) = rest.split_at_mut(critic.len());
        debug_assert_eq!(p_ls.len(), *log_std_len);
        let (actor_stats, v_loss) = pair.join(
            || {
                actor.forward(pa, mb.obs, b, s_actor);
                let stats = policy_loss_grad(dist, s_actor.output(), p_ls, mb, c, d_out, g_ls);
                actor.backward(pa, mb.obs, b, d_out, s_actor, ga);
                stats
            },
            || {
                critic.forward(pc, mb.obs, b, s_critic);
                let v = value_loss_grad(s_critic.output(), mb, c, d_val);
                critic.backward(pc, mb.obs, b, d_val, s_critic, gc);
                v
            },
        );
        StepStats { v_loss, ..actor_stats }
    }

    /// One optimiser step on a minibatch at learning rate `lr`.
    pub fn step(&mut self, mb: &Minibatch<'_>, c: &LossCfg, lr: f32) -> StepStats {
        let stats = self.loss_and_gradients(mb, c);
        clip_global_norm_flat(&mut self.grads, c.max_grad_norm);
        self.flat_optim.step(lr, &mut self.params, &self.grads);
        stats
    }
}

/// The clipped surrogate minus `ent_coef` times the entropy: its value terms, and its
/// gradient with respect to the policy outputs (into `d_out`, `[b, outputs]`) and, for a
/// Gaussian, the log std (into `g_ls`).
fn policy_loss_grad(
    dist: &ActionDist,
    out: &[f32],
    log_std: &[f32],
    mb: &Minibatch<'_>,
    c: &LossCfg,
    d_out: &mut Vec<f32>,
    g_ls: &mut [f32],
) -> StepStats {
    const HALF_LN_2PI: f32 = 0.918_938_5;
    let b = mb.adv.len();
    let k = out.len() / b.max(1);
    d_out.resize(out.len(), 0.0);
    g_ls.fill(0.0);
    let inv_b = 1.0 / b as f32;
    let (mut pg_sum, mut ent_sum, mut kl_sum, mut clipped) = (0.0f32, 0.0f32, 0.0f32, 0usize);
    let std: Vec<f32> = log_std.iter().map(|l| l.exp()).collect();
    // A Gaussian's entropy does not depend on the state.
    let gauss_ent: f32 = log_std.iter().map(|l| l + 0.5 + HALF_LN_2PI).sum();
    for r in 0..b {
        let o = &out[r * k..(r + 1) * k];
        let d = &mut d_out[r * k..(r + 1) * k];
        let discrete = !dist.has_log_std();
        // log pi(a|s) and the entropy.
        let (lse, a) = if discrete {
            let m = o.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
            (m + o.iter().map(|v| (v - m).exp()).sum::<f32>().ln(), mb.act[r] as usize)
        } else {
            (0.0, 0)
        };
        let (newlogp, ent) = if discrete {
            (o[a] - lse, -o.iter().map(|v| (v - lse).exp() * (v - lse)).sum::<f32>())
        } else {
            let act = &mb.act[r * k..(r + 1) * k];
            let lp = (0..k)
                .map(|j| {
                    let z = (act[j] - o[j]) / std[j];
                    -0.5 * z * z - log_std[j] - HALF_LN_2PI
                })
                .sum();
            (lp, gauss_ent)
        };
        let logratio = newlogp - mb.logp[r];
        let ratio = logratio.exp();
        let adv = mb.adv[r];
        let pg1 = -adv * ratio;
        let pg2 = -adv * ratio.clamp(1.0 - c.clip_coef, 1.0 + c.clip_coef);
        pg_sum += pg1.max(pg2);
        ent_sum += ent;
        kl_sum += (ratio - 1.0) - logratio;
        clipped += ((ratio - 1.0).abs() > c.clip_coef) as usize;
        // d max(pg1, pg2) / d log pi: -adv * ratio where the unclipped term is the max
        // (inside the clip range the two are equal), 0 where the clamped constant is.
        let g = if pg1 >= pg2 { -adv * ratio * inv_b } else { 0.0 };
        if discrete {
            // d log pi / d l_j = [j = a] - p_j; d(-ent_coef H / b) / d l_j =
            // ent_coef / b * p_j (log p_j + H).
            for (j, (dj, v)) in d.iter_mut().zip(o).enumerate() {
                let logp = v - lse;
                let p = logp.exp();
                *dj = g * ((j == a) as u32 as f32 - p) + c.ent_coef * inv_b * p * (logp + ent);
            }
        } else {
            // d log pi / d mu_j = z_j / sigma_j; d log pi / d log sigma_j = z_j^2 - 1.
            let act = &mb.act[r * k..(r + 1) * k];
            for j in 0..k {
                let z = (act[j] - o[j]) / std[j];
                d[j] = g * z / std[j];
                g_ls[j] += g * (z * z - 1.0);
            }
        }
    }
    // d(-ent_coef * mean H) / d log sigma_j = -ent_coef.
    g_ls.iter_mut().for_each(|g| *g -= c.ent_coef);
    StepStats {
        pg_loss: pg_sum * inv_b,
        v_loss: 0.0,
        entropy: ent_sum * inv_b,
        approx_kl: kl_sum * inv_b,
        clipfrac: clipped as f32 * inv_b,
    }
}

/// `0.5 * mean((v - R)^2)` (with `clip_vloss`, of the larger of it and the clipped value's),
/// its gradient times `vf_coef` with respect to the values into `d_val` `[b, 1]`.
fn value_loss_grad(v: &[f32], mb: &Minibatch<'_>, c: &LossCfg, d_val: &mut Vec<f32>) -> f32 {
    let b = mb.ret.len();
    d_val.resize(b, 0.0);
    let k = c.vf_coef / b as f32;
    let mut sum = 0.0f32;
    for r in 0..b {
        let (v, ret) = (v[r], mb.ret[r]);
        let unclipped = (v - ret) * (v - ret);
        let (se, grad) = if c.clip_vloss {
            let old = mb.val[r];
            let vc = old + (v - old).clamp(-c.clip_coef, c.clip_coef);
            let clipped = (vc - ret) * (vc - ret);
            // Inside the clip range the two are equal; outside it the clipped term is
            // constant in v.
            if unclipped >= clipped { (unclipped, v - ret) } else { (clipped, 0.0) }
        } else {
            (unclipped, v - ret)
        };
        sum += se;
        d_val[r] = k * grad;
    }
    0.5 * sum / b as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::config::ppo::PpoConfig;
    use crate::learn::nets::fused::read_grads;
    use crate::learn::ppo::burn_loss;
    use burn::optim::GradientsParams;
    use burn::prelude::*;

    /// The fused step's losses and gradients are burn's autodiff of the burn path's loss on
    /// the same minibatch: discrete and continuous policies, value clipping on and off, old
    /// log-probabilities spread so that rows fall inside and outside the clip range.
    #[test]
    fn fused_gradients_equal_burns_autodiff_of_the_ppo_loss() {
        burn_and_fused_agree(&Device::flex().autodiff());
    }

    /// The wgpu learner (lavapipe in CI) runs PPO's update on burn's ops: its losses and
    /// gradients, from the same weights, are the fused CPU step's (and so the CPU learner's).
    #[test]
    fn the_wgpu_learners_ppo_gradients_equal_the_fused_step() {
        if let Some(device) = crate::learn::core::device::wgpu_learner_for_tests() {
            burn_and_fused_agree(&device);
        }
    }

    /// burn's autodiff of [`burn_loss`] on `device` against the fused host step from the same
    /// weights.
    fn burn_and_fused_agree(device: &Device) {
        let device = device.clone();
        let (b, od) = (37, 5);
        for (continuous, clip_vloss) in [(false, true), (false, false), (true, true), (true, false)] {
            let k = if continuous { 2 } else { 3 };
            let dist = if continuous {
                ActionDist::DiagGaussian { low: vec![-1.0; k], high: vec![1.0; k] }
            } else {
                ActionDist::Categorical { k }
            };
            let model = ActorCritic::seeded(7, &device, |d| ActorCritic::new(od, &[16, 8], k, continuous, None, d));
            // Move every parameter off its initial value (biases and log std start at 0).
            let (mut flat, _) = read_params(&model).unwrap();
            flat.iter_mut().enumerate().for_each(|(i, v)| *v += 0.05 * (((i * 17) % 13) as f32 / 6.0 - 1.0));
            let model = write_params(model, &flat);
            let obs: Vec<f32> = (0..b * od).map(|i| ((i * 37) % 23) as f32 / 11.0 - 1.0).collect();
            let ad = dist.action_dim();
            let act: Vec<f32> = (0..b * ad)
                .map(|i| if continuous { ((i * 5) % 9) as f32 / 4.0 - 1.0 } else { (i % k) as f32 })
                .collect();
            // Old log-probabilities within +-0.4 of the current ones: ratios on both sides of
            // the clip range.
            let x = Tensor::<2>::from_data(TensorData::new(obs.clone(), [b, od]), &device);
            let (out, _) = model.policy_value(x);
            let now =
                dist.log_prob_entropy(out, model.log_std.as_ref().map(|p| p.val()), act.clone(), &device).unwrap().0;
            let now = now.into_data().try_to_vec::<f32>().unwrap();
            let logp: Vec<f32> = now.iter().enumerate().map(|(i, l)| l + ((i * 7) % 9) as f32 * 0.1 - 0.4).collect();
            let adv: Vec<f32> = (0..b).map(|i| ((i * 3) % 7) as f32 / 3.0 - 1.0).collect();
            let ret: Vec<f32> = (0..b).map(|i| ((i * 5) % 8) as f32 * 0.1).collect();
            let val: Vec<f32> = (0..b).map(|i| ((i * 11) % 9) as f32 * 0.1 - 0.3).collect();
            let mb = Minibatch { obs: &obs, act: &act, logp: &logp, adv: &adv, ret: &ret, val: &val };
            let cfg = PpoConfig { clip_vloss, ent_coef: 0.05, ..PpoConfig::default() };

            let x = Tensor::<2>::from_data(TensorData::new(obs.clone(), [b, od]), &device);
            let l = burn_loss(&model, &dist, x, &mb, &cfg, &device).unwrap();
            let scalar = |t: Tensor<1>| t.into_scalar::<f32>();
            let (pg, v, ent, kl, cf) =
                (scalar(l.pg_loss), scalar(l.v_loss), scalar(l.entropy), scalar(l.approx_kl), scalar(l.clipfrac));
            assert!(cf > 0.05 && cf < 0.95, "some rows inside the clip range, some outside: {cf}");
            let want = read_grads(&model, &GradientsParams::from_grads(l.loss.backward(), &model));

            let loss = LossCfg {
                clip_coef: cfg.clip_coef,
                clip_vloss,
                ent_coef: cfg.ent_coef,
                vf_coef: cfg.vf_coef,
                max_grad_norm: cfg.max_grad_norm,
            };
            let mut f = FusedActorCritic::new(
                &model,
                dist.clone(),
                crate::learn::core::optim::Optimizer::Adam { epsilon: 1e-5 },
            )
            .unwrap();
            let stats = f.loss_and_gradients(&mb, &loss);
            let got = f.gradients(&mb, &loss);
            let what = format!("continuous {continuous}, clip_vloss {clip_vloss}");
            for (name, a, w) in [
                ("pg_loss", stats.pg_loss, pg),
                ("v_loss", stats.v_loss, v),
                ("entropy", stats.entropy, ent),
                ("approx_kl", stats.approx_kl, kl),
                ("clipfrac", stats.clipfrac, cf),
            ] {
                assert!((a - w).abs() <= 1e-5 * (1.0 + w.abs()), "{what}: {name} {a} vs {w}");
            }
            assert_eq!(got.len(), want.len());
            let scale = want.iter().fold(0.0f32, |m, g| m.max(g.abs()));
            assert!(scale > 1e-3, "{what}: gradients all zero");
            for (i, (a, w)) in got.iter().zip(&want).enumerate() {
                assert!((a - w).abs() <= 1e-4 * scale, "{what}: gradient {i}: {a} vs {w}");
            }
        }
    }
}
