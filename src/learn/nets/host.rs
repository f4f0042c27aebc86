//! A host copy of a pixel torso for inference on the CPU (rollouts, action selection,
//! evaluation): the same network as [`Cnn::forward`], but each convolution is one
//! patch gather (runs of consecutive floats) into a small per-thread buffer and one `gemm` call with the 1/255 scale,
//! the bias and the ReLU applied in place, a few frame stacks at a time on each core. burn's
//! CPU backend spends most of an inference batch outside its matrix products (a gather
//! into a fresh tens-of-MB tensor per layer, then a bias add, a ReLU and the copies between
//! them, each a full pass over memory); here the patches of a few stacks stay in cache.

use super::{CNN_FEATURES, Cnn, CnnArch, ConvSpec, PIXEL_OBS, bias_floats, floats};
use crate::error::Result;

use rayon::prelude::*;

/// Frame stacks per task: enough rows for the GEMMs of the small later layers (8 stacks:
/// 128-1800 rows), few enough that 16 stacks (a typical rollout step) keep both cores busy.
pub(super) const TILE_STACKS: usize = 8;

/// The most patch floats gathered before a product reads them (96 kB, well inside a core's
/// L2): the first two Nature layers one stack at a time, the third two. Gathering the
/// whole 8-stack tile first (1.8 MB for the first layer) made the product read its patches
/// back from L3.
const PATCH_FLOATS: usize = 24 * 1024;

struct HostConv {
    spec: ConvSpec,
    /// `[c_in * k * k, c_out]` row-major, its rows in the order of the patches below.
    w: Vec<f32>,
    b: Vec<f32>,
    /// A patch is runs of `run` consecutive input floats: per output position (row-major)
    /// the start of each of its runs in one input map. On the NCHW stack (first layer) a
    /// run is one kernel row of one channel (`k` floats, the burn layer's `(ch, ky, kx)`
    /// order); on the NHWC maps after it, one kernel row across every channel (`k * c_in`
    /// floats, `(ky, kx, ch)` order, the weight rows reordered to match).
    starts: Vec<u32>,
    run: usize,
    /// Applied to the product (the first layer's 1/255).
    scale: f32,
}

/// A layer's patches as runs of consecutive input floats (see [`HostConv`]): per output
/// position the start of each run, the run length, and `perm[patch row] = burn weight row`.
pub(super) fn runs(spec: ConvSpec, nchw: bool) -> (Vec<u32>, usize, Vec<usize>) {
    let ConvSpec { c_in: c, hw, k, s, .. } = spec;
    let o = spec.out_hw();
    let mut starts = Vec::new();
    for oy in 0..o {
        for ox in 0..o {
            if nchw {
                for ch in 0..c {
                    for ky in 0..k {
                        starts.push(((ch * hw + oy * s + ky) * hw + ox * s) as u32);
                    }
                }
            } else {
                for ky in 0..k {
                    starts.push((((oy * s + ky) * hw + ox * s) * c) as u32);
                }
            }
        }
    }
    if nchw {
        return (starts, k, (0..c * k * k).collect());
    }
    let mut perm = vec![0; c * k * k];
    for ch in 0..c {
        for ky in 0..k {
            for kx in 0..k {
                perm[(ky * k + kx) * c + ch] = (ch * k + ky) * k + kx;
            }
        }
    }
    (starts, k * c, perm)
}

impl HostConv {
    fn new(spec: ConvSpec, w: Vec<f32>, b: Vec<f32>, nchw: bool, scale: f32) -> Self {
        let (starts, run, perm) = runs(spec, nchw);
        let n = spec.c_out;
        let mut host = vec![0.0; w.len()];
        for (h, &from) in perm.iter().enumerate() {
            host[h * n..(h + 1) * n].copy_from_slice(&w[from * n..(from + 1) * n]);
        }
        Self { spec, w: host, b, starts, run, scale }
    }
}

