//! Params fail closed: every numeric value of every file in params/ is set in turn to NaN,
//! −1, 0 and 10¹², and the file is loaded by the loader its node uses. NaN is refused
//! everywhere; any value a loader refuses, it refuses naming the file and the key; nothing
//! panics. What each key accepts is written in docs/params-ranges.md, and this test fails
//! when the loaders and that table disagree (regenerate it with `L04_WRITE_RANGES=1`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use l04_params::{NodeParams, NodeParamsSource, Params, read_checked_node_params};
use yaml_serde::Value;

const PROBES: [(&str, f64); 4] = [("nan", f64::NAN), ("-1", -1.0), ("0", 0.0), ("1e12", 1e12)];

/// Loads `file` from `dir` the way its node does.
fn load(file: &str, dir: &Path) -> Result<(), String> {
    fn node<T: NodeParams>(name: &str, dir: &Path, files: &[&str]) -> Result<(), String> {
        let params = Params::load(dir).map_err(|e| e.to_string())?;
        let source = NodeParamsSource { files: files.iter().map(|f| dir.join(f)).collect(), overrides: vec![] };
        read_checked_node_params::<T>("/", name, &source, &params).map(|_| ()).map_err(|e| e.to_string())
    }
    let err = |e: l04_params::ParamsError| e.to_string();
    match file {
        "robot.yaml" | "gait.yaml" | "hardware.yaml" => Params::load(dir).map(|_| ()).map_err(err),
        "zenoh.yaml" => l04_params::ZenohParams::load(dir).map(|_| ()).map_err(err),
        "policy.yaml" => node::<l04_params::PolicyParams>("policy", dir, &["policy.yaml"]),
        "pd.yaml" => node::<l04_pd::PdParams>("pd", dir, &["pd.yaml"]),
        "bridge.yaml" => node::<l04_bridge::BridgeParams>("bridge", dir, &["bridge.yaml"]),
        "gait_node.yaml" => node::<l04_gait::GaitNodeParams>("gait", dir, &["gait_node.yaml"]),
        "fake_hw.yaml" => node::<l04_fake_hw::FakeHwParams>("fake_hw", dir, &["fake_hw.yaml"]),
        "recorder.yaml" => node::<l04_recorder::RecorderParams>("recorder", dir, &["recorder.yaml"]),
        "gateway.yaml" => node::<l04_gateway::GatewayParams>("gateway", dir, &["gateway.yaml"]),
        // The real-time blocks, layered over each 1 kHz node's own file as robot.sh --rt does.
        "robot_rt.yaml" => node::<l04_bridge::BridgeParams>("bridge", dir, &["bridge.yaml", "robot_rt.yaml"])
            .and_then(|()| node::<l04_gait::GaitNodeParams>("gait", dir, &["gait_node.yaml", "robot_rt.yaml"]))
            .and_then(|()| node::<l04_pd::PdParams>("pd", dir, &["pd.yaml", "robot_rt.yaml"])),
        "train.yaml" => l04_train::config::TrainConfig::load(&dir.join("train.yaml")).map(|_| ()).map_err(err),
        other => panic!("{other}: a params file this test does not know how to load: add its loader"),
    }
}

