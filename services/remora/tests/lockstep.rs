//! Lockstep simulator: the paper's runs land, campaigns are deterministic, and the command line
//! reports bad input with the key.

mod common;

use remora::lockstep::{self, Setup};
use remora::report::{CampaignReport, Outcome};
use remora_config::{Config, Scenario};
use std::path::{Path, PathBuf};
use std::process::Command;

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(format!("{name}.toml"))
}

fn setup(name: &str) -> Setup {
    common::setup(&scenario_path(name))
}

fn campaign(name: &str, runs: usize) -> CampaignReport {
    let s = setup(name);
    let results = lockstep::campaign(&s, s.scenario.seed, runs, 2).unwrap();
    CampaignReport::new(name, s.scenario.seed, &results)
}

#[test]
fn motion_capture_circles_land_in_the_papers_time() {
    // GIVEN the Table II runs (motion capture, adaptive law) WHEN simulated
    // THEN every run lands, with a TTL within 20 % of the paper's 5.82 s / 6.05 s.
    for (name, paper_ttl) in [
        ("paper-circle-025-mocap", 5.82),
        ("paper-circle-040-mocap", 6.05),
    ] {
        let r = campaign(name, 4);
        assert_eq!(r.success_rate, 1.0, "{name}: {r:?}");
        let ttl = r.ttl_s.unwrap().median;
        assert!(
            (ttl - paper_ttl).abs() <= 0.2 * paper_ttl,
            "{name}: TTL {ttl} vs {paper_ttl}"
        );
    }
}

#[test]
fn vision_landings_touch_down_on_the_deck() {
    // GIVEN the vision scenarios (camera model with Table I bias and noise + estimator)
    // WHEN 30 runs each THEN all land, near the deck centre.
    for name in ["paper-circle-025-vision", "paper-line-040-vision"] {
        let r = campaign(name, 30);
        assert!(r.success_rate >= 0.95, "{name}: {}", r.to_table());
        assert!(
            r.touchdown_offset_m.unwrap().p95 <= 0.12,
            "{name}: {}",
            r.to_table()
        );
        let e = r.estimator_error_m.unwrap();
        // The Table I bias shows up in the estimate (a filter that ignored the camera would not).
        assert!(e.mean[2] > 0.02 && e.mean[2] < 0.07, "{e:?}");
    }
}

#[test]
fn the_baseline_pid_lands_too() {
    for name in ["paper-circle-025-mocap-pid", "paper-circle-040-mocap-pid"] {
        let r = campaign(name, 2);
        assert_eq!(r.success_rate, 1.0, "{name}: {}", r.to_table());
    }
}

#[test]
fn a_bad_landing_is_reported_as_one() {
    // GIVEN a deck too small to land on with this camera bias WHEN simulated
    // THEN the runs are not counted as landings.
    let mut s = setup("paper-circle-025-vision");
    s.world.carrier.deck_radius_m = 0.01;
    let results = lockstep::campaign(&s, 1, 5, 2).unwrap();
    assert!(
        results
            .iter()
            .all(|r| r.outcome == Outcome::Crashed && !r.success),
        "{results:?}"
    );
}

#[test]
fn same_seed_same_result_whatever_the_thread_count() {
    let s = setup("paper-circle-025-vision");
    let a = lockstep::campaign(&s, 7, 6, 1).unwrap();
    let b = lockstep::campaign(&s, 7, 6, 2).unwrap();
    assert_eq!(a, b);
    let c = lockstep::campaign(&s, 8, 6, 2).unwrap();
    assert_ne!(a, c, "a different seed must give a different campaign");
}

