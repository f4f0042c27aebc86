//! Small MLPs on the host with their own backward, for learners whose networks are a few
//! thousand weights: at a 128-row minibatch of 64-wide layers, burn's per-op cost (dispatch,
//! allocation, the autodiff graph) is most of an update, not the arithmetic. Here a module's
//! parameters live in one flat buffer, in the order burn's visitor walks them; an MLP over
//! that buffer runs forward (keeping its activations), backward into a gradient buffer of
//! the same layout, through register-blocked products (a wide layer's through the `gemm`
//! crate) and vectorised loops, with scratch reused across minibatches. [`read_params`] /
//! [`write_params`] move the buffer from and back into the burn module, which stays the
//! model everything else (checkpoints, evaluation, the GPU learner) reads.

use super::{Activation, Mlp};
use crate::error::Result;
use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::prelude::*;

/// Every float parameter of `module`, in visiting order, concatenated; and each one's shape.
pub fn read_params<M: Module>(module: &M) -> Result<(Vec<f32>, Vec<Vec<usize>>)> {
    struct Read {
        flat: Vec<f32>,
        shapes: Vec<Vec<usize>>,
        err: Option<crate::error::Error>,
    }
    impl ModuleVisitor for Read {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = param.val();
            self.shapes.push(t.dims().to_vec());
            match super::floats(t, "a parameter of the network") {
                Ok(v) => self.flat.extend(v),
                Err(e) => self.err = self.err.take().or(Some(e)),
            }
        }
    }
    let mut r = Read { flat: Vec::new(), shapes: Vec::new(), err: None };
    module.visit(&mut r);
    match r.err {
        Some(e) => Err(e),
        None => Ok((r.flat, r.shapes)),
    }
}

/// `module` with its float parameters replaced, in visiting order, by consecutive runs of
/// `flat` (the layout [`read_params`] gives); ids and the trainable flag are kept.
pub fn write_params<M: Module>(module: M, flat: &[f32]) -> M {
    struct Write<'a> {
        flat: &'a [f32],
        at: usize,
    }
    impl ModuleMapper for Write<'_> {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let (flat, at) = (self.flat, &mut self.at);
            param.map(|old| {
                let shape = old.dims();
                let n: usize = shape.iter().product();
                let data = TensorData::new(flat[*at..*at + n].to_vec(), shape);
                *at += n;
                let t = Tensor::<D>::from_data(data, &old.device());
                if old.is_require_grad() { t.require_grad() } else { t }
            })
        }
    }
    module.map(&mut Write { flat, at: 0 })
}

/// The gradients `grads` holds for `module`'s float parameters in the flat layout of
/// [`read_params`] (zeros for a parameter without one).
pub fn read_grads<M: Module>(module: &M, grads: &burn::optim::GradientsParams) -> Vec<f32> {
    struct Collect<'a>(&'a burn::optim::GradientsParams, Vec<f32>);
    impl ModuleVisitor for Collect<'_> {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            let n: usize = p.val().dims().iter().product();
            match self.0.get::<D>(p.id).and_then(|g| g.into_data().try_to_vec::<f32>().ok()) {
                Some(g) => self.1.extend(g),
                None => self.1.extend(std::iter::repeat_n(0.0, n)),
            }
        }
    }
    let mut c = Collect(grads, Vec::new());
    module.visit(&mut c);
    c.1
}

/// Where one MLP's layers lie in a flat parameter buffer: per layer the offset of its
/// `[d_in, d_out]` row-major weight (its bias `[d_out]` follows), relative to the MLP's
/// first float, as [`read_params`] lays out an [`Mlp`].
#[derive(Clone, Debug, PartialEq)]
pub struct MlpLayout {
    /// `(weight offset, d_in, d_out)` per layer.
    layers: Vec<(usize, usize, usize)>,
    activation: Activation,
    /// Threads of the large products ([`MlpLayout::threads`]).
    threads: usize,
}

/// An MLP's activations of one forward pass and the scratch of its backward, kept between
/// minibatches so that a step allocates nothing once the sizes are seen.
#[derive(Clone, Debug, Default)]
pub struct MlpScratch {
    /// Each layer's output `[rows, d_out]` (after the activation for hidden layers).
    outs: Vec<Vec<f32>>,
    dz: Vec<f32>,
    dh: Vec<f32>,
    /// A weight matrix transposed, for the backward product through it.
    wt: Vec<f32>,
}

