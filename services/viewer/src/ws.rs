//! A minimal synchronous WebSocket server side (RFC 6455): the opening handshake, unmasked
//! frames out, masked frames in (text, binary, ping, pong, close; fragments reassembled).
//! No extensions (no compression), one subprotocol.

use std::io::{self, Read, Write};

/// The GUID of RFC 6455 §1.3, appended to the client's key.
const GUID: &str = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11";
/// Largest request head and largest client message accepted, bytes.
pub const MAX_REQUEST: usize = 16 * 1024;
pub const MAX_MESSAGE: usize = 1024 * 1024;

/// `Sec-WebSocket-Accept` for a `Sec-WebSocket-Key`.
pub fn accept_key(key: &str) -> String {
    let digest = sha1_smol::Sha1::from(format!("{key}{GUID}"))
        .digest()
        .bytes();
    remora_recorder::foxglove::base64(&digest)
}

/// A parsed opening request: the key and the offered subprotocols.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    pub key: String,
    pub protocols: Vec<String>,
}

/// Parses an HTTP/1.1 upgrade request head (up to and including the blank line).
pub fn parse_request(head: &str) -> Result<Request, String> {
    let mut lines = head.split("\r\n");
    let first = lines.next().unwrap_or("");
    if !first.starts_with("GET ") || !first.ends_with(" HTTP/1.1") {
        return Err(format!("not an HTTP/1.1 GET: {first:?}"));
    }
    let mut key = None;
    let mut protocols = Vec::new();
    let mut upgrade = false;
    for line in lines {
        let Some((name, value)) = line.split_once(':') else {
            continue;
        };
        let value = value.trim();
        match name.trim().to_ascii_lowercase().as_str() {
            "upgrade" => upgrade = value.eq_ignore_ascii_case("websocket"),
            "sec-websocket-key" => key = Some(value.to_owned()),
            "sec-websocket-protocol" => {
                protocols.extend(value.split(',').map(|p| p.trim().to_owned()))
            }
            _ => {}
        }
    }
    if !upgrade {
        return Err("no \"Upgrade: websocket\" header".into());
    }
    let key = key.ok_or("no Sec-WebSocket-Key header")?;
    Ok(Request { key, protocols })
}

/// The 101 response accepting `request` with `protocol`.
pub fn response(request: &Request, protocol: &str) -> String {
    format!(
        "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Accept: {}\r\nSec-WebSocket-Protocol: {protocol}\r\n\r\n",
        accept_key(&request.key)
    )
}

/// Frame opcodes.
pub const TEXT: u8 = 0x1;
pub const BINARY: u8 = 0x2;
pub const CLOSE: u8 = 0x8;
pub const PING: u8 = 0x9;
pub const PONG: u8 = 0xA;

/// One unfragmented, unmasked frame (server to client).
pub fn frame(opcode: u8, payload: &[u8]) -> Vec<u8> {
    let mut f = Vec::with_capacity(payload.len() + 10);
    f.push(0x80 | opcode);
    match payload.len() {
        n if n < 126 => f.push(n as u8),
        n if n <= 0xffff => {
            f.push(126);
            f.extend_from_slice(&(n as u16).to_be_bytes());
        }
        n => {
            f.push(127);
            f.extend_from_slice(&(n as u64).to_be_bytes());
        }
    }
    f.extend_from_slice(payload);
    f
}

/// A complete message from the client.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Incoming {
    Text(String),
    Binary(Vec<u8>),
    Ping(Vec<u8>),
    Pong,
    Close,
}

/// Reassembles client frames from the bytes read so far.
#[derive(Debug, Default)]
pub struct Decoder {
    buf: Vec<u8>,
    fragments: Vec<u8>,
    fragment_opcode: Option<u8>,
}

impl Decoder {
    /// Adds bytes read from the socket.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// The next complete message, `Ok(None)` if more bytes are needed; an error ends the
    /// connection (unmasked or oversized frame, invalid UTF-8, unknown opcode).
    pub fn next_message(&mut self) -> Result<Option<Incoming>, String> {
        loop {
            let b = &self.buf;
            if b.len() < 2 {
                return Ok(None);
            }
            let fin = b[0] & 0x80 != 0;
            let opcode = b[0] & 0x0f;
            if b[1] & 0x80 == 0 {
                return Err("unmasked client frame (RFC 6455 §5.1)".into());
            }
            let (len, mut at) = match b[1] & 0x7f {
                126 if b.len() >= 4 => (u64::from(u16::from_be_bytes([b[2], b[3]])), 4),
                127 if b.len() >= 10 => (
                    u64::from_be_bytes(b[2..10].try_into().expect("8 bytes")),
                    10,
                ),
                126 | 127 => return Ok(None),
                n => (u64::from(n), 2),
            };
            if len > MAX_MESSAGE as u64 {
                return Err(format!("client frame of {len} bytes (limit {MAX_MESSAGE})"));
            }
            let len = len as usize;
            if b.len() < at + 4 + len {
                return Ok(None);
            }
            let mask = [b[at], b[at + 1], b[at + 2], b[at + 3]];
            at += 4;
            let payload: Vec<u8> = b[at..at + len]
                .iter()
                .enumerate()
                .map(|(i, x)| x ^ mask[i % 4])
                .collect();
            self.buf.drain(..at + len);
            let message = match opcode {
                0x0 => {
                    let Some(first) = self.fragment_opcode else {
                        return Err("continuation frame without a start".into());
                    };
                    self.fragments.extend_from_slice(&payload);
                    if self.fragments.len() > MAX_MESSAGE {
                        return Err("fragmented message over the limit".into());
                    }
                    if !fin {
                        continue;
                    }
                    self.fragment_opcode = None;
                    (first, std::mem::take(&mut self.fragments))
                }
                TEXT | BINARY if !fin => {
                    self.fragment_opcode = Some(opcode);
                    self.fragments = payload;
                    continue;
                }
                TEXT | BINARY | CLOSE | PING | PONG => (opcode, payload),
                other => return Err(format!("unknown opcode {other:#x}")),
            };
            return Ok(Some(match message {
                (TEXT, p) => Incoming::Text(
                    String::from_utf8(p).map_err(|_| "text message is not UTF-8".to_owned())?,
                ),
                (BINARY, p) => Incoming::Binary(p),
                (PING, p) => Incoming::Ping(p),
                (PONG, _) => Incoming::Pong,
                _ => Incoming::Close,
            }));
        }
    }
}

