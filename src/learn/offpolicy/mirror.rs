//! The replay buffer's frames on the learner's device: a copy of the host frame ring as burn
//! integer tensors (each 64x64 u8 frame packed into 1024 i32 words, so a frame takes its 4 KiB
//! there too), kept up to date one batch step at a time (the frames that step added, one
//! upload), and read by gathering the sampled stacks' frames on the device and unpacking them
//! into the `[b, 4 * 64 * 64]` float tensors the CNN takes. An update then uploads only its
//! frame indices (8 per sample) instead of two float stacks per sample (128 KiB each).
//!
//! The ring is split into tensors of at most [`CHUNK_BYTES`], and no larger than the device lets
//! one storage buffer be (`learn::core::device::max_tensor_bytes`: 128 MiB on lavapipe); a gather takes each chunk's rows and puts them back in the
//! sample's order with one more gather. The values are the host sampler's exactly (bytes to
//! integers to floats), so a run on the device draws the same minibatches as on the host.

use burn::prelude::*;
use burn::tensor::{DType, IndexingUpdateOp, TensorCreationOptions};

/// i32 words per 64x64 u8 frame.
const WORDS: usize = 1024;
/// Bytes per chunk tensor at most.
const CHUNK_BYTES: usize = 256 << 20;

/// The frames of a replay buffer's ring on a device, row `r` being the host ring's frame `r`.
pub struct FrameMirror {
    device: Device,
    chunk_rows: usize,
    /// `None` only while a chunk is being updated (in place: burn writes a tensor it holds the
    /// only reference to without copying it).
    chunks: Vec<Option<Tensor<2, Int>>>,
}

impl FrameMirror {
    /// `rows` frames, zero, on `device` (its autodiff wrapper is dropped: nothing here is
    /// differentiated).
    pub fn new(rows: usize, device: &Device) -> Self {
        let most = crate::learn::core::device::max_tensor_bytes(device).unwrap_or(u64::MAX).min(CHUNK_BYTES as u64);
        Self::with_chunk_rows(rows, device, most as usize / (WORDS * 4))
    }

    /// As [`FrameMirror::new`], in chunks of `chunk_rows` frames (tests use small ones).
    pub fn with_chunk_rows(rows: usize, device: &Device, chunk_rows: usize) -> Self {
        let device = device.clone().without_autodiff();
        let chunk_rows = chunk_rows.max(1);
        let chunks = (0..rows.div_ceil(chunk_rows))
            .map(|c| {
                let len = chunk_rows.min(rows - c * chunk_rows);
                Some(Tensor::<2, Int>::zeros([len, WORDS], Self::options(&device)))
            })
            .collect();
        Self { device, chunk_rows, chunks }
    }

    fn options(device: &Device) -> TensorCreationOptions {
        TensorCreationOptions::new(device.clone()).with_dtype(DType::I32)
    }

    /// Bytes it takes on the device.
    pub fn bytes(rows: usize) -> u128 {
        (rows * WORDS * 4) as u128
    }

    /// Overwrite rows `rows` (distinct, each below the row count) with `frame(row)`, 4096
    /// bytes each.
    pub fn write<'a>(&mut self, rows: &[usize], frame: impl Fn(usize) -> &'a [u8]) {
        for (c, picked) in self.by_chunk(rows) {
            let mut words = Vec::with_capacity(picked.len() * WORDS);
            let mut at = Vec::with_capacity(picked.len());
            for &(_, row) in &picked {
                let f = frame(row);
                words.extend(f.chunks_exact(4).map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]])));
                at.push((row - c * self.chunk_rows) as i64);
            }
            let values =
                Tensor::<2, Int>::from_data(TensorData::new(words, [picked.len(), WORDS]), Self::options(&self.device));
            let idx = Tensor::<1, Int>::from_data(TensorData::new(at, [picked.len()]), &self.device);
            let t = self.chunks[c].take().expect("a chunk is only taken while it is updated");
            self.chunks[c] = Some(t.select_assign(0, idx, values, IndexingUpdateOp::Assign));
        }
    }

    /// Rows `rows` (repeats allowed, each below the row count) as `[rows.len(), 4096]` floats
    /// 0..255, in that order.
    pub fn gather(&self, rows: &[usize]) -> Tensor<2> {
        let groups = self.by_chunk(rows);
        let mut parts = Vec::with_capacity(groups.len());
        // Where each gathered row sits in the chunk-ordered concatenation.
        let mut place = vec![0i64; rows.len()];
        let mut next = 0;
        for (c, picked) in &groups {
            let at: Vec<i64> = picked.iter().map(|&(_, row)| (row - c * self.chunk_rows) as i64).collect();
            for &(j, _) in picked {
                place[j] = next;
                next += 1;
            }
            let idx = Tensor::<1, Int>::from_data(TensorData::new(at, [picked.len()]), &self.device);
            let chunk = self.chunks[*c].as_ref().expect("chunks are whole between updates");
            parts.push(chunk.clone().select(0, idx));
        }
        let mut words = Tensor::cat(parts, 0);
        if groups.len() > 1 {
            words = words.select(0, Tensor::<1, Int>::from_data(TensorData::new(place, [rows.len()]), &self.device));
        }
        // Byte `k` of word `w` is pixel `4 w + k` (little-endian packing).
        let bytes: Vec<Tensor<2, Int>> =
            (0..4).map(|k| words.clone().bitwise_right_shift_scalar(8 * k).bitwise_and_scalar(255)).collect();
        Tensor::stack::<3>(bytes, 2).reshape([rows.len(), 4 * WORDS]).float()
    }

    /// `(chunk, [(position in rows, row)])` for the chunks `rows` touch, in chunk order. The
    /// replay buffer's rows are ring positions, `(frame index % ring) * n + instance`: always
    /// below the row count.
    fn by_chunk(&self, rows: &[usize]) -> Vec<(usize, Vec<(usize, usize)>)> {
        let mut groups: Vec<Vec<(usize, usize)>> = vec![Vec::new(); self.chunks.len()];
        for (j, &row) in rows.iter().enumerate() {
            groups[row / self.chunk_rows].push((j, row));
        }
        groups.into_iter().enumerate().filter(|(_, g)| !g.is_empty()).collect()
    }
}
