//! Multi-process tests: start the real binary in a namespace of its own, read its stderr, stop
//! it with SIGTERM; a watchdog kills it after [`WATCHDOG`].

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};

/// The child is killed this long after its start, whatever the test is doing.
pub const WATCHDOG: Duration = Duration::from_secs(30);

/// A unique namespace for this test process and `name`.
pub fn namespace(name: &str) -> String {
    format!("t{}-{name}", std::process::id())
}

/// A running child process of the binary under test.
pub struct Service {
    child: Child,
    lines: Receiver<String>,
    seen: Vec<String>,
    stop_watchdog: Option<Sender<()>>,
    started: Instant,
}

fn signal(pid: u32, sig: libc::c_int) {
    // SAFETY: kill(2) on our own child's pid.
    #[allow(unsafe_code)]
    unsafe {
        libc::kill(pid as libc::pid_t, sig);
    }
}

impl Service {
    /// Starts `binary` with `--namespace ns` and `args`.
    pub fn start(binary: &str, ns: &str, args: &[&str]) -> Self {
        let mut child = Command::new(binary)
            .arg("--namespace")
            .arg(ns)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {binary}: {e}"));
        let stderr = child.stderr.take().expect("piped");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                eprintln!("[child] {line}");
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let (stop_tx, stop_rx) = mpsc::channel::<()>();
        let pid = child.id();
        std::thread::spawn(move || {
            if let Err(RecvTimeoutError::Timeout) = stop_rx.recv_timeout(WATCHDOG) {
                eprintln!("watchdog: killing {pid}");
                signal(pid, libc::SIGKILL);
            }
        });
        Self {
            child,
            lines,
            seen: Vec::new(),
            stop_watchdog: Some(stop_tx),
            started: Instant::now(),
        }
    }

    /// Whether the watchdog time has passed (the test should give up).
    pub fn expired(&self) -> bool {
        self.started.elapsed() >= WATCHDOG
    }

    /// Waits for a stderr line containing `needle`; panics if the child exits first or the
    /// watchdog fires.
    pub fn wait_for_line(&mut self, needle: &str) -> String {
        loop {
            match self.lines.recv_timeout(Duration::from_millis(100)) {
                Ok(line) => {
                    self.seen.push(line.clone());
                    if line.contains(needle) {
                        return line;
                    }
                }
                Err(RecvTimeoutError::Timeout) if !self.expired() => {}
                Err(_) => panic!("no line with {needle:?}; stderr so far: {:#?}", self.seen),
            }
        }
    }

    /// Stderr lines received so far (without waiting).
    pub fn lines(&mut self) -> &[String] {
        while let Ok(line) = self.lines.try_recv() {
            self.seen.push(line);
        }
        &self.seen
    }

    /// SIGTERM, then the exit status.
    pub fn stop(mut self) -> ExitStatus {
        signal(self.child.id(), libc::SIGTERM);
        let status = self.child.wait().expect("wait");
        self.stop_watchdog.take();
        status
    }

    /// The exit status of a child that exits by itself.
    pub fn wait(mut self) -> ExitStatus {
        let status = self.child.wait().expect("wait");
        self.stop_watchdog.take();
        status
    }
}

impl Drop for Service {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}
