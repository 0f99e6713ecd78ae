//! # l04_msgs — the ROS 2 messages of the L04 suite
//!
//! Serde structs whose field order, names and types are exactly the ROS 2 definitions, so
//! that their CDR encoding is what a ROS 2 node sends and expects. Standard types are used
//! wherever one fits; the suite's own types are defined in the ROS 2 interface package
//! `msgs/l04_msgs` (`colcon build` it on a ROS machine to `ros2 topic echo` the suite).
//!
//! Every type carries its `.msg` text ([`RosMessage::DEFINITION`], read from the files in
//! `msgs/`), and a test traces each struct's serde layout and compares it with that text
//! field by field, so the two cannot disagree.
//!
//! Empty ROS messages (a service request with no fields) carry the one-byte member
//! `structure_needs_at_least_one_member`, as the ROS 2 C/C++ type support adds it on the wire.
//!
//! [`RosMessage::type_hash`] is the type's RIHS01 hash, as ROS 2 (Iron and later) computes it
//! from the same texts; [`type_description::Registry`] holds every definition the crate
//! carries, for nested types and for look-ups by name (services included).

use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

pub mod cdr;
pub mod type_description;

use type_description::{Registry, TypeDescription, TypeHashError};

/// A ROS 2 message type: its package, name and `.msg` definition text.
pub trait RosMessage: Serialize + for<'de> Deserialize<'de> {
    /// ROS package, e.g. `sensor_msgs`.
    const PACKAGE: &'static str;
    /// Type name inside the package, e.g. `JointState`.
    const NAME: &'static str;
    /// The interface kind's folder: `msg`, or `srv` for service request/response halves.
    const KIND: &'static str = "msg";
    /// The `.msg` text (for a service half: the part of the `.srv` before or after `---`).
    const DEFINITION: &'static str;

    /// `package/msg/Name`, as `ros2 topic info` prints it.
    fn type_name() -> String {
        format!("{}/{}/{}", Self::PACKAGE, Self::KIND, Self::NAME)
    }

    /// The type's `TypeDescription` from [`Self::DEFINITION`], nested types taken from the
    /// crate's definitions ([`Registry::builtin`]).
    fn type_description() -> Result<TypeDescription, TypeHashError> {
        Registry::builtin().describe_text(&Self::type_name(), Self::DEFINITION)
    }

    /// `RIHS01_<hex>`, the type hash ROS 2 advertises for this type.
    fn type_hash() -> Result<String, TypeHashError> {
        Ok(Self::type_description()?.type_hash())
    }
}

/// (package, name, text) of a message type, for the definition tables below.
const fn definition<T: RosMessage>() -> (&'static str, &'static str, &'static str) {
    (T::PACKAGE, T::NAME, T::DEFINITION)
}

/// Every `.msg` the crate carries, as (package, name, text): the look-up for nested types.
/// A test holds it equal to the files under `msgs/`.
pub const MESSAGE_DEFINITIONS: &[(&str, &str, &str)] = &[
    definition::<builtin_interfaces::Time>(),
    definition::<std_msgs::Header>(),
    definition::<geometry_msgs::Vector3>(),
    definition::<geometry_msgs::Point>(),
    definition::<geometry_msgs::Quaternion>(),
    definition::<geometry_msgs::Pose>(),
    definition::<geometry_msgs::PoseArray>(),
    definition::<geometry_msgs::PoseWithCovariance>(),
    definition::<geometry_msgs::Twist>(),
    definition::<geometry_msgs::TwistWithCovariance>(),
    definition::<sensor_msgs::Imu>(),
    definition::<sensor_msgs::JointState>(),
    definition::<nav_msgs::Odometry>(),
    definition::<rosgraph_msgs::Clock>(),
    definition::<diagnostic_msgs::KeyValue>(),
    definition::<diagnostic_msgs::DiagnosticStatus>(),
    definition::<diagnostic_msgs::DiagnosticArray>(),
    // No Rust type: only the service event types (`pkg/srv/Name_Event`) refer to it.
    ("service_msgs", "ServiceEventInfo", include_str!("../definitions/service_msgs/msg/ServiceEventInfo.msg")),
    definition::<l04_msgs::MotorState>(),
    definition::<l04_msgs::MotorCommand>(),
    definition::<l04_msgs::JointTargets>(),
    definition::<l04_msgs::GaitState>(),
    definition::<l04_msgs::PolicyAction>(),
    definition::<l04_msgs::JointEfforts>(),
    definition::<l04_msgs::ControlMode>(),
];

