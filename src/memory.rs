//! The process's resident memory (Linux `/proc/self/status`): the peak the sidecar and the
//! bench report, and the memory log, a debug event of [`MEMORY_LOG`] at each step of a
//! render's set-up (scene, accel, upload), where the host's memory goes.

/// The tracing target of the memory log (`rayflow --log rayflow::memory=debug`).
pub const MEMORY_LOG: &str = "rayflow::memory";

fn status_kib(key: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(key))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Peak resident set size of this process (Linux `VmHWM`), bytes.
pub fn peak_rss_bytes() -> Option<u64> {
    status_kib("VmHWM:").map(|k| k * 1024)
}

/// Resident set size of this process now (Linux `VmRSS`), bytes.
pub fn rss_bytes() -> Option<u64> {
    status_kib("VmRSS:").map(|k| k * 1024)
}

/// One line of the memory log: the resident set now and its peak so far, after `step`.
pub fn log(step: &str) {
    if tracing::enabled!(target: MEMORY_LOG, tracing::Level::DEBUG) {
        let mib = |b: Option<u64>| b.map_or(f64::NAN, |b| b as f64 / (1 << 20) as f64);
        tracing::debug!(
            target: MEMORY_LOG,
            "after {step}: {:.0} MiB resident, peak {:.0} MiB",
            mib(rss_bytes()),
            mib(peak_rss_bytes())
        );
    }
}
