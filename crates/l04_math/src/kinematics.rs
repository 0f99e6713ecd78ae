//! Virtual-leg kinematics of the L04 (paper section 3, Fig. 3).
//!
//! # Chain (one per leg, σ = +1 left, −1 right)
//! ```text
//! body origin B (the paper's COM point)
//!   └─ O = B − 0.17 m·ẑ          hip yaw ψ about ẑ through O   (split pair: ψ_L = ψ_R = ψ)
//!        └─ A = O + σ·a·ŷ         hip roll φ about x̂ through A (split pair: φ_L = φ_R = φ)
//!             └─ C = A + σ·c·ŷ − b·ẑ   hip pitch θ about ŷ through C
//!                  └─ rods along −ẑ of the pitch frame, at x = +d/2 (front) and −d/2 (back),
//!                     lengths l_f and l_b measured from C to each rod tip.
//! ```
//! The **virtual leg** runs from C to the foot point **F**, the midpoint of the two rod tips:
//! its length is `l = (l_f + l_b)/2`, and the **virtual ankle** angle is
//! `α = atan((l_f − l_b)/d)` (front rod longer → toe down → α > 0).
//! The foot pitch in the body frame is `θ + α`; the IK keeps it at 0 (foot parallel to the
//! ground), so `l_f = l − (d/2)·tan θ` and `l_b = l + (d/2)·tan θ`.
//!
//! # Frames and signs
//! * Joint angles follow the right-hand rule about the axes of ROS's FLU body frame
//!   (x forward, y left, z up), the frame MuJoCo and `sensor_msgs` use: ψ > 0 turns the legs
//!   to the left, φ > 0 moves the feet to +y, θ > 0 swings the foot backwards (−x).
//! * Foot positions at this crate's interface are in the **paper frame** (section 3):
//!   origin at the body point B (the COM), X forward, Y left, **Z down**. That is the frame
//!   of the policy's action and of the feedforward's `z_max`/`z_min`; internally we work in
//!   FLU with origin O and convert in [`VirtualLegModel::to_paper`]/[`VirtualLegModel::from_paper`] only.
//!
//! # Inverse kinematics
//! Five positional targets (x_L, x_R, shared y, z_L, z_R) plus the shared yaw ψ fix the five
//! remaining unknowns (φ, θ_L, l_L, θ_R, l_R). The shared lateral target `y` is the lateral
//! position of the midpoint of the two feet, `(y_L + y_R)/2`.
//!
//! The coupled unknown is the shared roll φ. Writing the roll-frame equations for a given φ,
//! with z′ the FLU height of F relative to O (negative) and `h = b + l·cos θ`:
//! ```text
//! z′      = σc·sin φ − h·cos φ            ⇒ h(φ) = (σc·sin φ − z′)/cos φ
//! y_hip   = σa + σc·cos φ + h·sin φ        (lateral in the yaw frame)
//! x_body  = cos ψ·x_hip − sin ψ·y_hip      ⇒ x_hip = (x_body + sin ψ·y_hip)/cos ψ
//! y_body  = tan ψ·x_body + y_hip / cos ψ
//! ```
//! Summing the two legs, the σ terms cancel and `y_hip,L + y_hip,R = −(z′_L + z′_R)·tan φ`, so
//! the residual of the shared-y equation is linear in tan φ and the Newton iteration the
//! paper uses on this unknown converges in one step from any start: we take that step in
//! closed form, `tan φ = (ȳ − tan ψ·x̄)·cos ψ / (−z̄′)`. The rest is closed form too:
//! `θ = atan2(−x_hip, h − b)`, `l = hypot(x_hip, h − b)`, then the rods from the flat-foot rule.
//!
//! Targets outside the workspace are projected onto it joint by joint (yaw, roll, then per
//! leg the pitch ray and the length interval, which together are the nearest point in that
//! leg's plane) and the answer says what was clamped and which foot positions it reaches.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::range::Interval;
use crate::side::{PerSide, Side};

/// Fixed lengths of the hip linkage and the legs (paper Fig. 3), in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LegGeometry {
    /// Vertical distance from the body point B (the paper's COM) down to O.
    pub com_to_o_m: f64,
    /// `a`: horizontal (lateral) distance O → A (roll axis).
    pub hip_a_m: f64,
    /// `b`: vertical distance A → C (pitch axis).
    pub hip_b_m: f64,
    /// `c`: horizontal (lateral) distance A → C.
    pub hip_c_m: f64,
    /// `d`: spacing of the front and back rods along the leg's x axis.
    pub rod_spacing_m: f64,
}

