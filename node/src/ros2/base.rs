//! Any ROS 2 mobile base as the robot's [`Base`]: the node's command goes out as a
//! `geometry_msgs/msg/Twist` on `<ns>/cmd_vel` and the pose comes from the base's
//! `nav_msgs/msg/Odometry` on `<ns>/odom`, placed in the world frame at the start pose
//! (as the Create's odometry is). Keys in rmw_zenoh's form (a base running rmw_zenoh) or
//! in zenoh-bridge-ros2dds's (`<ns>/cmd_vel`, plain CDR: a Create 3 or TurtleBot 4 behind
//! the bridge).
//!
//! Safety as on the Create: odometry older than the timeout means no pose (the node then
//! commands zero) and every command sent while it is stale is zero; a malformed or
//! non-finite odometry is counted and dropped; dropping the base sends a last zero.

use super::face::{GraphNode, Ros2Config, attachment, data_key, gid_of};
use super::msgs::{self, ODOMETRY, PlanarOdometry, TWIST};
use crate::base::Base;
use crate::control::Pose;
use crate::control::angle::wrap;
use crate::mesh::MeshError;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use zenoh::Wait;

/// Which keys the base's topics are on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaseKeys {
    /// rmw_zenoh's: `<domain>/<ns>/cmd_vel/<type>/<hash>`, with attachments.
    #[default]
    RmwZenoh,
    /// zenoh-bridge-ros2dds's: `<ns>/cmd_vel`, `<ns>/odom`.
    Bridge,
}

/// The odometry last heard and when.
type Latest = Arc<Mutex<Option<(Instant, PlanarOdometry)>>>;

/// A ROS 2 base on the robot's zenoh session.
pub struct Ros2Base {
    cmd_vel: zenoh::pubsub::Publisher<'static>,
    keys: BaseKeys,
    gid: Vec<u8>,
    sequence: i64,
    latest: Latest,
    rejected: Arc<AtomicU64>,
    timeout: Duration,
    origin: Pose,
    stale_reported: bool,
    _subscriber: zenoh::pubsub::Subscriber<()>,
    _tokens: Vec<zenoh::liveliness::LivelinessToken>,
}

fn zerr(e: zenoh::Error) -> MeshError {
    MeshError::Zenoh(e.to_string())
}

/// The topics of a base in namespace `ns`: `/<ns>/cmd_vel` and `/<ns>/odom`.
fn base_topics(ns: &str) -> (String, String) {
    (format!("/{ns}/cmd_vel"), format!("/{ns}/odom"))
}

/// The keys a base in namespace `ns` takes its `cmd_vel` on and gives its `odom` on, in
/// `keys`' form (the odometry of any type hash).
pub(crate) fn base_keys(config: &Ros2Config, keys: BaseKeys, ns: &str) -> (String, String) {
    let (cmd_topic, odom_topic) = base_topics(ns);
    match keys {
        BaseKeys::RmwZenoh => (
            data_key(config.domain_id, &cmd_topic, &TWIST, config.distro.type_hash(&TWIST)),
            data_key(config.domain_id, &odom_topic, &ODOMETRY, "*"),
        ),
        BaseKeys::Bridge => (format!("{ns}/cmd_vel"), format!("{ns}/odom")),
    }
}

