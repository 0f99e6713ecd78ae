//! fake_hw: runs [`l04_fake_hw::FakeHardware`] behind the hardware topics.
//!
//! Publishes `hw/motor_state`, `hw/imu` and `/clock` every tick, `sim/odom` and `sim/feet`
//! every `ground_truth_decimation` ticks, `/diagnostics` once per sim second; subscribes
//! `hw/motor_command`.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Parser;
use l04_fake_hw::runtime::{CommandPort, SimPublishers, report};
use l04_fake_hw::{CommandLatency, FakeHardware, FakeHwParams, Pacing, Unanswered};
use l04_msgs::l04_msgs::{MotorCommand, MotorState};
use l04_msgs::sensor_msgs::Imu;
use l04_msgs::std_msgs::Header;
use l04_ros::{CommonArgs, LoopStats, NodeError, NodeShell, RosArgs, Setup, Ticker, topics};

use l04_sim::L04Sim;

mod with_chain;

// Counts the loop thread's allocations (`--chain`: the chain's summary reports them per tick).
#[global_allocator]
static ALLOC: l04_ros::alloc::Counting = l04_ros::alloc::Counting;

/// The L04 in MuJoCo behind the hardware topics. Parameters: params/fake_hw.yaml
/// (`--ros-args --params-file FILE`, `-p key:=value`).
#[derive(Parser, Debug)]
#[command(name = "fake_hw", version)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    /// Write the end-of-run summary (ticks, state hash, counters, command latency) as JSON here.
    #[arg(long)]
    summary: Option<PathBuf>,
    /// Ticks to leave out of the latency figures at the start (discovery, first allocations;
    /// with `--chain` the chain's own warm-up of 1000 commands applies instead).
    #[arg(long, default_value_t = 500)]
    latency_warmup_ticks: u64,
    /// Before tick 0, wait until the publisher of TOPIC has N matched subscriptions
    /// (repeatable; topics: hw/motor_state, hw/imu, /clock, sim/odom, sim/feet), so that
    /// observers started first (a recorder) get every message from the first. At most
    /// --wait-timeout-s, then it starts anyway with a warning.
    #[arg(long = "wait-for-subscribers", value_name = "TOPIC=N", value_parser = parse_wait)]
    wait_for_subscribers: Vec<(String, usize)>,
    #[arg(long, default_value_t = 10.0)]
    wait_timeout_s: f64,
    /// Show the sim in MuJoCo's viewer window (needs a desktop and a build with
    /// `--features viewer`). Redraws take time from the loop (30 per sim second): on a
    /// software renderer the sim runs slower than real time.
    #[arg(long)]
    viewer: bool,
    /// Run the 1 kHz chain (bridge, gait, pd) in this process with the simulator called in
    /// its thread (`l04_hardware::Hardware`): no DDS between the drivers and the chain, the
    /// `/hw/*` topics carry observers' copies. Parameters then name their component:
    /// `-p fake_hw.pacing:=realtime`, `-p pd.startup_mode:=stand`.
    #[arg(long)]
    chain: bool,
    /// How the chain reaches the drivers: the `/hw/*` topics, or the shared-memory link
    /// `--shm-link` (`chain --hardware shm`; the `/hw/*` topics then carry observers' copies).
    #[arg(long, value_enum, default_value_t = LinkArg::Topics)]
    link: LinkArg,
    /// The shared-memory link's name (both sides use the same).
    #[arg(long, default_value = l04_hw_shm::DEFAULT_LINK)]
    shm_link: String,
    /// Over shared memory: after sending a state, poll up to this long for the command
    /// before sleeping on the chain's event (0: always sleep; the command comes ~30 µs on).
    #[arg(long, default_value_t = 300)]
    shm_spin_us: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum LinkArg {
    Topics,
    Shm,
}

fn parse_wait(s: &str) -> Result<(String, usize), String> {
    let (topic, n) = s.split_once('=').ok_or_else(|| format!("`{s}` is not TOPIC=N"))?;
    let n = n.parse().map_err(|e| format!("`{n}`: {e}"))?;
    Ok((topic.to_owned(), n))
}

