//! systemd readiness and liveness (`sd_notify(3)`), spoken directly: one datagram to the unix
//! socket named by `$NOTIFY_SOCKET` (a path, or `@name` for the abstract namespace). No
//! libsystemd. Outside systemd (no `$NOTIFY_SOCKET`) every call is a no-op, so the same binary
//! runs under the supervisor, in tests and as a `Type=notify` unit.
//!
//! ```no_run
//! let mut watchdog = remora_bus::sd_notify::Watchdog::from_env();
//! remora_bus::sd_notify::ready();            // at the service's `ready` line
//! loop {
//!     watchdog.kick();                       // every loop turn; sends at most every period/2
//!     # break;
//! }
//! ```

use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

/// Sends one notification (`"READY=1"`, `"WATCHDOG=1"`, `"STOPPING=1"`, `"STATUS=..."`).
/// Returns whether it was sent; `false` outside systemd or on a socket error (never fatal: a
/// service must not die because the notification socket is gone).
pub fn notify(state: &str) -> bool {
    let Some(path) = std::env::var_os("NOTIFY_SOCKET") else {
        return false;
    };
    let Ok(socket) = UnixDatagram::unbound() else {
        return false;
    };
    let path = path.to_string_lossy().into_owned();
    let sent = if let Some(name) = path.strip_prefix('@') {
        use std::os::linux::net::SocketAddrExt;
        std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes())
            .and_then(|addr| socket.send_to_addr(state.as_bytes(), &addr))
    } else {
        socket.send_to(state.as_bytes(), &path)
    };
    sent.is_ok()
}

/// `READY=1`: the ports are open, dependants may start (`Type=notify` units).
pub fn ready() -> bool {
    notify("READY=1")
}

/// `STOPPING=1`: the service is shutting down.
pub fn stopping() -> bool {
    notify("STOPPING=1")
}

/// The watchdog period systemd asks for (`$WATCHDOG_USEC`, for this process if
/// `$WATCHDOG_PID` is set), or `None`.
pub fn watchdog_period() -> Option<Duration> {
    if let Some(pid) = std::env::var_os("WATCHDOG_PID")
        && pid.to_string_lossy().parse::<u32>().ok() != Some(std::process::id())
    {
        return None;
    }
    let usec: u64 = std::env::var("WATCHDOG_USEC").ok()?.parse().ok()?;
    (usec > 0).then(|| Duration::from_micros(usec))
}

/// Liveness for `WatchdogSec=`: call [`Watchdog::kick`] from the service loop (which must turn
/// at least every few hundred ms, e.g. on its own tick); it sends `WATCHDOG=1` at most every half
/// period. A loop that stops turning stops the pings and systemd restarts the unit.
#[derive(Debug)]
pub struct Watchdog {
    half_period: Option<Duration>,
    last: Option<Instant>,
}

impl Watchdog {
    pub fn from_env() -> Self {
        Watchdog {
            half_period: watchdog_period().map(|p| p / 2),
            last: None,
        }
    }

    /// Whether systemd asked for liveness pings.
    pub fn enabled(&self) -> bool {
        self.half_period.is_some()
    }

    /// How often the loop must turn for the pings (half the period), for a loop with no tick of
    /// its own to attach as a timer (`Waiter::every`); `None` outside systemd.
    pub fn interval(&self) -> Option<Duration> {
        self.half_period
    }

    pub fn kick(&mut self) {
        let Some(half) = self.half_period else { return };
        let now = Instant::now();
        if self.last.is_none_or(|t| now.duration_since(t) >= half) {
            notify("WATCHDOG=1");
            self.last = Some(now);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // One test: the environment is process-wide.
    #[test]
    fn datagrams_reach_a_path_and_an_abstract_socket_and_nothing_without_systemd() {
        let dir = std::env::temp_dir().join(format!("remora-sd-notify-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("notify");
        let _ = std::fs::remove_file(&path);
        let server = UnixDatagram::bind(&path).unwrap();
        server
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        let mut buf = [0u8; 64];

        unsafe_env::set("NOTIFY_SOCKET", path.to_str().unwrap());
        assert!(ready());
        let n = server.recv(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"READY=1");

        unsafe_env::set("WATCHDOG_USEC", "2000000");
        unsafe_env::set("WATCHDOG_PID", &std::process::id().to_string());
        let mut wd = Watchdog::from_env();
        assert!(wd.enabled());
        wd.kick();
        wd.kick(); // within half a period: not sent again
        let n = server.recv(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"WATCHDOG=1");
        server.set_nonblocking(true).unwrap();
        assert!(server.recv(&mut buf).is_err());

        unsafe_env::set("WATCHDOG_PID", "1");
        assert!(!Watchdog::from_env().enabled());

        let name = format!("remora-sd-notify-{}", std::process::id());
        use std::os::linux::net::SocketAddrExt;
        let addr = std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
        let abstract_server = UnixDatagram::bind_addr(&addr).unwrap();
        abstract_server
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        unsafe_env::set("NOTIFY_SOCKET", &format!("@{name}"));
        assert!(stopping());
        let n = abstract_server.recv(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"STOPPING=1");

        unsafe_env::remove("NOTIFY_SOCKET");
        assert!(!ready());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// `std::env::set_var` is `unsafe` in Rust 2024 (the workspace denies `unsafe_code`): allowed
    /// here only, for the one test that owns these variables.
    mod unsafe_env {
        pub fn set(key: &str, value: &str) {
            #[allow(unsafe_code)]
            // SAFETY: single-threaded use inside the one test that reads these variables.
            unsafe {
                std::env::set_var(key, value)
            }
        }
        pub fn remove(key: &str) {
            #[allow(unsafe_code)]
            // SAFETY: as above.
            unsafe {
                std::env::remove_var(key)
            }
        }
    }
}
