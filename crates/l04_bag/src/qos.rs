//! QoS profiles as rosbag2 stores them: the channel metadata `offered_qos_profiles` (a YAML
//! string) and the same list in `metadata.yaml`'s topic metadata.
//!
//! Version 9 of the metadata writes the policies as rmw's names (`keep_last`, `reliable`, ...);
//! version 8 and older wrote their integer values, and both are read.
//!
//! The two copies must be equal: the `rosbags` Python reader matches a file's channels to
//! metadata.yaml's topics by QoS and yields nothing for a topic whose QoS differs. The writer
//! and the repair therefore render both from the same [`QosProfile`] values.

use yaml_serde::Value;

use crate::yaml::{self, Node};

/// `rmw_qos_history_policy_e`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum History {
    SystemDefault,
    KeepLast,
    KeepAll,
    Unknown,
}

/// `rmw_qos_reliability_policy_e`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Reliability {
    SystemDefault,
    Reliable,
    BestEffort,
    Unknown,
    BestAvailable,
}

/// `rmw_qos_durability_policy_e`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Durability {
    SystemDefault,
    TransientLocal,
    Volatile,
    Unknown,
    BestAvailable,
}

/// `rmw_qos_liveliness_policy_e`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Liveliness {
    SystemDefault,
    Automatic,
    /// Deprecated in rmw; kept so that old bags read back unchanged.
    ManualByNode,
    ManualByTopic,
    Unknown,
    BestAvailable,
}

/// Generates the name/number mapping of one policy enum: rmw's string (as version 9 writes it)
/// and its C enum value (as version 8 wrote it), in declaration order.
macro_rules! policy {
    ($ty:ident { $($variant:ident = $value:literal, $name:literal;)* } unknown = $unknown:ident) => {
        impl $ty {
            /// rmw's name of the policy (`rmw_qos_*_policy_to_str`).
            pub fn as_str(self) -> &'static str {
                match self { $(Self::$variant => $name,)* }
            }

            /// The value of rmw's C enum.
            pub fn as_int(self) -> u64 {
                match self { $(Self::$variant => $value,)* }
            }

            /// From rmw's name; an unrecognised name is `Unknown`, as rmw maps it.
            pub fn from_name(name: &str) -> Self {
                match name { $($name => Self::$variant,)* _ => Self::$unknown }
            }

            /// From the C enum value (metadata version 8 and older).
            pub fn from_int(value: u64) -> Self {
                match value { $($value => Self::$variant,)* _ => Self::$unknown }
            }

            fn from_value(value: Option<&Value>) -> Result<Self, String> {
                match value {
                    Some(Value::String(s)) => Ok(Self::from_name(s)),
                    Some(Value::Number(n)) => n.as_u64().map(Self::from_int).ok_or_else(|| format!("bad {} value {n}", stringify!($ty))),
                    other => Err(format!("missing or non-scalar {}: {other:?}", stringify!($ty))),
                }
            }
        }
    };
}

policy!(History { SystemDefault = 0, "system_default"; KeepLast = 1, "keep_last"; KeepAll = 2, "keep_all"; Unknown = 3, "unknown"; } unknown = Unknown);
policy!(Reliability { SystemDefault = 0, "system_default"; Reliable = 1, "reliable"; BestEffort = 2, "best_effort"; Unknown = 3, "unknown"; BestAvailable = 4, "best_available"; } unknown = Unknown);
policy!(Durability { SystemDefault = 0, "system_default"; TransientLocal = 1, "transient_local"; Volatile = 2, "volatile"; Unknown = 3, "unknown"; BestAvailable = 4, "best_available"; } unknown = Unknown);
policy!(Liveliness { SystemDefault = 0, "system_default"; Automatic = 1, "automatic"; ManualByNode = 2, "manual_by_node"; ManualByTopic = 3, "manual_by_topic"; Unknown = 4, "unknown"; BestAvailable = 5, "best_available"; } unknown = Unknown);

/// `rmw_time_t`: a QoS duration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct QosDuration {
    pub sec: u64,
    pub nsec: u64,
}

impl QosDuration {
    /// `RMW_DURATION_INFINITE`, what DDS discovery reports for "no deadline / lifespan / lease".
    pub const INFINITE: Self = Self { sec: 9_223_372_036, nsec: 854_775_807 };
    /// `RMW_DURATION_UNSPECIFIED`.
    pub const UNSPECIFIED: Self = Self { sec: 0, nsec: 0 };

    fn node(self) -> Node {
        Node::map([("sec", Node::Uint(self.sec)), ("nsec", Node::Uint(self.nsec))])
    }

    fn from_value(value: Option<&Value>, what: &str) -> Result<Self, String> {
        let field =
            |key: &str| value.and_then(|v| v.get(key)).and_then(Value::as_u64).ok_or_else(|| format!("{what}.{key} missing or not an unsigned integer"));
        Ok(Self { sec: field("sec")?, nsec: field("nsec")? })
    }
}

/// One offered QoS profile of a topic's publisher.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct QosProfile {
    pub history: History,
    pub depth: u64,
    pub reliability: Reliability,
    pub durability: Durability,
    pub deadline: QosDuration,
    pub lifespan: QosDuration,
    pub liveliness: Liveliness,
    pub liveliness_lease_duration: QosDuration,
    pub avoid_ros_namespace_conventions: bool,
}

