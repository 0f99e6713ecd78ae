//! chain: bridge, gait and pd composed in one process ([`l04_chain::Chain`]), the hardware on
//! the `/hw/*` topics or behind a shared-memory link (`--hardware shm`). `fake_hw --chain`
//! runs the same chain with the simulator in its thread.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Parser;
use l04_chain::{COMPONENTS, Chain, ChainParams, HardwareLink};
use l04_hardware::{Hardware, HardwareError};
use l04_msgs::l04_msgs::MotorState;
use l04_msgs::sensor_msgs::Imu;
use l04_msgs::std_msgs::Header;
use l04_params::Params;
use l04_ros::{CommonArgs, NodeError, RosArgs};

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
    /// Where the drivers are: on the `/hw/*` topics, or in another process behind the
    /// shared-memory link `--shm-link` (`fake_hw --link shm`, a real driver: docs/hardware.md).
    #[arg(long, value_enum, default_value_t = HardwareArg::Topics)]
    hardware: HardwareArg,
    /// The shared-memory link's name (both sides use the same).
    #[arg(long, default_value = l04_hw_shm::DEFAULT_LINK)]
    shm_link: String,
    /// Over shared memory: poll for the next state from this long before it is due to as
    /// long after, instead of sleeping on the driver's event (0: always sleep). Polling cut
    /// the hw round trip from p50 94 to 29 µs under FIFO here; it takes at most twice this
    /// of a core per tick (docs/deploy.md).
    #[arg(long, default_value_t = 150)]
    shm_spin_us: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum HardwareArg {
    Topics,
    Shm,
}

fn main() -> std::process::ExitCode {
    l04_ros::node_main(run)
}

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    let dir = cli.common.params_dir.clone().unwrap_or_else(l04_params::default_params_dir);
    let params = Params::load(&dir)?;
    let cfg = ChainParams::load(&ros, &dir, &params, &COMPONENTS)?;
    // On the topics the DDS threads carry the hand-off: they inherit the policy (applied
    // before the context starts them). Over shared memory they only carry observers' copies:
    // the loop thread alone takes it, after them, so that they cannot preempt the loop or
    // the driver on the machine's other core.
    let realtime = cfg.pd.realtime.clone();
    if cli.hardware == HardwareArg::Topics {
        l04_ros::realtime::apply(&realtime);
    }
    let context = l04_ros::open_context()?;
    // The observers' topics go out from a worker: the loop thread copies into pooled
    // messages and does not allocate (declared first: it outlives the outlets).
    let offload = l04_ros::Offload::start().map_err(NodeError::node)?;
    let link = match cli.hardware {
        HardwareArg::Topics => HardwareLink::Topics,
        HardwareArg::Shm => HardwareLink::SharedMemory,
    };
    let imu_frame = params.hardware.params.imu.frame_id.clone();
    let mut chain = Chain::new(context, ros, &dir, &params, cfg, &offload, link)?;
    if cli.hardware == HardwareArg::Shm {
        l04_ros::realtime::apply(&realtime);
    }
    match cli.hardware {
        HardwareArg::Topics => on_topics(&mut chain)?,
        HardwareArg::Shm => over_shared_memory(&mut chain, &cli.shm_link, Duration::from_micros(cli.shm_spin_us), imu_frame)?,
    }
    l04_ros::node::write_summary(cli.summary.as_deref(), &chain.summary()).map_err(NodeError::node)?;
    Ok(())
}

/// The drivers on `/hw/*`: each state triggers a tick; its IMU sample comes on its own topic.
fn on_topics(chain: &mut Chain) -> Result<(), NodeError> {
    let (state_sub, imu_sub) = chain.hardware_topics()?;
    tracing::info!("chain up: bridge → pd → bridge in-process, gait after each command, the drivers on /hw/*");

    let drain_imu = |chain: &mut Chain| {
        for msg in imu_sub.messages() {
            chain.on_imu(&msg);
        }
    };
    while chain.running() {
        chain.shell().wait(Duration::from_millis(5));
        drain_imu(chain);
        chain.poll_pd();
        chain.take_actions();
        for msg in state_sub.messages() {
            let started = Instant::now();
            if !chain.take_state(&msg, started) {
                continue;
            }
            // The IMU sample of this tick comes on its own topic, right behind the state.
            let deadline = started + chain.input_wait();
            while !chain.inputs_ready() && Instant::now() < deadline && chain.running() {
                chain.shell().wait(deadline.saturating_duration_since(Instant::now()));
                drain_imu(chain);
            }
            if !chain.inputs_ready() {
                chain.input_wait_expired();
            }
            // Published on hw/motor_command: no hardware error can come of it.
            let answered = chain.answer(started, None).unwrap_or(None);
            chain.after_command(answered);
        }
        chain.watch();
    }
    Ok(())
}

/// The drivers in another process behind a shared-memory link: read → compute → write in
/// this thread, woken by the drivers' state.
fn over_shared_memory(chain: &mut Chain, link: &str, spin: Duration, imu_frame: String) -> Result<(), NodeError> {
    // Short enough for pd's watchdogs and a stop request to run while the drivers are silent.
    let mut hw = l04_hw_shm::ShmHardware::open(link, Duration::from_millis(5), spin).map_err(NodeError::node)?;
    tracing::info!(link, "chain up: the drivers behind a shared-memory link, bridge → pd → bridge in-process, gait after each command");
    let mut state = MotorState::default();
    let mut imu = Imu { header: Header { frame_id: imu_frame, ..Header::default() }, ..Imu::default() };
    while chain.running() {
        match hw.read(&mut state, &mut imu) {
            Ok(()) => {
                let started = Instant::now();
                chain.tick(&state, &imu, started, &mut hw).map_err(NodeError::node)?;
            }
            // Silent drivers: pd's state watchdog counts the silence (below).
            Err(HardwareError::NoTick { .. }) => chain.poll(),
            Err(e) => return Err(NodeError::node(e)),
        }
        chain.watch();
    }
    let w = hw.wakeups();
    tracing::info!(polled = w.polled, woken = w.woken, "shared-memory link: how the waits for a state ended");
    if hw.skipped_states > 0 {
        tracing::warn!(skipped = hw.skipped_states, "the chain fell behind the drivers and answered only the newest state");
    }
    Ok(())
}
