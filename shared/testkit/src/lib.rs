//! Dev-only helpers shared by remora's multi-process tests and benchmarks (a
//! `[dev-dependencies]` entry, never a dependency of a library or a binary).
//!
//! ```text
//! process::{Service, namespace, WATCHDOG}   the real binary in a namespace of its own: stderr
//!                                           lines, SIGTERM stop, a watchdog that SIGKILLs it
//! bench::{CountingAllocator, Distribution}  heap allocations counted by a global allocator;
//!                                           p50 / p99 / max of timed samples
//! rng::Rng                                  deterministic uniform and normal draws
//! free_udp_port                             a free UDP port on 127.0.0.1
//! ```

pub mod bench;
pub mod process;
pub mod rng;

pub use process::{Service, WATCHDOG, namespace};
pub use rng::Rng;

/// A free UDP port on 127.0.0.1 (bound, then released for the test to use).
pub fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("binding an ephemeral UDP port on 127.0.0.1")
        .port()
}
