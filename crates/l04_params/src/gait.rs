//! `params/gait.yaml`: control rates, feedforward gait, low-pass filter.

use std::path::Path;

use l04_math::{FeedforwardParams, FilterKind, LowPassDesign, Side};
use serde::Deserialize;

use crate::error::{ParamsError, Problems};
use crate::robot::Robot;

#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RatesSection {
    pub hardware_hz: u32,
    pub policy_hz: u32,
}

#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilterSection {
    pub kind: FilterKind,
    pub cutoff_hz: f64,
}

/// `gait:` as written in the file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaitParams {
    pub rates: RatesSection,
    pub feedforward: FeedforwardParams,
    pub filter: FilterSection,
}

/// The validated gait configuration.
#[derive(Clone, Debug)]
pub struct Gait {
    pub params: GaitParams,
    /// Hardware ticks per policy step (1000 Hz / 40 Hz = 25).
    pub decimation: u32,
    pub filter: LowPassDesign,
}

/// Samples per gait cycle in the reachability check.
const CYCLE_SAMPLES: usize = 1000;
/// How far the gait's stance depth may sit from the default stance (m).
const STANCE_TOLERANCE_M: f64 = 1e-3;

impl Gait {
    pub fn from_params(params: GaitParams, path: &Path) -> Result<Self, ParamsError> {
        let mut p = Problems::default();
        let r = params.rates;
        p.require(r.hardware_hz > 0, "rates.hardware_hz", "must be > 0");
        p.require(r.policy_hz > 0, "rates.policy_hz", "must be > 0");
        p.require(
            r.policy_hz > 0 && r.policy_hz <= r.hardware_hz && r.hardware_hz.is_multiple_of(r.policy_hz),
            "rates.policy_hz",
            format!("{} Hz must divide rates.hardware_hz = {} Hz (the policy runs every n-th tick)", r.policy_hz, r.hardware_hz),
        );
        if let Err(e) = params.feedforward.validate() {
            p.push(format!("feedforward.{}", feedforward_key(&e)), e.to_string());
        }
        let filter = LowPassDesign { kind: params.filter.kind, cutoff_hz: params.filter.cutoff_hz, sample_period_s: 1.0 / f64::from(r.hardware_hz.max(1)) };
        if let Err(e) = filter.validate() {
            p.push("filter.cutoff_hz", e.to_string());
        }
        p.into_result(path)?;
        let decimation = r.hardware_hz / r.policy_hz;
        Ok(Self { params, decimation, filter })
    }

    pub fn feedforward(&self) -> &FeedforwardParams {
        &self.params.feedforward
    }

    /// Cross-file checks: the gait's stance is the robot's default stance, and every
    /// feedforward placement of a cycle is inside the workspace (IK needs no clamp).
    pub fn check_against(&self, robot: &Robot, path: &Path) -> Result<(), ParamsError> {
        let mut p = Problems::default();
        let model = robot.leg_model();
        let stance = model.forward_placement(&robot.default_lower());
        let ff = self.feedforward();
        for side in Side::BOTH {
            let depth = stance.z_m[side];
            p.require(
                (depth - ff.z_max_m).abs() <= STANCE_TOLERANCE_M,
                "feedforward.z_max_m",
                format!("{} differs from the default stance's {side:?} foot depth {depth:.4} m (robot.yaml) by more than {STANCE_TOLERANCE_M} m", ff.z_max_m),
            );
        }
        if let Some(phase) = (0..CYCLE_SAMPLES).map(|k| k as f64 / CYCLE_SAMPLES as f64).find(|&phase| {
            let placement = ff.placement_at(phase);
            model.inverse(&placement).map(|ik| ik.clamped.any()).unwrap_or(true)
        }) {
            p.push(
                "feedforward",
                format!("the placement at phase {phase:.3} is outside the leg workspace (check z_min_m, sway_m, x_m against robot.yaml's geometry and joints' position_min/position_max)"),
            );
        }
        p.into_result(path)
    }
}

fn feedforward_key(e: &l04_math::FeedforwardError) -> &'static str {
    use l04_math::FeedforwardError as E;
    match e {
        E::Period(_) => "period_s",
        E::DoubleSupport(_) => "double_support_fraction",
        E::Heights { .. } => "z_min_m",
        E::Offsets(..) => "sway_m",
        E::SwayLead(..) => "sway_lead_fraction",
        E::StrideGain(..) => "stride_gain",
        E::Turn(..) => "turn_gain",
        E::TurnFade(..) => "turn_fade_mps",
    }
}
