//! # bridge — hardware ↔ canonical joints
//!
//! [`Bridge`] converts the drivers' motor-space state into canonical `/joint_states`, the
//! mounted IMU into the base frame (`/imu/data`), and the PD stage's canonical efforts into
//! `/hw/motor_command`, using the one conversion in `l04_math::hardware` that fake_hw uses the
//! other way round. Anything non-finite, malformed or stale is refused with a reason and is
//! never forwarded: a refused state or IMU sample stops the stream (downstream watchdogs
//! act), a refused command is dropped (the driver watchdog acts).

use l04_math::{ImuMount, MAX_GAIN_SCALE, MotorMap, PdGains, PdLimits};
use l04_msgs::builtin_interfaces::Time;
use l04_msgs::l04_msgs::{JointEfforts, MotorCommand, MotorState};
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_params::Params;
use l04_ros::convert::{fill_imu, imu_sample};
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub mod runtime;

/// How many recent states an effort message may answer (well beyond command_max_age_s at 1 kHz).
const RECENT: usize = 64;

/// `params/bridge.yaml`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeParams {
    pub imu_max_age_s: f64,
    pub command_max_age_s: f64,
    pub base_frame_id: String,
    /// SCHED_FIFO, CPU affinity, mlockall of the loop thread (default: none).
    #[serde(default)]
    pub realtime: l04_ros::RealtimeParams,
}

impl l04_params::NodeParams for BridgeParams {
    fn problems(&self, _: &l04_params::Params) -> Vec<l04_params::Problem> {
        let mut p = l04_params::Problems::default();
        // A NaN age limit would refuse nothing: a stale IMU would pass (fail closed instead).
        p.positive("imu_max_age_s", self.imu_max_age_s);
        p.positive("command_max_age_s", self.command_max_age_s);
        for (key, v) in [("imu_max_age_s", self.imu_max_age_s), ("command_max_age_s", self.command_max_age_s)] {
            p.require(v <= 1.0, key, format!("{v} s: an age limit above 1 s accepts data from another moment"));
        }
        p.require(!self.base_frame_id.is_empty(), "base_frame_id", "must name the base frame");
        p.0
    }
}

/// Why an input was not forwarded.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum Refusal {
    #[error("{stream}: {field} has {found} entries, the bus has {expected}")]
    Length { stream: &'static str, field: &'static str, found: usize, expected: usize },
    #[error("{stream}: {field}[{index}] is not finite")]
    NonFinite { stream: &'static str, field: &'static str, index: usize },
    #[error("hw/imu: non-finite value or non-unit orientation")]
    BadImu,
    #[error("{stream}: tick {tick} is older than tick {latest} already forwarded")]
    OutOfOrder { stream: &'static str, tick: u64, latest: u64 },
    #[error("{stream}: {age_s:.4} s older than the latest motor state (limit {limit_s} s)")]
    Stale { stream: &'static str, age_s: f64, limit_s: f64 },
    #[error("joint_efforts: {field}[{index}] = {value} is outside [0, {max}] ({MAX_GAIN_SCALE} × robot.yaml's gain)")]
    Gain { field: &'static str, index: usize, value: f64, max: f64 },
    #[error("joint_efforts: a driver setpoint, but hardware.yaml says the drivers take efforts only (driver_pd: false)")]
    SetpointToEffortDrivers,
    #[error("joint_efforts: efforts only, but hardware.yaml says the drivers close the PD loop (driver_pd: true)")]
    EffortsToPdDrivers,
    #[error("joint_efforts: no motor state has been received yet")]
    NoState,
    #[error("joint_efforts: the stamp matches none of the recent motor states (latest tick {latest})")]
    UnknownStamp { latest: u64 },
}

/// Counters for `/diagnostics`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BridgeCounters {
    pub states: u64,
    pub imus: u64,
    pub commands: u64,
    pub refused_states: u64,
    pub refused_imus: u64,
    pub refused_commands: u64,
    pub clamped_efforts: u64,
    /// Setpoint positions pulled into the joint's range.
    pub clamped_positions: u64,
}

pub struct Bridge {
    map: MotorMap,
    mount: ImuMount,
    names: Vec<String>,
    effort_max: Vec<f64>,
    /// Each joint's position range and robot.yaml gains (a driver setpoint's bounds).
    limits: Vec<PdLimits>,
    gains: Vec<PdGains>,
    driver_pd: bool,
    params: BridgeParams,
    latest_state: Option<(u64, f64)>,
    /// (stamp, hardware tick) of the latest states: efforts name the state they answer by its
    /// stamp (the canonical topics are standard JointState, which has no tick).
    recent: [(Time, u64); RECENT],
    scratch: Vec<f64>,
    /// A driver setpoint's clamped position, kp and kd (canonical order).
    setpoint: [Vec<f64>; 3],
    pub counters: BridgeCounters,
}

fn check_finite(stream: &'static str, field: &'static str, values: &[f64], expected: usize) -> Result<(), Refusal> {
    if values.len() != expected {
        return Err(Refusal::Length { stream, field, found: values.len(), expected });
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Refusal::NonFinite { stream, field, index }),
        None => Ok(()),
    }
}

