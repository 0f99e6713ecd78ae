//! The PD stage's mode machine and watchdogs, driven with plain data.

use std::path::Path;

use l04_math::{CatchStep, ImuSample, StandBalance};
use l04_msgs::l04_msgs::{ControlMode, JointEfforts};
use l04_params::Params;
use l04_pd::{Fault, Mode, PdNode, PdParams, Refused, Request, StampedImu, StampedTargets, StartupMode, StateIn};
use nalgebra::{UnitQuaternion, Vector3};

fn params() -> Params {
    Params::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params")).unwrap()
}

fn cfg(startup: StartupMode) -> PdParams {
    PdParams {
        startup_mode: startup,
        startup_delay_s: 0.0,
        stand_ramp_s: 1.0,
        damping_kd_scale: 1.0,
        state_timeout_s: 0.02,
        use_sim_time: true,
        target_timeout_s: 0.02,
        input_wait_s: 0.0,
        tilt_limit_rad: 0.6,
        torque_feasible_targets: false,
        kp_scale: 1.0,
        kd_scale: 1.0,
        policy_timeout_s: 0.0,
        stop_timeout_s: 4.0,
        stand_balance: StandBalance::OFF,
        catch_step: CatchStep::OFF,
        realtime: Default::default(),
    }
}

fn level_imu(stamp_s: f64) -> StampedImu {
    StampedImu {
        stamp_s,
        sample: ImuSample {
            orientation: UnitQuaternion::identity(),
            angular_velocity_radps: Vector3::zeros(),
            linear_acceleration_mps2: Vector3::new(0.0, 0.0, 9.81),
        },
    }
}

struct Rig {
    pd: PdNode,
    q: Vec<f64>,
    qd: Vec<f64>,
    out: Vec<f64>,
    slot: u64,
}

impl Rig {
    fn new(startup: StartupMode) -> Self {
        Self::new_on(params(), startup)
    }

    fn new_on(p: Params, startup: StartupMode) -> Self {
        let n = p.robot.joints().len();
        // A crouched pose: rods 5 cm shorter than the default stance.
        let mut q = p.robot.default_positions();
        for j in p.robot.joints().iter().filter(|j| j.name.starts_with("rod_")) {
            q[j.index] -= 0.05;
        }
        Self { pd: PdNode::new(&p, cfg(startup)).unwrap(), q, qd: vec![0.0; n], out: vec![0.0; n], slot: 0 }
    }

    fn tick(&mut self, targets: Option<&StampedTargets>) -> f64 {
        self.slot += 1;
        let t = self.slot as f64 * 1e-3;
        let state = StateIn { slot: self.slot, stamp_s: t, position: &self.q, velocity: &self.qd };
        self.pd.on_state(&state, Some(&level_imu(t)), targets, &mut self.out);
        t
    }
}

#[test]
fn damping_only_slows_the_joints_never_drives_them() {
    let p = params();
    let mut rig = Rig::new(StartupMode::Damping);
    rig.qd.iter_mut().enumerate().for_each(|(i, v)| *v = 0.1 * (i as f64 + 1.0));
    rig.tick(None);
    assert_eq!(rig.pd.mode(), Mode::Damping);
    for (j, (&tau, &qd)) in p.robot.joints().iter().zip(rig.out.iter().zip(&rig.qd)) {
        // kp = 0 although the rods are 5 cm off their default: τ = −kd·q̇, clamped.
        let want = (-j.gains.kd * qd).clamp(-j.effort_max, j.effort_max);
        assert!((tau - want).abs() < 1e-9, "{}: {tau} vs {want}", j.name);
    }
}

