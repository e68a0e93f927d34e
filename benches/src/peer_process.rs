//! A Python peer kept running for a whole bench: one JSON job a line on its standard input, one JSON answer
//! a line on a descriptor of its own. Whatever else the peer prints (Python's `print`, a C++ library's
//! warnings on file descriptor 1, tracebacks) goes to a log file, so chatter can never be read as an answer.
//! A job the peer fails, a peer that dies and a peer that does not answer in time are each that job's
//! error; the next job starts a fresh process.

use crate::error::{BenchError, io};
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::Duration;

/// Run before the peer's own code: the answer channel is a copy of the pipe on descriptor 1, and descriptor
/// 1 itself then points at the log (descriptor 2), before anything is imported. `serve(handle)` answers
/// each job with `handle(job)`, or with `{"error": ...}` when it raises.
const PROLOGUE: &str = r#"
import json, os, sys
_answers = os.fdopen(os.dup(1), "w")
os.dup2(2, 1)
def serve(handle):
    for line in sys.stdin:
        try:
            answer = handle(json.loads(line))
        except Exception as e:
            answer = {"error": f"{type(e).__name__}: {e}"}
        _answers.write(json.dumps(answer) + "\n")
        _answers.flush()
"#;

/// One peer: its Python, its code (which defines `handle(job)` and calls `serve(handle)`), and its log.
pub struct PeerProcess {
    python: PathBuf,
    script: String,
    log: PathBuf,
    running: Option<Running>,
}

struct Running {
    child: Child,
    stdin: ChildStdin,
    answers: Receiver<String>,
}

impl PeerProcess {
    /// A peer running `code` in `python`, its output appended to `log`. Nothing starts before the first job.
    pub fn new(python: &Path, code: &str, log: &Path) -> Self {
        Self { python: python.to_owned(), script: format!("{PROLOGUE}\n{code}"), log: log.to_owned(), running: None }
    }

    /// Sends `job` and waits at most `limit` for its answer: the answer's JSON object, or why there is none.
    pub fn ask(&mut self, job: &Value, limit: Duration) -> Result<Value, String> {
        let running = match &mut self.running {
            Some(r) => r,
            None => self.running.insert(self.start().map_err(|e| e.to_string())?),
        };
        let sent = writeln!(running.stdin, "{job}").and_then(|()| running.stdin.flush());
        let answer = match sent {
            Ok(()) => running.answers.recv_timeout(limit),
            Err(_) => Err(RecvTimeoutError::Disconnected),
        };
        match answer {
            Ok(line) => {
                let v: Value =
                    serde_json::from_str(&line).map_err(|e| format!("an answer that is not JSON ({e}): {line:?}"))?;
                match v.get("error") {
                    Some(e) => Err(format!("the peer failed: {}", e.as_str().unwrap_or_default())),
                    None => Ok(v),
                }
            }
            Err(RecvTimeoutError::Timeout) => {
                self.stop();
                Err(format!("no answer within {} s (stopped; see {})", limit.as_secs(), self.log.display()))
            }
            Err(RecvTimeoutError::Disconnected) => {
                let status = self.stop();
                Err(format!("the peer exited ({status}; see {})", self.log.display()))
            }
        }
    }

    fn start(&self) -> Result<Running, BenchError> {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)
            .map_err(io(format!("opening {}", self.log.display())))?;
        let mut child = Command::new(&self.python)
            .args(["-c", &self.script])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(log)
            .spawn()
            .map_err(io(format!("starting {}", self.python.display())))?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            let _ = child.kill();
            return Err(BenchError::Child("the peer's pipes were not opened".into()));
        };
        let (send, answers) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if send.send(line).is_err() {
                    break;
                }
            }
        });
        Ok(Running { child, stdin, answers })
    }

    /// Ends the running peer, if any; how it ended.
    fn stop(&mut self) -> String {
        let Some(mut r) = self.running.take() else { return "not running".into() };
        drop(r.stdin);
        let _ = r.child.kill();
        r.child.wait().map_or_else(|e| e.to_string(), |s| s.to_string())
    }
}

impl Drop for PeerProcess {
    fn drop(&mut self) {
        // Closing its input ends a peer that is between jobs; one still working is killed.
        if let Some(mut r) = self.running.take() {
            drop(r.stdin);
            for _ in 0..50 {
                if matches!(r.child.try_wait(), Ok(Some(_))) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
            let _ = r.child.kill();
            let _ = r.child.wait();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// A stand-in that talks on standard output from Python and from file descriptor 1 directly (as a C++
    /// library does) before and after each answer, fails on one job, dies on another, and sleeps on a third.
    const CHATTY: &str = r#"
import os, sys, time
print("warning: a peer's banner on standard output", flush=True)
def handle(job):
    print("warning: before the answer", flush=True)
    os.write(1, b"[Open3D WARNING] written on descriptor 1\n")
    if job["do"] == "raise":
        raise ValueError("no features")
    if job["do"] == "die":
        os._exit(3)
    if job["do"] == "hang":
        time.sleep(60)
    sys.stdout.write("{\"transform\": \"not this\"}\n")
    sys.stdout.flush()
    return {"echo": job["n"]}
serve(handle)
"#;

    #[test]
    fn answers_come_on_their_own_channel_and_a_failed_job_leaves_the_next_one_working() {
        let log = std::env::temp_dir().join(format!("cofinet-peer-test-{}.log", std::process::id()));
        let _ = std::fs::remove_file(&log);
        let mut peer = PeerProcess::new(Path::new("python3"), CHATTY, &log);
        let limit = Duration::from_secs(20);
        let mut ask = |what: &str, n: u32| peer.ask(&json!({"do": what, "n": n}), limit);
        assert_eq!(ask("answer", 1).expect("answered"), json!({"echo": 1}));
        assert_eq!(ask("answer", 2).expect("answered"), json!({"echo": 2}));
        let e = ask("raise", 3).expect_err("the peer raised");
        assert!(e.contains("ValueError: no features"), "{e}");
        assert_eq!(ask("answer", 4).expect("answered after a failed job"), json!({"echo": 4}));
        let e = ask("die", 5).expect_err("the peer died");
        assert!(e.contains("exited"), "{e}");
        assert_eq!(ask("answer", 6).expect("answered by a fresh peer"), json!({"echo": 6}));
        let e = peer.ask(&json!({"do": "hang", "n": 7}), Duration::from_millis(500)).expect_err("no answer in time");
        assert!(e.contains("no answer within"), "{e}");
        assert_eq!(peer.ask(&json!({"do": "answer", "n": 8}), limit).expect("answered"), json!({"echo": 8}));
        drop(peer);
        let logged = std::fs::read_to_string(&log).expect("the log");
        assert!(logged.contains("a peer's banner") && logged.contains("written on descriptor 1"), "{logged}");
        assert!(logged.contains("not this"), "{logged}");
        let _ = std::fs::remove_file(&log);
    }
}
