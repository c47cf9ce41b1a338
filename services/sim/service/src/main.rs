//! `remora-sim`: the SITL autopilot and world. The world model of `remora-sim` (the library)
//! stepped in real time behind a PX4-like MAVLink endpoint; the truth published on iceoryx2.
//!
//! ```text
//! remora-sim --scenario FILE [--config FILE] [--namespace NS] [--state-messages all|odometry|pair]
//!            [--check-config] [--version]
//! ```
//!
//! | reads | writes |
//! |---|---|
//! | MAVLink on `sitl.endpoint`: SET_ATTITUDE_TARGET, COMMAND_LONG (DO_SET_MODE, COMPONENT_ARM_DISARM, REQUEST_MESSAGE GPS_GLOBAL_ORIGIN), HEARTBEAT | HEARTBEAT (`sitl.heartbeat_hz`), ATTITUDE_QUATERNION + LOCAL_POSITION_NED + ODOMETRY (`sitl.state_rate_hz`), EXTENDED_SYS_STATE + SYS_STATUS (2 Hz), GPS_GLOBAL_ORIGIN (1 Hz and on request), COMMAND_ACK (one per COMMAND_LONG for us) |
//! | the scenario: world, Follower start, `[carrier.telemetry]`, `[[faults]] kind = "link_loss"` / `"telemetry_loss"` | GroundTruth on `remora/<ns>/ground_truth` (`sitl.ground_truth_rate_hz`, from the start) |
//! | | with `[carrier.telemetry]`: the Carrier autopilot's GLOBAL_POSITION_INT from system id `remora_sim::autopilot_wire::CARRIER_SYSTEM_ID` (2), component 1, on the same link: the lockstep's model (`remora_sim::TelemetryModel`: rate, latency, noise, bias, dropouts, on the world clock), `time_boot_ms` = its validity |
//!
//! **Clock.** One loop on CLOCK_MONOTONIC with absolute deadlines at the physics rate (the sim
//! is the clock of the world, so it sleeps until the next deadline); late ticks are caught up
//! by stepping the world by the whole elapsed time. MAVLink is received on its own thread
//! (blocking recv) and handed to the loop.
//!
//! **Frozen start.** Until OFFBOARD first engages, the world does not advance: the Follower
//! hovers exactly at the scenario's start (the autopilot's position hold holding it there,
//! armed) and the Carrier stays at its t = 0 pose; `sim_time_s` stays 0. The world clock
//! (`sim_time_s` = scenario time, 0 = landing start) starts at the first OFFBOARD engagement —
//! or at a disarm, if that comes first. This makes SITL comparable to the lockstep simulator,
//! where t = 0 is the start of the landing, and makes fault times (`at_s`) mean the same in both.
//! The cameras see no marker while `sim_time_s` = 0 (remora-camera-model publishes frames
//! without a detection, the render camera draws the deck without its markers), and the
//! Carrier's telemetry starts with the world clock: the estimator's first fix is of the Carrier
//! as it moves at t = 0, as in lockstep, not of a Carrier at rest that then steps to full speed.
//!
//! **Geodetic origin.** The world's ENU origin is at `autopilot_wire::GEO_ORIGIN` (PX4 SITL's
//! default home); GPS_GLOBAL_ORIGIN reports it, and the Carrier's GLOBAL_POSITION_INT is
//! converted about it (`remora_mavlink::geo`, the bridge's conversion inverted).
//!
//! **Faults.** `link_loss`: while active (world time), every MAVLink message is dropped both
//! ways; the autopilot's own setpoint-loss failsafe then acts.
//!
//! **Signing.** `mavlink.signing.key_file` set: outgoing frames are signed; with
//! `mavlink.signing.require`, unsigned or wrongly signed incoming frames are dropped (counted).
//!
//! SIGINT / SIGTERM: the loop ends, the summary is printed, exit 0.

use anyhow::Context;
use mavlink::MavHeader;
use mavlink::dialects::common::MavMessage;
use remora_bus::{Bus, now_ns};
use remora_config::{FaultKind, Scenario};
use remora_core::{Quat, Vec3};
use remora_mavlink::{Link, MavlinkParams};
use remora_msgs::{BodyTruth, Contact, Header};
use remora_sim::autopilot::{Answer, Event};
use remora_sim::autopilot_wire::{self as wire, Command, SetpointUnsupported};
use remora_sim::{
    Autopilot, AutopilotParams, ContactEvent, ContactState, FollowerState, World, WorldParams,
};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::Duration;

