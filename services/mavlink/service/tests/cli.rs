//! The `remora-mavlink` command line: `--version`, `--check-config`, a bad key named, a link
//! that cannot open, and a clean exit 0 on SIGTERM after the ready line.

use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_remora-mavlink");

fn config(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("remora-mavlink-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn version_and_check_config() {
    let out = Command::new(BIN).arg("--version").output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("remora-mavlink "));
    let out = Command::new(BIN).arg("--check-config").output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("configuration valid"));
}

#[test]
fn a_bad_key_or_value_is_refused_with_its_name() {
    let p = config("bad.toml", "[mavlink]\nhover_trust = 0.4\n");
    let out = Command::new(BIN).arg("--config").arg(&p).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("hover_trust"), "{err}");
    let p = config("range.toml", "[mavlink]\nsetpoint_timeout_s = 2.0\n");
    let out = Command::new(BIN).arg("--config").arg(&p).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("mavlink.setpoint_timeout_s"), "{err}");
}

#[test]
fn a_link_that_cannot_open_fails_with_a_message() {
    // Port in use: udpin on a bound port.
    let taken = UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let p = config(
        "busy.toml",
        &format!(
            "[vehicle]\nnamespace = \"cli-busy-{}\"\n[mavlink]\nendpoint = \"udpin:127.0.0.1:{port}\"\n",
            std::process::id()
        ),
    );
    let out = Command::new(BIN).arg("--config").arg(&p).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot open MAVLink endpoint"), "{err}");
}

#[test]
fn sigterm_after_ready_exits_zero_with_counters() {
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let p = config(
        "ok.toml",
        &format!(
            "[vehicle]\nnamespace = \"cli-term-{}\"\n[mavlink]\nendpoint = \"udpout:127.0.0.1:{port}\"\n",
            std::process::id()
        ),
    );
    let mut child = Command::new(BIN)
        .arg("--config")
        .arg(&p)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let ready = lines
        .by_ref()
        .map_while(Result::ok)
        .find(|l| l.contains(": ready"));
    assert!(ready.is_some(), "no ready line");
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let code = child.wait().unwrap();
    assert!(code.success(), "{code:?}: {rest:?}");
    assert!(
        rest.iter()
            .any(|l| l.starts_with("remora-mavlink: counters {")),
        "{rest:?}"
    );
    assert!(
        rest.iter().any(|l| l == "remora-mavlink: stopped"),
        "{rest:?}"
    );
}
