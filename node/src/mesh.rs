//! The zenoh side of a node: one peer-mode session, the robot's liveliness token, its
//! state and relay publishers, and subscribers for everything else of its fleet.
//! Incoming samples are turned into [`Incoming`] events on two bounded channels
//! ([`Inbound`]): commands and liveliness on one, states and external poses on the
//! other, so a flood of states never delays or drops a stop. The node core decodes them
//! (nothing here interprets payloads); a full channel drops and counts.
//!
//! Zenoh peers in 1.10 do not relay for each other: a robot hears exactly the peers it
//! has a direct session with, which is what "reachable" means here.
//!
//! Optionally the session runs over mutual TLS against a fleet CA ([`TlsIdentity`]) and
//! enforces zenoh access control by certificate common name ([`AccessPolicy`], in
//! [`crate::access`]; the identity is in [`crate::tls`]);
//! `docs/security.md` has the threat model and the rules.

use crate::RobotId;
use crate::access::{AccessPolicy, json_string};
use crate::keys::Fleet;
use crate::tls::{TLS_PREFIX, TlsIdentity};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::mpsc;
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::query::{ConsolidationMode, QueryTarget};
use zenoh::sample::{Locality, SampleKind};

/// How many states and external poses may wait for the node before new ones are
/// dropped.
pub const INCOMING_CAPACITY: usize = 4096;
/// How many commands (formations, stops, relayed stops) and liveliness changes may wait
/// for the node before new ones are dropped.
pub const CONTROL_CAPACITY: usize = 1024;

/// Errors of the zenoh layer.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// A zenoh configuration value or file was refused.
    #[error("zenoh configuration: {0}")]
    Config(String),
    /// Zenoh failed to open the session or declare an entity.
    #[error("zenoh: {0}")]
    Zenoh(String),
}

fn zerr(e: zenoh::Error) -> MeshError {
    MeshError::Zenoh(e.to_string())
}

/// How the session finds and keeps its peers.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshSettings {
    /// A zenoh JSON5 configuration file, used as it is (the fields below except
    /// `listen` and `connect` are then ignored).
    pub zenoh_config_file: Option<PathBuf>,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// Multicast scouting (zero configuration on a shared network segment).
    pub multicast_scouting: bool,
    /// Gossip scouting with autoconnect to the peers it tells of.
    pub gossip_autoconnect: bool,
    /// Link lease, ms: a peer that says nothing for this long is gone.
    pub lease_ms: u64,
    /// Mutual TLS against a fleet CA; `None`: plain TCP, no authentication.
    pub tls: Option<TlsIdentity>,
    /// Zenoh access control by certificate common name (needs `tls`); `None`: none.
    pub access: Option<AccessPolicy>,
    /// Opening the session waits up to zenoh's scouting delay (0.5 s) for the connect
    /// endpoints to link, so that a tool's first put finds its peers. A simulator
    /// opening many robots whose peers may be out of radio range turns this off.
    pub wait_for_peers: bool,
}

impl MeshSettings {
    /// A robot's defaults: multicast scouting and gossip on, a 1 s lease, no explicit
    /// endpoints.
    pub fn robot() -> Self {
        Self {
            zenoh_config_file: None,
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: true,
            gossip_autoconnect: true,
            lease_ms: 1000,
            tls: None,
            access: None,
            wait_for_peers: true,
        }
    }

    /// Explicit endpoints only (multicast off, gossip autoconnect off): the session
    /// forms exactly the links it is told to.
    pub fn explicit(listen: Vec<String>, connect: Vec<String>) -> Self {
        Self {
            listen,
            connect,
            multicast_scouting: false,
            gossip_autoconnect: false,
            ..Self::robot()
        }
    }

