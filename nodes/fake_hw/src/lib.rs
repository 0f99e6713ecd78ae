//! # fake_hw — the L04 in MuJoCo, behind the hardware topics
//!
//! [`FakeHardware`] is the transport-free core: it owns the MuJoCo model and behaves like the
//! robot's motor drivers and IMU. It reports in *hardware* conventions (the motor bus of
//! `params/hardware.yaml`: order, sign, zero offset, gear; the IMU in its mounting frame),
//! accepts motor commands for the current tick only, and damps on its own when commands
//! stop (the driver watchdog), as real drivers do, and decides what lockstep does with an
//! unanswered tick ([`FakeHardware::unanswered`]). [`runtime`] puts it behind the hardware
//! topics (or the shared-memory link) for `main.rs`, which only wires the loop;
//! [`SimHardware`] puts it behind the in-process hardware interface (`l04_hardware`).

use std::path::PathBuf;
use std::time::{Duration, Instant};

pub mod ground_truth;
mod in_process;
pub mod runtime;
pub use in_process::SimHardware;

use l04_math::{ImuMount, ImuSample, JointPd, MotorMap, PdGains, PdLimits, SeededRng, Side, TargetClamp, driver_effort};
use l04_msgs::l04_msgs::{MotorCommand, MotorState};
use l04_params::Params;
use l04_sim::{L04Sim, SimError};
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// How fake_hw advances time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Pacing {
    /// Tick k+1 only after the command answering tick k arrived (or the timeout passed):
    /// results independent of machine speed.
    Lockstep,
    /// 1 kHz on the wall clock, absolute deadlines; the latest command is applied.
    Realtime,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    pub time_s: f64,
    pub duration_s: f64,
    pub force_n: [f64; 3],
}

/// `params/fake_hw.yaml`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FakeHwParams {
    pub model_file: PathBuf,
    pub pacing: Pacing,
    pub lockstep_timeout_s: f64,
    pub driver_watchdog_s: f64,
    pub driver_damping_scale: f64,
    pub fixed_base: bool,
    pub fixed_base_lift_m: f64,
    pub seed: u64,
    pub duration_s: f64,
    pub initial_joints: std::collections::BTreeMap<String, f64>,
    pub initial_joint_noise: f64,
    pub imu_gyro_noise_radps: f64,
    pub ground_truth_decimation: u32,
    pub pushes: Vec<Push>,
    pub fault_nan_imu_at_s: f64,
    /// Ticks between accepting a command and applying it (the bus and the drivers' delay).
    pub actuation_latency_ticks: u32,
    /// Every applied effort scaled by this (motor constants off, weak or strong motors).
    pub motor_strength: f64,
    /// Constant bias added to the gyro (rad/s, IMU frame).
    pub imu_gyro_bias_radps: [f64; 3],
    /// SCHED_FIFO, CPU affinity, mlockall of the tick loop (default: none; benches use it).
    #[serde(default)]
    pub realtime: l04_ros::RealtimeParams,
}

#[derive(Debug, Error)]
pub enum FakeHwError {
    #[error("fake_hw parameter `{key}`: {problem}")]
    Param { key: String, problem: String },
    #[error(transparent)]
    Sim(#[from] SimError),
}

impl l04_params::NodeParams for FakeHwParams {
    fn problems(&self, params: &Params) -> Vec<l04_params::Problem> {
        match self.validate(params) {
            Err(FakeHwError::Param { key, problem }) => vec![l04_params::Problem::new(key, problem)],
            Err(other) => vec![l04_params::Problem::new("(fake_hw)", other.to_string())],
            Ok(()) => vec![],
        }
    }
}

impl FakeHwParams {
    pub fn validate(&self, params: &Params) -> Result<(), FakeHwError> {
        let bad = |key: &str, problem: String| Err(FakeHwError::Param { key: key.to_owned(), problem });
        for (key, v) in [("lockstep_timeout_s", self.lockstep_timeout_s), ("driver_watchdog_s", self.driver_watchdog_s)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, format!("must be > 0, got {v}"));
            }
        }
        for (key, v) in [
            ("driver_damping_scale", self.driver_damping_scale),
            ("fixed_base_lift_m", self.fixed_base_lift_m),
            ("duration_s", self.duration_s),
            ("initial_joint_noise", self.initial_joint_noise),
            ("imu_gyro_noise_radps", self.imu_gyro_noise_radps),
            ("motor_strength", self.motor_strength),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(key, format!("must be finite and >= 0, got {v}"));
            }
        }
        if self.ground_truth_decimation == 0 {
            return bad("ground_truth_decimation", "must be >= 1".into());
        }
        for (name, &value) in &self.initial_joints {
            let Some(joint) = params.robot.joint(name) else {
                return bad(&format!("initial_joints.{name}"), "not a joint of robot.yaml".into());
            };
            if !joint.position.contains(value) {
                return bad(&format!("initial_joints.{name}"), format!("{value} is outside [{}, {}]", joint.position.min, joint.position.max));
            }
        }
        for (i, p) in self.pushes.iter().enumerate() {
            if !(p.time_s.is_finite() && p.time_s >= 0.0 && p.duration_s.is_finite() && p.duration_s > 0.0) || p.force_n.iter().any(|f| !f.is_finite()) {
                return bad(&format!("pushes[{i}]"), "needs time_s >= 0, duration_s > 0 and a finite force_n".into());
            }
        }
        if self.imu_gyro_bias_radps.iter().any(|b| !b.is_finite()) {
            return bad("imu_gyro_bias_radps", format!("{:?}: each axis must be finite", self.imu_gyro_bias_radps));
        }
        if !self.fault_nan_imu_at_s.is_finite() {
            return bad("fault_nan_imu_at_s", format!("{} must be finite (< 0: never)", self.fault_nan_imu_at_s));
        }
        Ok(())
    }
}

