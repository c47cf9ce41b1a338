//! remora-mavlink: the MAVLink bridge process between remora's graph (iceoryx2) and the
//! autopilot (PX4 / ArduPilot over UDP or serial, MAVLink 2, optionally signed).
//!
//! Ports: `graph::MAVLINK`, opened from it (buffering and age limits are there).
//!
//! | reads | writes |
//! |---|---|
//! | `rate_thrust` RateThrustCommand (every one; gate max age = `mavlink.setpoint_timeout_s`) | SET_ATTITUDE_TARGET on the link, sent the moment a fresh valid command arrives (the "bytes on the socket" point of latency profiling) |
//! | | `setpoint_sent` RateThrustCommand: after each SET_ATTITUDE_TARGET the send of which succeeded, the command as sent (stamp and origin copied) with `publish_ns` = when the bytes were handed to the socket: the end point of latency profiling, published after the send |
//! | `supervisor_command` SupervisorCommand (the newest) | COMMAND_LONG DO_SET_MODE (offboard / hold; ArduPilot: LAND on land), COMPONENT_ARM_DISARM (PX4: disarm on land); ArduPilot: SET_MESSAGE_INTERVAL for the state streams |
//! | `carrier_estimate` CarrierEstimate (the newest, polled on every wake-up) | LANDING_TARGET (only if `mavlink.landing_target_hz` > 0) |
//! | the link: GPS_GLOBAL_ORIGIN (the Follower autopilot's EKF origin), GLOBAL_POSITION_INT from `mavlink.carrier_system_id` | `carrier_telemetry` CarrierTelemetry: each Carrier fix in the Follower's ENU frame about that origin, stamp = arrival (why: `remora_mavlink::decode`); none before the origin has arrived (counted `carrier_no_origin`, logged once) |
//! | the link: HEARTBEAT, ODOMETRY or LOCAL_POSITION_NED + ATTITUDE_QUATERNION, EXTENDED_SYS_STATE, SYS_STATUS, COMMAND_ACK | `follower_state` FollowerState (every decoded state, stamp = receipt time, origin 0); `autopilot_status` AutopilotStatus (on change and ≥ 10 Hz; a mode change the autopilot acknowledged, COMMAND_ACK accepted, at once); HEARTBEAT (1 Hz) on the link |
//!
//! ```text
//! remora-mavlink [--config FILE] [--scenario FILE] [--namespace NS] [--check-config] [--version]
//! ```
//!
//! Threads: the main thread waits on a WaitSet (the three subscribers + a 50 Hz tick for
//! [`Bridge::tick`], status publishing and the hand-over of decoded status); the receive thread
//! blocks in [`Link::recv`] (UDP: returns every 200 ms to check shutdown), decodes, publishes
//! FollowerState from its own iceoryx2 node at once, and passes status and acks to the main
//! thread over a channel (picked up within one tick). Nothing sleeps in a loop (the receive
//! thread backs off 10 ms after a transport error only, so a dead serial port cannot spin).
//!
//! Safety rules (the pure parts are in [`remora_mavlink::Bridge`] and
//! [`remora_mavlink_service::SupervisorTracker`]): a rejected or stale command is never sent and
//! no setpoint is ever invented; a stale supervisor hands back to the autopilot's hold mode
//! while it shows OFFBOARD and asks nothing otherwise; garbage and unsigned/wrongly signed
//! frames on the link are dropped and counted.
//!
//! Stderr: one line `remora-mavlink: ready ...` once the link is open and every port is up;
//! a `remora-mavlink: counters {json}` line at most every 5 s (only when something changed) and
//! at exit. SIGINT/SIGTERM: leave the loop, stop the receive thread, drop every port, exit 0.
//! Nothing is sent to the autopilot on the way out: handing control back is the supervisor's
//! job (it commands HandBack before it stops the graph); if the bridge dies while in control,
//! the setpoint stream stops and the autopilot's own failsafe (PX4 COM_OF_LOSS_T) takes over.

use anyhow::{Context, Result, anyhow};
use remora_bus::{Bus, InputGate, WaitSet, now_ns};
use remora_config::ports::{PortError, Ports};
use remora_config::{Config, graph, service};
use remora_core::Vec3;
use remora_mavlink::{
    AutopilotStatusIn, Bridge, DecodeCounters, Decoded, Decoder, Link, MavMessage,
};
use remora_mavlink_service::{
    StatusSchedule, SupervisorTracker, autopilot_status, carrier_in, follower_state, rate_thrust_in,
};
use remora_msgs::topic;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::Duration;

