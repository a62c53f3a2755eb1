//! # mesh-tests: workspace integration tests
//!
//! The tests under `tests/tests/` start the real binaries (and, with the mesh, real
//! zenoh sessions on loopback) and check what a user would see: reports, exit codes,
//! error messages. This library holds only helpers they share.

pub mod netns;
pub mod ros2_msgs;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The workspace root (the parent of this crate's folder). Taken from the
/// `CARGO_MANIFEST_DIR` that `cargo test` sets when it runs a test, not the one compiled
/// in: a shared target dir may hold this library as built from another checkout.
pub fn workspace_root() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".."))
}

/// A scenario shipped in `scenarios/`.
pub fn scenario(name: &str) -> PathBuf {
    workspace_root().join("scenarios").join(name)
}

/// A workspace binary built beside the running test (`cargo test --workspace --all-targets` builds
/// every member's binaries into the same profile folder as the test executables).
pub fn binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    // <target>/<profile>/deps/<test> -> <target>/<profile>/<name>
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let path = profile_dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.exists(),
        "{} is not built; run the tests with `cargo test --workspace --all-targets`",
        path.display()
    );
    path
}

/// Runs a workspace binary to completion with `args`.
pub fn run(name: &str, args: &[&str]) -> Output {
    Command::new(binary(name))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot start {name}: {e}"))
}

/// A fresh, empty scratch folder for one test, removed when dropped (kept, and named on
/// stderr, when `MESH_TESTS_KEEP` is set: the logs of a failed run to read).
pub struct Scratch(PathBuf);