impl MlpScratch {
    /// The last layer's outputs of the last forward pass, `[rows, d_out]`.
    pub fn output(&self) -> &[f32] {
        self.outs.last().map_or(&[], |v| v.as_slice())
    }
}

impl MlpLayout {
    /// The layout of `mlp`; every layer must have a bias (the flat layout has no place for a
    /// missing one: the next layer's weights would be read as it).
    pub fn of(mlp: &Mlp) -> Result<Self> {
        let mut at = 0;
        let mut layers = Vec::with_capacity(mlp.layers.len());
        for (i, l) in mlp.layers.iter().enumerate() {
            let [d_in, d_out] = l.weight.val().dims();
            if l.bias.is_none() {
                return Err(crate::error::Error::Learner(format!(
                    "the fused update needs a bias on every layer; layer {i} ({d_in} x {d_out}) has none"
                )));
            }
            layers.push((at, d_in, d_out));
            at += d_in * d_out + d_out;
        }
        Ok(Self { layers, activation: mlp.activation, threads: 1 })
    }

    /// This layout with its wide layers' products (those [`gemm_for`] hands to the packing
    /// GEMM) spread over `n` threads: for a network that runs alone, not beside another one in a
    /// `rayon::join`.
    pub fn threads(mut self, n: usize) -> Self {
        self.threads = n.max(1);
        self
    }

    /// Floats of the MLP in the flat buffer.
    pub fn len(&self) -> usize {
        self.layers.last().map_or(0, |&(off, d_in, d_out)| off + d_in * d_out + d_out)
    }

    pub fn is_empty(&self) -> bool {
        self.layers.is_empty()
    }

    pub fn d_in(&self) -> usize {
        self.layers.first().map_or(0, |l| l.1)
    }

    pub fn d_out(&self) -> usize {
        self.layers.last().map_or(0, |l| l.2)
    }

    /// `x` `[rows, d_in]` through the MLP whose floats are `p` (its slice of the flat
    /// buffer); the activations stay in `s`, the outputs are [`MlpScratch::output`].
    pub fn forward(&self, p: &[f32], x: &[f32], rows: usize, s: &mut MlpScratch) {
        s.outs.resize_with(self.layers.len(), Vec::new);
        let last = self.layers.len() - 1;
        for (i, &(off, d_in, d_out)) in self.layers.iter().enumerate() {
            let (done, rest) = s.outs.split_at_mut(i);
            let input: &[f32] = if i == 0 { x } else { &done[i - 1] };
            let out = &mut rest[0];
            out.resize(rows * d_out, 0.0);
            let (w, b) = (&p[off..off + d_in * d_out], &p[off + d_in * d_out..off + d_in * d_out + d_out]);
            product(rows, d_in, d_out, input, (d_in, 1), w, out, gemm_for(d_in, d_out, self.threads));
            bias_act(out, b, (i < last).then_some(self.activation));
        }
    }

    /// The gradient of a loss with respect to the input `x` `[rows, d_in]` into `dx`, from
    /// its gradient `d_out` with respect to the outputs of the last [`MlpLayout::forward`]
    /// of `x` (a critic's gradient in its action, the parameters held fixed).
    pub fn input_gradient(&self, p: &[f32], rows: usize, d_out: &[f32], s: &mut MlpScratch, dx: &mut Vec<f32>) {
        self.backward_into(p, &[], rows, d_out, s, None, Some(dx));
    }

    /// The gradient of a loss with respect to the MLP's floats, written into `g` (same
    /// layout as `p`), from its gradient `d_out` `[rows, d_out]` with respect to the outputs
    /// of the last [`MlpLayout::forward`] of `x`, whose activations are in `s`.
    pub fn backward(&self, p: &[f32], x: &[f32], rows: usize, d_out: &[f32], s: &mut MlpScratch, g: &mut [f32]) {
        self.backward_into(p, x, rows, d_out, s, Some(g), None);
    }

