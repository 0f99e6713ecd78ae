//! fake_hw's driver behaviour on the real MuJoCo model: hardware-convention reports, the
//! lockstep command rule, the driver watchdog, the hanging rig and pushes.

use std::path::{Path, PathBuf};

use l04_fake_hw::{CommandVerdict, FakeHardware, FakeHwParams, Pacing, Push};
use l04_msgs::l04_msgs::{MotorCommand, MotorState};
use l04_params::Params;
use l04_sim::L04Sim;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn cfg() -> FakeHwParams {
    FakeHwParams {
        model_file: root().join("models/l04.xml"),
        pacing: Pacing::Lockstep,
        lockstep_timeout_s: 0.1,
        driver_watchdog_s: 0.02,
        driver_damping_scale: 1.0,
        fixed_base: false,
        fixed_base_lift_m: 0.15,
        seed: 0,
        duration_s: 0.0,
        initial_joints: Default::default(),
        initial_joint_noise: 0.0,
        imu_gyro_noise_radps: 0.0,
        ground_truth_decimation: 10,
        pushes: vec![],
        fault_nan_imu_at_s: -1.0,
        actuation_latency_ticks: 0,
        motor_strength: 1.0,
        imu_gyro_bias_radps: [0.0; 3],
        realtime: Default::default(),
    }
}

fn hw(cfg: &FakeHwParams) -> (FakeHardware, Params) {
    let p = Params::load(&root().join("params")).unwrap();
    let sim = L04Sim::load(&cfg.model_file, &p.robot).unwrap();
    (FakeHardware::new(sim, &p, cfg).unwrap(), p)
}

fn command(hw: &FakeHardware, n: usize) -> MotorCommand {
    MotorCommand { tick: hw.tick(), effort: vec![0.0; n], ..Default::default() }
}

#[test]
fn reports_are_in_hardware_conventions() {
    let mut c = cfg();
    c.initial_joints.insert("hip_pitch_l".into(), 0.2);
    let (mut hw, p) = hw(&c);
    let mut state = MotorState::default();
    hw.motor_state(&mut state);
    let map = p.hardware.motor_map();
    let motor = (0..map.len()).find(|&m| p.robot.joints()[map.joint_of(m)].name == "hip_pitch_l").unwrap();
    let t = map.transmission(motor);
    // p_m = sign · gear · q + offset at the motor's bus position, not the joint's.
    assert!((state.position[motor] - (t.sign * t.gear * 0.2 + t.zero_offset)).abs() < 1e-9, "{}", state.position[motor]);
    // After settling on the floor (the first step is a free fall: the keyframe floats a hair
    // above the ground), the upside-down IMU reads gravity on its −z, the base on its +z.
    for _ in 0..300 {
        hw.step().unwrap();
    }
    let raw = hw.imu();
    let base = p.hardware.imu_mount().to_base(&raw);
    assert!(raw.linear_acceleration_mps2.z < -8.0, "{:?}", raw.linear_acceleration_mps2);
    assert!(base.linear_acceleration_mps2.z > 8.0, "{:?}", base.linear_acceleration_mps2);
}

#[test]
fn a_hanging_robot_s_imu_reads_the_rig_holding_it_up() {
    // Pinned in the air, the base does not fall: its accelerometer reads +g up, as a real
    // robot's does on the gantry (and as l04 preflight expects before the motors are enabled).
    let (mut hw, p) = hw(&FakeHwParams { fixed_base: true, ..cfg() });
    for _ in 0..50 {
        hw.step().unwrap();
    }
    let base = p.hardware.imu_mount().to_base(&hw.imu());
    let a = base.linear_acceleration_mps2;
    assert!((a.z - 9.81).abs() < 0.01 && a.x.abs() < 1e-6 && a.y.abs() < 1e-6, "{a:?}");
}

