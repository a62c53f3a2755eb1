//! Radio links between zenoh sessions on loopback, made and broken as robots move.
//!
//! Zenoh's public API fixes a session's connect endpoints when it opens, so a link
//! cannot be added or dropped afterwards. A radio is therefore emulated in front of the
//! sessions: one TCP relay on 127.0.0.1 per pair of robots, which robot `j` dials in
//! place of robot `i < j`'s own endpoint, and which carries bytes only while the pair is
//! within range.
//!
//! - **In range:** the relay accepts the connection waiting in its backlog, dials `i`
//!   and copies bytes both ways, so the two sessions link as if directly.
//! - **Out of range:** the relay closes both sockets (the sessions see the link drop, as
//!   a radio that loses its peer) and accepts nothing: zenoh's reconnect attempt waits
//!   in the backlog, unanswered, until the pair is in range again or zenoh gives the
//!   attempt up and tries anew. An out-of-range pair costs one idle socket, no CPU.
//!
//! So each session carries only the links of robots it can reach, and a put goes to
//! its neighbours rather than to the whole fleet. A pair costs a listening socket and a
//! dialling one, which bounds the fleet by the process's file descriptors (about
//! 140 robots under a limit of 20 000).

use nalgebra::Vector2;
use std::io;
use std::net::SocketAddr;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio::task::JoinHandle;

/// One pair's relay: whether the pair is in range, and its task.
struct Relay {
    pair: (usize, usize),
    in_range: watch::Sender<bool>,
    task: JoinHandle<()>,
}

/// The radio of a simulated fleet (see the module docs).
#[derive(Default)]
pub struct Radio {
    /// Each robot's own listening address, in the order they joined.
    listening: Vec<SocketAddr>,
    relays: Vec<Relay>,
}

impl Radio {
    /// Opens the relays from the next robot to every robot already on the radio, all out
    /// of range, and returns the endpoints the next robot connects to.
    pub async fn relays_for_next(&mut self) -> io::Result<Vec<String>> {
        let next = self.listening.len();
        let mut endpoints = Vec::with_capacity(next);
        for (i, target) in self.listening.iter().copied().enumerate() {
            let listener = TcpListener::bind(SocketAddr::from(([127, 0, 0, 1], 0))).await?;
            endpoints.push(format!("tcp/{}", listener.local_addr()?));
            let (in_range, watch) = watch::channel(false);
            let task = tokio::spawn(relay(listener, target, watch));
            self.relays.push(Relay {
                pair: (i, next),
                in_range,
                task,
            });
        }
        Ok(endpoints)
    }

    /// Puts the next robot on the radio, listening at `endpoint` (a zenoh locator such
    /// as `tcp/127.0.0.1:40000`).
    pub fn joined(&mut self, endpoint: &str) -> io::Result<()> {
        let address = endpoint
            .split_once('/')
            .and_then(|(_, a)| a.parse::<SocketAddr>().ok())
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, format!("not a TCP locator: {endpoint}")))?;
        self.listening.push(address);
        Ok(())
    }

    /// Links every pair within `range_m` of each other at `positions_m` (index = the
    /// order robots joined) and breaks the others; returns how many pairs are linked.
    pub fn set_range(&self, positions_m: &[Vector2<f64>], range_m: f64) -> usize {
        let mut linked = 0;
        for r in &self.relays {
            let (i, j) = r.pair;
            let up = match (positions_m.get(i), positions_m.get(j)) {
                (Some(a), Some(b)) => (a - b).norm() <= range_m,
                _ => false,
            };
            linked += usize::from(up);
            r.in_range.send_if_modified(|now| std::mem::replace(now, up) != up);
        }
        linked
    }
}

impl Drop for Radio {
    fn drop(&mut self) {
        for r in &self.relays {
            r.task.abort();
        }
    }
}

/// One pair's relay loop: one connection at a time, carried while in range.
async fn relay(listener: TcpListener, target: SocketAddr, mut in_range: watch::Receiver<bool>) {
    loop {
        if in_range.wait_for(|up| *up).await.is_err() {
            return;
        }
        let accepted = tokio::select! {
            a = listener.accept() => a,
            _ = in_range.wait_for(|up| !*up) => continue,
        };
        let Ok((mut near, _)) = accepted else { continue };
        let Ok(mut far) = TcpStream::connect(target).await else {
            continue;
        };
        // zenoh batches its own writes; the relay must not add Nagle's delay on top.
        let _ = near.set_nodelay(true);
        let _ = far.set_nodelay(true);
        tokio::select! {
            _ = tokio::io::copy_bidirectional(&mut near, &mut far) => {}
            _ = in_range.wait_for(|up| !*up) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    /// Bytes pass while in range; out of range the connection is closed and a new one
    /// waits unanswered; back in range it is carried.
    #[tokio::test]
    async fn a_relay_carries_bytes_only_in_range() -> io::Result<()> {
        let server = TcpListener::bind("127.0.0.1:0").await?;
        let mut radio = Radio::default();
        radio.joined(&format!("tcp/{}", server.local_addr()?))?;
        let endpoints = radio.relays_for_next().await?;
        let relay_address = endpoints[0].trim_start_matches("tcp/").to_owned();
        let far = [Vector2::new(0.0, 0.0), Vector2::new(10.0, 0.0)];
        let near = [Vector2::new(0.0, 0.0), Vector2::new(1.0, 0.0)];
        assert_eq!(radio.set_range(&near, 2.0), 1);

        let mut client = TcpStream::connect(&relay_address).await?;
        let (mut accepted, _) = server.accept().await?;
        client.write_all(b"ping").await?;
        let mut buf = [0u8; 4];
        accepted.read_exact(&mut buf).await?;
        assert_eq!(&buf, b"ping");

        assert_eq!(radio.set_range(&far, 2.0), 0);
        // The relay closes both sides: each reads the end of the stream.
        assert_eq!(accepted.read(&mut buf).await?, 0);
        let mut rest = Vec::new();
        assert!(client.read_to_end(&mut rest).await.map_or(true, |n| n == 0));

        // A new attempt waits in the backlog: nothing reaches the server ...
        let mut waiting = TcpStream::connect(&relay_address).await?;
        waiting.write_all(b"late").await?;
        let nothing = tokio::time::timeout(std::time::Duration::from_millis(200), server.accept()).await;
        assert!(nothing.is_err(), "a pair out of range was linked");
        // ... until the pair is in range again.
        radio.set_range(&near, 2.0);
        let (mut accepted, _) = tokio::time::timeout(std::time::Duration::from_secs(5), server.accept())
            .await
            .map_err(|_| io::Error::other("the pair in range again was not linked"))??;
        accepted.read_exact(&mut buf).await?;
        assert_eq!(&buf, b"late");
        Ok(())
    }
}
