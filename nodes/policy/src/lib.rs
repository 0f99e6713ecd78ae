//! # policy — the exported policy at 40 Hz on the gait clock
//!
//! [`PolicyNode`] turns one policy step's inputs (the gait state of step T, the joint state
//! and IMU sample of the same tick, the smoothed velocity command) into the observation of
//! params/policy.yaml, runs the ONNX model and maps its output to the residual foot
//! placement, stamped with the gait tick it answers, with the command it observed (gait adds
//! the prior's command terms for it: the prior is gait's). Stale or non-finite inputs or
//! outputs publish nothing (gait then holds feedforward + the last residual, pd falls back
//! later).

use l04_math::{ACTION_SIZE, ImuSample, LowerBodyJoints, ObservationBuilder, ObservationInputs, roll_pitch};
use l04_msgs::geometry_msgs::Twist;
use l04_msgs::l04_msgs::{GaitState, PolicyAction};
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_params::{Params, Policy};
use l04_policy::{ContractStatus, Mlp};
use std::collections::VecDeque;
use thiserror::Error;

pub mod replay;

const N: usize = LowerBodyJoints::COUNT;

/// Why a step published nothing.
#[derive(Debug, Error)]
pub enum Skip {
    #[error("{what} is {age_s:.4} s older than the policy step (limit {limit_s} s)")]
    Stale { what: &'static str, age_s: f64, limit_s: f64 },
    #[error("no {0} yet")]
    Missing(&'static str),
    #[error("joint state has {found} joints, robot.yaml has {expected}")]
    JointCount { found: usize, expected: usize },
    #[error("observation: {0}")]
    Observation(#[from] l04_math::ObservationError),
    #[error("inference: {0}")]
    Inference(#[from] l04_policy::PolicyError),
    #[error("the network output {index} is not finite")]
    NonFiniteAction { index: usize },
}

/// Why the model could not be used.
#[derive(Debug, Error)]
pub enum LoadError {
    #[error("{path}: {source}")]
    Model { path: std::path::PathBuf, source: l04_policy::PolicyError },
    #[error("{path}: {source}")]
    Contract { path: std::path::PathBuf, source: l04_policy::ContractError },
}

/// Loads policy.yaml's `model_file` and checks its contract against params/ (the first
/// difference named), as the node does before it starts and the offline replay before it runs.
pub fn load_checked(params: &Params, policy: &Policy) -> Result<(Mlp, ContractStatus), LoadError> {
    let path = &policy.params.model_file;
    let mlp = Mlp::load(path).map_err(|source| LoadError::Model { path: path.clone(), source })?;
    let contract = policy.contract(&params.robot, &params.gait, &params.hardware);
    let status = l04_policy::contract::check(&mlp, &contract, policy.observation.size(), ACTION_SIZE)
        .map_err(|source| LoadError::Contract { path: path.clone(), source })?;
    Ok((mlp, status))
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PolicyCounters {
    pub steps: u64,
    pub published: u64,
    /// Steps refused with inputs at hand (stale, malformed, a non-finite output): a fault.
    pub skipped: u64,
    /// Steps before the first joint state or IMU sample arrived: the node is starting (its
    /// subscriptions may match after gait's first state), not failing.
    pub awaiting_inputs: u64,
    pub refused_commands: u64,
}

/// One IMU sample in the base frame with its stamp.
#[derive(Clone, Copy, Debug)]
pub struct StampedImu {
    pub stamp_s: f64,
    pub sample: ImuSample,
}

/// The recent joint states and IMU samples a policy step picks its inputs from: its own
/// (stamped with the gait state's stamp: bridge publishes them with the stamp gait computed
/// the step from), else the newest. Keeping only the newest would hand a step the next
/// tick's sample whenever the hardware ticked again before the step ran (found by
/// `l04 bag replay-policy`); the trainer observes the step's own tick.
#[derive(Clone, Debug, Default)]
pub struct RecentInputs {
    joints: VecDeque<(f64, JointState)>,
    imus: VecDeque<StampedImu>,
}

/// Samples kept per input: the 1 kHz samples of the few ms a step waits at most.
const KEEP_SAMPLES: usize = 64;

impl RecentInputs {
    pub fn push_joint_state(&mut self, js: JointState) {
        push_bounded(&mut self.joints, (js.header.stamp.as_secs_f64(), js));
    }

    /// False (and nothing kept) for an orientation that cannot be normalised.
    pub fn push_imu(&mut self, imu: &Imu) -> bool {
        let Some(sample) = l04_ros::convert::imu_sample(imu) else { return false };
        push_bounded(&mut self.imus, StampedImu { stamp_s: imu.header.stamp.as_secs_f64(), sample });
        true
    }

    /// Both inputs have reached the step stamped `stamp_s`.
    pub fn ready(&self, stamp_s: f64) -> bool {
        self.joints.back().is_some_and(|j| j.0 >= stamp_s) && self.imus.back().is_some_and(|i| i.stamp_s >= stamp_s)
    }

    /// The step's joint state `(stamp, q, q̇)` and IMU sample.
    pub fn for_step(&self, stamp_s: f64) -> (Option<(f64, &[f64], &[f64])>, Option<&StampedImu>) {
        let joint = own_or_newest(&self.joints, stamp_s, |j| j.0).map(|(s, j)| (*s, j.position.as_slice(), j.velocity.as_slice()));
        (joint, own_or_newest(&self.imus, stamp_s, |i| i.stamp_s))
    }
}

fn push_bounded<T>(queue: &mut VecDeque<T>, item: T) {
    if queue.len() == KEEP_SAMPLES {
        queue.pop_front();
    }
    queue.push_back(item);
}

/// The sample stamped `stamp_s`, else the newest one.
fn own_or_newest<T>(queue: &VecDeque<T>, stamp_s: f64, stamp: impl Fn(&T) -> f64) -> Option<&T> {
    queue.iter().rev().find(|x| stamp(x) == stamp_s).or_else(|| queue.back())
}

/// One policy step's observation and its action mapping, exactly as params/policy.yaml
/// says: the deployed [`PolicyNode`] and the trainer (`l04_train`) both use this type, so
/// the observation the policy learns on is the one it sees on the robot, bit for bit.
#[derive(Clone, Debug)]
pub struct Observer {
    builder: ObservationBuilder,
    policy: Policy,
    lower_indices: [usize; N],
    /// Where each [`l04_math::LowerJoint::ALL`] joint sits in GaitState.feedforward_joints
    /// (which lists the lower body in canonical order).
    ff_slot: [usize; N],
    joints: usize,
    obs: Vec<f64>,
    last_raw: [f64; ACTION_SIZE],
    /// The smoothed `/cmd_vel`: what the robot is asked, what the observation holds and the
    /// trainer's reward target.
    command: [f64; 3],
    target: [f64; 3],
    last_command_s: Option<f64>,
    last_step_s: Option<f64>,
    /// pd is stopping: the command target is zero and `/cmd_vel` is not taken until pd walks.
    stopping: bool,
    pub refused_commands: u64,
}

impl Observer {
    pub fn new(params: &Params, policy: Policy) -> Self {
        let lower_indices = *params.robot.lower_indices();
        let sorted = params.robot.lower_canonical_order();
        let ff_slot = lower_indices.map(|i| sorted.iter().position(|&s| s == i).expect("same set"));
        let n = policy.observation.size();
        Self {
            builder: ObservationBuilder::new(policy.observation.clone()),
            policy,
            lower_indices,
            ff_slot,
            joints: params.robot.joints().len(),
            obs: vec![0.0; n],
            last_raw: [0.0; ACTION_SIZE],
            command: [0.0; 3],
            target: [0.0; 3],
            last_command_s: None,
            last_step_s: None,
            stopping: false,
            refused_commands: 0,
        }
    }

    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    /// The smoothed velocity command: what the robot is asked to do.
    pub fn command(&self) -> [f64; 3] {
        self.command
    }

    /// Episode start (pd entered walk): history and last action from the current values.
    pub fn reset(&mut self) {
        self.builder.reset();
        self.last_raw = [0.0; ACTION_SIZE];
    }

    /// pd's mode (`/l04/mode`): while it stops the robot the command winds down to zero at
    /// `cmd_vel.max_accel` and no `/cmd_vel` is taken; after a stop, a fault or an e-stop the
    /// robot stays asked to stand still until a new command comes (the next walk does not
    /// resume the old one).
    pub fn on_mode(&mut self, mode: u8) {
        use l04_msgs::l04_msgs::ControlMode;
        // A catch (pushed while standing) steps in place, whatever /cmd_vel says.
        self.stopping = matches!(mode, ControlMode::STOPPING | ControlMode::CATCH);
        if matches!(mode, ControlMode::STOPPING | ControlMode::CATCH | ControlMode::DAMPING | ControlMode::ESTOP) {
            self.target = [0.0; 3];
        }
    }

    /// A velocity command `[vx, vy, wz]` received at `now_s` (hardware time): clamped to the
    /// limits; a non-finite one is refused and the previous target kept. Ignored (true: not a
    /// refusal) while pd stops the robot.
    pub fn set_command(&mut self, v: [f64; 3], now_s: f64) -> bool {
        let Some(target) = l04_math::clamp_velocity_command(v, self.policy.params.cmd_vel.min, self.policy.params.cmd_vel.max) else {
            self.refused_commands += 1;
            return false;
        };
        if self.stopping {
            return true;
        }
        self.target = target;
        self.last_command_s = Some(now_s);
        true
    }

    /// Holds `command` as the smoothed command from `now_s` on (target and value alike): the
    /// offline replay gives each step the command its recorded action says it used.
    pub fn hold_command(&mut self, command: [f64; 3], now_s: f64) {
        self.command = command;
        self.target = command;
        self.last_command_s = Some(now_s);
    }

    /// Step T's observation from its gait state, the joint state `(stamp, q, q̇)` (canonical
    /// order) and the base-frame IMU sample; stale or malformed inputs are refused.
    pub fn observe(&mut self, gait: &GaitState, joint: Option<(f64, &[f64], &[f64])>, imu: Option<&StampedImu>) -> Result<&[f64], Skip> {
        let now = gait.header.stamp.as_secs_f64();
        let limit_s = self.policy.params.sensor_max_age_s;
        let (js_s, q, qd) = joint.ok_or(Skip::Missing("joint state"))?;
        let imu = imu.ok_or(Skip::Missing("IMU sample"))?;
        for (what, stamp) in [("joint state", js_s), ("IMU sample", imu.stamp_s)] {
            let age_s = now - stamp;
            if age_s >= limit_s {
                return Err(Skip::Stale { what, age_s, limit_s });
            }
        }
        if q.len() != self.joints || qd.len() != self.joints || gait.feedforward_joints.len() != N {
            return Err(Skip::JointCount { found: q.len().min(qd.len()), expected: self.joints });
        }
        self.advance_command(now);
        let w = imu.sample.angular_velocity_radps;
        let ff: [f64; N] = std::array::from_fn(|k| gait.feedforward_joints[self.ff_slot[k]]);
        let q_lower: [f64; N] = self.lower_indices.map(|i| q[i]);
        let qd_lower: [f64; N] = self.lower_indices.map(|i| qd[i]);
        let (roll, pitch) = roll_pitch(&imu.sample.orientation);
        let inputs = ObservationInputs {
            feedforward_joints: &ff,
            roll_pitch_rad: [roll, pitch],
            angular_velocity_radps: [w.x, w.y, w.z],
            joint_positions: &q_lower,
            joint_velocities: &qd_lower,
            phase: gait.phase,
            last_action: &self.last_raw,
            command: self.command,
        };
        self.builder.build(&inputs, &mut self.obs)?;
        Ok(&self.obs)
    }

    /// The network's raw output for the last observation → the residual foot placement
    /// (`clip(scale · raw)`: PolicyAction's `action`; gait adds the prior's command terms for
    /// [`command`](Self::command)); a non-finite output is refused and not remembered.
    pub fn act(&mut self, raw: &[f64; ACTION_SIZE]) -> Result<[f64; ACTION_SIZE], Skip> {
        if let Some(index) = raw.iter().position(|v| !v.is_finite()) {
            return Err(Skip::NonFiniteAction { index });
        }
        self.last_raw = *raw;
        let a = &self.policy.params.action;
        Ok(l04_math::observation::action_residual(raw, &a.scale, &a.clip))
    }

    /// The command moves toward its target at most `max_accel · dt` per step; an unrenewed
    /// command is zeroed after `timeout_s` (if set).
    fn advance_command(&mut self, now: f64) {
        let dt = self.last_step_s.map_or(0.0, |t| (now - t).clamp(0.0, 0.1));
        self.last_step_s = Some(now);
        let cmd = &self.policy.params.cmd_vel;
        if cmd.timeout_s > 0.0 && self.last_command_s.is_some_and(|t| now - t > cmd.timeout_s) {
            self.target = [0.0; 3];
        }
        for k in 0..3 {
            let step = cmd.max_accel[k] * dt;
            self.command[k] += (self.target[k] - self.command[k]).clamp(-step, step);
        }
    }
}

pub struct PolicyNode {
    mlp: Mlp,
    observer: Observer,
    raw: [f64; ACTION_SIZE],
    /// The last step's gait mode: the episode starts at the first stepping step.
    last_gait_mode: Option<u8>,
    pub counters: PolicyCounters,
}

impl PolicyNode {
    pub fn new(params: &Params, policy: Policy, mlp: Mlp) -> Self {
        Self { mlp, observer: Observer::new(params, policy), raw: [0.0; ACTION_SIZE], last_gait_mode: None, counters: PolicyCounters::default() }
    }

    pub fn policy(&self) -> &Policy {
        self.observer.policy()
    }

    /// The smoothed velocity command: what the robot is asked to do.
    pub fn command(&self) -> [f64; 3] {
        self.observer.command()
    }

    /// Episode start (pd entered walk): history and last action from the current values.
    pub fn reset(&mut self) {
        self.observer.reset();
    }

    /// The offline replay: the step stamped `now_s` uses `command` (its recorded one).
    pub fn hold_command(&mut self, command: [f64; 3], now_s: f64) {
        self.observer.hold_command(command, now_s);
    }

    /// pd's mode: see [`Observer::on_mode`].
    pub fn on_mode(&mut self, mode: u8) {
        self.observer.on_mode(mode);
    }

    /// A `/cmd_vel` message received at `now_s` (hardware time): clamped to the limits; a
    /// non-finite one is refused and the previous target kept.
    pub fn set_command(&mut self, twist: &Twist, now_s: f64) -> bool {
        let ok = self.observer.set_command([twist.linear.x, twist.linear.y, twist.angular.z], now_s);
        self.counters.refused_commands = self.observer.refused_commands;
        ok
    }

    /// One policy step. `gait` is step T's state, `joint` the joint state (canonical order)
    /// with its stamp, `imu` the latest base-frame IMU sample.
    pub fn step(&mut self, gait: &GaitState, joint: Option<(f64, &[f64], &[f64])>, imu: Option<&StampedImu>) -> Result<PolicyAction, Skip> {
        self.counters.steps += 1;
        let result = self.try_step(gait, joint, imu);
        match &result {
            Ok(_) => self.counters.published += 1,
            Err(Skip::Missing(_)) => self.counters.awaiting_inputs += 1,
            Err(_) => self.counters.skipped += 1,
        }
        result
    }

    fn try_step(&mut self, gait: &GaitState, joint: Option<(f64, &[f64], &[f64])>, imu: Option<&StampedImu>) -> Result<PolicyAction, Skip> {
        // The episode starts where the trainer's does: at the first stepping step, with a
        // fresh history. Keyed on the gait state itself, so a run and its replay agree.
        let starts = gait.mode != GaitState::STANDING && self.last_gait_mode.is_none_or(|m| m == GaitState::STANDING);
        self.last_gait_mode = Some(gait.mode);
        if starts {
            self.observer.reset();
        }
        let obs = self.observer.observe(gait, joint, imu)?;
        self.mlp.run_f64(obs, &mut self.raw)?;
        let action = self.observer.act(&self.raw)?;
        Ok(PolicyAction { header: gait.header.clone(), gait_tick: gait.tick, action, command: self.observer.command() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use l04_msgs::builtin_interfaces::Time;

    fn js(ms: u32, q0: f64) -> JointState {
        let mut j = JointState::default();
        j.header.stamp = Time { sec: 0, nanosec: ms * 1_000_000 };
        j.position = vec![q0];
        j.velocity = vec![0.0];
        j
    }

    #[test]
    fn a_step_takes_its_own_samples_else_the_newest() {
        let mut inputs = RecentInputs::default();
        for ms in 1..=3 {
            inputs.push_joint_state(js(ms, f64::from(ms)));
        }
        let own = |i: &RecentInputs, s: f64| i.for_step(s).0.map(|(_, q, _)| q[0]);
        assert_eq!(own(&inputs, 0.002), Some(2.0), "tick 3 arrived before the step of tick 2 ran");
        assert_eq!(own(&inputs, 0.0025), Some(3.0));
        assert!(inputs.for_step(0.002).1.is_none() && !inputs.ready(0.002), "no IMU yet");
        for ms in 0..(KEEP_SAMPLES as u32 + 5) {
            inputs.push_joint_state(js(10 + ms, 0.0));
        }
        assert_eq!(inputs.joints.len(), KEEP_SAMPLES);
    }
}
