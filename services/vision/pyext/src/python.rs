//! The Python module `remora_vision._bus` (see the crate doc for the table of ports).
//!
//! Every object holds its iceoryx2 resource in an `Option` so that `close()` drops it at a moment
//! the caller chooses (a Python process that only relies on interpreter shutdown leaves a dead
//! node behind, NOTES-APIS). Objects are `unsendable`: used from the thread that created them.
//! Waiting holds the GIL (iceoryx2 ports are not `Send`), in slices of ≤ 50 ms between which
//! pending Python signals are handled, so Ctrl-C and SIGTERM handlers still run promptly.

use crate::convert::checked_marker;
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use remora_bus::iceoryx2::port::listener::ListenerWaitError;
use remora_bus::{FramePublisherOptions, InputGate, SubscriberOptions};
use remora_config::ports::{PortBook, PortError};
use remora_msgs::topic;
use remora_msgs::{
    FollowerState, FrameHeader, GroundTruth, Header, MarkerMeasurement, PixelFormat,
};
use std::time::{Duration, Instant};

create_exception!(
    _bus,
    BusError,
    PyRuntimeError,
    "An iceoryx2 operation of remora-bus failed (message names the service and the cause)."
);
create_exception!(
    _bus,
    ClosedError,
    PyRuntimeError,
    "The port or bus was closed."
);

fn bus_err(e: remora_bus::BusError) -> PyErr {
    BusError::new_err(e.to_string())
}

fn closed(what: &str) -> PyErr {
    ClosedError::new_err(format!("{what} is closed"))
}

/// Waits on a listener in slices, handling Python signals between them.
fn wait_sliced(
    py: Python<'_>,
    timeout_s: f64,
    mut wait: impl FnMut(Duration) -> Result<bool, remora_bus::BusError>,
) -> PyResult<bool> {
    if !(timeout_s.is_finite() && timeout_s >= 0.0) {
        return Err(PyValueError::new_err(format!(
            "timeout_s must be a finite number >= 0 (got {timeout_s})"
        )));
    }
    let deadline = Instant::now() + Duration::from_secs_f64(timeout_s);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match wait(left.min(Duration::from_millis(50))) {
            Ok(true) => return Ok(true),
            Ok(false) => {}
            // a signal interrupted the wait: run its Python handler below, then go on waiting
            Err(remora_bus::BusError::ListenerWait {
                source: ListenerWaitError::InterruptSignal,
                ..
            }) => {}
            Err(e) => return Err(bus_err(e)),
        }
        py.check_signals()?;
        if left.is_zero() || Instant::now() >= deadline {
            return Ok(false);
        }
    }
}

fn header_dict<'py>(d: &Bound<'py, PyDict>, h: &Header) -> PyResult<()> {
    d.set_item("seq", h.seq)?;
    d.set_item("stamp_ns", h.stamp_ns)?;
    d.set_item("origin_ns", h.origin_ns)?;
    d.set_item("publish_ns", h.publish_ns)
}

/// One process's connection to the graph: an iceoryx2 node in `namespace`.
#[pyclass(unsendable, module = "remora_vision._bus")]
struct Bus {
    inner: Option<remora_bus::Bus>,
}

impl Bus {
    fn bus(&self) -> PyResult<&remora_bus::Bus> {
        self.inner.as_ref().ok_or_else(|| closed("bus"))
    }
}

fn buffer(size: usize) -> SubscriberOptions {
    SubscriberOptions::lossless(size)
}

#[pymethods]
impl Bus {
    /// Opens the bus: services `remora/<namespace>/<topic>`, node name `node`.
    #[new]
    fn new(namespace: &str, node: &str) -> PyResult<Self> {
        let inner = remora_bus::Bus::open(namespace, node).map_err(bus_err)?;
        Ok(Self { inner: Some(inner) })
    }

    #[getter]
    fn namespace(&self) -> PyResult<String> {
        Ok(self.bus()?.namespace().to_owned())
    }

    /// Publisher of MarkerMeasurement on `marker`.
    fn marker_publisher(&self) -> PyResult<MarkerPublisher> {
        let inner = self
            .bus()?
            .publisher::<MarkerMeasurement>()
            .map_err(bus_err)?;
        Ok(MarkerPublisher { inner: Some(inner) })
    }

    /// Subscriber of MarkerMeasurement on `marker` (every sample, up to `buffer_size` buffered).
    #[pyo3(signature = (buffer_size = 16))]
    fn marker_subscriber(&self, buffer_size: usize) -> PyResult<MarkerSubscriber> {
        let inner = self
            .bus()?
            .subscriber::<MarkerMeasurement>(buffer(buffer_size))
            .map_err(bus_err)?;
        Ok(MarkerSubscriber { inner: Some(inner) })
    }

    /// Subscriber of GroundTruth on `ground_truth`. `polled`: no listener (publishers spend no
    /// wake-up on it; `wait()` then raises BusError): for a reader that drains on its own clock.
    #[pyo3(signature = (buffer_size = 16, polled = false))]
    fn ground_truth_subscriber(
        &self,
        buffer_size: usize,
        polled: bool,
    ) -> PyResult<GroundTruthSubscriber> {
        let options = if polled {
            buffer(buffer_size).polled()
        } else {
            buffer(buffer_size)
        };
        let inner = self
            .bus()?
            .subscriber::<GroundTruth>(options)
            .map_err(bus_err)?;
        Ok(GroundTruthSubscriber { inner: Some(inner) })
    }

