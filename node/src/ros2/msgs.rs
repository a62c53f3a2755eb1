//! The few ROS 2 message types the fleet speaks, encoded in CDR from the fleet's own
//! types, with their `ros2msg` schemas (each with its dependencies, as rosbag2 stores
//! them). Planar robots: `z` is 0, orientation is a yaw.

use super::cdr::{CdrError, CdrReader, CdrWriter};
use crate::control::Pose;

/// A ROS 2 message type: its names, its type hash and its schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageType {
    /// `package/msg/Name`.
    pub name: &'static str,
    /// The DDS name rmw_zenoh puts in keys and tokens, `package::msg::dds_::Name_`.
    pub dds_name: &'static str,
    /// The type hash of Jazzy and later (`RIHS01_` and the SHA-256 of the type
    /// description, as `rosidl` generates it).
    pub type_hash: &'static str,
    /// The `ros2msg` text, dependencies after `====` separator lines.
    pub schema: &'static str,
}

/// The line rosbag2 puts before each dependency of a schema.
/// What a planar robot reads from an `Odometry`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarOdometry {
    /// The pose in the odometry frame, the yaw taken from the orientation.
    pub pose: Pose,
    /// Speed along the heading, m/s (`twist.linear.x`).
    pub v_mps: f64,
    /// Turn rate, rad/s (`twist.angular.z`).
    pub w_radps: f64,
}

/// Decodes an `Odometry` (CDR) for a planar robot; a message with a non-finite number
/// is an error as much as a malformed one.
pub fn decode_odometry(bytes: &[u8]) -> Result<PlanarOdometry, CdrError> {
    let mut r = CdrReader::new(bytes)?;
    r.i32()?;
    r.u32()?;
    r.string()?;
    r.string()?;
    let (x, y, _z) = (r.f64()?, r.f64()?, r.f64()?);
    let (qx, qy, qz, qw) = (r.f64()?, r.f64()?, r.f64()?, r.f64()?);
    for _ in 0..36 {
        r.f64()?;
    }
    let v_mps = r.f64()?;
    let _ = (r.f64()?, r.f64()?, r.f64()?, r.f64()?);
    let w_radps = r.f64()?;
    for _ in 0..36 {
        r.f64()?;
    }
    let yaw = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
    let odom = PlanarOdometry {
        pose: Pose::new(x, y, yaw),
        v_mps,
        w_radps,
    };
    if odom.pose.is_finite() && v_mps.is_finite() && w_radps.is_finite() {
        Ok(odom)
    } else {
        Err(CdrError::NotFinite)
    }
}

#[cfg(test)]
const SEPARATOR: &str = "================================================================================\n";

/// A dependency's text in a schema: the separator, `MSG: name`, the definition.
macro_rules! dependency {
    ($name:literal, $text:expr) => {
        concat!(
            "================================================================================\n",
            "MSG: ",
            $name,
            "\n",
            $text
        )
    };
}

macro_rules! header {
    () => {
        concat!(
            dependency!("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n"),
            dependency!("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n")
        )
    };
}

macro_rules! vector3 {
    () => {
        dependency!("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n")
    };
}

macro_rules! quaternion {
    () => {
        dependency!(
            "geometry_msgs/Quaternion",
            "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
        )
    };
}

macro_rules! pose {
    () => {
        concat!(
            dependency!("geometry_msgs/Pose", "Point position\nQuaternion orientation\n"),
            dependency!("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
            quaternion!()
        )
    };
}

macro_rules! twist_text {
    () => {
        "Vector3  linear\nVector3  angular\n"
    };
}

/// `nav_msgs/msg/Odometry`.
pub const ODOMETRY: MessageType = MessageType {
    name: "nav_msgs/msg/Odometry",
    dds_name: "nav_msgs::msg::dds_::Odometry_",
    type_hash: "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    schema: concat!(
        "std_msgs/Header header\nstring child_frame_id\n",
        "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
        header!(),
        dependency!(
            "geometry_msgs/PoseWithCovariance",
            "Pose pose\nfloat64[36] covariance\n"
        ),
        pose!(),
        dependency!(
            "geometry_msgs/TwistWithCovariance",
            "Twist twist\nfloat64[36] covariance\n"
        ),
        dependency!("geometry_msgs/Twist", twist_text!()),
        vector3!(),
    ),
};

/// `geometry_msgs/msg/PoseStamped`.
pub const POSE_STAMPED: MessageType = MessageType {
    name: "geometry_msgs/msg/PoseStamped",
    dds_name: "geometry_msgs::msg::dds_::PoseStamped_",
    type_hash: "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    schema: concat!("std_msgs/Header header\nPose pose\n", header!(), pose!()),
};

/// `tf2_msgs/msg/TFMessage`.
pub const TF_MESSAGE: MessageType = MessageType {
    name: "tf2_msgs/msg/TFMessage",
    dds_name: "tf2_msgs::msg::dds_::TFMessage_",
    type_hash: "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    schema: concat!(
        "geometry_msgs/TransformStamped[] transforms\n",
        dependency!(
            "geometry_msgs/TransformStamped",
            "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"
        ),
        header!(),
        dependency!("geometry_msgs/Transform", "Vector3 translation\nQuaternion rotation\n"),
        vector3!(),
        quaternion!(),
    ),
};

