//! The convolutions of a CPU learner as one burn op with its own backward (a backend
//! extension on flex): the same function as `select` of the unfold indices + `matmul` +
//! scale + bias + ReLU, computed a few frame stacks at a time with their patches in a
//! per-thread buffer, so the patch matrix (59 MB for the first layer at batch 256) is never built,
//! gathered element by element, zeroed or scattered back; forward and backward are small
//! `gemm` calls on cache-resident tiles. The ReLU is applied, and its mask applied to the
//! incoming gradient, inside the same tiles: as separate burn ops they were two more passes
//! over the layer's output on one thread. Deterministic: every tile's weight gradient is
//! its own partial, summed in tile order (the same sums whatever the thread count).
#![allow(clippy::too_many_arguments)]

use super::ConvSpec;
use super::host::{TILE_STACKS, gather_runs, gemm_strided, par_zeroed};
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Flex, backend_extension};
use burn::prelude::*;
use rayon::prelude::*;

#[backend_extension(Autodiff, Flex)]
pub trait ConvOps: burn::backend::Backend {
    /// `x [b, c_in * hw * hw]` (NCHW maps if `nchw`, else NHWC), `w [c_in * k * k, c_out]`
    /// (rows in `(ch, ky, kx)` order), `bias [c_out]` -> `[b, o * o * c_out]` NHWC:
    /// `relu(scale * patches @ w + bias)`, with burn's ReLU (NaN kept).
    fn unfold_conv_relu(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        c_in: usize,
        hw: usize,
        k: usize,
        s: usize,
        c_out: usize,
        nchw: bool,
        scale: f32,
    ) -> FloatTensor<Self>;
}

/// How one layer's patches are read: runs of `run` consecutive input floats, per output
/// position the start of each run; `perm[host row] = burn row` of the weight.
struct Plan {
    spec: ConvSpec,
    starts: Vec<u32>,
    run: usize,
    perm: Vec<usize>,
    in_len: usize,
    positions: usize,
    ckk: usize,
}

impl Plan {
    fn new(spec: ConvSpec, nchw: bool) -> Self {
        let (starts, run, perm) = super::host::runs(spec, nchw);
        let o = spec.out_hw();
        Plan {
            spec,
            starts,
            run,
            perm,
            in_len: spec.c_in * spec.hw * spec.hw,
            positions: o * o,
            ckk: spec.c_in * spec.k * spec.k,
        }
    }

    /// The patches of the stacks in `x` into `dst` `[stacks * positions, ckk]`.
    fn gather(&self, x: &[f32], dst: &mut Vec<f32>) {
        gather_runs(x, self.in_len, &self.starts, self.run, dst);
    }

    /// `dx` (`m` stacks) += the patches' gradient `dp` `[m * positions, ckk]` put back.
    fn scatter(&self, dp: &[f32], dx: &mut [f32]) {
        for (j, d) in dp.chunks_exact(self.positions * self.ckk).enumerate() {
            let map = &mut dx[j * self.in_len..(j + 1) * self.in_len];
            for (d, &at) in d.chunks_exact(self.run).zip(&self.starts) {
                for (t, v) in map[at as usize..at as usize + self.run].iter_mut().zip(d) {
                    *t += v;
                }
            }
        }
    }

    /// Weight rows from burn's order into the patches' order.
    fn to_host(&self, w: &[f32]) -> Vec<f32> {
        let n = self.spec.c_out;
        let mut out = vec![0.0; w.len()];
        for (h, &b) in self.perm.iter().enumerate() {
            out[h * n..(h + 1) * n].copy_from_slice(&w[b * n..(b + 1) * n]);
        }
        out
    }

    /// And back.
    fn to_burn(&self, w: &[f32]) -> Vec<f32> {
        let n = self.spec.c_out;
        let mut out = vec![0.0; w.len()];
        for (h, &b) in self.perm.iter().enumerate() {
            out[b * n..(b + 1) * n].copy_from_slice(&w[h * n..(h + 1) * n]);
        }
        out
    }
}

fn floats(t: &FlexTensor) -> Vec<f32> {
    // The op's tensors are f32 by construction (flex's float tensors): anything else is a bug.
    t.to_contiguous().as_slice::<f32>().map(<[f32]>::to_vec).expect("unfold_conv_relu: a float tensor that is not f32")
}

