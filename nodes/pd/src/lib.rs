//! # pd — the PD stage and the safety mode machine
//!
//! [`PdNode`] is I/O-free: each `/joint_states` sample goes in with the latest IMU sample and
//! joint targets, efforts come out, and every decision of the mode machine is a plain method:
//!
//! ```text
//!   DAMPING ──stand──▶ STAND (ramp measured → default) ──walk (ramp done)──▶ WALK
//!      ▲                  ▲                                          stand │ ▲ walk
//!      │                  └── gait standing (or stop_timeout_s) ── STOPPING ┘
//!      │ damp / fault     (a stand while walking, or the policy silent)   ▲
//!      │                  STAND ──pushed beyond its feet──▶ CATCH ──stepping_s┘
//!      └────────── any mode ◀── estop ── ESTOP (latched: only damp leaves it)
//! ```
//! A stand while walking never ramps mid-swing: STOPPING keeps following gait, whose command
//! winds down (the policy node zeroes it) and whose step finishes into double support; pd
//! ramps from that stance once gait reports standing. Faults (stale or non-finite state, IMU
//! or targets; a fall) drop to DAMPING with the reason. Damping is `kp = 0, kd > 0`: the
//! joints are slowed, never driven. Standing, a push that carries the capture point beyond
//! the feet (pd.yaml `catch_step`) is caught by stepping: CATCH follows gait as WALK does,
//! at a zero command (the policy node takes no `/cmd_vel`), then the stop stands it again.

use l04_math::ImuSample;
use l04_math::{
    CatchStep, JointPd, LowerBodyJoints, PdGains, PdStats, StandBalance, TargetClamp, VirtualLegModel, capture_point_m, roll_pitch, sagittal_lean_rad,
    smooth_ramp, tilt_rad,
};
use l04_msgs::l04_msgs::{ControlMode, JointEfforts};
use l04_params::Params;
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub mod runtime;

pub use l04_math::MAX_GAIN_SCALE;

/// Stamps are exact nanoseconds but ages are computed in f64 seconds: an age of exactly the
/// limit must read as the limit (stale: "within 20 ms" means the 20th ms already damps),
/// not as 1e-17 s under it.
const STAMP_EPS_S: f64 = 1e-6;

/// The parameters `ros2 param set /pd ...` may change while pd runs.
pub const TUNABLE: &[&str] = &["kp_scale", "kd_scale", "tilt_limit_rad", "stand_ramp_s"];

/// `params/pd.yaml`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PdParams {
    pub startup_mode: StartupMode,
    pub startup_delay_s: f64,
    pub stand_ramp_s: f64,
    pub damping_kd_scale: f64,
    pub state_timeout_s: f64,
    pub use_sim_time: bool,
    pub target_timeout_s: f64,
    pub input_wait_s: f64,
    pub tilt_limit_rad: f64,
    pub torque_feasible_targets: bool,
    pub kp_scale: f64,
    pub kd_scale: f64,
    /// Walking with a policy: no policy action for this long → stop and stand (0: no policy
    /// expected).
    pub policy_timeout_s: f64,
    /// Stopping: stand from the measured pose after this long even if gait has not reported
    /// standing (s).
    pub stop_timeout_s: f64,
    /// Standing (and the stand ramp): the rods balance the body's lean over its feet (IMU
    /// pitch and the legs' kinematics) and its roll.
    pub stand_balance: StandBalance,
    /// Standing (the ramp done, weight on the feet): a push beyond the feet steps to catch it.
    pub catch_step: CatchStep,
    /// SCHED_FIFO, CPU affinity, mlockall of the loop thread (default: none).
    #[serde(default)]
    pub realtime: l04_ros::RealtimeParams,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StartupMode {
    Damping,
    Stand,
    /// Stand, then walk as soon as the stand ramp is done.
    Walk,
}

#[derive(Debug, Error, PartialEq)]
#[error("pd parameter `{key}`: {problem}")]
pub struct PdParamError {
    pub key: &'static str,
    pub problem: String,
}

