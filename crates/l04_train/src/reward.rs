//! The paper's three rewards (section 4.2), as exponential kernels of the state after a
//! policy step: velocity tracking (linear x/y, yaw rate), stability (roll, pitch), and the
//! periodic virtual-leg-length reward (each leg's measured length follows the feedforward's
//! periodic pattern and stays in its range). A fall ends the episode; there is no other term.

use l04_math::Interval;
use serde::{Deserialize, Serialize};

use crate::env::StepState;

/// One kernel `weight · exp(−error² / sigma)`.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Kernel {
    pub weight: f64,
    /// Squared-error scale (units² of the error).
    pub sigma: f64,
}

impl Kernel {
    fn of(&self, error_sq: f64) -> f64 {
        self.weight * (-error_sq / self.sigma).exp()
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

/// The rewards of the state `s` after a step; `leg_range`: robot.yaml's virtual-leg range.
pub fn rewards(s: &StepState, p: &RewardParams, leg_range: Interval) -> RewardTerms {
    let [vx, vy] = s.velocity_xy_mps;
    let [cx, cy, cw] = s.command;
    let lin_err = (vx - cx).powi(2) + (vy - cy).powi(2);
    let yaw_err = (s.yaw_rate_radps - cw).powi(2);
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
        let k = |weight, sigma| Kernel { weight, sigma };
        RewardParams { linear_velocity: k(1.0, 0.05), yaw_rate: k(0.5, 0.1), stability: k(0.5, 0.02), leg_length: k(0.5, 1e-4) }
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
        let r = rewards(&perfect(), &params(), range);
        assert!((r.total() - 2.5).abs() < 1e-12, "{r:?}");
        let slow = StepState { velocity_xy_mps: [0.1, 0.0], ..perfect() };
        let r = rewards(&slow, &params(), range);
        assert!((r.linear_velocity - (-0.04f64 / 0.05).exp()).abs() < 1e-12);
        let tilted = StepState { roll_pitch_rad: [0.1, 0.1], ..perfect() };
        assert!(rewards(&tilted, &params(), range).stability < 0.5 * (-0.9f64).exp());
        // A leg outside its range earns nothing for the pattern, however well it tracks.
        let short = StepState { leg_length_m: [0.40, 0.55], leg_length_ff_m: [0.40, 0.55], ..perfect() };
        assert_eq!(rewards(&short, &params(), range).leg_length, 0.0);
    }
}
