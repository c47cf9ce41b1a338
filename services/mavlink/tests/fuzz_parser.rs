//! Fuzzing the MAVLink receive path: every byte remora's bridge reads from the autopilot link
//! goes through [`FrameScanner`] (one datagram split into frames, CRC checked), the signature
//! check ([`SigningData::verify_signature`]), `MavMessage::parse` and [`Decoder::decode`]. This
//! test drives millions of generated inputs through exactly that path and checks that nothing
//! panics and that the path never touches the heap (a counting global allocator: zero
//! allocations and zero bytes of growth while the inputs run).
//!
//! Inputs, from a seeded xorshift generator (deterministic; cargo-fuzz needs nightly):
//! - random datagrams, half of them starting with the MAVLink 2 magic and a plausible header;
//! - random payloads for the message ids the decoder reads (and random ids), parsed, and when
//!   they parse, framed (valid CRC, sometimes signed) and run through the whole path, so that
//!   arbitrary field values (NaN, inf, huge, bad enums) reach the decoder;
//! - valid frames mutated: bit flips, truncation, a wrong key's signature, garbage before and
//!   after, several frames in one datagram.
//!
//! Run: `cargo test --release -p remora-mavlink --test fuzz_parser -- --nocapture`
//! (default 5 000 000 inputs, ~3 s on 2 cores); more: `REMORA_FUZZ_INPUTS=50000000` and another seed with
//! `REMORA_FUZZ_SEED=N`. It prints the count it ran and the path's counters.
#![allow(unsafe_code)] // the GlobalAlloc impl; only in this test binary

use mavlink::dialects::common::MavMessage;
use mavlink::{
    MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, SigningConfig, SigningData,
};
use remora_mavlink::datagram::FrameScanner;
use remora_mavlink::{Decoder, MavlinkParams};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicIsize, AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
static LIVE_BYTES: AtomicIsize = AtomicIsize::new(0);

