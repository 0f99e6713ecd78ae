//! The feedforward gait prior (paper section 3): a phase clock driving per-leg foot height
//! and a shared lateral sway, with a double-support band.
//!
//! With the double-support fraction `D`, each leg swings for `s = (1 − D)/2` of the cycle:
//! the left leg on phase `[0, s)`, the right leg half a period later on `[0.5, 0.5 + s)`; both
//! feet are down for the remaining fraction `D`. Inside its swing window a leg follows the
//! raised sinusoid `w(t) = (1 − cos(2π t/s))/2` (0 at lift-off and touch-down with zero slope,
//! 1 at mid-swing), so position *and* velocity are continuous:
//! ```text
//! z_i(phase) = z_max − (z_max − z_min)·w(t_i)      (Z down: z_max = stance, z_min = apex)
//! y(phase)   = A_sway·(w(t_L) − w(t_R))            (feet shift towards the swing side, i.e.
//!                                                   the COM moves over the support foot, and
//!                                                   return to 0 in double support)
//! ```
//! The command's stride (`stride_gain`, 0 = the paper's prior, z and y only) moves each foot
//! along x as walking at the foot's speed `u` needs: back from `+A` to `−A` at `u` through
//! its stance (the foot stays on the ground while the COM passes over it), forward on a
//! half cosine through its swing, with `A = stride_gain · u · T_stance / 2`. The speed of a
//! foot is the forward command less the yaw rate times its lateral lever (turning = a
//! shorter stride inside the turn). The stride needs the command: gait adds it for the command
//! each policy action carries ([`FeedforwardParams::stride_at`]).
//!
//! The command's turn (`turn_gain`) is a ratchet on the hip-yaw motor. That one motor turns
//! both legs together, so a planted foot's heading is the body's plus the yaw angle and the
//! swing foot's is the same: without a foot twisting on the ground the body turns only as
//! far as the yaw range. Per step the yaw swings through `Δ = turn_gain · wz · T/2` (at most
//! `turn_max_rad`): against the turn through the first half of the single support, held,
//! and back on a half cosine through the double support. Measured (docs/training.md): in
//! single support the stance foot, carrying the whole weight, holds and the body turns with
//! the yaw; in double support the body turns back only about a third of that, the feet
//! twisting the rest, so the body keeps two thirds per step. The ratchet needs the command,
//! so gait adds it for the action's command, like the stride ([`FeedforwardParams::turn_at`]).
//!
//! In stand mode nothing moves: both feet at `z_max`, `y = 0`, the phase frozen. A stop
//! request takes effect at the next instant with both feet down, so a swing never snaps.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::kinematics::FootPlacement;
use crate::side::{PerSide, Side};

/// Which foot swings first when stepping starts (the paper's reset rule).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FirstSwing {
    Left,
    Right,
    /// Random, from a uniform sample the caller draws (seeded in training).
    Random,
    /// The foot on the side the command moves or turns to; left when the command is straight.
    FromCommand,
}

impl FirstSwing {
    /// Resolves the rule: `lateral_mps`/`yaw_rate_radps` are the velocity command (FLU:
    /// +y left, +yaw left), `uniform` a sample in `[0, 1)` used only by [`FirstSwing::Random`].
    pub fn resolve(self, lateral_mps: f64, yaw_rate_radps: f64, uniform: f64) -> Side {
        const DEADBAND: f64 = 1e-3;
        match self {
            FirstSwing::Left => Side::Left,
            FirstSwing::Right => Side::Right,
            FirstSwing::Random => {
                if uniform < 0.5 {
                    Side::Left
                } else {
                    Side::Right
                }
            }
            FirstSwing::FromCommand => {
                let lead = if lateral_mps.abs() > DEADBAND { lateral_mps } else { yaw_rate_radps };
                if lead < -DEADBAND { Side::Right } else { Side::Left }
            }
        }
    }
}

