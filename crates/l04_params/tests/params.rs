//! The real params/ files load; broken copies of them fail naming the file and the key.

use std::path::{Path, PathBuf};

use l04_math::LowerJoint;
use l04_params::{GAIT_FILE, HARDWARE_FILE, Params, ParamsError, ROBOT_FILE};

fn params_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params")
}

/// A copy of params/ with `edit` applied to one file's text.
fn broken(file: &str, edit: impl Fn(&str) -> String) -> (tempfile::TempDir, ParamsError) {
    let dir = tempfile::tempdir().unwrap();
    for name in [ROBOT_FILE, GAIT_FILE, HARDWARE_FILE] {
        let text = std::fs::read_to_string(params_dir().join(name)).unwrap();
        let text = if name == file { edit(&text) } else { text };
        std::fs::write(dir.path().join(name), text).unwrap();
    }
    let err = Params::load(dir.path()).expect_err("broken params must not load");
    (dir, err)
}

fn replace_once(text: &str, from: &str, to: &str) -> String {
    assert_eq!(text.matches(from).count(), 1, "fixture edit `{from}` must match exactly once");
    text.replacen(from, to, 1)
}

#[test]
fn the_shipped_params_load() {
    let p = Params::load(&params_dir()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(p.robot.joints().len(), 16);
    assert_eq!(p.gait.decimation, 25, "1000 Hz / 40 Hz");
    assert_eq!(p.robot.joint("hip_roll").unwrap().split_pair.as_ref().unwrap()[0], "hip_roll_l");
    assert_eq!(p.robot.joints()[p.robot.index_of(LowerJoint::RodBackR)].name, "rod_back_r");
}

#[test]
fn a_typo_in_a_key_is_an_unknown_field() {
    let (_d, err) = broken(ROBOT_FILE, |t| {
        replace_once(
            t,
            "hip_pitch_l: {type: revolute, position_min: -0.70, position_max: 0.70, velocity_max: 10.0, effort_max: 90.0, kp:",
            "hip_pitch_l: {type: revolute, position_min: -0.70, position_max: 0.70, velocity_max: 10.0, effort_max: 90.0, kpp:",
        )
    });
    let msg = err.to_string();
    assert!(msg.contains("robot.yaml") && msg.contains("robot.joints.hip_pitch_l") && msg.contains("kpp"), "{msg}");
}

#[test]
fn a_missing_gain_is_an_error_not_a_default() {
    let (_d, err) = broken(ROBOT_FILE, |t| replace_once(t, "effort_max: 150.0, kp: 400.0, kd: 8.0,", "effort_max: 150.0, kp: 400.0,"));
    let msg = err.to_string();
    assert!(msg.contains("robot.joints.hip_roll") && msg.contains("missing field `kd`"), "{msg}");
}

#[test]
fn a_wrong_type_names_the_key() {
    let (_d, err) = broken(GAIT_FILE, |t| replace_once(t, "period_s: 0.6", "period_s: fast"));
    assert_eq!(err.keys(), ["gait.feedforward.period_s"], "{err}");
}

#[test]
fn yaml_syntax_errors_name_the_file() {
    let (_d, err) = broken(GAIT_FILE, |t| replace_once(t, "policy_hz: 40", "policy_hz: [40"));
    let msg = err.to_string();
    assert!(msg.contains("gait.yaml"), "{msg}");
}

#[test]
fn out_of_range_values_are_all_reported() {
    let (_d, err) = broken(ROBOT_FILE, |t| {
        let t = replace_once(t, "hip_a_m: 0.065", "hip_a_m: -0.065");
        replace_once(&t, "effort_max: 60.0, kp: 120.0", "effort_max: 0.0, kp: 120.0")
    });
    assert!(matches!(err, ParamsError::Invalid { .. }));
    assert_eq!(err.keys(), ["geometry.hip_a_m", "joints.hip_yaw.effort_max"], "{err}");
}

#[test]
fn a_policy_rate_that_does_not_divide_the_hardware_rate_is_refused() {
    let (_d, err) = broken(GAIT_FILE, |t| replace_once(t, "policy_hz: 40", "policy_hz: 30"));
    assert_eq!(err.keys(), ["rates.policy_hz"], "{err}");
}

#[test]
fn a_joint_missing_from_the_order_is_refused() {
    let (_d, err) = broken(ROBOT_FILE, |t| replace_once(t, "rod_front_r, rod_back_r,", "rod_front_r,"));
    let keys = err.keys();
    assert!(keys.contains(&"joint_order") && keys.contains(&"joints.rod_back_r"), "{err}");
}

#[test]
fn a_gait_that_does_not_start_from_the_default_stance_is_refused() {
    let (_d, err) = broken(GAIT_FILE, |t| replace_once(t, "z_max_m: 0.835", "z_max_m: 0.80"));
    assert_eq!(err.keys(), ["feedforward.z_max_m", "feedforward.z_max_m"], "{err}");
    assert!(err.to_string().contains("gait.yaml"));
}

#[test]
fn an_unreachable_swing_is_refused() {
    let (_d, err) = broken(GAIT_FILE, |t| replace_once(t, "z_min_m: 0.785", "z_min_m: 0.60"));
    assert_eq!(err.keys(), ["feedforward"], "{err}");
}

#[test]
fn a_missing_file_names_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let err = Params::load(dir.path()).unwrap_err();
    assert!(matches!(err, ParamsError::Read { .. }));
    assert!(err.to_string().contains("robot.yaml"));
}

#[test]
fn a_joint_driven_by_two_motors_is_refused_by_name() {
    let (_d, err) = broken(HARDWARE_FILE, |t| replace_once(t, "joint: rod_front_r,", "joint: rod_back_r,"));
    let msg = err.to_string();
    assert!(msg.contains("hardware.yaml") && msg.contains("`rod_back_r` is driven by both `m00_right_rod_back` and `m01_right_rod_front`"), "{msg}");
}

#[test]
fn a_motor_for_an_unknown_joint_is_refused() {
    let (_d, err) = broken(HARDWARE_FILE, |t| replace_once(t, "joint: hip_yaw,", "joint: hip_yew,"));
    assert_eq!(err.keys(), vec!["motors[7].joint"], "{err}");
}

#[test]
fn the_shipped_bus_is_not_in_canonical_order() {
    // The bridge must be exercised: at least half the motors sit at another index than their joint.
    let params = Params::load(&params_dir()).unwrap();
    let map = params.hardware.motor_map();
    let moved = (0..map.len()).filter(|&m| map.joint_of(m) != m).count();
    assert!(moved >= map.len() / 2, "only {moved} motors are permuted");
}
