//! Velocity commands (`/cmd_vel`: forward, lateral, yaw rate) as the robot accepts them:
//! finite, each component inside its limits. The policy node and the remote gateway apply
//! the same rule (the gateway with the stricter remote limits).

/// `[vx m/s, vy m/s, wz rad/s]` clamped to `[min, max]` per component (limits as loaded:
/// `min ≤ 0 ≤ max`); `None` if any component is not finite (the caller keeps its previous
/// command and counts a refusal).
pub fn clamp_velocity_command(v: [f64; 3], min: [f64; 3], max: [f64; 3]) -> Option<[f64; 3]> {
    if v.iter().any(|x| !x.is_finite()) {
        return None;
    }
    Some(std::array::from_fn(|k| v[k].clamp(min[k].min(0.0), max[k].max(0.0))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_clamp_each_to_its_limit_and_nan_is_refused() {
        let (min, max) = ([-0.3, -0.3, -1.0], [0.6, 0.3, 1.0]);
        assert_eq!(clamp_velocity_command([2.0, -1.0, 0.1], min, max), Some([0.6, -0.3, 0.1]));
        assert_eq!(clamp_velocity_command([-2.0, 1.0, -0.1], min, max), Some([-0.3, 0.3, -0.1]));
        assert_eq!(clamp_velocity_command([f64::NAN, 0.0, 0.0], min, max), None);
        assert_eq!(clamp_velocity_command([0.0, f64::INFINITY, 0.0], min, max), None);
    }
}