/// Every `.srv` the crate carries, as (package, name, text).
pub const SERVICE_DEFINITIONS: &[(&str, &str, &str)] = &[("std_srvs", "Trigger", std_srvs::TRIGGER_SRV)];

macro_rules! ros_message {
    ($ty:ty, $pkg:literal, $name:literal, $file:literal) => {
        impl RosMessage for $ty {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
            const DEFINITION: &'static str = include_str!($file);
        }

        #[cfg(feature = "ros2-client")]
        impl ros2_client::Message for $ty {}
    };
}

pub mod builtin_interfaces {
    use super::*;

    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
    pub struct Time {
        pub sec: i32,
        pub nanosec: u32,
    }

    impl Time {
        /// From nanoseconds since the epoch, exactly (an f64 of epoch seconds loses ~200 ns);
        /// beyond 2038's i32 seconds it saturates.
        pub fn from_nanos(ns: u64) -> Self {
            Self { sec: (ns / 1_000_000_000).min(i32::MAX as u64) as i32, nanosec: (ns % 1_000_000_000) as u32 }
        }

        /// From seconds since the epoch (or since sim start); non-finite or negative → 0.
        pub fn from_secs_f64(secs: f64) -> Self {
            if !(secs.is_finite() && secs >= 0.0) {
                return Self::default();
            }
            let sec = secs.floor();
            let nanosec = ((secs - sec) * 1e9).round().min(999_999_999.0) as u32;
            Self { sec: sec.min(f64::from(i32::MAX)) as i32, nanosec }
        }

        pub fn as_secs_f64(&self) -> f64 {
            f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
        }
    }

    ros_message!(Time, "builtin_interfaces", "Time", "../definitions/builtin_interfaces/msg/Time.msg");
}

pub mod std_msgs {
    use super::*;

    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct Header {
        pub stamp: builtin_interfaces::Time,
        pub frame_id: String,
    }

    ros_message!(Header, "std_msgs", "Header", "../definitions/std_msgs/msg/Header.msg");
}

pub mod geometry_msgs {
    use super::*;

    #[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct Vector3 {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }

    #[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct Point {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }

    /// `x, y, z, w` on the wire (ROS order; MuJoCo's is `w, x, y, z`).
    #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
    pub struct Quaternion {
        pub x: f64,
        pub y: f64,
        pub z: f64,
        pub w: f64,
    }

    impl Default for Quaternion {
        /// The identity, as the ROS definition's defaults say (w = 1).
        fn default() -> Self {
            Self { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
        }
    }

    #[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct Pose {
        pub position: Point,
        pub orientation: Quaternion,
    }

    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct PoseArray {
        pub header: std_msgs::Header,
        pub poses: Vec<Pose>,
    }

    #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
    pub struct PoseWithCovariance {
        pub pose: Pose,
        #[serde(with = "BigArray")]
        pub covariance: [f64; 36],
    }

    impl Default for PoseWithCovariance {
        fn default() -> Self {
            Self { pose: Pose::default(), covariance: [0.0; 36] }
        }
    }

    #[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct Twist {
        pub linear: Vector3,
        pub angular: Vector3,
    }

    #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
    pub struct TwistWithCovariance {
        pub twist: Twist,
        #[serde(with = "BigArray")]
        pub covariance: [f64; 36],
    }

    impl Default for TwistWithCovariance {
        fn default() -> Self {
            Self { twist: Twist::default(), covariance: [0.0; 36] }
        }
    }

    ros_message!(Vector3, "geometry_msgs", "Vector3", "../definitions/geometry_msgs/msg/Vector3.msg");
    ros_message!(Point, "geometry_msgs", "Point", "../definitions/geometry_msgs/msg/Point.msg");
    ros_message!(Quaternion, "geometry_msgs", "Quaternion", "../definitions/geometry_msgs/msg/Quaternion.msg");
    ros_message!(Pose, "geometry_msgs", "Pose", "../definitions/geometry_msgs/msg/Pose.msg");
    ros_message!(PoseArray, "geometry_msgs", "PoseArray", "../definitions/geometry_msgs/msg/PoseArray.msg");
    ros_message!(PoseWithCovariance, "geometry_msgs", "PoseWithCovariance", "../definitions/geometry_msgs/msg/PoseWithCovariance.msg");
    ros_message!(Twist, "geometry_msgs", "Twist", "../definitions/geometry_msgs/msg/Twist.msg");
    ros_message!(TwistWithCovariance, "geometry_msgs", "TwistWithCovariance", "../definitions/geometry_msgs/msg/TwistWithCovariance.msg");
}

