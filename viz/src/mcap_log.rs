//! Fleet views into an MCAP file of ROS 2 messages (the `ros2` profile, `ros2msg`
//! schemas, CDR), so a run opens in Foxglove, in `ros2 bag info` and in `rerun FILE.mcap`.
//!
//! Topics, every tick: `/<ns>/odom` (`nav_msgs/msg/Odometry`: pose in `world`, the body
//! `<ns>/base_link`, its commanded speed and turn rate), `/<ns>/pose`
//! (`geometry_msgs/msg/PoseStamped` in `world`), `/tf` (`tf2_msgs/msg/TFMessage`: `world`
//! → `<ns>/base_link` for every robot) and the fleet metrics as `std_msgs/msg/Float64`
//! on `/fleet/formation_error_m`, `/fleet/heading_spread_rad` and
//! `/fleet/min_separation_m` (when measured). `<ns>` is the robot's id as a ROS 2 token
//! ([`mesh_node::ros2::namespace_of`]). Stamps are the wall-clock time the file was
//! opened plus the view's time.

use crate::VizError;
use mesh_node::RobotId;
use mesh_node::fleet::FleetView;
use mesh_node::ros2::msgs::{self, FLOAT64, MessageType, ODOMETRY, POSE_STAMPED, Stamp, TF_MESSAGE};
use mesh_node::ros2::{TF_TOPIC, WORLD_FRAME, base_link_of, namespace_of, topics_of};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// The topics of the fleet metrics.
pub const METRIC_TOPICS: [&str; 3] = [
    "/fleet/formation_error_m",
    "/fleet/heading_spread_rad",
    "/fleet/min_separation_m",
];

#[derive(Debug, Clone)]
struct RobotChannels {
    base_link: String,
    odom: u16,
    pose: u16,
}

/// An MCAP file being written.
pub struct McapLog {
    writer: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    start_ns: u64,
    schemas: HashMap<&'static str, u16>,
    robots: HashMap<RobotId, RobotChannels>,
    tf: u16,
    metrics: [u16; 3],
    sequence: u32,
}

fn mcap_error(path: &Path, e: mcap::McapError) -> VizError {
    VizError::File(format!("{}: {e}", path.display()))
}

impl McapLog {
    /// Creates `path` (and its directory).
    pub fn create(path: &Path) -> Result<Self, VizError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| VizError::File(format!("cannot create {}: {e}", dir.display())))?;
        }
        let file = File::create(path).map_err(|e| VizError::File(format!("{}: {e}", path.display())))?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("robot-mesh ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| mcap_error(path, e))?;
        let start_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        let mut log = Self {
            writer,
            path: path.to_path_buf(),
            start_ns,
            schemas: HashMap::new(),
            robots: HashMap::new(),
            tf: 0,
            metrics: [0; 3],
            sequence: 0,
        };
        log.tf = log.channel(TF_TOPIC, TF_MESSAGE)?;
        let mut metrics = [0; 3];
        for (m, topic) in metrics.iter_mut().zip(METRIC_TOPICS) {
            *m = log.channel(topic, FLOAT64)?;
        }
        log.metrics = metrics;
        Ok(log)
    }

    fn channel(&mut self, topic: &str, ty: MessageType) -> Result<u16, VizError> {
        let schema = match self.schemas.get(ty.name) {
            Some(id) => *id,
            None => {
                let id = self
                    .writer
                    .add_schema(ty.name, "ros2msg", ty.schema.as_bytes())
                    .map_err(|e| mcap_error(&self.path, e))?;
                self.schemas.insert(ty.name, id);
                id
            }
        };
        self.writer
            .add_channel(schema, topic, "cdr", &BTreeMap::new())
            .map_err(|e| mcap_error(&self.path, e))
    }

    fn write(&mut self, channel_id: u16, time_ns: u64, data: &[u8]) -> Result<(), VizError> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| mcap_error(&self.path, e))
    }

    /// Writes one view.
    pub fn log(&mut self, v: &FleetView<'_>) -> Result<(), VizError> {
        let time_ns = self.start_ns + (v.t_s.max(0.0) * 1e9) as u64;
        let stamp = Stamp::from_ns(time_ns);
        for (k, id) in v.ids.iter().enumerate() {
            let robot = match self.robots.get(id) {
                Some(r) => r.clone(),
                None => {
                    let ns = namespace_of(id);
                    let [odom, pose, _tf] = topics_of(&ns);
                    let r = RobotChannels {
                        base_link: base_link_of(&ns),
                        odom: self.channel(&odom, ODOMETRY)?,
                        pose: self.channel(&pose, POSE_STAMPED)?,
                    };
                    self.robots.insert(*id, r.clone());
                    r
                }
            };
            let (pose, cmd) = (&v.poses[k], &v.commands[k]);
            let odom = msgs::odometry(stamp, WORLD_FRAME, &robot.base_link, pose, cmd.v_mps, cmd.w_radps);
            self.write(robot.odom, time_ns, &odom)?;
            self.write(robot.pose, time_ns, &msgs::pose_stamped(stamp, WORLD_FRAME, pose))?;
        }
        let frames: Vec<(&str, mesh_node::Pose)> = v
            .ids
            .iter()
            .zip(v.poses)
            .filter_map(|(id, p)| self.robots.get(id).map(|r| (r.base_link.as_str(), *p)))
            .collect();
        let tf = msgs::tf_message(stamp, WORLD_FRAME, frames.into_iter());
        self.write(self.tf, time_ns, &tf)?;
        let m = &v.measures;
        for (channel, value) in
            self.metrics
                .into_iter()
                .zip([m.formation_error_m, Some(m.heading_spread_rad), m.min_separation_m])
        {
            if let Some(value) = value {
                self.write(channel, time_ns, &msgs::float64(value))?;
            }
        }
        Ok(())
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), VizError> {
        self.writer.finish().map_err(|e| mcap_error(&self.path, e))?;
        Ok(())
    }
}
