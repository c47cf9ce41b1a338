//! The `remora-sim` process against a peer written with the raw `mavlink` crate (not remora's
//! bridge): streams, offboard rules, setpoint-loss failsafe, GroundTruth over iceoryx2, the
//! Carrier's telemetry (GPS_GLOBAL_ORIGIN, GLOBAL_POSITION_INT from system 2), SIGTERM.
//! A unique UDP port and iceoryx2 namespace per test; a watchdog per test, no wall-clock bound
//! asserted.

use mavlink::dialects::common::{
    AttitudeTargetTypemask, COMMAND_LONG_DATA, MavCmd, MavMessage, MavModeFlag, MavResult,
    SET_ATTITUDE_TARGET_DATA,
};
use mavlink::{MavConnection, MavHeader};
use remora_bus::{Bus, SubscriberOptions};
use remora_msgs::GroundTruth;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const WATCHDOG: Duration = Duration::from_secs(120);
const ME: MavHeader = MavHeader {
    system_id: 1,
    component_id: 191,
    sequence: 0,
};

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../..")
}

/// Kills the child (by its id) and fails the test if it is still running after `WATCHDOG`.
fn watchdog(pid: u32, name: &'static str) {
    std::thread::spawn(move || {
        std::thread::sleep(WATCHDOG);
        eprintln!("watchdog: {name} still running after {WATCHDOG:?}: killing remora-sim {pid}");
        let _ = Command::new("kill").arg("-9").arg(pid.to_string()).status();
        std::process::exit(101);
    });
}

struct Sim {
    child: Child,
    namespace: String,
}

fn start_sim(test: &'static str, port: u16) -> Sim {
    start_sim_with(test, port, "")
}

fn start_sim_with(test: &'static str, port: u16, extra_config: &str) -> Sim {
    start_sim_on(
        test,
        port,
        extra_config,
        "scenarios/paper-circle-025-vision.toml",
    )
}

fn start_sim_on(test: &'static str, port: u16, extra_config: &str, scenario: &str) -> Sim {
    let dir = std::env::temp_dir().join(format!("remora-sim-test-{}-{test}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("config.toml");
    std::fs::write(
        &config,
        format!(
            "[sitl]\nendpoint = \"udpout:127.0.0.1:{port}\"\nheartbeat_hz = 5.0\n{extra_config}"
        ),
    )
    .unwrap();
    let namespace = format!("simtest{}{test}", std::process::id());
    let child = Command::new(env!("CARGO_BIN_EXE_remora-sim"))
        .arg("--config")
        .arg(&config)
        .arg("--scenario")
        .arg(workspace().join(scenario))
        .arg("--namespace")
        .arg(&namespace)
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start remora-sim");
    watchdog(child.id(), test);
    Sim { child, namespace }
}

impl Sim {
    /// SIGTERM, then the exit status must be 0.
    fn stop(mut self) {
        let pid = self.child.id().to_string();
        assert!(
            Command::new("kill")
                .arg("-TERM")
                .arg(&pid)
                .status()
                .unwrap()
                .success()
        );
        let status = self.child.wait().unwrap();
        assert!(status.success(), "remora-sim exited with {status}");
    }
}

/// The peer: a udpin connection, a receive thread feeding a channel.
struct Peer {
    conn: std::sync::Arc<mavlink::Connection<MavMessage>>,
    rx: mpsc::Receiver<(Instant, MavHeader, MavMessage)>,
}

impl Peer {
    fn listen(port: u16) -> Self {
        Self::listen_signed(port, None)
    }

    /// With a key: signs what it sends, accepts only frames signed with the key.
    fn listen_signed(port: u16, key: Option<[u8; 32]>) -> Self {
        let mut conn = mavlink::connect::<MavMessage>(&format!("udpin:127.0.0.1:{port}")).unwrap();
        conn.set_protocol_version(mavlink::MavlinkVersion::V2);
        if let Some(key) = key {
            conn.setup_signing(Some(mavlink::SigningConfig::new(key, 0, true, false)));
        }
        let conn = std::sync::Arc::new(conn);
        let (tx, rx) = mpsc::channel();
        let c = std::sync::Arc::clone(&conn);
        std::thread::spawn(move || {
            while let Ok((h, m)) = c.recv() {
                if tx.send((Instant::now(), h, m)).is_err() {
                    break;
                }
            }
        });
        Self { conn, rx }
    }

    fn send(&self, msg: &MavMessage) {
        self.conn.send(&ME, msg).unwrap();
    }

    /// Next message matching `f` (others are discarded).
    fn wait_for<T>(&self, mut f: impl FnMut(&MavHeader, &MavMessage) -> Option<T>) -> T {
        loop {
            let (_, h, m) = self.rx.recv().expect("receive thread ended");
            if let Some(t) = f(&h, &m) {
                return t;
            }
        }
    }

    /// Everything received until now.
    fn drain(&self) -> Vec<(Instant, MavHeader, MavMessage)> {
        self.rx.try_iter().collect()
    }
}

fn set_mode(main: u8, sub: u8) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 1.0,
        param2: f32::from(main),
        param3: f32::from(sub),
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

fn hover_setpoint() -> MavMessage {
    MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        q: [1.0, 0.0, 0.0, 0.0],
        thrust: 0.5,
        target_system: 1,
        target_component: 1,
        type_mask: AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE,
        ..Default::default()
    })
}

