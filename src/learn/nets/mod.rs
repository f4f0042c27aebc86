//! Policy networks: an MLP actor-critic for state vectors and the Nature-CNN encoder for
//! `[4, 64, 64]` pixel stacks, both with CleanRL's orthogonal initialisation (gain sqrt 2
//! for hidden layers, 0.01 for the policy head, 1 for the value head; biases 0).

use crate::error::{Error, Result};
use crate::render::{FRAME_PIXELS, STACK};
use burn::module::Param;
use burn::nn::{Initializer, Linear};
use burn::prelude::*;
use burn::tensor::activation::{relu, sigmoid, softmax};

const SQRT2: f64 = std::f64::consts::SQRT_2;

/// A tensor's floats on the host: a failed readback is an error naming `what`.
pub fn floats<const D: usize>(t: Tensor<D>, what: &str) -> Result<Vec<f32>> {
    let bad = |e: String| Error::Learner(format!("reading {what} back from the learner's device: {e}"));
    t.try_into_data().map_err(|e| bad(format!("{e:?}")))?.try_into_vec::<f32>().map_err(|e| bad(format!("{e:?}")))
}

/// A linear layer's bias on the host (zeros where it has none).
pub fn bias_floats(l: &Linear, n: usize, what: &str) -> Result<Vec<f32>> {
    l.bias.as_ref().map_or(Ok(vec![0.0; n]), |b| floats(b.val(), what))
}

/// A linear layer with orthogonal weights of `gain` and zero bias (CleanRL's `layer_init`).
pub fn layer_init(d_in: usize, d_out: usize, gain: f64, device: &Device) -> Linear {
    Linear {
        weight: Initializer::Orthogonal { gain }.init([d_in, d_out], device),
        bias: Some(Initializer::Zeros.init([d_out], device)),
    }
}

/// The hidden layers' nonlinearity of an [`Mlp`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Activation {
    /// CleanRL's `ppo.py` (actor-critics, orthogonal init).
    #[default]
    Tanh,
    /// CleanRL's `sac_continuous_action.py` and `dqn.py` (PyTorch's default init).
    Relu,
}

/// MLP: `d_in -> hidden... -> d_out`, the hidden layers tanh ([`Mlp::new`]) or ReLU
/// ([`Mlp::relu`]), the last linear.
#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    #[module(skip)]
    pub activation: Activation,
}

impl Mlp {
    /// Width of the first layer's input.
    pub fn input_width(&self) -> usize {
        self.layers.first().map_or(0, |l| l.weight.val().dims()[0])
    }

    /// The device its weights are on.
    pub fn device(&self) -> Device {
        self.layers[0].weight.val().device()
    }

    pub fn new(d_in: usize, hidden: &[usize], d_out: usize, out_gain: f64, device: &Device) -> Self {
        let mut dims = vec![d_in];
        dims.extend_from_slice(hidden);
        let mut layers: Vec<Linear> = dims.windows(2).map(|w| layer_init(w[0], w[1], SQRT2, device)).collect();
        layers.push(layer_init(*dims.last().unwrap_or(&d_in), d_out, out_gain, device));
        Self { layers, activation: Activation::Tanh }
    }

    /// A ReLU MLP with PyTorch's default `nn.Linear` init (weights and biases uniform in
    /// `+-1/sqrt(d_in)`, burn's `LinearConfig` default), as CleanRL's SAC and DQN networks.
    pub fn relu(d_in: usize, hidden: &[usize], d_out: usize, device: &Device) -> Self {
        let mut dims = vec![d_in];
        dims.extend_from_slice(hidden);
        dims.push(d_out);
        let layers = dims.windows(2).map(|w| burn::nn::LinearConfig::new(w[0], w[1]).init(device)).collect();
        Self { layers, activation: Activation::Relu }
    }

    /// `[batch, d_in] -> [batch, d_out]`.
    pub fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            x = l.forward(x);
            if i < last {
                x = match self.activation {
                    // tanh(x) = 2 sigmoid(2x) - 1: flex's sigmoid (through exp) is faster than
                    // its tanh (through libm's expm1f), forward and backward.
                    Activation::Tanh => sigmoid(x.mul_scalar(2.0)).mul_scalar(2.0).sub_scalar(1.0),
                    Activation::Relu => relu(x),
                };
            }
        }
        x
    }
}

