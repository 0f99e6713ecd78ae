//! The bridge's runtime around [`Bridge`]: its publishers, counters, `/diagnostics` and the
//! hardware latency it sees (motor state in → motor command out). Shared by the `bridge`
//! binary (inputs from DDS) and the composed chain (inputs handed over in-process), so both
//! modes convert, refuse, publish and measure the same way.

use std::time::{Duration, Instant};

use l04_msgs::l04_msgs::{JointEfforts, MotorCommand, MotorState};
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_params::Params;
use l04_ros::offload::OBSERVER_POOL;
use l04_ros::{Diagnostics, LatencyHistogram, Level, LoopStats, NodeShell, ShellError, stamp, topics};
use l04_ros::{Offload, Outlet, Publisher};

use crate::{Bridge, BridgeParams, Refusal};

/// Answered commands before the latency histogram starts (start-up is not steady state).
pub const LATENCY_WARMUP: u64 = 1000;
/// Ring of state arrival times by hardware tick (≫ command_max_age_s at 1 kHz).
const ARRIVALS: usize = 64;

/// Where the motor command goes.
#[derive(Clone, Copy)]
pub enum CommandLink<'a> {
    /// To the drivers on `hw/motor_command`, published at once (the latency-critical hop).
    Topic,
    /// To an in-process hardware interface (`l04_hardware::Hardware`): the topic carries an
    /// observer's copy, from `offload`'s worker.
    InProcess(&'a Offload),
}

enum CommandOut {
    Topic(Publisher<MotorCommand>),
    Observed(Outlet<MotorCommand>),
}

pub struct BridgeRuntime {
    pub bridge: Bridge,
    joint_states_pub: Outlet<JointState>,
    imu_pub: Outlet<Imu>,
    command_out: CommandOut,
    diagnostics: Diagnostics,
    joint_state: JointState,
    imu: Imu,
    command: MotorCommand,
    stats: LoopStats,
    /// When each recent hardware tick's state was taken, for the state → command latency.
    arrivals: [(u64, Instant); ARRIVALS],
    /// Motor state taken → motor command handed to DDS, per answered tick, after the warm-up.
    pub latency: LatencyHistogram,
    last_refusal: Option<std::mem::Discriminant<Refusal>>,
    refused_reported: u64,
}

impl BridgeRuntime {
    /// `offload`: publish `joint_states` and `imu/data` from its worker (the composed chain,
    /// where they are for observers only; the separate bridge's are pd's and gait's inputs).
    pub fn new(shell: &mut NodeShell, params: &Params, cfg: BridgeParams, offload: Option<&Offload>, link: CommandLink<'_>) -> Result<Self, ShellError> {
        // Created in this order (observers' topics, then the command) as before the link existed.
        let joint_states_pub = Outlet::new(shell.advertise(&topics::JOINT_STATES)?, offload, OBSERVER_POOL);
        let imu_pub = Outlet::new(shell.advertise(&topics::IMU_DATA)?, offload, OBSERVER_POOL);
        let command_pub = shell.advertise(&topics::HW_MOTOR_COMMAND)?;
        let command_out = match link {
            CommandLink::Topic => CommandOut::Topic(command_pub),
            CommandLink::InProcess(offload) => CommandOut::Observed(Outlet::offloaded(command_pub, offload, OBSERVER_POOL)),
        };
        Ok(Self {
            bridge: Bridge::new(params, cfg),
            joint_states_pub,
            imu_pub,
            command_out,
            diagnostics: shell.diagnostics("l04/bridge")?,
            joint_state: JointState::default(),
            imu: Imu::default(),
            command: MotorCommand::default(),
            stats: LoopStats::new(Duration::from_micros(200)),
            arrivals: [(u64::MAX, Instant::now()); ARRIVALS],
            latency: LatencyHistogram::new(20_000),
            last_refusal: None,
            refused_reported: 0,
        })
    }

    /// `hw/motor_state` (taken at `taken_at`) → the canonical joint state, not yet published.
    pub fn on_motor_state(&mut self, msg: &MotorState, taken_at: Instant) -> Option<&JointState> {
        let result = self.bridge.on_motor_state(msg, &mut self.joint_state);
        self.stats.record(msg.header.stamp.as_secs_f64(), taken_at.elapsed());
        match result {
            Ok(()) => {
                self.arrivals[(msg.tick % ARRIVALS as u64) as usize] = (msg.tick, taken_at);
                Some(&self.joint_state)
            }
            Err(e) => {
                self.refuse(e);
                None
            }
        }
    }

    /// Times an offloaded publish waited for its pool ([`Outlet::pool_waits`]).
    pub fn observer_pool_waits(&self) -> u64 {
        let command = match &self.command_out {
            CommandOut::Observed(outlet) => outlet.pool_waits(),
            CommandOut::Topic(_) => 0,
        };
        self.joint_states_pub.pool_waits() + self.imu_pub.pool_waits() + command
    }