/// See the module documentation. Built from a [`Cnn`] once per rollout (after the last
/// optimiser step); [`HostCnn::forward`] gives what [`Cnn::forward`] gives within float
/// rounding (the tests compare them for every architecture).
pub struct HostCnn {
    convs: Vec<HostConv>,
    /// `[flat, 512]`, its rows reordered to the NHWC order the last map is stored in (the
    /// burn layer reads PyTorch's NCHW flatten); the keypoint net's input as burn's.
    fc_w: Vec<f32>,
    fc_b: Vec<f32>,
    arch: CnnArch,
    /// Scalars after each stack, passed beside the features ([`Cnn::with_scalars`]).
    scalars: usize,
}

impl HostCnn {
    pub fn new(cnn: &Cnn) -> Result<Self> {
        let arch = cnn.arch;
        let specs = arch.convs();
        let convs = cnn
            .convs
            .iter()
            .zip(specs)
            .enumerate()
            .map(|(i, (l, &spec))| {
                let scale = if i == 0 { 1.0 / 255.0 } else { 1.0 };
                let w = floats(l.weight.val(), "a convolution's weights")?;
                Ok(HostConv::new(spec, w, bias_floats(l, spec.c_out, "a convolution's bias")?, i == 0, scale))
            })
            .collect::<Result<_>>()?;
        let fc = floats(cnn.fc.weight.val(), "the CNN's dense layer")?;
        let fc_w = match arch {
            CnnArch::Spatial => fc,
            _ => {
                // Row `(ch, pos)` of the NCHW flatten goes to row `(pos, ch)`.
                let last = specs[specs.len() - 1];
                let (c, p) = (last.c_out, last.out_hw() * last.out_hw());
                let mut w = vec![0.0; fc.len()];
                for ch in 0..c {
                    for pos in 0..p {
                        let (from, to) = ((ch * p + pos) * CNN_FEATURES, (pos * c + ch) * CNN_FEATURES);
                        w[to..to + CNN_FEATURES].copy_from_slice(&fc[from..from + CNN_FEATURES]);
                    }
                }
                w
            }
        };
        let fc_b = bias_floats(&cnn.fc, CNN_FEATURES, "the CNN's dense bias")?;
        Ok(Self { convs, fc_w, fc_b, arch, scalars: cnn.scalars() })
    }

    /// `[n, 4 * 64 * 64 + k]` flattened NCHW stacks (u8-valued floats), each followed by its
    /// `k` scalars -> `[n, 512 + k]` features and scalars.
    pub fn forward(&self, x: &[f32], n: usize) -> Vec<f32> {
        let k = self.scalars;
        if k == 0 {
            return self.forward_pixels(x, n);
        }
        let row = PIXEL_OBS + k;
        assert_eq!(x.len(), n * row, "host CNN input: {} floats for {n} stacks and {k} scalars each", x.len());
        let mut px = Vec::with_capacity(n * PIXEL_OBS);
        for r in x.chunks_exact(row) {
            px.extend_from_slice(&r[..PIXEL_OBS]);
        }
        let f = self.forward_pixels(&px, n);
        let mut out = Vec::with_capacity(n * (CNN_FEATURES + k));
        for (f, r) in f.chunks_exact(CNN_FEATURES).zip(x.chunks_exact(row)) {
            out.extend_from_slice(f);
            out.extend_from_slice(&r[PIXEL_OBS..]);
        }
        out
    }