fn ack_of(command: MavCmd) -> impl FnMut(&MavHeader, &MavMessage) -> Option<MavResult> {
    move |_, m| match m {
        MavMessage::COMMAND_ACK(a) if a.command == command => Some(a.result),
        _ => None,
    }
}

/// (main mode, armed) of the next heartbeat.
fn heartbeat(_: &MavHeader, m: &MavMessage) -> Option<(u32, bool)> {
    match m {
        MavMessage::HEARTBEAT(h) => Some((
            h.custom_mode,
            h.base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
        )),
        _ => None,
    }
}

/// Streams hover setpoints at 50 Hz for `duration`, discarding nothing.
fn stream(peer: &Peer, duration: Duration) {
    let start = Instant::now();
    while start.elapsed() < duration {
        peer.send(&hover_setpoint());
        std::thread::sleep(Duration::from_millis(20));
    }
}

const OFFBOARD: u32 = 6 << 16;
const HOLD: u32 = (4 << 16) | (3 << 24);

#[test]
fn streams_offboard_rules_failsafe_and_ground_truth() {
    let port = remora_testkit::free_udp_port();
    let peer = Peer::listen(port);
    let sim = start_sim("main", port);

    // GIVEN the sim running: heartbeats (armed, in hold, from system 1 component 1) and states
    let (mode, armed) = peer.wait_for(|h, m| {
        assert_eq!((h.system_id, h.component_id), (1, 1));
        heartbeat(h, m)
    });
    assert_eq!(mode, HOLD);
    assert!(armed);
    let _ = peer.drain();
    std::thread::sleep(Duration::from_secs(2));
    let window = peer.drain();
    let span = window.last().unwrap().0 - window.first().unwrap().0;
    let count = |name: &str| {
        window
            .iter()
            .filter(|(_, _, m)| mavlink::Message::message_name(m) == name)
            .count()
    };
    let rate = |name: &str| count(name) as f64 / span.as_secs_f64();
    eprintln!(
        "measured over {span:?}: ATTITUDE_QUATERNION {:.1} Hz, LOCAL_POSITION_NED {:.1} Hz, ODOMETRY {:.1} Hz (configured 200), HEARTBEAT {:.1} Hz (configured 5), EXTENDED_SYS_STATE {:.1} Hz, SYS_STATUS {:.1} Hz",
        rate("ATTITUDE_QUATERNION"),
        rate("LOCAL_POSITION_NED"),
        rate("ODOMETRY"),
        rate("HEARTBEAT"),
        rate("EXTENDED_SYS_STATE"),
        rate("SYS_STATUS"),
    );
    for name in [
        "ATTITUDE_QUATERNION",
        "LOCAL_POSITION_NED",
        "ODOMETRY",
        "HEARTBEAT",
        "EXTENDED_SYS_STATE",
        "SYS_STATUS",
    ] {
        assert!(count(name) > 0, "no {name}");
    }
    let mut frozen_z = None;
    for (_, _, m) in &window {
        match m {
            MavMessage::LOCAL_POSITION_NED(p) => {
                assert!(
                    [p.x, p.y, p.z, p.vx, p.vy, p.vz]
                        .iter()
                        .all(|v| v.is_finite())
                );
                // frozen world: exactly the scenario's start [0, 0.75, 2.5] ENU = NED (0.75, 0, −2.5)
                assert_eq!((p.x, p.y, p.z), (0.75, 0.0, -2.5));
                frozen_z = Some(p.z);
            }
            MavMessage::ATTITUDE_QUATERNION(a) => {
                let q = [a.q1, a.q2, a.q3, a.q4];
                assert!(q.iter().all(|v| v.is_finite()));
                let n: f32 = q.iter().map(|v| v * v).sum();
                assert!((n - 1.0).abs() < 1e-5);
            }
            MavMessage::ODOMETRY(o) => {
                assert!(
                    [o.x, o.y, o.z, o.vx, o.vy, o.vz]
                        .iter()
                        .all(|v| v.is_finite())
                );
            }
            _ => {}
        }
    }
    assert!(frozen_z.is_some());

    // AND GroundTruth on iceoryx2, world frozen at t = 0
    let bus = Bus::open(&sim.namespace, "simtest").unwrap();
    let truth = bus
        .subscriber::<GroundTruth>(SubscriberOptions::latest())
        .unwrap();
    let first = loop {
        if let Some(rx) = truth.receive().unwrap() {
            break rx.sample;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    assert_eq!(first.sim_time_s, 0.0);
    assert_eq!(first.follower_position_enu_m, [0.0, 0.75, 2.5]);
    assert_eq!(first.armed, 1);
    assert!(first.header.stamp_ns > 0 && first.header.seq > 0);

    // WHEN offboard is asked for without a setpoint stream: THEN rejected, still in hold
    peer.send(&set_mode(6, 0));
    let result = peer.wait_for(ack_of(MavCmd::MAV_CMD_DO_SET_MODE));
    assert_eq!(result, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);

    // WHEN hover setpoints stream at 50 Hz for 1.2 s, then offboard is asked for (streaming on)
    stream(&peer, Duration::from_millis(1200));
    peer.send(&set_mode(6, 0));
    peer.send(&hover_setpoint());
    let result = peer.wait_for(ack_of(MavCmd::MAV_CMD_DO_SET_MODE));
    // THEN accepted, and the heartbeat shows OFFBOARD
    assert_eq!(result, MavResult::MAV_RESULT_ACCEPTED);
    let started = Instant::now();
    loop {
        peer.send(&hover_setpoint());
        std::thread::sleep(Duration::from_millis(20));
        if peer
            .drain()
            .iter()
            .any(|(_, h, m)| heartbeat(h, m) == Some((OFFBOARD, true)))
        {
            break;
        }
    }
    eprintln!(
        "OFFBOARD shown by a heartbeat {:?} after the ACK",
        started.elapsed()
    );
    // AND the world clock runs: GroundTruth's sim_time_s advances, the Carrier moves
    stream(&peer, Duration::from_millis(500));
    let mut latest = first;
    while let Some(rx) = truth.receive().unwrap() {
        latest = rx.sample;
    }
    assert!(latest.sim_time_s > 0.0, "{latest:?}");
    assert_ne!(latest.carrier_position_enu_m, first.carrier_position_enu_m);
    assert!(latest.follower_position_enu_m.iter().all(|v| v.is_finite()));

    // WHEN the stream stops: THEN the autopilot fails safe to hold (still armed)
    let stopped = Instant::now();
    peer.wait_for(|h, m| (heartbeat(h, m) == Some((HOLD, true))).then_some(()));
    eprintln!(
        "failsafe to hold shown by a heartbeat {:?} after the last setpoint (timeout 1 s)",
        stopped.elapsed()
    );
    drop(truth);
    drop(bus);
    sim.stop();
}

#[test]
fn version_and_check_config_exit_zero_and_a_missing_scenario_is_refused() {
    let bin = env!("CARGO_BIN_EXE_remora-sim");
    let out = Command::new(bin).arg("--version").output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("remora-sim"));
    let out = Command::new(bin).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--scenario"));
    let out = Command::new(bin)
        .args(["--state-messages", "bogus", "--scenario"])
        .arg(workspace().join("scenarios/paper-circle-025-vision.toml"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn a_required_signing_key_signs_what_goes_out_and_accepts_signed_commands() {
    use std::os::unix::fs::PermissionsExt;
    let key = [42u8; 32];
    let dir = std::env::temp_dir().join(format!("remora-sim-test-{}-signed", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key_file = dir.join("link.key");
    std::fs::write(&key_file, key).unwrap();
    std::fs::set_permissions(&key_file, std::fs::Permissions::from_mode(0o600)).unwrap();
    let port = remora_testkit::free_udp_port();
    // GIVEN a peer that accepts only frames signed with the key
    let peer = Peer::listen_signed(port, Some(key));
    let sim = start_sim_with(
        "signed",
        port,
        &format!(
            "[mavlink.signing]\nkey_file = {:?}\nrequire = true\n",
            key_file.display().to_string()
        ),
    );
    // THEN it hears the sim's (signed) heartbeats
    let (mode, armed) = peer.wait_for(heartbeat);
    assert_eq!((mode, armed), (HOLD, true));
    // AND a signed command is answered
    peer.send(&set_mode(6, 0));
    let result = peer.wait_for(ack_of(MavCmd::MAV_CMD_DO_SET_MODE));
    assert_eq!(result, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    sim.stop();
}

#[test]
fn the_carriers_telemetry_starts_with_the_world_clock_from_its_own_system_id() {
    use remora_sim::autopilot_wire::{CARRIER_SYSTEM_ID, geo_origin};
    // GIVEN a scenario with [carrier.telemetry]: 5 Hz, 0.2 s late, 1 m σ, bias [0.8, 1.0, 0.2],
    // velocity σ 0.1 m/s; the Carrier on a line at 0.4 m/s east from (0, 0, 1)
    let port = remora_testkit::free_udp_port();
    let peer = Peer::listen(port);
    let sim = start_sim_on(
        "telemetry",
        port,
        "",
        "scenarios/rendezvous/line-south-6m.toml",
    );
    peer.wait_for(heartbeat);
    // THEN before offboard: the Follower's GPS_GLOBAL_ORIGIN, and no Carrier fix
    std::thread::sleep(Duration::from_millis(1500));
    let frozen = peer.drain();
    let origin = geo_origin();
    let origins: Vec<_> = frozen
        .iter()
        .filter_map(|(_, h, m)| match m {
            MavMessage::GPS_GLOBAL_ORIGIN(o) => Some((h.system_id, o.clone())),
            _ => None,
        })
        .collect();
    assert!(!origins.is_empty(), "no GPS_GLOBAL_ORIGIN before offboard");
    for (sys, o) in &origins {
        assert_eq!(*sys, 1);
        assert_eq!((o.latitude, o.longitude), (origin.lat_e7, origin.lon_e7));
        assert_eq!(f64::from(o.altitude), origin.alt_m * 1e3);
    }
    assert!(
        !frozen
            .iter()
            .any(|(_, h, _)| h.system_id == u32::from(CARRIER_SYSTEM_ID)),
        "the Carrier spoke before the world clock started"
    );

    // WHEN offboard engages and the world runs for 3 s
    stream(&peer, Duration::from_millis(1200));
    peer.send(&set_mode(6, 0));
    peer.send(&hover_setpoint());
    assert_eq!(
        peer.wait_for(ack_of(MavCmd::MAV_CMD_DO_SET_MODE)),
        MavResult::MAV_RESULT_ACCEPTED
    );
    let _ = peer.drain();
    stream(&peer, Duration::from_secs(3));
    let fixes: Vec<_> = peer
        .drain()
        .into_iter()
        .filter_map(|(_, h, m)| match m {
            MavMessage::GLOBAL_POSITION_INT(g) => Some((h, g)),
            _ => None,
        })
        .collect();
    // THEN GLOBAL_POSITION_INT from the Carrier's system id at ≈ 5 Hz, in order
    assert!(
        (8..=18).contains(&fixes.len()),
        "{} fixes in 3 s",
        fixes.len()
    );
    for (h, _) in &fixes {
        assert_eq!(
            (h.system_id, h.component_id),
            (u32::from(CARRIER_SYSTEM_ID), 1)
        );
    }
    for w in fixes.windows(2) {
        assert!(w[1].1.time_boot_ms > w[0].1.time_boot_ms);
    }
    // AND about the origin: the mean fix is the Carrier's line plus the bias (within 4σ of the
    // mean of the 1 m noise), its mean velocity NED (0, 0.4, 0) m/s (σ 0.1 m/s)
    let n = fixes.len() as f64;
    let t0 = fixes[0].1.time_boot_ms;
    let mut mean = remora_core::Vec3::zeros();
    let mut line = remora_core::Vec3::zeros();
    let mut v_ned = [0.0; 3];
    for (_, g) in &fixes {
        mean += origin.enu(g.lat, g.lon, f64::from(g.alt) * 1e-3).unwrap() / n;
        // world time of the fix ≈ its delay after the first (which is valid at ≈ 0.0–0.2 s)
        let t = f64::from(g.time_boot_ms - t0) * 1e-3 + 0.1;
        line += remora_core::Vec3::new(0.4 * t, 0.0, 1.0) / n;
        for (k, v) in [g.vx, g.vy, g.vz].iter().enumerate() {
            v_ned[k] += f64::from(*v) * 0.01 / n;
        }
    }
    let expected = line + remora_core::Vec3::new(0.8, 1.0, 0.2);
    assert!(
        (mean - expected).norm() < 4.0 / n.sqrt() + 0.1,
        "mean fix {mean} vs {expected}"
    );
    assert!(
        (v_ned[0]).abs() < 0.15 && (v_ned[1] - 0.4).abs() < 0.15 && v_ned[2].abs() < 0.15,
        "{v_ned:?}"
    );
    sim.stop();
}
