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
use l04_ros::{CommonArgs, Diagnostics, LatencyHistogram, Level, LoopStats, NodeError, NodeShell, RosArgs, Setup, Ticker, qos, stamp};
use l04_sim::L04Sim;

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
    /// Ticks to leave out of the latency figures at the start (discovery, first allocations).
    #[arg(long, default_value_t = 500)]
    latency_warmup_ticks: u64,
}

fn main() -> std::process::ExitCode {
    l04_ros::node_main(run)
}

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    let Setup { params, config: cfg, ros } = l04_ros::setup::<FakeHwParams>("fake_hw", "fake_hw.yaml", &cli.common, ros)?;
    cfg.validate(&params).map_err(NodeError::node)?;
    let sim = L04Sim::load(&cfg.model_file, &params.robot).map_err(NodeError::node)?;
    let mut hw = FakeHardware::new(sim, &params, &cfg).map_err(NodeError::node)?;

    let declared = l04_ros::Declared::read_only(l04_ros::params::flatten(&cfg));
    // Before the context: the DDS threads it starts inherit the policy (the hand-off is theirs too).
    l04_ros::realtime::apply(&cfg.realtime);
    let (mut shell, _read_only) = NodeShell::with_parameters("fake_hw", ros, declared)?;
    let state_pub = shell.publisher::<MotorState>("hw/motor_state", qos::control())?;
    let imu_pub = shell.publisher::<Imu>("hw/imu", qos::control())?;
    let clock_pub = shell.publisher::<Clock>("/clock", qos::default())?;
    let odom_pub = shell.publisher::<Odometry>("sim/odom", qos::default())?;
    let feet_pub = shell.publisher::<PoseArray>("sim/feet", qos::default())?;
    let diagnostics = Diagnostics::new(shell.publisher("/diagnostics", qos::default())?, shell.name(), "l04/mujoco");
    let commands = shell.subscription::<MotorCommand>("hw/motor_command", qos::control())?;

    let frame_id = params.hardware.params.imu.frame_id.clone();
    let timeout = Duration::from_secs_f64(cfg.lockstep_timeout_s);
    let duration_ticks = (cfg.duration_s / hw.sim().timestep_s()).round() as u64;
    let mut state = MotorState { header: Header { frame_id: String::new(), ..Header::default() }, ..MotorState::default() };
    let mut imu = Imu { header: Header { frame_id, ..Header::default() }, ..Imu::default() };
    let mut stats = LoopStats::new(Duration::from_millis(1));
    let mut ticker = Ticker::new(Duration::from_secs_f64(hw.sim().timestep_s()));
    let mut publish_failures = 0u64;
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
        // The IMU first, the motor state last: the state triggers the tick downstream, so the
        // tick's IMU sample is usually in by then (the driver contract, docs/hardware.md).
        publish_failures += u64::from(imu_pub.publish(imu.clone()).is_err());
        publish_failures += u64::from(state_pub.publish(state.clone()).is_err());
        publish_failures += u64::from(clock_pub.publish(Clock { clock: state.header.stamp }).is_err());
        published_at[(hw.tick() % 64) as usize] = Instant::now();
        if hw.tick() % u64::from(cfg.ground_truth_decimation) == 0 {
            publish_ground_truth(&mut hw, &odom_pub, &feet_pub);
        }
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
                let deadline = Instant::now() + timeout;
                let mut answered = drain(&commands, &mut hw, cfg.pacing, &mut on_answer);
                while !answered && shell.running() {
                    let now = Instant::now();
                    if now >= deadline {
                        break;
                    }
                    shell.wait(deadline - now);
                    answered = drain(&commands, &mut hw, cfg.pacing, &mut on_answer);
                }
                if !answered {
                    if !hw.commanded() {
                        // Nothing is driving the robot yet: hold tick k and offer it again,
                        // rather than let the robot fall before the controllers are up.
                        continue;
                    }
                    hw.counters.missed_deadlines += 1;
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
                    shell.wait(left - REALTIME_WAKE_MARGIN);
                    answered = drain(&commands, &mut hw, cfg.pacing, &mut on_answer);
                }
                ticker.wait();
                drain(&commands, &mut hw, cfg.pacing, &mut on_answer);
            }
        }
        hw.step().map_err(NodeError::node)?;
        stats.record(hw.time_s(), busy);

        if hw.tick() % 1000 == 0 {
            let summary = stats.summary();
            let c = hw.counters;
            let (level, message) = if hw.damping() {
                (Level::Warn, "drivers damping: no motor command within the watchdog time")
            } else if ticker.missed > missed_reported {
                (Level::Warn, "missed real-time ticks")
            } else {
                (Level::Ok, "commanded")
            };
            diagnostics.publish(stamp(hw.time_s()), level, message, &summary, &[
                ("driver_damping", hw.damping().to_string()),
                ("commands_accepted", c.accepted.to_string()),
                ("commands_late", c.late.to_string()),
                ("commands_malformed", c.malformed.to_string()),
                ("missed_deadlines", c.missed_deadlines.to_string()),
                ("watchdog_trips", c.watchdog_trips.to_string()),
                ("damped_ticks", c.damped_ticks.to_string()),
                ("realtime_missed_ticks", ticker.missed.to_string()),
                ("publish_failures", publish_failures.to_string()),
            ]);
            missed_reported = ticker.missed;
        }
    }
    let mut summary = hw.summary();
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

/// Poll wake-ups are relative and late by up to ~100 µs here: stop polling this long before
/// the deadline and let the absolute sleep hit it.
const REALTIME_WAKE_MARGIN: Duration = Duration::from_micros(150);

/// Takes every waiting command; true if one answered the current tick.
fn drain(commands: &ros2_client::Subscription<MotorCommand>, hw: &mut FakeHardware, pacing: Pacing, on_answer: &mut impl FnMut(u64)) -> bool {
    let mut answered = false;
    while let Ok(Some((cmd, _))) = commands.take() {
        match hw.offer(&cmd, pacing) {
            CommandVerdict::Accepted => {
                answered |= cmd.tick == hw.tick();
                on_answer(cmd.tick);
            }
            CommandVerdict::Malformed => tracing::warn!(tick = cmd.tick, "malformed motor command refused"),
            CommandVerdict::Late | CommandVerdict::Future => {}
        }
    }
    answered
}

fn publish_ground_truth(hw: &mut FakeHardware, odom_pub: &ros2_client::Publisher<Odometry>, feet_pub: &ros2_client::Publisher<PoseArray>) {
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
    let _ = odom_pub.publish(odom);
    let feet = hw.feet_base_flu().map(|[x, y, z]| Pose { position: Point { x, y, z }, orientation: Quaternion::default() });
    let _ = feet_pub.publish(PoseArray { header: Header { stamp: t, frame_id: "base".into() }, poses: feet.to_vec() });
}