impl LegGeometry {
    /// Lateral distance of each foot from the midline at zero hip roll (`a + c`): the lever a
    /// yaw rate acts on.
    pub fn foot_lateral_offset_m(&self) -> f64 {
        self.hip_a_m + self.hip_c_m
    }
}

/// Joint-space limits the IK respects (a subset of the full joint limits in `params/`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LegLimits {
    pub hip_yaw_rad: Interval,
    pub hip_roll_rad: Interval,
    pub hip_pitch_rad: Interval,
    /// Stroke of each rod, C to tip.
    pub rod_m: Interval,
    /// Allowed virtual-leg length `l`.
    pub leg_length_m: Interval,
}

/// The lower-body joints with their meaning (canonical joint values, split pairs as one).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LowerBodyJoints {
    pub hip_yaw_rad: f64,
    pub hip_roll_rad: f64,
    pub hip_pitch_rad: PerSide<f64>,
    pub rod_front_m: PerSide<f64>,
    pub rod_back_m: PerSide<f64>,
}

impl LowerBodyJoints {
    /// Number of lower-body canonical joints.
    pub const COUNT: usize = LowerJoint::ALL.len();

    pub fn get(&self, joint: LowerJoint) -> f64 {
        match joint {
            LowerJoint::HipYaw => self.hip_yaw_rad,
            LowerJoint::HipRoll => self.hip_roll_rad,
            LowerJoint::HipPitchL => self.hip_pitch_rad.left,
            LowerJoint::HipPitchR => self.hip_pitch_rad.right,
            LowerJoint::RodFrontL => self.rod_front_m.left,
            LowerJoint::RodBackL => self.rod_back_m.left,
            LowerJoint::RodFrontR => self.rod_front_m.right,
            LowerJoint::RodBackR => self.rod_back_m.right,
        }
    }

    pub fn set(&mut self, joint: LowerJoint, value: f64) {
        *match joint {
            LowerJoint::HipYaw => &mut self.hip_yaw_rad,
            LowerJoint::HipRoll => &mut self.hip_roll_rad,
            LowerJoint::HipPitchL => &mut self.hip_pitch_rad.left,
            LowerJoint::HipPitchR => &mut self.hip_pitch_rad.right,
            LowerJoint::RodFrontL => &mut self.rod_front_m.left,
            LowerJoint::RodBackL => &mut self.rod_back_m.left,
            LowerJoint::RodFrontR => &mut self.rod_front_m.right,
            LowerJoint::RodBackR => &mut self.rod_back_m.right,
        } = value;
    }

    /// Values in [`LowerJoint::ALL`] order.
    pub fn to_array(&self) -> [f64; Self::COUNT] {
        LowerJoint::ALL.map(|j| self.get(j))
    }

    pub fn from_array(values: [f64; Self::COUNT]) -> Self {
        let mut joints = Self::default();
        for (joint, value) in LowerJoint::ALL.into_iter().zip(values) {
            joints.set(joint, value);
        }
        joints
    }

    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

/// The role of each lower-body joint. The *order* of joints on the wire is data
/// (`params/robot.yaml: joint_order`); these roles are resolved to indices by name once.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LowerJoint {
    HipYaw,
    HipRoll,
    HipPitchL,
    HipPitchR,
    RodFrontL,
    RodBackL,
    RodFrontR,
    RodBackR,
}

impl LowerJoint {
    pub const ALL: [LowerJoint; 8] = [
        LowerJoint::HipYaw,
        LowerJoint::HipRoll,
        LowerJoint::HipPitchL,
        LowerJoint::HipPitchR,
        LowerJoint::RodFrontL,
        LowerJoint::RodBackL,
        LowerJoint::RodFrontR,
        LowerJoint::RodBackR,
    ];