#[test]
fn stand_ramps_from_the_measured_pose_to_the_default() {
    let p = params();
    let mut rig = Rig::new(StartupMode::Damping);
    assert_eq!(rig.pd.request(Request::Stand, "test"), Err(Refused::NoState));
    rig.tick(None);
    assert_eq!(rig.pd.request(Request::Stand, "test"), Ok(Mode::Stand));
    // At the start of the ramp the target is the measured pose: no jump. One tick in, the
    // smoothstep has moved 3e-6 of the way: 0.009 N on a rod, against 3000 N for the full 5 cm.
    rig.tick(None);
    assert!(rig.out.iter().all(|t| t.abs() < 0.1), "{:?}", rig.out);
    // Half-way (t − t0 = 0.5 s of a 1 s ramp): smoothstep(0.5) = 0.5 of the 5 cm → kp·2.5 cm, clamped.
    while rig.pd.ramp_remaining_s() > 0.5 + 1e-9 {
        rig.tick(None);
    }
    let rod = p.robot.joint("rod_front_l").unwrap();
    let want = (rod.gains.kp * 0.025).min(rod.effort_max);
    assert!((rig.out[rod.index] - want).abs() < 1e-6 * rod.gains.kp, "{} vs {want}", rig.out[rod.index]);
    assert_eq!(rig.pd.take_transitions().iter().map(|t| t.mode).collect::<Vec<_>>(), [Mode::Stand]);
}

// The stand balances the body's lean on its rods: leaning forward, the front rods are pushed
// out and the back ones in (and not at all with the balance off or no weight on the feet).
#[test]
fn standing_leaning_forward_pushes_the_front_rods_out() {
    let p = params();
    let efforts = |balance: StandBalance, pitch: f64| {
        let mut pd = PdNode::new(&p, PdParams { stand_balance: balance, ..cfg(StartupMode::Stand) }).unwrap();
        let (q, qd) = (p.robot.default_positions(), vec![0.0; p.robot.joints().len()]);
        let mut out = vec![0.0; q.len()];
        let mut imu = level_imu(0.001);
        imu.sample.orientation = UnitQuaternion::from_euler_angles(0.0, pitch, 0.0);
        for slot in 1..=3 {
            imu.stamp_s = slot as f64 * 1e-3;
            pd.on_state(&StateIn { slot, stamp_s: imu.stamp_s, position: &q, velocity: &qd }, Some(&imu), None, &mut out);
        }
        assert_eq!(pd.mode(), Mode::Stand);
        out
    };
    let on = StandBalance { pitch_gain: 1.5, pitch_rate_gain_s: 0.0, roll_gain: 0.0, roll_rate_gain_s: 0.0, max_rad: 0.15, min_rod_load_n: 0.0 };
    let rod = |name: &str| p.robot.joint(name).unwrap().index;
    let leaning = efforts(on, 0.02);
    for side in ["l", "r"] {
        let (front, back) = (leaning[rod(&format!("rod_front_{side}"))], leaning[rod(&format!("rod_back_{side}"))]);
        assert!(front > 1.0 && back < -1.0 && (front + back).abs() < 1e-6 * front, "{side}: front {front} N, back {back} N");
    }
    assert!(efforts(on, 0.0).iter().all(|t| t.abs() < 1e-9), "level: no correction");
    assert!(efforts(StandBalance::OFF, 0.02).iter().all(|t| t.abs() < 1e-9), "off: no correction");
    // No weight on the rods (the pose held exactly, as when hanging): nothing to balance.
    assert!(efforts(StandBalance { min_rod_load_n: 100.0, ..on }, 0.02).iter().all(|t| t.abs() < 1e-9), "unloaded: no correction");
}

