//! chain: bridge, gait and pd composed in one process, the composed low-latency mode.
//!
//! The same node types and runtimes as the separate `bridge`, `gait` and `pd` processes, as
//! three ROS 2 nodes on one participant (so `ros2 node list`, their parameters and pd's
//! services look the same), but the 1 kHz handoff is a function call: hw/motor_state →
//! bridge → pd (previous slot's target) → bridge → hw/motor_command, then every canonical
//! topic (joint_states, imu/data, joint_efforts, joint_targets, gait/state) is published for
//! observers, and gait computes the next slot's target. Only the hardware link and the
//! policy stay on DDS. A lockstep run gives the same states, tick for tick, as the separate
//! processes (tests/suite.rs checks the state hash).
//!
//! Parameters: each component reads its own section (`bridge:`, `gait:`, `pd:`) of
//! params/bridge.yaml, gait_node.yaml and pd.yaml, or of the `--params-file`s given;
//! `-p` names the component: `-p pd.startup_mode:=stand`. The loop thread takes pd's
//! `realtime` block.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Parser;
use l04_bridge::BridgeParams;
use l04_bridge::runtime::{BridgeRuntime, LATENCY_WARMUP};
use l04_gait::GaitNodeParams;
use l04_gait::runtime::GaitRuntime;
use l04_msgs::l04_msgs::MotorState;
use l04_msgs::sensor_msgs::Imu;
use l04_params::{NodeParamsSource, Params};
use l04_pd::PdParams;
use l04_pd::runtime::{GaitLink, PdRuntime, mode_message};
use l04_ros::{CommonArgs, LatencyHistogram, NodeError, NodeShell, RosArgs, qos};
use thiserror::Error;

const COMPONENTS: [&str; 3] = ["bridge", "gait", "pd"];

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

#[derive(Debug, Error)]
enum ChainArgsError {
    #[error("-r __node:= would give bridge, gait and pd one name; the chain keeps their own (use __ns:= to move them)")]
    NodeRename,
    #[error("-p {key}: name the component, one of bridge, gait, pd (e.g. -p pd.startup_mode:=stand)")]
    Unqualified { key: String },
}

fn main() -> std::process::ExitCode {
    l04_ros::node_main(run)
}

