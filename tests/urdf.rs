//! models/l04.urdf as a ROS tool reads it: yourdfpy, a parser no one here wrote
//! (tests/urdf_fk.py), poses it from canonical joint values. Its actuated joints are
//! robot.yaml's (so /joint_states alone drives it), its mass is the MJCF's, and its feet sit
//! where the math crate's forward kinematics puts the foot point F.

use std::io::Write;
use std::process::{Command, Stdio};

use l04_math::{LowerJoint, Side};
use l04_tests::{Rng, model_path, params, peer_python, workspace_root};
use serde_json::{Value, json};

#[test]
fn yourdfpy_poses_the_urdf_feet_where_the_kinematics_put_them() {
    let params = params();
    let robot = &params.robot;
    let legs = robot.leg_model();
    let mut rng = Rng::new(19);
    // Flat-foot poses as the gait commands them, half of them with the rods pulled apart (a
    // pitched foot: F is still the tips' midpoint) and the upper body anywhere in range.
    let poses: Vec<_> = (0..24)
        .map(|i| {
            let mut lower = legs.sample_flat_foot_joints(&mut rng, 0.03);
            if i % 2 == 1 {
                for side in Side::BOTH {
                    let [front, back] = LowerJoint::rods(side);
                    let spread = rng.symmetric(0.02);
                    lower.set(front, lower.get(front) + spread);
                    lower.set(back, lower.get(back) - spread);
                }
            }
            lower
        })
        .collect();
    let configs: Vec<Value> = poses
        .iter()
        .map(|lower| {
            let mut config = serde_json::Map::new();
            for joint in robot.joints() {
                config.insert(joint.name.clone(), json!(rng.in_interval(joint.position)));
            }
            for joint in LowerJoint::ALL {
                config.insert(joint.name().to_owned(), json!(lower.get(joint)));
            }
            Value::Object(config)
        })
        .collect();
    let urdf = workspace_root().join("models/l04.urdf");
    let request = json!({ "urdf": urdf, "configs": configs });
    let mut child = Command::new(peer_python())
        .arg(workspace_root().join("tests/urdf_fk.py"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("start tests/urdf_fk.py");
    child.stdin.take().expect("piped").write_all(request.to_string().as_bytes()).expect("write the request");
    let output = child.wait_with_output().expect("urdf_fk.py ran");
    assert!(output.status.success(), "urdf_fk.py failed: {}", output.status);
    let answer: Value = serde_json::from_slice(&output.stdout).expect("urdf_fk.py answers JSON");

    let mut actuated: Vec<&str> = answer["actuated"].as_array().expect("actuated").iter().map(|v| v.as_str().expect("name")).collect();
    let mut canonical: Vec<&str> = robot.joints().iter().map(|j| j.name.as_str()).collect();
    actuated.sort_unstable();
    canonical.sort_unstable();
    assert_eq!(actuated, canonical, "the URDF's actuated joints are robot.yaml's joints");

    let mjcf_mass = l04_sim::L04Sim::load(&model_path(), robot).expect("the MJCF loads").total_mass_kg();
    let urdf_mass = answer["mass_kg"].as_f64().expect("mass");
    assert!((urdf_mass - mjcf_mass).abs() < 1e-9, "URDF {urdf_mass} kg, MJCF {mjcf_mass} kg");

    let feet = answer["feet"].as_array().expect("feet");
    assert_eq!(feet.len(), poses.len());
    for (lower, feet) in poses.iter().zip(feet) {
        let fk = legs.forward(lower);
        for (side, urdf_foot) in Side::BOTH.into_iter().zip(feet.as_array().expect("two feet")) {
            // The math crate's paper frame has z down; the URDF's base frame is FLU.
            let [x, y, z] = fk[side].foot_m;
            let expected = [x, y, -z];
            for (axis, want) in expected.iter().enumerate() {
                let got = urdf_foot[axis].as_f64().expect("coordinate");
                assert!((got - want).abs() < 1e-4, "{side:?} foot axis {axis}: URDF {got}, FK {want} at {lower:?}");
            }
        }
    }
}
