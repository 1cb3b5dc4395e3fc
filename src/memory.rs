//! Memory a command is about to allocate, checked before it allocates: a size that comes from a
//! flag or a file (environments × observations, grid cells, targets) is estimated first and
//! refused with the figure and the limit, rather than aborting the process when the allocator
//! fails.

/// The most memory one allocation plan may take (bytes): the machine's physical memory
/// (`MemTotal` of `/proc/meminfo`) or the process's address-space limit (`ulimit -v`), whichever
/// is smaller; 8 GiB where neither can be read.
pub fn memory_limit_bytes() -> u64 {
    let total = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| field_kib(&t, "MemTotal:"))
        .map(|kib| kib.saturating_mul(1024));
    let address_space = std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|t| address_space_limit(&t));
    match (total, address_space) {
        (Some(t), Some(a)) => t.min(a),
        (Some(t), None) => t,
        (None, Some(a)) => a,
        (None, None) => 8 << 30,
    }
}

/// Refuses a plan that needs `bytes` (an estimate of its largest allocations) beyond
/// [`memory_limit_bytes`]; `what` names the flags or the input that size it.
pub fn ensure_fits(what: &str, bytes: f64) -> anyhow::Result<()> {
    let limit = memory_limit_bytes();
    anyhow::ensure!(
        bytes.is_finite() && bytes <= limit as f64,
        "{what}: needs about {} of memory, more than this machine allows ({}: physical memory or `ulimit -v`)",
        gib(bytes),
        gib(limit as f64)
    );
    Ok(())
}

/// `bytes` as GiB with two decimals.
fn gib(bytes: f64) -> String {
    format!("{:.2} GiB", bytes / f64::from(1u32 << 30))
}

/// The kB figure of `key` in a `/proc/meminfo` text.
fn field_kib(text: &str, key: &str) -> Option<u64> {
    text.lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse().ok())
}

/// The soft "Max address space" of a `/proc/self/limits` text (bytes), if limited.
fn address_space_limit(text: &str) -> Option<u64> {
    text.lines()
        .find_map(|l| l.strip_prefix("Max address space"))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse().ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_limits_are_read_from_proc_texts() {
        assert_eq!(
            field_kib("MemFree: 5 kB\nMemTotal:  16384 kB\n", "MemTotal:"),
            Some(16384)
        );
        let limits = "Limit  Soft Limit  Hard Limit  Units\nMax address space         4294967296           unlimited            bytes\n";
        assert_eq!(address_space_limit(limits), Some(4 << 30));
        let unlimited =
            "Max address space         unlimited            unlimited            bytes\n";
        assert_eq!(address_space_limit(unlimited), None);
    }

    #[test]
    fn a_plan_beyond_the_limit_is_refused_naming_its_flags() {
        assert!(ensure_fits("--small", 1e6).is_ok());
        let e = ensure_fits("--envs-per-label", 1e30)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("--envs-per-label: needs about"), "{e}");
        assert!(ensure_fits("--x", f64::NAN).is_err());
    }
}
