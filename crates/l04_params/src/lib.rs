//! # l04_params — the params/ files, parsed and validated
//!
//! The YAML files in `params/` are the single source of truth for the robot (geometry,
//! joints, gains, limits, masses) and the gait (feedforward, filter, rates). They are ROS 2
//! parameter files (`/**: ros__parameters: ...`), so `ros2 param load` accepts them too.
//!
//! Loading fails closed: an unknown key, a missing key, a wrong type or an implausible value
//! is an error that names the file, the key and the problem. Nothing is defaulted.

mod error;
mod gait;
mod hardware;
mod node;
mod policy;
mod robot;
mod zenoh;

use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde::de::DeserializeOwned;

pub use error::{ParamsError, Problem, Problems};
pub use gait::{FilterSection, Gait, GaitParams, RatesSection};
pub use hardware::{Hardware, HardwareParams, ImuParams, MotorParams};
pub use node::{NodeParams, NodeParamsSource, read_checked_node_params, read_node_params};
pub use policy::{ActionParams, CmdVelParams, PerElement, Policy, PolicyParams, TermParams};
pub use robot::{BodyParams, GeometryParams, Joint, JointKind, JointParams, Robot, RobotParams, SimulationParams, UpperBodyParams};
pub use zenoh::{LanAccess, LanTls, RouterParams, SessionParams, ZENOH_FILE, ZenohParams};

/// The file names inside a params directory.
pub const ROBOT_FILE: &str = "robot.yaml";
pub const GAIT_FILE: &str = "gait.yaml";
pub const HARDWARE_FILE: &str = "hardware.yaml";
pub const POLICY_FILE: &str = "policy.yaml";

/// Environment variable that points the tools and nodes at a params directory.
pub const PARAMS_DIR_ENV: &str = "L04_PARAMS_DIR";

/// The params directory to use: `$L04_PARAMS_DIR`, else `./params`.
pub fn default_params_dir() -> PathBuf {
    std::env::var_os(PARAMS_DIR_ENV).map(PathBuf::from).unwrap_or_else(|| PathBuf::from("params"))
}

/// Everything in a params directory, validated on its own and across files.
#[derive(Clone, Debug)]
pub struct Params {
    pub robot: Robot,
    pub gait: Gait,
    pub hardware: Hardware,
}

impl Params {
    pub fn load(dir: &Path) -> Result<Self, ParamsError> {
        let robot_path = dir.join(ROBOT_FILE);
        let gait_path = dir.join(GAIT_FILE);
        let robot = Robot::from_params(read_ros_params::<RobotFile>(&robot_path)?.robot, &robot_path)?;
        let gait = Gait::from_params(read_ros_params::<GaitFile>(&gait_path)?.gait, &gait_path)?;
        gait.check_against(&robot, &gait_path)?;
        let hardware_path = dir.join(HARDWARE_FILE);
        let hardware = Hardware::from_params(read_ros_params::<HardwareFile>(&hardware_path)?.hardware, &robot, &hardware_path)?;
        Ok(Self { robot, gait, hardware })
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotFile {
    robot: RobotParams,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HardwareFile {
    hardware: HardwareParams,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GaitFile {
    gait: GaitParams,
}

/// The ROS 2 parameter-file envelope: `/**: ros__parameters: <T>`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RosParamsFile<T> {
    #[serde(rename = "/**")]
    all_nodes: RosParameters<T>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RosParameters<T> {
    #[serde(rename = "ros__parameters")]
    parameters: T,
}

const ENVELOPE_PREFIX: &str = "/**.ros__parameters.";

/// Reads one ROS 2 parameter file, reporting the failing key on any error.
pub(crate) fn read_ros_params<T: DeserializeOwned>(path: &Path) -> Result<T, ParamsError> {
    let text = std::fs::read_to_string(path).map_err(|source| ParamsError::Read { path: path.to_owned(), source })?;
    parse_ros_params(&text, path)
}

pub(crate) fn parse_ros_params<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, ParamsError> {
    let deserializer = yaml_serde::Deserializer::from_str(text);
    let parsed: Result<RosParamsFile<T>, _> = serde_path_to_error::deserialize(deserializer);
    match parsed {
        Ok(file) => Ok(file.all_nodes.parameters),
        Err(err) => {
            let key = err.path().to_string();
            let key = key.strip_prefix(ENVELOPE_PREFIX).unwrap_or(&key).to_owned();
            let key = if key == "." { "(top level)".to_owned() } else { key };
            Err(ParamsError::Parse { path: path.to_owned(), key, message: err.into_inner().to_string() })
        }
    }
}

/// `params/policy.yaml` (node `policy`), checked against the robot.
pub fn load_policy(dir: &Path, robot: &Robot) -> Result<Policy, ParamsError> {
    let path = dir.join(POLICY_FILE);
    let source = NodeParamsSource { files: vec![path.clone()], overrides: vec![] };
    let params: PolicyParams = read_node_params("/", "policy", &source)?;
    Policy::from_params(params, robot, &path)
}
