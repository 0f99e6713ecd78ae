//! The paper's three rewards (section 4.2), as exponential kernels of the state after a
//! policy step: velocity tracking (linear x/y, yaw rate), stability (roll, pitch), and the
//! periodic virtual-leg-length reward (each leg's commanded length — feedforward + the
//! policy's feedback, as the paper defines it — follows the feedforward's periodic pattern
//! and stays in its range). A fall ends the episode; there is no other term.
//!
//! Velocity tracking compares the command with the base velocity averaged over the last
//! gait cycle ([`VelocityWindow`], `velocity_average_s`): the instantaneous velocity swings
//! with the sway and the steps (0.11 m/s rms error in training), which hid a 0.02 m/s
//! forward drift from the kernel.

use std::collections::VecDeque;

use l04_math::Interval;
use serde::{Deserialize, Serialize};

use crate::env::StepState;

/// One kernel `weight · exp(−error² / sigma)`, or with `coarse_sigma` the mean of that and
/// `exp(−error² / coarse_sigma)`: a narrow kernel alone is flat far from the command (at
/// sigma 0.01 a 0.25 m/s miss earns e^−6.25 ≈ 0.002 and nothing for halving it), so a gait
/// not found before the narrowing is never found after it; the wide half keeps a slope there.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Kernel {
    pub weight: f64,
    /// Squared-error scale (units² of the error).
    pub sigma: f64,
    /// A second, wider scale (units² of the error; none: the narrow kernel alone).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coarse_sigma: Option<f64>,
}

impl Kernel {
    fn of(&self, error_sq: f64) -> f64 {
        let narrow = (-error_sq / self.sigma).exp();
        match self.coarse_sigma {
            Some(coarse) => self.weight * 0.5 * (narrow + (-error_sq / coarse).exp()),
            None => self.weight * narrow,
        }
    }
}

/// `rewards:` of params/train.yaml.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RewardParams {
    pub linear_velocity: Kernel,
    pub yaw_rate: Kernel,
    pub stability: Kernel,
    pub leg_length: Kernel,
    /// Linear velocity tracking uses the base velocity averaged over this window (0: the
    /// instantaneous one).
    pub velocity_average_s: f64,
    /// Yaw-rate tracking's window. One gait cycle (as the linear one) cancels the body's
    /// in-step yaw swing exactly, so the kernel cannot see it; a window that is not whole
    /// cycles (the benchmark's 1 s) keeps part of the swing in the error.
    pub yaw_average_s: f64,
}

/// The last policy steps' base velocity (heading-frame vx, vy over the linear window, the yaw
/// rate over the yaw window) and their means.
#[derive(Clone, Debug)]
pub struct VelocityWindow {
    samples: VecDeque<[f64; 3]>,
    /// Steps in the linear and the yaw window (each at least one).
    linear_len: usize,
    yaw_len: usize,
}

impl VelocityWindow {
    /// Windows of `linear_s` and `yaw_s` at `policy_hz` (each at least one step).
    pub fn new(linear_s: f64, yaw_s: f64, policy_hz: f64) -> Self {
        let steps = |s: f64| ((s * policy_hz).round() as usize).max(1);
        let (linear_len, yaw_len) = (steps(linear_s), steps(yaw_s));
        Self { samples: VecDeque::with_capacity(linear_len.max(yaw_len)), linear_len, yaw_len }
    }

    /// Episode start: no history.
    pub fn clear(&mut self) {
        self.samples.clear();
    }

    /// Adds the velocity of `s` and returns the mean over the window (over what the episode
    /// has so far, shorter than the window at its start).
    pub fn push(&mut self, s: &StepState) -> [f64; 3] {
        if self.samples.len() == self.linear_len.max(self.yaw_len) {
            self.samples.pop_front();
        }
        self.samples.push_back([s.velocity_xy_mps[0], s.velocity_xy_mps[1], s.yaw_rate_radps]);
        let mean = |k: usize, len: usize| {
            let n = len.min(self.samples.len());
            self.samples.iter().rev().take(n).map(|v| v[k]).sum::<f64>() / n as f64
        };
        [mean(0, self.linear_len), mean(1, self.linear_len), mean(2, self.yaw_len)]
    }
}

