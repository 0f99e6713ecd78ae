//! `params/train.yaml`: everything a training run depends on, fail-closed like every params
//! file (unknown or missing key → an error naming it).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::reward::RewardParams;

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub seed: u64,
    pub iterations: u32,
    /// Environments, split evenly over `threads` (one MjData each).
    pub envs: usize,
    pub threads: usize,
    /// Policy steps per environment per iteration (40 Hz: 48 = 1.2 s).
    pub steps_per_env: usize,
    pub episode_s: f64,
    pub commands: CommandRanges,
    pub network: NetworkParams,
    pub ppo: PpoParams,
    pub rewards: RewardParams,
    pub smoothness: SmoothnessParams,
    pub randomization: Randomization,
}

/// Domain randomisation, drawn per episode (fake_hw's driver-side imperfections).
/// Not yet: friction, link masses and COM (they need per-env model edits in l04_sim).
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Randomization {
    /// Uniform integer range, ticks (1 ms).
    pub actuation_latency_ticks: [u32; 2],
    pub motor_strength: [f64; 2],
    /// Up to this ± uniform noise on each gyro sample (the episode's level is drawn in [0, max]).
    pub imu_gyro_noise_radps: f64,
    /// A constant bias per axis, uniform in ±this.
    pub imu_gyro_bias_radps: f64,
    pub initial_joint_noise: f64,
    /// One lateral or longitudinal push per episode with this probability, at a random time.
    pub push_probability: f64,
    pub push_force_n: f64,
    pub push_duration_s: f64,
}

/// Command resampling: uniform in each range, zero with `zero_fraction`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CommandRanges {
    pub vx_mps: [f64; 2],
    pub vy_mps: [f64; 2],
    pub wz_radps: [f64; 2],
    pub resample_s: f64,
    pub zero_fraction: f64,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkParams {
    pub hidden: Vec<usize>,
    pub elu_alpha: f64,
    pub init_log_std: f64,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PpoParams {
    pub gamma: f64,
    pub lambda: f64,
    pub clip: f64,
    pub epochs: usize,
    pub minibatches: usize,
    pub learning_rate: f64,
    /// Adaptive learning rate: ×1.5 below half this KL, ÷1.5 above twice it.
    pub desired_kl: f64,
    pub entropy: f64,
    pub value: f64,
}

/// The paper's smooth regularisation (section 4.3), each with its weight.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SmoothnessParams {
    /// ‖π(s_t) − π(s_t+1)‖²
    pub temporal: f64,
    /// ‖π(s) − π(s̃*)‖², s̃* the worst of `samples` states in the L2 ball of radius `epsilon`
    pub spatial: f64,
    /// ‖π(s_t+1) − 2π(s_t) + π(s_t−1)‖²: the three consecutive policies
    pub three_policy: f64,
    /// ‖V(s) − V(s̃*)‖²
    pub value: f64,
    /// Radius of the ball, in normalised observation units.
    pub epsilon: f64,
    pub samples: usize,
}

impl TrainConfig {
    pub fn load(path: &Path) -> Result<Self, l04_params::ParamsError> {
        let source = l04_params::NodeParamsSource { files: vec![path.to_path_buf()], overrides: vec![] };
        l04_params::read_node_params("/", "l04_train", &source)
    }
}