pub mod sensor_msgs {
    use super::*;

    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct Imu {
        pub header: std_msgs::Header,
        pub orientation: geometry_msgs::Quaternion,
        pub orientation_covariance: [f64; 9],
        pub angular_velocity: geometry_msgs::Vector3,
        pub angular_velocity_covariance: [f64; 9],
        pub linear_acceleration: geometry_msgs::Vector3,
        pub linear_acceleration_covariance: [f64; 9],
    }

    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct JointState {
        pub header: std_msgs::Header,
        pub name: Vec<String>,
        pub position: Vec<f64>,
        pub velocity: Vec<f64>,
        pub effort: Vec<f64>,
    }

    ros_message!(Imu, "sensor_msgs", "Imu", "../definitions/sensor_msgs/msg/Imu.msg");
    ros_message!(JointState, "sensor_msgs", "JointState", "../definitions/sensor_msgs/msg/JointState.msg");
}

pub mod nav_msgs {
    use super::*;

    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct Odometry {
        pub header: std_msgs::Header,
        pub child_frame_id: String,
        pub pose: geometry_msgs::PoseWithCovariance,
        pub twist: geometry_msgs::TwistWithCovariance,
    }

    ros_message!(Odometry, "nav_msgs", "Odometry", "../definitions/nav_msgs/msg/Odometry.msg");
}

pub mod rosgraph_msgs {
    use super::*;

    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
    pub struct Clock {
        pub clock: builtin_interfaces::Time,
    }

    ros_message!(Clock, "rosgraph_msgs", "Clock", "../definitions/rosgraph_msgs/msg/Clock.msg");
}

pub mod diagnostic_msgs {
    use super::*;

    #[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
    pub struct KeyValue {
        pub key: String,
        pub value: String,
    }

    #[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
    pub struct DiagnosticStatus {
        pub level: u8,
        pub name: String,
        pub message: String,
        pub hardware_id: String,
        pub values: Vec<KeyValue>,
    }

    impl DiagnosticStatus {
        pub const OK: u8 = 0;
        pub const WARN: u8 = 1;
        pub const ERROR: u8 = 2;
        pub const STALE: u8 = 3;
    }

    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct DiagnosticArray {
        pub header: std_msgs::Header,
        pub status: Vec<DiagnosticStatus>,
    }

    ros_message!(KeyValue, "diagnostic_msgs", "KeyValue", "../definitions/diagnostic_msgs/msg/KeyValue.msg");
    ros_message!(DiagnosticStatus, "diagnostic_msgs", "DiagnosticStatus", "../definitions/diagnostic_msgs/msg/DiagnosticStatus.msg");
    ros_message!(DiagnosticArray, "diagnostic_msgs", "DiagnosticArray", "../definitions/diagnostic_msgs/msg/DiagnosticArray.msg");
}

pub mod std_srvs {
    use super::*;

    pub(crate) const TRIGGER_SRV: &str = include_str!("../definitions/std_srvs/srv/Trigger.srv");

