//! The search distributions: OpenES and separable CMA-ES, on flat `f32` parameter vectors.
//! Both `ask` for a population (`[P, D]` row-major) from an RNG and are `tell`'d its fitness
//! (higher is better); their whole state is plain vectors, saved as checkpoint parts.

use super::config::{EsConfig, Strategy};
use crate::error::{Error, Result};
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

pub use crate::learn::population::normal;

/// Centred ranks in [-0.5, 0.5] (Salimans et al.): the worst member gets -0.5, the best
/// 0.5; equal fitnesses share their mean rank (so a population that all scored the same
/// moves nowhere). Shaping makes the update invariant to the fitness's scale.
pub fn centred_ranks(fitness: &[f64]) -> Vec<f64> {
    let n = fitness.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| fitness[a].total_cmp(&fitness[b]));
    let mut ranks = vec![0.0; n];
    let mut start = 0;
    while start < n {
        let mut end = start + 1;
        while end < n && fitness[order[end]] == fitness[order[start]] {
            end += 1;
        }
        let r = (start + end - 1) as f64 / 2.0;
        for &i in &order[start..end] {
            ranks[i] = if n > 1 { r / (n - 1) as f64 - 0.5 } else { 0.0 };
        }
        start = end;
    }
    ranks
}

/// The strategy's state (the mean is the policy that evaluation and GIFs use). Saved as
/// [`Search::scalars`] (JSON, sigma as its bits) and [`Search::vectors`] (exact f64 parts).
#[derive(Clone, Debug)]
pub struct Search {
    pub strategy: Strategy,
    pub mean: Vec<f64>,
    pub sigma: f64,
    /// OpenES: Adam's moments and step count.
    pub adam_m: Vec<f64>,
    pub adam_v: Vec<f64>,
    pub adam_t: u64,
    /// Sep-CMA-ES: the diagonal covariance, the evolution paths, generations told.
    pub diag: Vec<f64>,
    pub p_sigma: Vec<f64>,
    pub p_c: Vec<f64>,
    pub told: u64,
    /// The standard-normal draws of the last `ask` (`[P, D]`), for `tell`.
    z: Vec<f64>,
}

/// The scalar part of a saved [`Search`].
#[derive(Serialize, Deserialize)]
pub struct Scalars {
    strategy: Strategy,
    sigma_bits: u64,
    adam_t: u64,
    told: u64,
    dim: usize,
}

const VECTORS: [&str; 6] = ["mean", "adam_m", "adam_v", "diag", "p_sigma", "p_c"];

