//! The receiving side's logic, without DDS: what a taken sample becomes in the bag, which
//! topics discovery adds, and the `/diagnostics` status. The runtime (main.rs) owns the raw
//! subscriptions, the poll and the clock, and feeds these plain values.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use std::sync::atomic::Ordering;

use l04_bag::{MessageMeta, QosProfile, TopicMetadata, TypeCatalog};
use l04_msgs::diagnostic_msgs::{DiagnosticStatus, KeyValue};
use l04_ros::raw::{DiscoveredPublisher, RawSample};

use crate::{QueueError, QueuedMessage, RecorderConfig, TopicTracker, WriterShared, adapt_to_offers, offered_profile, subscription_qos};

/// One subscribed topic's state (its subscription stays with the runtime).
#[derive(Debug)]
pub struct RecordedTopic {
    pub name: String,
    pub type_name: String,
    pub latched: bool,
    /// What enters the bag; fixed at the first message (the offers known then).
    metadata: Option<Arc<TopicMetadata>>,
    pub tracker: TopicTracker,
    /// Samples DDS had but could not hand over.
    pub take_errors: u64,
}

impl RecordedTopic {
    pub fn new(name: &str, type_name: &str, latched: bool) -> Self {
        Self { name: name.to_owned(), type_name: type_name.to_owned(), latched, metadata: None, tracker: TopicTracker::default(), take_errors: 0 }
    }

    /// A sample taken from DDS into the writer's queue (`queue`), counted. At the topic's first
    /// message `offers` is asked for the publishers discovery knows now: their QoS goes into
    /// the bag with the topic. `Err(Stopped)`: the writer has ended.
    pub fn take(
        &mut self,
        sample: RawSample,
        offers: impl FnOnce() -> Vec<DiscoveredPublisher>,
        catalog: &TypeCatalog,
        queue: impl FnOnce(QueuedMessage) -> Result<(), QueueError>,
    ) -> Result<(), QueueError> {
        let topic = match &self.metadata {
            Some(m) => Arc::clone(m),
            None => {
                let offered: Vec<DiscoveredPublisher> = offers().into_iter().filter(|p| p.topic == self.name).collect();
                let m = Arc::new(self.topic_metadata(&offered, catalog));
                self.metadata = Some(Arc::clone(&m));
                m
            }
        };
        let meta = MessageMeta {
            log_time: sample.received_ns,
            publish_time: sample.source_ns.unwrap_or(sample.received_ns),
            // rosbag2's sequence field is 32 bits; DDS numbers fit for 2^32 messages a writer.
            sequence: sample.sequence as u32,
        };
        let (writer, sequence) = (sample.writer, sample.sequence);
        let queued = queue(QueuedMessage { topic, meta, data: sample.data });
        self.tracker.record(writer, sequence, queued.is_ok());
        match queued {
            Err(QueueError::Stopped) => Err(QueueError::Stopped),
            _ => Ok(()),
        }
    }

    /// The topic as it enters the bag: its type's hash and the offered QoS of `offers` (the
    /// subscription's own if discovery has not reported them yet).
    fn topic_metadata(&self, offers: &[DiscoveredPublisher], catalog: &TypeCatalog) -> TopicMetadata {
        let mut profiles: Vec<QosProfile> = offers.iter().map(|p| offered_profile(&p.qos)).collect();
        if profiles.is_empty() {
            let fallback = QosProfile::default();
            profiles.push(if self.latched { fallback.transient_local() } else { fallback });
        }
        TopicMetadata {
            name: self.name.clone(),
            type_name: self.type_name.clone(),
            serialization_format: "cdr".to_owned(),
            offered_qos_profiles: profiles,
            type_description_hash: catalog.type_hash(&self.type_name).unwrap_or_default(),
        }
    }
}

/// A topic discovery found that the recorder should subscribe.
#[derive(Clone, Debug, PartialEq)]
pub struct NewTopic {
    pub name: String,
    pub type_name: String,
    pub qos: ros2_client::QosProfile,
    pub latched: bool,
}

