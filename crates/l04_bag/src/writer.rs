//! Writing a bag: the directory, its MCAP files and `metadata.yaml`.

use std::collections::{BTreeMap, HashMap};
use std::fs::{self, File};
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use l04_msgs::RosMessage;
use mcap::records::MessageHeader;
use serde::Serialize;

use crate::cdr;
use crate::definitions::{MessageDefinition, TypeCatalog};
use crate::error::{BagError, Context, Result};
use crate::metadata::{self, BagMetadata, CDR, FileInformation, NO_MESSAGES_START, TopicInformation, TopicMetadata};
use crate::qos::{self, QosProfile};

/// MCAP profile of ROS 2 bags.
pub const PROFILE: &str = "ros2";
/// Name of the MCAP metadata record that holds the bag's metadata.
pub const ROSBAG2_RECORD: &str = "rosbag2";
/// Key of that record's one entry.
pub const SERIALIZED_METADATA_KEY: &str = "serialized_metadata";
/// Channel metadata keys.
pub const QOS_KEY: &str = "offered_qos_profiles";
pub const TYPE_HASH_KEY: &str = "topic_type_hash";

/// Bytes a message record adds to a chunk besides its data: opcode, length, channel id,
/// sequence, log time and publish time.
const MESSAGE_RECORD_OVERHEAD: u64 = 1 + 8 + 2 + 4 + 8 + 8;

/// Chunk compression (MCAP storage-level, as `ros2 bag record -s mcap` with a storage config
/// `compression: Zstd` / `Lz4`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Compression {
    /// rosbag2's default for MCAP.
    #[default]
    None,
    Zstd,
    Lz4,
}

impl Compression {
    /// The chunk record's `compression` string.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "",
            Self::Zstd => "zstd",
            Self::Lz4 => "lz4",
        }
    }

    /// From a chunk record's `compression` string.
    pub fn from_chunk(name: &str) -> Option<Self> {
        match name {
            "" => Some(Self::None),
            "zstd" => Some(Self::Zstd),
            "lz4" => Some(Self::Lz4),
            _ => None,
        }
    }

    fn mcap(self) -> Option<mcap::Compression> {
        match self {
            Self::None => None,
            Self::Zstd => Some(mcap::Compression::Zstd),
            Self::Lz4 => Some(mcap::Compression::Lz4),
        }
    }
}

/// How the writer lays out the bag.
#[derive(Clone, Debug)]
pub struct WriterOptions {
    pub compression: Compression,
    /// Codec level; 0 is the codec's default (zstd 3, lz4 fast).
    pub compression_level: u32,
    /// Uncompressed bytes after which the open chunk is finished and handed to the OS. This
    /// bounds what a crash loses: everything in finished chunks survives a SIGKILL (it is in
    /// the page cache), the open chunk does not. 768 KiB is the MCAP C++ default rosbag2 uses.
    pub chunk_size: u64,
    /// Start a new file before the next message once the current file (its finished chunks)
    /// has reached this many bytes, like `ros2 bag record --max-bag-size`. At least 1024.
    pub max_file_size: Option<u64>,
    /// Start a new file before a message more than this after the file's first message,
    /// like `ros2 bag record --max-bag-duration`.
    pub max_file_duration: Option<Duration>,
    /// `ros_distro` in the metadata: the distro the recording is compatible with (the suite
    /// talks to Kilted; the Rust nodes have no ROS_DISTRO of their own).
    pub ros_distro: String,
    /// `custom_data` in the metadata.
    pub custom_data: BTreeMap<String, String>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Compression::None,
            compression_level: 0,
            chunk_size: 768 * 1024,
            max_file_size: None,
            max_file_duration: None,
            ros_distro: "kilted".to_owned(),
            custom_data: BTreeMap::new(),
        }
    }
}

impl WriterOptions {
    fn validate(&self) -> Result<()> {
        let bad = |reason: &str| Err(BagError::InvalidOptions(reason.to_owned()));
        if self.chunk_size == 0 {
            return bad("chunk_size must be positive");
        }
        // rosbag2_storage_mcap's get_minimum_split_file_size.
        if self.max_file_size.is_some_and(|s| s < 1024) {
            return bad("max_file_size must be at least 1024 bytes");
        }
        if self.max_file_duration.is_some_and(|d| d.is_zero()) {
            return bad("max_file_duration must be positive");
        }
        Ok(())
    }
}

/// A topic added to a [`BagWriter`]; pass it to the `write` methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TopicId(usize);

