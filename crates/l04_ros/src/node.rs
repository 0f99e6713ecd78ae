//! What every node binary does before its loop: parse `--ros-args` and its own flags, install
//! logging, load the robot description and its own parameter file; and how it ends: an error
//! printed with its whole cause chain and a non-zero exit code.

use std::path::PathBuf;
use std::process::ExitCode;

use l04_params::{Params, ParamsError};
use thiserror::Error;

use crate::args::RosArgs;
use crate::error::ShellError;
use crate::shell::init_logging;

/// The flags every node has.
#[derive(Debug, clap::Args)]
pub struct CommonArgs {
    /// Robot description directory (robot.yaml, gait.yaml, hardware.yaml and the nodes' files)
    /// [default: $L04_PARAMS_DIR or ./params]
    #[arg(long)]
    pub params_dir: Option<PathBuf>,
}

#[derive(Debug, Error)]
pub enum NodeError {
    #[error(transparent)]
    Cli(#[from] clap::Error),
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error(transparent)]
    Shell(#[from] ShellError),
    /// The node's own start-up error (its parameter validation, the model, ...).
    #[error(transparent)]
    Node(Box<dyn std::error::Error + Send + Sync>),
}

impl NodeError {
    pub fn node(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self::Node(Box::new(e))
    }
}

/// A node's inputs at start-up.
pub struct Setup<T> {
    pub params: Params,
    pub config: T,
    pub ros: RosArgs,
}

/// Loads `params/` and the node's own parameters: the `--params-file`s if given, else
/// `<params dir>/<default_file>`, then `-p` overrides, for the node's (remapped) name.
pub fn setup<T: l04_params::NodeParams>(default_name: &str, default_file: &str, common: &CommonArgs, ros: RosArgs) -> Result<Setup<T>, NodeError> {
    let dir = common.params_dir.clone().unwrap_or_else(l04_params::default_params_dir);
    let params = Params::load(&dir)?;
    let name = ros.node_name.as_deref().unwrap_or(default_name);
    let namespace = ros.namespace.as_deref().unwrap_or("/");
    let config = l04_params::read_checked_node_params(namespace, name, &ros.params_source(dir.join(default_file)), &params)?;
    Ok(Setup { params, config, ros })
}

/// Writes a node's end-of-run summary as pretty JSON to `path` (nothing without a path).
pub fn write_summary(path: Option<&std::path::Path>, summary: &impl serde::Serialize) -> Result<(), std::io::Error> {
    let Some(path) = path else { return Ok(()) };
    let text = serde_json::to_string_pretty(summary).map_err(std::io::Error::other)?;
    std::fs::write(path, text).map_err(|e| std::io::Error::new(e.kind(), format!("writing {}: {e}", path.display())))
}

/// The common `main`: splits `--ros-args`, installs logging, runs the node. `--help` and
/// `--version` print and exit 0; an error prints its cause chain and exits 1 (2 for a bad
/// command line).
pub fn node_main(run: impl FnOnce(Vec<String>, RosArgs) -> Result<(), NodeError>) -> ExitCode {
    let (own, ros) = match RosArgs::split(std::env::args()) {
        Ok(split) => split,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    init_logging(&ros);
    match run(own, ros) {
        Ok(()) => ExitCode::SUCCESS,
        Err(NodeError::Cli(e)) => {
            let _ = e.print();
            ExitCode::from(if e.use_stderr() { 2 } else { 0 })
        }
        Err(e) => {
            let mut text = format!("error: {e}");
            let mut source = std::error::Error::source(&e);
            while let Some(s) = source {
                text.push_str(&format!("\n  caused by: {s}"));
                source = s.source();
            }
            eprintln!("{text}");
            ExitCode::FAILURE
        }
    }
}
