//! `remora envelope`: the landing envelope around a scenario. Reads a scenario (its camera,
//! deck, Follower start, wind direction and gusts, `[config]`), sweeps the Carrier's speed, its
//! turn rate and the mean wind, flies a lockstep campaign per cell, and writes
//! `DIR/envelope.json` (`{"axes": {...}, "cells": [...]}`) and `DIR/envelope.png` (a heat map
//! of the success rate per wind value, speed × turn rate, the touchdown p95 written in each
//! cell), drawn by `envelope.py` with the project's virtual environment.
//!
//! A cell's Carrier starts where the scenario's starts (t = 0) and flies east at the cell's
//! speed: straight for turn rate 0, else a counter-clockwise circle of radius speed / turn rate
//! (centripetal acceleration speed × turn rate); speed 0 is a hovering Carrier. The cell's wind
//! has the scenario's mean direction (east if it has none) and the cell's magnitude.

use crate::lockstep::{self, Setup};
use crate::report::{CampaignReport, RunMetrics};
use anyhow::{Context, bail};
use remora_config::{Config, Scenario, TrajectoryKind};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The plotting script (matplotlib), run as `python -c <script> envelope.json envelope.png`.
pub const PLOT_SCRIPT: &str = include_str!("envelope.py");

/// The swept values.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Axes {
    /// Carrier speed, m/s, ≥ 0.
    pub speed_m_s: Vec<f64>,
    /// Carrier turn rate, rad/s, ≥ 0 (0 = straight line).
    pub turn_rate_rad_s: Vec<f64>,
    /// Mean wind acceleration on the Follower, m/s², ≥ 0.
    pub wind_m_s2: Vec<f64>,
}

impl Axes {
    /// The default sweep: speed 0–1.5 m/s, turn rate 0–0.8 rad/s, the scenario's wind
    /// magnitude: 7 × 5 = 35 cells.
    pub fn around(scenario: &Scenario) -> Self {
        let w = scenario.wind.mean;
        let wind = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
        Self {
            speed_m_s: vec![0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5],
            turn_rate_rad_s: vec![0.0, 0.2, 0.4, 0.6, 0.8],
            wind_m_s2: vec![wind],
        }
    }

    /// Every value finite and ≥ 0, every axis non-empty; the error names the axis.
    pub fn validate(&self) -> anyhow::Result<()> {
        for (name, values) in [
            ("--speeds", &self.speed_m_s),
            ("--turn-rates", &self.turn_rate_rad_s),
            ("--winds", &self.wind_m_s2),
        ] {
            if values.is_empty() {
                bail!("{name}: needs at least one value");
            }
            if let Some(v) = values.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
                bail!("{name}: every value must be finite and >= 0 (got {v})");
            }
        }
        Ok(())
    }

    /// Number of cells.
    pub fn cells(&self) -> usize {
        self.speed_m_s.len() * self.turn_rate_rad_s.len() * self.wind_m_s2.len()
    }
}

/// One cell of the map.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cell {
    pub speed_m_s: f64,
    pub turn_rate_rad_s: f64,
    pub wind_m_s2: f64,
    pub success_rate: f64,
    /// s, median time to land over the runs that reached land mode (None if none did).
    pub ttl_s_median: Option<f64>,
    /// m, p95 of the touchdown offset over the runs that touched the deck (None if none did).
    pub touchdown_p95_m: Option<f64>,
    pub outcome_reasons: BTreeMap<&'static str, usize>,
}

/// The map: `envelope.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Envelope {
    pub scenario: String,
    pub runs: usize,
    pub seed: u64,
    pub axes: Axes,
    pub cells: Vec<Cell>,
}

/// The scenario of one cell (see the module documentation).
pub fn cell_scenario(base: &Scenario, speed_m_s: f64, turn_rate_rad_s: f64, wind: f64) -> Scenario {
    let start = remora_sim::Carrier::new(&base.world_params().carrier)
        .kinematics(0.0)
        .0;
    let mut s = base.clone();
    s.name = format!("{}-v{speed_m_s}-w{turn_rate_rad_s}-a{wind}", base.name);
    let c = &mut s.carrier;
    let p0 = [start.x, start.y, start.z];
    if speed_m_s == 0.0 {
        c.trajectory = TrajectoryKind::Hover;
        c.center = Some(p0);
    } else if turn_rate_rad_s == 0.0 {
        c.trajectory = TrajectoryKind::Line;
        c.start = Some(p0);
        c.velocity = Some([speed_m_s, 0.0, 0.0]);
    } else {
        // Counter-clockwise circle through p0, moving east there: the centre is north of p0,
        // the phase −π/2.
        let r = speed_m_s / turn_rate_rad_s;
        c.trajectory = TrajectoryKind::Circle;
        c.center = Some([p0[0], p0[1] + r, p0[2]]);
        c.radius = Some(r);
        c.omega = Some(turn_rate_rad_s);
        c.phase = -std::f64::consts::FRAC_PI_2;
    }
    let m = base.wind.mean;
    let norm = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
    let dir = if norm > 0.0 {
        m.map(|x| x / norm)
    } else {
        [1.0, 0.0, 0.0]
    };
    s.wind.mean = dir.map(|x| x * wind);
    s
}

