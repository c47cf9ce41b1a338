//! `remora sitl --autopilot ardupilot`: ArduCopter SITL as the Follower's autopilot, its ship
//! (`SIM_SHIP_*`) as the Carrier.
//!
//! Before the graph starts, [`start`] runs `arducopter` from a scratch folder (`<run
//! dir>/ardupilot/`) with every serial port a UDP client of 127.0.0.1 — SERIAL0 the bridge's
//! link, SERIAL1 this module's setup link, SERIAL2 the world process's link — sets the ship's
//! parameters from the scenario's circle, waits for the EKF, arms in GUIDED, takes off to the
//! scenario's start height (`follower.position.z − carrier.center.z`, above the ship's start)
//! with ArduCopter's own MAV_CMD_NAV_TAKEOFF, switches to BRAKE (position hold without sticks) and reads the hover thrust
//! ArduCopter learned (`MOT_THST_HOVER`), which becomes `mavlink.hover_thrust`. Then the graph
//! starts with `remora-ardupilot-world` in the simulator's slot, and the supervisor requests
//! offboard (the bridge: GUIDED) as in any flight. During the flight a thread reads the setup
//! link and records ArduPilot's mode changes, arming and STATUSTEXTs for the report.
//!
//! ArduPilot's source binds its RC-input socket (UDP 5501, `AP_RCProtocol_UDP`) to 0.0.0.0 with
//! no option to change it: `arducopter` runs with an `LD_PRELOAD` shim
//! (`ardupilot-loopback-bind.c`, compiled with `cc` into the scratch folder) that turns every
//! wildcard bind into a loopback bind, so nothing the SITL starts listens beyond this host.

use anyhow::{Context, Result, anyhow, bail};
use remora_config::{Config, Scenario};
use remora_mavlink::encode::ardupilot::{BRAKE, GUIDED, LAND, LOITER};
use remora_mavlink::mavlink::dialects::common::{
    MavCmd, MavModeFlag, MavParamType, PARAM_REQUEST_READ_DATA, PARAM_SET_DATA,
};
use remora_mavlink::{AutopilotKind, Link, MavMessage, MavlinkParams};
use remora_mavlink_service::ardupilot_world::ShipParams;
use remora_supervisor::process::ChildSpec;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The project's parameter file for ArduCopter SITL (loaded with `--defaults`).
pub const PARAMETERS: &str = include_str!("../ardupilot-sitl.parm");

/// The `LD_PRELOAD` shim's source: bind(2) to the wildcard address → the loopback address.
const LOOPBACK_BIND_C: &str = include_str!("../ardupilot-loopback-bind.c");

