//! Starting a service in the background when none is running (as `sccache` does).

use crate::{Client, ClientError, ClientOptions};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Seconds without a request after which an auto-started service exits.
pub const AUTO_IDLE_TIMEOUT_S: u64 = 600;

/// A service started by [`spawn_service`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Spawned {
    /// Its process id.
    pub pid: u32,
    /// The binary that was started.
    pub program: PathBuf,
    /// Where its log goes.
    pub log: PathBuf,
}

/// Why no service could be started.
#[derive(Debug, thiserror::Error)]
pub enum SpawnError {
    /// The binary could not be started.
    #[error("cannot start {program}: {source}")]
    Start {
        /// The binary.
        program: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// It started but did not become ready in time.
    #[error("started {program} (pid {pid}) but it was not ready within {after:?}: {last}; see {log}")]
    NotReady {
        /// The binary.
        program: PathBuf,
        /// Its pid.
        pid: u32,
        /// The wait.
        after: Duration,
        /// The last connection error.
        last: ClientError,
        /// Its log.
        log: PathBuf,
    },
}

/// `$COFINET_SERVICE_BIN`, else `cofinet-service` next to the running executable, else from `PATH`.
pub fn service_program() -> PathBuf {
    if let Some(p) = std::env::var_os("COFINET_SERVICE_BIN") {
        return p.into();
    }
    let sibling = std::env::current_exe().ok().and_then(|e| e.parent().map(|d| d.join("cofinet-service")));
    match sibling {
        Some(p) if p.is_file() => p,
        _ => "cofinet-service".into(),
    }
}

/// Starts `cofinet-service` detached (own process group, so a Ctrl-C of the caller does not stop it), with
/// an idle timeout of [`AUTO_IDLE_TIMEOUT_S`] and the caller's prefix, then waits until it answers a
/// status query. `$COFINET_CONFIG` is passed as `--config` when set.
pub fn spawn_service(options: &ClientOptions, ready_within: Duration) -> Result<Spawned, SpawnError> {
    use std::os::unix::process::CommandExt;
    let program = service_program();
    let names = cofinet_protocol::ServiceNames::resolve(options.prefix.as_deref());
    let log = std::env::temp_dir().join(format!("cofinet-service-{}.log", names.prefix.replace('/', "_")));
    let mut cmd = Command::new(&program);
    cmd.arg("--idle-timeout").arg(AUTO_IDLE_TIMEOUT_S.to_string()).arg("--prefix").arg(&names.prefix);
    if let Some(c) = std::env::var_os("COFINET_CONFIG") {
        cmd.arg("--config").arg(c);
    }
    let stderr = std::fs::File::create(&log).map(Stdio::from).unwrap_or_else(|_| Stdio::null());
    cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(stderr).process_group(0);
    let child = cmd.spawn().map_err(|source| SpawnError::Start { program: program.clone(), source })?;
    let pid = child.id();
    // The child outlives us on purpose; dropping the handle does not kill it.
    drop(child);
    let start = Instant::now();
    loop {
        let probe = ClientOptions { timeout: Duration::from_secs(2), ..options.clone() };
        let last = match Client::connect(probe).and_then(|mut c| c.status()) {
            Ok(s) if s.ready => return Ok(Spawned { pid, program, log }),
            Ok(_) => ClientError::NotRunning { service: names.register.clone() },
            Err(e) => e,
        };
        if start.elapsed() >= ready_within {
            return Err(SpawnError::NotReady { program, pid, after: ready_within, last, log });
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}
