//! Large host allocations are sized before they are made: a batch, a replay buffer or a
//! benchmark's buffers that cannot fit are refused with the bytes needed and the memory
//! available, instead of allocating until the kernel kills the process.

use crate::error::{Error, Result};

/// Bytes of memory the system can still hand out (Linux: `MemAvailable` of `/proc/meminfo`);
/// `None` where that is unknown.
pub fn available_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib.saturating_mul(1024))
}

/// `12.3 GiB`, `512.0 MiB`.
pub fn human(bytes: u128) -> String {
    let b = bytes as f64;
    if b >= (1u64 << 30) as f64 {
        format!("{:.1} GiB", b / (1u64 << 30) as f64)
    } else {
        format!("{:.1} MiB", b / (1u64 << 20) as f64)
    }
}

/// Refuse an allocation of `bytes` for `what` (named by the config `field` that sizes it)
/// unless it fits in the memory available now (and in the address space).
pub fn check_host_bytes(field: &str, what: &str, bytes: u128) -> Result<()> {
    let limit = available_bytes().map_or(isize::MAX as u128, |a| a as u128);
    if bytes > limit.min(isize::MAX as u128) {
        return Err(Error::invalid(
            field,
            format!("{what} needs {} of host memory; {} are available", human(bytes), human(limit)),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_allocation_past_the_available_memory_is_refused_with_both_sizes() {
        let e = check_host_bytes("num_envs", "100000000000 pixel instances", 1 << 50).unwrap_err().to_string();
        assert!(e.contains("num_envs") && e.contains("1048576.0 GiB") && e.contains("available"), "{e}");
        assert!(check_host_bytes("num_envs", "a small batch", 1 << 20).is_ok());
    }
}
