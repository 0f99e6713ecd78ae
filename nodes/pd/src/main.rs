//! pd: runs [`l04_pd::PdNode`] on every `joint_states` sample.
//! Subscribes `joint_states`, `imu/data`, `joint_targets`; publishes `joint_efforts`,
//! `l04/mode` (latched), `/diagnostics`; serves `l04/stand`, `l04/walk`, `l04/damp`,
//! `l04/estop` (std_srvs/Trigger).

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use clap::Parser;
use l04_msgs::l04_msgs::{ControlMode, JointEfforts, JointTargets, PolicyAction};
use l04_msgs::rosgraph_msgs::Clock;
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_msgs::std_msgs::Header;
use l04_msgs::std_srvs::{TriggerRequest, TriggerResponse};
use l04_pd::{Mode, PdNode, PdParams, Request, StampedImu, StampedTargets, StateIn};
use l04_ros::{CommonArgs, Diagnostics, Level, LoopStats, NodeError, NodeShell, RosArgs, Setup, ShellError, qos, stamp, tick_slot};
use ros2_client::Server;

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

/// Recent targets by slot: pd applies the previous slot's target, whatever arrived since.
const TARGET_HISTORY: usize = 8;

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    let Setup { params, config, ros } = l04_ros::setup::<PdParams>("pd", "pd.yaml", &cli.common, ros)?;
    let hz = params.gait.params.rates.hardware_hz;
    let mut pd = PdNode::new(&params, config).map_err(NodeError::node)?;
    let n = params.robot.joints().len();

    // `use_sim_time` is ours (the state watchdog on /clock): declared to ros2-client it would
    // open its own /clock reader typed builtin_interfaces/Time, a second type on /clock.
    let mut values = l04_ros::params::flatten(pd.params());
    values.retain(|(name, _)| name != "use_sim_time");
    let declared = l04_ros::Declared { values, tunable: l04_pd::TUNABLE };
    let (mut shell, param_updates) = NodeShell::with_parameters("pd", ros, declared)?;
    let efforts_pub = shell.publisher::<JointEfforts>("joint_efforts", qos::control())?;
    let mode_pub = shell.publisher::<ControlMode>("l04/mode", qos::latched())?;
    let diagnostics = Diagnostics::new(shell.publisher("/diagnostics", qos::default())?, shell.name(), "l04/pd");
    let imu_sub = shell.subscription::<Imu>("imu/data", qos::control())?;
    let targets_sub = shell.subscription::<JointTargets>("joint_targets", qos::control())?;
    let states_sub = shell.subscription::<JointState>("joint_states", qos::control())?;
    let action_sub = shell.subscription::<PolicyAction>("policy/action", qos::control())?;
    let clock_sub = if pd.params().use_sim_time { Some(shell.subscription::<Clock>("/clock", qos::default())?) } else { None };
    let mut sim_now_s: Option<f64> = None;
    let mut last_state_s = f64::NEG_INFINITY;
    let services: Vec<(Request, Server<TriggerRequest, TriggerResponse>)> = [
        (Request::Stand, "l04/stand"),
        (Request::Walk, "l04/walk"),
        (Request::Damp, "l04/damp"),
        (Request::Estop, "l04/estop"),
    ]
    .into_iter()
    .map(|(r, name)| Ok((r, shell.server(name, "std_srvs", "Trigger")?)))
    .collect::<Result<_, ShellError>>()?;

    let publish_mode = |mode: Mode, slot: u64, stamp_s: f64, reason: &str| {
        let msg = ControlMode { header: Header { stamp: stamp(stamp_s), frame_id: String::new() }, tick: slot, mode: mode.code(), reason: reason.to_owned() };
        if let Err(e) = mode_pub.publish(msg) {
            tracing::error!("mode not published: {e:?}");
        }
    };
    publish_mode(pd.mode(), 0, 0.0, "started");

    let input_wait = Duration::from_secs_f64(pd.params().input_wait_s);
    let state_timeout = Duration::from_secs_f64(pd.params().state_timeout_s);
    let mut imu: Option<StampedImu> = None;
    let mut targets: VecDeque<StampedTargets> = VecDeque::with_capacity(TARGET_HISTORY + 1);
    let mut efforts = JointEfforts { effort: vec![0.0; n], ..JointEfforts::default() };
    let mut stats = LoopStats::new(Duration::from_micros(200));
    let mut last_state_at = Instant::now();
    let mut state_timed_out = false;
    tracing::info!(startup = ?pd.params().startup_mode, "pd up");

    let drain_imu = |imu: &mut Option<StampedImu>| {
        while let Ok(Some((msg, _))) = imu_sub.take() {
            // The bridge already refused non-finite samples; refuse again rather than trust.
            if let Some(sample) = l04_ros::convert::imu_sample(&msg) {
                *imu = Some(StampedImu { stamp_s: msg.header.stamp.as_secs_f64(), sample });
            }
        }
    };
    let drain_targets = |targets: &mut VecDeque<StampedTargets>| {
        while let Ok(Some((t, _))) = targets_sub.take() {
            if targets.len() == TARGET_HISTORY {
                targets.pop_front();
            }
            targets.push_back(StampedTargets { slot: t.tick, stamp_s: t.header.stamp.as_secs_f64(), position: t.position });
        }
    };

    while shell.running() {
        shell.wait(Duration::from_millis(5));
        drain_imu(&mut imu);
        drain_targets(&mut targets);
        while let Ok(Some((action, _))) = action_sub.take() {
            pd.on_policy_action(action.header.stamp.as_secs_f64());
        }
        while let Some((name, value)) = param_updates.next() {
            match l04_ros::params::as_f64(&value).map(|v| pd.set_tunable(&name, v)) {
                Some(Ok(())) => tracing::info!("parameter {name} = {value:?}"),
                Some(Err(e)) => tracing::warn!("parameter {name} = {value:?} refused: {e}"),
                None => tracing::warn!("parameter {name} = {value:?} refused: not a number"),
            }
        }
        for (request, server) in &services {
            while let Ok(Some((id, _))) = server.receive_request() {
                let response = match pd.request(*request, "service") {
                    Ok(mode) => TriggerResponse { success: true, message: format!("mode: {}", mode.name()) },
                    Err(refused) => TriggerResponse { success: false, message: refused.to_string() },
                };
                tracing::info!(?request, success = response.success, "{}", response.message);
                if let Err(e) = server.send_response(id, response) {
                    tracing::warn!("service response not sent: {e:?}");
                }
            }
        }
        while let Ok(Some((state, _))) = states_sub.take() {
            let started = Instant::now();
            last_state_at = started;
            last_state_s = state.header.stamp.as_secs_f64();
            state_timed_out = false;
            let slot = tick_slot(&state.header.stamp, hz);
            let stamp_s = state.header.stamp.as_secs_f64();
            // This tick's inputs: the IMU sample of the same stamp (bridge sends it right after
            // the joint state) and, walking, the target gait computed at slot k−1. Wait briefly
            // for them, so that lockstep runs use the same inputs every time.
            let deadline = started + input_wait;
            let ready = |imu: &Option<StampedImu>, targets: &VecDeque<StampedTargets>, walking: bool| {
                imu.as_ref().is_some_and(|i| i.stamp_s >= stamp_s) && (!walking || targets.iter().any(|t| t.slot + 1 >= slot))
            };
            while !ready(&imu, &targets, pd.mode() == Mode::Walk) && Instant::now() < deadline && shell.running() {
                shell.wait(deadline.saturating_duration_since(Instant::now()));
                drain_imu(&mut imu);
                drain_targets(&mut targets);
            }
            let target = targets.iter().rev().find(|t| t.slot < slot).or(targets.back());
            let state_in = StateIn { slot, stamp_s, position: &state.position, velocity: &state.velocity };
            pd.on_state(&state_in, imu.as_ref(), target, &mut efforts.effort);
            efforts.header.stamp = state.header.stamp;
            efforts.tick = slot;
            efforts.mode = pd.mode().code();
            if let Err(e) = efforts_pub.publish(efforts.clone()) {
                tracing::warn!("efforts not published: {e:?}");
            }
            stats.record(stamp_s, started.elapsed());
            if slot % u64::from(hz) == 0 {
                let c = pd.counters;
                let level = match pd.mode() {
                    Mode::Estop => Level::Error,
                    Mode::Damping if pd.last_fault.is_some() => Level::Warn,
                    _ => Level::Ok,
                };
                let fault = pd.last_fault.as_ref().map_or_else(String::new, ToString::to_string);
                diagnostics.publish(state.header.stamp, level, pd.mode().name(), &stats.summary(), &[
                    ("mode", pd.mode().name().to_owned()),
                    ("faults", c.faults.to_string()),
                    ("last_fault", fault),
                    ("late_targets", c.late_targets.to_string()),
                    ("saturated_joint_ticks", c.saturated_joint_ticks.to_string()),
                ]);
            }
        }
        // The state watchdog: on /clock with use_sim_time (a lockstep sim that stalls with
        // the machine is not a fault; a hardware that ticks without states is), else wall time.
        if let Some(clock) = &clock_sub {
            while let Ok(Some((c, _))) = clock.take() {
                sim_now_s = Some(c.clock.as_secs_f64());
            }
        }
        let silent = match clock_sub {
            Some(_) => sim_now_s.is_some_and(|now| now - last_state_s > pd.params().state_timeout_s),
            None => last_state_at.elapsed() > state_timeout,
        };
        if !state_timed_out && silent && pd.mode() != Mode::Damping {
            state_timed_out = true;
            pd.on_state_timeout();
        }
        for t in pd.take_transitions() {
            tracing::info!(mode = t.mode.name(), slot = t.slot, "{}", t.reason);
            publish_mode(t.mode, t.slot, t.stamp_s, &t.reason);
        }
    }
    Ok(())
}
