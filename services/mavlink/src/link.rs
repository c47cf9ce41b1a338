//! The thin I/O layer: one MAVLink 2 connection to the autopilot, optional message signing,
//! counters. No protocol decisions are made here.
//!
//! UDP is remora's own datagram transport ([`crate::datagram`]): each datagram is split into
//! frames on its own, so garbage cannot swallow the real frames after it, and a datagram with
//! no valid frame is counted ([`LinkCounters::garbage_datagrams`]). `udpin` answers the last
//! peer that sent a valid frame (correctly signed when signing is required), never merely the
//! last sender of anything. Serial goes through the `mavlink` crate's transport.
//!
//! Signing is done here rather than by the connection so that rejected frames can be
//! counted (the crate drops them silently): frames are read raw, verified with
//! [`SigningData::verify_signature`] (signature, timestamp replay check), then parsed; outgoing
//! frames are serialised, signed and written raw. MAVLink 1 frames are never accepted.
//!
//! `Link` is `Sync`: one thread may block in [`Link::recv`] while another calls [`Link::send`].

use crate::datagram::FrameScanner;
use crate::params::{Endpoint, MavlinkParams};
use mavlink::dialects::common::MavMessage;
use mavlink::{
    Connection, MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavConnection, MavHeader, MavlinkVersion,
    Message, SigningConfig, SigningData,
};
use std::io;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
use std::time::Duration;

/// How long [`Link::recv`] blocks on a UDP link before returning `Ok(None)`, so that a
/// receive loop can notice shutdown.
pub const RECV_TIMEOUT: Duration = Duration::from_millis(200);

/// Why the link could not be opened or used.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The endpoint string is malformed.
    #[error("mavlink.endpoint: {0}")]
    Endpoint(String),
    /// The transport could not be opened (port in use, no such device, …).
    #[error("cannot open MAVLink endpoint {endpoint}: {source}")]
    Open { endpoint: String, source: io::Error },
    /// The signing key file is missing, has the wrong size, or is accessible by others.
    #[error("signing key file {}: {reason}", path.display())]
    KeyFile { path: PathBuf, reason: String },
    /// `signing.require` without a key file.
    #[error("mavlink.signing.require is true but no signing.key_file is set")]
    RequireWithoutKey,
    /// Writing a frame failed.
    #[error("cannot send {message} to the autopilot: {reason}")]
    Send {
        message: &'static str,
        reason: String,
    },
    /// Reading failed for another reason than a timeout.
    #[error("cannot receive from the autopilot: {0}")]
    Recv(String),
}

/// Counts of the link, all monotonic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct LinkCounters {
    /// Frames accepted and parsed.
    pub received: u64,
    /// Unsigned frames dropped because signing is required.
    pub rejected_unsigned: u64,
    /// Signed frames dropped: wrong key, or replayed / too old timestamp.
    pub rejected_bad_signature: u64,
    /// Frames with a valid CRC that did not parse (unknown message id, bad enum value).
    pub parse_errors: u64,
    /// Frames written.
    pub sent: u64,
    /// Frames not written because a `udpin` link has not heard from a peer yet.
    pub unsent_no_peer: u64,
    /// Frames that failed to be written.
    pub send_errors: u64,
    /// UDP datagrams that held no valid MAVLink 2 frame (garbage, MAVLink 1, bad CRC,
    /// unknown message id or incompatibility flag, truncated), dropped.
    pub garbage_datagrams: u64,
    /// Bytes of UDP datagrams outside any valid frame.
    pub garbage_bytes: u64,
}

#[derive(Debug, Default)]
struct AtomicCounters {
    received: AtomicU64,
    rejected_unsigned: AtomicU64,
    rejected_bad_signature: AtomicU64,
    parse_errors: AtomicU64,
    sent: AtomicU64,
    unsent_no_peer: AtomicU64,
    send_errors: AtomicU64,
    garbage_datagrams: AtomicU64,
    garbage_bytes: AtomicU64,
}

fn bump(c: &AtomicU64) {
    c.fetch_add(1, Ordering::Relaxed);
}

