//! Child processes of a graph the supervisor runs itself (SITL, development): start, watch,
//! restart with backoff, signal (fault injection), stop.
//!
//! Each child's stdout and stderr go to `<log_dir>/<name>.log` (appended across restarts), so a
//! failing start can be read after the fact.

use anyhow::{Context, bail};
use std::fs::OpenOptions;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// How to start one process.
#[derive(Debug, Clone)]
pub struct ChildSpec {
    /// The graph's name of the process (`estimator`, ...).
    pub name: String,
    pub program: PathBuf,
    pub args: Vec<String>,
    /// Restart it when it exits (false for one-shot helpers).
    pub restart: bool,
    /// SCHED_FIFO priority (1..=99) set in the child before it runs its program, so every
    /// thread it creates inherits it; 0 = normal scheduling. Without the privilege (root or
    /// CAP_SYS_NICE) the child runs at normal priority: see [`realtime_priority_of`].
    pub realtime_priority: u8,
}

/// The SCHED_FIFO priority a running process has, `None` if it is normally scheduled (or
/// gone).
pub fn realtime_priority_of(pid: u32) -> Option<u8> {
    #[allow(unsafe_code)]
    // SAFETY: plain syscalls on a pid, writing only into the local `param`.
    unsafe {
        let pid = pid as libc::pid_t;
        if libc::sched_getscheduler(pid) & !libc::SCHED_RESET_ON_FORK != libc::SCHED_FIFO {
            return None;
        }
        let mut param = libc::sched_param { sched_priority: 0 };
        (libc::sched_getparam(pid, &mut param) == 0).then_some(param.sched_priority as u8)
    }
}

/// Restart policy: delay doubling from `backoff` to `backoff_max`, at most `limit` restarts.
#[derive(Debug, Clone, Copy)]
pub struct RestartPolicy {
    pub backoff: Duration,
    pub backoff_max: Duration,
    pub limit: u32,
}

/// Something that happened to a child.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Exited {
        name: String,
        status: String,
        restart_in: Option<Duration>,
    },
    Restarted {
        name: String,
        pid: u32,
        restarts: u32,
    },
    GaveUp {
        name: String,
        restarts: u32,
    },
}

#[derive(Debug)]
struct Managed {
    spec: ChildSpec,
    child: Option<Child>,
    restarts: u32,
    restart_at: Option<Instant>,
    given_up: bool,
    stopped: bool,
}

/// The running children, in start order.
#[derive(Debug)]
pub struct ProcessSet {
    log_dir: PathBuf,
    policy: RestartPolicy,
    children: Vec<Managed>,
}

/// Where the binaries of this build are: beside the running executable (target/<profile>/).
pub fn binary_dir() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the running executable")?;
    Ok(exe
        .parent()
        .context("the executable has no folder")?
        .to_path_buf())
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown".to_string(),
    }
}

impl ProcessSet {
    pub fn new(log_dir: &Path, policy: RestartPolicy) -> anyhow::Result<Self> {
        std::fs::create_dir_all(log_dir)
            .with_context(|| format!("creating {}", log_dir.display()))?;
        Ok(Self {
            log_dir: log_dir.to_path_buf(),
            policy,
            children: Vec::new(),
        })
    }

    /// The log file of a child.
    pub fn log_path(&self, name: &str) -> PathBuf {
        self.log_dir.join(format!("{name}.log"))
    }

    fn spawn(&self, spec: &ChildSpec) -> anyhow::Result<Child> {
        let log = OpenOptions::new()
            .create(true)
            .append(true)
            .open(self.log_path(&spec.name))
            .with_context(|| format!("opening the log of {}", spec.name))?;
        let err = log.try_clone()?;
        let mut command = Command::new(&spec.program);
        command
            .args(&spec.args)
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(err);
        if spec.realtime_priority > 0 {
            use std::os::unix::process::CommandExt;
            let param = libc::sched_param {
                sched_priority: i32::from(spec.realtime_priority.min(99)),
            };
            #[allow(unsafe_code)]
            // SAFETY: runs in the forked child before exec and only makes one syscall
            // (async-signal-safe), reading the `param` copied into the closure. A refusal
            // (EPERM) is not an error: the child then runs normally scheduled, which the
            // caller can see with `realtime_priority_of`.
            unsafe {
                command.pre_exec(move || {
                    libc::sched_setscheduler(0, libc::SCHED_FIFO, &param);
                    Ok(())
                });
            }
        }
        command
            .spawn()
            .with_context(|| format!("starting {} ({})", spec.name, spec.program.display()))
    }

    /// Starts a child; returns its pid.
    pub fn start(&mut self, spec: ChildSpec) -> anyhow::Result<u32> {
        if self.children.iter().any(|c| c.spec.name == spec.name) {
            bail!("{} is already started", spec.name);
        }
        let child = self.spawn(&spec)?;
        let pid = child.id();
        self.children.push(Managed {
            spec,
            child: Some(child),
            restarts: 0,
            restart_at: None,
            given_up: false,
            stopped: false,
        });
        Ok(pid)
    }

