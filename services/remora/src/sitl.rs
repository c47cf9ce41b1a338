//! `remora sitl`: the whole process graph against the simulated autopilot, in real time, with the
//! supervisor of this process in charge, ending with the landing report of one run.
//!
//! The supervisor (this process) runs the one supervisor loop
//! (`remora_supervisor::supervisor::Supervisor`: freshness, readiness, policy — the same as
//! `remora-supervisor` on the vehicle and the lockstep's) and adds the process management, the
//! fault injection and the landing observer around it. It publishes SupervisorCommand and reads
//! every topic it needs for the policy and the report:
//!
//! | topic | type | use |
//! |---|---|---|
//! | supervisor_command | SupervisorCommand | out, 20 Hz: the policy's decision |
//! | ground_truth | GroundTruth | world time, faults' clock, landing metrics, contact |
//! | velocity_reference | VelocityReference | guidance mode (land), in-plane error sampling |
//! | carrier_estimate | CarrierEstimate | marker age for the policy; estimator metrics |
//! | follower_state, autopilot_status | | policy inputs |
//! | rate_thrust, marker | | readiness, setpoint gaps, counts |
//!
//! Start order and readiness follow `remora_config::graph`: a process is ready when its first
//! output topic carried a sample (the recorder: when its log file exists). No process needs a
//! marker to be ready: with the Carrier out of view the supervisor holds position once
//! offboard engages (the world clock starts then) until the marker is acquired.

use crate::landing::LandingObserver;
use crate::report::CampaignReport;
use anyhow::{Context, bail};
use remora_bus::{Bus, Subscriber, SubscriberOptions, WaitSet, now_ns};
use remora_config::graph::{self, ProcessSpec, Runtime};
use remora_config::{CameraKind, Config, FaultKind, Scenario};
use remora_core::Vec3;
use remora_msgs::{
    AutopilotStatus, CarrierEstimate, FollowerState, GroundTruth, MarkerMeasurement,
    RateThrustCommand, SupervisorCommand, VelocityReference,
};
use remora_supervisor::monitor::Latest;
use remora_supervisor::policy::Phase;
use remora_supervisor::process::{
    ChildSpec, Event, ProcessSet, RestartPolicy, binary_dir, realtime_priority_of,
};
use remora_supervisor::supervisor::{Sample, Supervisor};
use serde_json::json;
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// What `remora sitl` was asked.
#[derive(Debug, Clone)]
pub struct SitlOptions {
    pub scenario: PathBuf,
    pub config: Option<PathBuf>,
    /// Default: `sitl-<pid>`.
    pub namespace: Option<String>,
    /// Folder of this run's config, logs and flight log. Default: `runs/<namespace>`.
    pub run_dir: Option<PathBuf>,
    /// `(sim_port, bridge_port)`: the simulated autopilot sends to 127.0.0.1:sim_port and the
    /// bridge listens on 127.0.0.1:bridge_port, so that a proxy forwarding between the two sees
    /// every message on the link (the fault suite's pymavlink listener). Default: one port.
    pub link_proxy: Option<(u16, u16)>,
    /// ArduCopter SITL as the autopilot and its ship as the Carrier ([`crate::ardupilot`]);
    /// false: remora's simulated autopilot and world (`remora-sim`).
    pub ardupilot: bool,
    /// `IP:PORT`: also run the live Foxglove view (`remora-viewer`) there, last, ready when
    /// its port accepts connections. Default: no viewer.
    pub viewer: Option<String>,
}

/// The result of one SITL flight.
#[derive(Debug, Clone)]
pub struct SitlResult {
    pub report: CampaignReport,
    /// The single run's outcome and the SITL-only facts, as JSON.
    pub extra: serde_json::Value,
    pub success: bool,
}

