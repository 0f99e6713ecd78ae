//! A node's own parameters: the `node_name: ros__parameters:` sections of the ROS 2 parameter
//! files given with `--ros-args --params-file FILE` (several files merge in order, later keys
//! win), then `-p key:=value` overrides, deserialised into the node's typed, fail-closed
//! parameter struct. Sections match as in ROS 2: `/**`, `name`, `/name` or `/ns/name`.

use std::path::PathBuf;

use serde::de::DeserializeOwned;
use yaml_serde::{Mapping, Value};

use crate::ParamsError;

/// Where a node's parameters come from (filled from `--ros-args`).
#[derive(Clone, Debug, Default)]
pub struct NodeParamsSource {
    pub files: Vec<PathBuf>,
    /// `-p key:=value`, key dotted below `ros__parameters`, value in YAML syntax.
    pub overrides: Vec<(String, String)>,
}

impl NodeParamsSource {
    fn describe(&self) -> PathBuf {
        let names: Vec<String> = self.files.iter().map(|f| f.display().to_string()).collect();
        PathBuf::from(if names.is_empty() { "(no params file)".to_owned() } else { names.join(" + ") })
    }
}

/// Reads `T` for the node `name` in namespace `namespace` ("/" for none).
pub fn read_node_params<T: DeserializeOwned>(namespace: &str, name: &str, source: &NodeParamsSource) -> Result<T, ParamsError> {
    let fqn = if namespace == "/" || namespace.is_empty() { format!("/{name}") } else { format!("{namespace}/{name}") };
    let selectors = ["/**", name, fqn.as_str()];
    let mut merged = Mapping::new();
    let mut found = false;
    for file in &source.files {
        let text = std::fs::read_to_string(file).map_err(|source| ParamsError::Read { path: file.clone(), source })?;
        let doc: Value =
            yaml_serde::from_str(&text).map_err(|e| ParamsError::Parse { path: file.clone(), key: "(top level)".into(), message: e.to_string() })?;
        let Value::Mapping(top) = doc else {
            return Err(ParamsError::Parse { path: file.clone(), key: "(top level)".into(), message: "not a mapping of node names".into() });
        };
        for (key, section) in top {
            if !key.as_str().is_some_and(|k| selectors.contains(&k)) {
                continue;
            }
            let params = section.get("ros__parameters").cloned().ok_or_else(|| ParamsError::Parse {
                path: file.clone(),
                key: key.as_str().unwrap_or("?").to_string(),
                message: "expected `ros__parameters:` below the node name".into(),
            })?;
            let Value::Mapping(params) = params else {
                return Err(ParamsError::Parse { path: file.clone(), key: "ros__parameters".into(), message: "not a mapping".into() });
            };
            found = true;
            merge(&mut merged, params);
        }
    }
    if !found && !source.files.is_empty() {
        return Err(ParamsError::Parse {
            path: source.describe(),
            key: "(top level)".into(),
            message: format!("no `{name}: ros__parameters:` (or `/**`) section"),
        });
    }
    for (key, value) in &source.overrides {
        let parsed: Value =
            yaml_serde::from_str(value).map_err(|e| ParamsError::Parse { path: PathBuf::from("-p override"), key: key.clone(), message: e.to_string() })?;
        set_dotted(&mut merged, key, parsed);
    }
    serde_path_to_error::deserialize(Value::Mapping(merged)).map_err(|err| ParamsError::Parse {
        path: source.describe(),
        key: match err.path().to_string() {
            k if k == "." => "(top level)".to_owned(),
            k => k,
        },
        message: err.into_inner().to_string(),
    })
}

fn merge(into: &mut Mapping, from: Mapping) {
    for (k, v) in from {
        match (into.get_mut(&k), v) {
            (Some(Value::Mapping(a)), Value::Mapping(b)) => merge(a, b),
            (_, v) => {
                into.insert(k, v);
            }
        }
    }
}

fn set_dotted(map: &mut Mapping, key: &str, value: Value) {
    match key.split_once('.') {
        None => {
            map.insert(Value::String(key.to_owned()), value);
        }
        Some((head, rest)) => {
            let entry = map.entry(Value::String(head.to_owned())).or_insert_with(|| Value::Mapping(Mapping::new()));
            if !entry.is_mapping() {
                *entry = Value::Mapping(Mapping::new());
            }
            if let Value::Mapping(inner) = entry {
                set_dotted(inner, rest, value);
            }
        }
    }
}

/// A node's own parameters (its file in params/): checked when loaded, every value in the
/// range its node documents, each problem named by key; [`read_checked_node_params`] names
/// the file. `params` is the robot-wide set, for checks against the robot (joint names).
pub trait NodeParams: DeserializeOwned {
    fn problems(&self, params: &crate::Params) -> Vec<crate::Problem>;
}

/// [`read_node_params`], then [`NodeParams::problems`]: a value out of its range fails
/// closed, naming the node's file (the first of `source`) and the key.
pub fn read_checked_node_params<T: NodeParams>(namespace: &str, name: &str, source: &NodeParamsSource, params: &crate::Params) -> Result<T, ParamsError> {
    let node: T = read_node_params(namespace, name, source)?;
    let problems = node.problems(params);
    if problems.is_empty() { Ok(node) } else { Err(ParamsError::Invalid { path: source.files.first().cloned().unwrap_or_default(), problems }) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct P {
        rate_hz: f64,
        watchdog: W,
    }

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct W {
        timeout_s: f64,
    }

    fn write(dir: &tempfile::TempDir, name: &str, text: &str) -> PathBuf {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn sections_merge_in_order_and_overrides_win() {
        let dir = tempfile::tempdir().unwrap();
        let a = write(&dir, "a.yaml", "/**:\n  ros__parameters:\n    rate_hz: 1.0\n    watchdog: {timeout_s: 0.5}\nother:\n  ros__parameters: {x: 1}\n");
        let b = write(&dir, "b.yaml", "/l04/pd:\n  ros__parameters:\n    rate_hz: 2.0\n");
        let src = NodeParamsSource { files: vec![a, b], overrides: vec![("watchdog.timeout_s".into(), "0.02".into())] };
        let p: P = read_node_params("/l04", "pd", &src).unwrap();
        assert_eq!(p, P { rate_hz: 2.0, watchdog: W { timeout_s: 0.02 } });
    }

    #[test]
    fn an_unknown_or_mistyped_key_names_file_and_key() {
        let dir = tempfile::tempdir().unwrap();
        let a = write(&dir, "pd.yaml", "pd:\n  ros__parameters:\n    rate_hz: 1.0\n    watchdog: {timeout_s: fast}\n");
        let err = read_node_params::<P>("/", "pd", &NodeParamsSource { files: vec![a.clone()], overrides: vec![] }).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("pd.yaml") && msg.contains("watchdog.timeout_s"), "{msg}");
        let b = write(&dir, "typo.yaml", "pd:\n  ros__parameters:\n    rate_hz: 1.0\n    watchdgo: {timeout_s: 1}\n");
        let msg = read_node_params::<P>("/", "pd", &NodeParamsSource { files: vec![b], overrides: vec![] }).unwrap_err().to_string();
        assert!(msg.contains("watchdgo"), "{msg}");
    }

    #[test]
    fn a_file_without_a_section_for_the_node_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let a = write(&dir, "gait.yaml", "gait:\n  ros__parameters:\n    rate_hz: 1.0\n");
        let msg = read_node_params::<P>("/", "pd", &NodeParamsSource { files: vec![a], overrides: vec![] }).unwrap_err().to_string();
        assert!(msg.contains("no `pd: ros__parameters:`"), "{msg}");
    }
}