/// Shape of the feedforward gait; lengths in the paper frame (COM origin, Z down).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeedforwardParams {
    /// Gait cycle (one left and one right step).
    pub period_s: f64,
    /// Fraction of the cycle with both feet down, in `[0, 1)`.
    pub double_support_fraction: f64,
    /// Foot depth in stance (the largest Z).
    pub z_max_m: f64,
    /// Foot depth at the apex of a swing (the smallest Z).
    pub z_min_m: f64,
    /// Amplitude of the lateral sway of the feet relative to the COM.
    pub sway_m: f64,
    /// How far (cycle fraction) the sway leads the lift and outlasts the touch-down: the COM
    /// starts moving over the support foot this much before a foot leaves the ground. At
    /// most half the double-support fraction; 0 = the sway is in phase with the lift.
    pub sway_lead_fraction: f64,
    /// Forward offset of both feet.
    pub x_m: f64,
    /// Reset rule: which foot swings first.
    pub first_swing: FirstSwing,
    /// False: the clock runs (phase for the observation and the rewards' pattern) but the
    /// placement stays at the stance — the policy alone makes the robot step (the paper's
    /// baseline without the prior; a policy trained so must be deployed so).
    pub apply_prior: bool,
    /// Share of the kinematic stride the command asks for that the prior adds to x (0: the
    /// paper's prior, the policy must find the forward step itself; 1: the full stride).
    pub stride_gain: f64,
    /// The yaw ratchet's swing per step as a multiple of the commanded turn per step (0: no
    /// ratchet, the policy must find the turn itself). Absent = 0 and not written when 0, so
    /// the contract of a policy trained before the ratchet existed still reads "no ratchet".
    #[serde(default, skip_serializing_if = "is_zero")]
    pub turn_gain: f64,
    /// Largest swing of the ratchet per step (rad): commands beyond it turn no faster.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub turn_max_rad: f64,
    /// The ratchet fades out linearly as the forward command grows to this speed (m/s; 0:
    /// no fade): walking, the stride's differential turns the robot, and the ratchet on top
    /// of a forward stride fell ([`TurnLatch`]).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub turn_fade_mps: f64,
    /// Steps the forward command must stay below `turn_fade_mps` before the ratchet starts
    /// (0: at once): the body's forward momentum dies out first ([`TurnLatch`]).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub turn_settle_steps: u32,
}

/// Zero values stay out of the serialised shape (the model contract), so adding a term
/// that defaults to off leaves older contracts as they were.
fn is_zero<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum FeedforwardError {
    #[error("period_s = {0} must be finite and positive")]
    Period(f64),
    #[error("double_support_fraction = {0} must be in [0, 1)")]
    DoubleSupport(f64),
    #[error("z_min_m = {z_min} must be finite and not above z_max_m = {z_max} (Z points down: the apex is the smaller value)")]
    Heights { z_min: f64, z_max: f64 },
    #[error("stride_gain = {0} must be in [0, 2]")]
    StrideGain(f64),
    #[error("turn_gain = {0} must be in [0, 6] and turn_max_rad = {1} in [0, 0.8] (the hip-yaw range is ±0.4 rad)")]
    Turn(f64, f64),
    #[error("turn_fade_mps = {0} must be in [0, 1] and turn_settle_steps = {1} in [0, 20]")]
    TurnFade(f64, u32),
    #[error("sway_m = {0} and x_m = {1} must be finite")]
    Offsets(f64, f64),
    #[error("sway_lead_fraction = {0} must be in [0, double_support_fraction / 2] (double_support_fraction = {1})")]
    SwayLead(f64, f64),
}

impl FeedforwardParams {
    pub fn validate(&self) -> Result<(), FeedforwardError> {
        if !(self.period_s.is_finite() && self.period_s > 0.0) {
            return Err(FeedforwardError::Period(self.period_s));
        }
        if !(0.0..1.0).contains(&self.double_support_fraction) {
            return Err(FeedforwardError::DoubleSupport(self.double_support_fraction));
        }
        if !(self.z_min_m.is_finite() && self.z_max_m.is_finite() && self.z_min_m <= self.z_max_m) {
            return Err(FeedforwardError::Heights { z_min: self.z_min_m, z_max: self.z_max_m });
        }
        if !(self.sway_m.is_finite() && self.x_m.is_finite()) {
            return Err(FeedforwardError::Offsets(self.sway_m, self.x_m));
        }
        if !(0.0..=2.0).contains(&self.stride_gain) {
            return Err(FeedforwardError::StrideGain(self.stride_gain));
        }
        if !((0.0..=6.0).contains(&self.turn_gain) && (0.0..=0.8).contains(&self.turn_max_rad)) {
            return Err(FeedforwardError::Turn(self.turn_gain, self.turn_max_rad));
        }
        if !((0.0..=1.0).contains(&self.turn_fade_mps) && self.turn_settle_steps <= 20) {
            return Err(FeedforwardError::TurnFade(self.turn_fade_mps, self.turn_settle_steps));
        }
        if !(self.sway_lead_fraction >= 0.0 && self.sway_lead_fraction <= 0.5 * self.double_support_fraction) {
            return Err(FeedforwardError::SwayLead(self.sway_lead_fraction, self.double_support_fraction));
        }
        Ok(())
    }

