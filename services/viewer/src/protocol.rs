//! The Foxglove WebSocket protocol (`foxglove.websocket.v1`), server side: the JSON control
//! messages and the binary message frames, and one connected client's state.

use crate::ws::{self, Decoder, Incoming};
use remora_recorder::foxglove::{CHANNELS, ChannelKind};
use serde_json::{Value, json};
use std::collections::{BTreeMap, VecDeque};
use std::io::{self, Read, Write};
use std::net::TcpStream;

/// The subprotocol.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Outgoing bytes a client may fall behind by before it is dropped (a slow link must not grow
/// the viewer's memory): about 3 s of images at 5 Hz.
pub const MAX_BACKLOG: usize = 4 * 1024 * 1024;

/// The channel id of a Foxglove channel: its index in `CHANNELS` + 1.
pub fn channel_id(kind: ChannelKind) -> u32 {
    CHANNELS
        .iter()
        .position(|k| *k == kind)
        .expect("in CHANNELS") as u32
        + 1
}

/// `serverInfo`.
pub fn server_info(namespace: &str) -> Value {
    json!({"op": "serverInfo", "name": format!("remora-viewer {}", env!("CARGO_PKG_VERSION")),
           "capabilities": [], "supportedEncodings": [],
           "metadata": {"namespace": namespace}, "sessionId": format!("{}", std::process::id())})
}

/// `advertise` with every Foxglove channel.
pub fn advertise() -> Value {
    let channels: Vec<Value> = CHANNELS
        .iter()
        .map(|k| {
            json!({"id": channel_id(*k), "topic": k.topic(), "encoding": "json",
                   "schemaName": k.schema_name(), "schema": k.schema().to_string(),
                   "schemaEncoding": "jsonschema"})
        })
        .collect();
    json!({"op": "advertise", "channels": channels})
}

/// A binary `messageData` frame's payload.
pub fn message_data(subscription: u32, timestamp_ns: u64, json: &[u8]) -> Vec<u8> {
    let mut m = Vec::with_capacity(13 + json.len());
    m.push(0x01);
    m.extend_from_slice(&subscription.to_le_bytes());
    m.extend_from_slice(&timestamp_ns.to_le_bytes());
    m.extend_from_slice(json);
    m
}

/// A client request the server acts on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Request {
    /// (subscription id, channel id) pairs.
    Subscribe(Vec<(u32, u32)>),
    Unsubscribe(Vec<u32>),
}

/// Parses a client text message; unknown operations are ignored (`Ok(None)`).
pub fn parse(text: &str) -> Result<Option<Request>, String> {
    let v: Value = serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
    let id = |x: &Value, key: &str| -> Result<u32, String> {
        x[key]
            .as_u64()
            .and_then(|n| u32::try_from(n).ok())
            .ok_or_else(|| format!("{key} is not a u32: {x}"))
    };
    match v["op"].as_str() {
        Some("subscribe") => {
            let subs = v["subscriptions"]
                .as_array()
                .ok_or("subscribe without subscriptions")?;
            let pairs = subs
                .iter()
                .map(|s| Ok((id(s, "id")?, id(s, "channelId")?)))
                .collect::<Result<_, String>>()?;
            Ok(Some(Request::Subscribe(pairs)))
        }
        Some("unsubscribe") => {
            let ids = v["subscriptionIds"]
                .as_array()
                .ok_or("unsubscribe without subscriptionIds")?;
            let ids = ids
                .iter()
                .map(|x| {
                    x.as_u64()
                        .and_then(|n| u32::try_from(n).ok())
                        .ok_or_else(|| format!("subscription id is not a u32: {x}"))
                })
                .collect::<Result<_, String>>()?;
            Ok(Some(Request::Unsubscribe(ids)))
        }
        _ => Ok(None),
    }
}

/// One connected client: its socket (non-blocking after the handshake), what it subscribed
/// to, and the bytes not yet written.
#[derive(Debug)]
pub struct Client {
    stream: TcpStream,
    pub peer: String,
    decoder: Decoder,
    /// subscription id → channel id.
    subscriptions: BTreeMap<u32, u32>,
    backlog: VecDeque<u8>,
    closed: bool,
}

impl Client {
    /// Performs the handshake on a fresh connection (blocking, 2 s timeout) and sends
    /// `serverInfo` and `advertise`. A request without `foxglove.websocket.v1` is refused.
    pub fn accept(mut stream: TcpStream, namespace: &str) -> Result<Self, String> {
        let peer = stream
            .peer_addr()
            .map(|a| a.to_string())
            .unwrap_or_default();
        let fail = |e: io::Error| format!("{peer}: {e}");
        stream.set_nonblocking(false).map_err(fail)?;
        stream
            .set_read_timeout(Some(std::time::Duration::from_secs(2)))
            .map_err(fail)?;
        let head = ws::read_head(&mut stream).map_err(fail)?;
        let request = match ws::parse_request(&head) {
            Ok(r) => r,
            Err(e) => {
                let _ = ws::refuse(&mut stream, "400 Bad Request", &e);
                return Err(format!("{peer}: {e}"));
            }
        };
        if !request.protocols.iter().any(|p| p == SUBPROTOCOL) {
            let why = format!("subprotocol {SUBPROTOCOL} required");
            let _ = ws::refuse(&mut stream, "400 Bad Request", &why);
            return Err(format!("{peer}: {why}"));
        }
        stream
            .write_all(ws::response(&request, SUBPROTOCOL).as_bytes())
            .map_err(fail)?;
        stream.set_nodelay(true).map_err(fail)?;
        stream.set_nonblocking(true).map_err(fail)?;
        let mut client = Self {
            stream,
            peer,
            decoder: Decoder::default(),
            subscriptions: BTreeMap::new(),
            backlog: VecDeque::new(),
            closed: false,
        };
        client.queue(&ws::frame(
            ws::TEXT,
            server_info(namespace).to_string().as_bytes(),
        ));
        client.queue(&ws::frame(ws::TEXT, advertise().to_string().as_bytes()));
        client.flush();
        Ok(client)
    }

