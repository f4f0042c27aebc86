//! Action distributions, written once for every algorithm: a categorical over logits for
//! `Discrete` spaces, a diagonal Gaussian (state-independent log std) for `Box` spaces, and
//! SAC's tanh-squashed Gaussian ([`TanhGaussian`]).
//! Each samples on the host (a `rand` RNG) and on the learner's device (from uniform noise
//! that the caller draws, see `learn::core::device::NoiseFill`), gives the log-probability and the
//! entropy of actions as tensors for a loss, and its mode for deterministic evaluation.
//!
//! Continuous samples are stored unclipped and clipped to the Box only for the env (CleanRL's
//! `ClipAction` wrapper): the log-probability is of the unclipped sample.

use crate::envs::ActionSpace;
use crate::error::{Error, Result};
use burn::prelude::*;
use burn::tensor::activation::{log_softmax, softmax};
use rand::{RngExt, rngs::StdRng};

/// `ln(2 pi)`.
pub const LN_2PI: f32 = 1.837_877_1;

/// How a policy acts on the host.
pub enum Sampling<'a> {
    /// Sample from the distribution with this RNG.
    Sample(&'a mut StdRng),
    /// The distribution's mode (argmax / mean): deterministic evaluation.
    Mode,
}

/// Host-side actions for one batch of network outputs.
pub struct Acting {
    /// Actions to store (continuous: unclipped samples).
    pub raw: Vec<f32>,
    /// Actions for the env (continuous: clipped to the Box).
    pub env: Vec<f32>,
    /// Log-probabilities of `raw` (0 for the mode of a Gaussian, which has no use for one).
    pub logprob: Vec<f32>,
}

/// Actions sampled on the learner's device from a batch of network outputs.
pub struct DeviceActing {
    /// `[n, action_dim]` actions to store (continuous: unclipped samples).
    pub raw: Tensor<2>,
    /// `[n, action_dim]` actions for the env (continuous: clipped to the Box).
    pub env: Tensor<2>,
    /// `[n]` log-probabilities of `raw`.
    pub logprob: Tensor<1>,
}

/// The distribution a policy's outputs parameterise for an action space.
#[derive(Clone, Debug, PartialEq)]
pub enum ActionDist {
    /// `k` logits per row.
    Categorical { k: usize },
    /// Means per row, a log std per component; samples clipped to `[low, high]` for the env.
    DiagGaussian { low: Vec<f32>, high: Vec<f32> },
}

impl ActionDist {
    pub fn new(space: &ActionSpace) -> Self {
        match space {
            ActionSpace::Discrete(k) => ActionDist::Categorical { k: *k as usize },
            ActionSpace::Box { low, high } => ActionDist::DiagGaussian { low: low.clone(), high: high.clone() },
        }
    }

    /// Network outputs per row: logits or means.
    pub fn outputs(&self) -> usize {
        match self {
            ActionDist::Categorical { k } => *k,
            ActionDist::DiagGaussian { low, .. } => low.len(),
        }
    }

    /// Floats per stored action: 1 (the index) or the Box's dimension.
    pub fn action_dim(&self) -> usize {
        match self {
            ActionDist::Categorical { .. } => 1,
            ActionDist::DiagGaussian { low, .. } => low.len(),
        }
    }

    /// Whether the policy carries a log std.
    pub fn has_log_std(&self) -> bool {
        matches!(self, ActionDist::DiagGaussian { .. })
    }