    /// The part of a `.srv` text before (`request`) or after (`!request`) the `---` line.
    pub const fn srv_half(srv: &'static str, request: bool) -> &'static str {
        let bytes = srv.as_bytes();
        let mut i = 0;
        while i + 3 <= bytes.len() {
            let at_line_start = i == 0 || bytes[i - 1] == b'\n';
            if at_line_start && bytes[i] == b'-' && bytes[i + 1] == b'-' && bytes[i + 2] == b'-' {
                let (before, after) = srv.split_at(i);
                let (_, rest) = after.split_at(3);
                return if request { before } else { rest };
            }
            i += 1;
        }
        if request { srv } else { "" }
    }

    /// `std_srvs/srv/Trigger` request: no fields (the one-byte placeholder on the wire).
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
    pub struct TriggerRequest {
        pub structure_needs_at_least_one_member: u8,
    }

    #[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
    pub struct TriggerResponse {
        pub success: bool,
        pub message: String,
    }

    impl RosMessage for TriggerRequest {
        const PACKAGE: &'static str = "std_srvs";
        const NAME: &'static str = "Trigger_Request";
        const KIND: &'static str = "srv";
        const DEFINITION: &'static str = srv_half(TRIGGER_SRV, true);
    }

    #[cfg(feature = "ros2-client")]
    impl ros2_client::Message for TriggerRequest {}
    #[cfg(feature = "ros2-client")]
    impl ros2_client::Message for TriggerResponse {}

    impl RosMessage for TriggerResponse {
        const PACKAGE: &'static str = "std_srvs";
        const NAME: &'static str = "Trigger_Response";
        const KIND: &'static str = "srv";
        const DEFINITION: &'static str = srv_half(TRIGGER_SRV, false);
    }
}

/// The suite's own types (ROS package `l04_msgs`, in `msgs/l04_msgs/msg`).
pub mod l04_msgs {
    use super::*;

    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct MotorState {
        pub header: std_msgs::Header,
        pub tick: u64,
        pub position: Vec<f64>,
        pub velocity: Vec<f64>,
        pub effort: Vec<f64>,
    }

    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct MotorCommand {
        pub header: std_msgs::Header,
        pub tick: u64,
        pub effort: Vec<f64>,
        pub position: Vec<f64>,
        pub kp: Vec<f64>,
        pub kd: Vec<f64>,
    }

    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct JointTargets {
        pub header: std_msgs::Header,
        pub tick: u64,
        pub position: Vec<f64>,
    }

    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct GaitState {
        pub header: std_msgs::Header,
        pub tick: u64,
        pub mode: u8,
        pub phase: f64,
        pub feedforward: [f64; 6],
        pub feedforward_joints: Vec<f64>,
        pub residual: [f64; 6],
        pub residual_tick: u64,
    }

    impl GaitState {
        pub const STANDING: u8 = 0;
        pub const STEPPING: u8 = 1;
        pub const STOPPING: u8 = 2;
    }

    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct JointEfforts {
        pub header: std_msgs::Header,
        pub tick: u64,
        pub mode: u8,
        pub effort: Vec<f64>,
        pub position: Vec<f64>,
        pub kp: Vec<f64>,
        pub kd: Vec<f64>,
    }

    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct ControlMode {
        pub header: std_msgs::Header,
        pub tick: u64,
        pub mode: u8,
        pub reason: String,
    }

    impl ControlMode {
        pub const DAMPING: u8 = 0;
        pub const STAND: u8 = 1;
        pub const WALK: u8 = 2;
        pub const ESTOP: u8 = 3;
        pub const STOPPING: u8 = 4;
        pub const CATCH: u8 = 5;
    }

    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct PolicyAction {
        pub header: std_msgs::Header,
        pub gait_tick: u64,
        pub action: [f64; 6],
        pub command: [f64; 3],
    }

    ros_message!(MotorState, "l04_msgs", "MotorState", "../l04_msgs/msg/MotorState.msg");
    impl MotorCommand {
        /// A driver-PD setpoint (position, kp, kd), not efforts only: any of the three set.
        pub fn has_setpoint(&self) -> bool {
            !(self.position.is_empty() && self.kp.is_empty() && self.kd.is_empty())
        }
    }

    impl JointEfforts {
        /// A driver-PD setpoint (position, kp, kd), not efforts only: any of the three set.
        pub fn has_setpoint(&self) -> bool {
            !(self.position.is_empty() && self.kp.is_empty() && self.kd.is_empty())
        }
    }

    ros_message!(MotorCommand, "l04_msgs", "MotorCommand", "../l04_msgs/msg/MotorCommand.msg");
    ros_message!(JointTargets, "l04_msgs", "JointTargets", "../l04_msgs/msg/JointTargets.msg");
    ros_message!(GaitState, "l04_msgs", "GaitState", "../l04_msgs/msg/GaitState.msg");
    ros_message!(PolicyAction, "l04_msgs", "PolicyAction", "../l04_msgs/msg/PolicyAction.msg");
    ros_message!(JointEfforts, "l04_msgs", "JointEfforts", "../l04_msgs/msg/JointEfforts.msg");
    ros_message!(ControlMode, "l04_msgs", "ControlMode", "../l04_msgs/msg/ControlMode.msg");
}
