//! `params/hardware.yaml`: the motor bus (order, sign, gear, zero offset) and the IMU mount.

use std::path::Path;

use l04_math::{ImuMount, MotorMap, Transmission};
use serde::Deserialize;

use crate::error::Problems;
use crate::{ParamsError, Robot};

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorParams {
    pub name: String,
    pub joint: String,
    pub sign: f64,
    pub gear: f64,
    pub zero_offset: f64,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuParams {
    pub frame_id: String,
    pub mount_rpy_deg: [f64; 3],
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HardwareParams {
    /// The drivers close the PD loop on a position + gains setpoint (`MotorCommand.position`,
    /// `kp`, `kd`); false: they take efforts only and pd's law runs on the host, behind the
    /// bus delay. Training runs what this says: it is in the policy's contract.
    pub driver_pd: bool,
    pub motors: Vec<MotorParams>,
    pub imu: ImuParams,
}

/// The validated hardware description, resolved against the robot's canonical joints.
#[derive(Clone, Debug)]
pub struct Hardware {
    pub params: HardwareParams,
    motor_map: MotorMap,
    imu_mount: ImuMount,
}

impl Hardware {
    pub fn from_params(params: HardwareParams, robot: &Robot, path: &Path) -> Result<Self, ParamsError> {
        let mut p = Problems::default();
        let mut joint_of_motor = Vec::with_capacity(params.motors.len());
        for (i, m) in params.motors.iter().enumerate() {
            match robot.joint_index(&m.joint) {
                Some(j) => joint_of_motor.push(j),
                None => p.push(format!("motors[{i}].joint"), format!("`{}` is not a joint of robot.yaml", m.joint)),
            }
        }
        for (i, rpy) in params.imu.mount_rpy_deg.iter().enumerate() {
            p.require(rpy.is_finite(), format!("imu.mount_rpy_deg[{i}]"), "must be finite");
        }
        p.into_result(path)?;
        let transmissions = params.motors.iter().map(|m| Transmission { sign: m.sign, gear: m.gear, zero_offset: m.zero_offset }).collect();
        let motor_map = MotorMap::new(joint_of_motor, transmissions, robot.joints().len())
            .map_err(|e| ParamsError::Invalid { path: path.to_owned(), problems: vec![crate::Problem::new("motors", describe(&e, &params, robot))] })?;
        let [r, pch, y] = params.imu.mount_rpy_deg.map(f64::to_radians);
        Ok(Self { imu_mount: ImuMount::from_rpy_rad(r, pch, y), motor_map, params })
    }

    pub fn motor_map(&self) -> &MotorMap {
        &self.motor_map
    }

    pub fn imu_mount(&self) -> &ImuMount {
        &self.imu_mount
    }

    pub fn motor_names(&self) -> impl Iterator<Item = &str> {
        self.params.motors.iter().map(|m| m.name.as_str())
    }
}

/// The motor-map error with motor and joint names instead of indices.
fn describe(e: &l04_math::MotorMapError, params: &HardwareParams, robot: &Robot) -> String {
    use l04_math::MotorMapError as E;
    let motor = |i: usize| params.motors.get(i).map_or("?", |m| m.name.as_str());
    let joint = |i: usize| robot.joints().get(i).map_or("?", |j| j.name.as_str());
    match *e {
        E::JointTwice { joint: j, first, second } => {
            format!("joint `{}` is driven by both `{}` and `{}`", joint(j), motor(first), motor(second))
        }
        E::JointWithoutMotor { joint: j } => format!("joint `{}` has no motor", joint(j)),
        E::BadTransmission { motor: m, sign, gear } => {
            format!("motor `{}`: sign must be 1 or -1 and gear > 0 (got sign {sign}, gear {gear})", motor(m))
        }
        E::BadOffset { motor: m, zero_offset } => format!("motor `{}`: zero_offset must be finite (got {zero_offset})", motor(m)),
        ref other => other.to_string(),
    }
}