/// Each setpoint gain within `[0, max]` (its joint's bound).
fn check_gains(field: &'static str, values: &[f64], max: impl Iterator<Item = f64>) -> Result<(), Refusal> {
    match values.iter().zip(max).enumerate().find(|(_, (v, max))| !(0.0..=*max).contains(*v)) {
        Some((index, (&value, max))) => Err(Refusal::Gain { field, index, value, max }),
        None => Ok(()),
    }
}

impl Bridge {
    pub fn new(params: &Params, cfg: BridgeParams) -> Self {
        let robot = &params.robot;
        let n = robot.joints().len();
        Self {
            map: params.hardware.motor_map().clone(),
            mount: *params.hardware.imu_mount(),
            names: robot.joints().iter().map(|j| j.name.clone()).collect(),
            effort_max: robot.joints().iter().map(|j| j.effort_max).collect(),
            limits: robot.joints().iter().map(|j| j.pd_limits()).collect(),
            gains: robot.joints().iter().map(|j| j.gains).collect(),
            driver_pd: params.hardware.params.driver_pd,
            params: cfg,
            latest_state: None,
            recent: [(Time { sec: -1, nanosec: 0 }, 0); RECENT],
            scratch: vec![0.0; n],
            setpoint: [vec![0.0; n], vec![0.0; n], vec![0.0; n]],
            counters: BridgeCounters::default(),
        }
    }

    /// The canonical joint names, in order (for the `/joint_states` message).
    pub fn joint_names(&self) -> &[String] {
        &self.names
    }

    /// The tick and stamp of the latest forwarded motor state.
    pub fn latest_state(&self) -> Option<(u64, f64)> {
        self.latest_state
    }

    /// `hw/motor_state` → `joint_states` (header stamp copied, names from robot.yaml).
    pub fn on_motor_state(&mut self, msg: &MotorState, out: &mut JointState) -> Result<(), Refusal> {
        let result = self.convert_state(msg, out);
        match result {
            Ok(()) => self.counters.states += 1,
            Err(_) => self.counters.refused_states += 1,
        }
        result
    }

    fn convert_state(&mut self, msg: &MotorState, out: &mut JointState) -> Result<(), Refusal> {
        let n = self.map.len();
        check_finite("hw/motor_state", "position", &msg.position, n)?;
        check_finite("hw/motor_state", "velocity", &msg.velocity, n)?;
        check_finite("hw/motor_state", "effort", &msg.effort, n)?;
        if let Some((latest, _)) = self.latest_state {
            // The same tick again is a re-offer (lockstep start-up); an older one is a reorder.
            if msg.tick < latest {
                return Err(Refusal::OutOfOrder { stream: "hw/motor_state", tick: msg.tick, latest });
            }
        }
        if out.name.len() != n {
            out.name = self.names.clone();
        }
        out.position.resize(n, 0.0);
        out.velocity.resize(n, 0.0);
        out.effort.resize(n, 0.0);
        self.map.to_joints((&msg.position, &msg.velocity, &msg.effort), (&mut out.position, &mut out.velocity, &mut out.effort)).expect("lengths checked");
        out.header.stamp = msg.header.stamp;
        self.latest_state = Some((msg.tick, msg.header.stamp.as_secs_f64()));
        self.recent[(msg.tick % RECENT as u64) as usize] = (msg.header.stamp, msg.tick);
        Ok(())
    }

    /// `hw/imu` → `imu/data`: the mounting rotation undone, refused if non-finite or stale.
    pub fn on_imu(&mut self, msg: &Imu, out: &mut Imu) -> Result<(), Refusal> {
        let result = self.convert_imu(msg, out);
        match result {
            Ok(()) => self.counters.imus += 1,
            Err(_) => self.counters.refused_imus += 1,
        }
        result
    }

