//! The process's memory as Linux reports it (`/proc`): for the render summary, the
//! memory-limit check and benchmarks. Every probe returns `None` where the figure is not
//! available (another OS, or no `/proc`).

/// Resident memory of this process in bytes (Linux `VmRSS`), if known.
pub fn resident_memory() -> Option<u64> {
    proc_status_kib("VmRSS:").map(|k| k * 1024)
}

/// Peak resident memory of this process in bytes (Linux `VmHWM`), if known.
pub fn peak_memory() -> Option<u64> {
    proc_status_kib("VmHWM:").map(|k| k * 1024)
}

/// Memory available to new allocations (Linux `MemAvailable`), if known.
pub fn available_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    line.split_whitespace()
        .nth(1)?
        .parse::<u64>()
        .ok()
        .map(|k| k * 1024)
}

fn proc_status_kib(key: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(key))?;
    line.split_whitespace().nth(1)?.parse().ok()
}
