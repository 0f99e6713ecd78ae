//! `l04 router`: the Zenoh router the nodes' sessions connect to when
//! `RMW_IMPLEMENTATION=rmw_zenoh_cpp` (what `ros2 run rmw_zenoh_cpp rmw_zenohd` is in ROS 2).

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use clap::Args;
use l04_ros::ShellError;

#[derive(Args)]
pub struct RouterArgs {
    /// Listen here instead of zenoh.yaml's router.listen (repeatable), e.g.
    /// --listen tcp/127.0.0.1:7447 --listen tcp/192.168.1.10:7447 to let a laptop in.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
}

/// Runs the router until SIGINT or SIGTERM.
pub fn router(args: RouterArgs, params_dir: &Path) -> Result<(), ShellError> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop)).map_err(ShellError::Signal)?;
    }
    let session = l04_ros::middleware::open_router(params_dir, &args.listen)?;
    tracing::info!(zid = %session.zid(), "zenoh router running (multicast scouting off); stop with Ctrl-C");
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50));
    }
    tracing::info!("zenoh router stopping");
    Ok(())
}
