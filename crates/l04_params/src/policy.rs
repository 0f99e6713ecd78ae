//! `params/policy.yaml`: the observation and action layout, command limits and the node's
//! timing; and the *contract*: the layout as the string map an exported model carries in its
//! ONNX `metadata_props`, compared at load.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use l04_math::{ACTION_SIZE, LowerJoint, ObsTerm, ObservationLayout, TermLayout};
use serde::{Deserialize, Serialize};

use crate::error::{Problem, Problems};
use crate::{Gait, ParamsError, Robot};

/// A scale or offset: one number for every element, one per element, or the default stance.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(untagged)]
pub enum PerElement {
    All(f64),
    Each(Vec<f64>),
    Named(DefaultPose),
}

#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum DefaultPose {
    Default,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TermParams {
    pub term: ObsTerm,
    pub scale: PerElement,
    pub offset: PerElement,
    pub clip: f64,
    pub history: usize,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ActionParams {
    pub scale: [f64; ACTION_SIZE],
    pub clip: [f64; ACTION_SIZE],
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CmdVelParams {
    /// The most negative command accepted per axis `[vx, vy, wz]` (each ≤ 0): backward is
    /// trained over a shorter range than forward.
    pub min: [f64; 3],
    pub max: [f64; 3],
    pub max_accel: [f64; 3],
    pub timeout_s: f64,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyParams {
    pub model_file: PathBuf,
    pub sensor_max_age_s: f64,
    pub input_wait_s: f64,
    pub late_after_s: f64,
    pub observation: Vec<TermParams>,
    pub action: ActionParams,
    pub cmd_vel: CmdVelParams,
}

/// The validated policy configuration.
#[derive(Clone, Debug)]
pub struct Policy {
    pub params: PolicyParams,
    pub observation: ObservationLayout,
}

impl crate::NodeParams for PolicyParams {
    /// The whole policy file's checks ([`Policy::from_params`]: terms, action, limits).
    fn problems(&self, params: &crate::Params) -> Vec<Problem> {
        match Policy::from_params(self.clone(), &params.robot, Path::new(crate::POLICY_FILE)) {
            Err(ParamsError::Invalid { problems, .. }) => problems,
            Err(other) => vec![Problem::new("(policy)", other.to_string())],
            Ok(_) => vec![],
        }
    }
}

impl Policy {
    pub fn from_params(params: PolicyParams, robot: &Robot, path: &Path) -> Result<Self, ParamsError> {
        let mut p = Problems::default();
        let default = robot.default_lower().to_array();
        let mut terms = Vec::with_capacity(params.observation.len());
        for (i, t) in params.observation.iter().enumerate() {
            let n = t.term.size();
            let resolve = |v: &PerElement, what: &str, p: &mut Problems| -> Vec<f64> {
                match v {
                    PerElement::All(x) => vec![*x; n],
                    PerElement::Each(xs) if xs.len() == n => xs.clone(),
                    PerElement::Each(xs) => {
                        p.push(format!("observation[{i}].{what}"), format!("{} values for `{}`, which has {n}", xs.len(), t.term.name()));
                        vec![0.0; n]
                    }
                    PerElement::Named(DefaultPose::Default) if n == default.len() && matches!(t.term, ObsTerm::FeedforwardJoints | ObsTerm::JointPositions) => {
                        default.to_vec()
                    }
                    PerElement::Named(DefaultPose::Default) => {
                        p.push(format!("observation[{i}].{what}"), format!("`default` (the stance) applies to joint-position terms, not `{}`", t.term.name()));
                        vec![0.0; n]
                    }
                }
            };
            let scale = resolve(&t.scale, "scale", &mut p);
            let offset = resolve(&t.offset, "offset", &mut p);
            p.require(t.history >= 1, format!("observation[{i}].history"), "must be >= 1");
            p.positive(format!("observation[{i}].clip"), t.clip);
            terms.push(TermLayout { term: t.term, scale, offset, clip: t.clip, history: t.history });
        }
        for (k, (s, c)) in params.action.scale.iter().zip(&params.action.clip).enumerate() {
            p.require(s.is_finite() && *s != 0.0, format!("action.scale[{k}]"), "must be finite and non-zero");
            p.positive(format!("action.clip[{k}]"), *c);
        }
        for k in 0..3 {
            p.positive(format!("cmd_vel.max[{k}]"), params.cmd_vel.max[k]);
            let min = params.cmd_vel.min[k];
            p.require(min.is_finite() && min < 0.0, format!("cmd_vel.min[{k}]"), "must be finite and negative");
            p.positive(format!("cmd_vel.max_accel[{k}]"), params.cmd_vel.max_accel[k]);
        }
        p.non_negative("cmd_vel.timeout_s", params.cmd_vel.timeout_s);
        p.positive("sensor_max_age_s", params.sensor_max_age_s);
        p.non_negative("input_wait_s", params.input_wait_s);
        p.positive("late_after_s", params.late_after_s);
        p.into_result(path)?;
        let observation = ObservationLayout::new(terms)
            .map_err(|e| ParamsError::Invalid { path: path.to_owned(), problems: vec![crate::Problem::new("observation", e.to_string())] })?;
        Ok(Self { params, observation })
    }

    /// The contract an exported model must carry (`metadata_props`), as exact strings:
    /// layout, joint order, action scaling, rates and a hash of the robot description.
    pub fn contract(&self, robot: &Robot, gait: &Gait, hardware: &crate::Hardware) -> BTreeMap<String, String> {
        let list = |v: &[f64]| v.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(",");
        let mut c = BTreeMap::new();
        c.insert("l04.contract_version".into(), "1".into());
        c.insert("l04.observation_size".into(), self.observation.size().to_string());
        c.insert(
            "l04.observation_terms".into(),
            self.observation.terms().iter().map(|t| format!("{}:{}x{}", t.term.name(), t.term.size(), t.history)).collect::<Vec<_>>().join(","),
        );
        for (i, t) in self.observation.terms().iter().enumerate() {
            c.insert(format!("l04.observation.{i}.{}.scale", t.term.name()), list(&t.scale));
            c.insert(format!("l04.observation.{i}.{}.offset", t.term.name()), list(&t.offset));
            c.insert(format!("l04.observation.{i}.{}.clip", t.term.name()), format!("{}", t.clip));
        }
        c.insert("l04.joint_order".into(), LowerJoint::ALL.iter().map(|j| j.name()).collect::<Vec<_>>().join(","));
        c.insert("l04.action_size".into(), ACTION_SIZE.to_string());
        c.insert("l04.action_terms".into(), "x_l,x_r,y,z_l,z_r,yaw".into());
        c.insert("l04.action_scale".into(), list(&self.params.action.scale));
        c.insert("l04.action_clip".into(), list(&self.params.action.clip));
        let r = gait.params.rates;
        c.insert("l04.rates_hz".into(), format!("{}/{}", r.hardware_hz, r.policy_hz));
        // The prior the residual was learned on: another gait shape needs another policy.
        c.insert("l04.feedforward".into(), serde_json::to_string(&gait.params.feedforward).expect("plain data"));
        // Where the PD loop closes decides what an actuation delay does to it: a policy trained
        // behind host PD has not seen setpoints tracked at the driver, and the other way round.
        c.insert("l04.driver_pd".into(), hardware.params.driver_pd.to_string());
        c.insert("l04.robot_params_hash".into(), robot_hash(robot));
        c
    }
}

/// FNV-1a of robot.yaml's parsed content (key order fixed by serde): a change of geometry,
/// joints, gains or limits changes it; comments and formatting do not.
fn robot_hash(robot: &Robot) -> String {
    let text = serde_json::to_string(&robot.params).expect("plain data");
    let h = l04_math::fnv1a64(text.bytes());
    format!("fnv1a64:{h:016x}")
}