impl Ros2Base {
    /// Declares the `cmd_vel` publisher and the `odom` subscriber of the base in
    /// namespace `ns` (e.g. `create3`, or `lab/tb4`) on `session`; odometry older than
    /// `timeout` is stale; the odometry frame's origin is at `origin` in the world.
    pub async fn declare(
        session: &zenoh::Session,
        config: &Ros2Config,
        keys: BaseKeys,
        ns: &str,
        timeout: Duration,
        origin: Pose,
    ) -> Result<Self, MeshError> {
        let (d, distro) = (config.domain_id, config.distro);
        let (cmd_topic, odom_topic) = base_topics(ns);
        let (cmd_key, odom_key) = base_keys(config, keys, ns);
        let mut tokens = Vec::new();
        let mut gid = Vec::new();
        if keys == BaseKeys::RmwZenoh {
            let zid = session.zid().to_string();
            let node = GraphNode {
                domain_id: d,
                zid: &zid,
                node_id: 1,
                name: "mesh_node_base",
                ns,
            };
            let publisher = node.endpoint_token(2, "MP", &cmd_topic, &TWIST, distro.type_hash(&TWIST));
            let subscriber = node.endpoint_token(3, "MS", &odom_topic, &ODOMETRY, distro.type_hash(&ODOMETRY));
            gid = gid_of(&publisher, distro.gid_len());
            for t in [node.node_token(), publisher, subscriber] {
                tokens.push(session.liveliness().declare_token(t).await.map_err(zerr)?);
            }
        }
        let cmd_vel = session
            .declare_publisher(cmd_key)
            .congestion_control(zenoh::qos::CongestionControl::Drop)
            .priority(zenoh::qos::Priority::RealTime)
            .express(true)
            .await
            .map_err(zerr)?;
        let latest: Latest = Arc::default();
        let rejected = Arc::new(AtomicU64::new(0));
        let (l, r) = (latest.clone(), rejected.clone());
        let subscriber = session
            .declare_subscriber(odom_key)
            .callback(
                move |sample| match msgs::decode_odometry(&sample.payload().to_bytes()) {
                    Ok(odom) => *l.lock().unwrap_or_else(|p| p.into_inner()) = Some((Instant::now(), odom)),
                    Err(e) => {
                        r.fetch_add(1, Ordering::Relaxed);
                        tracing::debug!(error = %e, "odometry dropped");
                    }
                },
            )
            .await
            .map_err(zerr)?;
        Ok(Self {
            cmd_vel,
            keys,
            gid,
            sequence: 0,
            latest,
            rejected,
            timeout,
            origin,
            stale_reported: false,
            _subscriber: subscriber,
            _tokens: tokens,
        })
    }

    /// Odometry messages dropped as malformed or non-finite.
    pub fn rejected_odometry(&self) -> u64 {
        self.rejected.load(Ordering::Relaxed)
    }

    fn fresh(&self) -> Option<PlanarOdometry> {
        let latest = *self.latest.lock().unwrap_or_else(|p| p.into_inner());
        latest.filter(|(at, _)| at.elapsed() <= self.timeout).map(|(_, o)| o)
    }

    fn send(&mut self, v_mps: f64, w_radps: f64) {
        let twist = msgs::twist_message(v_mps, w_radps);
        let put = self.cmd_vel.put(twist);
        let result = match self.keys {
            BaseKeys::RmwZenoh => {
                self.sequence += 1;
                let now_ns = SystemTime::now()
                    .duration_since(UNIX_EPOCH)
                    .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX));
                put.attachment(attachment(self.sequence, now_ns, &self.gid)).wait()
            }
            BaseKeys::Bridge => put.wait(),
        };
        if let Err(e) = result {
            tracing::warn!(error = %e, "cmd_vel not sent");
        }
    }
}

impl Base for Ros2Base {
    fn command(&mut self, v_mps: f64, w_radps: f64) {
        let usable = v_mps.is_finite() && w_radps.is_finite() && self.fresh().is_some();
        let (v, w) = if usable { (v_mps, w_radps) } else { (0.0, 0.0) };
        self.send(v, w);
    }

    fn pose(&mut self) -> Option<Pose> {
        let Some(odom) = self.fresh() else {
            if !self.stale_reported {
                self.stale_reported = true;
                tracing::warn!(
                    timeout_ms = self.timeout.as_millis() as u64,
                    "no fresh odometry from the base: commanding zero"
                );
            }
            return None;
        };
        if std::mem::take(&mut self.stale_reported) {
            tracing::info!("odometry from the base again");
        }
        let (o, p) = (self.origin, odom.pose);
        let (c, s) = (o.heading_rad.cos(), o.heading_rad.sin());
        Some(Pose::new(
            o.position_m.x + c * p.position_m.x - s * p.position_m.y,
            o.position_m.y + s * p.position_m.x + c * p.position_m.y,
            wrap(o.heading_rad + p.heading_rad),
        ))
    }
}

impl Drop for Ros2Base {
    fn drop(&mut self) {
        self.send(0.0, 0.0);
    }
}
