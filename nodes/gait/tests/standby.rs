//! gait's standby policy on plain data: it answers each noted step once, as the policy node
//! does on the same inputs (the committed model), takes the step's own IMU sample, and
//! measures how far the policy node's answers are from its own.

use std::path::Path;

use l04_gait::standby::Standby;
use l04_msgs::builtin_interfaces::Time;
use l04_msgs::l04_msgs::{ControlMode, GaitState};
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_params::Params;
use l04_policy_node::{PolicyNode, StampedImu};

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

fn setup() -> (Params, Standby, PolicyNode) {
    let params = Params::load(&root().join("params")).unwrap();
    let model = root().join("models/policy.onnx");
    let standby = Standby::load(&root().join("params"), &params, model.to_str().unwrap()).unwrap();
    let mut policy = l04_params::load_policy(&root().join("params"), &params.robot).unwrap();
    policy.params.model_file = model;
    let (mlp, _) = l04_policy_node::load_checked(&params, &policy).unwrap();
    let node = PolicyNode::new(&params, policy, mlp);
    (params, standby, node)
}

fn stamp(tick: u64) -> Time {
    Time::from_secs_f64(tick as f64 * 1e-3)
}

fn gait(tick: u64, mode: u8) -> GaitState {
    let mut g =
        GaitState { tick, mode, phase: 0.3 + tick as f64 * 1e-4, feedforward_joints: vec![0.0, 0.0, 0.0, 0.0, 0.58, 0.58, 0.58, 0.58], ..Default::default() };
    g.header.stamp = stamp(tick);
    g
}

fn joint_state(p: &Params, tick: u64) -> JointState {
    let mut js = JointState { position: p.robot.default_positions(), ..Default::default() };
    js.velocity = js.position.iter().enumerate().map(|(i, _)| 0.01 * i as f64 * (tick as f64).sin()).collect();
    js.header.stamp = stamp(tick);
    js
}

fn imu(tick: u64, wz: f64) -> Imu {
    let mut m = Imu::default();
    m.header.stamp = stamp(tick);
    m.orientation.w = 1.0;
    m.angular_velocity.z = wz;
    m.linear_acceleration.z = 9.81;
    m
}

#[test]
fn the_standby_answers_each_step_once_as_the_policy_node_does_on_the_same_inputs() {
    let (p, mut standby, mut node) = setup();
    standby.on_mode(ControlMode::WALK);
    node.on_mode(ControlMode::WALK);
    assert!(standby.answer().is_none(), "no step noted yet");
    for (k, tick) in (100..400).step_by(25).enumerate() {
        let mode = if k == 0 { GaitState::STANDING } else { GaitState::STEPPING };
        let (g, js) = (gait(tick, mode), joint_state(&p, tick));
        // The step's own IMU sample among later ones.
        for t in tick..tick + 3 {
            standby.push_imu(&imu(t, 0.1 * (t - tick) as f64));
        }
        standby.note_step(&g, &js);
        let mine = standby.answer().expect("a noted step").unwrap().clone();
        assert!(standby.answer().is_none(), "answered once");
        let sample = l04_ros::convert::imu_sample(&imu(tick, 0.0)).unwrap();
        let theirs = node.step(&g, Some((tick as f64 * 1e-3, &js.position, &js.velocity)), Some(&StampedImu { stamp_s: tick as f64 * 1e-3, sample })).unwrap();
        assert_eq!((mine.gait_tick, mine.action, mine.command), (theirs.gait_tick, theirs.action, theirs.command), "step {tick}");
        standby.compare(theirs.gait_tick, &theirs.action);
    }
    assert_eq!(standby.take_difference(), 0.0, "the same model on the same inputs");
    // Another answer to the latest step is measured; one to an older step is not.
    let latest = 375;
    standby.compare(latest - 25, &[1.0; 6]);
    assert_eq!(standby.take_difference(), 0.0);
    standby.compare(latest, &[0.5; 6]);
    assert!(standby.take_difference() > 0.1);
    assert_eq!(standby.take_difference(), 0.0, "reset by the read");
}

#[test]
fn a_standby_without_the_steps_inputs_answers_nothing_and_a_missing_model_is_a_clear_error() {
    let (p, mut standby, _) = setup();
    let mut js = joint_state(&p, 100);
    js.header.stamp = stamp(80);
    standby.push_imu(&imu(100, 0.0));
    standby.note_step(&gait(100, GaitState::STEPPING), &js);
    assert!(standby.answer().unwrap().is_err(), "a joint state 20 ms old is stale");
    let err = Standby::load(&root().join("params"), &p, "/nonexistent/policy.onnx").err().expect("refused");
    assert!(err.to_string().contains("/nonexistent/policy.onnx"), "{err}");
}
