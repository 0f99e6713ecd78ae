//! Names between ROS 2 and DDS: what DDS discovery and rmw_zenoh's keys carry, as ROS 2
//! names them. Pure functions; a leaf module.

/// `rt/joint_states` → `/joint_states`; `None` for DDS topics that are not ROS 2 topics
/// (services `rq/`/`rr/`, `ros_discovery_info`, ...).
pub fn ros_topic_name(dds_topic: &str) -> Option<String> {
    dds_topic.strip_prefix("rt/").filter(|t| !t.is_empty()).map(|t| format!("/{t}"))
}

/// `sensor_msgs::msg::dds_::JointState_` → `sensor_msgs/msg/JointState`.
pub fn ros_type_name(dds_type: &str) -> Option<String> {
    let (pkg, rest) = dds_type.split_once("::msg::dds_::")?;
    let name = rest.strip_suffix('_')?;
    (!pkg.is_empty() && !name.is_empty() && !name.contains("::")).then(|| format!("{pkg}/msg/{name}"))
}
