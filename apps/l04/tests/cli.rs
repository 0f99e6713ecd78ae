//! The `l04` binary as an engineer runs it: real params files, real broken copies.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn params_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params")
}

fn l04(args: &[&str], params: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_l04")).arg("--params").arg(params).args(args).output().expect("run l04")
}

fn stdout_json(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

#[test]
fn check_params_accepts_the_shipped_files() {
    let out = l04(&["check-params"], &params_dir());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("params OK"));
}

#[test]
fn check_params_names_file_and_key_of_a_broken_value() {
    let dir = tempfile::tempdir().unwrap();
    for f in ["robot.yaml", "gait.yaml"] {
        std::fs::copy(params_dir().join(f), dir.path().join(f)).unwrap();
    }
    let robot = std::fs::read_to_string(dir.path().join("robot.yaml")).unwrap();
    std::fs::write(dir.path().join("robot.yaml"), robot.replacen("rod_tip_radius_m: 0.02", "rod_tip_radius_m: -0.02", 1)).unwrap();
    let out = l04(&["check-params"], dir.path());
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("robot.yaml") && err.contains("geometry.rod_tip_radius_m") && err.contains("> 0"), "{err}");
}

#[test]
fn ik_then_fk_round_trips_through_the_cli() {
    let ik = stdout_json(&l04(&["ik", "--x-l", "0.05", "--x-r", "-0.03", "--y", "0.01", "--z-l", "0.80", "--yaw", "0.1"], &params_dir()));
    assert_eq!(ik["any_clamped"], false);
    let joints = ik["joints"].as_object().unwrap();
    let mut args = vec!["fk".to_owned()];
    for (name, value) in joints {
        args.push("--joint".into());
        args.push(format!("{name}={}", value.as_f64().unwrap()));
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let fk = stdout_json(&l04(&args, &params_dir()));
    let placement = &fk["placement"];
    let close = |a: &serde_json::Value, b: f64| (a.as_f64().unwrap() - b).abs() < 1e-9;
    assert!(close(&placement["x_m"]["left"], 0.05) && close(&placement["x_m"]["right"], -0.03));
    assert!(close(&placement["y_m"], 0.01) && close(&placement["z_m"]["left"], 0.80) && close(&placement["yaw_rad"], 0.1));
    assert!(close(&fk["left"]["foot_pitch_rad"], 0.0));
}

#[test]
fn ik_reports_an_unreachable_target_as_clamped() {
    let ik = stdout_json(&l04(&["ik", "--z-l", "1.5"], &params_dir()));
    assert_eq!(ik["any_clamped"], true);
    assert_eq!(ik["clamped"]["length"]["left"], true);
    assert!(ik["reached"]["z_m"]["left"].as_f64().unwrap() < 1.0);
}

#[test]
fn fk_refuses_an_unknown_joint() {
    let out = l04(&["fk", "--joint", "knee_l=0.3"], &params_dir());
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown joint `knee_l`"));
}

#[test]
fn gait_prints_one_period_at_the_policy_rate_with_ik_joints() {
    let out = l04(&["gait", "--first", "right"], &params_dir());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[..8], ["t_s", "phase", "x_l_m", "x_r_m", "y_m", "z_l_m", "z_r_m", "yaw_rad"]);
    assert!(header.contains(&"rod_back_r"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 24, "0.6 s at 40 Hz");
    // Right foot first: at t = 0.025 s the right foot has lifted, the left has not.
    assert!(rows[1][6] < rows[1][5]);
    assert!(rows.iter().all(|r| r[8] == 0.0), "feedforward stays inside the workspace");
}

fn fixture(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../crates/l04_policy/tests/fixtures").join(name).display().to_string()
}

#[test]
fn policy_inspect_warns_without_metadata_and_refuses_a_wrong_size() {
    let params = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params");
    let ok = l04(&["policy", "inspect", &fixture("policy_40x6.onnx")], &params);
    let text = String::from_utf8_lossy(&ok.stdout);
    assert!(ok.status.success(), "{text}");
    assert!(text.contains("input     `obs` [1, 40]") && text.contains("contract  WARNING"), "{text}");
    let bad = l04(&["policy", "inspect", &fixture("mlp_elu.onnx")], &params);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("the model takes 10 observations, params/policy.yaml builds 40"));
}

#[test]
fn policy_eval_reproduces_the_onnxruntime_golden_rows() {
    let params = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params");
    let golden: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(fixture("mlp_tanh.golden.json")).unwrap()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("obs.csv");
    let rows: Vec<String> =
        golden["observations"].as_array().unwrap().iter().map(|r| r.as_array().unwrap().iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",")).collect();
    std::fs::write(&csv, rows.join("\n")).unwrap();
    let out = l04(&["policy", "eval", &fixture("mlp_tanh.onnx"), "--obs", csv.to_str().unwrap()], &params);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    let got: Vec<Vec<f64>> = text.lines().map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(got.len(), rows.len());
    for (g, w) in got.iter().zip(golden["actions"].as_array().unwrap()) {
        for (a, b) in g.iter().zip(w.as_array().unwrap()) {
            assert!((a - b.as_f64().unwrap()).abs() < 1e-5);
        }
    }
}
