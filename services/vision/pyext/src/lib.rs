//! remora-pyext: the vision process's shared-memory ports, as a Python extension module
//! (`remora_vision._bus`, PyO3, feature `python`), built from the one definition of every
//! message (remora-msgs) and the project's iceoryx2 glue (remora-bus).
//!
//! | Python | reads / writes | topic |
//! |---|---|---|
//! | `Bus(namespace, node)` | one iceoryx2 node; `close()` drops it (no dead node at exit) | |
//! | `Ports(bus, process, config_json)` | the ports of the graph entry of `process` (`remora_vision`, `remora_vision.render`; `remora_config::ports::PortBook`): `input(topic)`, `output(topic, max_frame_bytes=None)` give the objects below buffered and gated as the entry says, a port it does not list or one opened twice is `ValueError`, `finish()` names the ports left unopened. The vision and camera processes open their ports only this way | the entry's |
//! | `Bus.*_publisher()`, `Bus.*_subscriber()` | by hand, for tests and tools: | |
//! | `Bus.marker_publisher()` | writes `MarkerMeasurement` (v3: with the corners and ROI), validated (non-finite → `ValueError`, nothing sent) | `marker` |
//! | `Bus.marker_subscriber()` | reads `MarkerMeasurement` as a dict (tests, tools) | `marker` |
//! | `Bus.ground_truth_subscriber()` | reads `GroundTruth` as a dict (the SITL camera; `polled=True`: no listener, drained on its own clock) | `ground_truth` |
//! | `Bus.ground_truth_publisher()` | writes `GroundTruth` from a dict (tests) | `ground_truth` |
//! | `Bus.follower_state_subscriber(max_age_s)` | reads `FollowerState` (polled; `drain()` = every sample its input gate admitted since the last call, `drain_attitudes()` = the same as (stamp_ns, (w, x, y, z)) pairs, `latest()` = the newest: valid, in sequence, not stale; `counters()`) — the vision process's attitude prior | `follower_state` |
//! | `Bus.follower_state_publisher()` | writes `FollowerState` (tests) | `follower_state` |
//! | `Bus.frame_publisher(max_frame_bytes)` | writes camera frames (`[u8]` + `FrameHeader`) | `camera_frame` |
//! | `Bus.frame_subscriber()` | reads frames; a `Frame` is a numpy-compatible read-only view on the sample (`__array_interface__`, zero copy) | `camera_frame` |
//! | `now_ns()` | CLOCK_MONOTONIC ns (= `time.monotonic_ns()`), the clock of every stamp | |
//! | `edges(gray, window, frame_size, corners, cells, camera, dist, fit_clipped, interior_ink, params)` | the compiled edge-line corner model, one pass (`edges`; the Python reference is `remora_vision.corners._edges`) | |
//! | `distort(points, camera, dist)` | undistorted pixels to distorted ones, OpenCV's model (`edges::distort`; `corners.distort` calls it) | |
//! | `fit_steps(t, u, v, counts, start, max_steps, clip_level, step_tol)` | its clipped-step fit (`stepfit`; reference `corners._fit_steps`) | |
//! | `pose_covariance(jac, cols, residuals, edge_sigma_px, sigma0_px)` | the covariance of a pose's translation, σ² (JᵀJ)⁻¹ (`pose`; `detector.pose_covariance` calls it) | |
//! | `load_settings(config, scenario, namespace)` | the graph's configuration (and scenario) loaded and validated by `remora_config`, as JSON (`ValueError` naming the key on a bad file) | |
//!
//! Without feature `python` this crate is pure Rust (what `cargo test --workspace` builds): the
//! field-by-field conversions shared with the module, and the `remora-marker-echo` binary that
//! the cross-language test uses as the Rust subscriber.

pub mod convert;
pub mod edges;
pub mod pose;
pub mod settings;
pub mod stepfit;

#[cfg(feature = "python")]
mod python;
#[cfg(feature = "python")]
mod python_corners;
