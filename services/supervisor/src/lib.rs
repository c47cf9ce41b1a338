//! remora-supervisor: the authority of a flight.
//!
//! - [`policy`]: the pure decision logic (docs/supervisor.md): engage offboard when the graph is
//!   ready, hold on a short marker loss, abort and hand back on a long one, never descend blind
//!   low over the deck, hand back when the autopilot leaves offboard by itself.
//! - [`process`]: child processes of a SITL or development graph: start in dependency order,
//!   readiness, exit detection, restart with backoff, stop.
//!
//! Under systemd the units start and restart the processes; the supervisor then only runs the
//! policy (the `remora-supervisor` binary). In SITL, `remora sitl` runs both.

pub mod monitor;
pub mod policy;
pub mod process;
pub mod supervisor;
