//! fake_hw: runs [`l04_fake_hw::FakeHardware`] behind the hardware topics.
//!
//! Publishes `hw/motor_state`, `hw/imu` and `/clock` every tick, `sim/odom` and `sim/feet`
//! every `ground_truth_decimation` ticks, `/diagnostics` once per sim second; subscribes
//! `hw/motor_command`.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Parser;
use l04_fake_hw::{CommandVerdict, FakeHardware, FakeHwParams, Pacing};
use l04_msgs::geometry_msgs::{Point, Pose, PoseArray, Quaternion, Twist, Vector3};
use l04_msgs::l04_msgs::{MotorCommand, MotorState};
use l04_msgs::nav_msgs::Odometry;
use l04_msgs::rosgraph_msgs::Clock;
use l04_msgs::sensor_msgs::Imu;
use l04_msgs::std_msgs::Header;
use l04_ros::{CommonArgs, Diagnostics, LatencyHistogram, Level, LoopStats, NodeError, NodeShell, RosArgs, Setup, Ticker, stamp, topics};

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
    let publishers = SimPublishers::new(&mut shell, &cli)?;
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
    // Sensor → torque: from publishing tick k's state to receiving the command for tick k.
    let mut latency = LatencyHistogram::new(100_000);
    let mut first_command_at: Option<(Instant, u64)> = None;
    // When each recent tick's state went out: a command may answer an earlier tick (real time).
    let mut published_at = [Instant::now(); 64];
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
        published_at[(hw.tick() % 64) as usize] = Instant::now();
        let busy = started.elapsed();
        let current = hw.tick();
        let mut on_answer = |tick: u64| {
            let now = Instant::now();
            first_command_at.get_or_insert((now, tick));
            if tick >= cli.latency_warmup_ticks && current - tick < 64 {
                latency.record(now - published_at[(tick % 64) as usize]);
            }
        };

        // Wait for the command answering tick k.
        match cfg.pacing {
            Pacing::Lockstep => {
                // Before the first command the chain may not have heard tick k, or only part
                // of it (its subscriptions still matching): offer it again soon, not after the
                // whole timeout. The copies change nothing: pd answers no state before its
                // first IMU sample and a tick offered again with its first answer, and gait
                // does not step twice.
                let wait = if hw.commanded() { timeout } else { timeout.min(HOLD_REOFFER) };
                let deadline = Instant::now() + wait;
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
                    if !hw.commanded() {
                        // Nothing is driving the robot yet: hold tick k and offer it again,
                        // rather than let the robot fall before the controllers are up.
                        continue;
                    }
                    hw.counters.missed_deadlines += 1;
                    tracing::warn!(tick = current, "no motor command within lockstep_timeout_s: stepping anyway (a missed deadline)");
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
    if let Some((at, tick)) = first_command_at {
        let wall_s = at.elapsed().as_secs_f64();
        let ticks = hw.tick().saturating_sub(tick);
        summary.timing = Some(l04_fake_hw::Timing {
            wall_s,
            achieved_rate_hz: if wall_s > 0.0 { ticks as f64 / wall_s } else { 0.0 },
            latency_samples: latency.count(),
            latency_p50_us: latency.percentile_us(0.5),
            latency_p99_us: latency.percentile_us(0.99),
            latency_max_us: latency.max_us(),
            realtime_missed_ticks: ticker.missed,
        });
    }
    tracing::info!(ticks = summary.ticks, state_hash = %summary.state_hash, missed_deadlines = summary.counters.missed_deadlines, "fake_hw stopped");
    l04_ros::node::write_summary(cli.summary.as_deref(), &summary).map_err(NodeError::node)?;
    Ok(())
}

/// fake_hw's topics, published from its node; created once every `--wait-for-subscribers`
/// count is met (or the wait timed out).
struct SimPublishers {
    state: l04_ros::Publisher<MotorState>,
    imu: l04_ros::Publisher<Imu>,
    clock: l04_ros::Publisher<Clock>,
    odom: l04_ros::Publisher<Odometry>,
    feet: l04_ros::Publisher<PoseArray>,
    diagnostics: Diagnostics,
}

impl SimPublishers {
    fn new(shell: &mut NodeShell, cli: &Cli) -> Result<Self, NodeError> {
        let p = Self {
            state: shell.advertise(&topics::HW_MOTOR_STATE)?,
            imu: shell.advertise(&topics::HW_IMU)?,
            clock: shell.advertise(&topics::CLOCK)?,
            odom: shell.advertise(&topics::SIM_ODOM)?,
            feet: shell.advertise(&topics::SIM_FEET)?,
            diagnostics: shell.diagnostics("l04/mujoco")?,
        };
        let count = |shell: &NodeShell, topic: &str| -> Option<usize> {
            Some(match topic {
                t if t == topics::HW_MOTOR_STATE.name => shell.subscription_count(&p.state),
                t if t == topics::HW_IMU.name => shell.subscription_count(&p.imu),
                t if t == topics::CLOCK.name => shell.subscription_count(&p.clock),
                t if t == topics::SIM_ODOM.name => shell.subscription_count(&p.odom),
                t if t == topics::SIM_FEET.name => shell.subscription_count(&p.feet),
                _ => return None,
            })
        };
        await_subscribers(shell, cli, &count)?;
        Ok(p)
    }

    /// Tick k's observers' topics from the loop thread: `hw/imu`, `hw/motor_state`, `/clock`,
    /// and every `decimation`-th tick the ground truth. The IMU first, the motor state last:
    /// on the topics the state triggers the tick downstream, so the tick's IMU sample is
    /// usually in by then (the driver contract, docs/hardware.md).
    fn publish_tick(&self, hw: &mut FakeHardware, state: &MotorState, imu: &Imu, decimation: u32, published: &mut l04_fake_hw::Published, failures: &mut u64) {
        let sent =
            [self.imu.publish(imu.clone()).is_ok(), self.state.publish(state.clone()).is_ok(), self.clock.publish(Clock { clock: state.header.stamp }).is_ok()];
        *failures += sent.iter().filter(|ok| !**ok).count() as u64;
        published.hw_imu += u64::from(sent[0]);
        published.hw_motor_state += u64::from(sent[1]);
        published.clock += u64::from(sent[2]);
        if hw.tick().is_multiple_of(u64::from(decimation)) {
            let (odom_ok, feet_ok) = publish_ground_truth(hw, &self.odom, &self.feet);
            published.sim_odom += u64::from(odom_ok);
            published.sim_feet += u64::from(feet_ok);
        }
    }
}

/// Where the chain's commands come from (`--link`), and how the loop waits for them.
enum CommandPort {
    /// `/hw/motor_command`; the state went out on `/hw/motor_state`.
    Topic(l04_ros::Subscription<MotorCommand>),
    /// A shared-memory link, both ways.
    Shm { driver: l04_hw_shm::ShmDriver, command: MotorCommand, spin: Duration, errors: u64 },
}

impl CommandPort {
    /// Over shared memory: tick k's state to the chain (on the topics it is the topics' copy).
    fn send_state(&mut self, state: &MotorState, imu: &Imu, failures: &mut u64) {
        if let Self::Shm { driver, errors, .. } = self
            && let Err(e) = driver.send_state(state, imu)
        {
            *failures += 1;
            shm_error(errors, &e);
        }
    }

    /// Until a command may have come, at most `timeout`.
    fn wait(&mut self, shell: &mut NodeShell, timeout: Duration) {
        match self {
            Self::Topic(_) => shell.wait(timeout),
            Self::Shm { driver, spin, errors, .. } => {
                if let Err(e) = driver.wait(timeout, *spin) {
                    shm_error(errors, &e);
                    std::thread::sleep(timeout);
                }
            }
        }
    }

    /// Offers every waiting command to the drivers; true if one answered the current tick.
    fn drain(&mut self, hw: &mut FakeHardware, pacing: Pacing, on_answer: &mut impl FnMut(u64)) -> bool {
        let mut answered = false;
        let mut offer = |hw: &mut FakeHardware, cmd: &MotorCommand| match hw.offer(cmd, pacing) {
            CommandVerdict::Accepted => {
                answered |= cmd.tick == hw.tick();
                on_answer(cmd.tick);
            }
            CommandVerdict::Malformed => tracing::warn!(tick = cmd.tick, "malformed motor command refused"),
            CommandVerdict::Late | CommandVerdict::Future => {}
        };
        match self {
            Self::Topic(commands) => {
                for cmd in commands.messages() {
                    offer(hw, &cmd);
                }
            }
            Self::Shm { driver, command, errors, .. } => loop {
                match driver.try_take_command(command) {
                    Ok(true) => offer(hw, command),
                    Ok(false) => break,
                    Err(e) => {
                        if matches!(e, l04_hw_shm::ShmError::Malformed { .. }) {
                            hw.refuse_undecodable();
                        }
                        shm_error(errors, &e);
                    }
                }
            },
        }
        answered
    }
}

/// A shared-memory error, counted; logged once per doubling (the loop goes on: the drivers'
/// watchdog damps if no command gets through).
fn shm_error(errors: &mut u64, e: &l04_hw_shm::ShmError) {
    *errors += 1;
    if errors.is_power_of_two() {
        tracing::warn!(count = *errors, "shared-memory link: {e}");
    }
}

/// Before tick 0: `--wait-for-subscribers`, each topic's matched subscriptions by `count`
/// (None: fake_hw does not publish it).
fn await_subscribers(shell: &mut NodeShell, cli: &Cli, count: &dyn Fn(&NodeShell, &str) -> Option<usize>) -> Result<(), NodeError> {
    if cli.wait_for_subscribers.is_empty() {
        return Ok(());
    }
    let deadline = Instant::now() + Duration::from_secs_f64(cli.wait_timeout_s.max(0.0));
    for (topic, _) in &cli.wait_for_subscribers {
        if count(shell, topic).is_none() {
            return Err(NodeError::node(std::io::Error::other(format!(
                "--wait-for-subscribers: fake_hw publishes no `{topic}` (hw/motor_state, hw/imu, /clock, sim/odom, sim/feet)"
            ))));
        }
    }
    let missing = |shell: &NodeShell| -> Vec<String> {
        cli.wait_for_subscribers
            .iter()
            .filter_map(|(topic, n)| {
                let have = count(shell, topic).unwrap_or(0);
                (have < *n).then(|| format!("{topic} {have}/{n}"))
            })
            .collect()
    };
    while shell.running() && !missing(shell).is_empty() && Instant::now() < deadline {
        shell.wait(Duration::from_millis(10));
    }
    match missing(shell) {
        m if m.is_empty() => tracing::info!("every awaited subscriber matched"),
        m => tracing::warn!(missing = ?m, "starting without every awaited subscriber"),
    }
    Ok(())
}

/// Once per sim second: `/diagnostics` (`l04/mujoco`) with the loop figures and the drivers' counters.
fn report(diagnostics: &Diagnostics, hw: &FakeHardware, stats: &mut LoopStats, missed_since_last: bool, publish_failures: u64, missed_total: u64) {
    let c = hw.counters;
    let (level, message) = if hw.damping() {
        (Level::Warn, "drivers damping: no motor command within the watchdog time")
    } else if missed_since_last {
        (Level::Warn, "missed real-time ticks")
    } else {
        (Level::Ok, "commanded")
    };
    diagnostics.publish(
        stamp(hw.time_s()),
        level,
        message,
        &stats.summary(),
        &[
            ("driver_damping", hw.damping().to_string()),
            ("commands_accepted", c.accepted.to_string()),
            ("commands_late", c.late.to_string()),
            ("commands_malformed", c.malformed.to_string()),
            ("missed_deadlines", c.missed_deadlines.to_string()),
            ("watchdog_trips", c.watchdog_trips.to_string()),
            ("damped_ticks", c.damped_ticks.to_string()),
            ("realtime_missed_ticks", missed_total.to_string()),
            ("publish_failures", publish_failures.to_string()),
        ],
    );
}

/// How often an uncommanded lockstep tick is offered again.
const HOLD_REOFFER: Duration = Duration::from_millis(50);

/// Poll wake-ups are relative and late by up to ~100 µs here: stop polling this long before
/// the deadline and let the absolute sleep hit it.
const REALTIME_WAKE_MARGIN: Duration = Duration::from_micros(150);

/// Publishes `sim/odom` and `sim/feet`; whether each went out.
fn publish_ground_truth(hw: &mut FakeHardware, odom_pub: &l04_ros::Publisher<Odometry>, feet_pub: &l04_ros::Publisher<PoseArray>) -> (bool, bool) {
    let t = stamp(hw.time_s());
    let sim = hw.sim();
    let [x, y, z] = sim.base_position();
    let [qw, qx, qy, qz] = sim.base_quat_wxyz();
    let (lin, ang) = sim.base_velocity();
    let mut odom = Odometry { header: Header { stamp: t, frame_id: "world".into() }, child_frame_id: "base".into(), ..Odometry::default() };
    odom.pose.pose = Pose { position: Point { x, y, z }, orientation: Quaternion { x: qx, y: qy, z: qz, w: qw } };
    // nav_msgs/Odometry: twist in the child frame. MuJoCo's free joint gives linear in world.
    let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz));
    let v = r.inverse() * nalgebra::Vector3::from(lin);
    odom.twist.twist = Twist { linear: Vector3 { x: v.x, y: v.y, z: v.z }, angular: Vector3 { x: ang[0], y: ang[1], z: ang[2] } };
    let odom_ok = odom_pub.publish(odom).is_ok();
    let feet = hw.feet_base_flu().map(|[x, y, z]| Pose { position: Point { x, y, z }, orientation: Quaternion::default() });
    let feet_ok = feet_pub.publish(PoseArray { header: Header { stamp: t, frame_id: "base".into() }, poses: feet.to_vec() }).is_ok();
    (odom_ok, feet_ok)
}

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