    /// Actions for `n` rows of outputs `out` (`[n, outputs]`), sampled or the mode.
    pub fn act(&self, out: &[f32], log_std: Option<&[f32]>, n: usize, mode: Sampling<'_>) -> Acting {
        match self {
            ActionDist::Categorical { k } => {
                let k = *k;
                let (mut raw, mut logprob) = (Vec::with_capacity(n), Vec::with_capacity(n));
                let mut rng = match mode {
                    Sampling::Sample(r) => Some(r),
                    Sampling::Mode => None,
                };
                for row in out.chunks_exact(k) {
                    let m = row.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
                    let z: f32 = row.iter().map(|&l| (l - m).exp()).sum();
                    let a = match rng.as_deref_mut() {
                        // Inverse CDF of one uniform over the unnormalised probabilities.
                        Some(r) => {
                            let mut u = r.random::<f32>() * z;
                            let mut pick = k - 1;
                            for (j, &l) in row.iter().enumerate() {
                                u -= (l - m).exp();
                                if u <= 0.0 {
                                    pick = j;
                                    break;
                                }
                            }
                            pick
                        }
                        None => row.iter().enumerate().fold(0, |b, (j, &l)| if l > row[b] { j } else { b }),
                    };
                    raw.push(a as f32);
                    logprob.push(row[a] - m - z.ln());
                }
                Acting { env: raw.clone(), raw, logprob }
            }
            ActionDist::DiagGaussian { low, high } => {
                let d = low.len();
                let log_std = log_std.unwrap_or(&[]);
                let mut raw = out.to_vec();
                let mut logprob = vec![0.0; n];
                if let Sampling::Sample(r) = mode {
                    for (i, row) in raw.chunks_exact_mut(d).enumerate() {
                        for j in 0..d {
                            // Box-Muller: one standard normal per component.
                            let (u1, u2): (f32, f32) = (r.random::<f32>().max(1e-12), r.random());
                            let eps = (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos();
                            row[j] += log_std[j].exp() * eps;
                            logprob[i] += -0.5 * eps * eps - log_std[j] - 0.5 * LN_2PI;
                        }
                    }
                }
                let env = raw
                    .chunks_exact(d)
                    .flat_map(|a| a.iter().enumerate().map(|(j, &v)| v.clamp(low[j], high[j])))
                    .collect();
                Acting { raw, env, logprob }
            }
        }
    }

    /// Uniform noise columns [`ActionDist::sample_device`] takes per row: one per logit, two
    /// per Gaussian component.
    pub fn noise_cols(&self) -> usize {
        match self {
            ActionDist::Categorical { k } => *k,
            ActionDist::DiagGaussian { low, .. } => 2 * low.len(),
        }
    }

    /// Sample from outputs `out` `[n, outputs]` (without autodiff) on their device, with
    /// `noise` `[n, noise_cols]` uniforms in (0, 1): categorical by Gumbel-max
    /// (`argmax(logits - ln(-ln u))`, exactly a draw from `softmax(logits)`), or a diagonal
    /// Gaussian `mean + exp(log_std) * eps` with `eps` by Box-Muller.
    pub fn sample_device(&self, out: Tensor<2>, log_std: Option<Tensor<1>>, noise: Tensor<2>) -> Result<DeviceActing> {
        let device = out.device();
        let [n, k] = out.dims();
        if noise.dims() != [n, self.noise_cols()] {
            return Err(Error::Shape {
                what: "sampler noise".into(),
                expected: format!("[{n}, {}]", self.noise_cols()),
                got: format!("{:?}", noise.dims()),
            });
        }
        Ok(match self {
            ActionDist::Categorical { .. } => {
                let gumbel = -(-noise.log()).log();
                let a = (out.clone() + gumbel).argmax(1); // [n, 1]
                let logprob = log_softmax(out, 1).gather(1, a.clone()).flatten(0, 1);
                let raw = a.float();
                DeviceActing { env: raw.clone(), raw, logprob }
            }
            ActionDist::DiagGaussian { low, high } => {
                let log_std: Tensor<2> = log_std
                    .ok_or_else(|| Error::invalid("log_std", "missing; continuous policies have one"))?
                    .unsqueeze(); // [1, k]
                let eps = box_muller(noise); // [n, k]
                let raw = out + log_std.clone().exp() * eps.clone();
                let logprob =
                    (eps.powf_scalar(2.0).mul_scalar(-0.5) - log_std).sub_scalar(0.5 * LN_2PI).sum_dim(1).flatten(0, 1);
                let row =
                    |v: &[f32]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [1, k]), &device).expand([n, k]);
                let env = raw.clone().max_pair(row(low)).min_pair(row(high));
                DeviceActing { raw, env, logprob }
            }
        })
    }

    /// Log-probabilities `[b]` of stored `actions` (`[b * action_dim]`, host floats) and the
    /// entropies `[b]`, as differentiable tensors of the outputs `out` `[b, outputs]` (and of
    /// `log_std` `[outputs]` for a Gaussian) on `device`: what a policy-gradient loss takes.
    pub fn log_prob_entropy(
        &self,
        out: Tensor<2>,
        log_std: Option<Tensor<1>>,
        actions: Vec<f32>,
        device: &Device,
    ) -> Result<(Tensor<1>, Tensor<1>)> {
        let [b, _] = out.dims();
        Ok(match self {
            ActionDist::Categorical { k } => {
                let k = *k;
                let onehot: Vec<f32> =
                    actions.iter().flat_map(|&a| (0..k).map(move |j| (j == a as usize) as u32 as f32)).collect();
                let logp = log_softmax(out.clone(), 1); // [b, k]
                let onehot = Tensor::<2>::from_data(TensorData::new(onehot, [b, k]), device);
                let lp = (logp.clone() * onehot).sum_dim(1).flatten(0, 1);
                let ent = -(softmax(out, 1) * logp).sum_dim(1).flatten(0, 1);
                (lp, ent)
            }
            ActionDist::DiagGaussian { low, .. } => {
                let ad = low.len();
                let log_std =
                    log_std.ok_or_else(|| Error::invalid("log_std", "missing; continuous policies have one"))?; // [ad]
                let ls: Tensor<2> = log_std.clone().unsqueeze(); // [1, ad]
                let actions = Tensor::<2>::from_data(TensorData::new(actions, [b, ad]), device);
                let z = (actions - out) / ls.clone().exp(); // [b, ad]
                let lp = (z.powf_scalar(2.0).mul_scalar(-0.5) - ls - 0.5 * LN_2PI).sum_dim(1).flatten(0, 1);
                let ent = (log_std.add_scalar(0.5 + 0.5 * LN_2PI)).sum().expand([b]);
                (lp, ent)
            }
        })
    }
}

