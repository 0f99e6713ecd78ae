//! # l04_ros — the runtime shell of the L04 nodes
//!
//! Everything a node binary needs around its pure logic type, and nothing more:
//! [`RosArgs`] (`--ros-args` as ROS 2 users type them), [`NodeShell`] (a ROS 2 node on a
//! loopback-only DDS participant unless `ROS_AUTOMATIC_DISCOVERY_RANGE` opens it, one poll,
//! SIGINT/SIGTERM), the [`qos`] presets, [`LoopStats`]/[`Diagnostics`] for `/diagnostics`,
//! the absolute-deadline [`Ticker`], and [`node_main`] for a uniform exit code and error text.

pub mod args;
pub mod convert;
pub mod qos;
pub mod shell;
pub mod stats;
pub mod ticker;

use std::process::ExitCode;

pub use args::{ArgsError, RosArgs};
pub use shell::{DiscoveryRange, NodeShell, ShellError, init_logging, open_context};
pub use stats::{Diagnostics, Level, LoopStats, LoopSummary};
pub use ticker::Ticker;

/// Stamp of a tick for messages.
pub fn stamp(time_s: f64) -> l04_msgs::builtin_interfaces::Time {
    l04_msgs::builtin_interfaces::Time::from_secs_f64(time_s)
}

/// The common `main`: splits `--ros-args`, installs logging, runs the node and turns an
/// error into a message on stderr (the whole cause chain) and exit code 1.
pub fn node_main<E: std::error::Error>(run: impl FnOnce(Vec<String>, RosArgs) -> Result<(), E>) -> ExitCode {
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
        Err(e) => {
            let mut text = format!("error: {e}");
            let mut source = e.source();
            while let Some(s) = source {
                text.push_str(&format!("\n  caused by: {s}"));
                source = s.source();
            }
            tracing::error!("{text}");
            eprintln!("{text}");
            ExitCode::FAILURE
        }
    }
}
