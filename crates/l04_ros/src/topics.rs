//! The suite's topics and services, one table: name, message type, QoS, rate, who publishes
//! and who reads. Nodes open their endpoints from it ([`NodeShell::advertise`],
//! [`NodeShell::subscribe`]), the recorder records [`ALL`] by default, the gateway and
//! `l04 watch` take their names from it, and a test checks the README's topic table against it.
//!
//! Names are as the nodes declare them: relative names resolve in the node's namespace
//! (`--ros-args -r __ns:=/robot1`), `/clock` and `/diagnostics` are absolute as in every
//! ROS 2 stack. In the root namespace a relative `x` is `/x` ([`TopicInfo::ros_name`]).
//!
//! [`NodeShell::advertise`]: crate::NodeShell::advertise
//! [`NodeShell::subscribe`]: crate::NodeShell::subscribe

use std::fmt;
use std::marker::PhantomData;

use l04_msgs::RosMessage;
use l04_msgs::diagnostic_msgs::DiagnosticArray;
use l04_msgs::geometry_msgs::{PoseArray, Twist};
use l04_msgs::l04_msgs::{ControlMode, GaitState, JointEfforts, JointTargets, MotorCommand, MotorState, PolicyAction};
use l04_msgs::nav_msgs::Odometry;
use l04_msgs::rosgraph_msgs::Clock;
use l04_msgs::sensor_msgs::{Imu, JointState};
use ros2_client::QosProfile;

use crate::qos;

/// Which of the [`qos`] presets a topic's publishers offer (and its readers ask for).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Qos {
    /// [`qos::control`]: the 1 kHz and 40 Hz streams.
    Control,
    /// [`qos::latched`]: the last sample kept for late joiners.
    Latched,
    /// [`qos::default`]: slow streams and user commands.
    Default,
}

impl Qos {
    pub fn profile(self) -> QosProfile {
        match self {
            Self::Control => qos::control(),
            Self::Latched => qos::latched(),
            Self::Default => qos::default(),
        }
    }
}

/// How often a topic is published, as the L04's params set it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rate {
    /// Every hardware tick (hardware.yaml `hardware_hz`: 1 kHz).
    Hardware,
    /// Every policy step (robot.yaml `policy_hz`: 40 Hz).
    Policy,
    /// A fixed rate, e.g. ground truth every tenth tick.
    Hz(u32),
    /// Once per second from each node.
    PerNodeHz(u32),
    /// When it changes (latched).
    OnChange,
    /// Whenever a user sends one.
    Any,
}

impl fmt::Display for Rate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Hardware => f.write_str("1 kHz"),
            Self::Policy => f.write_str("40 Hz"),
            Self::Hz(hz) => write!(f, "{hz} Hz"),
            Self::PerNodeHz(hz) => write!(f, "{hz} Hz per node"),
            Self::OnChange => f.write_str("on change"),
            Self::Any => f.write_str("any"),
        }
    }
}

/// One topic of the suite, typed by its message.
pub struct Topic<M> {
    pub name: &'static str,
    pub qos: Qos,
    pub rate: Rate,
    /// Who publishes it.
    pub from: &'static str,
    /// Who reads it ("you": meant for users and their tools too).
    pub to: &'static str,
    message: PhantomData<fn() -> M>,
}

impl<M: RosMessage> Topic<M> {
    const fn new(name: &'static str, qos: Qos, rate: Rate, from: &'static str, to: &'static str) -> Self {
        Self { name, qos, rate, from, to, message: PhantomData }
    }

    /// The topic without its type parameter, for tables.
    pub const fn info(&self) -> TopicInfo {
        TopicInfo { name: self.name, package: M::PACKAGE, type_name: M::NAME, qos: self.qos, rate: self.rate, from: self.from, to: self.to }
    }
}

