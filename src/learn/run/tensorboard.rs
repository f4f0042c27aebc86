//! TensorBoard event files beside `metrics.csv`, as CleanRL's runs have them:
//! `tensorboard --logdir runs` shows every run's scalars under the same keys.
//!
//! The format is small and stable, so it is written here rather than through a crate (the
//! Rust TensorBoard writers on crates.io are unmaintained and pull in protobuf 2 and an old
//! `image`): a file of TFRecord records, each `u64 length, u32 masked CRC-32C of the length,
//! the bytes, u32 masked CRC-32C of the bytes`, whose bytes are one serialized `Event`
//! protobuf. The first event carries `file_version = "brain.Event:2"`; each later one a
//! `step` and a `Summary` of `(tag, simple_value)` pairs.
//!
//! Field numbers (tensorflow/core/util/event.proto, summary.proto): `Event.wall_time = 1`
//! (double), `step = 2` (int64), `file_version = 3` (string), `summary = 5`;
//! `Summary.value = 1`; `Summary.Value.tag = 1` (string), `simple_value = 2` (float).

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// An open event file, appended to one event at a time.
pub struct EventWriter {
    path: PathBuf,
    file: std::fs::File,
}

impl EventWriter {
    /// A new event file in `dir`, named as TensorBoard's own writers name theirs
    /// (`events.out.tfevents.<unix seconds>.<host>.<pid>`; a resumed run adds a second file,
    /// TensorBoard reads them all), starting with the file-version event.
    pub fn create(dir: &Path) -> Result<Self> {
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .ok()
            .map(|h| h.trim().replace(['/', ' '], "_"))
            .filter(|h| !h.is_empty())
            .unwrap_or_else(|| "localhost".into());
        let path = dir.join(format!("events.out.tfevents.{}.{host}.{}", unix_seconds() as u64, std::process::id()));
        let file = std::fs::File::create(&path).map_err(|e| Error::io(&path, e))?;
        let mut w = Self { path, file };
        let mut event = Vec::new();
        field_double(&mut event, 1, unix_seconds());
        field_bytes(&mut event, 3, b"brain.Event:2");
        w.record(&event)?;
        Ok(w)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// One event at `step` holding every finite value (a NaN means "not measured in this
    /// iteration", as no episode ended: TensorBoard gets no point, as in CleanRL).
    pub fn scalars(&mut self, step: u64, values: &[(&str, f64)]) -> Result<()> {
        let mut summary = Vec::new();
        for &(tag, v) in values.iter().filter(|(_, v)| v.is_finite()) {
            let mut value = Vec::new();
            field_bytes(&mut value, 1, tag.as_bytes());
            key(&mut value, 2, 5);
            value.extend_from_slice(&(v as f32).to_le_bytes());
            field_bytes(&mut summary, 1, &value);
        }
        let mut event = Vec::new();
        field_double(&mut event, 1, unix_seconds());
        key(&mut event, 2, 0);
        varint(&mut event, step);
        field_bytes(&mut event, 5, &summary);
        self.record(&event)
    }

    fn record(&mut self, data: &[u8]) -> Result<()> {
        let len = (data.len() as u64).to_le_bytes();
        let mut rec = Vec::with_capacity(data.len() + 16);
        rec.extend_from_slice(&len);
        rec.extend_from_slice(&masked_crc(&len).to_le_bytes());
        rec.extend_from_slice(data);
        rec.extend_from_slice(&masked_crc(data).to_le_bytes());
        // One write per event: a run that stops leaves whole records behind it.
        self.file.write_all(&rec).map_err(|e| Error::io(&self.path, e))
    }
}

fn unix_seconds() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// TFRecord's checksum: CRC-32C, rotated right by 15 bits, plus a constant.
fn masked_crc(bytes: &[u8]) -> u32 {
    crc32c::crc32c(bytes).rotate_right(15).wrapping_add(0xa282_ead8)
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// A field key: the field number and the wire type (0 varint, 1 64-bit, 2 length-delimited,
/// 5 32-bit).
fn key(out: &mut Vec<u8>, field: u64, wire: u64) {
    varint(out, field << 3 | wire);
}

fn field_double(out: &mut Vec<u8>, field: u64, v: f64) {
    key(out, field, 1);
    out.extend_from_slice(&v.to_le_bytes());
}

fn field_bytes(out: &mut Vec<u8>, field: u64, bytes: &[u8]) {
    key(out, field, 2);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The records' framing and checksums, read back by hand (TensorBoard's own reader is
    /// run on a training run's files in tests/cli.rs).
    #[test]
    fn records_are_framed_and_checksummed_as_tfrecord() {
        // The CRC-32C check value of "123456789" (RFC 3720).
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        let dir = std::env::temp_dir().join(format!("gpugym-tb-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut w = EventWriter::create(&dir).unwrap();
        w.scalars(300, &[("charts/episodic_return", 12.5), ("losses/kl", f64::NAN)]).unwrap();
        let bytes = std::fs::read(w.path()).unwrap();
        let mut records = Vec::new();
        let mut at = 0;
        while at < bytes.len() {
            let len = u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
            let crc_len = u32::from_le_bytes(bytes[at + 8..at + 12].try_into().unwrap());
            assert_eq!(crc_len, masked_crc(&bytes[at..at + 8]));
            let data = &bytes[at + 12..at + 12 + len];
            let crc = u32::from_le_bytes(bytes[at + 12 + len..at + 16 + len].try_into().unwrap());
            assert_eq!(crc, masked_crc(data));
            records.push(data.to_vec());
            at += 16 + len;
        }
        assert_eq!(records.len(), 2);
        assert!(records[0].windows(13).any(|w| w == b"brain.Event:2"));
        let e = &records[1];
        // wall_time (9 bytes), then step 300 as a varint (0xac 0x02), then the summary.
        assert_eq!(&e[9..12], &[0x10, 0xac, 0x02]);
        assert!(e.windows(22).any(|w| w == b"charts/episodic_return"));
        assert!(e.windows(4).any(|w| w == 12.5f32.to_le_bytes()));
        assert!(!e.windows(9).any(|w| w == b"losses/kl"), "NaN values are left out");
        std::fs::remove_dir_all(&dir).ok();
    }
}