const NAME: &str = "remora-mavlink";
/// Period of the main loop's tick: Bridge::tick (≥ 50 Hz required), status hand-over. While
/// commands stream (≈ 200 Hz) they wake the loop far more often; each tick is a wake-up.
const TICK: Duration = Duration::from_millis(20);
/// AutopilotStatus is published at least this often, ns (10 Hz): on the first tick at least
/// this period less half a tick after the last (ticks jitter; a whole missed tick would make
/// the period 120 ms).
const STATUS_PERIOD_NS: u64 = 100_000_000;
/// Counters are logged at most this often, ns.
const LOG_PERIOD_NS: u64 = 5_000_000_000;

fn secs_to_ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

fn main() -> ExitCode {
    let Some((_args, setup)) = service::start(NAME, &[]) else {
        return ExitCode::SUCCESS;
    };
    service::finish(NAME, run(setup.config))
}

/// What the receive thread shares with the main thread.
struct Shared {
    stop: AtomicBool,
    decode: Mutex<DecodeCounters>,
    published_states: AtomicU64,
    publish_errors: AtomicU64,
    recv_errors: AtomicU64,
}

/// The receive thread: its own iceoryx2 node (ports are not Send), FollowerState published the
/// moment a state is decoded; everything else goes to the main thread.
fn spawn_receiver(
    config: &Config,
    link: Arc<Link>,
    shared: Arc<Shared>,
    to_main: mpsc::Sender<Decoded>,
) -> Result<std::thread::JoinHandle<()>> {
    let config = config.clone();
    let mut decoder = Decoder::new(&config.mavlink);
    let (ready_tx, ready_rx) = mpsc::channel::<Result<(), String>>();
    let handle = std::thread::Builder::new()
        .name("mavlink-rx".into())
        .spawn(move || {
            // this thread's own node: iceoryx2 ports are not Send
            let ports = Bus::open(&config.vehicle.namespace, "mavlink-rx")
                .map_err(PortError::from)
                .and_then(|bus| {
                    let p = Ports::open(&bus, &graph::MAVLINK, &config)?
                        .output(topic::FOLLOWER_STATE)?;
                    Ok((bus, p))
                });
            let (_bus, mut states) = match ports {
                Ok(p) => {
                    let _ = ready_tx.send(Ok(()));
                    p
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e.to_string()));
                    return;
                }
            };
            let mut last_error_log = 0u64;
            while !shared.stop.load(Ordering::Relaxed) {
                match link.recv() {
                    Ok(Some((header, msg))) => {
                        let now = now_ns();
                        let d = decoder.decode(&header, &msg, now);
                        let before = *shared.decode.lock().unwrap_or_else(|p| p.into_inner());
                        let after = decoder.counters();
                        log_origin_events(&before, &after, decoder.origin());
                        *shared.decode.lock().unwrap_or_else(|p| p.into_inner()) = after;
                        if let Some(d) = d {
                            if let Decoded::FollowerState(s) = &d {
                                match states.publish(follower_state(s)) {
                                    Ok(_) => {
                                        shared.published_states.fetch_add(1, Ordering::Relaxed)
                                    }
                                    Err(_) => shared.publish_errors.fetch_add(1, Ordering::Relaxed),
                                };
                            }
                            if to_main.send(d).is_err() {
                                break; // the main thread is gone
                            }
                        }
                    }
                    Ok(None) => {}
                    Err(e) => {
                        shared.recv_errors.fetch_add(1, Ordering::Relaxed);
                        let now = now_ns();
                        if now.saturating_sub(last_error_log) >= LOG_PERIOD_NS {
                            eprintln!("{NAME}: receive error (counted, retrying): {e}");
                            last_error_log = now;
                        }
                        std::thread::sleep(Duration::from_millis(10));
                    }
                }
            }
        })
        .context("cannot start the receive thread")?;
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(handle),
        Ok(Err(e)) => Err(anyhow!("receive thread: {e}")),
        Err(_) => Err(anyhow!("receive thread ended during start")),
    }
}

/// The Carrier telemetry's common origin, logged when it first arrives, and the first Carrier
/// fix dropped for want of it.
fn log_origin_events(
    before: &DecodeCounters,
    after: &DecodeCounters,
    origin: Option<remora_mavlink::GeoOrigin>,
) {
    if before.origins == 0
        && after.origins == 1
        && let Some(o) = origin
    {
        eprintln!(
            "{NAME}: GPS_GLOBAL_ORIGIN {:.7}, {:.7}, {:.2} m: the origin of the Carrier's telemetry",
            f64::from(o.lat_e7) * 1e-7,
            f64::from(o.lon_e7) * 1e-7,
            o.alt_m
        );
    }
    if before.carrier_no_origin == 0 && after.carrier_no_origin == 1 {
        eprintln!(
            "{NAME}: Carrier GLOBAL_POSITION_INT dropped: no GPS_GLOBAL_ORIGIN from the autopilot yet \
             (nothing is published on carrier_telemetry until it comes; counted carrier_no_origin)"
        );
    }
}

