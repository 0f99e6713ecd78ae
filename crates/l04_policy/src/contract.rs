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
const FIRST: &[&str] =
    &["l04.contract_version", "l04.observation_size", "l04.observation_terms", "l04.joint_order", "l04.action_size", "l04.action_terms", "l04.rates_hz"];
const LAST: &str = "l04.robot_params_hash";

/// Keys added to the contract after models were exported without them, with the value every
/// such model was trained with (before 2026-12-22 pd's loop always ran on the host).
const ADDED_LATER: &[(&str, &str)] = &[("l04.driver_pd", "false")];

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
    let mut found: BTreeMap<&str, &str> = model.metadata.iter().filter(|(k, _)| k.starts_with("l04.")).map(|(k, v)| (k.as_str(), v.as_str())).collect();
    if found.is_empty() {
        return Ok(ContractStatus::SizesOnly);
    }
    for (key, value) in ADDED_LATER {
        found.entry(key).or_insert(value);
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