fn main() -> std::process::ExitCode {
    l04_ros::node_main(run)
}

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    if cli.chain {
        if cli.link != LinkArg::Topics {
            return Err(NodeError::node(std::io::Error::other("--chain runs the chain in this process: there is no link to the drivers (--link)")));
        }
        return with_chain::run(&cli, ros);
    }
    let Setup { params, config: cfg, ros } = l04_ros::setup::<FakeHwParams>("fake_hw", "fake_hw.yaml", &cli.common, ros)?;
    cfg.validate(&params).map_err(NodeError::node)?;
    let sim = L04Sim::load(&cfg.model_file, &params.robot).map_err(NodeError::node)?;
    let mut hw = FakeHardware::new(sim, &params, &cfg).map_err(NodeError::node)?;
    let mut window = window::Window::open(cli.viewer, hw.sim())?;

    let declared = l04_ros::Declared::read_only(l04_ros::params::flatten(&cfg));
    // On the topics the DDS threads carry the hand-off: they inherit the policy (applied
    // before the context starts them); over shared memory the loop thread alone takes it
    // (below), as in `chain --hardware shm`.
    if cli.link == LinkArg::Topics {
        l04_ros::realtime::apply(&cfg.realtime);
    }
    let (mut shell, _read_only) = NodeShell::with_parameters("fake_hw", ros, declared)?;
    let publishers = SimPublishers::new(&mut shell, &cli.wait_for_subscribers, cli.wait_timeout_s)?;
    let mut port = match cli.link {
        LinkArg::Topics => CommandPort::Topic(shell.subscribe(&topics::HW_MOTOR_COMMAND)?),
        LinkArg::Shm => CommandPort::Shm {
            driver: l04_hw_shm::ShmDriver::open(&cli.shm_link).map_err(NodeError::node)?,
            command: MotorCommand::default(),
            spin: Duration::from_micros(cli.shm_spin_us),
            errors: 0,
        },
    };
    // On the topics the state is the trigger; over shared memory it went out first and the
    // topics' copies follow the command.
    let copies_first = cli.link == LinkArg::Topics;
    if !copies_first {
        l04_ros::realtime::apply(&cfg.realtime);
    }

    let frame_id = params.hardware.params.imu.frame_id.clone();
    let timeout = Duration::from_secs_f64(cfg.lockstep_timeout_s);
    let duration_ticks = (cfg.duration_s / hw.sim().timestep_s()).round() as u64;
    let mut state = MotorState { header: Header { frame_id: String::new(), ..Header::default() }, ..MotorState::default() };
    let mut imu = Imu { header: Header { frame_id, ..Header::default() }, ..Imu::default() };
    let mut stats = LoopStats::new(Duration::from_millis(1));
    let mut ticker = Ticker::new(Duration::from_secs_f64(hw.sim().timestep_s()));
    let mut publish_failures = 0u64;
    // Messages each publisher sent (successful publishes), for the summary: a recorder's
    // counts are checked against these.
    let mut published = l04_fake_hw::Published::default();
    let mut latency = CommandLatency::new(cli.latency_warmup_ticks);
    let mut missed_reported = 0u64;
    tracing::info!(pacing = ?cfg.pacing, fixed_base = cfg.fixed_base, seed = cfg.seed, "fake_hw up: {} motors, model {}", params.hardware.motor_map().len(), cfg.model_file.display());

    while shell.running() && (duration_ticks == 0 || hw.tick() < duration_ticks) {
        let started = Instant::now();
        // Publish the state of tick k.
        hw.motor_state(&mut state);
        let sample = hw.imu();
        imu.header.stamp = state.header.stamp;
        l04_ros::convert::fill_imu(&mut imu, &sample);
        port.send_state(&state, &imu, &mut publish_failures);
        if copies_first {
            publishers.publish_tick(&mut hw, &state, &imu, cfg.ground_truth_decimation, &mut published, &mut publish_failures);
        }
        latency.published(hw.tick(), Instant::now());
        let busy = started.elapsed();
        let current = hw.tick();
        let mut on_answer = |tick: u64| latency.answered(tick, current, Instant::now());

        // Wait for the command answering tick k.
        match cfg.pacing {
            Pacing::Lockstep => {
                let deadline = Instant::now() + hw.lockstep_wait(timeout);
                let mut answered = port.drain(&mut hw, cfg.pacing, &mut on_answer);
                while !answered && shell.running() {
                    let now = Instant::now();
                    if now >= deadline {
                        break;
                    }
                    port.wait(&mut shell, deadline - now);
                    answered = port.drain(&mut hw, cfg.pacing, &mut on_answer);
                }
                if !answered {
                    match hw.unanswered() {
                        // Offered again (the controllers are not up yet).
                        Unanswered::Hold => continue,
                        Unanswered::Step => tracing::warn!(tick = current, "no motor command within lockstep_timeout_s: stepping anyway (a missed deadline)"),
                    }
                }
                if !copies_first {
                    publishers.publish_tick(&mut hw, &state, &imu, cfg.ground_truth_decimation, &mut published, &mut publish_failures);
                }
            }
            Pacing::Realtime => {
                // Take commands as they arrive (for the latency figure), then sleep to the
                // absolute deadline of tick k+1.
                let mut answered = false;
                while !answered && shell.running() {
                    let left = ticker.until_next();
                    if left < REALTIME_WAKE_MARGIN {
                        break;
                    }
                    port.wait(&mut shell, left - REALTIME_WAKE_MARGIN);
                    answered = port.drain(&mut hw, cfg.pacing, &mut on_answer);
                }
                if !copies_first {
                    publishers.publish_tick(&mut hw, &state, &imu, cfg.ground_truth_decimation, &mut published, &mut publish_failures);
                }
                ticker.wait();
                port.drain(&mut hw, cfg.pacing, &mut on_answer);
            }
        }
        hw.step().map_err(NodeError::node)?;
        stats.record(hw.time_s(), busy);
        window.show(hw.sim_mut());

        if hw.tick() % 1000 == 0 {
            published.diagnostics += 1;
            report(&publishers.diagnostics, &hw, &mut stats, ticker.missed > missed_reported, publish_failures, ticker.missed);
            missed_reported = ticker.missed;
        }
    }
    if let CommandPort::Shm { driver, .. } = &port {
        let w = driver.wakeups();
        tracing::info!(polled = w.polled, woken = w.woken, "shared-memory link: how the waits for a command ended");
    }
    let mut summary = hw.summary();
    summary.published = published;
    summary.timing = latency.timing(hw.tick(), ticker.missed);
    tracing::info!(ticks = summary.ticks, state_hash = %summary.state_hash, missed_deadlines = summary.counters.missed_deadlines, "fake_hw stopped");
    l04_ros::node::write_summary(cli.summary.as_deref(), &summary).map_err(NodeError::node)?;
    Ok(())
}

