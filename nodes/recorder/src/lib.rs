//! # recorder — the suite's topics into a rosbag2 bag, off the control path
//!
//! The node takes every message as the CDR bytes the publisher sent (raw DDS readers,
//! [`l04_ros::raw`]: nothing is decoded or re-encoded), stamps it with its DDS receive time
//! and hands it to a bounded queue. One writer thread empties the queue into
//! [`l04_bag::BagWriter`] (serialization of the MCAP records, compression, disk I/O). The
//! receiving side never blocks: a full queue drops the message and counts it, so a slow disk
//! costs the recording its newest messages, never the publishers their acknowledgements (a
//! reliable DDS writer waits for its slowest reader's ACKs: a recorder that stopped taking
//! would fill the 1 kHz nodes' send windows).
//!
//! Which topics: `params/recorder.yaml` `topics` (names or glob patterns, `*` any characters,
//! `?` one), minus `exclude`. The suite's own topics ([`l04_ros::topics::ALL`]) are subscribed at start
//! with the suite's QoS, before their publishers exist, so a run started after the recorder
//! is recorded from its first message. With `discover: true` any other topic a publisher
//! offers that matches, and whose type the message catalog knows, is subscribed when DDS
//! discovery reports it, with the QoS adapted to its publishers as `ros2 bag record` does.
//! A topic enters the bag with its first message, with the offered QoS of the publishers
//! known then.
//!
//! Counted per topic: messages received, dropped (queue full), sequence gaps (a publisher's
//! DDS sequence number skipped: lost before the recorder got it), and messages a publisher
//! sent before the recorder matched it (its first sequence number minus one). At exit they
//! are logged and written to `--summary`; while recording they go to `/diagnostics`.

pub mod intake;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use globset::{GlobBuilder, GlobSet, GlobSetBuilder};
use jiff::ZonedDateTime;
use l04_bag::qos::{Durability, History, Liveliness, QosDuration, Reliability};
use l04_bag::{BagError, BagMetadata, BagWriter, Compression, MessageMeta, QosProfile, TopicId, TopicMetadata, WriterOptions};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// `params/recorder.yaml`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RecorderParams {
    /// Topic names or glob patterns (`/hw/*`, `*`); absolute names.
    pub topics: Vec<String>,
    /// Names or patterns left out of `topics`.
    pub exclude: Vec<String>,
    /// Also record discovered topics that match (types from DDS discovery).
    pub discover: bool,
    /// The bag directory; empty: `rosbag2_YYYY_MM_DD-HH_MM_SS` (local time) in the working directory.
    pub output: String,
    /// none | zstd | lz4 (MCAP chunk compression).
    pub compression: String,
    /// 0: the codec's default.
    pub compression_level: u32,
    /// Uncompressed bytes per MCAP chunk: what a SIGKILL can lose at most (with the flush interval).
    pub chunk_size_bytes: u64,
    /// Split to a new file at this size (0: never), as `ros2 bag record --max-bag-size`.
    pub max_bag_size_bytes: u64,
    /// Split to a new file after this long (0: never), as `--max-bag-duration`.
    pub max_bag_duration_s: f64,
    /// Finish the open chunk at least this often (0: only when full): bounds a kill's loss in time.
    pub flush_interval_s: f64,
    /// Messages between the DDS readers and the writer thread.
    pub queue_capacity: usize,
    /// Keep-last depth of each DDS subscription (the DDS-side buffer while the reader thread is busy).
    pub reader_depth: usize,
    /// How often discovered publishers are looked at (new topics, offered QoS).
    pub discovery_period_s: f64,
    /// How often `/diagnostics` reports the counts (0: never).
    pub diagnostics_period_s: f64,
}

#[derive(Debug, Error, PartialEq)]
#[error("recorder parameter `{key}`: {problem}")]
pub struct RecorderParamError {
    pub key: &'static str,
    pub problem: String,
}

/// The validated settings.
#[derive(Clone, Debug)]
pub struct RecorderConfig {
    pub selection: Selection,
    pub discover: bool,
    /// `None`: the timestamped default.
    pub output: Option<PathBuf>,
    pub writer: WriterOptions,
    pub flush_interval: Option<Duration>,
    pub queue_capacity: usize,
    pub reader_depth: usize,
    pub discovery_period: Duration,
    pub diagnostics_period: Option<Duration>,
}

impl l04_params::NodeParams for RecorderParams {
    fn problems(&self, _: &l04_params::Params) -> Vec<l04_params::Problem> {
        self.validate().err().map(|e| l04_params::Problem::new(e.key, e.problem)).into_iter().collect()
    }
}

