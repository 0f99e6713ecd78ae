//! Hardware ↔ canonical conversions: motor order, sign, zero offset and gear of each motor,
//! and the IMU's mounting rotation. The bridge node converts with these in both directions;
//! the fake hardware uses the same functions the other way round, so the two can never
//! disagree about a convention.
//!
//! Motor space (what a driver reports): `p_m = sign · gear · q + zero_offset`, `v_m = sign ·
//! gear · q̇`, and by power balance `τ_m = τ_j / (sign · gear)` (an ideal transmission).

use nalgebra::{UnitQuaternion, Vector3};
use thiserror::Error;

/// One motor's transmission to its canonical joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transmission {
    /// +1 or −1: the motor's positive direction relative to the joint's.
    pub sign: f64,
    /// Motor units per joint unit (rad/rad for a gearbox, rad/m for a ball screw). > 0.
    pub gear: f64,
    /// Motor position reading when the joint is at zero (motor units).
    pub zero_offset: f64,
}

impl Transmission {
    fn ratio(&self) -> f64 {
        self.sign * self.gear
    }

    pub fn motor_position(&self, q: f64) -> f64 {
        self.ratio() * q + self.zero_offset
    }

    pub fn joint_position(&self, p_motor: f64) -> f64 {
        (p_motor - self.zero_offset) / self.ratio()
    }

    pub fn motor_velocity(&self, qdot: f64) -> f64 {
        self.ratio() * qdot
    }

    pub fn joint_velocity(&self, v_motor: f64) -> f64 {
        v_motor / self.ratio()
    }

    pub fn motor_effort(&self, tau_joint: f64) -> f64 {
        tau_joint / self.ratio()
    }

    pub fn joint_effort(&self, tau_motor: f64) -> f64 {
        tau_motor * self.ratio()
    }

    /// A joint stiffness or damping in motor units: the same torque law, `k_m = k_j / gear²`
    /// (the sign cancels: the error and the effort both flip).
    pub fn motor_gain(&self, k_joint: f64) -> f64 {
        k_joint / (self.gear * self.gear)
    }