impl PdParams {
    pub fn validate(&self) -> Result<(), PdParamError> {
        for (key, v, min_exclusive) in [
            ("startup_delay_s", self.startup_delay_s, false),
            ("stand_ramp_s", self.stand_ramp_s, false),
            ("damping_kd_scale", self.damping_kd_scale, true),
            ("state_timeout_s", self.state_timeout_s, true),
            ("target_timeout_s", self.target_timeout_s, true),
            ("input_wait_s", self.input_wait_s, false),
            ("tilt_limit_rad", self.tilt_limit_rad, true),
            ("kp_scale", self.kp_scale, false),
            ("policy_timeout_s", self.policy_timeout_s, false),
            ("stop_timeout_s", self.stop_timeout_s, true),
            ("kd_scale", self.kd_scale, false),
        ] {
            let ok = v.is_finite() && if min_exclusive { v > 0.0 } else { v >= 0.0 };
            if !ok {
                return Err(PdParamError { key, problem: format!("must be finite and {} 0, got {v}", if min_exclusive { ">" } else { ">=" }) });
            }
        }
        self.stand_balance.validate().map_err(|e| PdParamError { key: "stand_balance", problem: e.to_string() })?;
        self.catch_step.validate().map_err(|e| PdParamError { key: "catch_step", problem: e.to_string() })?;
        if self.tilt_limit_rad >= std::f64::consts::FRAC_PI_2 {
            return Err(PdParamError { key: "tilt_limit_rad", problem: "must be below π/2".into() });
        }
        for (key, v) in [("kp_scale", self.kp_scale), ("kd_scale", self.kd_scale), ("damping_kd_scale", self.damping_kd_scale)] {
            if v > MAX_GAIN_SCALE {
                return Err(PdParamError {
                    key,
                    problem: format!("{v} is above {MAX_GAIN_SCALE} (robot.yaml holds the gains; scales only soften or trim them)"),
                });
            }
        }
        Ok(())
    }
}

impl l04_params::NodeParams for PdParams {
    fn problems(&self, _: &l04_params::Params) -> Vec<l04_params::Problem> {
        self.validate().err().map(|e| l04_params::Problem::new(e.key, e.problem)).into_iter().collect()
    }
}

/// The safety mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Damping,
    Stand,
    Walk,
    /// Walking on until gait stands at double support; then [`Mode::Stand`].
    Stopping,
    Estop,
    /// Pushed while standing: stepping at a zero command to catch the body, then [`Mode::Stopping`].
    Catch,
}

impl Mode {
    pub fn code(self) -> u8 {
        match self {
            Mode::Damping => ControlMode::DAMPING,
            Mode::Stand => ControlMode::STAND,
            Mode::Walk => ControlMode::WALK,
            Mode::Stopping => ControlMode::STOPPING,
            Mode::Estop => ControlMode::ESTOP,
            Mode::Catch => ControlMode::CATCH,
        }
    }

    /// pd follows gait's targets (walk, the stop that ends it, a catch).
    pub fn follows_gait(self) -> bool {
        matches!(self, Mode::Walk | Mode::Stopping | Mode::Catch)
    }

    pub fn name(self) -> &'static str {
        match self {
            Mode::Damping => "damping",
            Mode::Stand => "stand",
            Mode::Walk => "walk",
            Mode::Stopping => "stopping",
            Mode::Estop => "estop",
            Mode::Catch => "catch",
        }
    }
}

/// A mode request (one per Trigger service).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Request {
    Stand,
    Walk,
    Damp,
    Estop,
}

