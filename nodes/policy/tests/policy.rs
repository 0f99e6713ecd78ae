//! The policy node's step on plain data: stale inputs publish nothing, the command is
//! clamped and ramped, the action is scaled and clipped and answers its gait tick.

use std::path::Path;

use l04_math::ImuSample;
use l04_msgs::builtin_interfaces::Time;
use l04_msgs::geometry_msgs::{Twist, Vector3};
use l04_msgs::l04_msgs::GaitState;
use l04_params::Params;
use l04_policy::Mlp;
use l04_policy_node::{PolicyNode, Skip, StampedImu};
use nalgebra::{UnitQuaternion, Vector3 as V3};

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

fn node() -> (PolicyNode, Params) {
    node_with(Params::load(&root().join("params")).unwrap())
}

fn node_with(params: Params) -> (PolicyNode, Params) {
    node_with_policy(params, |_| {})
}

fn node_with_policy(params: Params, edit: impl FnOnce(&mut l04_params::Policy)) -> (PolicyNode, Params) {
    let mut policy = l04_params::load_policy(&root().join("params"), &params.robot).unwrap();
    edit(&mut policy);
    let mlp = Mlp::load(&root().join("crates/l04_policy/tests/fixtures/policy_40x6.onnx")).unwrap();
    (PolicyNode::new(&params, policy, mlp), params)
}

fn gait(tick: u64) -> GaitState {
    let mut g = GaitState { tick, phase: 0.3, feedforward_joints: vec![0.0, 0.0, 0.0, 0.0, 0.58, 0.58, 0.58, 0.58], ..Default::default() };
    g.header.stamp = Time::from_secs_f64(tick as f64 * 1e-3);
    g
}

fn imu(stamp_s: f64) -> StampedImu {
    StampedImu {
        stamp_s,
        sample: ImuSample { orientation: UnitQuaternion::identity(), angular_velocity_radps: V3::zeros(), linear_acceleration_mps2: V3::new(0.0, 0.0, 9.81) },
    }
}

#[test]
fn an_action_answers_its_tick_within_the_clip() {
    let (mut n, p) = node();
    let q = p.robot.default_positions();
    let qd = vec![0.0; q.len()];
    let a = n.step(&gait(100), Some((0.1, &q, &qd)), Some(&imu(0.1))).unwrap();
    assert_eq!(a.gait_tick, 100);
    let clip = n.policy().params.action.clip;
    assert!(a.action.iter().zip(clip).all(|(v, c)| v.abs() <= c));
    assert!(a.action.iter().any(|v| *v != 0.0));
}

#[test]
fn stale_or_missing_inputs_publish_nothing() {
    let (mut n, p) = node();
    let q = p.robot.default_positions();
    let qd = vec![0.0; q.len()];
    // The joint state is 10 ms older than the step (limit 10 ms).
    let err = n.step(&gait(100), Some((0.09, &q, &qd)), Some(&imu(0.1))).unwrap_err();
    assert!(matches!(err, Skip::Stale { what: "joint state", .. }), "{err}");
    assert!(matches!(n.step(&gait(100), Some((0.1, &q, &qd)), None), Err(Skip::Missing("IMU sample"))));
    let mut nan = qd.clone();
    nan[4] = f64::NAN;
    assert!(matches!(n.step(&gait(100), Some((0.1, &q, &nan)), Some(&imu(0.1))), Err(Skip::Observation(_))));
    // The missing IMU sample is the start (no sample yet), not a fault.
    assert_eq!((n.counters.published, n.counters.skipped, n.counters.awaiting_inputs), (0, 2, 1));
}

#[test]
fn commands_are_clamped_and_ramp_at_the_accel_limit() {
    let (mut n, p) = node();
    let q = p.robot.default_positions();
    let qd = vec![0.0; q.len()];
    let twist = Twist { linear: Vector3 { x: 5.0, y: 0.0, z: 0.0 }, angular: Vector3 { x: 0.0, y: 0.0, z: f64::NAN } };
    assert!(!n.set_command(&twist, 0.0), "a NaN command is refused whole");
    let twist = Twist { linear: Vector3 { x: 5.0, y: -0.1, z: 0.0 }, angular: Vector3::default() };
    assert!(n.set_command(&twist, 0.0));
    let limits = n.policy().params.cmd_vel.clone();
    // Steps 25 ms apart: vx ramps at max_accel toward the forward limit, then back to the
    // (shorter) backward one.
    let mut t: f64 = 0.1;
    let ramp = |n: &mut PolicyNode, t: &mut f64, seconds: f64| {
        for _ in 0..(seconds / 0.025).round() as u64 {
            n.step(&gait((*t * 1000.0).round() as u64), Some((*t, &q, &qd)), Some(&imu(*t))).unwrap();
            *t += 0.025;
        }
    };
    ramp(&mut n, &mut t, 2.0 * limits.max[0] / limits.max_accel[0] + 0.1);
    let [vx, vy, _] = n.command();
    assert!((vx - limits.max[0]).abs() < 1e-9 && (vy + 0.1).abs() < 1e-9, "{vx} {vy}");
    let back = Twist { linear: Vector3 { x: -5.0, y: 0.0, z: 0.0 }, angular: Vector3::default() };
    assert!(n.set_command(&back, t));
    ramp(&mut n, &mut t, 2.0 * (limits.max[0] - limits.min[0]) / limits.max_accel[0] + 0.1);
    let [vx, _, _] = n.command();
    assert!((vx - limits.min[0]).abs() < 1e-9, "{vx}: the backward limit");
}

