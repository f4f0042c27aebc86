//! Policy networks: an MLP actor-critic for state vectors and the Nature-CNN encoder for
//! `[4, 64, 64]` pixel stacks, both with CleanRL's orthogonal initialisation (gain sqrt 2
//! for hidden layers, 0.01 for the policy head, 1 for the value head; biases 0).

use burn::module::Param;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Initializer, Linear};
use burn::prelude::*;
use burn::tensor::activation::{relu, tanh};

const SQRT2: f64 = std::f64::consts::SQRT_2;

/// A linear layer with orthogonal weights of `gain` and zero bias (CleanRL's `layer_init`).
pub fn layer_init(d_in: usize, d_out: usize, gain: f64, device: &Device) -> Linear {
    Linear {
        weight: Initializer::Orthogonal { gain }.init([d_in, d_out], device),
        bias: Some(Initializer::Zeros.init([d_out], device)),
    }
}

/// Tanh MLP: `d_in -> hidden... -> d_out`, the last layer linear with gain `out_gain`.
#[derive(Module, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
}

impl Mlp {
    pub fn new(d_in: usize, hidden: &[usize], d_out: usize, out_gain: f64, device: &Device) -> Self {
        let mut dims = vec![d_in];
        dims.extend_from_slice(hidden);
        let mut layers: Vec<Linear> = dims.windows(2).map(|w| layer_init(w[0], w[1], SQRT2, device)).collect();
        layers.push(layer_init(*dims.last().unwrap_or(&d_in), d_out, out_gain, device));
        Self { layers }
    }

    /// `[batch, d_in] -> [batch, d_out]`.
    pub fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            x = l.forward(x);
            if i < last {
                x = tanh(x);
            }
        }
        x
    }
}

/// Nature-CNN (Mnih et al. 2015) sized for 64x64: `[b, 4, 64, 64]` u8-valued floats in,
/// `[b, 512]` features out; pixels are scaled by 1/255 here, on the device.
#[derive(Module, Debug)]
pub struct NatureCnn {
    conv1: Conv2d,
    conv2: Conv2d,
    conv3: Conv2d,
    fc: Linear,
}

/// Features out of the Nature-CNN.
pub const CNN_FEATURES: usize = 512;

impl NatureCnn {
    pub fn new(device: &Device) -> Self {
        // Orthogonal weights of gain sqrt 2, zero biases (burn's initializer would also
        // apply to the 1-D bias, which orthogonal init cannot take).
        let conv = |c_in: usize, c_out: usize, k: usize, s: usize| {
            let mut c = Conv2dConfig::new([c_in, c_out], [k, k]).with_stride([s, s]).init(device);
            c.weight = Initializer::Orthogonal { gain: SQRT2 }.init([c_out, c_in, k, k], device);
            c.bias = Some(Initializer::Zeros.init([c_out], device));
            c
        };
        Self {
            conv1: conv(4, 32, 8, 4),
            conv2: conv(32, 64, 4, 2),
            conv3: conv(64, 64, 3, 1),
            fc: layer_init(64 * 4 * 4, CNN_FEATURES, SQRT2, device),
        }
    }

    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        let x = x.mul_scalar(1.0 / 255.0); // [b, 4, 64, 64]
        let x = relu(self.conv1.forward(x)); // [b, 32, 15, 15]
        let x = relu(self.conv2.forward(x)); // [b, 64, 6, 6]
        let x = relu(self.conv3.forward(x)); // [b, 64, 4, 4]
        let x: Tensor<2> = x.flatten(1, 3); // [b, 1024]
        relu(self.fc.forward(x)) // [b, 512]
    }
}

/// Separate actor and critic MLPs (CleanRL's `Agent`); a state-independent log std for
/// continuous actions.
#[derive(Module, Debug)]
pub struct ActorCritic {
    pub actor: Mlp,
    pub critic: Mlp,
    /// `[action_dim]`, continuous actions only.
    pub log_std: Option<Param<Tensor<1>>>,
}

impl ActorCritic {
    /// `outputs`: logits (discrete) or means (continuous).
    pub fn new(obs_dim: usize, hidden: &[usize], outputs: usize, continuous: bool, device: &Device) -> Self {
        Self {
            actor: Mlp::new(obs_dim, hidden, outputs, 0.01, device),
            critic: Mlp::new(obs_dim, hidden, 1, 1.0, device),
            log_std: continuous.then(|| Initializer::Zeros.init([outputs], device)),
        }
    }

    /// Logits or means `[b, outputs]`.
    pub fn policy(&self, obs: Tensor<2>) -> Tensor<2> {
        self.actor.forward(obs)
    }

    /// Values `[b]`.
    pub fn value(&self, obs: Tensor<2>) -> Tensor<1> {
        self.critic.forward(obs).flatten(0, 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_follow_the_comments() {
        let device = Device::flex();
        let cnn = NatureCnn::new(&device);
        let out = cnn.forward(Tensor::zeros([2, 4, 64, 64], &device));
        assert_eq!(out.dims(), [2, CNN_FEATURES]);
        let ac = ActorCritic::new(4, &[64, 64], 2, false, &device);
        assert_eq!(ac.policy(Tensor::zeros([3, 4], &device)).dims(), [3, 2]);
        assert_eq!(ac.value(Tensor::zeros([3, 4], &device)).dims(), [3]);
    }

    #[test]
    fn orthogonal_init_has_orthonormal_columns_times_gain() {
        let device = Device::flex();
        let l = layer_init(64, 32, 2.0, &device);
        let w = l.weight.val(); // [64, 32]
        let g = w.clone().transpose().matmul(w).into_data().try_to_vec::<f32>().unwrap(); // [32, 32]
        for i in 0..32 {
            for j in 0..32 {
                let want = if i == j { 4.0 } else { 0.0 };
                assert!((g[i * 32 + j] - want).abs() < 1e-3, "({i}, {j}) = {}", g[i * 32 + j]);
            }
        }
    }
}