/// One component's parameter sources: its default file unless `--params-file`s are given
/// (each component then picks its own section), and the `-p component.key` overrides.
fn source(ros: &RosArgs, dir: &std::path::Path, component: &str, default_file: &str) -> NodeParamsSource {
    let prefix = format!("{component}.");
    let files = if ros.params_files.is_empty() { vec![dir.join(default_file)] } else { ros.params_files.clone() };
    let overrides = ros.params.iter().filter_map(|(k, v)| Some((k.strip_prefix(&prefix)?.to_owned(), v.clone()))).collect();
    NodeParamsSource { files, overrides }
}

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    if ros.node_name.is_some() {
        return Err(NodeError::node(ChainArgsError::NodeRename));
    }
    if let Some((key, _)) = ros.params.iter().find(|(k, _)| !COMPONENTS.iter().any(|c| k.starts_with(&format!("{c}.")))) {
        return Err(NodeError::node(ChainArgsError::Unqualified { key: key.clone() }));
    }
    let dir = cli.common.params_dir.clone().unwrap_or_else(l04_params::default_params_dir);
    let params = Params::load(&dir)?;
    let ns = ros.namespace.clone().unwrap_or_else(|| "/".into());
    let bridge_cfg: BridgeParams = l04_params::read_checked_node_params(&ns, "bridge", &source(&ros, &dir, "bridge", "bridge.yaml"), &params)?;
    let gait_cfg: GaitNodeParams = l04_params::read_checked_node_params(&ns, "gait", &source(&ros, &dir, "gait", "gait_node.yaml"), &params)?;
    let pd_cfg: PdParams = l04_params::read_checked_node_params(&ns, "pd", &source(&ros, &dir, "pd", "pd.yaml"), &params)?;
    let input_wait = Duration::from_secs_f64(pd_cfg.input_wait_s.max(0.0));

    // One participant for the three nodes; each keeps its name, parameters and topics.
    // Before the context: the DDS threads it starts inherit the policy (the hand-off is theirs too).
    l04_ros::realtime::apply(&pd_cfg.realtime);
    let context = l04_ros::open_context()?;
    // The observers' topics go out from a worker: the loop thread copies into pooled
    // messages and does not allocate (declared first: it outlives the outlets).
    let offload = l04_ros::Offload::start().map_err(NodeError::node)?;
    let read_only = |values| l04_ros::Declared::read_only(values);
    let (mut hw_shell, _) = NodeShell::with_parameters_in(context.clone(), "bridge", ros.clone(), read_only(l04_ros::params::flatten(&bridge_cfg)))?;
    let (mut gait_shell, _) = NodeShell::with_parameters_in(context.clone(), "gait", ros.clone(), read_only(l04_ros::params::flatten(&gait_cfg)))?;
    let (mut pd_shell, mut pd) = PdRuntime::new(context, ros, &params, pd_cfg, GaitLink::InProcess, Some(&offload))?;
    let mut bridge = BridgeRuntime::new(&mut hw_shell, &params, bridge_cfg, Some(&offload))?;
    let standby = l04_gait::standby::Standby::configured(&dir, &params, &gait_cfg).map_err(NodeError::node)?;
    let mut gait = GaitRuntime::new(&mut gait_shell, &params, &gait_cfg, standby, Some(&offload))?;
    let state_sub = hw_shell.subscription::<MotorState>("hw/motor_state", qos::control())?;
    let imu_sub = hw_shell.subscription::<Imu>("hw/imu", qos::control())?;
    tracing::info!("chain up: bridge → pd → bridge in-process, gait after each command");

    let drain_imu = |bridge: &mut BridgeRuntime, pd: &mut l04_pd::runtime::PdRuntime, gait: &mut GaitRuntime| {
        for msg in imu_sub.messages() {
            if let Some(imu) = bridge.on_imu(&msg) {
                pd.push_imu(imu);
                gait.push_imu(imu);
                bridge.publish_imu();
            }
        }
    };
    // Inputs complete (state and IMU of the tick) → command handed to DDS: the in-process part.
    let mut compute = LatencyHistogram::new(20_000);
    // Allocations of the loop thread after the warm-up: (compute → command, whole tick, ticks).
    let mut allocs = (0u64, 0u64, 0u64);
    while hw_shell.running() {
        hw_shell.wait(Duration::from_millis(5));
        drain_imu(&mut bridge, &mut pd, &mut gait);
        // pd's topics and services are polled on its own shell: drained when something came.
        pd.handle_requests_if(pd_shell.arrived());
        gait.take_actions();
        for msg in state_sub.messages() {
            let started = Instant::now();
            let tick_allocs = l04_ros::alloc::thread_allocations();
            if bridge.on_motor_state(&msg, started).is_none() {
                bridge.report();
                continue;
            }
            // The IMU sample of this tick comes on its own topic, right behind the state.
            let deadline = started + input_wait;
            while !pd.inputs_ready(bridge.joint_state()) && Instant::now() < deadline && hw_shell.running() {
                hw_shell.wait(deadline.saturating_duration_since(Instant::now()));
                drain_imu(&mut bridge, &mut pd, &mut gait);
            }
            if !pd.inputs_ready(bridge.joint_state()) {
                pd.input_wait_expired(bridge.joint_state());
            }
            let ready_at = Instant::now();
            let allocs_before = l04_ros::alloc::thread_allocations();
            let answered = pd.on_state(bridge.joint_state(), started).map(|efforts| bridge.on_efforts(efforts));
            let allocs_compute = l04_ros::alloc::thread_allocations() - allocs_before;
            if answered == Some(true) && bridge.bridge.counters.commands > LATENCY_WARMUP {
                compute.record(ready_at.elapsed());
                allocs.0 += allocs_compute;
            }
            // The command is out; now the observers' copies and the next slot's target.
            bridge.publish_joint_state();
            if answered.is_some() {
                pd.publish_efforts();
            }
            let targets = gait.on_joint_state(&mut gait_shell, bridge.joint_state());
            pd.push_targets(targets);
            pd.pd.on_gait_state(gait.gait.standing());
            bridge.report();
            pd.report();
            // Every tick, not only between batches: a backlog of states must not delay an e-stop.
            pd.handle_requests_if(pd_shell.arrived());
            if bridge.bridge.counters.commands > LATENCY_WARMUP {
                allocs.1 += l04_ros::alloc::thread_allocations() - tick_allocs;
                allocs.2 += 1;
            }
        }
        for t in pd.watch() {
            gait.on_mode(&mode_message(&t));
        }
    }
    let c = bridge.bridge.counters;
    tracing::info!(states = c.states, commands = c.commands, "chain stopped");
    let mut summary = bridge.summary();
    summary["inputs_to_command"] = compute.to_json();
    let per_tick = |n: u64| if allocs.2 > 0 { n as f64 / allocs.2 as f64 } else { 0.0 };
    let pool_waits = bridge.observer_pool_waits() + pd.observer_pool_waits() + gait.observer_pool_waits();
    summary["observer_pool_waits"] = pool_waits.into();
    if pool_waits > 0 {
        tracing::warn!("the loop waited {pool_waits} times for the observers' publishing worker (it fell {} messages behind)", l04_ros::offload::OBSERVER_POOL);
    }
    summary["allocations_per_tick"] = serde_json::json!({"state_to_command": per_tick(allocs.0), "whole_tick": per_tick(allocs.1), "ticks": allocs.2});
    tracing::info!("allocations per tick: {:.2} from state to command, {:.2} in the whole tick (publishing included)", per_tick(allocs.0), per_tick(allocs.1));
    l04_ros::node::write_summary(cli.summary.as_deref(), &summary).map_err(NodeError::node)?;
    Ok(())
}