mod conv_op;
pub mod fused;
mod host;
mod torso;
pub use host::HostCnn;
pub use torso::TorsoNet;

/// Whether tensors on `device` live in host memory (burn's CPU backend, flex), where host
/// copies of the networks run inference faster than burn's per-op path.
pub fn on_host(device: &Device) -> bool {
    matches!(device.as_dispatch().clone().inner(), burn::backend::DispatchDevice::Flex(_))
}

/// Which convolutional torso a pixel policy uses (`ppo.cnn`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CnnArch {
    /// Nature-CNN (Mnih et al. 2015) on 64x64: 8x8 stride 4 -> 32, 4x4 stride 2 -> 64,
    /// 3x3 stride 1 -> 64 (`[64, 4, 4]`, 1024 features), fc 512.
    #[default]
    Nature,
    /// A finer first stride for 64x64 scenes of a few pixels wide objects (the pixel
    /// lander's rocket is a 6 x 4 px triangle): 4x4 stride 2 -> 16, 3x3 stride 2 -> 32,
    /// 3x3 stride 2 -> 64, 3x3 stride 1 -> 64 (`[64, 5, 5]`, 1600 features), fc 512. About
    /// the Nature-CNN's multiply-adds (4.7 M against 4.1 M per frame stack).
    Fine,
    /// Keypoints (Finn et al. 2016, "Deep Spatial Autoencoders"): 4x4 stride 2 -> 16,
    /// 3x3 stride 2 -> 32, 3x3 stride 1 -> 32 (`[32, 13, 13]`), then a spatial softmax per
    /// map whose expected (x, y) are the features (64), fc 512. Positions, and differences
    /// between them, are then linear in the features.
    Spatial,
}

/// One convolution: `c_in` maps of `hw x hw` in, `k x k` kernel, stride `s`, `c_out` out.
#[derive(Clone, Copy, Debug)]
struct ConvSpec {
    c_in: usize,
    hw: usize,
    k: usize,
    s: usize,
    c_out: usize,
}

impl ConvSpec {
    fn out_hw(&self) -> usize {
        (self.hw - self.k) / self.s + 1
    }
}

const fn conv(c_in: usize, hw: usize, k: usize, s: usize, c_out: usize) -> ConvSpec {
    ConvSpec { c_in, hw, k, s, c_out }
}

const NATURE: [ConvSpec; 3] = [conv(4, 64, 8, 4, 32), conv(32, 15, 4, 2, 64), conv(64, 6, 3, 1, 64)];
const FINE: [ConvSpec; 4] =
    [conv(4, 64, 4, 2, 16), conv(16, 31, 3, 2, 32), conv(32, 15, 3, 2, 64), conv(64, 7, 3, 1, 64)];
const SPATIAL: [ConvSpec; 3] = [conv(4, 64, 4, 2, 16), conv(16, 31, 3, 2, 32), conv(32, 15, 3, 1, 32)];

impl CnnArch {
    fn convs(self) -> &'static [ConvSpec] {
        match self {
            CnnArch::Nature => &NATURE,
            CnnArch::Fine => &FINE,
            CnnArch::Spatial => &SPATIAL,
        }
    }

    /// Each layer's unfold indices (the first layer reads the NCHW stack, the others NHWC
    /// maps), built once per architecture.
    fn unfold_indices(self) -> &'static [Vec<i64>] {
        static NAT: std::sync::OnceLock<Vec<Vec<i64>>> = std::sync::OnceLock::new();
        static FIN: std::sync::OnceLock<Vec<Vec<i64>>> = std::sync::OnceLock::new();
        static SPA: std::sync::OnceLock<Vec<Vec<i64>>> = std::sync::OnceLock::new();
        let cell = match self {
            CnnArch::Nature => &NAT,
            CnnArch::Fine => &FIN,
            CnnArch::Spatial => &SPA,
        };
        cell.get_or_init(|| {
            self.convs().iter().enumerate().map(|(i, c)| patch_indices(c.c_in, c.hw, c.k, c.s, i == 0)).collect()
        })
    }

    /// Features into the fully connected layer: `c_out * o * o` of the last convolution,
    /// or two coordinates per map for the keypoint network.
    fn flat(self) -> usize {
        let last = self.convs()[self.convs().len() - 1];
        match self {
            CnnArch::Spatial => 2 * last.c_out,
            _ => last.c_out * last.out_hw() * last.out_hw(),
        }
    }
}

