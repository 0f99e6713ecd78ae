//! The kinematic tree behind the URDF and /tf: composed from the base down, its foot links
//! sit where the math crate's forward kinematics puts the foot point F.

use std::collections::HashMap;
use std::path::Path;

use l04_math::{LowerJoint, SeededRng, Side};
use l04_model::{KinematicTree, foot_link};
use nalgebra::{Isometry3, Point3};

/// `link`'s frame in the base's, walking the tree's joints up from it.
fn in_base(tree: &KinematicTree, poses: &HashMap<&str, (&str, Isometry3<f64>)>, link: &str) -> Isometry3<f64> {
    let mut pose = Isometry3::identity();
    let mut at = link;
    while let Some((parent, joint)) = poses.get(at) {
        pose = joint * pose;
        at = parent;
    }
    assert_eq!(at, tree.links[0].name, "every link hangs off the base");
    pose
}

#[test]
fn the_trees_feet_are_the_forward_kinematics_feet() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let params = l04_params::Params::load(&root.join("params")).unwrap_or_else(|e| panic!("{e}"));
    let robot = &params.robot;
    let tree = KinematicTree::of(robot);
    let mut rng = SeededRng::new(3);
    for i in 0..64 {
        let mut lower = robot.leg_model().sample_flat_foot_joints(&mut rng, 0.03);
        if i % 2 == 1 {
            // A pitched foot: F is still the midpoint of the rod tips.
            let [front, back] = LowerJoint::rods(Side::Left);
            lower.set(front, lower.get(front) + 0.02);
            lower.set(back, lower.get(back) - 0.02);
        }
        let values: HashMap<&str, f64> = LowerJoint::ALL.iter().map(|&j| (j.name(), lower.get(j))).collect();
        let poses: HashMap<&str, (&str, Isometry3<f64>)> = tree
            .poses(|name| values.get(name).copied().or(Some(0.0)))
            .map(|(j, pose)| (j.child.as_str(), (j.parent.as_str(), pose.expect("every joint has a value"))))
            .collect();
        let fk = robot.leg_model().forward(&lower);
        for side in Side::BOTH {
            let foot = in_base(&tree, &poses, &foot_link(side)) * Point3::origin();
            let [x, y, z] = fk[side].foot_m;
            // The paper frame's z points down; the tree's base frame is FLU.
            let error = (foot - Point3::new(x, y, -z)).norm();
            assert!(error < 1e-9, "{side:?}: {error} m off at {lower:?}");
        }
    }
}

#[test]
fn a_joint_without_a_value_gives_no_pose_and_mimics_follow_their_joint() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let params = l04_params::Params::load(&root.join("params")).unwrap();
    let tree = KinematicTree::of(&params.robot);
    let poses: HashMap<&str, bool> = tree.poses(|name| (name == "hip_yaw").then_some(0.3)).map(|(j, p)| (j.name.as_str(), p.is_some())).collect();
    assert!(poses["hip_yaw"] && poses["hip_yaw_r"], "the mimic follows hip_yaw");
    assert!(poses["imu_joint"], "a fixed joint needs no value");
    assert!(!poses["hip_roll"] && !poses["leg_l"], "no value, no pose");
}