    /// The backward pass into the parameter gradient `g` and/or the input gradient `dx`.
    #[allow(clippy::too_many_arguments)]
    fn backward_into(
        &self,
        p: &[f32],
        x: &[f32],
        rows: usize,
        d_out: &[f32],
        s: &mut MlpScratch,
        mut g: Option<&mut [f32]>,
        dx: Option<&mut Vec<f32>>,
    ) {
        let MlpScratch { outs, dz, dh, wt } = s;
        dz.clear();
        dz.extend_from_slice(&d_out[..rows * self.d_out()]);
        let mut dx = dx;
        for (i, &(off, d_in, d_o)) in self.layers.iter().enumerate().rev() {
            let gemm = gemm_for(d_in, d_o, self.threads);
            if let Some(g) = g.as_deref_mut() {
                let input: &[f32] = if i == 0 { x } else { &outs[i - 1] };
                let (gw, gb) = g[off..off + d_in * d_o + d_o].split_at_mut(d_in * d_o);
                // dW = input^T dz, db = column sums of dz.
                product(d_in, rows, d_o, input, (1, d_in), dz, gw, gemm);
                column_sums(dz, d_o, gb);
            }
            // dh = dz W^T, then (below the first layer) through the activation whose outputs
            // are this layer's input.
            let into: &mut Vec<f32> = match (i, dx.as_deref_mut()) {
                (0, Some(dx)) => dx,
                (0, None) => break,
                _ => &mut *dh,
            };
            into.resize(rows * d_in, 0.0);
            product_bt(rows, d_o, d_in, dz, &p[off..off + d_in * d_o], wt, into, gemm);
            if i > 0 {
                dz.resize(rows * d_in, 0.0);
                act_backward(dh, &outs[i - 1], self.activation, dz);
            }
        }
    }
}

/// Units on either side from which a layer's products go to the packing GEMM: every layer of
/// SAC's 128- and 256-wide MLPs; PPO's 64-wide layers and DQN's 120x84 stay on the blocked
/// loops, which are faster at their sizes (and keep their runs' float order).
const GEMM_WIDTH: usize = 128;

/// How a layer's products run: the blocked loops, or the GEMM on this many threads.
fn gemm_for(d_in: usize, d_out: usize, threads: usize) -> Option<usize> {
    (d_in >= GEMM_WIDTH || d_out >= GEMM_WIDTH).then_some(threads)
}

/// `out [m, n] = a [m, k] @ w^T`, `a` and `w` `[n, k]` row-major: the GEMM reads `w` by
/// its strides, the blocked loops from its transpose (into `wt`).
#[allow(clippy::too_many_arguments)]
fn product_bt(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    w: &[f32],
    wt: &mut Vec<f32>,
    out: &mut [f32],
    gemm: Option<usize>,
) {
    if let Some(threads) = gemm {
        assert!(a.len() >= m * k && w.len() >= n * k && out.len() >= m * n, "product_bt: operands too short");
        // SAFETY: checked above: `a` `[m, k]`, `w` `[n, k]` (read as `[k, n]` with row stride
        // 1 and column stride k) and `out` `[m, n]`; `out` is separate and exclusive.
        unsafe { gemm_strided(m, k, n, (a.as_ptr(), k, 1), (w.as_ptr(), 1, k), out.as_mut_ptr(), threads) };
        return;
    }
    transpose_into(w, n, k, wt);
    product(m, k, n, a, (k, 1), wt, out, None);
}

/// `out [m, n] = a [m, k] @ b [k, n]` with the GEMM, `a` and `b` as (pointer, row stride,
/// column stride), `out` row-major.
///
/// # Safety
/// `a` and `b` reach every element their shapes and strides name, `out` holds `m * n`
/// floats and overlaps neither.
unsafe fn gemm_strided(
    m: usize,
    k: usize,
    n: usize,
    (a, a_rs, a_cs): (*const f32, usize, usize),
    (b, b_rs, b_cs): (*const f32, usize, usize),
    out: *mut f32,
    threads: usize,
) {
    let par = if threads > 1 { gemm::Parallelism::Rayon(threads) } else { gemm::Parallelism::None };
    // SAFETY: the caller's contract.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out,
            1,
            n as isize,
            false,
            a,
            a_cs as isize,
            a_rs as isize,
            b,
            b_cs as isize,
            b_rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            par,
        );
    }
}

