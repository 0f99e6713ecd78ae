//! The deploy path: `launch_scripts/install.sh PREFIX` lays out the robot profile, its
//! systemd units pass `systemd-analyze verify`, and `robot.sh` from the prefix runs the
//! suite against a driver (fake_hw in real time, hanging, as at bring-up), passes the
//! pre-flight and holds pd in damping; without a driver it refuses and stops everything.

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use l04_tests::launch::{Suite, bin_dir};
use l04_tests::workspace_root;

static SERIAL: Mutex<()> = Mutex::new(());

fn install(prefix: &Path) {
    let out = Command::new(workspace_root().join("launch_scripts/install.sh"))
        .arg(prefix)
        .arg("--no-build")
        .current_dir(workspace_root())
        .output()
        .expect("install.sh runs");
    assert!(out.status.success(), "install.sh failed:\n{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
}

#[test]
fn install_lays_out_the_robot_profile_and_its_units_verify() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let prefix = tempfile::tempdir().unwrap();
    install(prefix.path());
    let share = prefix.path().join("share/l04");
    for b in ["bridge", "gait", "pd", "chain", "policy", "gateway", "recorder", "l04"] {
        assert!(prefix.path().join("bin").join(b).is_file(), "bin/{b} not installed");
    }
    // No simulator on the robot.
    assert!(!prefix.path().join("bin/fake_hw").exists());
    for entry in std::fs::read_dir(workspace_root().join("params")).unwrap() {
        let src = entry.unwrap().path();
        let installed = share.join("params").join(src.file_name().unwrap());
        assert_eq!(std::fs::read(&src).unwrap(), std::fs::read(&installed).unwrap(), "{} differs", installed.display());
    }
    assert!(share.join("launch_scripts/robot.sh").is_file() && share.join("launch_scripts/nodes.sh").is_file());
    // The installed params load with the installed CLI.
    let check = Command::new(prefix.path().join("bin/l04")).args(["--params"]).arg(share.join("params")).arg("check-params").output().unwrap();
    assert!(check.status.success(), "{}", String::from_utf8_lossy(&check.stderr));

    let units: Vec<_> = std::fs::read_dir(share.join("systemd")).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(units.len(), 8, "{units:?}");
    for unit in &units {
        let text = std::fs::read_to_string(unit).unwrap();
        assert!(!text.contains('@'), "{}: a placeholder was left: {text}", unit.display());
        assert!(!text.contains("startup_mode:=walk") && !text.contains("startup_mode:=stand"), "{}: a unit may only start pd in damping", unit.display());
    }
    // The Zenoh router runs only when l04.env picks Zenoh, and before the nodes.
    let router = std::fs::read_to_string(share.join("systemd/l04-zenoh-router.service")).unwrap();
    assert!(
        router.contains("ExecCondition=/bin/sh -c 'test \"$RMW_IMPLEMENTATION\" = rmw_zenoh_cpp'") && router.contains("Before=l04-bridge.service"),
        "{router}"
    );
    let pd = std::fs::read_to_string(share.join("systemd/l04-pd.service")).unwrap();
    assert!(pd.contains("-p startup_mode:=damping") && pd.contains("Restart=on-failure"), "{pd}");
    for rt in ["l04-bridge.service", "l04-gait.service", "l04-pd.service"] {
        let text = std::fs::read_to_string(share.join("systemd").join(rt)).unwrap();
        for key in ["LimitRTPRIO=", "LimitMEMLOCK=infinity", "CPUSchedulingPolicy=fifo", "robot_rt.yaml"] {
            assert!(text.contains(key), "{rt}: no {key}");
        }
    }
    match Command::new("systemd-analyze").arg("verify").args(&units).stdin(Stdio::null()).output() {
        Ok(out) => {
            let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
            assert!(out.status.success(), "systemd-analyze verify:\n{text}");
            // It exits 0 on some warnings: none about our units either.
            assert!(!text.contains("l04"), "systemd-analyze verify warned:\n{text}");
            println!("systemd-analyze verify: {} units ok", units.len());
        }
        Err(e) => println!("note: systemd-analyze is not available ({e}); the units were checked by content only"),
    }
}

/// Runs the installed robot.sh with `args`; returns (success, its output).
fn robot_sh(suite: &Suite, share: &Path, args: &[&str]) -> (bool, String) {
    let out = Command::new(share.join("launch_scripts/robot.sh"))
        .args(args)
        .env("ROS_DOMAIN_ID", suite.domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("L04_LOG_DIR", suite.path("robot-logs"))
        .env("NO_COLOR", "1")
        .env_remove("RMW_IMPLEMENTATION")
        .stdin(Stdio::null())
        .output()
        .expect("robot.sh runs");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.success(), text)
}

#[test]
fn robot_sh_from_the_prefix_passes_preflight_against_a_driver_and_refuses_without_one() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    assert!(bin_dir().join("fake_hw").exists(), "build the workspace first (launch_scripts/test.sh does)");
    let prefix = tempfile::tempdir().unwrap();
    install(prefix.path());
    let share = prefix.path().join("share/l04");

    // No driver: pre-flight fails, nothing is left running.
    let suite = Suite::new("robot-sh-no-driver");
    let (ok, out) = robot_sh(&suite, &share, &["--without-policy", "--seconds", "3"]);
    println!("{out}");
    assert!(!ok && out.contains("FAIL  hw/motor_state") && out.contains("pre-flight failed"), "{out}");
    assert!(out.contains("all nodes stopped"), "{out}");

    // fake_hw as the driver, the separate processes, then the composed chain with --rt.
    for (test, extra) in [("robot-sh-separate", vec![]), ("robot-sh-composed", vec!["--composed", "--rt"])] {
        let mut suite = Suite::new(test);
        suite.spawn("fake_hw", &["--ros-args", "-p", "pacing:=realtime", "-p", "fixed_base:=true", "-p", "duration_s:=60.0"]);
        std::thread::sleep(Duration::from_millis(300));
        let mut args = vec!["--without-policy", "--seconds", "3"];
        args.extend(extra);
        let (ok, out) = robot_sh(&suite, &share, &args);
        println!("--- {test} ---\n{out}");
        assert!(ok, "robot.sh failed:\n{out}\n{}", suite.logs());
        assert!(out.contains("preflight passed") && out.contains("pd is in DAMPING"), "{out}");
        // Damping throughout: nobody asked for stand.
        assert!(!out.contains("mode -> stand") && !out.contains("mode -> walk"), "{out}");
    }
}