    /// Subscriber of FollowerState on `follower_state`, polled (no listener: the vision loop
    /// takes the newest state on its own clock, once per frame). Every received sample passes an
    /// input gate (validated, in sequence, no older than `max_age_s` on arrival); refused ones
    /// are counted (`counters()`), never returned.
    #[pyo3(signature = (max_age_s, buffer_size = 16))]
    fn follower_state_subscriber(
        &self,
        max_age_s: f64,
        buffer_size: usize,
    ) -> PyResult<FollowerStateSubscriber> {
        if !(max_age_s.is_finite() && max_age_s > 0.0) {
            return Err(PyValueError::new_err(format!(
                "follower_state_subscriber: max_age_s must be > 0 s (got {max_age_s})"
            )));
        }
        let inner = self
            .bus()?
            .subscriber::<FollowerState>(buffer(buffer_size).polled())
            .map_err(bus_err)?;
        let gate = InputGate::new("follower_state", (max_age_s * 1e9) as u64);
        Ok(FollowerStateSubscriber::new(inner, gate))
    }

    /// Publisher of FollowerState on `follower_state` (tests and tools; the MAVLink bridge
    /// publishes it).
    fn follower_state_publisher(&self) -> PyResult<FollowerStatePublisher> {
        let inner = self.bus()?.publisher::<FollowerState>().map_err(bus_err)?;
        Ok(FollowerStatePublisher { inner: Some(inner) })
    }

    /// Publisher of GroundTruth on `ground_truth` (tests and tools; the simulator publishes it).
    fn ground_truth_publisher(&self) -> PyResult<GroundTruthPublisher> {
        let inner = self.bus()?.publisher::<GroundTruth>().map_err(bus_err)?;
        Ok(GroundTruthPublisher { inner: Some(inner) })
    }

    /// Camera-frame publisher on `camera_frame`; frames up to `max_frame_bytes` bytes.
    fn frame_publisher(&self, max_frame_bytes: usize) -> PyResult<FramePublisher> {
        let inner = self
            .bus()?
            .frame_publisher(FramePublisherOptions { max_frame_bytes })
            .map_err(bus_err)?;
        Ok(FramePublisher { inner: Some(inner) })
    }

    /// Camera-frame subscriber on `camera_frame` (`buffer_size` ≤ 4 frames, newest kept).
    #[pyo3(signature = (buffer_size = 2))]
    fn frame_subscriber(&self, buffer_size: usize) -> PyResult<FrameSubscriber> {
        let inner = self
            .bus()?
            .frame_subscriber(buffer(buffer_size))
            .map_err(bus_err)?;
        Ok(FrameSubscriber { inner: Some(inner) })
    }

    /// Removes the resources of dead iceoryx2 nodes (any namespace); returns the counts.
    fn cleanup_dead_nodes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = self.bus()?.cleanup_dead_nodes().map_err(bus_err)?;
        let d = PyDict::new(py);
        d.set_item("alive", r.alive)?;
        d.set_item("dead", r.dead)?;
        d.set_item("removed", r.removed)?;
        d.set_item("failed", r.failed)?;
        d.set_item("other", r.other)?;
        Ok(d)
    }

    /// Drops the node (close every port first). Idempotent.
    fn close(&mut self) {
        self.inner = None;
    }

    #[getter]
    fn closed(&self) -> bool {
        self.inner.is_none()
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    fn __exit__(
        &mut self,
        _t: Option<Bound<'_, PyAny>>,
        _v: Option<Bound<'_, PyAny>>,
        _tb: Option<Bound<'_, PyAny>>,
    ) -> bool {
        self.close();
        false
    }
}

/// The ports of one process of the graph (`shared/config/src/graph.rs`), opened on a [`Bus`]
/// as its entry says (buffering, polled or not, the gate's age limit from the configuration):
/// a port the entry does not list is refused with `ValueError` naming the process and the
/// topic, as is one opened twice; `finish()` raises if a port of the entry is left unopened.
#[pyclass(unsendable, module = "remora_vision._bus")]
struct Ports {
    bus: Py<Bus>,
    book: PortBook,
}

fn port_err(e: PortError) -> PyErr {
    match e {
        PortError::Bus(e) => bus_err(e),
        other => PyValueError::new_err(other.to_string()),
    }
}

#[pymethods]
impl Ports {
    /// The ports of the graph process whose binary or module is `process` (`remora_vision`,
    /// `remora_vision.render`) on `bus`; `config_json`: the effective configuration as JSON
    /// (the `"config"` of `load_settings()`), from which the age limits are read.
    #[new]
    fn new(bus: Py<Bus>, process: &str, config_json: &str) -> PyResult<Self> {
        let spec = remora_config::graph::by_binary(process).ok_or_else(|| {
            PyValueError::new_err(format!(
                "no process {process:?} in the graph (shared/config/src/graph.rs)"
            ))
        })?;
        let config: remora_config::Config = serde_json::from_str(config_json)
            .map_err(|e| PyValueError::new_err(format!("config_json: {e}")))?;
        let book = PortBook::new(&spec, &config).map_err(port_err)?;
        Ok(Self { bus, book })
    }