/// `out [m, n] = a [m, k] @ b [k, n]`, `a` given by its (row, column) strides, `b` and
/// `out` row-major. The products of small networks (64-wide layers, 128-row minibatches, a
/// rollout's 4 rows) are too small for a packing GEMM to pay off: register-blocked loops;
/// with `gemm` (a wide layer's, [`gemm_for`]), the GEMM on that many threads.
#[allow(clippy::too_many_arguments)]
fn product(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    a_strides: (usize, usize),
    b: &[f32],
    out: &mut [f32],
    gemm: Option<usize>,
) {
    let last = if m == 0 || k == 0 { 0 } else { (m - 1) * a_strides.0 + (k - 1) * a_strides.1 + 1 };
    assert!(a.len() >= last && b.len() >= k * n && out.len() >= m * n, "product: operands too short");
    if let Some(threads) = gemm {
        // SAFETY: the assert above: `a` reaches element (m - 1, k - 1) by its strides, `b` is
        // `[k, n]` and `out` `[m, n]` row-major; `out` is a separate, exclusive buffer.
        unsafe {
            gemm_strided(m, k, n, (a.as_ptr(), a_strides.0, a_strides.1), (b.as_ptr(), n, 1), out.as_mut_ptr(), threads)
        };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has the features (checked); the operands' bounds are asserted above.
        return unsafe { product_avx2(m, k, n, a, a_strides, b, out) };
    }
    // SAFETY: the operands' bounds are asserted above.
    unsafe { product_any::<false>(m, k, n, a, a_strides, b, out) }
}

/// # Safety
/// The CPU has AVX2 and FMA; the operands are as [`product_any`] requires.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn product_avx2(m: usize, k: usize, n: usize, a: &[f32], a_strides: (usize, usize), b: &[f32], out: &mut [f32]) {
    // SAFETY: the caller's contract.
    unsafe { product_any::<true>(m, k, n, a, a_strides, b, out) }
}

/// Six rows by sixteen columns of `out` at a time in registers, each row of `b` read once
/// per six rows; then eight columns; the last one to seven columns (an output layer's one
/// or two, DQN's 84 = 5 x 16 + 4) as an eight-wide block whose extra lanes are dropped; the
/// rows left over, four at once if there are four, then one at a time the same way. Each
/// output is one chain of multiply-adds in the order of `k`, whichever block computes it.
///
/// # Safety
/// `a` reaches element `(m - 1, k - 1)` by its `strides` (it is read unchecked), `b` holds
/// `[k, n]` and `out` `[m, n]` row-major (as [`product`] asserts).
#[inline(always)]
unsafe fn product_any<const FMA: bool>(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    strides: (usize, usize),
    b: &[f32],
    out: &mut [f32],
) {
    let mut r0 = 0;
    // SAFETY (each call): r0 + R <= m, and the caller's contract covers rows 0..m.
    while r0 + 6 <= m {
        unsafe { rows::<FMA, 6>(r0, k, n, a, strides, b, out) };
        r0 += 6;
    }
    if r0 + 4 <= m {
        unsafe { rows::<FMA, 4>(r0, k, n, a, strides, b, out) };
        r0 += 4;
    }
    for r0 in r0..m {
        unsafe { rows::<FMA, 1>(r0, k, n, a, strides, b, out) };
    }
}

/// Every column of `out[r0..r0 + R]`.
///
/// # Safety
/// As [`product_any`], and `r0 + R <= m`: `a` reaches row `r0 + R - 1`, column `k - 1`.
#[inline(always)]
unsafe fn rows<const FMA: bool, const R: usize>(
    r0: usize,
    k: usize,
    n: usize,
    a: &[f32],
    strides: (usize, usize),
    b: &[f32],
    out: &mut [f32],
) {
    let c16 = n / 16 * 16;
    let c8 = c16 + (n - c16) / 8 * 8;
    // SAFETY (each call): the caller's contract; the blocks' columns lie inside 0..n.
    for j0 in (0..c16).step_by(16) {
        unsafe { block::<FMA, R, 16>(r0, j0, 16, k, n, a, strides, b, out) };
    }
    for j0 in (c16..c8).step_by(8) {
        unsafe { block::<FMA, R, 8>(r0, j0, 8, k, n, a, strides, b, out) };
    }
    if c8 < n {
        unsafe { block::<FMA, R, 8>(r0, c8, n - c8, k, n, a, strides, b, out) };
    }
}

