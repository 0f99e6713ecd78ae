//! The gait node on plain ticks: standing targets, the aligned walk start, the phase clock on
//! measured dt, the policy residual, and the reset when pd leaves walk.

use std::path::Path;

use l04_gait::{GaitNode, GaitNodeParams};
use l04_msgs::l04_msgs::{ControlMode, GaitState, JointTargets};
use l04_params::Params;

fn params() -> Params {
    Params::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params")).unwrap()
}

fn cfg() -> GaitNodeParams {
    GaitNodeParams {
        seed: 1,
        walk_start_delay_ticks: 25,
        expect_policy: false,
        action_wait_s: 0.0,
        stop_settle_s: 1.5,
        fallback_stride_scale: 1.0,
        fallback_fade_steps: 0,
        standby: false,
        standby_model_file: String::new(),
        realtime: Default::default(),
    }
}

/// An action's command when the test is not about the prior's command terms.
const ZERO: [f64; 3] = [0.0; 3];

fn node(p: &Params) -> GaitNode {
    GaitNode::new(p, &cfg())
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
    // Stepping without the prior's pattern (the clock runs, the feet stay at the stance), so
    // the residual alone moves the feet.
    let mut p = params();
    p.gait.params.feedforward.apply_prior = false;
    let mut g = node(&p);
    let mut targets = JointTargets::default();
    assert!(!g.apply_action(0, [0.05, 0.0, 0.0, 0.0, 0.0, 0.0], ZERO), "no policy step yet");
    let state = g.on_tick(0, 0.0, &mut targets).expect("tick 0 is a policy step");
    assert!(!g.apply_action(state.tick, [0.05, 0.0, 0.0, 0.0, 0.0, 0.0], ZERO), "standing: the policy has no say");
    assert_eq!(g.awaiting_action(), None, "standing: no action is waited for");
    g.on_mode(&mode(ControlMode::WALK, 0));
    let step = (1..100u64).find_map(|tick| g.on_tick(tick, tick as f64 * 1e-3, &mut targets).filter(|s| s.mode == GaitState::STEPPING)).expect("stepping");
    let t0 = step.tick;
    assert_eq!((step.residual, step.residual_tick), ([0.0; 6], 0));
    assert_eq!(g.awaiting_action(), Some(t0));
    assert!(g.apply_action(t0, [0.05, 0.0, 0.0, 0.0, 0.0, 0.0], ZERO), "left foot 5 cm forward, answering step {t0}");
    assert_eq!(g.awaiting_action(), None);
    for tick in t0 + 1..t0 + 3000 {
        if let Some(s) = g.on_tick(tick, tick as f64 * 1e-3, &mut targets) {
            // The residual is held over later steps and reported with the step it answers.
            assert_eq!((s.residual[0], s.residual_tick), (0.05, t0));
        }
    }
    // After 3 s of the 4 Hz filter: the left foot's FK is 5 cm ahead of the stance.
    let legs = p.robot.leg_model().forward(&p.robot.lower_from_canonical(&targets.position));
    assert!((legs.left.foot_m[0] - 0.05).abs() < 1e-6, "left foot x {}", legs.left.foot_m[0]);
    assert!(legs.right.foot_m[0].abs() < 1e-6);
    assert!(!g.apply_action(t0, [0.0; 6], ZERO), "late: step {t0} is long past");
    // The policy goes silent: feedforward only (no prior here, so no stride) — the left foot
    // comes back under the hip.
    g.fall_back();
    for tick in t0 + 3000..t0 + 6000 {
        g.on_tick(tick, tick as f64 * 1e-3, &mut targets);
    }
    let legs = p.robot.leg_model().forward(&p.robot.lower_from_canonical(&targets.position));
    assert!(legs.left.foot_m[0].abs() < 1e-6, "left foot x {} after the fallback", legs.left.foot_m[0]);
    assert!(!g.apply_action(t0 + 5975, [f64::NAN; 6], ZERO), "non-finite: refused");
    assert!(g.walking());
    g.on_mode(&mode(ControlMode::DAMPING, t0 + 6000));
    assert!(!g.walking());
    g.on_tick(t0 + 6000, (t0 + 6000) as f64 * 1e-3, &mut targets);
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
    let draws: Vec<_> = (0..16)
        .map(|seed| {
            let mut g = GaitNode::new(&p, &GaitNodeParams { seed, ..cfg() }).with_first_swing(l04_math::FirstSwing::Random);
            first_lift(&mut g, &p, [0.0, 0.0, 0.4])
        })
        .collect();
    assert!(draws.contains(&Left) && draws.contains(&Right), "{draws:?}");
}

