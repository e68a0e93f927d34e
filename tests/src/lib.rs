//! Helpers for the multi-process integration tests in `tests/tests/`.
//!
//! Every test gets its own [`Env`]: a unique service prefix and a unique iceoryx2 file prefix, so tests run
//! in parallel without seeing each other and can count exactly their own iceoryx2 resources. Every child
//! process is killed when its [`Proc`] drops and every wait has a timeout.

pub mod raw;

use cofinet_ipc_client::{Client, ClientError, ClientOptions, RegisterOptions, Registration};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// One test's isolated namespace.
#[derive(Debug, Clone)]
pub struct Env {
    /// Service name prefix.
    pub prefix: String,
    /// iceoryx2 file prefix.
    pub iox_prefix: String,
    /// Directory for logs.
    pub dir: PathBuf,
    /// Shared by the clones; the last one to go cleans what killed processes left behind.
    _sweep: Arc<Sweep>,
}

/// Removes the iceoryx2 files of this namespace's dead nodes (processes the tests SIGKILLed), so repeated
/// test runs do not pile up files that every service's housekeeping then scans.
#[derive(Debug)]
struct Sweep {
    iox_prefix: String,
}

impl Drop for Sweep {
    fn drop(&mut self) {
        use iceoryx2::prelude::*;
        let Ok(config) = cofinet_protocol::iox_config(Some(&self.iox_prefix)) else {
            return;
        };
        let node = NodeBuilder::new()
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>();
        if let Ok(node) = node {
            node.try_cleanup_dead_nodes();
        }
    }
}

/// A binary of this package, next to the test executable's `deps/` directory.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe.parent().and_then(|d| d.parent()).expect("target dir");
    let p = dir.join(name);
    assert!(p.is_file(), "{} not built (run the tests through cargo)", p.display());
    p
}

impl Env {
    /// A fresh namespace named after the test.
    pub fn new(test: &str) -> Self {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let id = format!("{}x{n}", std::process::id());
        let dir = std::env::temp_dir().join(format!("cofinet-test-{test}-{id}"));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let sweep = Arc::new(Sweep { iox_prefix: format!("cft{id}_") });
        Self { prefix: format!("t{id}/{test}"), iox_prefix: format!("cft{id}_"), dir, _sweep: sweep }
    }

    /// Client options for this namespace.
    pub fn client_options(&self, timeout: Duration) -> ClientOptions {
        ClientOptions {
            prefix: Some(self.prefix.clone()),
            iox_prefix: Some(self.iox_prefix.clone()),
            timeout,
            initial_points: 4096,
            ..ClientOptions::default()
        }
    }

    /// One small registration sent from a thread of its own (to occupy a slow engine); join for its result.
    pub fn occupy(&self) -> std::thread::JoinHandle<Result<Registration, ClientError>> {
        let env = self.clone();
        std::thread::spawn(move || {
            let mut c = env.client(Duration::from_secs(10)).expect("connect");
            c.register(&cloud(10, 0.0), &cloud(10, 0.5), &RegisterOptions::default())
        })
    }

    /// Connects a client in this process.
    pub fn client(&self, timeout: Duration) -> Result<Client, ClientError> {
        Client::connect(self.client_options(timeout))
    }

    /// A command for `t-service` or `t-client` in this namespace.
    pub fn command(&self, program: &str) -> Command {
        let mut c = Command::new(bin(program));
        c.env("COFINET_IOX2_PREFIX", &self.iox_prefix)
            .env("COFINET_SERVICE_PREFIX", &self.prefix)
            .env("COFINET_LOG", "info")
            .stdin(Stdio::null());
        c
    }

