//! Low-pass filter between the 40 Hz IK targets and the 1 kHz PD (paper section 4.1:
//! sampling period 0.001 s, cutoff 4 Hz).
//!
//! # First order (default): exact discretisation
//! The continuous filter `H(s) = 1/(1 + s/ω_c)`, `ω_c = 2π f_c`, driven by a piecewise-
//! constant input, is sampled without approximation (step-invariant / zero-order hold):
//! ```text
//! p = exp(−ω_c·T)                 (T = sample period)
//! y_k = p·y_{k−1} + (1 − p)·u_k
//! ```
//! A unit step reaches `1 − p^(n+1)` after `n` samples, i.e. `1 − e^(−t/τ)` at the sample
//! instants with `τ = 1/ω_c` (39.79 ms at 4 Hz). The magnitude response is
//! `|H(e^{jωT})| = (1 − p)/|1 − p·e^{−jωT}|`, whose −3 dB point lies within 0.01 % of `f_c`
//! at 4 Hz / 1 kHz (see [`LowPassDesign::gain_at`]).
//!
//! # Second order: Butterworth
//! Bilinear transform with the cutoff pre-warped (`K = tan(π f_c T)`), so the −3 dB point is
//! exactly `f_c`; realised in transposed direct form II.

use serde::{Deserialize, Serialize};
use thiserror::Error;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterKind {
    FirstOrder,
    Butterworth2,
}

/// What the filter should be; [`LowPassDesign::coefficients`] turns it into numbers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LowPassDesign {
    pub kind: FilterKind,
    pub cutoff_hz: f64,
    pub sample_period_s: f64,
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum FilterError {
    #[error("cutoff_hz = {cutoff_hz} must be positive and below the Nyquist frequency {nyquist_hz} Hz")]
    Cutoff { cutoff_hz: f64, nyquist_hz: f64 },
    #[error("sample_period_s = {0} must be finite and positive")]
    Period(f64),
}

/// Difference-equation coefficients: `y = b0 u + b1 u₋₁ + b2 u₋₂ − a1 y₋₁ − a2 y₋₂`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Biquad {
    pub b0: f64,
    pub b1: f64,
    pub b2: f64,
    pub a1: f64,
    pub a2: f64,
}

impl LowPassDesign {
    pub fn validate(&self) -> Result<(), FilterError> {
        if !(self.sample_period_s.is_finite() && self.sample_period_s > 0.0) {
            return Err(FilterError::Period(self.sample_period_s));
        }
        let nyquist_hz = 0.5 / self.sample_period_s;
        if !(self.cutoff_hz.is_finite() && self.cutoff_hz > 0.0 && self.cutoff_hz < nyquist_hz) {
            return Err(FilterError::Cutoff { cutoff_hz: self.cutoff_hz, nyquist_hz });
        }
        Ok(())
    }

    /// The time constant `τ = 1/(2π f_c)` of the first-order filter.
    pub fn time_constant_s(&self) -> f64 {
        1.0 / (std::f64::consts::TAU * self.cutoff_hz)
    }

    pub fn coefficients(&self) -> Biquad {
        let t = self.sample_period_s;
        match self.kind {
            FilterKind::FirstOrder => {
                let p = (-std::f64::consts::TAU * self.cutoff_hz * t).exp();
                Biquad { b0: 1.0 - p, b1: 0.0, b2: 0.0, a1: -p, a2: 0.0 }
            }
            FilterKind::Butterworth2 => {
                let k = (std::f64::consts::PI * self.cutoff_hz * t).tan();
                let sqrt2 = std::f64::consts::SQRT_2;
                let norm = 1.0 / (1.0 + sqrt2 * k + k * k);
                let b0 = k * k * norm;
                Biquad { b0, b1: 2.0 * b0, b2: b0, a1: 2.0 * (k * k - 1.0) * norm, a2: (1.0 - sqrt2 * k + k * k) * norm }
            }
        }
    }

    /// Magnitude of the discrete frequency response at `freq_hz`.
    pub fn gain_at(&self, freq_hz: f64) -> f64 {
        let c = self.coefficients();
        let w = std::f64::consts::TAU * freq_hz * self.sample_period_s;
        // Evaluate numerator and denominator polynomials in z⁻¹ = e^{−jω}.
        let poly = |c0: f64, c1: f64, c2: f64| {
            let re = c0 + c1 * w.cos() + c2 * (2.0 * w).cos();
            let im = -c1 * w.sin() - c2 * (2.0 * w).sin();
            re.hypot(im)
        };
        poly(c.b0, c.b1, c.b2) / poly(1.0, c.a1, c.a2)
    }
}

/// A bank of `N` identical low-pass channels (one per joint), allocation-free per step.
#[derive(Clone, Debug)]
pub struct LowPass<const N: usize> {
    c: Biquad,
    s1: [f64; N],
    s2: [f64; N],
    output: [f64; N],
}

impl<const N: usize> LowPass<N> {
    /// Builds the filter at rest at `initial` (no start-up transient).
    pub fn new(design: LowPassDesign, initial: [f64; N]) -> Result<Self, FilterError> {
        design.validate()?;
        let mut filter = Self { c: design.coefficients(), s1: [0.0; N], s2: [0.0; N], output: initial };
        filter.reset(initial);
        Ok(filter)
    }

    /// Puts every channel in steady state at `value` (e.g. the measured pose on activation).
    pub fn reset(&mut self, value: [f64; N]) {
        let c = self.c;
        for i in 0..N {
            self.s2[i] = (c.b2 - c.a2) * value[i];
            self.s1[i] = (c.b1 - c.a1) * value[i] + self.s2[i];
        }
        self.output = value;
    }

    /// One sample: feeds `input`, returns the filtered output.
    #[inline]
    pub fn step(&mut self, input: &[f64; N]) -> &[f64; N] {
        let c = self.c;
        for i in 0..N {
            let u = input[i];
            let y = c.b0 * u + self.s1[i];
            self.s1[i] = c.b1 * u - c.a1 * y + self.s2[i];
            self.s2[i] = c.b2 * u - c.a2 * y;
            self.output[i] = y;
        }
        &self.output
    }

    pub fn output(&self) -> &[f64; N] {
        &self.output
    }
}
