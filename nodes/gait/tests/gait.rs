//! The gait node on plain ticks: standing targets, the aligned walk start, the phase clock on
//! measured dt, the policy residual, and the reset when pd leaves walk.

use std::path::Path;

use l04_gait::{GaitNode, GaitNodeParams};
use l04_msgs::l04_msgs::{ControlMode, GaitState, JointTargets};
use l04_params::Params;

fn params() -> Params {
    Params::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params")).unwrap()
}

fn node(p: &Params) -> GaitNode {
    GaitNode::new(p, &GaitNodeParams { seed: 1, walk_start_delay_ticks: 25, expect_policy: false, action_wait_s: 0.0, realtime: Default::default() })
}

fn mode(code: u8, tick: u64) -> ControlMode {
    ControlMode { tick, mode: code, ..Default::default() }
}

#[test]
fn standing_targets_are_the_default_pose_and_state_comes_at_40_hz() {
    let p = params();
    let mut g = node(&p);
    let mut targets = JointTargets::default();
    let mut states = 0;
    for tick in 0..100u64 {
        if let Some(s) = g.on_tick(tick, tick as f64 * 1e-3, &mut targets) {
            assert_eq!(s.tick % 25, 0);
            assert_eq!(s.mode, GaitState::STANDING);
            assert_eq!(s.feedforward_joints.len(), 8);
            states += 1;
        }
    }
    assert_eq!(states, 4);
    for (t, d) in targets.position.iter().zip(p.robot.default_positions()) {
        assert!((t - d).abs() < 1e-12);
    }
}

#[test]
fn walking_starts_on_a_policy_step_and_follows_the_measured_dt() {
    let p = params();
    let mut g = node(&p);
    let mut targets = JointTargets::default();
    for tick in 0..=1000u64 {
        g.on_tick(tick, tick as f64 * 1e-3, &mut targets);
    }
    // pd entered walk at slot 1001: the earliest start is 1026, on the 25-grid → 1050.
    g.on_mode(&mode(ControlMode::WALK, 1001));
    for tick in 1001..1050u64 {
        g.on_tick(tick, tick as f64 * 1e-3, &mut targets);
        assert!(!g.walking(), "started early at {tick}");
    }
    g.on_tick(1050, 1.050, &mut targets);
    assert!(g.walking());
    let phase0 = g.feedforward().phase();
    // Ticks 2 ms apart (a driver running at 500 Hz): the phase advances by the stamps, not by 1 ms.
    let period = p.gait.feedforward().period_s;
    for k in 1..=10u64 {
        g.on_tick(1050 + 2 * k, 1.050 + 0.002 * k as f64, &mut targets);
    }
    let advanced = (g.feedforward().phase() - phase0).rem_euclid(1.0);
    assert!((advanced - 0.020 / period).abs() < 1e-9, "phase moved {advanced}");
}

