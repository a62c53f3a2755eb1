//! Shared by the pty tests: `create-emu` as a child process, a port reader with
//! deadlines, and waiting for a condition.

#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)] // test code; each test file uses a part

use bridge_create::oi::packet::Sensors;
use bridge_create::oi::stream::StreamParser;
use std::io::{BufRead, BufReader, Read};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A running `create-emu`; killed when dropped.
pub struct Emu {
    child: Child,
    stdout: BufReader<ChildStdout>,
    /// The pty it serves (the latest one, after a reconnect).
    pub path: String,
}

impl Emu {
    /// Starts `create-emu ARGS` and reads the pty path it prints.
    pub fn start(args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_create-emu"))
            .args(args)
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut stdout = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        stdout.read_line(&mut line).unwrap();
        assert!(line.starts_with("/dev/"), "create-emu printed {line:?}");
        Self {
            child,
            stdout,
            path: line.trim().to_owned(),
        }
    }

    /// Opens the pty as a host would.
    pub fn open(&self) -> std::fs::File {
        std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&self.path)
            .unwrap()
    }

    /// Ends it with SIGTERM and returns its exit line (the true pose, the faults and the
    /// drive-command intervals) as JSON.
    pub fn finish(mut self) -> serde_json::Value {
        let pid = nix::unistd::Pid::from_raw(self.child.id() as i32);
        nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
        let mut last = String::new();
        let mut line = String::new();
        while self.stdout.read_line(&mut line).unwrap() > 0 {
            last = std::mem::take(&mut line);
        }
        assert!(self.child.wait().unwrap().success());
        serde_json::from_str(&last).unwrap_or_else(|e| panic!("exit line {last:?}: {e}"))
    }
}

impl Drop for Emu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Reads the port on a thread into a channel, so every wait has a deadline.
pub fn reader(mut port: std::fs::File) -> mpsc::Receiver<Vec<u8>> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut buf = [0u8; 256];
        while let Ok(n) = port.read(&mut buf) {
            if n == 0 || tx.send(buf[..n].to_vec()).is_err() {
                break;
            }
        }
    });
    rx
}

/// Every frame that arrives within `window`.
pub fn frames_for(rx: &mpsc::Receiver<Vec<u8>>, parser: &mut StreamParser, window: Duration) -> Vec<Sensors> {
    let deadline = Instant::now() + window;
    let mut out = Vec::new();
    while let Some(left) = deadline.checked_duration_since(Instant::now()) {
        if let Ok(bytes) = rx.recv_timeout(left) {
            parser.push(&bytes);
            while let Some(s) = parser.next_frame() {
                out.push(s);
            }
        }
    }
    out
}

/// The first `n` bytes the port answers within 2 s.
pub fn reply(rx: &mpsc::Receiver<Vec<u8>>, n: usize) -> Vec<u8> {
    let mut reply = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(2);
    while reply.len() < n && Instant::now() < deadline {
        if let Ok(b) = rx.recv_timeout(Duration::from_millis(100)) {
            reply.extend(b);
        }
    }
    reply
}

/// Polls `condition` every 5 ms until it holds or `timeout` passes.
pub fn wait_for(timeout: Duration, mut condition: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if condition() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    condition()
}