    fn convert_imu(&mut self, msg: &Imu, out: &mut Imu) -> Result<(), Refusal> {
        let raw = imu_sample(msg).ok_or(Refusal::BadImu)?;
        self.check_age("hw/imu", msg.header.stamp.as_secs_f64(), self.params.imu_max_age_s)?;
        let base = self.mount.to_base(&raw);
        out.header.stamp = msg.header.stamp;
        if out.header.frame_id != self.params.base_frame_id {
            out.header.frame_id = self.params.base_frame_id.clone();
        }
        fill_imu(out, &base);
        // Copied unrotated: drivers send isotropic or "unknown" (−1) covariances, which the
        // mounting rotation leaves unchanged. An anisotropic one would need R·Σ·Rᵀ.
        out.orientation_covariance = msg.orientation_covariance;
        out.angular_velocity_covariance = msg.angular_velocity_covariance;
        out.linear_acceleration_covariance = msg.linear_acceleration_covariance;
        Ok(())
    }

    fn check_age(&self, stream: &'static str, stamp_s: f64, limit_s: f64) -> Result<(), Refusal> {
        if let Some((_, latest)) = self.latest_state {
            let age_s = latest - stamp_s;
            if age_s > limit_s {
                return Err(Refusal::Stale { stream, age_s, limit_s });
            }
        }
        Ok(())
    }

    /// `joint_efforts` → `hw/motor_command`, refused if non-finite or stale, efforts clamped
    /// to the effort limits of robot.yaml (a second line of defence behind the PD stage's
    /// clamp). A driver setpoint (hardware.yaml `driver_pd`) is refused if its gains are
    /// negative or beyond MAX_GAIN_SCALE × robot.yaml's; its positions are clamped to the
    /// joint ranges. The command's form must be the one the drivers take.
    pub fn on_efforts(&mut self, msg: &JointEfforts, out: &mut MotorCommand) -> Result<(), Refusal> {
        let result = self.convert_efforts(msg, out);
        match result {
            Ok(()) => self.counters.commands += 1,
            Err(_) => self.counters.refused_commands += 1,
        }
        result
    }

    fn convert_efforts(&mut self, msg: &JointEfforts, out: &mut MotorCommand) -> Result<(), Refusal> {
        let n = self.map.len();
        check_finite("joint_efforts", "effort", &msg.effort, n)?;
        let setpoint = msg.has_setpoint();
        match (setpoint, self.driver_pd) {
            (true, false) => return Err(Refusal::SetpointToEffortDrivers),
            (false, true) => return Err(Refusal::EffortsToPdDrivers),
            _ => {}
        }
        if setpoint {
            check_finite("joint_efforts", "position", &msg.position, n)?;
            check_finite("joint_efforts", "kp", &msg.kp, n)?;
            check_finite("joint_efforts", "kd", &msg.kd, n)?;
            check_gains("kp", &msg.kp, self.gains.iter().map(|g| MAX_GAIN_SCALE * g.kp))?;
            check_gains("kd", &msg.kd, self.gains.iter().map(|g| MAX_GAIN_SCALE * g.kd))?;
        }
        let Some((latest, _)) = self.latest_state else {
            return Err(Refusal::NoState);
        };
        self.check_age("joint_efforts", msg.header.stamp.as_secs_f64(), self.params.command_max_age_s)?;
        let Some(&(_, hw_tick)) = self.recent.iter().find(|(stamp, _)| *stamp == msg.header.stamp) else {
            return Err(Refusal::UnknownStamp { latest });
        };
        for ((s, &e), &max) in self.scratch.iter_mut().zip(&msg.effort).zip(&self.effort_max) {
            *s = e.clamp(-max, max);
            self.counters.clamped_efforts += u64::from(*s != e);
        }
        out.effort.resize(n, 0.0);
        if setpoint {
            let [position, kp, kd] = &mut self.setpoint;
            for (i, (p, &want)) in position.iter_mut().zip(&msg.position).enumerate() {
                let (clamped, _) = self.limits[i].position.clamp(want);
                self.counters.clamped_positions += u64::from(clamped != want);
                *p = clamped;
            }
            kp.copy_from_slice(&msg.kp);
            kd.copy_from_slice(&msg.kd);
            for v in [&mut out.position, &mut out.kp, &mut out.kd] {
                v.resize(n, 0.0);
            }
            self.map
                .setpoints_to_motors((&self.scratch, position, kp, kd), (&mut out.effort, &mut out.position, &mut out.kp, &mut out.kd))
                .expect("lengths checked");
        } else {
            for v in [&mut out.position, &mut out.kp, &mut out.kd] {
                v.clear();
            }
            self.map.efforts_to_motors(&self.scratch, &mut out.effort).expect("lengths checked");
        }
        out.tick = hw_tick;
        out.header.stamp = msg.header.stamp;
        Ok(())
    }
}