fn remora(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_remora"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn cli_json_is_byte_identical_for_a_seed_and_has_the_keys() {
    let path = scenario_path("paper-circle-025-vision");
    let path = path.to_str().unwrap();
    let args = [
        "sim",
        "--scenario",
        path,
        "--runs",
        "4",
        "--seed",
        "3",
        "--json",
    ];
    let a = remora(&args);
    let b = remora(&args);
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    assert_eq!(a.stdout, b.stdout);
    let v: serde_json::Value = serde_json::from_slice(&a.stdout).unwrap();
    for key in ["scenario", "runs", "success_rate"] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    for key in [
        "ttl_s",
        "final_inplane_error_m",
        "inplane_error_mean_m",
        "inplane_error_std_m",
        "mode_switches",
        "touchdown_offset_m",
    ] {
        for q in ["median", "p95", "max"] {
            assert!(v[key][q].is_number(), "missing {key}.{q} in {v}");
        }
    }
    assert_eq!(v["estimator_error_m"]["mean"].as_array().unwrap().len(), 3);
    assert_eq!(v["estimator_error_m"]["std"].as_array().unwrap().len(), 3);
    assert_eq!(v["runs"], 4);
}

#[test]
fn cli_names_the_bad_key_and_exits_non_zero() {
    let dir = std::env::temp_dir().join(format!("remora-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = std::fs::read_to_string(scenario_path("paper-circle-025-vision")).unwrap();
    let cases = [
        (
            good.replace("radius = 1.0", "radius = 1.0\nradios = 1.0"),
            "radios",
        ),
        (good.replace("r_m = 0.05", "r_m = 0.5"), "guidance.r_m"),
        (
            good.replace("dropout_prob = 0.0", "dropout_prob = 2.0"),
            "camera.dropout_prob",
        ),
        (
            good.replace("omega = 0.25", "omega = \"fast\""),
            "carrier.omega",
        ),
    ];
    for (i, (text, key)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = remora(&["sim", "--scenario", path.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "case {i} accepted");
        assert!(stderr.contains(key), "case {i}: {stderr}");
        assert!(out.stdout.is_empty(), "case {i} printed a report");
    }
    let config = dir.join("bad.toml");
    std::fs::write(&config, "[control]\nk_v = [3.0, -1.0, 3.0]\n").unwrap();
    let out = remora(&["check-config", config.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("control.k_v"));
}

#[test]
fn envelope_and_held_out_scenarios_parse_and_fly_the_defaults() {
    // GIVEN every file of scenarios/envelope and scenarios/heldout
    let mut seen = 0;
    for dir in ["envelope", "heldout"] {
        let folder = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../scenarios")
            .join(dir);
        for entry in std::fs::read_dir(&folder).unwrap() {
            let path = entry.unwrap().path();
            // THEN each parses, flies the defaults (no [config] table) and one 15 cm marker
            let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(s.config.is_empty(), "{}: has [config]", path.display());
            let camera = s.camera_params(&Config::default().estimator);
            assert_eq!(camera.marker_size_m, 0.15, "{}", path.display());
            assert_eq!(camera.inner_marker_size_m, 0.0, "{}", path.display());
            seen += 1;
        }
    }
    assert!(seen >= 20, "{seen} scenario files");
}

#[test]
fn an_envelope_class_lands_at_the_defaults_with_one_marker() {
    // GIVEN the defaults and one 15 cm marker, the ω = 0.4 rad/s circle from phase π/2
    // WHEN 12 runs with the scenario's seeds
    let r = campaign("envelope/circle-040-phase-pi2", 12);
    // THEN at least 11 land (the 100-run campaign: README "Landing envelope"), none crashes,
    // and every touchdown is well inside the 0.25 m deck
    assert!(r.success_rate >= 11.0 / 12.0, "{r:?}");
    assert_eq!(r.outcomes.crashed, 0, "{r:?}");
    assert!(r.touchdown_offset_m.unwrap().max < 0.15, "{r:?}");
    assert_eq!(r.outcome_reasons.values().sum::<usize>(), 12);
}

#[test]
fn the_lockstep_runs_the_graphs_glue() {
    // GIVEN the paper's vision circle (camera 30 Hz, guidance 50 Hz, states 250 Hz)
    let s = setup("paper-circle-025-vision");
    let (m, c) = lockstep::run_counted(&s, 1).unwrap();
    assert_eq!(m.outcome, Outcome::Landed, "{m:?}");
    // the graph runs until land mode (the autopilot lands from there)
    let t = m.ttl_s.unwrap();
    // THEN every camera frame that was fused made guidance step at once, between its ticks:
    // more references than 50 Hz ticks alone give, and every new capture stepped once
    let fused_frames = c.guidance_new_capture_steps;
    assert!(
        fused_frames as f64 > 0.8 * 30.0 * t && fused_frames <= c.marker,
        "{c:?}"
    );
    assert!(
        c.velocity_reference as f64 > 50.0 * t + 0.8 * fused_frames as f64 - 60.0,
        "{c:?} over {t} s"
    );
    // AND control answered each state and re-answered new captures between states at once
    assert!(c.control_reanswers > 0, "{c:?}");
    assert!(
        c.rate_thrust >= c.control_reanswers + c.follower_state - 60,
        "{c:?}"
    );
    // AND the supervisor's ticks reached guidance at its rate
    assert!(
        (c.supervisor_command as f64 - 20.0 * t).abs() <= 2.0,
        "{c:?}"
    );
    // AND it took control once the graph was ready (first estimate, reference and command)
    // and the autopilot engaged: a few supervisor periods after the start
    let engaged = c.in_control_s.expect("in control");
    println!("in control at {engaged} s, TTL {t} s, {c:?}");
    assert!(engaged > 0.0 && engaged < 0.5, "{c:?}");
}

#[test]
fn a_marker_loss_in_the_lockstep_holds_then_aborts_through_the_supervisor() {
    // GIVEN the marker hidden from 1 s to the end (a marker_loss fault)
    let mut s = setup("paper-circle-025-vision");
    s.scenario.faults = vec![remora_config::Fault {
        kind: remora_config::FaultKind::MarkerLoss,
        process: None,
        at_s: 1.0,
        duration_s: Some(100.0),
    }];
    let (m, _) = lockstep::run_counted(&s, 1).unwrap();
    // THEN no landing: the supervisor aborts once the estimate is lost or the marker is unseen
    // longer than marker_abort_s, not before marker_hold_s
    assert_eq!(m.outcome, Outcome::Aborted, "{m:?}");
    let abort_s = s.config.supervisor.marker_abort_s;
    assert!(
        m.end_time_s > 1.0 + s.config.supervisor.marker_hold_s
            && m.end_time_s <= 1.0 + abort_s + 0.2,
        "{m:?}"
    );
}

#[test]
fn a_carrier_arriving_into_view_is_waited_for_then_landed_on() {
    // GIVEN the Carrier 2.5 m away at the start, arriving under the Follower at 0.4 m/s
    let s = setup("acquire-carrier-arriving");
    let r = campaign("acquire-carrier-arriving", 10);
    // THEN every run lands, after the wait (the marker enters the image after a few seconds)
    assert_eq!(r.success_rate, 1.0, "{}", r.to_table());
    assert_eq!(r.outcome_reasons.get("landed"), Some(&10));
    let (_, c) = lockstep::run_counted(&s, 1).unwrap();
    let acquired = c.in_control_s.expect("acquired");
    assert!(
        acquired > 3.0,
        "in control at {acquired} s: the marker was in view at once?"
    );
    assert!(r.ttl_s.unwrap().median > acquired, "{}", r.to_table());
}

#[test]
fn a_carrier_never_in_view_ends_not_acquired_without_descent() {
    // GIVEN a Carrier flying away out of view, acquire_timeout_s = 5 s
    let s = setup("acquire-carrier-never-seen");
    let timeout = s.config.supervisor.acquire_timeout_s;
    let results = lockstep::campaign(&s, 1, 4, 2).unwrap();
    // THEN handed back for not acquiring the marker, after the timeout, having held position:
    // no descent
    common::assert_not_acquired_without_descent(&results, timeout);
    for m in &results {
        assert!(m.touchdown_offset_m.is_none() && m.ttl_s.is_none());
    }
    let r = CampaignReport::new(&s.scenario.name, 1, &results);
    assert_eq!(r.outcome_reasons.get("not_acquired"), Some(&4), "{r:?}");
}

#[test]
fn a_marker_lost_low_is_a_counted_go_around_that_lands() {
    // GIVEN a hovering Carrier in 1.8 m/s² of wind, the defaults, one 15 cm marker: the wind's
    // tilt loses the marker low over the deck in some runs
    let name = "envelope/hover-wind-18";
    let r = campaign(name, 20);
    // THEN ≥ 95 % land (the bar), some after a go-around, and the go-arounds are
    // counted
    assert!(r.success_rate >= 0.95, "{}", r.to_table());
    assert!(r.go_arounds > 0, "{}", r.to_table());
    assert!(r.landed_after_go_around > 0, "{}", r.to_table());
    // AND without go-arounds (max_go_arounds = 0) exactly the runs that landed after one abort
    // for the lost marker (the same seeds: a run is the same until its first go-around)
    let mut s = setup(name);
    s.config.supervisor.max_go_arounds = 0;
    let results = lockstep::campaign(&s, s.scenario.seed, 20, 2).unwrap();
    let without = CampaignReport::new(name, s.scenario.seed, &results);
    assert_eq!(without.go_arounds, 0);
    assert_eq!(
        without.outcomes.landed + r.landed_after_go_around,
        r.outcomes.landed,
        "{}",
        without.to_table()
    );
    assert!(
        without
            .outcome_reasons
            .get("marker_lost")
            .is_some_and(|&n| n > 0)
    );
}

#[test]
fn the_paper_vision_scenarios_pin_the_table_one_camera_and_the_defaults_do_not() {
    let table_one = remora_sim::CameraModelParams::table_one();
    for name in [
        "paper-circle-025-vision",
        "paper-circle-040-vision",
        "paper-line-040-vision",
        "envelope/robustness-hover-wind-18-table-one-camera",
    ] {
        let c = setup(name).camera;
        assert_eq!(c.bias_enu_m, table_one.bias_enu_m, "{name}");
        assert_eq!(c.noise_std_enu_m, table_one.noise_std_enu_m, "{name}");
    }
    let c = setup("envelope/hover-wind-18").camera;
    let d = remora_sim::CameraModelParams::default();
    assert_eq!(
        (c.bias_enu_m, c.noise_std_enu_m),
        (d.bias_enu_m, d.noise_std_enu_m)
    );
    assert_ne!(d.bias_enu_m, table_one.bias_enu_m);
}

#[test]
fn sharp_corners_land_at_the_defaults() {
    // GIVEN 135° waypoint corners at 0.4 m/s, the defaults, one 15 cm marker
    let r = campaign("envelope/waypoints-corners-040", 6);
    // THEN every run lands on the deck (the estimator follows the corner; nothing crashes)
    assert_eq!(r.success_rate, 1.0, "{}", r.to_table());
    assert_eq!(r.outcomes.crashed, 0);
    assert!(r.touchdown_offset_m.unwrap().max < 0.1, "{}", r.to_table());
}

#[test]
fn climbing_corners_land_on_the_manoeuvre_pause_and_not_without_it() {
    // GIVEN 135° corners every 3.1 s with ±0.6 m climbs, the defaults, one 15 cm marker
    // WHEN 12 runs THEN at least 11 land (100 runs: README "Landing envelope"), none crashes
    let r = campaign("envelope/waypoints-corners-climb", 12);
    assert!(r.success_rate >= 11.0 / 12.0, "{}", r.to_table());
    assert_eq!(r.outcomes.crashed, 0, "{}", r.to_table());
    assert!(r.touchdown_offset_m.unwrap().p95 <= 0.1, "{}", r.to_table());
    // AND with the pause off (guidance.manoeuvre_pause_height_m = 0) the marker is lost at a
    // corner low over the deck: most runs end marker_lost
    let mut s = setup("envelope/waypoints-corners-climb");
    s.config.guidance.manoeuvre_pause_height_m = 0.0;
    let results = lockstep::campaign(&s, s.scenario.seed, 12, 2).unwrap();
    let off = CampaignReport::new("corners-climb without the pause", s.scenario.seed, &results);
    assert!(off.success_rate <= 0.25, "{}", off.to_table());
    assert!(off.outcome_reasons.get("marker_lost").copied().unwrap_or(0) >= 9);
}