/// Why a request was refused (returned to the service caller).
#[derive(Clone, Debug, Error, PartialEq)]
pub enum Refused {
    #[error("e-stop is latched: call /l04/damp to acknowledge it first")]
    EstopLatched,
    #[error("walk needs stand first (mode is {0})")]
    NotStanding(&'static str),
    #[error("walk needs the stand ramp to finish ({remaining_s:.2} s left)")]
    RampRunning { remaining_s: f64 },
    #[error("no joint state received yet: the measured pose is unknown")]
    NoState,
    #[error("gait's joint targets are not coming (none within target_timeout_s): walking would damp at once")]
    NoTargets,
}

/// A fault the watchdogs raise; each one lands in damping.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum Fault {
    #[error("joint state {field}[{index}] is not finite")]
    NonFiniteState { field: &'static str, index: usize },
    #[error("joint state has {found} joints, robot.yaml has {expected}")]
    StateLength { found: usize, expected: usize },
    #[error("no IMU sample within {limit_s} s of the joint state")]
    StaleImu { limit_s: f64 },
    #[error("no joint target within {limit_s} s (last one {age_s:.4} s old)")]
    StaleTargets { age_s: f64, limit_s: f64 },
    #[error("joint target has {found} joints, robot.yaml has {expected}")]
    TargetLength { found: usize, expected: usize },
    #[error("fall: tilt {tilt_rad:.3} rad beyond {limit_rad} rad")]
    Fall { tilt_rad: f64, limit_rad: f64 },
    #[error("no joint state for {limit_s} s")]
    StaleState { limit_s: f64 },
}

/// Whether a tick stamped `stamp_s` should wait for its own IMU sample: yes while samples
/// keep coming (the latest is younger than `timeout_s`) and during the first `timeout_s` of
/// states; no once the IMU has gone silent — waiting for a sample that will not come would
/// starve the loop (and the e-stop service) while the watchdog damps anyway.
pub fn imu_expected(latest_imu_s: Option<f64>, first_state_s: Option<f64>, stamp_s: f64, timeout_s: f64) -> bool {
    match (latest_imu_s, first_state_s) {
        (Some(imu), _) => stamp_s - imu < timeout_s,
        (None, Some(first)) => stamp_s - first < timeout_s,
        (None, None) => true,
    }
}

/// One IMU sample with its stamp (seconds).
#[derive(Clone, Copy, Debug)]
pub struct StampedImu {
    pub stamp_s: f64,
    pub sample: ImuSample,
}

/// Joint targets for one tick slot.
#[derive(Clone, Debug)]
pub struct StampedTargets {
    pub slot: u64,
    pub stamp_s: f64,
    pub position: Vec<f64>,
}

/// One joint-state sample.
pub struct StateIn<'a> {
    pub slot: u64,
    pub stamp_s: f64,
    pub position: &'a [f64],
    pub velocity: &'a [f64],
}

/// A mode change, for `/l04/mode` and the log.
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    pub mode: Mode,
    pub slot: u64,
    pub stamp_s: f64,
    pub reason: String,
}

/// What one tick produced.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TickReport {
    pub pd: PdStats,
    /// The walk target used was not the previous tick's (late or missing).
    pub late_target: bool,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PdCounters {
    pub ticks: u64,
    pub faults: u64,
    pub late_targets: u64,
    pub saturated_joint_ticks: u64,
    /// Pushes caught by a step ([`Mode::Catch`] entered).
    pub catches: u64,
    /// States of an already answered tick (answered again, not counted in `ticks`).
    pub repeated_ticks: u64,
}

/// The mode with the state only it has: a stand ramps from the pose it was entered in, a
/// stop and a catch count from their start, a catch knows whether gait has stepped.
#[derive(Clone, Debug)]
enum Phase {
    Damping,
    Stand { from: Vec<f64>, since_s: f64 },
    Walk,
    Stopping { since_s: f64 },
    Estop,
    Catch { since_s: f64, stepped: bool },
}

impl Phase {
    fn mode(&self) -> Mode {
        match self {
            Phase::Damping => Mode::Damping,
            Phase::Stand { .. } => Mode::Stand,
            Phase::Walk => Mode::Walk,
            Phase::Stopping { .. } => Mode::Stopping,
            Phase::Estop => Mode::Estop,
            Phase::Catch { .. } => Mode::Catch,
        }
    }
}

