//! Standing balance: each leg's two rods used as an ankle.
//!
//! Standing, the robot is a rigid body on four rod tips (two per foot, `rod_spacing_m` apart
//! along x). A joint PD on the stand pose keeps that body rigid but does not balance it: on
//! compliant contact (MuJoCo's soft contact, a real foot's rubber) the restoring moment of
//! the tips is about what gravity needs to tip the robot over, so a COM a centimetre off or a
//! lower friction lets it pitch over slowly. The stand therefore closes the loop on the IMU,
//! as an ankle strategy: with the body leaning forward over its feet by θ ([`sagittal_lean_rad`])
//! at rate θ̇ (the gyro's pitch rate: the legs are still), each foot's
//! tip line is turned further nose-down by `u = k·θ + d·θ̇` (front rod longer, back rod
//! shorter by `½·spacing·tan u`), which presses the front tips harder: the centre of
//! pressure moves ahead of the COM and pushes it back. Roll is the same across the two
//! legs: leaning right, the right leg lengthens and the left shortens by
//! `½·(foot spacing)·tan u_roll`.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::kinematics::{FootPlacement, LowerBodyJoints};
use crate::side::Side;

/// Gains of the standing balance (all ≥ 0; zero gains: the plain joint PD stand).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StandBalance {
    /// Foot rotation per radian of body pitch (dimensionless).
    pub pitch_gain: f64,
    /// Foot rotation per rad/s of pitch rate (s).
    pub pitch_rate_gain_s: f64,
    /// Leg-length difference, as a rotation of the line through both feet, per radian of roll.
    pub roll_gain: f64,
    /// The same per rad/s of roll rate (s).
    pub roll_rate_gain_s: f64,
    /// Bound on either correction's rotation (rad).
    pub max_rad: f64,
    /// The correction acts only while the rods push at least this much in all (N, the last
    /// tick's PD efforts): with no weight on the feet (the robot hanging on its rig, lifted)
    /// there is nothing to balance and the tips are not on anything.
    pub min_rod_load_n: f64,
}

#[derive(Debug, Error, PartialEq)]
#[error("stand balance `{key}`: {value} {problem}")]
pub struct BalanceError {
    pub key: &'static str,
    pub value: f64,
    pub problem: &'static str,
}

/// The body's forward lean over its feet (rad): the angle from the midpoint of the two feet
/// to the body point B, in the world's vertical plane, positive when B is ahead (falling
/// forward). `feet` in the paper frame (B origin, Z down), `pitch_rad` the body's (nose down
/// positive). With both legs straight under the body it is the pitch; in a split stance or
/// with the hips bent it is what an ankle must act on, where the pitch is not.
pub fn sagittal_lean_rad(feet: &FootPlacement, pitch_rad: f64) -> f64 {
    let (x, z) = (0.5 * (feet.x_m.left + feet.x_m.right), 0.5 * (feet.z_m.left + feet.z_m.right));
    let (s, c) = pitch_rad.sin_cos();
    // The support's midpoint from B in world axes (forward, down).
    let (forward, down) = (x * c - z * s, x * s + z * c);
    (-forward).atan2(down)
}

impl StandBalance {
    pub const OFF: Self = Self { pitch_gain: 0.0, pitch_rate_gain_s: 0.0, roll_gain: 0.0, roll_rate_gain_s: 0.0, max_rad: 0.0, min_rod_load_n: 0.0 };

    pub fn validate(&self) -> Result<(), BalanceError> {
        let gains = [
            ("pitch_gain", self.pitch_gain, 20.0),
            ("pitch_rate_gain_s", self.pitch_rate_gain_s, 2.0),
            ("roll_gain", self.roll_gain, 20.0),
            ("roll_rate_gain_s", self.roll_rate_gain_s, 2.0),
            ("max_rad", self.max_rad, 0.5),
            ("min_rod_load_n", self.min_rod_load_n, 1e4),
        ];
        for (key, value, max) in gains {
            if !(value.is_finite() && value >= 0.0) {
                return Err(BalanceError { key, value, problem: "must be finite and not negative" });
            }
            if value > max {
                return Err(BalanceError {
                    key,
                    value,
                    problem: "is beyond what a stand needs (pitch/roll gain ≤ 20, rate gain ≤ 2 s, max_rad ≤ 0.5, min_rod_load_n ≤ 1e4)",
                });
            }
        }
        Ok(())
    }

