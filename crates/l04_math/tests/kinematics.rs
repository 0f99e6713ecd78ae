mod common;

use common::{Rng, model};
use l04_math::{FootPlacement, IkError, LowerBodyJoints, PerSide, Side};

#[test]
fn fk_ik_round_trip_is_exact_over_the_workspace() {
    let m = model();
    let mut rng = Rng::new(0x104);
    let (mut worst_m, mut worst_rad) = (0.0f64, 0.0f64);
    for _ in 0..20_000 {
        let joints = m.sample_flat_foot_joints(&mut rng, 1e-6);
        let placement = m.forward_placement(&joints);
        let ik = m.inverse(&placement).expect("finite target");
        assert!(!ik.clamped.any(), "interior target was clamped: {joints:?} -> {:?}", ik.clamped);
        for (a, b) in joints.to_array().iter().zip(ik.joints.to_array()) {
            // Mixed units: rods in m, angles in rad; both bounds are 1e-9.
            worst_rad = worst_rad.max((a - b).abs());
        }
        let again = m.forward_placement(&ik.joints);
        for (a, b) in placement.to_array().iter().zip(again.to_array()) {
            worst_m = worst_m.max((a - b).abs());
        }
        for leg in [m.forward(&ik.joints).left, m.forward(&ik.joints).right] {
            assert!(leg.foot_pitch_rad.abs() < 1e-12, "foot not flat: {}", leg.foot_pitch_rad);
        }
    }
    println!("FK∘IK over 20000 poses: worst position {worst_m:e} m, worst joint {worst_rad:e}");
    assert!(worst_m < 1e-9, "FK∘IK position error {worst_m} m");
    assert!(worst_rad < 1e-9, "IK joint error {worst_rad}");
}

#[test]
fn positive_roll_moves_both_feet_left() {
    let m = model();
    let base = LowerBodyJoints { rod_front_m: PerSide::both(0.55), rod_back_m: PerSide::both(0.55), ..Default::default() };
    let rolled = LowerBodyJoints { hip_roll_rad: 0.1, ..base };
    let (p0, p1) = (m.forward(&base), m.forward(&rolled));
    // The feet hang ~0.64 m below the roll axes: 0.1 rad moves them ~6 cm to +y.
    assert!(p1.left.foot_m[1] - p0.left.foot_m[1] > 0.05);
    assert!(p1.right.foot_m[1] - p0.right.foot_m[1] > 0.05);
}

#[test]
fn positive_pitch_swings_the_foot_backwards_and_longer_rods_go_deeper() {
    let m = model();
    let base = LowerBodyJoints { rod_front_m: PerSide::both(0.55), rod_back_m: PerSide::both(0.55), ..Default::default() };
    let mut pitched = base;
    pitched.hip_pitch_rad.left = 0.2;
    assert!(m.forward(&pitched).left.foot_m[0] < -0.1);
    let mut longer = base;
    longer.rod_front_m.left += 0.02;
    longer.rod_back_m.left += 0.02;
    let dz = m.forward(&longer).left.foot_m[2] - m.forward(&base).left.foot_m[2];
    assert!((dz - 0.02).abs() < 1e-12, "Z is down: 2 cm longer leg = 2 cm deeper, got {dz}");
}

#[test]
fn positive_yaw_turns_left_so_the_left_foot_moves_back() {
    let m = model();
    let base = LowerBodyJoints { rod_front_m: PerSide::both(0.55), rod_back_m: PerSide::both(0.55), ..Default::default() };
    let turned = m.forward(&LowerBodyJoints { hip_yaw_rad: 0.2, ..base });
    assert!(turned.left.foot_m[0] < 0.0 && turned.right.foot_m[0] > 0.0);
}

#[test]
fn longer_front_rod_is_toe_down() {
    let m = model();
    let mut j = LowerBodyJoints { rod_front_m: PerSide::both(0.55), rod_back_m: PerSide::both(0.55), ..Default::default() };
    j.rod_front_m.left = 0.56;
    let leg = m.forward(&j).left;
    // α = atan(0.01 / 0.07)
    assert!((leg.ankle_rad - (0.01f64 / 0.07).atan()).abs() < 1e-15);
    assert!(leg.foot_pitch_rad > 0.0);
}

