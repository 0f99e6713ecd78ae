mod common;

use l04_math::{Feedforward, FeedforwardParams, FirstSwing, GaitMode, Side, TurnLatch};

const DT: f64 = 0.001;

fn params() -> FeedforwardParams {
    common::feedforward()
}

#[test]
fn double_support_fraction_matches_its_parameter_within_one_sample() {
    for ds in [0.0, 0.1, 0.2, 0.35, 0.6] {
        let p = FeedforwardParams { double_support_fraction: ds, ..params() };
        let n = (p.period_s / DT).round() as usize;
        let both_down = (0..n).filter(|&k| p.in_double_support(k as f64 / n as f64)).count();
        let expected = ds * n as f64;
        assert!((both_down as f64 - expected).abs() <= 1.0, "D={ds}: {both_down} of {n} samples, want {expected}");
        let samples_with_feet_at_z_max = (0..n).filter(|&k| p.placement_at(k as f64 / n as f64).z_m.to_array_pair() == [p.z_max_m; 2]).count();
        // Plus the two lift-off instants, where the swinging foot is still at z_max.
        assert!((samples_with_feet_at_z_max as f64 - expected - 2.0).abs() <= 1.0);
    }
}

trait Pair {
    fn to_array_pair(&self) -> [f64; 2];
}
impl Pair for l04_math::PerSide<f64> {
    fn to_array_pair(&self) -> [f64; 2] {
        [self.left, self.right]
    }
}

#[test]
fn legs_are_half_a_period_apart() {
    let p = params();
    for k in 0..1000 {
        let phase = k as f64 / 1000.0;
        let now = p.placement_at(phase);
        let later = p.placement_at((phase + 0.5) % 1.0);
        assert!((now.z_m.right - later.z_m.left).abs() < 1e-12, "phase {phase}");
        assert!((now.z_m.left - later.z_m.right).abs() < 1e-12, "phase {phase}");
        assert!((now.y_m + later.y_m).abs() < 1e-12, "sway mirrors: phase {phase}");
    }
}

#[test]
fn the_swing_reaches_z_min_at_mid_swing_and_sways_to_the_swing_side() {
    let p = params();
    let s = p.swing_fraction();
    let mid_left = p.placement_at(0.5 * s);
    assert!((mid_left.z_m.left - p.z_min_m).abs() < 1e-12);
    assert_eq!(mid_left.z_m.right, p.z_max_m);
    assert!((mid_left.y_m - p.sway_m).abs() < 1e-12, "COM over the right foot: feet at +y");
    assert!((p.placement_at(0.5 + 0.5 * s).y_m + p.sway_m).abs() < 1e-12);
}

#[test]
fn position_and_velocity_are_continuous() {
    let p = params();
    let mut ff = Feedforward::new(p).unwrap();
    ff.start(Side::Left);
    // Peak acceleration of the raised cosine: (lift/2)·(2π/(s·T))².
    let omega = std::f64::consts::TAU / (p.swing_fraction() * p.period_s);
    let a_max = 0.5 * (p.z_max_m - p.z_min_m) * omega * omega;
    let mut prev = ff.sample().placement;
    let mut prev_v = [0.0; 2];
    for _ in 0..3000 {
        let now = ff.step(DT).placement;
        let v = [(now.z_m.left - prev.z_m.left) / DT, (now.z_m.right - prev.z_m.right) / DT];
        for i in 0..2 {
            // A velocity jump (e.g. a plain half-sine) would break this by orders of magnitude.
            assert!((v[i] - prev_v[i]).abs() <= a_max * DT * 1.01, "velocity step {} > {}", (v[i] - prev_v[i]).abs(), a_max * DT);
        }
        prev_v = v;
        prev = now;
    }
}

#[test]
fn stand_mode_is_still() {
    let mut ff = Feedforward::new(params()).unwrap();
    let first = ff.sample();
    for _ in 0..2000 {
        assert_eq!(ff.step(DT), first);
    }
    assert_eq!(first.mode, GaitMode::Standing);
    assert_eq!(first.placement, params().stance());
}

