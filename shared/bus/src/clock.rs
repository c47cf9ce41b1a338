//! The clock of every header stamp.

/// CLOCK_MONOTONIC of this host, ns (the same clock as Python's `time.monotonic_ns()` on Linux,
/// and the clock `std::time::Instant` reads, which cannot be converted to a number).
///
/// Services stamp samples with it; pure laws never call it: they receive `now` as an argument.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC exists on every Linux.
    #[allow(unsafe_code)]
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_MONOTONIC) failed");
    // tv_sec and tv_nsec are non-negative for CLOCK_MONOTONIC
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn now_is_monotonic_and_tracks_elapsed_time() {
        let a = now_ns();
        let start = std::time::Instant::now();
        std::thread::sleep(std::time::Duration::from_millis(2));
        let end = std::time::Instant::now();
        let b = now_ns();
        let elapsed = (end - start).as_nanos() as u64;
        assert!(b > a);
        // both read CLOCK_MONOTONIC: our interval contains the Instant interval
        assert!(b - a >= elapsed);
    }
}
