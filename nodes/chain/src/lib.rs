//! The composed chain: bridge, gait and pd in one process, the 1 kHz hand-off a function call.
//!
//! The same node types and runtimes as the separate `bridge`, `gait` and `pd` processes, as
//! three ROS 2 nodes on one participant (so `ros2 node list`, their parameters and pd's
//! services look the same): motor state → bridge → pd (previous slot's target) → bridge →
//! motor command, then every canonical topic (joint_states, imu/data, joint_efforts,
//! joint_targets, gait/state) is published for observers, and gait computes the next slot's
//! target. The hardware is on the `/hw/*` topics (the `chain` binary), or called in the loop's
//! thread through [`l04_hardware::Hardware`]: the simulator in-process (`fake_hw --chain`) or
//! a driver process over shared memory (`chain --hardware shm`); only the policy stays on
//! DDS. A lockstep run gives the same states, tick for tick, as the separate processes
//! (tests/suite.rs checks the state hash).
//!
//! Parameters: each component reads its own section (`bridge:`, `gait:`, `pd:`) of
//! params/bridge.yaml, gait_node.yaml and pd.yaml, or of the `--params-file`s given;
//! `-p` names the component: `-p pd.startup_mode:=stand`. The loop thread takes pd's
//! `realtime` block.

use std::path::Path;
use std::time::{Duration, Instant};

use l04_bridge::BridgeParams;
use l04_bridge::runtime::{BridgeRuntime, CommandLink, LATENCY_WARMUP};
use l04_gait::GaitNodeParams;
use l04_gait::runtime::GaitRuntime;
use l04_hardware::{Hardware, HardwareError};
use l04_msgs::l04_msgs::MotorState;
use l04_msgs::sensor_msgs::Imu;
use l04_params::{NodeParamsSource, Params};
use l04_pd::PdParams;
use l04_pd::runtime::{GaitLink, PdRuntime, StateClock, mode_message};
use l04_ros::{Context, LatencyHistogram, NodeError, NodeShell, Offload, RosArgs, Subscription, topics};
use thiserror::Error;

/// The components, as `-p` names them.
pub const COMPONENTS: [&str; 3] = ["bridge", "gait", "pd"];

#[derive(Debug, Error)]
pub enum ChainArgsError {
    #[error("-r __node:= would give bridge, gait and pd one name; the chain keeps their own (use __ns:= to move them)")]
    NodeRename,
    #[error("-p {key}: name the component, one of {components} (e.g. -p pd.startup_mode:=stand)")]
    Unqualified { key: String, components: String },
}

/// Each component's parameters, read and checked.
pub struct ChainParams {
    pub bridge: BridgeParams,
    pub gait: GaitNodeParams,
    pub pd: PdParams,
}

impl ChainParams {
    /// Reads each component's section; `-p` keys must name one of `components` (the
    /// chain's, and the caller's own, e.g. fake_hw's).
    pub fn load(ros: &RosArgs, dir: &Path, params: &Params, components: &[&str]) -> Result<Self, NodeError> {
        if ros.node_name.is_some() {
            return Err(NodeError::node(ChainArgsError::NodeRename));
        }
        if let Some((key, _)) = ros.params.iter().find(|(k, _)| !components.iter().any(|c| k.starts_with(&format!("{c}.")))) {
            return Err(NodeError::node(ChainArgsError::Unqualified { key: key.clone(), components: components.join(", ") }));
        }
        let ns = ros.namespace.clone().unwrap_or_else(|| "/".into());
        Ok(Self {
            bridge: l04_params::read_checked_node_params(&ns, "bridge", &source(ros, dir, "bridge", "bridge.yaml"), params)?,
            gait: l04_params::read_checked_node_params(&ns, "gait", &source(ros, dir, "gait", "gait_node.yaml"), params)?,
            pd: l04_params::read_checked_node_params(&ns, "pd", &source(ros, dir, "pd", "pd.yaml"), params)?,
        })
    }
}