impl ActionDist {
    /// Per row the KL divergence `[b]` from a teacher's distribution (its outputs
    /// `teacher` `[b, outputs]`, host floats, and for a Gaussian its log std) to the
    /// student's (`out`, differentiable, and its `log_std`): the distillation loss, whose
    /// gradient is the cross-entropy's.
    pub fn kl_from_teacher(
        &self,
        teacher: Vec<f32>,
        teacher_log_std: Option<&[f32]>,
        out: Tensor<2>,
        log_std: Option<Tensor<1>>,
        device: &Device,
    ) -> Result<Tensor<1>> {
        let [b, k] = out.dims();
        if teacher.len() != b * k {
            return Err(Error::invalid("teacher outputs", format!("{} floats; expected {b} x {k}", teacher.len())));
        }
        let t = Tensor::<2>::from_data(TensorData::new(teacher, [b, k]), device);
        Ok(match self {
            ActionDist::Categorical { .. } => {
                let lt = log_softmax(t, 1);
                (lt.clone().exp() * (lt - log_softmax(out, 1))).sum_dim(1).flatten(0, 1)
            }
            ActionDist::DiagGaussian { .. } => {
                let missing = || Error::invalid("log_std", "missing; continuous policies have one");
                let tls = teacher_log_std.ok_or_else(missing)?;
                let tls: Tensor<2> = Tensor::<1>::from_data(TensorData::new(tls.to_vec(), [k]), device).unsqueeze();
                let ls: Tensor<2> = log_std.ok_or_else(missing)?.unsqueeze(); // [1, k]
                // log(s_s / s_t) + (s_t^2 + (m_t - m_s)^2) / (2 s_s^2) - 1/2, per component.
                let num = tls.clone().mul_scalar(2.0).exp() + (t - out).powf_scalar(2.0);
                let per = (ls.clone() - tls) + num / ls.mul_scalar(2.0).exp().mul_scalar(2.0) - 0.5;
                per.sum_dim(1).flatten(0, 1)
            }
        })
    }
}

/// Standard normals `[n, k]` from uniforms `[n, 2k]` in (0, 1) by Box-Muller: the first `k`
/// columns give the radius, the last `k` the angle.
pub fn box_muller(noise: Tensor<2>) -> Tensor<2> {
    let [n, cols] = noise.dims();
    let k = cols / 2;
    let (u1, u2) = (noise.clone().slice([0..n, 0..k]), noise.slice([0..n, k..2 * k]));
    u1.log().mul_scalar(-2.0).sqrt() * u2.mul_scalar(std::f32::consts::TAU).cos()
}

