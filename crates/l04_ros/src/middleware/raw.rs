//! Topics as serialized CDR bytes: what a recorder takes and a bag player sends, without a
//! Rust type per message, on DDS or on Zenoh (the node's middleware; on Zenoh the payload is
//! already these bytes, see [`super::rmw_zenoh`]).
//!
//! ros2-client 0.12.1 has no raw (serialized) subscription or publisher in its public API —
//! its readers and writers with a custom (de)serializer adapter are `pub(crate)`. It does
//! hand out the DDS participant under its [`Context`], so these endpoints are plain RustDDS
//! readers and writers on that participant with an adapter that keeps the bytes as they are:
//! the same DDS topic (`rt/<name>`) and type name (`pkg::msg::dds_::Name_`) ros2-client uses,
//! so they match every ROS 2 peer like a typed endpoint. What they lack: they are not listed
//! in the node's `ros_discovery_info` entities (`ros2 node info` does not show them under the
//! node; `ros2 topic info` does, from DDS discovery).
//!
//! Bytes are "CDR with the 4-byte encapsulation header", as rosbag2 stores them: the reader
//! prepends the representation identifier it received and zero options (RustDDS does not
//! hand the options bytes to adapters; ros2-client writes zeros there, Fast DDS may put its
//! padding count — a value no CDR decoder reads).

use std::net::Ipv4Addr;
use std::time::Duration;

use ros2_client::dds::rustdds::{
    self, QosPolicies, RepresentationIdentifier, Timestamp, TopicKind,
    bytes::Bytes,
    mio1::{self, event::Source},
    no_key::{DataWriter, Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter, SimpleDataReader},
};
use std::sync::Arc;

use ros2_client::{Context, MessageTypeName, QosProfile};

use super::Node;
use super::rmw_zenoh::{ZenohContext, ZenohNode, ZenohRawPublisher, ZenohRawSubscription};
use crate::error::{ShellError, ZenohError};
use crate::names::{ros_topic_name, ros_type_name};
use thiserror::Error;

/// One serialized message: the encapsulation header then the CDR body.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawCdr(pub Vec<u8>);

#[derive(Debug, Error)]
pub enum RawError {
    #[error("`{0}` is not a ROS 2 message type (pkg/msg/Name)")]
    TypeName(String),
    #[error("`{0}` is not an absolute ROS 2 topic name")]
    TopicName(String),
    #[error("DDS: {context}: {message}")]
    Dds { context: String, message: String },
    #[error("{0} bytes is shorter than the 4-byte encapsulation header")]
    TooShort(usize),
    #[error("encapsulation {0:02x?}: only little-endian plain CDR (00 01) can be sent")]
    Encapsulation([u8; 2]),
    #[error("publish on {topic}: the reliable send window stayed full (no subscriber acknowledged in time)")]
    WouldBlock { topic: String },
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
}

fn dds<E: std::fmt::Debug>(context: impl Into<String>) -> impl FnOnce(E) -> RawError {
    let context = context.into();
    move |e| RawError::Dds { context, message: format!("{e:?}") }
}

/// The adapter: decoding keeps the bytes, encoding sends them (the body after the header).
pub struct RawAdapter;

/// The decoder object RustDDS asks for; stateless.
#[derive(Clone, Copy)]
pub struct RawDecoder;

/// Decoding raw bytes cannot fail; RustDDS wants an error type all the same.
#[derive(Debug, Error)]
#[error("raw CDR")]
pub struct RawCodecError;

const ENCODINGS: [RepresentationIdentifier; 2] = [RepresentationIdentifier::CDR_LE, RepresentationIdentifier::CDR_BE];

impl DeserializerAdapter<RawCdr> for RawAdapter {
    type Error = RawCodecError;
    type Decoded = RawCdr;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &ENCODINGS
    }

    fn transform_decoded(decoded: RawCdr) -> RawCdr {
        decoded
    }
}

impl<'de> Decode<'de, RawCdr> for RawDecoder {
    type Error = RawCodecError;

    fn decode_bytes(self, input_bytes: &'de [u8], encoding: RepresentationIdentifier) -> Result<RawCdr, RawCodecError> {
        let mut out = Vec::with_capacity(input_bytes.len() + 4);
        out.extend_from_slice(&encoding.to_bytes());
        out.extend_from_slice(&[0, 0]);
        out.extend_from_slice(input_bytes);
        Ok(RawCdr(out))
    }
}

