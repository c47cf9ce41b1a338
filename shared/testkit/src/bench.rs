//! Benchmarks: heap allocations counted by a global allocator, and the distribution of timed
//! samples (p50 / p99 / max), which is what a benchmark reports rather than a mean.
//!
//! A bench target installs the allocator itself (a library cannot):
//!
//! ```ignore
//! use remora_testkit::bench::CountingAllocator;
//! #[global_allocator]
//! static GLOBAL: CountingAllocator = CountingAllocator;
//! let before = CountingAllocator::allocations();
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

/// The system allocator, counting every allocation (not the frees) in a process-wide counter.
pub struct CountingAllocator;

impl CountingAllocator {
    /// Allocations since the start of the process (only if this is the global allocator).
    pub fn allocations() -> u64 {
        ALLOCATIONS.load(Ordering::Relaxed)
    }
}

// SAFETY: every call is forwarded unchanged to `System`, which upholds the `GlobalAlloc`
// contract; the only addition is a relaxed atomic increment, which neither allocates nor
// touches the memory handed out.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's `layout` is passed on as received.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this `layout` (via `alloc` above).
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// p50 / p99 / max of a set of samples (in the samples' unit), nearest-rank quantiles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Distribution {
    /// Number of samples.
    pub n: usize,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest sample.
    pub max: f64,
}

impl Distribution {
    /// The distribution of `samples` (at least one).
    pub fn of(mut samples: Vec<f64>) -> Self {
        samples.sort_by(|a, b| a.total_cmp(b));
        let n = samples.len();
        let q = |p: f64| samples[((p * n as f64).ceil() as usize).clamp(1, n) - 1];
        Self {
            n,
            p50: q(0.5),
            p99: q(0.99),
            max: samples[n - 1],
        }
    }
}

/// Times `f` once per call, `n` calls: the wall time of each, in ns.
pub fn time_each(n: usize, mut f: impl FnMut(usize)) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let t0 = Instant::now();
            f(i);
            t0.elapsed().as_nanos() as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles() {
        // GIVEN 1..=100 shuffled WHEN summarised THEN p50 = 50, p99 = 99, max = 100
        let samples: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        let d = Distribution::of(samples);
        assert_eq!((d.n, d.p50, d.p99, d.max), (100, 50.0, 99.0, 100.0));
        // AND one sample is every quantile
        let d = Distribution::of(vec![7.0]);
        assert_eq!((d.n, d.p50, d.p99, d.max), (1, 7.0, 7.0, 7.0));
    }
}