/// One component's parameter sources: its default file unless `--params-file`s are given
/// (each component then picks its own section), and the `-p component.key` overrides.
pub fn source(ros: &RosArgs, dir: &Path, component: &str, default_file: &str) -> NodeParamsSource {
    let prefix = format!("{component}.");
    let files = if ros.params_files.is_empty() { vec![dir.join(default_file)] } else { ros.params_files.clone() };
    let overrides = ros.params.iter().filter_map(|(k, v)| Some((k.strip_prefix(&prefix)?.to_owned(), v.clone()))).collect();
    NodeParamsSource { files, overrides }
}

/// Where the chain's hardware is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HardwareLink {
    /// Drivers on `/hw/motor_state`, `/hw/imu` and `/hw/motor_command`.
    Topics,
    /// Called in the loop's thread ([`Hardware`]): the simulator in this process; the
    /// `/hw/*` topics carry observers' copies.
    InProcess,
    /// Called in the loop's thread ([`Hardware`]), the drivers in another process behind a
    /// shared-memory link (`l04_hw_shm`): they publish `/hw/motor_state` and `/hw/imu` for
    /// observers, the chain `/hw/motor_command`; pd watches the states for silence as on
    /// the topics.
    SharedMemory,
}

/// Allocations of the loop thread after the warm-up.
#[derive(Clone, Copy, Debug, Default)]
struct Allocations {
    /// From the tick's inputs complete to its command handed over.
    state_to_command: u64,
    whole_tick: u64,
    ticks: u64,
}

/// The three nodes and their shells.
pub struct Chain {
    bridge_shell: NodeShell,
    gait_shell: NodeShell,
    pd_shell: NodeShell,
    pub bridge: BridgeRuntime,
    pub gait: GaitRuntime,
    pub pd: PdRuntime,
    input_wait: Duration,
    /// Inputs complete (state and IMU of the tick) → command handed over: the in-process part.
    compute: LatencyHistogram,
    allocs: Allocations,
    tick_started_allocs: u64,
    refused_commands: u64,
    link: HardwareLink,
}

impl Chain {
    /// The three nodes on `context` (one participant). Call
    /// `l04_ros::realtime::apply(&cfg.pd.realtime)` before the context opens: its DDS
    /// threads inherit the policy. `offload` publishes the observers' topics.
    pub fn new(
        context: Context,
        ros: RosArgs,
        dir: &Path,
        params: &Params,
        cfg: ChainParams,
        offload: &Offload,
        link: HardwareLink,
    ) -> Result<Self, NodeError> {
        let read_only = |values| l04_ros::Declared::read_only(values);
        let (mut bridge_shell, _) = NodeShell::with_parameters_in(context.clone(), "bridge", ros.clone(), read_only(l04_ros::params::flatten(&cfg.bridge)))?;
        let (mut gait_shell, _) = NodeShell::with_parameters_in(context.clone(), "gait", ros.clone(), read_only(l04_ros::params::flatten(&cfg.gait)))?;
        let input_wait = Duration::from_secs_f64(cfg.pd.input_wait_s.max(0.0));
        let clock = match link {
            HardwareLink::Topics | HardwareLink::SharedMemory => StateClock::Configured,
            HardwareLink::InProcess => StateClock::Hardware,
        };
        let (pd_shell, pd) = PdRuntime::new(context, ros, params, cfg.pd, GaitLink::InProcess, clock, Some(offload))?;
        let command = match link {
            HardwareLink::Topics => CommandLink::Topic,
            HardwareLink::InProcess | HardwareLink::SharedMemory => CommandLink::InProcess(offload),
        };
        let bridge = BridgeRuntime::new(&mut bridge_shell, params, cfg.bridge, Some(offload), command)?;
        let standby = l04_gait::standby::Standby::configured(dir, params, &cfg.gait).map_err(NodeError::node)?;
        let gait = GaitRuntime::new(&mut gait_shell, params, &cfg.gait, standby, Some(offload))?;
        Ok(Self {
            bridge_shell,
            gait_shell,
            pd_shell,
            bridge,
            gait,
            pd,
            input_wait,
            compute: LatencyHistogram::new(20_000),
            allocs: Allocations::default(),
            tick_started_allocs: 0,
            refused_commands: 0,
            link,
        })
    }

    /// The hardware topics' subscriptions (state, IMU), on the bridge's node.
    pub fn hardware_topics(&mut self) -> Result<(Subscription<MotorState>, Subscription<Imu>), NodeError> {
        Ok((self.bridge_shell.subscribe(&topics::HW_MOTOR_STATE)?, self.bridge_shell.subscribe(&topics::HW_IMU)?))
    }