#[test]
fn an_unrenewed_command_is_zeroed_after_the_timeout_when_one_is_set() {
    let (mut n, p) = node();
    let q = p.robot.default_positions();
    let qd = vec![0.0; q.len()];
    let mut policy = n.policy().clone();
    policy.params.cmd_vel.timeout_s = 0.5;
    let mlp = Mlp::load(&root().join("crates/l04_policy/tests/fixtures/policy_40x6.onnx")).unwrap();
    n = PolicyNode::new(&p, policy, mlp);
    let forward = Twist { linear: Vector3 { x: 0.3, y: 0.0, z: 0.0 }, angular: Vector3::default() };
    n.set_command(&forward, 0.1);
    let step = |n: &mut PolicyNode, t: f64| n.step(&gait((t * 1000.0).round() as u64), Some((t, &q, &qd)), Some(&imu(t))).unwrap();
    // 1 m/s² reaches 0.3 m/s in 12 steps of 25 ms; at 0.55 s the command is 0.45 s old.
    for k in 0..=18u64 {
        step(&mut n, 0.1 + 0.025 * k as f64);
    }
    assert!((n.command()[0] - 0.3).abs() < 1e-9, "reached the command: {:?}", n.command());
    // Nobody renews it: past 0.5 s the target is zero and the command ramps down to it.
    for k in 19..=60u64 {
        step(&mut n, 0.1 + 0.025 * k as f64);
    }
    assert_eq!(n.command()[0], 0.0);
}

#[test]
fn the_action_is_the_networks_residual_whatever_the_gait_mode() {
    // The prior's command terms (stride, ratchet) are gait's: stepping or standing, the same
    // observation gives the same action, with the command it observed.
    let mut with_turn = Params::load(&root().join("params")).unwrap();
    let f = &mut with_turn.gait.params.feedforward;
    (f.turn_gain, f.turn_max_rad, f.turn_fade_mps, f.turn_settle_steps) = (3.0, 0.4, 0.0, 0);
    let (mut standing, p) = node_with_policy(with_turn.clone(), |_| ());
    let (mut stepping, _) = node_with_policy(with_turn, |_| ());
    let q = p.robot.default_positions();
    let qd = vec![0.0; q.len()];
    let forward = Twist { linear: Vector3 { x: 0.3, y: 0.0, z: 0.0 }, angular: Vector3 { x: 0.0, y: 0.0, z: 0.2 } };
    for n in [&mut standing, &mut stepping] {
        n.set_command(&forward, 0.0);
    }
    for k in 1..=20u64 {
        let t = 0.025 * k as f64;
        let mut g = GaitState { phase: 0.05 * k as f64, ..gait((t * 1000.0).round() as u64) };
        let a = standing.step(&g, Some((t, &q, &qd)), Some(&imu(t))).unwrap();
        g.mode = GaitState::STEPPING;
        let b = stepping.step(&g, Some((t, &q, &qd)), Some(&imu(t))).unwrap();
        assert_eq!(b.action, a.action, "step {k}");
        assert_eq!(b.command, stepping.command(), "step {k}: the command the observation held");
    }
    assert!(stepping.command()[0] > 0.0, "the command ramped up");
}

#[test]
fn a_stop_winds_the_command_down_and_takes_no_new_one_until_pd_walks_again() {
    use l04_msgs::l04_msgs::ControlMode;
    let (mut n, p) = node_with_policy(Params::load(&root().join("params")).unwrap(), |_| ());
    let q = p.robot.default_positions();
    let qd = vec![0.0; q.len()];
    let step = |n: &mut PolicyNode, t: f64| {
        n.step(&GaitState { mode: GaitState::STEPPING, ..gait((t * 1000.0).round() as u64) }, Some((t, &q, &qd)), Some(&imu(t))).unwrap()
    };
    let forward = Twist { linear: Vector3 { x: 0.3, y: 0.0, z: 0.0 }, ..Default::default() };
    n.on_mode(ControlMode::WALK);
    n.set_command(&forward, 0.0);
    for k in 1..=20u64 {
        step(&mut n, 0.025 * k as f64);
    }
    assert!((n.command()[0] - 0.3).abs() < 1e-9);
    n.on_mode(ControlMode::STOPPING);
    assert!(n.set_command(&forward, 0.5), "not a refusal");
    // 1 m/s² from 0.3: 12 steps of 25 ms to zero, and it stays there.
    for k in 21..=40u64 {
        step(&mut n, 0.025 * k as f64);
    }
    assert_eq!(n.command(), [0.0; 3], "wound down; the command during the stop was not taken");
    n.on_mode(ControlMode::STAND);
    n.on_mode(ControlMode::WALK);
    step(&mut n, 1.025);
    assert_eq!(n.command(), [0.0; 3], "walking again does not resume the old command");
    n.set_command(&forward, 1.03);
    step(&mut n, 1.05);
    assert!(n.command()[0] > 0.0, "a new command is taken");
    // Pushed while standing, pd catches it by stepping (CATCH): in place, whatever /cmd_vel says.
    n.on_mode(ControlMode::STOPPING);
    for k in 43..=80u64 {
        step(&mut n, 0.025 * k as f64);
    }
    n.on_mode(ControlMode::STAND);
    n.set_command(&forward, 2.01);
    n.on_mode(ControlMode::CATCH);
    assert!(n.set_command(&forward, 2.02), "not a refusal");
    for k in 81..=100u64 {
        step(&mut n, 0.025 * k as f64);
    }
    assert_eq!(n.command(), [0.0; 3], "a catch steps in place");
}