    /// Fraction of the cycle one leg spends in swing.
    pub fn swing_fraction(&self) -> f64 {
        0.5 * (1.0 - self.double_support_fraction)
    }

    /// Time since the leg's swing window opened, as a cycle fraction in `[0, 1)`.
    fn since_swing_start(side: Side, phase: f64) -> f64 {
        let start = match side {
            Side::Left => 0.0,
            Side::Right => 0.5,
        };
        (phase - start).rem_euclid(1.0)
    }

    /// True while the leg is inside its swing window `[start, start + s)`.
    pub fn in_swing(&self, side: Side, phase: f64) -> bool {
        Self::since_swing_start(side, phase) < self.swing_fraction()
    }

    /// Swing weight `w ∈ [0, 1]` of a leg at cycle phase `phase ∈ [0, 1)`.
    pub fn swing_weight(&self, side: Side, phase: f64) -> f64 {
        let t = Self::since_swing_start(side, phase);
        let s = self.swing_fraction();
        if t < s { 0.5 * (1.0 - (std::f64::consts::TAU * t / s).cos()) } else { 0.0 }
    }

    /// Sway weight of a leg in `[0, 1]`: the raised cosine of its swing window widened by
    /// the lead on both sides (equal to [`swing_weight`](Self::swing_weight) without a lead).
    pub fn sway_weight(&self, side: Side, phase: f64) -> f64 {
        let lead = self.sway_lead_fraction;
        let t = (Self::since_swing_start(side, phase) + lead).rem_euclid(1.0);
        let s = self.swing_fraction() + 2.0 * lead;
        if t < s { 0.5 * (1.0 - (std::f64::consts::TAU * t / s).cos()) } else { 0.0 }
    }

    /// The stance placement (stand mode): both feet down, no sway.
    pub fn stance(&self) -> FootPlacement {
        FootPlacement { x_m: PerSide::both(self.x_m), y_m: 0.0, z_m: PerSide::both(self.z_max_m), yaw_rad: 0.0 }
    }

    /// The stepping placement at a phase (pure function of the phase).
    pub fn placement_at(&self, phase: f64) -> FootPlacement {
        let w = PerSide::from_fn(|side| self.swing_weight(side, phase));
        let sway = PerSide::from_fn(|side| self.sway_weight(side, phase));
        let lift = self.z_max_m - self.z_min_m;
        FootPlacement { x_m: PerSide::both(self.x_m), y_m: self.sway_m * (sway.left - sway.right), z_m: w.map(|w| self.z_max_m - lift * w), yaw_rad: 0.0 }
    }

    /// The command's stride: each foot's x offset (paper frame, forward positive) at `phase`
    /// for the forward speed `vx_mps` and yaw rate `wz_radps` (FLU, +yaw left), with the feet
    /// `lever_m` either side of the midline. Zero with no prior or both gains 0.
    pub fn stride_at(&self, phase: f64, vx_mps: f64, wz_radps: f64, lever_m: f64) -> PerSide<f64> {
        if !self.apply_prior || self.stride_gain == 0.0 {
            return PerSide::both(0.0);
        }
        let s = self.swing_fraction();
        let stance_s = (1.0 - s) * self.period_s;
        PerSide::from_fn(|side| {
            // The left foot is on the outside of a right turn: it walks faster.
            let speed = self.stride_gain * (vx_mps - wz_radps * side.sign() * lever_m);
            let half = 0.5 * speed * stance_s;
            let t = Self::since_swing_start(side, phase);
            if t < s { -half * (std::f64::consts::PI * t / s).cos() } else { half * (1.0 - 2.0 * (t - s) / (1.0 - s)) }
        })
    }

