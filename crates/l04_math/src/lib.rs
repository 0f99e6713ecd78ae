//! # l04_math — the PFRL math of the L04 biped
//!
//! Sections 3 and 4 of the paper (*prior feedforward + RL*), as plain data types with pure
//! functions: no I/O, no clocks, no allocation in the per-tick paths. Every node, the fake
//! hardware, the trainer and the tools call this crate; none re-implements any of it.
//!
//! | module | what |
//! |---|---|
//! | [`kinematics`] | virtual-leg FK and IK (flat foot, shared yaw and roll of the split pairs) |
//! | [`balance`] | standing balance: the rods as an ankle on the IMU's pitch and roll |
//! | [`command`] | `/cmd_vel` limits: finite, each component clamped; the yaw-rate trim while walking |
//! | [`feedforward`] | phase clock, foot-height sinusoid with double support, lateral sway, reset rule |
//! | [`filter`] | 4 Hz low-pass at 1 kHz: exact first order, or second-order Butterworth |
//! | [`hardware`] | motor order/sign/offset/gear and IMU mounting: hardware ↔ canonical |
//! | [`mirror`] | left-right mirror of joints, placements, actions and observations (the trainer's symmetry loss) |
//! | [`observation`] | the policy observation from a layout that is data (terms, scales, offsets, clips, history) |
//! | [`pd`] | `τ = kp (q* − q) − kd q̇` with effort clamp and optional torque-feasible target clamp |
//!
//! ## Conventions (stated once, used everywhere)
//! * **Units**: SI; names carry them (`_m`, `_rad`, `_s`, `_hz`). Rods are prismatic (m, N),
//!   everything else rotary (rad, N·m).
//! * **Joint angles**: right-hand rule about the axes of the FLU body frame (x forward, y left,
//!   z up; REP-103 and MuJoCo's convention).
//! * **Foot positions**: the paper frame — origin at the body point B (the paper's COM),
//!   X forward, Y left, **Z down** — so that `z_max`, `z_min` and the policy's action read as
//!   in the paper. O, the hip-yaw centre, is `com_to_o_m` (0.17 m) below B.
//! * **Split pairs**: hip yaw and hip roll are each one canonical joint whose value equals
//!   the left and the right member (`ψ_L = ψ_R`, `φ_L = φ_R`).

pub mod balance;
pub mod command;
pub mod feedforward;
pub mod filter;
pub mod hardware;
pub mod hash;
pub mod kinematics;
pub mod mirror;
pub mod observation;
pub mod pd;
pub mod range;
pub mod rng;
pub mod side;

pub use balance::{BalanceError, CatchStep, StandBalance, capture_point_m, sagittal_lean_rad};
pub use command::clamp_velocity_command;
pub use feedforward::{Feedforward, FeedforwardError, FeedforwardParams, FeedforwardSample, FirstSwing, GaitMode, TurnLatch};
pub use filter::{FilterError, FilterKind, LowPass, LowPassDesign};
pub use hardware::{
    ImuMount, ImuSample, MotorMap, MotorMapError, Readings, ReadingsMut, Setpoints, SetpointsMut, Transmission, roll_pitch, tilt_rad, unit_quaternion_wxyz,
    world_yaw_rate_radps,
};
pub use hash::fnv1a64;
pub use kinematics::{
    FootPlacement, GeometryError, IkClamps, IkError, IkSolution, LegGeometry, LegLimits, LegPose, LowerBodyJoints, LowerJoint, VirtualLegModel,
};
pub use mirror::{MirrorError, SignedPermutation};
pub use observation::{ACTION_SIZE, ObsTerm, ObservationBuilder, ObservationError, ObservationInputs, ObservationLayout, TermLayout};
pub use pd::{JointPd, MAX_GAIN_SCALE, PdGains, PdLengthError, PdLimits, PdOutput, PdStats, TargetClamp, driver_effort, pd_effort, smooth_ramp};
pub use range::Interval;
pub use rng::{Corruption, SeededRng};
pub use side::{PerSide, Side};
