//! # l04_sim — the L04 in MuJoCo
//!
//! Loads `models/l04.xml` (generated from `params/`), checks it against the params and the
//! MuJoCo library version, and exposes the robot in *canonical* joint terms: positions and
//! velocities per canonical joint (a split pair reads as the mean of its two members, which
//! the model holds equal), efforts per canonical joint (actuator `i` = joint `i`),
//! the IMU, the base pose and the foot sites. Robot builds do not depend on this crate.

use std::path::Path;
use std::sync::Arc;

use l04_math::{JointPd, LowerJoint, PdLengthError, PdStats, PerSide, Side};
use l04_model::{BASE_BODY, IMU_ACC_SENSOR, IMU_GYRO_SENSOR, IMU_QUAT_SENSOR, IMU_SITE, ROOT_JOINT, STAND_KEYFRAME};
use l04_params::Robot;
use mujoco_rs::prelude::{MjData, MjModel, MjtObjBase};
use thiserror::Error;

#[cfg(feature = "render")]
pub mod render;
#[cfg(feature = "viewer")]
pub mod viewer;

/// The MuJoCo release the model and the bindings are pinned to.
pub const MUJOCO_VERSION: &str = "3.17.0";

#[derive(Debug, Error)]
pub enum SimError {
    #[error("libmujoco is version {found}, this build needs {MUJOCO_VERSION} (run launch_scripts/setup.sh)")]
    Version { found: String },
    #[error("{path}: MuJoCo refused the model: {message}")]
    Load { path: String, message: String },
    #[error("model has no {kind} named `{name}` (regenerate it with `l04 gen-model`)")]
    Missing { kind: &'static str, name: String },
    #[error("model actuator {index} is `{found}`, params/ expects `{expected}` (regenerate with `l04 gen-model`)")]
    ActuatorOrder { index: usize, found: String, expected: String },
    #[error("model has {found} actuators, params/ has {expected} joints")]
    ActuatorCount { found: usize, expected: usize },
    #[error("effort vector has {found} entries, the robot has {expected} joints")]
    EffortLength { found: usize, expected: usize },
    #[error(transparent)]
    Pd(#[from] PdLengthError),
    #[error("effort for joint {index} is not finite ({value}); refusing to step")]
    NonFinite { index: usize, value: f64 },
    #[error("physics variation refused: {0}")]
    Physics(String),
}

/// Physics of one training episode relative to the loaded model (domain randomisation of
/// the things the params cannot know exactly: ground friction, link masses, the base's COM).
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicsVariation {
    /// Multiplies every geom's sliding friction (MuJoCo takes the larger of a contact pair's).
    pub friction_scale: f64,
    /// Multiplies each body's mass and inertia (uniform density), by MuJoCo body id; bodies
    /// past the end keep theirs.
    pub mass_scale: Vec<f64>,
    /// Added to the base body's centre of mass (base frame, m).
    pub base_com_offset_m: [f64; 3],
}

impl Default for PhysicsVariation {
    fn default() -> Self {
        Self { friction_scale: 1.0, mass_scale: Vec::new(), base_com_offset_m: [0.0; 3] }
    }
}

/// Where one canonical joint lives in `qpos`/`qvel` (a split pair has two members).
#[derive(Clone, Debug)]
struct JointAddress {
    qpos: Vec<usize>,
    dof: Vec<usize>,
}

/// Raw IMU readings in the IMU site frame (= base frame, FLU).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuReading {
    /// Orientation of the site in the world, `[w, x, y, z]` (MuJoCo order).
    pub quat_wxyz: [f64; 4],
    pub gyro_radps: [f64; 3],
    /// Specific force (gravity reads as +9.81 on z when upright and still).
    pub accel_mps2: [f64; 3],
}

pub struct L04Sim {
    data: MjData<Arc<MjModel>>,
    joints: Vec<JointAddress>,
    virtual_legs: PerSide<(usize, [usize; 2])>,
    foot_sites: PerSide<usize>,
    rod_tips: PerSide<[usize; 2]>,
    base_body: usize,
    root_qpos: usize,
    root_dof: usize,
    imu: [usize; 3],
    stand_key: usize,
    /// The model as loaded: every [`PhysicsVariation`] applies to it, never to a variation.
    pristine: Arc<MjModel>,
    /// Scratch for [`L04Sim::step_pd`], sized once at load.
    scratch: [Vec<f64>; 3],
}

fn mean_of_members<'a>(values: &[f64], members: impl Iterator<Item = &'a [usize]>, out: &mut [f64]) {
    for (o, addrs) in out.iter_mut().zip(members) {
        *o = addrs.iter().map(|&a| values[a]).sum::<f64>() / addrs.len() as f64;
    }
}

