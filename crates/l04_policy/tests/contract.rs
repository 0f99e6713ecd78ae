//! The contract: a model carrying params/'s own contract loads; one that differs in joint
//! order, a scale or the observation size is refused naming the difference.

use std::collections::BTreeMap;
use std::path::Path;

use l04_policy::contract::check;
use l04_policy::onnx::{ModelProto, StringStringEntryProto};
use l04_policy::{ContractError, ContractStatus, Mlp};
use prost::Message;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// The 40 → 6 fixture with `metadata` written into its metadata_props.
fn model_with(metadata: &BTreeMap<String, String>) -> Mlp {
    let bytes = std::fs::read(root().join("crates/l04_policy/tests/fixtures/policy_40x6.onnx")).unwrap();
    let mut model = ModelProto::decode(bytes.as_slice()).unwrap();
    model.metadata_props = metadata.iter().map(|(k, v)| StringStringEntryProto { key: k.clone(), value: v.clone() }).collect();
    Mlp::from_bytes(&model.encode_to_vec()).unwrap()
}

fn expected() -> (BTreeMap<String, String>, usize) {
    let params = l04_params::Params::load(&root().join("params")).unwrap();
    let policy = l04_params::load_policy(&root().join("params"), &params.robot).unwrap();
    (policy.contract(&params.robot, &params.gait, &params.hardware), policy.observation.size())
}

#[test]
fn a_model_with_the_params_contract_loads() {
    let (contract, n) = expected();
    assert_eq!(n, 40);
    assert_eq!(check(&model_with(&contract), &contract, n, 6), Ok(ContractStatus::Matches));
    // Without metadata: only sizes are checked, and the caller warns.
    assert_eq!(check(&model_with(&BTreeMap::new()), &contract, n, 6), Ok(ContractStatus::SizesOnly));
}

#[test]
fn a_different_joint_order_scale_or_size_is_refused_by_name() {
    let (contract, n) = expected();
    let mut swapped = contract.clone();
    let order = swapped["l04.joint_order"].replacen("rod_front_l,rod_back_l", "rod_back_l,rod_front_l", 1);
    assert_ne!(order, swapped["l04.joint_order"], "fixture edit must apply");
    swapped.insert("l04.joint_order".into(), order);
    let err = check(&model_with(&swapped), &contract, n, 6).unwrap_err();
    assert!(matches!(&err, ContractError::Mismatch { key, .. } if key == "l04.joint_order"), "{err}");
    println!("{err}");

    let mut scaled = contract.clone();
    let key = scaled.keys().find(|k| k.ends_with("joint_velocities.scale")).unwrap().clone();
    scaled.insert(key.clone(), scaled[&key].replace("0.05", "0.1"));
    let err = check(&model_with(&scaled), &contract, n, 6).unwrap_err();
    assert!(matches!(&err, ContractError::Mismatch { key: k, .. } if *k == key), "{err}");
    println!("{err}");

    let mut sized = contract.clone();
    sized.insert("l04.observation_size".into(), "41".into());
    let err = check(&model_with(&sized), &contract, n, 6).unwrap_err();
    assert!(matches!(&err, ContractError::Mismatch { key, .. } if key == "l04.observation_size"), "{err}");
    assert!(err.to_string().contains("params/ say `40`, the model says `41`"), "{err}");

    let mut missing = contract.clone();
    missing.remove("l04.robot_params_hash");
    assert!(matches!(check(&model_with(&missing), &contract, n, 6), Err(ContractError::Missing { .. })));
}

#[test]
fn a_wrong_shape_model_is_refused_before_any_metadata() {
    let (contract, n) = expected();
    let small = Mlp::load(&root().join("crates/l04_policy/tests/fixtures/mlp_elu.onnx")).unwrap();
    assert_eq!(check(&small, &contract, n, 6), Err(ContractError::ObservationSize { found: 10, expected: 40 }));
}

#[test]
fn a_policy_trained_on_another_prior_is_refused() {
    let (contract, n) = expected();
    // The same params with the feedforward switched off (the no-prior baseline's policy).
    let mut params = l04_params::Params::load(&root().join("params")).unwrap();
    let policy = l04_params::load_policy(&root().join("params"), &params.robot).unwrap();
    params.gait.params.feedforward.apply_prior = false;
    let other = policy.contract(&params.robot, &params.gait, &params.hardware);
    let err = check(&model_with(&other), &contract, n, 6).unwrap_err();
    assert!(matches!(&err, ContractError::Mismatch { key, .. } if key == "l04.feedforward"), "{err}");
}

#[test]
fn a_policy_trained_with_the_pd_loop_elsewhere_is_refused() {
    let (contract, n) = expected();
    // Trained behind host PD (efforts-only drivers): the delay sat inside its loop.
    let mut params = l04_params::Params::load(&root().join("params")).unwrap();
    let policy = l04_params::load_policy(&root().join("params"), &params.robot).unwrap();
    params.hardware.params.driver_pd = !params.hardware.params.driver_pd;
    let other = policy.contract(&params.robot, &params.gait, &params.hardware);
    let err = check(&model_with(&other), &contract, n, 6).unwrap_err();
    assert!(matches!(&err, ContractError::Mismatch { key, .. } if key == "l04.driver_pd"), "{err}");
}

/// Models exported before the contract named the PD site were all trained behind host PD:
/// they pass as such, and are refused where the drivers close the loop.
#[test]
fn a_model_without_the_pd_site_counts_as_trained_behind_host_pd() {
    let mut params = l04_params::Params::load(&root().join("params")).unwrap();
    let policy = l04_params::load_policy(&root().join("params"), &params.robot).unwrap();
    let n = policy.observation.size();
    for driver_pd in [false, true] {
        params.hardware.params.driver_pd = driver_pd;
        let expected = policy.contract(&params.robot, &params.gait, &params.hardware);
        let mut old = expected.clone();
        old.remove("l04.driver_pd");
        let result = check(&model_with(&old), &expected, n, 6);
        if driver_pd {
            assert!(matches!(&result, Err(ContractError::Mismatch { key, .. }) if key == "l04.driver_pd"), "{result:?}");
        } else {
            assert_eq!(result, Ok(ContractStatus::Matches));
        }
    }
}