/// Each term of one step (weighted), and their sum.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RewardTerms {
    pub linear_velocity: f64,
    pub yaw_rate: f64,
    pub stability: f64,
    pub leg_length: f64,
}

impl RewardTerms {
    pub fn total(&self) -> f64 {
        self.linear_velocity + self.yaw_rate + self.stability + self.leg_length
    }

    pub fn add(&mut self, other: &Self) {
        self.linear_velocity += other.linear_velocity;
        self.yaw_rate += other.yaw_rate;
        self.stability += other.stability;
        self.leg_length += other.leg_length;
    }
}

/// The rewards of the state `s` after a step, with `velocity` = (vx, vy, wz) the tracked base
/// velocity ([`VelocityWindow`]'s mean); `leg_range`: robot.yaml's virtual-leg range.
pub fn rewards(s: &StepState, velocity: [f64; 3], p: &RewardParams, leg_range: Interval) -> RewardTerms {
    let [vx, vy, wz] = velocity;
    let [cx, cy, cw] = s.command;
    let lin_err = (vx - cx).powi(2) + (vy - cy).powi(2);
    let yaw_err = (wz - cw).powi(2);
    let [roll, pitch] = s.roll_pitch_rad;
    let in_range = s.leg_length_m.iter().all(|l| leg_range.contains(*l));
    let leg_err: f64 = s.leg_length_m.iter().zip(&s.leg_length_ff_m).map(|(l, f)| (l - f).powi(2)).sum();
    RewardTerms {
        linear_velocity: p.linear_velocity.of(lin_err),
        yaw_rate: p.yaw_rate.of(yaw_err),
        stability: p.stability.of(roll * roll + pitch * pitch),
        leg_length: if in_range { p.leg_length.of(leg_err) } else { 0.0 },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> RewardParams {
        let k = |weight, sigma| Kernel { weight, sigma, coarse_sigma: None };
        RewardParams {
            linear_velocity: k(1.0, 0.05),
            yaw_rate: k(0.5, 0.1),
            stability: k(0.5, 0.02),
            leg_length: k(0.5, 1e-4),
            velocity_average_s: 0.0,
            yaw_average_s: 0.0,
        }
    }

    fn perfect() -> StepState {
        StepState {
            velocity_xy_mps: [0.3, 0.0],
            yaw_rate_radps: 0.2,
            roll_pitch_rad: [0.0, 0.0],
            base_height_m: 0.85,
            leg_length_m: [0.58, 0.55],
            leg_length_ff_m: [0.58, 0.55],
            command: [0.3, 0.0, 0.2],
        }
    }

    #[test]
    fn a_perfect_step_earns_every_weight_and_errors_cost() {
        let range = Interval::new(0.42, 0.66);
        let now = |s: &StepState| [s.velocity_xy_mps[0], s.velocity_xy_mps[1], s.yaw_rate_radps];
        let r = rewards(&perfect(), now(&perfect()), &params(), range);
        assert!((r.total() - 2.5).abs() < 1e-12, "{r:?}");
        let slow = StepState { velocity_xy_mps: [0.1, 0.0], ..perfect() };
        let r = rewards(&slow, now(&slow), &params(), range);
        assert!((r.linear_velocity - (-0.04f64 / 0.05).exp()).abs() < 1e-12);
        let turning_slowly = [0.3, 0.0, 0.0];
        assert!((rewards(&perfect(), turning_slowly, &params(), range).yaw_rate - 0.5 * (-0.04f64 / 0.1).exp()).abs() < 1e-12);
        let tilted = StepState { roll_pitch_rad: [0.1, 0.1], ..perfect() };
        assert!(rewards(&tilted, now(&tilted), &params(), range).stability < 0.5 * (-0.9f64).exp());
        // A leg outside its range earns nothing for the pattern, however well it tracks.
        let short = StepState { leg_length_m: [0.40, 0.55], leg_length_ff_m: [0.40, 0.55], ..perfect() };
        assert_eq!(rewards(&short, now(&short), &params(), range).leg_length, 0.0);
    }

    #[test]
    fn a_coarse_scale_keeps_a_slope_where_the_narrow_kernel_is_flat() {
        let narrow = Kernel { weight: 1.0, sigma: 0.01, coarse_sigma: None };
        let two = Kernel { coarse_sigma: Some(0.05), ..narrow };
        // On the command both earn the full weight.
        assert!((two.of(0.0) - 1.0).abs() < 1e-12);
        // 0.3 → 0.2 m/s off (standing at −0.3 m/s asked, then a first backward step): the
        // narrow kernel gains 2 % of its weight, the two-scale one several times that.
        let gain = |k: Kernel| k.of(0.2f64.powi(2)) - k.of(0.3f64.powi(2));
        assert!(gain(narrow) < 0.02, "{}", gain(narrow));
        assert!(gain(two) > 5.0 * gain(narrow), "{} vs {}", gain(two), gain(narrow));
        assert!((two.of(0.01) - 0.5 * ((-1.0f64).exp() + (-0.2f64).exp())).abs() < 1e-12);
    }

    #[test]
    fn the_window_averages_the_last_cycle_and_forgets_at_an_episode_start() {
        // 0.6 s at 40 Hz: 24 steps. A sway-like ±0.1 m/s lateral swing over a 0.3 m/s walk.
        let mut w = VelocityWindow::new(0.6, 0.6, 40.0);
        let step = |k: usize| StepState { velocity_xy_mps: [0.3, 0.1 * (std::f64::consts::TAU * k as f64 / 24.0).sin()], yaw_rate_radps: 0.05, ..perfect() };
        let first = w.push(&step(6));
        assert!((first[1] - 0.1).abs() < 1e-12, "one sample: its own value {first:?}");
        let mut mean = first;
        for k in 0..48 {
            mean = w.push(&step(k));
        }
        assert!((mean[0] - 0.3).abs() < 1e-12 && mean[1].abs() < 1e-12 && (mean[2] - 0.05).abs() < 1e-12, "{mean:?}");
        w.clear();
        assert_eq!(w.push(&StepState { velocity_xy_mps: [0.0, 0.0], ..perfect() })[0], 0.0);
    }

    #[test]
    fn a_yaw_window_of_other_than_whole_cycles_sees_the_in_step_yaw_swing() {
        // A ±0.5 rad/s yaw swing at the 0.6 s gait cycle (24 steps at 40 Hz) around a straight walk.
        let step = |k: usize| StepState { yaw_rate_radps: 0.5 * (std::f64::consts::TAU * k as f64 / 24.0).sin(), ..perfect() };
        let worst = |linear_s: f64, yaw_s: f64| {
            let mut w = VelocityWindow::new(linear_s, yaw_s, 40.0);
            (0..96).map(|k| w.push(&step(k))).skip(48).map(|m| m[2].abs()).fold(0.0, f64::max)
        };
        assert!(worst(0.6, 0.6) < 1e-12, "one cycle cancels the swing");
        let one_second = worst(0.6, 1.0);
        // The mean of A sin over 1 s of a 0.6 s cycle swings by A |sin(π/0.6)| / (π/0.6): 0.083.
        assert!((one_second - 0.5 * (std::f64::consts::PI / 0.6).sin().abs() / (std::f64::consts::PI / 0.6)).abs() < 0.01, "{one_second}");
        let mut w = VelocityWindow::new(0.6, 1.0, 40.0);
        let last =
            (0..96).map(|k| w.push(&StepState { velocity_xy_mps: [0.3, 0.1 * (std::f64::consts::TAU * k as f64 / 24.0).sin()], ..step(k) })).last().unwrap();
        assert!(last[1].abs() < 1e-12, "the linear window stays one cycle: {last:?}");
    }
}
