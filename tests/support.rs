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

pub fn model_path() -> PathBuf {
    workspace_root().join("models/l04.xml")
}

pub fn params() -> l04_params::Params {
    l04_params::Params::load(&params_dir()).unwrap_or_else(|e| panic!("{e}"))
}

pub use l04_math::SeededRng as Rng;