    /// The bridge's shell: the hardware topics' poll, and the process's running flag.
    pub fn shell(&mut self) -> &mut NodeShell {
        &mut self.bridge_shell
    }

    pub fn running(&self) -> bool {
        self.bridge_shell.running()
    }

    /// pd's `input_wait_s`: how long a tick waits for its IMU sample and target.
    pub fn input_wait(&self) -> Duration {
        self.input_wait
    }

    /// A hardware IMU sample: converted, handed to pd and gait, published on `imu/data`.
    pub fn on_imu(&mut self, msg: &Imu) {
        if self.take_imu(msg) {
            self.bridge.publish_imu();
        }
    }

    /// [`on_imu`](Self::on_imu) without the publication; whether the sample was taken.
    fn take_imu(&mut self, msg: &Imu) -> bool {
        let Some(imu) = self.bridge.on_imu(msg) else { return false };
        self.pd.push_imu(imu);
        self.gait.push_imu(imu);
        true
    }

    /// What came for pd (services, parameters, the policy's heartbeat) and gait (policy
    /// actions, /cmd_vel), each drained only when its shell says something came (an empty
    /// take allocates inside RustDDS).
    pub fn poll(&mut self) {
        self.poll_pd();
        if self.gait_shell.arrived() {
            self.gait.take_actions();
        }
    }

    /// pd's part of [`poll`](Self::poll).
    pub fn poll_pd(&mut self) {
        self.pd.handle_requests_if(self.pd_shell.arrived());
    }

    /// gait's inputs, drained whether or not anything came (the `chain` binary, once per
    /// batch of states).
    pub fn take_actions(&mut self) {
        self.gait.take_actions();
    }

    /// Tick k's motor state (taken at `started`): converted for pd; false if the bridge
    /// refused it (nothing to answer).
    pub fn take_state(&mut self, msg: &MotorState, started: Instant) -> bool {
        self.tick_started_allocs = l04_ros::alloc::thread_allocations();
        if self.bridge.on_motor_state(msg, started).is_none() {
            self.bridge.report();
            return false;
        }
        true
    }

    /// Whether the tick's IMU sample and (walking) the previous slot's target are in.
    pub fn inputs_ready(&self) -> bool {
        self.pd.inputs_ready(self.bridge.joint_state())
    }

    /// The inputs did not come within [`input_wait`](Self::input_wait): the tick runs on the newest.
    pub fn input_wait_expired(&mut self) {
        self.pd.input_wait_expired(self.bridge.joint_state());
    }

    /// pd's answer to the taken state, handed to the hardware: published on
    /// `hw/motor_command` (`hardware` None) or written to `hardware`. None: no answer (pd
    /// answers nothing before its first IMU sample); Some(whether the hardware took it).
    /// A refused command is counted and logged; the drivers hold or damp as without one.
    pub fn answer(&mut self, started: Instant, hardware: Option<&mut dyn Hardware>) -> Result<Option<bool>, HardwareError> {
        debug_assert_eq!(hardware.is_some(), self.link != HardwareLink::Topics, "the hardware given must be the link the chain was built for");
        let ready_at = Instant::now();
        let allocs_before = l04_ros::alloc::thread_allocations();
        let Some(efforts) = self.pd.on_state(self.bridge.joint_state(), started) else { return Ok(None) };
        // Time and allocations up to the command handed over (published, or written to the hardware).
        let handed = || (ready_at.elapsed(), l04_ros::alloc::thread_allocations() - allocs_before);
        let (taken, (elapsed, allocs)) = match hardware {
            None => {
                let taken = self.bridge.on_efforts(efforts);
                (taken, handed())
            }
            Some(hw) => match self.bridge.to_command(efforts) {
                None => (false, handed()),
                Some(command) => {
                    let taken = match hw.write(command) {
                        Ok(()) => true,
                        Err(HardwareError::Refused { tick, reason }) => {
                            self.refused_commands += 1;
                            if self.refused_commands.is_power_of_two() {
                                tracing::warn!(tick, count = self.refused_commands, "the hardware refused the command: {reason}");
                            }
                            false
                        }
                        Err(e) => return Err(e),
                    };
                    let figures = handed();
                    self.bridge.command_sent(taken);
                    (taken, figures)
                }
            },
        };
        if taken && self.bridge.bridge.counters.commands > LATENCY_WARMUP {
            self.compute.record(elapsed);
            self.allocs.state_to_command += allocs;
        }
        Ok(Some(taken))
    }

