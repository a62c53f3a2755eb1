//! This process's memory: resident memory from `/proc`, and the heap in use from the
//! allocator.
//!
//! Everything that links this crate allocates with jemalloc. Measured with 50 robots
//! and one leave and return every 3 s (`sim-mesh soak`, 3 min, no recording), glibc's
//! malloc let the resident memory grow by 15.5 MiB after the warm-up, jemalloc by
//! 3.1 MiB: zenoh frees what a departed peer used, but glibc's per-thread arenas keep
//! the freed pages (docs/reliability.md). jemalloc also counts the bytes in use, so a
//! soak can tell memory held by live objects from memory the allocator keeps.

#[global_allocator]
static ALLOCATOR: tikv_jemallocator::Jemalloc = tikv_jemallocator::Jemalloc;

/// A memory figure of this process from /proc/self/status (`VmHWM:`, `VmRSS:`), MiB;
/// 0 where /proc is not there.
fn status_mib(field: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix(field)?.split_whitespace().next()?.parse::<f64>().ok())
        })
        .map_or(0.0, |kib| kib / 1024.0)
}

/// This process's peak resident memory (VmHWM), MiB.
pub fn peak_rss_mib() -> f64 {
    status_mib("VmHWM:")
}

/// This process's resident memory now (VmRSS), MiB.
pub fn rss_mib() -> f64 {
    status_mib("VmRSS:")
}

/// The bytes the program holds in live allocations now, MiB (jemalloc's
/// `stats.allocated`); `None` if the allocator cannot say.
pub fn heap_in_use_mib() -> Option<f64> {
    tikv_jemalloc_ctl::epoch::advance().ok()?;
    let bytes = tikv_jemalloc_ctl::stats::allocated::read().ok()?;
    Some(bytes as f64 / (1024.0 * 1024.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_heap_in_use_follows_an_allocation() {
        let before = heap_in_use_mib().unwrap();
        let block = std::hint::black_box(vec![1u8; 64 << 20]);
        let during = heap_in_use_mib().unwrap();
        assert!(during - before >= 63.0, "{before} -> {during} MiB");
        drop(block);
        let after = heap_in_use_mib().unwrap();
        assert!(during - after >= 63.0, "{during} -> {after} MiB");
        assert!(rss_mib() > 0.0 && peak_rss_mib() >= rss_mib());
    }
}
