use l04_math::{Interval, PdGains, PdLimits, TargetClamp, pd_effort};

const GAINS: PdGains = PdGains { kp: 100.0, kd: 2.0 };
const LIMITS: PdLimits = PdLimits { position: Interval::new(-0.5, 0.5), effort: 30.0 };

#[test]
fn effort_is_kp_error_minus_kd_velocity() {
    // 100·(0.1 − 0.0) − 2·1.5 = 7
    let out = pd_effort(0.1, 0.0, 1.5, GAINS, LIMITS, TargetClamp::PositionOnly);
    assert!((out.effort - 7.0).abs() < 1e-12);
    assert!(!out.saturated);
}

#[test]
fn effort_is_clamped_to_the_limit_and_flagged() {
    // 100·0.4 = 40 N·m > 30
    let out = pd_effort(0.4, 0.0, 0.0, GAINS, LIMITS, TargetClamp::PositionOnly);
    assert_eq!(out.effort, 30.0);
    assert!(out.saturated);
    let out = pd_effort(-0.4, 0.0, 0.0, GAINS, LIMITS, TargetClamp::PositionOnly);
    assert_eq!(out.effort, -30.0);
}

#[test]
fn targets_beyond_the_joint_limit_are_clamped_first() {
    // Target 2.0 → 0.5; at q = 0.45: 100·0.05 = 5
    let out = pd_effort(2.0, 0.45, 0.0, GAINS, LIMITS, TargetClamp::PositionOnly);
    assert_eq!(out.target, 0.5);
    assert!((out.effort - 5.0).abs() < 1e-12);
}

#[test]
fn torque_feasible_clamp_keeps_the_motor_out_of_saturation() {
    // q = 0, q̇ = 1: band = [(2 − 30)/100, (2 + 30)/100] = [−0.28, 0.32]
    let out = pd_effort(0.45, 0.0, 1.0, GAINS, LIMITS, TargetClamp::TorqueFeasible);
    assert!((out.target - 0.32).abs() < 1e-12);
    assert!((out.effort - 30.0).abs() < 1e-9);
    assert!(out.saturated, "the original target asked for 43 N·m: reported even though the band absorbed it");
    let out = pd_effort(-0.45, 0.0, 1.0, GAINS, LIMITS, TargetClamp::TorqueFeasible);
    assert!((out.target + 0.28).abs() < 1e-12);
}

#[test]
fn damping_mode_only_resists_motion() {
    let out = pd_effort(0.3, 0.0, -2.0, PdGains::damping(3.0), LIMITS, TargetClamp::TorqueFeasible);
    assert_eq!(out.effort, 6.0);
}

#[test]
fn rods_use_newtons_per_metre() {
    let rod = PdLimits { position: Interval::new(0.38, 0.70), effort: 400.0 };
    // 8000 N/m · 0.01 m − 150 N·s/m · 0.1 m/s = 65 N
    let out = pd_effort(0.59, 0.58, 0.1, PdGains { kp: 8000.0, kd: 150.0 }, rod, TargetClamp::PositionOnly);
    assert!((out.effort - 65.0).abs() < 1e-9);
}

#[test]
fn joint_pd_applies_each_joints_law_and_counts_saturation() {
    let rod = PdLimits { position: Interval::new(0.38, 0.70), effort: 400.0 };
    let pd = l04_math::JointPd::new(vec![GAINS, PdGains { kp: 8000.0, kd: 150.0 }], vec![LIMITS, rod], TargetClamp::PositionOnly);
    let mut out = [0.0; 2];
    // Joint 0 saturates (100·0.4 = 40 > 30); joint 1: 8000·0.01 = 80 N.
    let stats = pd.efforts(&[0.4, 0.59], &[0.0, 0.58], &[0.0, 0.0], &mut out).unwrap();
    assert_eq!(stats.saturated, 1);
    assert_eq!(out[0], 30.0);
    assert!((out[1] - 80.0).abs() < 1e-9);
}

#[test]
fn non_finite_inputs_never_become_a_non_finite_or_driving_effort() {
    for clamp in [TargetClamp::PositionOnly, TargetClamp::TorqueFeasible] {
        // NaN velocity: no information at all → zero effort.
        let out = pd_effort(0.1, 0.0, f64::NAN, GAINS, LIMITS, clamp);
        assert_eq!(out.effort, 0.0);
        assert!(out.invalid_input);
        // NaN position or target: damping only, −kd·q̇ = −2·1.5 = −3.
        for (target, q) in [(0.1, f64::NAN), (f64::NAN, 0.0), (f64::INFINITY, 0.0)] {
            let out = pd_effort(target, q, 1.5, GAINS, LIMITS, clamp);
            assert_eq!(out.effort, -3.0, "{target} {q} {clamp:?}");
            assert!(out.invalid_input);
        }
    }
}

#[test]
fn joint_pd_refuses_vectors_of_the_wrong_length() {
    let pd = l04_math::JointPd::new(vec![GAINS; 3], vec![LIMITS; 3], TargetClamp::PositionOnly);
    let mut out = [9.0; 3];
    let err = pd.efforts(&[0.0; 2], &[0.0; 3], &[0.0; 3], &mut out).unwrap_err();
    assert_eq!(err.targets, 2);
    assert_eq!(out, [0.0; 3], "no stale effort is left behind");
    let mut nan = [0.0; 3];
    let stats = pd.efforts(&[0.0; 3], &[0.0, f64::NAN, 0.0], &[0.0; 3], &mut nan).unwrap();
    assert_eq!(stats.invalid, 1);
}