fn run(config: Config) -> Result<()> {
    let params = config.mavlink.clone();
    let namespace = config.vehicle.namespace.clone();
    let link = Arc::new(Link::open(&params).context("opening the autopilot link")?);

    let bus = Bus::open(&namespace, "mavlink").context("opening the iceoryx2 bus")?;
    let mut ports = Ports::open(&bus, &graph::MAVLINK, &config)?;
    let commands = ports.input(topic::RATE_THRUST)?;
    let supervisor = ports.input(topic::SUPERVISOR_COMMAND)?;
    let carrier = ports.input(topic::CARRIER_ESTIMATE)?;
    let mut status_pub = ports.output(topic::AUTOPILOT_STATUS)?;
    let mut sent_pub = ports.output(topic::SETPOINT_SENT)?;
    // published by the receive thread from its own node
    ports.opened_elsewhere(topic::FOLLOWER_STATE)?;
    let mut telemetry_pub = ports.output(topic::CARRIER_TELEMETRY)?;
    ports.finish()?;

    let shared = Arc::new(Shared {
        stop: AtomicBool::new(false),
        decode: Mutex::new(DecodeCounters::default()),
        published_states: AtomicU64::new(0),
        publish_errors: AtomicU64::new(0),
        recv_errors: AtomicU64::new(0),
    });
    let (to_main, from_rx) = mpsc::channel::<Decoded>();
    let receiver = spawn_receiver(&config, Arc::clone(&link), Arc::clone(&shared), to_main)?;

    let start = now_ns();
    let heartbeat_timeout_ns = secs_to_ns(params.heartbeat_timeout_s);
    let mut bridge = Bridge::new(params.clone(), start);
    let mut tracker = SupervisorTracker::new(supervisor.max_age_ns(), start);
    bridge.on_supervisor(tracker.current(start, false));
    let mut status = AutopilotStatusIn::default();
    let mut schedule = StatusSchedule::new(STATUS_PERIOD_NS - TICK.as_nanos() as u64 / 2);
    let mut follower_position: Option<Vec3> = None;
    let mut send_errors_logged = 0u64;
    let mut status_publish_errors = 0u64;
    let mut telemetry_published = 0u64;

    let waitset = WaitSet::new().context("creating the WaitSet")?;
    let mut waiter = waitset.waiter();
    waiter.attach(&commands)?;
    // Attached so that a new supervisor command wakes the loop; read on every wake (below).
    waiter.attach(&supervisor)?;
    let on_tick = waiter.every(TICK)?;

    // true if the bytes were handed to the socket
    let send = |m: &MavMessage, errors_logged: &mut u64| -> bool {
        if let Err(e) = link.send(m) {
            // Counted by the link; logged once, then in the counters line.
            if *errors_logged == 0 {
                eprintln!("{NAME}: {e} (further send errors only counted)");
            }
            *errors_logged += 1;
            return false;
        }
        true
    };

    eprintln!(
        "{NAME}: ready: namespace {namespace:?}, endpoint {}, signing {}, autopilot {:?} {}/{}",
        params.endpoint,
        match (link.signs(), params.signing.require) {
            (false, _) => "off",
            (true, false) => "on (unsigned accepted)",
            (true, true) => "required",
        },
        params.autopilot,
        params.target_system,
        params.target_component,
    );
    // systemd (Type=notify): dependants start once the ports are open.
    remora_bus::sd_notify::ready();
    // systemd WatchdogSec=: one ping per half period while the loop turns (it ticks).
    let mut watchdog = remora_bus::sd_notify::Watchdog::from_env();

    let mut last_log = (start, String::new());
    let counters_line = |bridge: &Bridge,
                         command_gate: &InputGate,
                         supervisor_gate: &InputGate,
                         carrier_gate: &InputGate,
                         status_publish_errors: u64,
                         telemetry_published: u64| {
        let g = |gate: &InputGate| {
            let c = gate.counters();
            serde_json::json!({
                "accepted": c.accepted, "nonfinite": c.nonfinite, "out_of_range": c.out_of_range,
                "out_of_order": c.out_of_order, "stale": c.stale, "future": c.future,
            })
        };
        serde_json::json!({
            "bridge": bridge.counters(),
            "link": link.counters(),
            "decode": *shared.decode.lock().unwrap_or_else(|p| p.into_inner()),
            "gates": {
                "rate_thrust": g(command_gate),
                "supervisor_command": g(supervisor_gate),
                "carrier_estimate": g(carrier_gate),
            },
            "follower_states_published": shared.published_states.load(Ordering::Relaxed),
            "carrier_telemetry_published": telemetry_published,
            "publish_errors": shared.publish_errors.load(Ordering::Relaxed) + status_publish_errors,
            "recv_errors": shared.recv_errors.load(Ordering::Relaxed),
        })
        .to_string()
    };

    let result: Result<()> = loop {
        watchdog.kick();
        let wake = match waiter.wait() {
            Ok(w) => w,
            Err(e) => break Err(anyhow!(e).context("waiting on the WaitSet")),
        };
        if wake.shutdown_requested() {
            break Ok(());
        }

        // Decoded status and acks from the receive thread. An acknowledged mode change is
        // the status at once (published below, not on the autopilot's next 1 Hz heartbeat).
        let mut mode_acked = false;
        while let Ok(d) = from_rx.try_recv() {
            match d {
                Decoded::Status(s) => {
                    bridge.on_status(&s);
                    status = bridge.status();
                }
                Decoded::CommandAck(a) => {
                    if bridge.on_ack(&a) {
                        status = bridge.status();
                        mode_acked = true;
                    }
                }
                Decoded::FollowerState(s) => {
                    follower_position = Some(s.position_enu);
                    bridge.on_state(s.received_ns);
                }
                Decoded::Origin(_) => bridge.on_origin(),
                Decoded::CarrierTelemetry(t) => {
                    let sample = remora_msgs::CarrierTelemetry::new(
                        remora_msgs::Header::stamped(t.received_ns, 0),
                        &t.position_enu,
                        &t.velocity_enu,
                        t.system_id,
                    );
                    match telemetry_pub.publish(sample) {
                        Ok(_) => telemetry_published += 1,
                        Err(_) => status_publish_errors += 1,
                    }
                }
            }
        }

        // Read the supervisor on every wake, not only when its event fired: after a stall of this
        // process the first wake may be the tick, and judging the supervisor stale from the
        // last sample read before the stall would hand back a landing that is going fine.
        if let Some(rx) = supervisor.latest(now_ns())? {
            tracker.on_command(rx.sample);
        }
        let now = now_ns();
        bridge.on_supervisor(tracker.current(now, status.offboard_active));

        // Commands are read on every wake, not only when their event fired: a notification
        // lost between processes must not leave fresh commands unread while the autopilot,
        // fed nothing, keeps flying the last body rates (ArduPilot does so for GUID_TIMEOUT).
        // Then the tick reads them, 20 ms late at most.
        while let Some(rx) = commands.next()? {
            let now = now_ns();
            if let Some(m) = bridge.on_command(rate_thrust_in(&rx.sample), now)
                && send(&m, &mut send_errors_logged)
            {
                // publish() stamps publish_ns now: the wire time of latency profiling
                let mut sent = rx.sample;
                sent.header = remora_msgs::Header::stamped(
                    rx.sample.header.stamp_ns,
                    rx.sample.header.origin_ns,
                );
                if sent_pub.publish(sent).is_err() {
                    status_publish_errors += 1;
                }
            }
        }

        if let Some(rx) = carrier.latest(now_ns())?
            && let Some(p) = follower_position
            && let Some(c) = carrier_in(&rx.sample, &p)
        {
            bridge.on_carrier(c);
        }

        let now = now_ns();
        for m in bridge.tick(now) {
            let _ = send(&m, &mut send_errors_logged);
        }

        if wake.fired(on_tick) || mode_acked {
            let sample = autopilot_status(&status, now, heartbeat_timeout_ns);
            if schedule.due(&sample, now) && status_pub.publish(sample).is_err() {
                status_publish_errors += 1;
            }
        }
        if wake.fired(on_tick) {
            if receiver.is_finished() {
                break Err(anyhow!("the receive thread stopped"));
            }
            if now.saturating_sub(last_log.0) >= LOG_PERIOD_NS {
                let line = counters_line(
                    &bridge,
                    &commands.gate(),
                    &supervisor.gate(),
                    &carrier.gate(),
                    status_publish_errors,
                    telemetry_published,
                );
                if line != last_log.1 {
                    eprintln!("{NAME}: counters {line}");
                }
                last_log = (now, line);
            }
        }
    };

    // Shutdown: stop the receive thread (UDP: within 200 ms; a serial read may block longer,
    // then the process exits without waiting for it), drop every port, report.
    shared.stop.store(true, Ordering::Relaxed);
    let deadline = now_ns() + 1_000_000_000;
    while !receiver.is_finished() && now_ns() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    if receiver.is_finished() {
        let _ = receiver.join();
    }
    eprintln!(
        "{NAME}: counters {}",
        counters_line(
            &bridge,
            &commands.gate(),
            &supervisor.gate(),
            &carrier.gate(),
            status_publish_errors,
            telemetry_published
        )
    );
    drop(waiter);
    drop((
        commands,
        supervisor,
        carrier,
        status_pub,
        sent_pub,
        telemetry_pub,
    ));
    drop(bus);
    result
}