/// `out[r0..r0 + R, j0..j0 + cols]` in registers, `cols <= C`. With `cols < C` the loads of
/// `b`'s row read on into the next row (values that only reach the dropped lanes); the last
/// rows of `b`, where that would pass its end, go through a zero-padded copy.
///
/// # Safety
/// As [`rows`]: `a` reaches row `r0 + R - 1`, column `k - 1` by its strides (read unchecked).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn block<const FMA: bool, const R: usize, const C: usize>(
    r0: usize,
    j0: usize,
    cols: usize,
    k: usize,
    n: usize,
    a: &[f32],
    (a_rs, a_cs): (usize, usize),
    b: &[f32],
    out: &mut [f32],
) {
    let mut acc = [[0.0f32; C]; R];
    let step = |acc: &mut [[f32; C]; R], kk: usize, br: &[f32; C]| {
        for (r, acc) in acc.iter_mut().enumerate() {
            // SAFETY: the function's contract: `a` reaches row r0 + R - 1, column k - 1,
            // and kk < k.
            let av = unsafe { *a.get_unchecked((r0 + r) * a_rs + kk * a_cs) };
            for c in 0..C {
                acc[c] = madd::<FMA>(av, br[c], acc[c]);
            }
        }
    };
    // Rows of `b` whose C floats from column j0 lie inside `b`.
    let direct = if b.len() >= j0 + C { ((b.len() - j0 - C) / n + 1).min(k) } else { 0 };
    for kk in 0..direct {
        // SAFETY: kk * n + j0 + C <= b.len() for kk < direct (above).
        let br: &[f32; C] = unsafe { &*(b.as_ptr().add(kk * n + j0) as *const [f32; C]) };
        step(&mut acc, kk, br);
    }
    for kk in direct..k {
        let mut br = [0.0f32; C];
        br[..cols].copy_from_slice(&b[kk * n + j0..kk * n + j0 + cols]);
        step(&mut acc, kk, &br);
    }
    for (r, acc) in acc.iter().enumerate() {
        out[(r0 + r) * n + j0..(r0 + r) * n + j0 + cols].copy_from_slice(&acc[..cols]);
    }
}

/// `t [cols, rows] = m [rows, cols]` transposed: 8 x 8 tiles in AVX registers, the edges
/// one by one.
fn transpose_into(m: &[f32], rows: usize, cols: usize, t: &mut Vec<f32>) {
    assert!(m.len() >= rows * cols, "transpose_into: matrix too short");
    t.resize(rows * cols, 0.0);
    let (mut r8, mut c8) = (0, 0);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        (r8, c8) = (rows / 8 * 8, cols / 8 * 8);
        for r0 in (0..r8).step_by(8) {
            for c0 in (0..c8).step_by(8) {
                // SAFETY: the CPU has AVX (checked above); r0 + 8 <= rows and c0 + 8 <= cols, so
                // the tile's eight rows of eight lie inside `m` (asserted) and `t` (resized).
                unsafe {
                    transpose8_avx(m.as_ptr().add(r0 * cols + c0), cols, t.as_mut_ptr().add(c0 * rows + r0), rows)
                };
            }
        }
    }
    for r in 0..rows {
        let from = if r < r8 { c8 } else { 0 };
        for c in from..cols {
            t[c * rows + r] = m[r * cols + c];
        }
    }
}

/// The 8 x 8 tile at `src` (row stride `ss`) transposed into `dst` (row stride `ds`).
///
/// # Safety
/// AVX is available; `src` and `dst` reach 8 rows of 8 floats at their strides.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn transpose8_avx(src: *const f32, ss: usize, dst: *mut f32, ds: usize) {
    use std::arch::x86_64::*;
    // SAFETY: the caller's contract.
    unsafe {
        let r: [__m256; 8] = std::array::from_fn(|i| _mm256_loadu_ps(src.add(i * ss)));
        let t0 = _mm256_unpacklo_ps(r[0], r[1]);
        let t1 = _mm256_unpackhi_ps(r[0], r[1]);
        let t2 = _mm256_unpacklo_ps(r[2], r[3]);
        let t3 = _mm256_unpackhi_ps(r[2], r[3]);
        let t4 = _mm256_unpacklo_ps(r[4], r[5]);
        let t5 = _mm256_unpackhi_ps(r[4], r[5]);
        let t6 = _mm256_unpacklo_ps(r[6], r[7]);
        let t7 = _mm256_unpackhi_ps(r[6], r[7]);
        let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
        let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
        let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
        let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
        let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
        let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
        let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
        let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
        let out = [
            _mm256_permute2f128_ps::<0x20>(u0, u4),
            _mm256_permute2f128_ps::<0x20>(u1, u5),
            _mm256_permute2f128_ps::<0x20>(u2, u6),
            _mm256_permute2f128_ps::<0x20>(u3, u7),
            _mm256_permute2f128_ps::<0x31>(u0, u4),
            _mm256_permute2f128_ps::<0x31>(u1, u5),
            _mm256_permute2f128_ps::<0x31>(u2, u6),
            _mm256_permute2f128_ps::<0x31>(u3, u7),
        ];
        for (i, v) in out.iter().enumerate() {
            _mm256_storeu_ps(dst.add(i * ds), *v);
        }
    }
}

