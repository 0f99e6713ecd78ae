//! A tiny seeded generator (xorshift64*) for reproducible sampling: the training reset rule
//! ([`crate::FirstSwing::Random`]), workspace sweeps in tests and benchmarks. Not for crypto.

use crate::range::Interval;

#[derive(Clone, Debug)]
pub struct SeededRng(u64);

/// What [`SeededRng::corrupt`] does to a byte string.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Corruption {
    Flips,
    Garbage,
    Cut,
}

impl Corruption {
    pub const ALL: [Corruption; 3] = [Corruption::Flips, Corruption::Garbage, Corruption::Cut];
}

impl SeededRng {
    pub fn new(seed: u64) -> Self {
        // xorshift has a fixed point at 0; any other seed is fine.
        Self(seed.max(1))
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `[iv.min, iv.max)`.
    pub fn in_interval(&mut self, iv: Interval) -> f64 {
        iv.min + self.uniform() * iv.width()
    }

    /// Uniform in `[-half_width, half_width)`: bounded noise.
    pub fn symmetric(&mut self, half_width: f64) -> f64 {
        (2.0 * self.uniform() - 1.0) * half_width
    }

    /// An index in `0..len` (0 for an empty range).
    pub fn index(&mut self, len: usize) -> usize {
        ((self.uniform() * len as f64) as usize).min(len.saturating_sub(1))
    }

    /// One seeded corruption of `bytes` in place, for the fuzz tests of the decoders and
    /// loaders (a failure reproduces from its seed): [`Corruption::Flips`] flips 1..=`max`
    /// bits, [`Corruption::Garbage`] overwrites 1..=`max` bytes from a random offset,
    /// [`Corruption::Cut`] truncates at a random offset.
    pub fn corrupt(&mut self, bytes: &mut Vec<u8>, kind: Corruption, max: usize) {
        match kind {
            Corruption::Flips => {
                for _ in 0..1 + (self.uniform() * max as f64) as usize {
                    let i = self.index(bytes.len());
                    bytes[i] ^= 1 << ((self.uniform() * 8.0) as u32).min(7);
                }
            }
            Corruption::Garbage => {
                let (i, n) = (self.index(bytes.len()), 1 + (self.uniform() * max as f64) as usize);
                for b in bytes.iter_mut().skip(i).take(n) {
                    *b = (self.uniform() * 256.0) as u8;
                }
            }
            Corruption::Cut => {
                let i = self.index(bytes.len());
                bytes.truncate(i);
            }
        }
    }

    /// Standard normal (Box–Muller): the policy's exploration noise.
    pub fn normal(&mut self) -> f64 {
        let u = 1.0 - self.uniform(); // (0, 1]: ln is finite
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_draws_have_zero_mean_and_unit_variance() {
        let mut rng = SeededRng::new(3);
        let xs: Vec<f64> = (0..100_000).map(|_| rng.normal()).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.01 && (var - 1.0).abs() < 0.02, "mean {mean}, var {var}");
    }
}
