//! The bridge against the same conversions fake_hw uses, with plain messages.

use std::path::Path;

use l04_bridge::{Bridge, BridgeParams, Refusal};
use l04_math::ImuSample;
use l04_msgs::builtin_interfaces::Time;
use l04_msgs::l04_msgs::{JointEfforts, MotorCommand, MotorState};
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_params::Params;
use l04_ros::convert::{fill_imu, imu_sample};
use nalgebra::{UnitQuaternion, Vector3};

fn params() -> Params {
    Params::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params")).unwrap()
}

fn bridge(p: &Params) -> Bridge {
    Bridge::new(p, BridgeParams { imu_max_age_s: 0.01, command_max_age_s: 0.005, base_frame_id: "base".into(), realtime: Default::default() })
}

/// What the drivers report for canonical (q, q̇, τ), via the shared motor map.
fn motor_state(p: &Params, tick: u64, q: &[f64], qd: &[f64], tau: &[f64]) -> MotorState {
    let n = q.len();
    let mut m = MotorState { tick, position: vec![0.0; n], velocity: vec![0.0; n], effort: vec![0.0; n], ..Default::default() };
    m.header.stamp = Time::from_secs_f64(tick as f64 * 1e-3);
    p.hardware.motor_map().to_motors((q, qd, tau), (&mut m.position, &mut m.velocity, &mut m.effort)).unwrap();
    m
}

#[test]
fn hardware_state_comes_back_as_the_canonical_joints() {
    let p = params();
    let mut b = bridge(&p);
    let n = p.robot.joints().len();
    let q: Vec<f64> = (0..n).map(|i| 0.01 * i as f64 + p.robot.joints()[i].default).collect();
    let qd: Vec<f64> = (0..n).map(|i| 0.1 * i as f64 - 0.5).collect();
    let tau: Vec<f64> = (0..n).map(|i| 2.0 * i as f64 - 7.0).collect();
    let msg = motor_state(&p, 5, &q, &qd, &tau);
    assert_ne!(msg.position[0], q[0], "the bus must not be canonical, or this test shows nothing");
    let mut js = JointState::default();
    b.on_motor_state(&msg, &mut js).unwrap();
    assert_eq!(js.name[4], "rod_front_l");
    for i in 0..n {
        assert!((js.position[i] - q[i]).abs() < 1e-12, "{}", js.name[i]);
        assert!((js.velocity[i] - qd[i]).abs() < 1e-12);
        assert!((js.effort[i] - tau[i]).abs() < 1e-9);
    }
    assert_eq!(js.header.stamp, msg.header.stamp);
}

#[test]
fn bad_or_reordered_states_are_refused_and_counted() {
    let p = params();
    let mut b = bridge(&p);
    let n = p.robot.joints().len();
    let zeros = vec![0.0; n];
    let mut js = JointState::default();
    b.on_motor_state(&motor_state(&p, 10, &zeros, &zeros, &zeros), &mut js).unwrap();
    // The same tick again is a re-offer (lockstep start-up): forwarded.
    b.on_motor_state(&motor_state(&p, 10, &zeros, &zeros, &zeros), &mut js).unwrap();
    let older = motor_state(&p, 9, &zeros, &zeros, &zeros);
    assert_eq!(b.on_motor_state(&older, &mut js), Err(Refusal::OutOfOrder { stream: "hw/motor_state", tick: 9, latest: 10 }));
    let mut nan = motor_state(&p, 11, &zeros, &zeros, &zeros);
    nan.velocity[3] = f64::NAN;
    assert_eq!(b.on_motor_state(&nan, &mut js), Err(Refusal::NonFinite { stream: "hw/motor_state", field: "velocity", index: 3 }));
    let mut short = motor_state(&p, 11, &zeros, &zeros, &zeros);
    short.effort.pop();
    assert!(matches!(b.on_motor_state(&short, &mut js), Err(Refusal::Length { field: "effort", .. })));
    assert_eq!((b.counters.states, b.counters.refused_states), (2, 3));
}

