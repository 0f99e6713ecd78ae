//! # l04_bag — rosbag2 bags in MCAP storage, as `ros2 bag record -s mcap` writes them
//!
//! A bag is a directory `<dir>/` holding `<dir>_0.mcap`, `<dir>_1.mcap`, ... and a
//! `metadata.yaml`. Each MCAP file has the `ros2` profile; one schema per message type, its
//! encoding `ros2msg` and its data the full definition text (the type's `.msg` followed by
//! every nested type's, see [`definitions`]); one channel per topic, message encoding `cdr`,
//! with the metadata `offered_qos_profiles` (YAML) and `topic_type_hash` (RIHS01); and
//! `rosbag2` metadata records carrying the bag's metadata. Readers: `ros2 bag info/play`,
//! Foxglove, the `rosbags` Python package, and [`BagReader`].
//!
//! - [`BagWriter`]: topics, messages (raw CDR or message structs), chunk compression (zstd,
//!   lz4), splitting by size or duration, `metadata.yaml` at close.
//! - [`BagReader`]: metadata (topics, types, counts, duration: `bag info`) and messages in
//!   log-time order across files with their CDR bytes and timestamps (`bag play`).
//! - [`repair`]: after a crash or SIGKILL, restores every file's summary and footer from the
//!   chunks that reached the disk and regenerates `metadata.yaml`. The loss is bounded by the
//!   writer's [`WriterOptions::chunk_size`] (the open chunk) per file being written.
//!
//! Where this crate's files differ from rosbag2's, on purpose or by necessity:
//! - The schema texts are `l04_msgs`' `.msg` files, whose comments are stripped; rosbag2
//!   copies the installed files, comments included. Field lines, and so parsers and hashes,
//!   are the same.
//! - Chunk CRCs are written (rosbag2 turns them off): a repair uses them to tell a damaged
//!   chunk from a good one. Every reader accepts both.
//! - Chunks end at [`WriterOptions::chunk_size`] or on [`BagWriter::flush`], and reach the file
//!   whole (the MCAP writer's buffered mode), so a kill leaves only complete chunks before
//!   the cut.
//! - `metadata.yaml` lists topics in the order they were added (rosbag2: hash-map order).
//!
//! ```no_run
//! use l04_bag::{BagReader, BagWriter, QosProfile, WriterOptions, Compression};
//! use l04_msgs::sensor_msgs::JointState;
//!
//! # fn main() -> Result<(), l04_bag::BagError> {
//! let options = WriterOptions { compression: Compression::Zstd, ..WriterOptions::default() };
//! let mut bag = BagWriter::create("runs/bag_1", options)?;
//! let joints = bag.add_topic::<JointState>("/joint_states", &[QosProfile::default()])?;
//! bag.write_message(joints, 1_700_000_000_000_000_000, &JointState::default())?;
//! bag.close()?;
//!
//! let reader = BagReader::open("runs/bag_1")?;
//! for topic in &reader.metadata().topics {
//!     println!("{} {} {}", topic.topic.name, topic.topic.type_name, topic.message_count);
//! }
//! for message in reader.messages()? {
//!     let message = message?;
//!     let state: JointState = message.decode()?;
//!     println!("{} {} {:?}", message.log_time, message.topic.name, state.position);
//! }
//! # Ok(())
//! # }
//! ```

/// CDR as ROS 2 sends it (the same code every node publishes with), from l04_msgs.
pub use l04_msgs::cdr;
pub mod definitions;
mod error;
pub mod metadata;
pub mod qos;
mod reader;
mod repair;
mod storage;
mod writer;
mod yaml;

pub use definitions::{MessageDefinition, TypeCatalog};
pub use error::{BagError, DefinitionError, Result};
pub use metadata::{BagMetadata, FileInformation, TopicInformation, TopicMetadata};
pub use qos::QosProfile;
pub use reader::{BagMessage, BagReader, FileSummary, MessageFilter, Messages};
pub use repair::{FileRepair, RepairOutcome, RepairReport, repair};
/// The largest chunk (uncompressed) the reader and `repair` decode. A chunk's sizes come from
/// the file and mcap allocates what they claim: one damaged size field would otherwise ask for
/// ~10^17 bytes and abort the process. rosbag2 writes 768 KiB chunks, the mcap CLI 4 MiB.
pub const MAX_CHUNK_BYTES: usize = 256 << 20;

pub use writer::{BagWriter, Compression, MessageMeta, TopicId, WriterOptions, WriterStats};