#[test]
fn walk_needs_a_finished_stand_and_estop_latches() {
    let mut rig = Rig::new(StartupMode::Damping);
    rig.tick(None);
    assert_eq!(rig.pd.request(Request::Walk, "test"), Err(Refused::NotStanding("damping")));
    rig.pd.request(Request::Stand, "test").unwrap();
    rig.tick(None);
    assert!(matches!(rig.pd.request(Request::Walk, "test"), Err(Refused::RampRunning { .. })));
    for _ in 0..1000 {
        rig.tick(None);
    }
    // Without gait's targets a walk would damp at its first tick: refused, the stand holds.
    assert_eq!(rig.pd.request(Request::Walk, "test"), Err(Refused::NoTargets));
    let target = StampedTargets { slot: rig.slot, stamp_s: rig.slot as f64 * 1e-3, position: params().robot.default_positions() };
    rig.tick(Some(&target));
    assert_eq!(rig.pd.request(Request::Walk, "test"), Ok(Mode::Walk));
    assert_eq!(rig.pd.request(Request::Estop, "test"), Ok(Mode::Estop));
    assert_eq!(rig.pd.request(Request::Stand, "test"), Err(Refused::EstopLatched));
    assert_eq!(rig.pd.request(Request::Walk, "test"), Err(Refused::EstopLatched));
    assert_eq!(rig.pd.request(Request::Damp, "test"), Ok(Mode::Damping));
    assert_eq!(rig.pd.request(Request::Stand, "test"), Ok(Mode::Stand));
    let codes: Vec<u8> = rig.pd.take_transitions().iter().map(|t| t.mode.code()).collect();
    assert_eq!(codes, [ControlMode::STAND, ControlMode::WALK, ControlMode::ESTOP, ControlMode::DAMPING, ControlMode::STAND]);
}

fn walking_rig() -> Rig {
    walking_rig_on(params())
}

fn walking_rig_on(p: Params) -> Rig {
    let mut rig = Rig::new_on(p, StartupMode::Walk);
    for _ in 0..1002 {
        let t = StampedTargets { slot: rig.slot, stamp_s: rig.slot as f64 * 1e-3, position: params().robot.default_positions() };
        rig.tick(Some(&t));
    }
    assert_eq!(rig.pd.mode(), Mode::Walk, "startup walk: stand, then walk when the ramp is done");
    rig
}

// The start-up walk starts on gait's targets: without them it stands (a walk would damp at
// its first tick), and until it starts every tick waits for the previous slot's target.
#[test]
fn the_startup_walk_waits_for_gaits_targets() {
    let mut rig = Rig::new(StartupMode::Walk);
    assert!(rig.pd.awaits_targets(), "the start-up walk's first tick needs a target");
    for _ in 0..1100 {
        rig.tick(None);
    }
    assert_eq!((rig.pd.mode(), rig.pd.counters.faults), (Mode::Stand, 0), "{:?}", rig.pd.last_fault);
    assert!(rig.pd.awaits_targets());
    let target = StampedTargets { slot: rig.slot, stamp_s: rig.slot as f64 * 1e-3, position: params().robot.default_positions() };
    rig.tick(Some(&target));
    assert_eq!(rig.pd.mode(), Mode::Walk);
    // A start-up stand never waits for gait.
    let mut standing = Rig::new(StartupMode::Stand);
    standing.tick(None);
    assert!(!standing.pd.awaits_targets());
}

#[test]
fn walk_applies_the_previous_slots_target_and_damps_when_targets_stop() {
    let p = params();
    let mut rig = walking_rig();
    rig.q = p.robot.default_positions();
    let mut target = StampedTargets { slot: rig.slot, stamp_s: rig.slot as f64 * 1e-3, position: p.robot.default_positions() };
    let hip = p.robot.joint("hip_pitch_l").unwrap();
    target.position[hip.index] += 0.01;
    rig.tick(Some(&target));
    assert!((rig.out[hip.index] - hip.gains.kp * 0.01).abs() < 1e-9, "τ = kp·Δq at rest");
    assert_eq!(rig.pd.counters.late_targets, 0);
    // The same target is still in time 19 ms after its stamp; 20 ms after it, it is stale.
    for _ in 0..18 {
        rig.tick(Some(&target));
    }
    assert_eq!(rig.pd.mode(), Mode::Walk);
    rig.tick(Some(&target));
    assert_eq!(rig.pd.mode(), Mode::Damping);
    assert!(matches!(rig.pd.last_fault, Some(Fault::StaleTargets { .. })), "{:?}", rig.pd.last_fault);
    // After a fault the start-up rule does not stand the robot up again by itself.
    for _ in 0..100 {
        rig.tick(None);
    }
    assert_eq!(rig.pd.mode(), Mode::Damping);
}