    /// The zenoh configuration these settings describe.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, MeshError> {
        let set = |c: &mut zenoh::Config, key: &str, value: String| {
            c.insert_json5(key, &value)
                .map_err(|e| MeshError::Config(format!("{key} = {value}: {e}")))
        };
        let mut c = match &self.zenoh_config_file {
            Some(path) => {
                zenoh::Config::from_file(path).map_err(|e| MeshError::Config(format!("{}: {e}", path.display())))?
            }
            None => {
                let mut c = zenoh::Config::default();
                set(&mut c, "mode", "\"peer\"".into())?;
                set(
                    &mut c,
                    "scouting/multicast/enabled",
                    self.multicast_scouting.to_string(),
                )?;
                let autoconnect = if self.gossip_autoconnect {
                    "[\"router\", \"peer\"]"
                } else {
                    "[]"
                };
                set(&mut c, "scouting/gossip/autoconnect", autoconnect.into())?;
                set(&mut c, "transport/link/tx/lease", self.lease_ms.to_string())?;
                set(&mut c, "transport/link/tx/keep_alive", "4".into())?;
                set(
                    &mut c,
                    "open/return_conditions/connect_scouted",
                    self.wait_for_peers.to_string(),
                )?;
                c
            }
        };
        let list = |v: &[String]| {
            format!(
                "[{}]",
                v.iter().map(|e| format!("{e:?}")).collect::<Vec<_>>().join(", ")
            )
        };
        if !self.listen.is_empty() {
            set(&mut c, "listen/endpoints", list(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set(&mut c, "connect/endpoints", list(&self.connect))?;
        }
        if let Some(tls) = &self.tls {
            for (what, endpoints) in [("listen", &self.listen), ("connect", &self.connect)] {
                if let Some(e) = endpoints.iter().find(|e| !e.starts_with(TLS_PREFIX)) {
                    return Err(MeshError::Config(format!(
                        "with TLS every endpoint is {TLS_PREFIX}HOST:PORT, {what} endpoint {e:?} is not"
                    )));
                }
            }
            if self.listen.is_empty() {
                set(&mut c, "listen/endpoints", format!("[\"{TLS_PREFIX}[::]:0\"]"))?;
            }
            // Only TLS links, in and out: a plain TCP locator (from scouting, say) is
            // never dialled, and a plain TCP listener never opened.
            set(&mut c, "transport/link/protocols", "[\"tls\"]".into())?;
            let path = |p: &Path| {
                p.to_str()
                    .map(json_string)
                    .ok_or_else(|| MeshError::Config(format!("{}: the path is not UTF-8", p.display())))
            };
            let ca = path(&tls.ca_file)?;
            let (cert, key) = (path(&tls.cert_file)?, path(&tls.key_file)?);
            set(&mut c, "transport/link/tls/root_ca_certificate", ca)?;
            set(&mut c, "transport/link/tls/listen_certificate", cert.clone())?;
            set(&mut c, "transport/link/tls/listen_private_key", key.clone())?;
            set(&mut c, "transport/link/tls/connect_certificate", cert)?;
            set(&mut c, "transport/link/tls/connect_private_key", key)?;
            set(&mut c, "transport/link/tls/enable_mtls", "true".into())?;
            // The identity is the certificate's common name, which the access policy
            // checks; which address a peer has does not matter (docs/security.md).
            set(&mut c, "transport/link/tls/verify_name_on_connect", "false".into())?;
            set(&mut c, "transport/link/tls/close_link_on_expiration", "true".into())?;
        }
        if let Some(access) = &self.access {
            if self.tls.is_none() {
                return Err(MeshError::Config(
                    "an access policy names certificate common names: it needs TLS".into(),
                ));
            }
            access.validate().map_err(MeshError::Config)?;
            set(&mut c, "access_control", access.zenoh_json5())?;
        }
        Ok(c)
    }
}

/// Opens a zenoh session with `settings`.
pub async fn open(settings: &MeshSettings) -> Result<zenoh::Session, MeshError> {
    zenoh::open(settings.zenoh_config()?).await.map_err(zerr)
}

/// Something a node heard, not yet decoded.
#[derive(Debug, Clone, PartialEq)]
pub enum Incoming {
    /// A state sample on `mesh/<fleet>/state/<key_id>`.
    State {
        /// The key's last segment.
        key_id: String,
        /// Payload.
        bytes: Vec<u8>,
    },
    /// A liveliness token appeared or went.
    Alive {
        /// The key's last segment.
        key_id: String,
        /// True when it appeared.
        present: bool,
    },
    /// A formation sample.
    Formation {
        /// Payload.
        bytes: Vec<u8>,
    },
    /// A stop or resume sample from an operator.
    Stop {
        /// Payload.
        bytes: Vec<u8>,
    },
    /// A stop or resume a robot passed on, on `mesh/<fleet>/relay/stop/<key_id>`.
    RelayStop {
        /// The key's last segment.
        key_id: String,
        /// Payload.
        bytes: Vec<u8>,
    },
    /// A digest on `mesh/<fleet>/digest/<key_id>`.
    Digest {
        /// The key's last segment.
        key_id: String,
        /// Payload.
        bytes: Vec<u8>,
    },
    /// An external pose for this robot.
    PoseIn {
        /// Payload.
        bytes: Vec<u8>,
    },
}

/// Wraps a sample's payload into the event of its key.
type PayloadEvent = fn(Vec<u8>) -> Incoming;
/// Wraps a sample's payload and the id at the end of its key into the event of its key.
type KeyedEvent = fn(String, Vec<u8>) -> Incoming;

/// Payload bytes a robot has put on the mesh, by kind (the session's own framing not
/// counted).
#[derive(Debug, Default)]
struct Sent {
    states: AtomicU64,
    digests: AtomicU64,
    relays: AtomicU64,
}

/// Payload bytes a robot has put so far, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SentBytes {
    /// States.
    pub states: u64,
    /// Digests.
    pub digests: u64,
    /// Relayed stops and resumes.
    pub relays: u64,
}

