//! gait: runs [`l04_gait::GaitNode`] on the hardware tick of `joint_states`.
//! Subscribes `joint_states`, `l04/mode`; publishes `joint_targets` (1 kHz),
//! `gait/state` (40 Hz), `/diagnostics`.

use std::time::{Duration, Instant};

use clap::Parser;
use l04_gait::{GaitNode, GaitNodeParams};
use l04_msgs::l04_msgs::{ControlMode, GaitState, JointTargets, PolicyAction};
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
    let action_sub = shell.subscription::<PolicyAction>("policy/action", qos::control())?;
    let action_wait = Duration::from_secs_f64(cfg.action_wait_s.max(0.0));
    let mut action_counts = (0u64, 0u64);
    let mut actions_missing = 0u64;

    let mut targets = JointTargets::default();
    let mut stats = LoopStats::new(Duration::from_micros(200));
    tracing::info!(decimation = params.gait.decimation, "gait up");

    while shell.running() {
        shell.wait(Duration::from_millis(100));
        while let Ok(Some((mode, _))) = mode_sub.take() {
            gait.on_mode(&mode);
        }
        // Applies every waiting action; counts (applied, dropped as late or not finite).
        let take_actions = |gait: &mut GaitNode, counts: &mut (u64, u64)| {
            while let Ok(Some((a, _))) = action_sub.take() {
                if gait.apply_action(a.gait_tick, a.action) {
                    counts.0 += 1;
                } else {
                    counts.1 += 1;
                }
            }
        };
        take_actions(&mut gait, &mut action_counts);
        while let Ok(Some((state, _))) = states_sub.take() {
            let started = Instant::now();
            let tick = tick_slot(&state.header.stamp, hz);
            // The tick after a policy step: its action is due (lockstep: wait for it, so
            // every run applies it on the same tick); none → the held residual stays.
            if cfg.expect_policy && gait.awaiting_action().is_some_and(|t| t + 1 == tick) {
                let deadline = started + action_wait;
                while gait.awaiting_action().is_some() && Instant::now() < deadline && shell.running() {
                    shell.wait(deadline.saturating_duration_since(Instant::now()));
                    take_actions(&mut gait, &mut action_counts);
                }
                if gait.awaiting_action().is_some() {
                    // No answer in time (stale sensors, a non-finite step, a dead policy):
                    // feedforward only until the policy answers again.
                    actions_missing += 1;
                    gait.clear_residual();
                }
            }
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
                    ("policy_actions_applied", action_counts.0.to_string()),
                    ("policy_actions_dropped", action_counts.1.to_string()),
                    ("policy_actions_missing", actions_missing.to_string()),
                ]);
            }
        }
    }
    Ok(())
}
