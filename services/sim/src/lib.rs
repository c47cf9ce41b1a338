//! remora-sim: the world model shared by the lockstep Monte Carlo simulator and the SITL
//! autopilot process. A pure library: no clock (time is `t_s`, f64 seconds from 0, advanced only
//! by [`World::step`]), no I/O, no heap allocation per physics step, deterministic for a seed.
//!
//! | module | what |
//! |---|---|
//! | [`follower`] | Follower rigid body, paper eqs. (1)–(3), ENU/FLU, with body-rate and thrust lags and linear drag |
//! | [`wind`] | disturbance acceleration: constant mean + Ornstein–Uhlenbeck gusts |
//! | [`carrier`] | Carrier trajectories (hover, line, circle, lemniscate, waypoints), deck attitude wobble, deck disk |
//! | [`world`] | the bundle: fixed-step integration, touchdown / ground contact, [`GroundTruth`] |
//! | [`camera`] | the measurement model of the marker seen by the down-looking camera (rate, latency, dropouts, Table I bias and noise, field of view) |
//! | [`telemetry`] | the Carrier's own telemetry (GNSS grade: rate, latency, white noise, constant bias, dropouts) |
//! | [`autopilot`] | the SITL autopilot: a PX4-like state machine (offboard rules, setpoint-loss failsafe, disarm, landed detection), time passed in |
//! | [`position_hold`] | the SITL autopilot's own position hold (cascaded PD → attitude P → body rates) |
//! | [`autopilot_wire`] | the SITL autopilot's MAVLink messages (NED/FRD at the wire), pure |
//!
//! Frames (docs/frames.md): inertial ENU, body FLU, camera OpenCV (x right, y down, z optical axis).
//! SI units, angles in rad.
//!
//! Randomness: every random source owns a `rand_chacha::ChaCha8Rng` made by [`stream_rng`] from
//! the run's seed and the source's fixed stream id ([`stream`]), so adding a source, or drawing
//! more numbers from one, never changes the sequence of another.

pub mod autopilot;
pub mod autopilot_wire;
pub mod camera;
pub mod carrier;
mod delivery;
pub mod follower;
pub mod position_hold;
pub mod telemetry;
pub mod wind;
pub mod world;

pub use autopilot::{Autopilot, AutopilotParams};
pub use camera::{CameraMeasurement, CameraModel, CameraModelParams, CameraMount};
pub use carrier::{Carrier, CarrierParams, CarrierState, CarrierTrajectory, DeckWobble};
pub use follower::{Follower, FollowerParams, FollowerState, RateThrustCommand};
pub use telemetry::{TelemetryModel, TelemetrySample};
pub use wind::{Wind, WindParams};
pub use world::{
    ContactEvent, ContactState, GroundContact, GroundTruth, Touchdown, World, WorldParams,
};

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

/// Stream ids of the random sources (the ChaCha nonce). Fixed forever: changing one changes
/// every recorded run.
pub mod stream {
    /// Wind gusts ([`crate::Wind`], owned by [`crate::World`]).
    pub const WIND: u64 = 1;
    /// Camera dropouts and noise ([`crate::CameraModel`]).
    pub const CAMERA: u64 = 2;
    /// The Carrier's telemetry fixes ([`crate::TelemetryModel`]).
    pub const TELEMETRY: u64 = 3;
}

/// The generator of one random source: ChaCha8 keyed by `seed` (expanded by
/// `SeedableRng::seed_from_u64`) on stream `stream`.
pub fn stream_rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// `[f64; 3]` (the configuration's form) → [`remora_core::Vec3`].
pub(crate) fn v3(a: [f64; 3]) -> remora_core::Vec3 {
    remora_core::Vec3::new(a[0], a[1], a[2])
}