#[test]
fn a_stop_steps_on_for_the_settle_then_stands_at_double_support_and_drops_the_residual() {
    let p = params();
    let ff = *p.gait.feedforward();
    let mut g = node(&p);
    g.on_mode(&mode(ControlMode::WALK, 0));
    let mut clock = Ticks(0);
    let run = |g: &mut GaitNode, clock: &mut Ticks, ticks: u64, answer: bool| clock.run(g, ticks, answer);
    run(&mut g, &mut clock, 1000, true);
    assert!(g.walking() && !g.standing());
    // pd stops at 1000 + 13 ms (mid-step): gait steps on for stop_settle_s (1.5 s) ...
    g.on_mode(&mode(ControlMode::STOPPING, 1013));
    let s = run(&mut g, &mut clock, 1400, true);
    assert_eq!(s.mode, GaitState::STEPPING, "still settling");
    // ... then the feet come down at the next double support and it stands, residual dropped.
    let s = run(&mut g, &mut clock, 700, true);
    assert_eq!(s.mode, GaitState::STANDING);
    assert!(g.standing() && ff.in_double_support(s.phase), "stood at phase {}", s.phase);
    assert_eq!((s.residual, s.residual_tick), ([0.0; 6], 0), "no residual on the stance");
    assert!(!g.apply_action(s.tick, [0.05; 6], ZERO), "standing, the policy has no say");
    // Walk again: stepping restarts (after the start delay).
    g.on_mode(&mode(ControlMode::WALK, clock.0));
    run(&mut g, &mut clock, 100, true);
    assert!(g.walking());
    // Without a policy answering, a stop does not wait for the settle.
    g.fall_back();
    g.on_mode(&mode(ControlMode::STOPPING, clock.0));
    let s = run(&mut g, &mut clock, 400, false);
    assert_eq!(s.mode, GaitState::STANDING, "no policy: down at the next double support");
    // A cancelled stop steps on.
    g.on_mode(&mode(ControlMode::WALK, clock.0));
    run(&mut g, &mut clock, 200, true);
    g.on_mode(&mode(ControlMode::STOPPING, clock.0));
    run(&mut g, &mut clock, 100, true);
    g.on_mode(&mode(ControlMode::WALK, clock.0));
    let s = run(&mut g, &mut clock, 2500, true);
    assert_eq!(s.mode, GaitState::STEPPING, "the stop was cancelled");
}

/// The hardware tick of a test, 1 ms apart.
struct Ticks(u64);

impl Ticks {
    /// `ticks` ticks of `g`, each policy step answered with a small residual if `answer`;
    /// the last policy step's state.
    fn run(&mut self, g: &mut GaitNode, ticks: u64, answer: bool) -> GaitState {
        let mut targets = JointTargets::default();
        let mut last = None;
        for _ in 0..ticks {
            if let Some(s) = g.on_tick(self.0, self.0 as f64 * 1e-3, &mut targets) {
                if answer {
                    g.apply_action(s.tick, [0.01, 0.0, 0.0, 0.0, 0.0, 0.0], ZERO);
                }
                last = Some(s);
            }
            self.0 += 1;
        }
        last.expect("a policy step")
    }
}

