//! policy: runs [`l04_policy_node::PolicyNode`] on every `gait/state` (40 Hz).
//! Subscribes `gait/state`, `joint_states`, `imu/data`, `cmd_vel`; publishes
//! `policy/action`, `/diagnostics`. Refuses to start on a model whose contract differs from
//! params/ (naming the first difference); a model without contract metadata starts with a
//! loud warning after the size check.

use std::time::{Duration, Instant};

use clap::Parser;
use l04_math::ACTION_SIZE;
use l04_params::PolicyParams;
use l04_policy::ContractStatus;
use l04_policy_node::{PolicyNode, RecentInputs};
use l04_ros::{CommonArgs, Level, LoopStats, NodeError, NodeShell, RosArgs, Setup, topics};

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
    let (mlp, status) = l04_policy_node::load_checked(&params, &policy).map_err(NodeError::node)?;
    match status {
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
    let action_pub = shell.advertise(&topics::POLICY_ACTION)?;
    let diagnostics = shell.diagnostics("l04/policy")?;
    let gait_sub = shell.subscribe(&topics::GAIT_STATE)?;
    let js_sub = shell.subscribe(&topics::JOINT_STATES)?;
    let imu_sub = shell.subscribe(&topics::IMU_DATA)?;
    let cmd_sub = shell.subscribe(&topics::CMD_VEL)?;
    let mode_sub = shell.subscribe(&topics::MODE)?;

    let mut inputs = RecentInputs::default();
    let mut not_own: u64 = 0;
    let mut last_stamp_s = 0.0;
    let mut stats = LoopStats::new(late_after);
    let mut last_skip = None;
    let (mut skipped_reported, mut not_own_reported) = (0, 0);
    let drain = |inputs: &mut RecentInputs| {
        for m in js_sub.messages() {
            inputs.push_joint_state(m);
        }
        for m in imu_sub.messages() {
            inputs.push_imu(&m);
        }
    };
    tracing::info!("policy up: {} observations -> {} actions", node.policy().observation.size(), ACTION_SIZE);

    while shell.running() {
        shell.wait(Duration::from_millis(100));
        drain(&mut inputs);
        // pd stopping: the command winds down to zero (and stays there until the next walk).
        for mode in mode_sub.messages() {
            node.on_mode(mode.mode);
        }
        for twist in cmd_sub.messages() {
            if !node.set_command(&twist, last_stamp_s) {
                tracing::warn!("cmd_vel with a non-finite value refused");
            }
        }
        for gait in gait_sub.messages() {
            let started = Instant::now();
            let stamp_s = gait.header.stamp.as_secs_f64();
            last_stamp_s = stamp_s;
            // The step's own joint state and IMU sample (bridge publishes them with the stamp
            // gait computed this step from): wait briefly, so lockstep runs see the same inputs.
            let deadline = started + input_wait;
            while !inputs.ready(stamp_s) && Instant::now() < deadline && shell.running() {
                shell.wait(deadline.saturating_duration_since(Instant::now()));
                drain(&mut inputs);
            }
            let (js, imu) = inputs.for_step(stamp_s);
            if js.is_some_and(|j| j.0 != stamp_s) || imu.is_some_and(|i| i.stamp_s != stamp_s) {
                not_own += 1;
                if not_own.is_power_of_two() {
                    tracing::warn!(
                        "policy step {}: its own joint state / IMU sample had not arrived within input_wait_s; observed the stamps {:?} / {:?} ({not_own} such steps)",
                        gait.tick,
                        js.map(|j| j.0),
                        imu.map(|i| i.stamp_s)
                    );
                }
            }
            match node.step(&gait, js, imu) {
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
            if node.counters.steps.is_multiple_of(40) {
                let c = node.counters;
                let summary = stats.summary();
                // Warn for a window with late or skipped steps; the totals stay in the values.
                let level = if summary.overruns > 0 || c.skipped > skipped_reported || not_own > not_own_reported { Level::Warn } else { Level::Ok };
                (skipped_reported, not_own_reported) = (c.skipped, not_own);
                diagnostics.publish(
                    gait.header.stamp,
                    level,
                    "inferring",
                    &summary,
                    &[
                        ("published", c.published.to_string()),
                        ("skipped", c.skipped.to_string()),
                        ("awaiting_inputs", c.awaiting_inputs.to_string()),
                        ("late_inferences", stats.total_overruns.to_string()),
                        ("inputs_not_own", not_own.to_string()),
                        ("refused_commands", c.refused_commands.to_string()),
                        ("command", format!("{:?}", node.command())),
                        ("sensor_max_age_s", max_age.to_string()),
                    ],
                );
            }
        }
    }
    Ok(())
}