/// The tanh-squashed diagonal Gaussian of SAC (Haarnoja et al. 2018, CleanRL's
/// `sac_continuous_action.py`): `a = tanh(mean + std * eps) * scale + bias` maps onto the Box
/// `[low, high]`, with the change-of-variables correction in the log-probability. The log
/// std is state-dependent, squashed into `[LOG_STD_MIN, LOG_STD_MAX]`. Its entropy has no
/// closed form: SAC estimates it as `-log_prob` of its samples.
#[derive(Clone, Debug, PartialEq)]
pub struct TanhGaussian {
    /// `(high - low) / 2` and `(high + low) / 2` per component.
    scale: Vec<f32>,
    bias: Vec<f32>,
}

impl TanhGaussian {
    /// CleanRL's bounds of the log std.
    pub const LOG_STD_MIN: f32 = -5.0;
    pub const LOG_STD_MAX: f32 = 2.0;

    /// For a `Box` space; `None` for a discrete one.
    pub fn new(space: &ActionSpace) -> Option<Self> {
        match space {
            ActionSpace::Box { low, high } => Some(Self {
                scale: low.iter().zip(high).map(|(l, h)| (h - l) / 2.0).collect(),
                bias: low.iter().zip(high).map(|(l, h)| (h + l) / 2.0).collect(),
            }),
            ActionSpace::Discrete(_) => None,
        }
    }

    pub fn action_dim(&self) -> usize {
        self.scale.len()
    }

    /// `(high - low) / 2` per component.
    pub fn scale(&self) -> &[f32] {
        &self.scale
    }

    /// `(high + low) / 2` per component.
    pub fn bias(&self) -> &[f32] {
        &self.bias
    }

    fn row(&self, v: &[f32], n: usize, device: &Device) -> Tensor<2> {
        Tensor::<2>::from_data(TensorData::new(v.to_vec(), [1, v.len()]), device).expand([n, v.len()])
    }

    /// A network's raw log-std output into `[LOG_STD_MIN, LOG_STD_MAX]` (a tanh, rescaled).
    pub fn bound_log_std(raw: Tensor<2>) -> Tensor<2> {
        let span = Self::LOG_STD_MAX - Self::LOG_STD_MIN;
        raw.tanh().add_scalar(1.0).mul_scalar(0.5 * span).add_scalar(Self::LOG_STD_MIN)
    }

    /// A reparameterised sample: actions `[n, d]` in the Box and their log-probabilities
    /// `[n]`, differentiable in `mean` and `log_std` (`[n, d]` each), from standard normals
    /// `eps` `[n, d]` (host draws, or [`box_muller`] of device noise).
    pub fn rsample(&self, mean: Tensor<2>, log_std: Tensor<2>, eps: Tensor<2>) -> (Tensor<2>, Tensor<1>) {
        let device = mean.device();
        let [n, d] = mean.dims();
        let x = mean + log_std.clone().exp() * eps.clone(); // [n, d]
        let y = x.tanh();
        let scale = self.row(&self.scale, n, &device);
        let normal = eps.powf_scalar(2.0).mul_scalar(-0.5) - log_std - 0.5 * LN_2PI;
        // log |da/dx| = log(scale (1 - tanh(x)^2)), + 1e-6 as CleanRL against log(0).
        let jacobian = (scale.clone() * (y.clone().powf_scalar(2.0).neg().add_scalar(1.0))).add_scalar(1e-6).log();
        let log_prob = (normal - jacobian).sum_dim(1).reshape([n]);
        let action = y * scale + self.row(&self.bias, n, &device);
        debug_assert_eq!(action.dims(), [n, d]);
        (action, log_prob)
    }

    /// The deterministic action: `tanh(mean) * scale + bias`.
    pub fn mode(&self, mean: Tensor<2>) -> Tensor<2> {
        let device = mean.device();
        let [n, _] = mean.dims();
        mean.tanh() * self.row(&self.scale, n, &device) + self.row(&self.bias, n, &device)
    }

