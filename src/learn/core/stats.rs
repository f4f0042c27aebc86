//! Running statistics shared by the learners.

use serde::{Deserialize, Serialize};

/// Running mean and variance over batches (Chan et al.'s parallel update, as SB3's and
/// gymnasium's `RunningMeanStd`, which start from count 1e-4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    pub mean: f64,
    pub var: f64,
    pub count: f64,
}

impl Default for RunningMeanStd {
    fn default() -> Self {
        Self { mean: 0.0, var: 1.0, count: 1e-4 }
    }
}

impl RunningMeanStd {
    pub fn update(&mut self, xs: &[f64]) {
        if xs.is_empty() {
            return;
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        let delta = mean - self.mean;
        let total = self.count + n;
        let m2 = self.var * self.count + var * n + delta * delta * self.count * n / total;
        self.mean += delta * n / total;
        self.var = m2 / total;
        self.count = total;
    }
}

/// Mean of a slice; NaN when it is empty (a metric with nothing to average).
pub fn mean_or_nan(v: &[f64]) -> f64 {
    if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 }
}

/// CleanRL's `charts/` metrics of the episodes an iteration finished: mean return, mean
/// length, how many, and the mean of the env's own metric (moon hits, landings; 0 where it
/// has none). NaN means where none finished.
pub fn episode_charts(returns: &[f64], lengths: &[f64], metrics: &[f64]) -> [(&'static str, f64); 4] {
    [
        ("charts/episodic_return", mean_or_nan(returns)),
        ("charts/episodic_length", mean_or_nan(lengths)),
        ("charts/episodes", returns.len() as f64),
        ("charts/episodic_metric", mean_or_nan(metrics)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Batched updates give the moments of everything seen, as one pass would.
    #[test]
    fn running_moments_equal_the_moments_of_all_the_data() {
        let data: Vec<f64> = (0..1000).map(|i| ((i * 37 % 101) as f64 * 0.3).sin() * 5.0 + 2.0).collect();
        let mut rms = RunningMeanStd { mean: 0.0, var: 1.0, count: 0.0 };
        for chunk in data.chunks(7) {
            rms.update(chunk);
        }
        let n = data.len() as f64;
        let mean = data.iter().sum::<f64>() / n;
        let var = data.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        assert!((rms.mean - mean).abs() < 1e-9, "{} vs {mean}", rms.mean);
        assert!((rms.var - var).abs() < 1e-9, "{} vs {var}", rms.var);
        assert_eq!(rms.count, n);
    }
}