/// A message's header fields besides its topic.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MessageMeta {
    /// When the recorder received it (ns since the epoch): rosbag2's `recv_timestamp`, the
    /// time bags are ordered and played by.
    pub log_time: u64,
    /// When it was published (rosbag2's `send_timestamp`); the log time if unknown.
    pub publish_time: u64,
    /// The publisher's sequence number, or a recorder-assigned counter.
    pub sequence: u32,
}

/// Counters for monitoring a recording.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WriterStats {
    /// Messages accepted by `write`.
    pub messages: u64,
    /// Messages in finished chunks, i.e. handed to the OS: a SIGKILL cannot lose them.
    pub messages_on_disk: u64,
    /// Files started so far (the current one included).
    pub files: usize,
    /// The file being written.
    pub current_file: PathBuf,
}

/// Counts bytes as they go to the file: the file size for splitting, and the stream position
/// without a seek. Shared because the MCAP writer owns the sink.
struct Sink {
    inner: BufWriter<File>,
    position: Arc<AtomicU64>,
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.position.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

impl Seek for Sink {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        // The writer runs in buffered-chunk mode and only asks for its position; a real seek
        // is forwarded anyway, keeping the count in step.
        if pos == SeekFrom::Current(0) {
            return Ok(self.position.load(Ordering::Relaxed));
        }
        let at = self.inner.seek(pos)?;
        self.position.store(at, Ordering::Relaxed);
        Ok(at)
    }
}

struct WriterTopic {
    metadata: TopicMetadata,
    definition: MessageDefinition,
    message_count: u64,
    next_sequence: u32,
    /// Channel id in the current file.
    channel_id: u16,
}

struct OpenFile {
    writer: mcap::Writer<Sink>,
    position: Arc<AtomicU64>,
    path: PathBuf,
    name: String,
    schema_ids: HashMap<String, u16>,
    /// Uncompressed bytes in the open chunk.
    pending: u64,
    start: Option<u64>,
    end: u64,
    count: u64,
}

impl OpenFile {
    fn info(&self) -> FileInformation {
        file_information(&self.name, self.start, self.end, self.count)
    }

    /// Bytes handed to the file so far (finished chunks and records outside chunks).
    fn size(&self) -> u64 {
        self.position.load(Ordering::Relaxed)
    }
}

/// Writes a rosbag2 bag: `<dir>/<name>_0.mcap`, `<name>_1.mcap`, ... (`<name>` being the
/// directory's name) and, on [`BagWriter::close`], `<dir>/metadata.yaml`.
///
/// Messages are CDR bytes with their encapsulation header (what a ROS 2 subscription
/// receives); [`BagWriter::write_message`] serializes a message struct first.
///
/// Dropping an open writer closes it and logs any error; call `close` to see errors.
pub struct BagWriter {
    dir: PathBuf,
    base_name: String,
    options: WriterOptions,
    catalog: TypeCatalog,
    topics: Vec<WriterTopic>,
    file: Option<OpenFile>,
    closed_files: Vec<FileInformation>,
    bag_start: Option<u64>,
    bag_end: u64,
    messages: u64,
    messages_on_disk: u64,
    failed: Option<String>,
    closed: bool,
}

impl BagWriter {
    /// Creates the bag directory `dir` (refusing an existing one, as rosbag2 does) with the
    /// types of [`TypeCatalog::builtin`].
    pub fn create(dir: impl AsRef<Path>, options: WriterOptions) -> Result<Self> {
        Self::create_with_catalog(dir, options, TypeCatalog::builtin())
    }

    /// Like [`Self::create`], resolving topic types in `catalog`.
    pub fn create_with_catalog(dir: impl AsRef<Path>, options: WriterOptions, catalog: TypeCatalog) -> Result<Self> {
        options.validate()?;
        let dir = dir.as_ref().to_owned();
        let base_name = dir
            .file_name()
            .and_then(|n| n.to_str())
            .filter(|n| !n.is_empty())
            .ok_or_else(|| BagError::InvalidOptions(format!("{}: the bag directory needs a UTF-8 name", dir.display())))?
            .to_owned();
        if dir.exists() {
            return Err(BagError::AlreadyExists(dir));
        }
        fs::create_dir_all(&dir).at(&dir)?;
        let mut writer = Self {
            dir,
            base_name,
            options,
            catalog,
            topics: Vec::new(),
            file: None,
            closed_files: Vec::new(),
            bag_start: None,
            bag_end: 0,
            messages: 0,
            messages_on_disk: 0,
            failed: None,
            closed: false,
        };
        writer.open_file()?;
        tracing::info!(bag = %writer.dir.display(), compression = ?writer.options.compression, "recording started");
        Ok(writer)
    }

