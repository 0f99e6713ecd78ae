//! pd's runtime around [`PdNode`]: its publishers, the mode services, live parameters, the
//! policy's heartbeat, the state watchdog (wall clock or /clock), the recent inputs and
//! `/diagnostics`. Shared by the `pd` binary (inputs from DDS) and the composed chain
//! (inputs handed over in-process).

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use l04_msgs::l04_msgs::{ControlMode, GaitState, JointEfforts, JointTargets, PolicyAction};
use l04_msgs::rosgraph_msgs::Clock;
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_msgs::std_msgs::Header;
use l04_msgs::std_srvs::{TriggerRequest, TriggerResponse};
use l04_params::Params;
use l04_ros::offload::OBSERVER_POOL;
use l04_ros::{Context, Offload, Outlet, Publisher, Server, Subscription};
use l04_ros::{Diagnostics, Level, LoopStats, NodeError, NodeShell, ParamUpdates, RosArgs, ShellError, stamp, tick_slot, topics};

use crate::{Mode, PdNode, PdParams, Request, StampedImu, StampedTargets, StateIn, Transition};

/// Recent targets by slot: pd applies the previous slot's target, whatever arrived since.
const TARGET_HISTORY: usize = 8;

pub struct PdRuntime {
    pub pd: PdNode,
    hz: u32,
    efforts_pub: Outlet<JointEfforts>,
    mode_pub: Publisher<ControlMode>,
    diagnostics: Diagnostics,
    services: Vec<(Request, Server<TriggerRequest, TriggerResponse>)>,
    param_updates: ParamUpdates,
    action_sub: Subscription<PolicyAction>,
    /// Gait's state (a stop ends when gait stands), when gait is another process.
    gait_sub: Option<Subscription<GaitState>>,
    clock_sub: Option<Subscription<Clock>>,
    state_clock: StateClock,
    sim_now_s: Option<f64>,
    last_state_s: f64,
    first_state_s: Option<f64>,
    last_state_at: Instant,
    state_timed_out: bool,
    /// The newest IMU sample and the recent joint targets.
    pub imu: Option<StampedImu>,
    targets: VecDeque<StampedTargets>,
    efforts: JointEfforts,
    /// pd's PD law for the last tick (the drivers' command when they take efforts).
    pd_efforts: Vec<f64>,
    stats: LoopStats,
    /// Ticks computed without this tick's inputs after `input_wait_s` (the fallback that makes
    /// a lockstep run differ from another): counted on /diagnostics, logged.
    pub input_waits_expired: u64,
    last_expiry_log: Option<Instant>,
    /// States left unanswered before the first IMU sample ([`on_state`](Self::on_state)).
    pub unanswered_without_imu: u64,
}

/// How pd learns whether gait stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GaitLink {
    /// From `gait/state` (gait is another process).
    Topic,
    /// From the caller ([`PdNode::on_gait_state`]): the composed chain, whose participant
    /// also writes `gait/state` (no reader there: see `l04_ros`'s `claim_dds_topic`).
    InProcess,
}

/// What pd's state watchdog measures a silence of the states against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StateClock {
    /// pd.yaml's `use_sim_time`: `/clock`, else the wall clock.
    Configured,
    /// None: the states come from a hardware the loop calls in its own thread (the chain
    /// with in-process hardware), so there is no silence but the loop's own stall, and that
    /// leaves the drivers without commands: their watchdog damps.
    Hardware,
}

/// `/l04/mode` for a transition.
pub fn mode_message(t: &Transition) -> ControlMode {
    ControlMode { header: Header { stamp: stamp(t.stamp_s), frame_id: String::new() }, tick: t.slot, mode: t.mode.code(), reason: t.reason.clone() }
}

