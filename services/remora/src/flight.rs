//! `remora report LOG`: one flight's landing metrics, latency chain and plots, from its flight
//! log alone.
//!
//! The landing metrics come from the same [`LandingObserver`] that `remora sitl` feeds live,
//! fed here from the log's GroundTruth, VelocityReference, CarrierEstimate and
//! RateThrustCommand in the recorder's receive order (the order the supervisor saw them in):
//! guidance samples count from the world clock's start (sim time > 0, when offboard engaged).
//! The latency chain is [`crate::latency::LatencyReport`].
//!
//! Plots (`--plots DIR`) are drawn by matplotlib in the project's virtual environment: this
//! module writes `DIR/flight-data.json` (the series below) and runs the embedded script
//! `plots.py` with `.venv/bin/python` (or `$REMORA_PYTHON`). Files: `trajectory.png` (Fig. 7),
//! `inplane-error.png` (Fig. 8), `vertical.png` (Fig. 9), `carrier-velocity.png` (Fig. 5),
//! `latency.png` (histograms).

use crate::landing::LandingObserver;
use crate::latency::LatencyReport;
use crate::report::RunMetrics;
use anyhow::{Context, bail};
use remora_core::Vec3;
use remora_msgs::{
    CarrierEstimate, CarrierStatus, GroundTruth, RateThrustCommand, TOPIC_CARRIER_ESTIMATE,
    TOPIC_GROUND_TRUTH, TOPIC_RATE_THRUST, TOPIC_VELOCITY_REFERENCE, VelocityReference,
};
use remora_recorder::FlightLog;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// The plotting script, run by the venv's Python.
pub const PLOT_SCRIPT: &str = include_str!("plots.py");

/// One flight read back from its log.
#[derive(Debug)]
pub struct FlightReport {
    pub metrics: RunMetrics,
    pub latency: LatencyReport,
    /// Time series for the plots (see [`FlightReport::series`]).
    pub series: Value,
}

fn push3(v: &mut [Vec<f64>; 3], a: &[f64; 3]) {
    for (k, x) in a.iter().enumerate() {
        v[k].push(*x);
    }
}

impl FlightReport {
    /// Reads `log`; `duration_s` is the scenario's time limit (landing counts only within it;
    /// `f64::INFINITY` when unknown), `estimator_period_s` its nominal period.
    pub fn from_log(
        log: &FlightLog,
        duration_s: f64,
        estimator_period_s: f64,
    ) -> anyhow::Result<Self> {
        // unknown limit: the log's own length (a landing it holds happened within it)
        let duration_s = if duration_s.is_finite() {
            duration_s
        } else {
            log.time_range_ns()
                .map_or(0.0, |(a, b)| b.saturating_sub(a) as f64 * 1e-9)
        };
        let mut observer = LandingObserver::new(duration_s, estimator_period_s);
        let mut truth: Option<GroundTruth> = None;
        // series: truth (t, follower xyz, carrier xyz, carrier v), estimate (t, xyz, v, tracking),
        // guidance (t, mode, in-plane error)
        let (mut tt, mut tf, mut tc, mut tv) = (
            Vec::new(),
            [vec![], vec![], vec![]],
            [vec![], vec![], vec![]],
            [vec![], vec![], vec![]],
        );
        let (mut et, mut ep, mut ev, mut etrack) = (
            Vec::new(),
            [vec![], vec![], vec![]],
            [vec![], vec![], vec![]],
            Vec::new(),
        );
        let (mut gt, mut gmode, mut gerr) = (Vec::new(), Vec::new(), Vec::new());
        for r in log.records() {
            match r.topic {
                TOPIC_GROUND_TRUTH => {
                    let t: GroundTruth = r.parse()?;
                    let ts = t.sim_time_s;
                    observer.ground_truth(&t);
                    if ts > 0.0 {
                        // 50 Hz is plenty for plots
                        if tt.last().is_none_or(|l: &f64| ts - l >= 0.02) {
                            tt.push(ts);
                            push3(&mut tf, &t.follower_position_enu_m);
                            push3(&mut tc, &t.carrier_position_enu_m);
                            push3(&mut tv, &t.carrier_velocity_enu_m_s);
                        }
                    }
                    truth = Some(t);
                }
                TOPIC_VELOCITY_REFERENCE => {
                    let v: VelocityReference = r.parse()?;
                    if let Some(t) = truth
                        && let Some((ts, mode, rel)) = observer.velocity_reference(&v, &t)
                    {
                        gt.push(ts);
                        gmode.push(mode as u8);
                        gerr.push(rel.x.hypot(rel.y));
                    }
                }
                TOPIC_CARRIER_ESTIMATE => {
                    let e: CarrierEstimate = r.parse()?;
                    // 50 Hz is plenty for plots
                    if let Some(t) = truth
                        && observer.carrier_estimate(&e, &t)
                        && et.last().is_none_or(|l: &f64| t.sim_time_s - l >= 0.02)
                    {
                        et.push(t.sim_time_s);
                        push3(&mut ep, &e.position_enu_m);
                        push3(&mut ev, &e.velocity_enu_m_s);
                        etrack.push(e.status() == Some(CarrierStatus::Tracking));
                    }
                }
                TOPIC_RATE_THRUST => {
                    let c: RateThrustCommand = r.parse()?;
                    observer.body_rate_command(Vec3::from(c.body_rate_flu_rad_s).norm());
                }
                _ => {}
            }
        }
        let metrics = observer.finish(0);
        let latency = LatencyReport::from_log(log)?;
        let series = json!({
            "truth": {"t": tt, "follower": tf, "carrier": tc, "carrier_velocity": tv},
            "estimate": {"t": et, "position": ep, "velocity": ev, "tracking": etrack},
            "guidance": {"t": gt, "mode": gmode, "inplane_error_m": gerr,
                         "modes": ["synchronize", "approach", "land"]},
            "latency_us": {
                "capture_to_wire": latency.capture_to_wire.values_us(),
                "state_to_wire": latency.state_to_wire.values_us(),
                "stages": latency.stages.iter().map(|(k, d)| (k.to_string(), json!(d.values_us()))).collect::<serde_json::Map<_, _>>(),
            },
            "metrics": serde_json::to_value(&metrics)?,
        });
        Ok(Self {
            metrics,
            latency,
            series,
        })
    }

