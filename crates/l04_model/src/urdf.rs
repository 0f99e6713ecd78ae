//! The L04's kinematic tree for ROS tools: `models/l04.urdf` (robot_state_publisher, RViz,
//! Foxglove) and the link poses /tf carries, from one [`KinematicTree`] built from the same
//! params as the MJCF, with the same tree, masses, inertias and shapes.
//!
//! The joints carry the names /joint_states uses, so a standard robot_state_publisher poses
//! the robot from /joint_states alone:
//! * a split pair's first member is the canonical joint (`hip_yaw` is the MJCF's
//!   `hip_yaw_l`); the second (`hip_yaw_r`) mimics it;
//! * the foot point F, the midpoint of the rod tips, hangs off the thigh on two chained mimic
//!   slides along the leg, half of each rod (`leg_l_front` = ½ rod_front_l, then `leg_l` =
//!   ½ rod_back_l), so the link `foot_l` sits at F.
//!
//! Where the frames differ from the MJCF's bodies: a rod's link frame is at its tip, and
//! `foot_*` at F (the MJCF's sit where the stance puts them, `ref`). URDF has no capsule (a
//! cylinder and two spheres here) and no armature.

use l04_math::{LowerJoint, Side};
use l04_params::{BodyParams, Joint, JointKind, Robot};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::xml::XmlText;
use crate::{BASE_BODY, IMU_SITE, centre_of_mass, mirror, shape, side_suffix, thigh_half_m, v3, virtual_leg_joint};

/// The URDF link of a leg's foot point F.
pub fn foot_link(side: Side) -> String {
    format!("foot_{}", side_suffix(side))
}

