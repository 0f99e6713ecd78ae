//! `fake_hw --chain`: the composed chain ([`l04_chain::Chain`]) and the simulator in one
//! thread, the hardware called through [`l04_hardware::Hardware`] ([`SimHardware`]):
//! read tick k → bridge → pd → bridge → write, then the observers' copies and gait's next
//! target. Only the policy (and every observer) is on DDS. A lockstep run ends in the same
//! state hash as fake_hw and the chain on the topics.

use std::time::{Duration, Instant};

use l04_chain::{COMPONENTS, Chain, ChainParams, HardwareLink};
use l04_fake_hw::runtime::{SimPublishers, publish_ground_truth, report};
use l04_fake_hw::{FakeHardware, FakeHwParams, SimHardware};
use l04_hardware::Hardware;
use l04_msgs::l04_msgs::MotorState;
use l04_msgs::rosgraph_msgs::Clock;
use l04_msgs::sensor_msgs::Imu;
use l04_msgs::std_msgs::Header;
use l04_params::Params;
use l04_ros::offload::OBSERVER_POOL;
use l04_ros::{LatencyHistogram, LoopStats, NodeError, NodeShell, Outlet, RosArgs};
use l04_sim::L04Sim;

use super::{Cli, window};

pub fn run(cli: &Cli, ros: RosArgs) -> Result<(), NodeError> {
    let dir = cli.common.params_dir.clone().unwrap_or_else(l04_params::default_params_dir);
    let params = Params::load(&dir)?;
    let components: Vec<&str> = COMPONENTS.iter().copied().chain(["fake_hw"]).collect();
    let chain_cfg = ChainParams::load(&ros, &dir, &params, &components)?;
    let ns = ros.namespace.clone().unwrap_or_else(|| "/".into());
    let cfg: FakeHwParams = l04_params::read_checked_node_params(&ns, "fake_hw", &l04_chain::source(&ros, &dir, "fake_hw", "fake_hw.yaml"), &params)?;
    cfg.validate(&params).map_err(NodeError::node)?;
    let sim = L04Sim::load(&cfg.model_file, &params.robot).map_err(NodeError::node)?;
    let mut hw = SimHardware::new(FakeHardware::new(sim, &params, &cfg).map_err(NodeError::node)?, cfg.pacing);
    let mut window = window::Window::open(cli.viewer, hw.fake().sim())?;

    // The loop is the chain's: pd's realtime block, before the context (its threads inherit it).
    l04_ros::realtime::apply(&chain_cfg.pd.realtime);
    let context = l04_ros::open_context()?;
    let offload = l04_ros::Offload::start().map_err(NodeError::node)?;
    let declared = l04_ros::Declared::read_only(l04_ros::params::flatten(&cfg));
    // The simulator's node on a participant of its own: ros2-client counts a node's matched
    // readers from its participant's status events, which the nodes of one participant share
    // out between them, so `--wait-for-subscribers` could not count on the chain's.
    let (mut shell, _read_only) = NodeShell::with_parameters_in(l04_ros::open_context()?, "fake_hw", ros.clone(), declared)?;
    let mut chain = Chain::new(context, ros, &dir, &params, chain_cfg, &offload, HardwareLink::InProcess)?;
    if cfg.pacing == l04_fake_hw::Pacing::Lockstep {
        chain.gait.pace_every_step();
    }
    let SimPublishers { state: state_pub, imu: imu_pub, clock: clock_pub, odom: odom_pub, feet: feet_pub, diagnostics } =
        SimPublishers::new(&mut shell, &cli.wait_for_subscribers, cli.wait_timeout_s)?;
    // What the loop reads goes out for observers from the offload worker (no allocation here).
    let state_out = Outlet::offloaded(state_pub, &offload, OBSERVER_POOL);
    let imu_out = Outlet::offloaded(imu_pub, &offload, OBSERVER_POOL);
    let clock_out = Outlet::offloaded(clock_pub, &offload, OBSERVER_POOL);

    let duration_ticks = (cfg.duration_s / hw.fake().sim().timestep_s()).round() as u64;
    let mut state = MotorState { header: Header { frame_id: String::new(), ..Header::default() }, ..MotorState::default() };
    let mut imu = Imu { header: Header { frame_id: params.hardware.params.imu.frame_id.clone(), ..Header::default() }, ..Imu::default() };
    let mut clock = Clock::default();
    let mut stats = LoopStats::new(Duration::from_millis(1));
    let mut published = l04_fake_hw::Published::default();
    let mut missed_reported = 0u64;
    let mut last_tick = None;
    let started_at = Instant::now();
    tracing::info!(pacing = ?cfg.pacing, fixed_base = cfg.fixed_base, seed = cfg.seed, "fake_hw up with the chain in-process: {} motors, model {}", params.hardware.motor_map().len(), cfg.model_file.display());

    let mut publish_failures = 0u64;
    while chain.running() {
        hw.read(&mut state, &mut imu).map_err(NodeError::node)?;
        // As behind the topics: the run ends having stepped to `duration_s`, its last tick unanswered.
        if duration_ticks > 0 && state.tick >= duration_ticks {
            break;
        }
        let started = Instant::now();
        let new_tick = last_tick != Some(state.tick);
        last_tick = Some(state.tick);
        chain.tick(&state, &imu, started, &mut hw).map_err(NodeError::node)?;
        // The command is out: now the observers' copies of what was read (a tick held before
        // the first command is read again; its copies went out already).
        if new_tick {
            imu_out.send(&imu);
            state_out.send(&state);
            clock.clock = state.header.stamp;
            clock_out.send(&clock);
            published.hw_imu += 1;
            published.hw_motor_state += 1;
            published.clock += 1;
            if state.tick.is_multiple_of(u64::from(cfg.ground_truth_decimation)) {
                publish_failures += publish_ground_truth(hw.fake_mut(), &odom_pub, &feet_pub, &mut published);
            }
        }
        chain.watch();
        if new_tick {
            stats.record(hw.fake().time_s(), started.elapsed());
            window.show(hw.fake_mut().sim_mut());
            if state.tick.is_multiple_of(1000) && state.tick > 0 {
                published.diagnostics += 1;
                report(&diagnostics, hw.fake(), &mut stats, hw.missed_ticks() > missed_reported, publish_failures, hw.missed_ticks());
                missed_reported = hw.missed_ticks();
            }
        }
    }
    let mut summary = hw.fake().summary();
    summary.published = published;
    // State taken → command written: the hardware round trip, all of it in this thread.
    let latency: &LatencyHistogram = &chain.bridge.latency;
    summary.timing = Some(l04_fake_hw::Timing::new(started_at.elapsed().as_secs_f64(), summary.ticks, latency, hw.missed_ticks()));
    tracing::info!(ticks = summary.ticks, state_hash = %summary.state_hash, missed_deadlines = summary.counters.missed_deadlines, "fake_hw stopped");
    let mut json = serde_json::to_value(&summary).map_err(|e| NodeError::node(std::io::Error::other(e)))?;
    json["chain"] = chain.summary();
    json["hardware_observer_pool_waits"] = (state_out.pool_waits() + imu_out.pool_waits() + clock_out.pool_waits()).into();
    l04_ros::node::write_summary(cli.summary.as_deref(), &json).map_err(NodeError::node)?;
    Ok(())
}
