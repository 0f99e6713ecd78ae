//! The committed policy walking in the training env (the deployed mapping): policy.yaml's
//! yaw trim keeps a forward walk straight and helps a walking turn, and leaves turning in
//! place alone (docs/training.md, "the yaw trim").

use std::path::{Path, PathBuf};

use l04_train::eval::{Evaluation, evaluate};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn walk(params: &Path, command: [f64; 3]) -> Evaluation {
    let model = std::fs::read(root().join("models/policy.onnx")).unwrap();
    let e = evaluate(params, &root().join("models/l04.xml"), Some(&model), command, 20.0, 0, None).unwrap();
    assert!(!e.fell, "fell at {command:?}: {e:?}");
    e
}

#[test]
fn the_yaw_trim_keeps_a_forward_walk_straight_and_helps_a_walking_turn() {
    let params = root().join("params");
    let policy_yaml = std::fs::read_to_string(params.join("policy.yaml")).unwrap();
    let off = tempfile::tempdir().unwrap();
    for file in std::fs::read_dir(&params).unwrap() {
        let file = file.unwrap().path();
        std::fs::copy(&file, off.path().join(file.file_name().unwrap())).unwrap();
    }
    let without = policy_yaml.replace("gain_per_s: 1.0 ", "gain_per_s: 0.0 ");
    assert_ne!(without, policy_yaml, "policy.yaml's trim gain is no longer 1.0: update the test");
    std::fs::write(off.path().join("policy.yaml"), without).unwrap();
    let wz = |p: &Path, c| walk(p, c).mean_velocity[2];

    let (straight, drifting) = (wz(&params, [0.3, 0.0, 0.0]), wz(off.path(), [0.3, 0.0, 0.0]));
    assert!(drifting.abs() > 0.015, "without the trim it walked straight ({drifting} rad/s): the test could not fail");
    // The trim's time constant is ~2.5 s: its first seconds alone are ~1/8 of the unasked turn
    // in a 20 s mean.
    assert!(straight.abs() < 0.02 && straight.abs() < 0.25 * drifting.abs(), "turned {straight} rad/s walking forward unasked (untrimmed {drifting})");
    for asked in [0.4, -0.4] {
        let (trimmed, untrimmed) = (wz(&params, [0.3, 0.0, asked]), wz(off.path(), [0.3, 0.0, asked]));
        assert!(trimmed.abs() > untrimmed.abs() + 0.05 && trimmed * asked > 0.0, "walking, asked {asked}: {trimmed} with the trim, {untrimmed} without");
    }
    // In place the ratchet turns the robot and the trim is off: the same walk, bit for bit.
    assert_eq!(walk(&params, [0.0, 0.0, 0.4]), walk(off.path(), [0.0, 0.0, 0.4]));
}
