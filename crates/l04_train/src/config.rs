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
    /// The recipe's later stages, in order: from its iteration on, a stage's values replace
    /// the ones above (so one file and one command train the committed policy).
    #[serde(default)]
    pub stages: Vec<Stage>,
}

/// One stage of the recipe (see [`TrainConfig::at_iteration`]); an absent value is kept.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Stage {
    pub from_iteration: u32,
    /// `rewards.linear_velocity.sigma`.
    #[serde(default)]
    pub linear_sigma: Option<f64>,
    /// `rewards.yaw_rate.sigma`.
    #[serde(default)]
    pub yaw_sigma: Option<f64>,
    /// `commands.zero_fraction`.
    #[serde(default)]
    pub zero_fraction: Option<f64>,
}

/// Domain randomisation, drawn per episode: the simulator's physics (friction, link masses,
/// the base's COM) and fake_hw's driver-side imperfections (latency, strength, IMU, pushes).
/// Every range contains the nominal value; the curriculum scales each one towards it.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Randomization {
    /// `[start, full]`: nominal physics before iteration `start`, the full ranges from `full`
    /// on, linear in between (a start from the hardest ranges plateaus at ~1 s episodes).
    pub curriculum_iterations: [u32; 2],
    /// Scale of every geom's sliding friction.
    pub friction: [f64; 2],
    /// Scale of each link's mass and inertia, drawn independently per body.
    pub link_mass: [f64; 2],
    /// ± this per axis on the base's COM (m).
    pub base_com_offset_m: f64,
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

impl Randomization {
    /// The curriculum's level at `iteration`, in `[0, 1]`.
    pub fn level(&self, iteration: u32) -> f64 {
        let [start, full] = self.curriculum_iterations;
        if iteration >= full {
            1.0
        } else if iteration <= start {
            0.0
        } else {
            f64::from(iteration - start) / f64::from(full - start)
        }
    }

    /// Every range shrunk towards its nominal value (1 for scales, 0 otherwise) by `level`
    /// (0: nominal, 1: as configured). Initial joint noise and push duration stay as they are.
    pub fn at_level(&self, level: f64) -> Self {
        let level = level.clamp(0.0, 1.0);
        let towards = |r: [f64; 2], nominal: f64| r.map(|v| nominal + level * (v - nominal));
        let ticks = self.actuation_latency_ticks.map(|t| (level * f64::from(t)).round() as u32);
        Self {
            curriculum_iterations: self.curriculum_iterations,
            friction: towards(self.friction, 1.0),
            link_mass: towards(self.link_mass, 1.0),
            base_com_offset_m: level * self.base_com_offset_m,
            actuation_latency_ticks: ticks,
            motor_strength: towards(self.motor_strength, 1.0),
            imu_gyro_noise_radps: level * self.imu_gyro_noise_radps,
            imu_gyro_bias_radps: level * self.imu_gyro_bias_radps,
            initial_joint_noise: self.initial_joint_noise,
            push_probability: level * self.push_probability,
            push_force_n: level * self.push_force_n,
            push_duration_s: self.push_duration_s,
        }
    }

    /// Ranges that are ordered, contain their nominal value and are finite.
    pub fn validate(&self) -> Result<(), String> {
        let [start, full] = self.curriculum_iterations;
        if start > full {
            return Err(format!("curriculum_iterations {start} > {full}"));
        }
        for (name, r) in [("friction", self.friction), ("link_mass", self.link_mass), ("motor_strength", self.motor_strength)] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] > 0.0 && r[0] <= 1.0 && 1.0 <= r[1]) {
                return Err(format!("{name} {r:?} must be positive and contain 1"));
            }
        }
        let [lo, hi] = self.actuation_latency_ticks;
        if lo > hi {
            return Err(format!("actuation_latency_ticks [{lo}, {hi}] is not ordered"));
        }
        let nonneg = [self.base_com_offset_m, self.imu_gyro_noise_radps, self.imu_gyro_bias_radps, self.initial_joint_noise, self.push_force_n, self.push_duration_s];
        if !nonneg.iter().all(|v| v.is_finite() && *v >= 0.0) || !(0.0..=1.0).contains(&self.push_probability) {
            return Err("noise, offsets, push force and duration must be finite and >= 0, push_probability in [0, 1]".into());
        }
        Ok(())
    }
}

/// Command resampling: zero with `zero_fraction`; otherwise each axis is asked with its
/// `axis_probability` (independently; none asked = zero), uniform in its range. Single-axis
/// commands (sideways only, turning in place) are common, as the robot is steered.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CommandRanges {
    pub vx_mps: [f64; 2],
    pub vy_mps: [f64; 2],
    pub wz_radps: [f64; 2],
    /// vx, vy, wz.
    pub axis_probability: [f64; 3],
    pub resample_s: f64,
    pub zero_fraction: f64,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkParams {
    pub hidden: Vec<usize>,
    pub elu_alpha: f64,
    pub init_log_std: f64,
    /// The actor's output layer starts at this fraction of the default initialisation, so
    /// the first policy is close to a zero residual: the feedforward prior alone.
    pub output_gain: f64,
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
    /// Rewards are multiplied by this for the critic and the advantages (the policy's optimum
    /// is unchanged): with 1 − gamma the returns are of order 1, a scale Adam's steps suit.
    pub reward_scale: f64,
}