/// `out[r, j] = act(out[r, j] + b[j])` over rows of `b.len()`.
pub fn bias_act(out: &mut [f32], b: &[f32], act: Option<Activation>) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has the features the function is compiled for (checked above).
        return unsafe { bias_act_avx2(out, b, act) };
    }
    bias_act_any::<false>(out, b, act)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn bias_act_avx2(out: &mut [f32], b: &[f32], act: Option<Activation>) {
    bias_act_any::<true>(out, b, act)
}

#[inline(always)]
fn bias_act_any<const FMA: bool>(out: &mut [f32], b: &[f32], act: Option<Activation>) {
    for row in out.chunks_exact_mut(b.len()) {
        match act {
            Some(Activation::Tanh) => row.iter_mut().zip(b).for_each(|(v, b)| *v = tanh_with::<FMA>(*v + b)),
            Some(Activation::Relu) => row.iter_mut().zip(b).for_each(|(v, b)| *v = (*v + b).max(0.0)),
            None => row.iter_mut().zip(b).for_each(|(v, b)| *v += b),
        }
    }
}

/// `dz = dh * act'(.)` given the activation's outputs `h`: `1 - h^2` for tanh, `h > 0` for
/// ReLU. Out of place: in place, LLVM turns ReLU's select into masked stores of the zeros,
/// which are slow on AMD's cores.
fn act_backward(dh: &[f32], h: &[f32], act: Activation, dz: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: as in `bias_act`.
        return unsafe { act_backward_avx2(dh, h, act, dz) };
    }
    act_backward_any(dh, h, act, dz)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn act_backward_avx2(dh: &[f32], h: &[f32], act: Activation, dz: &mut [f32]) {
    act_backward_any(dh, h, act, dz)
}

#[inline(always)]
fn act_backward_any(dh: &[f32], h: &[f32], act: Activation, dz: &mut [f32]) {
    let it = dz.iter_mut().zip(dh).zip(h);
    match act {
        Activation::Tanh => it.for_each(|((z, d), h)| *z = d * (1.0 - h * h)),
        Activation::Relu => it.for_each(|((z, d), h)| *z = if *h > 0.0 { *d } else { 0.0 }),
    }
}

/// `out[j] = sum over rows of m[r, j]`, rows of `out.len()`.
fn column_sums(m: &[f32], width: usize, out: &mut [f32]) {
    out.fill(0.0);
    for row in m.chunks_exact(width) {
        out.iter_mut().zip(row).for_each(|(o, v)| *o += v);
    }
}

/// `tanh x = 1 - 2 / (e^2x + 1)`, `e^2x` by range reduction and a polynomial, with no call
/// and no branch, so that a loop of it vectorises. Absolute error below 2e-7.
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    tanh_with::<false>(x)
}

/// [`tanh`], its polynomial with fused multiply-adds where `FMA` (only inside functions
/// compiled for the FMA instructions: elsewhere `mul_add` is a library call).
#[inline(always)]
fn tanh_with<const FMA: bool>(x: f32) -> f32 {
    let c = x.clamp(-9.0, 9.0);
    1.0 - 2.0 / (exp_reduced::<FMA>(2.0 * c) + 1.0)
}

/// `a * b + c`, fused where `FMA`.
#[inline(always)]
fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