/// What happened to one motor command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CommandVerdict {
    /// Will be applied (answers the current tick; in real time: newer than the last one).
    Accepted,
    /// Too old (an earlier tick in lockstep; not newer than the applied one in real time): dropped.
    Late,
    /// Names a tick not reached yet: a confused sender, dropped.
    Future,
    /// Wrong length, a non-finite value or a negative gain: refused, as a driver refuses a bad frame.
    Malformed,
}

/// Counters a test or `/diagnostics` reads.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Counters {
    pub accepted: u64,
    pub late: u64,
    pub future: u64,
    pub malformed: u64,
    pub missed_deadlines: u64,
    /// Ticks stepped with the driver watchdog's damping instead of a command.
    pub damped_ticks: u64,
    /// Times the watchdog went from commanded to damping.
    pub watchdog_trips: u64,
}

/// The end-of-run record (`fake_hw --summary FILE`), used by the determinism test.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub ticks: u64,
    pub time_s: f64,
    pub state_hash: String,
    pub base_position_m: [f64; 3],
    pub counters: Counters,
    /// Messages sent per topic (filled by the runtime shell).
    pub published: Published,
    /// Wall-clock figures of the run (filled by the runtime shell).
    pub timing: Option<Timing>,
}

/// Successful publishes per topic over the run (tick 0 is published again while lockstep
/// waits for the first command, so these exceed `ticks`); `/diagnostics` counts attempts
/// (l04_ros's `Diagnostics` logs a failure instead of returning it).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Published {
    #[serde(rename = "/hw/motor_state")]
    pub hw_motor_state: u64,
    #[serde(rename = "/hw/imu")]
    pub hw_imu: u64,
    #[serde(rename = "/clock")]
    pub clock: u64,
    #[serde(rename = "/sim/odom")]
    pub sim_odom: u64,
    #[serde(rename = "/sim/feet")]
    pub sim_feet: u64,
    #[serde(rename = "/diagnostics")]
    pub diagnostics: u64,
}

/// The run's timing: the sensor → torque latency (state published → command for that tick
/// received, through bridge and pd over DDS) and the achieved tick rate.
#[derive(Clone, Debug, Serialize)]
pub struct Timing {
    pub wall_s: f64,
    pub achieved_rate_hz: f64,
    pub latency_samples: u64,
    pub latency_p50_us: u64,
    pub latency_p99_us: u64,
    pub latency_max_us: u64,
    pub realtime_missed_ticks: u64,
}

impl Timing {
    /// `ticks` stepped in `wall_s`, with the latency figures of `latency`.
    pub fn new(wall_s: f64, ticks: u64, latency: &l04_ros::LatencyHistogram, realtime_missed_ticks: u64) -> Self {
        Self {
            wall_s,
            achieved_rate_hz: if wall_s > 0.0 { ticks as f64 / wall_s } else { 0.0 },
            latency_samples: latency.count(),
            latency_p50_us: latency.percentile_us(0.5),
            latency_p99_us: latency.percentile_us(0.99),
            latency_max_us: latency.max_us(),
            realtime_missed_ticks,
        }
    }
}