/// Reads a 32-byte signing key. Refused if the file is accessible by group or others
/// (mode & 0o077 != 0) or is not exactly 32 bytes.
pub fn load_key(path: &Path) -> Result<[u8; 32], LinkError> {
    let err = |reason: String| LinkError::KeyFile {
        path: path.to_path_buf(),
        reason,
    };
    let meta = std::fs::metadata(path).map_err(|e| err(format!("cannot read it: {e}")))?;
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(err(format!(
            "is accessible by group or others (mode {mode:04o}); restrict it with `chmod 600 {}`",
            path.display()
        )));
    }
    let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read it: {e}")))?;
    <[u8; 32]>::try_from(bytes.as_slice()).map_err(|_| {
        err(format!(
            "must hold exactly 32 raw bytes (holds {})",
            bytes.len()
        ))
    })
}

/// Largest UDP datagram read; longer ones are truncated (and their tail is garbage).
const DATAGRAM_CAPACITY: usize = 65_536;

/// The datagram being split into frames by [`Link::recv`].
struct Inbox {
    buf: Vec<u8>,
    len: usize,
    from: Option<SocketAddr>,
    scanner: FrameScanner,
}

struct Udp {
    socket: UdpSocket,
    /// Where frames go: the configured address (`udpout`), or the last peer that sent a valid
    /// frame (`udpin`; `None` before).
    peer: Mutex<Option<SocketAddr>>,
    listen: bool,
    inbox: Mutex<Inbox>,
}

enum Transport {
    Udp(Udp),
    Serial(Box<Connection<MavMessage>>),
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// One MAVLink 2 connection to the autopilot.
pub struct Link {
    transport: Transport,
    signing: Option<SigningData>,
    system_id: u8,
    component_id: u8,
    sequence: AtomicU8,
    /// Sequence of the messages sent for another system ([`Link::send_as`]).
    other_sequence: AtomicU8,
    counters: AtomicCounters,
}

impl Link {
    /// Opens the endpoint (UDP with a receive timeout of [`RECV_TIMEOUT`]; serial through
    /// `mavlink::connect`), MAVLink 2 only, with signing if a key file is configured.
    pub fn open(params: &MavlinkParams) -> Result<Self, LinkError> {
        let endpoint = Endpoint::parse(&params.endpoint).map_err(LinkError::Endpoint)?;
        let signing = match (&params.signing.key_file, params.signing.require) {
            (Some(path), require) => {
                let key = load_key(path)?;
                Some(SigningData::from_config(SigningConfig::new(
                    key,
                    params.signing.link_id,
                    true,
                    !require,
                )))
            }
            (None, true) => return Err(LinkError::RequireWithoutKey),
            (None, false) => None,
        };
        let open_err = |source| LinkError::Open {
            endpoint: endpoint.to_string(),
            source,
        };
        let transport = match &endpoint {
            Endpoint::UdpIn { host, port } | Endpoint::UdpOut { host, port } => {
                let listen = matches!(endpoint, Endpoint::UdpIn { .. });
                let resolve = || -> io::Result<SocketAddr> {
                    (host.as_str(), *port)
                        .to_socket_addrs()?
                        .next()
                        .ok_or_else(|| {
                            io::Error::new(io::ErrorKind::NotFound, "host has no address")
                        })
                };
                let address = resolve().map_err(open_err)?;
                let (socket, peer) = if listen {
                    (UdpSocket::bind(address).map_err(open_err)?, None)
                } else {
                    (
                        UdpSocket::bind(local_for(address)).map_err(open_err)?,
                        Some(address),
                    )
                };
                socket
                    .set_read_timeout(Some(RECV_TIMEOUT))
                    .map_err(open_err)?;
                Transport::Udp(Udp {
                    socket,
                    peer: Mutex::new(peer),
                    listen,
                    inbox: Mutex::new(Inbox {
                        buf: vec![0; DATAGRAM_CAPACITY],
                        len: 0,
                        from: None,
                        scanner: FrameScanner::new(),
                    }),
                })
            }
            Endpoint::Serial { .. } => {
                let mut conn =
                    mavlink::connect::<MavMessage>(&endpoint.to_string()).map_err(open_err)?;
                conn.set_protocol_version(MavlinkVersion::V2);
                conn.set_allow_recv_any_version(false);
                Transport::Serial(Box::new(conn))
            }
        };
        Ok(Self {
            transport,
            signing,
            system_id: params.system_id,
            component_id: params.component_id,
            sequence: AtomicU8::new(0),
            other_sequence: AtomicU8::new(0),
            counters: AtomicCounters::default(),
        })
    }