/// Builds the URDF text. Deterministic: the same params give the same bytes.
pub fn generate_urdf(robot: &Robot) -> String {
    KinematicTree::of(robot).to_urdf(&robot.params.name)
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Geometry {
    /// Full extents (m), as URDF gives them.
    Box([f64; 3]),
    Sphere {
        radius_m: f64,
    },
    /// Along the shape's z axis, centred on its origin.
    Cylinder {
        radius_m: f64,
        length_m: f64,
    },
}

/// A visual, and a collision of the same shape where it touches the floor.
#[derive(Clone, Debug, PartialEq)]
pub struct Shape {
    pub name: String,
    pub at_m: [f64; 3],
    pub rpy: [f64; 3],
    pub geometry: Geometry,
    /// The MJCF's body geoms and the rod tips touch the floor; roll links and rod shafts do not.
    pub contact: bool,
    pub material: &'static str,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Inertial {
    pub at_m: [f64; 3],
    pub mass_kg: f64,
    /// Principal moments about axes parallel to the link's.
    pub inertia_kgm2: [f64; 3],
}

#[derive(Clone, Debug, PartialEq)]
pub struct Link {
    pub name: String,
    pub inertial: Option<Inertial>,
    pub shapes: Vec<Shape>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Motion {
    Fixed,
    Revolute,
    Prismatic,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    pub lower: f64,
    pub upper: f64,
    pub effort: f64,
    pub velocity: f64,
    pub damping: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct TreeJoint {
    pub name: String,
    pub motion: Motion,
    pub parent: String,
    pub child: String,
    /// The child frame's origin in the parent's at a zero joint value (no rotation: every
    /// L04 frame is parallel to its parent's there).
    pub at_m: [f64; 3],
    pub axis: [f64; 3],
    pub limits: Option<Limits>,
    /// `(joint, multiplier)`: this joint's value is the other one's times the multiplier.
    pub mimic: Option<(String, f64)>,
}

impl TreeJoint {
    /// The child frame in the parent's at joint value `q` (rad or m).
    pub fn pose(&self, q: f64) -> Isometry3<f64> {
        let at = Vector3::from(self.at_m);
        let axis = Vector3::from(self.axis);
        match self.motion {
            Motion::Fixed => Isometry3::from_parts(Translation3::from(at), UnitQuaternion::identity()),
            Motion::Revolute => Isometry3::from_parts(Translation3::from(at), UnitQuaternion::from_scaled_axis(axis * q)),
            Motion::Prismatic => Isometry3::from_parts(Translation3::from(at + axis * q), UnitQuaternion::identity()),
        }
    }
}

/// The robot as links and the joints between them, rooted at the base.
#[derive(Clone, Debug, PartialEq)]
pub struct KinematicTree {
    pub links: Vec<Link>,
    pub joints: Vec<TreeJoint>,
}

impl KinematicTree {
    pub fn of(robot: &Robot) -> Self {
        let mut b = TreeBuilder { robot, tree: KinematicTree { links: Vec::new(), joints: Vec::new() } };
        b.build();
        b.tree
    }

    /// Each joint's child frame in its parent's, as /tf carries them, for canonical joint
    /// values (`value(name)`; a mimic joint follows its joint). `None` for a joint `value`
    /// has no value for.
    pub fn poses(&self, value: impl Fn(&str) -> Option<f64>) -> impl Iterator<Item = (&TreeJoint, Option<Isometry3<f64>>)> {
        self.joints.iter().map(move |j| {
            let q = match (&j.mimic, j.motion) {
                (_, Motion::Fixed) => Some(0.0),
                (Some((of, multiplier)), _) => value(of).map(|q| multiplier * q),
                (None, _) => value(&j.name),
            };
            (j, q.map(|q| j.pose(q)))
        })
    }

    pub fn to_urdf(&self, robot_name: &str) -> String {
        let mut xml = XmlText::new();
        xml.line(r#"<?xml version="1.0"?>"#);
        xml.line(&format!("<!-- GENERATED by `l04 gen-model` from params/robot.yaml ({robot_name}). Do not edit: change params/ and regenerate. -->"));
        xml.open(&format!(r#"<robot name="{robot_name}">"#));
        xml.line(r#"<material name="body"><color rgba="0.42 0.52 0.72 1"/></material>"#);
        xml.line(r#"<material name="tip"><color rgba="0.2 0.2 0.25 1"/></material>"#);
        for link in &self.links {
            write_link(&mut xml, link);
        }
        for joint in &self.joints {
            write_joint(&mut xml, joint);
        }
        xml.close("robot");
        xml.finish()
    }
}

fn write_link(xml: &mut XmlText, link: &Link) {
    if link.inertial.is_none() && link.shapes.is_empty() {
        xml.line(&format!(r#"<link name="{}"/>"#, link.name));
        return;
    }
    xml.open(&format!(r#"<link name="{}">"#, link.name));
    if let Some(i) = &link.inertial {
        let [ixx, iyy, izz] = i.inertia_kgm2;
        xml.open("<inertial>");
        xml.line(&format!(r#"<origin xyz="{}"/>"#, v3(i.at_m)));
        xml.line(&format!(r#"<mass value="{}"/>"#, i.mass_kg));
        xml.line(&format!(r#"<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>"#));
        xml.close("inertial");
    }
    for s in &link.shapes {
        let origin = format!(r#"<origin xyz="{}" rpy="{}"/>"#, v3(s.at_m), v3(s.rpy));
        let geometry = match s.geometry {
            Geometry::Box(size) => format!(r#"<box size="{}"/>"#, v3(size)),
            Geometry::Sphere { radius_m } => format!(r#"<sphere radius="{radius_m}"/>"#),
            Geometry::Cylinder { radius_m, length_m } => format!(r#"<cylinder radius="{radius_m}" length="{length_m}"/>"#),
        };
        xml.open(&format!(r#"<visual name="{}">"#, s.name));
        xml.line(&origin);
        xml.line(&format!("<geometry>{geometry}</geometry>"));
        xml.line(&format!(r#"<material name="{}"/>"#, s.material));
        xml.close("visual");
        if s.contact {
            xml.open(&format!(r#"<collision name="{}">"#, s.name));
            xml.line(&origin);
            xml.line(&format!("<geometry>{geometry}</geometry>"));
            xml.close("collision");
        }
    }
    xml.close("link");
}

fn write_joint(xml: &mut XmlText, j: &TreeJoint) {
    let kind = match j.motion {
        Motion::Fixed => "fixed",
        Motion::Revolute => "revolute",
        Motion::Prismatic => "prismatic",
    };
    xml.open(&format!(r#"<joint name="{}" type="{kind}">"#, j.name));
    xml.line(&format!(r#"<parent link="{}"/>"#, j.parent));
    xml.line(&format!(r#"<child link="{}"/>"#, j.child));
    xml.line(&format!(r#"<origin xyz="{}"/>"#, v3(j.at_m)));
    if j.motion != Motion::Fixed {
        xml.line(&format!(r#"<axis xyz="{}"/>"#, v3(j.axis)));
    }
    if let Some(l) = &j.limits {
        xml.line(&format!(r#"<limit lower="{}" upper="{}" effort="{}" velocity="{}"/>"#, l.lower, l.upper, l.effort, l.velocity));
        xml.line(&format!(r#"<dynamics damping="{}"/>"#, l.damping));
    }
    if let Some((of, multiplier)) = &j.mimic {
        xml.line(&format!(r#"<mimic joint="{of}" multiplier="{multiplier}"/>"#));
    }
    xml.close("joint");
}

struct TreeBuilder<'a> {
    robot: &'a Robot,
    tree: KinematicTree,
}

impl<'a> TreeBuilder<'a> {
    fn joint_params(&self, name: &str) -> &'a Joint {
        self.robot.joint(name).unwrap_or_else(|| panic!("validated params have joint `{name}`"))
    }

    /// A link with robot.yaml's body (mirrored for `side`, its centre shifted by `offset`).
    fn link(&mut self, name: &str, body: Option<(&BodyParams, Side, [f64; 3])>, shapes: Vec<Shape>) {
        let inertial =
            body.map(|(body, side, offset)| Inertial { at_m: centre_of_mass(body, side, offset), mass_kg: body.mass_kg, inertia_kgm2: body.inertia_kgm2 });
        self.tree.links.push(Link { name: name.to_owned(), inertial, shapes });
    }

    /// A moving joint with `limits_of`'s type and limits, scaled by the mimic multiplier.
    fn joint(&mut self, name: &str, (parent, child): (&str, &str), at_m: [f64; 3], axis: [f64; 3], limits_of: &Joint, mimic: Option<(&str, f64)>) {
        let (motion, scale) = match limits_of.kind {
            JointKind::Revolute => (Motion::Revolute, 1.0),
            JointKind::Prismatic => (Motion::Prismatic, mimic.map_or(1.0, |(_, m)| m)),
        };
        let limits = Limits {
            lower: scale * limits_of.position.min,
            upper: scale * limits_of.position.max,
            effort: limits_of.effort_max,
            velocity: scale * limits_of.velocity_max,
            damping: limits_of.damping,
        };
        self.tree.joints.push(TreeJoint {
            name: name.to_owned(),
            motion,
            parent: parent.to_owned(),
            child: child.to_owned(),
            at_m,
            axis,
            limits: Some(limits),
            mimic: mimic.map(|(of, m)| (of.to_owned(), m)),
        });
    }

    /// A canonical joint between two links (named as robot.yaml names it).
    fn canonical(&mut self, name: &str, parent: &str, child: &str, at_m: [f64; 3], axis: [f64; 3]) {
        let limits = self.joint_params(name);
        self.joint(name, (parent, child), at_m, axis, limits, None);
    }

    /// A split pair's member on `side`: the canonical joint on the left, its mimic on the right.
    fn split_member(&mut self, canonical: &str, side: Side, parent: &str, child: &str, at_m: [f64; 3], axis: [f64; 3]) {
        let limits = self.joint_params(canonical);
        let [_, right] = limits.split_pair.clone().expect("validated split pair");
        match side {
            Side::Left => self.joint(canonical, (parent, child), at_m, axis, limits, None),
            Side::Right => self.joint(&right, (parent, child), at_m, axis, limits, Some((canonical, 1.0))),
        }
    }

    fn build(&mut self) {
        let p = &self.robot.params;
        let box_of = |half: [f64; 3]| Geometry::Box(half.map(|h| 2.0 * h));
        let torso = vec![
            solid("torso", shape::TORSO_AT_M, box_of(shape::TORSO_HALF_M), true, "body"),
            solid("pelvis", shape::PELVIS_AT_M, box_of(shape::PELVIS_HALF_M), true, "body"),
        ];
        self.link(BASE_BODY, Some((&p.bodies.torso, Side::Left, [0.0; 3])), torso);
        self.link(IMU_SITE, None, Vec::new());
        self.tree.joints.push(TreeJoint {
            name: format!("{IMU_SITE}_joint"),
            motion: Motion::Fixed,
            parent: BASE_BODY.to_owned(),
            child: IMU_SITE.to_owned(),
            at_m: [0.0; 3],
            axis: [0.0; 3],
            limits: None,
            mimic: None,
        });
        self.head();
        for side in Side::BOTH {
            self.arm(side);
        }
        for side in Side::BOTH {
            self.leg(side);
        }
    }

    fn head(&mut self) {
        let p = &self.robot.params;
        let (bodies, ub) = (&p.bodies, &p.upper_body);
        self.link("neck", Some((&bodies.neck, Side::Left, [0.0; 3])), Vec::new());
        self.canonical("head_yaw", BASE_BODY, "neck", ub.neck_m, [0.0, 0.0, 1.0]);
        let head = vec![solid("head", ub.head_offset_m, Geometry::Sphere { radius_m: shape::HEAD_RADIUS_M }, true, "body")];
        self.link("head", Some((&bodies.head, Side::Left, ub.head_offset_m)), head);
        self.canonical("head_pitch", "neck", "head", [0.0; 3], [0.0, 1.0, 0.0]);
    }

    fn arm(&mut self, side: Side) {
        let p = &self.robot.params;
        let (bodies, ub) = (&p.bodies, &p.upper_body);
        let s = side_suffix(side);
        let (upper, fore) = (ub.upper_arm_length_m, ub.forearm_length_m);
        let (shoulder, upper_arm, forearm) = (format!("shoulder_{s}"), format!("upper_arm_{s}"), format!("forearm_{s}"));
        self.link(&shoulder, Some((&bodies.shoulder, side, [0.0; 3])), Vec::new());
        self.canonical(&format!("shoulder_pitch_{s}"), BASE_BODY, &shoulder, mirror(ub.shoulder_m, side), [0.0, 1.0, 0.0]);
        let shapes = capsule(&upper_arm, shape::UPPER_ARM_RADIUS_M, [0.0; 3], [0.0, 0.0, -upper], true);
        self.link(&upper_arm, Some((&bodies.upper_arm, side, [0.0; 3])), shapes);
        self.canonical(&format!("shoulder_roll_{s}"), &shoulder, &upper_arm, [0.0; 3], [1.0, 0.0, 0.0]);
        let shapes = capsule(&forearm, shape::FOREARM_RADIUS_M, [0.0; 3], [0.0, 0.0, -fore], true);
        self.link(&forearm, Some((&bodies.forearm, side, [0.0; 3])), shapes);
        self.canonical(&format!("elbow_{s}"), &upper_arm, &forearm, [0.0, 0.0, -upper], [0.0, 1.0, 0.0]);
    }

    fn leg(&mut self, side: Side) {
        let p = &self.robot.params;
        let (g, bodies) = (&p.geometry, &p.bodies);
        let s = side_suffix(side);
        let sign = side.sign();
        let (yaw_carrier, roll_link, thigh) = (format!("yaw_carrier_{s}"), format!("roll_link_{s}"), format!("thigh_{s}"));
        self.link(&yaw_carrier, Some((&bodies.yaw_carrier, side, [0.0; 3])), Vec::new());
        self.split_member("hip_yaw", side, BASE_BODY, &yaw_carrier, [0.0, 0.0, -g.com_to_o_m], [0.0, 0.0, 1.0]);
        let shapes = capsule(&roll_link, shape::ROLL_LINK_RADIUS_M, [0.0; 3], [0.0, sign * g.hip_c_m, -g.hip_b_m], false);
        self.link(&roll_link, Some((&bodies.roll_link, side, [0.0; 3])), shapes);
        self.split_member("hip_roll", side, &yaw_carrier, &roll_link, [0.0, sign * g.hip_a_m, 0.0], [1.0, 0.0, 0.0]);
        let shapes = vec![solid(&thigh, [0.0, 0.0, -shape::THIGH_HALF_Z_M], Geometry::Box(thigh_half_m(g).map(|h| 2.0 * h)), true, "body")];
        self.link(&thigh, Some((&bodies.thigh, side, [0.0; 3])), shapes);
        self.canonical(LowerJoint::hip_pitch(side).name(), &roll_link, &thigh, [0.0, sign * g.hip_c_m, -g.hip_b_m], [0.0, 1.0, 0.0]);
        let rods = LowerJoint::rods(side);
        for (rod, x) in rods.iter().zip([0.5 * g.rod_spacing_m, -0.5 * g.rod_spacing_m]) {
            let name = rod.name();
            // The link frame is at the tip; the MJCF's rod frame is the stance length above it.
            let stance = self.joint_params(name).default;
            let mut shapes = capsule(&format!("{name}_shaft"), shape::ROD_RADIUS_M, [0.0, 0.0, stance - shape::ROD_SHAFT_TOP_M], [0.0; 3], false);
            shapes.push(solid(&crate::rod_tip_geom(name), [0.0; 3], Geometry::Sphere { radius_m: g.rod_tip_radius_m }, true, "tip"));
            self.link(name, Some((&bodies.rod, side, [0.0, 0.0, stance])), shapes);
            self.canonical(name, &thigh, name, [x, 0.0, 0.0], [0.0, 0.0, -1.0]);
        }
        // F = the rods' mean length down the leg: half of the front rod, then half of the back.
        let (leg, half, foot) = (virtual_leg_joint(side), format!("foot_half_{s}"), foot_link(side));
        let [front, back] = rods.map(|r| self.joint_params(r.name()));
        self.link(&half, None, Vec::new());
        self.joint(&format!("{leg}_front"), (&thigh, &half), [0.0; 3], [0.0, 0.0, -1.0], front, Some((front.name.as_str(), 0.5)));
        self.link(&foot, Some((&bodies.virtual_foot, side, [0.0; 3])), Vec::new());
        self.joint(leg, (&half, &foot), [0.0; 3], [0.0, 0.0, -1.0], back, Some((back.name.as_str(), 0.5)));
    }
}

fn solid(name: &str, at_m: [f64; 3], geometry: Geometry, contact: bool, material: &'static str) -> Shape {
    Shape { name: name.to_owned(), at_m, rpy: [0.0; 3], geometry, contact, material }
}

/// The MJCF's capsule `from → to`: a cylinder between the two points and a sphere on each.
fn capsule(name: &str, radius_m: f64, from: [f64; 3], to: [f64; 3], contact: bool) -> Vec<Shape> {
    let d = [to[0] - from[0], to[1] - from[1], to[2] - from[2]];
    let length_m = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    // The rotation taking the cylinder's z axis onto d: roll about x, then pitch about y.
    let rpy = [(-d[1] / length_m).asin(), d[0].atan2(d[2]), 0.0];
    let mid = [0.5 * (from[0] + to[0]), 0.5 * (from[1] + to[1]), 0.5 * (from[2] + to[2])];
    let cap = |suffix: &str, at_m| solid(&format!("{name}_{suffix}"), at_m, Geometry::Sphere { radius_m }, contact, "body");
    vec![
        Shape { name: name.to_owned(), at_m: mid, rpy, geometry: Geometry::Cylinder { radius_m, length_m }, contact, material: "body" },
        cap("cap0", from),
        cap("cap1", to),
    ]
}
