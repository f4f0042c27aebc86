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
    /// Width of the first layer's input.
    pub fn input_width(&self) -> usize {
        self.layers.first().map_or(0, |l| l.weight.val().dims()[0])
    }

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

/// CleanRL's agents. State observations: separate actor and critic MLPs (`ppo.py`).
/// Pixel observations: a shared Nature-CNN torso with linear actor and critic heads
/// (`ppo_atari.py`). A state-independent log std for continuous actions.
#[derive(Module, Debug)]
pub struct ActorCritic {
    /// Pixel torso: `[b, 4 * 64 * 64]` -> `[b, 512]`; `None` for state observations.
    pub cnn: Option<NatureCnn>,
    pub actor: Mlp,
    pub critic: Mlp,
    /// `[action_dim]`, continuous actions only.
    pub log_std: Option<Param<Tensor<1>>>,
}

/// Floats in one flattened `[4, 64, 64]` pixel observation.
pub const PIXEL_OBS: usize = 4 * 64 * 64;

impl ActorCritic {
    /// `outputs`: logits (discrete) or means (continuous). `pixels`: take `[4, 64, 64]`
    /// stacks (flattened), else `obs_dim` state floats.
    pub fn new(
        obs_dim: usize,
        hidden: &[usize],
        outputs: usize,
        continuous: bool,
        pixels: bool,
        device: &Device,
    ) -> Self {
        let (cnn, d_in, hidden) =
            if pixels { (Some(NatureCnn::new(device)), CNN_FEATURES, &[][..]) } else { (None, obs_dim, hidden) };
        Self {
            cnn,
            actor: Mlp::new(d_in, hidden, outputs, 0.01, device),
            critic: Mlp::new(d_in, hidden, 1, 1.0, device),
            log_std: continuous.then(|| Initializer::Zeros.init([outputs], device)),
        }
    }

    /// Floats per observation of a state-observation agent.
    pub fn actor_input(&self) -> usize {
        self.actor.input_width()
    }

    /// Input features: the observation itself, or the CNN's `[b, 512]`.
    fn features(&self, obs: Tensor<2>) -> Tensor<2> {
        match &self.cnn {
            Some(cnn) => {
                let [b, _] = obs.dims();
                cnn.forward(obs.reshape([b, 4, 64, 64]))
            }
            None => obs,
        }
    }

    /// Logits or means `[b, outputs]`.
    pub fn policy(&self, obs: Tensor<2>) -> Tensor<2> {
        self.actor.forward(self.features(obs))
    }

    /// Values `[b]`.
    pub fn value(&self, obs: Tensor<2>) -> Tensor<1> {
        self.critic.forward(self.features(obs)).flatten(0, 1)
    }

    /// Both, with the torso run once: (`[b, outputs]`, `[b]`).
    pub fn policy_value(&self, obs: Tensor<2>) -> (Tensor<2>, Tensor<1>) {
        let f = self.features(obs);
        (self.actor.forward(f.clone()), self.critic.forward(f).flatten(0, 1))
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
        let ac = ActorCritic::new(4, &[64, 64], 2, false, false, &device);
        assert_eq!(ac.policy(Tensor::zeros([3, 4], &device)).dims(), [3, 2]);
        assert_eq!(ac.value(Tensor::zeros([3, 4], &device)).dims(), [3]);
        let px = ActorCritic::new(0, &[], 3, true, true, &device);
        let (p, v) = px.policy_value(Tensor::zeros([2, PIXEL_OBS], &device));
        assert_eq!((p.dims(), v.dims()), ([2, 3], [2]));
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
