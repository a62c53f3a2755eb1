//! Hosts in network namespaces, for tests that need separate machines: a thin Rust
//! side of `scripts/netns-mesh.sh` (which makes and breaks the network) plus processes
//! started inside a host and a fleet observer running in the `obs` host. Root only:
//! [`Net::up`] says why and returns `None` where namespaces cannot be made. Everything
//! is removed when the [`Net`] is dropped, also when a test fails.

use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};

/// A network of K hosts `h0..h(K-1)` and an observer host `obs` on one bridge.
pub struct Net {
    prefix: String,
    script: PathBuf,
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

impl Net {
    /// Makes the network, named after `label` and this process; `None` (with the reason
    /// on stderr) when not root or when namespaces cannot be made here.
    pub fn up(label: &str, hosts: usize) -> Option<Self> {
        if !is_root() {
            eprintln!("SKIPPED: network namespace tests need root (run the suite as root to include them)");
            return None;
        }
        let net = Self {
            prefix: format!("{label}{}", std::process::id() % 100_000),
            script: crate::workspace_root().join("scripts").join("netns-mesh.sh"),
        };
        if let Err(e) = net.run(&["up", &hosts.to_string()]) {
            eprintln!("SKIPPED: cannot make network namespaces here: {e}");
            return None;
        }
        Some(net)
    }

    /// Runs `netns-mesh.sh ARGS` (with this workspace's `net-delay` for `delay` on a
    /// kernel without netem); the error carries its stderr.
    pub fn run(&self, args: &[&str]) -> Result<(), String> {
        let out = Command::new(&self.script)
            .args(args)
            .env("PREFIX", &self.prefix)
            .env("NET_DELAY", crate::binary("net-delay"))
            .env("NET_DELAY_REPORTS", self.delay_reports_dir())
            .output()
            .map_err(|e| format!("{}: {e}", self.script.display()))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(String::from_utf8_lossy(&out.stderr).trim().to_owned())
        }
    }

    fn delay_reports_dir(&self) -> PathBuf {
        std::env::temp_dir().join(format!("{}-net-delay", self.prefix))
    }

    /// What each host's `net-delay` held, by host, once `clear` has stopped them (empty
    /// where tc netem did the delaying): its JSON exit line.
    pub fn delay_reports(&self) -> BTreeMap<String, serde_json::Value> {
        let Ok(dir) = std::fs::read_dir(self.delay_reports_dir()) else {
            return BTreeMap::new();
        };
        dir.filter_map(Result::ok)
            .filter_map(|e| {
                let host = e.path().file_stem()?.to_str()?.to_owned();
                let text = std::fs::read_to_string(e.path()).ok()?;
                Some((host, serde_json::from_str(&text).ok()?))
            })
            .collect()
    }

    /// Runs `netns-mesh.sh ARGS`, panicking on failure.
    pub fn must(&self, args: &[&str]) {
        if let Err(e) = self.run(args) {
            panic!("netns-mesh.sh {}: {e}", args.join(" "));
        }
    }

    /// Starts a workspace binary inside `host`, stderr to `log`, stdout piped if asked.
    pub fn spawn(&self, host: &str, name: &str, args: &[String], log: &Path, piped: bool) -> std::process::Child {
        let out = if piped { Stdio::piped() } else { Stdio::null() };
        self.spawn_with(host, name, args, log, out)
    }

    /// Starts a workspace binary inside `host`, stderr to `log`, stdout to the file `out`.
    pub fn spawn_to(&self, host: &str, name: &str, args: &[String], log: &Path, out: &Path) -> std::process::Child {
        let file = std::fs::File::create(out).unwrap_or_else(|e| panic!("cannot create {}: {e}", out.display()));
        self.spawn_with(host, name, args, log, file.into())
    }

    fn spawn_with(&self, host: &str, name: &str, args: &[String], log: &Path, out: Stdio) -> std::process::Child {
        let err = std::fs::File::create(log).unwrap_or_else(|e| panic!("cannot create {}: {e}", log.display()));
        Command::new(&self.script)
            .env("PREFIX", &self.prefix)
            .args(["exec", host])
            .arg(crate::binary(name))
            .args(args)
            .stdout(out)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name} in {host}: {e}"))
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        let _ = self.run(&["down"]);
        let _ = std::fs::remove_dir_all(self.delay_reports_dir());
    }
}

/// The latest state line `fleet-watch` printed for each robot.
pub type Seen = Arc<Mutex<BTreeMap<String, serde_json::Value>>>;

/// `fleet-watch` on `fleet` in the `obs` host (with `extra` arguments, e.g. TLS files);
/// its lines land in the returned map, and all of them in `log` with the extension
/// `jsonl` (its stderr goes to `log`).
pub fn watch(net: &Net, fleet: &str, extra: &[String], log: &Path) -> (std::process::Child, Seen) {
    let mut args = vec!["--fleet".to_owned(), fleet.to_owned()];
    args.extend_from_slice(extra);
    let mut child = net.spawn("obs", "fleet-watch", &args, log, true);
    let seen: Seen = Arc::default();
    let (stdout, map) = (child.stdout.take(), seen.clone());
    let mut lines_file = std::fs::File::create(log.with_extension("jsonl")).ok();
    std::thread::spawn(move || {
        let Some(stdout) = stdout else { return };
        for line in std::io::BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Some(f) = &mut lines_file {
                let _ = writeln!(f, "{line}");
            }
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&line)
                && v["kind"] == "state"
                && let (Some(id), Ok(mut m)) = (v["id"].as_str().map(str::to_owned), map.lock())
            {
                m.insert(id, v);
            }
        }
    });
    (child, seen)
}