/// Poll wake-ups are relative and late by up to ~100 µs here: stop polling this long before
/// the deadline and let the absolute sleep hit it.
const REALTIME_WAKE_MARGIN: Duration = Duration::from_micros(150);

/// `--viewer`: MuJoCo's window when built with the `viewer` feature, a clear refusal without.
mod window {
    use l04_ros::NodeError;
    use l04_sim::L04Sim;

    #[cfg(feature = "viewer")]
    pub struct Window(Option<l04_sim::viewer::SimViewer>);

    #[cfg(feature = "viewer")]
    impl Window {
        pub fn open(wanted: bool, sim: &L04Sim) -> Result<Self, NodeError> {
            if !wanted {
                return Ok(Self(None));
            }
            let viewer = l04_sim::viewer::SimViewer::open(sim).map_err(NodeError::node)?;
            tracing::info!("viewer open (F1: help; double-click a body, then Ctrl+Alt+drag to push it)");
            Ok(Self(Some(viewer)))
        }

        /// A failing or closed window ends the viewing, never the sim.
        pub fn show(&mut self, sim: &mut L04Sim) {
            let Some(viewer) = self.0.as_mut() else { return };
            if let Err(e) = viewer.show(sim) {
                tracing::warn!("{e}: closing the viewer, the sim runs on");
                self.0 = None;
            } else if !viewer.running() {
                tracing::info!("viewer closed, the sim runs on");
                self.0 = None;
            }
        }
    }

    #[cfg(not(feature = "viewer"))]
    pub struct Window;

    #[cfg(not(feature = "viewer"))]
    impl Window {
        pub fn open(wanted: bool, _sim: &L04Sim) -> Result<Self, NodeError> {
            if wanted {
                return Err(NodeError::node(std::io::Error::other(
                    "--viewer: this fake_hw was built without its `viewer` feature (cargo build --release -p l04_fake_hw --features viewer)",
                )));
            }
            Ok(Self)
        }

        pub fn show(&mut self, _sim: &mut L04Sim) {}
    }
}