/// Sensor → torque behind the topics: from publishing tick k's state to receiving the
/// command for tick k (a command may answer one of the last [`CommandLatency::KEPT`] ticks:
/// real time does not wait for it), leaving out the first `warmup_ticks` (discovery, first
/// allocations).
#[derive(Clone, Debug)]
pub struct CommandLatency {
    published_at: [Option<Instant>; Self::KEPT as usize],
    warmup_ticks: u64,
    histogram: l04_ros::LatencyHistogram,
    first_command: Option<(Instant, u64)>,
}

impl CommandLatency {
    /// Ticks whose publish instant is kept.
    pub const KEPT: u64 = 64;

    pub fn new(warmup_ticks: u64) -> Self {
        Self { published_at: [None; Self::KEPT as usize], warmup_ticks, histogram: l04_ros::LatencyHistogram::new(100_000), first_command: None }
    }

    /// Tick `tick`'s state went out at `at`.
    pub fn published(&mut self, tick: u64, at: Instant) {
        self.published_at[(tick % Self::KEPT) as usize] = Some(at);
    }

    /// A command for `tick` came at `at`, the hardware being at `current`.
    pub fn answered(&mut self, tick: u64, current: u64, at: Instant) {
        self.first_command.get_or_insert((at, tick));
        if tick < self.warmup_ticks || tick > current || current - tick >= Self::KEPT {
            return;
        }
        if let Some(sent) = self.published_at[(tick % Self::KEPT) as usize] {
            self.histogram.record(at.saturating_duration_since(sent));
        }
    }

    pub fn histogram(&self) -> &l04_ros::LatencyHistogram {
        &self.histogram
    }

    /// The run's timing from the first command to now, the hardware at `tick`; None if no
    /// command ever came.
    pub fn timing(&self, tick: u64, realtime_missed_ticks: u64) -> Option<Timing> {
        let (at, first) = self.first_command?;
        Some(Timing::new(at.elapsed().as_secs_f64(), tick.saturating_sub(first), &self.histogram, realtime_missed_ticks))
    }
}

/// What lockstep does with a tick whose command did not come in time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unanswered {
    /// No command ever came: nothing drives the robot yet, so the tick is held and offered
    /// again (the controllers may still be starting) rather than let it fall.
    Hold,
    /// The controllers answered before: step anyway, a missed deadline (counted).
    Step,
}

/// How often an uncommanded lockstep tick is offered again on the topics.
pub const HOLD_REOFFER: Duration = Duration::from_millis(50);

/// What the drivers apply, per canonical joint: an effort, or with a setpoint (position,
/// kp, kd) the drivers' own PD on each physics step's reading, plus the effort.
#[derive(Clone, Debug)]
struct DriverCommand {
    effort: Vec<f64>,
    position: Vec<f64>,
    kp: Vec<f64>,
    kd: Vec<f64>,
    setpoint: bool,
}

impl DriverCommand {
    fn zero(n: usize) -> Self {
        Self { effort: vec![0.0; n], position: vec![0.0; n], kp: vec![0.0; n], kd: vec![0.0; n], setpoint: false }
    }

    /// A motor-space command in canonical joint units; `false` if malformed.
    fn load(&mut self, map: &MotorMap, cmd: &MotorCommand) -> bool {
        let n = map.len();
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if cmd.effort.len() != n || !finite(&cmd.effort) {
            return false;
        }
        self.setpoint = cmd.has_setpoint();
        if !self.setpoint {
            map.efforts_to_joints(&cmd.effort, &mut self.effort).expect("length checked");
            return true;
        }
        let sized = [&cmd.position, &cmd.kp, &cmd.kd].iter().all(|v| v.len() == n && finite(v));
        if !sized || cmd.kp.iter().chain(&cmd.kd).any(|k| *k < 0.0) {
            return false;
        }
        map.setpoints_to_joints((&cmd.effort, &cmd.position, &cmd.kp, &cmd.kd), (&mut self.effort, &mut self.position, &mut self.kp, &mut self.kd))
            .expect("lengths checked");
        true
    }
}

