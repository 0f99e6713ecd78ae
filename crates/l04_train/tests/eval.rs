//! `l04-train --eval --randomize`: one seeded draw of train.yaml's randomisation per run, so a
//! robustness sweep (tools/robustness.sh) is reproducible and really varies the physics.

use std::path::PathBuf;

use l04_train::config::TrainConfig;
use l04_train::eval::evaluate;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn a_randomised_evaluation_is_its_seeds_and_differs_from_nominal() {
    let model = std::fs::read(root().join("models/policy.onnx")).unwrap();
    let full = TrainConfig::load(&root().join("params/train.yaml")).unwrap().randomization.at_level(1.0);
    let run = |seed, physics| evaluate(&root().join("params"), &root().join("models/l04.xml"), Some(&model), [0.0; 3], 3.0, seed, physics).unwrap();
    let (a, b, c) = (run(5, Some(&full)), run(5, Some(&full)), run(6, Some(&full)));
    assert_eq!(a, b, "same seed, different physics");
    assert_ne!(a, c, "the seed draws nothing");
    assert_ne!(a, run(5, None), "randomised = nominal");
}
