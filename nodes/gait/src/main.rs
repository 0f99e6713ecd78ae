//! gait: runs [`l04_gait::GaitNode`] on the hardware tick of `joint_states`.
//! Subscribes `joint_states`, `l04/mode`, `policy/action`, `cmd_vel`, and `imu/data` for the
//! standby policy (gait_node.yaml `standby`); publishes `joint_targets` (1 kHz),
//! `gait/state` (40 Hz), `/diagnostics`.

use std::time::Duration;

use clap::Parser;
use l04_gait::GaitNodeParams;
use l04_gait::runtime::GaitRuntime;
use l04_gait::standby::Standby;
use l04_ros::{CommonArgs, NodeError, NodeShell, RosArgs, Setup, topics};

/// Feedforward + residual -> IK (40 Hz) -> low-pass (1 kHz) -> joint_targets.
/// Parameters: params/gait_node.yaml (the gait itself: params/gait.yaml).
#[derive(Parser, Debug)]
#[command(name = "gait", version)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    l04_ros::node_main(run)
}

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    let Setup { params, config: cfg, ros } = l04_ros::setup::<GaitNodeParams>("gait", "gait_node.yaml", &cli.common, ros)?;
    let declared = l04_ros::Declared::read_only(l04_ros::params::flatten(&cfg));
    // Before the context: the DDS threads it starts inherit the policy (the hand-off is theirs too).
    l04_ros::realtime::apply(&cfg.realtime);
    let (mut shell, _read_only) = NodeShell::with_parameters("gait", ros, declared)?;
    let dir = cli.common.params_dir.clone().unwrap_or_else(l04_params::default_params_dir);
    let standby = Standby::configured(&dir, &params, &cfg).map_err(NodeError::node)?;
    let mut rt = GaitRuntime::new(&mut shell, &params, &cfg, standby, None)?;
    let mode_sub = shell.subscribe(&topics::MODE)?;
    let states_sub = shell.subscribe(&topics::JOINT_STATES)?;
    let imu_sub = shell.subscribe(&topics::IMU_DATA)?;
    tracing::info!(decimation = params.gait.decimation, "gait up");

    while shell.running() {
        shell.wait(Duration::from_millis(100));
        for mode in mode_sub.messages() {
            rt.on_mode(&mode);
        }
        for imu in imu_sub.messages() {
            rt.push_imu(&imu);
        }
        rt.take_actions();
        for state in states_sub.messages() {
            rt.on_joint_state(&mut shell, &state);
        }
    }
    Ok(())
}