    /// `[n, 4 * 64 * 64]` flattened NCHW stacks (u8-valued floats) -> `[n, 512]` features.
    fn forward_pixels(&self, x: &[f32], n: usize) -> Vec<f32> {
        assert_eq!(x.len(), n * PIXEL_OBS, "host CNN input: {} floats for {n} stacks", x.len());
        let width = self.fc_w.len() / CNN_FEATURES;
        // The convolutions a few stacks per task; the fully connected layer over the whole
        // batch at once (its 2 MB of weights read once, not once per task).
        let mut flat = vec![0.0f32; n * width];
        flat.par_chunks_mut(TILE_STACKS * width).zip(x.par_chunks(TILE_STACKS * PIXEL_OBS)).for_each_init(
            || (Vec::new(), Vec::new()),
            |(patches, maps), (flat, x)| self.stacks(x, flat, patches, maps),
        );
        let mut out = vec![0.0f32; n * CNN_FEATURES];
        // SAFETY: `flat` is `[n, width]`, `fc_w` `[width, 512]` and `out` `[n, 512]`, all
        // row-major and separate.
        unsafe {
            gemm::gemm(
                n,
                CNN_FEATURES,
                width,
                out.as_mut_ptr(),
                1,
                CNN_FEATURES as isize,
                false,
                flat.as_ptr(),
                1,
                width as isize,
                self.fc_w.as_ptr(),
                1,
                CNN_FEATURES as isize,
                1.0,
                1.0,
                false,
                false,
                false,
                gemm::Parallelism::Rayon(0),
            );
        }
        bias_relu(&mut out, &self.fc_b);
        out
    }

    /// A few stacks through the convolutions into `flat` (the fully connected layer's input),
    /// with the caller's scratch buffers.
    fn stacks(&self, x: &[f32], flat: &mut [f32], patches: &mut Vec<f32>, maps: &mut Vec<f32>) {
        let m = x.len() / PIXEL_OBS;
        let mut input: Vec<f32> = Vec::new();
        let mut in_len = PIXEL_OBS;
        for (i, l) in self.convs.iter().enumerate() {
            let src: &[f32] = if i == 0 { x } else { &input };
            let ckk = l.spec.c_in * l.spec.k * l.spec.k;
            let per_stack = l.starts.len() * l.run;
            let positions = per_stack / ckk;
            let n = l.spec.c_out;
            maps.resize(m * positions * n, 0.0);
            // A few stacks' patches at a time, so they are still in cache when the product
            // reads them (the first layer's are 230 kB per stack).
            let sub = (PATCH_FLOATS / per_stack).clamp(1, m);
            for (src, out) in src[..m * in_len].chunks(sub * in_len).zip(maps.chunks_mut(sub * positions * n)) {
                gather_runs(src, in_len, &l.starts, l.run, patches);
                gemm_rows(out.len() / n, ckk, n, patches, &l.w, out, l.scale);
                bias_relu(out, &l.b);
            }
            in_len = positions * l.spec.c_out;
            std::mem::swap(&mut input, maps);
        }
        match self.arch {
            CnnArch::Spatial => {
                let last = self.convs[self.convs.len() - 1].spec;
                flat.copy_from_slice(&keypoints(&input, m, last.out_hw(), last.c_out));
            }
            _ => flat.copy_from_slice(&input),
        }
    }
}

/// `len` zeros, written by all the threads (a fresh output of the training op is megabytes:
/// zeroed on the calling thread it left the others idle).
pub(crate) fn par_zeroed(len: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(len);
    v.spare_capacity_mut()[..len].par_chunks_mut(1 << 16).for_each(|c| c.fill(std::mem::MaybeUninit::new(0.0)));
    // SAFETY: the loop above wrote every element of the capacity's first `len`.
    unsafe { v.set_len(len) };
    v
}

/// The patches of the maps in `x` (each `in_len` floats) into `dst`: per map, for each run
/// start, `run` consecutive floats (see [`runs`]). Shared by the host copy and the
/// training op.
pub(super) fn gather_runs(x: &[f32], in_len: usize, starts: &[u32], run: usize, dst: &mut Vec<f32>) {
    let per_map = starts.len() * run;
    dst.resize(x.len() / in_len * per_map, 0.0);
    // The first layers' runs (one kernel row of one channel: 4 or 8 floats) as fixed-size
    // copies, one or two vector moves each: through `copy_from_slice` every one of them was
    // a `memcpy` call.
    match run {
        4 => gather_fixed::<4>(x, in_len, starts, dst),
        8 => gather_fixed::<8>(x, in_len, starts, dst),
        _ => {
            for (map, d) in x.chunks_exact(in_len).zip(dst.chunks_exact_mut(per_map)) {
                for (d, &at) in d.chunks_exact_mut(run).zip(starts) {
                    d.copy_from_slice(&map[at as usize..at as usize + run]);
                }
            }
        }
    }
}

