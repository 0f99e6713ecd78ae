//! The mirror the symmetry loss assumes is the robot's: on MuJoCo, the walk started with the
//! other foot under the mirrored command, driven by the mirrored actions, observes the
//! mirrored observation (IMU frames, gyro signs, phase, joints, command and last action).

use std::path::PathBuf;

use l04_math::{ACTION_SIZE, FirstSwing, SignedPermutation};
use l04_train::env::L04Env;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn the_mirrored_walk_observes_the_mirrored_observation() {
    let params = l04_params::Params::load(&root().join("params")).unwrap();
    let policy = l04_params::load_policy(&root().join("params"), &params.robot).unwrap();
    let (obs_mirror, act_mirror) = (SignedPermutation::observation(&policy.observation).unwrap(), SignedPermutation::action());
    let walk = |first: FirstSwing, command: [f64; 3], mirrored: bool| {
        let mut env = L04Env::new(&root().join("params"), &root().join("models/l04.xml")).unwrap();
        env.nominal();
        env.set_first_swing(Some(first));
        let mut seen = vec![env.reset(1, command).unwrap().to_vec()];
        for k in 0..24 {
            // A residual that is not itself symmetric, so that the action's mirror is tested.
            let t = k as f64 * 0.3;
            let raw = [0.4 * t.sin(), -0.2, 0.5 * t.cos(), 0.3, -0.1 * t.sin(), 0.6 * t.cos()];
            let raw: [f64; ACTION_SIZE] = if mirrored { act_mirror.apply(&raw).try_into().unwrap() } else { raw };
            let (_, end) = env.step(&raw).unwrap();
            assert!(end.is_none(), "{end:?} at step {k}");
            seen.push(env.observe().unwrap().to_vec());
        }
        seen
    };
    let left = walk(FirstSwing::Left, [0.2, 0.1, 0.3], false);
    let right = walk(FirstSwing::Right, [0.2, -0.1, -0.3], true);
    let names = policy.observation.element_names();
    for (k, (l, r)) in left.iter().zip(&right).enumerate() {
        let image = obs_mirror.apply(l);
        for (i, (a, b)) in image.iter().zip(r).enumerate() {
            assert!((a - b).abs() < 1e-3, "step {k}, {}: mirrored {a} vs the mirrored walk's {b}", names[i]);
        }
    }
    assert!(left.last() != right.last(), "the two walks are the same: the test could not fail");
}
