//! # mesh-tests: workspace integration tests
//!
//! The tests under `tests/tests/` start the real binaries (and, with the mesh, real
//! zenoh sessions on loopback) and check what a user would see: reports, exit codes,
//! error messages. This library holds only helpers they share.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The workspace root (the parent of this crate's folder).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".."))
}

/// A scenario shipped in `scenarios/`.
pub fn scenario(name: &str) -> PathBuf {
    workspace_root().join("scenarios").join(name)
}

/// A workspace binary built beside the running test (`cargo test --workspace` builds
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
        "{} is not built; run the tests with `cargo test --workspace`",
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

/// A fresh, empty scratch folder for one test, removed when dropped.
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
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