/// gait.yaml's params with the hip-yaw ratchet on (the terms under test, whatever gait.yaml
/// sets): gain 3, at most 0.4 rad, faded out by `fade_mps`, `settle_steps` after a walk.
fn params_with_ratchet(fade_mps: f64, settle_steps: u32) -> Params {
    let mut p = params();
    let f = &mut p.gait.params.feedforward;
    (f.turn_gain, f.turn_max_rad, f.turn_fade_mps, f.turn_settle_steps) = (3.0, 0.4, fade_mps, settle_steps);
    p
}

#[test]
fn an_action_gets_the_priors_stride_and_turn_for_its_command_at_the_steps_phase() {
    let p = params_with_ratchet(0.0, 0);
    let ff = *p.gait.feedforward();
    assert!(ff.stride_gain > 0.0, "gait.yaml's stride is on: the comparison could fail");
    let lever = p.robot.leg_model().geometry().foot_lateral_offset_m();
    let mut g = node(&p);
    let mut targets = JointTargets::default();
    g.on_mode(&mode(ControlMode::WALK, 0));
    // The ratchet as stepped (l04_math's tests hold its latch and fade).
    let mut latch = l04_math::TurnLatch::default();
    let residual = [0.01, -0.005, 0.002, 0.0, 0.0, 0.03];
    let (mut largest, mut largest_turn): (f64, f64) = (0.0, 0.0);
    let mut steps = 0;
    for tick in 0..3000u64 {
        let Some(s) = g.on_tick(tick, tick as f64 * 1e-3, &mut targets).filter(|s| s.mode == GaitState::STEPPING) else { continue };
        // A command that changes from step to step, as the policy node's ramp does.
        let command = [0.3 * (steps as f64 / 40.0).min(1.0), 0.0, 0.2];
        assert!(g.apply_action(s.tick, residual, command));
        let stride = ff.stride_at(s.phase, command[0], command[2], lever);
        let turn = latch.turn_at(&ff, s.phase, command[0], command[2]);
        // Bit for bit what the policy node's action with the terms in it gave (the models
        // were trained so): IK(feedforward + (residual + terms)).
        let terms = [stride.left, stride.right, 0.0, 0.0, 0.0, turn];
        let commanded: [f64; 6] = std::array::from_fn(|k| s.feedforward[k] + (residual[k] + terms[k]));
        let ik = p.robot.leg_model().inverse(&l04_math::FootPlacement::from_array(commanded)).unwrap();
        assert_eq!(g.commanded(), ik.joints, "step {steps}");
        let placement = p.robot.leg_model().forward_placement(&g.commanded());
        let offset = |got: f64, k: usize| got - s.feedforward[k];
        for (k, got, want) in [
            (0, placement.x_m.left, residual[0] + stride.left),
            (1, placement.x_m.right, residual[1] + stride.right),
            (2, placement.y_m, residual[2]),
            (5, placement.yaw_rad, residual[5] + turn),
        ] {
            assert!((offset(got, k) - want).abs() < 1e-6, "step {steps}, placement {k}: {:+.5} from the feedforward, expected {want:+.5}", offset(got, k));
        }
        largest = largest.max(stride.left.abs()).max(stride.right.abs());
        largest_turn = largest_turn.max(turn.abs());
        steps += 1;
        if steps == 60 {
            break;
        }
    }
    assert!(largest > 0.01 && largest_turn > 0.01, "the command makes a stride of {largest} m and a turn of {largest_turn} rad");
    // The state reports the policy's residual, not the prior's terms.
    let s = (0..25).find_map(|k| g.on_tick(3000 + k, (3000 + k) as f64 * 1e-3, &mut targets)).expect("a step");
    assert_eq!(s.residual, residual);
    // A malformed action (its command not finite) is refused: the last one holds.
    let before = g.commanded();
    assert!(!g.apply_action(s.tick, residual, [f64::NAN, 0.0, 0.0]));
    assert_eq!(g.commanded(), before);
}

