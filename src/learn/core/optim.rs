//! Optimiser helpers shared by the learners.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::prelude::*;

/// Sum of squares of every gradient of `model`, then each scaled by
/// `min(1, max / (norm + 1e-6))` (PyTorch's `clip_grad_norm_`: one factor for all tensors,
/// not burn's per-tensor clipping). All on the gradients' device, without a readback (a host
/// scalar per parameter tensor was a GPU sync each). Returns the norm before clipping, `[1]`;
/// `None` when the model has no gradients.
pub fn clip_global_norm<M: Module>(model: &M, grads: &mut GradientsParams, max: f32) -> Option<Tensor<1>> {
    struct SumSq<'a> {
        grads: &'a GradientsParams,
        total: Option<Tensor<1>>,
    }
    impl ModuleVisitor for SumSq<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.get::<D>(param.id) {
                let sq = g.powf_scalar(2.0).sum();
                self.total = Some(match self.total.take() {
                    Some(t) => t + sq,
                    None => sq,
                });
            }
        }
    }
    struct Scale<'a> {
        grads: &'a mut GradientsParams,
        k: Tensor<1>,
    }
    impl ModuleVisitor for Scale<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.remove::<D>(param.id) {
                let k: Tensor<D> = self.k.clone().reshape([1; D]);
                self.grads.register::<D>(param.id, g * k);
            }
        }
    }
    let mut s = SumSq { grads, total: None };
    model.visit(&mut s);
    let norm = s.total?.sqrt();
    let k = (Tensor::<1>::full([1], max, &norm.device()) / norm.clone().add_scalar(1e-6)).clamp_max(1.0);
    model.visit(&mut Scale { grads, k });
    Some(norm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::nets::{Mlp, seeded};

    /// Every gradient of the model, flattened, in visiting order.
    fn all_grads(model: &Mlp, grads: &GradientsParams) -> Vec<f32> {
        struct Collect<'a>(&'a GradientsParams, Vec<f32>);
        impl ModuleVisitor for Collect<'_> {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                if let Some(g) = self.0.get::<D>(param.id) {
                    self.1.extend(g.into_data().try_to_vec::<f32>().unwrap());
                }
            }
        }
        let mut c = Collect(grads, Vec::new());
        model.visit(&mut c);
        c.1
    }

    /// Above `max` every gradient is scaled by the same factor, to a global norm of `max`;
    /// below it nothing changes.
    #[test]
    fn gradients_are_clipped_by_their_global_norm() {
        let device = Device::flex().autodiff();
        let model = seeded(2, &device, |d| Mlp::new(3, &[8, 8], 2, 1.0, d));
        let fresh = || {
            let x = Tensor::<2>::from_data(
                TensorData::new((0..12).map(|i| i as f32 * 0.3 - 1.0).collect::<Vec<_>>(), [4, 3]),
                &device,
            );
            let y = model.forward(x);
            GradientsParams::from_grads((y.clone().powf_scalar(2.0).sum() + y.mul_scalar(3.0).sum()).backward(), &model)
        };
        let before = all_grads(&model, &fresh());
        let norm = before.iter().map(|g| g * g).sum::<f32>().sqrt();
        assert!(norm > 0.1, "{norm}");
        // Per-tensor clipping would scale each tensor by its own factor: the ratios differ.
        let mut g = fresh();
        let got = clip_global_norm(&model, &mut g, norm / 4.0).unwrap().into_scalar::<f32>();
        assert!((got - norm).abs() <= 1e-5 * norm, "returned norm {got} vs {norm}");
        let after = all_grads(&model, &g);
        let k = (norm / 4.0) / (norm + 1e-6);
        for (a, b) in after.iter().zip(&before) {
            assert!((a - b * k).abs() <= 1e-6 * (1.0 + b.abs()), "{a} vs {b} * {k}");
        }
        let n_after = after.iter().map(|g| g * g).sum::<f32>().sqrt();
        assert!((n_after - norm / 4.0).abs() <= 1e-4 * norm, "{n_after}");
        let mut g = fresh();
        clip_global_norm(&model, &mut g, norm * 2.0);
        assert_eq!(all_grads(&model, &g), before, "under the limit nothing changes");
    }
}
