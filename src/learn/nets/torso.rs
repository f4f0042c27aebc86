//! The off-policy learners' network: an optional CNN torso, then a ReLU MLP (CleanRL's SAC
//! and TD3 networks, `sac_atari.py`'s on pixels). An actor maps observations to its outputs;
//! a `Q(s, a)` critic takes the observations' features concatenated with the action.

use super::{CNN_FEATURES, Cnn, CnnArch, Mlp, TorsoMlp};
use burn::module::Module;
use burn::prelude::*;

#[derive(Module, Debug)]
pub struct TorsoNet {
    pub cnn: Option<Cnn>,
    pub mlp: Mlp,
}

impl TorsoNet {
    /// `d_in` state floats through `hidden` to `d_out`, or with `pixels` the CNN's features
    /// straight to `d_out`.
    pub fn new(d_in: usize, hidden: &[usize], d_out: usize, pixels: Option<CnnArch>, device: &Device) -> Self {
        match pixels {
            Some(arch) => Self { cnn: Some(Cnn::new(arch, device)), mlp: Mlp::relu(CNN_FEATURES, &[], d_out, device) },
            None => Self { cnn: None, mlp: Mlp::relu(d_in, hidden, d_out, device) },
        }
    }

    /// A `Q(s, a)` critic: `obs_dim + action_dim` state floats through `hidden` to one value,
    /// or with `pixels` the CNN's features joined with the action through `hidden` (a head
    /// linear in the action would hand the actor a gradient that ignores the action).
    pub fn q(obs_dim: usize, action_dim: usize, hidden: &[usize], pixels: Option<CnnArch>, device: &Device) -> Self {
        match pixels {
            Some(arch) => {
                Self { cnn: Some(Cnn::new(arch, device)), mlp: Mlp::relu(CNN_FEATURES + action_dim, hidden, 1, device) }
            }
            None => Self { cnn: None, mlp: Mlp::relu(obs_dim + action_dim, hidden, 1, device) },
        }
    }

    /// A head on a shared torso's features, as a pixel network's own head.
    pub fn head(d_out: usize, device: &Device) -> Self {
        Self { cnn: None, mlp: Mlp::relu(CNN_FEATURES, &[], d_out, device) }
    }

    /// `[b, obs]` (and `[b, action]`, concatenated after the torso) -> `[b, d_out]`.
    pub fn forward(&self, obs: Tensor<2>, action: Option<Tensor<2>>) -> Tensor<2> {
        let x = match &self.cnn {
            Some(c) => c.forward(obs),
            None => obs,
        };
        let x = match action {
            Some(a) => Tensor::cat(vec![x, a], 1),
            None => x,
        };
        self.mlp.forward(x)
    }
}

impl TorsoMlp for TorsoNet {
    fn torso(&self) -> Option<&Cnn> {
        self.cnn.as_ref()
    }
    fn mlp(&self) -> &Mlp {
        &self.mlp
    }
    fn forward_obs(&self, obs: Tensor<2>) -> Tensor<2> {
        self.forward(obs, None)
    }
}
