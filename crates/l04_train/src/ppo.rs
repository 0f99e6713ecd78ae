//! PPO with the paper's smooth regularisation, on candle tensors (CPU).
//!
//! The actor is an MLP giving the mean of a Gaussian over the raw action (the policy node
//! maps it with clip(scale · raw)), with a learned, state-independent log-std; the critic is
//! a second MLP. Observations are normalised with running statistics that are baked into the
//! exported ONNX. Rollouts are collected by the *exported* actor, evaluated by the deployed
//! evaluator (`l04_policy::Mlp`), one thread per share of the environments.

use candle_core::{D, DType, Device, Tensor, Var};
use candle_nn::{Linear, Module, VarBuilder, VarMap, linear};
use l04_math::{SeededRng, SignedPermutation};
use l04_policy::export::{DenseLayer, MlpExport, mlp_to_onnx};

use crate::adam::Adam;
use crate::config::{NetworkParams, PpoParams, SmoothnessParams};

type Result<T> = std::result::Result<T, candle_core::Error>;

/// Running mean and variance of the observations (Chan's parallel update).
#[derive(Clone, Debug)]
pub struct Normalizer {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    pub count: f64,
}

impl Normalizer {
    pub fn new(n: usize) -> Self {
        Self { mean: vec![0.0; n], var: vec![1.0; n], count: 1e-4 }
    }

    /// Folds in a batch of rows (`rows.len()` a multiple of the width).
    pub fn update(&mut self, rows: &[f32]) {
        let n = self.mean.len();
        let m = (rows.len() / n) as f64;
        if m == 0.0 {
            return;
        }
        for k in 0..n {
            let col = rows.iter().skip(k).step_by(n).map(|&v| f64::from(v));
            let mean_b = col.clone().sum::<f64>() / m;
            let var_b = col.map(|v| (v - mean_b).powi(2)).sum::<f64>() / m;
            let total = self.count + m;
            let delta = mean_b - self.mean[k];
            self.mean[k] += delta * m / total;
            self.var[k] = (self.var[k] * self.count + var_b * m + delta * delta * self.count * m / total) / total;
        }
        self.count += m;
    }

    /// Standard deviations, floored so that a constant input does not blow up.
    pub fn std(&self) -> Vec<f64> {
        self.var.iter().map(|v| v.sqrt().max(1e-2)).collect()
    }

    pub fn apply(&self, rows: &[f32]) -> Vec<f32> {
        let n = self.mean.len();
        let std = self.std();
        rows.iter().enumerate().map(|(i, &v)| ((f64::from(v) - self.mean[i % n]) / std[i % n]) as f32).collect()
    }
}

struct Mlp {
    layers: Vec<Linear>,
    elu_alpha: f64,
}

impl Mlp {
    fn new(vb: VarBuilder, sizes: &[usize], elu_alpha: f64) -> Result<Self> {
        let layers = sizes.windows(2).enumerate().map(|(i, w)| linear(w[0], w[1], vb.pp(format!("l{i}")))).collect::<Result<_>>()?;
        Ok(Self { layers, elu_alpha })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for (i, l) in self.layers.iter().enumerate() {
            h = l.forward(&h)?;
            if i + 1 < self.layers.len() {
                h = h.elu(self.elu_alpha)?;
            }
        }
        Ok(h)
    }

    fn dense_layers(&self) -> Result<Vec<DenseLayer>> {
        self.layers
            .iter()
            .map(|l| {
                let w = l.weight().to_vec2::<f32>()?;
                let bias = l.bias().map(|b| b.to_vec1::<f32>()).transpose()?.unwrap_or_else(|| vec![0.0; w.len()]);
                Ok(DenseLayer { inputs: w[0].len(), outputs: w.len(), weight: w.concat(), bias })
            })
            .collect()
    }
}

/// PyTorch's `nn.Linear` initialisation, U(±1/√fan_in) for weights and biases, drawn from
/// `seed` in the order of the variables' names.
fn seed_weights(varmap: &VarMap, seed: u64) -> Result<()> {
    let mut rng = SeededRng::new(seed);
    let data = varmap.data().lock().expect("varmap lock");
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let dims = var.dims().to_vec();
        // weight: (out, in); bias: (out,) of a layer whose weight is named alike.
        let fan_in = if dims.len() == 2 { dims[1] } else { data[&name.replace(".bias", ".weight")].dims()[1] };
        let bound = 1.0 / (fan_in as f64).sqrt();
        let values: Vec<f32> = (0..var.elem_count()).map(|_| rng.symmetric(bound) as f32).collect();
        var.set(&Tensor::from_vec(values, dims, var.device())?)?;
    }
    Ok(())
}

/// One iteration's samples, env-major: sample `e * steps + t` is env `e`'s step `t`.
#[derive(Clone, Debug, Default)]
pub struct Batch {
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub logp: Vec<f32>,
    pub rewards: Vec<f32>,
    /// The step ended in a fall (no bootstrap).
    pub terminal: Vec<bool>,
    /// The step ended the episode for any reason (the next sample starts a new one).
    pub episode_end: Vec<bool>,
    /// Observation after each env's last step (bootstrap).
    pub last_obs: Vec<f32>,
    /// The critic's extra inputs of each sample (simulator truth, training only) and after
    /// each env's last step.
    pub privileged: Vec<f32>,
    pub last_privileged: Vec<f32>,
    /// For time-limit ends: the observation and privileged inputs they bootstrap from, by
    /// sample index.
    pub truncated: Vec<(usize, Vec<f32>, Vec<f32>)>,
    pub envs: usize,
    pub steps: usize,
}