const NAME: &str = "remora-sim";
/// EXTENDED_SYS_STATE and SYS_STATUS rate, Hz.
const STATUS_HZ: f64 = 2.0;
/// GPS_GLOBAL_ORIGIN rate, Hz.
const ORIGIN_HZ: f64 = 1.0;
/// Incoming messages queued between the receive thread and the loop.
const RX_QUEUE: usize = 4096;
/// Refusals logged one by one before logging only every `LOG_EVERY`-th.
const LOG_FIRST: u64 = 5;
const LOG_EVERY: u64 = 1000;

/// Which state messages go out at `sitl.state_rate_hz`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StateMessages {
    /// ATTITUDE_QUATERNION + LOCAL_POSITION_NED + ODOMETRY (as PX4 streams them).
    All,
    Odometry,
    /// ATTITUDE_QUATERNION + LOCAL_POSITION_NED.
    Pair,
}

const STATE_MESSAGES_OPTION: remora_config::service::ExtraOption =
    remora_config::service::ExtraOption {
        key: "state-messages",
        value: "all|odometry|pair",
        help: "the MAVLink state messages sent (default all)",
    };

fn main() -> ExitCode {
    let Some((args, setup)) = remora_config::service::start(NAME, &[STATE_MESSAGES_OPTION]) else {
        return ExitCode::SUCCESS;
    };
    let state_messages = match args.extra("state-messages").unwrap_or("all") {
        "all" => StateMessages::All,
        "odometry" => StateMessages::Odometry,
        "pair" => StateMessages::Pair,
        other => {
            eprintln!(
                "{NAME}: error: --state-messages must be all, odometry or pair (got {other:?})"
            );
            return ExitCode::from(2);
        }
    };
    let Some(scenario) = setup.scenario else {
        eprintln!("{NAME}: error: --scenario FILE is required (the world to simulate)");
        return ExitCode::from(2);
    };
    match run(&setup.config, &scenario, state_messages) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{NAME}: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The counters printed at exit.
#[derive(Debug, Default)]
struct Counters {
    rx_messages: u64,
    rx_dropped_link_loss: u64,
    rx_queue_full: u64,
    tx_messages: u64,
    tx_dropped_link_loss: u64,
    tx_errors: u64,
    setpoints_not_for_us: u64,
    setpoints_unsupported_mask: u64,
    commands: u64,
    late_ticks: u64,
    /// Carrier GLOBAL_POSITION_INT sent.
    telemetry_sent: u64,
    /// Carrier fixes not sent: valid inside a `telemetry_loss` fault.
    telemetry_lost: u64,
}

struct Out<'a> {
    link: &'a Link,
    counters: Counters,
    link_down: bool,
}

impl Out<'_> {
    fn send(&mut self, msg: &MavMessage) {
        if self.link_down {
            self.counters.tx_dropped_link_loss += 1;
            return;
        }
        match self.link.send(msg) {
            Ok(()) => self.counters.tx_messages += 1,
            Err(e) => {
                self.counters.tx_errors += 1;
                if self.counters.tx_errors <= LOG_FIRST
                    || self.counters.tx_errors.is_multiple_of(LOG_EVERY)
                {
                    eprintln!("{NAME}: {e} (#{})", self.counters.tx_errors);
                }
            }
        }
    }
}

impl Out<'_> {
    /// Sends as the Carrier's autopilot (its own system id, on the same link).
    fn send_as_carrier(&mut self, msg: &MavMessage) {
        if self.link_down {
            self.counters.tx_dropped_link_loss += 1;
            return;
        }
        match self
            .link
            .send_as(wire::CARRIER_SYSTEM_ID, wire::CARRIER_COMPONENT_ID, msg)
        {
            Ok(()) => self.counters.telemetry_sent += 1,
            Err(e) => {
                self.counters.tx_errors += 1;
                if should_log(self.counters.tx_errors) {
                    eprintln!("{NAME}: {e} (#{})", self.counters.tx_errors);
                }
            }
        }
    }
}

fn should_log(count: u64) -> bool {
    count <= LOG_FIRST || count.is_multiple_of(LOG_EVERY)
}