#[test]
fn a_stop_request_waits_for_both_feet_down() {
    let p = params();
    let mut ff = Feedforward::new(p).unwrap();
    ff.start(Side::Right);
    for _ in 0..50 {
        ff.step(DT);
    }
    assert!(!p.in_double_support(ff.phase()), "right foot is mid-swing");
    let mid_swing_z = ff.sample().placement.z_m.right;
    ff.request_stop();
    assert_eq!(ff.mode(), GaitMode::Stopping);
    let s = ff.step(DT);
    assert!((s.placement.z_m.right - mid_swing_z).abs() < 0.01, "no snap to stance");
    let mut ticks = 0;
    while ff.mode() != GaitMode::Standing {
        ff.step(DT);
        ticks += 1;
        assert!(ticks < 1000);
    }
    // The swing had (s·T − 51 ms) left; it finishes, then the feet stay down.
    let remaining = (p.swing_fraction() * p.period_s / DT) as i32 - 51;
    assert!((ticks - remaining).abs() <= 2, "stopped after {ticks}, want ~{remaining}");
    assert_eq!(ff.sample().placement, p.stance());
}

#[test]
fn a_stop_requested_in_double_support_stands_at_the_next_touch_down() {
    let p = params();
    let s = p.swing_fraction();
    let mut ff = Feedforward::new(p).unwrap();
    ff.start(Side::Left);
    // Into the double support after the left swing (phase s .. 0.5), past its middle.
    while ff.phase() < s + 0.75 * (0.5 - s) {
        ff.step(DT);
    }
    assert!(p.in_double_support(ff.phase()));
    ff.request_stop();
    let mut ticks = 0;
    while ff.mode() != GaitMode::Standing {
        ff.step(DT);
        ticks += 1;
        assert!(ticks < 1000);
    }
    // The right foot swings its step and lands: the stance is taken at that touch-down.
    assert!((ff.phase() - (0.5 + s)).abs() < 1e-9, "stood at phase {}", ff.phase());
    assert_eq!(ff.sample().placement, p.stance());
}

#[test]
fn start_swings_the_chosen_foot_first() {
    for first in Side::BOTH {
        let mut ff = Feedforward::new(params()).unwrap();
        ff.start(first);
        let s = ff.step(0.02).placement;
        assert!(s.z_m[first] < params().z_max_m);
        assert_eq!(s.z_m[first.other()], params().z_max_m);
    }
}

#[test]
fn reset_rule() {
    assert_eq!(FirstSwing::Left.resolve(-1.0, -1.0, 0.9), Side::Left);
    assert_eq!(FirstSwing::Right.resolve(1.0, 1.0, 0.1), Side::Right);
    assert_eq!(FirstSwing::Random.resolve(0.0, 0.0, 0.25), Side::Left);
    assert_eq!(FirstSwing::Random.resolve(0.0, 0.0, 0.75), Side::Right);
    // Stepping to the right (−y) leads with the right foot; lateral beats yaw.
    assert_eq!(FirstSwing::FromCommand.resolve(-0.2, 0.5, 0.0), Side::Right);
    assert_eq!(FirstSwing::FromCommand.resolve(0.0, -0.5, 0.0), Side::Right);
    assert_eq!(FirstSwing::FromCommand.resolve(0.0, 0.5, 0.0), Side::Left);
    assert_eq!(FirstSwing::FromCommand.resolve(0.0, 0.0, 0.0), Side::Left);
}

#[test]
fn bad_parameters_are_refused() {
    assert!(Feedforward::new(FeedforwardParams { period_s: 0.0, ..params() }).is_err());
    assert!(Feedforward::new(FeedforwardParams { double_support_fraction: 1.0, ..params() }).is_err());
    assert!(Feedforward::new(FeedforwardParams { z_min_m: 0.9, ..params() }).is_err());
    assert!(Feedforward::new(FeedforwardParams { sway_m: f64::NAN, ..params() }).is_err());
    assert!(Feedforward::new(FeedforwardParams { sway_lead_fraction: 0.2, ..params() }).is_err(), "a lead beyond half the double support");
}