/// What DDS discovery reports, turned into topics to add (with `discover: true`): selected
/// by the patterns, of a type the message catalog knows, with the QoS adapted to the
/// publishers as `ros2 bag record` does. Each decision is logged once.
#[derive(Debug, Default)]
pub struct Discovery {
    /// Publishers last reported per recorded topic.
    announced: HashMap<String, usize>,
    /// Topics not recorded (unknown type, or the subscription failed): never tried again.
    refused: Vec<String>,
}

impl Discovery {
    pub fn review(&mut self, publishers: Vec<DiscoveredPublisher>, recorded: &[RecordedTopic], cfg: &RecorderConfig, catalog: &TypeCatalog) -> Vec<NewTopic> {
        let mut offers: BTreeMap<String, Vec<DiscoveredPublisher>> = BTreeMap::new();
        for p in publishers {
            offers.entry(p.topic.clone()).or_default().push(p);
        }
        let mut added = Vec::new();
        for (name, list) in offers {
            if recorded.iter().any(|t| t.name == name) {
                let n = list.len();
                if self.announced.insert(name.clone(), n) != Some(n) {
                    tracing::info!(topic = %name, publishers = n, "publishers on a recorded topic");
                }
                continue;
            }
            if !cfg.discover || !cfg.selection.selects(&name) || self.refused.contains(&name) {
                continue;
            }
            let Some(type_name) = list.iter().find_map(|p| p.type_name.clone()) else { continue };
            if catalog.definition(&type_name).is_err() {
                tracing::info!(topic = %name, %type_name, "not recorded: the type is not in the message catalog");
                self.refused.push(name);
                continue;
            }
            let offered: Vec<(bool, bool)> = list.iter().map(|p| (is_reliable(&p.qos), is_latched(&p.qos))).collect();
            let Some((reliable, latched)) = adapt_to_offers(&offered) else { continue };
            tracing::info!(topic = %name, %type_name, reliable, latched, "discovered: recording");
            added.push(NewTopic { qos: subscription_qos(reliable, latched, cfg.reader_depth), name, type_name, latched });
        }
        added
    }

    /// `topic` could not be subscribed: it is not tried again (one odd topic on the graph must
    /// not end the recording of the others).
    pub fn refuse(&mut self, topic: &str) {
        self.refused.push(topic.to_owned());
    }
}

fn is_reliable(q: &ros2_client::QosProfile) -> bool {
    matches!(q.reliability, ros2_client::qos::Reliability::Reliable { .. })
}

fn is_latched(q: &ros2_client::QosProfile) -> bool {
    q.durability == ros2_client::qos::Durability::TransientLocal
}