impl Batch {
    /// Appends `other`'s envs after this batch's (same `steps`), shifting its truncation indices.
    pub fn append(&mut self, other: Batch) {
        let offset = self.rewards.len();
        self.envs += other.envs;
        self.steps = other.steps;
        self.obs.extend(other.obs);
        self.actions.extend(other.actions);
        self.logp.extend(other.logp);
        self.rewards.extend(other.rewards);
        self.terminal.extend(other.terminal);
        self.episode_end.extend(other.episode_end);
        self.last_obs.extend(other.last_obs);
        self.privileged.extend(other.privileged);
        self.last_privileged.extend(other.last_privileged);
        self.truncated.extend(other.truncated.into_iter().map(|(i, o, p)| (i + offset, o, p)));
    }
}

/// Losses and statistics of one update.
#[derive(Clone, Copy, Debug, Default)]
pub struct UpdateStats {
    pub surrogate: f64,
    pub value: f64,
    pub entropy: f64,
    pub smooth_temporal: f64,
    pub smooth_spatial: f64,
    pub smooth_three: f64,
    pub smooth_value: f64,
    pub symmetry: f64,
    pub kl: f64,
    pub learning_rate: f64,
}

/// What [`Learner::load`] found in a checkpoint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Restored {
    /// Everything, Adam's moments included: the updates continue as if never stopped.
    WithOptimizer,
    /// An older checkpoint without the optimiser's state: Adam's moments restart.
    WithoutOptimizer,
}

pub struct Learner {
    varmap: VarMap,
    actor: Mlp,
    critic: Mlp,
    log_std: Var,
    opt: Adam,
    pub normalizer: Normalizer,
    /// The critic's privileged inputs, normalised on their own.
    pub privileged_normalizer: Normalizer,
    obs_size: usize,
    privileged_size: usize,
    act_size: usize,
    device: Device,
    lr: f64,
    mirror: Option<Mirror>,
}

/// The left-right mirror of the observation (raw rows, before normalisation) and of the
/// actor's output (as an `act × act` matrix on the right of the output rows).
struct Mirror {
    observation: SignedPermutation,
    action: Tensor,
}

const LN_2PI: f64 = 1.837_877_066_409_345_3;

/// `log N(action; mean, diag(std²))`, summed over the dimensions: what collection records
/// for an action it sampled (plain f64, no tensors on the collector threads). The update's
/// `Learner::log_prob` is the same density on tensors; a test holds them equal.
pub fn gaussian_log_prob(action: &[f64], mean: &[f64], std: &[f64]) -> f64 {
    action
        .iter()
        .zip(mean)
        .zip(std)
        .map(|((a, m), s)| {
            let z = (a - m) / s;
            -0.5 * z * z - s.ln() - 0.5 * LN_2PI
        })
        .sum()
}

impl Learner {
    /// Networks initialised from `seed` (candle cannot seed its CPU generator: the weights are
    /// drawn here, so that a run is reproducible).
    /// The critic sees the observation and `privileged_size` more inputs (asymmetric
    /// actor-critic: the simulator's truth the robot does not measure, e.g. the base's
    /// linear velocity); the actor, which is deployed, sees the observation only.
    pub fn new(obs_size: usize, privileged_size: usize, act_size: usize, net: &NetworkParams, learning_rate: f64, seed: u64) -> Result<Self> {
        let (hidden, elu_alpha) = (&net.hidden, net.elu_alpha);
        let device = Device::Cpu;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
        let sizes = |inputs: usize, out: usize| std::iter::once(inputs).chain(hidden.iter().copied()).chain(std::iter::once(out)).collect::<Vec<_>>();
        let actor = Mlp::new(vb.pp("actor"), &sizes(obs_size, act_size), elu_alpha)?;
        let critic = Mlp::new(vb.pp("critic"), &sizes(obs_size + privileged_size, 1), elu_alpha)?;
        let log_std = Var::from_tensor(&Tensor::full(net.init_log_std as f32, act_size, &device)?)?;
        let mut vars: Vec<(String, Var)> = varmap.data().lock().expect("varmap lock").iter().map(|(n, v)| (n.clone(), v.clone())).collect();
        vars.push(("log_std".to_owned(), log_std.clone()));
        let opt = Adam::new(vars, learning_rate)?;
        seed_weights(&varmap, seed)?;
        let out = format!("actor.l{}", hidden.len());
        for (name, var) in varmap.data().lock().expect("varmap lock").iter() {
            if name.starts_with(&format!("{out}.")) {
                var.set(&(var.as_tensor() * net.output_gain)?)?;
            }
        }
        Ok(Self {
            varmap,
            actor,
            critic,
            log_std,
            opt,
            normalizer: Normalizer::new(obs_size),
            privileged_normalizer: Normalizer::new(privileged_size),
            obs_size,
            privileged_size,
            act_size,
            device,
            lr: learning_rate,
            mirror: None,
        })
    }

    /// Enables the symmetry loss `‖π(M s) − A π(s)‖²` (weight `ppo.symmetry`): `observation`
    /// mirrors a raw observation row, `action` the actor's output.
    pub fn set_mirror(&mut self, observation: SignedPermutation, action: &SignedPermutation) -> Result<()> {
        if observation.len() != self.obs_size || action.len() != self.act_size {
            candle_core::bail!(
                "mirror sizes {}/{} for an observation of {} and an action of {}",
                observation.len(),
                action.len(),
                self.obs_size,
                self.act_size
            );
        }
        // Column i of the matrix is the mirrored output's element i: rows · A = mirrored rows.
        let n = self.act_size;
        let mut matrix = vec![0f32; n * n];
        for i in 0..n {
            let mut unit = vec![0.0; n];
            unit[i] = 1.0;
            for (j, v) in action.apply(&unit).into_iter().enumerate() {
                matrix[i * n + j] = v as f32;
            }
        }
        let action = Tensor::from_vec(matrix, (n, n), &self.device)?;
        self.mirror = Some(Mirror { observation, action });
        Ok(())
    }