#[test]
fn non_finite_state_a_fall_or_a_silent_imu_all_damp() {
    // NaN velocity: damping, every effort finite.
    let mut rig = walking_rig();
    rig.qd[3] = f64::NAN;
    rig.tick(None);
    assert_eq!(rig.pd.mode(), Mode::Damping);
    assert!(rig.out.iter().all(|t| t.is_finite()));
    assert!(matches!(rig.pd.last_fault, Some(Fault::NonFiniteState { field: "velocity", index: 3 })));

    // Tilted 0.7 rad (limit 0.6): a fall.
    let mut rig = walking_rig();
    let t = (rig.slot + 1) as f64 * 1e-3;
    let mut imu = level_imu(t);
    imu.sample.orientation = UnitQuaternion::from_euler_angles(0.7, 0.0, 0.0);
    let state = StateIn { slot: rig.slot + 1, stamp_s: t, position: &rig.q, velocity: &rig.qd };
    rig.pd.on_state(&state, Some(&imu), None, &mut rig.out);
    assert!(matches!(rig.pd.last_fault, Some(Fault::Fall { .. })), "{:?}", rig.pd.last_fault);
    assert_eq!(rig.pd.mode(), Mode::Damping);

    // The IMU stops: 20 ms after its last sample.
    let mut rig = walking_rig();
    let t = (rig.slot + 20) as f64 * 1e-3;
    let state = StateIn { slot: rig.slot + 20, stamp_s: t, position: &rig.q, velocity: &rig.qd };
    rig.pd.on_state(&state, Some(&level_imu(t - 0.020)), None, &mut rig.out);
    assert!(matches!(rig.pd.last_fault, Some(Fault::StaleImu { .. })), "{:?}", rig.pd.last_fault);
}

#[test]
fn bad_parameters_are_refused_by_name() {
    let mut c = cfg(StartupMode::Stand);
    c.tilt_limit_rad = 2.0;
    assert_eq!(PdNode::new(&params(), c).err().map(|e| e.key), Some("tilt_limit_rad"));
    let mut c = cfg(StartupMode::Stand);
    c.state_timeout_s = 0.0;
    assert_eq!(PdNode::new(&params(), c).err().map(|e| e.key), Some("state_timeout_s"));
}

#[test]
fn live_gain_scales_change_the_torque_and_absurd_ones_are_refused() {
    let p = params();
    let mut rig = walking_rig();
    rig.q = p.robot.default_positions();
    let hip = p.robot.joint("hip_pitch_l").unwrap();
    let mut target = StampedTargets { slot: rig.slot, stamp_s: rig.slot as f64 * 1e-3, position: p.robot.default_positions() };
    target.position[hip.index] += 0.01;
    rig.pd.set_tunable("kp_scale", 0.5).unwrap();
    rig.tick(Some(&target));
    assert!((rig.out[hip.index] - 0.5 * hip.gains.kp * 0.01).abs() < 1e-9, "half the stiffness");
    assert_eq!(rig.pd.set_tunable("kp_scale", 3.0).unwrap_err().key, "kp_scale");
    assert!(rig.pd.set_tunable("state_timeout_s", 1.0).is_err(), "not tunable");
    assert_eq!(rig.pd.params().kp_scale, 0.5, "a refused set changes nothing");
}

