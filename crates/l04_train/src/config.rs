//! `params/train.yaml`: everything a training run depends on, fail-closed like every params
//! file (unknown or missing key → an error naming it).

use std::path::Path;

use l04_params::Problems;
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
    /// Each env's first episode of a run (fresh or resumed) ends after a uniform share of
    /// `episode_s`: without it every env of a resumed, rarely falling learner starts, resamples
    /// and times out in step, and each batch holds one phase of the episode only.
    #[serde(default)]
    pub stagger_episodes: bool,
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
    /// The recipe's first run (`l04-train --host-run`): the gait and its balance, learnt with
    /// pd's loop on the host before the drivers' loop and its longer delay.
    pub host_run: HostRun,
}

/// launch_scripts/train_policy.sh's first run and the hand-over to the second (data, so a
/// recipe is one file).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HostRun {
    /// Its last iteration; the second run's stages go on counting from it.
    pub iterations: u32,
    /// Replaces `randomization.actuation_latency_ticks` in the first run.
    pub actuation_latency_ticks: [u32; 2],
    /// The second run (`--init-actor` of the first's policy) trains its fresh critic alone
    /// for this many iterations.
    pub critic_warmup: u32,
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
    /// `rewards.linear_velocity.coarse_sigma`.
    #[serde(default)]
    pub linear_coarse_sigma: Option<f64>,
    /// `rewards.linear_velocity.weight`: with a coarse scale the kernel averages the two, so
    /// twice the weight keeps the narrow kernel's slope.
    #[serde(default)]
    pub linear_weight: Option<f64>,
    /// `rewards.yaw_rate.coarse_sigma`.
    #[serde(default)]
    pub yaw_coarse_sigma: Option<f64>,
    /// `rewards.yaw_rate.weight` (as `linear_weight`).
    #[serde(default)]
    pub yaw_weight: Option<f64>,
    /// `ppo.symmetry`: the mirror loss from an iteration on (from the start it cost the
    /// forward gait, docs/training.md).
    #[serde(default)]
    pub symmetry: Option<f64>,
    /// `commands.zero_fraction`.
    #[serde(default)]
    pub zero_fraction: Option<f64>,
    /// `ppo.desired_kl`: a smaller step late in a run (the exports of one run swing less).
    #[serde(default)]
    pub desired_kl: Option<f64>,
    /// `commands.far_change_probability`.
    #[serde(default)]
    pub far_change_probability: Option<f64>,
    /// `randomization.push_force_n`: harder pushes late (from the start at the benchmark's
    /// 60 N the policy learnt to stand rather than walk).
    #[serde(default)]
    pub push_force_n: Option<f64>,
    /// `randomization.pushes_per_episode`: more push recoveries per episode late.
    #[serde(default)]
    pub pushes_per_episode: Option<u32>,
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
    /// Each of `pushes_per_episode` pushes happens with this probability, at a random time
    /// and in a random horizontal direction.
    pub push_probability: f64,
    pub push_force_n: f64,
    pub push_duration_s: f64,
    /// Pushes an episode may get (1: at most one, as the recipe before 2026-12-24).
    #[serde(default = "one_push")]
    pub pushes_per_episode: u32,
}

