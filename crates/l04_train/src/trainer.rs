//! The training loop: environments on every core collect with the exported actor (the
//! deployed evaluator), the learner updates, repeat.

use std::path::Path;

use l04_math::{ACTION_SIZE, Interval, SeededRng, SignedPermutation};
use l04_policy::Mlp;

use crate::config::TrainConfig;
use crate::env::{EnvError, L04Env, PRIVILEGED_SIZE, Termination};
use crate::ppo::{Batch, Learner, UpdateStats, gaussian_log_prob};
use crate::reward::{RewardTerms, VelocityWindow, rewards};

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error("tensors: {0}")]
    Tensor(#[from] candle_core::Error),
    #[error("the exported actor does not load: {0}")]
    Export(#[from] l04_policy::PolicyError),
    #[error("train.yaml: {0}")]
    Config(String),
}

/// The mirror of policy.yaml's observation for the symmetry loss; refused unless the action
/// mapping is symmetric too (the mirrored output must give the mirrored residual).
fn symmetric_mirror(policy: &l04_params::Policy) -> Result<SignedPermutation, TrainError> {
    let action = &policy.params.action;
    for (name, v) in [("scale", action.scale), ("clip", action.clip)] {
        if SignedPermutation::action().apply(&v).iter().zip(&v).any(|(image, x)| image.abs() != x.abs()) {
            return Err(TrainError::Config(format!("ppo.symmetry needs a left-right symmetric action.{name} in policy.yaml, not {v:?}")));
        }
    }
    SignedPermutation::observation(&policy.observation).map_err(|e| TrainError::Config(format!("ppo.symmetry: {e}")))
}

/// One environment and its episode bookkeeping.
struct Slot {
    env: L04Env,
    obs: Vec<f32>,
    /// The critic's privileged inputs at `obs`.
    privileged: Vec<f32>,
    episode_start_s: f64,
    next_resample_s: f64,
    /// The command target asked now.
    command: [f64; 3],
    terms: RewardTerms,
    steps: usize,
    /// The tracked base velocity (the rewards' gait-cycle mean).
    velocity: VelocityWindow,
}

/// The environments of one thread.
struct Worker {
    slots: Vec<Slot>,
    rng: SeededRng,
    seed: u64,
}

/// What one iteration's completed episodes and steps looked like.
#[derive(Clone, Copy, Debug, Default)]
pub struct IterationStats {
    pub steps: usize,
    pub steps_per_s: f64,
    /// Mean per-step reward of each term over all steps.
    pub step_terms: RewardTerms,
    pub episodes: usize,
    pub falls: usize,
    pub mean_episode_steps: f64,
    pub update: UpdateStats,
    /// Wall time of the collection and of the update (s).
    pub collect_s: f64,
    pub update_s: f64,
    /// The randomisation curriculum's level this iteration collected at (0 nominal, 1 full).
    pub randomization_level: f64,
}

pub(crate) fn to_f32(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

fn sample_command(rng: &mut SeededRng, cfg: &TrainConfig) -> [f64; 3] {
    let c = &cfg.commands;
    if rng.uniform() < c.zero_fraction {
        return [0.0; 3];
    }
    let ranges = [c.vx_mps, c.vy_mps, c.wz_radps];
    std::array::from_fn(|k| {
        let asked = rng.uniform() < c.axis_probability[k];
        let value = rng.in_interval(Interval::new(ranges[k][0], ranges[k][1]));
        if asked { value } else { 0.0 }
    })
}

/// The command after `current` at a resample: with `far_change_probability` a large change a
/// user makes (a start to full speed, a reversal, walking into a turn in place), otherwise a
/// fresh draw. Fresh draws make such changes rarely (a start from zero to ≥ 0.4 m/s is ~2 %
/// of resamples), and the steering benchmark falls on exactly them.
fn next_command(rng: &mut SeededRng, cfg: &TrainConfig, current: [f64; 3]) -> [f64; 3] {
    let c = &cfg.commands;
    // No coin drawn at 0: recipes without far changes keep their random stream.
    if c.far_change_probability == 0.0 || rng.uniform() >= c.far_change_probability {
        return sample_command(rng, cfg);
    }
    // vx or wz (the mechanism bounds sideways walking), as often as each is asked.
    let (p_vx, p_wz) = (c.axis_probability[0], c.axis_probability[2]);
    let k = if rng.uniform() * (p_vx + p_wz) < p_vx { 0 } else { 2 };
    let [lo, hi] = if k == 0 { c.vx_mps } else { c.wz_radps };
    let (to_lo, to_hi) = ((current[k] - lo).abs(), (hi - current[k]).abs());
    let far_end = if to_lo > to_hi || (to_lo == to_hi && rng.uniform() < 0.5) { lo } else { hi };
    let mut command = [0.0; 3];
    command[k] = far_end * rng.in_interval(Interval::new(0.5, 1.0));
    command
}

impl Worker {
    /// A new episode in `slot`, randomised at the curriculum's `level`.
    fn reset_slot(slot: &mut Slot, rng: &mut SeededRng, seed: &mut u64, cfg: &TrainConfig, level: f64) -> Result<(), EnvError> {
        *seed += 1;
        slot.env.randomize(&cfg.randomization.at_level(level), rng, cfg.episode_s);
        let command = sample_command(rng, cfg);
        slot.command = command;
        let obs = slot.env.reset(*seed, command)?;
        slot.obs = to_f32(obs);
        slot.privileged = to_f32(&slot.env.privileged());
        slot.episode_start_s = slot.env.time_s();
        slot.next_resample_s = slot.episode_start_s + cfg.commands.resample_s;
        slot.terms = RewardTerms::default();
        slot.steps = 0;
        slot.velocity.clear();
        Ok(())
    }

    /// `steps` policy steps of every env with the actor `mlp` and exploration `std`.
    fn collect(
        &mut self,
        mlp: &mut Mlp,
        std: &[f32],
        cfg: &TrainConfig,
        leg_range: Interval,
        level: f64,
    ) -> Result<(Batch, RewardTerms, Vec<(usize, bool)>), TrainError> {
        let steps = cfg.steps_per_env;
        let obs_size = self.slots[0].obs.len();
        let mut b = Batch::default();
        let mut per_env: Vec<Batch> = (0..self.slots.len()).map(|_| Batch::default()).collect();
        let mut step_terms = RewardTerms::default();
        let mut episodes = Vec::new();
        let mut mean_f32 = [0.0f32; ACTION_SIZE];
        let sd: [f64; ACTION_SIZE] = std::array::from_fn(|k| f64::from(std[k]));
        for _ in 0..steps {
            for (slot, out) in self.slots.iter_mut().zip(per_env.iter_mut()) {
                mlp.run(&slot.obs, &mut mean_f32)?;
                let mean = mean_f32.map(f64::from);
                let raw: [f64; ACTION_SIZE] = std::array::from_fn(|k| mean[k] + sd[k] * self.rng.normal());
                let logp = gaussian_log_prob(&raw, &mean, &sd);
                if slot.env.time_s() >= slot.next_resample_s {
                    slot.command = next_command(&mut self.rng, cfg, slot.command);
                    slot.env.set_command(slot.command);
                    slot.next_resample_s += cfg.commands.resample_s;
                }
                let (state, mut done) = slot.env.step(&raw)?;
                let velocity = slot.velocity.push(&state);
                let terms = rewards(&state, velocity, &cfg.rewards, leg_range);
                step_terms.add(&terms);
                slot.terms.add(&terms);
                slot.steps += 1;
                if done.is_none() && slot.env.time_s() - slot.episode_start_s >= cfg.episode_s {
                    done = Some(Termination::TimeLimit);
                }
                out.obs.extend_from_slice(&slot.obs);
                out.privileged.extend_from_slice(&slot.privileged);
                out.actions.extend(raw.iter().map(|&v| v as f32));
                out.logp.push(logp as f32);
                out.rewards.push(terms.total() as f32);
                out.terminal.push(done == Some(Termination::Fall));
                out.episode_end.push(done.is_some());
                match done {
                    None => {
                        slot.obs = to_f32(slot.env.observe()?);
                        slot.privileged = to_f32(&slot.env.privileged());
                    }
                    Some(why) => {
                        if why == Termination::TimeLimit {
                            let obs = to_f32(slot.env.observe()?);
                            out.truncated.push((out.rewards.len() - 1, obs, to_f32(&slot.env.privileged())));
                        }
                        episodes.push((slot.steps, why == Termination::Fall));
                        Self::reset_slot(slot, &mut self.rng, &mut self.seed, cfg, level)?;
                    }
                }
            }
        }
        // Env-major: each env's samples are one block; its bootstrap state goes last_obs.
        for (slot, mut part) in self.slots.iter().zip(per_env) {
            part.envs = 1;
            part.steps = steps;
            part.last_obs = slot.obs.clone();
            part.last_privileged = slot.privileged.clone();
            b.append(part);
        }
        debug_assert_eq!(b.obs.len(), self.slots.len() * steps * obs_size);
        Ok((b, step_terms, episodes))
    }
}

pub struct Trainer {
    pub cfg: TrainConfig,
    pub learner: Learner,
    workers: Vec<Worker>,
    rng: SeededRng,
    leg_range: Interval,
    contract: std::collections::BTreeMap<String, String>,
    pub iteration: u32,
    /// Iterations before this one update the critic only (a fine-tune's warm-up).
    pub critic_only_until: u32,
}

fn merge(parts: Vec<Batch>) -> Batch {
    let mut b = Batch::default();
    for p in parts {
        b.append(p);
    }
    b
}

impl Trainer {
    pub fn new(cfg: TrainConfig, params_dir: &Path, model: &Path) -> Result<Self, TrainError> {
        if cfg.threads == 0 || cfg.envs < cfg.threads || cfg.steps_per_env == 0 {
            return Err(TrainError::Config(format!(
                "need threads >= 1, envs >= threads, steps_per_env >= 1 (got {}, {}, {})",
                cfg.threads, cfg.envs, cfg.steps_per_env
            )));
        }
        let mut rng = SeededRng::new(cfg.seed);
        let mut workers = Vec::new();
        for t in 0..cfg.threads {
            let n = cfg.envs / cfg.threads + usize::from(t < cfg.envs % cfg.threads);
            let mut w = Worker {
                slots: Vec::new(),
                rng: SeededRng::new(cfg.seed.wrapping_mul(1000).wrapping_add(t as u64 + 1)),
                seed: cfg.seed * 1_000_000 + t as u64 * 100_000,
            };
            for _ in 0..n {
                let mut env = L04Env::new(params_dir, model)?;
                env.set_first_swing(Some(l04_math::FirstSwing::Random));
                let policy_hz = f64::from(env.params().gait.params.rates.policy_hz);
                let velocity = VelocityWindow::new(cfg.rewards.velocity_average_s, cfg.rewards.yaw_average_s, policy_hz);
                let mut slot = Slot {
                    env,
                    obs: Vec::new(),
                    privileged: Vec::new(),
                    episode_start_s: 0.0,
                    next_resample_s: 0.0,
                    command: [0.0; 3],
                    terms: RewardTerms::default(),
                    steps: 0,
                    velocity,
                };
                Worker::reset_slot(&mut slot, &mut w.rng, &mut w.seed, &cfg, cfg.randomization.level(0))?;
                if cfg.stagger_episodes {
                    slot.episode_start_s -= w.rng.uniform() * cfg.episode_s;
                }
                w.slots.push(slot);
            }
            workers.push(w);
        }
        let env0 = &workers[0].slots[0].env;
        let params = env0.params();
        let policy = l04_params::load_policy(params_dir, &params.robot).map_err(EnvError::from)?;
        let contract = policy.contract(&params.robot, &params.gait, &params.hardware);
        let leg_range = params.robot.leg_model().limits().leg_length_m;
        let obs_size = env0.observation_size();
        let mut learner = Learner::new(obs_size, PRIVILEGED_SIZE, ACTION_SIZE, &cfg.network, cfg.ppo.learning_rate, rng.uniform().to_bits())?;
        if cfg.uses_symmetry() {
            learner.set_mirror(symmetric_mirror(&policy)?, &SignedPermutation::action())?;
        }
        Ok(Self { cfg, learner, workers, rng, leg_range, contract, iteration: 0, critic_only_until: 0 })
    }

    /// The contract params/ gives a model trained here.
    pub fn contract(&self) -> &std::collections::BTreeMap<String, String> {
        &self.contract
    }

    /// The current actor as the deployable ONNX (contract metadata of params/).
    pub fn export(&self) -> Result<Vec<u8>, TrainError> {
        Ok(self.learner.export_actor(&self.contract)?)
    }

    /// One collect + update.
    pub fn iterate(&mut self) -> Result<IterationStats, TrainError> {
        let started = std::time::Instant::now();
        let bytes = self.export()?;
        let std: Vec<f32> = self.learner.log_std()?.iter().map(|v| v.exp()).collect();
        let staged = self.cfg.at_iteration(self.iteration);
        let (cfg, leg_range) = (&staged, self.leg_range);
        let level = cfg.randomization.level(self.iteration);
        let results: Vec<Result<_, TrainError>> = std::thread::scope(|scope| {
            let handles: Vec<_> = self
                .workers
                .iter_mut()
                .map(|w| {
                    let (bytes, std) = (&bytes, &std);
                    scope.spawn(move || {
                        let mut mlp = Mlp::from_bytes(bytes)?;
                        w.collect(&mut mlp, std, cfg, leg_range, level)
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().expect("collector thread")).collect()
        });
        let mut parts = Vec::new();
        let mut stats = IterationStats { randomization_level: level, ..IterationStats::default() };
        let mut episode_steps = 0usize;
        for r in results {
            let (batch, terms, episodes) = r?;
            stats.step_terms.add(&terms);
            for (len, fell) in episodes {
                stats.episodes += 1;
                stats.falls += usize::from(fell);
                episode_steps += len;
            }
            parts.push(batch);
        }
        let batch = merge(parts);
        stats.steps = batch.rewards.len();
        stats.collect_s = started.elapsed().as_secs_f64();
        stats.update = self.learner.update(&batch, &staged.ppo, &staged.smoothness, &mut self.rng, self.iteration >= self.critic_only_until)?;
        stats.update_s = started.elapsed().as_secs_f64() - stats.collect_s;
        self.learner.normalizer.update(&batch.obs);
        self.learner.privileged_normalizer.update(&batch.privileged);
        let n = stats.steps as f64;
        for v in [&mut stats.step_terms.linear_velocity, &mut stats.step_terms.yaw_rate, &mut stats.step_terms.stability, &mut stats.step_terms.leg_length] {
            *v /= n;
        }
        stats.mean_episode_steps = if stats.episodes > 0 { episode_steps as f64 / stats.episodes as f64 } else { f64::NAN };
        stats.steps_per_s = n / started.elapsed().as_secs_f64();
        self.iteration += 1;
        Ok(stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(far_change_probability: f64) -> TrainConfig {
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
        let mut cfg = TrainConfig::load(&root.join("params/train.yaml")).unwrap();
        cfg.commands.far_change_probability = far_change_probability;
        cfg
    }

    #[test]
    fn a_far_change_jumps_one_axis_towards_the_far_end_of_its_range() {
        let cfg = config(1.0);
        let [vx_lo, vx_hi] = cfg.commands.vx_mps;
        let mut rng = SeededRng::new(7);
        let (mut reversals, mut turns) = (0, 0);
        for _ in 0..400 {
            // Walking forward at 0.3: the far end of vx is the backward one.
            let next = next_command(&mut rng, &cfg, [0.3, 0.1, 0.2]);
            assert_eq!(next[1], 0.0, "{next:?}");
            match next {
                [vx, _, 0.0] if vx != 0.0 => {
                    assert!((vx_lo..=0.5 * vx_lo).contains(&vx), "{next:?}");
                    reversals += 1;
                }
                [0.0, _, wz] => {
                    // From +0.2 rad/s the far end is the negative one.
                    assert!((cfg.commands.wz_radps[0]..=0.5 * cfg.commands.wz_radps[0]).contains(&wz), "{next:?}");
                    turns += 1;
                }
                _ => panic!("two axes asked: {next:?}"),
            }
        }
        assert!(reversals > 100 && turns > 100, "{reversals} reversals, {turns} turns");
        // From standing still, vx's far end is full forward speed.
        for _ in 0..100 {
            let next = next_command(&mut rng, &cfg, [0.0; 3]);
            assert!(next[0] == 0.0 || (0.5 * vx_hi..=vx_hi).contains(&next[0]), "{next:?}");
        }
    }

    #[test]
    fn without_far_changes_a_resample_is_the_same_fresh_draw_as_before_them() {
        let cfg = config(0.0);
        let (mut a, mut b) = (SeededRng::new(3), SeededRng::new(3));
        for _ in 0..100 {
            assert_eq!(next_command(&mut a, &cfg, [0.5, 0.0, 0.0]), sample_command(&mut b, &cfg));
        }
    }
}
