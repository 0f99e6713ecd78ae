//! chain: bridge, gait and pd composed in one process ([`l04_chain::Chain`]), the hardware on
//! the `/hw/*` topics. `fake_hw --chain` runs the same chain with the simulator in its thread.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Parser;
use l04_chain::{COMPONENTS, Chain, ChainParams, HardwareLink};
use l04_params::Params;
use l04_ros::{CommonArgs, NodeError, RosArgs};

// Counts the loop thread's allocations (reported on exit and in the summary).
#[global_allocator]
static ALLOC: l04_ros::alloc::Counting = l04_ros::alloc::Counting;

/// The 1 kHz chain in one process (bridge + gait + pd, no DDS between them).
#[derive(Parser, Debug)]
#[command(name = "chain", version)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    /// Write the bridge's counters and the state → command latency as JSON here on exit.
    #[arg(long)]
    summary: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    l04_ros::node_main(run)
}

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    let dir = cli.common.params_dir.clone().unwrap_or_else(l04_params::default_params_dir);
    let params = Params::load(&dir)?;
    let cfg = ChainParams::load(&ros, &dir, &params, &COMPONENTS)?;
    // Before the context: the DDS threads it starts inherit the policy (the hand-off is theirs too).
    l04_ros::realtime::apply(&cfg.pd.realtime);
    let context = l04_ros::open_context()?;
    // The observers' topics go out from a worker: the loop thread copies into pooled
    // messages and does not allocate (declared first: it outlives the outlets).
    let offload = l04_ros::Offload::start().map_err(NodeError::node)?;
    let mut chain = Chain::new(context, ros, &dir, &params, cfg, &offload, HardwareLink::Topics)?;
    let (state_sub, imu_sub) = chain.hardware_topics()?;
    tracing::info!("chain up: bridge → pd → bridge in-process, gait after each command");

    let drain_imu = |chain: &mut Chain| {
        for msg in imu_sub.messages() {
            chain.on_imu(&msg);
        }
    };
    while chain.running() {
        chain.shell().wait(Duration::from_millis(5));
        drain_imu(&mut chain);
        chain.poll_pd();
        chain.take_actions();
        for msg in state_sub.messages() {
            let started = Instant::now();
            if !chain.take_state(&msg, started) {
                continue;
            }
            // The IMU sample of this tick comes on its own topic, right behind the state.
            let deadline = started + chain.input_wait();
            while !chain.inputs_ready() && Instant::now() < deadline && chain.running() {
                chain.shell().wait(deadline.saturating_duration_since(Instant::now()));
                drain_imu(&mut chain);
            }
            if !chain.inputs_ready() {
                chain.input_wait_expired();
            }
            // Published on hw/motor_command: no hardware error can come of it.
            let answered = chain.answer(started, None).unwrap_or(None);
            chain.after_command(answered);
        }
        chain.watch();
    }
    l04_ros::node::write_summary(cli.summary.as_deref(), &chain.summary()).map_err(NodeError::node)?;
    Ok(())
}