#[test]
fn the_gyro_noise_is_drawn_per_tick_not_per_reading() {
    // fake_hw offers tick 0 again until the controllers answer, as often as their start-up
    // takes: the noise (so a lockstep run) must not depend on how many times a tick was read.
    let noisy = FakeHwParams { imu_gyro_noise_radps: 0.05, seed: 3, ..cfg() };
    let (mut once, _) = hw(&noisy);
    let (mut thrice, _) = hw(&noisy);
    let first = once.imu().angular_velocity_radps;
    for _ in 0..3 {
        assert_eq!(thrice.imu().angular_velocity_radps, first, "a second reading of tick 0 drew new noise");
    }
    let mut readings = Vec::new();
    for hw in [&mut once, &mut thrice] {
        hw.step().unwrap();
        readings.push(hw.imu().angular_velocity_radps);
    }
    assert_eq!(readings[0], readings[1], "tick 1's noise depends on how often tick 0 was read");
    let (mut quiet, _) = hw(&FakeHwParams { imu_gyro_noise_radps: 0.0, ..noisy });
    let clean = quiet.imu().angular_velocity_radps;
    assert!((first - clean).norm() > 1e-3, "no noise drawn at all: {first:?} vs {clean:?}");
}

#[test]
fn lockstep_accepts_only_the_current_tick_and_refuses_bad_frames() {
    let (mut hw, p) = hw(&cfg());
    let n = p.robot.joints().len();
    let mut cmd = command(&hw, n);
    assert_eq!(hw.offer(&cmd, Pacing::Lockstep), CommandVerdict::Accepted);
    hw.step().unwrap();
    assert_eq!(hw.offer(&cmd, Pacing::Lockstep), CommandVerdict::Late);
    cmd.tick = 5;
    assert_eq!(hw.offer(&cmd, Pacing::Lockstep), CommandVerdict::Future);
    let mut nan = command(&hw, n);
    nan.effort[2] = f64::NAN;
    assert_eq!(hw.offer(&nan, Pacing::Lockstep), CommandVerdict::Malformed);
    let mut short = command(&hw, n);
    short.effort.pop();
    assert_eq!(hw.offer(&short, Pacing::Lockstep), CommandVerdict::Malformed);
    // Real time applies the newest command even if it answers an earlier tick.
    let mut earlier = command(&hw, n);
    earlier.tick = 0;
    assert_eq!(hw.offer(&earlier, Pacing::Realtime), CommandVerdict::Late, "not newer than the applied one");
    // One its transport could not decode counts with them.
    assert_eq!(hw.refuse_undecodable(), CommandVerdict::Malformed);
    let c = hw.counters;
    assert_eq!((c.accepted, c.late, c.future, c.malformed), (1, 2, 1, 3));
}

#[test]
fn without_commands_the_drivers_damp_after_the_watchdog_time() {
    let (mut hw, p) = hw(&cfg());
    let n = p.robot.joints().len();
    assert!(hw.damping(), "damping until the first command");
    for _ in 0..10 {
        let cmd = command(&hw, n);
        hw.offer(&cmd, Pacing::Lockstep);
        hw.step().unwrap();
    }
    assert!(!hw.damping());
    // 20 ms without a command: still holding the last one; the 21st tick damps.
    for _ in 0..20 {
        hw.step().unwrap();
    }
    assert!(!hw.damping());
    hw.step().unwrap();
    assert!(hw.damping());
    assert_eq!(hw.counters.watchdog_trips, 1);
}

#[test]
fn the_hanging_rig_holds_the_base_and_a_push_moves_a_free_one() {
    let mut c = cfg();
    c.fixed_base = true;
    let (mut hanging, _) = hw(&c);
    let z0 = hanging.sim().base_position()[2];
    for _ in 0..500 {
        hanging.step().unwrap();
    }
    assert!((hanging.sim().base_position()[2] - z0).abs() < 1e-12, "the pinned base moved");

    let mut c = cfg();
    c.pushes = vec![Push { time_s: 0.0, duration_s: 0.05, force_n: [0.0, 200.0, 0.0] }];
    let (mut pushed, _) = hw(&c);
    let (mut still, _) = hw(&cfg());
    for _ in 0..100 {
        pushed.step().unwrap();
        still.step().unwrap();
    }
    let dy = pushed.sim().base_position()[1] - still.sim().base_position()[1];
    // 200 N for 50 ms on ~31 kg: ≈ 0.3 m/s sideways; after 0.1 s well over 1 cm.
    assert!(dy > 0.01, "push moved the base {dy} m");
}