    /// One tick read from `hardware` at `started`: its IMU sample and state in, pd's answer
    /// written, then everything after the command ([`after_command`](Self::after_command)).
    /// No input wait: the IMU sample came with the state, and gait computed the previous
    /// slot's target last tick; nothing more can arrive while this thread waits (a refused
    /// IMU sample is the bridge's count).
    ///
    /// The IMU sample's observer copy (`imu/data`) goes out after the command: handing it to
    /// the offload worker (a copy and a wake-up) is not on the state → command path.
    pub fn tick(&mut self, state: &MotorState, imu: &Imu, started: Instant, hardware: &mut dyn Hardware) -> Result<(), HardwareError> {
        let imu_taken = self.take_imu(imu);
        self.poll();
        let answered = if self.take_state(state, started) { Some(self.answer(started, Some(hardware))) } else { None };
        if imu_taken {
            self.bridge.publish_imu();
        }
        if let Some(answered) = answered {
            self.after_command(answered?);
        }
        Ok(())
    }

    /// After the command: the observers' copies, the next slot's target, the reports, and
    /// pd's requests (every tick: a backlog of states must not delay an e-stop).
    pub fn after_command(&mut self, answered: Option<bool>) {
        self.bridge.publish_joint_state();
        if answered.is_some() {
            self.pd.publish_efforts();
        }
        let targets = self.gait.on_joint_state(&mut self.gait_shell, self.bridge.joint_state());
        self.pd.push_targets(targets);
        self.pd.pd.on_gait_state(self.gait.gait.standing());
        self.bridge.report();
        self.pd.report();
        self.pd.handle_requests_if(self.pd_shell.arrived());
        if self.bridge.bridge.counters.commands > LATENCY_WARMUP {
            self.allocs.whole_tick += l04_ros::alloc::thread_allocations() - self.tick_started_allocs;
            self.allocs.ticks += 1;
        }
    }

    /// pd's watchdogs and mode changes, handed to gait.
    pub fn watch(&mut self) {
        for t in self.pd.watch() {
            self.gait.on_mode(&mode_message(&t));
        }
    }

    /// Allocations per tick after the warm-up: (inputs → command, whole tick, ticks counted).
    pub fn allocations_per_tick(&self) -> (f64, f64, u64) {
        let a = self.allocs;
        let per_tick = |n: u64| if a.ticks > 0 { n as f64 / a.ticks as f64 } else { 0.0 };
        (per_tick(a.state_to_command), per_tick(a.whole_tick), a.ticks)
    }

    /// The run's figures (the bridge's counters and latency, the in-process part's latency,
    /// allocations, pool waits), logged and returned for `--summary` files.
    pub fn summary(&self) -> serde_json::Value {
        let c = self.bridge.bridge.counters;
        tracing::info!(states = c.states, commands = c.commands, "chain stopped");
        let mut summary = self.bridge.summary();
        summary["inputs_to_command"] = self.compute.to_json();
        summary["policy_round_trip"] = self.gait.policy_round_trip.to_json();
        summary["refused_by_hardware"] = self.refused_commands.into();
        let pool_waits = self.bridge.observer_pool_waits() + self.pd.observer_pool_waits() + self.gait.observer_pool_waits();
        summary["observer_pool_waits"] = pool_waits.into();
        if pool_waits > 0 {
            tracing::warn!(
                "the loop waited {pool_waits} times for the observers' publishing worker (it fell {} messages behind)",
                l04_ros::offload::OBSERVER_POOL
            );
        }
        let (to_command, whole, ticks) = self.allocations_per_tick();
        summary["allocations_per_tick"] = serde_json::json!({"state_to_command": to_command, "whole_tick": whole, "ticks": ticks});
        tracing::info!("allocations per tick: {to_command:.2} from state to command, {whole:.2} in the whole tick (publishing included)");
        summary
    }
}