#[test]
fn the_startup_rule_waits_for_the_imu() {
    let mut rig = Rig::new(StartupMode::Stand);
    let state = StateIn { slot: 1, stamp_s: 0.001, position: &rig.q, velocity: &rig.qd };
    rig.pd.on_state(&state, None, None, &mut rig.out);
    assert_eq!(rig.pd.mode(), Mode::Damping, "no attitude yet: standing up would fault at once");
    assert!(rig.pd.last_fault.is_none(), "waiting is not a fault");
    rig.slot = 1; // the next tick, with its IMU sample
    rig.tick(None);
    assert_eq!(rig.pd.mode(), Mode::Stand);
}

#[test]
fn walking_with_a_silent_policy_stops_then_stands_when_the_gait_stands() {
    let p = params();
    let mut c = cfg(StartupMode::Walk);
    c.policy_timeout_s = 0.1;
    let mut rig = Rig::new(StartupMode::Walk);
    rig.pd = PdNode::new(&p, c).unwrap();
    let target = |slot: u64| StampedTargets { slot, stamp_s: slot as f64 * 1e-3, position: p.robot.default_positions() };
    // Actions arrive every 25 ms while walking: stays in walk.
    for _ in 0..1500 {
        if rig.slot.is_multiple_of(25) {
            rig.pd.on_policy_action(rig.slot as f64 * 1e-3);
        }
        let t = target(rig.slot);
        rig.tick(Some(&t));
    }
    assert_eq!(rig.pd.mode(), Mode::Walk);
    // Then silence: 100 ms later it stops (not damping: the robot is fine, the policy is not),
    // following gait's targets until gait stands, then it stands.
    for _ in 0..100 {
        let t = target(rig.slot);
        rig.tick(Some(&t));
    }
    assert_eq!(rig.pd.mode(), Mode::Stopping);
    assert!(rig.pd.take_transitions().last().unwrap().reason.contains("policy silent"));
    rig.pd.on_gait_state(false);
    for _ in 0..50 {
        let t = target(rig.slot);
        rig.tick(Some(&t));
    }
    assert_eq!(rig.pd.mode(), Mode::Stopping, "gait still steps");
    rig.pd.on_gait_state(true);
    let t = target(rig.slot);
    rig.tick(Some(&t));
    assert_eq!(rig.pd.mode(), Mode::Stand);
    assert!(rig.pd.take_transitions().last().unwrap().reason.contains("the gait stands"));
}

#[test]
fn a_stand_while_walking_stops_the_gait_first_and_a_stop_that_does_not_end_times_out() {
    let p = params();
    let mut rig = walking_rig();
    let target = |slot: u64| StampedTargets { slot, stamp_s: slot as f64 * 1e-3, position: p.robot.default_positions() };
    assert_eq!(rig.pd.mode(), Mode::Walk);
    assert_eq!(rig.pd.request(Request::Stand, "test"), Ok(Mode::Stopping), "no ramp mid-step");
    assert_eq!(rig.pd.request(Request::Stand, "again"), Ok(Mode::Stopping));
    // Stopping still follows gait: a missing target is a fault as in walk.
    let t = target(rig.slot);
    rig.tick(Some(&t));
    assert_eq!(rig.pd.mode(), Mode::Stopping);
    // Walk cancels the stop.
    assert_eq!(rig.pd.request(Request::Walk, "test"), Ok(Mode::Walk));
    assert_eq!(rig.pd.request(Request::Stand, "test"), Ok(Mode::Stopping));
    // Gait never reports standing: after stop_timeout_s (4 s) pd stands anyway.
    let timeout_ticks = (cfg(StartupMode::Walk).stop_timeout_s * 1000.0) as u64;
    for _ in 0..timeout_ticks - 2 {
        let t = target(rig.slot);
        rig.tick(Some(&t));
    }
    assert_eq!(rig.pd.mode(), Mode::Stopping);
    for _ in 0..3 {
        let t = target(rig.slot);
        rig.tick(Some(&t));
    }
    assert_eq!(rig.pd.mode(), Mode::Stand);
    assert!(rig.pd.take_transitions().last().unwrap().reason.contains("stop timeout"));
    // The stand ramp runs from there; a damp request damps at once, stopping or not.
    assert_eq!(rig.pd.request(Request::Damp, "test"), Ok(Mode::Damping));
}

