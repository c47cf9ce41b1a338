//! remora-mavlink-bridge-test: the real [`Bridge`] and [`Link`] against a MAVLink endpoint, fed
//! by a scripted RateThrust command source instead of the graph, so that an independent peer
//! (pymavlink in `tests/mavlink/test_conformance.py`) can check what goes on the wire.
//!
//! | reads | writes |
//! |---|---|
//! | the endpoint (autopilot messages), the script (arguments) | the endpoint (bridge output); at exit one JSON line on stdout: counters, last autopilot status and Follower state |
//!
//! ```text
//! remora-mavlink-bridge-test --endpoint udpout:127.0.0.1:14600 --duration-s 4 \
//!     --command-hz 100 --rate-flu 0,0,0.5 --thrust-specific 9.81 --wish offboard
//! ```
//!
//! Script options (times from the start, s):
//! `--command-start-s`, `--command-stop-s`: commands are produced in [start, stop) at
//! `--command-hz`; `--rate-flu x,y,z` (rad/s, FLU), `--thrust-specific` (m/s²);
//! `--land-at-s`: commands from then on say land; `--nan-every N`: every N-th command has a NaN
//! roll rate; `--stale-by-s`: every command is stamped that much in the past.
//! Bridge options: `--wish standby|offboard|handback`, `--no-disarm-on-land`, `--config FILE`
//! (a TOML `MavlinkParams` table), `--key-file`, `--require-signing`, `--hover-thrust`.

use anyhow::{Context, Result, bail};
use remora_core::Vec3;
use remora_core::check::Checker;
use remora_mavlink::{
    Bridge, Decoded, Decoder, Link, MavMessage, MavlinkParams, RateThrustIn, SupervisorIn,
    SupervisorWish,
};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const USAGE: &str = "\
remora-mavlink-bridge-test: the real Bridge and Link on a MAVLink endpoint, fed by a script
usage: remora-mavlink-bridge-test [--endpoint EP] [--config FILE] [--duration-s S]
         [--command-hz HZ] [--command-start-s S] [--command-stop-s S] [--rate-flu X,Y,Z]
         [--thrust-specific A] [--land-at-s S] [--nan-every N] [--stale-by-s S]
         [--wish standby|offboard|handback] [--no-disarm-on-land] [--key-file FILE]
         [--require-signing] [--hover-thrust T] [--version] [--help]
  at exit one JSON line on stdout: counters, last autopilot status and Follower state";

const CLOCK_OFFSET_NS: u64 = 10_000_000_000;

struct Script {
    duration_s: f64,
    command_hz: f64,
    command_start_s: f64,
    command_stop_s: Option<f64>,
    rate_flu: Vec3,
    thrust_specific: f64,
    land_at_s: Option<f64>,
    nan_every: Option<u64>,
    stale_by_s: f64,
    supervisor: SupervisorIn,
}

fn parse_vec3(s: &str) -> Result<Vec3> {
    remora_core::math::parse_vec3(s).map_err(|e| anyhow::anyhow!("--rate-flu {e}"))
}

fn parse_args() -> Result<(MavlinkParams, Script)> {
    use lexopt::prelude::*;
    let mut params: Option<MavlinkParams> = None;
    let mut endpoint = None;
    let mut key_file: Option<PathBuf> = None;
    let mut require = false;
    let mut hover = None;
    let mut s = Script {
        duration_s: 5.0,
        command_hz: 100.0,
        command_start_s: 0.0,
        command_stop_s: None,
        rate_flu: Vec3::zeros(),
        thrust_specific: remora_core::GRAVITY_M_S2,
        land_at_s: None,
        nan_every: None,
        stale_by_s: 0.0,
        supervisor: SupervisorIn::default(),
    };
    let mut p = lexopt::Parser::from_env();
    while let Some(arg) = p.next()? {
        match arg {
            Long("endpoint") => endpoint = Some(p.value()?.string()?),
            Long("config") => {
                let path: PathBuf = p.value()?.into();
                let text = std::fs::read_to_string(&path)
                    .with_context(|| format!("cannot read {}", path.display()))?;
                params = Some(
                    toml::from_str(&text).with_context(|| format!("invalid {}", path.display()))?,
                );
            }
            Long("key-file") => key_file = Some(p.value()?.into()),
            Long("require-signing") => require = true,
            Long("hover-thrust") => hover = Some(p.value()?.parse()?),
            Long("duration-s") => s.duration_s = p.value()?.parse()?,
            Long("command-hz") => s.command_hz = p.value()?.parse()?,
            Long("command-start-s") => s.command_start_s = p.value()?.parse()?,
            Long("command-stop-s") => s.command_stop_s = Some(p.value()?.parse()?),
            Long("rate-flu") => s.rate_flu = parse_vec3(&p.value()?.string()?)?,
            Long("thrust-specific") => s.thrust_specific = p.value()?.parse()?,
            Long("land-at-s") => s.land_at_s = Some(p.value()?.parse()?),
            Long("nan-every") => s.nan_every = Some(p.value()?.parse()?),
            Long("stale-by-s") => s.stale_by_s = p.value()?.parse()?,
            Long("no-disarm-on-land") => s.supervisor.disarm_on_land = false,
            Long("wish") => {
                s.supervisor.wish = match p.value()?.string()?.as_str() {
                    "standby" => SupervisorWish::Standby,
                    "offboard" => SupervisorWish::Offboard,
                    "handback" => SupervisorWish::HandBack,
                    other => bail!("--wish must be standby, offboard or handback (got {other:?})"),
                }
            }
            Long("help") | Short('h') => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            Long("version") => {
                println!("remora-mavlink-bridge-test {}", env!("CARGO_PKG_VERSION"));
                std::process::exit(0);
            }
            _ => return Err(arg.unexpected().into()),
        }
    }
    let mut params = params.unwrap_or_default();
    if let Some(e) = endpoint {
        params.endpoint = e;
    }
    if key_file.is_some() {
        params.signing.key_file = key_file;
    }
    params.signing.require |= require;
    if let Some(h) = hover {
        params.hover_thrust = h;
    }
    let mut c = Checker::new();
    c.section("mavlink", |m| params.validate(m));
    c.finish().context("invalid bridge parameters")?;
    if !(s.command_hz > 0.0 && s.command_hz.is_finite()) {
        bail!("--command-hz must be > 0 (got {})", s.command_hz);
    }
    Ok((params, s))
}

