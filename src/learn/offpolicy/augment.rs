//! Image augmentation of replay minibatches: the random shift of DrQ (Kostrikov, Yarats and
//! Fergus 2020; DrQ-epsilon for DQN in Agarwal et al. 2021): each sampled frame stack is
//! padded by `pad` pixels repeating its border and cropped back to 64x64 at a random offset,
//! so the whole stack moves by one `(dy, dx)` in `[-pad, pad]^2`. Observations and next
//! observations are shifted independently; acting and evaluation see the frames as they are.
//!
//! One gather of the flat `[b, 4 * 64 * 64]` tensor on its own device, so a minibatch
//! gathered on a GPU learner's device stays there; its indices are built on the host and
//! uploaded (`b * 16384` of them per call).

use crate::learn::nets::PIXEL_OBS;
use burn::prelude::*;
use rand::RngExt;
use rand::rngs::StdRng;

use crate::render::{FRAME_SIDE as SIDE, STACK};

pub use crate::learn::config::dqn::MAX_SHIFT;

/// One `(dy, dx)` per sample, each in `[-pad, pad]`, from `rng`.
pub fn draw_shifts(b: usize, pad: usize, rng: &mut StdRng) -> Vec<(i32, i32)> {
    let p = pad as i32;
    (0..b).map(|_| (rng.random_range(-p..=p), rng.random_range(-p..=p))).collect()
}

/// `obs` `[b, 4 * 64 * 64]` with sample `j` read at `(y + dy_j, x + dx_j)`, the coordinates
/// clamped to the frame (the padding repeats the border).
pub fn shift(obs: Tensor<2>, shifts: &[(i32, i32)]) -> Tensor<2> {
    let [b, w] = obs.dims();
    assert!(w == PIXEL_OBS && b == shifts.len(), "shift: [{b}, {w}] for {} shifts", shifts.len());
    let last = SIDE as i32 - 1;
    let mut idx = Vec::with_capacity(b * PIXEL_OBS);
    for &(dy, dx) in shifts {
        for f in 0..STACK {
            for y in 0..SIDE as i32 {
                let row = (f * SIDE + (y + dy).clamp(0, last) as usize) * SIDE;
                idx.extend((0..SIDE as i32).map(|x| (row + (x + dx).clamp(0, last) as usize) as i64));
            }
        }
    }
    let device = obs.device();
    obs.gather(1, Tensor::<2, Int>::from_data(TensorData::new(idx, [b, PIXEL_OBS]), &device))
}

/// [`shift`] by shifts drawn with [`draw_shifts`]; `pad = 0` returns `obs` as it is.
pub fn random_shift(obs: Tensor<2>, pad: usize, rng: &mut StdRng) -> Tensor<2> {
    if pad == 0 {
        return obs;
    }
    let shifts = draw_shifts(obs.dims()[0], pad, rng);
    shift(obs, &shifts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A stack whose every pixel is distinct: frame `f`, row `y`, column `x` of sample `j`.
    fn value(j: usize, f: usize, y: usize, x: usize) -> f32 {
        ((j * 7 + f * 3 + y * 5 + x * 11) % 251) as f32 + 0.25 * (f as f32)
    }

    #[test]
    fn a_shift_moves_each_stack_by_its_own_offset_repeating_the_border() {
        let device = Device::flex();
        let shifts = [(0, 0), (4, -4), (-3, 2), (16, 16), (-16, 0)];
        let b = shifts.len();
        let mut v = Vec::with_capacity(b * PIXEL_OBS);
        for j in 0..b {
            for f in 0..STACK {
                for y in 0..SIDE {
                    v.extend((0..SIDE).map(|x| value(j, f, y, x)));
                }
            }
        }
        let obs = Tensor::<2>::from_data(TensorData::new(v, [b, PIXEL_OBS]), &device);
        let out = shift(obs, &shifts).into_data().try_to_vec::<f32>().unwrap();
        let clamp = |v: i32| v.clamp(0, SIDE as i32 - 1) as usize;
        for (j, &(dy, dx)) in shifts.iter().enumerate() {
            for f in 0..STACK {
                for y in 0..SIDE {
                    for x in 0..SIDE {
                        let got = out[j * PIXEL_OBS + (f * SIDE + y) * SIDE + x];
                        let want = value(j, f, clamp(y as i32 + dy), clamp(x as i32 + dx));
                        assert_eq!(got, want, "sample {j} shift ({dy}, {dx}) frame {f} at ({y}, {x})");
                    }
                }
            }
        }
        // The unshifted sample is unchanged, and a shifted one is not.
        assert_eq!(out[3 * SIDE + 5], value(0, 0, 3, 5));
        assert_ne!(out[PIXEL_OBS + 3 * SIDE + 5], value(1, 0, 3, 5));
    }

    #[test]
    fn shifts_cover_the_pad_range_and_follow_the_seed() {
        let draw = |seed| draw_shifts(2000, 4, &mut StdRng::seed_from_u64(seed));
        let a = draw(1);
        assert_eq!(a, draw(1));
        assert_ne!(a, draw(2));
        for k in -4..=4 {
            assert!(a.iter().any(|s| s.0 == k) && a.iter().any(|s| s.1 == k), "offset {k} never drawn");
        }
        assert!(a.iter().all(|&(y, x)| y.abs() <= 4 && x.abs() <= 4));
        let device = Device::flex();
        let obs = Tensor::<2>::ones([2, PIXEL_OBS], &device);
        let same = random_shift(obs.clone(), 0, &mut StdRng::seed_from_u64(1));
        assert_eq!(same.into_data(), obs.into_data());
    }
}