impl SitlResult {
    /// The report as one JSON object: the campaign keys of `remora sim` plus `outcome` and `sitl`.
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(&self.report).expect("a report serialises");
        if let (Some(obj), Some(extra)) = (v.as_object_mut(), self.extra.as_object()) {
            for (k, e) in extra {
                obj.insert(k.clone(), e.clone());
            }
        }
        v
    }
}

fn free_udp_port() -> anyhow::Result<u16> {
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").context("finding a free UDP port")?;
    Ok(socket.local_addr()?.port())
}

/// The repository root of this build (target/<profile>/ is two levels below it).
fn repo_root(bin: &Path) -> PathBuf {
    bin.parent()
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// The flight logs in `dir` (the recorder writes `<namespace>-<unix s>[-k].mcap` there, a new
/// one per start, so a restarted recorder never overwrites).
fn flight_logs(dir: &Path) -> Vec<PathBuf> {
    let mut logs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
                .collect()
        })
        .unwrap_or_default();
    logs.sort();
    logs
}

/// Ground-truth samples kept for pairing (`truth_before`): 320 ms of the simulator's 200 Hz, six
/// supervisor ticks at 20 Hz.
const TRUTH_KEPT: usize = 64;

/// The ground truth published last at or before `publish_ns` (`recent` oldest first), or None if
/// every kept sample is newer: what the graph's sample published then was computed against.
fn truth_before(recent: &VecDeque<GroundTruth>, publish_ns: u64) -> Option<&GroundTruth> {
    recent
        .iter()
        .rev()
        .find(|t| t.header.publish_ns <= publish_ns)
}

/// Samples seen on `topic` and the arrival of the newest (ns, 0 if none), for a process's
/// readiness (first output) and liveness: ground truth read here, every topic the supervisor
/// reads from its loop; `None` for a topic not watched (camera frames).
fn output_seen(
    topic: &str,
    truth: &Latest<GroundTruth>,
    supervisor: &Supervisor,
) -> Option<(u64, u64)> {
    if topic == remora_msgs::TOPIC_GROUND_TRUTH {
        Some((truth.count, truth.at_ns))
    } else if remora_supervisor::supervisor::reads(topic) {
        Some((supervisor.count(topic), supervisor.last_arrival_ns(topic)))
    } else {
        None
    }
}

/// Whether the viewer's port accepts a TCP connection (closed at once, before any handshake).
fn viewer_accepts(listen: &str) -> bool {
    listen.parse().is_ok_and(|addr| {
        std::net::TcpStream::connect_timeout(&addr, Duration::from_millis(100)).is_ok()
    })
}

fn child_spec(p: &ProcessSpec, bin: &Path, common: &[String], realtime: bool) -> ChildSpec {
    let mut args = common.to_vec();
    if p.name == "sim" {
        args.extend(["--state-messages".to_string(), "odometry".to_string()]);
    }
    let (program, args) = match p.runtime {
        Runtime::Rust => (bin.join(p.binary), args),
        Runtime::Python => {
            let python = std::env::var_os("REMORA_PYTHON")
                .map(PathBuf::from)
                .unwrap_or_else(|| repo_root(bin).join(".venv/bin/python"));
            let mut a = vec!["-m".to_string(), p.binary.to_string()];
            a.extend(args);
            (python, a)
        }
    };
    ChildSpec {
        name: p.name.to_string(),
        program,
        args,
        restart: true,
        realtime_priority: if realtime { p.realtime_priority } else { 0 },
    }
}