impl DefaultDecoder<RawCdr> for RawAdapter {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

impl SerializerAdapter<RawCdr> for RawAdapter {
    type Error = RawCodecError;

    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }

    fn to_bytes(value: &RawCdr) -> Result<Bytes, RawCodecError> {
        // `RawPublisher::publish` checked the header.
        Ok(Bytes::copy_from_slice(value.0.get(4..).unwrap_or_default()))
    }
}

/// `/joint_states` → `rt/joint_states` (the DDS topic of a ROS 2 topic).
pub fn dds_topic_name(ros_topic: &str) -> Result<String, RawError> {
    if !ros_topic.starts_with('/') || ros_topic.len() < 2 || ros_topic.ends_with('/') || ros_topic.contains("//") {
        return Err(RawError::TopicName(ros_topic.to_owned()));
    }
    Ok(format!("rt{ros_topic}"))
}

/// `sensor_msgs/msg/JointState` → `("sensor_msgs", "JointState")`.
pub fn split_type_name(type_name: &str) -> Result<(&str, &str), RawError> {
    match type_name.split('/').collect::<Vec<_>>()[..] {
        [pkg, "msg", name] if !pkg.is_empty() && !name.is_empty() => Ok((pkg, name)),
        _ => Err(RawError::TypeName(type_name.to_owned())),
    }
}

/// One message as the recorder takes it.
#[derive(Clone, Debug)]
pub struct RawSample {
    pub data: Vec<u8>,
    /// The publisher's DDS sequence number: 1 for its first write, +1 per write.
    pub sequence: i64,
    /// The writer's GUID.
    pub writer: [u8; 16],
    /// When DDS received it (ns since the epoch).
    pub received_ns: u64,
    /// The publisher's source timestamp (ns since the epoch), if it sent one.
    pub source_ns: Option<u64>,
}

/// RTPS time (seconds, 2^-32 fractions) → ns since the epoch.
pub fn timestamp_ns(t: Timestamp) -> Option<u64> {
    if t == Timestamp::INVALID || t == Timestamp::INFINITE {
        return None;
    }
    let ticks = t.to_ticks();
    Some((ticks >> 32) * 1_000_000_000 + (((ticks & 0xffff_ffff) * 1_000_000_000) >> 32))
}

/// A subscription delivering [`RawSample`]s; register it on a poll (it is a mio `Source`).
pub struct RawSubscription {
    topic: String,
    inner: RawReader,
}

enum RawReader {
    Dds(SimpleDataReader<RawCdr, RawAdapter>),
    Zenoh(ZenohRawSubscription),
}

impl RawSubscription {
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The next waiting message, if any. A read error (a sample RustDDS could not hand over)
    /// is returned as `Err`, and the next call goes on with the next sample.
    pub fn take(&self) -> Result<Option<RawSample>, String> {
        let reader = match &self.inner {
            RawReader::Dds(reader) => reader,
            RawReader::Zenoh(sub) => {
                return Ok(sub.take().map(|arrival| {
                    let attachment = arrival.attachment;
                    RawSample {
                        // No rmw_zenoh attachment: no sequence (0), no writer, no source time.
                        sequence: attachment.map_or(0, |a| a.sequence_number),
                        writer: attachment.map_or([0; 16], |a| a.gid),
                        received_ns: arrival.received_ns,
                        source_ns: attachment.and_then(|a| u64::try_from(a.source_timestamp_ns).ok()),
                        data: arrival.payload,
                    }
                }));
            }
        };
        reader.drain_read_notifications();
        match reader.try_take_one() {
            Ok(None) => Ok(None),
            Ok(Some(dcc)) => Ok(Some(RawSample {
                sequence: i64::from(dcc.sequence_number),
                writer: dcc.writer_guid.to_bytes(),
                received_ns: timestamp_ns(dcc.receive_instant).unwrap_or_else(now_ns),
                source_ns: dcc.source_timestamp().and_then(timestamp_ns),
                data: dcc.sample.0,
            })),
            Err(e) => Err(format!("{e:?}")),
        }
    }
}

