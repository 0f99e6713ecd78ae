//! gait's standby copy of the policy.
//!
//! A policy node that dies mid-walk (a crash, an OOM kill, a starved CPU, a lost link)
//! leaves gait with the prior alone, and the prior cannot catch a body moving at 0.3 m/s
//! (the benchmark's `policy lost` group). The standby is the same [`PolicyNode`] with the
//! same model, run by gait on every policy step from the inputs gait has anyway (its gait
//! state, the joint state it ticked on, the IMU, `/cmd_vel`, pd's mode). While the policy
//! answers, the standby's action is only compared with it; when the policy does not answer,
//! gait applies the standby's, and pd's policy timeout then stops the robot as a stand does:
//! the command winds down, the policy steps on, the feet come down at double support.
//!
//! It runs on every step, not only after a miss, so its observation (last action, command
//! smoothing, turn latch, episode start) is the one the policy node builds.

use std::path::{Path, PathBuf};

use l04_math::ACTION_SIZE;
use l04_msgs::geometry_msgs::Twist;
use l04_msgs::l04_msgs::{GaitState, PolicyAction};
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_params::Params;
use l04_policy_node::{LoadError, PolicyNode, RecentInputs, Skip};
use l04_ros::Refill;
use thiserror::Error;

/// Why the standby could not be set up.
#[derive(Debug, Error)]
pub enum StandbyError {
    #[error("standby: {0}")]
    Params(#[from] l04_params::ParamsError),
    #[error("standby: {0}")]
    Load(#[from] LoadError),
}

pub struct Standby {
    node: PolicyNode,
    /// The latest policy step (its gait state and joint state), and whether it is unanswered.
    step: Option<GaitState>,
    pending: bool,
    joint: JointState,
    /// The recent IMU samples, kept and picked as the policy node does (its own, else the newest).
    imus: RecentInputs,
    /// Stamp of the latest step (the time `/cmd_vel` is taken at, as the policy node does).
    last_step_s: f64,
    /// The standby's answer to the latest answered step.
    last_answer: Option<PolicyAction>,
    /// Largest |policy − standby| over the actions compared since the last [`take_difference`](Self::take_difference).
    difference: f64,
}

impl Standby {
    pub fn new(node: PolicyNode) -> Self {
        Self {
            node,
            step: None,
            pending: false,
            joint: JointState::default(),
            imus: RecentInputs::default(),
            last_step_s: 0.0,
            last_answer: None,
            difference: 0.0,
        }
    }

    /// policy.yaml of `params_dir` with `model_file` (empty: policy.yaml's), its contract
    /// checked against params/ as the policy node checks it.
    pub fn load(params_dir: &Path, params: &Params, model_file: &str) -> Result<Self, StandbyError> {
        let mut policy = l04_params::load_policy(params_dir, &params.robot)?;
        if !model_file.is_empty() {
            policy.params.model_file = PathBuf::from(model_file);
        }
        let (mlp, _) = l04_policy_node::load_checked(params, &policy)?;
        Ok(Self::new(PolicyNode::new(params, policy, mlp)))
    }

    /// The standby gait_node.yaml asks for: with `standby` and `expect_policy` (no policy
    /// node, nothing to stand in for), loaded from `params_dir` ([`load`](Self::load)).
    pub fn configured(params_dir: &Path, params: &Params, cfg: &crate::GaitNodeParams) -> Result<Option<Self>, StandbyError> {
        if !(cfg.standby && cfg.expect_policy) {
            return Ok(None);
        }
        let standby = Self::load(params_dir, params, &cfg.standby_model_file)?;
        tracing::info!("standby policy: {}", standby.model_file().display());
        Ok(Some(standby))
    }

    pub fn model_file(&self) -> &Path {
        &self.node.policy().params.model_file
    }

    /// pd's mode, as the policy node takes it (a stop winds the command down).
    pub fn on_mode(&mut self, mode: u8) {
        self.node.on_mode(mode);
    }

    /// A `/cmd_vel` message; false for a refused (non-finite) one.
    pub fn set_command(&mut self, twist: &Twist) -> bool {
        self.node.set_command(twist, self.last_step_s)
    }

    pub fn push_imu(&mut self, imu: &Imu) {
        self.imus.push_imu(imu);
    }

    /// A policy step: gait's state of it and the joint state gait computed it from (copied
    /// into kept buffers: no allocation once warm).
    pub fn note_step(&mut self, gait: &GaitState, joint: &JointState) {
        // `Refill`, not `clone_from`: a derived `clone_from` allocates afresh.
        match &mut self.step {
            Some(s) => s.refill(gait),
            None => self.step = Some(gait.clone()),
        }
        self.joint.refill(joint);
        self.pending = true;
        self.last_step_s = gait.header.stamp.as_secs_f64();
    }

    /// The standby's answer to the noted step (once per step: None after that), from the
    /// step's own IMU sample, else the newest.
    pub fn answer(&mut self) -> Option<Result<&PolicyAction, Skip>> {
        if !std::mem::take(&mut self.pending) {
            return None;
        }
        let gait = self.step.as_ref()?;
        let stamp_s = gait.header.stamp.as_secs_f64();
        let imu = self.imus.for_step(stamp_s).1.copied();
        let js = &self.joint;
        let joint = Some((js.header.stamp.as_secs_f64(), js.position.as_slice(), js.velocity.as_slice()));
        Some(match self.node.step(gait, joint, imu.as_ref()) {
            Ok(action) => Ok(&*self.last_answer.insert(action)),
            Err(skip) => {
                self.last_answer = None;
                Err(skip)
            }
        })
    }

    /// The policy node's answer to a step: compared with the standby's own for it (the same
    /// model on the same inputs agrees to rounding; a `/cmd_vel` taken a step apart by the two
    /// shifts the command ramp by one step).
    pub fn compare(&mut self, gait_tick: u64, action: &[f64; ACTION_SIZE]) {
        if let Some(mine) = self.last_answer.as_ref().filter(|a| a.gait_tick == gait_tick) {
            let d = mine.action.iter().zip(action).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            self.difference = self.difference.max(d);
        }
    }

    /// The largest difference since the last call (and resets it).
    pub fn take_difference(&mut self) -> f64 {
        std::mem::take(&mut self.difference)
    }
}
