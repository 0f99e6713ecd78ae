//! Adam over candle `Var`s with its state in the open, so that a checkpoint keeps it.
//!
//! candle_nn's `AdamW` keeps its moments private: a resumed run would restart them, and its
//! first steps (bias correction from step 1, moments from one gradient) would jolt a trained
//! policy. This is the same arithmetic as `AdamW` without weight decay (a test holds them
//! bit-identical), with the moments and the step count saved and restored.

use std::collections::HashMap;
use std::path::Path;

use candle_core::backprop::GradStore;
use candle_core::{Device, Tensor, Var};

type Result<T> = std::result::Result<T, candle_core::Error>;

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const EPS: f64 = 1e-8;

struct Moments {
    name: String,
    var: Var,
    first: Var,
    second: Var,
}

pub struct Adam {
    vars: Vec<Moments>,
    steps: usize,
    lr: f64,
}

impl Adam {
    /// `vars` by unique name (the name keys the saved moments).
    pub fn new(vars: Vec<(String, Var)>, lr: f64) -> Result<Self> {
        let vars = vars
            .into_iter()
            .map(|(name, var)| {
                let zeros = || Var::zeros(var.shape(), var.dtype(), var.device());
                Ok(Moments { first: zeros()?, second: zeros()?, name, var })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { vars, steps: 0, lr })
    }

    pub fn learning_rate(&self) -> f64 {
        self.lr
    }

    pub fn set_learning_rate(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// Updates taken so far (the bias correction's t).
    pub fn steps(&self) -> usize {
        self.steps
    }

    pub fn backward_step(&mut self, loss: &Tensor) -> Result<()> {
        let grads = loss.backward()?;
        self.step(&grads)
    }

    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.steps += 1;
        let t = i32::try_from(self.steps).unwrap_or(i32::MAX);
        let scale_m = 1.0 / (1.0 - BETA1.powi(t));
        let scale_v = 1.0 / (1.0 - BETA2.powi(t));
        for Moments { var, first, second, .. } in &self.vars {
            let Some(g) = grads.get(var) else { continue };
            let m = ((first.as_tensor() * BETA1)? + (g * (1.0 - BETA1))?)?;
            let v = ((second.as_tensor() * BETA2)? + (g.sqr()? * (1.0 - BETA2))?)?;
            let step = ((&m * scale_m)? / ((&v * scale_v)?.sqrt()? + EPS)?)?;
            var.set(&(var.as_tensor() - (step * self.lr)?)?)?;
            first.set(&m)?;
            second.set(&v)?;
        }
        Ok(())
    }

    /// Writes the moments (safetensors, `m.<name>` and `v.<name>`); the step count is the
    /// caller's to keep beside them.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut tensors = HashMap::new();
        for m in &self.vars {
            tensors.insert(format!("m.{}", m.name), m.first.as_tensor().clone());
            tensors.insert(format!("v.{}", m.name), m.second.as_tensor().clone());
        }
        candle_core::safetensors::save(&tensors, path)
    }