/// The convolutional torso: `[b, 4, 64, 64]` u8-valued floats in, `[b, 512]` features out;
/// pixels are scaled by 1/255 here, on the device.
///
/// The convolutions run as unfold + one matrix product each: the unfold is one `select` of
/// precomputed patch indices, so forward and backward are large GEMMs plus one gather
/// (scatter-add going back) per layer, instead of the backend's generic convolution (on
/// flex its backward runs as transposed and swapped convolutions). Feature maps between
/// layers are NHWC. Each weight matrix is `[c_in * k * k, c_out]`, the transpose of the
/// flattened NCHW kernel `[c_out, c_in, k, k]`, so [`CnnArch::Nature`] is exactly
/// Nature-CNN (the tests check it against burn's `conv2d`), with PyTorch's orthogonal init
/// of the flattened kernel.
#[derive(Module, Debug)]
pub struct Cnn {
    /// Per convolution `[c_in * k * k, c_out]`.
    pub(crate) convs: Vec<Linear>,
    /// `[flat, 512]`, input in PyTorch's NCHW flatten order.
    pub(crate) fc: Linear,
    #[module(skip)]
    arch: CnnArch,
    /// Scalars after the stack in each input row (`pixels+state`), passed beside the
    /// features: `[b, 4 * 64 * 64 + k] -> [b, 512 + k]`.
    #[module(skip)]
    scalars: usize,
}

/// Features out of the CNN.
pub const CNN_FEATURES: usize = 512;

/// Gather indices of a `k x k` stride-`s` unfold of one `[c, h, w]` map stored NCHW
/// (`nchw`) or NHWC: for each output position (row-major, `o x o` of them) the `c * k * k`
/// input offsets in NCHW kernel order `(ch, ky, kx)`.
fn patch_indices(c: usize, hw: usize, k: usize, s: usize, nchw: bool) -> Vec<i64> {
    let o = (hw - k) / s + 1;
    let mut idx = Vec::with_capacity(o * o * c * k * k);
    for oy in 0..o {
        for ox in 0..o {
            for ch in 0..c {
                for ky in 0..k {
                    for kx in 0..k {
                        let (y, x) = (oy * s + ky, ox * s + kx);
                        let at = if nchw { (ch * hw + y) * hw + x } else { (y * hw + x) * c + ch };
                        idx.push(at as i64);
                    }
                }
            }
        }
    }
    idx
}

/// `[b, n] -> [b * positions, c * k * k]` patches of a conv layer (`idx`: its unfold
/// indices); then `[.., c * k * k] @ [c * k * k, c_out]`.
fn conv_gemm(x: Tensor<2>, idx: &[i64], layer: &Linear, scale: f32) -> Tensor<2> {
    let [b, _] = x.dims();
    let rows = layer.weight.val().dims()[0];
    let device = x.device();
    let ind = Tensor::<1, Int>::from_data(TensorData::new(idx.to_vec(), [idx.len()]), &device);
    let patches: Tensor<2> = x.select(1, ind).reshape([b * (idx.len() / rows), rows]);
    let mut y = patches.matmul(layer.weight.val());
    if scale != 1.0 {
        y = y.mul_scalar(scale);
    }
    match &layer.bias {
        Some(bias) => y + bias.val().unsqueeze::<2>(),
        None => y,
    }
}

/// `[b, c, o * o]` maps -> `[b, 2c]`: per map the softmax over its positions, and the
/// expected x then y coordinate (in [-1, 1]) under it.
fn spatial_softmax(x: Tensor<3>, o: usize) -> Tensor<2> {
    let [b, c, _] = x.dims();
    let device = x.device();
    let p = softmax(x, 2); // [b, c, o * o]
    let step = 2.0 / (o - 1) as f32;
    let (mut xs, mut ys) = (Vec::with_capacity(o * o), Vec::with_capacity(o * o));
    for r in 0..o {
        for q in 0..o {
            xs.push(-1.0 + step * q as f32);
            ys.push(-1.0 + step * r as f32);
        }
    }
    let mut grid = xs;
    grid.extend(ys);
    let grid = Tensor::<2>::from_data(TensorData::new(grid, [2, o * o]), &device).transpose(); // [o * o, 2]
    let xy = p.reshape([b * c, o * o]).matmul(grid); // [b * c, 2]
    xy.reshape([b, 2 * c])
}

