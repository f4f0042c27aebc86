//! The fused SAC and TD3 updates' critics on flat buffers: one or two `Q(s, a)` MLPs of one
//! layout, one after the other in one buffer, each on its own core; their inputs `obs ++
//! action`, and the MSE to the TD targets with its gradient.

use crate::learn::nets::fused::{MlpLayout, MlpScratch};

/// `out [rows, a_w + b_w]` = the rows of `a` `[rows, a_w]` then of `b` `[rows, b_w]`.
pub fn concat_rows(a: &[f32], a_w: usize, b: &[f32], b_w: usize, rows: usize, out: &mut Vec<f32>) {
    out.clear();
    for r in 0..rows {
        out.extend_from_slice(&a[r * a_w..(r + 1) * a_w]);
        out.extend_from_slice(&b[r * b_w..(r + 1) * b_w]);
    }
}

/// Each critic's forward of `x` `[rows, d_in]` (`params`: the critics one after another,
/// `s`: one scratch per critic).
pub fn forward_each(l: &MlpLayout, params: &[f32], x: &[f32], rows: usize, s: &mut [MlpScratch]) {
    let (p1, p2) = params.split_at(l.len());
    match s {
        [s1] => l.forward(p1, x, rows, s1),
        [s1, s2] => {
            rayon::join(|| l.forward(p1, x, rows, s1), || l.forward(p2, x, rows, s2));
        }
        _ => unreachable!("one or two critics"),
    }
}

/// One critic's mean value and TD loss on a batch.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CriticStats {
    pub values: f32,
    pub loss: f32,
}

/// The MSE of each critic's outputs (its last [`forward_each`] of `x`) to the targets `y`,
/// and its gradient in the critic's floats into `g` (the layout of `params`); per critic
/// its mean value and loss (the second left default with one critic).
#[allow(clippy::too_many_arguments)]
pub fn td_gradients(
    l: &MlpLayout,
    params: &[f32],
    x: &[f32],
    rows: usize,
    y: &[f32],
    s: &mut [MlpScratch],
    d_q: &mut [Vec<f32>; 2],
    g: &mut [f32],
) -> [CriticStats; 2] {
    let inv_b = 1.0 / rows as f32;
    let mut stats = [CriticStats::default(); 2];
    for (i, (d_q, s)) in d_q.iter_mut().zip(s.iter()).enumerate() {
        let q = s.output();
        d_q.clear();
        d_q.extend(q.iter().zip(y).map(|(q, y)| 2.0 * (q - y) * inv_b));
        stats[i] = CriticStats {
            values: q.iter().sum::<f32>() * inv_b,
            loss: q.iter().zip(y).map(|(q, y)| (q - y) * (q - y)).sum::<f32>() * inv_b,
        };
    }
    let half = l.len();
    let (p1, p2) = params.split_at(half);
    let (g1, g2) = g.split_at_mut(half);
    match s {
        [s1] => l.backward(p1, x, rows, &d_q[0], s1, g1),
        [s1, s2] => {
            rayon::join(|| l.backward(p1, x, rows, &d_q[0], s1, g1), || l.backward(p2, x, rows, &d_q[1], s2, g2));
        }
        _ => unreachable!("one or two critics"),
    }
    stats
}

/// `target = tau * online + (1 - tau) * target`, element by element.
pub fn polyak_flat(target: &mut [f32], online: &[f32], tau: f32) {
    for (t, q) in target.iter_mut().zip(online) {
        *t = q * tau + *t * (1.0 - tau);
    }
}

/// What the fused updates' gradient tests share: a batch of deterministic values, and the
/// comparison of gradients.
#[cfg(test)]
pub(crate) mod testing {
    use crate::learn::offpolicy::replay::HostSample;

    /// `n` values in `[-s, s)` in a pattern set by `m`.
    pub fn wave(n: usize, m: usize, s: f32) -> Vec<f32> {
        (0..n).map(|i| ((i * m) % 17) as f32 / 8.0 * s - s).collect()
    }

    /// `b` transitions of `od` observation floats and `d` actions inside `[-2, 2] x [0, 1]`,
    /// a quarter of them terminated.
    pub fn sample(b: usize, od: usize, d: usize) -> HostSample {
        HostSample {
            obs: wave(b * od, 7, 1.0),
            next_obs: wave(b * od, 11, 1.0),
            actions: (0..b * d)
                .map(|i| if i % 2 == 0 { ((i % 9) as f32 - 4.0) / 2.5 } else { (i % 5) as f32 / 5.0 })
                .collect(),
            rewards: wave(b, 5, 3.0),
            terminated: (0..b).map(|i| (i % 4 == 0) as u32 as f32).collect(),
            discounts: vec![0.99; b],
        }
    }

    /// `got` within 1e-4 of `want`'s largest magnitude, element by element (not all zero).
    pub fn assert_close(got: &[f32], want: &[f32], what: &str) {
        assert_eq!(got.len(), want.len(), "{what}");
        let scale = want.iter().fold(0.0f32, |m, g| m.max(g.abs()));
        assert!(scale > 1e-4, "{what}: all zero");
        for (i, (a, w)) in got.iter().zip(want).enumerate() {
            assert!((a - w).abs() <= 1e-4 * scale, "{what} {i}: {a} vs {w}");
        }
    }
}
