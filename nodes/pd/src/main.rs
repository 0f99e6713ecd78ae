//! pd: runs [`l04_pd::PdNode`] on every `joint_states` sample.
//! Subscribes `joint_states`, `imu/data`, `joint_targets`, `policy/action`; publishes
//! `joint_efforts`, `l04/mode` (latched), `/diagnostics`; serves `l04/stand`, `l04/walk`,
//! `l04/damp`, `l04/estop` (std_srvs/Trigger).

use std::time::{Duration, Instant};

use clap::Parser;
use l04_pd::PdParams;
use l04_pd::runtime::{GaitLink, PdRuntime, StateClock};
use l04_ros::{CommonArgs, NodeError, RosArgs, Setup, topics};

/// The PD stage and the safety mode machine. Parameters: params/pd.yaml.
#[derive(Parser, Debug)]
#[command(name = "pd", version)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    l04_ros::node_main(run)
}

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    let Setup { params, config, ros } = l04_ros::setup::<PdParams>("pd", "pd.yaml", &cli.common, ros)?;
    // Before the context: the DDS threads it starts inherit the policy (the hand-off is theirs too).
    l04_ros::realtime::apply(&config.realtime);
    let (mut shell, mut rt) = PdRuntime::new(l04_ros::open_context()?, ros, &params, config, GaitLink::Topic, StateClock::Configured, None)?;
    let imu_sub = shell.subscribe(&topics::IMU_DATA)?;
    let targets_sub = shell.subscribe(&topics::JOINT_TARGETS)?;
    let states_sub = shell.subscribe(&topics::JOINT_STATES)?;
    let input_wait = Duration::from_secs_f64(rt.pd.params().input_wait_s);
    tracing::info!(startup = ?rt.pd.params().startup_mode, "pd up");

    let drain = |rt: &mut PdRuntime| {
        for msg in imu_sub.messages() {
            rt.push_imu(&msg);
        }
        for t in targets_sub.messages() {
            rt.push_targets(&t);
        }
    };
    while shell.running() {
        shell.wait(Duration::from_millis(5));
        drain(&mut rt);
        rt.handle_requests();
        for state in states_sub.messages() {
            let started = Instant::now();
            // This tick's inputs: the IMU sample of the same stamp (bridge sends it right after
            // the joint state) and, walking, the target gait computed at slot k−1. Wait briefly
            // for them, so that lockstep runs use the same inputs every time.
            let deadline = started + input_wait;
            while !rt.inputs_ready(&state) && Instant::now() < deadline && shell.running() {
                shell.wait(deadline.saturating_duration_since(Instant::now()));
                drain(&mut rt);
            }
            if !rt.inputs_ready(&state) {
                rt.input_wait_expired(&state);
            }
            if rt.on_state(&state, started).is_some() {
                rt.publish_efforts();
                rt.report();
            }
            // Every tick, not only between batches: a backlog of states must not delay an e-stop.
            rt.handle_requests();
        }
        rt.watch();
    }
    tracing::info!(
        input_waits_expired = rt.input_waits_expired,
        repeated_ticks = rt.pd.counters.repeated_ticks,
        unanswered_without_imu = rt.unanswered_without_imu,
        "pd stopped"
    );
    Ok(())
}