/// A [`Topic`] as a row of the table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TopicInfo {
    pub name: &'static str,
    /// ROS package of the message type, e.g. `sensor_msgs`.
    pub package: &'static str,
    /// The type's name in its package, e.g. `JointState`.
    pub type_name: &'static str,
    pub qos: Qos,
    pub rate: Rate,
    pub from: &'static str,
    pub to: &'static str,
}

impl TopicInfo {
    /// The name in the root namespace (`/x`), as `ros2 topic list` and the bags show it.
    pub fn ros_name(&self) -> String {
        absolute(self.name)
    }

    /// `package/msg/Name`, as `ros2 topic info` prints it.
    pub fn full_type(&self) -> String {
        format!("{}/msg/{}", self.package, self.type_name)
    }

    pub fn latched(&self) -> bool {
        self.qos == Qos::Latched
    }
}

fn absolute(name: &str) -> String {
    if name.starts_with('/') { name.to_owned() } else { format!("/{name}") }
}

pub const HW_MOTOR_STATE: Topic<MotorState> = Topic::new("hw/motor_state", Qos::Control, Rate::Hardware, "driver", "bridge");
pub const HW_IMU: Topic<Imu> = Topic::new("hw/imu", Qos::Control, Rate::Hardware, "driver", "bridge");
pub const HW_MOTOR_COMMAND: Topic<MotorCommand> = Topic::new("hw/motor_command", Qos::Control, Rate::Hardware, "bridge", "driver");
pub const JOINT_STATES: Topic<JointState> = Topic::new("joint_states", Qos::Control, Rate::Hardware, "bridge", "pd, gait, policy, you");
pub const IMU_DATA: Topic<Imu> = Topic::new("imu/data", Qos::Control, Rate::Hardware, "bridge", "pd, gait, policy, you");
pub const JOINT_TARGETS: Topic<JointTargets> = Topic::new("joint_targets", Qos::Control, Rate::Hardware, "gait", "pd");
pub const JOINT_EFFORTS: Topic<JointEfforts> = Topic::new("joint_efforts", Qos::Control, Rate::Hardware, "pd", "bridge");
pub const GAIT_STATE: Topic<GaitState> = Topic::new("gait/state", Qos::Control, Rate::Policy, "gait", "policy, pd");
pub const POLICY_ACTION: Topic<PolicyAction> = Topic::new("policy/action", Qos::Control, Rate::Policy, "policy", "gait, pd");
pub const CMD_VEL: Topic<Twist> = Topic::new("cmd_vel", Qos::Default, Rate::Any, "you", "policy, gait");
pub const MODE: Topic<ControlMode> = Topic::new("l04/mode", Qos::Latched, Rate::OnChange, "pd", "gait, policy, you");
pub const DIAGNOSTICS: Topic<DiagnosticArray> = Topic::new("/diagnostics", Qos::Default, Rate::PerNodeHz(1), "every node", "you");
pub const CLOCK: Topic<Clock> = Topic::new("/clock", Qos::Default, Rate::Hardware, "fake_hw", "pd, you");
pub const SIM_ODOM: Topic<Odometry> = Topic::new("sim/odom", Qos::Default, Rate::Hz(100), "fake_hw", "you");
pub const SIM_FEET: Topic<PoseArray> = Topic::new("sim/feet", Qos::Default, Rate::Hz(100), "fake_hw", "you");

/// Every topic the suite publishes, in the dataflow's order.
pub const ALL: &[TopicInfo] = &[
    HW_MOTOR_STATE.info(),
    HW_IMU.info(),
    HW_MOTOR_COMMAND.info(),
    JOINT_STATES.info(),
    IMU_DATA.info(),
    JOINT_TARGETS.info(),
    JOINT_EFFORTS.info(),
    GAIT_STATE.info(),
    POLICY_ACTION.info(),
    CMD_VEL.info(),
    MODE.info(),
    DIAGNOSTICS.info(),
    CLOCK.info(),
    SIM_ODOM.info(),
    SIM_FEET.info(),
];

/// A `std_srvs/Trigger` service of the suite (every mode request is one).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Service {
    pub name: &'static str,
    /// Who serves it.
    pub server: &'static str,
}