    /// The graph entry's name (`vision`, `camera`).
    #[getter]
    fn process(&self) -> &'static str {
        self.book.spec().name
    }

    /// The subscriber of the input `topic`: FollowerStateSubscriber (gated with the entry's age
    /// limit), GroundTruthSubscriber, MarkerSubscriber or FrameSubscriber.
    fn input(&mut self, py: Python<'_>, topic: &str) -> PyResult<Py<PyAny>> {
        let b = self.bus.borrow(py);
        let bus = b.bus()?;
        let book = &mut self.book;
        Ok(match topic {
            remora_msgs::TOPIC_FOLLOWER_STATE => {
                let (sub, gate) = book
                    .input(bus, topic::FOLLOWER_STATE)
                    .map_err(port_err)?
                    .into_parts();
                Py::new(py, FollowerStateSubscriber::new(sub, gate))?.into_any()
            }
            remora_msgs::TOPIC_GROUND_TRUTH => {
                // ungated: the render loop judges the newest sample's age itself, against
                // the entry's limit (`max_age_ns`)
                let (sub, _) = book
                    .input(bus, topic::GROUND_TRUTH)
                    .map_err(port_err)?
                    .into_parts();
                Py::new(py, GroundTruthSubscriber { inner: Some(sub) })?.into_any()
            }
            remora_msgs::TOPIC_MARKER => {
                let (sub, _) = book
                    .input(bus, topic::MARKER)
                    .map_err(port_err)?
                    .into_parts();
                Py::new(py, MarkerSubscriber { inner: Some(sub) })?.into_any()
            }
            remora_msgs::TOPIC_CAMERA_FRAME => {
                let sub = book
                    .frame_input(bus, topic::CAMERA_FRAME)
                    .map_err(port_err)?;
                Py::new(py, FrameSubscriber { inner: Some(sub) })?.into_any()
            }
            other => return Err(no_port(other, "input")),
        })
    }

    /// The publisher of the output `topic`: MarkerPublisher, or FramePublisher (frames up to
    /// `max_frame_bytes` bytes).
    #[pyo3(signature = (topic, max_frame_bytes = None))]
    fn output(
        &mut self,
        py: Python<'_>,
        topic: &str,
        max_frame_bytes: Option<usize>,
    ) -> PyResult<Py<PyAny>> {
        let b = self.bus.borrow(py);
        let bus = b.bus()?;
        let book = &mut self.book;
        Ok(match topic {
            remora_msgs::TOPIC_MARKER => {
                let p = book.output(bus, topic::MARKER).map_err(port_err)?;
                Py::new(py, MarkerPublisher { inner: Some(p) })?.into_any()
            }
            remora_msgs::TOPIC_CAMERA_FRAME => {
                let max_frame_bytes = max_frame_bytes.ok_or_else(|| {
                    PyValueError::new_err("output(\"camera_frame\") needs max_frame_bytes")
                })?;
                let options = FramePublisherOptions { max_frame_bytes };
                let p = book
                    .frame_output(bus, topic::CAMERA_FRAME, options)
                    .map_err(port_err)?;
                Py::new(py, FramePublisher { inner: Some(p) })?.into_any()
            }
            other => return Err(no_port(other, "output")),
        })
    }

    /// The age limit of the input `topic`, ns, as the entry declares it (`None`: unlimited, or
    /// not an input): the render camera judges its newest ground truth against it.
    fn max_age_ns(&self, topic: &str) -> Option<u64> {
        self.book.max_age_ns(topic)
    }

    /// Raises ValueError naming the ports of the entry not opened yet.
    fn finish(&self) -> PyResult<()> {
        self.book.finish().map_err(port_err)
    }
}

fn no_port(topic: &str, direction: &str) -> PyErr {
    PyValueError::new_err(format!(
        "the extension has no {direction} port for topic {topic:?}"
    ))
}

/// Publishes MarkerMeasurement; every sample is validated first.
#[pyclass(unsendable, module = "remora_vision._bus")]
struct MarkerPublisher {
    inner: Option<remora_bus::Publisher<MarkerMeasurement>>,
}

