//! `metadata.yaml`, rosbag2's description of a bag (version 9, Jazzy and later), and the same
//! document stored in each MCAP file's `rosbag2` metadata record.
//!
//! Written in rosbag2's key order and layout (yaml-cpp's). Read leniently: versions 4 to 9,
//! QoS as a list or as an embedded YAML string, `custom_data` null or a map, missing late
//! fields defaulted, so that bags from Humble on and from the `rosbags` Python writer load.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::Path;

use serde::Deserialize;
use yaml_serde::Value;

use crate::error::{BagError, Context, Result};
use crate::qos::{self, QosProfile};
use crate::yaml::{self, Node};

/// The metadata version this crate writes.
pub const METADATA_VERSION: u32 = 9;
/// The file name inside a bag directory.
pub const METADATA_FILE: &str = "metadata.yaml";
/// `storage_identifier` of MCAP bags.
pub const STORAGE_ID: &str = "mcap";
/// `serialization_format` of ROS 2 messages.
pub const CDR: &str = "cdr";
/// What rosbag2 writes as the starting time of a bag or file without messages
/// (`std::chrono::nanoseconds::max()`).
pub const NO_MESSAGES_START: u64 = i64::MAX as u64;

/// A topic as `metadata.yaml` describes it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicMetadata {
    /// Fully qualified topic name, e.g. `/joint_states`.
    pub name: String,
    /// `pkg/msg/Name`.
    pub type_name: String,
    /// `cdr`.
    pub serialization_format: String,
    pub offered_qos_profiles: Vec<QosProfile>,
    /// `RIHS01_<hex>`, or empty when unknown (bags before Iron).
    pub type_description_hash: String,
}

/// A topic and how many messages the bag holds on it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicInformation {
    pub topic: TopicMetadata,
    pub message_count: u64,
}

/// One storage file of the bag.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileInformation {
    /// File name, relative to the bag directory.
    pub path: String,
    /// Earliest log time (ns since the epoch), [`NO_MESSAGES_START`] for an empty file.
    pub starting_time_ns: u64,
    pub duration_ns: u64,
    pub message_count: u64,
}

/// rosbag2's `BagMetadata`, as serialized in `metadata.yaml`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BagMetadata {
    pub version: u32,
    pub storage_identifier: String,
    /// Latest minus earliest log time (ns).
    pub duration_ns: u64,
    /// Earliest log time (ns since the epoch), [`NO_MESSAGES_START`] for an empty bag.
    pub starting_time_ns: u64,
    pub message_count: u64,
    pub topics: Vec<TopicInformation>,
    /// rosbag2's file/message compression. Empty for MCAP chunk compression, which is
    /// storage-internal (rosbag2 writes `""` there too when MCAP compresses its chunks).
    pub compression_format: String,
    pub compression_mode: String,
    pub relative_file_paths: Vec<String>,
    pub files: Vec<FileInformation>,
    pub custom_data: BTreeMap<String, String>,
    pub ros_distro: String,
}

impl BagMetadata {
    /// An empty bag: no topics, no files.
    pub fn empty(ros_distro: &str, custom_data: BTreeMap<String, String>) -> Self {
        Self {
            version: METADATA_VERSION,
            storage_identifier: STORAGE_ID.to_owned(),
            duration_ns: 0,
            starting_time_ns: NO_MESSAGES_START,
            message_count: 0,
            topics: Vec::new(),
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: Vec::new(),
            files: Vec::new(),
            custom_data,
            ros_distro: ros_distro.to_owned(),
        }
    }

    /// Last log time (ns), `None` for a bag without messages.
    pub fn end_time_ns(&self) -> Option<u64> {
        (self.message_count > 0).then(|| self.starting_time_ns.saturating_add(self.duration_ns))
    }

    /// The topic called `name`.
    pub fn topic(&self, name: &str) -> Option<&TopicInformation> {
        self.topics.iter().find(|t| t.topic.name == name)
    }

    /// The text of `metadata.yaml`.
    pub fn to_yaml(&self) -> String {
        yaml::dump(&Node::map([("rosbag2_bagfile_information", self.node())]))
    }

    /// The `serialized_metadata` of the `rosbag2` MCAP metadata record: the same document
    /// without the `rosbag2_bagfile_information` key.
    pub fn to_serialized(&self) -> String {
        yaml::dump(&self.node())
    }