#[test]
fn the_mounted_imu_is_turned_into_the_base_frame_and_stale_samples_refused() {
    let p = params();
    let mut b = bridge(&p);
    let n = p.robot.joints().len();
    let zeros = vec![0.0; n];
    b.on_motor_state(&motor_state(&p, 100, &zeros, &zeros, &zeros), &mut JointState::default()).unwrap();
    // The base leans 0.1 rad right (roll) and yaws at 0.5 rad/s; the IMU is mounted [180°, 0, 90°].
    let base = ImuSample {
        orientation: UnitQuaternion::from_euler_angles(0.1, 0.0, 0.3),
        angular_velocity_radps: Vector3::new(0.0, 0.0, 0.5),
        linear_acceleration_mps2: Vector3::new(0.0, 0.98, 9.76),
    };
    let mount = p.hardware.imu_mount();
    let mut raw = Imu::default();
    fill_imu(&mut raw, &mount.to_imu(&base));
    raw.header.stamp = Time::from_secs_f64(0.1);
    assert!(raw.linear_acceleration.z < -9.0, "mounted upside down: raw z reads gravity negative");
    let mut out = Imu::default();
    b.on_imu(&raw, &mut out).unwrap();
    let back = imu_sample(&out).unwrap();
    assert!(back.orientation.angle_to(&base.orientation) < 1e-9);
    assert!((back.angular_velocity_radps - base.angular_velocity_radps).norm() < 1e-9);
    assert!((back.linear_acceleration_mps2 - base.linear_acceleration_mps2).norm() < 1e-9);
    assert_eq!(out.header.frame_id, "base");

    raw.header.stamp = Time::from_secs_f64(0.089);
    assert!(matches!(b.on_imu(&raw, &mut out), Err(Refusal::Stale { stream: "hw/imu", .. })));
    raw.header.stamp = Time::from_secs_f64(0.1);
    raw.angular_velocity.x = f64::NAN;
    assert_eq!(b.on_imu(&raw, &mut out), Err(Refusal::BadImu));
}

#[test]
fn efforts_go_to_the_motor_bus_for_the_tick_whose_stamp_they_name() {
    let mut p = params();
    p.hardware.params.driver_pd = false; // drivers that take efforts only
    let mut b = bridge(&p);
    let n = p.robot.joints().len();
    let zeros = vec![0.0; n];
    let mut cmd = MotorCommand::default();
    let efforts = |stamp_tick: u64, e: Vec<f64>| JointEfforts {
        header: l04_msgs::std_msgs::Header { stamp: Time::from_secs_f64(stamp_tick as f64 * 1e-3), frame_id: String::new() },
        tick: stamp_tick,
        mode: 0,
        effort: e,
        ..Default::default()
    };
    assert_eq!(b.on_efforts(&efforts(7, zeros.clone()), &mut cmd), Err(Refusal::NoState));
    for tick in 7..=9 {
        b.on_motor_state(&motor_state(&p, tick, &zeros, &zeros, &zeros), &mut JointState::default()).unwrap();
    }
    let rod = p.robot.joint("rod_back_r").unwrap();
    let mut e = zeros.clone();
    e[rod.index] = 10.0 * rod.effort_max; // far beyond the limit
    b.on_efforts(&efforts(8, e), &mut cmd).unwrap();
    assert_eq!(cmd.tick, 8, "answers the state it names by stamp");
    let mut back = vec![0.0; n];
    p.hardware.motor_map().efforts_to_joints(&cmd.effort, &mut back).unwrap();
    assert!((back[rod.index] - rod.effort_max).abs() < 1e-9, "clamped to robot.yaml's effort_max");
    assert_eq!(b.counters.clamped_efforts, 1);
    // An unknown stamp, a stale one, NaN: never forwarded.
    assert!(matches!(b.on_efforts(&efforts(3, zeros.clone()), &mut cmd), Err(Refusal::Stale { .. })));
    let mut odd = efforts(9, zeros.clone());
    odd.header.stamp.nanosec += 1;
    assert!(matches!(b.on_efforts(&odd, &mut cmd), Err(Refusal::UnknownStamp { .. })));
    let mut nan = zeros.clone();
    nan[0] = f64::INFINITY;
    assert!(matches!(b.on_efforts(&efforts(9, nan), &mut cmd), Err(Refusal::NonFinite { .. })));
}