/// `e^x` for `|x| <= 18`: `x = n ln 2 + r` with `|r| <= ln 2 / 2`, `e^r` by its Taylor series
/// to `r^7`, `2^n` through the exponent bits.
#[inline(always)]
fn exp_reduced<const FMA: bool>(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split in two so that n * LN2_HI is exact.
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    // Adding and subtracting 1.5 * 2^23 rounds to the nearest integer.
    const ROUND: f32 = 12_582_912.0;
    let shifted = x * LOG2E + ROUND;
    let n = shifted - ROUND;
    let r = x - n * LN2_HI - n * LN2_LO;
    let mut p = 1.0 / 5040.0;
    for c in [1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0] {
        p = madd::<FMA>(p, r, c);
    }
    // n sits in the low mantissa bits of `shifted`: 2^n from integer lane arithmetic (a
    // float-to-int cast, saturating in Rust, would not vectorise).
    let n_bits = shifted.to_bits().wrapping_sub(ROUND.to_bits());
    p * f32::from_bits(n_bits.wrapping_add(127) << 23)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::nets::seeded;
    use burn::optim::GradientsParams;

    #[test]
    fn tanh_is_within_2e_7_of_libm() {
        let mut worst = 0.0f32;
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4;
            worst = worst.max((tanh(x) - x.tanh()).abs());
        }
        for x in [-1e4f32, -30.0, 30.0, 1e4, 1e-30, -1e-30, 0.0] {
            worst = worst.max((tanh(x) - x.tanh()).abs());
        }
        assert!(worst < 2e-7, "{worst}");
    }

    /// Forward and backward over the flat buffer give burn's outputs and burn's autodiff
    /// gradients (the parameters' and the input's), for both activations and a wide layer,
    /// with nonzero biases and an odd row count.
    #[test]
    fn the_flat_mlp_equals_burns_forward_and_autodiff() {
        let device = Device::flex().autodiff();
        // The last: a wide layer, whose products run on the GEMM.
        for (relu, hidden) in [(false, [16, 8]), (true, [16, 8]), (true, [128, 128])] {
            let mlp =
                seeded(
                    3,
                    &device,
                    |d| if relu { Mlp::relu(5, &hidden, 3, d) } else { Mlp::new(5, &hidden, 3, 1.0, d) },
                );
            // Nonzero biases (the tanh MLP's start at 0).
            let (mut flat, _) = read_params(&mlp).unwrap();
            flat.iter_mut().enumerate().for_each(|(i, v)| *v += 0.01 * ((i % 7) as f32 - 3.0));
            let mlp = write_params(mlp, &flat);
            let rows = 13;
            let x: Vec<f32> = (0..rows * 5).map(|i| ((i * 37) % 19) as f32 / 9.0 - 1.0).collect();
            let w: Vec<f32> = (0..rows * 3).map(|i| ((i * 11) % 7) as f32 - 3.0).collect();
            let xt = Tensor::<2>::from_data(TensorData::new(x.clone(), [rows, 5]), &device).require_grad();
            let wt = Tensor::<2>::from_data(TensorData::new(w.clone(), [rows, 3]), &device);
            let y = mlp.forward(xt.clone());
            let loss = (y.clone() * wt).sum() + y.clone().powf_scalar(2.0).sum().mul_scalar(0.5);
            let raw = loss.backward();
            let want_dx = xt.grad(&raw).unwrap().into_data().try_to_vec::<f32>().unwrap();
            let grads = GradientsParams::from_grads(raw, &mlp);
            let want_y = y.into_data().try_to_vec::<f32>().unwrap();
            let want_g = read_grads(&mlp, &grads);

            let layout = MlpLayout::of(&mlp).unwrap();
            assert_eq!(layout.len(), flat.len());
            let mut s = MlpScratch::default();
            layout.forward(&flat, &x, rows, &mut s);
            let got_y = s.output().to_vec();
            let dy: Vec<f32> = got_y.iter().zip(&w).map(|(y, w)| w + y).collect();
            let mut g = vec![f32::NAN; flat.len()];
            layout.backward(&flat, &x, rows, &dy, &mut s, &mut g);
            let close = |a: &[f32], b: &[f32], what: &str| {
                let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                assert!(scale > 1e-3, "{what}: all zero");
                for (i, (a, b)) in a.iter().zip(b).enumerate() {
                    assert!((a - b).abs() <= 2e-5 * scale, "relu {relu}, {hidden:?}, {what} {i}: {a} vs {b}");
                }
            };
            close(&got_y, &want_y, "output");
            close(&g, &want_g, "gradient");
            let mut dx = Vec::new();
            layout.input_gradient(&flat, rows, &dy, &mut s, &mut dx);
            close(&dx, &want_dx, "input gradient");
        }
    }

    /// The blocked product (and the GEMM for large shapes) equals the plain sum for every
    /// leftover shape, with `a` row-major and transposed (integers and quarters: every sum is
    /// exact).
    #[test]
    fn the_blocked_product_is_the_matrix_product() {
        for (rows, d_in, d_out) in [
            (4, 4, 64),
            (3, 5, 2),
            (7, 64, 17),
            (16, 3, 33),
            (1, 1, 1),
            (128, 64, 64),
            (12, 9, 120),
            (9, 7, 84),
            (8, 3, 27),
            // Wide: the packing GEMM's.
            (256, 128, 128),
            (300, 130, 129),
        ] {
            let x: Vec<f32> = (0..rows * d_in).map(|i| ((i * 13) % 11) as f32 - 5.0).collect();
            let w: Vec<f32> = (0..d_in * d_out).map(|i| ((i * 7) % 9) as f32 * 0.25 - 1.0).collect();
            let mut xt = Vec::new();
            transpose_into(&x, rows, d_in, &mut xt);
            // The GEMM for the wide shapes, on one thread and two.
            let gemm = gemm_for(d_in, d_out, 1 + (d_out % 2));
            // `x @ w` as `x @ (w^T)^T`, the backward's product through a weight.
            let (mut w_t, mut scratch) = (Vec::new(), Vec::new());
            transpose_into(&w, d_in, d_out, &mut w_t);
            let mut out = vec![f32::NAN; rows * d_out];
            product_bt(rows, d_in, d_out, &x, &w_t, &mut scratch, &mut out, gemm);
            for r in 0..rows {
                for j in 0..d_out {
                    let want: f32 = (0..d_in).map(|k| x[r * d_in + k] * w[k * d_out + j]).sum();
                    assert_eq!(out[r * d_out + j], want, "{rows}x{d_in}x{d_out} through w^T at ({r}, {j})");
                }
            }
            for (a, strides) in [(&x, (d_in, 1)), (&xt, (1, rows))] {
                let mut out = vec![f32::NAN; rows * d_out];
                product(rows, d_in, d_out, a, strides, &w, &mut out, gemm);
                for r in 0..rows {
                    for j in 0..d_out {
                        let want: f32 = (0..d_in).map(|k| x[r * d_in + k] * w[k * d_out + j]).sum();
                        assert_eq!(out[r * d_out + j], want, "{rows}x{d_in}x{d_out} {strides:?} at ({r}, {j})");
                    }
                }
            }
        }
    }

    #[test]
    fn the_tiled_transpose_is_the_transpose() {
        for (rows, cols) in [(8, 8), (120, 84), (84, 2), (2, 84), (17, 23), (64, 64), (1, 9), (9, 1), (0, 3)] {
            let m: Vec<f32> = (0..rows * cols).map(|i| i as f32).collect();
            let mut t = vec![f32::NAN; 3];
            transpose_into(&m, rows, cols, &mut t);
            assert_eq!(t.len(), rows * cols);
            for r in 0..rows {
                for c in 0..cols {
                    assert_eq!(t[c * rows + r], m[r * cols + c], "{rows}x{cols} at ({r}, {c})");
                }
            }
        }
    }

    #[test]
    fn write_params_then_read_params_is_the_identity() {
        let device = Device::flex().autodiff();
        let mlp = seeded(1, &device, |d| Mlp::new(4, &[8], 2, 1.0, d));
        let (flat, shapes) = read_params(&mlp).unwrap();
        assert_eq!(shapes, vec![vec![4, 8], vec![8], vec![8, 2], vec![2]]);
        let moved: Vec<f32> = flat.iter().map(|v| v * 2.0 + 1.0).collect();
        let ids: Vec<_> = mlp.layers.iter().map(|l| l.weight.id).collect();
        let mlp = write_params(mlp, &moved);
        assert_eq!(read_params(&mlp).unwrap().0, moved);
        assert_eq!(mlp.layers.iter().map(|l| l.weight.id).collect::<Vec<_>>(), ids, "ids kept");
        assert!(mlp.layers[0].weight.val().is_require_grad(), "still trainable");
    }

    #[test]
    fn a_layer_without_a_bias_is_refused() {
        let device = Device::flex();
        let mut mlp = Mlp::relu(5, &[8], 3, &device);
        assert!(MlpLayout::of(&mlp).is_ok());
        mlp.layers[1].bias = None;
        let e = MlpLayout::of(&mlp).unwrap_err().to_string();
        assert!(e.contains("layer 1") && e.contains("bias"), "{e}");
    }
}