impl RecorderParams {
    pub fn validate(&self) -> Result<RecorderConfig, RecorderParamError> {
        let bad = |key, problem: String| RecorderParamError { key, problem };
        let compression = parse_compression(&self.compression).ok_or_else(|| bad("compression", format!("`{}` is not none, zstd or lz4", self.compression)))?;
        if self.topics.is_empty() {
            return Err(bad("topics", "empty: nothing would be recorded (`[\"*\"]` records every topic)".into()));
        }
        let selection = Selection::new(&self.topics, &self.exclude).map_err(|(key, problem)| bad(key, problem))?;
        if self.chunk_size_bytes < 1024 {
            return Err(bad("chunk_size_bytes", format!("{} is below 1024", self.chunk_size_bytes)));
        }
        if self.max_bag_size_bytes != 0 && self.max_bag_size_bytes < 1024 {
            return Err(bad("max_bag_size_bytes", format!("{} is below 1024 (0: no split)", self.max_bag_size_bytes)));
        }
        // At most a day: a Duration (and a deadline `now + period`) must exist for it.
        for (key, v) in
            [("max_bag_duration_s", self.max_bag_duration_s), ("flush_interval_s", self.flush_interval_s), ("diagnostics_period_s", self.diagnostics_period_s)]
        {
            if !(0.0..=MAX_PERIOD_S).contains(&v) {
                return Err(bad(key, format!("must be 0..={MAX_PERIOD_S} s, got {v}")));
            }
        }
        if !(self.discovery_period_s > 0.0 && self.discovery_period_s <= MAX_PERIOD_S) {
            return Err(bad("discovery_period_s", format!("must be > 0 and <= {MAX_PERIOD_S} s, got {}", self.discovery_period_s)));
        }
        if self.queue_capacity < 1000 {
            return Err(bad("queue_capacity", format!("{} is too small for bursts of the 1 kHz topics (at least 1000)", self.queue_capacity)));
        }
        if self.reader_depth == 0 {
            return Err(bad("reader_depth", "must be at least 1".into()));
        }
        let secs = |v: f64| (v > 0.0).then(|| Duration::from_secs_f64(v));
        let writer = WriterOptions {
            compression,
            compression_level: self.compression_level,
            chunk_size: self.chunk_size_bytes,
            max_file_size: (self.max_bag_size_bytes > 0).then_some(self.max_bag_size_bytes),
            max_file_duration: secs(self.max_bag_duration_s),
            ..WriterOptions::default()
        };
        Ok(RecorderConfig {
            selection,
            discover: self.discover,
            output: (!self.output.is_empty()).then(|| PathBuf::from(&self.output)),
            writer,
            flush_interval: secs(self.flush_interval_s),
            queue_capacity: self.queue_capacity,
            reader_depth: self.reader_depth,
            discovery_period: Duration::from_secs_f64(self.discovery_period_s),
            diagnostics_period: secs(self.diagnostics_period_s),
        })
    }
}

/// The longest period or duration a parameter may give (one day).
pub const MAX_PERIOD_S: f64 = 86_400.0;

/// `none | zstd | lz4`.
pub fn parse_compression(name: &str) -> Option<Compression> {
    match name {
        "none" | "" => Some(Compression::None),
        "zstd" => Some(Compression::Zstd),
        "lz4" => Some(Compression::Lz4),
        _ => None,
    }
}

/// Which topic names are recorded: glob patterns (`*` any run of characters, slashes
/// included, as `ros2 bag record`'s regexes usually are written; `?` one character; `[ab]`
/// a class), the included minus the excluded.
#[derive(Clone, Debug)]
pub struct Selection {
    include: GlobSet,
    exclude: GlobSet,
}

impl Selection {
    /// Every pattern is absolute (`/...`) or starts with a wildcard, and parses as a glob.
    pub fn new(include: &[String], exclude: &[String]) -> Result<Self, (&'static str, String)> {
        let set = |key: &'static str, list: &[String]| -> Result<GlobSet, (&'static str, String)> {
            let mut set = GlobSetBuilder::new();
            for p in list {
                if !(p.starts_with('/') || p.starts_with('*') || p.starts_with('?')) {
                    return Err((key, format!("`{p}` is not an absolute topic name or pattern (write `/{p}`)")));
                }
                set.add(GlobBuilder::new(p).literal_separator(false).build().map_err(|e| (key, format!("`{p}`: {}", e.kind())))?);
            }
            set.build().map_err(|e| (key, e.to_string()))
        };
        Ok(Self { include: set("topics", include)?, exclude: set("exclude", exclude)? })
    }

    pub fn selects(&self, topic: &str) -> bool {
        self.include.is_match(topic) && !self.exclude.is_match(topic)
    }
}

