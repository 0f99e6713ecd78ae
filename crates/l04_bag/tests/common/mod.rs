//! Messages with values derived from their index, so every field of a read-back message can
//! be checked against what was written.

#![allow(dead_code)]

use std::fs::File;
use std::path::Path;

use l04_msgs::builtin_interfaces::Time;
use l04_msgs::geometry_msgs::{Quaternion, Vector3};
use l04_msgs::l04_msgs::GaitState;
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_msgs::std_msgs::Header;

/// 2023-11-14T22:13:20Z, a realistic epoch time.
pub const T0: u64 = 1_700_000_000_000_000_000;
/// 1 kHz.
pub const PERIOD_NS: u64 = 1_000_000;

pub const JOINTS: [&str; 4] = ["hip_yaw", "hip_roll", "left_hip_pitch", "right_hip_pitch"];

pub fn stamp(t_ns: u64) -> Time {
    Time::from_nanos(t_ns)
}

pub fn joint_state(i: u64) -> JointState {
    let x = i as f64;
    JointState {
        header: Header { stamp: stamp(T0 + i * PERIOD_NS), frame_id: format!("base_{}", i % 3) },
        name: JOINTS.iter().map(|s| s.to_string()).collect(),
        position: (0..4).map(|j| 0.001 * x + j as f64).collect(),
        velocity: (0..4).map(|j| -0.5 * x - j as f64).collect(),
        effort: (0..4).map(|j| (x + j as f64).sin()).collect(),
    }
}

pub fn imu(i: u64) -> Imu {
    let x = i as f64;
    Imu {
        header: Header { stamp: stamp(T0 + i * PERIOD_NS), frame_id: "imu_link".into() },
        orientation: Quaternion { x: 0.0, y: 0.0, z: (x * 1e-3).sin(), w: (x * 1e-3).cos() },
        orientation_covariance: [0.01; 9],
        angular_velocity: Vector3 { x, y: -x, z: 0.5 },
        angular_velocity_covariance: [0.02; 9],
        linear_acceleration: Vector3 { x: 0.0, y: 0.0, z: 9.81 + x * 1e-6 },
        linear_acceleration_covariance: [0.03; 9],
    }
}

pub fn gait_state(i: u64) -> GaitState {
    GaitState {
        header: Header { stamp: stamp(T0 + i * PERIOD_NS), frame_id: String::new() },
        tick: i,
        mode: (i % 3) as u8,
        phase: (i % 100) as f64 / 100.0,
        feedforward: [i as f64, 1.0, 2.0, 3.0, 4.0, 5.0],
        feedforward_joints: vec![0.1 * i as f64; 5],
        residual: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5],
        residual_tick: i / 25,
    }
}

/// The summary of one MCAP file, read with the mcap crate directly (not through l04_bag).
pub fn mcap_summary(path: &Path) -> mcap::Summary {
    let bytes = std::fs::read(path).unwrap();
    mcap::Summary::read(&bytes).unwrap().expect("the file has a summary")
}

/// Every record of an MCAP file's data section (chunks flattened).
pub fn mcap_records(path: &Path) -> Vec<mcap::records::Record<'static>> {
    let bytes = std::fs::read(path).unwrap();
    mcap::read::ChunkFlattener::new(&bytes).unwrap().map(|r| r.unwrap().into_owned()).collect()
}

pub fn file_len(path: &Path) -> u64 {
    File::open(path).unwrap().metadata().unwrap().len()
}