#[test]
fn a_tick_waits_for_its_imu_only_while_the_imu_is_alive() {
    use l04_pd::imu_expected;
    // Start-up: the first state has just come, its IMU sample is on the way.
    assert!(imu_expected(None, None, 0.0, 0.02));
    assert!(imu_expected(None, Some(0.0), 0.005, 0.02));
    // Never an IMU for 20 ms of states: stop waiting (the start-up rule keeps damping).
    assert!(!imu_expected(None, Some(0.0), 0.02, 0.02));
    // Samples every tick: wait for this tick's; silent for 20 ms: stop waiting.
    assert!(imu_expected(Some(1.000), Some(0.0), 1.001, 0.02));
    assert!(!imu_expected(Some(1.000), Some(0.0), 1.020, 0.02));
}

/// With the PD in the drivers (hardware.yaml driver_pd) pd sends the setpoint its own law
/// used: walking, gait's target with the scaled gains; damping, kp = 0 at the measured pose;
/// a non-finite target is never stiff. With efforts-only drivers: its efforts, no setpoint.
#[test]
fn the_drivers_get_the_target_and_gains_pd_used_or_its_efforts() {
    let mut p = params();
    p.hardware.params.driver_pd = true;
    let mut rig = walking_rig_on(p.clone());
    let hip = p.robot.joint("hip_pitch_l").unwrap();
    let rod = p.robot.joint("rod_back_r").unwrap();
    let mut target = StampedTargets { slot: rig.slot, stamp_s: rig.slot as f64 * 1e-3, position: p.robot.default_positions() };
    target.position[hip.index] += 0.01;
    target.position[rod.index] = f64::NAN;
    rig.pd.set_tunable("kp_scale", 0.8).unwrap();
    rig.tick(Some(&target));
    let mut msg = JointEfforts::default();
    rig.pd.fill_command(&rig.out, &mut msg);
    assert!(rig.pd.driver_pd());
    assert!(msg.effort.iter().all(|e| *e == 0.0), "no feed-forward");
    assert_eq!(msg.position[hip.index], target.position[hip.index]);
    assert!((msg.kp[hip.index] - 0.8 * hip.gains.kp).abs() < 1e-9 && msg.kd[hip.index] == hip.gains.kd);
    assert_eq!((msg.kp[rod.index], msg.position[rod.index]), (0.0, rig.q[rod.index]), "a NaN target: held at the measured pose, not stiff");
    // What the drivers compute from it is pd's own effort (the robot at rest, one tick).
    assert!((msg.kp[hip.index] * (msg.position[hip.index] - rig.q[hip.index]) - rig.out[hip.index]).abs() < 1e-9);

    rig.pd.request(Request::Damp, "test").unwrap();
    rig.tick(None);
    rig.pd.fill_command(&rig.out, &mut msg);
    assert!(msg.kp.iter().all(|k| *k == 0.0), "damping drives nothing");
    assert_eq!(msg.position, rig.q);
    assert!(msg.kd.iter().zip(p.robot.joints()).all(|(kd, j)| *kd == j.gains.kd));

    // A refused state (wrong length) while walking: damping at once, nothing stiff goes out.
    let mut rig = walking_rig_on(p.clone());
    rig.q.pop();
    rig.tick(None);
    rig.pd.fill_command(&rig.out, &mut msg);
    assert_eq!(rig.pd.mode(), Mode::Damping);
    assert!(msg.kp.iter().all(|k| *k == 0.0), "{:?}", msg.kp);

    let mut host = params();
    host.hardware.params.driver_pd = false;
    let pd = PdNode::new(&host, cfg(StartupMode::Damping)).unwrap();
    pd.fill_command(&rig.out, &mut msg);
    assert_eq!((msg.effort.as_slice(), msg.position.len(), msg.kp.len(), msg.kd.len()), (rig.out.as_slice(), 0, 0, 0));
    let torque_aware = PdParams { torque_feasible_targets: true, ..cfg(StartupMode::Damping) };
    assert_eq!(PdNode::new(&p, torque_aware).err().map(|e| e.key), Some("torque_feasible_targets"), "the band needs the driver's reading");
}