    /// Whether the connection is over (closed by the peer, an error, or too slow).
    pub fn is_closed(&self) -> bool {
        self.closed
    }

    fn queue(&mut self, bytes: &[u8]) {
        if self.backlog.len() + bytes.len() > MAX_BACKLOG {
            eprintln!(
                "remora-viewer: {}: more than {MAX_BACKLOG} bytes behind, disconnected",
                self.peer
            );
            self.closed = true;
            return;
        }
        self.backlog.extend(bytes);
    }

    /// Writes what the socket takes now.
    pub fn flush(&mut self) {
        while !self.closed && !self.backlog.is_empty() {
            let (a, _) = self.backlog.as_slices();
            match self.stream.write(a) {
                Ok(0) => self.closed = true,
                Ok(n) => {
                    self.backlog.drain(..n);
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(_) => self.closed = true,
            }
        }
    }

    /// Reads and handles what the client sent (subscriptions, pings, close).
    pub fn read(&mut self) {
        let mut buf = [0u8; 4096];
        loop {
            match self.stream.read(&mut buf) {
                Ok(0) => {
                    self.closed = true;
                    break;
                }
                Ok(n) => self.decoder.push(&buf[..n]),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(_) => {
                    self.closed = true;
                    break;
                }
            }
        }
        loop {
            match self.decoder.next_message() {
                Ok(None) => break,
                Ok(Some(Incoming::Text(t))) => match parse(&t) {
                    Ok(Some(Request::Subscribe(pairs))) => {
                        for (sub, chan) in pairs {
                            if (1..=CHANNELS.len() as u32).contains(&chan) {
                                self.subscriptions.insert(sub, chan);
                            }
                        }
                    }
                    Ok(Some(Request::Unsubscribe(ids))) => {
                        for id in ids {
                            self.subscriptions.remove(&id);
                        }
                    }
                    Ok(None) => {}
                    Err(e) => eprintln!("remora-viewer: {}: ignored message: {e}", self.peer),
                },
                Ok(Some(Incoming::Ping(p))) => self.queue(&ws::frame(ws::PONG, &p)),
                Ok(Some(Incoming::Close)) => {
                    self.queue(&ws::frame(ws::CLOSE, &[]));
                    self.flush();
                    self.closed = true;
                    break;
                }
                Ok(Some(Incoming::Binary(_) | Incoming::Pong)) => {}
                Err(e) => {
                    eprintln!("remora-viewer: {}: {e}; disconnected", self.peer);
                    self.closed = true;
                    break;
                }
            }
        }
    }

    /// Whether the client subscribed to any channel.
    pub fn wants(&self, kind: ChannelKind) -> bool {
        let id = channel_id(kind);
        self.subscriptions.values().any(|c| *c == id)
    }

    /// Queues one message of `kind` for every subscription of the client to it.
    pub fn send(&mut self, kind: ChannelKind, timestamp_ns: u64, json: &[u8]) {
        let id = channel_id(kind);
        let subs: Vec<u32> = self
            .subscriptions
            .iter()
            .filter(|(_, c)| **c == id)
            .map(|(s, _)| *s)
            .collect();
        for sub in subs {
            let frame = ws::frame(ws::BINARY, &message_data(sub, timestamp_ns, json));
            self.queue(&frame);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn advertise_lists_every_channel_with_its_schema() {
        let a = advertise();
        let chans = a["channels"].as_array().unwrap();
        assert_eq!(chans.len(), CHANNELS.len());
        assert_eq!(chans[0]["topic"], "/tf");
        assert_eq!(chans[0]["schemaName"], "foxglove.FrameTransforms");
        let schema: Value = serde_json::from_str(chans[0]["schema"].as_str().unwrap()).unwrap();
        assert_eq!(schema["title"], "foxglove.FrameTransforms");
        let ids: Vec<u64> = chans.iter().map(|c| c["id"].as_u64().unwrap()).collect();
        assert_eq!(ids, (1..=CHANNELS.len() as u64).collect::<Vec<_>>());
    }

    #[test]
    fn subscribe_and_unsubscribe_parse_and_bad_ids_are_errors() {
        assert_eq!(
            parse(r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":2}]}"#).unwrap(),
            Some(Request::Subscribe(vec![(7, 2)]))
        );
        assert_eq!(
            parse(r#"{"op":"unsubscribe","subscriptionIds":[7]}"#).unwrap(),
            Some(Request::Unsubscribe(vec![7]))
        );
        assert_eq!(parse(r#"{"op":"getParameters"}"#).unwrap(), None);
        assert!(parse(r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":2}]}"#).is_err());
        assert!(parse("nope").is_err());
    }

    #[test]
    fn message_data_is_opcode_subscription_timestamp_payload() {
        let m = message_data(0x0102_0304, 0x1122_3344_5566_7788, b"{}");
        assert_eq!(m[0], 1);
        assert_eq!(&m[1..5], &[4, 3, 2, 1]);
        assert_eq!(&m[5..13], &0x1122_3344_5566_7788u64.to_le_bytes());
        assert_eq!(&m[13..], b"{}");
    }
}
