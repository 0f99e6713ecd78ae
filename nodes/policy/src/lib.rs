//! # policy — the exported policy at 40 Hz on the gait clock
//!
//! [`PolicyNode`] turns one policy step's inputs (the gait state of step T, the joint state
//! and IMU sample of the same tick, the smoothed velocity command) into the observation of
//! params/policy.yaml, runs the ONNX model and maps its output to the residual foot
//! placement, stamped with the gait tick it answers. Stale or non-finite inputs or outputs
//! publish nothing (gait then holds feedforward + the last residual, pd falls back later).

use l04_math::{ACTION_SIZE, ImuSample, LowerBodyJoints, ObservationBuilder, ObservationInputs, roll_pitch};
use l04_msgs::geometry_msgs::Twist;
use l04_msgs::l04_msgs::{GaitState, PolicyAction};
use l04_params::{Params, Policy};
use l04_policy::Mlp;
use thiserror::Error;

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

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PolicyCounters {
    pub steps: u64,
    pub published: u64,
    pub skipped: u64,
    pub refused_commands: u64,
}

/// One IMU sample in the base frame with its stamp.
#[derive(Clone, Copy, Debug)]
pub struct StampedImu {
    pub stamp_s: f64,
    pub sample: ImuSample,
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
    command: [f64; 3],
    target: [f64; 3],
    last_command_s: Option<f64>,
    last_step_s: Option<f64>,
    /// The prior's shape (the command's stride is added in [`act`](Self::act)).
    feedforward: l04_math::FeedforwardParams,
    foot_lever_m: f64,
    /// The observed step's phase while stepping (None standing: no stride).
    stepping_phase: Option<f64>,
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
            feedforward: *params.gait.feedforward(),
            foot_lever_m: params.robot.leg_model().geometry().foot_lateral_offset_m(),
            stepping_phase: None,
            refused_commands: 0,
        }
    }

    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    /// The smoothed command the next observation uses.
    pub fn command(&self) -> [f64; 3] {
        self.command
    }

    /// Episode start (pd entered walk): history and last action from the current values.
    pub fn reset(&mut self) {
        self.builder.reset();
        self.last_raw = [0.0; ACTION_SIZE];
    }

    /// A velocity command `[vx, vy, wz]` received at `now_s` (hardware time): clamped to the
    /// limits; a non-finite one is refused and the previous target kept.
    pub fn set_command(&mut self, v: [f64; 3], now_s: f64) -> bool {
        let Some(target) = l04_math::clamp_velocity_command(v, self.policy.params.cmd_vel.max) else {
            self.refused_commands += 1;
            return false;
        };
        self.target = target;
        self.last_command_s = Some(now_s);
        true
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
        self.stepping_phase = (gait.mode != GaitState::STANDING).then_some(gait.phase);
        let ff: [f64; N] = std::array::from_fn(|k| gait.feedforward_joints[self.ff_slot[k]]);
        let q_lower: [f64; N] = self.lower_indices.map(|i| q[i]);
        let qd_lower: [f64; N] = self.lower_indices.map(|i| qd[i]);
        let (roll, pitch) = roll_pitch(&imu.sample.orientation);
        let w = imu.sample.angular_velocity_radps;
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
    /// (`clip(scale · raw)`) plus the command's stride at the observed phase (gait.yaml's
    /// `stride_gain`); a non-finite output is refused and not remembered.
    pub fn act(&mut self, raw: &[f64; ACTION_SIZE]) -> Result<[f64; ACTION_SIZE], Skip> {
        if let Some(index) = raw.iter().position(|v| !v.is_finite()) {
            return Err(Skip::NonFiniteAction { index });
        }
        self.last_raw = *raw;
        let a = &self.policy.params.action;
        let mut residual = l04_math::observation::action_residual(raw, &a.scale, &a.clip);
        if let Some(phase) = self.stepping_phase {
            let [vx, _, wz] = self.command;
            let stride = self.feedforward.stride_at(phase, vx, wz, self.foot_lever_m);
            residual[0] += stride.left;
            residual[1] += stride.right;
        }
        Ok(residual)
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
    pub counters: PolicyCounters,
}

impl PolicyNode {
    pub fn new(params: &Params, policy: Policy, mlp: Mlp) -> Self {
        Self { mlp, observer: Observer::new(params, policy), raw: [0.0; ACTION_SIZE], counters: PolicyCounters::default() }
    }

    pub fn policy(&self) -> &Policy {
        self.observer.policy()
    }

    /// The smoothed command the next observation uses.
    pub fn command(&self) -> [f64; 3] {
        self.observer.command()
    }

    /// Episode start (pd entered walk): history and last action from the current values.
    pub fn reset(&mut self) {
        self.observer.reset();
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
            Err(_) => self.counters.skipped += 1,
        }
        result
    }

    fn try_step(&mut self, gait: &GaitState, joint: Option<(f64, &[f64], &[f64])>, imu: Option<&StampedImu>) -> Result<PolicyAction, Skip> {
        let obs = self.observer.observe(gait, joint, imu)?;
        self.mlp.run_f64(obs, &mut self.raw)?;
        let action = self.observer.act(&self.raw)?;
        Ok(PolicyAction { header: gait.header.clone(), gait_tick: gait.tick, action })
    }
}