pub struct PdNode {
    params: PdParams,
    /// The drivers close the loop (hardware.yaml `driver_pd`): pd sends setpoints, not efforts.
    driver_pd: bool,
    robot_gains: Vec<PdGains>,
    limits: Vec<l04_math::PdLimits>,
    clamp: TargetClamp,
    drive: JointPd,
    damp: JointPd,
    default_pose: Vec<f64>,
    /// Canonical indices of the lower body, and its kinematics (the stand balance's lean).
    lower: [usize; LowerBodyJoints::COUNT],
    leg: VirtualLegModel,
    /// The rods' summed PD effort (N), averaged: the weight on the feet.
    rod_load_n: f64,
    phase: Phase,
    targets: Vec<f64>,
    last_state: Option<(u64, f64)>,
    /// The stamp of the newest target gait sent for a previous slot (whatever the mode).
    last_target_s: Option<f64>,
    /// The last tick's efforts and report: what a tick offered again is answered with.
    last_answer: (Vec<f64>, TickReport),
    last_q: Vec<f64>,
    first_state_s: Option<f64>,
    startup_done: bool,
    /// The start-up walk was refused once (logged once; retried every tick).
    startup_walk_refused: bool,
    last_policy_action_s: Option<f64>,
    /// The gait's latest report of standing (feet down, no stepping).
    gait_standing: bool,
    /// The stand's last capture point (m, forward and right of the feet; NaN before one).
    last_capture_m: [f64; 2],
    pending: Vec<Transition>,
    pub counters: PdCounters,
    pub last_fault: Option<Fault>,
}

impl PdNode {
    pub fn new(params: &Params, cfg: PdParams) -> Result<Self, PdParamError> {
        cfg.validate()?;
        let robot = &params.robot;
        let driver_pd = params.hardware.params.driver_pd;
        if driver_pd && cfg.torque_feasible_targets {
            // The band depends on the driver's own reading: the host cannot compute it.
            return Err(PdParamError { key: "torque_feasible_targets", problem: "needs the PD on the host (hardware.yaml driver_pd: false)".into() });
        }
        let clamp = if cfg.torque_feasible_targets { TargetClamp::TorqueFeasible } else { TargetClamp::PositionOnly };
        let robot_gains = robot.joints().iter().map(|j| j.gains).collect::<Vec<_>>();
        let damp_gains = robot.joints().iter().map(|j| PdGains::damping(j.gains.kd * cfg.damping_kd_scale)).collect();
        let limits: Vec<l04_math::PdLimits> = robot.joints().iter().map(|j| j.pd_limits()).collect();
        let n = robot.joints().len();
        Ok(Self {
            driver_pd,
            drive: scaled_pd(&robot_gains, &limits, clamp, cfg.kp_scale, cfg.kd_scale),
            damp: JointPd::new(damp_gains, limits.clone(), TargetClamp::PositionOnly),
            robot_gains,
            limits,
            clamp,
            default_pose: robot.default_positions(),
            lower: *robot.lower_indices(),
            leg: *robot.leg_model(),
            rod_load_n: 0.0,
            params: cfg,
            phase: Phase::Damping,
            targets: vec![0.0; n],
            last_state: None,
            last_target_s: None,
            last_answer: (vec![0.0; n], TickReport::default()),
            last_q: vec![0.0; n],
            first_state_s: None,
            startup_done: false,
            startup_walk_refused: false,
            last_policy_action_s: None,
            gait_standing: true,
            last_capture_m: [f64::NAN; 2],
            pending: Vec::new(),
            counters: PdCounters::default(),
            last_fault: None,
        })
    }

    pub fn mode(&self) -> Mode {
        self.phase.mode()
    }

    /// Standing: the last capture point (m, forward and right of the feet's midpoint; NaN
    /// before the first balanced tick) — what `catch_step` compares.
    pub fn capture_point_m(&self) -> [f64; 2] {
        self.last_capture_m
    }

    /// A live parameter change (`ros2 param set`): validated like the file, applied at once.
    pub fn set_tunable(&mut self, name: &str, value: f64) -> Result<(), PdParamError> {
        let mut next = self.params.clone();
        match name {
            "kp_scale" => next.kp_scale = value,
            "kd_scale" => next.kd_scale = value,
            "tilt_limit_rad" => next.tilt_limit_rad = value,
            "stand_ramp_s" => next.stand_ramp_s = value,
            _ => return Err(PdParamError { key: "(unknown)", problem: format!("`{name}` is not tunable") }),
        }
        next.validate()?;
        self.drive = scaled_pd(&self.robot_gains, &self.limits, self.clamp, next.kp_scale, next.kd_scale);
        self.params = next;
        Ok(())
    }

