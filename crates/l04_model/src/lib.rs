//! # l04_model — the MuJoCo model and the URDF, generated from `params/robot.yaml`
//!
//! `models/l04.xml` and `models/l04.urdf` ([`urdf`]) are *generated* by `l04 gen-model` from
//! the robot params, and a test regenerates them and fails on any difference, so the models
//! and `params/` cannot drift.
//!
//! Structure (FLU, world z up): a floating `base` at the paper's COM point B with the `imu`
//! site; head and arms; per leg `yaw_carrier_* (hip_yaw_*) → roll_link_* (hip_roll_*) →
//! thigh_* (hip_pitch_*) → rod_front_*, rod_back_* (slides) and foot_* (the passive slide
//! `leg_*` carrying the site `*_foot` at the virtual foot point F).
//! * The split pairs `hip_yaw_l/r` and `hip_roll_l/r` are held equal by joint equalities and
//!   driven by one motor each through a fixed tendon with coefficients ½, ½ (so the motor
//!   effort is the pair's total, as for the canonical joint: power τ·q̇ = τ_L q̇ + τ_R q̇).
//! * `leg_*` is held at the mean of the two rods by a tendon equality, so `*_foot` sits at
//!   the midpoint of the rod tips; it has negligible mass and no actuator.
//! * Only the spherical rod tips collide, and only with the floor.
//! * Actuators appear in canonical joint order: actuator `i` drives canonical joint `i`.

pub mod urdf;
mod xml;

use std::fmt::Write as _;

use l04_math::{LowerJoint, Side};
use l04_params::{BodyParams, GeometryParams, Joint, JointKind, Robot};

pub use urdf::{KinematicTree, foot_link, generate_urdf};
use xml::XmlText;

/// The keyframe holding the default stance on the floor.
pub const STAND_KEYFRAME: &str = "stand";
/// Name of the floating base body and of its free joint.
pub const BASE_BODY: &str = "base";
pub const ROOT_JOINT: &str = "root";
pub const IMU_SITE: &str = "imu";
pub const IMU_QUAT_SENSOR: &str = "imu_quat";
pub const IMU_GYRO_SENSOR: &str = "imu_gyro";
pub const IMU_ACC_SENSOR: &str = "imu_acc";

/// The MJCF site at the virtual foot point F of a leg.
pub fn foot_site(side: Side) -> &'static str {
    match side {
        Side::Left => "l_foot",
        Side::Right => "r_foot",
    }
}

/// The passive slide that carries a leg's foot site.
pub fn virtual_leg_joint(side: Side) -> &'static str {
    match side {
        Side::Left => "leg_l",
        Side::Right => "leg_r",
    }
}

/// Body geoms (torso, pelvis, head, arms, thighs) touch the floor, and only the floor (they
/// have no contact type of their own, so they never touch each other): a fallen robot lies on
/// the ground instead of sinking through it. Standing and walking, only the rod tips touch.
const BODY_CONTACT: &str = r#" contype="0" conaffinity="1" condim="3""#;

/// The contact geom at the tip of a rod (`front` or `back`).
pub fn rod_tip_geom(rod_joint: &str) -> String {
    format!("{rod_joint}_tip")
}

/// The `l`/`r` suffix of per-side MJCF names (bodies, split-pair members).
pub fn side_suffix(side: Side) -> &'static str {
    match side {
        Side::Left => "l",
        Side::Right => "r",
    }
}

/// The body shapes (MJCF geoms, URDF visuals and collisions), in each link's frame: the one
/// place both generators take them from. [A] like the masses: the L04's CAD is not public.
mod shape {
    /// Torso and pelvis boxes on the base (half extents and centre, m).
    pub const TORSO_HALF_M: [f64; 3] = [0.08, 0.12, 0.14];
    pub const TORSO_AT_M: [f64; 3] = [0.0, 0.0, 0.14];
    pub const PELVIS_HALF_M: [f64; 3] = [0.05, 0.1, 0.03];
    pub const PELVIS_AT_M: [f64; 3] = [0.0, 0.0, -0.14];
    pub const HEAD_RADIUS_M: f64 = 0.09;
    pub const UPPER_ARM_RADIUS_M: f64 = 0.035;
    pub const FOREARM_RADIUS_M: f64 = 0.03;
    /// The roll link: a capsule from the roll axis A to the pitch axis C.
    pub const ROLL_LINK_RADIUS_M: f64 = 0.025;
    /// The thigh box: as wide as the rods' spacing plus this each side, centred half its
    /// height below C.
    pub const THIGH_X_MARGIN_M: f64 = 0.02;
    pub const THIGH_HALF_Y_M: f64 = 0.03;
    pub const THIGH_HALF_Z_M: f64 = 0.13;
    /// A rod's shaft: from this far below C at the stance down to its tip.
    pub const ROD_RADIUS_M: f64 = 0.012;
    pub const ROD_SHAFT_TOP_M: f64 = 0.1;
}

