//! Hardware ↔ canonical conversions: round trips, power balance, and the physics of the
//! IMU mount (a reading taken by a rotated IMU comes back to the base frame).

use std::f64::consts::{FRAC_PI_2, PI};

use l04_math::range::Interval;
use l04_math::{ImuMount, ImuSample, MotorMap, MotorMapError, PdGains, PdLimits, SeededRng, Transmission, driver_effort, roll_pitch, smooth_ramp, tilt_rad};
use nalgebra::{UnitQuaternion, Vector3};

fn screw() -> Transmission {
    // A ball screw with 10 mm lead, mounted reversed, encoder zero 0.3 rad off.
    Transmission { sign: -1.0, gear: 2.0 * PI / 0.01, zero_offset: 0.3 }
}

#[test]
fn transmission_round_trips_and_conserves_power() {
    let t = screw();
    let (q, qdot, tau) = (0.58, -0.4, 350.0);
    assert!((t.joint_position(t.motor_position(q)) - q).abs() < 1e-12);
    assert!((t.joint_velocity(t.motor_velocity(qdot)) - qdot).abs() < 1e-12);
    assert!((t.joint_effort(t.motor_effort(tau)) - tau).abs() < 1e-9);
    // Ideal transmission: motor power = joint power.
    let p_joint = tau * qdot;
    let p_motor = t.motor_effort(tau) * t.motor_velocity(qdot);
    assert!((p_joint - p_motor).abs() < 1e-9, "{p_joint} vs {p_motor}");
    // Reversed sign: pushing the joint positive means a negative motor torque.
    assert!(t.motor_effort(1.0) < 0.0);
}

fn map3() -> MotorMap {
    // Motor 0 drives joint 2, motor 1 joint 0, motor 2 joint 1.
    let t = [screw(), Transmission { sign: 1.0, gear: 6.0, zero_offset: -0.1 }, Transmission { sign: -1.0, gear: 1.0, zero_offset: 0.0 }];
    MotorMap::new(vec![2, 0, 1], t.to_vec(), 3).unwrap()
}

#[test]
fn motor_map_permutes_and_round_trips() {
    let map = map3();
    let (q, qd, tau) = ([0.1, -0.2, 0.6], [1.0, 2.0, 3.0], [10.0, -5.0, 400.0]);
    let (mut mp, mut mv, mut me) = ([0.0; 3], [0.0; 3], [0.0; 3]);
    map.to_motors((&q, &qd, &tau), (&mut mp, &mut mv, &mut me)).unwrap();
    // Motor 1 is joint 0 with gear 6 and offset -0.1: 6·0.1 − 0.1 = 0.5.
    assert!((mp[1] - 0.5).abs() < 1e-12);
    let (mut q2, mut qd2, mut tau2) = ([0.0; 3], [0.0; 3], [0.0; 3]);
    map.to_joints((&mp, &mv, &me), (&mut q2, &mut qd2, &mut tau2)).unwrap();
    for j in 0..3 {
        assert!((q2[j] - q[j]).abs() < 1e-12 && (qd2[j] - qd[j]).abs() < 1e-12 && (tau2[j] - tau[j]).abs() < 1e-9);
    }
    let mut cmd = [0.0; 3];
    map.efforts_to_motors(&tau, &mut cmd).unwrap();
    let mut back = [0.0; 3];
    map.efforts_to_joints(&cmd, &mut back).unwrap();
    assert!(back.iter().zip(&tau).all(|(a, b)| (a - b).abs() < 1e-9));
}