    /// The report as JSON: `metrics`, `latency_us`, `jitter`.
    pub fn to_json(&self) -> Value {
        json!({
            "metrics": serde_json::to_value(&self.metrics).unwrap_or(Value::Null),
            "latency_us": self.latency.to_json(),
            "jitter": self.latency.jitter_json(),
        })
    }

    /// Writes the series and draws the PNGs into `dir`; returns the files written.
    pub fn plot(&self, dir: &Path, python: &Path) -> anyhow::Result<Vec<PathBuf>> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let data = dir.join("flight-data.json");
        std::fs::write(&data, serde_json::to_vec(&self.series)?)?;
        if !python.exists() {
            bail!(
                "plots need matplotlib in the project's virtual environment, and {} does not \
                 exist: run scripts/bootstrap (or set REMORA_PYTHON to a Python with matplotlib); \
                 the data is in {}",
                python.display(),
                data.display()
            );
        }
        let out = std::process::Command::new(python)
            .arg("-c")
            .arg(PLOT_SCRIPT)
            .arg(&data)
            .arg(dir)
            .output()
            .with_context(|| format!("running {}", python.display()))?;
        if !out.status.success() {
            bail!(
                "the plotting script failed ({}): {}{}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim(),
                if String::from_utf8_lossy(&out.stderr).contains("No module named 'matplotlib'") {
                    " — install it with scripts/bootstrap (requirements.txt pins matplotlib)"
                } else {
                    ""
                }
            );
        }
        Ok(String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(PathBuf::from)
            .collect())
    }
}

/// The Python of the project's virtual environment: `$REMORA_PYTHON`, else `.venv/bin/python`
/// at the repository root of this build (target/<profile>/ is two levels below it), else in
/// the current folder.
pub fn venv_python() -> PathBuf {
    if let Some(p) = std::env::var_os("REMORA_PYTHON") {
        return PathBuf::from(p);
    }
    let from_bin = std::env::current_exe().ok().and_then(|exe| {
        let root = exe.parent()?.parent()?.parent()?.to_path_buf();
        let p = root.join(".venv/bin/python");
        p.exists().then_some(p)
    });
    from_bin.unwrap_or_else(|| PathBuf::from(".venv/bin/python"))
}