    /// The command's turn: the hip-yaw offset (rad, +left) at `phase` for the yaw rate
    /// `wz_radps`, in `[−Δ/2, Δ/2]` with `Δ = min(turn_gain · |wz| · T/2, turn_max_rad)`.
    /// Each half cycle it moves against the turn over the first half of the single support
    /// (the body turns with it over the loaded stance foot), holds, and returns through the
    /// double support (the feet give way: the body keeps part of the turn). Continuous; zero
    /// with `turn_gain` 0, no prior or no turn.
    pub fn turn_at(&self, phase: f64, wz_radps: f64) -> f64 {
        if !self.apply_prior || self.turn_gain == 0.0 {
            return 0.0;
        }
        let delta = (self.turn_gain * wz_radps.abs() * 0.5 * self.period_s).min(self.turn_max_rad);
        let s = self.swing_fraction();
        let t = phase.rem_euclid(0.5);
        let progress = if t < s {
            0.5 * (1.0 - (std::f64::consts::PI * (2.0 * t / s).min(1.0)).cos())
        } else if s < 0.5 {
            0.5 * (1.0 + (std::f64::consts::PI * (t - s) / (0.5 - s)).cos())
        } else {
            1.0
        };
        // Turning left the yaw moves right (negative) in single support: the body turns left.
        -wz_radps.signum() * delta * (progress - 0.5)
    }

    /// Where in each half cycle the ratchet crosses zero whatever its swing: the middle of
    /// the double support (the start of the half cycle without one).
    pub fn turn_latch_phase(&self) -> f64 {
        let s = self.swing_fraction();
        if s < 0.5 { 0.5 * (s + 0.5) } else { 0.0 }
    }

    /// True when both feet are down at this phase.
    pub fn in_double_support(&self, phase: f64) -> bool {
        !Side::BOTH.iter().any(|&side| self.in_swing(side, phase))
    }
}

/// The ratchet as the robot steps it, one decision per step where the ratchet crosses zero
/// ([`FeedforwardParams::turn_latch_phase`]): the yaw rate it turns at is taken there, so a
/// command that changes mid-step (a user steering, the command ramp) changes the next
/// step's swing, never the one on the ground; and it turns only once the forward command
/// has stayed below `turn_fade_mps` for `turn_settle_steps` steps, fading out as that
/// command grows. Measured (docs/training.md, "Changing commands"): with the committed
/// policy, switching between walking and turning in place fell at 91 of 896 switch instants
/// with the ratchet unlatched and unfaded, every one at or after a switch from walking.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TurnLatch {
    wz_radps: f64,
    last_phase: Option<f64>,
    /// Consecutive steps begun with the forward command below the fade speed.
    settled_steps: u32,
}

impl TurnLatch {
    /// The hip-yaw offset at `phase` (stepping) for the current command's forward speed
    /// `vx_mps` and yaw rate `wz_radps`: [`FeedforwardParams::turn_at`] with the rate
    /// decided at the last zero crossing (or at the first call after [`reset`](Self::reset)).
    pub fn turn_at(&mut self, ff: &FeedforwardParams, phase: f64, vx_mps: f64, wz_radps: f64) -> f64 {
        let since = |p: f64| (p - ff.turn_latch_phase()).rem_euclid(0.5);
        let crossed = self.last_phase.is_none_or(|last| {
            let advanced = (phase - last).rem_euclid(1.0);
            advanced >= 0.5 || since(phase) < since(last)
        });
        if crossed {
            let fade = if ff.turn_fade_mps > 0.0 { (1.0 - vx_mps.abs() / ff.turn_fade_mps).clamp(0.0, 1.0) } else { 1.0 };
            self.settled_steps = if fade > 0.0 { self.settled_steps.saturating_add(1) } else { 0 };
            // The first step after a reset turns at once; the count then starts from it, so the
            // next `turn_settle_steps - 1` steps pause as after a walk. Measured that way (an even
            // count; docs/training.md): starting without the pause fell more often switching from
            // turning right in place to walking (10 of 896 switches instead of 0).
            let settled = self.last_phase.is_none() || self.settled_steps > ff.turn_settle_steps;
            self.wz_radps = if settled { wz_radps * fade } else { 0.0 };
        }
        self.last_phase = Some(phase);
        ff.turn_at(phase, self.wz_radps)
    }

