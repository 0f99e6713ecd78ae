//! `l04 preflight`: the checks before the motors are enabled (robot.sh runs it first).
//!
//! Reads the hardware topics themselves (`hw/motor_state`, `hw/imu`) and converts them with
//! the same `l04_math::hardware` conversions the bridge uses, so it needs only the driver
//! (and pd for the e-stop check). Every check runs and is listed; any failure refuses with
//! the list of what failed and exit code 1. The checks are pure functions of what was
//! received, unit-tested below with plain data.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use clap::Args;
use l04_math::{ACTION_SIZE, ImuSample, tilt_rad};
use l04_msgs::l04_msgs::{ControlMode, MotorState};
use l04_params::{NodeParamsSource, Params};
use l04_policy::{ContractStatus, Mlp};
use l04_ros::{NodeShell, RosArgs, ShellError, topics};

/// Standard gravity (m/s²).
const G: f64 = 9.80665;

#[derive(Args)]
pub struct PreflightArgs {
    /// The policy to check against params/ [default: policy.yaml's model_file].
    #[arg(long, value_name = "ONNX")]
    model: Option<PathBuf>,
    /// Skip the policy check (hanging tests with the feedforward only).
    #[arg(long, conflicts_with = "model")]
    without_policy: bool,
    /// Skip the e-stop check (no pd running yet).
    #[arg(long)]
    without_estop: bool,
    /// How long to listen to the hardware topics (s).
    #[arg(long, default_value_t = 1.0)]
    listen_s: f64,
    /// Allowed deviation of a topic's rate from hardware_hz (fraction).
    #[arg(long, default_value_t = 0.05)]
    rate_tolerance: f64,
    /// Allowed deviation of |accelerometer| from g (m/s²): the robot must be at rest.
    #[arg(long, default_value_t = 0.5)]
    gravity_tolerance_mps2: f64,
    /// Largest plausible base tilt at rest, hanging or on the ground (deg).
    #[arg(long, default_value_t = 20.0)]
    max_tilt_deg: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    Pass,
    Fail,
    Skip,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Check {
    pub name: &'static str,
    pub outcome: Outcome,
    pub detail: String,
}

impl Check {
    fn pass(name: &'static str, detail: impl Into<String>) -> Self {
        Self { name, outcome: Outcome::Pass, detail: detail.into() }
    }
    fn fail(name: &'static str, detail: impl Into<String>) -> Self {
        Self { name, outcome: Outcome::Fail, detail: detail.into() }
    }
    fn skip(name: &'static str, detail: impl Into<String>) -> Self {
        Self { name, outcome: Outcome::Skip, detail: detail.into() }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PreflightError {
    #[error(transparent)]
    Shell(#[from] ShellError),
    #[error("preflight FAILED ({} of {total}): {}", failed.len(), failed.join("; "))]
    Failed { failed: Vec<String>, total: usize },
}

/// The params files every node of the robot loads, parsed and validated as the nodes do.
pub fn check_params(params: &Params, dir: &Path) -> Check {
    fn node<T: serde::de::DeserializeOwned>(dir: &Path, name: &str, file: &str) -> Result<T, String> {
        let source = NodeParamsSource { files: vec![dir.join(file)], overrides: vec![] };
        l04_params::read_node_params("/", name, &source).map_err(|e| e.to_string())
    }
    let mut problems = Vec::new();
    if let Err(e) = node::<l04_bridge::BridgeParams>(dir, "bridge", "bridge.yaml") {
        problems.push(e);
    }
    if let Err(e) = node::<l04_gait::GaitNodeParams>(dir, "gait", "gait_node.yaml") {
        problems.push(e);
    }
    match node::<l04_pd::PdParams>(dir, "pd", "pd.yaml") {
        Ok(pd) => {
            if let Err(e) = pd.validate() {
                problems.push(format!("pd.yaml: {e}"));
            }
        }
        Err(e) => problems.push(e),
    }
    if let Err(e) = l04_params::load_policy(dir, &params.robot) {
        problems.push(e.to_string());
    }
    if problems.is_empty() {
        Check::pass("params", format!("{}: robot, gait, hardware, bridge, gait_node, pd, policy", dir.display()))
    } else {
        Check::fail("params", problems.join("; "))
    }
}

/// The policy file against the contract params/ expect (observation layout, scales, joints).
pub fn check_policy(params: &Params, dir: &Path, model: Option<&Path>) -> Check {
    let policy = match l04_params::load_policy(dir, &params.robot) {
        Ok(p) => p,
        Err(e) => return Check::fail("policy", format!("policy.yaml: {e}")),
    };
    let path = model.map_or_else(|| policy.params.model_file.clone(), Path::to_path_buf);
    let mlp = match Mlp::load(&path) {
        Ok(m) => m,
        Err(e) => return Check::fail("policy", format!("{}: {e}", path.display())),
    };
    let contract = policy.contract(&params.robot, &params.gait, &params.hardware);
    match l04_policy::contract::check(&mlp, &contract, policy.observation.size(), ACTION_SIZE) {
        Ok(ContractStatus::Matches) => Check::pass("policy", format!("{}: contract matches ({} → {})", path.display(), mlp.input_size, mlp.output_size)),
        Ok(ContractStatus::SizesOnly) => Check::fail(
            "policy",
            format!("{}: no l04.* contract metadata, only the sizes match: observation order, scales and joint order unverified", path.display()),
        ),
        Err(e) => Check::fail("policy", format!("{}: {e}", path.display())),
    }
}

/// A topic's rate from its stamps, against `expected_hz`.
pub fn check_rate(name: &'static str, stamps_s: &[f64], expected_hz: f64, listen_s: f64, tolerance: f64) -> Check {
    if stamps_s.len() < 2 {
        return Check::fail(name, format!("{} message(s) in {listen_s} s: not publishing", stamps_s.len()));
    }
    let span = stamps_s[stamps_s.len() - 1] - stamps_s[0];
    let rate = if span > 0.0 { (stamps_s.len() - 1) as f64 / span } else { f64::INFINITY };
    // Arrivals too: a topic whose stamps are right but that delivers a fraction of them is not alive.
    let arrived = stamps_s.len() as f64 / (expected_hz * listen_s);
    let detail = format!("{rate:.1} Hz from stamps, {} messages in {listen_s} s", stamps_s.len());
    if (rate / expected_hz - 1.0).abs() > tolerance {
        Check::fail(name, format!("{detail}: expected {expected_hz} Hz ± {:.0} %", tolerance * 100.0))
    } else if arrived < 1.0 - tolerance {
        Check::fail(name, format!("{detail}: only {:.0} % of the expected messages arrived", arrived * 100.0))
    } else {
        Check::pass(name, detail)
    }
}

/// At rest the base-frame accelerometer reads +g on the base's up axis, and the IMU's own
/// attitude agrees with it and is level within `max_tilt_rad`.
pub fn check_imu(base_samples: &[ImuSample], tolerance_mps2: f64, max_tilt_rad: f64) -> Check {
    let Some(last) = base_samples.last() else {
        return Check::fail("imu", "no IMU sample");
    };
    let n = base_samples.len() as f64;
    let mean_a = base_samples.iter().fold(nalgebra::Vector3::zeros(), |s, x| s + x.linear_acceleration_mps2) / n;
    let norm = mean_a.norm();
    let accel_tilt = if norm > 0.0 { (mean_a.z / norm).clamp(-1.0, 1.0).acos() } else { std::f64::consts::PI };
    let attitude_tilt = tilt_rad(&last.orientation);
    let mut problems = Vec::new();
    if (norm - G).abs() > tolerance_mps2 {
        problems.push(format!("|a| = {norm:.2} m/s², expected {G:.2} ± {tolerance_mps2} (moving, or a scale error)"));
    }
    if accel_tilt > max_tilt_rad || attitude_tilt > max_tilt_rad {
        let hint = if accel_tilt > std::f64::consts::FRAC_PI_2 || attitude_tilt > std::f64::consts::FRAC_PI_2 {
            ": upside down — is the robot inverted, or hardware.yaml imu.mount_rpy_deg wrong?"
        } else {
            ""
        };
        problems.push(format!(
            "base tilt {:.1}° (accelerometer) / {:.1}° (attitude), limit {:.1}°{hint}",
            accel_tilt.to_degrees(),
            attitude_tilt.to_degrees(),
            max_tilt_rad.to_degrees()
        ));
    } else if (accel_tilt - attitude_tilt).abs() > 5f64.to_radians() {
        problems.push(format!("attitude tilt {:.1}° disagrees with the accelerometer's {:.1}°", attitude_tilt.to_degrees(), accel_tilt.to_degrees()));
    }
    let detail = format!("|a| {norm:.2} m/s², tilt {:.1}°", attitude_tilt.to_degrees());
    if problems.is_empty() { Check::pass("imu", detail) } else { Check::fail("imu", problems.join("; ")) }
}

/// A joint resting on its end stop reads up to this share of its range beyond the limit
/// (a leg hanging in damping: the rods slide out onto their stops).
const END_STOP_TOLERANCE: f64 = 0.01;

/// Every joint inside its robot.yaml range (end-stop contact included).
pub fn check_joint_limits(robot: &l04_params::Robot, q: &[f64]) -> Check {
    let inside = |r: &l04_math::Interval, v: f64| {
        let tol = END_STOP_TOLERANCE * (r.max - r.min);
        v >= r.min - tol && v <= r.max + tol
    };
    let out: Vec<String> = robot
        .joints()
        .iter()
        .zip(q)
        .filter(|(j, v)| !inside(&j.position, **v))
        .map(|(j, v)| format!("{} = {v:.4} outside [{}, {}]", j.name, j.position.min, j.position.max))
        .collect();
    if out.is_empty() { Check::pass("joint limits", format!("{} joints inside their ranges", q.len())) } else { Check::fail("joint limits", out.join("; ")) }
}

/// The coupled rods of each leg form a virtual leg no shorter than its range and no longer
/// than the rods reach (a hanging leg in damping rests fully extended, beyond the range the
/// gait commands).
pub fn check_coupled_rods(robot: &l04_params::Robot, q: &[f64]) -> Check {
    let model = robot.leg_model();
    let poses = model.forward(&robot.lower_from_canonical(q));
    let control = model.limits().leg_length_m;
    let rod_max = robot.joints().iter().filter(|j| j.name.starts_with("rod_")).map(|j| j.position.max).fold(control.max, f64::max);
    let range = l04_math::Interval::new(control.min, rod_max + END_STOP_TOLERANCE * (rod_max - control.min));
    let mut out = Vec::new();
    let mut lengths = Vec::new();
    for side in [l04_math::Side::Left, l04_math::Side::Right] {
        let p = &poses[side];
        lengths.push(format!("{side:?} {:.3} m", p.leg_length_m));
        if !range.contains(p.leg_length_m) || !p.ankle_rad.is_finite() {
            out.push(format!("{side:?} leg: rods give l = {:.4} m outside [{}, {}] m", p.leg_length_m, range.min, range.max));
        }
    }
    if out.is_empty() { Check::pass("coupled rods", lengths.join(", ")) } else { Check::fail("coupled rods", out.join("; ")) }
}

pub fn run(params: &Params, dir: &Path, args: PreflightArgs) -> Result<(), PreflightError> {
    let mut checks = vec![check_params(params, dir)];
    checks.push(if args.without_policy { Check::skip("policy", "--without-policy") } else { check_policy(params, dir, args.model.as_deref()) });

    let mut shell = NodeShell::new("l04_preflight", RosArgs::default())?;
    let state_sub = shell.subscribe(&topics::HW_MOTOR_STATE)?;
    let imu_sub = shell.subscribe(&topics::HW_IMU)?;
    let mode_sub = shell.subscribe(&topics::MODE)?;
    let (mut state_stamps, mut imu_stamps, mut imus) = (Vec::new(), Vec::new(), Vec::new());
    let mut last_state: Option<MotorState> = None;
    let mut mode: Option<ControlMode> = None;
    let mount = *params.hardware.imu_mount();
    // Discovery first (up to 2 s), then listen for the whole window.
    let discover_until = Instant::now() + Duration::from_secs(2);
    while shell.running() && state_stamps.is_empty() && imu_stamps.is_empty() && Instant::now() < discover_until {
        shell.wait(Duration::from_millis(20));
        for m in state_sub.messages() {
            state_stamps.push(m.header.stamp.as_secs_f64());
        }
        for m in imu_sub.messages() {
            imu_stamps.push(m.header.stamp.as_secs_f64());
        }
    }
    let (mut state_stamps, mut imu_stamps) = (Vec::new(), Vec::new());
    let listen_until = Instant::now() + Duration::from_secs_f64(args.listen_s.max(0.1));
    while shell.running() && Instant::now() < listen_until {
        shell.wait(Duration::from_millis(20));
        for m in state_sub.messages() {
            state_stamps.push(m.header.stamp.as_secs_f64());
            last_state = Some(m);
        }
        for m in imu_sub.messages() {
            imu_stamps.push(m.header.stamp.as_secs_f64());
            if let Some(sample) = l04_ros::convert::imu_sample(&m) {
                imus.push(mount.to_base(&sample));
            }
        }
        for m in mode_sub.messages() {
            mode = Some(m);
        }
    }
    let hz = f64::from(params.gait.params.rates.hardware_hz);
    checks.push(check_rate("hw/motor_state", &state_stamps, hz, args.listen_s, args.rate_tolerance));
    checks.push(check_rate("hw/imu", &imu_stamps, hz, args.listen_s, args.rate_tolerance));
    checks.push(if imus.is_empty() {
        Check::fail("imu", "no finite IMU sample on hw/imu")
    } else {
        check_imu(&imus, args.gravity_tolerance_mps2, args.max_tilt_deg.to_radians())
    });
    match joints_of(params, last_state.as_ref()) {
        Ok(q) => {
            checks.push(check_joint_limits(&params.robot, &q));
            checks.push(check_coupled_rods(&params.robot, &q));
        }
        Err(why) => {
            checks.push(Check::fail("joint limits", why.clone()));
            checks.push(Check::fail("coupled rods", why));
        }
    }
    checks.push(if args.without_estop { Check::skip("e-stop", "--without-estop") } else { check_estop(&mut shell, &mode_sub, mode) });

    print(&checks);
    let failed: Vec<String> = checks.iter().filter(|c| c.outcome == Outcome::Fail).map(|c| format!("{}: {}", c.name, c.detail)).collect();
    if failed.is_empty() {
        println!("preflight passed: the motors may be enabled (l04 mode stand)");
        Ok(())
    } else {
        Err(PreflightError::Failed { failed, total: checks.len() })
    }
}

/// The latest motor state in canonical joints (the bridge's conversion).
fn joints_of(params: &Params, state: Option<&MotorState>) -> Result<Vec<f64>, String> {
    let state = state.ok_or("no motor state received")?;
    let map = params.hardware.motor_map();
    let n = params.robot.joints().len();
    let (mut q, mut v, mut e) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    map.to_joints((&state.position, &state.velocity, &state.effort), (&mut q, &mut v, &mut e))
        .map_err(|err| format!("hw/motor_state does not fit hardware.yaml: {err}"))?;
    if let Some(i) = q.iter().position(|x| !x.is_finite()) {
        return Err(format!("{} reads a non-finite position", params.robot.joints()[i].name));
    }
    Ok(q)
}

/// The e-stop answers and latches, and damp releases it. Only from damping: exercising the
/// e-stop on a robot that stands would drop it.
fn check_estop(shell: &mut NodeShell, mode_sub: &l04_ros::Subscription<ControlMode>, mut mode: Option<ControlMode>) -> Check {
    // pd may still be starting (or discovery slow on a loaded machine): its latched mode
    // arrives as soon as it is matched; give it a few seconds before calling it missing.
    let until = Instant::now() + Duration::from_secs(5);
    while mode.is_none() && Instant::now() < until && shell.running() {
        shell.wait(Duration::from_millis(50));
        for m in mode_sub.messages() {
            mode = Some(m);
        }
    }
    match mode.as_ref().map(|m| m.mode) {
        None => return Check::fail("e-stop", "no /l04/mode within 5 s: is pd running?"),
        Some(ControlMode::DAMPING) => {}
        Some(other) => return Check::fail("e-stop", format!("pd is not in damping (mode {other}): preflight runs before the motors are enabled")),
    }
    let mut wait_mode = |shell: &mut NodeShell, want: u8| {
        let until = Instant::now() + Duration::from_secs(2);
        while Instant::now() < until {
            for m in mode_sub.messages() {
                mode = Some(m);
            }
            if mode.as_ref().is_some_and(|m| m.mode == want) {
                return true;
            }
            shell.wait(Duration::from_millis(20));
        }
        false
    };
    let (estop, damp) = (topics::ESTOP.ros_name(), topics::DAMP.ros_name());
    match shell.call_trigger(&estop, Duration::from_secs(3)) {
        Ok(Some(r)) if r.success => {}
        Ok(Some(r)) => return Check::fail("e-stop", format!("/l04/estop refused: {}", r.message)),
        Ok(None) => return Check::fail("e-stop", "/l04/estop did not answer in 3 s"),
        Err(e) => return Check::fail("e-stop", e.to_string()),
    }
    if !wait_mode(shell, ControlMode::ESTOP) {
        return Check::fail("e-stop", "/l04/estop answered but /l04/mode never showed estop");
    }
    match shell.call_trigger(&damp, Duration::from_secs(3)) {
        Ok(Some(r)) if r.success => {}
        _ => return Check::fail("e-stop", "e-stop latched but /l04/damp did not release it: restart pd"),
    }
    if !wait_mode(shell, ControlMode::DAMPING) {
        return Check::fail("e-stop", "/l04/damp answered but /l04/mode never showed damping");
    }
    Check::pass("e-stop", "/l04/estop latched estop, /l04/damp released it")
}

fn print(checks: &[Check]) {
    for c in checks {
        let tag = match c.outcome {
            Outcome::Pass => "ok  ",
            Outcome::Fail => "FAIL",
            Outcome::Skip => "skip",
        };
        println!("{tag}  {:<15} {}", c.name, c.detail);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn params() -> Params {
        Params::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params")).unwrap()
    }

    fn level(accel_z: f64) -> ImuSample {
        ImuSample {
            orientation: UnitQuaternion::identity(),
            angular_velocity_radps: Vector3::zeros(),
            linear_acceleration_mps2: Vector3::new(0.0, 0.0, accel_z),
        }
    }

    #[test]
    fn rate_passes_at_1_khz_and_fails_when_slow_silent_or_thinned() {
        let stamps: Vec<f64> = (0..1000).map(|k| k as f64 * 1e-3).collect();
        assert_eq!(check_rate("t", &stamps, 1000.0, 1.0, 0.05).outcome, Outcome::Pass);
        let slow: Vec<f64> = (0..500).map(|k| k as f64 * 2e-3).collect();
        assert_eq!(check_rate("t", &slow, 1000.0, 1.0, 0.05).outcome, Outcome::Fail);
        assert!(check_rate("t", &[], 1000.0, 1.0, 0.05).detail.contains("not publishing"));
        // A 1 kHz stream that stopped half-way through the window (a driver that hangs).
        let c = check_rate("t", &stamps[..500], 1000.0, 1.0, 0.05);
        assert!(c.outcome == Outcome::Fail && c.detail.contains("50 % of the expected"), "{}", c.detail);
    }

    #[test]
    fn imu_at_rest_passes_upside_down_and_moving_fail() {
        assert_eq!(check_imu(&[level(G)], 0.5, 0.35).outcome, Outcome::Pass);
        // The mount turned by 180° about x: gravity on −z, attitude tilted by π.
        let flipped = ImuSample { orientation: UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0), ..level(-G) };
        let c = check_imu(&[flipped], 0.5, 0.35);
        assert_eq!(c.outcome, Outcome::Fail);
        assert!(c.detail.contains("upside down"), "{}", c.detail);
        let c = check_imu(&[level(12.0)], 0.5, 0.35);
        assert!(c.detail.contains("|a| = 12.00"), "{}", c.detail);
        // A level accelerometer but an attitude 10° off: the IMU's filter disagrees.
        let skew = ImuSample { orientation: UnitQuaternion::from_euler_angles(0.17, 0.0, 0.0), ..level(G) };
        assert!(check_imu(&[skew], 0.5, 0.35).detail.contains("disagrees"));
    }

    #[test]
    fn joints_outside_their_range_and_bad_rod_pairs_are_named() {
        let p = params();
        let robot = &p.robot;
        let mut q: Vec<f64> = robot.joints().iter().map(|j| j.default).collect();
        assert_eq!(check_joint_limits(robot, &q).outcome, Outcome::Pass);
        assert_eq!(check_coupled_rods(robot, &q).outcome, Outcome::Pass);
        let yaw = robot.joint("hip_yaw").unwrap().index;
        q[yaw] = 0.55;
        let c = check_joint_limits(robot, &q);
        assert!(c.outcome == Outcome::Fail && c.detail.contains("hip_yaw = 0.5500"), "{}", c.detail);
        // Both rods of the left leg inside their stroke, but too short together.
        let (f, b) = (robot.joint("rod_front_l").unwrap().index, robot.joint("rod_back_l").unwrap().index);
        q[yaw] = 0.0;
        q[f] = 0.39;
        q[b] = 0.40;
        assert_eq!(check_joint_limits(robot, &q).outcome, Outcome::Pass);
        let c = check_coupled_rods(robot, &q);
        assert!(c.outcome == Outcome::Fail && c.detail.contains("Left leg"), "{}", c.detail);
        // A leg hanging in damping: both rods on their upper stop (a hair beyond) passes.
        let top = robot.joint("rod_front_l").unwrap().position.max;
        (q[f], q[b]) = (top + 1e-6, top + 1e-6);
        assert_eq!(check_joint_limits(robot, &q).outcome, Outcome::Pass);
        assert_eq!(check_coupled_rods(robot, &q).outcome, Outcome::Pass, "{}", check_coupled_rods(robot, &q).detail);
    }

    #[test]
    fn params_pass_and_a_policy_without_the_contract_fails() {
        let p = params();
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params");
        assert_eq!(check_params(&p, &dir).outcome, Outcome::Pass, "{:?}", check_params(&p, &dir));
        // A fixture with 10 inputs: neither sizes nor contract match params/.
        let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../crates/l04_policy/tests/fixtures");
        let any = std::fs::read_dir(&fixture).unwrap().filter_map(Result::ok).map(|e| e.path()).find(|p| p.extension().is_some_and(|x| x == "onnx")).unwrap();
        assert_eq!(check_policy(&p, &dir, Some(&any)).outcome, Outcome::Fail);
    }
}
