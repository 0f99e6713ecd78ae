//! Velocity commands (`/cmd_vel`: forward, lateral, yaw rate) as the robot accepts them:
//! finite, each component inside its limit. The policy node and the remote gateway apply
//! the same rule (the gateway with the stricter remote limits).

/// `[vx m/s, vy m/s, wz rad/s]` clamped to `±max`; `None` if any component is not finite
/// (the caller keeps its previous command and counts a refusal).
pub fn clamp_velocity_command(v: [f64; 3], max: [f64; 3]) -> Option<[f64; 3]> {
    if v.iter().any(|x| !x.is_finite()) {
        return None;
    }
    Some(std::array::from_fn(|k| v[k].clamp(-max[k].abs(), max[k].abs())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_clamp_each_to_its_limit_and_nan_is_refused() {
        assert_eq!(clamp_velocity_command([2.0, -1.0, 0.1], [0.6, 0.3, 1.0]), Some([0.6, -0.3, 0.1]));
        assert_eq!(clamp_velocity_command([f64::NAN, 0.0, 0.0], [0.6, 0.3, 1.0]), None);
        assert_eq!(clamp_velocity_command([0.0, f64::INFINITY, 0.0], [0.6, 0.3, 1.0]), None);
    }
}