/// `geometry_msgs/msg/Twist`.
pub const TWIST: MessageType = MessageType {
    name: "geometry_msgs/msg/Twist",
    dds_name: "geometry_msgs::msg::dds_::Twist_",
    type_hash: "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    schema: concat!(twist_text!(), vector3!()),
};

/// `std_msgs/msg/Float64`.
pub const FLOAT64: MessageType = MessageType {
    name: "std_msgs/msg/Float64",
    dds_name: "std_msgs::msg::dds_::Float64_",
    type_hash: "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a",
    schema: "float64 data\n",
};

/// A ROS 2 time stamp (`builtin_interfaces/Time`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub struct Stamp {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds past them, < 10⁹.
    pub nanosec: u32,
}

impl Stamp {
    /// The stamp of `ns` nanoseconds since the epoch of the clock.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: i32::try_from(ns / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
}

fn header(w: &mut CdrWriter, stamp: Stamp, frame_id: &str) {
    w.i32(stamp.sec);
    w.u32(stamp.nanosec);
    w.string(frame_id);
}

/// `(x, y, z, w)` of a rotation by `yaw_rad` about `z`.
fn yaw_quaternion(yaw_rad: f64) -> [f64; 4] {
    let (s, c) = (yaw_rad / 2.0).sin_cos();
    [0.0, 0.0, s, c]
}

fn pose(w: &mut CdrWriter, p: &Pose) {
    for v in [p.position_m.x, p.position_m.y, 0.0] {
        w.f64(v);
    }
    for v in yaw_quaternion(p.heading_rad) {
        w.f64(v);
    }
}

fn twist(w: &mut CdrWriter, v_mps: f64, w_radps: f64) {
    for v in [v_mps, 0.0, 0.0, 0.0, 0.0, w_radps] {
        w.f64(v);
    }
}

fn unknown_covariance(w: &mut CdrWriter) {
    for _ in 0..36 {
        w.f64(0.0);
    }
}

/// An `Odometry`: `pose` in `frame_id`, the body `child_frame_id` moving at `v_mps`
/// along its heading and turning at `w_radps` (its own frame); covariances unknown (0).
pub fn odometry(stamp: Stamp, frame_id: &str, child_frame_id: &str, p: &Pose, v_mps: f64, w_radps: f64) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, stamp, frame_id);
    w.string(child_frame_id);
    pose(&mut w, p);
    unknown_covariance(&mut w);
    twist(&mut w, v_mps, w_radps);
    unknown_covariance(&mut w);
    w.finish()
}

/// A `PoseStamped`.
pub fn pose_stamped(stamp: Stamp, frame_id: &str, p: &Pose) -> Vec<u8> {
    let mut w = CdrWriter::new();
    header(&mut w, stamp, frame_id);
    pose(&mut w, p);
    w.finish()
}

/// A `TFMessage` of one transform per `(child_frame_id, pose in frame_id)`.
pub fn tf_message<'a>(
    stamp: Stamp,
    frame_id: &str,
    transforms: impl ExactSizeIterator<Item = (&'a str, Pose)>,
) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.sequence_len(transforms.len());
    for (child, p) in transforms {
        header(&mut w, stamp, frame_id);
        w.string(child);
        pose(&mut w, &p);
    }
    w.finish()
}

/// A `Twist` of a planar body: `v_mps` along its heading, `w_radps` about `z`.
pub fn twist_message(v_mps: f64, w_radps: f64) -> Vec<u8> {
    let mut w = CdrWriter::new();
    twist(&mut w, v_mps, w_radps);
    w.finish()
}

/// A `Float64`.
pub fn float64(data: f64) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.f64(data);
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemas_name_each_dependency_once_after_a_separator() {
        for t in [ODOMETRY, POSE_STAMPED, TF_MESSAGE, TWIST, FLOAT64] {
            let mut seen = std::collections::BTreeSet::new();
            for part in t.schema.split(SEPARATOR).skip(1) {
                let name = part
                    .lines()
                    .next()
                    .and_then(|l| l.strip_prefix("MSG: "))
                    .unwrap_or_default();
                assert!(!name.is_empty() && seen.insert(name.to_owned()), "{}: {part:?}", t.name);
            }
        }
    }

    #[test]
    fn an_odometry_has_the_size_of_its_fields() {
        let b = odometry(
            Stamp::from_ns(1_500_000_000),
            "world",
            "r1/base_link",
            &Pose::new(1.0, 2.0, 0.5),
            0.2,
            0.1,
        );
        // header 4; stamp 8; "world" 4 + 6 = 18; "r1/base_link" 4 + 13 = 35 → padded to 40;
        // pose 7 + 36 doubles, twist 6 + 36: 85 doubles.
        assert_eq!(b.len(), 4 + 40 + 85 * 8);
        assert_eq!(
            Stamp::from_ns(1_500_000_000),
            Stamp {
                sec: 1,
                nanosec: 500_000_000
            }
        );
    }
}