    /// The bag directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Adds a topic of message type `M`, its definition and hash taken from the catalog.
    pub fn add_topic<M: RosMessage>(&mut self, name: &str, offered_qos_profiles: &[QosProfile]) -> Result<TopicId> {
        self.add_topic_of_type(name, &M::type_name(), offered_qos_profiles)
    }

    /// Adds a topic by type name (`pkg/msg/Name`), its definition and hash taken from the catalog.
    pub fn add_topic_of_type(&mut self, name: &str, type_name: &str, offered_qos_profiles: &[QosProfile]) -> Result<TopicId> {
        let topic_err = |source| BagError::Definition { topic: name.to_owned(), source };
        let definition = self.catalog.definition(type_name).map_err(topic_err)?;
        let type_description_hash = self.catalog.type_hash(type_name).map_err(topic_err)?;
        let metadata = TopicMetadata {
            name: name.to_owned(),
            type_name: type_name.to_owned(),
            serialization_format: CDR.to_owned(),
            offered_qos_profiles: offered_qos_profiles.to_vec(),
            type_description_hash,
        };
        self.add_topic_with_definition(metadata, definition)
    }

    /// Adds a topic whose type the catalog does not know (e.g. forwarded from another bag):
    /// the caller supplies the schema and the hash.
    pub fn add_topic_with_definition(&mut self, metadata: TopicMetadata, definition: MessageDefinition) -> Result<TopicId> {
        self.check_usable()?;
        let invalid = |reason: &str| BagError::InvalidTopic { topic: metadata.name.clone(), reason: reason.to_owned() };
        if !metadata.name.starts_with('/') {
            return Err(invalid("a recorded topic name is fully qualified (starts with '/')"));
        }
        if metadata.type_name.is_empty() {
            return Err(invalid("the type name is empty"));
        }
        if self.topics.iter().any(|t| t.metadata.name == metadata.name) {
            return Err(BagError::DuplicateTopic(metadata.name));
        }
        let mut topic = WriterTopic { metadata, definition, message_count: 0, next_sequence: 1, channel_id: 0 };
        let file = self.file.as_mut().ok_or_else(|| BagError::Failed("no open file".into()))?;
        let result = register_topic(file, &mut topic);
        self.record_failure(result)?;
        tracing::debug!(topic = %topic.metadata.name, type_name = %topic.metadata.type_name, "topic added");
        self.topics.push(topic);
        Ok(TopicId(self.topics.len() - 1))
    }

    /// The id of an added topic.
    pub fn topic_id(&self, name: &str) -> Option<TopicId> {
        self.topics.iter().position(|t| t.metadata.name == name).map(TopicId)
    }

    /// The metadata of an added topic.
    pub fn topic(&self, id: TopicId) -> Option<&TopicMetadata> {
        self.topics.get(id.0).map(|t| &t.metadata)
    }

    /// Writes one message (CDR bytes with encapsulation header) received at `log_time` (ns
    /// since the epoch); the publish time is the log time and the sequence a per-topic count.
    pub fn write(&mut self, topic: TopicId, log_time: u64, data: &[u8]) -> Result<()> {
        let sequence = self.topics.get(topic.0).ok_or(BagError::UnknownTopicId(topic.0))?.next_sequence;
        self.write_with(topic, MessageMeta { log_time, publish_time: log_time, sequence }, data)
    }

    /// Serializes `message` to CDR and writes it like [`Self::write`].
    pub fn write_message<M: Serialize>(&mut self, topic: TopicId, log_time: u64, message: &M) -> Result<()> {
        let name = &self.topics.get(topic.0).ok_or(BagError::UnknownTopicId(topic.0))?.metadata.name;
        let data = cdr::serialize(message).map_err(|source| BagError::Cdr { topic: name.clone(), source })?;
        self.write(topic, log_time, &data)
    }

    /// Writes one message with explicit header fields.
    pub fn write_with(&mut self, topic: TopicId, meta: MessageMeta, data: &[u8]) -> Result<()> {
        self.check_usable()?;
        if topic.0 >= self.topics.len() {
            return Err(BagError::UnknownTopicId(topic.0));
        }
        if self.should_split(meta.log_time) {
            self.split()?;
        }
        let t = &mut self.topics[topic.0];
        let file = self.file.as_mut().ok_or_else(|| BagError::Failed("no open file".into()))?;
        let header = MessageHeader { channel_id: t.channel_id, sequence: meta.sequence, log_time: meta.log_time, publish_time: meta.publish_time };
        let result = file.writer.write_to_known_channel(&header, data).at(&file.path);
        self.record_failure(result)?;

        let t = &mut self.topics[topic.0];
        t.message_count += 1;
        t.next_sequence = meta.sequence.wrapping_add(1);
        let file = self.file.as_mut().expect("checked above");
        file.count += 1;
        file.start = Some(file.start.map_or(meta.log_time, |s| s.min(meta.log_time)));
        file.end = file.end.max(meta.log_time);
        file.pending += MESSAGE_RECORD_OVERHEAD + data.len() as u64;
        self.bag_start = Some(self.bag_start.map_or(meta.log_time, |s| s.min(meta.log_time)));
        self.bag_end = self.bag_end.max(meta.log_time);
        self.messages += 1;
        if file.pending >= self.options.chunk_size {
            self.flush()?;
        }
        Ok(())
    }

