//! Message ↔ math-type conversions used at the nodes' edges.

use l04_math::ImuSample;
use l04_msgs::geometry_msgs::{Quaternion, Vector3};
use l04_msgs::sensor_msgs::Imu;
use nalgebra::Vector3 as NVector3;

/// The IMU message as a sample; `None` if any value is non-finite or the quaternion is not
/// (close to) unit length — such a sample is refused, never normalised into something plausible.
pub fn imu_sample(msg: &Imu) -> Option<ImuSample> {
    let q = &msg.orientation;
    let orientation = l04_math::unit_quaternion_wxyz([q.w, q.x, q.y, q.z])?;
    let v = |v: &Vector3| NVector3::new(v.x, v.y, v.z);
    let sample = ImuSample { orientation, angular_velocity_radps: v(&msg.angular_velocity), linear_acceleration_mps2: v(&msg.linear_acceleration) };
    sample.is_finite().then_some(sample)
}

/// Writes a sample into an IMU message (header and covariances untouched).
pub fn fill_imu(msg: &mut Imu, s: &ImuSample) {
    let q = s.orientation.quaternion();
    msg.orientation = Quaternion { x: q.i, y: q.j, z: q.k, w: q.w };
    let v = |v: &NVector3<f64>| Vector3 { x: v.x, y: v.y, z: v.z };
    msg.angular_velocity = v(&s.angular_velocity_radps);
    msg.linear_acceleration = v(&s.linear_acceleration_mps2);
}

#[cfg(test)]
mod tests {
    use nalgebra::UnitQuaternion;

    use super::*;

    #[test]
    fn nan_or_non_unit_imu_is_refused() {
        let mut msg = Imu::default();
        fill_imu(
            &mut msg,
            &ImuSample {
                orientation: UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
                angular_velocity_radps: NVector3::new(1.0, 2.0, 3.0),
                linear_acceleration_mps2: NVector3::new(0.0, 0.0, 9.81),
            },
        );
        let back = imu_sample(&msg).unwrap();
        assert!((back.angular_velocity_radps.y - 2.0).abs() < 1e-15);
        let mut nan = msg.clone();
        nan.angular_velocity.x = f64::NAN;
        assert!(imu_sample(&nan).is_none());
        let mut zero = msg.clone();
        zero.orientation = Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 0.0 };
        assert!(imu_sample(&zero).is_none());
    }
}