#[test]
fn an_action_applies_to_the_step_it_answers_and_leaving_walk_resets_to_the_stance() {
    let p = params();
    let mut g = node(&p);
    let mut targets = JointTargets::default();
    assert!(!g.apply_action(0, [0.05, 0.0, 0.0, 0.0, 0.0, 0.0]), "no policy step yet");
    let state = g.on_tick(0, 0.0, &mut targets).expect("tick 0 is a policy step");
    assert_eq!((state.residual, state.residual_tick), ([0.0; 6], 0));
    assert_eq!(g.awaiting_action(), Some(0));
    assert!(g.apply_action(0, [0.05, 0.0, 0.0, 0.0, 0.0, 0.0]), "left foot 5 cm forward, answering step 0");
    assert_eq!(g.awaiting_action(), None);
    for tick in 1..3000u64 {
        if let Some(s) = g.on_tick(tick, tick as f64 * 1e-3, &mut targets) {
            // The residual is held over later steps and reported with the step it answers.
            assert_eq!((s.residual[0], s.residual_tick), (0.05, 0));
        }
    }
    // Standing, after 3 s of the 4 Hz filter: the left foot's FK is 5 cm ahead of the stance.
    let legs = p.robot.leg_model().forward(&p.robot.lower_from_canonical(&targets.position));
    assert!((legs.left.foot_m[0] - 0.05).abs() < 1e-6, "left foot x {}", legs.left.foot_m[0]);
    assert!(legs.right.foot_m[0].abs() < 1e-6);
    assert!(!g.apply_action(0, [0.0; 6]), "late: step 0 is long past");
    // The policy goes silent: feedforward only — the left foot comes back under the hip.
    g.clear_residual();
    for tick in 3000..6000u64 {
        g.on_tick(tick, tick as f64 * 1e-3, &mut targets);
    }
    let legs = p.robot.leg_model().forward(&p.robot.lower_from_canonical(&targets.position));
    assert!(legs.left.foot_m[0].abs() < 1e-6, "left foot x {} after the fallback", legs.left.foot_m[0]);
    assert!(!g.apply_action(2975, [f64::NAN; 6]), "non-finite: refused");
    g.on_mode(&mode(ControlMode::WALK, 6000));
    for tick in 6000..6200u64 {
        g.on_tick(tick, tick as f64 * 1e-3, &mut targets);
    }
    assert!(g.walking());
    g.on_mode(&mode(ControlMode::DAMPING, 6200));
    assert!(!g.walking());
    g.on_tick(6200, 6.2, &mut targets);
    for (t, d) in targets.position.iter().zip(p.robot.default_positions()) {
        assert!((t - d).abs() < 1e-3, "after the reset the targets start from the stance");
    }
}

/// The foot that leaves the ground first after pd enters walk with `command` asked.
fn first_lift(g: &mut GaitNode, p: &Params, command: [f64; 3]) -> l04_math::Side {
    let mut targets = JointTargets::default();
    g.set_command(command);
    g.on_mode(&mode(ControlMode::WALK, 1));
    let ff = p.gait.feedforward();
    for tick in 1..2000u64 {
        g.on_tick(tick, tick as f64 * 1e-3, &mut targets);
        if g.walking() {
            let phase = g.feedforward().phase();
            if let Some(side) = l04_math::Side::BOTH.into_iter().find(|&s| ff.in_swing(s, phase)) {
                return side;
            }
        }
    }
    panic!("no foot lifted");
}

#[test]
fn the_reset_rule_starts_with_the_foot_the_command_moves_or_turns_to() {
    use l04_math::Side::{Left, Right};
    let p = params();
    assert_eq!(p.gait.feedforward().first_swing, l04_math::FirstSwing::FromCommand, "gait.yaml's rule");
    for (command, foot) in [
        ([0.0, 0.0, 0.0], Left),
        ([0.3, 0.0, 0.0], Left),
        ([0.0, 0.2, 0.0], Left),
        ([0.0, -0.2, 0.0], Right),
        ([0.0, 0.0, 0.4], Left),
        ([0.0, 0.0, -0.4], Right),
        ([0.3, 0.0, -0.3], Right),
        // Lateral leads a turn the other way; a non-finite command is ignored (the last stays).
        ([0.0, 0.2, -0.4], Left),
    ] {
        assert_eq!(first_lift(&mut node(&p), &p, command), foot, "command {command:?}");
    }
    let mut g = node(&p);
    g.set_command([0.0, -0.2, 0.0]);
    assert_eq!(first_lift(&mut g, &p, [f64::NAN, 0.0, 0.0]), Right, "NaN command kept the last one");
    // The trainer's rule draws both feet.
    let draws: Vec<_> = (0..16).map(|seed| {
        let mut g = GaitNode::new(&p, &GaitNodeParams { seed, walk_start_delay_ticks: 25, expect_policy: false, action_wait_s: 0.0, realtime: Default::default() })
            .with_first_swing(l04_math::FirstSwing::Random);
        first_lift(&mut g, &p, [0.0, 0.0, 0.4])
    }).collect();
    assert!(draws.contains(&Left) && draws.contains(&Right), "{draws:?}");
}