fn tensor(v: Vec<f32>, shape: [usize; 2]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(v, shape))
}

fn forward(plan: &Plan, x: &FlexTensor, w: &FlexTensor, bias: &FlexTensor, scale: f32) -> FlexTensor {
    let x = x.to_contiguous();
    let x = x.as_slice::<f32>().expect("unfold_conv: f32 input");
    let b = x.len() / plan.in_len;
    let (wh, bias) = (plan.to_host(&floats(w)), floats(bias));
    let n = plan.spec.c_out;
    let per_out = plan.positions * n;
    let mut out = par_zeroed(b * per_out);
    out.par_chunks_mut(TILE_STACKS * per_out).zip(x.par_chunks(TILE_STACKS * plan.in_len)).for_each_init(
        Vec::new,
        |patches, (out, x)| {
            plan.gather(x, patches);
            let rows = out.len() / n;
            gemm_strided(rows, plan.ckk, n, patches, (plan.ckk, 1), &wh, (n, 1), out, false, scale);
            for row in out.chunks_exact_mut(n) {
                for (v, &bv) in row.iter_mut().zip(&bias) {
                    *v = relu(*v + bv);
                }
            }
        },
    );
    tensor(out, [b, per_out])
}

/// burn's ReLU on flex: NaN passes, everything not above zero becomes 0.
fn relu(v: f32) -> f32 {
    if v.is_nan() || v > 0.0 { v } else { 0.0 }
}

/// Gradients of x (if asked), w and the bias from the gradient `dy` of the op's output `out`
/// (the ReLU's mask is `out`'s: burn's `relu_backward`).
fn backward(
    plan: &Plan,
    x: &FlexTensor,
    w: &FlexTensor,
    out: &FlexTensor,
    dy: &FlexTensor,
    scale: f32,
    want_x: bool,
) -> (Option<FlexTensor>, FlexTensor, FlexTensor) {
    let x = x.to_contiguous();
    let x = x.as_slice::<f32>().expect("unfold_conv: f32 input");
    let (out, dy) = (out.to_contiguous(), dy.to_contiguous());
    let out = out.as_slice::<f32>().expect("unfold_conv: f32 output");
    let dy = dy.as_slice::<f32>().expect("unfold_conv: f32 gradient");
    let b = x.len() / plan.in_len;
    let n = plan.spec.c_out;
    let per_out = plan.positions * n;
    let wh = plan.to_host(&floats(w));
    let tiles = b.div_ceil(TILE_STACKS);
    let wlen = plan.ckk * n;
    // Per tile: its weight gradient and bias gradient partials, and its stacks' dx.
    let mut dw_parts = par_zeroed(tiles * wlen);
    let mut db_parts = vec![0.0f32; tiles * n];
    let mut dx = if want_x { par_zeroed(x.len()) } else { Vec::new() };
    let mut dx_tiles: Vec<&mut [f32]> = if want_x {
        dx.chunks_mut(TILE_STACKS * plan.in_len).collect()
    } else {
        (0..tiles).map(|_| &mut [][..]).collect()
    };
    dw_parts
        .par_chunks_mut(wlen)
        .zip(db_parts.par_chunks_mut(n))
        .zip(dx_tiles.par_iter_mut())
        .zip(x.par_chunks(TILE_STACKS * plan.in_len))
        .zip(dy.par_chunks(TILE_STACKS * per_out).zip(out.par_chunks(TILE_STACKS * per_out)))
        .for_each_init(
            || (Vec::new(), Vec::new(), Vec::new()),
            |(patches, dp, dym), ((((dw, db), dx), x), (dy, out))| {
                // The ReLU's backward: the gradient where the output is above zero (or NaN).
                dym.clear();
                dym.extend(dy.iter().zip(out).map(|(&g, &o)| if o.is_nan() || o > 0.0 { g } else { 0.0 }));
                let dy = &dym[..];
                plan.gather(x, patches);
                let rows = dy.len() / n;
                // dW = scale * patches^T @ dy.
                gemm_strided(plan.ckk, rows, n, patches, (1, plan.ckk), dy, (n, 1), dw, false, scale);
                for row in dy.chunks_exact(n) {
                    for (d, &g) in db.iter_mut().zip(row) {
                        *d += g;
                    }
                }
                if want_x {
                    // dpatches = scale * dy @ W^T, put back into the stacks' maps.
                    dp.resize(rows * plan.ckk, 0.0);
                    gemm_strided(rows, n, plan.ckk, dy, (n, 1), &wh, (1, n), dp, false, scale);
                    plan.scatter(dp, dx);
                }
            },
        );
    drop(dx_tiles);
    // The tiles' partials summed in tile order for every element (columns split across the
    // threads; the same sums as one thread's).
    let mut dw = vec![0.0f32; wlen];
    dw.par_chunks_mut(4096).enumerate().for_each(|(c, dw)| {
        for part in dw_parts.chunks_exact(wlen) {
            for (d, &p) in dw.iter_mut().zip(&part[c * 4096..]) {
                *d += p;
            }
        }
    });
    let mut db = vec![0.0f32; n];
    for part in db_parts.chunks_exact(n) {
        for (d, &p) in db.iter_mut().zip(part) {
            *d += p;
        }
    }
    let dx = want_x.then(|| tensor(dx, [b, plan.in_len]));
    (dx, tensor(plan.to_burn(&dw), [plan.ckk, n]), FlexTensor::from_data(TensorData::new(db, [n])))
}

