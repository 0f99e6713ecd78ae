//! policy: runs [`l04_policy_node::PolicyNode`] on every `gait/state` (40 Hz).
//! Subscribes `gait/state`, `joint_states`, `imu/data`, `cmd_vel`, `l04/mode`; publishes
//! `policy/action`, `/diagnostics`. Refuses to start on a model whose contract differs from
//! params/ (naming the first difference); a model without contract metadata starts with a
//! loud warning after the size check.

use std::time::{Duration, Instant};

use clap::Parser;
use l04_math::ACTION_SIZE;
use l04_msgs::geometry_msgs::Twist;
use l04_msgs::l04_msgs::{ControlMode, GaitState, PolicyAction};
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_params::PolicyParams;
use l04_policy::{ContractStatus, Mlp};
use l04_policy_node::{PolicyNode, StampedImu};
use l04_ros::{CommonArgs, Diagnostics, Level, LoopStats, NodeError, NodeShell, RosArgs, Setup, qos};

/// The exported policy at 40 Hz. Parameters: params/policy.yaml.
#[derive(Parser, Debug)]
#[command(name = "policy", version)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    l04_ros::node_main(run)
}

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    let dir = cli.common.params_dir.clone().unwrap_or_else(l04_params::default_params_dir);
    let Setup { params, config, ros } = l04_ros::setup::<PolicyParams>("policy", "policy.yaml", &cli.common, ros)?;
    let policy = l04_params::Policy::from_params(config, &params.robot, &dir.join(l04_params::POLICY_FILE))?;
    let mlp = Mlp::load(&policy.params.model_file).map_err(NodeError::node)?;
    let contract = policy.contract(&params.robot, &params.gait);
    match l04_policy::contract::check(&mlp, &contract, policy.observation.size(), ACTION_SIZE).map_err(NodeError::node)? {
        ContractStatus::Matches => tracing::info!("{}: contract matches params/", policy.params.model_file.display()),
        ContractStatus::SizesOnly => tracing::warn!(
            "{}: NO CONTRACT METADATA — only the sizes ({} -> {}) were checked; observation order, scales and joint order are unverified",
            policy.params.model_file.display(),
            mlp.input_size,
            mlp.output_size
        ),
    }
    let (input_wait, late_after) = (Duration::from_secs_f64(policy.params.input_wait_s), Duration::from_secs_f64(policy.params.late_after_s));
    let max_age = policy.params.sensor_max_age_s;
    let mut node = PolicyNode::new(&params, policy, mlp);

    let declared = l04_ros::Declared::read_only(l04_ros::params::flatten(&node.policy().params));
    let (mut shell, _read_only) = NodeShell::with_parameters("policy", ros, declared)?;
    let action_pub = shell.publisher::<PolicyAction>("policy/action", qos::control())?;
    let diagnostics = Diagnostics::new(shell.publisher("/diagnostics", qos::default())?, shell.name(), "l04/policy");
    let gait_sub = shell.subscription::<GaitState>("gait/state", qos::control())?;
    let js_sub = shell.subscription::<JointState>("joint_states", qos::control())?;
    let imu_sub = shell.subscription::<Imu>("imu/data", qos::control())?;
    let cmd_sub = shell.subscription::<Twist>("cmd_vel", qos::default())?;
    let mode_sub = shell.subscription::<ControlMode>("l04/mode", qos::latched())?;

    let mut joint: Option<JointState> = None;
    let mut imu: Option<StampedImu> = None;
    let mut last_stamp_s = 0.0;
    let mut stats = LoopStats::new(late_after);
    let mut last_skip = None;
    let mut skipped_reported = 0;
    let drain = |joint: &mut Option<JointState>, imu: &mut Option<StampedImu>| {
        while let Ok(Some((m, _))) = js_sub.take() {
            *joint = Some(m);
        }
        while let Ok(Some((m, _))) = imu_sub.take() {
            if let Some(sample) = l04_ros::convert::imu_sample(&m) {
                *imu = Some(StampedImu { stamp_s: m.header.stamp.as_secs_f64(), sample });
            }
        }
    };
    tracing::info!("policy up: {} observations -> {} actions", node.policy().observation.size(), ACTION_SIZE);

    while shell.running() {
        shell.wait(Duration::from_millis(100));
        drain(&mut joint, &mut imu);
        while let Ok(Some((mode, _))) = mode_sub.take() {
            if mode.mode == ControlMode::WALK {
                node.reset();
            }
        }
        while let Ok(Some((twist, _))) = cmd_sub.take() {
            if !node.set_command(&twist, last_stamp_s) {
                tracing::warn!("cmd_vel with a non-finite value refused");
            }
        }
        while let Ok(Some((gait, _))) = gait_sub.take() {
            let started = Instant::now();
            let stamp_s = gait.header.stamp.as_secs_f64();
            last_stamp_s = stamp_s;
            // The step's own joint state and IMU sample (bridge publishes them with the stamp
            // gait computed this step from): wait briefly, so lockstep runs see the same inputs.
            let ready = |j: &Option<JointState>, i: &Option<StampedImu>| {
                j.as_ref().is_some_and(|j| j.header.stamp.as_secs_f64() >= stamp_s) && i.as_ref().is_some_and(|i| i.stamp_s >= stamp_s)
            };
            let deadline = started + input_wait;
            while !ready(&joint, &imu) && Instant::now() < deadline && shell.running() {
                shell.wait(deadline.saturating_duration_since(Instant::now()));
                drain(&mut joint, &mut imu);
            }
            let js = joint.as_ref().map(|j| (j.header.stamp.as_secs_f64(), j.position.as_slice(), j.velocity.as_slice()));
            match node.step(&gait, js, imu.as_ref()) {
                Ok(action) => {
                    if let Err(e) = action_pub.publish(action) {
                        tracing::warn!("action not published: {e:?}");
                    }
                    last_skip = None;
                }
                Err(skip) => {
                    let kind = std::mem::discriminant(&skip);
                    if last_skip != Some(kind) {
                        tracing::warn!("policy step {} skipped: {skip}", gait.tick);
                        last_skip = Some(kind);
                    }
                }
            }
            stats.record(stamp_s, started.elapsed());
            if node.counters.steps % 40 == 0 {
                let c = node.counters;
                let summary = stats.summary();
                // Warn for a window with late or skipped steps; the totals stay in the values.
                let level = if summary.overruns > 0 || c.skipped > skipped_reported { Level::Warn } else { Level::Ok };
                skipped_reported = c.skipped;
                diagnostics.publish(gait.header.stamp, level, "inferring", &summary, &[
                    ("published", c.published.to_string()),
                    ("skipped", c.skipped.to_string()),
                    ("late_inferences", stats.total_overruns.to_string()),
                    ("refused_commands", c.refused_commands.to_string()),
                    ("command", format!("{:?}", node.command())),
                    ("sensor_max_age_s", max_age.to_string()),
                ]);
            }
        }
    }
    Ok(())
}
