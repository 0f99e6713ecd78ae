//! Shared helpers for the integration tests: where the workspace's params/ and models/ are,
//! and [`launch`]: the real node processes and a probe node watching them.

pub mod launch;

use std::path::{Path, PathBuf};

pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ sits in the workspace root").to_owned()
}

pub fn params_dir() -> PathBuf {
    workspace_root().join("params")
}

/// The test venv's Python (rclpy peer, rosbags), made by launch_scripts/setup_ros2_peer.sh.
pub fn peer_python() -> PathBuf {
    let python = workspace_root().join(".venv/ros2-peer/bin/python");
    assert!(python.exists(), "{} is missing: run launch_scripts/setup_ros2_peer.sh (test.sh does)", python.display());
    python
}

/// The test venv's Python running `tests/<script>` with the l04_msgs types that colcon built
/// from msgs/l04_msgs (launch_scripts/setup_colcon.sh) importable, as on a ROS machine.
pub fn peer_with_l04_msgs(script: &str) -> std::process::Command {
    let install = workspace_root().join(".venv/l04_msgs_ws/install");
    let site = install.join("lib/python3.11/site-packages");
    assert!(site.join("l04_msgs").exists(), "{} is missing: run launch_scripts/setup_colcon.sh (test.sh does)", site.display());
    // Both before Python starts: the ROS wheels' .pth re-executes it with its own libraries.
    let prepend = |var: &str, path: PathBuf| {
        let mut paths = vec![path];
        paths.extend(std::env::var_os(var).map(|old| std::env::split_paths(&old).collect::<Vec<_>>()).unwrap_or_default());
        (var.to_owned(), std::env::join_paths(paths).expect("paths without separators"))
    };
    let mut command = std::process::Command::new(peer_python());
    command.arg(workspace_root().join("tests").join(script)).envs([prepend("PYTHONPATH", site), prepend("LD_LIBRARY_PATH", install.join("lib"))]);
    command
}

pub fn model_path() -> PathBuf {
    workspace_root().join("models/l04.xml")
}

pub fn params() -> l04_params::Params {
    l04_params::Params::load(&params_dir()).unwrap_or_else(|e| panic!("{e}"))
}

/// robot.yaml's joint names in canonical order.
pub fn joint_names() -> Vec<String> {
    params().robot.joints().iter().map(|j| j.name.clone()).collect()
}

pub use l04_math::SeededRng as Rng;