#[test]
fn motor_map_refuses_bad_buses() {
    let t = vec![screw(); 3];
    assert_eq!(MotorMap::new(vec![0, 1, 1], t.clone(), 3), Err(MotorMapError::JointTwice { joint: 1, first: 1, second: 2 }));
    assert_eq!(MotorMap::new(vec![0, 1, 5], t.clone(), 3), Err(MotorMapError::JointOutOfRange { motor: 2, joint: 5, joints: 3 }));
    assert_eq!(MotorMap::new(vec![0, 1], t[..2].to_vec(), 3), Err(MotorMapError::JointWithoutMotor { joint: 2 }));
    let mut bad = t.clone();
    bad[1].sign = 0.5;
    assert!(matches!(MotorMap::new(vec![0, 1, 2], bad, 3), Err(MotorMapError::BadTransmission { motor: 1, .. })));
    let mut short = [0.0; 2];
    assert_eq!(map3().efforts_to_motors(&[1.0; 3], &mut short), Err(MotorMapError::Length { found: 2, expected: 3 }));
}

#[test]
fn imu_mount_round_trips_random_samples() {
    let mount = ImuMount::from_rpy_rad(PI, 0.0, FRAC_PI_2);
    let mut rng = SeededRng::new(7);
    for _ in 0..1000 {
        let base = ImuSample {
            orientation: UnitQuaternion::from_euler_angles(rng.symmetric(1.0), rng.symmetric(1.0), rng.symmetric(3.0)),
            angular_velocity_radps: Vector3::new(rng.symmetric(5.0), rng.symmetric(5.0), rng.symmetric(5.0)),
            linear_acceleration_mps2: Vector3::new(rng.symmetric(20.0), rng.symmetric(20.0), rng.symmetric(20.0)),
        };
        let back = mount.to_base(&mount.to_imu(&base));
        assert!(back.orientation.angle_to(&base.orientation) < 1e-12);
        assert!((back.angular_velocity_radps - base.angular_velocity_radps).norm() < 1e-12);
        assert!((back.linear_acceleration_mps2 - base.linear_acceleration_mps2).norm() < 1e-12);
    }
}

#[test]
fn upside_down_imu_reads_gravity_negative_and_bridge_restores_it() {
    // Mounted upside down (roll π): a robot standing still and level makes the IMU read
    // −9.81 on its own z; converted to the base it must read +9.81 on z and zero tilt.
    let mount = ImuMount::from_rpy_rad(PI, 0.0, 0.0);
    let level = ImuSample {
        orientation: UnitQuaternion::identity(),
        angular_velocity_radps: Vector3::new(0.0, 0.0, 0.5),
        linear_acceleration_mps2: Vector3::new(0.0, 0.0, 9.81),
    };
    let raw = mount.to_imu(&level);
    assert!((raw.linear_acceleration_mps2.z + 9.81).abs() < 1e-12);
    assert!((raw.angular_velocity_radps.z + 0.5).abs() < 1e-12, "yaw rate flips sign upside down");
    assert!((tilt_rad(&raw.orientation) - PI).abs() < 1e-12);
    let base = mount.to_base(&raw);
    assert!(tilt_rad(&base.orientation) < 1e-12);
    assert!((base.linear_acceleration_mps2.z - 9.81).abs() < 1e-12);
}

#[test]
fn roll_pitch_reads_the_physical_lean() {
    // Leaning right (right side down) is a positive roll about x (FLU).
    let (roll, pitch) = roll_pitch(&UnitQuaternion::from_euler_angles(0.1, -0.2, 1.0));
    assert!((roll - 0.1).abs() < 1e-12 && (pitch + 0.2).abs() < 1e-12);
    assert!((tilt_rad(&UnitQuaternion::from_euler_angles(0.3, 0.0, 2.0)) - 0.3).abs() < 1e-12);
}

#[test]
fn smooth_ramp_starts_and_ends_at_rest() {
    assert_eq!(smooth_ramp(-1.0, 2.0), 0.0);
    assert_eq!(smooth_ramp(1.0, 2.0), 0.5);
    assert_eq!(smooth_ramp(3.0, 2.0), 1.0);
    assert_eq!(smooth_ramp(0.0, 0.0), 1.0);
    assert_eq!(smooth_ramp(f64::NAN, 2.0), 0.0);
    // Slope at the ends ≈ 0: a finite difference over 1 ms is tiny relative to the mean slope.
    let d = smooth_ramp(0.001, 2.0) - smooth_ramp(0.0, 2.0);
    assert!(d < 1e-5, "{d}");
}