#[pymethods]
impl MarkerPublisher {
    /// Validates and publishes one processed frame; returns the sequence number given.
    /// `stamp_ns` = capture time of the frame (CLOCK_MONOTONIC ns); `origin_ns` defaults to it.
    /// Raises ValueError (and publishes nothing) on a non-finite value, a value out of range,
    /// undefined flags, z ≤ 0 for a detection, a covariance that is not 9 numbers (row-major
    /// 3 × 3, camera frame, m²) or not symmetric positive semi-definite, or non-zero fields for a
    /// non-detection.
    /// `corners_px`: the marker's four image corners (8 numbers, px, ArUco's order: u0, v0, …,
    /// u3, v3); `roi_px`: the region it was found in (x0, y0, x1, y1, px); both default to zeros
    /// (not given).
    #[pyo3(signature = (*, stamp_ns, detected, position_camera_m = (0.0, 0.0, 0.0),
        covariance_camera_m2 = None, corners_px = None, roi_px = None, reprojection_error_px = 0.0,
        quality = 0.0, marker_id = 0, flags = 0, origin_ns = None))]
    #[allow(clippy::too_many_arguments)]
    fn publish(
        &mut self,
        stamp_ns: u64,
        detected: bool,
        position_camera_m: (f64, f64, f64),
        covariance_camera_m2: Option<Vec<f64>>,
        corners_px: Option<Vec<f64>>,
        roi_px: Option<Vec<f64>>,
        reprojection_error_px: f64,
        quality: f64,
        marker_id: u32,
        flags: u32,
        origin_ns: Option<u64>,
    ) -> PyResult<u64> {
        let publisher = self
            .inner
            .as_mut()
            .ok_or_else(|| closed("marker publisher"))?;
        let (x, y, z) = position_camera_m;
        let covariance: [f64; 9] = fixed(
            covariance_camera_m2,
            "covariance_camera_m2",
            "row-major 3 x 3, m^2",
        )?;
        let corners: [f64; 8] = fixed(corners_px, "corners_px", "u0, v0, ..., u3, v3, px")?;
        let roi: [f64; 4] = fixed(roi_px, "roi_px", "x0, y0, x1, y1, px")?;
        let header = Header::stamped(stamp_ns, origin_ns.unwrap_or(stamp_ns));
        let sample = checked_marker(MarkerMeasurement {
            position_camera_m: [x, y, z],
            covariance_camera_m2: covariance,
            corners_px: corners,
            roi_px: roi,
            reprojection_error_px,
            quality,
            marker_id,
            flags,
            detected: u8::from(detected),
            ..MarkerMeasurement::no_detection(header)
        })
        .map_err(|e| PyValueError::new_err(format!("MarkerMeasurement not published: {e}")))?;
        publisher.publish(sample).map_err(bus_err)
    }

    #[getter]
    fn last_seq(&self) -> PyResult<u64> {
        Ok(self
            .inner
            .as_ref()
            .ok_or_else(|| closed("marker publisher"))?
            .last_seq())
    }

    fn close(&mut self) {
        self.inner = None;
    }
}

/// `N` numbers from an optional list (None: zeros), else ValueError naming `field`.
fn fixed<const N: usize>(v: Option<Vec<f64>>, field: &str, what: &str) -> PyResult<[f64; N]> {
    match v {
        None => Ok([0.0; N]),
        Some(v) => v.try_into().map_err(|v: Vec<f64>| {
            PyValueError::new_err(format!(
                "MarkerMeasurement not published: {field} must be {N} numbers ({what}), got {}",
                v.len()
            ))
        }),
    }
}

fn marker_dict<'py>(
    py: Python<'py>,
    m: &MarkerMeasurement,
    received_ns: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    header_dict(&d, &m.header)?;
    d.set_item("received_ns", received_ns)?;
    d.set_item("position_camera_m", m.position_camera_m.to_vec())?;
    d.set_item("covariance_camera_m2", m.covariance_camera_m2.to_vec())?;
    d.set_item("corners_px", m.corners_px.to_vec())?;
    d.set_item("roi_px", m.roi_px.to_vec())?;
    d.set_item("reprojection_error_px", m.reprojection_error_px)?;
    d.set_item("quality", m.quality)?;
    d.set_item("marker_id", m.marker_id)?;
    d.set_item("flags", m.flags)?;
    d.set_item("detected", m.detected)?;
    Ok(d)
}

/// Receives MarkerMeasurement as dicts.
#[pyclass(unsendable, module = "remora_vision._bus")]
struct MarkerSubscriber {
    inner: Option<remora_bus::Subscriber<MarkerMeasurement>>,
}

#[pymethods]
impl MarkerSubscriber {
    /// The oldest buffered sample as a dict, or None.
    fn receive<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let s = self
            .inner
            .as_ref()
            .ok_or_else(|| closed("marker subscriber"))?;
        match s.receive().map_err(bus_err)? {
            Some(rx) => Ok(Some(marker_dict(py, &rx.sample, rx.received_ns)?)),
            None => Ok(None),
        }
    }

    /// Blocks until a publisher notifies or `timeout_s` passes; True if notified.
    fn wait(&self, py: Python<'_>, timeout_s: f64) -> PyResult<bool> {
        let s = self
            .inner
            .as_ref()
            .ok_or_else(|| closed("marker subscriber"))?;
        wait_sliced(py, timeout_s, |d| s.wait(d))
    }

    fn close(&mut self) {
        self.inner = None;
    }
}

fn ground_truth_dict<'py>(
    py: Python<'py>,
    g: &GroundTruth,
    received_ns: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    header_dict(&d, &g.header)?;
    d.set_item("received_ns", received_ns)?;
    d.set_item("sim_time_s", g.sim_time_s)?;
    d.set_item(
        "follower_position_enu_m",
        g.follower_position_enu_m.to_vec(),
    )?;
    d.set_item(
        "follower_velocity_enu_m_s",
        g.follower_velocity_enu_m_s.to_vec(),
    )?;
    d.set_item(
        "follower_attitude_enu_flu",
        g.follower_attitude_enu_flu.to_vec(),
    )?;
    d.set_item(
        "follower_body_rate_flu_rad_s",
        g.follower_body_rate_flu_rad_s.to_vec(),
    )?;
    d.set_item("carrier_position_enu_m", g.carrier_position_enu_m.to_vec())?;
    d.set_item(
        "carrier_velocity_enu_m_s",
        g.carrier_velocity_enu_m_s.to_vec(),
    )?;
    d.set_item(
        "carrier_acceleration_enu_m_s2",
        g.carrier_acceleration_enu_m_s2.to_vec(),
    )?;
    d.set_item(
        "carrier_attitude_enu_flu",
        g.carrier_attitude_enu_flu.to_vec(),
    )?;
    d.set_item("deck_radius_m", g.deck_radius_m)?;
    d.set_item("armed", g.armed)?;
    d.set_item("contact", g.contact)?;
    Ok(d)
}