/// Every numeric leaf of `v`: its path (keys and indices) and the last mapping key above it.
fn numeric_leaves(v: &Value, path: &mut Vec<Value>, out: &mut Vec<Vec<Value>>) {
    match v {
        Value::Number(_) => out.push(path.clone()),
        Value::Mapping(m) => {
            for (k, child) in m {
                path.push(k.clone());
                numeric_leaves(child, path, out);
                path.pop();
            }
        }
        Value::Sequence(s) => {
            for (i, child) in s.iter().enumerate() {
                path.push(Value::Number(i.into()));
                numeric_leaves(child, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn at<'a>(v: &'a mut Value, path: &[Value]) -> &'a mut Value {
    path.iter().fold(v, |v, k| match (v, k) {
        (Value::Mapping(m), k) => m.get_mut(k).expect("a path of this document"),
        (Value::Sequence(s), Value::Number(i)) => &mut s[i.as_u64().expect("index") as usize],
        _ => unreachable!("paths come from the document"),
    })
}

/// `node.key.sub[2]`, below `ros__parameters`.
fn key_of(path: &[Value]) -> String {
    let mut s = String::new();
    for k in path.iter().skip_while(|k| k.as_str() != Some("ros__parameters")).skip(1) {
        match k {
            Value::Number(i) => s += &format!("[{i}]"),
            Value::String(k) if s.is_empty() => s += k,
            Value::String(k) => s += &format!(".{k}"),
            _ => s += "?",
        }
    }
    s
}

/// The key names an error must mention: the leaf's own mapping key (a value in a list is
/// named by its list's key).
fn names(path: &[Value]) -> String {
    path.iter().rev().find_map(|k| k.as_str()).unwrap_or("?").to_owned()
}

#[test]
fn every_numeric_key_of_every_params_file_is_refused_by_name_or_accepted_and_nan_never() {
    let root = l04_tests::workspace_root().join("params");
    let mut files: Vec<String> =
        std::fs::read_dir(&root).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).filter(|f| f.ends_with(".yaml")).collect();
    files.sort();
    let scratch = tempfile::tempdir().unwrap();
    let mut table: BTreeMap<(String, String), Vec<&str>> = BTreeMap::new();
    let mut failures = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(root.join(file)).unwrap();
        let doc: Value = yaml_serde::from_str(&text).unwrap();
        load(file, &root).unwrap_or_else(|e| panic!("params/{file} as committed does not load: {e}"));
        let mut leaves = Vec::new();
        numeric_leaves(&doc, &mut Vec::new(), &mut leaves);
        for path in leaves {
            let key = key_of(&path);
            let mut accepted = Vec::new();
            for (label, value) in PROBES {
                let dir = scratch.path().join("p");
                let _ = std::fs::remove_dir_all(&dir);
                copy_dir(&root, &dir);
                let mut changed = doc.clone();
                *at(&mut changed, &path) = Value::Number(value.into());
                std::fs::write(dir.join(file), yaml_serde::to_string(&changed).unwrap()).unwrap();
                let outcome = std::panic::catch_unwind(|| load(file, &dir));
                match outcome {
                    Err(_) => failures.push(format!("{file} {key} = {label}: the loader panicked")),
                    Ok(Ok(())) if label == "nan" => failures.push(format!("{file} {key} = NaN was accepted")),
                    Ok(Ok(())) => accepted.push(label),
                    Ok(Err(message)) => {
                        let named = names(&path);
                        if !(message.contains(file.as_str()) && message.contains(&named)) {
                            failures.push(format!("{file} {key} = {label}: refused without naming the file and `{named}`: {message}"));
                        }
                    }
                }
            }
            table.insert((file.clone(), key), accepted);
        }
    }
    assert!(failures.is_empty(), "{} problems:\n{}", failures.len(), failures.join("\n"));
    let mut doc = String::from(
        "# What each numeric key of params/ accepts\n\nGenerated by `tests/params.rs` (`L04_WRITE_RANGES=1 cargo test --release -p l04_tests --test params`),\nwhich fails when the loaders and this table disagree. Each key was set to NaN, −1, 0 and 10¹² in turn,\nthe others as committed; listed: the probes its file's loader accepts (NaN never is; every refusal\nnames the file and the key).\n\n| file | key | accepts |\n|---|---|---|\n",
    );
    for ((file, key), accepted) in &table {
        let list = if accepted.is_empty() { "none of them".to_owned() } else { accepted.join(", ") };
        doc += &format!("| {file} | `{key}` | {list} |\n");
    }
    let committed = l04_tests::workspace_root().join("docs/params-ranges.md");
    if std::env::var_os("L04_WRITE_RANGES").is_some() {
        std::fs::write(&committed, &doc).unwrap();
    }
    let on_disk = std::fs::read_to_string(&committed).unwrap_or_default();
    assert!(on_disk == doc, "docs/params-ranges.md differs from what the loaders accept: regenerate it (L04_WRITE_RANGES=1) and review the diff");
    println!("{} numeric keys in {} files, 4 probes each", table.len(), files.len());
}

fn copy_dir(from: &Path, to: &PathBuf) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}