fn id(model: &MjModel, kind: MjtObjBase, label: &'static str, name: &str) -> Result<usize, SimError> {
    model.name_to_id(kind, name).ok_or_else(|| SimError::Missing { kind: label, name: name.to_owned() })
}

impl L04Sim {
    /// The version of the loaded libmujoco.
    pub fn mujoco_version() -> &'static str {
        mujoco_rs::mujoco_version()
    }

    /// Loads and checks the model; the simulation starts in the `stand` keyframe.
    pub fn load(path: &Path, robot: &Robot) -> Result<Self, SimError> {
        let found = Self::mujoco_version();
        if found != MUJOCO_VERSION {
            return Err(SimError::Version { found: found.to_owned() });
        }
        let model = MjModel::from_xml(path).map_err(|e| SimError::Load { path: path.display().to_string(), message: e.to_string() })?;
        Self::from_model(Arc::new(model), robot)
    }

    fn from_model(model: Arc<MjModel>, robot: &Robot) -> Result<Self, SimError> {
        let m = &*model;
        let joint_id = |name: &str| id(m, MjtObjBase::mjOBJ_JOINT, "joint", name);
        let qpos_of = |jid: usize| m.jnt_qposadr()[jid] as usize;
        let dof_of = |jid: usize| m.jnt_dofadr()[jid] as usize;

        let mut joints = Vec::with_capacity(robot.joints().len());
        for joint in robot.joints() {
            let members: Vec<&str> = match &joint.split_pair {
                Some([l, r]) => vec![l.as_str(), r.as_str()],
                None => vec![joint.name.as_str()],
            };
            let ids = members.iter().map(|n| joint_id(n)).collect::<Result<Vec<_>, _>>()?;
            joints.push(JointAddress { qpos: ids.iter().map(|&i| qpos_of(i)).collect(), dof: ids.iter().map(|&i| dof_of(i)).collect() });
        }
        let nu = m.ffi().nu as usize;
        if nu != robot.joints().len() {
            return Err(SimError::ActuatorCount { found: nu, expected: robot.joints().len() });
        }
        for (index, joint) in robot.joints().iter().enumerate() {
            let found = m.id_to_name(MjtObjBase::mjOBJ_ACTUATOR, index).unwrap_or("").to_owned();
            if found != joint.name {
                return Err(SimError::ActuatorOrder { index, found, expected: joint.name.clone() });
            }
        }
        let mut virtual_legs = PerSide::both((0, [0, 0]));
        let mut foot_sites = PerSide::both(0);
        let mut rod_tips = PerSide::both([0, 0]);
        for side in Side::BOTH {
            let leg = joint_id(l04_model::virtual_leg_joint(side))?;
            let [front, back] = LowerJoint::rods(side).map(LowerJoint::name);
            virtual_legs[side] = (qpos_of(leg), [qpos_of(joint_id(front)?), qpos_of(joint_id(back)?)]);
            foot_sites[side] = id(m, MjtObjBase::mjOBJ_SITE, "site", l04_model::foot_site(side))?;
            let tip = |rod: &str| id(m, MjtObjBase::mjOBJ_GEOM, "geom", &l04_model::rod_tip_geom(rod));
            rod_tips[side] = [tip(front)?, tip(back)?];
        }
        let sensor_adr = |name: &str| -> Result<usize, SimError> { Ok(m.sensor_adr()[id(m, MjtObjBase::mjOBJ_SENSOR, "sensor", name)?] as usize) };
        let imu = [sensor_adr(IMU_QUAT_SENSOR)?, sensor_adr(IMU_GYRO_SENSOR)?, sensor_adr(IMU_ACC_SENSOR)?];
        id(m, MjtObjBase::mjOBJ_SITE, "site", IMU_SITE)?;
        let base_body = id(m, MjtObjBase::mjOBJ_BODY, "body", BASE_BODY)?;
        let root = joint_id(ROOT_JOINT)?;
        let (root_qpos, root_dof) = (qpos_of(root), dof_of(root));
        let stand_key = id(m, MjtObjBase::mjOBJ_KEY, "keyframe", STAND_KEYFRAME)?;

        let data = MjData::new(model.clone());
        let n = joints.len();
        let scratch = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        let mut sim = Self { data, joints, virtual_legs, foot_sites, rod_tips, base_body, root_qpos, root_dof, imu, stand_key, pristine: model, scratch };
        sim.reset_to_stand();
        Ok(sim)
    }

    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// Number of bodies (world included), the length a full [`PhysicsVariation::mass_scale`] has.
    pub fn body_count(&self) -> usize {
        self.pristine.ffi().nbody as usize
    }

    /// Simulates the loaded model changed by `v` from now on (the identity variation restores
    /// it). Takes effect for the state as it is; call before a reset for a clean episode.
    pub fn set_physics(&mut self, v: &PhysicsVariation) -> Result<(), SimError> {
        let valid = |x: f64| x.is_finite() && x > 0.0;
        if !valid(v.friction_scale) || !v.mass_scale.iter().all(|&s| valid(s)) || !v.base_com_offset_m.iter().all(|x| x.is_finite()) {
            return Err(SimError::Physics(format!("scales must be finite and positive, offsets finite: {v:?}")));
        }
        let mut m = (*self.pristine).clone();
        for f in m.geom_friction_mut() {
            f[0] *= v.friction_scale;
        }
        for (body, &scale) in v.mass_scale.iter().enumerate().take(self.body_count()) {
            m.body_mass_mut()[body] *= scale;
            m.body_inertia_mut()[body].iter_mut().for_each(|i| *i *= scale);
        }
        for (c, d) in m.body_ipos_mut()[self.base_body].iter_mut().zip(v.base_com_offset_m) {
            *c += d;
        }
        // Derived constants (subtree masses, the solver's inverse weights) follow the masses.
        MjData::new(&mut m).set_const();
        self.data.try_swap_model(Arc::new(m)).map_err(|e| SimError::Physics(e.to_string()))?;
        Ok(())
    }

    /// Back to the default stance on the floor, at rest, time 0.
    /// The stand keyframe with the joints at `robot.yaml`'s default stance, `overrides` by
    /// name, plus uniform ±`noise` (clamped to the joint ranges): the start of every run of
    /// fake_hw and every training episode. Call [`kinematics`](Self::kinematics) after any pin.
    pub fn reset_to_initial_pose(&mut self, robot: &Robot, overrides: &std::collections::BTreeMap<String, f64>, noise: f64, rng: &mut l04_math::SeededRng) {
        self.reset_to_stand();
        let mut q0 = robot.default_positions();
        for (name, &value) in overrides {
            if let Some(i) = robot.joint_index(name) {
                q0[i] = value;
            }
        }
        for (q, joint) in q0.iter_mut().zip(robot.joints()) {
            *q = joint.position.clamp(*q + rng.symmetric(noise)).0;
        }
        self.set_joint_positions(&q0);
    }

    pub fn reset_to_stand(&mut self) {
        self.data.reset_keyframe(self.stand_key).expect("keyframe id was checked at load");
        self.data.forward();
    }

    pub fn time_s(&self) -> f64 {
        self.data.ffi().time
    }

    /// The model's gravity (world frame, m/s²).
    pub fn gravity_mps2(&self) -> [f64; 3] {
        self.data.model().opt().gravity
    }

    pub fn timestep_s(&self) -> f64 {
        self.data.model().opt().timestep
    }

    /// Sets canonical joint positions, keeping the model's equality constraints satisfied
    /// (both members of a split pair, and the virtual foot slide at the mean of its rods).
    pub fn set_joint_positions(&mut self, canonical: &[f64]) {
        let qpos = self.data.qpos_mut();
        for (addr, &value) in self.joints.iter().zip(canonical) {
            for &a in &addr.qpos {
                qpos[a] = value;
            }
        }
        for side in Side::BOTH {
            let (leg, [front, back]) = self.virtual_legs[side];
            qpos[leg] = 0.5 * (qpos[front] + qpos[back]);
        }
    }

    /// Places the floating base (world position, `[w, x, y, z]` orientation).
    pub fn set_base_pose(&mut self, position: [f64; 3], quat_wxyz: [f64; 4]) {
        let r = self.root_qpos;
        let qpos = self.data.qpos_mut();
        qpos[r..r + 3].copy_from_slice(&position);
        qpos[r + 3..r + 7].copy_from_slice(&quat_wxyz);
    }

    /// Runs MuJoCo's own position kinematics (`mj_kinematics`).
    pub fn kinematics(&mut self) {
        self.data.kinematics();
    }

    /// Canonical joint positions (a split pair reads as the mean of its members, which the
    /// model's equality holds together).
    pub fn joint_positions(&self, out: &mut [f64]) {
        mean_of_members(self.data.qpos(), self.joints.iter().map(|a| a.qpos.as_slice()), out);
    }

    /// Canonical joint velocities (split pairs as the mean of their members).
    pub fn joint_velocities(&self, out: &mut [f64]) {
        mean_of_members(self.data.qvel(), self.joints.iter().map(|a| a.dof.as_slice()), out);
    }

    /// Largest |left − right| over the split pairs (rad): how well the equality holds.
    pub fn split_pair_mismatch(&self) -> f64 {
        let qpos = self.data.qpos();
        self.joints.iter().filter(|a| a.qpos.len() == 2).map(|a| (qpos[a.qpos[0]] - qpos[a.qpos[1]]).abs()).fold(0.0, f64::max)
    }

    /// Applies canonical efforts (N·m or N) and advances one timestep. Refuses non-finite
    /// efforts; MuJoCo clamps to each actuator's ctrlrange (the params effort limits).
    pub fn step(&mut self, efforts: &[f64]) -> Result<(), SimError> {
        if efforts.len() != self.joints.len() {
            return Err(SimError::EffortLength { found: efforts.len(), expected: self.joints.len() });
        }
        if let Some((index, &value)) = efforts.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(SimError::NonFinite { index, value });
        }
        self.data.ctrl_mut().copy_from_slice(efforts);
        self.data.step();
        Ok(())
    }

    /// Servos every joint toward `targets` with the PD law for one timestep (the robot's
    /// own PD in the loop, without the node suite); returns what the PD stage did.
    pub fn step_pd(&mut self, pd: &JointPd, targets: &[f64]) -> Result<PdStats, SimError> {
        let [mut q, mut qd, mut tau] = std::mem::take(&mut self.scratch);
        self.joint_positions(&mut q);
        self.joint_velocities(&mut qd);
        let result = match pd.efforts(targets, &q, &qd, &mut tau) {
            Ok(stats) => self.step(&tau).map(|()| stats),
            Err(e) => Err(SimError::Pd(e)),
        };
        self.scratch = [q, qd, tau];
        result
    }

    /// World position of the base (the paper's COM point B).
    pub fn base_position(&self) -> [f64; 3] {
        self.data.xpos()[self.base_body]
    }

    /// Base orientation `[w, x, y, z]` in the world.
    pub fn base_quat_wxyz(&self) -> [f64; 4] {
        self.data.xquat()[self.base_body]
    }

    /// Roll and pitch of the base (rad, ZYX Euler, FLU): the math crate's [`l04_math::roll_pitch`]
    /// of the base orientation, as the fall detector and the policy compute them.
    pub fn base_roll_pitch(&self) -> (f64, f64) {
        let [w, x, y, z] = self.base_quat_wxyz();
        l04_math::roll_pitch(&nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)))
    }

    pub fn imu(&self) -> ImuReading {
        let s = self.data.sensordata();
        let [q, g, a] = self.imu;
        ImuReading { quat_wxyz: [s[q], s[q + 1], s[q + 2], s[q + 3]], gyro_radps: [s[g], s[g + 1], s[g + 2]], accel_mps2: [s[a], s[a + 1], s[a + 2]] }
    }

    /// A world point expressed in the paper frame of the base (origin B, x fwd, y left, z down).
    fn world_to_paper(&self, world: [f64; 3]) -> [f64; 3] {
        let p = self.data.xpos()[self.base_body];
        let m = self.data.xmat()[self.base_body];
        let d = [world[0] - p[0], world[1] - p[1], world[2] - p[2]];
        // Body-frame coordinates are Rᵀ·d (xmat is row-major body→world).
        let body = [0, 1, 2].map(|c| m[c] * d[0] + m[3 + c] * d[1] + m[6 + c] * d[2]);
        [body[0], body[1], -body[2]]
    }

    /// The `l_foot`/`r_foot` site in the paper frame of the base (valid after kinematics).
    pub fn foot_site_paper(&self, side: Side) -> [f64; 3] {
        self.world_to_paper(self.data.site_xpos()[self.foot_sites[side]])
    }

    /// Midpoint of a leg's two rod-tip geoms in the paper frame of the base (valid after kinematics).
    pub fn rod_tip_midpoint_paper(&self, side: Side) -> [f64; 3] {
        let xpos = self.data.geom_xpos();
        let [front, back] = self.rod_tips[side].map(|g| xpos[g]);
        self.world_to_paper([0, 1, 2].map(|i| 0.5 * (front[i] + back[i])))
    }

    /// How high a leg's lower rod tip is above the floor plane z = 0: its sphere's lowest
    /// point (m; valid after kinematics or a step). ~0 on the ground, the clearance in a swing.
    pub fn rod_tip_clearance_m(&self, side: Side) -> f64 {
        let (xpos, size) = (self.data.geom_xpos(), self.data.model().geom_size());
        self.rod_tips[side].iter().map(|&g| xpos[g][2] - size[g][0]).fold(f64::INFINITY, f64::min)
    }

    /// The robot's mass (kg), with the physics variation in force.
    pub fn total_mass_kg(&self) -> f64 {
        self.data.model().body_mass().iter().sum()
    }

    /// A force (N, world frame) on the base's centre of mass until changed; zero to release.
    pub fn set_base_force(&mut self, force_world_n: [f64; 3]) {
        let f = &mut self.data.xfrc_applied_mut()[self.base_body];
        f[..3].copy_from_slice(&force_world_n);
        f[3..].fill(0.0);
    }

    /// Holds the floating base at a pose, at rest (the hanging bring-up rig): call after each
    /// step. The joints stay free; only the root joint is pinned.
    pub fn pin_base(&mut self, position: [f64; 3], quat_wxyz: [f64; 4]) {
        self.set_base_pose(position, quat_wxyz);
        let v = self.root_dof;
        self.data.qvel_mut()[v..v + 6].fill(0.0);
        self.data.forward();
    }

    /// Base linear velocity (world frame, m/s) and angular velocity (base frame, rad/s), from
    /// the free joint's qvel (MuJoCo: linear in world, angular in the body frame).
    pub fn base_velocity(&self) -> ([f64; 3], [f64; 3]) {
        let v = &self.data.qvel()[self.root_dof..self.root_dof + 6];
        ([v[0], v[1], v[2]], [v[3], v[4], v[5]])
    }

    /// FNV-1a over the bits of `qpos` and `qvel`: equal hashes mean bit-identical states.
    pub fn state_hash(&self) -> u64 {
        l04_math::fnv1a64(self.data.qpos().iter().chain(self.data.qvel()).flat_map(|v| v.to_bits().to_le_bytes()))
    }
}