/// On Zenoh the arrivals come from Zenoh's threads: each subscription wakes the poll through
/// a waker of its own (an eventfd on Linux, one per token).
impl Source for RawSubscription {
    fn register(&mut self, registry: &mio1::Registry, token: mio1::Token, interests: mio1::Interest) -> std::io::Result<()> {
        match &mut self.inner {
            RawReader::Dds(reader) => reader.register(registry, token, interests),
            RawReader::Zenoh(sub) => {
                sub.set_waker(Some(Arc::new(mio1::Waker::new(registry, token)?)));
                Ok(())
            }
        }
    }

    fn reregister(&mut self, registry: &mio1::Registry, token: mio1::Token, interests: mio1::Interest) -> std::io::Result<()> {
        match &mut self.inner {
            RawReader::Dds(reader) => reader.reregister(registry, token, interests),
            RawReader::Zenoh(_) => self.register(registry, token, interests),
        }
    }

    fn deregister(&mut self, registry: &mio1::Registry) -> std::io::Result<()> {
        match &mut self.inner {
            RawReader::Dds(reader) => reader.deregister(registry),
            RawReader::Zenoh(sub) => {
                sub.set_waker(None);
                Ok(())
            }
        }
    }
}

/// A publisher of serialized messages.
pub struct RawPublisher {
    topic: String,
    inner: RawWriter,
}

enum RawWriter {
    Dds { writer: DataWriter<RawCdr, RawAdapter>, matched: std::cell::Cell<usize> },
    Zenoh { publisher: ZenohRawPublisher, context: Arc<ZenohContext> },
}

impl RawPublisher {
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Sends CDR bytes with their encapsulation header (little endian: what every ROS 2
    /// RMW sends on x86 and ARM; a big-endian recording is refused, not converted).
    pub fn publish(&self, data: &[u8]) -> Result<(), RawError> {
        let header = data.get(..2).ok_or(RawError::TooShort(data.len()))?;
        if data.len() < 4 {
            return Err(RawError::TooShort(data.len()));
        }
        if header != RepresentationIdentifier::CDR_LE.to_bytes() {
            return Err(RawError::Encapsulation([header[0], header[1]]));
        }
        let writer = match &self.inner {
            RawWriter::Dds { writer, .. } => writer,
            RawWriter::Zenoh { publisher, .. } => return Ok(publisher.put(data.to_vec())?),
        };
        writer.write(RawCdr(data.to_vec()), Some(Timestamp::now())).map_err(|e| match e {
            rustdds::dds::result::WriteError::WouldBlock { .. } => RawError::WouldBlock { topic: self.topic.clone() },
            other => RawError::Dds { context: format!("publish on {}", self.topic), message: format!("{other:?}") },
        })
    }

    /// Matched subscriptions (DDS: from the writer's match events; Zenoh: subscriptions of
    /// the topic on the graph), for waiting before the first message.
    pub fn matched_subscriptions(&self) -> usize {
        use rustdds::{DataWriterStatus, StatusEvented};
        match &self.inner {
            RawWriter::Dds { writer, matched } => {
                while let Some(status) = writer.try_recv_status() {
                    if let DataWriterStatus::PublicationMatched { current, .. } = status {
                        matched.set(current.count().max(0) as usize);
                    }
                }
                matched.get()
            }
            RawWriter::Zenoh { context, .. } => context.subscription_count(&self.topic),
        }
    }

    /// Waits up to `timeout` until every subscriber has acknowledged what was published
    /// (before exiting: the last messages of a playback reach the subscribers). False if
    /// some did not in time. Zenoh has no acknowledgments: the samples are given time to
    /// leave, and it says true.
    pub fn wait_for_acknowledgments(&self, timeout: Duration) -> bool {
        match &self.inner {
            RawWriter::Dds { writer, .. } => writer.wait_for_acknowledgments(timeout).unwrap_or(false),
            RawWriter::Zenoh { .. } => {
                std::thread::sleep(timeout.min(Duration::from_millis(100)));
                true
            }
        }
    }
}

/// A node's raw endpoints. DDS: one DDS Subscriber and one Publisher on the node's
/// participant for all of them; Zenoh: entities of the node itself.
pub struct RawEndpoints {
    inner: Endpoints,
}

enum Endpoints {
    Dds { context: Context, subscriber: rustdds::Subscriber, publisher: rustdds::Publisher },
    Zenoh(Arc<ZenohNode>),
}

impl RawEndpoints {
    /// The raw endpoints of `node`, on its middleware ([`crate::NodeShell::raw_endpoints`]).
    pub fn new(node: &Node) -> Result<Self, ShellError> {
        match node {
            Node::Dds(node) => Self::dds(node.context()).map_err(|e| ShellError::Dds { context: "raw endpoints".into(), message: e.to_string() }),
            Node::Zenoh(node) => Ok(Self { inner: Endpoints::Zenoh(Arc::clone(node)) }),
        }
    }

