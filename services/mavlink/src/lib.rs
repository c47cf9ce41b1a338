//! remora-mavlink: the bridge between remora's graph and the autopilot (PX4 or ArduPilot) over
//! MAVLink 2.
//!
//! | reads | writes |
//! |---|---|
//! | RateThrustCommand ([`RateThrustIn`]), SupervisorCommand ([`SupervisorIn`]), optionally the Carrier estimate ([`CarrierIn`]) | SET_ATTITUDE_TARGET, HEARTBEAT, COMMAND_LONG (DO_SET_MODE, COMPONENT_ARM_DISARM), LANDING_TARGET |
//! | HEARTBEAT, ODOMETRY or LOCAL_POSITION_NED + ATTITUDE_QUATERNION, EXTENDED_SYS_STATE, SYS_STATUS, COMMAND_ACK | FollowerState ([`FollowerStateIn`]), AutopilotStatus ([`AutopilotStatusIn`]) |
//! | GPS_GLOBAL_ORIGIN (the Follower's), GLOBAL_POSITION_INT from `carrier_system_id` | the Carrier's telemetry in the Follower's ENU frame ([`CarrierTelemetryIn`]) |
//!
//! - [`params`]: configuration, validated.
//! - [`encode`] / [`decode`]: ENU/FLU ↔ NED/FRD at the wire and nowhere else; pure.
//! - [`geo`]: latitude/longitude ↔ local ENU on the common origin's tangent plane; pure.
//! - [`bridge`]: the state machine ([`Bridge`]): pure, time passed in.
//! - [`link`]: the thin I/O layer (UDP/serial, MAVLink 2 only, signing); [`datagram`]: one UDP
//!   datagram split into frames, garbage counted.
//!
//! A service main is: `Link::open`, a receive thread feeding `Decoder::decode` (publish
//! FollowerState / AutopilotStatus, pass status and acks to the bridge), and a loop that
//! passes each new RateThrustCommand to [`Bridge::on_command`] (send what it returns at once)
//! and calls [`Bridge::tick`] at ≥ 50 Hz (send what it returns). See
//! `src/bin/remora-mavlink-bridge-test.rs`.

pub mod bridge;
pub mod datagram;
pub mod decode;
pub mod encode;
pub mod geo;
pub mod link;
pub mod params;

pub use bridge::{Bridge, BridgeCounters, CarrierIn, SupervisorIn, SupervisorWish};
pub use decode::{
    AutopilotStatusIn, CarrierTelemetryIn, CommandAckIn, DecodeCounters, Decoded, Decoder,
    FollowerStateIn, LandedState, StateSource,
};
pub use encode::{EncodeError, FlightMode, RateThrustIn};
pub use geo::{GeoError, GeoOrigin};
pub use link::{Link, LinkCounters, LinkError};
pub use mavlink;
pub use mavlink::MavHeader;
pub use mavlink::dialects::common::MavMessage;
pub use params::{AutopilotKind, Endpoint, MavlinkParams, SigningParams};