/// The two queues a node reads: commands first, then data.
pub struct Inbound {
    /// Formations, stops, relayed stops, liveliness.
    pub control: mpsc::Receiver<Incoming>,
    /// States and external poses.
    pub data: mpsc::Receiver<Incoming>,
}

/// One bounded queue that drops and counts when full.
#[derive(Clone)]
struct Queue {
    tx: mpsc::Sender<Incoming>,
    dropped: Arc<AtomicU64>,
}

impl Queue {
    fn new(capacity: usize) -> (Self, mpsc::Receiver<Incoming>) {
        let (tx, rx) = mpsc::channel(capacity);
        (
            Self {
                tx,
                dropped: Arc::new(AtomicU64::new(0)),
            },
            rx,
        )
    }

    fn send(&self, event: Incoming) {
        if self.tx.try_send(event).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// A robot's presence on the mesh: keep it alive as long as the robot is.
pub struct MeshLink {
    session: zenoh::Session,
    fleet: Fleet,
    id: RobotId,
    state: zenoh::pubsub::Publisher<'static>,
    relay_stop: zenoh::pubsub::Publisher<'static>,
    digest: zenoh::pubsub::Publisher<'static>,
    formation_reply: Arc<Mutex<Option<Vec<u8>>>>,
    control: Queue,
    data: Queue,
    sent: Sent,
    _token: zenoh::liveliness::LivelinessToken,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _queryable: zenoh::query::Queryable<()>,
}

impl MeshLink {
    /// Joins `fleet` as robot `id` on `session`: declares the token, the state and
    /// relay publishers, the subscribers and the formation queryable. Events arrive on
    /// the returned queues.
    pub async fn join(session: zenoh::Session, fleet: Fleet, id: RobotId) -> Result<(Self, Inbound), MeshError> {
        let (control, control_rx) = Queue::new(CONTROL_CAPACITY);
        let (data, data_rx) = Queue::new(INCOMING_CAPACITY);
        let mut subscribers = Vec::new();

        // Keys that end in the sender's id: states, digests, relayed stops.
        let keyed: [(&'static str, String, KeyedEvent, &Queue); 3] = [
            (
                "state",
                fleet.state_all(),
                |key_id, bytes| Incoming::State { key_id, bytes },
                &data,
            ),
            (
                "digest",
                fleet.digest_all(),
                |key_id, bytes| Incoming::Digest { key_id, bytes },
                &data,
            ),
            (
                "relay/stop",
                fleet.relay_stop_all(),
                |key_id, bytes| Incoming::RelayStop { key_id, bytes },
                &control,
            ),
        ];
        for (kind, key, event, queue) in keyed {
            let send = queue.clone();
            subscribers.push(
                session
                    .declare_subscriber(key)
                    .allowed_origin(Locality::Remote)
                    .callback(move |sample| {
                        if let Some(key_id) = fleet.id_in(kind, sample.key_expr().as_str()) {
                            send.send(event(key_id.to_owned(), sample.payload().to_bytes().into_owned()));
                        }
                    })
                    .await
                    .map_err(zerr)?,
            );
        }
        let payloads: [(String, PayloadEvent, &Queue); 3] = [
            (fleet.formation(), |bytes| Incoming::Formation { bytes }, &control),
            (fleet.stop(), |bytes| Incoming::Stop { bytes }, &control),
            (fleet.pose_in(&id), |bytes| Incoming::PoseIn { bytes }, &data),
        ];
        for (key, event, queue) in payloads {
            let send = queue.clone();
            subscribers.push(
                session
                    .declare_subscriber(key)
                    .callback(move |sample| send.send(event(sample.payload().to_bytes().into_owned())))
                    .await
                    .map_err(zerr)?,
            );
        }
        let send = control.clone();
        let f = fleet;
        subscribers.push(
            session
                .liveliness()
                .declare_subscriber(fleet.alive_all())
                .history(true)
                .callback(move |sample| {
                    if let Some(key_id) = f.id_in("alive", sample.key_expr().as_str()) {
                        let present = sample.kind() == SampleKind::Put;
                        send.send(Incoming::Alive {
                            key_id: key_id.to_owned(),
                            present,
                        });
                    }
                })
                .await
                .map_err(zerr)?,
        );

        let formation_reply: Arc<Mutex<Option<Vec<u8>>>> = Arc::new(Mutex::new(None));
        let held = formation_reply.clone();
        let formation_key = fleet.formation();
        let queryable = session
            .declare_queryable(fleet.formation())
            .allowed_origin(Locality::Remote)
            .callback(move |query| {
                let bytes = held.lock().unwrap_or_else(|p| p.into_inner()).clone();
                if let Some(bytes) = bytes
                    && let Err(e) = query.reply(formation_key.clone(), bytes).wait()
                {
                    tracing::debug!("formation reply failed: {e}");
                }
            })
            .await
            .map_err(zerr)?;

        let state = session
            .declare_publisher(fleet.state(&id))
            .congestion_control(CongestionControl::Drop)
            .priority(Priority::RealTime)
            .express(true)
            .await
            .map_err(zerr)?;
        // A relayed stop is never dropped for congestion: it waits its turn.
        let relay_stop = session
            .declare_publisher(fleet.relay_stop(&id))
            .congestion_control(CongestionControl::Block)
            .priority(Priority::RealTime)
            .express(true)
            .await
            .map_err(zerr)?;
        let digest = session
            .declare_publisher(fleet.digest(&id))
            .congestion_control(CongestionControl::Drop)
            .priority(Priority::DataLow)
            .await
            .map_err(zerr)?;
        let token = session
            .liveliness()
            .declare_token(fleet.alive(&id))
            .await
            .map_err(zerr)?;
        Ok((
            Self {
                session,
                fleet,
                id,
                state,
                relay_stop,
                digest,
                formation_reply,
                control,
                data,
                sent: Sent::default(),
                _token: token,
                _subscribers: subscribers,
                _queryable: queryable,
            },
            Inbound {
                control: control_rx,
                data: data_rx,
            },
        ))
    }

    /// Publishes this robot's encoded state (dropped, never queued, under congestion).
    pub async fn publish_state(&self, bytes: Vec<u8>) -> Result<(), MeshError> {
        self.sent.states.fetch_add(bytes.len() as u64, Ordering::Relaxed);
        self.state.put(bytes).await.map_err(zerr)
    }

    /// Passes an encoded stop or resume on to the neighbours.
    pub async fn publish_relay_stop(&self, bytes: Vec<u8>) -> Result<(), MeshError> {
        self.sent.relays.fetch_add(bytes.len() as u64, Ordering::Relaxed);
        self.relay_stop.put(bytes).await.map_err(zerr)
    }

    /// Publishes this robot's encoded digest (dropped under congestion).
    pub async fn publish_digest(&self, bytes: Vec<u8>) -> Result<(), MeshError> {
        self.sent.digests.fetch_add(bytes.len() as u64, Ordering::Relaxed);
        self.digest.put(bytes).await.map_err(zerr)
    }

    /// Payload bytes put so far: states, digests and relayed stops.
    pub fn sent_bytes(&self) -> SentBytes {
        SentBytes {
            states: self.sent.states.load(Ordering::Relaxed),
            digests: self.sent.digests.load(Ordering::Relaxed),
            relays: self.sent.relays.load(Ordering::Relaxed),
        }
    }

    /// Sets what this robot answers to formation queries.
    pub fn set_formation_reply(&self, bytes: Vec<u8>) {
        *self.formation_reply.lock().unwrap_or_else(|p| p.into_inner()) = Some(bytes);
    }

    /// Asks every reachable peer, in the background, for the formation it holds; the
    /// replies arrive as [`Incoming::Formation`] events within `timeout`.
    pub fn spawn_formation_query(&self, timeout: Duration) {
        let (session, fleet, events) = (self.session.clone(), self.fleet, self.control.clone());
        tokio::spawn(async move {
            match query_formation(&session, &fleet, timeout).await {
                Ok(replies) => {
                    for bytes in replies {
                        events.send(Incoming::Formation { bytes });
                    }
                }
                Err(e) => tracing::debug!("formation query failed: {e}"),
            }
        });
    }

    /// States and external poses dropped because the node fell behind.
    pub fn dropped_data(&self) -> u64 {
        self.data.dropped.load(Ordering::Relaxed)
    }

    /// Commands and liveliness changes dropped because the node fell behind.
    pub fn dropped_control(&self) -> u64 {
        self.control.dropped.load(Ordering::Relaxed)
    }

    /// This robot's id.
    pub fn id(&self) -> RobotId {
        self.id
    }

    /// The endpoints this session listens on, as bound (so `tcp/127.0.0.1:0` can be
    /// given and the chosen port read back).
    pub async fn locators(&self) -> Vec<String> {
        self.session
            .info()
            .locators()
            .await
            .iter()
            .map(|l| l.to_string())
            .collect()
    }

    /// The session (for operator tools sharing it).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// Leaves the mesh with a goodbye to the peers.
    pub async fn close(self) -> Result<(), MeshError> {
        self.session.close().await.map_err(zerr)
    }
}

/// Asks every reachable peer of `fleet` for its formation; the payloads of the replies
/// within `timeout`.
pub async fn query_formation(
    session: &zenoh::Session,
    fleet: &Fleet,
    timeout: Duration,
) -> Result<Vec<Vec<u8>>, MeshError> {
    let replies = session
        .get(fleet.formation())
        .target(QueryTarget::All)
        .consolidation(ConsolidationMode::None)
        .timeout(timeout)
        .await
        .map_err(zerr)?;
    let mut out = Vec::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            out.push(sample.payload().to_bytes().into_owned());
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::access::Ros2Access;
    use crate::ros2::Ros2Keys;
    use crate::ros2::face::Ros2Config;

    #[test]
    fn settings_make_valid_zenoh_configs() {
        MeshSettings::robot().zenoh_config().unwrap();
        let c = MeshSettings::explicit(vec!["tcp/127.0.0.1:0".into()], vec!["tcp/127.0.0.1:7447".into()])
            .zenoh_config()
            .unwrap();
        let json = format!("{c}");
        assert!(json.contains("127.0.0.1:7447"), "{json}");
    }

    #[test]
    fn a_zenoh_file_is_used_as_it_is() {
        let path = std::env::temp_dir().join(format!("mesh-zenoh-{}.json5", std::process::id()));
        std::fs::write(&path, r#"{ mode: "peer", scouting: { multicast: { enabled: false } }, transport: { link: { tx: { lease: 4321 } } } }"#)
            .unwrap();
        let settings = MeshSettings {
            zenoh_config_file: Some(path.clone()),
            lease_ms: 1000,
            ..MeshSettings::robot()
        };
        let json = format!("{}", settings.zenoh_config().unwrap());
        let _ = std::fs::remove_file(&path);
        assert!(json.contains("4321"), "the file's lease, not the settings': {json}");
        let missing = MeshSettings {
            zenoh_config_file: Some("/nonexistent.json5".into()),
            ..MeshSettings::robot()
        };
        assert!(matches!(missing.zenoh_config(), Err(MeshError::Config(_))));
    }

    fn secured(listen: Vec<String>, connect: Vec<String>) -> MeshSettings {
        let ids = |names: &[&str]| names.iter().map(|n| RobotId::new(n).unwrap()).collect::<Vec<_>>();
        MeshSettings {
            tls: Some(TlsIdentity {
                ca_file: "/certs/ca.crt".into(),
                cert_file: "/certs/r1.crt".into(),
                key_file: "/certs/r1.key".into(),
            }),
            access: Some(AccessPolicy {
                fleet: Fleet::new("lab").unwrap(),
                robots: ids(&["r1", "r2"]),
                operators: ids(&["operator"]),
                observers: ids(&["viz"]),
                localisers: vec![],
                ros2: Some(Ros2Access {
                    participants: ids(&["rviz"]),
                    keys: Ros2Keys::of(&Ros2Config::default(), &RobotId::new("r1").unwrap()),
                }),
            }),
            ..MeshSettings::explicit(listen, connect)
        }
    }

    #[test]
    fn tls_and_access_control_reach_the_zenoh_config() {
        let c = secured(vec![], vec!["tls/127.0.0.1:7447".into()])
            .zenoh_config()
            .unwrap();
        let json = format!("{c}");
        for expected in [
            "tls/[::]:0",
            "\"protocols\":[\"tls\"]",
            "\"enable_mtls\":true",
            "\"verify_name_on_connect\":false",
            "\"root_ca_certificate\":\"/certs/ca.crt\"",
            "\"default_permission\":\"deny\"",
            "\"cert_common_names\":[\"r1\",\"r2\"]",
            "mesh/lab/state/r2",
            "\"cert_common_names\":[\"rviz\"]",
            "\"id\":\"ros2-odometry\"",
            "0/r1/odom/nav_msgs::msg::dds_::Odometry_/*",
            "@ros2_lv/0/**",
        ] {
            assert!(json.contains(expected), "{expected} missing from {json}");
        }
    }

    #[test]
    fn tls_refuses_plain_endpoints_and_an_acl_needs_tls() {
        let e = secured(vec!["tcp/127.0.0.1:0".into()], vec![])
            .zenoh_config()
            .unwrap_err();
        assert!(e.to_string().contains("listen endpoint \"tcp/127.0.0.1:0\""), "{e}");
        let e = secured(vec![], vec!["udp/127.0.0.1:1".into()])
            .zenoh_config()
            .unwrap_err();
        assert!(e.to_string().contains("connect endpoint"), "{e}");
        let no_tls = MeshSettings {
            tls: None,
            ..secured(vec![], vec![])
        };
        assert!(no_tls.zenoh_config().unwrap_err().to_string().contains("needs TLS"));
    }

    #[test]
    fn a_bad_endpoint_is_a_config_error() {
        let e = MeshSettings::explicit(vec!["nonsense".into()], vec![]).zenoh_config();
        assert!(matches!(e, Err(MeshError::Config(_))), "{e:?}");
    }
}