    /// Restores what [`save`](Self::save) wrote and the step count; every variable's moments
    /// must be there with its shape.
    pub fn load(&mut self, path: &Path, steps: usize) -> Result<()> {
        let saved = candle_core::safetensors::load(path, &Device::Cpu)?;
        let mut restored = Vec::with_capacity(self.vars.len());
        for m in &self.vars {
            let get = |key: String| -> Result<Tensor> {
                let t = saved.get(&key).ok_or_else(|| candle_core::Error::Msg(format!("{}: no `{key}`", path.display())))?;
                if t.shape() != m.var.shape() {
                    return Err(candle_core::Error::Msg(format!("{}: `{key}` is {:?}, the variable {:?}", path.display(), t.shape(), m.var.shape())));
                }
                t.to_dtype(m.var.dtype())
            };
            restored.push((get(format!("m.{}", m.name))?, get(format!("v.{}", m.name))?));
        }
        // All or nothing: a bad file leaves the optimiser as it was.
        for (m, (first, second)) in self.vars.iter().zip(restored) {
            m.first.set(&first)?;
            m.second.set(&second)?;
        }
        self.steps = steps;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use candle_core::DType;
    use candle_nn::{AdamW, Optimizer, ParamsAdamW};

    use super::*;

    /// A small non-convex loss with different gradients per element.
    fn loss(x: &Var) -> Tensor {
        let target = Tensor::new(&[0.3f32, -1.2, 2.0, 0.05], &Device::Cpu).unwrap();
        let d = x.as_tensor().sub(&target).unwrap();
        (d.sqr().unwrap() + d.sin().unwrap()).unwrap().sum_all().unwrap()
    }

    fn start() -> Var {
        Var::from_tensor(&Tensor::new(&[1.0f32, 0.5, -0.7, 3.0], &Device::Cpu).unwrap()).unwrap()
    }

    fn values(x: &Var) -> Vec<u32> {
        x.as_tensor().to_vec1::<f32>().unwrap().into_iter().map(f32::to_bits).collect()
    }

    #[test]
    fn the_steps_are_candles_adamw_without_weight_decay_bit_for_bit() {
        let (ours, theirs) = (start(), start());
        let mut adam = Adam::new(vec![("x".into(), ours.clone())], 0.05).unwrap();
        let mut reference = AdamW::new(vec![theirs.clone()], ParamsAdamW { lr: 0.05, weight_decay: 0.0, ..ParamsAdamW::default() }).unwrap();
        for _ in 0..20 {
            adam.backward_step(&loss(&ours)).unwrap();
            reference.backward_step(&loss(&theirs)).unwrap();
        }
        assert_eq!(values(&ours), values(&theirs));
        assert_ne!(values(&ours), values(&start()), "the steps moved nothing");
    }

    #[test]
    fn a_restored_optimiser_continues_exactly_where_the_saved_one_was() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("optimizer.safetensors");
        let straight = start();
        let mut a = Adam::new(vec![("x".into(), straight.clone())], 0.05).unwrap();
        for k in 0..10 {
            if k == 6 {
                a.save(&path).unwrap();
            }
            a.backward_step(&loss(&straight)).unwrap();
        }
        // Replay the first six steps to get the variable, then continue from the file.
        let resumed = start();
        let mut warm = Adam::new(vec![("x".into(), resumed.clone())], 0.05).unwrap();
        for _ in 0..6 {
            warm.backward_step(&loss(&resumed)).unwrap();
        }
        let mut b = Adam::new(vec![("x".into(), resumed.clone())], 0.05).unwrap();
        b.load(&path, 6).unwrap();
        for _ in 6..10 {
            b.backward_step(&loss(&resumed)).unwrap();
        }
        assert_eq!(values(&resumed), values(&straight));
        assert_eq!(b.steps(), 10);

        // Restarted moments (what a checkpoint without them gives) end elsewhere.
        let restarted = start();
        let mut c = Adam::new(vec![("x".into(), restarted.clone())], 0.05).unwrap();
        for _ in 0..6 {
            c.backward_step(&loss(&restarted)).unwrap();
        }
        let mut d = Adam::new(vec![("x".into(), restarted.clone())], 0.05).unwrap();
        for _ in 6..10 {
            d.backward_step(&loss(&restarted)).unwrap();
        }
        assert_ne!(values(&restarted), values(&straight));
    }

    #[test]
    fn a_file_for_another_network_is_refused_and_changes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("optimizer.safetensors");
        let small = Var::zeros(2, DType::F32, &Device::Cpu).unwrap();
        Adam::new(vec![("x".into(), small)], 0.1).unwrap().save(&path).unwrap();
        let x = start();
        let mut adam = Adam::new(vec![("x".into(), x.clone())], 0.1).unwrap();
        adam.backward_step(&loss(&x)).unwrap();
        let err = adam.load(&path, 99).unwrap_err().to_string();
        assert!(err.contains("`m.x`"), "{err}");
        assert_eq!(adam.steps(), 1);
        let mut other = Adam::new(vec![("y".into(), start())], 0.1).unwrap();
        assert!(other.load(&path, 1).unwrap_err().to_string().contains("no `m.y`"));
    }
}
