//! The training ↔ deployment contract: the exporter writes the observation/action layout,
//! joint order, rates and a hash of the robot params into the ONNX `metadata_props`
//! (`l04.*` keys, exact strings produced by `l04 policy contract`); at load the deployment's
//! own contract (from `params/`) is compared with it and the first difference is named.

use std::collections::BTreeMap;

use thiserror::Error;

use crate::Mlp;

#[derive(Debug, Error, PartialEq)]
pub enum ContractError {
    #[error("the model takes {found} observations, params/policy.yaml builds {expected}")]
    ObservationSize { found: usize, expected: usize },
    #[error("the model gives {found} actions, the suite needs {expected}")]
    ActionSize { found: usize, expected: usize },
    #[error("contract mismatch at `{key}`: params/ say `{expected}`, the model says `{found}`")]
    Mismatch { key: String, expected: String, found: String },
    #[error("contract mismatch: the model lacks `{key}` (params/ say `{expected}`)")]
    Missing { key: String, expected: String },
    #[error("contract mismatch: the model has `{key}` = `{found}`, which params/ do not define")]
    Unexpected { key: String, found: String },
}

/// How a model passed the check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ContractStatus {
    /// Every `l04.*` key matches.
    Matches,
    /// No `l04.*` metadata at all: only the sizes could be checked (warn loudly).
    SizesOnly,
}

/// Keys compared first, in this order (the most telling difference is named first).
const FIRST: &[&str] = &[
    "l04.contract_version",
    "l04.observation_size",
    "l04.observation_terms",
    "l04.joint_order",
    "l04.action_size",
    "l04.action_terms",
    "l04.rates_hz",
];
const LAST: &str = "l04.robot_params_hash";

fn rank(key: &str) -> (usize, &str) {
    match FIRST.iter().position(|k| *k == key) {
        Some(i) => (i, key),
        None if key == LAST => (FIRST.len() + 1, key),
        None => (FIRST.len(), key),
    }
}

pub fn check(model: &Mlp, expected: &BTreeMap<String, String>, observation_size: usize, action_size: usize) -> Result<ContractStatus, ContractError> {
    if model.input_size != observation_size {
        return Err(ContractError::ObservationSize { found: model.input_size, expected: observation_size });
    }
    if model.output_size != action_size {
        return Err(ContractError::ActionSize { found: model.output_size, expected: action_size });
    }
    let found: BTreeMap<&str, &str> =
        model.metadata.iter().filter(|(k, _)| k.starts_with("l04.")).map(|(k, v)| (k.as_str(), v.as_str())).collect();
    if found.is_empty() {
        return Ok(ContractStatus::SizesOnly);
    }
    let mut keys: Vec<&str> = expected.keys().map(String::as_str).collect();
    keys.sort_by_key(|k| rank(k));
    for key in keys {
        let want = &expected[key];
        match found.get(key) {
            None => return Err(ContractError::Missing { key: key.into(), expected: want.clone() }),
            Some(got) if got != want => {
                return Err(ContractError::Mismatch { key: key.into(), expected: want.clone(), found: (*got).to_owned() });
            }
            Some(_) => {}
        }
    }
    if let Some((key, value)) = found.iter().find(|(k, _)| !expected.contains_key(**k)) {
        return Err(ContractError::Unexpected { key: (*key).to_owned(), found: (*value).to_owned() });
    }
    Ok(ContractStatus::Matches)
}

/// The one contract key a re-stamp may change: the prior's shape (gait.yaml's feedforward).
/// The observation, action, joint order, rates and robot must still be the ones trained on.
pub const RESTAMPABLE: &str = "l04.feedforward";
/// Where a re-stamp records what the model was trained with and why it was re-declared
/// (not `l04.*`: the check ignores them).
pub const TRAINED_FEEDFORWARD_KEY: &str = "provenance.trained_feedforward";
pub const RESTAMP_NOTE_KEY: &str = "provenance.restamp_note";

#[derive(Debug, Error, PartialEq)]
pub enum RestampError {
    #[error("not an ONNX model: {0}")]
    Decode(String),
    #[error("the model carries no l04.* contract: export it with one first")]
    NoContract,
    #[error("the model already matches params/: nothing to re-stamp")]
    AlreadyMatches,
    #[error("only `{RESTAMPABLE}` may be re-declared: {0}")]
    Other(ContractError),
}

/// Re-declares the prior a trained model is deployed with: the ONNX `bytes` with `l04.
/// feedforward` set to `expected`'s, the weights untouched, the trained value and `note` kept
/// under `provenance.*`. For a prior change *measured* to work with the policy (docs/
/// training.md); every other contract key must already match, so this cannot hide a changed
/// observation or joint order.
pub fn restamp(bytes: &[u8], expected: &BTreeMap<String, String>, observation_size: usize, action_size: usize, note: &str) -> Result<Vec<u8>, RestampError> {
    use prost::Message;
    let mlp = Mlp::from_bytes(bytes).map_err(|e| RestampError::Decode(e.to_string()))?;
    let trained = mlp.metadata.get(RESTAMPABLE).ok_or(RestampError::NoContract)?;
    if expected.get(RESTAMPABLE) == Some(trained) {
        return Err(RestampError::AlreadyMatches);
    }
    let mut as_trained = expected.clone();
    as_trained.insert(RESTAMPABLE.into(), trained.clone());
    check(&mlp, &as_trained, observation_size, action_size).map_err(RestampError::Other)?;
    let mut model = crate::onnx::ModelProto::decode(bytes).map_err(|e| RestampError::Decode(e.to_string()))?;
    let want = expected.get(RESTAMPABLE).cloned().unwrap_or_default();
    let mut props: BTreeMap<String, String> = model.metadata_props.iter().map(|p| (p.key.clone(), p.value.clone())).collect();
    // A second re-stamp keeps the first record of what the model was trained with.
    props.entry(TRAINED_FEEDFORWARD_KEY.into()).or_insert_with(|| trained.clone());
    props.insert(RESTAMPABLE.into(), want);
    props.insert(RESTAMP_NOTE_KEY.into(), note.to_owned());
    model.metadata_props = props.into_iter().map(|(key, value)| crate::onnx::StringStringEntryProto { key, value }).collect();
    Ok(model.encode_to_vec())
}
