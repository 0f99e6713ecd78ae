//! Velocity commands (`/cmd_vel`: forward, lateral, yaw rate) as the robot accepts them:
//! finite, each component inside its limit. The policy node and the remote gateway apply
//! the same rule (the gateway with the stricter remote limits). [`YawTrim`] closes the
//! yaw-rate loop on the gyro while walking.

use serde::{Deserialize, Serialize};

/// `[vx m/s, vy m/s, wz rad/s]` clamped to `±max`; `None` if any component is not finite
/// (the caller keeps its previous command and counts a refusal).
pub fn clamp_velocity_command(v: [f64; 3], max: [f64; 3]) -> Option<[f64; 3]> {
    if v.iter().any(|x| !x.is_finite()) {
        return None;
    }
    Some(std::array::from_fn(|k| v[k].clamp(-max[k].abs(), max[k].abs())))
}

/// policy.yaml's `cmd_vel.yaw_trim`: an integral trim on the yaw rate the policy is asked
/// for while walking. Walking, the committed policy turns ~0.4 rad/s per rad/s asked and
/// drifts a few hundredths of a rad/s unasked (docs/training.md, "Yaw trim"); in place the
/// hip-yaw ratchet turns the robot and the trim stays off.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct YawTrimParams {
    /// Trim change per second per rad/s of yaw-rate error (0: off).
    pub gain_per_s: f64,
    /// Bound on the trim's size (rad/s).
    pub max_radps: f64,
    /// The trim works at forward commands at least this fast (m/s); slower, it releases.
    pub min_speed_mps: f64,
}

/// The trim's state: what it adds to the commanded yaw rate (rad/s).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct YawTrim {
    trim_radps: f64,
}

impl YawTrim {
    /// One policy step of `dt_s` for the smoothed `command` and the measured (world-frame)
    /// yaw rate: integrates the error while walking fast enough, else moves back to zero at
    /// `release_radps2`. A non-finite measurement holds the trim. Returns the trim.
    pub fn update(&mut self, p: &YawTrimParams, command: [f64; 3], yaw_rate_radps: f64, dt_s: f64, release_radps2: f64) -> f64 {
        let [vx, _, wz] = command;
        if p.gain_per_s > 0.0 && vx.abs() >= p.min_speed_mps {
            if yaw_rate_radps.is_finite() {
                let limit = p.max_radps.abs();
                self.trim_radps = (self.trim_radps + p.gain_per_s * (wz - yaw_rate_radps) * dt_s).clamp(-limit, limit);
            }
        } else {
            let step = release_radps2 * dt_s;
            self.trim_radps -= self.trim_radps.clamp(-step, step);
        }
        self.trim_radps
    }

    pub fn trim_radps(&self) -> f64 {
        self.trim_radps
    }

    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TRIM: YawTrimParams = YawTrimParams { gain_per_s: 1.0, max_radps: 0.3, min_speed_mps: 0.1 };

    #[test]
    fn the_yaw_trim_asks_against_an_unasked_turn_bounded_and_releases_when_slow() {
        let mut t = YawTrim::default();
        // Walking straight, turning left 0.05 rad/s unasked: the trim asks right.
        for _ in 0..40 {
            t.update(&TRIM, [0.3, 0.0, 0.0], 0.05, 0.025, 2.0);
        }
        assert!((t.trim_radps() + 0.05).abs() < 1e-12, "1 s of -0.05 error at 1/s: {}", t.trim_radps());
        // Asked 0.4 and turning 0.2: it adds, but never beyond max_radps.
        for _ in 0..400 {
            t.update(&TRIM, [0.3, 0.0, 0.4], 0.2, 0.025, 2.0);
        }
        assert_eq!(t.trim_radps(), 0.3);
        // A NaN gyro holds it.
        assert_eq!(t.update(&TRIM, [0.3, 0.0, 0.4], f64::NAN, 0.025, 2.0), 0.3);
        // In place (the ratchet's domain): back to zero at the release rate, 0.05 per step.
        assert!((t.update(&TRIM, [0.05, 0.0, 0.4], 0.0, 0.025, 2.0) - 0.25).abs() < 1e-12);
        for _ in 0..6 {
            t.update(&TRIM, [0.0, 0.0, 0.4], 0.0, 0.025, 2.0);
        }
        assert_eq!(t.trim_radps(), 0.0);
        // Off: nothing, whatever the error.
        let off = YawTrimParams { gain_per_s: 0.0, ..TRIM };
        assert_eq!(t.update(&off, [0.3, 0.0, 0.0], 1.0, 0.025, 2.0), 0.0);
    }

    #[test]
    fn components_clamp_each_to_its_limit_and_nan_is_refused() {
        assert_eq!(clamp_velocity_command([2.0, -1.0, 0.1], [0.6, 0.3, 1.0]), Some([0.6, -0.3, 0.1]));
        assert_eq!(clamp_velocity_command([f64::NAN, 0.0, 0.0], [0.6, 0.3, 1.0]), None);
        assert_eq!(clamp_velocity_command([0.0, f64::INFINITY, 0.0], [0.6, 0.3, 1.0]), None);
    }
}