/// The paper's smooth regularisation (section 4.3), each with its weight.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SmoothnessParams {
    /// ‖π(s_t) − π(s_t+1)‖²
    pub temporal: f64,
    /// ‖π(s) − π(s̃*)‖², s̃* the most policy-changing state in the L2 ball of radius
    /// `epsilon` around s, found by `search_steps` of projected gradient ascent
    pub spatial: f64,
    /// ‖π(s_t+1) − 2π(s_t) + π(s_t−1)‖²: the three consecutive policies
    pub three_policy: f64,
    /// ‖V(s) − V(s̃*)‖²
    pub value: f64,
    /// Radius of the ball, in normalised observation units.
    pub epsilon: f64,
    /// Projected gradient-ascent steps from a random start in the ball (0: the start itself,
    /// a uniform draw in the ball).
    pub search_steps: usize,
    /// The smooth terms are estimated on this share of each (shuffled) minibatch: they cost
    /// several times the PPO loss itself, and a random subset estimates their gradient
    /// without bias.
    pub batch_fraction: f64,
}

impl TrainConfig {
    pub fn load(path: &Path) -> Result<Self, l04_params::ParamsError> {
        let source = l04_params::NodeParamsSource { files: vec![path.to_path_buf()], overrides: vec![] };
        let cfg: Self = l04_params::read_node_params("/", "l04_train", &source)?;
        let invalid = |key: &str, why: String| l04_params::ParamsError::Invalid { path: path.to_path_buf(), problems: vec![l04_params::Problem::new(key, why)] };
        cfg.randomization.validate().map_err(|why| invalid("randomization", why))?;
        cfg.validate_stages().map_err(|why| invalid("stages", why))?;
        Ok(cfg)
    }

    /// The settings at `iteration`: train.yaml's, with every stage begun by then applied in
    /// order.
    pub fn at_iteration(&self, iteration: u32) -> Self {
        let mut cfg = self.clone();
        for stage in self.stages.iter().take_while(|s| s.from_iteration <= iteration) {
            if let Some(v) = stage.linear_sigma {
                cfg.rewards.linear_velocity.sigma = v;
            }
            if let Some(v) = stage.yaw_sigma {
                cfg.rewards.yaw_rate.sigma = v;
            }
            if let Some(v) = stage.zero_fraction {
                cfg.commands.zero_fraction = v;
            }
        }
        cfg
    }

    /// Stages in increasing iteration order, with positive sigmas and fractions in [0, 1].
    fn validate_stages(&self) -> Result<(), String> {
        if self.stages.windows(2).any(|w| w[0].from_iteration >= w[1].from_iteration) {
            return Err("stages must be in increasing from_iteration order".into());
        }
        for s in &self.stages {
            let sigma_ok = |v: Option<f64>| v.is_none_or(|v| v.is_finite() && v > 0.0);
            if !sigma_ok(s.linear_sigma) || !sigma_ok(s.yaw_sigma) || !s.zero_fraction.is_none_or(|v| (0.0..=1.0).contains(&v)) {
                return Err(format!("stage from {}: sigmas must be finite and positive, zero_fraction in [0, 1]", s.from_iteration));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_curriculum_ramps_every_range_from_nominal_to_configured() {
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
        let r = TrainConfig::load(&root.join("params/train.yaml")).unwrap().randomization;
        let [start, full] = r.curriculum_iterations;
        assert!(start < full);
        assert_eq!(r.level(0), 0.0);
        assert_eq!(r.level(full + 1), 1.0);
        assert!((r.level((start + full) / 2) - 0.5).abs() < 0.01);
        let nominal = r.at_level(0.0);
        assert_eq!((nominal.friction, nominal.link_mass, nominal.motor_strength), ([1.0; 2], [1.0; 2], [1.0; 2]));
        assert_eq!((nominal.actuation_latency_ticks, nominal.push_probability, nominal.base_com_offset_m), ([0, 0], 0.0, 0.0));
        assert_eq!(r.at_level(1.0), r);
        let half = r.at_level(0.5);
        assert!((half.friction[0] - 0.5 * (1.0 + r.friction[0])).abs() < 1e-12);
        assert_eq!(half.actuation_latency_ticks[1], (r.actuation_latency_ticks[1] as f64 / 2.0).round() as u32);
        assert!(Randomization { friction: [1.1, 1.3], ..r.clone() }.validate().is_err(), "a range without the nominal value");
        assert!(Randomization { curriculum_iterations: [5, 4], ..r }.validate().is_err());
    }
}
