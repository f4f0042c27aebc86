//! One checkpoint file per run, for every algorithm: which algorithm and config wrote it,
//! the learner's state as JSON, its binary parts (weights, optimiser moments) by name, and a
//! CRC-32 of everything before it. Written atomically (a temp file, fsync, rename), so a run
//! stopped at any moment keeps its last complete checkpoint; read back only whole and
//! unchanged.
//!
//! ```text
//! "GPUGYMCK"  u32 format (2)  u64 header length  header JSON  part bytes...  u32 CRC-32
//! header = {"algorithm", "gpugym", "config" (the resolved TOML), "state", "parts": [[name, bytes]]}
//! ```

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

const MAGIC: &[u8; 8] = b"GPUGYMCK";
const FORMAT: u32 = 2;

/// What a learner saves and restores, besides what the generic layer adds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LearnerState {
    /// Counters and small state (JSON).
    pub state: serde_json::Value,
    /// Binary parts by name (`model`, `optim`, ...).
    pub parts: Vec<(String, Vec<u8>)>,
}

impl LearnerState {
    /// The part called `name`, or an error naming it and the file.
    pub fn part(&self, name: &str, path: &Path) -> Result<&[u8]> {
        self.parts.iter().find(|(n, _)| n == name).map(|(_, b)| &b[..]).ok_or_else(|| {
            Error::Config(format!("{}: the checkpoint has no `{name}` part (it has: {})", path.display(), self.names()))
        })
    }

    fn names(&self) -> String {
        self.parts.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>().join(", ")
    }
}

/// A whole checkpoint.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// The algorithm table that trained it (`ppo`).
    pub algorithm: String,
    /// The resolved config it was trained with (TOML).
    pub config: String,
    pub learner: LearnerState,
}

#[derive(Serialize, Deserialize)]
struct Header {
    algorithm: String,
    gpugym: String,
    config: String,
    state: serde_json::Value,
    parts: Vec<(String, u64)>,
}

impl Checkpoint {
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = Header {
            algorithm: self.algorithm.clone(),
            gpugym: env!("CARGO_PKG_VERSION").to_string(),
            config: self.config.clone(),
            state: self.learner.state.clone(),
            parts: self.learner.parts.iter().map(|(n, b)| (n.clone(), b.len() as u64)).collect(),
        };
        let json = serde_json::to_vec(&header).unwrap_or_default();
        let mut out = MAGIC.to_vec();
        out.extend_from_slice(&FORMAT.to_le_bytes());
        out.extend_from_slice(&(json.len() as u64).to_le_bytes());
        out.extend_from_slice(&json);
        for (_, b) in &self.learner.parts {
            out.extend_from_slice(b);
        }
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    /// Parse what [`Checkpoint::to_bytes`] wrote; a truncated, damaged or foreign file is an
    /// error naming `path`.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self> {
        let bad = |why: String| Error::Config(format!("{}: not a usable gpugym checkpoint: {why}", path.display()));
        if bytes.len() < 8 || &bytes[..8] != MAGIC {
            return Err(bad("wrong magic (not a checkpoint file)".into()));
        }
        let format = bytes.get(8..12).map(|b| u32::from_le_bytes(b.try_into().unwrap_or([0; 4])));
        match format {
            Some(FORMAT) => {}
            Some(v) if v < FORMAT && v > 0 => {
                return Err(bad(format!("format {v} from an older gpugym, which this version does not read")));
            }
            // Format 1 had no version word: its state JSON's length stands here.
            _ => return Err(bad("an older or unknown format, which this version does not read".into())),
        }
        if bytes.len() < 12 + 8 + 4 {
            return Err(bad("truncated".into()));
        }
        let (body, crc) = bytes.split_at(bytes.len() - 4);
        let want = u32::from_le_bytes(crc.try_into().unwrap_or([0; 4]));
        if crc32fast::hash(body) != want {
            return Err(bad("checksum mismatch: the file is damaged or truncated".into()));
        }
        let len = u64::from_le_bytes(body[12..20].try_into().unwrap_or([0; 8])) as usize;
        let json = body.get(20..20usize.saturating_add(len)).ok_or_else(|| bad("truncated header".into()))?;
        let header: Header = serde_json::from_slice(json).map_err(|e| bad(format!("header: {e}")))?;
        let mut at = 20 + len;
        let mut parts = Vec::with_capacity(header.parts.len());
        for (name, n) in header.parts {
            let end = at.checked_add(n as usize).filter(|&e| e <= body.len());
            let data = end.map(|e| &body[at..e]).ok_or_else(|| bad(format!("part `{name}` truncated")))?;
            parts.push((name, data.to_vec()));
            at += n as usize;
        }
        if at != body.len() {
            return Err(bad(format!("{} stray bytes after the parts", body.len() - at)));
        }
        Ok(Self {
            algorithm: header.algorithm,
            config: header.config,
            learner: LearnerState { state: header.state, parts },
        })
    }

    /// Read and check a checkpoint file.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_bytes(&bytes, path)
    }

    /// Write the checkpoint atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        write_atomic(path, &self.to_bytes())
    }
}

/// Write `bytes` to `path` atomically: a sibling temp file, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
    f.write_all(bytes).map_err(|e| Error::io(&tmp, e))?;
    f.sync_all().map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Checkpoint {
        Checkpoint {
            algorithm: "ppo".into(),
            config: "[env]\nenv = \"cartpole\"\n".into(),
            learner: LearnerState {
                state: serde_json::json!({"update": 3}),
                parts: vec![("model".into(), (0..200u8).collect()), ("optim".into(), vec![7; 33])],
            },
        }
    }

    #[test]
    fn checkpoints_round_trip_and_refuse_any_damage() {
        let path = Path::new("run/checkpoint.bin");
        let ck = sample();
        let bytes = ck.to_bytes();
        assert_eq!(Checkpoint::from_bytes(&bytes, path).unwrap(), ck);
        // Every single flipped byte, in the header, a part or the checksum, is caught.
        for i in (0..bytes.len()).step_by(7) {
            let mut b = bytes.clone();
            b[i] ^= 0x10;
            let e = Checkpoint::from_bytes(&b, path).expect_err("a flipped byte is refused").to_string();
            assert!(e.contains("run/checkpoint.bin"), "byte {i}: {e}");
        }
        let mut b = bytes.clone();
        b[bytes.len() / 2] ^= 1;
        let e = Checkpoint::from_bytes(&b, path).unwrap_err().to_string();
        assert!(e.contains("checksum"), "{e}");
        for cut in [0, 5, 12, 30, bytes.len() - 1] {
            assert!(Checkpoint::from_bytes(&bytes[..cut], path).is_err(), "cut at {cut}");
        }
        let e = ck.learner.part("critic", path).unwrap_err().to_string();
        assert!(e.contains("`critic`") && e.contains("model, optim"), "{e}");
    }
}