fn one_push() -> u32 {
    1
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
            pushes_per_episode: self.pushes_per_episode,
        }
    }

    /// Ranges that are ordered, contain their nominal value and are finite; each problem by
    /// its key under `randomization`.
    fn check(&self, p: &mut Problems) {
        let [start, full] = self.curriculum_iterations;
        p.require(start <= full, "randomization.curriculum_iterations", format!("[{start}, {full}] is not ordered"));
        for (name, r) in [("friction", self.friction), ("link_mass", self.link_mass), ("motor_strength", self.motor_strength)] {
            p.require(
                r[0].is_finite() && r[1].is_finite() && r[0] > 0.0 && r[0] <= 1.0 && 1.0 <= r[1] && r[1] <= 10.0,
                format!("randomization.{name}"),
                format!("{r:?} must be positive, contain 1 and stay below 10"),
            );
        }
        let [lo, hi] = self.actuation_latency_ticks;
        p.require(lo <= hi && hi <= 1000, "randomization.actuation_latency_ticks", format!("[{lo}, {hi}] must be ordered and at most 1000"));
        for (name, v) in [
            ("base_com_offset_m", self.base_com_offset_m),
            ("imu_gyro_noise_radps", self.imu_gyro_noise_radps),
            ("imu_gyro_bias_radps", self.imu_gyro_bias_radps),
            ("initial_joint_noise", self.initial_joint_noise),
            ("push_force_n", self.push_force_n),
            ("push_duration_s", self.push_duration_s),
        ] {
            p.non_negative(format!("randomization.{name}"), v);
            p.require(v <= 1e3, format!("randomization.{name}"), format!("{v} is not a plausible size for this robot (at most 1000)"));
        }
        p.require((0.0..=1.0).contains(&self.push_probability), "randomization.push_probability", format!("{} must be in [0, 1]", self.push_probability));
        p.require((1..=20).contains(&self.pushes_per_episode), "randomization.pushes_per_episode", format!("{} must be in 1..=20", self.pushes_per_episode));
    }

    /// `check` as one message (the tests and `--randomize`'s own use).
    pub fn validate(&self) -> Result<(), String> {
        let mut p = Problems::default();
        self.check(&mut p);
        match p.0.first() {
            Some(first) => Err(first.to_string()),
            None => Ok(()),
        }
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
    /// Of the resamples within an episode, the share that is a large change instead of a
    /// fresh draw: vx or wz to (0.5–1) × the end of its range farther from its value, the
    /// other axes zero.
    #[serde(default)]
    pub far_change_probability: f64,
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
    /// Weight of the symmetry loss `‖π(M s) − A π(s)‖²` (M, A: the left-right mirror of the
    /// observation and the action; 0: off).
    pub symmetry: f64,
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
        let mut p = Problems::default();
        cfg.check(&mut p);
        p.into_result(path)?;
        Ok(cfg)
    }

    /// Every value in its range, each problem by key (a NaN anywhere fails closed).
    fn check(&self, p: &mut Problems) {
        p.require(self.iterations >= 1, "iterations", "must be at least 1");
        p.require(self.envs >= 1 && self.envs <= 100_000, "envs", format!("{} must be 1..=100000", self.envs));
        p.require(self.threads >= 1 && self.threads <= 1024, "threads", format!("{} must be 1..=1024", self.threads));
        p.require(self.steps_per_env >= 1 && self.steps_per_env <= 100_000, "steps_per_env", format!("{} must be 1..=100000", self.steps_per_env));
        p.positive("episode_s", self.episode_s);
        p.require(self.episode_s <= 3600.0, "episode_s", "at most an hour");
        let c = &self.commands;
        for (name, r) in [("vx_mps", c.vx_mps), ("vy_mps", c.vy_mps), ("wz_radps", c.wz_radps)] {
            p.require(
                r[0].is_finite() && r[1].is_finite() && r[0] <= r[1] && r[0].abs() <= 10.0 && r[1].abs() <= 10.0,
                format!("commands.{name}"),
                format!("{r:?} must be an ordered range within ±10"),
            );
        }
        for (k, v) in c.axis_probability.iter().enumerate() {
            p.require((0.0..=1.0).contains(v), format!("commands.axis_probability[{k}]"), format!("{v} must be in [0, 1]"));
        }
        p.positive("commands.resample_s", c.resample_s);
        for (name, v) in [("zero_fraction", c.zero_fraction), ("far_change_probability", c.far_change_probability)] {
            p.require((0.0..=1.0).contains(&v), format!("commands.{name}"), format!("{v} must be in [0, 1]"));
        }
        let n = &self.network;
        p.require(
            !n.hidden.is_empty() && n.hidden.iter().all(|&h| (1..=4096).contains(&h)),
            "network.hidden",
            format!("{:?}: 1..=4096 units per layer, at least one layer", n.hidden),
        );
        p.positive("network.elu_alpha", n.elu_alpha);
        p.require(
            n.init_log_std.is_finite() && n.init_log_std.abs() <= 10.0,
            "network.init_log_std",
            format!("{} must be finite and within ±10", n.init_log_std),
        );
        p.positive("network.output_gain", n.output_gain);
        let o = &self.ppo;
        for (name, v) in [("gamma", o.gamma), ("lambda", o.lambda)] {
            p.require(v > 0.0 && v <= 1.0, format!("ppo.{name}"), format!("{v} must be in (0, 1]"));
        }
        p.require(o.clip > 0.0 && o.clip < 1.0, "ppo.clip", format!("{} must be in (0, 1)", o.clip));
        p.require(o.epochs >= 1 && o.epochs <= 100, "ppo.epochs", format!("{} must be 1..=100", o.epochs));
        p.require(o.minibatches >= 1 && o.minibatches <= 4096, "ppo.minibatches", format!("{} must be 1..=4096", o.minibatches));
        p.require(o.learning_rate > 0.0 && o.learning_rate <= 1.0, "ppo.learning_rate", format!("{} must be in (0, 1]", o.learning_rate));
        p.positive("ppo.desired_kl", o.desired_kl);
        for (name, v) in [("entropy", o.entropy), ("value", o.value), ("symmetry", o.symmetry)] {
            p.non_negative(format!("ppo.{name}"), v);
        }
        p.positive("ppo.reward_scale", o.reward_scale);
        let r = &self.rewards;
        for (name, k) in [("linear_velocity", r.linear_velocity), ("yaw_rate", r.yaw_rate), ("stability", r.stability), ("leg_length", r.leg_length)] {
            p.non_negative(format!("rewards.{name}.weight"), k.weight);
            p.positive(format!("rewards.{name}.sigma"), k.sigma);
            if let Some(c) = k.coarse_sigma {
                p.positive(format!("rewards.{name}.coarse_sigma"), c);
            }
        }
        for (name, v) in [("velocity_average_s", r.velocity_average_s), ("yaw_average_s", r.yaw_average_s)] {
            p.non_negative(format!("rewards.{name}"), v);
            p.require(v <= 10.0, format!("rewards.{name}"), "at most 10 s");
        }
        let m = &self.smoothness;
        for (name, v) in [("temporal", m.temporal), ("spatial", m.spatial), ("three_policy", m.three_policy), ("value", m.value)] {
            p.non_negative(format!("smoothness.{name}"), v);
        }
        p.positive("smoothness.epsilon", m.epsilon);
        p.require(m.search_steps <= 100, "smoothness.search_steps", format!("{} must be 0..=100", m.search_steps));
        p.require(m.batch_fraction > 0.0 && m.batch_fraction <= 1.0, "smoothness.batch_fraction", format!("{} must be in (0, 1]", m.batch_fraction));
        self.randomization.check(p);
        let h = &self.host_run;
        p.require(
            h.iterations >= 1 && h.iterations < self.iterations,
            "host_run.iterations",
            format!("{} must be at least 1 and below iterations ({})", h.iterations, self.iterations),
        );
        let [lo, hi] = h.actuation_latency_ticks;
        p.require(lo <= hi && hi <= 1000, "host_run.actuation_latency_ticks", format!("[{lo}, {hi}] must be ordered and at most 1000"));
        p.require(h.critic_warmup <= 1000, "host_run.critic_warmup", format!("{} must be 0..=1000", h.critic_warmup));
        if self.stages.windows(2).any(|w| w[0].from_iteration >= w[1].from_iteration) {
            p.push("stages", "must be in increasing from_iteration order");
        }
        for (i, stage) in self.stages.iter().enumerate() {
            for (name, v) in [
                ("linear_sigma", stage.linear_sigma),
                ("yaw_sigma", stage.yaw_sigma),
                ("linear_coarse_sigma", stage.linear_coarse_sigma),
                ("yaw_coarse_sigma", stage.yaw_coarse_sigma),
                ("desired_kl", stage.desired_kl),
            ] {
                if let Some(v) = v {
                    p.positive(format!("stages[{i}].{name}"), v);
                }
            }
            for (name, v) in
                [("linear_weight", stage.linear_weight), ("yaw_weight", stage.yaw_weight), ("symmetry", stage.symmetry), ("push_force_n", stage.push_force_n)]
            {
                if let Some(v) = v {
                    p.non_negative(format!("stages[{i}].{name}"), v);
                }
            }
            for (name, v) in [("zero_fraction", stage.zero_fraction), ("far_change_probability", stage.far_change_probability)] {
                if let Some(v) = v {
                    p.require((0.0..=1.0).contains(&v), format!("stages[{i}].{name}"), format!("{v} must be in [0, 1]"));
                }
            }
        }
    }

    /// Whether the symmetry loss is on at any iteration (from the start or from a stage): the
    /// trainer then needs the mirror maps.
    pub fn uses_symmetry(&self) -> bool {
        self.ppo.symmetry != 0.0 || self.stages.iter().any(|s| s.symmetry.is_some_and(|w| w != 0.0))
    }

    /// The recipe's first run: its iteration count and delay range (its params directory has
    /// pd's loop on the host, hardware.yaml `driver_pd: false`).
    pub fn host_run_config(&self) -> Self {
        let mut cfg = self.clone();
        cfg.iterations = self.host_run.iterations;
        cfg.randomization.actuation_latency_ticks = self.host_run.actuation_latency_ticks;
        cfg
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
            if let Some(v) = stage.linear_coarse_sigma {
                cfg.rewards.linear_velocity.coarse_sigma = Some(v);
            }
            if let Some(v) = stage.yaw_coarse_sigma {
                cfg.rewards.yaw_rate.coarse_sigma = Some(v);
            }
            if let Some(v) = stage.linear_weight {
                cfg.rewards.linear_velocity.weight = v;
            }
            if let Some(v) = stage.yaw_weight {
                cfg.rewards.yaw_rate.weight = v;
            }
            if let Some(v) = stage.symmetry {
                cfg.ppo.symmetry = v;
            }
            if let Some(v) = stage.zero_fraction {
                cfg.commands.zero_fraction = v;
            }
            if let Some(v) = stage.desired_kl {
                cfg.ppo.desired_kl = v;
            }
            if let Some(v) = stage.far_change_probability {
                cfg.commands.far_change_probability = v;
            }
            if let Some(v) = stage.push_force_n {
                cfg.randomization.push_force_n = v;
            }
            if let Some(v) = stage.pushes_per_episode {
                cfg.randomization.pushes_per_episode = v;
            }
        }
        cfg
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
        assert!(Randomization { pushes_per_episode: 0, ..r.clone() }.validate().is_err(), "no push at all is push_probability 0");
        assert!(Randomization { curriculum_iterations: [5, 4], ..r }.validate().is_err());
    }

    #[test]
    fn the_host_run_is_the_recipe_cut_at_its_iteration_with_its_delay_range() {
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
        let mut cfg = TrainConfig::load(&root.join("params/train.yaml")).unwrap();
        cfg.host_run = HostRun { iterations: 7, actuation_latency_ticks: [1, 3], critic_warmup: 5 };
        let host = cfg.host_run_config();
        assert_eq!((host.iterations, host.randomization.actuation_latency_ticks), (7, [1, 3]));
        assert_eq!(host.randomization.friction, cfg.randomization.friction, "the rest of the randomisation is the recipe's");
        assert_eq!(host.stages, cfg.stages);
        let problems = |cfg: &TrainConfig| {
            let mut p = Problems::default();
            cfg.check(&mut p);
            p.0.iter().map(|e| e.to_string()).collect::<Vec<_>>()
        };
        assert!(problems(&cfg).is_empty(), "{:?}", problems(&cfg));
        cfg.host_run.iterations = cfg.iterations;
        cfg.host_run.actuation_latency_ticks = [3, 1];
        let found = problems(&cfg);
        assert!(found.iter().any(|e| e.contains("host_run.iterations")), "no second run left: {found:?}");
        assert!(found.iter().any(|e| e.contains("host_run.actuation_latency_ticks")), "an unordered range: {found:?}");
    }

    #[test]
    fn a_stage_replaces_its_values_from_its_iteration_on_and_keeps_the_rest() {
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
        let mut cfg = TrainConfig::load(&root.join("params/train.yaml")).unwrap();
        cfg.stages = vec![
            Stage { from_iteration: 10, linear_sigma: Some(0.02), ..Stage::default() },
            Stage {
                from_iteration: 20,
                desired_kl: Some(0.005),
                zero_fraction: Some(0.4),
                linear_coarse_sigma: Some(0.05),
                linear_weight: Some(2.0),
                ..Stage::default()
            },
            Stage { from_iteration: 30, yaw_weight: Some(2.0), symmetry: Some(0.1), push_force_n: Some(60.0), pushes_per_episode: Some(4), ..Stage::default() },
        ];
        assert_eq!(cfg.at_iteration(29).randomization.push_force_n, cfg.randomization.push_force_n);
        assert_eq!(cfg.at_iteration(30).randomization.push_force_n, 60.0);
        assert_eq!(
            (cfg.at_iteration(29).randomization.pushes_per_episode, cfg.at_iteration(30).randomization.pushes_per_episode),
            (cfg.randomization.pushes_per_episode, 4)
        );
        assert_eq!(cfg.at_iteration(19).rewards.linear_velocity.weight, cfg.rewards.linear_velocity.weight);
        assert_eq!(cfg.at_iteration(20).rewards.linear_velocity.weight, 2.0);
        assert_eq!(cfg.at_iteration(19).rewards.linear_velocity.coarse_sigma, cfg.rewards.linear_velocity.coarse_sigma);
        assert_eq!(cfg.at_iteration(20).rewards.linear_velocity.coarse_sigma, Some(0.05));
        assert_eq!(cfg.at_iteration(20).rewards.yaw_rate.coarse_sigma, cfg.rewards.yaw_rate.coarse_sigma);
        assert_eq!((cfg.at_iteration(29).rewards.yaw_rate.weight, cfg.at_iteration(29).ppo.symmetry), (cfg.rewards.yaw_rate.weight, cfg.ppo.symmetry));
        assert_eq!((cfg.at_iteration(30).rewards.yaw_rate.weight, cfg.at_iteration(30).ppo.symmetry), (2.0, 0.1));
        assert!(cfg.uses_symmetry(), "a stage turns the mirror loss on");
        let base = (cfg.rewards.linear_velocity.sigma, cfg.ppo.desired_kl, cfg.commands.zero_fraction, cfg.rewards.yaw_rate.sigma);
        let at = |i| {
            let c = cfg.at_iteration(i);
            (c.rewards.linear_velocity.sigma, c.ppo.desired_kl, c.commands.zero_fraction, c.rewards.yaw_rate.sigma)
        };
        assert_eq!(at(9), base);
        assert_eq!(at(10), (0.02, base.1, base.2, base.3));
        assert_eq!(at(25), (0.02, 0.005, 0.4, base.3));
        cfg.stages[1].desired_kl = Some(-1.0);
        cfg.stages[1].linear_weight = Some(f64::NAN);
        cfg.stages[2].symmetry = Some(-0.1);
        cfg.stages[2].push_force_n = Some(f64::NAN);
        let mut p = Problems::default();
        cfg.check(&mut p);
        assert!(p.0.iter().any(|e| e.to_string().contains("stages[1].desired_kl")), "a negative KL target: {:?}", p.0);
        assert!(p.0.iter().any(|e| e.to_string().contains("stages[1].linear_weight")), "a NaN weight: {:?}", p.0);
        assert!(p.0.iter().any(|e| e.to_string().contains("stages[2].symmetry")), "a negative symmetry weight: {:?}", p.0);
        assert!(p.0.iter().any(|e| e.to_string().contains("stages[2].push_force_n")), "a NaN push: {:?}", p.0);
    }
}
