//! The policy's observation (paper section 4.1) built from a layout that is *data*: which
//! terms, in which order, each with its scale, offset, clip and history length — the same
//! layout the trainer used (params/policy.yaml; the exported model carries it as metadata).
//!
//! Every term's convention (docs/conventions.md, "Observation"):
//! | term | size | raw value |
//! |---|---|---|
//! | `feedforward_joints` | 8 | IK joints of the feedforward placement of this policy step, lower body, [`LowerJoint::ALL`] order (rad, m) |
//! | `base_roll_pitch` | 2 | body roll and pitch (rad), intrinsic z-y-x of the IMU orientation in the base frame (FLU) |
//! | `base_angular_velocity` | 3 | gyro in the base frame (rad/s, FLU) |
//! | `joint_positions` | 8 | measured lower-body joints, [`LowerJoint::ALL`] order |
//! | `joint_velocities` | 8 | measured lower-body joint velocities |
//! | `phase` | 2 | `[sin 2πφ, cos 2πφ]` of the gait phase φ ∈ [0, 1) |
//! | `last_action` | 6 | the network's previous raw output (before action scale and clip) |
//! | `command` | 3 | smoothed velocity command `[vx, vy (m/s), wz (rad/s)]`, FLU |
//!
//! Each element becomes `clip((raw − offset) · scale, ±clip)`; a term with history h
//! contributes h copies, newest first (after a reset all h are the current value).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::kinematics::{LowerBodyJoints, LowerJoint};

/// The observation terms the paper lists.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObsTerm {
    FeedforwardJoints,
    BaseRollPitch,
    BaseAngularVelocity,
    JointPositions,
    JointVelocities,
    Phase,
    LastAction,
    Command,
}

/// The policy's action size: x_L, x_R, shared y, z_L, z_R, shared yaw.
pub const ACTION_SIZE: usize = 6;

impl ObsTerm {
    pub fn size(self) -> usize {
        match self {
            ObsTerm::FeedforwardJoints | ObsTerm::JointPositions | ObsTerm::JointVelocities => LowerBodyJoints::COUNT,
            ObsTerm::BaseRollPitch | ObsTerm::Phase => 2,
            ObsTerm::BaseAngularVelocity | ObsTerm::Command => 3,
            ObsTerm::LastAction => ACTION_SIZE,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ObsTerm::FeedforwardJoints => "feedforward_joints",
            ObsTerm::BaseRollPitch => "base_roll_pitch",
            ObsTerm::BaseAngularVelocity => "base_angular_velocity",
            ObsTerm::JointPositions => "joint_positions",
            ObsTerm::JointVelocities => "joint_velocities",
            ObsTerm::Phase => "phase",
            ObsTerm::LastAction => "last_action",
            ObsTerm::Command => "command",
        }
    }

    /// Element names, for tools and error messages (`joint_positions.rod_front_l`).
    pub fn element(self, i: usize) -> String {
        let joints = || LowerJoint::ALL[i].name().to_owned();
        let part = match self {
            ObsTerm::FeedforwardJoints | ObsTerm::JointPositions | ObsTerm::JointVelocities => joints(),
            ObsTerm::BaseRollPitch => ["roll", "pitch"][i].to_owned(),
            ObsTerm::BaseAngularVelocity => ["x", "y", "z"][i].to_owned(),
            ObsTerm::Phase => ["sin", "cos"][i].to_owned(),
            ObsTerm::LastAction => ["x_l", "x_r", "y", "z_l", "z_r", "yaw"][i].to_owned(),
            ObsTerm::Command => ["vx", "vy", "wz"][i].to_owned(),
        };
        format!("{}.{part}", self.name())
    }
}

/// One term of the layout, resolved to per-element vectors.
#[derive(Clone, Debug, PartialEq)]
pub struct TermLayout {
    pub term: ObsTerm,
    pub scale: Vec<f64>,
    pub offset: Vec<f64>,
    /// Symmetric clip after scaling (f64::INFINITY: none).
    pub clip: f64,
    pub history: usize,
}

#[derive(Debug, Error, PartialEq)]
pub enum ObservationError {
    #[error("term `{term}`: {problem}")]
    Term { term: &'static str, problem: String },
    #[error("the observation buffer has {found} values, the layout has {expected}")]
    Length { found: usize, expected: usize },
    #[error("observation element {index} (`{name}`) is not finite")]
    NonFinite { index: usize, name: String },
}

/// The ordered terms.
#[derive(Clone, Debug, PartialEq)]
pub struct ObservationLayout {
    terms: Vec<TermLayout>,
}

impl ObservationLayout {
    pub fn new(terms: Vec<TermLayout>) -> Result<Self, ObservationError> {
        for t in &terms {
            let err = |problem: String| ObservationError::Term { term: t.term.name(), problem };
            if t.scale.len() != t.term.size() || t.offset.len() != t.term.size() {
                return Err(err(format!("needs {} scales and offsets, has {} and {}", t.term.size(), t.scale.len(), t.offset.len())));
            }
            if t.history == 0 {
                return Err(err("history must be >= 1".into()));
            }
            if !(t.clip > 0.0) || t.scale.iter().chain(&t.offset).any(|v| !v.is_finite()) {
                return Err(err("scale and offset must be finite and clip > 0".into()));
            }
        }
        Ok(Self { terms })
    }