/// Receives GroundTruth as dicts (only the SITL camera and tests may read it).
#[pyclass(unsendable, module = "remora_vision._bus")]
struct GroundTruthSubscriber {
    inner: Option<remora_bus::Subscriber<GroundTruth>>,
}

#[pymethods]
impl GroundTruthSubscriber {
    /// The oldest buffered sample as a dict, or None.
    fn receive<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let s = self
            .inner
            .as_ref()
            .ok_or_else(|| closed("ground-truth subscriber"))?;
        match s.receive().map_err(bus_err)? {
            Some(rx) => Ok(Some(ground_truth_dict(py, &rx.sample, rx.received_ns)?)),
            None => Ok(None),
        }
    }

    /// Empties the buffer and returns the newest sample, or None.
    fn latest<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let s = self
            .inner
            .as_ref()
            .ok_or_else(|| closed("ground-truth subscriber"))?;
        match s.latest().map_err(bus_err)? {
            Some(rx) => Ok(Some(ground_truth_dict(py, &rx.sample, rx.received_ns)?)),
            None => Ok(None),
        }
    }

    /// Blocks until a publisher notifies or `timeout_s` passes; True if notified.
    fn wait(&self, py: Python<'_>, timeout_s: f64) -> PyResult<bool> {
        let s = self
            .inner
            .as_ref()
            .ok_or_else(|| closed("ground-truth subscriber"))?;
        wait_sliced(py, timeout_s, |d| s.wait(d))
    }

    fn close(&mut self) {
        self.inner = None;
    }
}

fn follower_state_dict<'py>(
    py: Python<'py>,
    f: &FollowerState,
    received_ns: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    header_dict(&d, &f.header)?;
    d.set_item("received_ns", received_ns)?;
    d.set_item("position_enu_m", f.position_enu_m.to_vec())?;
    d.set_item("velocity_enu_m_s", f.velocity_enu_m_s.to_vec())?;
    d.set_item("attitude_enu_flu", f.attitude_enu_flu.to_vec())?;
    d.set_item("body_rate_flu_rad_s", f.body_rate_flu_rad_s.to_vec())?;
    Ok(d)
}

/// A FollowerState's stamp (ns) and attitude [w, x, y, z] (FLU → ENU).
type StampedAttitude = (u64, (f64, f64, f64, f64));

/// Receives FollowerState as dicts, through an input gate.
#[pyclass(unsendable, module = "remora_vision._bus")]
struct FollowerStateSubscriber {
    inner: Option<remora_bus::Subscriber<FollowerState>>,
    gate: InputGate,
}

impl FollowerStateSubscriber {
    fn new(subscriber: remora_bus::Subscriber<FollowerState>, gate: InputGate) -> Self {
        Self {
            inner: Some(subscriber),
            gate,
        }
    }
}

impl FollowerStateSubscriber {
    /// Drains the buffer: every sample the input gate admits, oldest first.
    fn admitted(&mut self) -> PyResult<Vec<remora_bus::Received<FollowerState>>> {
        let s = self
            .inner
            .as_ref()
            .ok_or_else(|| closed("follower-state subscriber"))?;
        let mut out = Vec::new();
        while let Some(rx) = s.receive().map_err(bus_err)? {
            if self.gate.admit(&rx, now_ns()).is_ok() {
                out.push(rx);
            }
        }
        Ok(out)
    }
}

#[pymethods]
impl FollowerStateSubscriber {
    /// Drains the buffer and returns the newest admitted sample as a dict (keys: the header's,
    /// `received_ns`, `position_enu_m`, `velocity_enu_m_s`, `attitude_enu_flu` [w, x, y, z]
    /// FLU → ENU, `body_rate_flu_rad_s`), or None if nothing new was admitted.
    fn latest<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        match self.admitted()?.pop() {
            Some(rx) => Ok(Some(follower_state_dict(py, &rx.sample, rx.received_ns)?)),
            None => Ok(None),
        }
    }

    /// Drains the buffer and returns every admitted sample as a dict, oldest first.
    fn drain<'py>(&mut self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.admitted()?
            .iter()
            .map(|rx| follower_state_dict(py, &rx.sample, rx.received_ns))
            .collect()
    }

    /// Drains the buffer like `drain` and returns every admitted sample's `(stamp_ns,
    /// (w, x, y, z))` (the header's stamp and `attitude_enu_flu`, FLU → ENU), oldest first: what
    /// the attitude prior reads, without a dict per sample.
    fn drain_attitudes(&mut self) -> PyResult<Vec<StampedAttitude>> {
        Ok(self
            .admitted()?
            .iter()
            .map(|rx| {
                let q = rx.sample.attitude_enu_flu;
                (rx.sample.header.stamp_ns, (q[0], q[1], q[2], q[3]))
            })
            .collect())
    }

    /// The gate's counts: `accepted`, `nonfinite`, `out_of_range`, `out_of_order`, `stale`,
    /// `future`, `rejected` (their sum).
    fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = self.gate.counters();
        let d = PyDict::new(py);
        d.set_item("accepted", c.accepted)?;
        d.set_item("nonfinite", c.nonfinite)?;
        d.set_item("out_of_range", c.out_of_range)?;
        d.set_item("out_of_order", c.out_of_order)?;
        d.set_item("stale", c.stale)?;
        d.set_item("future", c.future)?;
        d.set_item("rejected", c.rejected())?;
        Ok(d)
    }

    fn close(&mut self) {
        self.inner = None;
    }
}