    fn node(&self) -> Node {
        let nanos = |n: u64| Node::map([("nanoseconds", Node::Uint(n))]);
        let since_epoch = |n: u64| Node::map([("nanoseconds_since_epoch", Node::Uint(n))]);
        let topics = self
            .topics
            .iter()
            .map(|t| {
                Node::map([
                    (
                        "topic_metadata",
                        Node::map([
                            ("name", Node::str(&t.topic.name)),
                            ("type", Node::str(&t.topic.type_name)),
                            ("serialization_format", Node::str(&t.topic.serialization_format)),
                            ("offered_qos_profiles", qos::profiles_node(&t.topic.offered_qos_profiles)),
                            ("type_description_hash", Node::str(&t.topic.type_description_hash)),
                        ]),
                    ),
                    ("message_count", Node::Uint(t.message_count)),
                ])
            })
            .collect();
        let files = self
            .files
            .iter()
            .map(|f| {
                Node::map([
                    ("path", Node::str(&f.path)),
                    ("starting_time", since_epoch(f.starting_time_ns)),
                    ("duration", nanos(f.duration_ns)),
                    ("message_count", Node::Uint(f.message_count)),
                ])
            })
            .collect();
        // rosbag2 encodes an empty unordered_map as a null node.
        let custom_data =
            if self.custom_data.is_empty() { Node::Null } else { Node::Map(self.custom_data.iter().map(|(k, v)| (k.clone(), Node::str(v))).collect()) };
        Node::map([
            ("version", Node::Uint(u64::from(self.version))),
            ("storage_identifier", Node::str(&self.storage_identifier)),
            ("duration", nanos(self.duration_ns)),
            ("starting_time", since_epoch(self.starting_time_ns)),
            ("message_count", Node::Uint(self.message_count)),
            ("topics_with_message_count", Node::Seq(topics)),
            ("compression_format", Node::str(&self.compression_format)),
            ("compression_mode", Node::str(&self.compression_mode)),
            ("relative_file_paths", Node::Seq(self.relative_file_paths.iter().map(Node::str).collect())),
            ("files", Node::Seq(files)),
            ("custom_data", custom_data),
            ("ros_distro", Node::str(&self.ros_distro)),
        ])
    }

    /// Parses a `metadata.yaml` text (with the `rosbag2_bagfile_information` key) or a
    /// `serialized_metadata` text (without it).
    pub fn from_yaml(text: &str) -> std::result::Result<Self, String> {
        let value: Value = yaml_serde::from_str(text).map_err(|e| format!("not YAML: {e}"))?;
        let inner = value.get("rosbag2_bagfile_information").cloned().unwrap_or(value);
        let raw: RawMetadata = yaml_serde::from_value(inner).map_err(|e| format!("not rosbag2 metadata: {e}"))?;
        raw.into_metadata()
    }

    /// Reads `<dir>/metadata.yaml`.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join(METADATA_FILE);
        let text = fs::read_to_string(&path).at(&path)?;
        Self::from_yaml(&text).map_err(|reason| BagError::Metadata { path, reason })
    }

    /// Writes `<dir>/metadata.yaml` atomically (a temporary file, synced, then renamed), so a
    /// crash leaves either the old file or the new one.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let path = dir.join(METADATA_FILE);
        let tmp = dir.join(".metadata.yaml.tmp");
        let mut file = fs::File::create(&tmp).at(&tmp)?;
        file.write_all(self.to_yaml().as_bytes()).at(&tmp)?;
        file.sync_all().at(&tmp)?;
        fs::rename(&tmp, &path).at(&path)?;
        sync_dir(dir);
        Ok(())
    }
}

/// Makes a rename durable; failure only weakens power-loss safety, so it is logged, not fatal.
pub(crate) fn sync_dir(dir: &Path) {
    if let Err(e) = fs::File::open(dir).and_then(|d| d.sync_all()) {
        tracing::debug!(dir = %dir.display(), error = %e, "could not sync the bag directory");
    }
}

#[derive(Deserialize)]
struct RawNanos {
    nanoseconds: u64,
}

#[derive(Deserialize)]
struct RawSinceEpoch {
    nanoseconds_since_epoch: u64,
}

#[derive(Deserialize)]
struct RawTopicMetadata {
    name: String,
    #[serde(rename = "type")]
    type_name: String,
    serialization_format: String,
    #[serde(default)]
    offered_qos_profiles: Value,
    #[serde(default)]
    type_description_hash: Option<String>,
}

#[derive(Deserialize)]
struct RawTopic {
    topic_metadata: RawTopicMetadata,
    message_count: u64,
}

#[derive(Deserialize)]
struct RawFile {
    path: String,
    starting_time: RawSinceEpoch,
    duration: RawNanos,
    message_count: u64,
}

#[derive(Deserialize)]
struct RawMetadata {
    version: u32,
    storage_identifier: String,
    duration: RawNanos,
    starting_time: RawSinceEpoch,
    message_count: u64,
    #[serde(default)]
    topics_with_message_count: Option<Vec<RawTopic>>,
    #[serde(default)]
    compression_format: Option<String>,
    #[serde(default)]
    compression_mode: Option<String>,
    #[serde(default)]
    relative_file_paths: Option<Vec<String>>,
    #[serde(default)]
    files: Option<Vec<RawFile>>,
    #[serde(default)]
    custom_data: Option<BTreeMap<String, Value>>,
    #[serde(default)]
    ros_distro: Option<String>,
}