fn main() -> Result<()> {
    let (params, script) = parse_args()?;
    let link = Arc::new(Link::open(&params).context("opening the autopilot link")?);
    let start = Instant::now();
    // The script's clock starts at CLOCK_OFFSET_NS (not 0) so that `--stale-by-s` stamps in the
    // past exist from the first command on.
    let now_ns = move || CLOCK_OFFSET_NS + start.elapsed().as_nanos() as u64;

    // Receive thread: decode, forward to the loop.
    let stop = Arc::new(AtomicBool::new(false));
    let (tx, rx) = mpsc::channel::<Decoded>();
    let receiver = {
        let (link, stop) = (Arc::clone(&link), Arc::clone(&stop));
        let mut decoder = Decoder::new(&params);
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                match link.recv() {
                    Ok(Some((header, msg))) => {
                        if let Some(d) = decoder.decode(&header, &msg, now_ns()) {
                            let _ = tx.send(d);
                        }
                    }
                    Ok(None) => {}
                    Err(e) => {
                        eprintln!("remora-mavlink-bridge-test: {e}");
                        std::thread::sleep(Duration::from_millis(10));
                    }
                }
            }
            (decoder.counters(), *decoder.status())
        })
    };

    let mut bridge = Bridge::new(params, now_ns());
    bridge.on_supervisor(script.supervisor);
    let send = |m: &MavMessage| {
        if let Err(e) = link.send(m) {
            eprintln!("remora-mavlink-bridge-test: {e}");
        }
    };
    let period_ns = (1e9 / script.command_hz) as u64;
    let s_to_ns = |s: f64| (s * 1e9) as u64;
    let t_ns = |s: f64| CLOCK_OFFSET_NS + s_to_ns(s);
    let end_ns = t_ns(script.duration_s);
    let cmd_start = t_ns(script.command_start_s);
    let cmd_stop = script.command_stop_s.map_or(u64::MAX, t_ns);
    let mut next_cmd_ns = cmd_start;
    let mut n_cmd: u64 = 0;
    let mut last_state = None;
    loop {
        let now = now_ns();
        if now >= end_ns {
            break;
        }
        while let Ok(d) = rx.try_recv() {
            match d {
                Decoded::Status(s) => bridge.on_status(&s),
                Decoded::CommandAck(a) => {
                    bridge.on_ack(&a);
                }
                Decoded::FollowerState(s) => last_state = Some(s),
                Decoded::CarrierTelemetry(_) | Decoded::Origin(_) => {}
            }
        }
        if now >= next_cmd_ns && now < cmd_stop {
            n_cmd += 1;
            let mut rate = script.rate_flu;
            if script
                .nan_every
                .is_some_and(|n| n > 0 && n_cmd.is_multiple_of(n))
            {
                rate.x = f64::NAN;
            }
            let cmd = RateThrustIn {
                stamp_ns: now.saturating_sub(s_to_ns(script.stale_by_s)),
                body_rate_flu: rate,
                thrust_specific: script.thrust_specific,
                land: script.land_at_s.is_some_and(|t| now >= t_ns(t)),
            };
            if let Some(m) = bridge.on_command(cmd, now) {
                send(&m);
            }
            next_cmd_ns += period_ns;
            if next_cmd_ns < now {
                next_cmd_ns = now + period_ns; // no bursts after a stall
            }
        }
        for m in bridge.tick(now) {
            send(&m);
        }
        let wake = next_cmd_ns.min(now + 5_000_000).min(end_ns);
        let now = now_ns();
        if wake > now {
            std::thread::sleep(Duration::from_nanos(wake - now));
        }
    }
    stop.store(true, Ordering::Relaxed);
    let (decode, status) = receiver
        .join()
        .map_err(|_| anyhow::anyhow!("receive thread panicked"))?;
    let report = serde_json::json!({
        "bridge": bridge.counters(),
        "link": link.counters(),
        "decode": decode,
        "status": {
            "armed": status.armed,
            "offboard_active": status.offboard_active,
            "heartbeat_seen": status.last_heartbeat_ns.is_some(),
        },
        "landing": bridge.landing(),
        "follower_state": last_state.map(|s| {
            let q = s.attitude.quaternion();
            serde_json::json!({
                "time_boot_ms": s.time_boot_ms,
                "source": format!("{:?}", s.source),
                "position_enu": [s.position_enu.x, s.position_enu.y, s.position_enu.z],
                "velocity_enu": [s.velocity_enu.x, s.velocity_enu.y, s.velocity_enu.z],
                "attitude_wxyz": [q.w, q.i, q.j, q.k],
                "body_rate_flu": [s.body_rate_flu.x, s.body_rate_flu.y, s.body_rate_flu.z],
            })
        }),
        "commands_generated": n_cmd,
    });
    println!("{report}");
    Ok(())
}