/// A schedule of absolute deadlines at a fixed period.
struct Every {
    period_ns: u64,
    next_ns: u64,
}

impl Every {
    fn new(rate_hz: f64, start_ns: u64) -> Self {
        Self {
            period_ns: (1e9 / rate_hz).round().max(1.0) as u64,
            next_ns: start_ns,
        }
    }

    /// Whether the deadline has come; advances it by one period (or resynchronises after a
    /// stall longer than a period).
    fn due(&mut self, now_ns: u64) -> bool {
        if now_ns < self.next_ns {
            return false;
        }
        self.next_ns += self.period_ns;
        if self.next_ns <= now_ns {
            self.next_ns = now_ns + self.period_ns;
        }
        true
    }
}

fn autopilot_params(config: &remora_config::Config) -> AutopilotParams {
    let s = &config.sitl;
    AutopilotParams {
        offboard_min_rate_hz: s.offboard_min_rate_hz,
        offboard_min_stream_s: s.offboard_min_stream_s,
        setpoint_loss_timeout_s: s.setpoint_loss_timeout_s,
        hover_thrust: s.hover_thrust,
        ..AutopilotParams::default()
    }
}

fn link_params(config: &remora_config::Config) -> MavlinkParams {
    MavlinkParams {
        endpoint: config.sitl.endpoint.clone(),
        system_id: wire::SYSTEM_ID,
        component_id: wire::COMPONENT_ID,
        target_system: config.mavlink.system_id,
        target_component: config.mavlink.component_id,
        signing: config.mavlink.signing.clone(),
        ..MavlinkParams::default()
    }
}

fn ground_truth(world: &World, armed: bool, stamp_ns: u64) -> remora_msgs::GroundTruth {
    let t = world.truth();
    remora_msgs::GroundTruth::new(
        Header::stamped(stamp_ns, 0),
        t.time_s,
        &BodyTruth {
            position: t.follower_position_m,
            velocity: t.follower_velocity_m_s,
            attitude: t.follower_attitude,
            rate_or_acceleration: t.follower_body_rate_flu_rad_s,
        },
        &BodyTruth {
            position: t.carrier_position_m,
            velocity: t.carrier_velocity_m_s,
            attitude: t.deck_attitude,
            rate_or_acceleration: t.carrier_acceleration_m_s2,
        },
        t.deck_radius_m,
        armed,
        match t.contact {
            ContactState::Airborne => Contact::None,
            ContactState::OnDeck => Contact::Deck,
            ContactState::Crashed => Contact::Ground,
        },
    )
}

fn log_event(world_s: f64, event: &Event) {
    let line = match event {
        Event::OffboardEngaged { first: true } => {
            "OFFBOARD engaged (first time): the world clock starts now (sim_time_s = 0)".to_string()
        }
        Event::OffboardEngaged { first: false } => "OFFBOARD engaged again".to_string(),
        Event::HoldRequested { target } => format!(
            "position hold requested: holding [{:.3}, {:.3}, {:.3}] m ENU",
            target.position_m.x, target.position_m.y, target.position_m.z
        ),
        Event::SetpointLossFailsafe { target, silence_s } => format!(
            "FAILSAFE: no setpoint for {silence_s:.3} s in OFFBOARD → position hold at [{:.3}, {:.3}, {:.3}] m ENU",
            target.position_m.x, target.position_m.y, target.position_m.z
        ),
        Event::Disarmed { forced } => format!("disarmed by command (forced: {forced})"),
        Event::Landed { was_armed } => {
            format!("landed on the deck: ON_GROUND, disarmed (was armed: {was_armed})")
        }
        Event::Crash {
            was_armed,
            speed_m_s,
        } => format!("CRASH: ground contact at {speed_m_s:.2} m/s (was armed: {was_armed})"),
    };
    eprintln!("{NAME}: t = {world_s:.3} s: {line}");
}