impl Cnn {
    pub fn new(arch: CnnArch, device: &Device) -> Self {
        let convs = arch.convs().iter().map(|c| layer_init(c.c_in * c.k * c.k, c.c_out, SQRT2, device)).collect();
        Self { convs, fc: layer_init(arch.flat(), CNN_FEATURES, SQRT2, device), arch, scalars: 0 }
    }

    /// The same torso taking `k` scalars after each stack and concatenating them to its
    /// features, the hybrid model of the Atari write-up (frames plus lives and heat).
    pub fn with_scalars(mut self, k: usize) -> Self {
        self.scalars = k;
        self
    }

    pub fn arch(&self) -> CnnArch {
        self.arch
    }

    /// Scalars taken after each stack (0 for pixels alone).
    pub fn scalars(&self) -> usize {
        self.scalars
    }

    /// Width of [`Cnn::forward`]'s output: 512 features and the scalars.
    pub fn out_width(&self) -> usize {
        CNN_FEATURES + self.scalars
    }

    /// `[b, 4 * 64 * 64 + k]` (flattened NCHW stacks, then the `k` scalars) -> `[b, 512 + k]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let fused = on_host(&x.device());
        if self.scalars == 0 {
            return self.forward_with(x, fused);
        }
        let scalars = x.clone().narrow(1, PIXEL_OBS, self.scalars);
        let features = self.forward_with(x.narrow(1, 0, PIXEL_OBS), fused);
        Tensor::cat(vec![features, scalars], 1)
    }

    /// `fused`: the convolutions as [`conv_op`]'s op (burn's CPU backend only), else as
    /// `select` + `matmul` (any backend; the same function).
    fn forward_with(&self, mut x: Tensor<2>, fused: bool) -> Tensor<2> {
        let [b, _] = x.dims();
        let (specs, idx) = (self.arch.convs(), self.arch.unfold_indices());
        for (i, (layer, spec)) in self.convs.iter().zip(specs).enumerate() {
            // The 1/255 is applied to the first product, `(x @ W) / 255 = (x / 255) @ W`:
            // a smaller tensor than the input.
            let scale = if i == 0 { 1.0 / 255.0 } else { 1.0 };
            let o = spec.out_hw();
            let y = match &layer.bias {
                // burn's CPU backend: the convolution and its ReLU as one op with its own
                // backward.
                Some(bias) if fused => {
                    conv_op::unfold_conv_relu(x, layer.weight.val(), bias.val(), *spec, i == 0, scale)
                }
                _ => relu(conv_gemm(x, &idx[i], layer, scale)),
            };
            x = y.reshape([b, o * o * spec.c_out]); // NHWC
        }
        let last = specs[specs.len() - 1];
        let (o, c) = (last.out_hw(), last.c_out);
        let x: Tensor<3> = x.reshape([b, o * o, c]).swap_dims(1, 2); // [b, c, h * w]: NCHW order
        let flat = match self.arch {
            CnnArch::Spatial => spatial_softmax(x, o),
            _ => x.reshape([b, c * o * o]),
        };
        relu(self.fc.forward(flat)) // [b, 512]
    }
}

/// Floats in one flattened `[4, 64, 64]` pixel observation.
pub const PIXEL_OBS: usize = STACK * FRAME_PIXELS;

/// `tanh` through one `exp` (glibc's `tanhf` goes through `expm1f`, much slower in a
/// rollout's inner loop); absolute error ~1e-7.
#[inline]
pub(crate) fn fast_tanh(x: f32) -> f32 {
    let x = x.clamp(-15.0, 15.0);
    1.0 - 2.0 / ((2.0 * x).exp() + 1.0)
}

/// Build a module with the device's RNG seeded first (see [`ActorCritic::seeded`]), for
/// every learner's networks.
pub fn seeded<M: Module>(seed: u64, device: &Device, build: impl FnOnce(&Device) -> M) -> M {
    struct Touch;
    impl burn::module::ModuleVisitor for Touch {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let _ = param.val();
        }
    }
    static INIT: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one_at_a_time = INIT.lock().unwrap_or_else(|p| p.into_inner());
    device.seed(seed);
    let model = build(device);
    model.visit(&mut Touch);
    model
}

