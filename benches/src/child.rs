//! Child processes of the harness: this binary again, under a hidden subcommand, in an isolated namespace
//! (own service prefix and iceoryx2 file prefix), stopped with SIGTERM and killed on drop.

use crate::error::{BenchError, io};
use cofinet_ipc_client::{Client, ClientOptions};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A service prefix and an iceoryx2 file prefix nobody else uses. Dropping it removes what iceoryx2 left
/// under the prefix in /dev/shm (its `.global_mgmt` file): drop it after every process using it.
#[derive(Debug)]
pub struct Namespace {
    /// Service name prefix.
    pub prefix: String,
    /// iceoryx2 file prefix.
    pub iox_prefix: String,
}

impl Namespace {
    /// A fresh namespace, `tag` in its name.
    pub fn new(tag: &str) -> Self {
        let id = format!("{}x{}", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed));
        Self { prefix: format!("bench{id}/{tag}"), iox_prefix: format!("cfb{id}_") }
    }

    /// Client options in this namespace.
    pub fn client_options(&self, timeout: Duration, initial_points: usize) -> ClientOptions {
        ClientOptions {
            prefix: Some(self.prefix.clone()),
            iox_prefix: Some(self.iox_prefix.clone()),
            timeout,
            initial_points,
            ..ClientOptions::default()
        }
    }

    /// This binary with `args`, in this namespace.
    pub fn command(&self, args: &[String]) -> Result<Command, BenchError> {
        let exe = std::env::current_exe().map_err(io("finding this executable"))?;
        let mut c = Command::new(exe);
        c.args(args)
            .env("COFINET_IOX2_PREFIX", &self.iox_prefix)
            .env("COFINET_SERVICE_PREFIX", &self.prefix)
            .stdin(Stdio::null());
        Ok(c)
    }

    /// Starts `serve` with `args` and waits (at most `ready_within`) until it answers a status query.
    pub fn start_service(&self, args: &[String], ready_within: Duration) -> Result<Proc, BenchError> {
        let log = std::env::temp_dir().join(format!("cofinet-bench-{}.log", self.iox_prefix));
        let file = std::fs::File::create(&log).map_err(io(format!("creating {}", log.display())))?;
        let mut all = vec!["serve".to_string()];
        all.extend_from_slice(args);
        let child =
            self.command(&all)?.stdout(Stdio::null()).stderr(file).spawn().map_err(io("starting the service child"))?;
        let mut proc = Proc { child: Some(child), log: Some(log), what: "service" };
        let start = Instant::now();
        loop {
            let probe = self.client_options(Duration::from_millis(500), 1024);
            match Client::connect(probe).and_then(|mut c| c.status()) {
                Ok(s) if s.ready => return Ok(proc),
                other if start.elapsed() >= ready_within => {
                    proc.kill();
                    return Err(BenchError::Child(format!(
                        "service not ready within {ready_within:?} ({other:?}); log: {}",
                        proc.log_tail()
                    )));
                }
                _ => {}
            }
            if let Some(status) = proc.try_exit() {
                return Err(BenchError::Child(format!(
                    "service exited ({status}) before it was ready; log: {}",
                    proc.log_tail()
                )));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Namespace {
    fn drop(&mut self) {
        let Ok(entries) = std::fs::read_dir("/dev/shm") else { return };
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(&self.iox_prefix) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// A child process: SIGTERM then SIGKILL on drop.
pub struct Proc {
    child: Option<Child>,
    log: Option<PathBuf>,
    what: &'static str,
}

impl Proc {
    /// Wraps a spawned child.
    pub fn new(child: Child, what: &'static str) -> Self {
        Self { child: Some(child), log: None, what }
    }

    /// The child itself (to take its stdout).
    pub fn child_mut(&mut self) -> Option<&mut Child> {
        self.child.as_mut()
    }

    /// The exit status, if it has exited.
    pub fn try_exit(&mut self) -> Option<std::process::ExitStatus> {
        self.child.as_mut().and_then(|c| c.try_wait().ok().flatten())
    }

    /// The last lines of its log.
    pub fn log_tail(&self) -> String {
        let text = self.log.as_ref().and_then(|p| std::fs::read_to_string(p).ok()).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(5)..].join("\n")
    }

    /// SIGTERM (the service drains and removes its iceoryx2 files), then SIGKILL after `grace`.
    pub fn stop(&mut self, grace: Duration) {
        let Some(c) = self.child.as_mut() else { return };
        if let Ok(Some(_)) = c.try_wait() {
            self.child = None;
            return;
        }
        let _ = Command::new("kill").arg("-TERM").arg(c.id().to_string()).status();
        let start = Instant::now();
        while start.elapsed() < grace {
            if let Ok(Some(_)) = c.try_wait() {
                self.child = None;
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        warn_kill(self.what, c.id());
        self.kill();
    }

    /// SIGKILL and reap.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn warn_kill(what: &str, pid: u32) {
    eprintln!("cofinet-bench: the {what} child (pid {pid}) ignored SIGTERM; killing it");
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(5));
        if let Some(log) = self.log.take() {
            let _ = std::fs::remove_file(log);
        }
    }
}
