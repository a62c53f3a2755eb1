//! Where a recording goes: an `.rrd` file, a running viewer, a viewer spawned for the
//! run, or a file and a viewer at once.
//!
//! A viewer URL is checked for a listener before use: a gRPC sink aimed at nobody queues
//! and can block the run, so an unreachable viewer is an error up front. A viewer that
//! goes away mid-stream only loses the live view; the file sink, when there is one, keeps
//! everything.

use crate::VizError;
use rerun::sink::{FileSink, GrpcSink, LogSink};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::path::PathBuf;
use std::time::Duration;

/// The default viewer URL (a `rerun` viewer started with no arguments listens there).
pub const DEFAULT_VIEWER_URL: &str = rerun::DEFAULT_CONNECT_URL;

/// What to record into.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Output {
    /// Write an `.rrd` file here.
    pub rrd: Option<PathBuf>,
    /// Stream to the viewer at this URL (`rerun+http://HOST:PORT/proxy`).
    pub connect: Option<String>,
    /// Spawn a viewer (the `rerun` executable on PATH) and stream to it.
    pub spawn: bool,
}

impl Output {
    /// True when nothing would be recorded.
    pub fn is_empty(&self) -> bool {
        self.rrd.is_none() && self.connect.is_none() && !self.spawn
    }
}

fn host_port(url: &str) -> Option<SocketAddr> {
    let rest = url.split_once("://").map_or(url, |(_, r)| r);
    let authority = rest.split('/').next()?;
    authority.to_socket_addrs().ok()?.next()
}

fn reachable(url: &str) -> Result<(), VizError> {
    let addr = host_port(url).ok_or_else(|| VizError::Viewer(format!("cannot read a host:port in {url:?}")))?;
    TcpStream::connect_timeout(&addr, Duration::from_secs(1))
        .map(drop)
        .map_err(|e| VizError::Viewer(format!("no Rerun viewer at {url} ({e}); start one with `rerun`")))
}

/// Opens a recording for `app_id` with the default layout, into `output`.
pub fn open(app_id: &'static str, output: &Output) -> Result<rerun::RecordingStream, VizError> {
    let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
    if let Some(path) = &output.rrd {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| VizError::File(format!("cannot create {}: {e}", dir.display())))?;
        }
        let file = FileSink::new(path).map_err(|e| VizError::File(format!("{}: {e}", path.display())))?;
        sinks.push(Box::new(file));
    }
    let mut viewer_url = output.connect.clone();
    if output.spawn {
        let opts = rerun::SpawnOptions::default();
        rerun::spawn(&opts).map_err(|e| match e {
            rerun::SpawnError::ExecutableNotFoundInPath { .. } => VizError::Viewer(
                "the Rerun viewer (`rerun`) is not on PATH: install it with `pip install rerun-sdk==0.36.3`".into(),
            ),
            other => VizError::Viewer(format!("cannot spawn the Rerun viewer: {other}")),
        })?;
        viewer_url.get_or_insert_with(|| opts.connect_addr().to_string());
    }
    if let Some(url) = &viewer_url {
        let url = if url.contains("://") {
            url.clone()
        } else {
            format!("rerun+http://{url}/proxy")
        };
        if !output.spawn {
            reachable(&url)?;
        }
        let uri = url.parse().map_err(|e| VizError::Viewer(format!("{url}: {e}")))?;
        sinks.push(Box::new(GrpcSink::new(uri)));
    }
    let rec = rerun::RecordingStreamBuilder::new(app_id)
        .enabled(true)
        .set_sinks(sinks)?;
    crate::blueprint::send_default(&rec)?;
    Ok(rec)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_give_their_socket() {
        assert_eq!(
            host_port("rerun+http://127.0.0.1:9876/proxy"),
            Some("127.0.0.1:9876".parse().unwrap())
        );
        assert_eq!(host_port("nonsense"), None);
    }

    #[test]
    fn an_absent_viewer_is_an_error_not_a_hang() {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let out = Output {
            connect: Some(format!("rerun+http://127.0.0.1:{port}/proxy")),
            ..Output::default()
        };
        assert!(matches!(open("t", &out), Err(VizError::Viewer(_))));
    }
}