    /// The joint name this role has in `params/robot.yaml`.
    pub const fn name(self) -> &'static str {
        match self {
            LowerJoint::HipYaw => "hip_yaw",
            LowerJoint::HipRoll => "hip_roll",
            LowerJoint::HipPitchL => "hip_pitch_l",
            LowerJoint::HipPitchR => "hip_pitch_r",
            LowerJoint::RodFrontL => "rod_front_l",
            LowerJoint::RodBackL => "rod_back_l",
            LowerJoint::RodFrontR => "rod_front_r",
            LowerJoint::RodBackR => "rod_back_r",
        }
    }

    /// The (front, back) rod joints of one leg.
    pub const fn rods(side: Side) -> [LowerJoint; 2] {
        match side {
            Side::Left => [LowerJoint::RodFrontL, LowerJoint::RodBackL],
            Side::Right => [LowerJoint::RodFrontR, LowerJoint::RodBackR],
        }
    }

    /// The hip pitch joint of one leg.
    pub const fn hip_pitch(side: Side) -> LowerJoint {
        match side {
            Side::Left => LowerJoint::HipPitchL,
            Side::Right => LowerJoint::HipPitchR,
        }
    }

    pub fn is_prismatic(self) -> bool {
        matches!(self, LowerJoint::RodFrontL | LowerJoint::RodBackL | LowerJoint::RodFrontR | LowerJoint::RodBackR)
    }
}

/// Foot placement of both legs in the paper frame (origin at the COM point, X forward,
/// Y left, Z down): the policy's action space and the feedforward's output. The same type
/// serves as an absolute target and as a residual added to one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FootPlacement {
    /// Forward position of each foot point F.
    pub x_m: PerSide<f64>,
    /// Shared lateral position: the midpoint of the two feet, `(y_L + y_R)/2`.
    pub y_m: f64,
    /// Depth of each foot point F below the COM point (Z down).
    pub z_m: PerSide<f64>,
    /// Shared hip yaw (steering) target; left = right on the split pair.
    pub yaw_rad: f64,
}

impl FootPlacement {
    /// The six values in action order: x_L, x_R, y, z_L, z_R, yaw.
    pub fn to_array(&self) -> [f64; 6] {
        [self.x_m.left, self.x_m.right, self.y_m, self.z_m.left, self.z_m.right, self.yaw_rad]
    }

    pub fn from_array(v: [f64; 6]) -> Self {
        Self { x_m: PerSide::new(v[0], v[1]), y_m: v[2], z_m: PerSide::new(v[3], v[4]), yaw_rad: v[5] }
    }

    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

impl std::ops::Add for FootPlacement {
    type Output = FootPlacement;
    fn add(self, rhs: FootPlacement) -> FootPlacement {
        let (a, b) = (self.to_array(), rhs.to_array());
        FootPlacement::from_array(std::array::from_fn(|i| a[i] + b[i]))
    }
}

/// Forward-kinematics result for one leg.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LegPose {
    /// Foot point F in the paper frame (COM origin, X forward, Y left, Z down).
    pub foot_m: [f64; 3],
    /// Foot pitch in the body frame, `θ + α` (toe down positive).
    pub foot_pitch_rad: f64,
    /// Virtual-leg length `l = (l_f + l_b)/2`.
    pub leg_length_m: f64,
    /// Virtual ankle angle `α = atan((l_f − l_b)/d)`.
    pub ankle_rad: f64,
}

/// Which parts of an IK answer were clamped to the workspace.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct IkClamps {
    pub yaw: bool,
    pub roll: bool,
    /// The mean foot height was at or above the hip line (no roll could be solved for).
    pub height: bool,
    pub pitch: PerSide<bool>,
    pub length: PerSide<bool>,
}

impl IkClamps {
    pub fn any(&self) -> bool {
        self.yaw || self.roll || self.height || self.pitch.left || self.pitch.right || self.length.left || self.length.right
    }
}

/// An IK answer: joints that are always inside the limits, what was clamped, and the foot
/// placement those joints really reach (equal to the target when nothing was clamped).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct IkSolution {
    pub joints: LowerBodyJoints,
    pub clamped: IkClamps,
    pub reached: FootPlacement,
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum IkError {
    #[error("foot placement has a non-finite value ({0:?}); refusing to solve")]
    NonFinite([f64; 6]),
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum GeometryError {
    #[error("{name} = {value} must be finite and positive")]
    NotPositive { name: &'static str, value: f64 },
    #[error("{name} = [{min}, {max}] is not a valid interval")]
    BadInterval { name: &'static str, min: f64, max: f64 },
    #[error(
        "at the hip pitch limit {pitch_rad} rad the rods ({rod_min}..{rod_max} m) cannot keep the \
         foot flat at any virtual-leg length inside {leg_min}..{leg_max} m"
    )]
    PitchRangeTooWide { pitch_rad: f64, rod_min: f64, rod_max: f64, leg_min: f64, leg_max: f64 },
}

/// Smallest depth of the mean foot height below the hip line the roll solve divides by.
const MIN_DEPTH_M: f64 = 1e-3;
/// Targets are first bounded to this box (m, rad), far outside any leg's reach.
const MAX_TARGET_M: f64 = 1e3;

/// The virtual-leg model: geometry plus the limits the IK clamps to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VirtualLegModel {
    geometry: LegGeometry,
    limits: LegLimits,
}