pub struct FakeHardware {
    sim: L04Sim,
    map: MotorMap,
    mount: ImuMount,
    /// The drivers' own damping: kp = 0, kd = scale · robot.yaml kd, robot.yaml effort limits.
    damping_pd: JointPd,
    tick: u64,
    /// The command being applied (canonical joints).
    command: DriverCommand,
    /// Accepted commands waiting out the actuation latency: (tick to apply at, command).
    in_flight: std::collections::VecDeque<(u64, DriverCommand)>,
    /// A bad frame is decoded here first: the applied command is never half-overwritten.
    incoming: DriverCommand,
    /// Each joint's effort limit and range (the drivers' own PD clamps to them).
    limits: Vec<PdLimits>,
    latency_ticks: u64,
    motor_strength: f64,
    gyro_bias: [f64; 3],
    /// Sim time of the last accepted command.
    last_command_s: Option<f64>,
    last_command_tick: Option<u64>,
    damping: bool,
    watchdog_s: f64,
    pushes: Vec<Push>,
    pin: Option<([f64; 3], [f64; 4])>,
    rng: SeededRng,
    gyro_noise: f64,
    /// This tick's gyro noise, drawn at the tick's first reading: fake_hw offers tick 0
    /// again until the controllers answer (as many times as their start-up takes), and a
    /// draw per reading would make the noise, and a lockstep run, depend on that count.
    gyro_noise_draw: Option<(u64, [f64; 3])>,
    fault_nan_imu_at_s: f64,
    q: Vec<f64>,
    qd: Vec<f64>,
    applied: Vec<f64>,
    pub counters: Counters,
}