/// What the recorder asks of a topic's publishers, adapted to what they offer as
/// `ros2 bag record` does (rosbag2_transport's `adapt_request_to_offers`): reliable only if
/// every publisher is, transient local only if every publisher is. `None` without offers.
pub fn adapt_to_offers(offers: &[(bool, bool)]) -> Option<(bool, bool)> {
    if offers.is_empty() {
        return None;
    }
    Some((offers.iter().all(|o| o.0), offers.iter().all(|o| o.1)))
}

/// The ROS 2 QoS of a recorder subscription: reliable or best effort, transient local or
/// volatile, keep-last `depth`.
pub fn subscription_qos(reliable: bool, transient_local: bool, depth: usize) -> ros2_client::QosProfile {
    use ros2_client::qos::{Durability as D, History as H, WhenFull};
    let base = ros2_client::QosProfile::subscription_default().history(H::KeepLast { depth });
    let base = if reliable { base.reliability_reliable(WhenFull::DEFAULT) } else { base.reliability_best_effort() };
    base.durability(if transient_local { D::TransientLocal } else { D::Volatile })
}

fn qos_duration(d: Option<Duration>) -> QosDuration {
    d.map_or(QosDuration::INFINITE, |d| QosDuration { sec: d.as_secs(), nsec: u64::from(d.subsec_nanos()) })
}

/// A publisher's offered QoS (from DDS discovery) as rosbag2 writes it: discovery carries no
/// history, so `unknown` with depth 0, like `ros2 bag record`.
pub fn offered_profile(qos: &ros2_client::QosProfile) -> QosProfile {
    use ros2_client::qos as q;
    QosProfile {
        history: History::Unknown,
        depth: 0,
        reliability: match qos.reliability {
            q::Reliability::BestEffort => Reliability::BestEffort,
            q::Reliability::Reliable { .. } => Reliability::Reliable,
        },
        durability: match qos.durability {
            q::Durability::Volatile => Durability::Volatile,
            q::Durability::TransientLocal => Durability::TransientLocal,
        },
        deadline: qos_duration(qos.deadline),
        lifespan: qos_duration(qos.lifespan),
        liveliness: match qos.liveliness {
            q::Liveliness::Automatic => Liveliness::Automatic,
            q::Liveliness::ManualByTopic => Liveliness::ManualByTopic,
        },
        liveliness_lease_duration: qos_duration(qos.liveliness_lease),
        avoid_ros_namespace_conventions: false,
    }
}

/// The QoS a player publishes a recorded topic with (`ros2 bag play` uses the recorded
/// offers): reliable unless every offer was best effort, transient local if every offer was.
pub fn playback_qos(offers: &[QosProfile], depth: usize) -> ros2_client::QosProfile {
    use ros2_client::qos::{Durability as D, History as H, WhenFull};
    let best_effort = !offers.is_empty() && offers.iter().all(|o| o.reliability == Reliability::BestEffort);
    let latched = !offers.is_empty() && offers.iter().all(|o| o.durability == Durability::TransientLocal);
    let base = ros2_client::QosProfile::publisher_default().history(H::KeepLast { depth });
    let base = if best_effort { base.reliability_best_effort() } else { base.reliability_reliable(WhenFull::Wait(l04_ros::raw::PLAYER_MAX_BLOCKING)) };
    base.durability(if latched { D::TransientLocal } else { D::Volatile })
}

/// `rosbag2_2025_12_14-01_02_03`, `ros2 bag record`'s default bag name, in the machine's
/// time zone.
pub fn bag_name(now: &ZonedDateTime) -> String {
    now.strftime("rosbag2_%Y_%m_%d-%H_%M_%S").to_string()
}

/// The bag directory: the configured one, or the timestamped default in the working directory.
pub fn bag_dir(output: Option<&Path>, now: &ZonedDateTime) -> PathBuf {
    output.map_or_else(|| PathBuf::from(bag_name(now)), Path::to_path_buf)
}

/// Per-topic counts on the receiving side.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct TopicCounts {
    pub received: u64,
    /// Queue full: taken from DDS but not written.
    pub dropped: u64,
    /// Sequence numbers a publisher skipped between two messages we got: lost on the way
    /// (a reader cache overflow) before the recorder could take them.
    pub gaps: u64,
    /// Messages publishers sent before this recorder matched them (first sequence − 1).
    pub before_match: u64,
    /// Publishers seen sending on the topic.
    pub publishers: usize,
}