/// Publishes FollowerState (tests and tools).
#[pyclass(unsendable, module = "remora_vision._bus")]
struct FollowerStatePublisher {
    inner: Option<remora_bus::Publisher<FollowerState>>,
}

#[pymethods]
impl FollowerStatePublisher {
    /// Publishes one state; `validate`: refuse an invalid one with ValueError (default). With
    /// `validate=False` it is sent as given (tests of the subscriber's gate).
    #[pyo3(signature = (*, stamp_ns, attitude_enu_flu, position_enu_m = [0.0; 3],
        velocity_enu_m_s = [0.0; 3], body_rate_flu_rad_s = [0.0; 3], validate = true))]
    fn publish(
        &mut self,
        stamp_ns: u64,
        attitude_enu_flu: [f64; 4],
        position_enu_m: [f64; 3],
        velocity_enu_m_s: [f64; 3],
        body_rate_flu_rad_s: [f64; 3],
        validate: bool,
    ) -> PyResult<u64> {
        let publisher = self
            .inner
            .as_mut()
            .ok_or_else(|| closed("follower-state publisher"))?;
        let s = FollowerState {
            header: Header::stamped(stamp_ns, 0),
            position_enu_m,
            velocity_enu_m_s,
            attitude_enu_flu,
            body_rate_flu_rad_s,
        };
        if validate {
            s.validate()
                .map_err(|e| PyValueError::new_err(format!("FollowerState not published: {e}")))?;
        }
        publisher.publish(s).map_err(bus_err)
    }

    fn close(&mut self) {
        self.inner = None;
    }
}

fn get<'py, T: for<'a> FromPyObject<'a, 'py>>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<T>
where
    for<'a> <T as FromPyObject<'a, 'py>>::Error: Into<PyErr>,
{
    let v = d
        .get_item(key)?
        .ok_or_else(|| PyValueError::new_err(format!("GroundTruth: missing field {key:?}")))?;
    v.extract::<T>().map_err(|e| {
        PyValueError::new_err(format!("GroundTruth.{key}: {}", Into::<PyErr>::into(e)))
    })
}

/// Publishes GroundTruth from dicts with the field names of the Rust struct.
#[pyclass(unsendable, module = "remora_vision._bus")]
struct GroundTruthPublisher {
    inner: Option<remora_bus::Publisher<GroundTruth>>,
}

#[pymethods]
impl GroundTruthPublisher {
    /// Validates and publishes `sample` (keys: `stamp_ns`, `sim_time_s`, `follower_*`,
    /// `carrier_*`, `deck_radius_m`, optional `armed`, `contact`); ValueError if invalid.
    fn publish(&mut self, sample: &Bound<'_, PyDict>) -> PyResult<u64> {
        let publisher = self
            .inner
            .as_mut()
            .ok_or_else(|| closed("ground-truth publisher"))?;
        let stamp_ns: u64 = get(sample, "stamp_ns")?;
        let opt_u8 = |key: &str| -> PyResult<u8> {
            match sample.get_item(key)? {
                Some(v) => v.extract::<u8>(),
                None => Ok(0),
            }
        };
        let g = GroundTruth {
            header: Header::stamped(stamp_ns, 0),
            sim_time_s: get(sample, "sim_time_s")?,
            follower_position_enu_m: get(sample, "follower_position_enu_m")?,
            follower_velocity_enu_m_s: get(sample, "follower_velocity_enu_m_s")?,
            follower_attitude_enu_flu: get(sample, "follower_attitude_enu_flu")?,
            follower_body_rate_flu_rad_s: get(sample, "follower_body_rate_flu_rad_s")?,
            carrier_position_enu_m: get(sample, "carrier_position_enu_m")?,
            carrier_velocity_enu_m_s: get(sample, "carrier_velocity_enu_m_s")?,
            carrier_acceleration_enu_m_s2: get(sample, "carrier_acceleration_enu_m_s2")?,
            carrier_attitude_enu_flu: get(sample, "carrier_attitude_enu_flu")?,
            deck_radius_m: get(sample, "deck_radius_m")?,
            armed: opt_u8("armed")?,
            contact: opt_u8("contact")?,
            reserved: [0; 6],
        };
        g.validate()
            .map_err(|e| PyValueError::new_err(format!("GroundTruth not published: {e}")))?;
        publisher.publish(g).map_err(bus_err)
    }

