//! # mesh-tests: workspace integration tests
//!
//! The tests under `tests/tests/` start the real binaries (and, with the mesh, real
//! zenoh sessions on loopback) and check what a user would see: reports, exit codes,
//! error messages. This library holds only helpers they share.

use std::path::{Path, PathBuf};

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