/// Tracks the counts of one topic from each message's publisher and sequence number.
#[derive(Clone, Debug, Default)]
pub struct TopicTracker {
    pub counts: TopicCounts,
    last_sequence: HashMap<[u8; 16], i64>,
}

impl TopicTracker {
    /// One message taken from DDS; `queued`: whether it made it into the queue.
    pub fn record(&mut self, writer: [u8; 16], sequence: i64, queued: bool) {
        self.counts.received += 1;
        if !queued {
            self.counts.dropped += 1;
        }
        match self.last_sequence.get(&writer).copied() {
            None => {
                self.last_sequence.insert(writer, sequence);
                self.counts.publishers += 1;
                self.counts.before_match += sequence.saturating_sub(1).max(0) as u64;
            }
            Some(last) if sequence > last => {
                self.last_sequence.insert(writer, sequence);
                self.counts.gaps += (sequence - last - 1) as u64;
            }
            // Out of order (best effort may reorder): one counted missing has arrived. The
            // newest number stays, so the ones after it are not counted again.
            Some(last) if sequence < last => self.counts.gaps = self.counts.gaps.saturating_sub(1),
            Some(_) => {}
        }
    }
}

/// One message on its way to the writer thread.
pub struct QueuedMessage {
    /// The topic as it enters the bag (with the offered QoS known at its first message).
    pub topic: Arc<TopicMetadata>,
    pub meta: MessageMeta,
    pub data: Vec<u8>,
}

/// Why the recorder stopped or could not start.
#[derive(Debug, Error)]
pub enum RecorderError {
    #[error(transparent)]
    Bag(#[from] BagError),
    #[error("topic {topic}: {source}")]
    Topic { topic: String, source: BagError },
    #[error("the writer thread could not start: {0}")]
    Spawn(std::io::Error),
    #[error("the writer thread panicked")]
    WriterPanicked,
}

/// Counters the writer thread keeps for monitoring.
#[derive(Debug, Default)]
pub struct WriterShared {
    pub written: AtomicU64,
    pub on_disk: AtomicU64,
    pub bytes: AtomicU64,
    pub failed: AtomicBool,
}

/// What a finished recording wrote.
#[derive(Clone, Debug)]
pub struct WriterReport {
    pub metadata: BagMetadata,
    pub dir: PathBuf,
}

/// Why a message was not queued.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QueueError {
    /// The queue is full (the writer is behind): the message is dropped.
    Full,
    /// The writer thread ended (it failed; its error comes from [`WriterHandle::finish`]).
    Stopped,
}

/// The writer thread and the sending end of its queue.
pub struct WriterHandle {
    tx: Option<SyncSender<QueuedMessage>>,
    join: Option<JoinHandle<Result<WriterReport, RecorderError>>>,
    pub shared: Arc<WriterShared>,
    dir: PathBuf,
}

impl WriterHandle {
    /// Creates the bag `dir` (refused if it exists) and starts the writer thread with a queue
    /// of `capacity` messages; the open chunk is finished at least every `flush_interval`.
    pub fn spawn(dir: &Path, options: WriterOptions, flush_interval: Option<Duration>, capacity: usize) -> Result<Self, RecorderError> {
        let bag = BagWriter::create(dir, options)?;
        let (tx, rx) = sync_channel(capacity);
        let shared = Arc::new(WriterShared::default());
        let thread_shared = Arc::clone(&shared);
        let join = std::thread::Builder::new()
            .name("bag-writer".into())
            .spawn(move || write_loop(bag, rx, flush_interval, &thread_shared))
            .map_err(RecorderError::Spawn)?;
        Ok(Self { tx: Some(tx), join: Some(join), shared, dir: dir.to_owned() })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Queues a message without blocking.
    pub fn try_send(&self, message: QueuedMessage) -> Result<(), QueueError> {
        let Some(tx) = &self.tx else { return Err(QueueError::Stopped) };
        match tx.try_send(message) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => Err(QueueError::Full),
            Err(TrySendError::Disconnected(_)) => Err(QueueError::Stopped),
        }
    }

    /// Queues a message, waiting while the queue is full (the benchmark's producer, which
    /// measures how fast the writer drains; the node never waits).
    pub fn send(&self, message: QueuedMessage) -> Result<(), QueueError> {
        let Some(tx) = &self.tx else { return Err(QueueError::Stopped) };
        tx.send(message).map_err(|_| QueueError::Stopped)
    }

