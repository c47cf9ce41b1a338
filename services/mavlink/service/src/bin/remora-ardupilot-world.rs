//! remora-ardupilot-world: the world process of an ArduCopter SITL flight (`remora sitl
//! --autopilot ardupilot`, in place of remora-sim). It publishes GroundTruth from ArduPilot's
//! own simulator, so the render camera draws the marker on ArduPilot's moving deck and the
//! landing metrics come from ArduPilot's physics.
//!
//! | reads | writes |
//! |---|---|
//! | ArduPilot link (`--link`, a SITL serial port): HEARTBEAT (armed, mode), SIM_STATE (true Follower state) | `ground_truth` GroundTruth, on every SIM_STATE |
//! | ship link (`--ship-listen`, TCP, where ArduPilot's ship simulator connects): the ship's (system id 17) GLOBAL_POSITION_INT | on the ArduPilot link: SET_MESSAGE_INTERVAL (SIM_STATE), PARAM_SET SIM_SHIP_ENABLE = 1 when remora takes over |
//!
//! ```text
//! remora-ardupilot-world --link udpin:127.0.0.1:PORT --home LAT,LON,ALT[,YAW]
//!     [--ship-listen 127.0.0.1:5762] [--sim-state-hz 100] [--config FILE] [--scenario FILE]
//!     [--namespace NS] [--check-config] [--version] [--help]
//! ```
//!
//! The ship's parameters come from the scenario (`[carrier]`, see `remora sitl --autopilot
//! ardupilot`): speed = |omega|·radius, circle diameter = 2·radius, deck radius. World time
//! (GroundTruth.sim_time_s) is 0 until ArduPilot's heartbeat shows GUIDED and armed (remora took
//! over); then the ship is started (SIM_SHIP_ENABLE = 1, re-sent until ArduPilot echoes it)
//! and time runs on this host's clock (the SITL runs at --speedup 1). Touchdown: see
//! [`remora_mavlink_service::ardupilot_world::TouchdownDetector`].
//!
//! Stderr: `remora-ardupilot-world: ready ...` once both sockets are up, a line when the ship
//! connects, when world time starts and at touchdown. SIGINT/SIGTERM: exit 0.

use anyhow::{Context, Result, anyhow};
use remora_bus::{Bus, now_ns};
use remora_config::service::ExtraOption;
use remora_core::Quat;
use remora_mavlink::{Link, MavHeader, MavMessage, MavlinkParams};
use remora_mavlink_service::ardupilot_world::{
    Origin, ShipParams, ShipTrack, Touchdown, TouchdownDetector,
};
use remora_msgs::{BodyTruth, Contact, GroundTruth, Header};
use std::io::ErrorKind;
use std::net::TcpListener;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::Duration;

const NAME: &str = "remora-ardupilot-world";
use remora_mavlink::encode::ardupilot::GUIDED;
/// The ship simulator's system id (SIM_SHIP_SYSID default).
const SHIP_SYSID: u8 = 17;
const SIM_STATE_ID: u32 = 108;

const OPTIONS: &[ExtraOption] = &[
    ExtraOption {
        key: "link",
        value: "udpin:127.0.0.1:PORT",
        help: "the ArduPilot serial port this process reads (required)",
    },
    ExtraOption {
        key: "home",
        value: "LAT,LON,ALT[,HEADING]",
        help: "the SITL home, as given to arducopter --home: the ENU origin (required)",
    },
    ExtraOption {
        key: "ship-listen",
        value: "IP:PORT",
        help: "where ArduPilot's ship simulator connects (default 127.0.0.1:5762, fixed in ArduPilot)",
    },
    ExtraOption {
        key: "sim-state-hz",
        value: "HZ",
        help: "SIM_STATE rate asked of ArduPilot, [10, 400] (default 100)",
    },
];

fn main() -> ExitCode {
    let Some((args, setup)) = remora_config::service::start(NAME, OPTIONS) else {
        return ExitCode::SUCCESS;
    };
    let run = || -> Result<()> {
        let link = args
            .extra("link")
            .ok_or_else(|| anyhow!("--link udpin:HOST:PORT is required"))?;
        let home = Origin::parse(
            args.extra("home")
                .ok_or_else(|| anyhow!("--home LAT,LON,ALT is required"))?,
        )
        .map_err(|e| anyhow!("--home: {e}"))?;
        let ship_listen = args.extra("ship-listen").unwrap_or("127.0.0.1:5762");
        let sim_state_hz: f64 = args
            .extra("sim-state-hz")
            .unwrap_or("100")
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite() && *v >= 10.0 && *v <= 400.0)
            .ok_or_else(|| anyhow!("--sim-state-hz: must be a number in [10, 400]"))?;
        let scenario = setup
            .scenario
            .as_ref()
            .ok_or_else(|| anyhow!("--scenario FILE is required (the ship's circle)"))?;
        let ship = ShipParams::of_scenario(scenario).map_err(|e| anyhow!(e))?;
        run(
            &setup.config.vehicle.namespace,
            link,
            home,
            ship_listen,
            sim_state_hz,
            ship,
        )
    };
    remora_config::service::finish(NAME, run())
}

