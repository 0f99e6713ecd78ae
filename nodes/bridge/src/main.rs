//! bridge: runs [`l04_bridge::Bridge`] between the hardware topics and the canonical ones.
//! Subscribes `hw/motor_state`, `hw/imu`, `joint_efforts`; publishes `joint_states`,
//! `imu/data`, `hw/motor_command`, `/diagnostics` (once per 1000 states).

use std::time::{Duration, Instant};

use clap::Parser;
use l04_bridge::{Bridge, BridgeParams};
use l04_msgs::l04_msgs::{JointEfforts, MotorCommand, MotorState};
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_ros::{CommonArgs, Diagnostics, Level, LoopStats, NodeError, NodeShell, RosArgs, Setup, qos, stamp};

/// Hardware <-> canonical joints. Parameters: params/bridge.yaml.
#[derive(Parser, Debug)]
#[command(name = "bridge", version)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    l04_ros::node_main(run)
}

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    let Setup { params, config: cfg, ros } = l04_ros::setup::<BridgeParams>("bridge", "bridge.yaml", &cli.common, ros)?;
    let mut bridge = Bridge::new(&params, cfg.clone());

    let declared = l04_ros::Declared::read_only(l04_ros::params::flatten(&cfg));
    let (mut shell, _read_only) = NodeShell::with_parameters("bridge", ros, declared)?;
    let joint_states_pub = shell.publisher::<JointState>("joint_states", qos::control())?;
    let imu_pub = shell.publisher::<Imu>("imu/data", qos::control())?;
    let command_pub = shell.publisher::<MotorCommand>("hw/motor_command", qos::control())?;
    let diagnostics = Diagnostics::new(shell.publisher("/diagnostics", qos::default())?, shell.name(), "l04/bridge");
    let state_sub = shell.subscription::<MotorState>("hw/motor_state", qos::control())?;
    let imu_sub = shell.subscription::<Imu>("hw/imu", qos::control())?;
    let efforts_sub = shell.subscription::<JointEfforts>("joint_efforts", qos::control())?;

    let mut joint_state = JointState::default();
    let mut imu = Imu::default();
    let mut command = MotorCommand::default();
    let mut stats = LoopStats::new(Duration::from_micros(200));
    let mut last_refusal = None;
    let mut refused_reported = 0;
    let mut refuse = |refusal: l04_bridge::Refusal| {
        // One line when the kind of refusal changes, not one per tick (counts go to /diagnostics).
        let kind = std::mem::discriminant(&refusal);
        if last_refusal != Some(kind) {
            tracing::warn!("refused: {refusal}");
            last_refusal = Some(kind);
        }
    };
    tracing::info!("bridge up: {} motors", params.hardware.motor_map().len());

    while shell.running() {
        shell.wait(Duration::from_millis(100));
        while let Ok(Some((msg, _))) = state_sub.take() {
            let started = Instant::now();
            match bridge.on_motor_state(&msg, &mut joint_state) {
                Ok(()) => drop(joint_states_pub.publish(joint_state.clone())),
                Err(e) => refuse(e),
            }
            stats.record(msg.header.stamp.as_secs_f64(), started.elapsed());
            if bridge.counters.states % 1000 == 0 && bridge.counters.states > 0 {
                let c = bridge.counters;
                let refused = c.refused_states + c.refused_imus + c.refused_commands;
                // Warn for a window with refusals; the totals stay in the values.
                let (level, message) = if refused > refused_reported { (Level::Warn, "refused input") } else { (Level::Ok, "forwarding") };
                refused_reported = refused;
                diagnostics.publish(stamp(msg.header.stamp.as_secs_f64()), level, message, &stats.summary(), &[
                    ("refused_states", c.refused_states.to_string()),
                    ("refused_imus", c.refused_imus.to_string()),
                    ("refused_commands", c.refused_commands.to_string()),
                    ("clamped_efforts", c.clamped_efforts.to_string()),
                    ("commands", c.commands.to_string()),
                ]);
            }
        }
        while let Ok(Some((msg, _))) = imu_sub.take() {
            match bridge.on_imu(&msg, &mut imu) {
                Ok(()) => drop(imu_pub.publish(imu.clone())),
                Err(e) => refuse(e),
            }
        }
        while let Ok(Some((msg, _))) = efforts_sub.take() {
            match bridge.on_efforts(&msg, &mut command) {
                Ok(()) => drop(command_pub.publish(command.clone())),
                Err(e) => refuse(e),
            }
        }
    }
    tracing::info!(states = bridge.counters.states, commands = bridge.counters.commands, "bridge stopped");
    Ok(())
}