const CATCH: CatchStep = CatchStep { enabled: true, beyond_forward_m: 0.05, beyond_sideways_m: 0.12, stepping_s: 0.25 };

/// Standing on the default pose with `cfg`; `tick` feeds the gyro's pitch rate `rate`.
struct StandRig {
    pd: PdNode,
    q: Vec<f64>,
    slot: u64,
}

impl StandRig {
    fn new(cfg: PdParams) -> Self {
        let p = params();
        Self { pd: PdNode::new(&p, cfg).unwrap(), q: p.robot.default_positions(), slot: 0 }
    }

    fn tick(&mut self, pitch_rate_radps: f64) {
        self.slot += 1;
        let t = self.slot as f64 * 1e-3;
        let mut imu = level_imu(t);
        imu.sample.angular_velocity_radps.y = pitch_rate_radps;
        let targets = StampedTargets { slot: self.slot - 1, stamp_s: t - 1e-3, position: self.q.clone() };
        let (qd, mut out) = (vec![0.0; self.q.len()], vec![0.0; self.q.len()]);
        self.pd.on_state(&StateIn { slot: self.slot, stamp_s: t, position: &self.q, velocity: &qd }, Some(&imu), Some(&targets), &mut out);
    }

    fn ticks(&mut self, n: usize, pitch_rate_radps: f64) {
        (0..n).for_each(|_| self.tick(pitch_rate_radps));
    }
}

fn catching() -> PdParams {
    PdParams { catch_step: CATCH, ..cfg(StartupMode::Stand) }
}

// Standing, a body moving forward fast enough that its capture point leaves the feet (a push)
// is caught by stepping: CATCH (pd follows gait), and once gait has stepped for stepping_s
// the ordinary stop, which stands when gait does. A slow sway does not step.
#[test]
fn a_push_beyond_the_feet_while_standing_steps_to_catch_it_then_stands() {
    let mut rig = StandRig::new(catching());
    rig.ticks(1100, 0.0);
    assert_eq!(rig.pd.mode(), Mode::Stand);
    // 0.1 rad/s: the capture point ~2 cm ahead, inside the 5 cm.
    rig.ticks(50, 0.1);
    assert_eq!(rig.pd.mode(), Mode::Stand, "capture point {:?}", rig.pd.capture_point_m());
    rig.tick(1.0);
    assert_eq!(rig.pd.mode(), Mode::Catch, "capture point {:?}", rig.pd.capture_point_m());
    assert!(rig.pd.capture_point_m()[0] > 0.05);
    assert_eq!(rig.pd.counters.catches, 1);
    // Gait has not stepped yet: no stop, however long (a stop now would stand at once).
    rig.ticks(400, 0.0);
    assert_eq!(rig.pd.mode(), Mode::Catch);
    rig.pd.on_gait_state(false);
    rig.tick(0.0);
    assert_eq!(rig.pd.mode(), Mode::Stopping);
    rig.pd.on_gait_state(true);
    rig.tick(0.0);
    assert_eq!(rig.pd.mode(), Mode::Stand);
    let t: Vec<(Mode, String)> = rig.pd.take_transitions().into_iter().map(|t| (t.mode, t.reason)).collect();
    let modes: Vec<Mode> = t.iter().map(|(m, _)| *m).collect();
    assert_eq!(modes, [Mode::Stand, Mode::Catch, Mode::Stopping, Mode::Stand], "{t:?}");
    assert!(t[1].1.starts_with("pushed: capture point +0."), "{t:?}");
}