#[test]
fn the_ratchet_decides_afresh_at_each_walk_and_waits_its_settle_after_walking() {
    let p = params_with_ratchet(0.2, 2);
    let ff = *p.gait.feedforward();
    let mut g = node(&p);
    let mut targets = JointTargets::default();
    let mut tick = 0u64;
    // The hip yaw gait commands at each answered step of `steps`, turning in place at 0.4 rad/s
    // (after `walk_steps` steps walking at 0.3 m/s).
    let mut walk = |g: &mut GaitNode, walk_steps: usize, steps: usize| -> Vec<f64> {
        g.on_mode(&mode(ControlMode::WALK, tick));
        let mut yaws = Vec::new();
        while yaws.len() < steps {
            if let Some(s) = g.on_tick(tick, tick as f64 * 1e-3, &mut targets).filter(|s| s.mode == GaitState::STEPPING) {
                let command = if yaws.len() < walk_steps { [0.3, 0.0, 0.0] } else { [0.0, 0.0, 0.4] };
                assert!(g.apply_action(s.tick, [0.0; 6], command));
                let placement = p.robot.leg_model().forward_placement(&g.commanded());
                yaws.push(placement.yaw_rad - s.feedforward[5]);
            }
            tick += 1;
        }
        g.on_mode(&mode(ControlMode::DAMPING, tick));
        yaws
    };
    // The reference: a fresh latch stepped through the same phases and commands.
    let reference = |walk_steps: usize, phases: &[f64]| -> Vec<f64> {
        let mut latch = l04_math::TurnLatch::default();
        phases
            .iter()
            .enumerate()
            .map(|(k, &phase)| {
                let [vx, _, wz] = if k < walk_steps { [0.3, 0.0, 0.0] } else { [0.0, 0.0, 0.4] };
                latch.turn_at(&ff, phase, vx, wz)
            })
            .collect()
    };
    let first = walk(&mut g, 0, 60);
    assert!(first.iter().any(|y| y.abs() > 0.01), "turning in place moves the hip yaw");
    // After walking the turn waits its settle; then a new walk (pd stood in between) turns
    // at once again, as a fresh latch does.
    let after_walking = walk(&mut g, 20, 60);
    let again = walk(&mut g, 0, 60);
    let phases = |n: usize| -> Vec<f64> {
        let mut probe = node(&p);
        let mut t = 0u64;
        let mut out = Vec::new();
        probe.on_mode(&mode(ControlMode::WALK, 0));
        while out.len() < n {
            if let Some(s) = probe.on_tick(t, t as f64 * 1e-3, &mut JointTargets::default()).filter(|s| s.mode == GaitState::STEPPING) {
                out.push(s.phase);
            }
            t += 1;
        }
        out
    };
    let ph = phases(60);
    for (got, want) in [(&first, reference(0, &ph)), (&again, reference(0, &ph))] {
        for (k, (a, b)) in got.iter().zip(&want).enumerate() {
            assert!((a - b).abs() < 1e-6, "step {k}: yaw {a:+.5}, a fresh latch {b:+.5}");
        }
    }
    assert!(after_walking[20..24].iter().zip(&first[20..24]).any(|(a, b)| (a - b).abs() > 1e-3), "after walking the turn waits its settle");
}

