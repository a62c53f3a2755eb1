//! The passive watcher: subscribers on a fleet's states, digests, liveliness tokens,
//! formations and stops that decode what they hear (through one [`Inbox`], so
//! rejections are counted the way a robot counts them) and hand it on as typed
//! [`Watched`] events. It declares no token and publishes nothing, so no robot counts
//! it as a neighbour. `mesh-node list`, the operator commands' acknowledgements,
//! `mesh-viz` and the tests all watch through it.

use crate::RobotId;
use crate::controller::Formation;
use crate::inbox::Inbox;
use crate::keys::Fleet;
use crate::mesh::MeshError;
use crate::wire::{DigestMsg, StateMsg, StopMsg};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use zenoh::sample::SampleKind;

/// Something a watcher heard, decoded.
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)] // states are most of what is heard: boxing each would allocate each
pub enum Watched {
    /// A robot's state.
    State(StateMsg),
    /// A robot's digest of the fleet.
    Digest(DigestMsg),
    /// A robot's liveliness token appeared (`present`) or went.
    Alive {
        /// Whose.
        id: RobotId,
        /// True when it appeared.
        present: bool,
    },
    /// A formation an operator published, or a robot answered a query with.
    Formation(Formation),
    /// A stop or resume an operator published, or a robot passed on.
    Stop(StopMsg),
    /// A message that did not decode.
    Rejected {
        /// Who sent it.
        sender: String,
        /// Why.
        reason: &'static str,
        /// True when this sender's rejections were not reported within the last second.
        log_now: bool,
    },
}

/// A callback that takes what a watcher heard (called on zenoh's threads).
pub type OnWatched = Arc<dyn Fn(Watched) + Send + Sync>;

/// A running watcher: keep it as long as it should listen.
pub struct Watch {
    querier: Querier,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

/// Asks the robots for their formation on a watcher's behalf (cheap to clone, so a
/// background task can keep asking).
#[derive(Clone)]
pub struct Querier {
    session: zenoh::Session,
    fleet: Fleet,
    inbox: Arc<Mutex<Inbox>>,
    on: OnWatched,
}

fn zerr(e: zenoh::Error) -> MeshError {
    MeshError::Zenoh(e.to_string())
}

/// Decodes with the shared inbox and hands the result on.
fn decode(
    inbox: &Mutex<Inbox>,
    on: &OnWatched,
    read: impl FnOnce(&mut Inbox) -> Result<Watched, crate::inbox::Rejected>,
) {
    let result = read(&mut inbox.lock().unwrap_or_else(|p| p.into_inner()));
    match result {
        Ok(w) => on(w),
        Err(r) => on(Watched::Rejected {
            sender: r.sender,
            reason: r.reject.reason.as_str(),
            log_now: r.log_now,
        }),
    }
}

impl Watch {
    /// Starts watching `fleet` on `session`; `on` gets every event. Liveliness tokens
    /// that existed before the watcher started are reported too.
    pub async fn start(session: &zenoh::Session, fleet: Fleet, on: OnWatched) -> Result<Self, MeshError> {
        let inbox: Arc<Mutex<Inbox>> = Arc::default();
        let mut subscribers = Vec::new();
        type Reader = fn(&mut Inbox, &str, &[u8]) -> Result<Watched, crate::inbox::Rejected>;
        let keyed: [(&'static str, String, Reader); 3] = [
            ("state", fleet.state_all(), |inbox, id, b| {
                inbox.state(id, b, 0.0).map(Watched::State)
            }),
            ("digest", fleet.digest_all(), |inbox, id, b| {
                inbox.digest(id, b, 0.0).map(Watched::Digest)
            }),
            ("relay/stop", fleet.relay_stop_all(), |inbox, id, b| {
                inbox.stop(id, b, 0.0).map(|a| Watched::Stop(a.command))
            }),
        ];
        for (kind, key, read) in keyed {
            let (inbox, on) = (inbox.clone(), on.clone());
            subscribers.push(
                session
                    .declare_subscriber(key)
                    .callback(move |sample| {
                        if let Some(id) = fleet.id_in(kind, sample.key_expr().as_str()) {
                            let bytes = sample.payload().to_bytes();
                            decode(&inbox, &on, |i| read(i, id, &bytes));
                        }
                    })
                    .await
                    .map_err(zerr)?,
            );
        }
        let plain: [(String, Reader); 2] = [
            (fleet.formation(), |inbox, _, b| {
                inbox
                    .formation("formation", b, 0.0)
                    .map(|a| Watched::Formation(a.command))
            }),
            (fleet.stop(), |inbox, _, b| {
                inbox.stop("stop", b, 0.0).map(|a| Watched::Stop(a.command))
            }),
        ];
        for (key, read) in plain {
            let (inbox, on) = (inbox.clone(), on.clone());
            subscribers.push(
                session
                    .declare_subscriber(key)
                    .callback(move |sample| {
                        let bytes = sample.payload().to_bytes();
                        decode(&inbox, &on, |i| read(i, "", &bytes));
                    })
                    .await
                    .map_err(zerr)?,
            );
        }
        let alive_on = on.clone();
        subscribers.push(
            session
                .liveliness()
                .declare_subscriber(fleet.alive_all())
                .history(true)
                .callback(move |sample| {
                    if let Some(id) = fleet.id_in("alive", sample.key_expr().as_str())
                        && let Ok(id) = RobotId::new(id)
                    {
                        let present = sample.kind() == SampleKind::Put;
                        alive_on(Watched::Alive { id, present });
                    }
                })
                .await
                .map_err(zerr)?,
        );
        Ok(Self {
            querier: Querier {
                session: session.clone(),
                fleet,
                inbox,
                on,
            },
            _subscribers: subscribers,
        })
    }

    /// The formation querier of this watcher.
    pub fn querier(&self) -> Querier {
        self.querier.clone()
    }
}

impl Querier {
    /// Asks every reachable robot for the formation it holds, waiting up to `timeout`;
    /// each answer is handed on as [`Watched::Formation`] (so a watcher started after the
    /// last formation command learns it) and the highest revision is returned.
    pub async fn query_formation(&self, timeout: Duration) -> Result<Option<Formation>, MeshError> {
        let mut best: Option<Formation> = None;
        for bytes in crate::mesh::query_formation(&self.session, &self.fleet, timeout).await? {
            let decoded = self
                .inbox
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .formation("formation", &bytes, 0.0)
                .map(|a| a.command);
            if let Ok(f) = decoded {
                (self.on)(Watched::Formation(f.clone()));
                if best.as_ref().is_none_or(|b| f.rev > b.rev) {
                    best = Some(f);
                }
            }
        }
        Ok(best)
    }
}