    /// Whether the writer thread has ended (only on an error before `finish`).
    pub fn stopped(&self) -> bool {
        self.join.as_ref().is_none_or(JoinHandle::is_finished)
    }

    /// Closes the queue, lets the writer write everything queued, close the bag (summary,
    /// footer, `metadata.yaml`) and returns what it wrote.
    pub fn finish(mut self) -> Result<WriterReport, RecorderError> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<WriterReport, RecorderError> {
        drop(self.tx.take());
        let join = self.join.take().ok_or(RecorderError::WriterPanicked)?;
        join.join().map_err(|_| RecorderError::WriterPanicked)?
    }
}

impl Drop for WriterHandle {
    fn drop(&mut self) {
        if self.join.is_some()
            && let Err(e) = self.finish_inner()
        {
            tracing::error!(error = %e, "closing the bag failed");
        }
    }
}

fn write_loop(mut bag: BagWriter, rx: Receiver<QueuedMessage>, flush_interval: Option<Duration>, shared: &WriterShared) -> Result<WriterReport, RecorderError> {
    let result = (|| {
        let mut ids: HashMap<String, TopicId> = HashMap::new();
        let mut unflushed = 0u64;
        let tick = flush_interval.unwrap_or(Duration::from_secs(3600));
        let mut next_flush = Instant::now() + tick;
        loop {
            let wait = next_flush.saturating_duration_since(Instant::now());
            match rx.recv_timeout(wait) {
                Ok(m) => {
                    let id = match ids.get(&m.topic.name) {
                        Some(&id) => id,
                        None => {
                            let id = add_topic(&mut bag, &m.topic)?;
                            ids.insert(m.topic.name.clone(), id);
                            id
                        }
                    };
                    bag.write_with(id, m.meta, &m.data)?;
                    unflushed += 1;
                    shared.written.fetch_add(1, Ordering::Relaxed);
                    shared.bytes.fetch_add(m.data.len() as u64, Ordering::Relaxed);
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            if flush_interval.is_some() && Instant::now() >= next_flush {
                if unflushed > 0 {
                    bag.flush()?;
                    unflushed = 0;
                }
                next_flush = Instant::now() + tick;
            }
            shared.on_disk.store(bag.stats().messages_on_disk, Ordering::Relaxed);
        }
        let dir = bag.dir().to_owned();
        let metadata = bag.close()?;
        shared.on_disk.store(metadata.message_count, Ordering::Relaxed);
        Ok(WriterReport { metadata, dir })
    })();
    if result.is_err() {
        shared.failed.store(true, Ordering::Relaxed);
    }
    result
}

fn add_topic(bag: &mut BagWriter, topic: &TopicMetadata) -> Result<TopicId, RecorderError> {
    bag.add_topic_of_type(&topic.name, &topic.type_name, &topic.offered_qos_profiles)
        .map_err(|source| RecorderError::Topic { topic: topic.name.clone(), source })
}

/// The per-topic table printed at exit: topic, type, received, in the bag, dropped, gaps,
/// sent before the match.
pub fn counts_table(rows: &[(String, String, TopicCounts, u64)]) -> String {
    let width = rows.iter().map(|r| r.0.len()).max().unwrap_or(5).max(5);
    let mut out = format!("{:<width$}  {:>9}  {:>9}  {:>7}  {:>5}  {:>12}  type\n", "topic", "received", "in bag", "dropped", "gaps", "before match");
    for (name, type_name, c, in_bag) in rows {
        out.push_str(&format!("{name:<width$}  {:>9}  {:>9}  {:>7}  {:>5}  {:>12}  {type_name}\n", c.received, in_bag, c.dropped, c.gaps, c.before_match));
    }
    out
}

#[cfg(test)]
mod tests {
    use l04_msgs::RosMessage;
    use l04_ros::topics;

    use super::*;

    fn params() -> RecorderParams {
        RecorderParams {
            topics: vec!["*".into()],
            exclude: vec![],
            discover: true,
            output: String::new(),
            compression: "none".into(),
            compression_level: 0,
            chunk_size_bytes: 786_432,
            max_bag_size_bytes: 0,
            max_bag_duration_s: 0.0,
            flush_interval_s: 1.0,
            queue_capacity: 100_000,
            reader_depth: 1000,
            discovery_period_s: 0.2,
            diagnostics_period_s: 1.0,
        }
    }

    #[test]
    fn params_recorder_yaml_loads_and_validates() {
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params/recorder.yaml");
        let source = l04_params::NodeParamsSource { files: vec![file], overrides: vec![] };
        let p: RecorderParams = l04_params::read_node_params("/", "recorder", &source).unwrap();
        let cfg = p.validate().unwrap();
        // The default records every suite topic.
        assert!(topics::ALL.iter().all(|t| cfg.selection.selects(&t.ros_name())));
        assert!(cfg.output.is_none() && cfg.discover);
        // A misspelt key is refused with its name.
        let bad = l04_params::NodeParamsSource { files: source.files.clone(), overrides: vec![("compresion".into(), "zstd".into())] };
        let e = l04_params::read_node_params::<RecorderParams>("/", "recorder", &bad).unwrap_err();
        assert!(e.to_string().contains("compresion"), "{e}");
    }

    #[test]
    fn patterns_match_as_globs() {
        let selects = |pattern: &str, name: &str| Selection::new(&[pattern.to_owned()], &[]).unwrap().selects(name);
        assert!(selects("*", "/joint_states"));
        assert!(selects("/sim/*", "/sim/odom"));
        assert!(selects("/hw/*", "/hw/motor_state"));
        assert!(!selects("/hw/*", "/joint_states"));
        assert!(selects("/joint_states", "/joint_states"));
        assert!(!selects("/joint_states", "/joint_states2"));
        assert!(selects("/*_states", "/joint_states"));
        assert!(selects("/l04/mod?", "/l04/mode"));
        assert!(selects("*/state", "/gait/state"));
        assert!(!selects("/gait/*/x", "/gait/state"));
        assert!(selects("/a*b*c", "/aXXbYYbc"));
        assert!(selects("/hw/{imu,motor_state}", "/hw/imu"));
        let (key, message) = Selection::new(&[], &["/hw/[imu".into()]).unwrap_err();
        assert_eq!(key, "exclude");
        assert!(message.contains("/hw/[imu"), "{message}");
    }

    #[test]
    fn selection_includes_then_excludes() {
        let s = Selection::new(&["/hw/*".into(), "/joint_states".into()], &["/hw/imu".into()]).unwrap();
        assert!(s.selects("/hw/motor_state"));
        assert!(!s.selects("/hw/imu"));
        assert!(s.selects("/joint_states"));
        assert!(!s.selects("/imu/data"));
        assert!(Selection::new(&["joint_states".into()], &[]).is_err());
    }

    #[test]
    fn the_default_params_file_is_valid_and_bad_values_name_their_key() {
        let cfg = params().validate().unwrap();
        assert_eq!(cfg.writer.compression, Compression::None);
        assert_eq!(cfg.flush_interval, Some(Duration::from_secs(1)));
        assert!(cfg.writer.max_file_size.is_none() && cfg.writer.max_file_duration.is_none());
        let key = |edit: fn(&mut RecorderParams)| {
            let mut p = params();
            edit(&mut p);
            p.validate().unwrap_err().key
        };
        assert_eq!(key(|p| p.compression = "gzip".into()), "compression");
        assert_eq!(key(|p| p.topics.clear()), "topics");
        assert_eq!(key(|p| p.topics = vec!["joint_states".into()]), "topics");
        assert_eq!(key(|p| p.exclude = vec!["x".into()]), "exclude");
        assert_eq!(key(|p| p.chunk_size_bytes = 10), "chunk_size_bytes");
        assert_eq!(key(|p| p.max_bag_size_bytes = 100), "max_bag_size_bytes");
        assert_eq!(key(|p| p.flush_interval_s = f64::NAN), "flush_interval_s");
        assert_eq!(key(|p| p.max_bag_duration_s = -1.0), "max_bag_duration_s");
        assert_eq!(key(|p| p.queue_capacity = 10), "queue_capacity");
        assert_eq!(key(|p| p.reader_depth = 0), "reader_depth");
        assert_eq!(key(|p| p.discovery_period_s = 0.0), "discovery_period_s");
        // Absurdly large values are refused, not a panic when the Duration is made.
        assert_eq!(key(|p| p.flush_interval_s = 1e300), "flush_interval_s");
        assert_eq!(key(|p| p.diagnostics_period_s = f64::INFINITY), "diagnostics_period_s");
        assert_eq!(key(|p| p.discovery_period_s = 1e300), "discovery_period_s");
        let mut p = params();
        p.compression = "zstd".into();
        p.max_bag_size_bytes = 1 << 20;
        p.max_bag_duration_s = 30.0;
        p.flush_interval_s = 0.0;
        let cfg = p.validate().unwrap();
        assert_eq!(cfg.writer.compression, Compression::Zstd);
        assert_eq!(cfg.writer.max_file_size, Some(1 << 20));
        assert_eq!(cfg.writer.max_file_duration, Some(Duration::from_secs(30)));
        assert_eq!(cfg.flush_interval, None);
    }

    #[test]
    fn every_suite_topic_has_a_known_type() {
        let catalog = l04_bag::TypeCatalog::builtin();
        for t in topics::ALL {
            catalog.definition(&t.full_type()).unwrap_or_else(|e| panic!("{}: {e}", t.name));
        }
    }

    #[test]
    fn the_subscription_asks_for_the_adapted_reliability_durability_and_depth() {
        use ros2_client::qos::{Durability as D, History as H, Reliability as R};
        let q = subscription_qos(true, true, 7);
        assert!(matches!(q.reliability, R::Reliable { .. }), "{q:?}");
        assert_eq!((q.durability, q.history), (D::TransientLocal, H::KeepLast { depth: 7 }));
        let q = subscription_qos(false, false, 3);
        assert!(matches!(q.reliability, R::BestEffort), "{q:?}");
        assert_eq!((q.durability, q.history), (D::Volatile, H::KeepLast { depth: 3 }));
    }

    #[test]
    fn qos_adapts_to_the_offers_like_ros2_bag_record() {
        assert_eq!(adapt_to_offers(&[]), None);
        assert_eq!(adapt_to_offers(&[(true, true), (true, true)]), Some((true, true)));
        assert_eq!(adapt_to_offers(&[(true, true), (false, true)]), Some((false, true)));
        assert_eq!(adapt_to_offers(&[(true, false), (true, true)]), Some((true, false)));
        let offered = offered_profile(&l04_ros::qos::latched());
        assert_eq!(offered, QosProfile::default().transient_local());
        assert_eq!(offered_profile(&l04_ros::qos::control()), QosProfile::default());
        let play = playback_qos(&[offered], 10);
        assert_eq!(play.durability, ros2_client::qos::Durability::TransientLocal);
        let play = playback_qos(&[QosProfile::default().best_effort()], 10);
        assert_eq!(play.reliability, ros2_client::qos::Reliability::BestEffort);
    }

    #[test]
    fn bags_are_named_like_ros2_bag_record() {
        let t: ZonedDateTime = "2025-12-04T01:02:03+01:00[+01:00]".parse().unwrap();
        assert_eq!(bag_name(&t), "rosbag2_2025_12_04-01_02_03");
        assert_eq!(bag_dir(None, &t), PathBuf::from("rosbag2_2025_12_04-01_02_03"));
        assert_eq!(bag_dir(Some(Path::new("runs/x")), &t), PathBuf::from("runs/x"));
        assert!(bag_name(&ZonedDateTime::now()).starts_with("rosbag2_20"));
    }

    #[test]
    fn the_tracker_counts_gaps_and_what_came_before_the_match() {
        let mut t = TopicTracker::default();
        let (a, b) = ([1u8; 16], [2u8; 16]);
        t.record(a, 1, true);
        t.record(a, 2, true);
        t.record(a, 5, false); // 3 and 4 never arrived; this one did not fit the queue
        t.record(b, 4, true); // a publisher matched after its third message
        t.record(b, 5, true);
        assert_eq!(t.counts, TopicCounts { received: 5, dropped: 1, gaps: 2, before_match: 3, publishers: 2 });
    }

    #[test]
    fn a_late_message_is_not_a_gap() {
        let mut t = TopicTracker::default();
        let a = [1u8; 16];
        for seq in [1, 2, 4, 3, 5, 7] {
            t.record(a, seq, true);
        }
        // 3 came after 4: not missing; 6 never came.
        assert_eq!((t.counts.received, t.counts.gaps), (6, 1));
    }

    fn joint_states_topic() -> Arc<TopicMetadata> {
        Arc::new(TopicMetadata {
            name: "/joint_states".into(),
            type_name: "sensor_msgs/msg/JointState".into(),
            serialization_format: "cdr".into(),
            offered_qos_profiles: vec![QosProfile::default()],
            type_description_hash: String::new(),
        })
    }

    #[test]
    fn the_writer_thread_writes_every_queued_message_and_closes_the_bag() {
        let dir = tempfile::tempdir().unwrap();
        let bag = dir.path().join("bag");
        let handle = WriterHandle::spawn(&bag, WriterOptions::default(), Some(Duration::from_millis(10)), 1000).unwrap();
        let topic = joint_states_topic();
        let state = l04_msgs::sensor_msgs::JointState { position: vec![0.5; 16], ..Default::default() };
        let data = l04_bag::cdr::serialize(&state).unwrap();
        for k in 0..500u64 {
            let meta = MessageMeta { log_time: 1_000_000 + k * 1_000_000, publish_time: 1_000_000 + k, sequence: k as u32 + 1 };
            handle.try_send(QueuedMessage { topic: Arc::clone(&topic), meta, data: data.clone() }).unwrap();
        }
        // The periodic flush (10 ms) puts everything in finished chunks; waited for, not timed
        // (a loaded machine may run the writer thread late).
        let deadline = std::time::Instant::now() + Duration::from_secs(10);
        while handle.shared.on_disk.load(Ordering::Relaxed) < 500 && std::time::Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(handle.shared.written.load(Ordering::Relaxed), 500);
        assert_eq!(handle.shared.on_disk.load(Ordering::Relaxed), 500);
        let report = handle.finish().unwrap();
        assert_eq!(report.metadata.message_count, 500);
        let reader = l04_bag::BagReader::open(&bag).unwrap();
        let messages: Vec<_> = reader.messages().unwrap().map(Result::unwrap).collect();
        assert_eq!(messages.len(), 500);
        assert_eq!(messages[7].data, data);
        assert_eq!(messages[7].sequence, 8);
        assert_eq!(messages[7].publish_time, 1_000_007);
        assert_eq!(reader.metadata().topics[0].topic.type_description_hash, l04_msgs::sensor_msgs::JointState::type_hash().unwrap());
        // An existing directory is refused (a bag is never overwritten).
        assert!(matches!(WriterHandle::spawn(&bag, WriterOptions::default(), None, 1000), Err(RecorderError::Bag(BagError::AlreadyExists(_)))));
    }

    #[test]
    fn the_split_and_compression_options_reach_the_bag() {
        let dir = tempfile::tempdir().unwrap();
        let bag = dir.path().join("bag");
        let mut p = params();
        p.compression = "zstd".into();
        p.max_bag_size_bytes = 64 * 1024;
        p.chunk_size_bytes = 16 * 1024;
        let cfg = p.validate().unwrap();
        let handle = WriterHandle::spawn(&bag, cfg.writer, cfg.flush_interval, cfg.queue_capacity).unwrap();
        let topic = joint_states_topic();
        for k in 0..3000u64 {
            let state = l04_msgs::sensor_msgs::JointState { position: (0..16).map(|j| (k * 16 + j) as f64).collect(), ..Default::default() };
            let meta = MessageMeta { log_time: 1_000_000_000 + k * 1_000_000, publish_time: 0, sequence: k as u32 + 1 };
            handle.send(QueuedMessage { topic: Arc::clone(&topic), meta, data: l04_bag::cdr::serialize(&state).unwrap() }).unwrap();
        }
        let report = handle.finish().unwrap();
        assert!(report.metadata.files.len() > 1, "no split: {:?}", report.metadata.files);
        let reader = l04_bag::BagReader::open(&bag).unwrap();
        assert!(reader.files().iter().all(|f| f.compressions == ["zstd"]), "{:?}", reader.files());
        assert_eq!(reader.messages().unwrap().count(), 3000);
    }

    #[test]
    fn a_full_queue_drops_instead_of_blocking() {
        let dir = tempfile::tempdir().unwrap();
        // A queue of 1 that nobody drains fast: some try_send calls must report Full, none may block.
        let handle = WriterHandle::spawn(&dir.path().join("bag"), WriterOptions::default(), None, 1).unwrap();
        let topic = Arc::new(TopicMetadata {
            name: "/clock".into(),
            type_name: "rosgraph_msgs/msg/Clock".into(),
            serialization_format: "cdr".into(),
            offered_qos_profiles: vec![],
            type_description_hash: String::new(),
        });
        let data = l04_bag::cdr::serialize(&l04_msgs::rosgraph_msgs::Clock::default()).unwrap();
        let started = Instant::now();
        let mut full = 0;
        for k in 0..100_000u64 {
            let meta = MessageMeta { log_time: k, publish_time: k, sequence: k as u32 };
            if handle.try_send(QueuedMessage { topic: Arc::clone(&topic), meta, data: data.clone() }) == Err(QueueError::Full) {
                full += 1;
            }
        }
        assert!(full > 0, "a queue of one never filled");
        assert!(started.elapsed() < Duration::from_secs(5));
        let report = handle.finish().unwrap();
        assert_eq!(report.metadata.message_count, 100_000 - full);
    }
}