#[test]
fn a_stop_request_is_honoured_even_when_ticks_jump_over_double_support() {
    // No double support at all, and a short one stepped at 40 Hz (25 ms > the 15 ms window).
    for (ds, dt) in [(0.0, 0.001), (0.05, 0.025)] {
        let p = FeedforwardParams { double_support_fraction: ds, ..params() };
        let mut ff = Feedforward::new(p).unwrap();
        ff.start(Side::Left);
        ff.step(dt);
        ff.request_stop();
        let mut ticks = 0;
        while ff.mode() != GaitMode::Standing {
            ff.step(dt);
            ticks += 1;
            assert!(ticks < 1000, "D={ds}, dt={dt}: never stopped");
        }
        assert_eq!(ff.sample().placement, p.stance(), "D={ds}: both feet down");
        assert!(!p.in_swing(Side::Left, ff.phase()) || p.swing_weight(Side::Left, ff.phase()) == 0.0);
    }
}

#[test]
fn without_the_prior_the_clock_runs_and_the_feet_stay_at_the_stance() {
    let p = FeedforwardParams { apply_prior: false, ..params() };
    let (mut with, mut without) = (Feedforward::new(params()).unwrap(), Feedforward::new(p).unwrap());
    with.start(Side::Left);
    without.start(Side::Left);
    let mut moved = false;
    for _ in 0..700 {
        let (a, b) = (with.step(DT), without.step(DT));
        assert_eq!(a.phase, b.phase, "one clock");
        assert_eq!(b.placement, p.stance());
        moved |= a.placement != p.stance();
    }
    assert!(moved, "the prior does move the feet: the comparison could not fail");
}

#[test]
fn the_stride_carries_each_stance_foot_back_at_the_commanded_speed_and_lands_the_swing_ahead() {
    let p = FeedforwardParams { stride_gain: 0.8, ..params() };
    let (vx, wz, lever) = (0.3, 0.4, 0.1);
    let s = p.swing_fraction();
    let stance_s = (1.0 - s) * p.period_s;
    let n = 6000;
    let mut worst_jump: f64 = 0.0;
    for side in Side::BOTH {
        let speed = vx - wz * side.sign() * lever;
        let half = 0.5 * 0.8 * speed * stance_s;
        let start = if side == Side::Left { 0.0 } else { 0.5 };
        let at = |t: f64| p.stride_at((start + t).rem_euclid(1.0), vx, wz, lever)[side];
        assert!((at(0.0) + half).abs() < 1e-12, "{side:?} lifts off behind the COM");
        assert!((at(s) - half).abs() < 1e-12, "{side:?} touches down ahead of the COM");
        for k in 0..n {
            let (t0, t1) = (k as f64 / n as f64, (k + 1) as f64 / n as f64);
            let (x0, x1) = (at(t0), at(t1 % 1.0));
            worst_jump = worst_jump.max((x1 - x0).abs());
            if t0 > s {
                // In stance the foot is still on the ground: relative to the COM it moves back at
                // gain · speed.
                let v = (x1 - x0) / ((t1 - t0) * p.period_s);
                assert!((v + 0.8 * speed).abs() < 1e-9, "{side:?} at {t0}: {v} m/s");
            }
        }
    }
    assert!(worst_jump < 0.05 * 0.3 * stance_s, "continuous: {worst_jump}");
    // Turning left: the left (inner) foot takes the shorter stride.
    let mid = p.swing_fraction();
    assert!(p.stride_at(mid, vx, wz, lever).left.abs() < p.stride_at(0.5 + mid, vx, wz, lever).right.abs());
}