    pub fn terms(&self) -> &[TermLayout] {
        &self.terms
    }

    pub fn size(&self) -> usize {
        self.terms.iter().map(|t| t.term.size() * t.history).sum()
    }

    /// The name of every element, in order (history copies as `name[k]`).
    pub fn element_names(&self) -> Vec<String> {
        let mut names = Vec::with_capacity(self.size());
        for t in &self.terms {
            for h in 0..t.history {
                for i in 0..t.term.size() {
                    let n = t.term.element(i);
                    names.push(if t.history > 1 { format!("{n}[{h}]") } else { n });
                }
            }
        }
        names
    }
}

/// The raw values of one policy step (units and frames: module docs).
#[derive(Clone, Copy, Debug)]
pub struct ObservationInputs<'a> {
    pub feedforward_joints: &'a [f64; LowerBodyJoints::COUNT],
    pub roll_pitch_rad: [f64; 2],
    pub angular_velocity_radps: [f64; 3],
    pub joint_positions: &'a [f64; LowerBodyJoints::COUNT],
    pub joint_velocities: &'a [f64; LowerBodyJoints::COUNT],
    pub phase: f64,
    pub last_action: &'a [f64; ACTION_SIZE],
    pub command: [f64; 3],
}

impl ObservationInputs<'_> {
    fn raw(&self, term: ObsTerm, i: usize) -> f64 {
        match term {
            ObsTerm::FeedforwardJoints => self.feedforward_joints[i],
            ObsTerm::BaseRollPitch => self.roll_pitch_rad[i],
            ObsTerm::BaseAngularVelocity => self.angular_velocity_radps[i],
            ObsTerm::JointPositions => self.joint_positions[i],
            ObsTerm::JointVelocities => self.joint_velocities[i],
            ObsTerm::Phase => {
                let a = std::f64::consts::TAU * self.phase;
                if i == 0 { a.sin() } else { a.cos() }
            }
            ObsTerm::LastAction => self.last_action[i],
            ObsTerm::Command => self.command[i],
        }
    }
}

/// Builds observations into a caller's buffer, keeping the history; no allocation per step.
#[derive(Clone, Debug)]
pub struct ObservationBuilder {
    layout: ObservationLayout,
    /// Previous full observation (history copies shift out of it).
    previous: Vec<f64>,
    primed: bool,
}

impl ObservationBuilder {
    pub fn new(layout: ObservationLayout) -> Self {
        let n = layout.size();
        Self { layout, previous: vec![0.0; n], primed: false }
    }

    pub fn layout(&self) -> &ObservationLayout {
        &self.layout
    }

    /// The next build fills every history slot with the current values (episode start).
    pub fn reset(&mut self) {
        self.primed = false;
    }

    pub fn build(&mut self, inputs: &ObservationInputs<'_>, out: &mut [f64]) -> Result<(), ObservationError> {
        if out.len() != self.layout.size() {
            return Err(ObservationError::Length { found: out.len(), expected: self.layout.size() });
        }
        let mut at = 0;
        for t in &self.layout.terms {
            let n = t.term.size();
            for i in 0..n {
                let v = ((inputs.raw(t.term, i) - t.offset[i]) * t.scale[i]).clamp(-t.clip, t.clip);
                if !v.is_finite() {
                    // NaN passes clamp: refuse, naming the element.
                    return Err(ObservationError::NonFinite { index: at + i, name: t.term.element(i) });
                }
                out[at + i] = v;
            }
            for h in 1..t.history {
                let dst = at + h * n;
                if self.primed {
                    // Slot h now holds what slot h − 1 held last step.
                    let src = at + (h - 1) * n;
                    out[dst..dst + n].copy_from_slice(&self.previous[src..src + n]);
                } else {
                    out.copy_within(at..at + n, dst);
                }
            }
            at += n * t.history;
        }
        self.previous.copy_from_slice(out);
        self.primed = true;
        Ok(())
    }
}

/// The action mapping shared by deployment and training: residual foot placement
/// `clip(scale · output, ±clip)` per action term (paper frame; see [`ACTION_SIZE`]).
pub fn action_residual(output: &[f64; ACTION_SIZE], scale: &[f64; ACTION_SIZE], clip: &[f64; ACTION_SIZE]) -> [f64; ACTION_SIZE] {
    std::array::from_fn(|k| (scale[k] * output[k]).clamp(-clip[k], clip[k]))
}