    fn dds(context: &Context) -> Result<Self, RawError> {
        let participant = context.domain_participant();
        let group_qos = QosPolicies::from(&QosProfile::publisher_default());
        Ok(Self {
            inner: Endpoints::Dds {
                context: context.clone(),
                subscriber: participant.create_subscriber(&group_qos).map_err(dds("creating the raw subscriber"))?,
                publisher: participant.create_publisher(&group_qos).map_err(dds("creating the raw publisher"))?,
            },
        })
    }

    /// Subscribes `name` (absolute) of type `pkg/msg/Name` with `qos`.
    pub fn subscribe(&self, name: &str, type_name: &str, qos: &QosProfile) -> Result<RawSubscription, RawError> {
        let inner = match &self.inner {
            Endpoints::Zenoh(node) => {
                split_type_name(type_name)?;
                dds_topic_name(name)?;
                RawReader::Zenoh(node.raw_subscription(name, type_name, qos)?)
            }
            Endpoints::Dds { context, subscriber, .. } => {
                let topic = dds_topic(context, name, type_name, qos)?;
                let reader = subscriber
                    .create_simple_datareader_no_key::<RawCdr, RawAdapter>(&topic, Some(QosPolicies::from(qos)))
                    .map_err(dds(format!("subscription {name}")))?;
                RawReader::Dds(reader)
            }
        };
        Ok(RawSubscription { topic: name.to_owned(), inner })
    }

    /// A publisher on `name` (absolute) of type `pkg/msg/Name` with `qos`.
    pub fn publisher(&self, name: &str, type_name: &str, qos: &QosProfile) -> Result<RawPublisher, RawError> {
        let inner = match &self.inner {
            Endpoints::Zenoh(node) => {
                split_type_name(type_name)?;
                dds_topic_name(name)?;
                RawWriter::Zenoh { publisher: node.raw_publisher(name, type_name, qos)?, context: Arc::clone(node.context()) }
            }
            Endpoints::Dds { context, publisher, .. } => {
                let topic = dds_topic(context, name, type_name, qos)?;
                let writer =
                    publisher.create_datawriter_no_key::<RawCdr, RawAdapter>(&topic, Some(QosPolicies::from(qos))).map_err(dds(format!("publisher {name}")))?;
                RawWriter::Dds { writer, matched: std::cell::Cell::new(0) }
            }
        };
        Ok(RawPublisher { topic: name.to_owned(), inner })
    }