    /// The local address of a UDP link (for tests and logs); `None` on serial.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &self.transport {
            Transport::Udp(u) => u.socket.local_addr().ok(),
            Transport::Serial(_) => None,
        }
    }

    /// Whether outgoing frames are signed (a key is configured).
    pub fn signs(&self) -> bool {
        self.signing.is_some()
    }

    /// Sends one message as remora (system_id/component_id of the params), signed if a key is
    /// configured. A `udpin` link that has not heard from anyone yet drops it (counted).
    pub fn send(&self, msg: &MavMessage) -> Result<(), LinkError> {
        let header = MavHeader {
            system_id: u32::from(self.system_id),
            component_id: self.component_id,
            sequence: self.sequence.fetch_add(1, Ordering::Relaxed),
        };
        self.send_with(header, msg)
    }

    /// Sends one message as another system on the same link (a simulator speaking for a
    /// second vehicle, e.g. the Carrier's autopilot), with its own sequence numbers, signed
    /// like [`Link::send`].
    pub fn send_as(
        &self,
        system_id: u8,
        component_id: u8,
        msg: &MavMessage,
    ) -> Result<(), LinkError> {
        let header = MavHeader {
            system_id: u32::from(system_id),
            component_id,
            sequence: self.other_sequence.fetch_add(1, Ordering::Relaxed),
        };
        self.send_with(header, msg)
    }

    fn send_with(&self, header: MavHeader, msg: &MavMessage) -> Result<(), LinkError> {
        let mut raw = MAVLinkV2MessageRaw::new();
        match &self.signing {
            Some(s) => {
                raw.serialize_message_for_signing(header, msg);
                s.sign_message(&mut raw);
            }
            None => raw.serialize_message(header, msg),
        }
        let written = match &self.transport {
            Transport::Udp(u) => match *lock(&u.peer) {
                Some(peer) => u
                    .socket
                    .send_to(raw.raw_bytes(), peer)
                    .map_err(|e| e.to_string()),
                None => Ok(0),
            },
            Transport::Serial(c) => c
                .send_raw(&MAVLinkMessageRaw::V2(raw))
                .map_err(|e| e.to_string()),
        };
        match written {
            Ok(0) => {
                bump(&self.counters.unsent_no_peer);
                Ok(())
            }
            Ok(_) => {
                bump(&self.counters.sent);
                Ok(())
            }
            Err(e) => {
                bump(&self.counters.send_errors);
                Err(LinkError::Send {
                    message: msg.message_name(),
                    reason: e,
                })
            }
        }
    }

    /// Blocks until one frame arrives (or [`RECV_TIMEOUT`] passes on UDP). `Ok(None)`: timeout,
    /// a datagram without a valid frame, or a frame that was rejected (signing) or did not
    /// parse — counted. Call it from one thread at a time (a second caller waits).
    pub fn recv(&self) -> Result<Option<(MavHeader, MavMessage)>, LinkError> {
        let (raw, from) = match &self.transport {
            Transport::Udp(u) => match self.recv_udp(u)? {
                Some(x) => x,
                None => return Ok(None),
            },
            Transport::Serial(c) => match c.recv_raw() {
                Ok(MAVLinkMessageRaw::V2(raw)) => (raw, None),
                // The connection only accepts MAVLink 2; be explicit anyway.
                Ok(MAVLinkMessageRaw::V1(_)) => return Ok(None),
                Err(mavlink::error::MessageReadError::Io(e))
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock
                            | io::ErrorKind::TimedOut
                            | io::ErrorKind::Interrupted
                    ) =>
                {
                    return Ok(None);
                }
                Err(e) => return Err(LinkError::Recv(e.to_string())),
            },
        };
        if let Some(s) = &self.signing
            && !s.verify_signature(&raw)
        {
            if raw.incompatibility_flags() & mavlink::consts::v2::IFLAG_SIGNED != 0 {
                bump(&self.counters.rejected_bad_signature);
            } else {
                bump(&self.counters.rejected_unsigned);
            }
            return Ok(None);
        }
        match MavMessage::parse(MavlinkVersion::V2, raw.message_id(), raw.payload()) {
            Ok(msg) => {
                bump(&self.counters.received);
                // udpin: answer whoever sent the last accepted frame.
                if let (Transport::Udp(u), Some(from)) = (&self.transport, from)
                    && u.listen
                {
                    *lock(&u.peer) = Some(from);
                }
                let header = MavHeader {
                    system_id: raw.system_id(),
                    component_id: raw.component_id(),
                    sequence: raw.sequence(),
                };
                Ok(Some((header, msg)))
            }
            Err(_) => {
                bump(&self.counters.parse_errors);
                Ok(None)
            }
        }
    }

    /// The next CRC-valid frame of the current datagram, reading a new datagram when it is
    /// used up. `None`: timeout, or a datagram that held no frame (counted).
    fn recv_udp(
        &self,
        u: &Udp,
    ) -> Result<Option<(MAVLinkV2MessageRaw, Option<SocketAddr>)>, LinkError> {
        let mut inbox = lock(&u.inbox);
        let inbox = &mut *inbox;
        let mut raw = MAVLinkV2MessageRaw::new();
        loop {
            let before = inbox.scanner.garbage_bytes;
            let found = inbox.scanner.next_frame(&inbox.buf[..inbox.len], &mut raw);
            let skipped = inbox.scanner.garbage_bytes - before;
            if skipped > 0 {
                self.counters
                    .garbage_bytes
                    .fetch_add(skipped as u64, Ordering::Relaxed);
            }
            if found {
                return Ok(Some((raw, inbox.from)));
            }
            let garbage = inbox.from.is_some() && inbox.scanner.frames == 0;
            inbox.len = 0;
            inbox.from = None;
            inbox.scanner = FrameScanner::new();
            if garbage {
                bump(&self.counters.garbage_datagrams);
                // Return, so that a flood of garbage cannot keep the caller from looking at
                // its shutdown flag.
                return Ok(None);
            }
            match u.socket.recv_from(&mut inbox.buf) {
                Ok((n, from)) => {
                    inbox.len = n;
                    inbox.from = Some(from);
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock
                            | io::ErrorKind::TimedOut
                            | io::ErrorKind::Interrupted
                            | io::ErrorKind::ConnectionRefused
                    ) =>
                {
                    // Timeout, a signal, or ICMP port unreachable from a peer not listening yet.
                    return Ok(None);
                }
                Err(e) => return Err(LinkError::Recv(e.to_string())),
            }
        }
    }

    pub fn counters(&self) -> LinkCounters {
        let c = &self.counters;
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        LinkCounters {
            received: l(&c.received),
            rejected_unsigned: l(&c.rejected_unsigned),
            rejected_bad_signature: l(&c.rejected_bad_signature),
            parse_errors: l(&c.parse_errors),
            sent: l(&c.sent),
            unsent_no_peer: l(&c.unsent_no_peer),
            send_errors: l(&c.send_errors),
            garbage_datagrams: l(&c.garbage_datagrams),
            garbage_bytes: l(&c.garbage_bytes),
        }
    }
}