fn run(
    namespace: &str,
    link_endpoint: &str,
    home: Origin,
    ship_listen: &str,
    sim_state_hz: f64,
    ship: ShipParams,
) -> Result<()> {
    remora_bus::stop::install_stop_on_signals()
        .context("installing the SIGINT/SIGTERM handlers")?;
    let params = MavlinkParams {
        endpoint: link_endpoint.to_string(),
        system_id: 255,
        component_id: 190,
        ..MavlinkParams::default()
    };
    let link = Link::open(&params).with_context(|| format!("--link {link_endpoint}"))?;
    let listener = TcpListener::bind(ship_listen).with_context(|| {
        format!(
            "--ship-listen {ship_listen}: ArduPilot's ship simulator connects to 127.0.0.1:5762 \
             (one ArduPilot SITL flight at a time on this host)"
        )
    })?;
    listener.set_nonblocking(true)?;
    let track = Arc::new(Mutex::new(ShipTrack::new(ship)));
    let bus = Bus::open(namespace, "ardupilot-world").context("iceoryx2 node")?;
    let mut truth_out = bus
        .publisher::<GroundTruth>()
        .context("GroundTruth publisher")?;
    eprintln!(
        "{NAME}: ready (link {link_endpoint}, ship on tcp {ship_listen}, home {:.7},{:.7},{} m; \
         ship {} m/s on a {} m circle, deck radius {} m)",
        f64::from(home.lat_e7) * 1e-7,
        f64::from(home.lon_e7) * 1e-7,
        home.alt_m,
        ship.speed_m_s,
        ship.path_diameter_m,
        ship.deck_radius_m
    );

    // The ship's reports: a thread accepting ArduPilot's connection and parsing its stream.
    let ship_thread = {
        let track = Arc::clone(&track);
        std::thread::Builder::new()
            .name("ship".into())
            .spawn(move || ship_reader(listener, home, track))
            .context("spawning the ship thread")?
    };

    let mut armed = false;
    let mut clock_start_ns: Option<u64> = None;
    let mut ship_enabled_echo = false;
    let mut next_request_ns = 0u64;
    let mut last_sim_state_ns = 0u64;
    let mut touchdown = TouchdownDetector::default();
    let mut reported = Touchdown::None;
    let mut published = 0u64;
    while !remora_bus::stop::stop_requested() {
        let now = now_ns();
        if now >= next_request_ns {
            next_request_ns = now + 1_000_000_000;
            if now.saturating_sub(last_sim_state_ns) > 1_000_000_000 {
                let _ = link.send(&MavMessage::COMMAND_LONG(
                    remora_mavlink::encode::message_interval(SIM_STATE_ID, sim_state_hz, &params)
                        .map_err(|e| anyhow!("{e}"))?,
                ));
            }
            if clock_start_ns.is_some() && !ship_enabled_echo {
                let _ = link.send(&param_set("SIM_SHIP_ENABLE", 1.0));
            }
        }
        let Some((header, msg)) = link.recv().map_err(|e| anyhow!("{e}"))? else {
            continue;
        };
        let now = now_ns();
        if !from_autopilot(&header) {
            continue;
        }
        match msg {
            MavMessage::HEARTBEAT(h) => {
                armed = h
                    .base_mode
                    .contains(remora_mavlink::mavlink::dialects::common::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                if clock_start_ns.is_none() && armed && h.custom_mode == GUIDED {
                    clock_start_ns = Some(now);
                    let _ = link.send(&param_set("SIM_SHIP_ENABLE", 1.0));
                    eprintln!("{NAME}: GUIDED and armed: world time starts, ship started");
                }
            }
            MavMessage::PARAM_VALUE(p)
                if p.param_id.to_str().is_ok_and(|n| n == "SIM_SHIP_ENABLE")
                    && p.param_value == 1.0 =>
            {
                ship_enabled_echo = true;
            }
            MavMessage::SIM_STATE(s) => {
                last_sim_state_ns = now;
                let (lat, lon) = if s.lat_int != 0 || s.lon_int != 0 {
                    (s.lat_int, s.lon_int)
                } else {
                    (
                        (f64::from(s.lat) * 1e7) as i32,
                        (f64::from(s.lon) * 1e7) as i32,
                    )
                };
                let values = [
                    s.q1, s.q2, s.q3, s.q4, s.alt, s.vn, s.ve, s.vd, s.xgyro, s.ygyro, s.zgyro,
                ];
                if values.iter().any(|v| !v.is_finite()) {
                    continue;
                }
                let q = remora_core::nalgebra::Quaternion::new(
                    f64::from(s.q1),
                    f64::from(s.q2),
                    f64::from(s.q3),
                    f64::from(s.q4),
                );
                if (q.norm() - 1.0).abs() > 1e-2 {
                    continue;
                }
                let attitude =
                    remora_core::frames::attitude_ned_frd_to_enu_flu(&Quat::from_quaternion(q));
                let position = home.enu_unchecked(lat, lon, f64::from(s.alt));
                let velocity = remora_core::frames::ned_to_enu(&remora_core::Vec3::new(
                    f64::from(s.vn),
                    f64::from(s.ve),
                    f64::from(s.vd),
                ));
                let rate = remora_core::frames::frd_to_flu(&remora_core::Vec3::new(
                    f64::from(s.xgyro),
                    f64::from(s.ygyro),
                    f64::from(s.zgyro),
                ));
                let deck = track
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .at(now, remora_core::Vec3::zeros());
                let t = touchdown.step(position, deck.position, ship.deck_radius_m, armed);
                if t != reported {
                    reported = t;
                    let off = (position - deck.position).xy().norm();
                    eprintln!(
                        "{NAME}: touchdown {t:?}: offset {off:.3} m, height {:.3} m, armed {armed}",
                        position.z - deck.position.z
                    );
                }
                let sim_time_s =
                    clock_start_ns.map_or(0.0, |t0| now.saturating_sub(t0) as f64 * 1e-9);
                let truth = GroundTruth::new(
                    Header::stamped(now, 0),
                    sim_time_s,
                    &BodyTruth {
                        position,
                        velocity,
                        attitude,
                        rate_or_acceleration: rate,
                    },
                    &BodyTruth {
                        position: deck.position,
                        velocity: deck.velocity,
                        attitude: deck.attitude,
                        rate_or_acceleration: deck.acceleration,
                    },
                    ship.deck_radius_m,
                    armed,
                    match t {
                        Touchdown::None => Contact::None,
                        Touchdown::Deck => Contact::Deck,
                        Touchdown::Ground => Contact::Ground,
                    },
                );
                truth_out.publish(truth).context("publishing GroundTruth")?;
                published += 1;
            }
            _ => {}
        }
    }
    let reports = track.lock().unwrap_or_else(|p| p.into_inner()).reports();
    eprintln!("{NAME}: {published} ground truth samples, {reports} ship reports");
    drop(ship_thread);
    Ok(())
}

fn from_autopilot(h: &MavHeader) -> bool {
    h.system_id == 1 && h.component_id == 1
}

fn param_set(name: &str, value: f32) -> MavMessage {
    MavMessage::PARAM_SET(remora_mavlink::mavlink::dialects::common::PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
        param_type: remora_mavlink::mavlink::dialects::common::MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// Accepts ArduPilot's ship connection (again after a disconnect) and feeds its
/// GLOBAL_POSITION_INT reports into `track`.
fn ship_reader(listener: TcpListener, home: Origin, track: Arc<Mutex<ShipTrack>>) {
    while !remora_bus::stop::stop_requested() {
        let stream = match listener.accept() {
            Ok((s, from)) => {
                eprintln!("{NAME}: ship connected from {from}");
                s
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(50));
                continue;
            }
            Err(e) => {
                eprintln!("{NAME}: ship accept: {e}");
                std::thread::sleep(Duration::from_millis(200));
                continue;
            }
        };
        let _ = stream.set_nonblocking(false);
        let _ = stream.set_read_timeout(Some(Duration::from_millis(200)));
        let mut reader = remora_mavlink::mavlink::MavlinkReader::new(stream);
        while !remora_bus::stop::stop_requested() {
            match reader.read_any_message::<MavMessage>() {
                Ok((h, MavMessage::GLOBAL_POSITION_INT(g)))
                    if h.system_id == u32::from(SHIP_SYSID) =>
                {
                    let p = home.enu_unchecked(g.lat, g.lon, f64::from(g.alt) * 1e-3);
                    track.lock().unwrap_or_else(|p| p.into_inner()).report(
                        now_ns(),
                        p,
                        g.vx,
                        g.vy,
                        g.hdg,
                    );
                }
                Ok(_) => {}
                Err(remora_mavlink::mavlink::error::MessageReadError::Io(e))
                    if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
                Err(remora_mavlink::mavlink::error::MessageReadError::Io(e)) => {
                    eprintln!("{NAME}: ship link closed: {e}");
                    break;
                }
                Err(_) => {}
            }
        }
    }
}