/// The recorder's `/diagnostics` status: the bag's counters and each topic's losses.
pub fn diagnostics_status(topics: &[RecordedTopic], cfg: &RecorderConfig, writer: &WriterShared, bag: &std::path::Path) -> DiagnosticStatus {
    let kv = |key: &str, value: String| KeyValue { key: key.to_owned(), value };
    let received: u64 = topics.iter().map(|t| t.tracker.counts.received).sum();
    let dropped: u64 = topics.iter().map(|t| t.tracker.counts.dropped).sum();
    let gaps: u64 = topics.iter().map(|t| t.tracker.counts.gaps).sum();
    let written = writer.written.load(Ordering::Relaxed);
    let mut values = vec![
        kv("bag", bag.display().to_string()),
        kv("messages_received", received.to_string()),
        kv("messages_written", written.to_string()),
        kv("messages_on_disk", writer.on_disk.load(Ordering::Relaxed).to_string()),
        kv("bytes_written", writer.bytes.load(Ordering::Relaxed).to_string()),
        kv("queued", received.saturating_sub(dropped).saturating_sub(written).to_string()),
        kv("dropped", dropped.to_string()),
        kv("gaps", gaps.to_string()),
        kv("compression", format!("{:?}", cfg.writer.compression).to_lowercase()),
    ];
    let per_topic: BTreeMap<&str, String> = topics
        .iter()
        .map(|t| {
            let c = &t.tracker.counts;
            (t.name.as_str(), format!("{} received, {} dropped, {} gaps", c.received, c.dropped, c.gaps))
        })
        .collect();
    values.extend(per_topic.into_iter().map(|(name, v)| kv(&format!("topic {name}"), v)));
    let (level, message) = if writer.failed.load(Ordering::Relaxed) {
        (DiagnosticStatus::ERROR, "bag writer failed")
    } else if dropped > 0 || gaps > 0 {
        (DiagnosticStatus::WARN, "recording, messages lost")
    } else {
        (DiagnosticStatus::OK, "recording")
    };
    DiagnosticStatus { level, name: "recorder: bag".to_owned(), message: message.to_owned(), hardware_id: "l04/recorder".to_owned(), values }
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;

    use l04_ros::topics;

    use super::*;
    use crate::RecorderParams;

    fn config(discover: bool, exclude: &[&str]) -> RecorderConfig {
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params/recorder.yaml");
        let mut overrides = vec![("discover".to_owned(), discover.to_string())];
        if !exclude.is_empty() {
            overrides.push(("exclude".to_owned(), format!("[{}]", exclude.join(", "))));
        }
        let source = l04_params::NodeParamsSource { files: vec![file], overrides };
        let p: RecorderParams = l04_params::read_node_params("/", "recorder", &source).unwrap();
        p.validate().unwrap()
    }

    fn publisher(topic: &str, type_name: Option<&str>, qos: ros2_client::QosProfile, writer: u8) -> DiscoveredPublisher {
        DiscoveredPublisher { topic: topic.to_owned(), type_name: type_name.map(str::to_owned), dds_type_name: String::new(), qos, writer: [writer; 16] }
    }

    fn sample(sequence: i64, received_ns: u64, source_ns: Option<u64>) -> RawSample {
        RawSample { data: vec![0, 1, 0, 0, sequence as u8], sequence, writer: [7; 16], received_ns, source_ns }
    }

    #[test]
    fn the_first_message_fixes_the_topic_with_the_offers_known_then() {
        let catalog = TypeCatalog::builtin();
        let mut t = RecordedTopic::new("/gait/state", "l04_msgs/msg/GaitState", false);
        let asked = Cell::new(0);
        let offers = || {
            asked.set(asked.get() + 1);
            vec![publisher("/gait/state", Some("l04_msgs/msg/GaitState"), l04_ros::qos::latched(), 1), publisher("/other", None, l04_ros::qos::control(), 2)]
        };
        let mut queued = Vec::new();
        t.take(sample(1, 50, Some(40)), offers, &catalog, |m| {
            queued.push(m);
            Ok(())
        })
        .unwrap();
        t.take(sample(2, 60, None), offers, &catalog, |m| {
            queued.push(m);
            Ok(())
        })
        .unwrap();
        assert_eq!(asked.get(), 1, "discovery is asked at the first message only");
        let first = &queued[0];
        assert!(Arc::ptr_eq(&first.topic, &queued[1].topic));
        assert_eq!(first.topic.offered_qos_profiles, [offered_profile(&l04_ros::qos::latched())], "only this topic's publisher");
        assert_eq!(first.topic.type_description_hash, catalog.type_hash("l04_msgs/msg/GaitState").unwrap());
        assert_eq!((first.meta.log_time, first.meta.publish_time, first.meta.sequence), (50, 40, 1));
        assert_eq!((queued[1].meta.publish_time, queued[1].data[4]), (60, 2), "no source time: the receive time");
        assert_eq!(t.tracker.counts.received, 2);
    }

    #[test]
    fn without_offers_the_topic_takes_the_subscriptions_own_qos() {
        let catalog = TypeCatalog::builtin();
        let mut t = RecordedTopic::new("/l04/mode", "l04_msgs/msg/ControlMode", true);
        let mut queued = Vec::new();
        t.take(sample(1, 5, None), Vec::new, &catalog, |m| {
            queued.push(m);
            Ok(())
        })
        .unwrap();
        assert_eq!(queued[0].topic.offered_qos_profiles, [QosProfile::default().transient_local()]);
    }

    #[test]
    fn a_full_queue_counts_a_drop_and_a_stopped_writer_ends_the_recording() {
        let catalog = TypeCatalog::builtin();
        let mut t = RecordedTopic::new("/joint_states", "sensor_msgs/msg/JointState", false);
        assert_eq!(t.take(sample(1, 1, None), Vec::new, &catalog, |_| Err(QueueError::Full)), Ok(()));
        assert_eq!(t.take(sample(2, 2, None), Vec::new, &catalog, |_| Err(QueueError::Stopped)), Err(QueueError::Stopped));
        assert_eq!((t.tracker.counts.received, t.tracker.counts.dropped), (2, 2));
    }

    #[test]
    fn discovery_adds_selected_topics_of_known_types_with_the_adapted_qos_once() {
        let catalog = TypeCatalog::builtin();
        let cfg = config(true, &["/secret/*"]);
        let recorded = vec![RecordedTopic::new("/joint_states", "sensor_msgs/msg/JointState", false)];
        let mut d = Discovery::default();
        let best_effort = l04_ros::qos::control().reliability_best_effort();
        let graph = || {
            vec![
                publisher("/joint_states", Some("sensor_msgs/msg/JointState"), l04_ros::qos::control(), 1),
                publisher("/camera/odom", Some("nav_msgs/msg/Odometry"), l04_ros::qos::control(), 2),
                publisher("/camera/odom", Some("nav_msgs/msg/Odometry"), best_effort.clone(), 3),
                publisher("/their/thing", Some("their_msgs/msg/Thing"), l04_ros::qos::control(), 4),
                publisher("/secret/odom", Some("nav_msgs/msg/Odometry"), l04_ros::qos::control(), 5),
                publisher("/untyped", None, l04_ros::qos::control(), 6),
            ]
        };
        let added = d.review(graph(), &recorded, &cfg, &catalog);
        assert_eq!(added.len(), 1, "{added:?}");
        assert_eq!((added[0].name.as_str(), added[0].type_name.as_str(), added[0].latched), ("/camera/odom", "nav_msgs/msg/Odometry", false));
        assert_eq!(added[0].qos, subscription_qos(false, false, cfg.reader_depth), "best effort: one publisher is");
        // The runtime could not subscribe it: it is not offered again, nor is the unknown type.
        d.refuse("/camera/odom");
        assert!(d.review(graph(), &recorded, &cfg, &catalog).is_empty());
        assert!(Discovery::default().review(graph(), &recorded, &config(false, &[]), &catalog).is_empty(), "discover: false");
    }

    #[test]
    fn diagnostics_warn_on_losses_and_fail_with_the_writer() {
        let cfg = config(false, &[]);
        let shared = WriterShared::default();
        let mut t = RecordedTopic::new(&topics::JOINT_STATES.info().ros_name(), "sensor_msgs/msg/JointState", false);
        t.tracker.record([1; 16], 1, true);
        let bag = std::path::Path::new("bag");
        let status = diagnostics_status(std::slice::from_ref(&t), &cfg, &shared, bag);
        assert_eq!(status.level, DiagnosticStatus::OK);
        assert!(status.values.iter().any(|kv| kv.key == "topic /joint_states" && kv.value == "1 received, 0 dropped, 0 gaps"));
        t.tracker.record([1; 16], 3, true);
        assert_eq!(diagnostics_status(std::slice::from_ref(&t), &cfg, &shared, bag).level, DiagnosticStatus::WARN, "a sequence gap");
        shared.failed.store(true, Ordering::Relaxed);
        assert_eq!(diagnostics_status(&[t], &cfg, &shared, bag).level, DiagnosticStatus::ERROR);
    }
}