#[test]
fn unreachable_targets_are_clamped_flagged_and_inside_limits() {
    let m = model();
    let lim = *m.limits();
    let stand = m.forward_placement(&LowerBodyJoints { rod_front_m: PerSide::both(0.55), rod_back_m: PerSide::both(0.55), ..Default::default() });
    let cases = [
        ("too deep", FootPlacement { z_m: PerSide::both(2.0), ..stand }),
        ("above the hips", FootPlacement { z_m: PerSide::both(-1.0), ..stand }),
        ("far forward", FootPlacement { x_m: PerSide::new(1.5, 0.0), ..stand }),
        ("far lateral", FootPlacement { y_m: 0.9, ..stand }),
        ("over-steered", FootPlacement { yaw_rad: 3.0, ..stand }),
        ("huge", FootPlacement::from_array([1e9, -1e9, 1e9, 1e9, -1e9, 1e9])),
        ("overflowing", FootPlacement::from_array([0.0, 0.0, 0.1, 1.75e308, -1.75e308, 0.0])),
        ("max", FootPlacement::from_array([f64::MAX, f64::MIN, f64::MAX, f64::MIN, f64::MAX, f64::MIN])),
    ];
    for (name, target) in cases {
        let ik = m.inverse(&target).expect("finite");
        assert!(ik.clamped.any(), "{name}: not flagged");
        let j = ik.joints;
        assert!(j.is_finite(), "{name}: {j:?}");
        assert!(lim.hip_yaw_rad.contains(j.hip_yaw_rad) && lim.hip_roll_rad.contains(j.hip_roll_rad), "{name}");
        for side in Side::BOTH {
            assert!(lim.hip_pitch_rad.contains(j.hip_pitch_rad[side]), "{name}");
            assert!(lim.rod_m.contains(j.rod_front_m[side] + 1e-12) || lim.rod_m.contains(j.rod_front_m[side] - 1e-12), "{name}");
            assert!(lim.rod_m.contains(j.rod_back_m[side] + 1e-12) || lim.rod_m.contains(j.rod_back_m[side] - 1e-12), "{name}");
        }
        // The reported placement is what the clamped joints really reach.
        assert_eq!(ik.reached, m.forward_placement(&j), "{name}");
    }
}

#[test]
fn a_clamped_length_is_the_nearest_point_along_the_leg() {
    let m = model();
    let mut target = m.forward_placement(&LowerBodyJoints { rod_front_m: PerSide::both(0.55), rod_back_m: PerSide::both(0.55), ..Default::default() });
    target.z_m.left += 0.5; // 0.5 m deeper than a 0.55 m leg can reach
    let ik = m.inverse(&target).unwrap();
    assert!(ik.clamped.length.left && !ik.clamped.length.right);
    assert!((ik.reached.z_m.left - (target.z_m.left - 0.5 - 0.55 + m.limits().leg_length_m.max)).abs() < 1e-9);
}

#[test]
fn non_finite_targets_are_refused() {
    let m = model();
    let target = FootPlacement { y_m: f64::NAN, ..Default::default() };
    assert!(matches!(m.inverse(&target), Err(IkError::NonFinite(_))));
    let target = FootPlacement { yaw_rad: f64::INFINITY, ..Default::default() };
    assert!(m.inverse(&target).is_err());
}

/// Derived by hand from the chain (module docs): with both feet on flat ground the legs are
/// parallel at world roll β = φ + ρ, and their lateral distance is (2a·cos φ + 2c) / cos β
/// whatever the leg lengths: no gait can change it by more than the roll range allows.
#[test]
fn the_feet_land_at_a_width_the_hip_roll_barely_changes() {
    let m = model();
    let g = *m.geometry();
    let length = 0.55;
    for phi in [-0.3, -0.1, 0.0, 0.2, 0.3] {
        for rho in [-0.15, 0.0, 0.05, 0.15] {
            let width = m.ground_stance_width_m(phi, rho, length).expect("both legs reach the ground");
            let expected = (2.0 * g.hip_a_m * f64::cos(phi) + 2.0 * g.hip_c_m) / f64::cos(phi + rho);
            assert!((width - expected).abs() < 1e-12, "φ {phi}, ρ {rho}: {width} vs {expected}");
        }
    }
    assert!((m.ground_stance_width_m(0.0, 0.0, length).unwrap() - 2.0 * g.foot_lateral_offset_m()).abs() < 1e-12);
    // A body roll the other leg cannot follow (beyond its length band) stands nowhere.
    assert_eq!(m.ground_stance_width_m(0.3, 1.2, length), None);
    let range = m.ground_stance_width_range_m(0.15, 31).expect("the stance stands");
    let grid = |half: f64, k: usize| -half + 2.0 * half * k as f64 / 30.0;
    let widths: Vec<f64> = (0..31 * 31)
        .map(|k| (grid(0.3, k / 31), grid(0.15, k % 31)))
        .map(|(phi, rho)| (2.0 * g.hip_a_m * phi.cos() + 2.0 * g.hip_c_m) / (phi + rho).cos())
        .collect();
    let (min, max) = widths.iter().fold((f64::MAX, f64::MIN), |(lo, hi), &w| (lo.min(w), hi.max(w)));
    assert!((range.min - min).abs() < 1e-12 && (range.max - max).abs() < 1e-12, "{range:?} vs [{min}, {max}]");
    println!("stance width on flat ground over roll ±0.3, body roll ±0.15: {:.4}..{:.4} m", range.min, range.max);
}