#[test]
fn no_stride_without_a_command_a_gain_or_the_prior() {
    for phase in [0.0, 0.1, 0.37, 0.5, 0.81] {
        assert_eq!(params().stride_at(phase, 0.0, 0.0, 0.1).to_array_pair(), [0.0; 2]);
        for p in [FeedforwardParams { stride_gain: 0.0, ..params() }, FeedforwardParams { apply_prior: false, ..params() }] {
            assert_eq!(p.stride_at(phase, 0.4, 0.5, 0.1).to_array_pair(), [0.0; 2]);
        }
    }
    let bad = FeedforwardParams { stride_gain: f64::NAN, ..params() };
    assert!(bad.validate().is_err());
}

#[test]
fn the_turn_moves_the_yaw_against_the_turn_in_single_support_and_back_in_double_support() {
    let p = params();
    let s = p.swing_fraction();
    let wz = 0.3;
    let delta = p.turn_gain * wz * 0.5 * p.period_s;
    assert!(delta < p.turn_max_rad, "below the cap: the swing is the gain's");
    for start in [0.0, 0.5] {
        let at = |t: f64| p.turn_at((start + t).rem_euclid(1.0), wz);
        // Turning left, the yaw swings right through the first half of the single support...
        assert!((at(0.0) - 0.5 * delta).abs() < 1e-12, "at lift-off {}", at(0.0));
        assert!((at(0.5 * s) + 0.5 * delta).abs() < 1e-12, "half-way through the swing {}", at(0.5 * s));
        assert!(at(0.25 * s) < at(0.0) && at(0.25 * s) > at(0.5 * s));
        // ... holds there until the touch-down ...
        assert!((at(0.9 * s) + 0.5 * delta).abs() < 1e-12);
        // ... and returns through the double support.
        let mid_ds = 0.5 * (s + 0.5);
        assert!(at(mid_ds).abs() < 1e-12, "half-way through the double support {}", at(mid_ds));
        assert!((at(0.5 - 1e-9) - 0.5 * delta).abs() < 1e-6);
    }
    let n = 6000;
    let worst_jump = (0..n).map(|k| (p.turn_at((k + 1) as f64 / n as f64 % 1.0, wz) - p.turn_at(k as f64 / n as f64, wz)).abs()).fold(0.0, f64::max);
    assert!(worst_jump < 0.01 * delta, "continuous: {worst_jump}");
    for phase in [0.03, 0.2, 0.41, 0.66] {
        assert_eq!(p.turn_at(phase, -wz), -p.turn_at(phase, wz), "a right turn mirrors a left one");
        // Beyond the cap the swing stops growing.
        assert!((p.turn_at(phase, 5.0).abs() - p.turn_at(phase, 9.0).abs()).abs() < 1e-15);
        assert!(p.turn_at(phase, 9.0).abs() <= 0.5 * p.turn_max_rad + 1e-15);
    }
}

#[test]
fn a_latched_turn_changes_only_where_the_ratchet_crosses_zero_and_never_jumps() {
    let p = params();
    let latch = p.turn_latch_phase();
    assert!((latch - 0.5 * (p.swing_fraction() + 0.5)).abs() < 1e-15, "mid double support");
    let n = 6000; // samples per cycle
    let delta = |wz: f64| p.turn_gain * wz * 0.5 * p.period_s;
    // The command jumps from a left to a right turn at every 50th instant of a cycle.
    for switch in (0..n).step_by(50) {
        let mut turn = TurnLatch::default();
        let (mut last, mut worst_jump, mut first_new) = (None::<f64>, 0.0f64, None);
        for k in 0..3 * n {
            let phase = (k % n) as f64 / n as f64;
            let wz = if k < n + switch { 0.3 } else { -0.3 };
            let y = turn.turn_at(&p, phase, 0.0, wz);
            if let Some(l) = last {
                worst_jump = worst_jump.max((y - l).abs());
            }
            last = Some(y);
            // Until the first zero crossing after the switch, the old turn goes on unchanged.
            if k >= n + switch && first_new.is_none() {
                if (y - p.turn_at(phase, -0.3)).abs() < 1e-12 && (y - p.turn_at(phase, 0.3)).abs() > 1e-9 {
                    first_new = Some(phase);
                } else {
                    assert!((y - p.turn_at(phase, 0.3)).abs() < 1e-12, "switch {switch}: the step on the ground kept its swing at {phase}");
                }
            }
        }
        let at = first_new.expect("the new turn started");
        let since_latch = (at - latch).rem_euclid(0.5);
        assert!(since_latch < 2.0 / n as f64, "switch {switch}: the new turn began at {at}, {since_latch} after a zero crossing");
        assert!(worst_jump < 0.01 * delta(0.6), "switch {switch}: a jump of {worst_jump} rad");
    }
    // After a reset the first call takes the command at once.
    let mut turn = TurnLatch::default();
    turn.turn_at(&p, 0.1, 0.0, 0.3);
    turn.reset();
    assert_eq!(turn.turn_at(&p, 0.2, 0.0, -0.3), p.turn_at(0.2, -0.3));
}