impl RawMetadata {
    fn into_metadata(self) -> std::result::Result<BagMetadata, String> {
        let topics = self
            .topics_with_message_count
            .unwrap_or_default()
            .into_iter()
            .map(|t| {
                let m = t.topic_metadata;
                let offered_qos_profiles = qos::profiles_from_value(&m.offered_qos_profiles).map_err(|e| format!("topic {}: {e}", m.name))?;
                Ok(TopicInformation {
                    topic: TopicMetadata {
                        name: m.name,
                        type_name: m.type_name,
                        serialization_format: m.serialization_format,
                        offered_qos_profiles,
                        type_description_hash: m.type_description_hash.unwrap_or_default(),
                    },
                    message_count: t.message_count,
                })
            })
            .collect::<std::result::Result<_, String>>()?;
        let custom_data = self
            .custom_data
            .unwrap_or_default()
            .into_iter()
            .map(|(k, v)| {
                let v = match v {
                    Value::String(s) => s,
                    Value::Null => String::new(),
                    other => yaml_serde::to_string(&other).map(|s| s.trim_end().to_owned()).unwrap_or_default(),
                };
                (k, v)
            })
            .collect();
        Ok(BagMetadata {
            version: self.version,
            storage_identifier: self.storage_identifier,
            duration_ns: self.duration.nanoseconds,
            starting_time_ns: self.starting_time.nanoseconds_since_epoch,
            message_count: self.message_count,
            topics,
            compression_format: self.compression_format.unwrap_or_default(),
            compression_mode: self.compression_mode.unwrap_or_default(),
            relative_file_paths: self.relative_file_paths.unwrap_or_default(),
            files: self
                .files
                .unwrap_or_default()
                .into_iter()
                .map(|f| FileInformation {
                    path: f.path,
                    starting_time_ns: f.starting_time.nanoseconds_since_epoch,
                    duration_ns: f.duration.nanoseconds,
                    message_count: f.message_count,
                })
                .collect(),
            custom_data,
            ros_distro: self.ros_distro.unwrap_or_default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> BagMetadata {
        let mut md = BagMetadata::empty("kilted", BTreeMap::new());
        md.duration_ns = 5;
        md.starting_time_ns = 1_700_000_000_000_000_000;
        md.message_count = 2;
        md.topics.push(TopicInformation {
            topic: TopicMetadata {
                name: "/chatter".into(),
                type_name: "std_msgs/msg/String".into(),
                serialization_format: CDR.into(),
                offered_qos_profiles: vec![QosProfile::default()],
                type_description_hash: "RIHS01_df66".into(),
            },
            message_count: 2,
        });
        md.relative_file_paths.push("bag_0.mcap".into());
        md.files.push(FileInformation { path: "bag_0.mcap".into(), starting_time_ns: md.starting_time_ns, duration_ns: 5, message_count: 2 });
        md
    }

    #[test]
    fn layout_matches_a_jazzy_metadata_yaml() {
        // Byte for byte the layout of a metadata.yaml written by `ros2 bag record -s mcap`.
        let expected = "rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 5
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  message_count: 2
  topics_with_message_count:
    - topic_metadata:
        name: /chatter
        type: std_msgs/msg/String
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_df66
      message_count: 2
  compression_format: \"\"
  compression_mode: \"\"
  relative_file_paths:
    - bag_0.mcap
  files:
    - path: bag_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1700000000000000000
      duration:
        nanoseconds: 5
      message_count: 2
  custom_data: ~
  ros_distro: kilted";
        assert_eq!(sample().to_yaml(), expected);
    }

    #[test]
    fn round_trips_and_reads_other_writers() {
        let mut md = sample();
        md.custom_data.insert("run".into(), "12".into());
        assert_eq!(BagMetadata::from_yaml(&md.to_yaml()).unwrap(), md);
        assert_eq!(BagMetadata::from_yaml(&md.to_serialized()).unwrap(), md);
        // The `rosbags` Python writer: `null` custom data, `''` strings, its own key order.
        let rosbags = "rosbag2_bagfile_information:\n  compression_format: ''\n  compression_mode: ''\n  custom_data: null\n  duration:\n    nanoseconds: 0\n  files: []\n  message_count: 0\n  relative_file_paths: []\n  ros_distro: rosbags\n  starting_time:\n    nanoseconds_since_epoch: 0\n  storage_identifier: mcap\n  topics_with_message_count: []\n  version: 9\n";
        let parsed = BagMetadata::from_yaml(rosbags).unwrap();
        assert_eq!(parsed.ros_distro, "rosbags");
        assert!(parsed.custom_data.is_empty() && parsed.topics.is_empty());
        assert!(BagMetadata::from_yaml("rosbag2_bagfile_information: {version: 9}").is_err());
    }
}