    pub fn params(&self) -> &PdParams {
        &self.params
    }

    /// Mode changes since the last call (to publish on `/l04/mode`).
    pub fn take_transitions(&mut self) -> Vec<Transition> {
        std::mem::take(&mut self.pending)
    }

    fn enter(&mut self, mode: Mode, reason: String) {
        let (slot, stamp_s) = self.last_state.unwrap_or((0, 0.0));
        let previous = self.mode();
        self.counters.catches += u64::from(mode == Mode::Catch && previous != Mode::Catch);
        if mode == Mode::Stopping {
            // Gait is stepping until it says otherwise.
            self.gait_standing = false;
        }
        if mode != previous || mode == Mode::Stand {
            self.pending.push(Transition { mode, slot, stamp_s, reason });
        }
        self.phase = match mode {
            Mode::Damping => Phase::Damping,
            Mode::Stand => Phase::Stand { from: self.last_q.clone(), since_s: stamp_s },
            Mode::Walk => Phase::Walk,
            Mode::Stopping => Phase::Stopping { since_s: stamp_s },
            Mode::Estop => Phase::Estop,
            Mode::Catch => Phase::Catch { since_s: stamp_s, stepped: false },
        };
    }

    /// A policy action stamped `stamp_s` arrived (the policy is alive).
    pub fn on_policy_action(&mut self, stamp_s: f64) {
        self.last_policy_action_s = Some(stamp_s);
    }

    /// Gait's state (`gait/state`): `standing` once its feet are down and it steps no more.
    /// Stopping, that is when pd stands (at the next tick).
    pub fn on_gait_state(&mut self, standing: bool) {
        self.gait_standing = standing;
        if let Phase::Catch { stepped, .. } = &mut self.phase {
            *stepped |= !standing;
        }
    }

    /// Seconds of stand ramp left (0 when done or not standing).
    pub fn ramp_remaining_s(&self) -> f64 {
        match (&self.phase, self.last_state) {
            (Phase::Stand { since_s, .. }, Some((_, now))) => (self.params.stand_ramp_s - (now - since_s)).max(0.0),
            _ => 0.0,
        }
    }

    /// Gait's last target is younger than `target_timeout_s` at the last state.
    fn targets_fresh(&self) -> bool {
        match (self.last_target_s, self.last_state) {
            (Some(t), Some((_, now))) => now - t < self.params.target_timeout_s - STAMP_EPS_S,
            _ => false,
        }
    }

    /// Whether the coming tick waits for gait's target of the previous slot: following gait,
    /// or with the start-up walk still to come (its first tick needs one: else the walk would
    /// start a tick later in one lockstep run than in another).
    pub fn awaits_targets(&self) -> bool {
        self.mode().follows_gait() || (!self.startup_done && self.params.startup_mode == StartupMode::Walk)
    }

    /// No policy action within `policy_timeout_s` of `now_s` (never, with the timeout off).
    fn policy_silent(&self, now_s: f64) -> bool {
        self.params.policy_timeout_s > 0.0 && self.last_policy_action_s.is_none_or(|t| now_s - t >= self.params.policy_timeout_s - STAMP_EPS_S)
    }

    /// A service request. Returns the mode after it, or why it was refused.
    pub fn request(&mut self, request: Request, why: &str) -> Result<Mode, Refused> {
        match request {
            Request::Estop => self.enter(Mode::Estop, format!("e-stop ({why})")),
            Request::Damp => self.enter(Mode::Damping, format!("damp requested ({why})")),
            Request::Stand => match self.mode() {
                Mode::Estop => return Err(Refused::EstopLatched),
                Mode::Stand | Mode::Stopping => {}
                _ if self.last_state.is_none() => return Err(Refused::NoState),
                // Mid-step a ramp from the measured pose topples the robot: the gait stops first.
                Mode::Walk | Mode::Catch => self.enter(Mode::Stopping, format!("stand requested ({why}): stopping the gait at double support")),
                _ => self.enter(Mode::Stand, format!("stand requested ({why})")),
            },
            Request::Walk => match self.mode() {
                Mode::Walk => {}
                Mode::Stopping => self.enter(Mode::Walk, format!("walk requested ({why}): the stop is cancelled")),
                Mode::Catch => self.enter(Mode::Walk, format!("walk requested ({why}): the catch walks on")),
                Mode::Stand => {
                    let remaining_s = self.ramp_remaining_s();
                    if remaining_s > 0.0 {
                        return Err(Refused::RampRunning { remaining_s });
                    }
                    if !self.targets_fresh() {
                        return Err(Refused::NoTargets);
                    }
                    self.enter(Mode::Walk, format!("walk requested ({why})"));
                }
                Mode::Estop => return Err(Refused::EstopLatched),
                other => return Err(Refused::NotStanding(other.name())),
            },
        }
        Ok(self.mode())
    }