#[test]
fn the_ratchet_fades_out_walking_and_starts_only_after_the_walk_has_settled() {
    let p = FeedforwardParams { turn_fade_mps: 0.1, turn_settle_steps: 2, ..params() };
    let n = 6000;
    // Half-cycles (steps) stepped with (vx, wz), returning each step's largest |yaw|.
    let run = |turn: &mut TurnLatch, steps: usize, vx: f64, wz: f64, from: &mut usize| -> Vec<f64> {
        let mut out = vec![0.0f64; steps];
        for k in 0..steps * n / 2 {
            let phase = ((*from + k) % n) as f64 / n as f64;
            out[k / (n / 2)] = out[k / (n / 2)].max(turn.turn_at(&p, phase, vx, wz).abs());
        }
        *from += steps * n / 2;
        out
    };
    let full = p.turn_at(0.0, 0.3).abs();
    let mut turn = TurnLatch::default();
    let mut at = 0;
    // Walking at the fade speed or faster: no ratchet at all.
    assert!(run(&mut turn, 4, 0.1, 0.3, &mut at).iter().all(|&y| y == 0.0));
    // Then turning in place: two steps settle (plus the one under way), then the full swing.
    let steps = run(&mut turn, 6, 0.0, 0.3, &mut at);
    assert!(steps[..2].iter().all(|&y| y == 0.0), "{steps:?}");
    assert!(steps[4..].iter().all(|&y| (y - full).abs() < 1e-9), "{steps:?} vs {full}");
    // Half the fade speed: half the swing.
    let half = run(&mut turn, 4, 0.05, 0.3, &mut at);
    assert!((half[3] - 0.5 * full).abs() < 1e-9, "{half:?}");
    // Without a fade the ratchet turns walking too.
    let q = params();
    let mut walking = TurnLatch::default();
    assert!((walking.turn_at(&q, 0.0, 0.3, 0.3) - q.turn_at(0.0, 0.3)).abs() < 1e-15);
    assert!(FeedforwardParams { turn_fade_mps: 2.0, ..params() }.validate().is_err());
    assert!(FeedforwardParams { turn_settle_steps: 50, ..params() }.validate().is_err());
}

#[test]
fn no_turn_without_a_command_a_gain_or_the_prior() {
    for phase in [0.0, 0.1, 0.37, 0.5, 0.81] {
        assert_eq!(params().turn_at(phase, 0.0), 0.0);
        for p in [FeedforwardParams { turn_gain: 0.0, ..params() }, FeedforwardParams { apply_prior: false, ..params() }] {
            assert_eq!(p.turn_at(phase, 0.5), 0.0);
        }
    }
    for bad in [FeedforwardParams { turn_gain: f64::NAN, ..params() }, FeedforwardParams { turn_max_rad: 1.0, ..params() }] {
        assert!(bad.validate().is_err());
    }
}