thread_local! {
    /// Set on the thread that runs the receive path: only its allocations are counted, not the
    /// test harness's (libtest's main thread allocates when it prints "has been running for
    /// over 60 seconds" on a slow machine).
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

fn counted() -> bool {
    COUNTED.try_with(Cell::get).unwrap_or(false)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counted() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
            LIVE_BYTES.fetch_add(layout.size() as isize, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if counted() {
            LIVE_BYTES.fetch_sub(layout.size() as isize, Ordering::Relaxed);
        }
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if counted() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
            LIVE_BYTES.fetch_add(
                new_size as isize - layout.size() as isize,
                Ordering::Relaxed,
            );
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// xorshift64: deterministic, no dependency, no allocation.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn byte(&mut self) -> u8 {
        self.next() as u8
    }
}

/// Message ids the decoder reads, and a few others.
const IDS: [u32; 10] = [0, 1, 31, 32, 77, 245, 331, 82, 84, 149];

/// The receive path of the bridge on one datagram; returns the frames that reached the decoder.
struct Path {
    signing: SigningData,
    decoder: Decoder,
    raw: MAVLinkV2MessageRaw,
    now_ns: u64,
    frames: u64,
    verified: u64,
    parsed: u64,
    decoded: u64,
}

impl Path {
    fn datagram(&mut self, d: &[u8]) {
        let mut scanner = FrameScanner::new();
        while scanner.next_frame(d, &mut self.raw) {
            self.frames += 1;
            if !self.signing.verify_signature(&self.raw) {
                continue;
            }
            self.verified += 1;
            let Ok(msg) = MavMessage::parse(
                MavlinkVersion::V2,
                self.raw.message_id(),
                self.raw.payload(),
            ) else {
                continue;
            };
            self.parsed += 1;
            let header = MavHeader {
                system_id: self.raw.system_id(),
                component_id: self.raw.component_id(),
                sequence: self.raw.sequence(),
            };
            self.now_ns += 1_000_000;
            if self.decoder.decode(&header, &msg, self.now_ns).is_some() {
                self.decoded += 1;
            }
        }
        assert!(scanner.garbage_bytes <= d.len());
    }
}

fn inputs() -> u64 {
    std::env::var("REMORA_FUZZ_INPUTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5_000_000)
}

#[test]
fn the_receive_path_survives_millions_of_inputs_without_panic_or_allocation() {
    let n = inputs();
    let seed = std::env::var("REMORA_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0x5EED_F00D_u64)
        | 1;
    let key = [0x42u8; 32];
    // allow_unsigned = true: unsigned frames go on to the parser (the unsigned link's path);
    // signed frames are checked against the key.
    let mut path = Path {
        signing: SigningData::from_config(SigningConfig::new(key, 0, true, true)),
        decoder: Decoder::new(&MavlinkParams::default()),
        raw: MAVLinkV2MessageRaw::new(),
        now_ns: 1_000_000_000,
        frames: 0,
        verified: 0,
        parsed: 0,
        decoded: 0,
    };
    let good_signer = SigningData::from_config(SigningConfig::new(key, 0, true, false));
    let wrong_signer = SigningData::from_config(SigningConfig::new([7u8; 32], 0, true, false));
    let mut rng = Rng(seed);
    let mut buf = [0u8; 1024];
    let mut payload = [0u8; 255];
    let mut frame = MAVLinkV2MessageRaw::new();

    // Warm-up outside the measurement: the signing state's stream table gets its entry.
    let hb = MavMessage::default_message_from_id(0).expect("HEARTBEAT");
    frame.serialize_message_for_signing(
        MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        },
        &hb,
    );
    good_signer.sign_message(&mut frame);
    let len = frame.raw_bytes().len();
    buf[..len].copy_from_slice(frame.raw_bytes());
    path.datagram(&buf[..len]);

    COUNTED.with(|c| c.set(true));
    let allocs_before = ALLOCS.load(Ordering::Relaxed);
    let live_before = LIVE_BYTES.load(Ordering::Relaxed);
    for i in 0..n {
        let len = match i % 4 {
            // Random datagram, half with a plausible MAVLink 2 start.
            0 => {
                let len = rng.below(300);
                for b in &mut buf[..len] {
                    *b = rng.byte();
                }
                if len > 10 && rng.next() & 1 == 0 {
                    buf[0] = 0xFD;
                    buf[1] = rng.below(len.min(255)) as u8;
                    buf[2] &= 1;
                }
                len
            }
            // Random payload for a known id: parsed; framed when it parses.
            1 | 2 => {
                let id = if rng.below(8) == 0 {
                    rng.below(1 << 14) as u32
                } else {
                    IDS[rng.below(IDS.len())]
                };
                let plen = rng.below(256);
                for b in &mut payload[..plen] {
                    *b = rng.byte();
                }
                // Sprinkle NaN / inf bit patterns (f32, little endian) into the payload.
                if plen >= 8 && rng.next() & 1 == 0 {
                    let at = rng.below(plen - 4) & !3;
                    let pat: [u8; 4] = match rng.below(3) {
                        0 => f32::NAN.to_le_bytes(),
                        1 => f32::INFINITY.to_le_bytes(),
                        _ => f32::NEG_INFINITY.to_le_bytes(),
                    };
                    payload[at..at + 4].copy_from_slice(&pat);
                }
                let Ok(msg) = MavMessage::parse(MavlinkVersion::V2, id, &payload[..plen]) else {
                    continue;
                };
                let header = MavHeader {
                    system_id: if rng.below(8) == 0 {
                        rng.byte() as u32
                    } else {
                        1
                    },
                    component_id: if rng.below(8) == 0 { rng.byte() } else { 1 },
                    sequence: rng.byte(),
                };
                // (A fresh raw frame each time: the crate's serialize_message keeps the
                // previous frame's incompatibility flags.)
                frame = MAVLinkV2MessageRaw::new();
                match rng.below(4) {
                    // The right key only from the autopilot's own stream (1, 1): each new
                    // authenticated stream is one entry of the replay table, by design.
                    0 => {
                        let header = MavHeader {
                            system_id: 1,
                            component_id: 1,
                            ..header
                        };
                        frame.serialize_message_for_signing(header, &msg);
                        good_signer.sign_message(&mut frame);
                    }
                    1 => {
                        frame.serialize_message_for_signing(header, &msg);
                        wrong_signer.sign_message(&mut frame);
                    }
                    _ => frame.serialize_message(header, &msg),
                }
                let f = frame.raw_bytes();
                let pre = rng.below(4);
                for b in &mut buf[..pre] {
                    *b = rng.byte();
                }
                buf[pre..pre + f.len()].copy_from_slice(f);
                let mut len = pre + f.len();
                // Sometimes a second copy, a cut, or flipped bits.
                match rng.below(6) {
                    0 => {
                        buf[len..len + f.len()].copy_from_slice(f);
                        len += f.len();
                    }
                    1 => len = rng.below(len + 1),
                    2 => {
                        let at = rng.below(len);
                        buf[at] ^= 1 << rng.below(8);
                    }
                    _ => {}
                }
                len
            }
            // Several frames and garbage in one datagram, bytes shuffled a little.
            _ => {
                let mut len = 0;
                for _ in 0..1 + rng.below(4) {
                    let id = IDS[rng.below(IDS.len())];
                    let Some(msg) = MavMessage::default_message_from_id(id) else {
                        continue;
                    };
                    frame = MAVLinkV2MessageRaw::new();
                    frame.serialize_message(
                        MavHeader {
                            system_id: 1,
                            component_id: 1,
                            sequence: rng.byte(),
                        },
                        &msg,
                    );
                    let f = frame.raw_bytes();
                    if len + f.len() + 8 > buf.len() {
                        break;
                    }
                    buf[len..len + f.len()].copy_from_slice(f);
                    len += f.len();
                    for _ in 0..rng.below(8) {
                        buf[len] = rng.byte();
                        len += 1;
                    }
                }
                if len > 0 && rng.next() & 1 == 0 {
                    let a = rng.below(len);
                    let b = rng.below(len);
                    buf.swap(a, b);
                }
                len
            }
        };
        path.datagram(&buf[..len]);
    }
    let allocs = ALLOCS.load(Ordering::Relaxed) - allocs_before;
    let growth = LIVE_BYTES.load(Ordering::Relaxed) - live_before;
    COUNTED.with(|c| c.set(false));
    let c = path.decoder.counters();
    eprintln!(
        "fuzz_parser: {n} inputs (seed {seed:#x}): {} frames found, {} past the signature check, \
         {} parsed, {} decoded; decoder counters {c:?}; {allocs} allocations, {growth} bytes of \
         heap growth",
        path.frames, path.verified, path.parsed, path.decoded
    );
    assert_eq!(allocs, 0, "the receive path allocated");
    assert_eq!(growth, 0, "the heap grew");
    // The generator reached every stage, including decoded states.
    assert!(path.frames > n / 4 && path.parsed > n / 8 && path.decoded > n / 100);
}