#[test]
fn without_a_policy_the_feet_take_the_stride_of_a_multiple_of_the_command_it_tracked() {
    // A policy dying at 0.3 m/s must not pull the feet under a body still moving at that speed.
    let p = params();
    let ff = *p.gait.feedforward();
    assert!(ff.stride_gain > 0.0, "gait.yaml's prior has no stride: nothing to test");
    let lever = p.robot.leg_model().geometry().foot_lateral_offset_m();
    let scale = 2.0;
    for vx in [0.0, 0.3] {
        let mut g = GaitNode::new(&p, &GaitNodeParams { fallback_stride_scale: scale, ..cfg() });
        let mut targets = JointTargets::default();
        g.on_mode(&mode(ControlMode::WALK, 0));
        let (mut answered, mut reach) = (false, 0.0f64);
        for tick in 0..3000u64 {
            let Some(s) = g.on_tick(tick, tick as f64 * 1e-3, &mut targets).filter(|s| s.mode == GaitState::STEPPING) else { continue };
            if answered {
                g.fall_back();
            } else {
                // One answer, then silence.
                assert!(g.apply_action(s.tick, [0.0; 6], [vx, 0.0, 0.0]));
                answered = true;
                continue;
            }
            let legs = p.robot.leg_model().forward(&g.commanded());
            let stride = ff.stride_at(s.phase, scale * vx, 0.0, lever);
            for (side, foot) in [(stride.left, legs.left.foot_m[0] - s.feedforward[0]), (stride.right, legs.right.foot_m[0] - s.feedforward[1])] {
                assert!((foot - side).abs() < 1e-6, "vx {vx}, phase {:.3}: foot {foot:+.4} m from the feedforward, stride {side:+.4}", s.phase);
            }
            reach = reach.max(stride.left.abs());
        }
        assert!(if vx == 0.0 { reach == 0.0 } else { reach > 0.08 }, "vx {vx}: stride reach {reach}");
    }
}

#[test]
fn without_a_policy_its_last_correction_of_the_feet_fades_out_and_the_rest_goes() {
    // Dropped at once, the correction jumps the feet mid-swing; its y, z and yaw go at once.
    let p = params();
    let ff = *p.gait.feedforward();
    let lever = p.robot.leg_model().geometry().foot_lateral_offset_m();
    let (steps, scale, vx) = (4u32, 2.0, 0.2);
    let correction = [0.02, -0.015];
    let mut g = GaitNode::new(&p, &GaitNodeParams { fallback_stride_scale: scale, fallback_fade_steps: steps, ..cfg() });
    let mut targets = JointTargets::default();
    g.on_mode(&mode(ControlMode::WALK, 0));
    let mut silent_steps = 0u32;
    for tick in 0..3000u64 {
        let Some(s) = g.on_tick(tick, tick as f64 * 1e-3, &mut targets).filter(|s| s.mode == GaitState::STEPPING) else { continue };
        if silent_steps == 0 && s.phase < 0.05 {
            // The policy's residual (its correction) for a walk at vx.
            assert!(g.apply_action(s.tick, [correction[0], correction[1], 0.01, 0.0, 0.0, 0.05], [vx, 0.0, 0.0]));
            silent_steps = 1;
            continue;
        }
        if silent_steps == 0 {
            continue;
        }
        g.fall_back();
        let share = f64::from(steps.saturating_sub(silent_steps - 1)) / f64::from(steps);
        let stride = ff.stride_at(s.phase, scale * vx, 0.0, lever);
        let placement = p.robot.leg_model().forward_placement(&g.commanded());
        let expected = [stride.left + share * correction[0], stride.right + share * correction[1]];
        for (k, want) in expected.iter().enumerate() {
            let got = [placement.x_m.left, placement.x_m.right][k] - s.feedforward[k];
            assert!((got - want).abs() < 1e-6, "silent step {silent_steps}, foot {k}: {got:+.5} m from the feedforward, expected {want:+.5}");
        }
        assert!((placement.y_m - s.feedforward[2]).abs() < 1e-6 && (placement.yaw_rad - s.feedforward[5]).abs() < 1e-9, "y and yaw corrections go at once");
        silent_steps += 1;
        if silent_steps > steps + 3 {
            return;
        }
    }
    panic!("the gait never stepped through the fade");
}