/// Runs one SITL flight.
pub fn run(opts: &SitlOptions) -> anyhow::Result<SitlResult> {
    let scenario = Scenario::load(&opts.scenario)?;
    let base = match &opts.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    let mut config = scenario.config_over(&base, &opts.scenario.display().to_string())?;
    let namespace = opts
        .namespace
        .clone()
        .unwrap_or_else(|| format!("sitl-{}", std::process::id()));
    config.vehicle.namespace = namespace.clone();
    let (sim_port, bridge_port) = match opts.link_proxy {
        Some(ports) => ports,
        None => free_udp_port().map(|p| (p, p))?,
    };
    config.mavlink.endpoint = format!("udpin:127.0.0.1:{bridge_port}");
    if scenario.carrier.telemetry.is_some() && !opts.ardupilot {
        let sim_carrier = remora_sim::autopilot_wire::CARRIER_SYSTEM_ID;
        match config.mavlink.carrier_system_id {
            0 => {
                config.mavlink.carrier_system_id = sim_carrier;
                eprintln!(
                    "remora sitl: the scenario has [carrier.telemetry]: mavlink.carrier_system_id = {sim_carrier} (the simulated Carrier's)"
                );
            }
            id if id == sim_carrier => {}
            id => bail!(
                "mavlink.carrier_system_id = {id}, but the simulated Carrier sends its telemetry from system {sim_carrier}: set it to {sim_carrier} or 0"
            ),
        }
    }
    config.sitl.endpoint = format!("udpout:127.0.0.1:{sim_port}");
    if opts.ardupilot {
        crate::ardupilot::configure(&scenario, &mut config)?;
    }
    if let Some(listen) = &opts.viewer {
        config.viewer.listen = listen.clone();
    }
    // Checked before anything is created or started (ArduPilot's takeoff alone takes ≈ 50 s);
    // again below with what ArduPilot learned.
    let effective = |c: &Config| {
        c.validate()
            .map_err(|e| anyhow::anyhow!("effective configuration: {e}"))
    };
    effective(&config)?;
    let run_dir = opts
        .run_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&namespace));
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    let run_dir = run_dir.canonicalize()?;
    config.recorder.directory = run_dir.clone();
    let ardupilot = if opts.ardupilot {
        let root = repo_root(&binary_dir()?);
        Some(crate::ardupilot::start(
            &scenario,
            &mut config,
            &run_dir,
            &root,
            sim_port,
        )?)
    } else {
        None
    };
    effective(&config)?;
    let config_path = run_dir.join("config.toml");
    std::fs::write(&config_path, config.to_toml_string())?;
    let scenario_path = opts.scenario.canonicalize()?;
    let common = vec![
        "--config".to_string(),
        config_path.display().to_string(),
        "--scenario".to_string(),
        scenario_path.display().to_string(),
        "--namespace".to_string(),
        namespace.clone(),
    ];

    let bus = Bus::open(&namespace, "supervisor")?;
    let _ = bus.cleanup_dead_nodes();
    let mut commands = bus.publisher::<SupervisorCommand>()?;
    // Every input is drained on the supervisor's tick, polled, so no publisher spends a
    // wake-up on this loop; the observer pairs each sample with the ground truth published
    // last before it (`truth_before`), not with the newest at the drain.
    let lossless = |n| SubscriberOptions::lossless(n).polled();
    let latest = SubscriberOptions::latest().polled();
    let truth_sub: Subscriber<GroundTruth> = bus.subscriber(lossless(TRUTH_KEPT))?;
    let reference_sub: Subscriber<VelocityReference> = bus.subscriber(lossless(64))?;
    let estimate_sub: Subscriber<CarrierEstimate> = bus.subscriber(lossless(64))?;
    let state_sub: Subscriber<FollowerState> = bus.subscriber(latest)?;
    let status_sub: Subscriber<AutopilotStatus> = bus.subscriber(latest)?;
    let command_sub: Subscriber<RateThrustCommand> = bus.subscriber(lossless(64))?;
    let marker_sub: Subscriber<MarkerMeasurement> = bus.subscriber(lossless(16))?;

    let sp = &config.supervisor;
    let mut procs = ProcessSet::new(
        &run_dir,
        RestartPolicy {
            backoff: Duration::from_secs_f64(sp.restart_backoff_s),
            backoff_max: Duration::from_secs_f64(sp.restart_backoff_max_s),
            limit: sp.restart_limit,
        },
    )?;
    let bin = binary_dir()?;
    let render = scenario.camera.model == CameraKind::Render;
    let mut graph = graph::sitl_processes(render);
    if opts.viewer.is_some() {
        graph.push(graph::VIEWER);
    }

    let mut truth = Latest::<GroundTruth>::default();
    // the ground truth of the last drains, oldest first, for `truth_before`
    let mut recent_truth: VecDeque<GroundTruth> = VecDeque::with_capacity(TRUTH_KEPT);
    // publish time of the last command seen in control (setpoint gaps: the commands' own stamps)
    let mut last_command_ns: u64 = 0;
    // The one supervisor loop (freshness, readiness, policy); this function adds the process
    // management, the faults and the observer around it.
    let mut supervisor = Supervisor::new(config.supervisor.clone(), config.inputs.clone(), &graph);
    let mut observer = LandingObserver::new(scenario.duration_s, 1.0 / config.estimator.rate_hz);
    let mut setpoint_gap_max_s: f64 = 0.0;
    let mut samples_rejected: u64 = 0;
    let mut events_log: Vec<String> = Vec::new();
    let publish_decision = |commands: &mut remora_bus::Publisher<SupervisorCommand>,
                            supervisor: &Supervisor|
     -> anyhow::Result<()> {
        commands.publish(supervisor.command(now_ns()))?;
        Ok(())
    };

    // Drains every subscription into the latest values, feeding the observer.
    macro_rules! drain {
        () => {{
            let now = now_ns();
            truth_sub.drain(|r| {
                let t = r.sample;
                if t.validate().is_err() {
                    samples_rejected += 1;
                    return;
                }
                observer.ground_truth(&t);
                truth.set(t, now);
                if recent_truth.len() == TRUTH_KEPT {
                    recent_truth.pop_front();
                }
                recent_truth.push_back(t);
            })?;
            reference_sub.drain(|r| {
                let v = r.sample;
                if !supervisor.receive(Sample::VelocityReference(v), now) {
                    return;
                }
                if let Some(t) = truth_before(&recent_truth, v.header.publish_ns)
                    && supervisor.policy().phase() != Phase::Engaging
                {
                    observer.velocity_reference(&v, t);
                }
            })?;
            estimate_sub.drain(|r| {
                let e = r.sample;
                if !supervisor.receive(Sample::CarrierEstimate(e), now) {
                    return;
                }
                if let Some(t) = truth_before(&recent_truth, e.header.publish_ns) {
                    observer.carrier_estimate(&e, t);
                }
            })?;
            command_sub.drain(|r| {
                let c = r.sample;
                let in_control = matches!(
                    supervisor.policy().phase(),
                    Phase::InControl | Phase::Holding | Phase::Aborting | Phase::Acquiring
                );
                if !supervisor.receive(Sample::RateThrust(c), now) {
                    return;
                }
                let at_ns = c.header.publish_ns;
                if in_control && last_command_ns > 0 {
                    setpoint_gap_max_s =
                        setpoint_gap_max_s.max(at_ns.saturating_sub(last_command_ns) as f64 * 1e-9);
                }
                last_command_ns = last_command_ns.max(at_ns);
                observer.body_rate_command(Vec3::from(c.body_rate_flu_rad_s).norm());
            })?;
            marker_sub.drain(|r| {
                supervisor.receive(Sample::Marker(r.sample), now);
            })?;
            if let Some(r) = state_sub.latest()? {
                supervisor.receive(Sample::FollowerState(r.sample), now);
            }
            if let Some(r) = status_sub.latest()? {
                supervisor.receive(Sample::AutopilotStatus(r.sample), now);
            }
        }};
    }

    // Start in dependency order, each ready before the next.
    let started_at = Instant::now();
    for p in &graph {
        let spec = match &ardupilot {
            Some(a) if p.name == "sim" => a.world_spec(
                &bin,
                &common,
                if config.sitl.realtime {
                    p.realtime_priority
                } else {
                    0
                },
            ),
            _ => child_spec(p, &bin, &common, config.sitl.realtime),
        };
        let pid = procs.start(spec)?;
        eprintln!("remora sitl: starting {:<10} pid {pid}", p.name);
        let deadline = Instant::now() + Duration::from_secs_f64(sp.ready_timeout_s);
        loop {
            publish_decision(&mut commands, &supervisor)?;
            drain!();
            let ready = match p.ready_topic() {
                None if p.name == graph::VIEWER.name => viewer_accepts(&config.viewer.listen),
                None => !flight_logs(&run_dir).is_empty(),
                Some(topic) => match output_seen(topic, &truth, &supervisor) {
                    Some((count, _)) => count > 0,
                    // Frames are not subscribed here: alive for a second is ready.
                    None => {
                        Instant::now()
                            > deadline - Duration::from_secs_f64(sp.ready_timeout_s - 1.0)
                    }
                },
            };
            for e in procs.poll(Instant::now()) {
                if let Event::Exited { name, status, .. } = e {
                    procs.stop_all(Duration::from_secs(2));
                    bail!(
                        "{name} exited during startup ({status}); see {}",
                        procs.log_path(&name).display()
                    );
                }
            }
            if ready {
                eprintln!(
                    "remora sitl: {:<10} ready after {:.2} s",
                    p.name,
                    started_at.elapsed().as_secs_f64()
                );
                break;
            }
            if Instant::now() > deadline {
                procs.stop_all(Duration::from_secs(2));
                bail!(
                    "{} not ready after {} s (no sample on {:?}); see {}",
                    p.name,
                    sp.ready_timeout_s,
                    p.outputs.first(),
                    procs.log_path(p.name).display()
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    eprintln!(
        "remora sitl: graph ready ({} processes), requesting offboard",
        graph.len()
    );
    // The scheduling each process got (SCHED_FIFO priority or normal), for the report.
    let mut realtime = serde_json::Map::new();
    for p in &graph {
        let got = procs.pid(p.name).and_then(realtime_priority_of);
        let wanted = config.sitl.realtime && p.realtime_priority > 0;
        if wanted && got != Some(p.realtime_priority) {
            eprintln!(
                "remora sitl: warning: {} runs normally scheduled (SCHED_FIFO {} refused: \
                 needs root or CAP_SYS_NICE; sitl.realtime = false silences this)",
                p.name, p.realtime_priority
            );
        }
        realtime.insert(p.name.to_string(), json!(got));
    }

    let waitset = WaitSet::new()?;
    let mut waiter = waitset.waiter();
    let tick = waiter.every(Duration::from_secs_f64(1.0 / sp.rate_hz))?;
    let mut fault_done = vec![false; scenario.faults.len()];
    let mut stalled = vec![false; scenario.faults.len()];
    let mut end_at: Option<Instant> = None;
    let watchdog = Instant::now() + Duration::from_secs_f64(scenario.duration_s + 30.0);
    let mut interrupted = false;
    let mut last_phase = supervisor.policy().phase();
    let mut silent_processes: Vec<&str> = Vec::new();
    // Height above the deck (true) when a hold or abort began, and the lowest since.
    let mut held_from: Option<(f64, f64)> = None;
    let mut max_descent_while_held_m: f64 = 0.0;
    let mut last_command_world_s: f64 = 0.0;
    let mut procstat = crate::procstat::ProcSampler::new(); // CPU/memory of the flight
    loop {
        let wake = waiter.wait()?;
        if wake.shutdown_requested() {
            interrupted = true;
            break;
        }
        drain!();
        if !wake.fired(tick) {
            continue;
        }
        let now = now_ns();
        let world_s = truth.value.map_or(0.0, |t| t.sim_time_s);
        supervisor.step(now, procs.any_given_up());
        let policy = supervisor.policy().clone();
        publish_decision(&mut commands, &supervisor)?;
        procstat.sample_summary(&procs.summary());
        let command_at_ns = supervisor.last_arrival_ns(remora_msgs::TOPIC_RATE_THRUST);
        if command_at_ns + 50_000_000 >= now {
            last_command_world_s = world_s;
        }
        if let Some(t) = truth.value {
            let h = t.follower_position_enu_m[2] - t.carrier_position_enu_m[2];
            if matches!(
                policy.phase(),
                Phase::Holding | Phase::Aborting | Phase::HandedBack | Phase::Acquiring
            ) && !observer.has_contact()
            {
                let (start, low) = held_from.get_or_insert((h, h));
                *low = low.min(h);
                max_descent_while_held_m = max_descent_while_held_m.max(*start - *low);
            } else {
                held_from = None;
            }
        }
        if policy.phase() != last_phase {
            let line = format!(
                "t {world_s:.2} s: {:?} -> {:?} ({:?})",
                last_phase,
                policy.phase(),
                policy.reason()
            );
            eprintln!("remora sitl: {line}");
            events_log.push(line);
            last_phase = policy.phase();
        }
        for e in procs.poll(Instant::now()) {
            let line = format!("t {world_s:.2} s: {e:?}");
            eprintln!("remora sitl: {line}");
            events_log.push(line);
        }
        // A gap still open is a gap too (the drain above only sees gaps that ended).
        if matches!(
            policy.phase(),
            Phase::InControl | Phase::Holding | Phase::Aborting | Phase::Acquiring
        ) && last_command_ns > 0
        {
            setpoint_gap_max_s =
                setpoint_gap_max_s.max(now.saturating_sub(last_command_ns) as f64 * 1e-9);
        }
        // Liveness by sample age: a process alive but silent (stalled, wedged) is reported once
        // per silence; the policy already treats its stale output as absent.
        let last_output_ns = graph.iter().filter_map(|p| {
            let (_, at_ns) = output_seen(p.ready_topic()?, &truth, &supervisor)?;
            Some((p.name, at_ns))
        });
        for (name, at_ns) in last_output_ns {
            let silent = now.saturating_sub(at_ns) as f64 * 1e-9 > sp.liveness_timeout_s;
            if silent != silent_processes.contains(&name) {
                let line = if silent {
                    silent_processes.push(name);
                    format!(
                        "t {world_s:.2} s: {name} silent for more than {} s",
                        sp.liveness_timeout_s
                    )
                } else {
                    silent_processes.retain(|n| *n != name);
                    format!("t {world_s:.2} s: {name} publishing again")
                };
                eprintln!("remora sitl: {line}");
                events_log.push(line);
            }
        }
        // Faults, on the world clock (which starts when offboard engages).
        if world_s > 0.0 {
            for (i, f) in scenario.faults.iter().enumerate() {
                let Some(name) = f.process.as_deref() else {
                    continue;
                };
                match f.kind {
                    FaultKind::Kill if !fault_done[i] && world_s >= f.at_s => {
                        fault_done[i] = true;
                        let r = procs.signal(name, libc::SIGKILL);
                        let line = format!("t {world_s:.2} s: fault kill {name}: {r:?}");
                        eprintln!("remora sitl: {line}");
                        events_log.push(line);
                    }
                    FaultKind::Stall => {
                        let active = f.active_at(world_s);
                        if active && !stalled[i] && !fault_done[i] {
                            stalled[i] = true;
                            let _ = procs.signal(name, libc::SIGSTOP);
                            events_log.push(format!("t {world_s:.2} s: fault stall {name}"));
                        } else if !active && stalled[i] {
                            stalled[i] = false;
                            fault_done[i] = true;
                            let _ = procs.signal(name, libc::SIGCONT);
                            events_log.push(format!("t {world_s:.2} s: fault stall {name} ends"));
                        }
                    }
                    _ => {}
                }
            }
        }
        if policy.phase() == Phase::HandedBack && end_at.is_none() {
            observer.aborted(world_s, policy.reason().map(|r| r.name()));
            end_at = Some(Instant::now() + Duration::from_secs(2));
        }
        if observer.has_contact() && end_at.is_none() {
            end_at = Some(Instant::now() + Duration::from_millis(500));
        }
        if world_s > scenario.duration_s && end_at.is_none() {
            end_at = Some(Instant::now());
        }
        if end_at.is_some_and(|t| Instant::now() >= t) || Instant::now() > watchdog {
            break;
        }
    }
    if interrupted {
        eprintln!("remora sitl: interrupted: handing back to the autopilot");
    }
    // Hand back if still in control, then stop the graph.
    supervisor.shut_down(now_ns());
    let policy = supervisor.policy().clone();
    let until = Instant::now() + Duration::from_millis(500);
    while Instant::now() < until {
        publish_decision(&mut commands, &supervisor)?;
        std::thread::sleep(Duration::from_millis(50));
    }
    let processes: Vec<_> = procs
        .summary()
        .into_iter()
        .map(|(name, pid, restarts, given_up)| json!({"name": name, "pid": pid, "restarts": restarts, "given_up": given_up}))
        .collect();
    procs.stop_all(Duration::from_secs(3));
    drop(waiter);

    observer.go_arounds(supervisor.policy().go_arounds());
    let metrics = observer.finish(scenario.seed);
    let success = metrics.success;
    let outcome = metrics.outcome;
    let report = CampaignReport::new(
        &scenario.name,
        scenario.seed,
        std::slice::from_ref(&metrics),
    );
    let mut counts = BTreeMap::new();
    for topic in remora_msgs::ALL_TOPICS {
        if let Some((count, _)) = output_seen(topic, &truth, &supervisor) {
            counts.insert(topic, count);
        }
    }
    let samples_rejected = samples_rejected + supervisor.rejected();
    let mut extra = json!({
        "outcome": outcome,
        "setpoint_gap_max_s": setpoint_gap_max_s,
        "samples_rejected": samples_rejected,
        "sitl": {
            "namespace": namespace,
            "run_dir": run_dir,
            "flight_logs": flight_logs(&run_dir),
            "processes": processes,
            "policy_reason": policy.reason().map(|r| format!("{r:?}")),
            "holds": policy.holds(),
            "events": events_log,
            "samples_seen": counts,
            "last_command_world_s": last_command_world_s,
            "max_descent_while_held_m": max_descent_while_held_m,
            "interrupted": interrupted,
            "realtime_requested": config.sitl.realtime,
            "realtime_priority": realtime,
        }
    });
    crate::latency::add_to_sitl_report(&mut extra, &flight_logs(&run_dir), &procstat, &graph);
    if let (Some(a), Some(o)) = (ardupilot, extra.as_object_mut()) {
        o.insert("ardupilot".into(), a.finish());
    }
    Ok(SitlResult {
        report,
        extra,
        success,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth_at(publish_ns: u64) -> GroundTruth {
        let body = remora_msgs::BodyTruth::at_rest(Vec3::zeros());
        let mut t = GroundTruth::new(
            remora_msgs::Header::stamped(publish_ns, 0),
            1.0,
            &body,
            &body,
            0.25,
            true,
            remora_msgs::Contact::None,
        );
        t.header.publish_ns = publish_ns;
        t
    }

    #[test]
    fn a_sample_is_paired_with_the_truth_published_last_before_it() {
        let recent: VecDeque<GroundTruth> = [10, 20, 30].into_iter().map(truth_at).collect();
        let at = |ns| truth_before(&recent, ns).map(|t| t.header.publish_ns);
        assert_eq!(at(25), Some(20), "not the newest of the drain (30)");
        assert_eq!(at(30), Some(30));
        assert_eq!(at(99), Some(30));
        assert_eq!(
            at(9),
            None,
            "older than every kept truth: no pairing, not a wrong one"
        );
    }
}