fn v3(v: [f64; 3]) -> String {
    format!("{} {} {}", v[0], v[1], v[2])
}

fn thigh_half_m(g: &GeometryParams) -> [f64; 3] {
    [0.5 * g.rod_spacing_m + shape::THIGH_X_MARGIN_M, shape::THIGH_HALF_Y_M, shape::THIGH_HALF_Z_M]
}

/// A body's centre of mass in its link frame: robot.yaml's, mirrored for `side`, shifted by
/// `offset` (where a generator's link frame is not the one robot.yaml's centre is given in).
fn centre_of_mass(body: &BodyParams, side: Side, offset: [f64; 3]) -> [f64; 3] {
    let com = mirror(body.com_m, side);
    [com[0] + offset[0], com[1] + offset[1], com[2] + offset[2]]
}

fn mirror(v: [f64; 3], side: Side) -> [f64; 3] {
    [v[0], side.sign() * v[1], v[2]]
}

/// Builds the MJCF text. Deterministic: the same params give the same bytes.
pub fn generate_mjcf(robot: &Robot) -> String {
    Generator::new(robot).run()
}

struct Generator<'a> {
    robot: &'a Robot,
    xml: XmlText,
    /// MJCF joints in tree order with their stand value: the keyframe's qpos layout.
    qpos: Vec<(String, Vec<f64>)>,
}

impl<'a> Generator<'a> {
    fn new(robot: &'a Robot) -> Self {
        Self { robot, xml: XmlText::new(), qpos: Vec::new() }
    }