#[test]
fn a_command_is_applied_after_the_actuation_latency_and_scaled_by_the_motor_strength() {
    let c = FakeHwParams { actuation_latency_ticks: 3, motor_strength: 0.5, fixed_base: true, ..cfg() };
    let (mut delayed, p) = hw(&c);
    let n = p.robot.joints().len();
    let map = p.hardware.motor_map();
    // One joint pushed hard; see when its velocity starts to move.
    let motor = (0..map.len()).find(|&m| p.robot.joints()[map.joint_of(m)].name == "head_yaw").unwrap();
    let joint = map.joint_of(motor);
    let mut qd = vec![0.0; n];
    let mut moved_at = None;
    for k in 0..8u64 {
        let mut effort = vec![0.0; n];
        effort[motor] = 5.0;
        let cmd = MotorCommand { tick: delayed.tick(), effort, ..MotorCommand::default() };
        assert_eq!(delayed.offer(&cmd, Pacing::Lockstep), CommandVerdict::Accepted);
        delayed.step().unwrap();
        delayed.sim().joint_velocities(&mut qd);
        if moved_at.is_none() && qd[joint].abs() > 1e-6 {
            moved_at = Some(k);
        }
    }
    // Offered at tick 0, applied from tick 3 on (the step of tick 3 moves it).
    assert_eq!(moved_at, Some(3));

    // Strength: from rest, one step's velocity is proportional to the applied torque.
    let first_step_velocity = |strength: f64| -> f64 {
        let (mut hw, _) = hw(&FakeHwParams { motor_strength: strength, fixed_base: true, ..cfg() });
        let mut effort = vec![0.0; n];
        effort[motor] = 5.0;
        hw.offer(&MotorCommand { tick: 0, effort, ..MotorCommand::default() }, Pacing::Lockstep);
        hw.step().unwrap();
        let mut qd = vec![0.0; n];
        hw.sim().joint_velocities(&mut qd);
        qd[joint]
    };
    let (full, half) = (first_step_velocity(1.0), first_step_velocity(0.5));
    assert!(full.abs() > 1e-4 && (half / full - 0.5).abs() < 0.01, "{half} / {full}");
}

/// Drivers that close the PD loop (MotorCommand.position/kp/kd): after the latency the
/// setpoint is tracked on each step's own reading, so one command keeps correcting as the
/// joint moves; bad setpoints are refused like bad efforts.
#[test]
fn a_driver_setpoint_is_tracked_on_each_reading_after_the_latency() {
    let c = FakeHwParams { actuation_latency_ticks: 3, fixed_base: true, driver_watchdog_s: 0.05, ..cfg() };
    let (mut hw, p) = hw(&c);
    let n = p.robot.joints().len();
    let map = p.hardware.motor_map();
    let motor = (0..map.len()).find(|&m| p.robot.joints()[map.joint_of(m)].name == "head_yaw").unwrap();
    let joint = map.joint_of(motor);
    let t = *map.transmission(motor);
    let gains = p.robot.joints()[joint].gains;
    let mut state = MotorState::default();
    hw.motor_state(&mut state);
    // Hold every motor where it is, without stiffness, and drive head_yaw 0.1 rad on.
    let mut cmd = MotorCommand { tick: 0, effort: vec![0.0; n], position: state.position.clone(), kp: vec![0.0; n], kd: vec![0.0; n], ..Default::default() };
    cmd.position[motor] = t.motor_position(t.joint_position(state.position[motor]) + 0.1);
    cmd.kp[motor] = t.motor_gain(gains.kp);
    cmd.kd[motor] = t.motor_gain(gains.kd);
    let mut bad = cmd.clone();
    bad.kd[motor] = -1.0;
    assert_eq!(hw.offer(&bad, Pacing::Lockstep), CommandVerdict::Malformed, "a negative gain");
    let mut short = cmd.clone();
    short.position.pop();
    assert_eq!(hw.offer(&short, Pacing::Lockstep), CommandVerdict::Malformed, "a short setpoint");
    assert_eq!(hw.offer(&cmd, Pacing::Lockstep), CommandVerdict::Accepted);
    let mut applied = Vec::new();
    for _ in 0..12 {
        hw.motor_state(&mut state);
        let (q, qd) = (t.joint_position(state.position[motor]), t.joint_velocity(state.velocity[motor]));
        hw.step().unwrap();
        hw.motor_state(&mut state);
        let law = gains.kp * (t.joint_position(cmd.position[motor]) - q) - gains.kd * qd;
        applied.push((t.joint_effort(state.effort[motor]), law));
    }
    // Nothing applied while the setpoint is on the bus (no earlier command; the joint at rest)...
    assert!(applied[..3].iter().all(|(e, _)| e.abs() < 1e-9), "{applied:?}");
    // ...then the drivers' PD on the reading of that very step, not of the command's tick.
    for (k, (e, law)) in applied.iter().enumerate().skip(3) {
        assert!((e - law).abs() < 1e-6 * law.abs().max(1.0), "tick {k}: applied {e}, the law on this reading {law}");
    }
    assert!((applied[11].0 - applied[3].0).abs() > 1e-3 * applied[3].0.abs(), "the effort follows the moving joint: {applied:?}");
}