fn run(
    config: &remora_config::Config,
    scenario: &Scenario,
    state_messages: StateMessages,
) -> anyhow::Result<()> {
    let world_params: WorldParams = scenario.world_params();
    let mut start = FollowerState::hovering(
        Vec3::from(scenario.follower.position),
        &world_params.follower,
    );
    start.attitude = Quat::from_euler_angles(0.0, 0.0, scenario.follower.yaw);
    let mut world = World::new(&world_params, start, scenario.seed)
        .map_err(|e| anyhow::anyhow!("world model of scenario {:?}: {e}", scenario.name))?;
    let mut autopilot = Autopilot::new(autopilot_params(config), &world_params.follower, &start);
    let mut telemetry = scenario
        .carrier
        .telemetry
        .as_ref()
        .map(|p| remora_sim::TelemetryModel::new(p, scenario.seed));
    let telemetry_lost = |t_s: f64| {
        scenario
            .faults
            .iter()
            .any(|f| f.kind == FaultKind::TelemetryLoss && f.active_at(t_s))
    };
    let link_losses: Vec<_> = scenario
        .faults
        .iter()
        .filter(|f| f.kind == FaultKind::LinkLoss)
        .cloned()
        .collect();

    let link =
        Arc::new(Link::open(&link_params(config)).context("sitl.endpoint / mavlink.signing")?);
    let namespace = &config.vehicle.namespace;
    let bus = Bus::open(namespace, "sim").context("iceoryx2 node")?;
    let mut ports = remora_config::ports::Ports::open(&bus, &remora_config::graph::SIM, config)?;
    let mut truth_out = ports
        .output(remora_msgs::topic::GROUND_TRUTH)
        .context("GroundTruth publisher")?;
    ports.finish()?;
    remora_bus::stop::install_stop_on_signals()
        .context("installing the SIGINT/SIGTERM handlers")?;

    // receive thread: blocking recv (Link's UDP timeout lets it notice the stop flag)
    let (tx, rx) = mpsc::sync_channel::<(u64, MavHeader, MavMessage)>(RX_QUEUE);
    let quit = Arc::new(AtomicBool::new(false));
    let receiver = {
        let (link, quit) = (Arc::clone(&link), Arc::clone(&quit));
        std::thread::Builder::new()
            .name("mavlink-rx".into())
            .spawn(move || -> u64 {
                let mut full = 0;
                while !quit.load(Ordering::Relaxed) && !remora_bus::stop::stop_requested() {
                    match link.recv() {
                        Ok(Some((h, m))) => {
                            if tx.try_send((now_ns(), h, m)).is_err() {
                                full += 1;
                            }
                        }
                        Ok(None) => {}
                        Err(e) => {
                            eprintln!("{NAME}: {e}");
                            std::thread::sleep(Duration::from_millis(10));
                        }
                    }
                }
                full
            })
            .context("spawning the MAVLink receive thread")?
    };

    let c = &config.sitl;
    eprintln!(
        "{NAME}: scenario {:?}, namespace {namespace:?}, MAVLink {} (system 1, component 1, PX4, signing: {}), physics {} Hz, state {} Hz ({state_messages:?}), heartbeat {} Hz, GroundTruth {} Hz; armed, position hold at [{:.3}, {:.3}, {:.3}] m ENU; world frozen until OFFBOARD engages",
        scenario.name,
        c.endpoint,
        if link.signs() {
            if config.mavlink.signing.require {
                "required"
            } else {
                "outgoing"
            }
        } else {
            "off"
        },
        world_params.physics_rate_hz,
        c.state_rate_hz,
        c.heartbeat_hz,
        c.ground_truth_rate_hz,
        start.position_m.x,
        start.position_m.y,
        start.position_m.z,
    );

    if let Some(t) = &scenario.carrier.telemetry {
        eprintln!(
            "{NAME}: Carrier telemetry: GLOBAL_POSITION_INT from system {} at {} Hz, latency {} s, σ {} m, bias {:?} m, dropouts {}, from the world clock's start",
            wire::CARRIER_SYSTEM_ID,
            t.rate_hz,
            t.latency_s,
            t.position_std_m,
            t.bias_m,
            t.dropout_prob
        );
    }
    let period_ns = (1e9 / world_params.physics_rate_hz).round() as u64;
    let period_s = period_ns as f64 * 1e-9;
    let boot_ns = now_ns();
    let mut out = Out {
        link: &link,
        counters: Counters::default(),
        link_down: false,
    };
    let mut state_every = Every::new(c.state_rate_hz, boot_ns);
    let mut heartbeat_every = Every::new(c.heartbeat_hz, boot_ns);
    let mut status_every = Every::new(STATUS_HZ, boot_ns);
    let mut origin_every = Every::new(ORIGIN_HZ, boot_ns);
    let mut truth_every = Every::new(c.ground_truth_rate_hz, boot_ns);
    let mut tick: u64 = 0;
    // world clock: host time of world t = 0, and physics steps taken since
    let mut world_start_ns: Option<u64> = None;
    let mut steps_done: u64 = 0;
    let (mut actuation, _) = autopilot.tick(world.follower().state(), boot_ns);
    let mut setpoint_refusals: u64 = 0;

    while !remora_bus::stop::stop_requested() {
        tick += 1;
        let deadline = boot_ns + tick * period_ns;
        let before = now_ns();
        if before < deadline {
            std::thread::sleep(Duration::from_nanos(deadline - before));
        } else if before - deadline > 2 * period_ns {
            out.counters.late_ticks += 1;
            tick = (before - boot_ns) / period_ns;
        }
        let now = now_ns();

        // 1. the world, under the actuation decided at the previous tick
        if let Some(t0) = world_start_ns {
            let due = (now - t0) / period_ns;
            if due > steps_done {
                let dt = (due - steps_done) as f64 * period_s;
                steps_done = due;
                if let Some(contact) = world.step(dt, &actuation.command, actuation.armed) {
                    match &contact {
                        ContactEvent::Touchdown(td) => eprintln!(
                            "{NAME}: t = {:.3} s: touchdown {:.3} m from the deck centre at {:.2} m/s (armed: {})",
                            td.t_s, td.offset_m, -td.vertical_speed_m_s, td.armed
                        ),
                        ContactEvent::GroundContact(g) => eprintln!(
                            "{NAME}: t = {:.3} s: ground contact at [{:.2}, {:.2}, {:.2}] m",
                            g.t_s, g.position_m.x, g.position_m.y, g.position_m.z
                        ),
                    }
                    log_event(world.time_s(), &autopilot.on_contact(&contact));
                }
                // the Carrier's autopilot: its fixes on the world clock, sent when delivered
                while let Some(f) = telemetry.as_mut().and_then(|m| m.sample(&world.truth())) {
                    if telemetry_lost(f.valid_t_s) {
                        out.counters.telemetry_lost += 1;
                        continue;
                    }
                    let valid_ns = t0 + (f.valid_t_s * 1e9).round() as u64;
                    let boot_ms = (valid_ns.saturating_sub(boot_ns) / 1_000_000) as u32;
                    out.send_as_carrier(&MavMessage::GLOBAL_POSITION_INT(
                        wire::carrier_global_position(&f.position_m, &f.velocity_m_s, boot_ms),
                    ));
                }
            }
        }

        // 2. the link-loss fault (world time; never before the world clock starts)
        let down =
            world_start_ns.is_some() && link_losses.iter().any(|f| f.active_at(world.time_s()));
        if down != out.link_down {
            eprintln!(
                "{NAME}: t = {:.3} s: fault link_loss: MAVLink {}",
                world.time_s(),
                if down { "down (both ways)" } else { "up again" }
            );
            out.link_down = down;
        }

        // 3. what the companion sent
        while let Ok((received_ns, header, msg)) = rx.try_recv() {
            if out.link_down {
                out.counters.rx_dropped_link_loss += 1;
                continue;
            }
            out.counters.rx_messages += 1;
            match &msg {
                MavMessage::SET_ATTITUDE_TARGET(m) => match wire::setpoint(m) {
                    Ok(sp) => {
                        if let Err(why) = autopilot.on_setpoint(&sp, received_ns) {
                            setpoint_refusals += 1;
                            if should_log(setpoint_refusals) {
                                eprintln!(
                                    "{NAME}: setpoint refused ({why:?}): rates FLU {:?}, thrust {} (#{setpoint_refusals})",
                                    sp.body_rate_flu_rad_s.as_slice(),
                                    sp.thrust
                                );
                            }
                        }
                    }
                    Err(SetpointUnsupported::NotForUs) => out.counters.setpoints_not_for_us += 1,
                    Err(SetpointUnsupported::TypeMask(mask)) => {
                        out.counters.setpoints_unsupported_mask += 1;
                        if should_log(out.counters.setpoints_unsupported_mask) {
                            eprintln!(
                                "{NAME}: SET_ATTITUDE_TARGET with type_mask {mask} not flown (only body rates + thrust, attitude ignored)"
                            );
                        }
                    }
                },
                MavMessage::COMMAND_LONG(m) => {
                    let Some(command) = wire::command(m) else {
                        continue;
                    };
                    out.counters.commands += 1;
                    let state = *world.follower().state();
                    let (answer, event) = match command {
                        Command::SetMode(request) => {
                            autopilot.on_mode_request(request, &state, received_ns)
                        }
                        Command::ArmDisarm { arm, force } => autopilot.on_arm_disarm(arm, force),
                        Command::RequestOrigin => {
                            out.send(&MavMessage::GPS_GLOBAL_ORIGIN(wire::gps_global_origin(
                                (received_ns.saturating_sub(boot_ns)) / 1_000,
                            )));
                            (Answer::Accepted, None)
                        }
                        Command::Other => (Answer::Unsupported, None),
                    };
                    if answer != Answer::Accepted {
                        eprintln!(
                            "{NAME}: t = {:.3} s: {:?} ({command:?}) → {answer:?}",
                            world.time_s(),
                            m.command
                        );
                    }
                    out.send(&MavMessage::COMMAND_ACK(wire::command_ack(
                        m.command,
                        answer,
                        header.system_id as u8,
                        header.component_id,
                    )));
                    if let Some(event) = event {
                        log_event(world.time_s(), &event);
                    }
                }
                _ => {}
            }
        }

        // 4. the autopilot decides what flies until the next tick
        let (next, event) = autopilot.tick(world.follower().state(), now);
        actuation = next;
        if let Some(event) = event {
            log_event(world.time_s(), &event);
        }
        if world_start_ns.is_none() && (autopilot.offboard_engaged_once() || !autopilot.armed()) {
            if !autopilot.offboard_engaged_once() {
                eprintln!("{NAME}: disarmed before OFFBOARD: the world clock starts now");
            }
            world_start_ns = Some(now);
            steps_done = 0;
        }

        // 5. what the autopilot and the world say
        let boot_ms = ((now - boot_ns) / 1_000_000) as u32;
        if state_every.due(now) {
            let s = world.follower().state();
            if state_messages != StateMessages::Odometry {
                out.send(&MavMessage::ATTITUDE_QUATERNION(wire::attitude_quaternion(
                    s, boot_ms,
                )));
                out.send(&MavMessage::LOCAL_POSITION_NED(wire::local_position_ned(
                    s, boot_ms,
                )));
            }
            if state_messages != StateMessages::Pair {
                out.send(&MavMessage::ODOMETRY(wire::odometry(
                    s,
                    (now - boot_ns) / 1_000,
                )));
            }
        }
        if heartbeat_every.due(now) {
            out.send(&MavMessage::HEARTBEAT(wire::heartbeat(
                autopilot.mode(),
                autopilot.armed(),
            )));
        }
        if origin_every.due(now) {
            out.send(&MavMessage::GPS_GLOBAL_ORIGIN(wire::gps_global_origin(
                (now - boot_ns) / 1_000,
            )));
        }
        if status_every.due(now) {
            out.send(&MavMessage::EXTENDED_SYS_STATE(wire::extended_sys_state(
                autopilot.landed(),
            )));
            let c = &out.counters;
            let total = c.rx_messages + c.rx_dropped_link_loss;
            let drop = (10_000 * c.rx_dropped_link_loss)
                .checked_div(total)
                .unwrap_or(0) as u16;
            out.send(&MavMessage::SYS_STATUS(wire::sys_status(drop)));
        }
        if truth_every.due(now) {
            truth_out
                .publish(ground_truth(&world, autopilot.armed(), now))
                .context("publishing GroundTruth")?;
        }
    }

    quit.store(true, Ordering::Relaxed);
    out.counters.rx_queue_full = receiver.join().unwrap_or(0);
    drop(truth_out);
    drop(bus);
    let a = autopilot.counters();
    eprintln!(
        "{NAME}: stopped at t = {:.3} s, mode {:?}, armed {}, landed {}; autopilot {a:?}; link {:?}; {:?}",
        world.time_s(),
        autopilot.mode(),
        autopilot.armed(),
        autopilot.landed(),
        link.counters(),
        out.counters,
    );
    Ok(())
}
