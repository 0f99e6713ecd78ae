//! Test data for the math crate: a geometry deliberately unlike the robot's (the robot's own
//! values live in params/ and are tested by the params and sim crates).
#![allow(dead_code)]

use l04_math::{Interval, LegGeometry, LegLimits, VirtualLegModel};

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

pub use l04_math::SeededRng as Rng;