    /// Writes the networks (`networks.safetensors`), Adam's moments (`optimizer.safetensors`)
    /// and the rest of the learner's state (`learner.json`: normalisers, log-std, learning
    /// rate, Adam's step count) to `dir`.
    pub fn save(&self, dir: &std::path::Path) -> std::result::Result<(), Box<dyn std::error::Error + Send + Sync>> {
        std::fs::create_dir_all(dir)?;
        self.varmap.save(dir.join("networks.safetensors"))?;
        self.opt.save(&dir.join("optimizer.safetensors"))?;
        let state = serde_json::json!({
            "adam_steps": self.opt.steps(),
            "normalizer": {"mean": self.normalizer.mean, "var": self.normalizer.var, "count": self.normalizer.count},
            "privileged_normalizer": {"mean": self.privileged_normalizer.mean, "var": self.privileged_normalizer.var, "count": self.privileged_normalizer.count},
            "log_std": self.log_std()?,
            "learning_rate": self.lr,
        });
        std::fs::write(dir.join("learner.json"), serde_json::to_string_pretty(&state)?)?;
        Ok(())
    }

    /// Restores what [`save`](Self::save) wrote (the networks must have the same shapes).
    pub fn load(&mut self, dir: &std::path::Path) -> std::result::Result<Restored, Box<dyn std::error::Error + Send + Sync>> {
        self.varmap.load(dir.join("networks.safetensors"))?;
        let state: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("learner.json"))?)?;
        let floats = |v: &serde_json::Value| -> Vec<f64> { v.as_array().map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect()).unwrap_or_default() };
        let normalizer = |key: &str, size: usize| -> Option<Normalizer> {
            let n = &state[key];
            let (mean, var) = (floats(&n["mean"]), floats(&n["var"]));
            (mean.len() == size && var.len() == size).then(|| Normalizer { mean, var, count: n["count"].as_f64().unwrap_or(1.0) })
        };
        let log_std: Vec<f32> = floats(&state["log_std"]).into_iter().map(|v| v as f32).collect();
        let (Some(obs), Some(privileged)) = (normalizer("normalizer", self.obs_size), normalizer("privileged_normalizer", self.privileged_size)) else {
            return Err(
                format!("{}: sizes do not match this network ({} observations, {} privileged)", dir.display(), self.obs_size, self.privileged_size).into()
            );
        };
        if log_std.len() != self.act_size {
            return Err(format!("{}: {} actions saved, this network has {}", dir.display(), log_std.len(), self.act_size).into());
        }
        (self.normalizer, self.privileged_normalizer) = (obs, privileged);
        self.log_std.set(&Tensor::from_vec(log_std, self.act_size, &self.device)?)?;
        self.lr = state["learning_rate"].as_f64().unwrap_or(self.lr);
        self.opt.set_learning_rate(self.lr);
        // A checkpoint from before the moments were kept restarts them (the caller says so).
        match state["adam_steps"].as_u64() {
            Some(steps) => {
                self.opt.load(&dir.join("optimizer.safetensors"), steps as usize)?;
                Ok(Restored::WithOptimizer)
            }
            None => Ok(Restored::WithoutOptimizer),
        }
    }

    /// Starts the actor from an exported policy (a fine-tune): its layers and its baked-in
    /// observation normalisation, held as if measured over `normalizer_count` samples so the
    /// new rollouts move it slowly. The critic, log-std and optimiser stay fresh.
    pub fn warm_start_actor(&mut self, parts: &l04_policy::export::MlpParts, normalizer_count: f64) -> std::result::Result<(), String> {
        let ours = self.actor.dense_layers().map_err(|e| e.to_string())?;
        let shape = |l: &[DenseLayer]| l.iter().map(|l| (l.inputs, l.outputs)).collect::<Vec<_>>();
        if shape(&ours) != shape(&parts.layers) {
            return Err(format!("the model's layers {:?} are not this network's {:?} (train.yaml's hidden sizes)", shape(&parts.layers), shape(&ours)));
        }
        if (f64::from(parts.elu_alpha) - self.actor.elu_alpha).abs() > 1e-6 {
            return Err(format!("the model's ELU alpha {} is not train.yaml's {}", parts.elu_alpha, self.actor.elu_alpha));
        }
        let Some((mean, std)) = &parts.normalize else { return Err("the model has no observation normalisation to start from".into()) };
        let data = self.varmap.data().lock().expect("varmap lock");
        for (k, l) in parts.layers.iter().enumerate() {
            let set = |name: String, values: &[f32], dims: &[usize]| -> std::result::Result<(), String> {
                let var = data.get(&name).ok_or_else(|| format!("no variable {name}"))?;
                let t = Tensor::from_slice(values, dims, &self.device).map_err(|e| e.to_string())?;
                var.set(&t).map_err(|e| format!("{name}: {e}"))
            };
            set(format!("actor.l{k}.weight"), &l.weight, &[l.outputs, l.inputs])?;
            set(format!("actor.l{k}.bias"), &l.bias, &[l.outputs])?;
        }
        self.normalizer = Normalizer {
            mean: mean.iter().map(|&v| f64::from(v)).collect(),
            var: std.iter().map(|&v| f64::from(v).powi(2)).collect(),
            count: normalizer_count,
        };
        Ok(())
    }

    pub fn log_std(&self) -> Result<Vec<f32>> {
        self.log_std.as_tensor().to_vec1::<f32>()
    }

    /// The actor as ONNX (normalisation baked in), with `metadata` (the contract).
    pub fn export_actor(&self, metadata: &std::collections::BTreeMap<String, String>) -> Result<Vec<u8>> {
        let layers = self.actor.dense_layers()?;
        let mean: Vec<f32> = self.normalizer.mean.iter().map(|&v| v as f32).collect();
        let std: Vec<f32> = self.normalizer.std().iter().map(|&v| v as f32).collect();
        Ok(mlp_to_onnx(&MlpExport { layers: &layers, elu_alpha: self.actor.elu_alpha as f32, normalize: Some((&mean, &std)), metadata, producer: "l04_train" }))
    }

    fn tensor(&self, rows: &[f32], width: usize) -> Result<Tensor> {
        Tensor::from_slice(rows, (rows.len() / width, width), &self.device)
    }

    /// The critic's input: normalised observations `obs_n` (rows) beside the normalised
    /// privileged inputs of the raw rows `privileged`.
    fn critic_input(&self, obs_n: &Tensor, privileged: &[f32]) -> Result<Tensor> {
        if self.privileged_size == 0 {
            return Ok(obs_n.clone());
        }
        let p = self.tensor(&self.privileged_normalizer.apply(privileged), self.privileged_size)?;
        Tensor::cat(&[obs_n, &p], 1)
    }

    /// V(s) of raw observations and privileged inputs (normalised here).
    pub fn values(&self, raw_obs: &[f32], privileged: &[f32]) -> Result<Vec<f32>> {
        if raw_obs.is_empty() {
            return Ok(Vec::new());
        }
        let x = self.tensor(&self.normalizer.apply(raw_obs), self.obs_size)?;
        self.critic.forward(&self.critic_input(&x, privileged)?)?.flatten_all()?.to_vec1::<f32>()
    }

    fn log_prob(&self, mean: &Tensor, actions: &Tensor) -> Result<Tensor> {
        let log_std = self.log_std.as_tensor().unsqueeze(0)?;
        let z = actions.sub(mean)?.broadcast_div(&log_std.exp()?)?;
        let per = (z.sqr()? * -0.5)?.broadcast_sub(&log_std)?;
        per.sum(D::Minus1)? - 0.5 * LN_2PI * self.act_size as f64
    }

    /// GAE advantages and returns for `batch` (values from the critic before the update).
    pub fn advantages(&self, batch: &Batch, ppo: &PpoParams) -> Result<(Vec<f32>, Vec<f32>)> {
        let values = self.values(&batch.obs, &batch.privileged)?;
        let last = self.values(&batch.last_obs, &batch.last_privileged)?;
        let scale = ppo.reward_scale as f32;
        let mut rewards: Vec<f32> = batch.rewards.iter().map(|r| r * scale).collect();
        // A time-limit end is not a failure: bootstrap it from the state it ended in.
        let trunc_obs: Vec<f32> = batch.truncated.iter().flat_map(|(_, o, _)| o.iter().copied()).collect();
        let trunc_priv: Vec<f32> = batch.truncated.iter().flat_map(|(_, _, p)| p.iter().copied()).collect();
        for ((i, _, _), v) in batch.truncated.iter().zip(self.values(&trunc_obs, &trunc_priv)?) {
            rewards[*i] += (ppo.gamma as f32) * v;
        }
        let (g, l) = (ppo.gamma as f32, ppo.lambda as f32);
        let mut adv = vec![0.0f32; rewards.len()];
        for e in 0..batch.envs {
            let mut next_adv = 0.0;
            let mut next_value = last[e];
            for t in (0..batch.steps).rev() {
                let i = e * batch.steps + t;
                let cont = if batch.episode_end[i] { 0.0 } else { 1.0 };
                let delta = rewards[i] + g * next_value * cont - values[i];
                next_adv = delta + g * l * cont * next_adv;
                adv[i] = next_adv;
                next_value = values[i];
            }
        }
        let returns = adv.iter().zip(&values).map(|(a, v)| a + v).collect();
        Ok((adv, returns))
    }

    /// PPO epochs over `batch` with the smooth regularisation; adapts the learning rate by KL.
    /// With `train_actor` false only the critic learns (a
    /// fine-tune's first iterations, while its fresh critic catches up with the actor): the
    /// actor, log-std and learning rate stay as they are.
    pub fn update(&mut self, batch: &Batch, ppo: &PpoParams, smooth: &SmoothnessParams, rng: &mut SeededRng, train_actor: bool) -> Result<UpdateStats> {
        let (adv, returns) = self.advantages(batch, ppo)?;
        let n = adv.len();
        let mean = adv.iter().sum::<f32>() / n as f32;
        let std = (adv.iter().map(|a| (a - mean).powi(2)).sum::<f32>() / n as f32).sqrt().max(1e-6);
        let adv: Vec<f32> = adv.iter().map(|a| (a - mean) / std).collect();
        let obs_n = self.normalizer.apply(&batch.obs);
        let mirror = self.mirror.as_ref().filter(|_| ppo.symmetry != 0.0);
        let mirrored_n = mirror.map(|m| self.normalizer.apply(&m.observation.apply_rows(&batch.obs)));
        // Neighbours in time: the next and previous sample of the same episode (or itself).
        let same_episode_next = |i: usize| i % batch.steps + 1 < batch.steps && !batch.episode_end[i];
        let next: Vec<usize> = (0..n).map(|i| if same_episode_next(i) { i + 1 } else { i }).collect();
        let prev: Vec<usize> = (0..n).map(|i| if i % batch.steps > 0 && !batch.episode_end[i - 1] { i - 1 } else { i }).collect();
        let mut stats = UpdateStats::default();
        let mut count = 0.0;
        let mb = (n / ppo.minibatches.max(1)).max(1);
        for _ in 0..ppo.epochs {
            let mut order: Vec<usize> = (0..n).collect();
            for i in (1..n).rev() {
                order.swap(i, (rng.uniform() * (i + 1) as f64) as usize);
            }
            for chunk in order.chunks(mb) {
                let gather = |src: &[f32], width: usize, idx: &mut dyn Iterator<Item = usize>| -> Vec<f32> {
                    idx.flat_map(|i| src[i * width..(i + 1) * width].iter().copied()).collect()
                };
                let m = chunk.len();
                let o = self.tensor(&gather(&obs_n, self.obs_size, &mut chunk.iter().copied()), self.obs_size)?;
                let o_next = self.tensor(&gather(&obs_n, self.obs_size, &mut chunk.iter().map(|&i| next[i])), self.obs_size)?;
                let o_prev = self.tensor(&gather(&obs_n, self.obs_size, &mut chunk.iter().map(|&i| prev[i])), self.obs_size)?;
                let a = self.tensor(&gather(&batch.actions, self.act_size, &mut chunk.iter().copied()), self.act_size)?;
                let lp_old = Tensor::from_iter(chunk.iter().map(|&i| batch.logp[i]), &self.device)?;
                let ad = Tensor::from_iter(chunk.iter().map(|&i| adv[i]), &self.device)?;
                let ret = Tensor::from_iter(chunk.iter().map(|&i| returns[i]), &self.device)?;

                let mu = self.actor.forward(&o)?;
                let lp = self.log_prob(&mu, &a)?;
                let ratio = (&lp - &lp_old)?.exp()?;
                let clipped = ratio.clamp(1.0 - ppo.clip, 1.0 + ppo.clip)?;
                let surrogate = ratio.mul(&ad)?.minimum(&clipped.mul(&ad)?)?.mean_all()?.neg()?;
                let privileged = gather(&batch.privileged, self.privileged_size, &mut chunk.iter().copied());
                let v = self.critic.forward(&self.critic_input(&o, &privileged)?)?.flatten_all()?;
                let value_loss = (&v - &ret)?.sqr()?.mean_all()?;
                let entropy = (self.log_std.as_tensor().sum_all()? + 0.5 * (1.0 + LN_2PI) * self.act_size as f64)?;

                // Smooth regularisation (paper 4.3) on the first `k` rows of the shuffled
                // minibatch; a term weighted 0 is not computed.
                let zero = Tensor::new(0.0f32, &self.device)?;
                let k = ((m as f64 * smooth.batch_fraction).ceil() as usize).clamp(1, m);
                let (o_k, mu_k, v_k) = (o.narrow(0, 0, k)?, mu.narrow(0, 0, k)?, v.narrow(0, 0, k)?);
                let (temporal, three) = if smooth.temporal != 0.0 || smooth.three_policy != 0.0 {
                    let mu_next = self.actor.forward(&o_next.narrow(0, 0, k)?)?;
                    let mu_prev = self.actor.forward(&o_prev.narrow(0, 0, k)?)?;
                    let temporal = (&mu_k - &mu_next)?.sqr()?.sum(D::Minus1)?.mean_all()?;
                    let three = ((&mu_next - (&mu_k * 2.0)?)? + &mu_prev)?.sqr()?.sum(D::Minus1)?.mean_all()?;
                    (temporal, three)
                } else {
                    (zero.clone(), zero.clone())
                };
                // The mirrored state's answer is the mirrored answer (gradient through both).
                let symmetry = match (mirror, &mirrored_n) {
                    (Some(m), Some(rows)) => {
                        let o_m = self.tensor(&gather(rows, self.obs_size, &mut chunk.iter().copied()), self.obs_size)?;
                        (self.actor.forward(&o_m)? - mu.matmul(&m.action)?)?.sqr()?.sum(D::Minus1)?.mean_all()?
                    }
                    _ => zero.clone(),
                };
                let (spatial, value_smooth) = if smooth.spatial != 0.0 || smooth.value != 0.0 {
                    self.spatial_terms(&o_k, &privileged[..k * self.privileged_size], &mu_k, &v_k, k, smooth, rng)?
                } else {
                    (zero.clone(), zero)
                };

                let loss = if !train_actor {
                    (&value_loss * ppo.value)?
                } else {
                    (&surrogate + (&value_loss * ppo.value)? - (&entropy * ppo.entropy)?
                        + (&temporal * smooth.temporal)?
                        + (&spatial * smooth.spatial)?
                        + (&three * smooth.three_policy)?
                        + (&value_smooth * smooth.value)?
                        + (&symmetry * ppo.symmetry)?)?
                };
                self.opt.backward_step(&loss)?;

                let kl = (&lp_old - &lp)?.mean_all()?.to_scalar::<f32>()? as f64;
                if train_actor && kl > 2.0 * ppo.desired_kl {
                    self.lr = (self.lr / 1.5).max(1e-5);
                } else if train_actor && kl < 0.5 * ppo.desired_kl {
                    self.lr = (self.lr * 1.5).min(1e-2);
                }
                self.opt.set_learning_rate(self.lr);
                let s = |t: &Tensor| t.to_scalar::<f32>().map(f64::from);
                stats.surrogate += s(&surrogate)?;
                stats.value += s(&value_loss)?;
                stats.entropy += s(&entropy)?;
                stats.smooth_temporal += s(&temporal)?;
                stats.smooth_spatial += s(&spatial)?;
                stats.smooth_three += s(&three)?;
                stats.smooth_value += s(&value_smooth)?;
                stats.symmetry += s(&symmetry)?;
                stats.kl += kl;
                count += 1.0;
            }
        }
        for x in [
            &mut stats.surrogate,
            &mut stats.value,
            &mut stats.entropy,
            &mut stats.smooth_temporal,
            &mut stats.smooth_spatial,
            &mut stats.smooth_three,
            &mut stats.smooth_value,
            &mut stats.symmetry,
            &mut stats.kl,
        ] {
            *x /= count;
        }
        stats.learning_rate = self.lr;
        let _ = &self.varmap;
        Ok(stats)
    }

    /// The most policy-changing state s̃* in the L2 ball of radius ε around each state (paper
    /// 4.3; the ball replaces CAPS's Gaussian): from a uniform draw in the ball, `search_steps`
    /// steps of gradient ascent on ‖π(s̃) − π(s)‖² (each step ε·2.5/steps along the row's
    /// normalised gradient, projected back into the ball). Returns ‖π(s) − π(s̃*)‖² and
    /// ‖V(s) − V(s̃*)‖², the search itself held constant (no gradient through the choice).
    /// The privileged inputs are not perturbed (the robot does not measure them).
    #[allow(clippy::too_many_arguments)]
    fn spatial_terms(
        &self,
        o: &Tensor,
        privileged: &[f32],
        mu: &Tensor,
        v: &Tensor,
        m: usize,
        smooth: &SmoothnessParams,
        rng: &mut SeededRng,
    ) -> Result<(Tensor, Tensor)> {
        let perturbed = self.worst_in_ball(o, mu, m, smooth, rng)?;
        let mu_p = self.actor.forward(&perturbed)?;
        let v_p = self.critic.forward(&self.critic_input(&perturbed, privileged)?)?.flatten_all()?;
        let spatial = (mu_p - mu)?.sqr()?.sum(D::Minus1)?.mean_all()?;
        let value = (v_p - v)?.sqr()?.mean_all()?;
        Ok((spatial, value))
    }

    /// The search of [`spatial_terms`](Self::spatial_terms): s̃* for each of the `m` rows of
    /// `o` (the actor's output there: `mu`), a constant.
    fn worst_in_ball(&self, o: &Tensor, mu: &Tensor, m: usize, smooth: &SmoothnessParams, rng: &mut SeededRng) -> Result<Tensor> {
        let d = self.obs_size;
        let eps = smooth.epsilon;
        let mut delta = vec![0.0f32; m * d];
        for row in delta.chunks_mut(d) {
            let dir: Vec<f64> = (0..d).map(|_| rng.normal()).collect();
            let norm = dir.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
            // Uniform in the ball: radius ε·u^(1/d).
            let r = eps * rng.uniform().powf(1.0 / d as f64);
            for (x, y) in row.iter_mut().zip(&dir) {
                *x = (r * y / norm) as f32;
            }
        }
        let o_const = o.detach();
        let mu_const = mu.detach();
        let step = 2.5 * eps / smooth.search_steps.max(1) as f64;
        for _ in 0..smooth.search_steps {
            let dv = Var::from_tensor(&Tensor::from_vec(delta.clone(), (m, d), &self.device)?)?;
            let dist = (self.actor.forward(&(&o_const + dv.as_tensor())?)? - &mu_const)?.sqr()?.sum_all()?;
            let grads = dist.backward()?;
            let Some(g) = grads.get(dv.as_tensor()) else { break };
            let g = g.flatten_all()?.to_vec1::<f32>()?;
            for (row, grow) in delta.chunks_mut(d).zip(g.chunks(d)) {
                let gn = grow.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt();
                if gn > 1e-12 {
                    for (x, gx) in row.iter_mut().zip(grow) {
                        *x += (step * f64::from(*gx) / gn) as f32;
                    }
                }
                let norm = row.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt();
                if norm > eps {
                    row.iter_mut().for_each(|x| *x = (f64::from(*x) * eps / norm) as f32);
                }
            }
        }
        o_const + Tensor::from_vec(delta, (m, d), &self.device)?
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn net(hidden: &[usize], init_log_std: f64, output_gain: f64) -> NetworkParams {
        NetworkParams { hidden: hidden.to_vec(), elu_alpha: 1.0, init_log_std, output_gain }
    }

    #[test]
    fn a_fine_tune_starts_from_the_exported_actor_and_refuses_another_shape() {
        let mut a = Learner::new(4, 1, 2, &net(&[8], -0.5, 1.0), 1e-3, 11).unwrap();
        a.normalizer.update(&[1.0, 2.0, 3.0, 4.0, 2.0, 2.0, 2.0, 9.0]);
        let meta = std::collections::BTreeMap::new();
        let parts = l04_policy::export::onnx_to_mlp(&a.export_actor(&meta).unwrap()).unwrap();
        let mut b = Learner::new(4, 1, 2, &net(&[8], -1.0, 1.0), 1e-3, 12).unwrap();
        let x = [0.5f32, -1.0, 3.0, 2.0];
        let run = |l: &Learner| {
            let mut out = [0.0f32; 2];
            l04_policy::Mlp::from_bytes(&l.export_actor(&meta).unwrap()).unwrap().run(&x, &mut out).unwrap();
            out
        };
        assert_ne!(run(&a), run(&b));
        b.warm_start_actor(&parts, 1e6).unwrap();
        for (p, q) in run(&a).iter().zip(run(&b)) {
            assert!((p - q).abs() < 1e-5, "{:?} vs {:?}", run(&a), run(&b));
        }
        assert_eq!(b.normalizer.count, 1e6);
        assert_eq!(b.log_std().unwrap(), vec![-1.0; 2], "the log-std stays the fine-tune's own");
        let mut c = Learner::new(4, 1, 2, &net(&[16], -1.0, 1.0), 1e-3, 12).unwrap();
        assert!(c.warm_start_actor(&parts, 1e6).unwrap_err().contains("not this network's"));
    }

    #[test]
    fn a_saved_learner_loads_back_exactly() {
        let dir = std::env::temp_dir().join(format!("l04_train_ckpt_{}", std::process::id()));
        let mut a = Learner::new(4, 0, 2, &net(&[8], -0.5, 1.0), 1e-3, 11).unwrap();
        a.normalizer.update(&[1.0, 2.0, 3.0, 4.0, 2.0, 2.0, 2.0, 9.0]);
        a.save(&dir).unwrap();
        let mut b = Learner::new(4, 0, 2, &net(&[8], -1.0, 1.0), 1e-3, 12).unwrap();
        assert_ne!(a.export_actor(&Default::default()).unwrap(), b.export_actor(&Default::default()).unwrap());
        assert_eq!(b.load(&dir).unwrap(), Restored::WithOptimizer);
        assert_eq!(a.export_actor(&Default::default()).unwrap(), b.export_actor(&Default::default()).unwrap());
        assert_eq!(a.log_std().unwrap(), b.log_std().unwrap());
        // A checkpoint written before the optimiser's state was kept still loads, and says so.
        let json = dir.join("learner.json");
        let mut state: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        state.as_object_mut().unwrap().remove("adam_steps");
        std::fs::write(&json, state.to_string()).unwrap();
        std::fs::remove_file(dir.join("optimizer.safetensors")).unwrap();
        assert_eq!(b.load(&dir).unwrap(), Restored::WithoutOptimizer);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_searched_worst_case_changes_the_policy_more_than_a_random_draw_and_stays_in_the_ball() {
        let l = Learner::new(6, 0, 3, &net(&[16, 16], -1.0, 1.0), 1e-3, 3).unwrap();
        let mut rng = SeededRng::new(9);
        let m = 64;
        let rows: Vec<f32> = (0..m * 6).map(|_| rng.normal() as f32).collect();
        let o = l.tensor(&rows, 6).unwrap();
        let mu = l.actor.forward(&o).unwrap();
        let v = l.critic.forward(&o).unwrap().flatten_all().unwrap();
        let spatial = |steps: usize, eps: f64| {
            let smooth = SmoothnessParams { spatial: 1.0, value: 1.0, epsilon: eps, search_steps: steps, ..SMOOTH };
            let (s, _) = l.spatial_terms(&o, &[], &mu, &v, m, &smooth, &mut SeededRng::new(4)).unwrap();
            f64::from(s.to_scalar::<f32>().unwrap())
        };
        let (random, searched) = (spatial(0, 0.1), spatial(5, 0.1));
        assert!(searched > 2.0 * random, "searched {searched} vs a random draw {random}");
        // Every searched state lies in the ball (the 5 steps of 0.05 would leave it unprojected).
        let smooth = SmoothnessParams { epsilon: 0.1, search_steps: 5, ..SMOOTH };
        let found = l.worst_in_ball(&o, &mu, m, &smooth, &mut SeededRng::new(4)).unwrap();
        let radii = (found - &o).unwrap().sqr().unwrap().sum(D::Minus1).unwrap().sqrt().unwrap().to_vec1::<f32>().unwrap();
        assert!(radii.iter().all(|r| *r <= 0.1 + 1e-5) && radii.iter().any(|r| *r > 0.099), "{radii:?}");
    }

    #[test]
    fn one_seed_one_network() {
        let export = |seed| Learner::new(4, 0, 2, &net(&[8], -1.0, 1.0), 1e-3, seed).unwrap().export_actor(&Default::default()).unwrap();
        assert_eq!(export(5), export(5));
        assert_ne!(export(5), export(6));
    }

    #[test]
    fn the_output_gain_scales_only_the_actors_last_layer() {
        let x = [0.3f32, -1.0, 2.0, 0.5];
        let out = |gain| {
            let l = Learner::new(4, 0, 2, &net(&[8], -1.0, gain), 1e-3, 9).unwrap();
            let mu = l.actor.forward(&l.tensor(&x, 4).unwrap()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
            let v = l.critic.forward(&l.tensor(&x, 4).unwrap()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
            (mu, v)
        };
        let ((mu1, v1), (mu_small, v_small)) = (out(1.0), out(0.01));
        assert_eq!(v1, v_small, "the critic is not scaled");
        for (a, b) in mu1.iter().zip(&mu_small) {
            assert!((a * 0.01 - b).abs() < 1e-6, "{mu1:?} vs {mu_small:?}");
        }
    }

    #[test]
    fn the_normalizer_learns_mean_and_variance_in_batches() {
        let mut n = Normalizer::new(2);
        // Column 0: 1..=100, column 1: constant 5.
        let rows: Vec<f32> = (1..=100).flat_map(|i| [i as f32, 5.0]).collect();
        n.update(&rows[..100]);
        n.update(&rows[100..]);
        assert!((n.mean[0] - 50.5).abs() < 1e-3, "{:?}", n.mean);
        assert!((n.var[0] - 833.25).abs() < 0.5, "{:?}", n.var);
        assert!((n.mean[1] - 5.0).abs() < 1e-3 && n.std()[1] == 1e-2);
    }

    #[test]
    fn the_exported_actor_is_what_the_learner_computes() {
        let mut l = Learner::new(6, 0, 2, &net(&[8, 8], -1.0, 1.0), 1e-3, 7).unwrap();
        l.normalizer.update(&[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 2.0, 3.0, 4.0, 5.0, 6.0, 9.0]);
        let bytes = l.export_actor(&Default::default()).unwrap();
        let mut mlp = l04_policy::Mlp::from_bytes(&bytes).unwrap();
        let x = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0];
        let mut out = [0.0f32; 2];
        mlp.run(&x, &mut out).unwrap();
        let t = l.tensor(&l.normalizer.apply(&x), 6).unwrap();
        let mu = l.actor.forward(&t).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        for (a, b) in out.iter().zip(&mu) {
            assert!((a - b).abs() < 1e-4, "{out:?} vs {mu:?}");
        }
    }

    #[test]
    fn collection_and_update_compute_the_same_log_probability() {
        let l = Learner::new(3, 0, 4, &net(&[8], -0.7, 1.0), 1e-3, 5).unwrap();
        let std: Vec<f64> = l.log_std().unwrap().iter().map(|v| f64::from(v.exp())).collect();
        let mut rng = SeededRng::new(11);
        let rows = 5;
        let mean: Vec<f64> = (0..rows * 4).map(|_| rng.normal()).collect();
        let actions: Vec<f64> = mean.iter().zip(std.iter().cycle()).map(|(m, s)| m + s * rng.normal()).collect();
        let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let tensor = l.log_prob(&l.tensor(&f32s(&mean), 4).unwrap(), &l.tensor(&f32s(&actions), 4).unwrap()).unwrap();
        let on_tensors = tensor.to_vec1::<f32>().unwrap();
        for r in 0..rows {
            let k = r * 4..r * 4 + 4;
            let plain = gaussian_log_prob(&actions[k.clone()], &mean[k], &std);
            assert!((plain - f64::from(on_tensors[r])).abs() < 1e-4, "row {r}: {plain} vs {}", on_tensors[r]);
        }
    }

    /// One state, two actions tried: +1 (rewarded) and −1 (not), logged under a policy of mean
    /// `before` and std 1.
    fn advantaged_batch(s: [f32; 3], before: f32) -> Batch {
        let steps = 64;
        let mut batch = Batch { envs: 1, steps, last_obs: s.to_vec(), ..Batch::default() };
        for t in 0..steps {
            let a = if t % 2 == 0 { 1.0f32 } else { -1.0 };
            batch.obs.extend(s);
            batch.actions.push(a);
            // log N(a; mean, 1) under the policy that acted.
            batch.logp.push(gaussian_log_prob(&[f64::from(a)], &[f64::from(before)], &[1.0]) as f32);
            batch.rewards.push(if a > 0.0 { 1.0 } else { 0.0 });
            batch.terminal.push(true);
            batch.episode_end.push(true);
        }
        batch
    }

    const PPO: PpoParams = PpoParams {
        gamma: 0.99,
        lambda: 0.95,
        clip: 0.2,
        epochs: 20,
        minibatches: 1,
        learning_rate: 3e-3,
        desired_kl: 1.0,
        entropy: 0.0,
        value: 1.0,
        reward_scale: 1.0,
        symmetry: 0.0,
    };
    const SMOOTH: SmoothnessParams =
        SmoothnessParams { temporal: 0.0, spatial: 0.0, three_policy: 0.0, value: 0.0, epsilon: 0.1, search_steps: 3, batch_fraction: 1.0 };

    fn mean_at(l: &Learner, s: &[f32; 3]) -> f32 {
        l.actor.forward(&l.tensor(s, 3).unwrap()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap()[0]
    }

    #[test]
    fn ppo_raises_the_probability_of_advantaged_actions() {
        // After updates the mean moves to the rewarded action.
        let mut l = Learner::new(3, 0, 1, &net(&[8], 0.0, 1.0), 3e-3, 3).unwrap();
        let s = [0.1f32, 0.2, 0.3];
        let before = mean_at(&l, &s);
        l.update(&advantaged_batch(s, before), &PPO, &SMOOTH, &mut SeededRng::new(1), true).unwrap();
        let after = mean_at(&l, &s);
        assert!(after > before + 0.1, "mean {before} -> {after}");
    }

    #[test]
    fn a_critic_only_update_leaves_the_actor_and_its_learning_rate_alone() {
        let mut l = Learner::new(3, 0, 1, &net(&[8], 0.0, 1.0), 3e-3, 3).unwrap();
        let s = [0.1f32, 0.2, 0.3];
        let (before, value_before) = (mean_at(&l, &s), l.values(&s, &[]).unwrap());
        let (log_std, lr) = (l.log_std().unwrap(), l.lr);
        l.update(&advantaged_batch(s, before), &PPO, &SMOOTH, &mut SeededRng::new(1), false).unwrap();
        assert_eq!(mean_at(&l, &s), before, "the actor moved");
        assert_eq!((l.log_std().unwrap(), l.lr), (log_std, lr));
        assert_ne!(l.values(&s, &[]).unwrap(), value_before, "the critic did not learn: the test could not fail");
    }

    #[test]
    fn the_symmetry_loss_makes_the_mirrored_state_answer_the_mirrored_action() {
        // Observation [a, b, c] mirrors to [b, a, −c], the one action to its negative. The
        // same learner and batch with the weight 0 and 1: only the loss differs.
        let learner = || {
            let mut l = Learner::new(3, 0, 1, &net(&[8], 0.0, 1.0), 3e-3, 5).unwrap();
            l.set_mirror(SignedPermutation::new(vec![1, 0, 2], vec![1.0, 1.0, -1.0]).unwrap(), &SignedPermutation::new(vec![0], vec![-1.0]).unwrap()).unwrap();
            l
        };
        let states = [[0.3f32, -0.2, 0.5], [1.0, 0.4, -0.7], [-0.6, 0.1, 0.2]];
        let asymmetry = |l: &Learner| states.iter().map(|s| (mean_at(l, s) + mean_at(l, &[s[1], s[0], -s[2]])).abs()).sum::<f32>();
        let (mut off, mut on) = (learner(), learner());
        let mut batch = Batch { envs: 1, steps: 30, last_obs: states[0].to_vec(), ..Batch::default() };
        for t in 0..30 {
            batch.obs.extend(states[t % 3]);
            batch.actions.push(0.0);
            batch.logp.push(gaussian_log_prob(&[0.0], &[f64::from(mean_at(&off, &states[t % 3]))], &[1.0]) as f32);
            batch.rewards.push(0.0);
            batch.terminal.push(false);
            batch.episode_end.push(false);
        }
        let before = asymmetry(&on);
        off.update(&batch, &PPO, &SMOOTH, &mut SeededRng::new(1), true).unwrap();
        on.update(&batch, &PpoParams { symmetry: 1.0, ..PPO }, &SMOOTH, &mut SeededRng::new(1), true).unwrap();
        let (without, with) = (asymmetry(&off), asymmetry(&on));
        assert!(with < 0.3 * before && with < 0.3 * without, "asymmetry {before} -> {without} without the loss, {with} with it");
    }
}