    /// Finishes the open chunk and hands everything written so far to the OS, so that a
    /// crash from now on loses none of it. Called by the writer whenever a chunk is full; a
    /// recorder may call it on a timer to also bound the loss in time.
    pub fn flush(&mut self) -> Result<()> {
        self.check_usable()?;
        let file = self.file.as_mut().ok_or_else(|| BagError::Failed("no open file".into()))?;
        let result = file.writer.flush().at(&file.path);
        self.record_failure(result)?;
        let file = self.file.as_mut().expect("checked above");
        file.pending = 0;
        self.messages_on_disk = self.messages;
        Ok(())
    }

    /// Counters for monitoring.
    pub fn stats(&self) -> WriterStats {
        WriterStats {
            messages: self.messages,
            messages_on_disk: self.messages_on_disk,
            files: self.closed_files.len() + usize::from(self.file.is_some()),
            current_file: self.file.as_ref().map(|f| f.path.clone()).unwrap_or_default(),
        }
    }

    /// The metadata as it would be written now.
    pub fn metadata(&self) -> BagMetadata {
        let mut md = BagMetadata::empty(&self.options.ros_distro, self.options.custom_data.clone());
        md.files = self.closed_files.clone();
        md.files.extend(self.file.as_ref().map(OpenFile::info));
        md.relative_file_paths = md.files.iter().map(|f| f.path.clone()).collect();
        md.message_count = self.messages;
        if let Some(start) = self.bag_start {
            md.starting_time_ns = start;
            md.duration_ns = self.bag_end - start;
        }
        md.topics = self.topics.iter().map(|t| TopicInformation { topic: t.metadata.clone(), message_count: t.message_count }).collect();
        md
    }

    /// Finishes the last file (its summary and footer) and writes `metadata.yaml`.
    pub fn close(mut self) -> Result<BagMetadata> {
        self.close_inner()
    }

    fn close_inner(&mut self) -> Result<BagMetadata> {
        self.check_usable()?;
        self.closed = true;
        self.finish_file()?;
        let md = self.metadata();
        md.write(&self.dir)?;
        tracing::info!(bag = %self.dir.display(), messages = md.message_count, files = md.files.len(), "recording closed");
        Ok(md)
    }

    fn check_usable(&self) -> Result<()> {
        if let Some(reason) = &self.failed {
            return Err(BagError::Failed(reason.clone()));
        }
        if self.closed {
            return Err(BagError::Failed("the writer is closed".into()));
        }
        Ok(())
    }

    /// A failed MCAP writer cannot continue (its chunk state is lost): later calls fail fast.
    fn record_failure<T>(&mut self, result: Result<T>) -> Result<T> {
        if let Err(e) = &result {
            tracing::error!(bag = %self.dir.display(), error = %e, "bag writer failed");
            self.failed = Some(e.to_string());
        }
        result
    }

    fn should_split(&self, log_time: u64) -> bool {
        let Some(file) = &self.file else { return false };
        // A file holds at least one message, so a limit below the file's fixed overhead
        // cannot split on every message.
        let by_size = self.options.max_file_size.is_some_and(|max| file.count > 0 && file.size() >= max);
        let by_time = match (self.options.max_file_duration, file.start) {
            (Some(max), Some(start)) => u128::from(log_time.saturating_sub(start)) > max.as_nanos(),
            _ => false,
        };
        by_size || by_time
    }

    fn split(&mut self) -> Result<()> {
        self.finish_file()?;
        self.open_file()?;
        let file = self.file.as_mut().expect("just opened");
        let mut result = Ok(());
        for topic in &mut self.topics {
            result = register_topic(file, topic);
            if result.is_err() {
                break;
            }
        }
        self.record_failure(result)?;
        tracing::info!(file = %self.file.as_ref().map(|f| f.path.display().to_string()).unwrap_or_default(), "split to a new file");
        Ok(())
    }

