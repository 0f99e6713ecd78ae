//! Evaluating an exported policy in the training env (deterministic: the mean action, no
//! randomisation): what the walking tests will check over DDS, here fast and in-process.

use std::path::Path;

use l04_math::ACTION_SIZE;
use l04_policy::Mlp;

use crate::env::{L04Env, Termination};
use crate::trainer::TrainError;

/// One evaluation run's figures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation {
    pub command: [f64; 3],
    /// Simulated seconds walked (less than asked if it fell).
    pub walked_s: f64,
    pub fell: bool,
    /// Mean heading-frame forward/lateral speed and yaw rate over the run.
    pub mean_velocity: [f64; 3],
    /// Base displacement in the world plane from the start (m).
    pub drift_m: f64,
}

/// Runs `model` for `seconds` with `command` (zero residual if `model` is None: the
/// feedforward alone).
pub fn evaluate(params_dir: &Path, mjcf: &Path, model: Option<&[u8]>, command: [f64; 3], seconds: f64, seed: u64) -> Result<Evaluation, TrainError> {
    let mut env = L04Env::new(params_dir, mjcf)?;
    let mut mlp = model.map(Mlp::from_bytes).transpose()?;
    let mut obs: Vec<f32> = env.reset(seed, command)?.iter().map(|&v| v as f32).collect();
    let start = env.base_xy();
    let t0 = env.time_s();
    let (mut sum, mut n, mut fell) = ([0.0f64; 3], 0usize, false);
    let mut out = [0.0f32; ACTION_SIZE];
    while env.time_s() - t0 < seconds {
        if let Some(m) = mlp.as_mut() {
            m.run(&obs, &mut out)?;
        }
        let raw: [f64; ACTION_SIZE] = std::array::from_fn(|k| f64::from(out[k]));
        let (s, done) = env.step(&raw)?;
        sum[0] += s.velocity_xy_mps[0];
        sum[1] += s.velocity_xy_mps[1];
        sum[2] += s.yaw_rate_radps;
        n += 1;
        if done == Some(Termination::Fall) {
            fell = true;
            break;
        }
        obs = env.observe().map_err(TrainError::from)?.iter().map(|&v| v as f32).collect();
    }
    let end = env.base_xy();
    let k = n.max(1) as f64;
    Ok(Evaluation {
        command,
        walked_s: env.time_s() - t0,
        fell,
        mean_velocity: [sum[0] / k, sum[1] / k, sum[2] / k],
        drift_m: ((end[0] - start[0]).powi(2) + (end[1] - start[1]).powi(2)).sqrt(),
    })
}