    fn rotation(gain: f64, rate_gain_s: f64, angle_rad: f64, rate_radps: f64, max_rad: f64) -> f64 {
        let u = gain * angle_rad + rate_gain_s * rate_radps;
        // A NaN reading corrects nothing (pd faults on it separately).
        if u.is_finite() { u.clamp(-max_rad, max_rad) } else { 0.0 }
    }

    /// Adds the correction for body roll and forward lean `roll_lean_rad` ([`sagittal_lean_rad`])
    /// and body rates `roll_pitch_rate_radps` (gyro x, y) to `targets`' rods; `rod_spacing_m` between a foot's tips, `foot_spacing_m`
    /// between the two feet.
    pub fn correct(&self, targets: &mut LowerBodyJoints, roll_lean_rad: [f64; 2], roll_pitch_rate_radps: [f64; 2], rod_spacing_m: f64, foot_spacing_m: f64) {
        let pitch = Self::rotation(self.pitch_gain, self.pitch_rate_gain_s, roll_lean_rad[1], roll_pitch_rate_radps[1], self.max_rad);
        let roll = Self::rotation(self.roll_gain, self.roll_rate_gain_s, roll_lean_rad[0], roll_pitch_rate_radps[0], self.max_rad);
        // Leaning forward (lean > 0): front longer. Leaning right (roll > 0): right leg longer.
        let front_back = 0.5 * rod_spacing_m * pitch.tan();
        for side in Side::BOTH {
            let leg = -side.sign() * 0.5 * foot_spacing_m * roll.tan();
            targets.rod_front_m[side] += leg + front_back;
            targets.rod_back_m[side] += leg - front_back;
        }
    }
}

/// Standard gravity (m/s²).
const GRAVITY_MPS2: f64 = 9.81;

/// The capture point of a standing body, relative to the midpoint of its feet (m; forward,
/// right): where it would have to step to come to rest, for a linear inverted pendulum of
/// B's height over the feet, `ξ = h·tan θ + h·θ̇/ω` with `ω = √(g/h)`. `roll_lean_rad` as
/// [`StandBalance::correct`] takes them (roll positive leaning right, lean positive
/// forward), `roll_pitch_rate_radps` the gyro's x, y; the legs still, as they are standing.
pub fn capture_point_m(feet: &FootPlacement, roll_lean_rad: [f64; 2], roll_pitch_rate_radps: [f64; 2]) -> [f64; 2] {
    let h = 0.5 * (feet.z_m.left + feet.z_m.right);
    if !(h > 0.0) {
        return [f64::NAN; 2];
    }
    let omega = (GRAVITY_MPS2 / h).sqrt();
    let [roll, lean] = roll_lean_rad;
    let [roll_rate, pitch_rate] = roll_pitch_rate_radps;
    [h * lean.tan() + h * pitch_rate / omega, h * roll.tan() + h * roll_rate / omega]
}

/// Standing, pushed beyond the feet: step to catch the body (pd.yaml `catch_step`).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CatchStep {
    pub enabled: bool,
    /// A capture point ([`capture_point_m`]) this far ahead or behind the feet's midpoint
    /// steps (m): the stand's ankle strategy cannot bring it back from beyond its tips.
    pub beyond_forward_m: f64,
    /// The same sideways (m).
    pub beyond_sideways_m: f64,
    /// How long gait steps at a zero command before the stop that stands it again (s).
    pub stepping_s: f64,
}

impl CatchStep {
    /// Off (the bounds valid, unused).
    pub const OFF: Self = Self { enabled: false, beyond_forward_m: 0.05, beyond_sideways_m: 0.12, stepping_s: 0.25 };

    pub fn validate(&self) -> Result<(), BalanceError> {
        for (key, value, max) in
            [("beyond_forward_m", self.beyond_forward_m, 0.5), ("beyond_sideways_m", self.beyond_sideways_m, 0.5), ("stepping_s", self.stepping_s, 10.0)]
        {
            if !(value.is_finite() && value > 0.0 && value <= max) {
                return Err(BalanceError { key, value, problem: "must be finite, > 0 and at most 0.5 m (beyond_*) or 10 s (stepping_s)" });
            }
        }
        Ok(())
    }

    /// Whether a capture point `capture_m` (forward, right) calls for a step.
    pub fn triggered(&self, capture_m: [f64; 2]) -> bool {
        self.enabled && (capture_m[0].abs() > self.beyond_forward_m || capture_m[1].abs() > self.beyond_sideways_m)
    }
}