    /// The pid of a running child.
    pub fn pid(&self, name: &str) -> Option<u32> {
        self.children
            .iter()
            .find(|c| c.spec.name == name)?
            .child
            .as_ref()
            .map(Child::id)
    }

    /// Restarts so far.
    pub fn restarts(&self, name: &str) -> u32 {
        self.children
            .iter()
            .find(|c| c.spec.name == name)
            .map_or(0, |c| c.restarts)
    }

    /// Names and restart counts, in start order.
    pub fn summary(&self) -> Vec<(String, Option<u32>, u32, bool)> {
        self.children
            .iter()
            .map(|c| {
                (
                    c.spec.name.clone(),
                    c.child.as_ref().map(Child::id),
                    c.restarts,
                    c.given_up,
                )
            })
            .collect()
    }

    /// True if some restartable child exhausted its restarts.
    pub fn any_given_up(&self) -> bool {
        self.children.iter().any(|c| c.given_up)
    }

    /// Exit detection and due restarts. Call often (every supervisor tick).
    pub fn poll(&mut self, now: Instant) -> Vec<Event> {
        let mut events = Vec::new();
        for i in 0..self.children.len() {
            let exited = {
                let c = &mut self.children[i];
                match c.child.as_mut().map(|ch| ch.try_wait()) {
                    Some(Ok(Some(status))) => Some(status),
                    _ => None,
                }
            };
            if let Some(status) = exited {
                let policy = self.policy;
                let c = &mut self.children[i];
                c.child = None;
                let restart_in =
                    (c.spec.restart && !c.stopped && c.restarts < policy.limit).then(|| {
                        let factor = 2u32.saturating_pow(c.restarts.min(16));
                        (policy.backoff * factor).min(policy.backoff_max)
                    });
                match restart_in {
                    Some(d) => c.restart_at = Some(now + d),
                    None if c.spec.restart && !c.stopped => {
                        c.given_up = true;
                        events.push(Event::GaveUp {
                            name: c.spec.name.clone(),
                            restarts: c.restarts,
                        });
                    }
                    None => {}
                }
                events.push(Event::Exited {
                    name: c.spec.name.clone(),
                    status: describe(status),
                    restart_in,
                });
            }
            let due = self.children[i].restart_at.is_some_and(|t| now >= t);
            if due {
                let spec = self.children[i].spec.clone();
                self.children[i].restart_at = None;
                match self.spawn(&spec) {
                    Ok(child) => {
                        let c = &mut self.children[i];
                        c.restarts += 1;
                        events.push(Event::Restarted {
                            name: spec.name.clone(),
                            pid: child.id(),
                            restarts: c.restarts,
                        });
                        c.child = Some(child);
                    }
                    Err(_) => {
                        let c = &mut self.children[i];
                        c.restarts += 1;
                        c.restart_at = Some(now + self.policy.backoff_max);
                    }
                }
            }
        }
        events
    }

    /// Sends `signal` to a running child (fault injection: SIGKILL, SIGSTOP, SIGCONT).
    pub fn signal(&self, name: &str, signal: i32) -> anyhow::Result<()> {
        let pid = self
            .pid(name)
            .with_context(|| format!("{name} is not running"))?;
        send_signal(pid, signal)
    }