/// Compiles the loopback-bind shim into `dir` with `$CC` (default `cc`); its path.
fn loopback_bind_shim(dir: &Path) -> Result<PathBuf> {
    let source = dir.join("loopback-bind.c");
    let shim = dir.join("loopback-bind.so");
    std::fs::write(&source, LOOPBACK_BIND_C)?;
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".to_string());
    let out = Command::new(&cc)
        .args(["-shared", "-fPIC", "-O2", "-o"])
        .arg(&shim)
        .arg(&source)
        .arg("-ldl")
        .output()
        .with_context(|| {
            format!(
                "compiling the loopback-bind shim with {cc:?} (a C compiler is needed to keep \
                 ArduPilot's sockets on loopback; set CC)"
            )
        })?;
    if !out.status.success() {
        bail!(
            "compiling the loopback-bind shim with {cc:?} failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(shim)
}
/// The SITL home's latitude, longitude (deg) and altitude (m): ArduPilot's CMAC field.
pub const HOME: &str = "-35.363262,149.165237,584";

/// `arducopter --home LAT,LON,ALT,HEADING`: the Follower starts facing the scenario's
/// `follower.yaw` (ENU, rad, 0 = east), as compass heading (deg, 0 = north, clockwise).
pub fn home_with_heading(follower_yaw_enu_rad: f64) -> String {
    let heading = (90.0 - follower_yaw_enu_rad.to_degrees()).rem_euclid(360.0);
    format!("{HOME},{heading}")
}
/// How long ArduCopter may take to arm (its EKF needs ≈ 40 s for a position estimate), s.
const ARM_TIMEOUT_S: f64 = 150.0;
const TAKEOFF_TIMEOUT_S: f64 = 30.0;
/// Hover after the takeoff before reading the learned hover thrust, s.
const SETTLE_S: f64 = 3.0;

/// A running ArduCopter SITL.
pub struct ArdupilotSitl {
    child: Child,
    monitor: Option<std::thread::JoinHandle<()>>,
    stop: Arc<AtomicBool>,
    events: Arc<Mutex<Vec<String>>>,
    world_port: u16,
    home: String,
    ship: ShipParams,
    summary: serde_json::Value,
    started: Instant,
}

/// The ArduCopter SITL binary: what `scripts/ardupilot-sitl` prints (env, ../shared, a source
/// build), with its error when it has none.
pub fn binary(repo_root: &Path) -> Result<PathBuf> {
    let script = repo_root.join("scripts/ardupilot-sitl");
    let out = Command::new(&script)
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("running {}", script.display()))?;
    if !out.status.success() {
        bail!("{}", String::from_utf8_lossy(&out.stderr).trim());
    }
    Ok(PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
}

fn free_udp_port() -> Result<u16> {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").context("finding a free UDP port")?;
    Ok(s.local_addr()?.port())
}

fn param_set(name: &str, value: f32) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// COMMAND_LONG to ArduCopter (system 1, component 1: the defaults' target).
fn command(cmd: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(remora_mavlink::encode::command_long(
        cmd,
        p,
        &MavlinkParams::default(),
        0,
    ))
}

fn set_mode(mode: u32) -> MavMessage {
    command(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, mode as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

fn mode_name(mode: u32) -> String {
    match mode {
        GUIDED => "GUIDED".into(),
        LOITER => "LOITER".into(),
        LAND => "LAND".into(),
        BRAKE => "BRAKE".into(),
        0 => "STABILIZE".into(),
        2 => "ALT_HOLD".into(),
        other => format!("mode {other}"),
    }
}

/// The setup link with the last STATUSTEXTs (for error messages).
struct Setup {
    link: Link,
    texts: Vec<String>,
    started: Instant,
}

impl Setup {
    /// Receives until `pred` returns a value or `timeout_s` passes, calling `act` at once and
    /// every `every_s`.
    fn until<T>(
        &mut self,
        timeout_s: f64,
        every_s: f64,
        mut act: impl FnMut(&Link) -> Result<()>,
        mut pred: impl FnMut(&MavMessage) -> Option<T>,
    ) -> Result<Option<T>> {
        let deadline = Instant::now() + Duration::from_secs_f64(timeout_s);
        let mut next = Instant::now();
        while Instant::now() < deadline {
            if Instant::now() >= next {
                act(&self.link)?;
                next = Instant::now() + Duration::from_secs_f64(every_s);
            }
            let Some((h, m)) = self.link.recv().map_err(|e| anyhow!("{e}"))? else {
                continue;
            };
            if h.system_id != 1 || h.component_id != 1 {
                continue;
            }
            if let MavMessage::STATUSTEXT(t) = &m {
                let text = t
                    .text
                    .to_str()
                    .unwrap_or("?")
                    .trim_end_matches('\0')
                    .to_string();
                eprintln!(
                    "remora sitl: ardupilot {:5.1} s: {text}",
                    self.started.elapsed().as_secs_f64()
                );
                self.texts.push(text);
                if self.texts.len() > 8 {
                    self.texts.remove(0);
                }
            }
            if let Some(v) = pred(&m) {
                return Ok(Some(v));
            }
        }
        Ok(None)
    }

    fn last_texts(&self) -> String {
        if self.texts.is_empty() {
            "no STATUSTEXT".into()
        } else {
            self.texts.join(" | ")
        }
    }

    fn set_param(&mut self, name: &'static str, value: f32) -> Result<()> {
        let got = self.until(
            10.0,
            0.5,
            |l| l.send(&param_set(name, value)).map_err(|e| anyhow!("{e}")),
            |m| match m {
                MavMessage::PARAM_VALUE(p)
                    if p.param_id.to_str().is_ok_and(|n| n == name)
                        && (p.param_value - value).abs() <= 1e-4 * value.abs().max(1.0) =>
                {
                    Some(())
                }
                _ => None,
            },
        )?;
        got.ok_or_else(|| anyhow!("ArduPilot did not accept {name} = {value} within 10 s"))
    }

    fn read_param(&mut self, name: &'static str) -> Result<f32> {
        let got = self.until(
            10.0,
            0.5,
            |l| {
                l.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                    param_index: -1,
                    target_system: 1,
                    target_component: 1,
                    param_id: name.into(),
                }))
                .map_err(|e| anyhow!("{e}"))
            },
            |m| match m {
                MavMessage::PARAM_VALUE(p) if p.param_id.to_str().is_ok_and(|n| n == name) => {
                    Some(p.param_value)
                }
                _ => None,
            },
        )?;
        got.ok_or_else(|| anyhow!("ArduPilot did not report {name} within 10 s"))
    }
}

fn armed_in(m: &MavMessage) -> Option<(bool, u32)> {
    match m {
        MavMessage::HEARTBEAT(h) => Some((
            h.base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
            h.custom_mode,
        )),
        _ => None,
    }
}

/// What ArduCopter SITL flies for `scenario`: its ship and the takeoff height above the deck, m.
/// Pure: the scenario's errors, before anything starts.
fn plan(scenario: &Scenario) -> Result<(ShipParams, f64)> {
    let ship = ShipParams::of_scenario(scenario).map_err(|e| anyhow!("{e}"))?;
    let deck_z = scenario.carrier.center.map_or(0.0, |c| c[2]);
    let height = scenario.follower.position[2] - deck_z;
    if !(0.5..=20.0).contains(&height) {
        bail!(
            "follower.position z − carrier.center z: the start height above the deck must be in \
             [0.5, 20] m for ArduPilot's takeoff (got {height})"
        );
    }
    Ok((ship, height))
}

/// Checks that ArduCopter SITL can fly `scenario` and sets what is known before it starts
/// (`mavlink.autopilot = "ardupilot"`), so that the caller validates the effective
/// configuration before any process starts; [`start`] adds only the learned hover thrust.
pub fn configure(scenario: &Scenario, config: &mut Config) -> Result<()> {
    plan(scenario)?;
    config.mavlink.autopilot = AutopilotKind::Ardupilot;
    Ok(())
}

/// Starts ArduCopter SITL for `scenario`, flies it to the start and sets `config`'s
/// `mavlink.hover_thrust` to the hover thrust it learned ([`configure`] set the rest).
/// ArduPilot's SERIAL0 sends to 127.0.0.1:`autopilot_port` (the bridge's port, or a link
/// proxy's).
pub fn start(
    scenario: &Scenario,
    config: &mut Config,
    run_dir: &Path,
    repo_root: &Path,
    autopilot_port: u16,
) -> Result<ArdupilotSitl> {
    let (ship, height) = plan(scenario)?;
    let binary = binary(repo_root)?;
    let scratch = run_dir.join("ardupilot");
    if scratch.exists() {
        std::fs::remove_dir_all(&scratch)
            .with_context(|| format!("cleaning {}", scratch.display()))?;
    }
    std::fs::create_dir_all(&scratch)?;
    let parm = scratch.join("remora.parm");
    std::fs::write(&parm, PARAMETERS)?;
    let (setup_port, world_port) = (free_udp_port()?, free_udp_port()?);
    let log = std::fs::File::create(run_dir.join("arducopter.log"))?;
    let args = [
        "--model".to_string(),
        "+".into(),
        "--speedup".into(),
        "1".into(),
        "--home".into(),
        home_with_heading(scenario.follower.yaw),
        "--defaults".into(),
        parm.display().to_string(),
        "-I0".into(),
        "--serial0".into(),
        format!("udpclient:127.0.0.1:{autopilot_port}"),
        "--serial1".into(),
        format!("udpclient:127.0.0.1:{setup_port}"),
        "--serial2".into(),
        format!("udpclient:127.0.0.1:{world_port}"),
    ];
    let setup_params = MavlinkParams {
        endpoint: format!("udpin:127.0.0.1:{setup_port}"),
        system_id: 255,
        component_id: 190,
        ..MavlinkParams::default()
    };
    let link = Link::open(&setup_params).map_err(|e| anyhow!("setup link: {e}"))?;
    let shim = loopback_bind_shim(&scratch)?;
    let child = Command::new(&binary)
        .args(&args)
        .env("LD_PRELOAD", &shim)
        .current_dir(&scratch)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .spawn()
        .with_context(|| format!("starting {}", binary.display()))?;
    eprintln!(
        "remora sitl: ardupilot: {} pid {} ({})",
        binary.display(),
        child.id(),
        args.join(" ")
    );
    let started = Instant::now();
    let mut sitl = ArdupilotSitl {
        child,
        monitor: None,
        stop: Arc::new(AtomicBool::new(false)),
        events: Arc::new(Mutex::new(Vec::new())),
        world_port,
        home: home_with_heading(scenario.follower.yaw),
        ship,
        summary: json!({}),
        started,
    };
    let mut s = Setup {
        link,
        texts: Vec::new(),
        started,
    };

    s.until(30.0, 1.0, |_| Ok(()), armed_in)?.ok_or_else(|| {
        anyhow!("no heartbeat from ArduCopter SITL within 30 s; see arducopter.log")
    })?;
    for (name, value) in [
        ("SIM_SHIP_ENABLE", 0.0),
        ("SIM_SHIP_SPEED", ship.speed_m_s as f32),
        ("SIM_SHIP_PSIZE", ship.path_diameter_m as f32),
        ("SIM_SHIP_DSIZE", ship.deck_radius_m as f32),
        ("GUID_OPTIONS", 8.0),
    ] {
        s.set_param(name, value)?;
    }
    // The setup link's own stream: LOCAL_POSITION_NED for the takeoff.
    let interval = |l: &Link| {
        l.send(&MavMessage::COMMAND_LONG(
            remora_mavlink::encode::message_interval(32, 10.0, &setup_params)
                .map_err(|e| anyhow!("{e}"))?,
        ))
        .map_err(|e| anyhow!("{e}"))
    };
    interval(&s.link)?;

    // Arm in GUIDED: refused until the EKF has a position estimate.
    let armed = s.until(
        ARM_TIMEOUT_S,
        1.0,
        |l| {
            l.send(&set_mode(GUIDED)).map_err(|e| anyhow!("{e}"))?;
            l.send(&command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ))
            .map_err(|e| anyhow!("{e}"))
        },
        |m| armed_in(m).filter(|(a, mode)| *a && *mode == GUIDED),
    )?;
    if armed.is_none() {
        bail!(
            "ArduCopter did not arm in GUIDED within {ARM_TIMEOUT_S} s (last: {})",
            s.last_texts()
        );
    }
    let arm_s = started.elapsed().as_secs_f64();
    eprintln!("remora sitl: ardupilot: armed after {arm_s:.1} s, taking off to {height} m");
    let took_off = s.until(
        TAKEOFF_TIMEOUT_S,
        3.0,
        |l| {
            interval(l)?;
            l.send(&command(
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, height as f32],
            ))
            .map_err(|e| anyhow!("{e}"))
        },
        |m| match m {
            MavMessage::LOCAL_POSITION_NED(p) if f64::from(-p.z) >= height - 0.1 => Some(()),
            MavMessage::HEARTBEAT(h)
                if !h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED) =>
            {
                Some(())
            }
            _ => None,
        },
    )?;
    if took_off.is_none() {
        bail!(
            "ArduCopter did not reach {height} m within {TAKEOFF_TIMEOUT_S} s (last: {})",
            s.last_texts()
        );
    }
    let loiter = s.until(
        10.0,
        0.5,
        |l| l.send(&set_mode(BRAKE)).map_err(|e| anyhow!("{e}")),
        |m| armed_in(m).filter(|(a, mode)| *a && *mode == BRAKE),
    )?;
    if loiter.is_none() {
        bail!(
            "ArduCopter did not switch to BRAKE (armed) after the takeoff (last: {})",
            s.last_texts()
        );
    }
    let takeoff_s = started.elapsed().as_secs_f64() - arm_s;
    s.until(SETTLE_S, 1.0, |_| Ok(()), |_| None::<()>)?;
    let hover = f64::from(s.read_param("MOT_THST_HOVER")?);
    if !(0.1..=0.9).contains(&hover) {
        bail!("ArduCopter's learned MOT_THST_HOVER = {hover} is outside [0.1, 0.9]");
    }
    eprintln!(
        "remora sitl: ardupilot: in BRAKE at {height} m after {:.1} s; learned hover thrust \
         MOT_THST_HOVER = {hover:.4}",
        started.elapsed().as_secs_f64()
    );
    config.mavlink.hover_thrust = hover;
    sitl.summary = json!({
        "binary": binary,
        "arm_wait_s": arm_s,
        "takeoff_s": takeoff_s,
        "ready_s": started.elapsed().as_secs_f64(),
        "hover_thrust": hover,
        "start_height_m": height,
        "ship": {
            "speed_m_s": ship.speed_m_s,
            "path_diameter_m": ship.path_diameter_m,
            "deck_radius_m": ship.deck_radius_m,
        },
    });
    sitl.monitor = Some(spawn_monitor(
        s,
        Arc::clone(&sitl.stop),
        Arc::clone(&sitl.events),
    )?);
    Ok(sitl)
}

