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