/// Drivers with their own PD (hardware.yaml driver_pd): the setpoint reaches the bus in motor
/// units, positions clamped to the joint ranges, gains checked against robot.yaml's; the
/// form the drivers do not take is refused.
#[test]
fn a_driver_setpoint_goes_to_the_bus_in_motor_units_within_the_limits() {
    let mut p = params();
    p.hardware.params.driver_pd = true;
    let mut b = bridge(&p);
    let n = p.robot.joints().len();
    let zeros = vec![0.0; n];
    b.on_motor_state(&motor_state(&p, 8, &zeros, &zeros, &zeros), &mut JointState::default()).unwrap();
    let rod = p.robot.joint("rod_front_l").unwrap();
    let hip = p.robot.joint("hip_pitch_r").unwrap();
    let mut msg = JointEfforts {
        header: l04_msgs::std_msgs::Header { stamp: Time::from_secs_f64(0.008), frame_id: String::new() },
        tick: 8,
        effort: zeros.clone(),
        position: p.robot.default_positions(),
        kp: p.robot.joints().iter().map(|j| j.gains.kp).collect(),
        kd: p.robot.joints().iter().map(|j| j.gains.kd).collect(),
        ..Default::default()
    };
    msg.position[rod.index] = rod.position.max + 0.05; // beyond the rod's travel
    msg.position[hip.index] = 0.1;
    let mut cmd = MotorCommand::default();
    b.on_efforts(&msg, &mut cmd).unwrap();
    let map = p.hardware.motor_map();
    let (mut f, mut q, mut kp, mut kd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    map.setpoints_to_joints((&cmd.effort, &cmd.position, &cmd.kp, &cmd.kd), (&mut f, &mut q, &mut kp, &mut kd)).unwrap();
    assert!((q[hip.index] - 0.1).abs() < 1e-12 && (q[rod.index] - rod.position.max).abs() < 1e-12, "{q:?}");
    assert_eq!(b.counters.clamped_positions, 1);
    for j in p.robot.joints() {
        assert!((kp[j.index] - j.gains.kp).abs() < 1e-9 * j.gains.kp.max(1.0) && (kd[j.index] - j.gains.kd).abs() < 1e-9 * j.gains.kd.max(1.0), "{}", j.name);
    }
    let motor = (0..map.len()).find(|&m| map.joint_of(m) == hip.index).unwrap();
    let gear = map.transmission(motor).gear;
    assert!((cmd.kp[motor] - hip.gains.kp / (gear * gear)).abs() < 1e-12, "motor units: kp / gear²");

    let mut stiff = msg.clone();
    stiff.kp[hip.index] = 2.0 * hip.gains.kp;
    assert!(matches!(b.on_efforts(&stiff, &mut cmd), Err(Refusal::Gain { field: "kp", .. })), "twice robot.yaml's stiffness");
    let mut negative = msg.clone();
    negative.kd[rod.index] = -1.0;
    assert!(matches!(b.on_efforts(&negative, &mut cmd), Err(Refusal::Gain { field: "kd", .. })));
    let mut nan = msg.clone();
    nan.position[0] = f64::NAN;
    assert!(matches!(b.on_efforts(&nan, &mut cmd), Err(Refusal::NonFinite { field: "position", .. })));
    let efforts_only = JointEfforts { position: vec![], kp: vec![], kd: vec![], ..msg.clone() };
    assert_eq!(b.on_efforts(&efforts_only, &mut cmd), Err(Refusal::EffortsToPdDrivers));
    let mut host = params();
    host.hardware.params.driver_pd = false;
    b = bridge(&host);
    b.on_motor_state(&motor_state(&host, 8, &zeros, &zeros, &zeros), &mut JointState::default()).unwrap();
    assert_eq!(b.on_efforts(&msg, &mut cmd), Err(Refusal::SetpointToEffortDrivers));
}