    fn joint_params(&self, name: &str) -> &'a Joint {
        self.robot.joint(name).unwrap_or_else(|| panic!("validated params have joint `{name}`"))
    }

    fn inertial(&mut self, body: &BodyParams, side: Side, offset: [f64; 3]) {
        let pos = centre_of_mass(body, side, offset);
        self.xml.line(&format!(r#"<inertial pos="{}" mass="{}" diaginertia="{}"/>"#, v3(pos), body.mass_kg, v3(body.inertia_kgm2)));
    }

    /// An MJCF joint for a canonical joint (or a split-pair member of `canonical`).
    fn joint(&mut self, mjcf_name: &str, canonical: &str, axis: [f64; 3]) {
        let j = self.joint_params(canonical);
        let kind = match j.kind {
            JointKind::Revolute => "hinge",
            JointKind::Prismatic => "slide",
        };
        // Slides take `ref` = the default so the body frames below are drawn at the stance.
        let reference = if j.kind == JointKind::Prismatic { format!(r#" ref="{}""#, j.default) } else { String::new() };
        self.xml.line(&format!(
            r#"<joint name="{mjcf_name}" type="{kind}" axis="{}" range="{} {}"{reference} armature="{}" damping="{}"/>"#,
            v3(axis),
            j.position.min,
            j.position.max,
            j.armature,
            j.damping
        ));
        self.qpos.push((mjcf_name.to_owned(), vec![j.default]));
    }

    fn run(mut self) -> String {
        let robot = self.robot;
        let p = &robot.params;
        let sim = &p.simulation;
        let base_z = self.stand_base_height();
        self.xml.line(&format!("<!-- GENERATED by `l04 gen-model` from params/robot.yaml ({}). Do not edit: change params/ and regenerate. -->", p.name));
        self.xml.open(r#"<mujoco model="l04">"#);
        self.xml.line(r#"<compiler angle="radian" autolimits="true"/>"#);
        self.xml.line(&format!(r#"<option timestep="{}" integrator="implicitfast"/>"#, sim.timestep_s));
        self.xml.open("<default>");
        self.xml.line(r#"<geom contype="0" conaffinity="0" rgba="0.42 0.52 0.72 1"/>"#);
        self.xml.line(&format!(
            r#"<equality solref="{} {}" solimp="{}"/>"#,
            sim.equality_solref[0],
            sim.equality_solref[1],
            sim.equality_solimp.map(|v| v.to_string()).join(" ")
        ));
        self.xml.close("default");
        // Where the viewer's free camera starts: on the robot, 2.6 m away (1.5 × extent), from
        // the front left and slightly above. Visual only.
        self.xml.line(r#"<statistic center="0 0 0.55" extent="1.73"/>"#);
        self.xml.open("<visual>");
        self.xml.line(r#"<global azimuth="135" elevation="-15"/>"#);
        self.xml.close("visual");
        // A checkered floor (0.5 m squares) for the renderer and the viewer: without it a
        // walk seen by a camera that follows the base shows no motion. Visual only.
        self.xml.open("<asset>");
        self.xml.line(r#"<texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.85" rgb2="0.12 0.16 0.22" width="32" height="192"/>"#);
        self.xml.line(r#"<texture name="floor" type="2d" builtin="checker" rgb1="0.9 0.9 0.86" rgb2="0.74 0.74 0.7" width="64" height="64"/>"#);
        self.xml.line(r#"<material name="floor" texture="floor" texrepeat="2 2" texuniform="true"/>"#);
        self.xml.close("asset");
        self.xml.open("<worldbody>");
        self.xml.line(r#"<light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>"#);
        self.xml.line(&format!(
            r#"<geom name="floor" type="plane" size="0 0 0.05" contype="1" conaffinity="0" friction="{} 0.005 0.0001" material="floor" rgba="1 1 1 1"/>"#,
            sim.foot_friction
        ));
        self.xml.open(&format!(r#"<body name="{BASE_BODY}" pos="0 0 {base_z}">"#));
        self.xml.line(&format!(r#"<freejoint name="{ROOT_JOINT}"/>"#));
        self.qpos.push((ROOT_JOINT.to_owned(), vec![0.0, 0.0, base_z, 1.0, 0.0, 0.0, 0.0]));
        self.inertial(&p.bodies.torso, Side::Left, [0.0; 3]);
        self.xml.line(&format!(r#"<geom name="torso" type="box" size="{}" pos="{}"{BODY_CONTACT}/>"#, v3(shape::TORSO_HALF_M), v3(shape::TORSO_AT_M)));
        self.xml.line(&format!(r#"<geom name="pelvis" type="box" size="{}" pos="{}"{BODY_CONTACT}/>"#, v3(shape::PELVIS_HALF_M), v3(shape::PELVIS_AT_M)));
        self.xml.line(&format!(r#"<site name="{IMU_SITE}" pos="0 0 0" size="0.01"/>"#));
        self.head();
        for side in Side::BOTH {
            self.arm(side);
        }
        for side in Side::BOTH {
            self.leg(side);
        }
        self.xml.close("body");
        self.xml.close("worldbody");
        self.couplings();
        self.actuators();
        self.sensors();
        self.keyframe();
        self.xml.close("mujoco");
        self.xml.finish()
    }

    /// Base height with the default stance's rod tips touching the floor.
    fn stand_base_height(&self) -> f64 {
        let legs = self.robot.leg_model().forward(&self.robot.default_lower());
        legs.left.foot_m[2].max(legs.right.foot_m[2]) + self.robot.params.geometry.rod_tip_radius_m
    }

    fn head(&mut self) {
        let p = &self.robot.params;
        let (bodies, ub) = (&p.bodies, &p.upper_body);
        self.xml.open(&format!(r#"<body name="neck" pos="{}">"#, v3(ub.neck_m)));
        self.joint("head_yaw", "head_yaw", [0.0, 0.0, 1.0]);
        self.inertial(&bodies.neck, Side::Left, [0.0; 3]);
        self.xml.open(r#"<body name="head" pos="0 0 0">"#);
        self.joint("head_pitch", "head_pitch", [0.0, 1.0, 0.0]);
        self.inertial(&bodies.head, Side::Left, ub.head_offset_m);
        self.xml.line(&format!(r#"<geom name="head" type="sphere" size="{}" pos="{}"{BODY_CONTACT}/>"#, shape::HEAD_RADIUS_M, v3(ub.head_offset_m)));
        self.xml.close("body");
        self.xml.close("body");
    }

    fn arm(&mut self, side: Side) {
        let p = &self.robot.params;
        let (bodies, ub) = (&p.bodies, &p.upper_body);
        let s = side_suffix(side);
        let (upper, fore) = (ub.upper_arm_length_m, ub.forearm_length_m);
        self.xml.open(&format!(r#"<body name="shoulder_{s}" pos="{}">"#, v3(mirror(ub.shoulder_m, side))));
        self.joint(&format!("shoulder_pitch_{s}"), &format!("shoulder_pitch_{s}"), [0.0, 1.0, 0.0]);
        self.inertial(&bodies.shoulder, side, [0.0; 3]);
        self.xml.open(&format!(r#"<body name="upper_arm_{s}" pos="0 0 0">"#));
        self.joint(&format!("shoulder_roll_{s}"), &format!("shoulder_roll_{s}"), [1.0, 0.0, 0.0]);
        self.inertial(&bodies.upper_arm, side, [0.0; 3]);
        self.xml.line(&format!(
            r#"<geom name="upper_arm_{s}" type="capsule" size="{}" fromto="0 0 0 0 0 {}"{BODY_CONTACT}/>"#,
            shape::UPPER_ARM_RADIUS_M,
            -upper
        ));
        self.xml.open(&format!(r#"<body name="forearm_{s}" pos="0 0 {}">"#, -upper));
        self.joint(&format!("elbow_{s}"), &format!("elbow_{s}"), [0.0, 1.0, 0.0]);
        self.inertial(&bodies.forearm, side, [0.0; 3]);
        self.xml.line(&format!(r#"<geom name="forearm_{s}" type="capsule" size="{}" fromto="0 0 0 0 0 {}"{BODY_CONTACT}/>"#, shape::FOREARM_RADIUS_M, -fore));
        self.xml.close("body");
        self.xml.close("body");
        self.xml.close("body");
    }

    fn leg(&mut self, side: Side) {
        let p = &self.robot.params;
        let (g, bodies) = (&p.geometry, &p.bodies);
        let s = side_suffix(side);
        let sign = side.sign();
        let [yaw_l, yaw_r] = self.joint_params("hip_yaw").split_pair.clone().expect("validated split pair");
        let [roll_l, roll_r] = self.joint_params("hip_roll").split_pair.clone().expect("validated split pair");
        let (yaw, roll) = match side {
            Side::Left => (yaw_l, roll_l),
            Side::Right => (yaw_r, roll_r),
        };
        self.xml.open(&format!(r#"<body name="yaw_carrier_{s}" pos="0 0 {}">"#, -g.com_to_o_m));
        self.joint(&yaw, "hip_yaw", [0.0, 0.0, 1.0]);
        self.inertial(&bodies.yaw_carrier, side, [0.0; 3]);
        self.xml.open(&format!(r#"<body name="roll_link_{s}" pos="0 {} 0">"#, sign * g.hip_a_m));
        self.joint(&roll, "hip_roll", [1.0, 0.0, 0.0]);
        self.inertial(&bodies.roll_link, side, [0.0; 3]);
        self.xml.line(&format!(
            r#"<geom name="roll_link_{s}" type="capsule" size="{}" fromto="0 0 0 0 {} {}"/>"#,
            shape::ROLL_LINK_RADIUS_M,
            sign * g.hip_c_m,
            -g.hip_b_m
        ));
        self.xml.open(&format!(r#"<body name="thigh_{s}" pos="0 {} {}">"#, sign * g.hip_c_m, -g.hip_b_m));
        let pitch = LowerJoint::hip_pitch(side).name();
        self.joint(pitch, pitch, [0.0, 1.0, 0.0]);
        self.inertial(&bodies.thigh, side, [0.0; 3]);
        self.xml.line(&format!(r#"<geom name="thigh_{s}" type="box" size="{}" pos="0 0 {}"{BODY_CONTACT}/>"#, v3(thigh_half_m(g)), -shape::THIGH_HALF_Z_M));
        let rods = LowerJoint::rods(side);
        for (rod, x) in rods.iter().zip([0.5 * g.rod_spacing_m, -0.5 * g.rod_spacing_m]) {
            let name = rod.name();
            let length = self.joint_params(name).default;
            self.xml.open(&format!(r#"<body name="{name}" pos="{x} 0 0">"#));
            self.joint(name, name, [0.0, 0.0, -1.0]);
            self.inertial(&bodies.rod, side, [0.0; 3]);
            self.xml.line(&format!(
                r#"<geom name="{name}_shaft" type="capsule" size="{}" fromto="0 0 {} 0 0 {}"/>"#,
                shape::ROD_RADIUS_M,
                -shape::ROD_SHAFT_TOP_M,
                -length
            ));
            self.xml.line(&format!(
                r#"<geom name="{}" type="sphere" size="{}" pos="0 0 {}" contype="0" conaffinity="1" condim="3" friction="{} 0.005 0.0001" rgba="0.2 0.2 0.25 1"/>"#,
                rod_tip_geom(name),
                g.rod_tip_radius_m,
                -length,
                p.simulation.foot_friction
            ));
            self.xml.close("body");
        }
        let leg_ref = 0.5 * (self.joint_params(rods[0].name()).default + self.joint_params(rods[1].name()).default);
        let leg = virtual_leg_joint(side);
        self.xml.open(&format!(r#"<body name="foot_{s}" pos="0 0 0">"#));
        self.xml.line(&format!(r#"<joint name="{leg}" type="slide" axis="0 0 -1" ref="{leg_ref}" armature="0.001"/>"#));
        self.qpos.push((leg.to_owned(), vec![leg_ref]));
        self.inertial(&bodies.virtual_foot, side, [0.0, 0.0, -leg_ref]);
        self.xml.line(&format!(r#"<site name="{}" pos="0 0 {}" size="0.015" rgba="1 0.4 0.1 1"/>"#, foot_site(side), -leg_ref));
        self.xml.close("body");
        self.xml.close("body");
        self.xml.close("body");
        self.xml.close("body");
    }

    fn couplings(&mut self) {
        let pairs: Vec<(String, [String; 2])> = self.robot.joints().iter().filter_map(|j| j.split_pair.clone().map(|pair| (j.name.clone(), pair))).collect();
        self.xml.open("<tendon>");
        for (name, [l, r]) in &pairs {
            self.xml.open(&format!(r#"<fixed name="{name}">"#));
            self.xml.line(&format!(r#"<joint joint="{l}" coef="0.5"/>"#));
            self.xml.line(&format!(r#"<joint joint="{r}" coef="0.5"/>"#));
            self.xml.close("fixed");
        }
        for side in Side::BOTH {
            let [front, back] = LowerJoint::rods(side).map(LowerJoint::name);
            self.xml.open(&format!(r#"<fixed name="{}_mean">"#, virtual_leg_joint(side)));
            self.xml.line(&format!(r#"<joint joint="{}" coef="1"/>"#, virtual_leg_joint(side)));
            self.xml.line(&format!(r#"<joint joint="{front}" coef="-0.5"/>"#));
            self.xml.line(&format!(r#"<joint joint="{back}" coef="-0.5"/>"#));
            self.xml.close("fixed");
        }
        self.xml.close("tendon");
        self.xml.open("<equality>");
        for (name, [l, r]) in &pairs {
            self.xml.line(&format!(r#"<joint name="{name}_pair" joint1="{l}" joint2="{r}" polycoef="0 1 0 0 0"/>"#));
        }
        for side in Side::BOTH {
            let leg = virtual_leg_joint(side);
            self.xml.line(&format!(r#"<tendon name="{leg}_midpoint" tendon1="{leg}_mean"/>"#));
        }
        self.xml.close("equality");
    }

    fn actuators(&mut self) {
        self.xml.open("<actuator>");
        for j in self.robot.joints() {
            let target = if j.split_pair.is_some() { "tendon" } else { "joint" };
            let e = j.effort_max;
            self.xml.line(&format!(r#"<motor name="{0}" {target}="{0}" ctrlrange="{1} {e}"/>"#, j.name, -e));
        }
        self.xml.close("actuator");
    }

    fn sensors(&mut self) {
        self.xml.open("<sensor>");
        self.xml.line(&format!(r#"<framequat name="{IMU_QUAT_SENSOR}" objtype="site" objname="{IMU_SITE}"/>"#));
        self.xml.line(&format!(r#"<gyro name="{IMU_GYRO_SENSOR}" site="{IMU_SITE}"/>"#));
        self.xml.line(&format!(r#"<accelerometer name="{IMU_ACC_SENSOR}" site="{IMU_SITE}"/>"#));
        self.xml.close("sensor");
    }

    fn keyframe(&mut self) {
        let mut qpos = String::new();
        for (i, v) in self.qpos.iter().flat_map(|(_, v)| v.iter()).enumerate() {
            if i > 0 {
                qpos.push(' ');
            }
            let _ = write!(qpos, "{v}");
        }
        self.xml.open("<keyframe>");
        self.xml.line(&format!(r#"<key name="{STAND_KEYFRAME}" qpos="{qpos}"/>"#));
        self.xml.close("keyframe");
    }
}