impl Scratch {
    /// A folder under the system temp dir named after `label` and this process.
    pub fn new(label: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("mesh-tests-{label}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
        Self(dir)
    }

    /// A path inside the folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::env::var_os("MESH_TESTS_KEEP").is_some() {
            eprintln!("kept {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A TCP port on 127.0.0.1 that was free a moment ago, for a server a test starts.
///
/// Ports come from 20000-31999, below the kernel's ephemeral range (32768 and up), so a
/// port the OS hands out to some other socket (an outgoing connection, a `:0` bind)
/// cannot take it between this check and the server's bind; a counter shared by the
/// process keeps parallel tests from picking the same one.
pub fn free_port() -> u16 {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let base = 20_000 + (std::process::id() % 40) * 300;
    for _ in 0..12_000 {
        let k = NEXT.fetch_add(1, Ordering::SeqCst);
        let port = (base + k % 12_000) as u16;
        let port = if port >= 32_000 { port - 12_000 } else { port };
        if std::net::TcpListener::bind(("127.0.0.1", port)).is_ok() {
            return port;
        }
    }
    panic!("no free port on 127.0.0.1 in 20000-31999")
}

/// `tcp/127.0.0.1:<port>`.
pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// `tls/127.0.0.1:<port>`.
pub fn tls_endpoint(port: u16) -> String {
    format!("tls/127.0.0.1:{port}")
}

/// Issues certificates with `scripts/fleet-certs.sh` into `dir`: a fleet CA (unless `dir`
/// already has one) and `<name>.crt`/`<name>.key` for every name. Panics on failure.
pub fn fleet_certs(dir: &Path, names: &[&str]) {
    let script = workspace_root().join("scripts").join("fleet-certs.sh");
    let out = Command::new("bash")
        .arg(&script)
        .arg(dir)
        .args(names)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", script.display()));
    assert!(
        out.status.success(),
        "{} failed: {}",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A child process killed (SIGKILL, no goodbye) when dropped.
pub struct Child {
    child: std::process::Child,
    /// Where its stderr goes.
    pub log: PathBuf,
}

impl Child {
    /// Starts a workspace binary with `args`, stderr to `log`, stdout discarded.
    pub fn spawn(name: &str, args: &[String], log: PathBuf) -> Self {
        Self::spawn_to(name, args, log, None)
    }

    /// As [`Child::spawn`], with stdout to the file `out` if given.
    pub fn spawn_to(name: &str, args: &[String], log: PathBuf, out: Option<&Path>) -> Self {
        Self::spawn_env(name, args, &[], log, out)
    }

    /// As [`Child::spawn_to`], with environment variables `env` set for the child.
    pub fn spawn_env(name: &str, args: &[String], env: &[(&str, &str)], log: PathBuf, out: Option<&Path>) -> Self {
        let create =
            |p: &Path| std::fs::File::create(p).unwrap_or_else(|e| panic!("cannot create {}: {e}", p.display()));
        let err = create(&log);
        let stdout = out.map_or_else(std::process::Stdio::null, |p| create(p).into());
        let child = Command::new(binary(name))
            .args(args)
            .envs(env.iter().copied())
            .stdout(stdout)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        Self { child, log }
    }

    /// Kills it without warning and waits for it to be gone.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Sends SIGTERM (a polite stop) and waits up to `timeout` for it to exit; true if it did.
    pub fn terminate(&mut self, timeout: std::time::Duration) -> bool {
        self.signal("-TERM", timeout)
    }

    /// Freezes it (SIGSTOP): its sockets stay open and it says nothing, as a hung host
    /// or a robot whose radio dropped looks to its peers.
    pub fn freeze(&self) {
        let _ = Command::new("kill")
            .args(["-STOP", &self.child.id().to_string()])
            .status();
    }

    /// Sends SIGINT (Ctrl-C) and waits up to `timeout` for it to exit; true if it did.
    pub fn interrupt(&mut self, timeout: std::time::Duration) -> bool {
        self.signal("-INT", timeout)
    }

    fn signal(&mut self, signal: &str, timeout: std::time::Duration) -> bool {
        let pid = self.child.id().to_string();
        let _ = Command::new("kill").args([signal, &pid]).status();
        let deadline = std::time::Instant::now() + timeout;
        while std::time::Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return true;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        false
    }
}

impl Drop for Child {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The keys of the liveliness tokens that `session` gets for `key_expr`, from one query.
pub async fn liveliness_tokens(session: &zenoh::Session, key_expr: &str) -> Vec<String> {
    let replies = session
        .liveliness()
        .get(key_expr.to_owned())
        .await
        .unwrap_or_else(|e| panic!("cannot query the tokens of {key_expr}: {e}"));
    let mut tokens = Vec::new();
    while let Ok(r) = replies.recv_async().await {
        if let Ok(sample) = r.result() {
            tokens.push(sample.key_expr().as_str().to_owned());
        }
    }
    tokens
}

/// Polls `condition` every 20 ms until it holds or `timeout` passes; true if it held.
pub async fn wait_for(timeout: std::time::Duration, mut condition: impl FnMut() -> bool) -> bool {
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        if condition() {
            return true;
        }
        if tokio::time::Instant::now() >= deadline {
            return false;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
}

/// A passive test session that watches a fleet (through `mesh_node::watch`): the latest
/// state of every robot and which liveliness tokens are present. It declares no token
/// and never publishes, so no robot counts it as a neighbour.
pub struct Watcher {
    /// The session (tests may also publish with it, as an operator or a rogue).
    pub session: zenoh::Session,
    /// Latest decoded state per robot id.
    pub states: std::sync::Arc<std::sync::Mutex<std::collections::BTreeMap<String, mesh_node::wire::StateMsg>>>,
    /// Ids whose liveliness token is present.
    pub alive: std::sync::Arc<std::sync::Mutex<std::collections::BTreeSet<String>>>,
    _watch: mesh_node::watch::Watch,
}

impl Watcher {
    /// Connects to `connect` (loopback endpoints; multicast and gossip autoconnect off).
    pub async fn new(fleet: mesh_node::keys::Fleet, connect: Vec<String>) -> Self {
        let settings = mesh_node::mesh::MeshSettings::explicit(vec![endpoint(free_port())], connect);
        Self::with_settings(fleet, &settings).await
    }

    /// Opens its session with `settings` (e.g. with a TLS identity).
    pub async fn with_settings(fleet: mesh_node::keys::Fleet, settings: &mesh_node::mesh::MeshSettings) -> Self {
        use mesh_node::watch::Watched;
        let session = mesh_node::mesh::open(settings)
            .await
            .unwrap_or_else(|e| panic!("watcher session: {e}"));
        let states: std::sync::Arc<std::sync::Mutex<std::collections::BTreeMap<String, mesh_node::wire::StateMsg>>> =
            Default::default();
        let alive: std::sync::Arc<std::sync::Mutex<std::collections::BTreeSet<String>>> = Default::default();
        let (s, a) = (states.clone(), alive.clone());
        let on = std::sync::Arc::new(move |w: Watched| match w {
            Watched::State(m) => {
                if let Ok(mut map) = s.lock() {
                    map.insert(m.id.to_string(), m);
                }
            }
            Watched::Alive { id, present } => {
                if let Ok(mut set) = a.lock() {
                    if present {
                        set.insert(id.to_string());
                    } else {
                        set.remove(id.as_str());
                    }
                }
            }
            _ => {}
        });
        let watch = mesh_node::watch::Watch::start(&session, fleet, on)
            .await
            .unwrap_or_else(|e| panic!("{e}"));
        Self {
            session,
            states,
            alive,
            _watch: watch,
        }
    }

    /// A copy of the latest states.
    pub fn snapshot(&self) -> std::collections::BTreeMap<String, mesh_node::wire::StateMsg> {
        self.states.lock().map(|m| m.clone()).unwrap_or_default()
    }
}

/// Formation error (m) and heading spread (rad) of `states` against `offsets`, with the
/// fleet metrics of `mesh_node::metrics`; `None` unless every robot of `offsets` has a state.
pub fn fleet_metrics(
    states: &std::collections::BTreeMap<String, mesh_node::wire::StateMsg>,
    offsets: &[(String, nalgebra::Vector2<f64>)],
) -> Option<(f64, f64)> {
    let mut poses = Vec::new();
    let mut offs = Vec::new();
    for (id, o) in offsets {
        poses.push(states.get(id)?.pose);
        offs.push(*o);
    }
    let e = mesh_node::metrics::formation_error_m(&poses, &offs)?;
    Some((e, mesh_node::metrics::heading_spread_rad(&poses)))
}

/// Whether every robot of `states` holds formation `rev` and the fleet is formed against
/// `offsets` (formation error and heading spread under the converged thresholds).
pub fn formed(
    states: &std::collections::BTreeMap<String, mesh_node::wire::StateMsg>,
    offsets: &[(String, nalgebra::Vector2<f64>)],
    rev: u64,
) -> bool {
    use mesh_node::metrics::{CONVERGED_FORMATION_ERROR_M, CONVERGED_HEADING_SPREAD_RAD};
    states.values().all(|m| m.rev == rev)
        && fleet_metrics(states, offsets)
            .is_some_and(|(e, h)| e < CONVERGED_FORMATION_ERROR_M && h < CONVERGED_HEADING_SPREAD_RAD)
}

/// What a decoded `.rrd` recording holds, per entity path (data store only, not the
/// blueprint).
#[derive(Debug, Default)]
pub struct Recording {
    /// Rows per entity path (leading `/`), summed over the chunks on the timelines
    /// (static data, such as series names, is not counted).
    pub rows: std::collections::BTreeMap<String, usize>,
    /// The `world/robots` positions of the row with the highest `step`.
    pub last_robot_positions: Vec<[f32; 2]>,
    /// The largest `step` seen.
    pub last_step: i64,
}

/// Decodes an `.rrd` file (also one cut short: complete messages before the cut count).
pub fn read_recording(path: &Path) -> Result<Recording, String> {
    use rerun::external::re_log_encoding::DecoderApp;
    use rerun::log::{Chunk, LogMsg};
    let file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let decoder = DecoderApp::decode_eager(std::io::BufReader::new(file)).map_err(|e| e.to_string())?;
    let mut out = Recording {
        last_step: -1,
        ..Recording::default()
    };
    let positions = rerun::Points2D::descriptor_positions().component;
    for msg in decoder {
        let msg = msg.map_err(|e| e.to_string())?;
        let LogMsg::ArrowMsg(store, arrow) = msg else { continue };
        if !store.is_recording() {
            continue;
        }
        let chunk = Chunk::from_arrow_msg(&arrow).map_err(|e| e.to_string())?;
        if chunk.is_static() {
            continue;
        }
        let entity = chunk.entity_path().to_string();
        *out.rows.entry(entity.clone()).or_default() += chunk.num_rows();
        if entity == "/world/robots" {
            let step = rerun::TimelineName::from("step");
            let steps: Vec<i64> = chunk
                .timelines()
                .get(&step)
                .map(|c| c.times_raw().to_vec())
                .unwrap_or_default();
            for (row, p) in chunk.iter_slices::<[f32; 2]>(positions).enumerate() {
                let s = steps.get(row).copied().unwrap_or(-1);
                if s >= out.last_step {
                    out.last_step = s;
                    out.last_robot_positions = p.to_vec();
                }
            }
        }
    }
    Ok(out)
}