impl Service {
    pub fn ros_name(&self) -> String {
        absolute(self.name)
    }
}

pub const STAND: Service = Service { name: "l04/stand", server: "pd" };
pub const WALK: Service = Service { name: "l04/walk", server: "pd" };
pub const DAMP: Service = Service { name: "l04/damp", server: "pd" };
pub const ESTOP: Service = Service { name: "l04/estop", server: "pd" };

/// The mode services, as pd serves them.
pub const SERVICES: &[Service] = &[STAND, WALK, DAMP, ESTOP];

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    use super::*;

    #[test]
    fn names_are_unique_valid_and_resolve_in_the_root_namespace() {
        let mut seen = HashSet::new();
        for t in ALL {
            assert!(seen.insert(t.ros_name()), "{} twice", t.name);
            ros2_client::Name::parse(&t.ros_name()).unwrap_or_else(|e| panic!("{}: {e:?}", t.name));
        }
        for s in SERVICES {
            assert!(seen.insert(s.ros_name()), "{} twice", s.name);
        }
        assert_eq!(JOINT_STATES.info().ros_name(), "/joint_states");
        assert_eq!(CLOCK.info().ros_name(), "/clock");
        assert_eq!(IMU_DATA.info().full_type(), "sensor_msgs/msg/Imu");
    }

    #[test]
    fn only_the_mode_is_latched() {
        let latched: Vec<_> = ALL.iter().filter(|t| t.latched()).map(|t| t.name).collect();
        assert_eq!(latched, ["l04/mode"]);
    }

    /// The README's "Topics and services" table says what this table says: every topic and
    /// service once, with its type, rate and who publishes and reads it.
    #[test]
    fn the_readme_table_matches() {
        let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../README.md")).expect("README.md");
        let section = readme.split("### Topics and services").nth(1).expect("a Topics and services section");
        let ticked = |cell: &str| -> Vec<String> { cell.split('`').skip(1).step_by(2).map(str::to_owned).collect() };
        let (mut topics_seen, mut services_seen) = (Vec::new(), Vec::new());
        for row in section.lines().take_while(|l| l.starts_with('|') || l.is_empty()).filter(|l| l.starts_with("| `")) {
            let cells: Vec<&str> = row.trim_matches('|').split('|').map(str::trim).collect();
            let [names, types, rate, flow] = cells[..] else { panic!("four columns: {row}") };
            let (names, types) = (ticked(names), ticked(types));
            assert!(types.len() == 1 || types.len() == names.len(), "{row}: one type, or one per name");
            for (i, name) in names.iter().enumerate() {
                let ty = types.get(i).or(types.first()).unwrap_or_else(|| panic!("{row}: no type"));
                if let Some(s) = SERVICES.iter().find(|s| s.ros_name() == *name) {
                    assert_eq!(ty, "std_srvs/Trigger", "{name}");
                    assert_eq!(flow, format!("you → {}", s.server), "{name}");
                    services_seen.push(name.clone());
                    continue;
                }
                let t = ALL.iter().find(|t| t.ros_name() == *name).unwrap_or_else(|| panic!("{name}: in the README, not in l04_ros::topics"));
                assert_eq!(*ty, format!("{}/{}", t.package, t.type_name), "{name}");
                assert_eq!(rate, t.rate.to_string(), "{name}");
                assert_eq!(flow, format!("{} → {}", t.from, t.to), "{name}");
                assert_eq!(row.contains("(latched)"), t.latched(), "{name}");
                topics_seen.push(name.clone());
            }
        }
        let mut all: Vec<String> = ALL.iter().map(TopicInfo::ros_name).collect();
        let mut services: Vec<String> = SERVICES.iter().map(Service::ros_name).collect();
        for list in [&mut all, &mut services, &mut topics_seen, &mut services_seen] {
            list.sort();
        }
        assert_eq!(topics_seen, all, "every topic once");
        assert_eq!(services_seen, services, "every service once");
    }
}
