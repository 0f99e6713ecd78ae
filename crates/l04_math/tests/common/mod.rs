//! Test data for the math crate: a geometry deliberately unlike the robot's (the robot's own
//! values live in params/ and are tested by the params and sim crates).
#![allow(dead_code)]

use l04_math::{FeedforwardParams, FirstSwing, Interval, LegGeometry, LegLimits, VirtualLegModel};

pub fn model() -> VirtualLegModel {
    VirtualLegModel::new(
        LegGeometry { com_to_o_m: 0.17, hip_a_m: 0.055, hip_b_m: 0.09, hip_c_m: 0.035, rod_spacing_m: 0.07 },
        LegLimits {
            hip_yaw_rad: Interval::symmetric(0.4),
            hip_roll_rad: Interval::symmetric(0.3),
            hip_pitch_rad: Interval::new(-0.7, 0.6),
            rod_m: Interval::new(0.36, 0.72),
            leg_length_m: Interval::new(0.40, 0.68),
        },
    )
    .expect("test geometry is valid")
}

#[allow(unused_imports)] // not every test file draws numbers
pub use l04_math::SeededRng as Rng;

/// A stepping prior with every term on (stride, turn, sway).
pub fn feedforward() -> FeedforwardParams {
    FeedforwardParams {
        period_s: 0.6,
        double_support_fraction: 0.2,
        z_max_m: 0.83,
        z_min_m: 0.77,
        sway_m: 0.03,
        sway_lead_fraction: 0.0,
        x_m: 0.01,
        first_swing: FirstSwing::FromCommand,
        apply_prior: true,
        stride_gain: 1.0,
        turn_gain: 3.0,
        turn_max_rad: 0.5,
        turn_fade_mps: 0.0,
        turn_settle_steps: 0,
    }
}