    fn fault(&mut self, fault: Fault) {
        self.counters.faults += 1;
        // A fault ends the automatic start-up: nothing stands the robot up again by itself.
        self.startup_done = true;
        if !matches!(self.mode(), Mode::Damping | Mode::Estop) {
            tracing::warn!("fault: {fault}: damping");
            self.enter(Mode::Damping, format!("fault: {fault}"));
        }
        self.last_fault = Some(fault);
    }

    /// The wall-clock watchdog: no state at all for longer than `state_timeout_s`. Without a
    /// state there is no tick to answer; the mode drops so that nothing resumes driving when
    /// states return (the drivers' own watchdog damps meanwhile).
    pub fn on_state_timeout(&mut self) {
        self.fault(Fault::StaleState { limit_s: self.params.state_timeout_s });
    }

    /// One tick: the state, the latest IMU sample and the targets the gait published for the
    /// previous slot (or the latest it has). Writes efforts into `out` (canonical order).
    pub fn on_state(&mut self, state: &StateIn<'_>, imu: Option<&StampedImu>, targets: Option<&StampedTargets>, out: &mut [f64]) -> TickReport {
        let n = self.default_pose.len();
        let mut report = TickReport::default();
        if state.position.len() != n || state.velocity.len() != n || out.len() != n {
            self.counters.ticks += 1;
            self.fault(Fault::StateLength { found: state.position.len().min(state.velocity.len()), expected: n });
            out.fill(0.0);
            return report;
        }
        // A tick offered again (lockstep hardware re-offers its first state until commanded):
        // its answer again, nothing advanced. The load filter, the mode machine and the
        // counters step once per tick however often it arrives, or a run would depend on
        // how many copies came (a lockstep run differed from another so, over Zenoh).
        if self.last_state == Some((state.slot, state.stamp_s)) {
            self.counters.repeated_ticks += 1;
            out.copy_from_slice(&self.last_answer.0);
            return self.last_answer.1;
        }
        self.counters.ticks += 1;
        self.last_state = Some((state.slot, state.stamp_s));
        self.first_state_s.get_or_insert(state.stamp_s);
        if let Some(index) = state.position.iter().position(|v| !v.is_finite()) {
            self.fault(Fault::NonFiniteState { field: "position", index });
        } else if let Some(index) = state.velocity.iter().position(|v| !v.is_finite()) {
            self.fault(Fault::NonFiniteState { field: "velocity", index });
        } else {
            self.last_q.copy_from_slice(state.position);
        }
        if let Some(t) = targets {
            self.last_target_s = Some(t.stamp_s);
        }
        let imu_fresh = imu.is_some_and(|imu| state.stamp_s - imu.stamp_s < self.params.state_timeout_s - STAMP_EPS_S);
        match imu {
            Some(imu) if imu_fresh => {
                let tilt = tilt_rad(&imu.sample.orientation);
                if tilt > self.params.tilt_limit_rad {
                    self.fault(Fault::Fall { tilt_rad: tilt, limit_rad: self.params.tilt_limit_rad });
                }
            }
            _ if self.mode() != Mode::Damping && self.mode() != Mode::Estop => self.fault(Fault::StaleImu { limit_s: self.params.state_timeout_s }),
            _ => {}
        }
        // The start-up rule waits for the IMU: standing up without attitude would fault at once.
        if imu_fresh {
            self.startup();
        }

        if matches!(self.mode(), Mode::Walk | Mode::Catch) {
            // Gait already walks on the feedforward alone when actions stop; after the
            // timeout the robot stops and stands instead of walking blind.
            if self.policy_silent(state.stamp_s) {
                let silent_s = self.last_policy_action_s.map_or(f64::INFINITY, |t| state.stamp_s - t);
                tracing::warn!("no policy action for {:.3} s: stop and stand", silent_s.min(1e9));
                self.enter(Mode::Stopping, format!("policy silent for {} s: stopping the gait at double support", self.params.policy_timeout_s));
            }
        }
        if let Phase::Catch { since_s: t0, stepped } = self.phase {
            // Gait must be stepping before the stop: a stop before its first step stands at once.
            if stepped && state.stamp_s - t0 >= self.params.catch_step.stepping_s - STAMP_EPS_S {
                self.enter(Mode::Stopping, "caught: stopping the gait at double support".into());
            }
        }
        if let Phase::Stopping { since_s: t0 } = self.phase {
            let since_s = state.stamp_s - t0;
            if self.gait_standing {
                self.enter(Mode::Stand, "the gait stands: ramping to the default pose".into());
            } else if since_s >= self.params.stop_timeout_s - STAMP_EPS_S {
                tracing::warn!("the gait did not stand within {} s of the stop: stand from the measured pose", self.params.stop_timeout_s);
                self.enter(Mode::Stand, format!("stop timeout ({} s): ramping from the measured pose", self.params.stop_timeout_s));
            }
        }
        if self.mode().follows_gait() {
            match targets {
                Some(t) if t.position.len() != n => self.fault(Fault::TargetLength { found: t.position.len(), expected: n }),
                Some(t) if state.stamp_s - t.stamp_s < self.params.target_timeout_s - STAMP_EPS_S => {
                    report.late_target = t.slot + 1 != state.slot;
                    self.counters.late_targets += u64::from(report.late_target);
                    self.targets.copy_from_slice(&t.position);
                }
                other => {
                    let age_s = other.map_or(f64::INFINITY, |t| state.stamp_s - t.stamp_s);
                    self.fault(Fault::StaleTargets { age_s, limit_s: self.params.target_timeout_s });
                }
            }
        }

        if let Phase::Stand { from, since_s } = &self.phase {
            let s = smooth_ramp(state.stamp_s - since_s, self.params.stand_ramp_s);
            for ((t, a), b) in self.targets.iter_mut().zip(from).zip(&self.default_pose) {
                *t = a + (b - a) * s;
            }
        }
        let pd = match self.mode() {
            Mode::Damping | Mode::Estop => &self.damp,
            Mode::Stand => {
                let loaded = self.rod_load_n >= self.params.stand_balance.min_rod_load_n;
                if let Some(imu) = imu.filter(|_| imu_fresh && loaded) {
                    let (roll, pitch) = roll_pitch(&imu.sample.orientation);
                    let w = imu.sample.angular_velocity_radps;
                    let feet = self.leg.forward_placement(&LowerBodyJoints::from_array(self.lower.map(|i| state.position[i])));
                    let (g, mut offsets) = (self.leg.geometry(), LowerBodyJoints::default());
                    let lean = sagittal_lean_rad(&feet, pitch);
                    self.params.stand_balance.correct(&mut offsets, [roll, lean], [w.x, w.y], g.rod_spacing_m, 2.0 * g.foot_lateral_offset_m());
                    for (&i, offset) in self.lower.iter().zip(offsets.to_array()) {
                        self.targets[i] += offset;
                    }
                    let capture = capture_point_m(&feet, [roll, lean], [w.x, w.y]);
                    self.last_capture_m = capture;
                    // From the next tick (this one's efforts are the stand's); not during the
                    // ramp, when the stance is not yet the one gait steps from.
                    // A catch steps with the policy: not with a silent one (pd would stop it at once).
                    if self.ramp_remaining_s() == 0.0 && !self.policy_silent(state.stamp_s) && self.params.catch_step.triggered(capture) {
                        let why = format!("pushed: capture point {:+.3} m forward, {:+.3} m right of the feet: stepping to catch it", capture[0], capture[1]);
                        tracing::warn!("{why}");
                        self.enter(Mode::Catch, why);
                    }
                }
                &self.drive
            }
            Mode::Walk | Mode::Stopping | Mode::Catch => &self.drive,
        };
        if matches!(self.mode(), Mode::Damping | Mode::Estop) {
            // Damping has kp = 0: the target only matters for the (unused) position term.
            self.targets.copy_from_slice(&self.last_q);
        }
        report.pd = pd.efforts(&self.targets, state.position, state.velocity, out).expect("lengths checked above");
        // Averaged over ~50 ms: a foot's impact or a bounce must not switch the balance off.
        let load: f64 = self.lower[4..].iter().map(|&i| out[i]).sum();
        self.rod_load_n += (load - self.rod_load_n) * ROD_LOAD_SMOOTHING;
        self.counters.saturated_joint_ticks += report.pd.saturated as u64;
        self.last_answer.0.copy_from_slice(out);
        self.last_answer.1 = report;
        report
    }