impl VirtualLegModel {
    /// Checks the geometry and limits once, so that FK/IK never meet a degenerate case.
    pub fn new(geometry: LegGeometry, limits: LegLimits) -> Result<Self, GeometryError> {
        let positive = [
            ("geometry.com_to_o_m", geometry.com_to_o_m),
            ("geometry.hip_a_m", geometry.hip_a_m),
            ("geometry.hip_b_m", geometry.hip_b_m),
            ("geometry.hip_c_m", geometry.hip_c_m),
            ("geometry.rod_spacing_m", geometry.rod_spacing_m),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(GeometryError::NotPositive { name, value });
            }
        }
        let intervals = [
            ("hip_yaw limits", limits.hip_yaw_rad),
            ("hip_roll limits", limits.hip_roll_rad),
            ("hip_pitch limits", limits.hip_pitch_rad),
            ("rod limits", limits.rod_m),
            ("virtual leg length", limits.leg_length_m),
        ];
        for (name, iv) in intervals {
            // Angles must stay well inside ±π/2 so every cos in the chain is positive.
            let angle_ok = !name.starts_with("hip") || (iv.min > -1.4 && iv.max < 1.4);
            if !iv.is_valid() || !angle_ok {
                return Err(GeometryError::BadInterval { name, min: iv.min, max: iv.max });
            }
        }
        let model = Self { geometry, limits };
        for pitch in [limits.hip_pitch_rad.min, limits.hip_pitch_rad.max] {
            let band = model.length_band(pitch);
            if !band.is_valid() {
                return Err(GeometryError::PitchRangeTooWide {
                    pitch_rad: pitch,
                    rod_min: limits.rod_m.min,
                    rod_max: limits.rod_m.max,
                    leg_min: limits.leg_length_m.min,
                    leg_max: limits.leg_length_m.max,
                });
            }
        }
        Ok(model)
    }

    pub fn geometry(&self) -> &LegGeometry {
        &self.geometry
    }

    pub fn limits(&self) -> &LegLimits {
        &self.limits
    }

    /// Virtual-leg lengths that keep both rods in stroke with a flat foot at hip pitch θ.
    fn length_band(&self, pitch_rad: f64) -> Interval {
        let half_diff = 0.5 * self.geometry.rod_spacing_m * pitch_rad.tan().abs();
        Interval::new(self.limits.leg_length_m.min.max(self.limits.rod_m.min + half_diff), self.limits.leg_length_m.max.min(self.limits.rod_m.max - half_diff))
    }

    /// A random flat-foot pose strictly inside every limit (each bound shrunk by
    /// `margin`): for workspace sweeps in tests and random initial poses in training.
    pub fn sample_flat_foot_joints(&self, rng: &mut crate::SeededRng, margin: f64) -> LowerBodyJoints {
        let shrink = |iv: Interval| Interval::new(iv.min + margin, iv.max - margin);
        let lim = &self.limits;
        let mut joints = LowerBodyJoints {
            hip_yaw_rad: rng.in_interval(shrink(lim.hip_yaw_rad)),
            hip_roll_rad: rng.in_interval(shrink(lim.hip_roll_rad)),
            ..Default::default()
        };
        for side in Side::BOTH {
            let pitch = rng.in_interval(shrink(lim.hip_pitch_rad));
            let length = rng.in_interval(shrink(self.length_band(pitch)));
            let (front, back) = self.flat_foot_rods(length, pitch);
            joints.hip_pitch_rad[side] = pitch;
            joints.rod_front_m[side] = front;
            joints.rod_back_m[side] = back;
        }
        joints
    }

    /// Rod lengths (front, back) that give virtual-leg length `l` and a flat foot at pitch θ.
    #[inline]
    pub fn flat_foot_rods(&self, leg_length_m: f64, pitch_rad: f64) -> (f64, f64) {
        let half_diff = 0.5 * self.geometry.rod_spacing_m * pitch_rad.tan();
        (leg_length_m - half_diff, leg_length_m + half_diff)
    }

    /// Foot point F of one leg in FLU coordinates with origin O.
    #[inline]
    fn foot_flu_from_o(&self, side: Side, yaw: f64, roll: f64, pitch: f64, length: f64) -> Vector3<f64> {
        let g = &self.geometry;
        let s = side.sign();
        let (sp, cp) = pitch.sin_cos();
        let (sr, cr) = roll.sin_cos();
        let (sy, cy) = yaw.sin_cos();
        // F − A in the roll frame, then rotated by the roll about x̂ through A.
        let (rx, ry, rz) = (-length * sp, s * g.hip_c_m, -(g.hip_b_m + length * cp));
        let hip_y = s * g.hip_a_m + ry * cr - rz * sr;
        let hip_z = ry * sr + rz * cr;
        Vector3::new(cy * rx - sy * hip_y, sy * rx + cy * hip_y, hip_z)
    }

    /// Converts an FLU point relative to O into the paper frame (COM origin, Z down).
    #[inline]
    pub fn to_paper(&self, flu_from_o: Vector3<f64>) -> [f64; 3] {
        [flu_from_o.x, flu_from_o.y, self.geometry.com_to_o_m - flu_from_o.z]
    }

    /// Converts a paper-frame point (COM origin, Z down) into FLU relative to O.
    #[inline]
    pub fn from_paper(&self, paper: [f64; 3]) -> Vector3<f64> {
        Vector3::new(paper[0], paper[1], self.geometry.com_to_o_m - paper[2])
    }

    /// Forward kinematics: joints → foot point F and foot pitch of each leg.
    pub fn forward(&self, joints: &LowerBodyJoints) -> PerSide<LegPose> {
        PerSide::from_fn(|side| {
            let (front, back) = (joints.rod_front_m[side], joints.rod_back_m[side]);
            let length = 0.5 * (front + back);
            let pitch = joints.hip_pitch_rad[side];
            let ankle = ((front - back) / self.geometry.rod_spacing_m).atan();
            let foot = self.foot_flu_from_o(side, joints.hip_yaw_rad, joints.hip_roll_rad, pitch, length);
            LegPose { foot_m: self.to_paper(foot), foot_pitch_rad: pitch + ankle, leg_length_m: length, ankle_rad: ankle }
        })
    }

    /// Forward kinematics expressed as the action-space placement the IK takes.
    pub fn forward_placement(&self, joints: &LowerBodyJoints) -> FootPlacement {
        let legs = self.forward(joints);
        FootPlacement {
            x_m: legs.map(|l| l.foot_m[0]),
            y_m: 0.5 * (legs.left.foot_m[1] + legs.right.foot_m[1]),
            z_m: legs.map(|l| l.foot_m[2]),
            yaw_rad: joints.hip_yaw_rad,
        }
    }

    /// The lateral distance between the two foot points with both feet on flat ground, the
    /// legs straight below their pitch axes (θ = 0), at hip roll φ and body roll ρ (about x,
    /// world frame): the right leg at `right_length_m`, the left leg's length solved so both
    /// feet touch the same plane. `None` when either leg would leave its length band.
    ///
    /// Why it matters: the split pairs keep the legs parallel (one roll, one yaw for both),
    /// so a foot can only land at this distance from the other one, and walking sideways
    /// without slip is the change of this width from one touch-down to the next.
    pub fn ground_stance_width_m(&self, hip_roll_rad: f64, body_roll_rad: f64, right_length_m: f64) -> Option<f64> {
        let (s, c) = body_roll_rad.sin_cos();
        let foot = |side, length| {
            let v = self.foot_flu_from_o(side, 0.0, hip_roll_rad, 0.0, length);
            Vector3::new(v.x, c * v.y - s * v.z, s * v.y + c * v.z)
        };
        let right = foot(Side::Right, right_length_m);
        // A foot's height is linear in its leg's length (the leg is a straight ray from C).
        let (l0, l1) = (right_length_m, right_length_m + 0.1);
        let (z0, z1) = (foot(Side::Left, l0).z, foot(Side::Left, l1).z);
        let left_length = l0 + (right.z - z0) * (l1 - l0) / (z1 - z0);
        let band = self.length_band(0.0);
        (band.contains(left_length) && band.contains(right_length_m)).then(|| foot(Side::Left, left_length).y - right.y)
    }

    /// The smallest and largest [`Self::ground_stance_width_m`] over the hip roll's limits
    /// and body roll within ±`body_roll_max_rad` (`steps` grid points per axis), the right
    /// leg at the middle of its length band. `None` if no grid point stands.
    pub fn ground_stance_width_range_m(&self, body_roll_max_rad: f64, steps: usize) -> Option<Interval> {
        let steps = steps.max(2);
        let at = |iv: Interval, k: usize| iv.min + iv.width() * k as f64 / (steps - 1) as f64;
        let (roll, body) = (self.limits.hip_roll_rad, Interval::symmetric(body_roll_max_rad.abs()));
        let length = self.length_band(0.0).mid();
        let widths = (0..steps * steps).filter_map(|k| self.ground_stance_width_m(at(roll, k / steps), at(body, k % steps), length));
        widths.fold(None, |range: Option<Interval>, w| Some(range.map_or(Interval::new(w, w), |r| Interval::new(r.min.min(w), r.max.max(w)))))
    }

    /// Inverse kinematics with a flat foot; see the module docs for the derivation.
    /// Never returns joints outside the limits; never panics or yields NaN.
    pub fn inverse(&self, target: &FootPlacement) -> Result<IkSolution, IkError> {
        if !target.is_finite() {
            return Err(IkError::NonFinite(target.to_array()));
        }
        // Nothing within 1 km is more reachable than its projection onto this box, and the
        // box keeps every product below overflow (an absurd 1e308 target cannot become NaN).
        let bounded = FootPlacement::from_array(target.to_array().map(|v| v.clamp(-MAX_TARGET_M, MAX_TARGET_M)));
        let target = &bounded;
        let g = &self.geometry;
        let mut clamped = IkClamps::default();

        let (yaw, yaw_clamped) = self.limits.hip_yaw_rad.clamp(target.yaw_rad);
        clamped.yaw = yaw_clamped;
        let (sy, cy) = yaw.sin_cos();

        // FLU heights of F relative to O (negative below the hip line).
        let z_flu = target.z_m.map(|z| g.com_to_o_m - z);
        let mut depth = -0.5 * (z_flu.left + z_flu.right);
        if depth < MIN_DEPTH_M {
            depth = MIN_DEPTH_M;
            clamped.height = true;
        }
        let x_mean = 0.5 * (target.x_m.left + target.x_m.right);
        let tan_roll = (target.y_m - sy / cy * x_mean) * cy / depth;
        let (roll, roll_clamped) = self.limits.hip_roll_rad.clamp(tan_roll.atan());
        clamped.roll = roll_clamped;
        let (sr, cr) = roll.sin_cos();

        let mut joints = LowerBodyJoints { hip_yaw_rad: yaw, hip_roll_rad: roll, ..Default::default() };
        for side in Side::BOTH {
            let s = side.sign();
            let h = (s * g.hip_c_m * sr - z_flu[side]) / cr;
            let hip_y = s * g.hip_a_m + s * g.hip_c_m * cr + h * sr;
            let x_hip = (target.x_m[side] + sy * hip_y) / cy;
            let below_c = h - g.hip_b_m;
            let (pitch, length, pitch_clamped, length_clamped) = self.solve_leg_plane(x_hip, below_c);
            clamped.pitch[side] = pitch_clamped;
            clamped.length[side] = length_clamped;
            let (front, back) = self.flat_foot_rods(length, pitch);
            joints.hip_pitch_rad[side] = pitch;
            joints.rod_front_m[side] = front;
            joints.rod_back_m[side] = back;
        }
        Ok(IkSolution { joints, clamped, reached: self.forward_placement(&joints) })
    }

    /// Polar coordinates (θ, l) of F around C in the leg's plane, projected onto the
    /// reachable sector: beyond a pitch limit the point is projected onto that limit's ray.
    #[inline]
    fn solve_leg_plane(&self, x_hip: f64, below_c: f64) -> (f64, f64, bool, bool) {
        let radius = x_hip.hypot(below_c);
        let raw_pitch = (-x_hip).atan2(below_c);
        let (pitch, pitch_clamped) = self.limits.hip_pitch_rad.clamp(raw_pitch);
        let along_ray = if pitch_clamped { radius * (raw_pitch - pitch).cos() } else { radius };
        let (length, length_clamped) = self.length_band(pitch).clamp(along_ray);
        (pitch, length, pitch_clamped, length_clamped)
    }
}