    pub fn joint_gain(&self, k_motor: f64) -> f64 {
        k_motor * self.gear * self.gear
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum MotorMapError {
    #[error("motor {motor} drives joint index {joint}, but the robot has {joints} joints")]
    JointOutOfRange { motor: usize, joint: usize, joints: usize },
    #[error("joint index {joint} is driven by motors {first} and {second}; each joint needs exactly one motor")]
    JointTwice { joint: usize, first: usize, second: usize },
    #[error("joint index {joint} has no motor")]
    JointWithoutMotor { joint: usize },
    #[error("motor {motor}: sign must be +1 or -1 and gear finite and > 0 (got sign {sign}, gear {gear})")]
    BadTransmission { motor: usize, sign: f64, gear: f64 },
    #[error("motor {motor}: zero_offset must be finite (got {zero_offset})")]
    BadOffset { motor: usize, zero_offset: f64 },
    #[error("motor vector has {found} entries, the hardware has {expected} motors")]
    Length { found: usize, expected: usize },
}

/// The whole motor bus: motor `m` drives canonical joint `joint_of_motor[m]`.
#[derive(Clone, Debug, PartialEq)]
pub struct MotorMap {
    joint_of_motor: Vec<usize>,
    transmissions: Vec<Transmission>,
}

impl MotorMap {
    /// Checks that motors and joints are in one-to-one correspondence.
    pub fn new(joint_of_motor: Vec<usize>, transmissions: Vec<Transmission>, joints: usize) -> Result<Self, MotorMapError> {
        if transmissions.len() != joint_of_motor.len() {
            return Err(MotorMapError::Length { found: transmissions.len(), expected: joint_of_motor.len() });
        }
        let mut motor_of_joint: Vec<Option<usize>> = vec![None; joints];
        for (motor, (&joint, t)) in joint_of_motor.iter().zip(&transmissions).enumerate() {
            if joint >= joints {
                return Err(MotorMapError::JointOutOfRange { motor, joint, joints });
            }
            if !(t.sign == 1.0 || t.sign == -1.0) || !(t.gear.is_finite() && t.gear > 0.0) {
                return Err(MotorMapError::BadTransmission { motor, sign: t.sign, gear: t.gear });
            }
            if !t.zero_offset.is_finite() {
                return Err(MotorMapError::BadOffset { motor, zero_offset: t.zero_offset });
            }
            if let Some(first) = motor_of_joint[joint] {
                return Err(MotorMapError::JointTwice { joint, first, second: motor });
            }
            motor_of_joint[joint] = Some(motor);
        }
        if let Some(joint) = motor_of_joint.iter().position(Option::is_none) {
            return Err(MotorMapError::JointWithoutMotor { joint });
        }
        Ok(Self { joint_of_motor, transmissions })
    }

    pub fn len(&self) -> usize {
        self.joint_of_motor.len()
    }

    pub fn is_empty(&self) -> bool {
        self.joint_of_motor.is_empty()
    }

    /// The canonical joint index motor `m` drives.
    pub fn joint_of(&self, motor: usize) -> usize {
        self.joint_of_motor[motor]
    }

    pub fn transmission(&self, motor: usize) -> &Transmission {
        &self.transmissions[motor]
    }

    fn check(&self, lengths: &[usize]) -> Result<(), MotorMapError> {
        match lengths.iter().find(|&&n| n != self.len()) {
            Some(&found) => Err(MotorMapError::Length { found, expected: self.len() }),
            None => Ok(()),
        }
    }

    /// Motor-space readings → canonical joint arrays (all slices have one entry per motor/joint).
    pub fn to_joints(&self, motor: Readings<'_>, joints: ReadingsMut<'_>) -> Result<(), MotorMapError> {
        self.check(&[motor.0.len(), motor.1.len(), motor.2.len(), joints.0.len(), joints.1.len(), joints.2.len()])?;
        for (m, t) in self.transmissions.iter().enumerate() {
            let j = self.joint_of_motor[m];
            joints.0[j] = t.joint_position(motor.0[m]);
            joints.1[j] = t.joint_velocity(motor.1[m]);
            joints.2[j] = t.joint_effort(motor.2[m]);
        }
        Ok(())
    }

    /// Canonical joint arrays → motor-space readings (what a driver would report).
    pub fn to_motors(&self, joints: Readings<'_>, motor: ReadingsMut<'_>) -> Result<(), MotorMapError> {
        self.check(&[motor.0.len(), motor.1.len(), motor.2.len(), joints.0.len(), joints.1.len(), joints.2.len()])?;
        for (m, t) in self.transmissions.iter().enumerate() {
            let j = self.joint_of_motor[m];
            motor.0[m] = t.motor_position(joints.0[j]);
            motor.1[m] = t.motor_velocity(joints.1[j]);
            motor.2[m] = t.motor_effort(joints.2[j]);
        }
        Ok(())
    }

    /// Canonical joint efforts → motor efforts (the command direction).
    pub fn efforts_to_motors(&self, joint_effort: &[f64], motor_effort: &mut [f64]) -> Result<(), MotorMapError> {
        self.check(&[joint_effort.len(), motor_effort.len()])?;
        for (m, t) in self.transmissions.iter().enumerate() {
            motor_effort[m] = t.motor_effort(joint_effort[self.joint_of_motor[m]]);
        }
        Ok(())
    }

    /// Motor efforts → canonical joint efforts (what the fake hardware applies).
    pub fn efforts_to_joints(&self, motor_effort: &[f64], joint_effort: &mut [f64]) -> Result<(), MotorMapError> {
        self.check(&[joint_effort.len(), motor_effort.len()])?;
        for (m, t) in self.transmissions.iter().enumerate() {
            joint_effort[self.joint_of_motor[m]] = t.joint_effort(motor_effort[m]);
        }
        Ok(())
    }
}

impl MotorMap {
    /// A driver-PD setpoint, canonical joints → motors: (feed-forward effort, target
    /// position, kp, kd) per joint in, the same per motor out.
    pub fn setpoints_to_motors(&self, joints: Setpoints<'_>, motor: SetpointsMut<'_>) -> Result<(), MotorMapError> {
        self.check(&[joints.0.len(), joints.1.len(), joints.2.len(), joints.3.len(), motor.0.len(), motor.1.len(), motor.2.len(), motor.3.len()])?;
        for (m, t) in self.transmissions.iter().enumerate() {
            let j = self.joint_of_motor[m];
            motor.0[m] = t.motor_effort(joints.0[j]);
            motor.1[m] = t.motor_position(joints.1[j]);
            motor.2[m] = t.motor_gain(joints.2[j]);
            motor.3[m] = t.motor_gain(joints.3[j]);
        }
        Ok(())
    }

    /// A driver-PD setpoint, motors → canonical joints (what the fake drivers track).
    pub fn setpoints_to_joints(&self, motor: Setpoints<'_>, joints: SetpointsMut<'_>) -> Result<(), MotorMapError> {
        self.check(&[joints.0.len(), joints.1.len(), joints.2.len(), joints.3.len(), motor.0.len(), motor.1.len(), motor.2.len(), motor.3.len()])?;
        for (m, t) in self.transmissions.iter().enumerate() {
            let j = self.joint_of_motor[m];
            joints.0[j] = t.joint_effort(motor.0[m]);
            joints.1[j] = t.joint_position(motor.1[m]);
            joints.2[j] = t.joint_gain(motor.2[m]);
            joints.3[j] = t.joint_gain(motor.3[m]);
        }
        Ok(())
    }
}

/// (feed-forward effort, target position, kp, kd) of a driver-PD command, per motor or joint.
pub type Setpoints<'a> = (&'a [f64], &'a [f64], &'a [f64], &'a [f64]);
/// The same, written.
pub type SetpointsMut<'a> = (&'a mut [f64], &'a mut [f64], &'a mut [f64], &'a mut [f64]);

/// (position, velocity, effort) per motor or per joint, read-only.
pub type Readings<'a> = (&'a [f64], &'a [f64], &'a [f64]);
/// (position, velocity, effort), written.
pub type ReadingsMut<'a> = (&'a mut [f64], &'a mut [f64], &'a mut [f64]);

