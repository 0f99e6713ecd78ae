//! Left-right mirror symmetry about the sagittal (x-z) plane, in the canonical conventions.
//!
//! The robot, the prior and the task are symmetric: a state mirrored (left and right swapped,
//! lateral and yaw signs flipped, the gait phase half a cycle on) asks for the mirrored action.
//! The trainer's symmetry loss uses these maps to make the policy's answer symmetric, so a
//! bias learned on one side (an unasked yaw drift, a lopsided turn) is a cost, not a free
//! optimum. What is mirrored:
//! * joints: `hip_pitch`, `rod_front`, `rod_back` swap sides; the shared `hip_yaw` and
//!   `hip_roll` flip sign (both members of a split pair turn the same way);
//! * body: roll, gyro x and z, `vy`, `wz` flip sign; pitch, gyro y and `vx` stay;
//! * phase: `φ → φ + ½` (the left leg swings on `[0, s)`, the right on `[½, ½ + s)`);
//! * action / placement: `x` and `z` swap sides, the shared `y` and yaw flip sign.

use thiserror::Error;

use crate::kinematics::{FootPlacement, LowerBodyJoints, LowerJoint};
use crate::observation::{ACTION_SIZE, ObsTerm, ObservationLayout};
use crate::side::PerSide;

/// `out[i] = sign[i] · x[source[i]]`: a mirror as a linear map on a flat vector.
#[derive(Clone, Debug, PartialEq)]
pub struct SignedPermutation {
    source: Vec<usize>,
    sign: Vec<f64>,
}

#[derive(Debug, Error, PartialEq)]
pub enum MirrorError {
    #[error("not a signed permutation: {0}")]
    NotAPermutation(String),
    #[error("observation element `{element}` cannot be mirrored onto `{image}`: {problem}")]
    Asymmetric { element: String, image: String, problem: &'static str },
}

impl SignedPermutation {
    /// `source` a permutation of `0..n`, each `sign` ±1, and applied twice the identity (a
    /// mirror is its own inverse).
    pub fn new(source: Vec<usize>, sign: Vec<f64>) -> Result<Self, MirrorError> {
        let n = source.len();
        let bad = |what: String| Err(MirrorError::NotAPermutation(what));
        if sign.len() != n {
            return bad(format!("{n} sources and {} signs", sign.len()));
        }
        if sign.iter().any(|&k| k != 1.0 && k != -1.0) {
            return bad(format!("signs {sign:?} must be ±1"));
        }
        if (0..n).any(|i| source[i] >= n || source[source[i]] != i || sign[i] != sign[source[i]]) {
            return bad(format!("{source:?} with {sign:?} is not its own inverse"));
        }
        Ok(Self { source, sign })
    }

    pub fn len(&self) -> usize {
        self.source.len()
    }

    pub fn is_empty(&self) -> bool {
        self.source.is_empty()
    }

    /// Mirrors every row of `rows` (row width = [`len`](Self::len)).
    pub fn apply_rows(&self, rows: &[f32]) -> Vec<f32> {
        let n = self.len();
        rows.chunks_exact(n).flat_map(|row| self.source.iter().zip(&self.sign).map(move |(&s, &k)| (k as f32) * row[s])).collect()
    }

    pub fn apply(&self, x: &[f64]) -> Vec<f64> {
        self.source.iter().zip(&self.sign).map(|(&s, &k)| k * x[s]).collect()
    }

    /// The policy action `[x_L, x_R, y, z_L, z_R, yaw]` mirrored.
    pub fn action() -> Self {
        Self { source: vec![1, 0, 2, 4, 3, 5], sign: vec![1.0, 1.0, -1.0, 1.0, 1.0, -1.0] }
    }

    fn term(term: ObsTerm) -> (Vec<usize>, Vec<f64>) {
        let joints = || {
            LowerJoint::ALL
                .iter()
                .map(|j| {
                    let (image, sign) = j.mirror();
                    (LowerJoint::ALL.iter().position(|&k| k == image).expect("a lower joint"), sign)
                })
                .unzip()
        };
        match term {
            ObsTerm::FeedforwardJoints | ObsTerm::JointPositions | ObsTerm::JointVelocities => joints(),
            ObsTerm::BaseRollPitch => (vec![0, 1], vec![-1.0, 1.0]),
            ObsTerm::BaseAngularVelocity => (vec![0, 1, 2], vec![-1.0, 1.0, -1.0]),
            // sin, cos of 2π(φ + ½) = −sin, −cos of 2πφ.
            ObsTerm::Phase => (vec![0, 1], vec![-1.0, -1.0]),
            ObsTerm::LastAction => {
                let a = Self::action();
                debug_assert_eq!(a.len(), ACTION_SIZE);
                (a.source, a.sign)
            }
            ObsTerm::Command => (vec![0, 1, 2], vec![1.0, -1.0, -1.0]),
        }
    }

    /// The mirror of a built observation of `layout`, elements after offset and scale. A
    /// layout whose offsets or scales are not symmetric (an element and its image scaled
    /// differently, a sign-flipped element with an offset) has no such map: an error naming
    /// the element.
    pub fn observation(layout: &ObservationLayout) -> Result<Self, MirrorError> {
        let (mut source, mut sign) = (Vec::with_capacity(layout.size()), Vec::with_capacity(layout.size()));
        let mut at = 0;
        for t in layout.terms() {
            let n = t.term.size();
            let (src, sgn) = Self::term(t.term);
            for i in 0..n {
                let (j, k) = (src[i], sgn[i]);
                let err = |problem| MirrorError::Asymmetric { element: t.term.element(i), image: t.term.element(j), problem };
                if t.scale[i] != t.scale[j] {
                    return Err(err("the two are scaled differently"));
                }
                if t.offset[i] != k * t.offset[j] {
                    return Err(err("the offsets are not mirror images"));
                }
            }
            for h in 0..t.history {
                let base = at + h * n;
                source.extend(src.iter().map(|&j| base + j));
                sign.extend_from_slice(&sgn);
            }
            at += n * t.history;
        }
        Ok(Self { source, sign })
    }
}

impl LowerJoint {
    /// The joint this one becomes in the mirror, and the sign its value takes.
    pub const fn mirror(self) -> (LowerJoint, f64) {
        match self {
            LowerJoint::HipYaw => (LowerJoint::HipYaw, -1.0),
            LowerJoint::HipRoll => (LowerJoint::HipRoll, -1.0),
            LowerJoint::HipPitchL => (LowerJoint::HipPitchR, 1.0),
            LowerJoint::HipPitchR => (LowerJoint::HipPitchL, 1.0),
            LowerJoint::RodFrontL => (LowerJoint::RodFrontR, 1.0),
            LowerJoint::RodBackL => (LowerJoint::RodBackR, 1.0),
            LowerJoint::RodFrontR => (LowerJoint::RodFrontL, 1.0),
            LowerJoint::RodBackR => (LowerJoint::RodBackL, 1.0),
        }
    }
}

impl LowerBodyJoints {
    pub fn mirrored(&self) -> Self {
        let mut out = Self::default();
        for j in LowerJoint::ALL {
            let (image, sign) = j.mirror();
            out.set(image, sign * self.get(j));
        }
        out
    }
}

impl<T: Copy> PerSide<T> {
    /// Left and right exchanged.
    pub const fn swapped(&self) -> Self {
        Self { left: self.right, right: self.left }
    }
}

impl FootPlacement {
    pub fn mirrored(&self) -> Self {
        Self { x_m: self.x_m.swapped(), y_m: -self.y_m, z_m: self.z_m.swapped(), yaw_rad: -self.yaw_rad }
    }
}