impl PdRuntime {
    /// The pd node (its parameters served, the tunable ones live) and its runtime.
    /// `offload`: publish `joint_efforts` from its worker (the composed chain, where it is
    /// for observers only; the separate pd's is the bridge's input).
    pub fn new(
        context: Context,
        ros: RosArgs,
        params: &Params,
        config: PdParams,
        gait: GaitLink,
        clock: StateClock,
        offload: Option<&Offload>,
    ) -> Result<(NodeShell, Self), NodeError> {
        let hz = params.gait.params.rates.hardware_hz;
        let pd = PdNode::new(params, config).map_err(NodeError::node)?;
        let n = params.robot.joints().len();
        // `use_sim_time` is ours (the state watchdog on /clock): declared to ros2-client it
        // would open its own /clock reader typed builtin_interfaces/Time, a second type on /clock.
        let mut values = l04_ros::params::flatten(pd.params());
        values.retain(|(name, _)| name != "use_sim_time");
        let declared = l04_ros::Declared { values, tunable: crate::TUNABLE };
        let (mut shell, param_updates) = NodeShell::with_parameters_in(context, "pd", ros, declared)?;
        let services = [(Request::Stand, topics::STAND), (Request::Walk, topics::WALK), (Request::Damp, topics::DAMP), (Request::Estop, topics::ESTOP)]
            .into_iter()
            .map(|(r, service)| Ok((r, shell.server(service.name, "std_srvs", "Trigger")?)))
            .collect::<Result<_, ShellError>>()?;
        let clock_sub = match clock {
            StateClock::Configured if pd.params().use_sim_time => Some(shell.subscribe(&topics::CLOCK)?),
            _ => None,
        };
        let rt = Self {
            hz,
            efforts_pub: Outlet::new(shell.advertise(&topics::JOINT_EFFORTS)?, offload, OBSERVER_POOL),
            mode_pub: shell.advertise(&topics::MODE)?,
            diagnostics: shell.diagnostics("l04/pd")?,
            services,
            param_updates,
            action_sub: shell.subscribe(&topics::POLICY_ACTION)?,
            gait_sub: match gait {
                GaitLink::Topic => Some(shell.subscribe(&topics::GAIT_STATE)?),
                GaitLink::InProcess => None,
            },
            clock_sub,
            state_clock: clock,
            sim_now_s: None,
            last_state_s: f64::NEG_INFINITY,
            first_state_s: None,
            last_state_at: Instant::now(),
            state_timed_out: false,
            imu: None,
            targets: VecDeque::with_capacity(TARGET_HISTORY),
            efforts: JointEfforts { effort: vec![0.0; n], position: vec![0.0; n], kp: vec![0.0; n], kd: vec![0.0; n], ..JointEfforts::default() },
            pd_efforts: vec![0.0; n],
            stats: LoopStats::new(Duration::from_micros(200)),
            input_waits_expired: 0,
            last_expiry_log: None,
            unanswered_without_imu: 0,
            pd,
        };
        rt.publish_mode(&Transition { mode: rt.pd.mode(), slot: 0, stamp_s: 0.0, reason: "started".into() });
        Ok((shell, rt))
    }

    fn publish_mode(&self, t: &Transition) {
        if let Err(e) = self.mode_pub.publish(mode_message(t)) {
            tracing::error!("mode not published: {e:?}");
        }
    }

    /// A new IMU sample (from `imu/data` or the bridge in-process).
    pub fn push_imu(&mut self, msg: &Imu) {
        // The bridge already refused non-finite samples; refuse again rather than trust.
        if let Some(sample) = l04_ros::convert::imu_sample(msg) {
            self.imu = Some(StampedImu { stamp_s: msg.header.stamp.as_secs_f64(), sample });
        }
    }

    /// New joint targets (from `joint_targets` or gait in-process); no allocation once the
    /// history is full.
    pub fn push_targets(&mut self, t: &JointTargets) {
        let mut entry = if self.targets.len() == TARGET_HISTORY {
            self.targets.pop_front().expect("full")
        } else {
            StampedTargets { slot: 0, stamp_s: 0.0, position: Vec::with_capacity(t.position.len()) }
        };
        entry.slot = t.tick;
        entry.stamp_s = t.header.stamp.as_secs_f64();
        entry.position.clear();
        entry.position.extend_from_slice(&t.position);
        self.targets.push_back(entry);
    }

