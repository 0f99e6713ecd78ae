//! models/l04.xml and models/l04.urdf are exactly what params/robot.yaml generates: they cannot drift.

use std::path::Path;

/// `models/<file>` is what `generate` makes of params/.
fn assert_generated(file: &str, generate: fn(&l04_params::Robot) -> String) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let params = l04_params::Params::load(&root.join("params")).unwrap_or_else(|e| panic!("{e}"));
    let committed = std::fs::read_to_string(root.join("models").join(file)).unwrap();
    assert!(generate(&params.robot) == committed, "models/{file} differs from what params/ generates: run `cargo run -p l04 -- gen-model` and commit it");
}

#[test]
fn the_committed_model_is_generated_from_params() {
    assert_generated("l04.xml", l04_model::generate_mjcf);
}

#[test]
fn the_committed_urdf_is_generated_from_params() {
    assert_generated("l04.urdf", l04_model::generate_urdf);
}

#[test]
fn generation_follows_the_params() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let params = l04_params::Params::load(&root.join("params")).unwrap();
    let xml = l04_model::generate_mjcf(&params.robot);
    let g = &params.robot.params.geometry;
    // The hip geometry and the effort limits appear as the params say.
    assert!(xml.contains(&format!(r#"<body name="roll_link_l" pos="0 {} 0">"#, g.hip_a_m)));
    assert!(xml.contains(&format!(r#"<body name="thigh_r" pos="0 {} {}">"#, -g.hip_c_m, -g.hip_b_m)));
    assert!(xml.contains(&format!(r#"<body name="yaw_carrier_l" pos="0 0 {}">"#, -g.com_to_o_m)));
    let roll = params.robot.joint("hip_roll").unwrap();
    assert!(xml.contains(&format!(r#"<motor name="hip_roll" tendon="hip_roll" ctrlrange="{} {}"/>"#, -roll.effort_max, roll.effort_max)));
    assert!(xml.contains(r#"<joint name="hip_roll_pair" joint1="hip_roll_l" joint2="hip_roll_r" polycoef="0 1 0 0 0"/>"#));
    // Actuators come in canonical order.
    let motors: Vec<&str> = xml.lines().filter_map(|l| l.trim().strip_prefix(r#"<motor name=""#)).map(|l| &l[..l.find('"').unwrap()]).collect();
    let names: Vec<&str> = params.robot.joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(motors, names);
}