impl FakeHardware {
    pub fn new(mut sim: L04Sim, params: &Params, cfg: &FakeHwParams) -> Result<Self, FakeHwError> {
        cfg.validate(params)?;
        let robot = &params.robot;
        let n = robot.joints().len();
        let mut rng = SeededRng::new(cfg.seed);
        sim.reset_to_initial_pose(robot, &cfg.initial_joints, cfg.initial_joint_noise, &mut rng);
        let pin = cfg.fixed_base.then(|| {
            let mut p = sim.base_position();
            p[2] += cfg.fixed_base_lift_m;
            (p, sim.base_quat_wxyz())
        });
        if let Some((p, quat)) = pin {
            sim.pin_base(p, quat);
        }
        sim.kinematics();
        Ok(Self {
            sim,
            map: params.hardware.motor_map().clone(),
            mount: *params.hardware.imu_mount(),
            damping_pd: JointPd::new(
                robot.joints().iter().map(|j| PdGains::damping(j.gains.kd * cfg.driver_damping_scale)).collect(),
                robot.joints().iter().map(|j| j.pd_limits()).collect(),
                TargetClamp::PositionOnly,
            ),
            tick: 0,
            command: DriverCommand::zero(n),
            in_flight: std::collections::VecDeque::new(),
            incoming: DriverCommand::zero(n),
            limits: robot.joints().iter().map(|j| j.pd_limits()).collect(),
            latency_ticks: u64::from(cfg.actuation_latency_ticks),
            motor_strength: cfg.motor_strength,
            gyro_bias: cfg.imu_gyro_bias_radps,
            last_command_s: None,
            last_command_tick: None,
            damping: true,
            watchdog_s: cfg.driver_watchdog_s,
            pushes: cfg.pushes.clone(),
            pin,
            rng,
            gyro_noise: cfg.imu_gyro_noise_radps,
            gyro_noise_draw: None,
            fault_nan_imu_at_s: cfg.fault_nan_imu_at_s,
            q: vec![0.0; n],
            qd: vec![0.0; n],
            applied: vec![0.0; n],
            counters: Counters::default(),
        })
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    pub fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    pub fn sim(&self) -> &L04Sim {
        &self.sim
    }

    /// The simulator for a viewer (`fake_hw --viewer`), which may apply the user's mouse
    /// pushes to it; the control path never uses this.
    pub fn sim_mut(&mut self) -> &mut L04Sim {
        &mut self.sim
    }

    /// The simulator back (to start a new run on it without reloading the model).
    pub fn into_sim(self) -> L04Sim {
        self.sim
    }

    /// True while the drivers damp (no valid command within the watchdog time).
    pub fn damping(&self) -> bool {
        self.damping
    }

    /// Has any command ever been accepted (the controller chain is up)?
    pub fn commanded(&self) -> bool {
        self.last_command_s.is_some()
    }

    /// Lockstep: how long to wait for the current tick's command. Before the first command
    /// the chain may not have heard the tick, or only part of it (its subscriptions still
    /// matching): at most [`HOLD_REOFFER`], so it is offered again soon, not after the whole
    /// timeout. The copies change nothing: pd answers no state before its first IMU sample
    /// and a tick offered again with its first answer, and gait does not step twice.
    pub fn lockstep_wait(&self, timeout: Duration) -> Duration {
        if self.commanded() { timeout } else { timeout.min(HOLD_REOFFER) }
    }

    /// Lockstep: the current tick's command did not come in time ([`Unanswered`]; a missed
    /// deadline is counted here).
    pub fn unanswered(&mut self) -> Unanswered {
        if !self.commanded() {
            return Unanswered::Hold;
        }
        self.counters.missed_deadlines += 1;
        Unanswered::Step
    }

    /// The drivers' report for the current tick, in motor space.
    pub fn motor_state(&mut self, out: &mut MotorState) {
        let n = self.map.len();
        self.sim.joint_positions(&mut self.q);
        self.sim.joint_velocities(&mut self.qd);
        out.tick = self.tick;
        out.header.stamp = l04_ros::stamp(self.time_s());
        out.position.resize(n, 0.0);
        out.velocity.resize(n, 0.0);
        out.effort.resize(n, 0.0);
        self.map.to_motors((&self.q, &self.qd, &self.applied), (&mut out.position, &mut out.velocity, &mut out.effort)).expect("sized from the same map");
    }

    /// The IMU's reading for the current tick, in its mounting frame.
    pub fn imu(&mut self) -> ImuSample {
        let r = self.sim.imu();
        let [w, x, y, z] = r.quat_wxyz;
        let noise = match self.gyro_noise_draw {
            Some((tick, noise)) if tick == self.tick => noise,
            _ => {
                let half_width = self.gyro_noise;
                let noise = std::array::from_fn(|_| self.rng.symmetric(half_width));
                self.gyro_noise_draw = Some((self.tick, noise));
                noise
            }
        };
        let g: [f64; 3] = std::array::from_fn(|k| r.gyro_radps[k] + noise[k] + self.gyro_bias[k]);
        let orientation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        // Pinned, the rig holds the base still: the accelerometer reads the rig's support,
        // −gravity in the base frame (the simulated sensor would see the free fall that
        // the pin undoes after each step).
        let accel = match self.pin {
            Some(_) => orientation.inverse() * -Vector3::from(self.sim.gravity_mps2()),
            None => Vector3::from(r.accel_mps2),
        };
        let base = ImuSample { orientation, angular_velocity_radps: Vector3::from(g), linear_acceleration_mps2: accel };
        let mut raw = self.mount.to_imu(&base);
        if self.fault_nan_imu_at_s >= 0.0 && self.time_s() >= self.fault_nan_imu_at_s {
            raw.angular_velocity_radps.x = f64::NAN;
        }
        raw
    }

    /// A command the transport could not decode (a shared-memory sample with bad lengths or
    /// values): refused and counted as malformed, like one [`offer`](Self::offer) refuses.
    pub fn refuse_undecodable(&mut self) -> CommandVerdict {
        self.counters.malformed += 1;
        CommandVerdict::Malformed
    }

    /// Offers a command. In lockstep only one answering the current tick is kept; in real
    /// time, as real drivers do, the newest command is applied even if it answers an earlier
    /// tick (the watchdog still damps when commands stop).
    pub fn offer(&mut self, cmd: &MotorCommand, pacing: Pacing) -> CommandVerdict {
        let oldest = match pacing {
            Pacing::Lockstep => self.tick,
            Pacing::Realtime => self.last_command_tick.map_or(0, |t| t + 1),
        };
        let verdict = if !self.incoming.load(&self.map, cmd) {
            CommandVerdict::Malformed
        } else if cmd.tick < oldest {
            CommandVerdict::Late
        } else if cmd.tick > self.tick {
            CommandVerdict::Future
        } else {
            if self.latency_ticks == 0 {
                std::mem::swap(&mut self.command, &mut self.incoming);
            } else {
                // Sim only (the trainer's latency randomisation): a buffer per command is fine.
                self.in_flight.push_back((self.tick + self.latency_ticks, self.incoming.clone()));
            }
            self.last_command_s = Some(self.time_s());
            self.last_command_tick = Some(cmd.tick);
            CommandVerdict::Accepted
        };
        let c = &mut self.counters;
        *match verdict {
            CommandVerdict::Accepted => &mut c.accepted,
            CommandVerdict::Late => &mut c.late,
            CommandVerdict::Future => &mut c.future,
            CommandVerdict::Malformed => &mut c.malformed,
        } += 1;
        verdict
    }

    /// Advances one timestep: the last command (or the watchdog's damping), pushes, physics.
    pub fn step(&mut self) -> Result<(), FakeHwError> {
        let t = self.time_s();
        // Commands whose latency has passed take over, the newest last.
        while self.in_flight.front().is_some_and(|(at, _)| *at <= self.tick) {
            let (_, command) = self.in_flight.pop_front().expect("checked");
            self.command = command;
        }
        // The command of the last accepted tick stays applied until the watchdog expires
        // (drivers hold their last setpoint); a tick's worth of slack for the float time.
        let fresh = self.last_command_s.is_some_and(|s| t - s < self.watchdog_s + 0.5 * self.sim.timestep_s());
        if !fresh && !self.damping {
            self.counters.watchdog_trips += 1;
            tracing::warn!(time_s = t, "no motor command for {} s: drivers damp", self.watchdog_s);
        }
        self.damping = !fresh;
        if self.damping {
            self.counters.damped_ticks += 1;
            // The shared PD law with kp = 0 (target = measured position): τ = −kd·q̇, clamped.
            self.sim.joint_positions(&mut self.q);
            self.sim.joint_velocities(&mut self.qd);
            self.damping_pd.efforts(&self.q, &self.q, &self.qd, &mut self.applied).expect("sized from the robot");
        } else if self.command.setpoint {
            // The drivers' own loop: this step's reading, not the one the command answered.
            self.sim.joint_positions(&mut self.q);
            self.sim.joint_velocities(&mut self.qd);
            let c = &self.command;
            for i in 0..self.applied.len() {
                let gains = PdGains { kp: c.kp[i], kd: c.kd[i] };
                self.applied[i] = driver_effort(c.effort[i], c.position[i], self.q[i], self.qd[i], gains, self.limits[i]);
            }
        } else {
            self.applied.copy_from_slice(&self.command.effort);
        }
        if self.motor_strength != 1.0 {
            self.applied.iter_mut().for_each(|e| *e *= self.motor_strength);
        }
        let force = self
            .pushes
            .iter()
            .filter(|p| t >= p.time_s && t < p.time_s + p.duration_s)
            .fold([0.0; 3], |acc, p| [acc[0] + p.force_n[0], acc[1] + p.force_n[1], acc[2] + p.force_n[2]]);
        self.sim.set_base_force(force);
        self.sim.step(&self.applied)?;
        if let Some((p, q)) = self.pin {
            self.sim.pin_base(p, q);
        }
        self.tick += 1;
        Ok(())
    }

    /// Foot sites (virtual foot points F) in the base frame, FLU, origin at the base point B.
    pub fn feet_base_flu(&mut self) -> [[f64; 3]; 2] {
        self.sim.kinematics();
        Side::BOTH.map(|side| {
            let [x, y, z_down] = self.sim.foot_site_paper(side);
            [x, y, -z_down]
        })
    }

    pub fn summary(&self) -> Summary {
        Summary {
            ticks: self.tick,
            time_s: self.time_s(),
            state_hash: format!("{:016x}", self.sim.state_hash()),
            base_position_m: self.sim.base_position(),
            counters: self.counters,
            published: Published::default(),
            timing: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_commands_latency_counts_from_its_ticks_state_after_the_warm_up() {
        let t0 = Instant::now();
        let ms = |k: u64| t0 + Duration::from_millis(k);
        let mut l = CommandLatency::new(2);
        assert!(l.timing(0, 0).is_none(), "no command yet");
        for tick in 0..10 {
            l.published(tick, ms(10 * tick));
        }
        l.answered(1, 9, ms(11)); // in the warm-up: not counted, but the first command
        l.answered(5, 9, ms(53));
        l.answered(8, 9, ms(81));
        assert_eq!(l.histogram().count(), 2);
        assert_eq!(l.histogram().max_us(), 3000, "tick 5: published at 50 ms, answered at 53 ms");
        // A command for a tick not reached, or one whose publish instant is no longer kept.
        l.answered(12, 9, ms(90));
        l.published(9 + CommandLatency::KEPT, ms(100));
        l.answered(9, 9 + CommandLatency::KEPT, ms(101));
        assert_eq!(l.histogram().count(), 2);
        let timing = l.timing(101, 3).expect("commanded");
        assert_eq!(timing.latency_samples, 2);
        assert_eq!(timing.realtime_missed_ticks, 3);
    }
}