    /// Env actions on the host from `n` rows of actor outputs `[n, 2d]` (means, then raw log
    /// stds): `tanh(mean + std * eps) * scale + bias` with host normals, or with
    /// [`Sampling::Mode`] `tanh(mean) * scale + bias`. The same arithmetic as
    /// [`TanhGaussian::rsample`] / [`TanhGaussian::mode`] (the tests compare them).
    pub fn act_host(&self, out: &[f32], n: usize, mut mode: Sampling<'_>) -> Vec<f32> {
        let d = self.action_dim();
        let span = Self::LOG_STD_MAX - Self::LOG_STD_MIN;
        let mut actions = Vec::with_capacity(n * d);
        for row in out.chunks_exact(2 * d).take(n) {
            for j in 0..d {
                let mut x = row[j];
                if let Sampling::Sample(r) = &mut mode {
                    let log_std = (row[d + j].tanh() + 1.0) * 0.5 * span + Self::LOG_STD_MIN;
                    let (u1, u2): (f32, f32) = (r.random::<f32>().max(1e-12), r.random());
                    x += log_std.exp() * (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos();
                }
                actions.push(x.tanh() * self.scale[j] + self.bias[j]);
            }
        }
        actions
    }

    /// Host standard normals `[n, d]` for [`TanhGaussian::rsample`] (Box-Muller, as the
    /// Gaussian's host sampler draws them).
    pub fn host_eps(&self, n: usize, rng: &mut StdRng, device: &Device) -> Tensor<2> {
        let d = self.action_dim();
        Tensor::from_data(TensorData::new(self.host_normals(n, rng), [n, d]), device)
    }

    /// The normals of [`TanhGaussian::host_eps`] on the host, `[n, d]` row-major.
    pub fn host_normals(&self, n: usize, rng: &mut StdRng) -> Vec<f32> {
        (0..n * self.action_dim())
            .map(|_| {
                let (u1, u2): (f32, f32) = (rng.random::<f32>().max(1e-12), rng.random());
                (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn rows(row: &[f32], n: usize, device: &Device) -> Tensor<2> {
        let data: Vec<f32> = (0..n).flat_map(|_| row.iter().copied()).collect();
        Tensor::from_data(TensorData::new(data, [n, row.len()]), device)
    }

    fn host(t: Tensor<1>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    /// The distillation KL against the closed forms: 0 between equal distributions, the
    /// categorical sum and the Gaussian formula otherwise.
    #[test]
    fn the_kl_from_a_teacher_matches_its_closed_forms() {
        let d = Device::flex();
        let cat = ActionDist::Categorical { k: 3 };
        let (t, s) = ([0.5f32, -1.0, 2.0], [1.0f32, 0.0, -0.5]);
        let p = |x: &[f32]| {
            let z: f32 = x.iter().map(|v| v.exp()).sum();
            x.iter().map(|v| v.exp() / z).collect::<Vec<f32>>()
        };
        let (pt, ps) = (p(&t), p(&s));
        let want: f32 = pt.iter().zip(&ps).map(|(a, b)| a * (a / b).ln()).sum();
        let got = host(cat.kl_from_teacher(t.repeat(2), None, rows(&s, 2, &d), None, &d).unwrap());
        assert!(got.iter().all(|g| (g - want).abs() < 1e-5), "{got:?} vs {want}");
        let same = host(cat.kl_from_teacher(t.to_vec(), None, rows(&t, 1, &d), None, &d).unwrap());
        assert!(same[0].abs() < 1e-6, "{same:?}");
        let gauss = ActionDist::DiagGaussian { low: vec![-1.0; 2], high: vec![1.0; 2] };
        let (mt, lt, ms, ls) = ([0.3f32, -0.2], [-0.5f32, 0.1], [0.0f32, 0.4], [0.2f32, -0.3]);
        let want: f32 = (0..2)
            .map(|j| {
                let (st, ss) = (lt[j].exp(), ls[j].exp());
                (ss / st).ln() + (st * st + (mt[j] - ms[j]).powi(2)) / (2.0 * ss * ss) - 0.5
            })
            .sum();
        let lst = Tensor::<1>::from_data(TensorData::new(ls.to_vec(), [2]), &d);
        let got = host(gauss.kl_from_teacher(mt.to_vec(), Some(&lt), rows(&ms, 1, &d), Some(lst), &d).unwrap());
        assert!((got[0] - want).abs() < 1e-5, "{got:?} vs {want}");
        assert!(cat.kl_from_teacher(vec![0.0; 2], None, rows(&s, 1, &d), None, &d).is_err());
    }

    #[test]
    fn device_samples_follow_the_policy_distribution() {
        use crate::learn::core::device::host_noise;
        let device = Device::flex();
        let n = 20_000;
        // Categorical: Gumbel-max frequencies are softmax(logits), log-probs are log_softmax.
        let logits = [0.0f32, 1.0, -1.0, 2.0];
        let z: f32 = logits.iter().map(|l| l.exp()).sum();
        let cat = ActionDist::new(&ActionSpace::Discrete(4));
        let a = cat.sample_device(rows(&logits, n, &device), None, host_noise(5, n, 4, &device)).unwrap();
        let (raw, env, lp) = (
            a.raw.into_data().try_to_vec::<f32>().unwrap(),
            a.env.into_data().try_to_vec::<f32>().unwrap(),
            host(a.logprob),
        );
        assert_eq!(raw, env);
        let mut counts = [0usize; 4];
        for (&x, &l) in raw.iter().zip(&lp) {
            assert!(x == x.round() && (0.0..4.0).contains(&x), "{x}");
            counts[x as usize] += 1;
            assert!((l - (logits[x as usize] - z.ln())).abs() < 1e-5, "log-prob {l} of action {x}");
        }
        for (j, &c) in counts.iter().enumerate() {
            let p = logits[j].exp() / z;
            let sd = (p * (1.0 - p) / n as f32).sqrt();
            let f = c as f32 / n as f32;
            assert!((f - p).abs() < 4.0 * sd, "action {j}: frequency {f} vs probability {p}");
        }
        // Another key, other draws.
        let other = cat.sample_device(rows(&logits, n, &device), None, host_noise(6, n, 4, &device));
        assert_ne!(other.unwrap().raw.into_data().try_to_vec::<f32>().unwrap(), raw);

        // Diagonal Gaussian: moments of the samples, the log-density, clipping to the Box.
        let (mean, log_std) = ([0.5f32, -0.2], [-1.0f32, 0.3]);
        let gauss = ActionDist::new(&ActionSpace::Box { low: vec![-1.0, -1.0], high: vec![1.0, 1.0] });
        let ls = Tensor::<1>::from_data(TensorData::new(log_std.to_vec(), [2]), &device);
        let a = gauss.sample_device(rows(&mean, n, &device), Some(ls), host_noise(7, n, 4, &device)).unwrap();
        let (raw, env, lp) = (
            a.raw.into_data().try_to_vec::<f32>().unwrap(),
            a.env.into_data().try_to_vec::<f32>().unwrap(),
            host(a.logprob),
        );
        for j in 0..2 {
            let xs: Vec<f32> = raw.iter().skip(j).step_by(2).copied().collect();
            let m = xs.iter().sum::<f32>() / n as f32;
            let sd = (xs.iter().map(|x| (x - m).powi(2)).sum::<f32>() / n as f32).sqrt();
            let want_sd = log_std[j].exp();
            assert!((m - mean[j]).abs() < 4.0 * want_sd / (n as f32).sqrt(), "dim {j}: mean {m}");
            assert!((sd / want_sd - 1.0).abs() < 0.03, "dim {j}: std {sd} vs {want_sd}");
        }
        let mut clipped = 0;
        for i in 0..n {
            let mut want = 0.0;
            for j in 0..2 {
                let x = raw[i * 2 + j];
                let eps = (x - mean[j]) / log_std[j].exp();
                want += -0.5 * eps * eps - log_std[j] - 0.5 * LN_2PI;
                assert_eq!(env[i * 2 + j], x.clamp(-1.0, 1.0));
                clipped += (x.abs() > 1.0) as usize;
            }
            assert!((lp[i] - want).abs() < 1e-3 * (1.0 + want.abs()), "row {i}: log-density {} vs {want}", lp[i]);
        }
        assert!(clipped > 0, "the second dimension's std 1.35 leaves the Box sometimes");
        // Noise of the wrong shape is refused.
        let e = gauss.sample_device(rows(&mean, 3, &device), None, host_noise(7, 3, 2, &device));
        let e = e.err().unwrap().to_string();
        assert!(e.contains("sampler noise") && e.contains("[3, 4]"), "{e}");
    }

    /// The squashed Gaussian's log-probability is the density of its samples by the change of
    /// variables (a missing or wrong tanh correction fails by far), a histogram of 40k
    /// one-dimensional actions follows that density, every action lies in the Box, the mode is
    /// `tanh(mean)`, and the sample is differentiable in the mean (`da/dmean = scale (1 -
    /// y^2)`).
    #[test]
    fn the_tanh_gaussian_density_matches_its_samples() {
        let device = Device::flex();
        let d = TanhGaussian::new(&ActionSpace::Box { low: vec![0.0], high: vec![15.0] }).unwrap();
        let n = 40_000;
        let mean = Tensor::<2>::full([n, 1], 0.4, &device);
        let log_std = Tensor::<2>::full([n, 1], -0.2, &device);
        let eps = d.host_eps(n, &mut StdRng::seed_from_u64(9), &device);
        let (a, lp) = d.rsample(mean.clone(), log_std, eps);
        let (a, lp) = (a.into_data().try_to_vec::<f32>().unwrap(), host(lp));
        assert!(a.iter().all(|&x| (0.0..=15.0).contains(&x)), "actions leave the Box");
        // The density of `a = 7.5 tanh(x) + 7.5`, x ~ N(0.4, e^-0.2), by the change of variables.
        let (mu, sd) = (0.4f64, (-0.2f64).exp());
        let density = |a: f64| {
            let y = ((a - 7.5) / 7.5).clamp(-1.0 + 1e-12, 1.0 - 1e-12);
            let x = y.atanh();
            let normal = (-0.5 * ((x - mu) / sd).powi(2)).exp() / (sd * (2.0 * std::f64::consts::PI).sqrt());
            normal / (7.5 * (1.0 - y * y))
        };
        for (&x, &l) in a.iter().zip(&lp).step_by(97) {
            let want = density(x as f64).ln();
            assert!((l as f64 - want).abs() < 2e-3 * (1.0 + want.abs()), "log-prob {l} at {x}, density says {want}");
        }
        let bins = 15;
        let mut count = vec![0usize; bins];
        for &x in &a {
            count[((x / 15.0 * bins as f32) as usize).min(bins - 1)] += 1;
        }
        for (b, &c) in count.iter().enumerate() {
            let f = c as f64 / n as f64;
            // The bin's probability: the density integrated by the midpoint rule.
            let k = 400;
            let p: f64 = (0..k).map(|j| density(b as f64 + (j as f64 + 0.5) / k as f64) / k as f64).sum();
            let sd_f = (p * (1.0 - p) / n as f64).sqrt();
            assert!((f - p).abs() < 5.0 * sd_f + 1e-4, "bin {b}: frequency {f:.4}, probability {p:.4}");
        }
        let m = d.mode(Tensor::<2>::from_data(TensorData::new(vec![0.4f32], [1, 1]), &device));
        let want = 0.4f32.tanh() * 7.5 + 7.5;
        assert!((m.into_data().try_to_vec::<f32>().unwrap()[0] - want).abs() < 1e-5);
        // Reparameterised: the gradient of the action reaches the mean.
        let ad = Device::flex().autodiff();
        let mean = Tensor::<2>::from_data(TensorData::new(vec![0.3f32], [1, 1]), &ad).require_grad();
        let eps = Tensor::<2>::from_data(TensorData::new(vec![0.5f32], [1, 1]), &ad);
        let (a, _) = d.rsample(mean.clone(), Tensor::<2>::zeros([1, 1], &ad), eps);
        let grads = a.sum().backward();
        let g = mean.grad(&grads).unwrap().into_data().try_to_vec::<f32>().unwrap()[0];
        let y = (0.3f32 + 0.5).tanh();
        assert!((g - 7.5 * (1.0 - y * y)).abs() < 1e-4, "d a / d mean = {g}");
        // The bounded log std stays in CleanRL's range.
        let raw = Tensor::<2>::from_data(TensorData::new(vec![-100.0f32, 0.0, 100.0], [1, 3]), &device);
        let b = TanhGaussian::bound_log_std(raw).into_data().try_to_vec::<f32>().unwrap();
        assert!((b[0] + 5.0).abs() < 1e-5 && (b[1] + 1.5).abs() < 1e-5 && (b[2] - 2.0).abs() < 1e-5, "{b:?}");
        // The host sampler (acting) draws host_eps's normals and squashes as rsample / mode.
        let out = [0.1f32, -0.7, 0.3, 1.5, -2.0, 0.2];
        let t = |v: [f32; 3]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [3, 1]), &device);
        let (mean, raw) = (t([0.1, 0.3, -2.0]), t([-0.7, 1.5, 0.2]));
        let eps = d.host_eps(3, &mut StdRng::seed_from_u64(5), &device);
        let (want, _) = d.rsample(mean.clone(), TanhGaussian::bound_log_std(raw), eps);
        let got = d.act_host(&out, 3, Sampling::Sample(&mut StdRng::seed_from_u64(5)));
        let modes = d.act_host(&out, 3, Sampling::Mode);
        for (g, w) in got.iter().zip(want.into_data().try_to_vec::<f32>().unwrap()) {
            assert!((g - w).abs() < 1e-4, "host {g} vs rsample {w}");
        }
        for (g, w) in modes.iter().zip(d.mode(mean).into_data().try_to_vec::<f32>().unwrap()) {
            assert!((g - w).abs() < 1e-5, "host mode {g} vs mode {w}");
        }
    }

    /// The three views of one distribution agree: the host sampler's log-probabilities equal
    /// the loss's for the same actions, the loss's entropy is the closed form, and the mode
    /// is the argmax / the mean.
    #[test]
    fn host_samples_loss_terms_and_mode_agree() {
        let device = Device::flex();
        let mut rng = StdRng::seed_from_u64(3);
        let logits = [0.3f32, -1.2, 2.0, 0.0, 0.5, 0.5];
        let cat = ActionDist::new(&ActionSpace::Discrete(3));
        let a = cat.act(&logits, None, 2, Sampling::Sample(&mut rng));
        let (lp, ent) =
            cat.log_prob_entropy(rows(&logits, 1, &device).reshape([2, 3]), None, a.raw.clone(), &device).unwrap();
        for (x, y) in host(lp).iter().zip(&a.logprob) {
            assert!((x - y).abs() < 1e-5, "loss log-prob {x} vs sampler {y}");
        }
        for (row, e) in logits.chunks(3).zip(host(ent)) {
            let z: f32 = row.iter().map(|l| l.exp()).sum();
            let want: f32 = row.iter().map(|l| -(l.exp() / z) * (l - z.ln())).sum();
            assert!((e - want).abs() < 1e-5, "entropy {e} vs {want}");
        }
        assert_eq!(cat.act(&logits, None, 2, Sampling::Mode).env, vec![2.0, 1.0]);

        let gauss = ActionDist::new(&ActionSpace::Box { low: vec![-1.0; 2], high: vec![1.0; 2] });
        let (mean, log_std) = ([0.2f32, -0.9], [-0.5f32, 0.1]);
        let a = gauss.act(&mean, Some(&log_std), 1, Sampling::Sample(&mut rng));
        let ls = Tensor::<1>::from_data(TensorData::new(log_std.to_vec(), [2]), &device);
        let (lp, ent) = gauss.log_prob_entropy(rows(&mean, 1, &device), Some(ls), a.raw.clone(), &device).unwrap();
        assert!((host(lp)[0] - a.logprob[0]).abs() < 1e-4, "{:?} vs {:?}", a.logprob, a.raw);
        let want: f32 = log_std.iter().map(|s| s + 0.5 + 0.5 * LN_2PI).sum();
        assert!((host(ent)[0] - want).abs() < 1e-5);
        let m = gauss.act(&[0.2, -3.0], Some(&log_std), 1, Sampling::Mode);
        assert_eq!((m.raw, m.env), (vec![0.2, -3.0], vec![0.2, -1.0]), "the mean, clipped for the env");
    }
}
