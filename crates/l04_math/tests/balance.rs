//! The standing balance: which rods move, by how much, and the lean it acts on.

use l04_math::{CatchStep, FootPlacement, LowerBodyJoints, PerSide, StandBalance, capture_point_m, sagittal_lean_rad};

const ON: StandBalance = StandBalance { pitch_gain: 2.0, pitch_rate_gain_s: 0.1, roll_gain: 1.0, roll_rate_gain_s: 0.05, max_rad: 0.15, min_rod_load_n: 100.0 };
const SPACING: f64 = 0.1;
const FEET: f64 = 0.2;

fn corrected(b: &StandBalance, roll_lean: [f64; 2], rates: [f64; 2]) -> LowerBodyJoints {
    let mut j = LowerBodyJoints::default();
    b.correct(&mut j, roll_lean, rates, SPACING, FEET);
    j
}

#[test]
fn level_and_still_changes_nothing_and_the_off_gains_never_do() {
    assert_eq!(corrected(&ON, [0.0, 0.0], [0.0, 0.0]), LowerBodyJoints::default());
    assert_eq!(corrected(&StandBalance::OFF, [0.2, -0.3], [1.0, 2.0]), LowerBodyJoints::default());
}

#[test]
fn leaning_forward_lengthens_the_front_rods_and_shortens_the_back_ones() {
    let (lean, rate) = (0.02, 0.1);
    let j = corrected(&ON, [0.0, lean], [0.0, rate]);
    let half = 0.5 * SPACING * (ON.pitch_gain * lean + ON.pitch_rate_gain_s * rate).tan();
    for side in [j.rod_front_m.left, j.rod_front_m.right] {
        assert!((side - half).abs() < 1e-12, "{side} vs {half}");
    }
    assert_eq!(j.rod_back_m, PerSide::both(-j.rod_front_m.left));
    assert_eq!((j.hip_yaw_rad, j.hip_roll_rad, j.hip_pitch_rad), (0.0, 0.0, PerSide::both(0.0)));
    // Leaning back: the other way round.
    let back = corrected(&ON, [0.0, -lean], [0.0, -rate]);
    assert!((back.rod_front_m.left + half).abs() < 1e-12);
}

#[test]
fn leaning_right_lengthens_the_right_leg() {
    let j = corrected(&ON, [0.05, 0.0], [0.0, 0.0]);
    let half = 0.5 * FEET * (ON.roll_gain * 0.05f64).tan();
    assert!((j.rod_front_m.right - half).abs() < 1e-12 && (j.rod_back_m.right - half).abs() < 1e-12, "{j:?}");
    assert!((j.rod_front_m.left + half).abs() < 1e-12 && (j.rod_back_m.left + half).abs() < 1e-12, "{j:?}");
}

#[test]
fn the_correction_is_bounded_and_a_nan_corrects_nothing() {
    let j = corrected(&ON, [0.0, 1.0], [0.0, 50.0]);
    assert!((j.rod_front_m.left - 0.5 * SPACING * ON.max_rad.tan()).abs() < 1e-12, "{j:?}");
    assert_eq!(corrected(&ON, [f64::NAN, f64::NAN], [0.0, f64::INFINITY]), LowerBodyJoints::default());
}

#[test]
fn the_lean_is_the_pitch_over_straight_legs_and_the_feet_offset_otherwise() {
    let under = |x_l: f64, x_r: f64| FootPlacement { x_m: PerSide::new(x_l, x_r), y_m: 0.0, z_m: PerSide::both(0.8), yaw_rad: 0.0 };
    for pitch in [-0.2, 0.0, 0.1] {
        assert!((sagittal_lean_rad(&under(0.0, 0.0), pitch) - pitch).abs() < 1e-12);
        // A split stance centred under the body leans as much.
        assert!((sagittal_lean_rad(&under(-0.06, 0.06), pitch) - pitch).abs() < 1e-12);
    }
    // Level body, feet 8 cm behind: B is ahead of its support.
    let lean = sagittal_lean_rad(&under(-0.08, -0.08), 0.0);
    assert!((lean - (0.08f64 / 0.8).atan()).abs() < 1e-12, "{lean}");
    // Pitched back as far as the feet are behind: upright over them.
    assert!(sagittal_lean_rad(&under(-0.08, -0.08), -(0.08f64 / 0.8).atan()).abs() < 1e-12);
}

#[test]
fn absurd_gains_are_refused_by_name() {
    for (b, key) in [
        (StandBalance { pitch_gain: f64::NAN, ..ON }, "pitch_gain"),
        (StandBalance { roll_rate_gain_s: -0.1, ..ON }, "roll_rate_gain_s"),
        (StandBalance { max_rad: 1.0, ..ON }, "max_rad"),
    ] {
        assert_eq!(b.validate().unwrap_err().key, key);
    }
    assert_eq!(ON.validate(), Ok(()));
}

const CATCH: CatchStep = CatchStep { enabled: true, beyond_forward_m: 0.05, beyond_sideways_m: 0.12, stepping_s: 0.25 };

#[test]
fn the_capture_point_is_the_lean_plus_the_rate_over_the_pendulum_frequency() {
    let h = 0.8;
    let feet = FootPlacement { x_m: PerSide::both(0.0), y_m: 0.0, z_m: PerSide::both(h), yaw_rad: 0.0 };
    assert_eq!(capture_point_m(&feet, [0.0, 0.0], [0.0, 0.0]), [0.0, 0.0]);
    // Still but leaning: B over the floor h·tan θ ahead (right).
    let [x, y] = capture_point_m(&feet, [-0.02, 0.03], [0.0, 0.0]);
    assert!((x - h * 0.03f64.tan()).abs() < 1e-12 && (y + h * 0.02f64.tan()).abs() < 1e-12, "{x} {y}");
    // Upright but moving: the step must go rate·h/ω further, ω = √(g/h).
    let [x, _] = capture_point_m(&feet, [0.0, 0.0], [0.0, 0.5]);
    assert!((x - 0.5 * h / (9.81 / h).sqrt()).abs() < 1e-12, "{x}");
    // Feet not below B (nonsense kinematics): no capture point, and no step for it.
    let up = FootPlacement { z_m: PerSide::both(-0.1), ..feet };
    assert!(capture_point_m(&up, [0.0, 0.1], [0.0, 1.0]).iter().all(|v| v.is_nan()));
    assert!(!CATCH.triggered([f64::NAN; 2]));
}

#[test]
fn a_catch_needs_the_capture_point_beyond_either_bound_and_the_switch_on() {
    assert!(!CATCH.triggered([0.049, -0.119]));
    assert!(CATCH.triggered([-0.051, 0.0]) && CATCH.triggered([0.0, 0.121]));
    assert!(!CatchStep { enabled: false, ..CATCH }.triggered([1.0, 1.0]));
    assert!(CATCH.validate().is_ok());
    for bad in [f64::NAN, 0.0, -0.1, 0.6] {
        assert!(CatchStep { beyond_forward_m: bad, ..CATCH }.validate().is_err(), "{bad}");
        assert!(CatchStep { beyond_sideways_m: bad, ..CATCH }.validate().is_err(), "{bad}");
    }
    assert!(CatchStep { stepping_s: 11.0, ..CATCH }.validate().is_err());
}