/// Flies every cell: `runs` runs each, seeds `seed`, `seed + 1`, ... (the same seeds in every
/// cell).
pub fn sweep(
    base: &Scenario,
    base_config: &Config,
    origin: &str,
    axes: &Axes,
    seed: u64,
    runs: usize,
    threads: usize,
) -> anyhow::Result<Envelope> {
    axes.validate()?;
    let mut cells = Vec::with_capacity(axes.cells());
    for &wind in &axes.wind_m_s2 {
        for &w in &axes.turn_rate_rad_s {
            for &v in &axes.speed_m_s {
                let scenario = cell_scenario(base, v, w, wind);
                scenario
                    .validate()
                    .map_err(|e| anyhow::anyhow!("cell speed {v} turn rate {w}: {e}"))?;
                let config = scenario.config_over(base_config, origin)?;
                let setup = Setup::new(scenario, config);
                let results: Vec<RunMetrics> = lockstep::campaign(&setup, seed, runs, threads)?;
                let report = CampaignReport::new(&setup.scenario.name, seed, &results);
                cells.push(Cell {
                    speed_m_s: v,
                    turn_rate_rad_s: w,
                    wind_m_s2: wind,
                    success_rate: report.success_rate,
                    ttl_s_median: report.ttl_s.map(|s| s.median),
                    touchdown_p95_m: report.touchdown_offset_m.map(|s| s.p95),
                    outcome_reasons: report.outcome_reasons,
                });
            }
        }
    }
    Ok(Envelope {
        scenario: base.name.clone(),
        runs,
        seed,
        axes: axes.clone(),
        cells,
    })
}

/// Writes `dir/envelope.json` and draws `dir/envelope.png` with `python`; returns both paths.
pub fn write(envelope: &Envelope, dir: &Path, python: &Path) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let json = dir.join("envelope.json");
    std::fs::write(&json, serde_json::to_vec_pretty(envelope)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let png = dir.join("envelope.png");
    if !python.exists() {
        bail!(
            "the heat map needs matplotlib in the project's virtual environment, and {} does not \
             exist: run scripts/bootstrap (or set REMORA_PYTHON); the data is in {}",
            python.display(),
            json.display()
        );
    }
    let out = std::process::Command::new(python)
        .arg("-c")
        .arg(PLOT_SCRIPT)
        .arg(&json)
        .arg(&png)
        .output()
        .with_context(|| format!("running {}", python.display()))?;
    if !out.status.success() {
        bail!(
            "the plotting script failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(vec![json, png])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> Scenario {
        Scenario::load(
            &Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../scenarios/envelope/circle-025-vision-defaults.toml"),
        )
        .unwrap()
    }

    #[test]
    fn cells_start_where_the_scenario_starts_and_fly_east_at_their_speed() {
        let b = base();
        let p0 = remora_sim::Carrier::new(&b.world_params().carrier)
            .kinematics(0.0)
            .0;
        for (v, w) in [(0.0, 0.0), (0.8, 0.0), (0.8, 0.4), (1.5, 0.8)] {
            let s = cell_scenario(&b, v, w, 1.0);
            s.validate().unwrap();
            let carrier = remora_sim::Carrier::new(&s.world_params().carrier);
            let (p, vel, acc) = carrier.kinematics(0.0);
            assert!((p - p0).norm() < 1e-9, "{v} {w}: {p:?}");
            assert!(
                (vel - remora_core::Vec3::new(v, 0.0, 0.0)).norm() < 1e-9,
                "{vel:?}"
            );
            // Centripetal acceleration v·ω towards the north (counter-clockwise).
            assert!(
                (acc.y - v * w).abs() < 1e-9 && acc.x.abs() < 1e-9,
                "{acc:?}"
            );
            assert!((s.wind.mean[0] - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_axes_are_refused_by_name() {
        let mut a = Axes::around(&base());
        assert_eq!(a.cells(), 35);
        a.turn_rate_rad_s = vec![0.2, -0.1];
        let e = a.validate().unwrap_err().to_string();
        assert!(e.contains("--turn-rates"), "{e}");
        a.turn_rate_rad_s.clear();
        assert!(a.validate().is_err());
    }

    #[test]
    fn a_small_sweep_lands_the_easy_cells() {
        // GIVEN the defaults, one marker, a slow Carrier and a fast, sharply turning one
        let b = base();
        let axes = Axes {
            speed_m_s: vec![0.25, 1.5],
            turn_rate_rad_s: vec![0.0, 0.8],
            wind_m_s2: vec![0.0],
        };
        let e = sweep(&b, &Config::default(), "test", &axes, 1, 4, 2).unwrap();
        assert_eq!(e.cells.len(), 4);
        // THEN the slow straight cell lands every run, with a touchdown on the deck
        let easy = &e.cells[0];
        assert_eq!((easy.speed_m_s, easy.turn_rate_rad_s), (0.25, 0.0));
        assert_eq!(easy.success_rate, 1.0, "{easy:?}");
        assert!(easy.touchdown_p95_m.unwrap() < 0.25);
        let counted: usize = e
            .cells
            .iter()
            .map(|c| c.outcome_reasons.values().sum::<usize>())
            .sum();
        assert_eq!(counted, 16);
    }
}