    /// Whether this tick's inputs are in: the IMU sample of the state's stamp and, walking
    /// (or about to), the target of the previous slot.
    pub fn inputs_ready(&self, state: &JointState) -> bool {
        let stamp_s = state.header.stamp.as_secs_f64();
        let slot = tick_slot(&state.header.stamp, self.hz);
        let latest_imu_s = self.imu.as_ref().map(|i| i.stamp_s);
        let imu_ready =
            latest_imu_s.is_some_and(|s| s >= stamp_s) || !crate::imu_expected(latest_imu_s, self.first_state_s, stamp_s, self.pd.params().state_timeout_s);
        // Walking without targets ends in damping after target_timeout_s: the wait is bounded.
        imu_ready && (!self.pd.awaits_targets() || self.targets.iter().any(|t| t.slot + 1 >= slot))
    }

    /// The tick's inputs did not come within `input_wait_s`: it runs on the newest ones.
    pub fn input_wait_expired(&mut self, state: &JointState) {
        self.input_waits_expired += 1;
        if self.last_expiry_log.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
            self.last_expiry_log = Some(Instant::now());
            tracing::warn!(
                slot = tick_slot(&state.header.stamp, self.hz),
                count = self.input_waits_expired,
                "this tick's IMU sample or the previous slot's target did not arrive within input_wait_s: computed on the newest inputs"
            );
        }
    }

    /// Policy heartbeats, live parameter sets and mode service calls that are waiting.
    pub fn handle_requests(&mut self) {
        self.handle_requests_if(true);
    }

    /// [`handle_requests`](Self::handle_requests), the subscriptions and services only when
    /// `arrived` ([`NodeShell::arrived`] on pd's shell; parameter sets always).
    pub fn handle_requests_if(&mut self, arrived: bool) {
        self.handle_parameters();
        if !arrived {
            return;
        }
        for action in self.action_sub.messages() {
            self.pd.on_policy_action(action.header.stamp.as_secs_f64());
        }
        for state in self.gait_sub.iter().flat_map(Subscription::messages) {
            self.pd.on_gait_state(state.mode == GaitState::STANDING);
        }
        for (request, server) in &self.services {
            while let Ok(Some((id, _))) = server.receive_request() {
                let response = match self.pd.request(*request, "service") {
                    Ok(mode) => TriggerResponse { success: true, message: format!("mode: {}", mode.name()) },
                    Err(refused) => TriggerResponse { success: false, message: refused.to_string() },
                };
                tracing::info!(?request, success = response.success, "{}", response.message);
                if let Err(e) = server.send_response(id, response) {
                    tracing::warn!("service response not sent: {e:?}");
                }
            }
        }
    }

    fn handle_parameters(&mut self) {
        while let Some((name, value)) = self.param_updates.next() {
            match l04_ros::params::as_f64(&value).map(|v| self.pd.set_tunable(&name, v)) {
                Some(Ok(())) => tracing::info!("parameter {name} = {value:?}"),
                Some(Err(e)) => tracing::warn!("parameter {name} = {value:?} refused: {e}"),
                None => tracing::warn!("parameter {name} = {value:?} refused: not a number"),
            }
        }
    }

    /// One tick: the efforts for `state` from the newest IMU sample and the previous slot's
    /// target (not yet published). None before pd's first IMU sample: without an attitude
    /// the only answer is damping, which the drivers do unanswered (their watchdog), and an
    /// unanswered lockstep tick is offered again, so that the first answer is the same in
    /// every run however the subscriptions matched.
    pub fn on_state(&mut self, state: &JointState, started: Instant) -> Option<&JointEfforts> {
        // States are coming, answered or not: the state watchdog and the IMU wait see them
        // (pd stops waiting for an IMU that never came after state_timeout_s of states).
        self.last_state_at = started;
        self.last_state_s = state.header.stamp.as_secs_f64();
        self.first_state_s.get_or_insert(self.last_state_s);
        self.state_timed_out = false;
        if self.imu.is_none() {
            self.unanswered_without_imu += 1;
            if self.unanswered_without_imu == 1 {
                tracing::warn!(slot = tick_slot(&state.header.stamp, self.hz), "no IMU sample yet: no efforts until one arrives (the drivers damp)");
            }
            return None;
        }
        let slot = tick_slot(&state.header.stamp, self.hz);
        let stamp_s = state.header.stamp.as_secs_f64();
        let target = self.targets.iter().rev().find(|t| t.slot < slot).or(self.targets.back());
        let state_in = StateIn { slot, stamp_s, position: &state.position, velocity: &state.velocity };
        self.pd.on_state(&state_in, self.imu.as_ref(), target, &mut self.pd_efforts);
        self.pd.fill_command(&self.pd_efforts, &mut self.efforts);
        self.efforts.header.stamp = state.header.stamp;
        self.efforts.tick = slot;
        self.efforts.mode = self.pd.mode().code();
        self.stats.record(stamp_s, started.elapsed());
        Some(&self.efforts)
    }

    /// Times an offloaded publish waited for its pool ([`Outlet::pool_waits`]).
    pub fn observer_pool_waits(&self) -> u64 {
        self.efforts_pub.pool_waits()
    }

    /// Publishes the last efforts on `joint_efforts`.
    pub fn publish_efforts(&self) {
        self.efforts_pub.send(&self.efforts);
    }

    /// Once per second of hardware time: `/diagnostics`.
    pub fn report(&mut self) {
        if !self.efforts.tick.is_multiple_of(u64::from(self.hz)) || self.stats.total_ticks == 0 {
            return;
        }
        let c = self.pd.counters;
        let level = match self.pd.mode() {
            Mode::Estop => Level::Error,
            Mode::Damping if self.pd.last_fault.is_some() => Level::Warn,
            _ => Level::Ok,
        };
        let fault = self.pd.last_fault.as_ref().map_or_else(String::new, ToString::to_string);
        self.diagnostics.publish(
            self.efforts.header.stamp,
            level,
            self.pd.mode().name(),
            &self.stats.summary(),
            &[
                ("mode", self.pd.mode().name().to_owned()),
                ("faults", c.faults.to_string()),
                ("last_fault", fault),
                ("late_targets", c.late_targets.to_string()),
                ("repeated_ticks", c.repeated_ticks.to_string()),
                ("saturated_joint_ticks", c.saturated_joint_ticks.to_string()),
                ("input_waits_expired", self.input_waits_expired.to_string()),
            ],
        );
    }

    /// The state watchdog (on /clock with use_sim_time: a lockstep sim that stalls with the
    /// machine is not a fault; a hardware that ticks without states is; else wall time), then
    /// the mode changes since the last call, published on `l04/mode` and returned.
    pub fn watch(&mut self) -> Vec<Transition> {
        if let Some(clock) = &self.clock_sub {
            for c in clock.messages() {
                self.sim_now_s = Some(c.clock.as_secs_f64());
            }
        }
        let timeout_s = self.pd.params().state_timeout_s;
        let silent = match self.clock_sub {
            _ if self.state_clock == StateClock::Hardware => false,
            Some(_) => self.sim_now_s.is_some_and(|now| now - self.last_state_s > timeout_s),
            None => self.last_state_at.elapsed().as_secs_f64() > timeout_s,
        };
        if !self.state_timed_out && silent && self.pd.mode() != Mode::Damping {
            self.state_timed_out = true;
            self.pd.on_state_timeout();
        }
        let transitions = self.pd.take_transitions();
        for t in &transitions {
            tracing::info!(mode = t.mode.name(), slot = t.slot, "{}", t.reason);
            self.publish_mode(t);
        }
        transitions
    }
}