    /// The last converted joint state.
    pub fn joint_state(&self) -> &JointState {
        &self.joint_state
    }

    /// Publishes the last converted joint state on `joint_states`.
    pub fn publish_joint_state(&self) {
        self.joint_states_pub.send(&self.joint_state);
    }

    /// `hw/imu` → the base-frame IMU sample, not yet published.
    pub fn on_imu(&mut self, msg: &Imu) -> Option<&Imu> {
        match self.bridge.on_imu(msg, &mut self.imu) {
            Ok(()) => Some(&self.imu),
            Err(e) => {
                self.refuse(e);
                None
            }
        }
    }

    /// Publishes the last converted IMU sample on `imu/data`.
    pub fn publish_imu(&self) {
        self.imu_pub.send(&self.imu);
    }

    /// `joint_efforts` → `hw/motor_command`, published at once (the latency-critical hop;
    /// [`CommandLink::Topic`]). Whether it went out.
    pub fn on_efforts(&mut self, msg: &JointEfforts) -> bool {
        if self.to_command(msg).is_none() {
            return false;
        }
        let sent = match &self.command_out {
            CommandOut::Topic(p) => p.publish(self.command.clone()).is_ok(),
            CommandOut::Observed(_) => false,
        };
        self.command_sent(sent);
        sent
    }

    /// `joint_efforts` → the motor command, not yet sent: hand it to the hardware, then say
    /// so with [`command_sent`](Self::command_sent).
    pub fn to_command(&mut self, msg: &JointEfforts) -> Option<&MotorCommand> {
        match self.bridge.on_efforts(msg, &mut self.command) {
            Ok(()) => Some(&self.command),
            Err(e) => {
                self.refuse(e);
                None
            }
        }
    }

    /// The last command reached the hardware (`taken`): its state → command latency is
    /// recorded, and in-process the observers' copy of a taken one goes out on `hw/motor_command`.
    pub fn command_sent(&mut self, taken: bool) {
        let (tick, taken_at) = self.arrivals[(self.command.tick % ARRIVALS as u64) as usize];
        if taken && tick == self.command.tick && self.bridge.counters.commands > LATENCY_WARMUP {
            self.latency.record(taken_at.elapsed());
        }
        // After the latency: the copy is the observers', not the drivers' (it may wait for
        // the offload worker's pool).
        if let (CommandOut::Observed(outlet), true) = (&self.command_out, taken) {
            outlet.send(&self.command);
        }
    }

    /// Once per 1000 motor states: `/diagnostics` with the loop figures and the counters.
    pub fn report(&mut self) {
        let c = self.bridge.counters;
        if c.states == 0 || !c.states.is_multiple_of(1000) {
            return;
        }
        let refused = c.refused_states + c.refused_imus + c.refused_commands;
        // Warn for a window with refusals; the totals stay in the values.
        let (level, message) = if refused > self.refused_reported { (Level::Warn, "refused input") } else { (Level::Ok, "forwarding") };
        self.refused_reported = refused;
        let stamp_s = self.bridge.latest_state().map_or(0.0, |(_, s)| s);
        let l = &self.latency;
        self.diagnostics.publish(
            stamp(stamp_s),
            level,
            message,
            &self.stats.summary(),
            &[
                ("refused_states", c.refused_states.to_string()),
                ("refused_imus", c.refused_imus.to_string()),
                ("refused_commands", c.refused_commands.to_string()),
                ("clamped_efforts", c.clamped_efforts.to_string()),
                ("commands", c.commands.to_string()),
                ("state_to_command_p50_us", l.percentile_us(0.5).to_string()),
                ("state_to_command_p99_us", l.percentile_us(0.99).to_string()),
                ("state_to_command_max_us", l.max_us().to_string()),
            ],
        );
    }

    /// One line when the kind of refusal changes, not one per tick (counts go to /diagnostics).
    fn refuse(&mut self, refusal: Refusal) {
        let kind = std::mem::discriminant(&refusal);
        if self.last_refusal != Some(kind) {
            tracing::warn!("refused: {refusal}");
            self.last_refusal = Some(kind);
        }
    }

    /// The run's figures, for `--summary` files.
    pub fn summary(&self) -> serde_json::Value {
        let c = self.bridge.counters;
        let l = &self.latency;
        serde_json::json!({
            "states": c.states, "imus": c.imus, "commands": c.commands,
            "refused_states": c.refused_states, "refused_imus": c.refused_imus, "refused_commands": c.refused_commands,
            "clamped_efforts": c.clamped_efforts,
            "state_to_command": l.to_json(),
        })
    }
}