/// A copy of an MLP's weights on the host, for rollout inference of state policies: a
/// 4-envs x 64-64 forward is a few thousand multiply-adds, far less than the per-op cost
/// of a dozen burn tensor ops (CartPole's 125k rollout steps). Same arithmetic as
/// [`Mlp::forward`] (the tests compare them).
#[derive(Clone, Debug)]
pub struct HostMlp {
    /// Per layer: weight `[d_in, d_out]` row-major, bias `[d_out]`.
    layers: Vec<(Vec<f32>, Vec<f32>, usize, usize)>,
    activation: Activation,
}

impl HostMlp {
    pub fn new(mlp: &Mlp) -> Result<Self> {
        let layers = mlp
            .layers
            .iter()
            .map(|l| {
                let [d_in, d_out] = l.weight.val().dims();
                let b = bias_floats(l, d_out, "an MLP layer's bias")?;
                Ok((floats(l.weight.val(), "an MLP layer's weights")?, b, d_in, d_out))
            })
            .collect::<Result<_>>()?;
        Ok(Self { layers, activation: mlp.activation })
    }

    /// `[n, d_in]` -> `[n, d_out]`.
    pub fn forward(&self, x: &[f32], n: usize) -> Vec<f32> {
        let mut cur = x.to_vec();
        let last = self.layers.len().saturating_sub(1);
        for (li, (w, b, d_in, d_out)) in self.layers.iter().enumerate() {
            let mut next = vec![0.0f32; n * d_out];
            dense_into(&cur, n, w, b, *d_in, *d_out, (li < last).then_some(self.activation), &mut next);
            cur = next;
        }
        cur
    }
}

/// A pixel torso (or none) and an MLP on it, on the host, for acting: DQN's Q-network,
/// SAC's actor. Same outputs as the burn network within float rounding.
pub struct HostNet {
    cnn: Option<HostCnn>,
    mlp: HostMlp,
}

impl HostNet {
    /// `None` for a network whose pixel torso should stay in burn: on a GPU learner, where
    /// the observations are on the device.
    pub fn new(cnn: Option<&Cnn>, mlp: &Mlp) -> Result<Option<Self>> {
        if cnn.is_some() && !on_host(&mlp.device()) {
            return Ok(None);
        }
        Ok(Some(Self { cnn: cnn.map(HostCnn::new).transpose()?, mlp: HostMlp::new(mlp)? }))
    }

    /// `[n, obs]` -> `[n, outputs]`.
    pub fn forward(&self, obs: &[f32], n: usize) -> Vec<f32> {
        match &self.cnn {
            Some(c) => self.mlp.forward(&c.forward(obs, n), n),
            None => self.mlp.forward(obs, n),
        }
    }
}

/// A pixel torso (or none) under an MLP, as the off-policy learners' networks are (DQN's
/// Q-network, SAC's actor): what [`Infer`] copies to the host.
pub trait TorsoMlp: Module {
    fn torso(&self) -> Option<&Cnn>;
    fn mlp(&self) -> &Mlp;
    /// `[n, obs]` -> `[n, outputs]` through burn.
    fn forward_obs(&self, obs: Tensor<2>) -> Tensor<2>;
}

/// A network for acting, taken after each update: a host copy of it (state networks; pixel
/// networks on a CPU learner), or the burn network (pixels on a GPU learner, whose
/// observations are on the device).
pub enum Infer<M> {
    Host(Box<HostNet>),
    Burn(Box<M>),
}

impl<M: TorsoMlp> Infer<M> {
    pub fn new(net: &M) -> Result<Self> {
        let net = net.valid();
        Ok(match HostNet::new(net.torso(), net.mlp())? {
            Some(h) => Infer::Host(Box::new(h)),
            None => Infer::Burn(Box::new(net)),
        })
    }

    /// `[n, od]` host observations -> `[n, outputs]`.
    pub fn forward(&self, obs: &[f32], n: usize, od: usize, device: &Device) -> Result<Vec<f32>> {
        match self {
            Infer::Host(m) => Ok(m.forward(obs, n)),
            Infer::Burn(m) => {
                let x = Tensor::<2>::from_data(TensorData::new(obs.to_vec(), [n, od]), device).inner();
                floats(m.forward_obs(x), "the acting network's outputs")
            }
        }
    }
}

