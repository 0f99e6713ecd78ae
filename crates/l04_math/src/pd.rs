//! The joint PD law (paper section 4.1): `τ = kp·(q* − q) + kd·(0 − q̇)`, clamped to the
//! actuator's effort limit. Units follow the joint: rotary N·m with kp in N·m/rad and kd in
//! N·m·s/rad; rods N with kp in N/m and kd in N·s/m.
//!
//! The optional torque-aware target clamp (as LimX's deploy stack does) first limits the
//! target to the band in which the PD torque is feasible,
//! `q* ∈ [q + (kd·q̇ − τ_max)/kp, q + (kd·q̇ + τ_max)/kp]`, so that a far target does not
//! saturate the motor (the position error, not the clamp, then shapes the motion).

use serde::{Deserialize, Serialize};

use crate::range::Interval;

/// PD gains of one joint.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdGains {
    pub kp: f64,
    pub kd: f64,
}

impl PdGains {
    /// Damping only: what a joint gets in passive/damping mode.
    pub const fn damping(kd: f64) -> Self {
        Self { kp: 0.0, kd }
    }
}

/// The limits the PD stage enforces on one joint.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdLimits {
    /// Allowed target positions (rad or m).
    pub position: Interval,
    /// Largest |effort| (N·m or N).
    pub effort: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetClamp {
    /// Clamp the target to the joint's position limits only.
    #[default]
    PositionOnly,
    /// Also to the band in which the PD torque stays inside the effort limit.
    TorqueFeasible,
}

/// Outcome of one joint's PD evaluation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PdOutput {
    pub effort: f64,
    /// The target actually used (after clamping); the measured position when the input was
    /// invalid and only damping was applied.
    pub target: f64,
    /// The PD effort for the (position-clamped) target exceeded the limit: the effort was
    /// clamped, or with [`TargetClamp::TorqueFeasible`] the target was pulled in.
    pub saturated: bool,
    /// A non-finite input: no position term was applied (damping only, or zero effort
    /// when the velocity itself is not finite).
    pub invalid_input: bool,
}

/// One joint's PD law. Pure: no state, no allocation. Never returns a non-finite effort.
#[inline]
pub fn pd_effort(target: f64, q: f64, qdot: f64, gains: PdGains, limits: PdLimits, clamp: TargetClamp) -> PdOutput {
    if !qdot.is_finite() {
        return PdOutput { effort: 0.0, target: q, saturated: false, invalid_input: true };
    }
    if !(q.is_finite() && target.is_finite()) {
        let effort = (-gains.kd * qdot).clamp(-limits.effort, limits.effort);
        return PdOutput { effort, target: q, saturated: false, invalid_input: true };
    }
    let (mut target, _) = limits.position.clamp(target);
    let wanted = gains.kp * (target - q) - gains.kd * qdot;
    let saturated = wanted.abs() > limits.effort;
    if clamp == TargetClamp::TorqueFeasible && gains.kp > 0.0 {
        let lo = q + (gains.kd * qdot - limits.effort) / gains.kp;
        let hi = q + (gains.kd * qdot + limits.effort) / gains.kp;
        target = target.clamp(lo.min(hi), hi.max(lo));
    }
    let effort = (gains.kp * (target - q) - gains.kd * qdot).clamp(-limits.effort, limits.effort);
    PdOutput { effort, target, saturated, invalid_input: false }
}

/// Gain scales above this are refused (pd's live scales, the bridge's check of a driver
/// setpoint): a typo must not double the stiffness of a real robot.
pub const MAX_GAIN_SCALE: f64 = 1.5;

/// The PD a motor driver closes itself on its latest setpoint (`params/hardware.yaml`
/// `driver_pd`): the shared law on the driver's own fresh reading, plus the feed-forward
/// effort, clamped. A bus delay then delays the setpoint, not the feedback.
#[inline]
pub fn driver_effort(feedforward: f64, target: f64, q: f64, qdot: f64, gains: PdGains, limits: PdLimits) -> f64 {
    let pd = pd_effort(target, q, qdot, gains, limits, TargetClamp::PositionOnly).effort;
    if feedforward.is_finite() { (pd + feedforward).clamp(-limits.effort, limits.effort) } else { pd }
}

/// What one [`JointPd::efforts`] call did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PdStats {
    pub saturated: usize,
    /// Joints with a non-finite target, position or velocity (damped, never driven).
    pub invalid: usize,
}

#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
#[error("PD over {joints} joints got {targets} targets, {q} positions, {qdot} velocities and {out} outputs")]
pub struct PdLengthError {
    pub joints: usize,
    pub targets: usize,
    pub q: usize,
    pub qdot: usize,
    pub out: usize,
}

/// The PD law over all joints, with gains and limits fixed at configure time.
#[derive(Clone, Debug)]
pub struct JointPd {
    gains: Vec<PdGains>,
    limits: Vec<PdLimits>,
    clamp: TargetClamp,
}

impl JointPd {
    /// `gains` and `limits` in canonical joint order (their lengths must match).
    pub fn new(gains: Vec<PdGains>, limits: Vec<PdLimits>, clamp: TargetClamp) -> Self {
        assert_eq!(gains.len(), limits.len(), "one gain and one limit per joint");
        Self { gains, limits, clamp }
    }

    pub fn len(&self) -> usize {
        self.gains.len()
    }

    pub fn is_empty(&self) -> bool {
        self.gains.is_empty()
    }

    pub fn gains(&self) -> &[PdGains] {
        &self.gains
    }

    /// Efforts for every joint into `out`. No allocation. Vectors of the wrong length are
    /// refused (and `out` zeroed where it exists) rather than indexed out of bounds.
    pub fn efforts(&self, targets: &[f64], q: &[f64], qdot: &[f64], out: &mut [f64]) -> Result<PdStats, PdLengthError> {
        let n = self.gains.len();
        if targets.len() != n || q.len() != n || qdot.len() != n || out.len() != n {
            out.fill(0.0);
            return Err(PdLengthError { joints: n, targets: targets.len(), q: q.len(), qdot: qdot.len(), out: out.len() });
        }
        let mut stats = PdStats::default();
        for i in 0..n {
            let o = pd_effort(targets[i], q[i], qdot[i], self.gains[i], self.limits[i], self.clamp);
            out[i] = o.effort;
            stats.saturated += usize::from(o.saturated);
            stats.invalid += usize::from(o.invalid_input);
        }
        Ok(stats)
    }
}

/// Smooth 0 → 1 ramp over `duration_s` (cubic smoothstep: zero velocity at both ends, so a
/// stand-up ramp from the measured pose starts and ends without a torque jump). Clamped
/// outside `[0, duration_s]`; a non-positive duration is an immediate step.
pub fn smooth_ramp(elapsed_s: f64, duration_s: f64) -> f64 {
    if !(duration_s > 0.0) {
        return 1.0;
    }
    let s = (elapsed_s / duration_s).clamp(0.0, 1.0);
    if s.is_nan() { 0.0 } else { s * s * (3.0 - 2.0 * s) }
}