/// One IMU sample in some frame: orientation of that frame in the world, angular velocity
/// and specific force expressed in that frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSample {
    pub orientation: UnitQuaternion<f64>,
    pub angular_velocity_radps: Vector3<f64>,
    pub linear_acceleration_mps2: Vector3<f64>,
}

impl ImuSample {
    pub fn is_finite(&self) -> bool {
        self.orientation.coords.iter().all(|v| v.is_finite())
            && self.angular_velocity_radps.iter().all(|v| v.is_finite())
            && self.linear_acceleration_mps2.iter().all(|v| v.is_finite())
    }
}

/// How the IMU is mounted on the base: `base_from_imu` rotates IMU-frame vectors into the
/// base frame (FLU). The IMU sits on the rigid base, so only the rotation matters for the
/// orientation and the angular velocity; the lever arm's effect on the accelerometer is
/// small and left to the estimator (none here: the policy uses attitude and gyro only).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuMount {
    pub base_from_imu: UnitQuaternion<f64>,
}

impl ImuMount {
    pub fn from_rpy_rad(roll: f64, pitch: f64, yaw: f64) -> Self {
        Self { base_from_imu: UnitQuaternion::from_euler_angles(roll, pitch, yaw) }
    }

    /// IMU-frame sample → base-frame sample (the bridge's direction).
    pub fn to_base(&self, imu: &ImuSample) -> ImuSample {
        let r = self.base_from_imu;
        ImuSample {
            // world_from_base = world_from_imu · imu_from_base
            orientation: imu.orientation * r.inverse(),
            angular_velocity_radps: r * imu.angular_velocity_radps,
            linear_acceleration_mps2: r * imu.linear_acceleration_mps2,
        }
    }

    /// Base-frame sample → what the mounted IMU reads (the fake hardware's direction).
    pub fn to_imu(&self, base: &ImuSample) -> ImuSample {
        let r = self.base_from_imu;
        ImuSample {
            orientation: base.orientation * r,
            angular_velocity_radps: r.inverse() * base.angular_velocity_radps,
            linear_acceleration_mps2: r.inverse() * base.linear_acceleration_mps2,
        }
    }
}

/// Body roll and pitch (rad) of an orientation, FLU, intrinsic z-y-x: the two angles the
/// policy observes and the fall detector checks. Yaw is irrelevant to both.
/// An orientation `[w, x, y, z]` as a message carries it: `None` unless finite and of unit
/// norm within 1e-3 (a sender's rounding passes, a zeroed or garbled quaternion does not).
pub fn unit_quaternion_wxyz([w, x, y, z]: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    let raw = nalgebra::Quaternion::new(w, x, y, z);
    let norm = raw.norm();
    (norm.is_finite() && (norm - 1.0).abs() <= 1e-3).then(|| UnitQuaternion::from_quaternion(raw))
}

pub fn roll_pitch(orientation: &UnitQuaternion<f64>) -> (f64, f64) {
    let (roll, pitch, _yaw) = orientation.euler_angles();
    (roll, pitch)
}

/// The world-frame yaw rate (rad/s, about the world's up axis) of a body turning at
/// `angular_velocity_radps` in its own frame with `orientation` (world from body): the
/// gyro's z only when upright.
pub fn world_yaw_rate_radps(orientation: &UnitQuaternion<f64>, angular_velocity_radps: &Vector3<f64>) -> f64 {
    (orientation * angular_velocity_radps).z
}

/// The tilt of the body's up axis from the world's up axis (rad), in [0, π].
pub fn tilt_rad(orientation: &UnitQuaternion<f64>) -> f64 {
    let up = orientation * Vector3::z();
    up.z.clamp(-1.0, 1.0).acos()
}