    /// Starts one `t-client register --demo --json --seed S` process per seed, all at once, each waiting at
    /// most `timeout_s` for its answer; stdout and stderr are piped.
    pub fn demo_clients(&self, seeds: &[u64], timeout_s: u64) -> Vec<Proc> {
        seeds
            .iter()
            .map(|s| {
                let child = self
                    .command("t-client")
                    .args([
                        "--timeout",
                        &timeout_s.to_string(),
                        "--no-spawn",
                        "register",
                        "--demo",
                        "--json",
                        "--seed",
                        &s.to_string(),
                    ])
                    .stdout(Stdio::piped())
                    .stderr(Stdio::piped())
                    .spawn()
                    .expect("start t-client");
                Proc::new(child)
            })
            .collect()
    }

    /// Runs `t-client --no-spawn --timeout 120 ARGS` (ARGS ending in `--json`) to its end, at most 300 s,
    /// and returns the JSON it printed.
    pub fn client_json<S: AsRef<std::ffi::OsStr>>(&self, args: impl IntoIterator<Item = S>) -> serde_json::Value {
        let child = self
            .command("t-client")
            .args(["--no-spawn", "--timeout", "120"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start t-client");
        let mut p = Proc::new(child);
        assert!(p.wait_exit(Duration::from_secs(300)).is_some(), "t-client hangs");
        let (stdout, stderr) = p.output();
        serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{e}: {stdout} {stderr}"))
    }

    /// Starts the service with extra flags and waits until it is ready.
    pub fn start_service(&self, flags: &[&str]) -> Proc {
        self.start_service_at(&bin("t-service"), flags)
    }

    /// Starts the service binary at `program` (e.g. a copy outside the build directory) with extra flags,
    /// without `$COFINET_WEIGHTS`, and waits until it is ready.
    pub fn start_service_at(&self, program: &std::path::Path, flags: &[&str]) -> Proc {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let log = self.dir.join(format!("service-{n}.log"));
        let file = std::fs::File::create(&log).expect("log file");
        let mut command = Command::new(program);
        command
            .env("COFINET_IOX2_PREFIX", &self.iox_prefix)
            .env("COFINET_SERVICE_PREFIX", &self.prefix)
            .env("COFINET_LOG", "info")
            .env_remove("COFINET_WEIGHTS")
            .stdin(Stdio::null());
        command
            .args(if flags.contains(&"--housekeeping-ms") { &[][..] } else { &["--housekeeping-ms", "100"][..] })
            // The wiring tests use the echo engine unless they pick one.
            .args(if flags.contains(&"--engine") { &[][..] } else { &["--engine", "echo"][..] })
            .args(flags)
            .stdout(Stdio::null())
            .stderr(file);
        // A freshly copied binary can be busy for a moment (a child forked by another test thread may still
        // hold the copy's write descriptor): retry that error only.
        let mut tries = 0;
        let child = loop {
            match command.spawn() {
                Err(e) if e.kind() == std::io::ErrorKind::ExecutableFileBusy && tries < 50 => {
                    tries += 1;
                    std::thread::sleep(Duration::from_millis(20));
                }
                other => break other.unwrap_or_else(|e| panic!("start {}: {e}", program.display())),
            }
        };
        let proc = Proc { child: Some(child), log: Some(log) };
        // The model engine loads its weights before it is ready.
        let model = flags.windows(2).any(|w| w == ["--engine", "model"]);
        self.wait_ready(&proc, Duration::from_secs(if model { 60 } else { 10 }));
        proc
    }

    /// Waits until the service answers a status query with `ready`.
    pub fn wait_ready(&self, service: &Proc, within: Duration) {
        let start = Instant::now();
        loop {
            let ready = self.client(Duration::from_millis(500)).and_then(|mut c| c.status());
            match ready {
                Ok(s) if s.ready => return,
                other => assert!(
                    start.elapsed() < within,
                    "service not ready within {within:?}: {other:?}\n{}",
                    service.log()
                ),
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Files iceoryx2 keeps for this namespace (shared memory, service, node and port files).
    pub fn iox_resources(&self) -> Vec<String> {
        let mut found = Vec::new();
        let config = cofinet_protocol::iox_config(Some(&self.iox_prefix)).expect("config");
        let root = PathBuf::from(config.global.root_path().to_string());
        let mut stack = vec![root, PathBuf::from("/dev/shm")];
        while let Some(dir) = stack.pop() {
            let Ok(entries) = std::fs::read_dir(&dir) else { continue };
            for e in entries.flatten() {
                let path = e.path();
                let name = e.file_name().to_string_lossy().into_owned();
                if path.is_dir() && dir.as_os_str() != "/dev/shm" {
                    stack.push(path);
                } else if name.starts_with(&self.iox_prefix) && !name.ends_with(".global_mgmt") {
                    found.push(path.display().to_string());
                }
            }
        }
        found.sort();
        found
    }
}

/// A child process, killed (SIGKILL) on drop.
#[derive(Debug)]
pub struct Proc {
    child: Option<Child>,
    log: Option<PathBuf>,
}

impl Proc {
    /// Wraps a spawned child.
    pub fn new(child: Child) -> Self {
        Self { child: Some(child), log: None }
    }

    /// Its pid.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map(|c| c.id()).unwrap_or(0)
    }

    /// Its stderr so far (for failure messages).
    pub fn log(&self) -> String {
        self.log.as_ref().and_then(|p| std::fs::read_to_string(p).ok()).unwrap_or_default()
    }

    /// What the process wrote to piped stdout and stderr (call after it exited).
    pub fn output(&mut self) -> (String, String) {
        use std::io::Read;
        let mut out = String::new();
        let mut err = String::new();
        if let Some(c) = self.child.as_mut() {
            if let Some(mut s) = c.stdout.take() {
                let _ = s.read_to_string(&mut out);
            }
            if let Some(mut s) = c.stderr.take() {
                let _ = s.read_to_string(&mut err);
            }
        }
        (out, err)
    }

    /// SIGKILL and reap.
    pub fn kill(&mut self) {
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Sends a signal by name (`TERM`, `INT`).
    pub fn signal(&self, name: &str) {
        let status = Command::new("kill").arg(format!("-{name}")).arg(self.pid().to_string()).status();
        assert!(status.is_ok_and(|s| s.success()), "kill -{name} failed");
    }

    /// Waits at most `within` for the process to exit; `None` if it is still running.
    pub fn wait_exit(&mut self, within: Duration) -> Option<ExitStatus> {
        let start = Instant::now();
        let c = self.child.as_mut()?;
        loop {
            if let Ok(Some(s)) = c.try_wait() {
                return Some(s);
            }
            if start.elapsed() >= within {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The 22 consecutive LiDAR scans of `tests/data/kitti-raw-sequence`, in order.
pub fn kitti_sequence() -> Vec<PathBuf> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/kitti-raw-sequence");
    let mut scans: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("the test scans")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "pcd"))
        .collect();
    scans.sort();
    assert_eq!(scans.len(), 22, "{}", dir.display());
    scans
}

/// The demo pair of `seed` (small settings so tests stay fast).
pub fn pair(seed: u64) -> cofinet_geometry::synth::SyntheticPair {
    cofinet_geometry::synth::make_pair(seed, &cofinet_geometry::synth::PairSettings::default()).expect("synthetic pair")
}

/// A simple valid cloud of `n` points.
pub fn cloud(n: usize, offset: f32) -> Vec<[f32; 3]> {
    (0..n).map(|i| [i as f32 * 0.01 + offset, (i % 7) as f32 * 0.1, (i % 3) as f32 * 0.2]).collect()
}

/// Waits (at most 5 s) until the service of `client` has at least `n` requests in flight.
pub fn wait_in_flight(client: &mut Client, n: u32) {
    let start = Instant::now();
    while client.status().expect("status").queue_depth < n {
        assert!(start.elapsed() < Duration::from_secs(5), "{n} request(s) never arrived");
        std::thread::sleep(Duration::from_millis(5));
    }
}