/// Records ArduPilot's mode and arming changes and STATUSTEXTs, with seconds since its start.
fn spawn_monitor(
    mut s: Setup,
    stop: Arc<AtomicBool>,
    events: Arc<Mutex<Vec<String>>>,
) -> Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name("ardupilot-monitor".into())
        .spawn(move || {
            let mut last: Option<(bool, u32)> = None;
            let mut texts_seen = s.texts.len();
            while !stop.load(Ordering::Relaxed) {
                let got = s.until(0.2, 1e9, |_| Ok(()), armed_in);
                let t = s.started.elapsed().as_secs_f64();
                let mut ev = events.lock().unwrap_or_else(|p| p.into_inner());
                for text in s.texts.iter().skip(texts_seen.min(s.texts.len())) {
                    ev.push(format!("t {t:.2} s: {text}"));
                }
                texts_seen = s.texts.len();
                if let Ok(Some(now)) = got
                    && last != Some(now)
                {
                    ev.push(format!(
                        "t {t:.2} s: {} {}",
                        if now.0 { "armed" } else { "disarmed" },
                        mode_name(now.1)
                    ));
                    last = Some(now);
                }
            }
        })
        .context("spawning the ArduPilot monitor")
}

impl ArdupilotSitl {
    /// The world process in the simulator's slot of the graph.
    pub fn world_spec(&self, bin: &Path, common: &[String], realtime_priority: u8) -> ChildSpec {
        let mut args = common.to_vec();
        args.extend([
            "--link".to_string(),
            format!("udpin:127.0.0.1:{}", self.world_port),
            "--home".to_string(),
            self.home.clone(),
        ]);
        ChildSpec {
            name: "sim".to_string(),
            program: bin.join("remora-ardupilot-world"),
            args,
            restart: true,
            realtime_priority,
        }
    }

