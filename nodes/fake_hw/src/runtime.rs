//! fake_hw behind the hardware topics: its publishers (the observers' topics and the
//! ground truth, after `--wait-for-subscribers`), where the chain's commands come from
//! (the `/hw/motor_command` topic or the shared-memory link) and its `/diagnostics`.

use std::time::{Duration, Instant};

use l04_msgs::geometry_msgs::PoseArray;
use l04_msgs::l04_msgs::{MotorCommand, MotorState};
use l04_msgs::nav_msgs::Odometry;
use l04_msgs::rosgraph_msgs::Clock;
use l04_msgs::sensor_msgs::Imu;
use l04_ros::{Diagnostics, Level, LoopStats, NodeError, NodeShell, stamp, topics};

use crate::{CommandVerdict, FakeHardware, Pacing, Published, ground_truth};

/// fake_hw's topics, published from its node; created once every `--wait-for-subscribers`
/// count is met (or the wait timed out).
pub struct SimPublishers {
    pub state: l04_ros::Publisher<MotorState>,
    pub imu: l04_ros::Publisher<Imu>,
    pub clock: l04_ros::Publisher<Clock>,
    pub odom: l04_ros::Publisher<Odometry>,
    pub feet: l04_ros::Publisher<PoseArray>,
    pub diagnostics: Diagnostics,
}

impl SimPublishers {
    /// The publishers, once each `(topic, n)` of `waits` has n matched subscriptions (at most
    /// `wait_timeout_s`, then with a warning).
    pub fn new(shell: &mut NodeShell, waits: &[(String, usize)], wait_timeout_s: f64) -> Result<Self, NodeError> {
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
        await_subscribers(shell, waits, wait_timeout_s, &count)?;
        Ok(p)
    }

    /// Tick k's observers' topics from the loop thread: `hw/imu`, `hw/motor_state`, `/clock`,
    /// and every `decimation`-th tick the ground truth. The IMU first, the motor state last:
    /// on the topics the state triggers the tick downstream, so the tick's IMU sample is
    /// usually in by then (the driver contract, docs/hardware.md).
    pub fn publish_tick(&self, hw: &mut FakeHardware, state: &MotorState, imu: &Imu, decimation: u32, published: &mut Published, failures: &mut u64) {
        let sent =
            [self.imu.publish(imu.clone()).is_ok(), self.state.publish(state.clone()).is_ok(), self.clock.publish(Clock { clock: state.header.stamp }).is_ok()];
        *failures += sent.iter().filter(|ok| !**ok).count() as u64;
        published.hw_imu += u64::from(sent[0]);
        published.hw_motor_state += u64::from(sent[1]);
        published.clock += u64::from(sent[2]);
        if hw.tick().is_multiple_of(u64::from(decimation)) {
            *failures += publish_ground_truth(hw, &self.odom, &self.feet, published);
        }
    }
}

/// `sim/odom` and `sim/feet` now, counted in `published`; the failures.
pub fn publish_ground_truth(
    hw: &mut FakeHardware,
    odom: &l04_ros::Publisher<Odometry>,
    feet: &l04_ros::Publisher<PoseArray>,
    published: &mut Published,
) -> u64 {
    let t = stamp(hw.time_s());
    let sim = hw.sim();
    let (linear_world_mps, angular_base_radps) = sim.base_velocity();
    let base = ground_truth::BaseState { position_m: sim.base_position(), quat_wxyz: sim.base_quat_wxyz(), linear_world_mps, angular_base_radps };
    let odom_ok = odom.publish(ground_truth::odometry(t, &base)).is_ok();
    let feet_ok = feet.publish(ground_truth::feet(t, hw.feet_base_flu())).is_ok();
    published.sim_odom += u64::from(odom_ok);
    published.sim_feet += u64::from(feet_ok);
    u64::from(!odom_ok) + u64::from(!feet_ok)
}

/// Where the chain's commands come from (`--link`), and how the loop waits for them.
pub enum CommandPort {
    /// `/hw/motor_command`; the state went out on `/hw/motor_state`.
    Topic(l04_ros::Subscription<MotorCommand>),
    /// A shared-memory link, both ways.
    Shm { driver: l04_hw_shm::ShmDriver, command: MotorCommand, spin: Duration, errors: u64 },
}

impl CommandPort {
    /// Over shared memory: tick k's state to the chain (on the topics it is the topics' copy).
    pub fn send_state(&mut self, state: &MotorState, imu: &Imu, failures: &mut u64) {
        if let Self::Shm { driver, errors, .. } = self
            && let Err(e) = driver.send_state(state, imu)
        {
            *failures += 1;
            shm_error(errors, &e);
        }
    }

    /// Until a command may have come, at most `timeout`.
    pub fn wait(&mut self, shell: &mut NodeShell, timeout: Duration) {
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
    pub fn drain(&mut self, hw: &mut FakeHardware, pacing: Pacing, on_answer: &mut impl FnMut(u64)) -> bool {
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
fn await_subscribers(
    shell: &mut NodeShell,
    waits: &[(String, usize)],
    wait_timeout_s: f64,
    count: &dyn Fn(&NodeShell, &str) -> Option<usize>,
) -> Result<(), NodeError> {
    if waits.is_empty() {
        return Ok(());
    }
    let deadline = Instant::now() + Duration::from_secs_f64(wait_timeout_s.max(0.0));
    for (topic, _) in waits {
        if count(shell, topic).is_none() {
            return Err(NodeError::node(std::io::Error::other(format!(
                "--wait-for-subscribers: fake_hw publishes no `{topic}` (hw/motor_state, hw/imu, /clock, sim/odom, sim/feet)"
            ))));
        }
    }
    let missing = |shell: &NodeShell| -> Vec<String> {
        waits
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
pub fn report(diagnostics: &Diagnostics, hw: &FakeHardware, stats: &mut LoopStats, missed_since_last: bool, publish_failures: u64, missed_total: u64) {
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