#[test]
fn a_message_quaternion_is_taken_only_finite_and_of_unit_norm() {
    let q = l04_math::unit_quaternion_wxyz([0.9950, 0.0998, 0.0, 0.0]).expect("unit within rounding");
    assert!((q.w - 0.9950 / 0.9950f64.hypot(0.0998)).abs() < 1e-12, "normalised");
    for bad in [[0.0; 4], [1.0, 0.0, 0.0, f64::NAN], [2.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, f64::INFINITY]] {
        assert!(l04_math::unit_quaternion_wxyz(bad).is_none(), "{bad:?}");
    }
}

/// A driver closing the PD in motor units on the converted setpoint gives, back at the joint,
/// the effort the joint-space law gives: the bridge's conversion and fake_hw's driver agree
/// with the host PD to rounding, whatever the sign, gear and encoder offset.
#[test]
fn a_setpoint_tracked_in_motor_units_is_the_joint_pd() {
    let map = map3();
    let limits = PdLimits { position: Interval { min: -1.0, max: 1.0 }, effort: 1e6 };
    let (ff, target, kp, kd) = ([0.0, 1.5, -2.0], [0.3, -0.4, 0.05], [60000.0, 80.0, 5.0], [600.0, 2.0, 0.1]);
    let (q, qd) = ([0.1, -0.2, 0.6], [0.05, 2.0, -3.0]);
    let (mut mf, mut mt, mut mkp, mut mkd) = ([0.0; 3], [0.0; 3], [0.0; 3], [0.0; 3]);
    map.setpoints_to_motors((&ff, &target, &kp, &kd), (&mut mf, &mut mt, &mut mkp, &mut mkd)).unwrap();
    let (mut mp, mut mv, mut me) = ([0.0; 3], [0.0; 3], [0.0; 3]);
    map.to_motors((&q, &qd, &[0.0; 3]), (&mut mp, &mut mv, &mut me)).unwrap();
    for m in 0..3 {
        let j = map.joint_of(m);
        let t = map.transmission(m);
        // The driver's law in its own units, with limits far away.
        let tau_motor = mf[m] + mkp[m] * (mt[m] - mp[m]) - mkd[m] * mv[m];
        let want = ff[j] + kp[j] * (target[j] - q[j]) - kd[j] * qd[j];
        assert!((t.joint_effort(tau_motor) - want).abs() < 1e-6 * want.abs().max(1.0), "motor {m}: {} vs {want}", t.joint_effort(tau_motor));
        assert!((driver_effort(ff[j], target[j], q[j], qd[j], PdGains { kp: kp[j], kd: kd[j] }, limits) - want).abs() < 1e-9);
    }
    let (mut f, mut tg, mut p, mut d) = ([0.0; 3], [0.0; 3], [0.0; 3], [0.0; 3]);
    map.setpoints_to_joints((&mf, &mt, &mkp, &mkd), (&mut f, &mut tg, &mut p, &mut d)).unwrap();
    for j in 0..3 {
        assert!((f[j] - ff[j]).abs() < 1e-9 && (tg[j] - target[j]).abs() < 1e-12, "joint {j}");
        assert!((p[j] - kp[j]).abs() < 1e-9 * kp[j] && (d[j] - kd[j]).abs() < 1e-9 * kd[j], "joint {j}");
    }
    // The driver clamps to its limit and never passes on a non-finite feed-forward.
    let tight = PdLimits { effort: 10.0, ..limits };
    assert_eq!(driver_effort(5.0, 1.0, 0.0, 0.0, PdGains { kp: 100.0, kd: 0.0 }, tight), 10.0);
    assert_eq!(driver_effort(f64::NAN, 0.1, 0.0, 0.0, PdGains { kp: 10.0, kd: 0.0 }, tight), 1.0);
}
