//! `params/robot.yaml`: geometry, joints, bodies, simulator settings.

use std::collections::BTreeMap;
use std::path::Path;

use l04_math::{GeometryError, Interval, JointPd, LegGeometry, LegLimits, LowerBodyJoints, LowerJoint, PdGains, PdLimits, TargetClamp, VirtualLegModel};
use serde::{Deserialize, Serialize};

use crate::error::{ParamsError, Problems};

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GeometryParams {
    pub com_to_o_m: f64,
    pub hip_a_m: f64,
    pub hip_b_m: f64,
    pub hip_c_m: f64,
    pub rod_spacing_m: f64,
    pub virtual_leg_min_m: f64,
    pub virtual_leg_max_m: f64,
    pub rod_tip_radius_m: f64,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct UpperBodyParams {
    pub neck_m: [f64; 3],
    pub head_offset_m: [f64; 3],
    pub shoulder_m: [f64; 3],
    pub upper_arm_length_m: f64,
    pub forearm_length_m: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    Revolute,
    Prismatic,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct JointParams {
    #[serde(rename = "type")]
    pub kind: JointKind,
    pub position_min: f64,
    pub position_max: f64,
    pub velocity_max: f64,
    pub effort_max: f64,
    pub kp: f64,
    pub kd: f64,
    pub default: f64,
    pub armature: f64,
    pub damping: f64,
    #[serde(default)]
    pub split_pair: Option<[String; 2]>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BodyParams {
    pub mass_kg: f64,
    pub com_m: [f64; 3],
    pub inertia_kgm2: [f64; 3],
}

/// One entry per link kind; left/right links share an entry (mirrored in y).
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Bodies {
    pub torso: BodyParams,
    pub neck: BodyParams,
    pub head: BodyParams,
    pub shoulder: BodyParams,
    pub upper_arm: BodyParams,
    pub forearm: BodyParams,
    pub yaw_carrier: BodyParams,
    pub roll_link: BodyParams,
    pub thigh: BodyParams,
    pub rod: BodyParams,
    pub virtual_foot: BodyParams,
}

impl Bodies {
    fn named(&self) -> [(&'static str, &BodyParams); 11] {
        [
            ("torso", &self.torso),
            ("neck", &self.neck),
            ("head", &self.head),
            ("shoulder", &self.shoulder),
            ("upper_arm", &self.upper_arm),
            ("forearm", &self.forearm),
            ("yaw_carrier", &self.yaw_carrier),
            ("roll_link", &self.roll_link),
            ("thigh", &self.thigh),
            ("rod", &self.rod),
            ("virtual_foot", &self.virtual_foot),
        ]
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationParams {
    pub timestep_s: f64,
    pub foot_friction: f64,
    pub equality_solref: [f64; 2],
    pub equality_solimp: [f64; 5],
}

/// `robot:` as written in the file.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RobotParams {
    pub name: String,
    pub geometry: GeometryParams,
    pub upper_body: UpperBodyParams,
    pub joint_order: Vec<String>,
    pub joints: BTreeMap<String, JointParams>,
    pub bodies: Bodies,
    pub simulation: SimulationParams,
}

/// One canonical joint, validated, at its index in `joint_order`.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    pub index: usize,
    pub kind: JointKind,
    pub position: Interval,
    pub velocity_max: f64,
    pub effort_max: f64,
    pub gains: PdGains,
    pub default: f64,
    pub armature: f64,
    pub damping: f64,
    /// The two MJCF joints (left, right) of a split pair driven by this one motor.
    pub split_pair: Option<[String; 2]>,
}

impl Joint {
    pub fn pd_limits(&self) -> PdLimits {
        PdLimits { position: self.position, effort: self.effort_max }
    }
}

/// The validated robot description.
#[derive(Clone, Debug)]
pub struct Robot {
    pub params: RobotParams,
    joints: Vec<Joint>,
    lower: [usize; LowerBodyJoints::COUNT],
    leg_model: VirtualLegModel,
}

impl Robot {
    pub fn from_params(params: RobotParams, path: &Path) -> Result<Self, ParamsError> {
        let mut p = Problems::default();
        let g = &params.geometry;
        for (key, value) in [
            ("geometry.com_to_o_m", g.com_to_o_m),
            ("geometry.hip_a_m", g.hip_a_m),
            ("geometry.hip_b_m", g.hip_b_m),
            ("geometry.hip_c_m", g.hip_c_m),
            ("geometry.rod_spacing_m", g.rod_spacing_m),
            ("geometry.virtual_leg_min_m", g.virtual_leg_min_m),
            ("geometry.virtual_leg_max_m", g.virtual_leg_max_m),
            ("geometry.rod_tip_radius_m", g.rod_tip_radius_m),
            ("upper_body.upper_arm_length_m", params.upper_body.upper_arm_length_m),
            ("upper_body.forearm_length_m", params.upper_body.forearm_length_m),
        ] {
            p.positive(key, value);
            // A biped's hip and leg dimensions: metres at most (a typo's 1e3 is refused here).
            p.require(value <= 2.0, key, format!("{value} m is not a dimension of this robot (at most 2 m)"));
        }
        for (key, v) in [
            ("upper_body.neck_m", params.upper_body.neck_m),
            ("upper_body.head_offset_m", params.upper_body.head_offset_m),
            ("upper_body.shoulder_m", params.upper_body.shoulder_m),
        ] {
            p.require(v.iter().all(|x| x.is_finite() && x.abs() <= 2.0), key, format!("{v:?}: each coordinate finite and within ±2 m"));
        }
        p.require(
            g.virtual_leg_min_m < g.virtual_leg_max_m,
            "geometry.virtual_leg_min_m",
            format!("{} must be below virtual_leg_max_m = {}", g.virtual_leg_min_m, g.virtual_leg_max_m),
        );

        let joints = validate_joints(&params, &mut p);
        let lower = resolve_lower(&params, &joints, &mut p);
        validate_bodies(&params.bodies, &mut p);
        validate_simulation(&params.simulation, &mut p);
        p.into_result(path)?;

        let leg_model = build_leg_model(&params, &joints, &lower)
            .map_err(|e| ParamsError::Invalid { path: path.to_owned(), problems: vec![crate::Problem::new(geometry_error_key(&e), e.to_string())] })?;
        let robot = Self { params, joints, lower, leg_model };

        let mut p = Problems::default();
        let default = robot.default_lower();
        for (side, pose) in [("left", robot.leg_model.forward(&default).left), ("right", robot.leg_model.forward(&default).right)] {
            p.require(
                pose.foot_pitch_rad.abs() < 1e-9,
                "joints.rod_front_*.default",
                format!("the default stance does not keep the {side} foot flat (foot pitch {} rad)", pose.foot_pitch_rad),
            );
        }
        p.into_result(path)?;
        Ok(robot)
    }

    /// Canonical joints in `joint_order`.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    pub fn joint(&self, name: &str) -> Option<&Joint> {
        self.joints.iter().find(|j| j.name == name)
    }

    /// Canonical index of the joint named `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The PD law with every joint's gains and limits from robot.yaml.
    pub fn joint_pd(&self, clamp: TargetClamp) -> JointPd {
        JointPd::new(self.joints.iter().map(|j| j.gains).collect(), self.joints.iter().map(Joint::pd_limits).collect(), clamp)
    }

    /// Index of a lower-body role in the canonical order.
    pub fn index_of(&self, role: LowerJoint) -> usize {
        self.lower[LowerJoint::ALL.iter().position(|&r| r == role).expect("every role is in ALL")]
    }

    /// Canonical indices of the lower-body joints, in [`LowerJoint::ALL`] order.
    pub fn lower_indices(&self) -> &[usize; LowerBodyJoints::COUNT] {
        &self.lower
    }

    pub fn leg_model(&self) -> &VirtualLegModel {
        &self.leg_model
    }

    /// Default stance of every canonical joint, in canonical order.
    pub fn default_positions(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.default).collect()
    }

    pub fn default_lower(&self) -> LowerBodyJoints {
        self.lower_from_canonical(&self.default_positions())
    }

    /// Picks the lower-body joints out of a canonical-order vector.
    /// The lower-body joints' canonical indices, ascending: the order in which messages that
    /// list the lower body alone (GaitState.feedforward_joints) give them.
    pub fn lower_canonical_order(&self) -> [usize; LowerBodyJoints::COUNT] {
        let mut sorted = self.lower;
        sorted.sort_unstable();
        sorted
    }

    pub fn lower_from_canonical(&self, canonical: &[f64]) -> LowerBodyJoints {
        LowerBodyJoints::from_array(self.lower.map(|i| canonical[i]))
    }

    /// Writes lower-body joints into a canonical-order vector.
    pub fn lower_into_canonical(&self, lower: &LowerBodyJoints, canonical: &mut [f64]) {
        for (&i, value) in self.lower.iter().zip(lower.to_array()) {
            canonical[i] = value;
        }
    }
}

fn validate_joints(params: &RobotParams, p: &mut Problems) -> Vec<Joint> {
    let mut seen = std::collections::BTreeSet::new();
    let mut joints = Vec::with_capacity(params.joint_order.len());
    for (index, name) in params.joint_order.iter().enumerate() {
        if !seen.insert(name.as_str()) {
            p.push(format!("joint_order[{index}]"), format!("joint `{name}` is listed twice"));
            continue;
        }
        let Some(j) = params.joints.get(name) else {
            p.push(format!("joint_order[{index}]"), format!("joint `{name}` has no entry under `joints`"));
            continue;
        };
        let key = |field: &str| format!("joints.{name}.{field}");
        p.require(
            j.position_min.is_finite() && j.position_max.is_finite() && j.position_min < j.position_max,
            key("position_min..position_max"),
            format!("[{}, {}] is not an interval with min < max", j.position_min, j.position_max),
        );
        // A revolute joint's range within a turn each way, a rod's within 2 m: beyond is a typo.
        let bound = if j.kind == JointKind::Revolute { std::f64::consts::TAU } else { 2.0 };
        p.require(
            j.position_min.abs() <= bound && j.position_max.abs() <= bound,
            key("position_min..position_max"),
            format!("[{}, {}] reaches beyond ±{bound:.2}", j.position_min, j.position_max),
        );
        p.require(
            j.default >= j.position_min && j.default <= j.position_max,
            key("default"),
            format!("{} is outside position_min..position_max [{}, {}]", j.default, j.position_min, j.position_max),
        );
        p.positive(key("velocity_max"), j.velocity_max);
        p.positive(key("effort_max"), j.effort_max);
        p.non_negative(key("kp"), j.kp);
        p.positive(key("kd"), j.kd);
        p.non_negative(key("armature"), j.armature);
        p.non_negative(key("damping"), j.damping);
        if let Some([l, r]) = &j.split_pair {
            p.require(l != r, key("split_pair"), "the two members must differ");
            for member in [l, r] {
                p.require(!params.joints.contains_key(member), key("split_pair"), format!("member `{member}` collides with a canonical joint name"));
            }
        }
        joints.push(Joint {
            name: name.clone(),
            index,
            kind: j.kind,
            position: Interval::new(j.position_min, j.position_max),
            velocity_max: j.velocity_max,
            effort_max: j.effort_max,
            gains: PdGains { kp: j.kp, kd: j.kd },
            default: j.default,
            armature: j.armature,
            damping: j.damping,
            split_pair: j.split_pair.clone(),
        });
    }
    for name in params.joints.keys() {
        p.require(
            params.joint_order.contains(name),
            format!("joints.{name}"),
            "is not listed in joint_order (every joint needs its place in the canonical order)",
        );
    }
    joints
}

fn resolve_lower(params: &RobotParams, joints: &[Joint], p: &mut Problems) -> [usize; LowerBodyJoints::COUNT] {
    LowerJoint::ALL.map(|role| match joints.iter().find(|j| j.name == role.name()) {
        Some(joint) => {
            let want = if role.is_prismatic() { JointKind::Prismatic } else { JointKind::Revolute };
            p.require(joint.kind == want, format!("joints.{}.type", role.name()), format!("must be {want:?} for this role"));
            let is_pair = matches!(role, LowerJoint::HipYaw | LowerJoint::HipRoll);
            p.require(
                joint.split_pair.is_some() == is_pair,
                format!("joints.{}.split_pair", role.name()),
                if is_pair { "the hip yaw and roll are split pairs: name their two MJCF joints" } else { "only hip_yaw and hip_roll are split pairs" },
            );
            joint.index
        }
        None => {
            let listed = params.joints.contains_key(role.name());
            p.push("joint_order", format!("the lower-body joint `{}` is missing{}", role.name(), if listed { "" } else { " (and has no entry under joints)" }));
            0
        }
    })
}

fn validate_bodies(bodies: &Bodies, p: &mut Problems) {
    for (name, b) in bodies.named() {
        p.positive(format!("bodies.{name}.mass_kg"), b.mass_kg);
        let [a, bb, c] = b.inertia_kgm2;
        let key = format!("bodies.{name}.inertia_kgm2");
        if [a, bb, c].iter().all(|v| v.is_finite() && *v > 0.0) {
            // A physical body's principal moments obey the triangle inequality (MuJoCo checks it too).
            p.require(a + bb >= c && bb + c >= a && a + c >= bb, key, format!("{:?} violates the triangle inequality", b.inertia_kgm2));
        } else {
            p.push(key, format!("{:?} must be three finite values > 0", b.inertia_kgm2));
        }
        p.require(b.com_m.iter().all(|v| v.is_finite()), format!("bodies.{name}.com_m"), "must be finite");
    }
}

fn validate_simulation(sim: &SimulationParams, p: &mut Problems) {
    p.positive("simulation.timestep_s", sim.timestep_s);
    p.require(sim.timestep_s <= 0.01, "simulation.timestep_s", format!("{} s: at most 10 ms (the chain ticks at 1 kHz)", sim.timestep_s));
    p.positive("simulation.foot_friction", sim.foot_friction);
    p.require(
        sim.equality_solref[0] >= 2.0 * sim.timestep_s && sim.equality_solref[1] > 0.0,
        "simulation.equality_solref",
        format!("{:?}: the time constant must be >= 2 x timestep and the damping ratio > 0", sim.equality_solref),
    );
    let [d0, d1, w, mid, power] = sim.equality_solimp;
    p.require(
        (0.0..1.0).contains(&d0) && (0.0..1.0).contains(&d1) && d0 <= d1 && w > 0.0 && (0.0..=1.0).contains(&mid) && power.is_finite() && power >= 1.0,
        "simulation.equality_solimp",
        format!("{:?}: need 0 <= dmin <= dmax < 1, width > 0, 0 <= midpoint <= 1 and power >= 1", sim.equality_solimp),
    );
}

fn build_leg_model(params: &RobotParams, joints: &[Joint], lower: &[usize; 8]) -> Result<VirtualLegModel, GeometryError> {
    let at = |role: LowerJoint| &joints[lower[LowerJoint::ALL.iter().position(|&r| r == role).unwrap_or(0)]];
    let intersect = |a: Interval, b: Interval| Interval::new(a.min.max(b.min), a.max.min(b.max));
    let pitch = intersect(at(LowerJoint::HipPitchL).position, at(LowerJoint::HipPitchR).position);
    let rods = [LowerJoint::RodFrontL, LowerJoint::RodBackL, LowerJoint::RodFrontR, LowerJoint::RodBackR]
        .iter()
        .fold(Interval::new(f64::NEG_INFINITY, f64::INFINITY), |acc, &r| intersect(acc, at(r).position));
    let g = &params.geometry;
    VirtualLegModel::new(
        LegGeometry { com_to_o_m: g.com_to_o_m, hip_a_m: g.hip_a_m, hip_b_m: g.hip_b_m, hip_c_m: g.hip_c_m, rod_spacing_m: g.rod_spacing_m },
        LegLimits {
            hip_yaw_rad: at(LowerJoint::HipYaw).position,
            hip_roll_rad: at(LowerJoint::HipRoll).position,
            hip_pitch_rad: pitch,
            rod_m: rods,
            leg_length_m: Interval::new(g.virtual_leg_min_m, g.virtual_leg_max_m),
        },
    )
}

fn geometry_error_key(e: &GeometryError) -> String {
    match e {
        GeometryError::NotPositive { name, .. } => (*name).to_owned(),
        GeometryError::BadInterval { name, .. } => format!("joints ({name})"),
        GeometryError::PitchRangeTooWide { .. } => "joints.hip_pitch_*.position_max".to_owned(),
    }
}
