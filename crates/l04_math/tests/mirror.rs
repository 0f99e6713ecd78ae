//! The left-right mirror maps agree with the kinematics, the prior and the observation.
mod common;

use l04_math::{
    ACTION_SIZE, FeedforwardParams, FootPlacement, LowerBodyJoints, ObsTerm, ObservationBuilder, ObservationInputs, ObservationLayout, SeededRng,
    SignedPermutation, TermLayout,
};

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn the_action_map_mirrors_a_placement_and_is_an_involution() {
    let p = FootPlacement::from_array([0.03, -0.02, 0.01, 0.52, 0.55, 0.1]);
    let m = SignedPermutation::action();
    assert_eq!(m.apply(&p.to_array()), p.mirrored().to_array().to_vec());
    assert_eq!(m.apply(&m.apply(&p.to_array())), p.to_array().to_vec());
}

// The joint mirror is the one the kinematics has: the IK of a mirrored placement is the
// mirrored IK (a wrong sign on hip roll or yaw breaks this).
#[test]
fn the_inverse_kinematics_commutes_with_the_mirror() {
    let model = common::model();
    let mut rng = SeededRng::new(7);
    for _ in 0..200 {
        let joints = model.sample_flat_foot_joints(&mut rng, 0.05);
        let placement = model.forward_placement(&joints);
        let direct = model.inverse(&placement.mirrored()).expect("reachable").joints;
        let via = model.inverse(&placement).expect("reachable").joints.mirrored();
        assert!(close(&direct.to_array(), &via.to_array(), 1e-9), "{direct:?} vs {via:?}");
        let fk = model.forward_placement(&joints.mirrored());
        assert!(close(&fk.to_array(), &placement.mirrored().to_array(), 1e-9), "{fk:?} vs {:?}", placement.mirrored());
    }
}

// The prior is symmetric too: half a cycle on, with the yaw rate flipped, it is the mirror.
#[test]
fn the_prior_half_a_cycle_on_is_the_mirror() {
    let ff: FeedforwardParams = common::feedforward();
    for k in 0..40 {
        let phase = k as f64 / 40.0;
        let later = (phase + 0.5).rem_euclid(1.0);
        assert!(close(&ff.placement_at(later).to_array(), &ff.placement_at(phase).mirrored().to_array(), 1e-12), "phase {phase}");
        for (vx, wz) in [(0.3, 0.0), (-0.2, 0.4), (0.0, -0.6)] {
            let a = ff.stride_at(later, vx, -wz, 0.1);
            let b = ff.stride_at(phase, vx, wz, 0.1).swapped();
            assert!(close(&[a.left, a.right], &[b.left, b.right], 1e-12), "stride at {phase}, {vx}, {wz}");
            assert!((ff.turn_at(later, -wz) + ff.turn_at(phase, wz)).abs() < 1e-12, "turn at {phase}, {wz}");
        }
    }
}

fn layout(history: usize, joint_scale: Vec<f64>) -> ObservationLayout {
    let default = [0.0, 0.0, 0.0, 0.0, 0.58, 0.58, 0.58, 0.58].to_vec();
    let term = |term: ObsTerm, scale: Vec<f64>, offset: Vec<f64>| TermLayout { term, scale, offset, clip: 100.0, history };
    let n = |t: ObsTerm, v: f64| vec![v; t.size()];
    ObservationLayout::new(vec![
        term(ObsTerm::FeedforwardJoints, joint_scale.clone(), default.clone()),
        term(ObsTerm::BaseRollPitch, n(ObsTerm::BaseRollPitch, 1.0), n(ObsTerm::BaseRollPitch, 0.0)),
        term(ObsTerm::BaseAngularVelocity, n(ObsTerm::BaseAngularVelocity, 0.25), n(ObsTerm::BaseAngularVelocity, 0.0)),
        term(ObsTerm::JointPositions, joint_scale, default),
        term(ObsTerm::JointVelocities, n(ObsTerm::JointVelocities, 0.05), n(ObsTerm::JointVelocities, 0.0)),
        term(ObsTerm::Phase, n(ObsTerm::Phase, 1.0), n(ObsTerm::Phase, 0.0)),
        term(ObsTerm::LastAction, n(ObsTerm::LastAction, 1.0), n(ObsTerm::LastAction, 0.0)),
        term(ObsTerm::Command, vec![2.0, 2.0, 0.25], n(ObsTerm::Command, 0.0)),
    ])
    .unwrap()
}

// The observation of the mirrored inputs is the mirrored observation, history included.
#[test]
fn the_observation_map_is_the_observation_of_the_mirrored_inputs() {
    let layout = layout(2, vec![1.0; 8]);
    let map = SignedPermutation::observation(&layout).unwrap();
    let mut rng = SeededRng::new(3);
    let mut u = |s: f64| s * (2.0 * rng.uniform() - 1.0);
    let (mut direct, mut mirrored) = (ObservationBuilder::new(layout.clone()), ObservationBuilder::new(layout.clone()));
    let (mut a, mut b) = (vec![0.0; layout.size()], vec![0.0; layout.size()]);
    for _ in 0..3 {
        let joints = |u: &mut dyn FnMut(f64) -> f64| LowerBodyJoints::from_array(std::array::from_fn(|k| if k >= 4 { 0.58 + u(0.05) } else { u(0.3) }));
        let (ff, q, dq) = (joints(&mut u), joints(&mut u), LowerBodyJoints::from_array(std::array::from_fn(|_| u(2.0))));
        let action: [f64; ACTION_SIZE] = std::array::from_fn(|_| u(1.0));
        let (rp, w, phase, cmd) = ([u(0.2), u(0.2)], [u(1.0), u(1.0), u(1.0)], 0.5 * u(1.0) + 0.5, [u(0.5), u(0.2), u(0.6)]);
        let m_action: [f64; ACTION_SIZE] = SignedPermutation::action().apply(&action).try_into().unwrap();
        let inputs = ObservationInputs {
            feedforward_joints: &ff.to_array(),
            roll_pitch_rad: rp,
            angular_velocity_radps: w,
            joint_positions: &q.to_array(),
            joint_velocities: &dq.to_array(),
            phase,
            last_action: &action,
            command: cmd,
        };
        let m_inputs = ObservationInputs {
            feedforward_joints: &ff.mirrored().to_array(),
            roll_pitch_rad: [-rp[0], rp[1]],
            angular_velocity_radps: [-w[0], w[1], -w[2]],
            joint_positions: &q.mirrored().to_array(),
            joint_velocities: &dq.mirrored().to_array(),
            phase: (phase + 0.5).rem_euclid(1.0),
            last_action: &m_action,
            command: [cmd[0], -cmd[1], -cmd[2]],
        };
        direct.build(&inputs, &mut a).unwrap();
        mirrored.build(&m_inputs, &mut b).unwrap();
        assert!(close(&map.apply(&a), &b, 1e-12));
        assert!(close(&map.apply(&b), &a, 1e-12));
    }
}

#[test]
fn an_asymmetric_layout_has_no_mirror() {
    let mut scale = vec![1.0; 8];
    scale[2] = 2.0; // hip_pitch_l scaled unlike hip_pitch_r
    let err = SignedPermutation::observation(&layout(1, scale)).unwrap_err();
    assert!(err.to_string().contains("feedforward_joints.hip_pitch_l"), "{err}");
}