    /// Opens `<name>_<n>.mcap` and writes its header and a first `rosbag2` record (as rosbag2
    /// does at open, which also lets a repair find custom_data and ros_distro after a kill).
    fn open_file(&mut self) -> Result<()> {
        let name = format!("{}_{}.mcap", self.base_name, self.closed_files.len());
        let path = self.dir.join(&name);
        let file = File::create_new(&path).at(&path)?;
        let position = Arc::new(AtomicU64::new(0));
        let sink = Sink { inner: BufWriter::with_capacity(256 * 1024, file), position: position.clone() };
        let options = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(format!("l04_bag {} ({})", env!("CARGO_PKG_VERSION"), mcap::LIBRARY_IDENTIFIER))
            .compression(self.options.compression.mcap())
            .compression_level(self.options.compression_level)
            // Multithreaded zstd is slower than one thread on the 2-core targets.
            .compression_threads(0)
            // Chunks end only on flush(): their size is ours to control, see chunk_size.
            .chunk_size(None)
            // Buffered chunks reach the file whole, so a kill never leaves a half chunk with
            // placeholder lengths in the middle of the data.
            .disable_seeking(true);
        let writer = self.record_failure(mcap::Writer::with_options(sink, options).at(&path))?;
        self.file = Some(OpenFile { writer, position, path: path.clone(), name, schema_ids: HashMap::new(), pending: 0, start: None, end: 0, count: 0 });
        let record = rosbag2_record(&self.metadata());
        let file = self.file.as_mut().expect("just set");
        let result = file.writer.write_metadata(&record).and_then(|()| file.writer.flush()).at(&path);
        self.record_failure(result)
    }

    /// Writes the final `rosbag2` record, the summary and the footer; syncs the file.
    fn finish_file(&mut self) -> Result<()> {
        let Some(info) = self.file.as_ref().map(OpenFile::info) else { return Ok(()) };
        let record = rosbag2_record(&self.metadata());
        let mut file = self.file.take().expect("checked above");
        let path = file.path.clone();
        let result = (|| {
            file.writer.write_metadata(&record).at(&path)?;
            file.writer.finish().at(&path)?;
            let sink = file.writer.into_inner();
            let inner = sink.inner.into_inner().map_err(io::IntoInnerError::into_error).at(&path)?;
            inner.sync_all().at(&path)
        })();
        self.record_failure(result)?;
        self.messages_on_disk = self.messages;
        self.closed_files.push(info);
        metadata::sync_dir(&self.dir);
        Ok(())
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        if !self.closed
            && self.failed.is_none()
            && let Err(e) = self.close_inner()
        {
            tracing::error!(bag = %self.dir.display(), error = %e, "closing the bag on drop failed");
        }
    }
}

/// Writes the topic's schema (once per file and type) and channel into the open file.
fn register_topic(file: &mut OpenFile, topic: &mut WriterTopic) -> Result<()> {
    let md = &topic.metadata;
    let schema_id = match file.schema_ids.get(&md.type_name) {
        Some(&id) => id,
        None => {
            let def = &topic.definition;
            let id = file.writer.add_schema(&md.type_name, &def.encoding, def.text.as_bytes()).at(&file.path)?;
            file.pending += def.text.len() as u64 + md.type_name.len() as u64 + 32;
            file.schema_ids.insert(md.type_name.clone(), id);
            id
        }
    };
    let qos_yaml = qos::profiles_to_yaml(&md.offered_qos_profiles);
    file.pending += qos_yaml.len() as u64 + md.name.len() as u64 + 128;
    let channel_metadata = BTreeMap::from([(QOS_KEY.to_owned(), qos_yaml), (TYPE_HASH_KEY.to_owned(), md.type_description_hash.clone())]);
    topic.channel_id = file.writer.add_channel(schema_id, &md.name, &md.serialization_format, &channel_metadata).at(&file.path)?;
    Ok(())
}

/// The `rosbag2` metadata record of `md`.
pub(crate) fn rosbag2_record(md: &BagMetadata) -> mcap::records::Metadata {
    mcap::records::Metadata { name: ROSBAG2_RECORD.to_owned(), metadata: BTreeMap::from([(SERIALIZED_METADATA_KEY.to_owned(), md.to_serialized())]) }
}

pub(crate) fn file_information(name: &str, start: Option<u64>, end: u64, count: u64) -> FileInformation {
    FileInformation {
        path: name.to_owned(),
        starting_time_ns: start.unwrap_or(NO_MESSAGES_START),
        duration_ns: start.map_or(0, |s| end.saturating_sub(s)),
        message_count: count,
    }
}
