//! remora-viewer: the flight's Foxglove channels (`remora_recorder::foxglove`), live, over the
//! Foxglove WebSocket protocol (subprotocol `foxglove.websocket.v1`), to Foxglove or any client
//! of that protocol.
//!
//! | reads (iceoryx2, polled, only while a client is connected) | writes |
//! |---|---|
//! | every topic the recorder records (camera frames with their pixels) | WebSocket on `[viewer] listen` (default `127.0.0.1:8765`) |
//!
//! The protocol, server side ([`protocol`]): on connection `serverInfo` then `advertise` (one
//! channel per `remora_recorder::foxglove::CHANNELS`, JSON encoding, the JSON Schema of the
//! flight log); the client's `subscribe` / `unsubscribe` select channels; each message goes out
//! as a binary frame `0x01 | subscription id (u32 LE) | timestamp ns (u64 LE) | JSON`. The
//! timestamp is the sample's receive time (CLOCK_MONOTONIC ns, as the flight log's log time).
//! No client capabilities (no publishing, parameters or services): the view cannot send
//! anything into the graph.
//!
//! The WebSocket layer ([`ws`]) is a minimal synchronous RFC 6455 server (no compression):
//! `sha1_smol` for the handshake, nothing else beyond the workspace.

pub mod protocol;
pub mod ws;