/// The local address a `udpout` socket binds: the loopback address for a loopback peer (the
/// socket then receives from this host only, as every server of a SITL flight must), the
/// unspecified address of the peer's family otherwise (the user named a remote peer); the port
/// is the system's choice.
fn local_for(peer: SocketAddr) -> SocketAddr {
    use std::net::{IpAddr, Ipv4Addr, Ipv6Addr};
    let ip = match peer.ip() {
        IpAddr::V4(ip) if ip.is_loopback() => IpAddr::V4(Ipv4Addr::LOCALHOST),
        IpAddr::V6(ip) if ip.is_loopback() => IpAddr::V6(Ipv6Addr::LOCALHOST),
        IpAddr::V4(_) => IpAddr::V4(Ipv4Addr::UNSPECIFIED),
        IpAddr::V6(_) => IpAddr::V6(Ipv6Addr::UNSPECIFIED),
    };
    SocketAddr::new(ip, 0)
}

#[cfg(test)]
mod tests {

    #[test]
    fn a_udpout_socket_to_a_loopback_peer_binds_loopback_only() {
        let local = |peer: &str| super::local_for(peer.parse().unwrap()).to_string();
        assert_eq!(local("127.0.0.1:14550"), "127.0.0.1:0");
        assert_eq!(local("[::1]:14550"), "[::1]:0");
        // a remote peer the user named: any local address, the route decides
        assert_eq!(local("192.168.1.20:14550"), "0.0.0.0:0");
        assert_eq!(local("[fd00::2]:14550"), "[::]:0");
    }
    use super::*;
    use crate::encode;
    use crate::params::SigningParams;

