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
    /// The target actually used (after clamping).
    pub target: f64,
    /// The unclamped PD effort exceeded the limit.
    pub saturated: bool,
}

/// One joint's PD law. Pure: no state, no allocation.
#[inline]
pub fn pd_effort(target: f64, q: f64, qdot: f64, gains: PdGains, limits: PdLimits, clamp: TargetClamp) -> PdOutput {
    let (mut target, _) = limits.position.clamp(target);
    if clamp == TargetClamp::TorqueFeasible && gains.kp > 0.0 {
        let lo = q + (gains.kd * qdot - limits.effort) / gains.kp;
        let hi = q + (gains.kd * qdot + limits.effort) / gains.kp;
        target = target.clamp(lo.min(hi), hi.max(lo));
    }
    let raw = gains.kp * (target - q) - gains.kd * qdot;
    let effort = raw.clamp(-limits.effort, limits.effort);
    PdOutput { effort, target, saturated: effort != raw }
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

    /// Efforts for every joint into `out`; returns how many saturated. No allocation.
    pub fn efforts(&self, targets: &[f64], q: &[f64], qdot: &[f64], out: &mut [f64]) -> usize {
        let mut saturated = 0;
        for i in 0..self.gains.len() {
            let o = pd_effort(targets[i], q[i], qdot[i], self.gains[i], self.limits[i], self.clamp);
            out[i] = o.effort;
            saturated += usize::from(o.saturated);
        }
        saturated
    }
}