    /// Every publisher discovery knows on ROS 2 topics (this node's own included): DDS
    /// discovery, or the Zenoh graph's liveliness tokens.
    pub fn discovered_publishers(&self) -> Vec<DiscoveredPublisher> {
        let context = match &self.inner {
            Endpoints::Dds { context, .. } => context,
            Endpoints::Zenoh(node) => {
                return node
                    .context()
                    .publishers()
                    .into_iter()
                    .map(|p| {
                        let qos = QosProfile::publisher_default().durability(if p.transient_local {
                            ros2_client::qos::Durability::TransientLocal
                        } else {
                            ros2_client::qos::Durability::Volatile
                        });
                        let qos = if p.reliable { qos } else { qos.reliability_best_effort() };
                        DiscoveredPublisher { topic: p.topic, type_name: p.type_name, dds_type_name: p.dds_type_name, qos, writer: p.gid }
                    })
                    .collect();
            }
        };
        context
            .domain_participant()
            .discovered_writers()
            .into_iter()
            .filter_map(|w| {
                let data = &w.publication_topic_data;
                Some(DiscoveredPublisher {
                    topic: ros_topic_name(&data.topic_name)?,
                    type_name: ros_type_name(&data.type_name),
                    dds_type_name: data.type_name.clone(),
                    qos: QosProfile::from(&data.qos()),
                    writer: data.key.to_bytes(),
                })
            })
            .collect()
    }
}

/// The DDS topic of ROS 2 topic `name` (absolute) and type `pkg/msg/Name`, as ros2-client names them.
fn dds_topic(context: &Context, name: &str, type_name: &str, qos: &QosProfile) -> Result<rustdds::Topic, RawError> {
    let (pkg, ty) = split_type_name(type_name)?;
    let dds_name = dds_topic_name(name)?;
    let dds_type = MessageTypeName::new(pkg, ty).dds_msg_type();
    context.domain_participant().create_topic(dds_name, dds_type, &QosPolicies::from(qos), TopicKind::NoKey).map_err(dds(format!("topic {name}")))
}

/// A publisher found by DDS discovery.
#[derive(Clone, Debug)]
pub struct DiscoveredPublisher {
    /// The ROS 2 topic (`/joint_states`).
    pub topic: String,
    /// `pkg/msg/Name`, if the DDS type name is a ROS 2 message type.
    pub type_name: Option<String>,
    pub dds_type_name: String,
    /// What it offers (history is not part of DDS discovery: reported as keep-last 1).
    pub qos: QosProfile,
    pub writer: [u8; 16],
}

/// Wall clock, ns since the epoch.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// Loopback helper for tests and tools that need no node: a context on `domain` like
/// [`crate::open_context_in`].
pub fn loopback_context(domain: u16) -> Result<super::Context, ShellError> {
    super::open_dds_context_on(domain, &[Ipv4Addr::LOCALHOST])
}

/// How long DDS keeps unacknowledged raw samples for a slow reader before a publish fails
/// (the player's reliable writers): long enough for a loaded machine, short of a hang.
pub const PLAYER_MAX_BLOCKING: Duration = Duration::from_millis(100);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_map_between_ros_and_dds() {
        assert_eq!(dds_topic_name("/joint_states").unwrap(), "rt/joint_states");
        assert_eq!(dds_topic_name("/hw/imu").unwrap(), "rt/hw/imu");
        assert!(dds_topic_name("joint_states").is_err());
        assert!(dds_topic_name("/a//b").is_err());
        assert_eq!(ros_topic_name("rt/hw/imu").as_deref(), Some("/hw/imu"));
        assert_eq!(ros_topic_name("rq/l04/standRequest"), None);
        assert_eq!(ros_topic_name("ros_discovery_info"), None);
        assert_eq!(ros_type_name("sensor_msgs::msg::dds_::JointState_").as_deref(), Some("sensor_msgs/msg/JointState"));
        assert_eq!(ros_type_name("std_srvs::srv::dds_::Trigger_Request_"), None);
        assert_eq!(ros_type_name("JointState"), None);
        assert_eq!(split_type_name("l04_msgs/msg/MotorState").unwrap(), ("l04_msgs", "MotorState"));
        assert!(split_type_name("l04_msgs/MotorState").is_err());
    }

    #[test]
    fn the_decoder_keeps_the_bytes_behind_their_header() {
        let raw = RawDecoder.decode_bytes(&[1, 2, 3], RepresentationIdentifier::CDR_LE).unwrap();
        assert_eq!(raw.0, [0, 1, 0, 0, 1, 2, 3]);
        assert_eq!(<RawAdapter as SerializerAdapter<RawCdr>>::to_bytes(&raw).unwrap().as_ref(), [1, 2, 3]);
        let be = RawDecoder.decode_bytes(&[9], RepresentationIdentifier::CDR_BE).unwrap();
        assert_eq!(be.0, [0, 0, 0, 0, 9]);
    }

    #[test]
    fn rtps_timestamps_convert_to_epoch_nanoseconds() {
        // 2^32 fractions = 1 s; half a second is 2^31.
        let t = Timestamp::from_ticks((1_700_000_000u64 << 32) + (1u64 << 31));
        assert_eq!(timestamp_ns(t), Some(1_700_000_000_500_000_000));
        assert_eq!(timestamp_ns(Timestamp::INVALID), None);
    }
}