    fn temp_key(name: &str, mode: u32, bytes: &[u8]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("remora-mavlink-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).unwrap();
        path
    }

    #[test]
    fn key_files_must_be_private_and_32_bytes() {
        let ok = temp_key("ok.key", 0o600, &[7; 32]);
        assert_eq!(load_key(&ok).unwrap(), [7; 32]);
        let open = temp_key("open.key", 0o644, &[7; 32]);
        let e = load_key(&open).unwrap_err().to_string();
        assert!(
            e.contains("group or others") && e.contains("0644") && e.contains("chmod 600"),
            "{e}"
        );
        let short = temp_key("short.key", 0o600, &[7; 31]);
        assert!(
            load_key(&short)
                .unwrap_err()
                .to_string()
                .contains("exactly 32")
        );
        let e = load_key(Path::new("/nonexistent/remora.key"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot read"), "{e}");
    }

    fn params(
        endpoint: String,
        key: Option<PathBuf>,
        require: bool,
        sys: u8,
        comp: u8,
    ) -> MavlinkParams {
        MavlinkParams {
            endpoint,
            system_id: sys,
            component_id: comp,
            signing: SigningParams {
                key_file: key,
                require,
                link_id: 0,
            },
            ..MavlinkParams::default()
        }
    }

    /// Sends heartbeats from `tx` until `rx` received one or rejected one; returns what came.
    fn exchange(tx: &Link, rx: &Link) -> Option<(MavHeader, MavMessage)> {
        for _ in 0..20 {
            tx.send(&MavMessage::HEARTBEAT(encode::heartbeat()))
                .unwrap();
            match rx.recv().unwrap() {
                Some(m) => return Some(m),
                None if rx.counters().rejected_unsigned + rx.counters().rejected_bad_signature
                    > 0 =>
                {
                    return None;
                }
                None => {}
            }
        }
        None
    }

    #[test]
    fn signed_links_accept_the_right_key_and_reject_others() {
        let key = temp_key("a.key", 0o600, &[1; 32]);
        let other = temp_key("b.key", 0o600, &[2; 32]);
        let port = remora_testkit::free_udp_port();
        let rx = Link::open(&params(
            format!("udpin:127.0.0.1:{port}"),
            Some(key.clone()),
            true,
            1,
            1,
        ))
        .unwrap();
        // Right key: accepted, with the sender's ids.
        let good = Link::open(&params(
            format!("udpout:127.0.0.1:{port}"),
            Some(key),
            false,
            1,
            191,
        ))
        .unwrap();
        let (h, m) = exchange(&good, &rx).expect("signed frame accepted");
        assert_eq!((h.system_id, h.component_id), (1, 191));
        assert!(matches!(m, MavMessage::HEARTBEAT(_)));
        // Wrong key: rejected and counted.
        let wrong = Link::open(&params(
            format!("udpout:127.0.0.1:{port}"),
            Some(other),
            false,
            1,
            192,
        ))
        .unwrap();
        assert!(exchange(&wrong, &rx).is_none());
        assert_eq!(rx.counters().rejected_bad_signature, 1);
        // Unsigned: rejected and counted.
        let plain = Link::open(&params(
            format!("udpout:127.0.0.1:{port}"),
            None,
            false,
            1,
            193,
        ))
        .unwrap();
        assert!(exchange(&plain, &rx).is_none());
        assert_eq!(rx.counters().rejected_unsigned, 1);
    }

    #[test]
    fn require_without_key_and_bad_endpoints_are_refused_with_a_message() {
        let e = Link::open(&params("udpin:127.0.0.1:0".into(), None, true, 1, 191))
            .err()
            .unwrap();
        assert!(matches!(e, LinkError::RequireWithoutKey));
        let e = Link::open(&params("udp:127.0.0.1:1".into(), None, false, 1, 191))
            .err()
            .unwrap();
        assert!(
            e.to_string().starts_with("mavlink.endpoint: expected"),
            "{e}"
        );
    }
}
