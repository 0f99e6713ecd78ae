//! gait: runs [`l04_gait::GaitNode`] on the hardware tick of `joint_states`.
//! Subscribes `joint_states`, `l04/mode`; publishes `joint_targets` (1 kHz),
//! `gait/state` (40 Hz), `/diagnostics`.

use std::time::{Duration, Instant};

use clap::Parser;
use l04_gait::{GaitNode, GaitNodeParams};
use l04_msgs::l04_msgs::{ControlMode, GaitState, JointTargets};
use l04_msgs::sensor_msgs::JointState;
use l04_ros::{CommonArgs, Diagnostics, Level, LoopStats, NodeError, NodeShell, RosArgs, Setup, qos, tick_slot};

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
    let hz = params.gait.params.rates.hardware_hz;
    let mut gait = GaitNode::new(&params, &cfg);

    let declared = l04_ros::Declared::read_only(l04_ros::params::flatten(&cfg));
    let (mut shell, _read_only) = NodeShell::with_parameters("gait", ros, declared)?;
    let targets_pub = shell.publisher::<JointTargets>("joint_targets", qos::control())?;
    let state_pub = shell.publisher::<GaitState>("gait/state", qos::control())?;
    let diagnostics = Diagnostics::new(shell.publisher("/diagnostics", qos::default())?, shell.name(), "l04/gait");
    let mode_sub = shell.subscription::<ControlMode>("l04/mode", qos::latched())?;
    let states_sub = shell.subscription::<JointState>("joint_states", qos::control())?;

    let mut targets = JointTargets::default();
    let mut stats = LoopStats::new(Duration::from_micros(200));
    tracing::info!(decimation = params.gait.decimation, "gait up");

    while shell.running() {
        shell.wait(Duration::from_millis(100));
        while let Ok(Some((mode, _))) = mode_sub.take() {
            gait.on_mode(&mode);
        }
        while let Ok(Some((state, _))) = states_sub.take() {
            let started = Instant::now();
            let tick = tick_slot(&state.header.stamp, hz);
            let stamp_s = state.header.stamp.as_secs_f64();
            let gait_state = gait.on_tick(tick, stamp_s, &mut targets);
            let _ = targets_pub.publish(targets.clone());
            if let Some(s) = gait_state {
                let _ = state_pub.publish(s);
            }
            stats.record(stamp_s, started.elapsed());
            if tick % u64::from(hz) == 0 {
                let level = if gait.ik_clamped > 0 { Level::Warn } else { Level::Ok };
                let message = if gait.walking() { "stepping" } else { "standing" };
                diagnostics.publish(state.header.stamp, level, message, &stats.summary(), &[
                    ("phase", format!("{:.3}", gait.feedforward().phase())),
                    ("ik_clamped", gait.ik_clamped.to_string()),
                ]);
            }
        }
    }
    Ok(())
}