    fn close(&mut self) {
        self.inner = None;
    }
}

/// Publishes camera frames.
#[pyclass(unsendable, module = "remora_vision._bus")]
struct FramePublisher {
    inner: Option<remora_bus::FramePublisher>,
}

#[pymethods]
impl FramePublisher {
    /// Copies `pixels` (rows `stride` bytes apart, top first) into shared memory and publishes
    /// it with its header; `capture_ns` = mid-exposure time (CLOCK_MONOTONIC ns). `pixel_format`:
    /// 0 GRAY8, 1 RGB8, 2 BGR8; `stride` defaults to packed rows. ValueError for a header that
    /// does not fit the payload.
    #[pyo3(signature = (pixels, *, width, height, capture_ns, pixel_format = 0, stride = None,
        exposure_s = 0.0, gain_db = 0.0))]
    #[allow(clippy::too_many_arguments)]
    fn publish(
        &mut self,
        pixels: &[u8],
        width: u32,
        height: u32,
        capture_ns: u64,
        pixel_format: u32,
        stride: Option<u32>,
        exposure_s: f64,
        gain_db: f64,
    ) -> PyResult<u64> {
        let publisher = self
            .inner
            .as_mut()
            .ok_or_else(|| closed("frame publisher"))?;
        let format = PixelFormat::try_from(pixel_format)
            .map_err(|e| PyValueError::new_err(format!("frame not published: {e}")))?;
        let mut header = FrameHeader::packed(capture_ns, width, height, format);
        if let Some(s) = stride {
            header.stride_bytes = s;
        }
        header.exposure_s = exposure_s;
        header.gain_db = gain_db;
        header
            .validate_with_payload(pixels.len())
            .map_err(|e| PyValueError::new_err(format!("frame not published: {e}")))?;
        publisher.publish(header, pixels).map_err(bus_err)
    }

    #[getter]
    fn max_frame_bytes(&self) -> PyResult<usize> {
        Ok(self
            .inner
            .as_ref()
            .ok_or_else(|| closed("frame publisher"))?
            .max_frame_bytes())
    }

    fn close(&mut self) {
        self.inner = None;
    }
}

/// Receives camera frames.
#[pyclass(unsendable, module = "remora_vision._bus")]
struct FrameSubscriber {
    inner: Option<remora_bus::FrameSubscriber>,
}

#[pymethods]
impl FrameSubscriber {
    /// The oldest buffered frame, or None. At most two frames may be alive at once (iceoryx2's
    /// borrowed-sample limit): drop a Frame (and every numpy view of it) when done.
    fn receive(&self) -> PyResult<Option<Frame>> {
        let s = self
            .inner
            .as_ref()
            .ok_or_else(|| closed("frame subscriber"))?;
        Ok(s.receive().map_err(bus_err)?.map(Frame::new))
    }

    /// Empties the buffer and returns the newest frame (older ones released), or None.
    fn latest(&self) -> PyResult<Option<Frame>> {
        let s = self
            .inner
            .as_ref()
            .ok_or_else(|| closed("frame subscriber"))?;
        Ok(s.latest().map_err(bus_err)?.map(Frame::new))
    }

    /// Blocks until a publisher notifies or `timeout_s` passes; True if notified.
    fn wait(&self, py: Python<'_>, timeout_s: f64) -> PyResult<bool> {
        let s = self
            .inner
            .as_ref()
            .ok_or_else(|| closed("frame subscriber"))?;
        wait_sliced(py, timeout_s, |d| s.wait(d))
    }

    fn close(&mut self) {
        self.inner = None;
    }
}

/// One received frame, still in shared memory. `numpy.asarray(frame)` is a read-only view on
/// the sample (zero copy; the array keeps the Frame, hence the sample, alive). The view has
/// shape (height, width) for GRAY8, (height, width, 3) otherwise, rows `stride` bytes apart.
#[pyclass(unsendable, module = "remora_vision._bus")]
struct Frame {
    frame: remora_bus::Frame,
    error: Option<String>,
}

impl Frame {
    fn new(frame: remora_bus::Frame) -> Self {
        let error = frame
            .header()
            .validate_with_payload(frame.pixels().len())
            .err()
            .map(|e| format!("corrupt frame header: {e}"));
        Self { frame, error }
    }
}

#[pymethods]
impl Frame {
    #[getter]
    fn width(&self) -> u32 {
        self.frame.header().width_px
    }
    #[getter]
    fn height(&self) -> u32 {
        self.frame.header().height_px
    }
    #[getter]
    fn stride(&self) -> u32 {
        self.frame.header().stride_bytes
    }
    #[getter]
    fn pixel_format(&self) -> u32 {
        self.frame.header().pixel_format
    }
    /// Capture time (mid-exposure), CLOCK_MONOTONIC ns (`header.stamp_ns`).
    #[getter]
    fn capture_ns(&self) -> u64 {
        self.frame.header().header.stamp_ns
    }
    #[getter]
    fn origin_ns(&self) -> u64 {
        self.frame.header().header.origin_ns
    }
    #[getter]
    fn seq(&self) -> u64 {
        self.frame.header().header.seq
    }
    #[getter]
    fn publish_ns(&self) -> u64 {
        self.frame.header().header.publish_ns
    }
    #[getter]
    fn received_ns(&self) -> u64 {
        self.frame.received_ns()
    }
    #[getter]
    fn exposure_s(&self) -> f64 {
        self.frame.header().exposure_s
    }
    #[getter]
    fn gain_db(&self) -> f64 {
        self.frame.header().gain_db
    }
    /// Bytes of the payload.
    #[getter]
    fn nbytes(&self) -> usize {
        self.frame.pixels().len()
    }
    /// None for a well-formed frame, else why its header does not describe its payload.
    #[getter]
    fn error(&self) -> Option<String> {
        self.error.clone()
    }
    /// Address of the first pixel in this process (for zero-copy checks).
    #[getter]
    fn address(&self) -> usize {
        self.frame.pixels().as_ptr() as usize
    }

