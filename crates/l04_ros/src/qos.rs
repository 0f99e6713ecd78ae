//! The suite's QoS presets. Publishers are reliable so that default (reliable) ROS 2
//! subscribers such as `ros2 topic echo` and rclpy match them; a full send window fails
//! the publish at once (counted) instead of blocking a 1 kHz loop.

use ros2_client::QosProfile;
use ros2_client::qos::{Durability, History, WhenFull};

/// 1 kHz control and sensor streams: the newest samples matter, a short queue absorbs a stall.
pub fn control() -> QosProfile {
    QosProfile::publisher_default().reliability_reliable(WhenFull::Fail).durability(Durability::Volatile).history(History::KeepLast { depth: 10 })
}

/// State a late joiner must still see (the mode): the last sample is kept for it.
pub fn latched() -> QosProfile {
    QosProfile::publisher_default().reliability_reliable(WhenFull::Fail).durability(Durability::TransientLocal).history(History::KeepLast { depth: 1 })
}

/// Slow streams (diagnostics, ground truth, /clock) and user commands, as `ros2 topic pub` sends them.
pub fn default() -> QosProfile {
    QosProfile::publisher_default().reliability_reliable(WhenFull::Fail).durability(Durability::Volatile).history(History::KeepLast { depth: 10 })
}

/// Services, as rclcpp's `rmw_qos_profile_services_default`.
pub fn services() -> QosProfile {
    QosProfile::publisher_default().reliability_reliable(WhenFull::DEFAULT).durability(Durability::Volatile).history(History::KeepLast { depth: 10 })
}