/// One dense layer on the host: `[n, d_in]` times `w` `[d_in, d_out]` (row-major) plus `b`,
/// then the activation if any, into `next` (`[n, d_out]`). Shared by every host-side MLP
/// (rollout copies, ES members).
#[allow(clippy::too_many_arguments)]
pub(crate) fn dense_into(
    x: &[f32],
    n: usize,
    w: &[f32],
    b: &[f32],
    d_in: usize,
    d_out: usize,
    act: Option<Activation>,
    next: &mut [f32],
) {
    for r in 0..n {
        let out = &mut next[r * d_out..(r + 1) * d_out];
        out.copy_from_slice(b);
        for (k, &xv) in x[r * d_in..(r + 1) * d_in].iter().enumerate() {
            for (o, &wv) in out.iter_mut().zip(&w[k * d_out..(k + 1) * d_out]) {
                *o += xv * wv;
            }
        }
        match act {
            Some(Activation::Tanh) => out.iter_mut().for_each(|v| *v = fast_tanh(*v)),
            Some(Activation::Relu) => out.iter_mut().for_each(|v| *v = v.max(0.0)),
            None => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_follow_the_comments() {
        let device = Device::flex();
        for arch in [CnnArch::Nature, CnnArch::Fine, CnnArch::Spatial] {
            let cnn = Cnn::new(arch, &device);
            let out = cnn.forward(Tensor::zeros([2, PIXEL_OBS], &device));
            assert_eq!(out.dims(), [2, CNN_FEATURES]);
        }
    }

    /// The GEMM formulation is the convolutional network itself: each weight matrix
    /// transposed is the NCHW kernel that burn's own `conv2d` takes; same input, same
    /// features, for every architecture.
    #[test]
    fn the_gemm_cnn_equals_burns_conv2d() {
        use burn::tensor::module::conv2d;
        use burn::tensor::ops::ConvOptions;
        let device = Device::flex();
        for arch in [CnnArch::Nature, CnnArch::Fine, CnnArch::Spatial] {
            let mut cnn = Cnn::new(arch, &device);
            // Nonzero biases, so that their place is checked too.
            for l in cnn.convs.iter_mut().chain([&mut cnn.fc]) {
                let bias = l.bias.take().unwrap().val();
                l.bias = Some(Param::from_tensor(bias.add_scalar(0.25)));
            }
            let b = 3;
            let pixels: Vec<f32> = (0..b * PIXEL_OBS).map(|i| ((i * 7919) % 251) as f32).collect();
            let x = Tensor::<2>::from_data(TensorData::new(pixels, [b, PIXEL_OBS]), &device);
            let got = cnn.forward(x.clone()).into_data().try_to_vec::<f32>().unwrap();

            let bias = |l: &Linear| l.bias.as_ref().unwrap().val();
            let mut y = x.reshape([b, 4, 64, 64]).mul_scalar(1.0 / 255.0);
            for (l, c) in cnn.convs.iter().zip(arch.convs()) {
                let k: Tensor<4> = l.weight.val().transpose().reshape([c.c_out, c.c_in, c.k, c.k]);
                y = relu(conv2d(y, k, Some(bias(l)), ConvOptions::new([c.s, c.s], [0, 0], [1, 1], 1)));
            }
            let flat: Tensor<2> = match arch {
                // Keypoints, computed here on the host: per map the softmax-weighted mean of
                // the x and then y coordinates, both in [-1, 1].
                CnnArch::Spatial => {
                    let [_, c, h, w] = y.dims();
                    let maps = y.into_data().try_to_vec::<f32>().unwrap();
                    let mut kp = Vec::new();
                    for m in maps.chunks_exact(h * w) {
                        let top = m.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
                        let e: Vec<f32> = m.iter().map(|v| (v - top).exp()).collect();
                        let z: f32 = e.iter().sum();
                        let coord = |q: usize| -1.0 + 2.0 * q as f32 / (w - 1) as f32;
                        kp.push(e.iter().enumerate().map(|(p, v)| v * coord(p % w)).sum::<f32>() / z);
                        kp.push(e.iter().enumerate().map(|(p, v)| v * coord(p / w)).sum::<f32>() / z);
                    }
                    Tensor::from_data(TensorData::new(kp, [b, 2 * c]), &device)
                }
                _ => y.flatten(1, 3), // [b, c * h * w], PyTorch's order
            };
            assert_eq!(flat.dims()[1], arch.flat());
            let want = relu(flat.matmul(cnn.fc.weight.val()) + bias(&cnn.fc).unsqueeze::<2>());
            let want = want.into_data().try_to_vec::<f32>().unwrap();
            let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            assert!(scale > 0.1, "{arch:?}: the features are not all zero");
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert!((g - w).abs() <= 1e-4 * scale, "{arch:?} feature {i}: {g} vs {w}");
            }
        }
    }

    /// The fused convolution op (flex) is the `select` + `matmul` formulation: the same
    /// features and the same gradients for every parameter and for the input, every
    /// architecture, a batch that is not a multiple of the op's stacks per tile.
    ///
    /// The two sum in different orders, so a pre-activation within rounding of zero can fall
    /// on the other side of a ReLU in one of them, which moves a few gradient elements by a
    /// lot (on one machine, not another): each tensor's mean error is bounded, not its largest.
    #[test]
    fn the_fused_convolutions_have_the_same_gradients() {
        let device = Device::flex().autodiff();
        for arch in [CnnArch::Nature, CnnArch::Fine, CnnArch::Spatial] {
            let mut cnn = seeded(11, &device, |d| Cnn::new(arch, d));
            for l in cnn.convs.iter_mut().chain([&mut cnn.fc]) {
                let bias = l.bias.take().unwrap().val();
                l.bias = Some(Param::from_tensor(bias.add_scalar(0.05).detach()));
            }
            let b = 9;
            let pixels: Vec<f32> = (0..b * PIXEL_OBS).map(|i| ((i * 7919) % 251) as f32).collect();
            let run = |fused: bool| {
                let x = Tensor::<2>::from_data(TensorData::new(pixels.clone(), [b, PIXEL_OBS]), &device).require_grad();
                let f = cnn.forward_with(x.clone(), fused);
                let w = Tensor::<2>::from_data(
                    TensorData::new(
                        (0..b * CNN_FEATURES).map(|i| ((i % 13) as f32 - 6.0) / 6.0).collect::<Vec<_>>(),
                        [b, CNN_FEATURES],
                    ),
                    &device,
                );
                let grads = (f.clone() * w).sum().backward();
                let mut out = vec![f.inner().into_data().try_to_vec::<f32>().unwrap()];
                out.push(x.grad(&grads).unwrap().into_data().try_to_vec::<f32>().unwrap());
                for l in cnn.convs.iter().chain([&cnn.fc]) {
                    out.push(l.weight.val().grad(&grads).unwrap().into_data().try_to_vec::<f32>().unwrap());
                    out.push(
                        l.bias.as_ref().unwrap().val().grad(&grads).unwrap().into_data().try_to_vec::<f32>().unwrap(),
                    );
                }
                out
            };
            let (got, want) = (run(true), run(false));
            for (t, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g.len(), w.len());
                let size: f64 = w.iter().map(|v| v.abs() as f64).sum();
                assert!(size > 0.0, "{arch:?} tensor {t}: all zero");
                let err: f64 = g.iter().zip(w).map(|(a, e)| (a - e).abs() as f64).sum();
                assert!(err <= 1e-3 * size, "{arch:?} tensor {t}: mean error {:.2e} of the mean size", err / size);
            }
        }
    }

    #[test]
    fn the_host_mlp_computes_what_burn_computes() {
        let device = Device::flex();
        let mlp = Mlp::new(5, &[64, 32], 3, 1.0, &device);
        let x: Vec<f32> = (0..4 * 5).map(|i| (i as f32 * 0.37).sin() * 2.0).collect();
        let want = mlp.forward(Tensor::from_data(TensorData::new(x.clone(), [4, 5]), &device));
        let want = want.into_data().try_to_vec::<f32>().unwrap();
        let got = HostMlp::new(&mlp).unwrap().forward(&x, 4);
        assert_eq!(got.len(), want.len());
        assert!(want.iter().any(|v| v.abs() > 1e-2), "outputs are not all ~0: {want:?}");
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() <= 1e-5 * (1.0 + w.abs()), "{g} vs {w}");
        }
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