    /// Stepping stopped: the next step decides afresh.
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GaitMode {
    /// Feet down, still.
    Standing,
    Stepping,
    /// Stepping until both feet are down, then standing.
    Stopping,
}

/// One tick of the feedforward.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FeedforwardSample {
    /// Cycle phase in `[0, 1)` (frozen while standing).
    pub phase: f64,
    pub mode: GaitMode,
    pub placement: FootPlacement,
}

/// The phase clock and mode of the feedforward gait.
#[derive(Clone, Debug)]
pub struct Feedforward {
    params: FeedforwardParams,
    phase: f64,
    mode: GaitMode,
}

impl Feedforward {
    pub fn new(params: FeedforwardParams) -> Result<Self, FeedforwardError> {
        params.validate()?;
        Ok(Self { params, phase: 0.0, mode: GaitMode::Standing })
    }

    pub fn params(&self) -> &FeedforwardParams {
        &self.params
    }

    pub fn mode(&self) -> GaitMode {
        self.mode
    }

    pub fn phase(&self) -> f64 {
        self.phase
    }

    /// Starts stepping with `first` swinging first (reset rule). No effect while stepping.
    pub fn start(&mut self, first: Side) {
        match self.mode {
            GaitMode::Standing => {
                // The sway's lead before the first lift-off (in double support).
                let start: f64 = match first {
                    Side::Left => 0.0,
                    Side::Right => 0.5,
                };
                self.phase = (start - self.params.sway_lead_fraction).rem_euclid(1.0);
                self.mode = GaitMode::Stepping;
            }
            GaitMode::Stopping => self.mode = GaitMode::Stepping,
            GaitMode::Stepping => {}
        }
    }

    /// Asks to stand; takes effect at the next touch-down, both feet down. Not in the double
    /// support the request finds: late in it the sway already carries the body toward the next
    /// stance foot, and a stance frozen there fell (2 of 16 benchmark stops stepping in place,
    /// both requested within the last half of a double support).
    pub fn request_stop(&mut self) {
        if self.mode == GaitMode::Stepping {
            self.mode = GaitMode::Stopping;
        }
    }

    /// The current sample without advancing.
    pub fn sample(&self) -> FeedforwardSample {
        let placement = match self.mode {
            GaitMode::Standing => self.params.stance(),
            GaitMode::Stepping | GaitMode::Stopping if self.params.apply_prior => self.params.placement_at(self.phase),
            GaitMode::Stepping | GaitMode::Stopping => self.params.stance(),
        };
        FeedforwardSample { phase: self.phase, mode: self.mode, placement }
    }

    /// Advances the clock by the measured `dt_s` and returns the new sample.
    pub fn step(&mut self, dt_s: f64) -> FeedforwardSample {
        if self.mode != GaitMode::Standing && dt_s.is_finite() && dt_s > 0.0 {
            let before = self.phase;
            let advance = (dt_s / self.params.period_s).min(1.0);
            self.phase = (before + advance).rem_euclid(1.0);
            if self.mode == GaitMode::Stopping
                && let Some(touch_down) = self.swing_end_crossed(before, advance)
            {
                // Exactly at the touch-down, also when a coarse tick jumped past it.
                self.phase = touch_down;
                self.mode = GaitMode::Standing;
            }
        }
        self.sample()
    }

    /// The phase of a touch-down passed while advancing from `before` by `advance`.
    fn swing_end_crossed(&self, before: f64, advance: f64) -> Option<f64> {
        let s = self.params.swing_fraction();
        [0.0, 0.5].into_iter().map(|start: f64| (start + s).rem_euclid(1.0)).find(|&end| {
            let ahead = (end - before).rem_euclid(1.0);
            ahead > 0.0 && ahead <= advance
        })
    }
}