    /// Stops every child, last started first: SIGTERM, then SIGKILL after `grace`.
    pub fn stop_all(&mut self, grace: Duration) {
        for c in self.children.iter_mut().rev() {
            c.stopped = true;
            c.restart_at = None;
            if let Some(child) = c.child.as_mut() {
                let _ = send_signal(child.id(), libc::SIGCONT);
                let _ = send_signal(child.id(), libc::SIGTERM);
                let deadline = Instant::now() + grace;
                loop {
                    if let Ok(Some(_)) = child.try_wait() {
                        break;
                    }
                    if Instant::now() >= deadline {
                        let _ = child.kill();
                        let _ = child.wait();
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
            c.child = None;
        }
    }
}

impl Drop for ProcessSet {
    fn drop(&mut self) {
        self.stop_all(Duration::from_secs(2));
    }
}

#[allow(unsafe_code)]
fn send_signal(pid: u32, signal: i32) -> anyhow::Result<()> {
    let pid = libc::pid_t::try_from(pid).context("pid out of range")?;
    // SAFETY: kill(2) has no memory effects; the pid is one of our own children.
    let rc = unsafe { libc::kill(pid, signal) };
    if rc != 0 {
        bail!("kill({pid}, {signal}): {}", std::io::Error::last_os_error());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sh(name: &str, script: &str) -> ChildSpec {
        ChildSpec {
            name: name.into(),
            program: "/bin/sh".into(),
            args: vec!["-c".into(), script.into()],
            restart: true,
            realtime_priority: 0,
        }
    }

    fn policy(limit: u32) -> RestartPolicy {
        RestartPolicy {
            backoff: Duration::from_millis(20),
            backoff_max: Duration::from_millis(80),
            limit,
        }
    }

    fn poll_until(set: &mut ProcessSet, mut done: impl FnMut(&[Event]) -> bool) -> Vec<Event> {
        let mut all = Vec::new();
        let watchdog = Instant::now() + Duration::from_secs(20);
        while Instant::now() < watchdog {
            all.extend(set.poll(Instant::now()));
            if done(&all) {
                return all;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        panic!("watchdog: {all:?}");
    }

    #[test]
    fn a_killed_child_is_restarted_and_the_others_keep_running() {
        let dir = std::env::temp_dir().join(format!("remora-proc-{}", std::process::id()));
        let mut set = ProcessSet::new(&dir, policy(3)).unwrap();
        let a = set.start(sh("a", "echo started; sleep 30")).unwrap();
        let b = set.start(sh("b", "sleep 30")).unwrap();
        // Kill it only once it has run (a kill before its first line would leave one line).
        let watchdog = Instant::now() + Duration::from_secs(20);
        while !std::fs::read_to_string(set.log_path("a"))
            .unwrap_or_default()
            .contains("started")
        {
            assert!(Instant::now() < watchdog, "a never started");
            std::thread::sleep(Duration::from_millis(5));
        }
        set.signal("a", libc::SIGKILL).unwrap();
        let events = poll_until(&mut set, |e| {
            e.iter().any(|e| matches!(e, Event::Restarted { .. }))
        });
        assert!(
            matches!(&events[0], Event::Exited { name, status, restart_in: Some(_) } if name == "a" && status == "signal 9")
        );
        assert_ne!(set.pid("a"), Some(a));
        assert_eq!(set.pid("b"), Some(b), "the other child must not be touched");
        assert_eq!(set.restarts("a"), 1);
        // Both runs wrote to the same log.
        let watchdog = Instant::now() + Duration::from_secs(20);
        let log = loop {
            let log = std::fs::read_to_string(set.log_path("a")).unwrap();
            if log.matches("started").count() == 2 || Instant::now() > watchdog {
                break log;
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        assert_eq!(log.matches("started").count(), 2, "{log}");
        set.stop_all(Duration::from_secs(2));
        assert_eq!(set.pid("a"), None);
    }

    #[test]
    fn a_crash_looping_child_is_given_up_after_the_limit() {
        let dir = std::env::temp_dir().join(format!("remora-proc-loop-{}", std::process::id()));
        let mut set = ProcessSet::new(&dir, policy(2)).unwrap();
        set.start(sh("crash", "exit 3")).unwrap();
        let events = poll_until(&mut set, |e| {
            e.iter().any(|e| matches!(e, Event::GaveUp { .. }))
        });
        let restarts = events
            .iter()
            .filter(|e| matches!(e, Event::Restarted { .. }))
            .count();
        assert_eq!(restarts, 2);
        assert!(set.any_given_up());
        assert!(
            events
                .iter()
                .any(|e| matches!(e, Event::Exited { status, .. } if status == "exit code 3"))
        );
    }

    #[test]
    fn a_realtime_child_runs_with_its_priority_or_normally_without_the_privilege() {
        let dir = std::env::temp_dir().join(format!("remora-proc-rt-{}", std::process::id()));
        let mut set = ProcessSet::new(&dir, policy(0)).unwrap();
        let normal = set.start(sh("normal", "sleep 5")).unwrap();
        let mut rt = sh("rt", "sleep 5");
        rt.realtime_priority = 42;
        let rt = set.start(rt).unwrap();
        assert_eq!(realtime_priority_of(normal), None);
        // SAFETY: geteuid has no side effects
        #[allow(unsafe_code)]
        let root = unsafe { libc::geteuid() } == 0;
        let may = root || {
            // without root: only if this process itself may (CAP_SYS_NICE / RLIMIT_RTPRIO)
            let param = libc::sched_param { sched_priority: 1 };
            #[allow(unsafe_code)]
            // SAFETY: a syscall on this process's own pid with a local param
            let ok = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0;
            if ok {
                let normal = libc::sched_param { sched_priority: 0 };
                #[allow(unsafe_code)]
                // SAFETY: as above, back to normal scheduling
                unsafe {
                    libc::sched_setscheduler(0, libc::SCHED_OTHER, &normal)
                };
            }
            ok
        };
        assert_eq!(realtime_priority_of(rt), may.then_some(42));
        set.stop_all(Duration::from_secs(1));
    }

    #[test]
    fn a_missing_binary_is_a_clear_error() {
        let dir = std::env::temp_dir().join(format!("remora-proc-missing-{}", std::process::id()));
        let mut set = ProcessSet::new(&dir, policy(1)).unwrap();
        let err = set
            .start(ChildSpec {
                name: "x".into(),
                program: "/nonexistent/remora-x".into(),
                args: vec![],
                restart: true,
                realtime_priority: 0,
            })
            .unwrap_err();
        assert!(
            format!("{err:#}").contains("starting x (/nonexistent/remora-x)"),
            "{err:#}"
        );
    }
}