#[test]
fn after_a_missed_step_no_action_is_waited_for_until_the_policy_answers_or_the_next_walk() {
    let p = params();
    let mut g = node(&p);
    let mut clock = Ticks(0);
    g.on_mode(&mode(ControlMode::WALK, 0));
    let s = clock.run(&mut g, 100, true);
    assert!(g.walking() && !g.policy_missed(), "answered every step");
    // The policy misses one step: the runtime stops waiting ...
    let s2 = clock.run(&mut g, 25, false);
    assert!(s2.tick > s.tick && g.awaiting_action() == Some(s2.tick));
    g.fall_back();
    assert!(g.policy_missed(), "a miss");
    // ... through later unanswered steps ...
    let s3 = clock.run(&mut g, 25, false);
    assert_eq!(g.awaiting_action(), Some(s3.tick));
    assert!(g.policy_missed(), "still missing");
    // ... until an action (late, but before the next step) is applied.
    assert!(g.apply_action(s3.tick, [0.01, 0.0, 0.0, 0.0, 0.0, 0.0], ZERO));
    assert!(!g.policy_missed(), "answering again");
    // A refused action (non-finite) does not count as an answer.
    let s4 = clock.run(&mut g, 25, false);
    g.fall_back();
    assert!(!g.apply_action(s4.tick, [f64::NAN; 6], ZERO) && g.policy_missed());
    // The next walk starts waiting again, whether after a reset ...
    g.on_mode(&mode(ControlMode::DAMPING, clock.0));
    assert!(!g.policy_missed(), "reset");
    // ... or after a stop that stood the gait at a touch-down (no reset).
    g.on_mode(&mode(ControlMode::WALK, clock.0));
    clock.run(&mut g, 100, true);
    g.fall_back();
    g.on_mode(&mode(ControlMode::STOPPING, clock.0));
    let s5 = clock.run(&mut g, 1000, false);
    assert!(g.standing() && s5.mode == GaitState::STANDING && g.policy_missed());
    g.on_mode(&mode(ControlMode::WALK, clock.0));
    clock.run(&mut g, 100, false);
    assert!(g.walking() && !g.policy_missed(), "a new walk waits for the policy again");
}

#[test]
fn a_standby_answer_is_applied_as_an_action_but_the_policy_stays_missed() {
    let p = params();
    let mut g = node(&p);
    let mut clock = Ticks(0);
    g.on_mode(&mode(ControlMode::WALK, 0));
    clock.run(&mut g, 100, true);
    let s = clock.run(&mut g, 25, false);
    let before = g.commanded();
    assert!(!g.apply_standby(s.tick + 1, [0.03, 0.0, 0.0, 0.0, 0.0, 0.0], ZERO), "not the latest step");
    assert!(!g.apply_standby(s.tick, [f64::NAN; 6], ZERO), "non-finite");
    assert!(g.apply_standby(s.tick, [0.03, 0.0, 0.0, 0.0, 0.0, 0.0], ZERO));
    assert_ne!(g.commanded(), before, "re-solved with the standby's residual");
    assert_eq!(g.awaiting_action(), None, "the step is answered");
    assert!(g.policy_missed(), "the policy did not answer: the runtime does not wait for it at the next step");
    // The policy answering again (its late answer to the same step) takes over.
    assert!(g.apply_action(s.tick, [0.01, 0.0, 0.0, 0.0, 0.0, 0.0], ZERO) && !g.policy_missed());
    // Standing, the standby has no more say than the policy.
    g.on_mode(&mode(ControlMode::DAMPING, clock.0));
    let s = clock.run(&mut g, 25, false);
    assert!(!g.apply_standby(s.tick, [0.03, 0.0, 0.0, 0.0, 0.0, 0.0], ZERO));
}

// pd catching a push (CATCH) starts stepping as a walk does; its stop stands the gait again.
#[test]
fn a_catch_starts_stepping_as_a_walk_does() {
    let p = params();
    let mut g = node(&p);
    let mut targets = JointTargets::default();
    for tick in 0..=1000u64 {
        g.on_tick(tick, tick as f64 * 1e-3, &mut targets);
    }
    g.on_mode(&mode(ControlMode::CATCH, 1001));
    assert!(!g.standing(), "pd must not see a standing gait once the catch is armed");
    for tick in 1001..=1050u64 {
        g.on_tick(tick, tick as f64 * 1e-3, &mut targets);
    }
    assert!(g.walking(), "the same start as a walk entered at 1001 (1050)");
}