    /// numpy's array interface (v3): a read-only view on the shared-memory payload.
    #[getter]
    fn __array_interface__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        if let Some(e) = &self.error {
            return Err(PyValueError::new_err(e.clone()));
        }
        let h = self.frame.header();
        let (width, height, stride) = (
            h.width_px as usize,
            h.height_px as usize,
            h.stride_bytes as usize,
        );
        let d = PyDict::new(py);
        d.set_item("version", 3)?;
        d.set_item("typestr", "|u1")?;
        d.set_item("data", (self.frame.pixels().as_ptr() as usize, true))?;
        match h.format() {
            Some(PixelFormat::Gray8) => {
                d.set_item("shape", (height, width))?;
                d.set_item("strides", (stride, 1usize))?;
            }
            _ => {
                d.set_item("shape", (height, width, 3usize))?;
                d.set_item("strides", (stride, 3usize, 1usize))?;
            }
        }
        Ok(d)
    }
}

/// CLOCK_MONOTONIC of this host, ns: the clock of every header stamp (= time.monotonic_ns()).
#[pyfunction]
fn now_ns() -> u64 {
    remora_bus::now_ns()
}

/// The configuration file, the scenario (its `[config]` overrides) and the namespace override,
/// loaded and validated by the graph's one loader (remora_config), as JSON; `ValueError` with
/// the loader's message (the key and its allowed range) on a bad file.
#[pyfunction]
#[pyo3(signature = (config=None, scenario=None, namespace=None))]
fn load_settings(
    config: Option<&str>,
    scenario: Option<&str>,
    namespace: Option<&str>,
) -> PyResult<String> {
    crate::settings::load_settings_json(config, scenario, namespace).map_err(PyValueError::new_err)
}

/// remora's shared-memory ports for Python (iceoryx2 via remora-bus; types from remora-msgs).
#[pymodule]
fn _bus(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Bus>()?;
    m.add_class::<Ports>()?;
    m.add_class::<MarkerPublisher>()?;
    m.add_class::<MarkerSubscriber>()?;
    m.add_class::<GroundTruthPublisher>()?;
    m.add_class::<GroundTruthSubscriber>()?;
    m.add_class::<FollowerStatePublisher>()?;
    m.add_class::<FollowerStateSubscriber>()?;
    m.add_class::<FramePublisher>()?;
    m.add_class::<FrameSubscriber>()?;
    m.add_class::<Frame>()?;
    m.add_function(wrap_pyfunction!(now_ns, m)?)?;
    m.add_function(wrap_pyfunction!(load_settings, m)?)?;
    m.add_function(wrap_pyfunction!(crate::python_corners::fit_steps, m)?)?;
    m.add_function(wrap_pyfunction!(crate::python_corners::edges, m)?)?;
    m.add_function(wrap_pyfunction!(crate::python_corners::distort, m)?)?;
    m.add_function(wrap_pyfunction!(crate::python_corners::pose_covariance, m)?)?;
    m.add("BusError", m.py().get_type::<BusError>())?;
    m.add("ClosedError", m.py().get_type::<ClosedError>())?;
    m.add("MARKER_FLAG_SUBPIXEL", remora_msgs::MARKER_FLAG_SUBPIXEL)?;
    m.add("MARKER_FLAG_AMBIGUOUS", remora_msgs::MARKER_FLAG_AMBIGUOUS)?;
    m.add("MARKER_FLAG_AT_BORDER", remora_msgs::MARKER_FLAG_AT_BORDER)?;
    m.add("PIXEL_FORMAT_GRAY8", PixelFormat::Gray8 as u32)?;
    m.add("PIXEL_FORMAT_RGB8", PixelFormat::Rgb8 as u32)?;
    m.add("PIXEL_FORMAT_BGR8", PixelFormat::Bgr8 as u32)?;
    m.add(
        "MARKER_TYPE_NAME",
        <MarkerMeasurement as remora_msgs::Message>::TYPE_NAME,
    )?;
    m.add("TOPIC_MARKER", remora_msgs::TOPIC_MARKER)?;
    m.add("TOPIC_CAMERA_FRAME", remora_msgs::TOPIC_CAMERA_FRAME)?;
    m.add("TOPIC_GROUND_TRUTH", remora_msgs::TOPIC_GROUND_TRUTH)?;
    m.add("TOPIC_FOLLOWER_STATE", remora_msgs::TOPIC_FOLLOWER_STATE)?;
    Ok(())
}