fn f64_bytes(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

impl Search {
    pub fn new(cfg: &EsConfig, mean: Vec<f64>) -> Self {
        let d = mean.len();
        let cma = cfg.strategy == Strategy::SepCmaEs;
        Self {
            strategy: cfg.strategy,
            sigma: cfg.sigma_init,
            adam_m: if cma { Vec::new() } else { vec![0.0; d] },
            adam_v: if cma { Vec::new() } else { vec![0.0; d] },
            adam_t: 0,
            diag: if cma { vec![1.0; d] } else { Vec::new() },
            p_sigma: if cma { vec![0.0; d] } else { Vec::new() },
            p_c: if cma { vec![0.0; d] } else { Vec::new() },
            told: 0,
            mean,
            z: Vec::new(),
        }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    pub fn scalars(&self) -> Scalars {
        Scalars {
            strategy: self.strategy,
            sigma_bits: self.sigma.to_bits(),
            adam_t: self.adam_t,
            told: self.told,
            dim: self.dim(),
        }
    }

    /// Named checkpoint parts: every vector of the state, as little-endian f64.
    pub fn vectors(&self) -> Vec<(String, Vec<u8>)> {
        let v = [&self.mean, &self.adam_m, &self.adam_v, &self.diag, &self.p_sigma, &self.p_c];
        VECTORS.iter().zip(v).map(|(n, x)| (format!("search.{n}"), f64_bytes(x))).collect()
    }

    /// The state saved by `scalars` and `vectors`; `part` reads a named part (an error names
    /// the missing one), and every vector's length is checked.
    pub fn restore(s: Scalars, mut part: impl FnMut(&str) -> Result<Vec<u8>>) -> Result<Self> {
        let mut vecs = Vec::new();
        for n in VECTORS {
            let bytes = part(&format!("search.{n}"))?;
            if !bytes.len().is_multiple_of(8) {
                return Err(Error::Config(format!(
                    "the checkpoint's search.{n}: {} bytes, not whole f64s",
                    bytes.len()
                )));
            }
            vecs.push(
                bytes.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect::<Vec<f64>>(),
            );
        }
        let cma = s.strategy == Strategy::SepCmaEs;
        for (k, (n, v)) in VECTORS.iter().zip(&vecs).enumerate() {
            let want = match k {
                0 => s.dim,
                1 | 2 if !cma => s.dim,
                3..=5 if cma => s.dim,
                _ => 0,
            };
            if v.len() != want {
                return Err(Error::Config(format!("the checkpoint's search.{n}: {} values, expected {want}", v.len())));
            }
        }
        let [mean, adam_m, adam_v, diag, p_sigma, p_c]: [Vec<f64>; 6] =
            vecs.try_into().map_err(|_| Error::Config("the checkpoint's search state".into()))?;
        Ok(Self {
            strategy: s.strategy,
            mean,
            sigma: f64::from_bits(s.sigma_bits),
            adam_m,
            adam_v,
            adam_t: s.adam_t,
            diag,
            p_sigma,
            p_c,
            told: s.told,
            z: Vec::new(),
        })
    }

    /// The population's parameters, `[population, D]`.
    pub fn ask(&mut self, cfg: &EsConfig, rng: &mut StdRng) -> Vec<f32> {
        let (p, d) = (cfg.population, self.dim());
        let mirrored = self.strategy == Strategy::OpenEs && cfg.antithetic;
        let draws = if mirrored { p / 2 } else { p };
        let mut z = vec![0.0; p * d];
        for v in z[..draws * d].iter_mut() {
            *v = normal(rng);
        }
        if mirrored {
            let (head, tail) = z.split_at_mut(draws * d);
            for (t, h) in tail.iter_mut().zip(head.iter()) {
                *t = -*h;
            }
        }
        let mut x = vec![0.0f32; p * d];
        for (row, zr) in x.chunks_exact_mut(d).zip(z.chunks_exact(d)) {
            for j in 0..d {
                let scale = if self.diag.is_empty() { 1.0 } else { self.diag[j].sqrt() };
                row[j] = (self.mean[j] + self.sigma * scale * zr[j]) as f32;
            }
        }
        self.z = z;
        x
    }

    /// Move the distribution given the fitness of the last `ask`'s population.
    pub fn tell(&mut self, cfg: &EsConfig, fitness: &[f64]) {
        assert_eq!(fitness.len() * self.dim(), self.z.len(), "tell after ask, one fitness per member");
        match self.strategy {
            Strategy::OpenEs => self.tell_openes(cfg, fitness),
            Strategy::SepCmaEs => self.tell_sep_cma(fitness),
        }
        self.z.clear();
    }

    // Index loops: several vectors of one length updated together read clearest so.
    #[allow(clippy::needless_range_loop)]
    fn tell_openes(&mut self, cfg: &EsConfig, fitness: &[f64]) {
        let (p, d) = (fitness.len(), self.dim());
        let w = centred_ranks(fitness);
        // Gradient of the expected fitness: sum_i w_i z_i / (P sigma); we ascend it, so Adam
        // descends its negative plus the weight decay's gradient.
        let mut g = vec![0.0; d];
        for (zr, &wi) in self.z.chunks_exact(d).zip(&w) {
            for (gj, &zj) in g.iter_mut().zip(zr) {
                *gj += wi * zj;
            }
        }
        let (b1, b2, eps) = (0.9, 0.999, 1e-8);
        self.adam_t += 1;
        let t = self.adam_t as f64;
        for j in 0..d {
            let grad = -g[j] / (p as f64 * self.sigma) + cfg.weight_decay * self.mean[j];
            self.adam_m[j] = b1 * self.adam_m[j] + (1.0 - b1) * grad;
            self.adam_v[j] = b2 * self.adam_v[j] + (1.0 - b2) * grad * grad;
            let mh = self.adam_m[j] / (1.0 - b1.powf(t));
            let vh = self.adam_v[j] / (1.0 - b2.powf(t));
            self.mean[j] -= cfg.learning_rate * mh / (vh.sqrt() + eps);
        }
        self.sigma = (self.sigma * cfg.sigma_decay).max(cfg.sigma_limit.min(self.sigma));
    }

    /// Sep-CMA-ES, one generation (Hansen's tutorial's update with C diagonal, and Ros and
    /// Hansen's learning rates scaled by (n + 2) / 3).
    #[allow(clippy::needless_range_loop)]
    fn tell_sep_cma(&mut self, fitness: &[f64]) {
        let (lambda, n) = (fitness.len(), self.dim());
        let nf = n as f64;
        let mu = lambda / 2;
        let raw: Vec<f64> = (0..mu).map(|i| ((mu as f64 + 0.5).ln() - ((i + 1) as f64).ln()).max(0.0)).collect();
        let total: f64 = raw.iter().sum();
        let w: Vec<f64> = raw.iter().map(|x| x / total).collect();
        let mueff = 1.0 / w.iter().map(|x| x * x).sum::<f64>();
        let c_sigma = (mueff + 2.0) / (nf + mueff + 5.0);
        let d_sigma = 1.0 + 2.0 * (((mueff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma;
        let c_c = (4.0 + mueff / nf) / (nf + 4.0 + 2.0 * mueff / nf);
        let c1 = 2.0 / ((nf + 1.3).powi(2) + mueff);
        let cmu = (1.0 - c1).min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((nf + 2.0).powi(2) + mueff));
        let sep = (nf + 2.0) / 3.0;
        let c1 = (c1 * sep).min(0.5);
        let cmu = (cmu * sep).min(1.0 - c1);
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));

        let mut order: Vec<usize> = (0..lambda).collect();
        order.sort_by(|&a, &b| fitness[b].total_cmp(&fitness[a]).then(a.cmp(&b)));
        let mut z_w = vec![0.0; n];
        for (k, &i) in order[..mu].iter().enumerate() {
            for (zw, &zj) in z_w.iter_mut().zip(&self.z[i * n..(i + 1) * n]) {
                *zw += w[k] * zj;
            }
        }
        let sd: Vec<f64> = self.diag.iter().map(|c| c.sqrt()).collect();
        // y = sqrt(C) z; the mean moves by sigma * y_w.
        for j in 0..n {
            self.mean[j] += self.sigma * sd[j] * z_w[j];
        }
        let cs = (c_sigma * (2.0 - c_sigma) * mueff).sqrt();
        for j in 0..n {
            self.p_sigma[j] = (1.0 - c_sigma) * self.p_sigma[j] + cs * z_w[j];
        }
        self.told += 1;
        let ps_norm = self.p_sigma.iter().map(|x| x * x).sum::<f64>().sqrt();
        let h_sigma =
            ps_norm / (1.0 - (1.0 - c_sigma).powf(2.0 * self.told as f64)).sqrt() / chi_n < 1.4 + 2.0 / (nf + 1.0);
        let cc = (c_c * (2.0 - c_c) * mueff).sqrt();
        for j in 0..n {
            self.p_c[j] = (1.0 - c_c) * self.p_c[j] + if h_sigma { cc * sd[j] * z_w[j] } else { 0.0 };
        }
        let dh = if h_sigma { 0.0 } else { c_c * (2.0 - c_c) };
        for j in 0..n {
            let mut rank_mu = 0.0;
            for (k, &i) in order[..mu].iter().enumerate() {
                let y = sd[j] * self.z[i * n + j];
                rank_mu += w[k] * y * y;
            }
            let c = self.diag[j];
            self.diag[j] =
                ((1.0 - c1 - cmu) * c + c1 * (self.p_c[j] * self.p_c[j] + dh * c) + cmu * rank_mu).max(1e-20);
        }
        self.sigma *= ((c_sigma / d_sigma) * (ps_norm / chi_n - 1.0)).min(1.0).exp();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Both strategies minimise a shifted sphere in 20 dimensions (fitness = -|x - 3|^2).
    #[test]
    fn both_strategies_find_the_optimum_of_a_sphere() {
        for strategy in [Strategy::OpenEs, Strategy::SepCmaEs] {
            let cfg = EsConfig {
                strategy,
                population: 32,
                sigma_init: 0.5,
                learning_rate: 0.1,
                weight_decay: 0.0,
                ..EsConfig::default()
            };
            let mut s = Search::new(&cfg, vec![0.0; 20]);
            let mut rng = StdRng::seed_from_u64(7);
            for _ in 0..300 {
                let x = s.ask(&cfg, &mut rng);
                let f: Vec<f64> =
                    x.chunks_exact(20).map(|r| -r.iter().map(|&v| (v as f64 - 3.0).powi(2)).sum::<f64>()).collect();
                s.tell(&cfg, &f);
            }
            let err = s.mean.iter().map(|m| (m - 3.0).abs()).fold(0.0, f64::max);
            assert!(err < 0.15, "{strategy:?}: mean off by {err}");
        }
    }

    #[test]
    fn centred_ranks_span_minus_half_to_half() {
        assert_eq!(centred_ranks(&[3.0, -1.0, 10.0]), vec![0.0, -0.5, 0.5]);
        assert_eq!(centred_ranks(&[2.0, 2.0, 2.0]), vec![0.0, 0.0, 0.0]);
        assert_eq!(centred_ranks(&[1.0, 5.0, 5.0, 0.0, 5.0]), vec![-0.25, 0.25, 0.25, -0.5, 0.25]);
    }

    #[test]
    fn antithetic_pairs_mirror_each_other() {
        let cfg = EsConfig { population: 6, ..EsConfig::default() };
        let mut s = Search::new(&cfg, vec![1.0; 3]);
        let x = s.ask(&cfg, &mut StdRng::seed_from_u64(1));
        for i in 0..3 {
            for j in 0..3 {
                assert!(((x[i * 3 + j] - 1.0) + (x[(i + 3) * 3 + j] - 1.0)).abs() < 1e-6);
            }
        }
    }
}
