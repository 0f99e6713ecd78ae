//! The observation builder against values worked out by hand.

use l04_math::{ObsTerm, ObservationBuilder, ObservationError, ObservationInputs, ObservationLayout, TermLayout};

fn term(term: ObsTerm, scale: f64, offset: f64, clip: f64, history: usize) -> TermLayout {
    TermLayout { term, scale: vec![scale; term.size()], offset: vec![offset; term.size()], clip, history }
}

fn inputs<'a>(q: &'a [f64; 8], qd: &'a [f64; 8], ff: &'a [f64; 8], last: &'a [f64; 6], phase: f64) -> ObservationInputs<'a> {
    ObservationInputs {
        feedforward_joints: ff,
        roll_pitch_rad: [0.1, -0.2],
        angular_velocity_radps: [1.0, 2.0, 3.0],
        joint_positions: q,
        joint_velocities: qd,
        phase,
        last_action: last,
        command: [0.3, 0.0, -0.5],
    }
}

#[test]
fn terms_are_scaled_offset_clipped_and_in_order() {
    let layout = ObservationLayout::new(vec![
        term(ObsTerm::BaseAngularVelocity, 0.25, 0.0, 100.0, 1),
        term(ObsTerm::JointPositions, 1.0, 0.5, 100.0, 1),
        term(ObsTerm::Phase, 1.0, 0.0, 100.0, 1),
        term(ObsTerm::Command, 10.0, 0.0, 2.0, 1),
    ])
    .unwrap();
    assert_eq!(layout.size(), 3 + 8 + 2 + 3);
    let mut b = ObservationBuilder::new(layout);
    let (q, qd, ff, last) = ([0.6; 8], [0.0; 8], [0.0; 8], [0.0; 6]);
    let mut out = vec![0.0; 16];
    b.build(&inputs(&q, &qd, &ff, &last, 0.25), &mut out).unwrap();
    // gyro · 0.25; (q − 0.5); sin/cos of 2π·0.25 = (1, 0); command · 10 clipped to ±2.
    let want = [0.25, 0.5, 0.75, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 1.0, 0.0, 2.0, 0.0, -2.0];
    for (i, (g, w)) in out.iter().zip(want).enumerate() {
        assert!((g - w).abs() < 1e-12, "element {i}: {g} vs {w}");
    }
    assert_eq!(b.layout().element_names()[3], "joint_positions.hip_yaw");
}

#[test]
fn history_is_newest_first_and_primed_at_reset() {
    let layout = ObservationLayout::new(vec![term(ObsTerm::LastAction, 1.0, 0.0, 100.0, 3)]).unwrap();
    let mut b = ObservationBuilder::new(layout);
    let (q, qd, ff) = ([0.0; 8], [0.0; 8], [0.0; 8]);
    let mut out = vec![0.0; 18];
    for step in 1..=3 {
        let last = [step as f64; 6];
        b.build(&inputs(&q, &qd, &ff, &last, 0.0), &mut out).unwrap();
    }
    // After actions 1, 2, 3: [3…, 2…, 1…].
    assert_eq!(&out[0..6], &[3.0; 6]);
    assert_eq!(&out[6..12], &[2.0; 6]);
    assert_eq!(&out[12..18], &[1.0; 6]);
    b.reset();
    b.build(&inputs(&q, &qd, &ff, &[9.0; 6], 0.0), &mut out).unwrap();
    assert!(out.iter().all(|v| *v == 9.0), "after a reset every slot is the current value");
    assert_eq!(b.layout().element_names()[6], "last_action.x_l[1]");
}

#[test]
fn non_finite_inputs_and_bad_layouts_are_refused() {
    let layout = ObservationLayout::new(vec![term(ObsTerm::JointVelocities, 1.0, 0.0, 100.0, 1)]).unwrap();
    let mut b = ObservationBuilder::new(layout);
    let (q, mut qd, ff, last) = ([0.0; 8], [0.0; 8], [0.0; 8], [0.0; 6]);
    qd[4] = f64::NAN;
    let mut out = vec![0.0; 8];
    let err = b.build(&inputs(&q, &qd, &ff, &last, 0.0), &mut out).unwrap_err();
    assert_eq!(err, ObservationError::NonFinite { index: 4, name: "joint_velocities.rod_front_l".into() });
    assert!(matches!(b.build(&inputs(&q, &[0.0; 8], &ff, &last, 0.0), &mut [0.0; 7]), Err(ObservationError::Length { .. })));
    let mut bad = term(ObsTerm::Phase, 1.0, 0.0, 1.0, 1);
    bad.scale.pop();
    assert!(ObservationLayout::new(vec![bad]).is_err());
    assert!(ObservationLayout::new(vec![term(ObsTerm::Phase, 1.0, 0.0, 1.0, 0)]).is_err());
}

#[test]
fn the_action_is_scaled_then_clipped_per_term() {
    let scale = [0.05, 0.05, 0.03, 0.03, 0.03, 0.1];
    let clip = [0.10, 0.10, 0.05, 0.04, 0.04, 0.3];
    // 1.0 · 0.05 = 0.05 (inside); 3.0 · 0.05 = 0.15 → 0.10; −2.0 · 0.03 = −0.06 → −0.05; …
    let r = l04_math::observation::action_residual(&[1.0, 3.0, -2.0, 1.0, 0.0, -5.0], &scale, &clip);
    let want = [0.05, 0.10, -0.05, 0.03, 0.0, -0.3];
    assert!(r.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12), "{r:?}");
}