impl Default for QosProfile {
    /// What `ros2 bag record` writes for a default (reliable, volatile) publisher found through
    /// DDS discovery: discovery carries no history, so history `unknown` with depth 0, and
    /// infinite durations.
    fn default() -> Self {
        Self {
            history: History::Unknown,
            depth: 0,
            reliability: Reliability::Reliable,
            durability: Durability::Volatile,
            deadline: QosDuration::INFINITE,
            lifespan: QosDuration::INFINITE,
            liveliness: Liveliness::Automatic,
            liveliness_lease_duration: QosDuration::INFINITE,
            avoid_ros_namespace_conventions: false,
        }
    }
}

impl QosProfile {
    /// This profile with best-effort reliability (sensor data).
    pub fn best_effort(self) -> Self {
        Self { reliability: Reliability::BestEffort, ..self }
    }

    /// This profile with transient-local durability (latched state).
    pub fn transient_local(self) -> Self {
        Self { durability: Durability::TransientLocal, ..self }
    }

    /// This profile with a known keep-last history of `depth`.
    pub fn keep_last(self, depth: u64) -> Self {
        Self { history: History::KeepLast, depth, ..self }
    }

    /// The map rosbag2 (metadata version 9) writes for one profile, in its key order.
    pub(crate) fn node(&self) -> Node {
        Node::map([
            ("history", Node::str(self.history.as_str())),
            ("depth", Node::Uint(self.depth)),
            ("reliability", Node::str(self.reliability.as_str())),
            ("durability", Node::str(self.durability.as_str())),
            ("deadline", self.deadline.node()),
            ("lifespan", self.lifespan.node()),
            ("liveliness", Node::str(self.liveliness.as_str())),
            ("liveliness_lease_duration", self.liveliness_lease_duration.node()),
            ("avoid_ros_namespace_conventions", Node::Bool(self.avoid_ros_namespace_conventions)),
        ])
    }

    fn from_value(value: &Value) -> Result<Self, String> {
        let depth = value.get("depth").and_then(Value::as_u64).ok_or("depth missing or not an unsigned integer")?;
        let avoid = value.get("avoid_ros_namespace_conventions").and_then(Value::as_bool).ok_or("avoid_ros_namespace_conventions missing or not a bool")?;
        Ok(Self {
            history: History::from_value(value.get("history"))?,
            depth,
            reliability: Reliability::from_value(value.get("reliability"))?,
            durability: Durability::from_value(value.get("durability"))?,
            deadline: QosDuration::from_value(value.get("deadline"), "deadline")?,
            lifespan: QosDuration::from_value(value.get("lifespan"), "lifespan")?,
            liveliness: Liveliness::from_value(value.get("liveliness"))?,
            liveliness_lease_duration: QosDuration::from_value(value.get("liveliness_lease_duration"), "liveliness_lease_duration")?,
            avoid_ros_namespace_conventions: avoid,
        })
    }
}

/// The YAML list node of `profiles` (metadata.yaml, version 9).
pub(crate) fn profiles_node(profiles: &[QosProfile]) -> Node {
    Node::Seq(profiles.iter().map(QosProfile::node).collect())
}

/// The channel metadata value `offered_qos_profiles`: the list as yaml-cpp dumps it
/// (`rosbag2_storage::serialize_rclcpp_qos_vector`).
pub fn profiles_to_yaml(profiles: &[QosProfile]) -> String {
    yaml::dump(&profiles_node(profiles))
}

/// Parses `offered_qos_profiles` as found in a channel's metadata (a YAML string) or, already
/// parsed, in metadata.yaml (a list, or in version 8 and older a string holding the list).
pub(crate) fn profiles_from_value(value: &Value) -> Result<Vec<QosProfile>, String> {
    match value {
        Value::Null => Ok(Vec::new()),
        Value::String(s) => profiles_from_yaml(s),
        Value::Sequence(items) => items.iter().map(QosProfile::from_value).collect(),
        other => Err(format!("offered_qos_profiles is neither a list nor a string: {other:?}")),
    }
}

/// Parses the channel metadata value `offered_qos_profiles`; an empty string is no profile.
pub fn profiles_from_yaml(text: &str) -> Result<Vec<QosProfile>, String> {
    if text.trim().is_empty() {
        return Ok(Vec::new());
    }
    let value: Value = yaml_serde::from_str(text).map_err(|e| format!("offered_qos_profiles is not YAML: {e}"))?;
    match value {
        Value::Sequence(_) | Value::Null => profiles_from_value(&value),
        other => Err(format!("offered_qos_profiles is not a list: {other:?}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_profile_dumps_like_rosbag2() {
        // The channel metadata of a default publisher in a Jazzy/Kilted bag.
        let expected = "- history: unknown\n  depth: 0\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false";
        assert_eq!(profiles_to_yaml(&[QosProfile::default()]), expected);
        assert_eq!(profiles_to_yaml(&[]), "[]");
    }

    #[test]
    fn round_trip_and_version_8_integers() {
        let profiles = vec![QosProfile::default(), QosProfile::default().best_effort().transient_local().keep_last(7)];
        assert_eq!(profiles_from_yaml(&profiles_to_yaml(&profiles)).unwrap(), profiles);
        // Humble (version 8) wrote the C enum values.
        let v8 = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false";
        assert_eq!(profiles_from_yaml(v8).unwrap(), vec![QosProfile::default()]);
        assert!(profiles_from_yaml("- history: keep_last").is_err());
        assert!(profiles_from_yaml("").unwrap().is_empty());
    }
}
