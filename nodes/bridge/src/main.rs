//! bridge: runs [`l04_bridge::Bridge`] between the hardware topics and the canonical ones.
//! Subscribes `hw/motor_state`, `hw/imu`, `joint_efforts`; publishes `joint_states`,
//! `imu/data`, `hw/motor_command`, `/diagnostics` (once per 1000 states).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Parser;
use l04_bridge::BridgeParams;
use l04_bridge::runtime::{BridgeRuntime, CommandLink};
use l04_ros::{CommonArgs, NodeError, NodeShell, RosArgs, Setup, topics};

/// Hardware <-> canonical joints. Parameters: params/bridge.yaml.
#[derive(Parser, Debug)]
#[command(name = "bridge", version)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    /// Write counters and the state → command latency as JSON here on exit.
    #[arg(long)]
    summary: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    l04_ros::node_main(run)
}

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    let Setup { params, config: cfg, ros } = l04_ros::setup::<BridgeParams>("bridge", "bridge.yaml", &cli.common, ros)?;
    let declared = l04_ros::Declared::read_only(l04_ros::params::flatten(&cfg));
    // Before the context: the DDS threads it starts inherit the policy (the hand-off is theirs too).
    l04_ros::realtime::apply(&cfg.realtime);
    let (mut shell, _read_only) = NodeShell::with_parameters("bridge", ros, declared)?;
    let mut rt = BridgeRuntime::new(&mut shell, &params, cfg, None, CommandLink::Topic)?;
    let state_sub = shell.subscribe(&topics::HW_MOTOR_STATE)?;
    let imu_sub = shell.subscribe(&topics::HW_IMU)?;
    let efforts_sub = shell.subscribe(&topics::JOINT_EFFORTS)?;
    tracing::info!("bridge up: {} motors", params.hardware.motor_map().len());

    while shell.running() {
        shell.wait(Duration::from_millis(100));
        for msg in state_sub.messages() {
            if rt.on_motor_state(&msg, Instant::now()).is_some() {
                rt.publish_joint_state();
            }
            rt.report();
        }
        for msg in imu_sub.messages() {
            if rt.on_imu(&msg).is_some() {
                rt.publish_imu();
            }
        }
        for msg in efforts_sub.messages() {
            rt.on_efforts(&msg);
        }
    }
    let c = rt.bridge.counters;
    tracing::info!(states = c.states, commands = c.commands, "bridge stopped");
    l04_ros::node::write_summary(cli.summary.as_deref(), &rt.summary()).map_err(NodeError::node)?;
    Ok(())
}