// It only catches from a finished stand, with the switch on, with a policy to step with,
// and a stand or walk request during a catch does what it does walking.
#[test]
fn no_catch_during_the_ramp_when_off_or_with_a_silent_policy() {
    let mut rig = StandRig::new(catching());
    rig.ticks(500, 1.0);
    assert_eq!(rig.pd.mode(), Mode::Stand, "mid-ramp");
    let mut off = StandRig::new(PdParams { catch_step: CatchStep { enabled: false, ..CATCH }, ..catching() });
    off.ticks(1100, 0.0);
    off.ticks(10, 1.0);
    assert_eq!(off.pd.mode(), Mode::Stand, "off");
    let mut silent = StandRig::new(PdParams { policy_timeout_s: 0.2, ..catching() });
    silent.ticks(1100, 0.0);
    silent.ticks(10, 1.0);
    assert_eq!(silent.pd.mode(), Mode::Stand, "no policy action ever");
    silent.pd.on_policy_action(silent.slot as f64 * 1e-3);
    silent.tick(1.0);
    assert_eq!(silent.pd.mode(), Mode::Catch, "the policy answers");
    assert_eq!(silent.pd.request(Request::Walk, "test"), Ok(Mode::Walk));
    rig.ticks(600, 0.0);
    rig.tick(1.0);
    assert_eq!(rig.pd.mode(), Mode::Catch);
    assert_eq!(rig.pd.request(Request::Stand, "test"), Ok(Mode::Stopping));
}

// Lockstep hardware offers its first state again until it is commanded; any tick that comes
// twice is answered twice alike, and what follows is what follows one copy: the load filter
// (here switching the stand balance on mid-ramp) and the counters step once per tick.
#[test]
fn a_tick_offered_again_is_answered_alike_and_advances_nothing() {
    let p = params();
    let balance = StandBalance { pitch_gain: 1.5, pitch_rate_gain_s: 0.0, roll_gain: 0.0, roll_rate_gain_s: 0.0, max_rad: 0.15, min_rod_load_n: 100.0 };
    let run = |repeated_slot: u64, copies: usize| {
        let mut rig = Rig::new(StartupMode::Stand);
        rig.pd = PdNode::new(&p, PdParams { stand_balance: balance, ..cfg(StartupMode::Stand) }).unwrap();
        let mut imu = level_imu(0.0);
        imu.sample.orientation = UnitQuaternion::from_euler_angles(0.0, 0.02, 0.0);
        let mut answers = Vec::new();
        for slot in 1..=600 {
            let t = slot as f64 * 1e-3;
            imu.stamp_s = t;
            for _ in 0..if slot == repeated_slot { copies } else { 1 } {
                rig.pd.on_state(&StateIn { slot, stamp_s: t, position: &rig.q, velocity: &rig.qd }, Some(&imu), None, &mut rig.out);
                answers.push((slot, rig.out.clone()));
            }
        }
        (answers, rig.pd.counters)
    };
    let (once, counters) = run(0, 1);
    // Slot 1 as lockstep repeats it; slot 70 mid-ramp, the rods' load nearing the balance's
    // threshold (extra filter steps there would switch the balance on early).
    for (repeated_slot, copies) in [(70, 30), (1, 3)] {
        let (mut again, again_counters) = run(repeated_slot, copies);
        let first = again.iter().position(|(slot, _)| *slot == repeated_slot).unwrap();
        assert!(again[first..first + copies].iter().all(|a| *a == again[first]), "slot {repeated_slot} answered differently");
        again.dedup();
        assert!(again == once, "a tick offered {copies} times at slot {repeated_slot} changed what followed");
        assert_eq!(again_counters, l04_pd::PdCounters { repeated_ticks: copies as u64 - 1, ..counters });
    }
}