    /// True when the drivers close the PD loop (hardware.yaml `driver_pd`).
    pub fn driver_pd(&self) -> bool {
        self.driver_pd
    }

    /// The drivers' command for the last tick into `msg`: pd's `efforts` (the host loop), or,
    /// when the drivers close the loop, the setpoint they track — the target pd used (clamped
    /// to the joint's range; a non-finite one is held at the measured pose without stiffness),
    /// the gains of the mode (damping, also after a refused state: kp = 0) and no feed-forward.
    /// Stamp, tick and mode are the caller's.
    pub fn fill_command(&self, efforts: &[f64], msg: &mut JointEfforts) {
        let n = self.default_pose.len();
        msg.effort.clear();
        msg.position.clear();
        msg.kp.clear();
        msg.kd.clear();
        if !self.driver_pd {
            msg.effort.extend_from_slice(efforts);
            return;
        }
        let gains = if matches!(self.mode(), Mode::Damping | Mode::Estop) { self.damp.gains() } else { self.drive.gains() };
        for i in 0..n {
            let (target, _) = self.limits[i].position.clamp(self.targets[i]);
            let finite = target.is_finite();
            msg.effort.push(0.0);
            msg.position.push(if finite { target } else { self.last_q[i] });
            msg.kp.push(if finite { gains[i].kp } else { 0.0 });
            msg.kd.push(gains[i].kd);
        }
    }