/// [`gather_runs`] for runs of `R` floats.
fn gather_fixed<const R: usize>(x: &[f32], in_len: usize, starts: &[u32], dst: &mut [f32]) {
    for (map, d) in x.chunks_exact(in_len).zip(dst.chunks_exact_mut(starts.len() * R)) {
        for (d, &at) in d.as_chunks_mut::<R>().0.iter_mut().zip(starts) {
            let at = at as usize;
            let run: &[f32; R] = map[at..at + R].try_into().expect("a slice of R floats");
            *d = *run;
        }
    }
}

/// `dst [m, n] = scale * a [m, k] @ b [k, n]`, all row-major, on this thread.
fn gemm_rows(m: usize, k: usize, n: usize, a: &[f32], b: &[f32], dst: &mut [f32], scale: f32) {
    gemm_strided(m, k, n, a, (k, 1), b, (n, 1), dst, false, scale);
}

/// `dst [m, n] (row-major) = scale * a @ b (+ dst if read_dst)`, `a` `[m, k]` and `b`
/// `[k, n]` given by their (row, column) strides, on this thread.
#[allow(clippy::too_many_arguments)]
pub(super) fn gemm_strided(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    (a_rs, a_cs): (usize, usize),
    b: &[f32],
    (b_rs, b_cs): (usize, usize),
    dst: &mut [f32],
    read_dst: bool,
    scale: f32,
) {
    let last = |rows: usize, cols: usize, rs: usize, cs: usize| {
        if rows == 0 || cols == 0 { 0 } else { (rows - 1) * rs + (cols - 1) * cs + 1 }
    };
    assert!(a.len() >= last(m, k, a_rs, a_cs) && b.len() >= last(k, n, b_rs, b_cs) && dst.len() >= m * n);
    // SAFETY: every element the strides reach lies in its slice (asserted above), and `dst`
    // does not alias `a` or `b` (a `&mut` beside two `&`).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            read_dst,
            a.as_ptr(),
            a_cs as isize,
            a_rs as isize,
            b.as_ptr(),
            b_cs as isize,
            b_rs as isize,
            1.0,
            scale,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Rows of `x` (width `b.len()`) plus `b`, then the ReLU, in place.
fn bias_relu(x: &mut [f32], b: &[f32]) {
    for row in x.chunks_exact_mut(b.len()) {
        for (v, &bv) in row.iter_mut().zip(b) {
            *v = (*v + bv).max(0.0);
        }
    }
}

/// `m` NHWC maps `[o * o, c]` -> `[m, 2c]`: per map the softmax over its positions and the
/// expected x then y coordinate in [-1, 1] (the keypoint net's features, as
/// `spatial_softmax`).
fn keypoints(maps: &[f32], m: usize, o: usize, c: usize) -> Vec<f32> {
    let step = 2.0 / (o - 1) as f32;
    let mut out = vec![0.0f32; m * 2 * c];
    let mut e = vec![0.0f32; o * o];
    for j in 0..m {
        let map = &maps[j * o * o * c..(j + 1) * o * o * c];
        for ch in 0..c {
            let top = (0..o * o).map(|p| map[p * c + ch]).fold(f32::NEG_INFINITY, f32::max);
            let mut z = 0.0;
            for (p, ev) in e.iter_mut().enumerate() {
                *ev = (map[p * c + ch] - top).exp();
                z += *ev;
            }
            let (mut x, mut y) = (0.0, 0.0);
            for (p, &ev) in e.iter().enumerate() {
                x += ev / z * (-1.0 + step * (p % o) as f32);
                y += ev / z * (-1.0 + step * (p / o) as f32);
            }
            out[j * 2 * c + 2 * ch] = x;
            out[j * 2 * c + 2 * ch + 1] = y;
        }
    }
    out
}
