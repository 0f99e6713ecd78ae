//! The simulator's ground truth as ROS messages: `sim/odom` (the base's pose and twist) and
//! `sim/feet` (the virtual foot points in the base frame), from plain values.

use l04_msgs::builtin_interfaces::Time;
use l04_msgs::geometry_msgs::{Point, Pose, PoseArray, Quaternion, Twist, Vector3};
use l04_msgs::nav_msgs::Odometry;
use l04_msgs::std_msgs::Header;

/// The base's state as MuJoCo's free joint gives it: world position, orientation (w, x, y, z),
/// world linear velocity, angular velocity in the base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseState {
    pub position_m: [f64; 3],
    pub quat_wxyz: [f64; 4],
    pub linear_world_mps: [f64; 3],
    pub angular_base_radps: [f64; 3],
}

/// `sim/odom`: pose in `world`, twist in the child frame `base` (nav_msgs/Odometry's
/// convention), so the linear velocity is turned into the base frame.
pub fn odometry(stamp: Time, base: &BaseState) -> Odometry {
    let [x, y, z] = base.position_m;
    let [qw, qx, qy, qz] = base.quat_wxyz;
    let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz));
    let v = r.inverse() * nalgebra::Vector3::from(base.linear_world_mps);
    let [wx, wy, wz] = base.angular_base_radps;
    let mut odom = Odometry { header: Header { stamp, frame_id: "world".into() }, child_frame_id: "base".into(), ..Odometry::default() };
    odom.pose.pose = Pose { position: Point { x, y, z }, orientation: Quaternion { x: qx, y: qy, z: qz, w: qw } };
    odom.twist.twist = Twist { linear: Vector3 { x: v.x, y: v.y, z: v.z }, angular: Vector3 { x: wx, y: wy, z: wz } };
    odom
}

/// `sim/feet`: the two foot points (left, right) in the base frame, FLU.
pub fn feet(stamp: Time, feet_base_flu: [[f64; 3]; 2]) -> PoseArray {
    let poses = feet_base_flu.map(|[x, y, z]| Pose { position: Point { x, y, z }, orientation: Quaternion::default() });
    PoseArray { header: Header { stamp, frame_id: "base".into() }, poses: poses.to_vec() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_twist_is_in_the_base_frame_and_the_pose_in_the_world() {
        // Yawed +90°: the base's x axis is the world's y. Moving along world +x is moving to
        // the base's right (−y).
        let half = std::f64::consts::FRAC_PI_4;
        let base = BaseState {
            position_m: [1.0, 2.0, 0.8],
            quat_wxyz: [half.cos(), 0.0, 0.0, half.sin()],
            linear_world_mps: [0.3, 0.0, 0.0],
            angular_base_radps: [0.0, 0.0, 0.5],
        };
        let odom = odometry(Time { sec: 3, nanosec: 0 }, &base);
        let v = &odom.twist.twist.linear;
        assert!(v.x.abs() < 1e-12 && (v.y + 0.3).abs() < 1e-12 && v.z.abs() < 1e-12, "{v:?}");
        assert_eq!(odom.twist.twist.angular.z, 0.5);
        assert_eq!((odom.pose.pose.position.x, odom.pose.pose.position.y), (1.0, 2.0));
        assert_eq!((odom.header.frame_id.as_str(), odom.child_frame_id.as_str()), ("world", "base"));
    }

    #[test]
    fn the_feet_are_left_then_right_in_the_base_frame() {
        let msg = feet(Time::default(), [[0.1, 0.12, -0.7], [-0.1, -0.12, -0.69]]);
        assert_eq!(msg.header.frame_id, "base");
        assert_eq!(msg.poses.len(), 2);
        assert_eq!((msg.poses[0].position.y, msg.poses[1].position.z), (0.12, -0.69));
    }
}