    fn startup(&mut self) {
        if self.startup_done {
            return;
        }
        let (Some(first), Some((_, now))) = (self.first_state_s, self.last_state) else { return };
        if now - first < self.params.startup_delay_s {
            return;
        }
        let why = "startup_mode";
        match self.params.startup_mode {
            StartupMode::Damping => self.startup_done = true,
            StartupMode::Stand => {
                self.startup_done = self.request(Request::Stand, why).is_ok();
            }
            StartupMode::Walk => {
                if self.mode() == Mode::Damping {
                    let _ = self.request(Request::Stand, why);
                } else if self.mode() == Mode::Stand && self.ramp_remaining_s() == 0.0 {
                    match self.request(Request::Walk, why) {
                        Ok(_) => self.startup_done = true,
                        Err(refused) if !self.startup_walk_refused => {
                            tracing::warn!("start-up walk waits: {refused}");
                            self.startup_walk_refused = true;
                        }
                        Err(_) => {}
                    }
                } else if self.mode() != Mode::Stand {
                    self.startup_done = true;
                }
            }
        }
    }
}

/// Per-tick weight of the newest rod load in its average (~50 ms at 1 kHz).
const ROD_LOAD_SMOOTHING: f64 = 0.02;

/// The stand/walk PD: robot.yaml's gains times the live scales.
fn scaled_pd(gains: &[PdGains], limits: &[l04_math::PdLimits], clamp: TargetClamp, kp_scale: f64, kd_scale: f64) -> JointPd {
    let scaled = gains.iter().map(|g| PdGains { kp: g.kp * kp_scale, kd: g.kd * kd_scale }).collect();
    JointPd::new(scaled, limits.to_vec(), clamp)
}
