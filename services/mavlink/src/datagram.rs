//! Splitting one UDP datagram into MAVLink 2 frames, pure and allocation-free.
//!
//! A datagram is parsed on its own: a frame never spans two datagrams, so a garbage datagram
//! that starts like a long frame cannot swallow the bytes of the real frames that follow it
//! (which a byte-stream reader over UDP does). Accepted: MAVLink 2 frames (magic 0xFD) whose
//! incompatibility flags are at most SIGNED, that fit in the datagram, and whose CRC (with the
//! message's CRC_EXTRA from the common dialect) is valid. Everything else is skipped one byte at
//! a time and counted.

use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkV2MessageRaw, consts};

/// MAVLink 2 start-of-frame marker.
pub const MAGIC_V2: u8 = 0xFD;

/// Where the scan of one datagram stands; [`FrameScanner::next_frame`] advances it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameScanner {
    offset: usize,
    /// Frames found so far in this datagram.
    pub frames: usize,
    /// Bytes that belonged to no valid frame so far.
    pub garbage_bytes: usize,
}

impl FrameScanner {
    /// A scanner at the start of a datagram.
    pub fn new() -> Self {
        Self::default()
    }

    /// The next valid frame of `datagram` from the current position, copied into `raw`;
    /// `false` when the datagram holds no further frame (the rest is counted as garbage).
    pub fn next_frame(&mut self, datagram: &[u8], raw: &mut MAVLinkV2MessageRaw) -> bool {
        while self.offset < datagram.len() {
            let rest = &datagram[self.offset..];
            if let Some(len) = frame_len(rest) {
                let buf = raw.as_mut_slice();
                buf.fill(0);
                buf[..len].copy_from_slice(&rest[..len]);
                if raw.has_valid_crc::<MavMessage>() {
                    self.offset += len;
                    self.frames += 1;
                    return true;
                }
            }
            self.offset += 1;
            self.garbage_bytes += 1;
        }
        false
    }
}

/// The length of the MAVLink 2 frame at the start of `bytes`, if it starts with the magic
/// byte, has no incompatibility flag but SIGNED, and fits in `bytes`.
fn frame_len(bytes: &[u8]) -> Option<usize> {
    if bytes.len() < 1 + consts::v2::MIN_HEADER_SIZE + consts::CHECKSUM_SIZE || bytes[0] != MAGIC_V2
    {
        return None;
    }
    let payload = usize::from(bytes[1]);
    let flags = bytes[2];
    if flags & !consts::v2::IFLAG_SIGNED != 0 {
        return None;
    }
    let signature = if flags & consts::v2::IFLAG_SIGNED != 0 {
        consts::v2::SIGNATURE_SIZE
    } else {
        0
    };
    let len = 1 + consts::v2::MIN_HEADER_SIZE + payload + consts::CHECKSUM_SIZE + signature;
    (len <= bytes.len()).then_some(len)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode;

    fn frame(seq: u8) -> Vec<u8> {
        encode::frame_v2(seq, &MavMessage::HEARTBEAT(encode::heartbeat()))
    }

    fn scan(d: &[u8]) -> (Vec<u8>, FrameScanner) {
        let mut s = FrameScanner::new();
        let mut raw = MAVLinkV2MessageRaw::new();
        let mut seqs = Vec::new();
        while s.next_frame(d, &mut raw) {
            seqs.push(raw.sequence());
        }
        (seqs, s)
    }

    #[test]
    fn finds_every_frame_of_a_datagram_and_counts_the_bytes_around_them() {
        let mut d = vec![0x00, 0xFD, 0x07];
        d.extend(frame(1));
        d.extend([0xFD, 0xFF, 0x00, 0x01]); // a long frame's start, cut short
        d.extend(frame(2));
        d.push(0x55);
        let (seqs, s) = scan(&d);
        assert_eq!(seqs, vec![1, 2]);
        assert_eq!((s.frames, s.garbage_bytes), (2, 3 + 4 + 1));
    }

    #[test]
    fn a_frame_with_a_bad_crc_or_unknown_flags_is_garbage() {
        let mut bad = frame(3);
        let n = bad.len();
        bad[n - 1] ^= 0xFF;
        assert_eq!(scan(&bad).0, Vec::<u8>::new());
        assert_eq!(scan(&bad).1.garbage_bytes, n);
        let mut flagged = frame(4);
        flagged[2] = 0x02; // SYSID32 or anything but SIGNED
        assert!(scan(&flagged).0.is_empty());
        // A frame split over two datagrams is two garbage datagrams, not one frame.
        let f = frame(5);
        let (a, b) = f.split_at(6);
        assert!(scan(a).0.is_empty() && scan(b).0.is_empty());
    }

    #[test]
    fn random_datagrams_never_panic_and_hide_no_frame() {
        // A small xorshift generator: deterministic, no dependency.
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut raw = MAVLinkV2MessageRaw::new();
        let good = frame(9);
        for i in 0..20_000 {
            let n = (next() % 400) as usize;
            let mut d: Vec<u8> = (0..n).map(|_| next() as u8).collect();
            if i % 3 == 0 && n > 3 {
                d[0] = MAGIC_V2;
                d[2] = 0;
            }
            if i % 5 == 0 {
                d.extend(&good); // a real frame after garbage is still found
            }
            let mut s = FrameScanner::new();
            let mut found_good = false;
            while s.next_frame(&d, &mut raw) {
                found_good |= raw.raw_bytes() == good.as_slice();
            }
            assert!(s.garbage_bytes <= d.len());
            if i % 5 == 0 {
                assert!(found_good, "datagram {i}");
            }
        }
    }
}