#[test]
fn in_process_lockstep_steps_once_per_answered_tick_and_holds_an_unanswered_start() {
    use l04_hardware::{Hardware, HardwareError};
    let (fake, p) = hw(&cfg());
    let n = p.robot.joints().len();
    let mut hw = l04_fake_hw::SimHardware::new(fake, Pacing::Lockstep);
    let (mut state, mut imu) = (MotorState::default(), l04_msgs::sensor_msgs::Imu::default());
    hw.read(&mut state, &mut imu).unwrap();
    assert_eq!((state.tick, state.position.len()), (0, n));
    assert_eq!(imu.header.stamp, state.header.stamp, "the IMU sample is the tick's");
    // Nothing drives the robot yet: an unanswered tick is read again, not stepped.
    hw.read(&mut state, &mut imu).unwrap();
    assert_eq!(state.tick, 0);
    let mut cmd = MotorCommand { tick: 0, effort: vec![0.0; n], ..Default::default() };
    hw.write(&cmd).unwrap();
    hw.read(&mut state, &mut imu).unwrap();
    assert_eq!(state.tick, 1, "answered: one step");
    // A command for another tick is refused and the drivers keep the last.
    assert!(matches!(hw.write(&cmd), Err(HardwareError::Refused { tick: 0, .. })));
    cmd.effort.pop();
    cmd.tick = 1;
    assert!(matches!(hw.write(&cmd), Err(HardwareError::Refused { tick: 1, .. })), "a short frame");
    // Once commanded, an unanswered tick steps anyway as a missed deadline (the drivers hold, then damp).
    hw.read(&mut state, &mut imu).unwrap();
    assert_eq!(state.tick, 2);
    assert_eq!(hw.fake().counters.missed_deadlines, 1);
    assert_eq!(hw.fake().counters.accepted, 1);
}

#[test]
fn lockstep_holds_a_tick_until_the_first_command_then_counts_each_unanswered_one_as_missed() {
    use l04_fake_hw::{HOLD_REOFFER, Unanswered};
    use std::time::Duration;
    let (mut hw, p) = hw(&cfg());
    let timeout = Duration::from_secs(2);
    // Before any command: a short wait (the chain may still be matching), then held.
    assert_eq!(hw.lockstep_wait(timeout), HOLD_REOFFER);
    assert_eq!(hw.lockstep_wait(Duration::from_millis(10)), Duration::from_millis(10), "never longer than the timeout");
    assert_eq!(hw.unanswered(), Unanswered::Hold);
    assert_eq!(hw.counters.missed_deadlines, 0, "holding is not a miss");
    assert_eq!(hw.offer(&command(&hw, p.robot.joints().len()), Pacing::Lockstep), CommandVerdict::Accepted);
    hw.step().unwrap();
    // Commanded: the whole timeout, then a step counted as missed.
    assert_eq!(hw.lockstep_wait(timeout), timeout);
    assert_eq!(hw.unanswered(), Unanswered::Step);
    assert_eq!(hw.counters.missed_deadlines, 1);
}