    /// The pid of `arducopter`.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Stops ArduCopter; the report's `ardupilot` object: start-up figures and what it did.
    pub fn finish(mut self) -> serde_json::Value {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(m) = self.monitor.take() {
            let _ = m.join();
        }
        self.kill();
        let events = self
            .events
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        let disarmed_by_ardupilot = events.iter().any(|e| e.contains("disarmed"));
        let mut v = self.summary.clone();
        if let Some(o) = v.as_object_mut() {
            o.insert("events".into(), json!(events));
            o.insert("disarmed".into(), json!(disarmed_by_ardupilot));
            o.insert(
                "wall_time_s".into(),
                json!(self.started.elapsed().as_secs_f64()),
            );
            o.insert("deck_radius_m".into(), json!(self.ship.deck_radius_m));
        }
        v
    }

    fn kill(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            // SAFETY-free: SIGTERM via the std API is SIGKILL; ArduCopter keeps nothing to flush
            // that remora needs (its scratch folder is per run).
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

impl Drop for ArdupilotSitl {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.kill();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_start_heading_is_the_scenario_yaw_as_a_compass_heading() {
        assert_eq!(home_with_heading(0.0), format!("{HOME},90"));
        assert_eq!(
            home_with_heading(std::f64::consts::FRAC_PI_2),
            format!("{HOME},0")
        );
        // West (ENU yaw π) is heading 270; south-east (−π/4) is 135.
        assert_eq!(
            home_with_heading(std::f64::consts::PI),
            format!("{HOME},270")
        );
        assert_eq!(
            home_with_heading(-std::f64::consts::FRAC_PI_4),
            format!("{HOME},135")
        );
    }
}
