//! Rendezvous from the Carrier's telemetry (issue 13) in the lockstep: the scenarios parse and
//! fly the defaults, a rendezvous lands and never goes low on telemetry alone, its
//! no-telemetry twin ends `not_acquired` without a crash.

mod common;

use common::setup;
use remora::lockstep;
use remora::report::{CampaignReport, Outcome};
use std::path::{Path, PathBuf};

fn folder(sub: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/rendezvous")
        .join(sub)
}

fn tomls(sub: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(folder(sub))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    v.sort();
    v
}

#[test]
fn the_rendezvous_scenarios_fly_the_defaults_with_telemetry_and_have_their_twins() {
    let main = tomls("");
    assert!(main.len() >= 5, "{main:?}");
    for dir in ["", "heldout", "no-telemetry"] {
        for path in tomls(dir) {
            let s = setup(&path);
            // THEN the defaults (no [config]), out of view at the start (≥ 5 m away)
            assert!(s.scenario.config.is_empty(), "{}: [config]", path.display());
            assert_eq!(
                s.scenario.carrier.telemetry.is_some(),
                dir != "no-telemetry",
                "{}",
                path.display()
            );
            let f = s.scenario.follower.position;
            let start = remora_sim::FollowerState::hovering(f.into(), &s.world.follower);
            let c = remora_sim::World::new(&s.world, start, 1)
                .unwrap()
                .truth()
                .carrier_position_m;
            let r = (f[0] - c.x).hypot(f[1] - c.y);
            assert!((5.0..=10.0).contains(&r), "{}: {r} m away", path.display());
        }
    }
    // AND every rendezvous scenario has its no-telemetry twin
    for path in main {
        let twin = folder("no-telemetry").join(path.file_name().unwrap());
        assert!(twin.exists(), "{} has no twin", path.display());
    }
}

#[test]
fn a_rendezvous_lands_and_never_goes_below_the_safe_height_on_telemetry_alone() {
    // GIVEN the Follower 8 m east of a hovering Carrier, 2 m above its deck, telemetry
    // 5 Hz / 0.2 s / 1 m σ / a 1.8 m offset
    let s = setup(&folder("hover-east-8m.toml"));
    let safe = s.config.supervisor.safe_height_m;
    // WHEN 4 runs
    let results = lockstep::campaign(&s, s.scenario.seed, 4, 2).unwrap();
    let r = CampaignReport::new(&s.scenario.name, s.scenario.seed, &results);
    // THEN every run lands on the deck
    assert_eq!(
        r.outcome_reasons.get("landed"),
        Some(&4),
        "{}",
        r.to_table()
    );
    assert!(r.touchdown_offset_m.unwrap().max < 0.2, "{}", r.to_table());
    // AND the trace: telemetry at its rate, the rendezvous flown on telemetry alone above the
    // safe height, then the marker
    let (m, trace) = lockstep::run_traced(&s, s.scenario.seed).unwrap();
    assert_eq!(m.outcome, Outcome::Landed);
    let duration = trace.t.last().copied().unwrap();
    let fixes = trace.telemetry_fixes.len() as f64;
    assert!(
        (fixes - 5.0 * duration).abs() <= 2.0,
        "{fixes} fixes in {duration} s"
    );
    let on_telemetry: Vec<usize> = (0..trace.t.len())
        .filter(|&k| trace.estimate_status[k] == "telemetry")
        .collect();
    assert!(on_telemetry.len() as f64 * lockstep::TRACE_PERIOD_S > 2.0);
    for &k in &on_telemetry {
        let h = trace.follower_m[k][2] - trace.carrier_m[k][2];
        assert!(
            h >= safe,
            "t = {}: {h} m above the deck on telemetry alone",
            trace.t[k]
        );
    }
    let first_marker = trace.marker_fixes[0][0];
    let first_telemetry = trace.t[on_telemetry[0]];
    assert!(first_marker > first_telemetry + 1.0, "marker seen at once?");
    // the phase went acquiring → in control
    let acquiring = trace.phase.iter().position(|p| p == "acquiring").unwrap();
    let in_control = trace.phase.iter().position(|p| p == "in_control").unwrap();
    assert!(acquiring < in_control);
}

#[test]
fn without_telemetry_the_twin_ends_not_acquired_and_never_crashes() {
    let s = setup(&folder("no-telemetry/hover-east-8m.toml"));
    let timeout = s.config.supervisor.acquire_timeout_s;
    let results = lockstep::campaign(&s, s.scenario.seed, 4, 2).unwrap();
    common::assert_not_acquired_without_descent(&results, timeout);
}

fn telemetry_loss(at_s: f64, duration_s: f64) -> remora_config::Fault {
    remora_config::Fault {
        kind: remora_config::FaultKind::TelemetryLoss,
        process: None,
        at_s,
        duration_s: Some(duration_s),
    }
}

#[test]
fn telemetry_lost_before_the_acquisition_holds_then_hands_back() {
    // GIVEN the rendezvous, the telemetry gone for good 0.3 s after the start (8 m away)
    let mut s = setup(&folder("hover-east-8m.toml"));
    s.scenario.faults.push(telemetry_loss(0.3, 1000.0));
    let (m, trace) = lockstep::run_traced(&s, 1).unwrap();
    // THEN handed back for telemetry_lost: after the telemetry track's lost_after_s and the
    // supervisor's telemetry_hold_s, holding position meanwhile, never low
    assert_eq!(m.reason, "telemetry_lost", "{m:?}");
    // the last fix is valid up to one period before the loss
    let rate = s.scenario.carrier.telemetry.unwrap().rate_hz;
    let earliest = 0.3 - 1.0 / rate
        + s.config.estimator.telemetry.lost_after_s
        + s.config.supervisor.telemetry_hold_s;
    assert!(
        m.end_time_s > earliest && m.end_time_s < earliest + 1.0,
        "{m:?}"
    );
    let low = trace
        .follower_m
        .iter()
        .zip(&trace.carrier_m)
        .map(|(f, c)| f[2] - c[2])
        .fold(f64::INFINITY, f64::min);
    assert!(low > 1.9, "{low} m above the deck");
    assert!(trace.marker_fixes.is_empty());
}

#[test]
fn a_short_telemetry_gap_during_the_rendezvous_still_lands() {
    // GIVEN 1 s without telemetry (shorter than the track's lost_after_s) on the way
    let mut s = setup(&folder("hover-east-8m.toml"));
    s.scenario.faults.push(telemetry_loss(1.5, 1.0));
    let (m, c) = lockstep::run_counted(&s, 1).unwrap();
    assert_eq!(m.outcome, Outcome::Landed, "{m:?}");
    assert!(c.carrier_telemetry > 0);
}

#[test]
fn telemetry_that_never_arrives_is_no_telemetry() {
    // GIVEN the rendezvous scenario with every fix lost
    let mut s = setup(&folder("hover-east-8m.toml"));
    s.scenario.carrier.telemetry.as_mut().unwrap().dropout_prob = 1.0;
    // THEN it ends like the twin
    let (m, c) = lockstep::run_counted(&s, 1).unwrap();
    assert_eq!(m.reason, "not_acquired", "{m:?}");
    assert_eq!(c.carrier_telemetry, 0);
}