fn plan(c_in: usize, hw: usize, k: usize, s: usize, c_out: usize, nchw: bool) -> Plan {
    Plan::new(ConvSpec { c_in, hw, k, s, c_out }, nchw)
}

impl ConvOps for Flex {
    fn unfold_conv_relu(
        x: FlexTensor,
        w: FlexTensor,
        bias: FlexTensor,
        c_in: usize,
        hw: usize,
        k: usize,
        s: usize,
        c_out: usize,
        nchw: bool,
        scale: f32,
    ) -> FlexTensor {
        forward(&plan(c_in, hw, k, s, c_out, nchw), &x, &w, &bias, scale)
    }
}

#[derive(Debug)]
struct UnfoldConvBackward {
    spec: (usize, usize, usize, usize, usize, bool, f32),
}

impl Backward<Flex, 3> for UnfoldConvBackward {
    type State = (FlexTensor, FlexTensor, FlexTensor);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let [node_x, node_w, node_b] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node);
        let (x, w, out) = ops.state;
        let (c_in, hw, k, s, c_out, nchw, scale) = self.spec;
        let p = plan(c_in, hw, k, s, c_out, nchw);
        let (dx, dw, db) = backward(&p, &x, &w, &out, &dy, scale, node_x.is_some());
        if let (Some(node), Some(dx)) = (node_x, dx) {
            grads.register::<Flex>(node.id, dx);
        }
        if let Some(node) = node_w {
            grads.register::<Flex>(node.id, dw);
        }
        if let Some(node) = node_b {
            grads.register::<Flex>(node.id, db);
        }
    }
}

impl<C: CheckpointStrategy> ConvOps for Autodiff<Flex, C> {
    fn unfold_conv_relu(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        c_in: usize,
        hw: usize,
        k: usize,
        s: usize,
        c_out: usize,
        nchw: bool,
        scale: f32,
    ) -> FloatTensor<Self> {
        let spec = (c_in, hw, k, s, c_out, nchw, scale);
        let p = plan(c_in, hw, k, s, c_out, nchw);
        let op = UnfoldConvBackward { spec };
        match op.prepare::<C>([x.node(), w.node(), bias.node()]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (xp, wp) = (x.primitive().clone(), w.primitive().clone());
                let out = forward(&p, &xp, &wp, bias.primitive(), scale);
                prep.finish((xp, wp, out.clone()), out)
            }
            OpsKind::UnTracked(prep) => prep.finish(forward(&p, x.primitive(), w.primitive(), bias.primitive(), scale)),
        }
    }
}

/// [`ConvOps::unfold_conv_relu`] on burn tensors (flex devices only).
pub(super) fn unfold_conv_relu(
    x: Tensor<2>,
    w: Tensor<2>,
    bias: Tensor<1>,
    spec: ConvSpec,
    nchw: bool,
    scale: f32,
) -> Tensor<2> {
    let ConvSpec { c_in, hw, k, s, c_out } = spec;
    Tensor::from_dispatch(<burn::backend::Dispatch as ConvOps>::unfold_conv_relu(
        x.into_dispatch(),
        w.into_dispatch(),
        bias.into_dispatch(),
        c_in,
        hw,
        k,
        s,
        c_out,
        nchw,
        scale,
    ))
}