/// Reads the request head from a blocking stream (up to [`MAX_REQUEST`] bytes).
pub fn read_head(stream: &mut impl Read) -> io::Result<String> {
    let mut head = Vec::new();
    let mut byte = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") {
        if head.len() >= MAX_REQUEST {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "request too long",
            ));
        }
        if stream.read(&mut byte)? == 0 {
            return Err(io::ErrorKind::UnexpectedEof.into());
        }
        head.push(byte[0]);
    }
    String::from_utf8(head).map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "not UTF-8"))
}

/// Refuses a request with an HTTP status and a reason.
pub fn refuse(stream: &mut impl Write, status: &str, reason: &str) -> io::Result<()> {
    write!(
        stream,
        "HTTP/1.1 {status}\r\nContent-Type: text/plain\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{reason}",
        reason.len()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_accept_key_of_rfc_6455s_example() {
        // RFC 6455 §1.3
        assert_eq!(
            accept_key("dGhlIHNhbXBsZSBub25jZQ=="),
            "s3pPLMBiTxaQ9kYGzzhZRbK+xOo="
        );
    }

    #[test]
    fn a_request_needs_the_upgrade_and_a_key() {
        let ok = "GET / HTTP/1.1\r\nHost: x\r\nUpgrade: WebSocket\r\nConnection: Upgrade\r\n\
                  Sec-WebSocket-Key: abc\r\nsec-websocket-protocol: a, foxglove.websocket.v1\r\n\r\n";
        let r = parse_request(ok).unwrap();
        assert_eq!(r.key, "abc");
        assert_eq!(r.protocols, ["a", "foxglove.websocket.v1"]);
        assert!(parse_request(&ok.replace("Upgrade: WebSocket\r\n", "")).is_err());
        assert!(parse_request(&ok.replace("Sec-WebSocket-Key: abc\r\n", "")).is_err());
        assert!(parse_request("POST / HTTP/1.1\r\n\r\n").is_err());
    }

    fn masked(first: u8, payload: &[u8]) -> Vec<u8> {
        let mask = [0x37, 0xfa, 0x21, 0x3d];
        let mut f = frame(first & 0x0f, payload);
        f[0] = first;
        let at = f.len() - payload.len();
        f[1] |= 0x80;
        let mut out = f[..at].to_vec();
        out.extend_from_slice(&mask);
        out.extend(payload.iter().enumerate().map(|(i, x)| x ^ mask[i % 4]));
        out
    }

    #[test]
    fn frames_round_trip_with_every_length_form_and_fragments() {
        for n in [0usize, 5, 125, 126, 300, 70_000] {
            let f = frame(BINARY, &vec![7u8; n]);
            let header = match n {
                n if n < 126 => 2,
                n if n <= 0xffff => 4,
                _ => 10,
            };
            assert_eq!(f.len(), n + header);
            let mut d = Decoder::default();
            let m = masked(0x80 | BINARY, &vec![7u8; n]);
            d.push(&m[..m.len() / 2]);
            if n > 0 {
                assert_eq!(d.next_message().unwrap(), None, "half a frame");
            }
            d.push(&m[m.len() / 2..]);
            assert_eq!(
                d.next_message().unwrap(),
                Some(Incoming::Binary(vec![7u8; n]))
            );
        }
        let mut d = Decoder::default();
        d.push(&masked(TEXT, b"{\"op\":"));
        d.push(&masked(0x80 | PING, b"p"));
        d.push(&masked(0x80, b"\"subscribe\"}"));
        d.push(&masked(0x80 | CLOSE, b""));
        assert_eq!(
            d.next_message().unwrap(),
            Some(Incoming::Ping(b"p".to_vec()))
        );
        assert_eq!(
            d.next_message().unwrap(),
            Some(Incoming::Text("{\"op\":\"subscribe\"}".into()))
        );
        assert_eq!(d.next_message().unwrap(), Some(Incoming::Close));
        assert_eq!(d.next_message().unwrap(), None);
        let mut d = Decoder::default();
        d.push(&frame(TEXT, b"unmasked"));
        assert!(d.next_message().is_err());
    }
}
