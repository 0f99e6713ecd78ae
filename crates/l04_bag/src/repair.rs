//! Restoring a bag whose recording was cut short (SIGKILL, power loss, full disk).
//!
//! Every `.mcap` file of the directory is checked. A file with a readable summary is left as
//! it is. Any other file is scanned record by record from the start, tolerating a truncated
//! or garbled tail: every complete chunk whose CRC checks out is kept (a damaged chunk in
//! the middle is dropped and the scan goes on), the scan stops at the first record it cannot
//! frame. The kept records are written to a new file with the same schema and channel ids,
//! the same chunk boundaries and compression, a fresh `rosbag2` record, a summary and a
//! footer; it replaces the original by an atomic rename. Then `metadata.yaml` is regenerated
//! from all files. `custom_data` and `ros_distro` come from the newest `rosbag2` record found
//! (the writer puts one at the start of each file), else from the old `metadata.yaml`.

use std::collections::{BTreeMap, HashMap};
use std::fs::{self, File};
use std::io::{self, BufWriter, Read};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::error::{BagError, Context, Result};
use crate::metadata::{self, BagMetadata, FileInformation, TopicInformation, TopicMetadata};
use crate::storage;
use crate::writer::{self, Compression, PROFILE, ROSBAG2_RECORD, SERIALIZED_METADATA_KEY};

/// What [`repair`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RepairReport {
    pub files: Vec<FileRepair>,
    /// The regenerated `metadata.yaml`.
    pub metadata: BagMetadata,
}

impl RepairReport {
    /// Messages in the repaired bag.
    pub fn message_count(&self) -> u64 {
        self.metadata.message_count
    }
}

/// What happened to one file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileRepair {
    pub path: PathBuf,
    pub outcome: RepairOutcome,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RepairOutcome {
    /// The file was complete; it was read, not written.
    Intact { messages: u64 },
    /// The file was rewritten from what the scan recovered.
    Rewritten {
        messages: u64,
        /// Complete chunks whose CRC or compression was bad.
        chunks_dropped: u64,
        /// Bytes after the last usable record (the cut-off tail).
        bytes_discarded: u64,
        /// Why the scan ended (end of data section, or the error at the tail).
        stopped: String,
    },
    /// Not an MCAP file; left alone and not listed in the metadata.
    Skipped { reason: String },
}

/// Repairs the bag directory `dir` (see the module documentation) and returns what it did.
pub fn repair(dir: impl AsRef<Path>) -> Result<RepairReport> {
    let dir = dir.as_ref();
    let paths = storage::mcap_files(dir)?;
    if paths.is_empty() {
        return Err(BagError::NoFiles(dir.to_owned()));
    }
    let mut scans = Vec::with_capacity(paths.len());
    let mut reports = Vec::with_capacity(paths.len());
    for path in paths {
        let scan = check_file(&path)?;
        let outcome = match &scan {
            Scanned::Skipped(reason) => RepairOutcome::Skipped { reason: reason.clone() },
            Scanned::Intact(s) => RepairOutcome::Intact { messages: s.count },
            Scanned::Rewrite(s, r) => {
                RepairOutcome::Rewritten { messages: s.count, chunks_dropped: r.chunks_dropped, bytes_discarded: r.bytes_discarded, stopped: r.stopped.clone() }
            }
        };
        tracing::info!(file = %path.display(), ?outcome, "repair: file checked");
        reports.push(FileRepair { path, outcome });
        scans.push(scan);
    }

    let old = match BagMetadata::read(dir) {
        Ok(md) => Some(md),
        Err(e) => {
            tracing::info!(bag = %dir.display(), error = %e, "repair: no usable metadata.yaml, regenerating it");
            None
        }
    };
    let metadata = bag_metadata(&scans, old.as_ref());

    // Rewritten files get the final metadata in their rosbag2 record, then replace the originals.
    for scan in scans {
        if let Scanned::Rewrite(_, rewrite) = scan {
            rewrite.finish(&metadata)?;
        }
    }
    metadata.write(dir)?;
    tracing::info!(bag = %dir.display(), messages = metadata.message_count, files = metadata.files.len(), "repair: done");
    Ok(RepairReport { files: reports, metadata })
}

/// What a file holds, however it was read.
#[derive(Default)]
struct FileContent {
    path: PathBuf,
    /// Channels by id, with their topic metadata.
    channels: BTreeMap<u16, TopicMetadata>,
    counts: BTreeMap<u16, u64>,
    count: u64,
    start: Option<u64>,
    end: u64,
    /// The newest `serialized_metadata` found.
    rosbag2: Option<String>,
}

impl FileContent {
    fn message(&mut self, channel_id: u16, log_time: u64) {
        *self.counts.entry(channel_id).or_default() += 1;
        self.count += 1;
        self.start = Some(self.start.map_or(log_time, |s| s.min(log_time)));
        self.end = self.end.max(log_time);
    }
}

enum Scanned {
    Skipped(String),
    Intact(FileContent),
    Rewrite(FileContent, Box<Rewrite>),
}

fn check_file(path: &Path) -> Result<Scanned> {
    let mut file = File::open(path).at(path)?;
    let mut magic = Vec::with_capacity(8);
    (&mut file).take(8).read_to_end(&mut magic).at(path)?;
    // A file cut inside its magic is an empty recording; anything else must start with it.
    if magic.as_slice() != &mcap::MAGIC[..magic.len()] {
        return Ok(Scanned::Skipped("does not start with the MCAP magic".into()));
    }
    // Without statistics the counts would need a scan anyway: such a file is rewritten; so is
    // one with a chunk that does not decode (the summary cannot vouch for its messages).
    if let Some(summary) = storage::read_summary(path, &mut file)?
        && let Some(stats) = &summary.stats
        && chunks_decode(path, &mut file, &summary)?
    {
        let mut content = FileContent { path: path.to_owned(), ..FileContent::default() };
        for (&id, channel) in &summary.channels {
            content.channels.insert(id, storage::topic_from_channel(path, channel));
        }
        content.counts = stats.channel_message_counts.clone();
        content.count = stats.message_count;
        if stats.message_count > 0 {
            content.start = Some(stats.message_start_time);
            content.end = stats.message_end_time;
        }
        content.rosbag2 = storage::rosbag2_metadata(path, &mut file, &summary)?;
        return Ok(Scanned::Intact(content));
    }
    let (content, rewrite) = scan_and_rewrite(path)?;
    Ok(Scanned::Rewrite(content, Box::new(rewrite)))
}

/// Every chunk the summary indexes decodes, CRC included.
fn chunks_decode(path: &Path, file: &mut File, summary: &mcap::Summary) -> Result<bool> {
    for index in &summary.chunk_indexes {
        let Some(record) = storage::read_span(path, file, index.chunk_start_offset, index.chunk_length)? else { return Ok(false) };
        let (Some((&opcode, rest)), true) = (record.split_first(), record.len() >= 9) else { return Ok(false) };
        let body = &rest[8..];
        let header = match mcap::parse_record(opcode, body) {
            Ok(Record::Chunk { header, .. }) => header,
            _ => return Ok(false),
        };
        if chunk_records(body, usize::try_from(header.uncompressed_size).unwrap_or(usize::MAX)).is_err() {
            tracing::warn!(file = %path.display(), at = index.chunk_start_offset, "repair: a chunk does not decode: rescanning the file");
            return Ok(false);
        }
    }
    Ok(true)
}

/// A repaired copy being written next to the original.
struct Rewrite {
    path: PathBuf,
    tmp: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    chunks_dropped: u64,
    bytes_discarded: u64,
    stopped: String,
}

impl Rewrite {
    fn finish(mut self, metadata: &BagMetadata) -> Result<()> {
        let tmp = self.tmp.clone();
        self.writer.write_metadata(&writer::rosbag2_record(metadata)).at(&tmp)?;
        self.writer.finish().at(&tmp)?;
        let file = self.writer.into_inner().into_inner().map_err(io::IntoInnerError::into_error).at(&tmp)?;
        file.sync_all().at(&tmp)?;
        fs::rename(&tmp, &self.path).at(&self.path)?;
        if let Some(dir) = self.path.parent() {
            metadata::sync_dir(dir);
        }
        Ok(())
    }
}

/// Records not yet written because the output (whose compression the first chunk decides)
/// does not exist yet.
enum Deferred {
    Metadata(mcap::records::Metadata),
    Attachment(mcap::Attachment<'static>),
}

struct Scanner {
    path: PathBuf,
    tmp: PathBuf,
    out: Option<mcap::Writer<BufWriter<File>>>,
    deferred: Vec<Deferred>,
    content: FileContent,
    /// Schema names by id, to give channels their type.
    type_names: HashMap<u16, String>,
    chunks_dropped: u64,
    messages_dropped: u64,
}

impl Scanner {
    fn out(&mut self, compression: Compression) -> Result<&mut mcap::Writer<BufWriter<File>>> {
        if self.out.is_none() {
            let file = File::create(&self.tmp).at(&self.tmp)?;
            let options = mcap::WriteOptions::new()
                .profile(PROFILE)
                .library(format!("l04_bag {} repair ({})", env!("CARGO_PKG_VERSION"), mcap::LIBRARY_IDENTIFIER))
                .compression(match compression {
                    Compression::None => None,
                    Compression::Zstd => Some(mcap::Compression::Zstd),
                    Compression::Lz4 => Some(mcap::Compression::Lz4),
                })
                .compression_threads(0)
                .chunk_size(None)
                .disable_seeking(true);
            let mut out = mcap::Writer::with_options(BufWriter::new(file), options).at(&self.tmp)?;
            for record in self.deferred.drain(..) {
                match record {
                    Deferred::Metadata(m) => out.write_metadata(&m),
                    Deferred::Attachment(a) => out.attach(&a),
                }
                .at(&self.tmp)?;
            }
            self.out = Some(out);
        }
        Ok(self.out.as_mut().expect("just created"))
    }

    /// Handles one record of the data section (`compression` is that of the chunk it came
    /// from). Errors are the output's: the input's problems never get here.
    fn record(&mut self, record: Record<'_>, compression: Compression) -> Result<()> {
        match record {
            Record::Schema { header, data } => {
                let tmp = self.tmp.clone();
                self.type_names.insert(header.id, header.name.clone());
                let result = self.out(compression)?.add_schema_with_id(header.id, &header.name, &header.encoding, &data);
                self.soft(result, "schema", &tmp)?;
            }
            Record::Channel(ch) => {
                let tmp = self.tmp.clone();
                let out = self.out(compression)?;
                let result = out.add_channel_with_id(ch.id, ch.schema_id, &ch.topic, &ch.message_encoding, &ch.metadata);
                if !self.soft(result, "channel", &tmp)? {
                    return Ok(());
                }
                let schema = self.schema_of(ch.schema_id);
                let channel =
                    mcap::Channel { id: ch.id, topic: ch.topic.clone(), schema, message_encoding: ch.message_encoding.clone(), metadata: ch.metadata.clone() };
                self.content.channels.insert(ch.id, storage::topic_from_channel(&self.path, &channel));
            }
            Record::Message { header, data } => self.message(&header, &data, compression)?,
            Record::Metadata(m) if m.name == ROSBAG2_RECORD => {
                // Superseded by the record written at the end of the repair.
                if let Some(text) = m.metadata.get(SERIALIZED_METADATA_KEY) {
                    self.content.rosbag2 = Some(text.clone());
                }
            }
            Record::Metadata(m) => match self.out.as_mut() {
                Some(out) => out.write_metadata(&m).at(&self.tmp)?,
                None => self.deferred.push(Deferred::Metadata(m)),
            },
            Record::Attachment { header, data, .. } => {
                let attachment = mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data: std::borrow::Cow::Owned(data.into_owned()),
                };
                match self.out.as_mut() {
                    Some(out) => out.attach(&attachment).at(&self.tmp)?,
                    None => self.deferred.push(Deferred::Attachment(attachment)),
                }
            }
            // Indexes and statistics are rebuilt by the new file's writer.
            _ => {}
        }
        Ok(())
    }

    /// A schema or channel the output refuses (its schema was in a dropped chunk, or it
    /// contradicts an earlier record) is skipped, not fatal: returns whether it was added.
    fn soft(&self, result: mcap::McapResult<u16>, what: &str, tmp: &Path) -> Result<bool> {
        match result {
            Ok(_) => Ok(true),
            Err(e @ (mcap::McapError::UnknownSchema(..) | mcap::McapError::ConflictingSchemas(_) | mcap::McapError::ConflictingChannels(_))) => {
                tracing::warn!(file = %self.path.display(), error = %e, "repair: {what} record skipped");
                Ok(false)
            }
            Err(e) => Err(BagError::Mcap { path: tmp.to_owned(), source: e }),
        }
    }

    fn schema_of(&self, schema_id: u16) -> Option<std::sync::Arc<mcap::Schema<'static>>> {
        // Only the schema's name matters here (the topic's type); the output keeps the data.
        self.type_names
            .get(&schema_id)
            .map(|name| std::sync::Arc::new(mcap::Schema { id: schema_id, name: name.clone(), encoding: String::new(), data: Vec::new().into() }))
    }

    fn message(&mut self, header: &MessageHeader, data: &[u8], compression: Compression) -> Result<()> {
        let tmp = self.tmp.clone();
        match self.out(compression)?.write_to_known_channel(header, data) {
            Ok(()) => self.content.message(header.channel_id, header.log_time),
            Err(mcap::McapError::UnknownChannel(..)) => {
                // Its channel record was in a dropped chunk: the message cannot be typed.
                self.messages_dropped += 1;
            }
            Err(e) => return Err(BagError::Mcap { path: tmp, source: e }),
        }
        Ok(())
    }
}

impl Scanner {
    /// Keeps a chunk only if all of it decodes (CRC included), so a damaged chunk never
    /// contributes half its messages.
    /// `body`: the chunk record as the file holds it (after opcode and length).
    fn chunk(&mut self, header: mcap::records::ChunkHeader, body: &[u8], at: u64) -> Result<()> {
        let Some(compression) = Compression::from_chunk(&header.compression) else {
            tracing::warn!(file = %self.path.display(), at, compression = %header.compression, "repair: chunk with an unknown compression dropped");
            self.chunks_dropped += 1;
            return Ok(());
        };
        let records = match chunk_records(body, usize::try_from(header.uncompressed_size).unwrap_or(usize::MAX)) {
            Ok(records) => records,
            Err(e) => {
                tracing::warn!(file = %self.path.display(), at, error = %e, "repair: damaged chunk dropped");
                self.chunks_dropped += 1;
                return Ok(());
            }
        };
        for record in records {
            self.record(record, compression)?;
        }
        // One output chunk per input chunk: the same boundaries, so the same loss bound.
        if let Some(out) = self.out.as_mut() {
            out.flush().at(&self.tmp)?;
        }
        Ok(())
    }
}

/// The records of one chunk (`body`: the chunk record after opcode and length), the CRC checked.
/// No record may be longer than the chunk's uncompressed size, at most [`crate::MAX_CHUNK_BYTES`]:
/// mcap's `ChunkReader` has no bound and allocates whatever length a damaged byte spells
/// (an lz4 literal flipped in a record's length once asked for 3.8e17 bytes: an abort).
fn chunk_records(body: &[u8], uncompressed_size: usize) -> mcap::McapResult<Vec<Record<'static>>> {
    let mut record = Vec::with_capacity(9 + body.len());
    record.push(mcap::records::op::CHUNK);
    record.extend_from_slice(&(body.len() as u64).to_le_bytes());
    record.extend_from_slice(body);
    let limit = uncompressed_size.min(crate::MAX_CHUNK_BYTES).max(body.len());
    let options =
        LinearReaderOptions::default().with_skip_start_magic(true).with_skip_end_magic(true).with_validate_chunk_crcs(true).with_record_length_limit(limit);
    let mut reader = LinearReader::new_with_options(options);
    let (mut input, mut records) = (record.as_slice(), Vec::new());
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(n) => {
                let n = n.min(input.len());
                reader.insert(n).copy_from_slice(&input[..n]);
                reader.notify_read(n);
                input = &input[n..];
            }
            LinearReadEvent::Record { opcode, data } => records.push(mcap::parse_record(opcode, data)?.into_owned()),
        }
    }
    Ok(records)
}

/// Reads `path` from the start up to its first unreadable record and writes what it holds
/// to `<path>.repair` (renamed over `path` by [`Rewrite::finish`]).
fn scan_and_rewrite(path: &Path) -> Result<(FileContent, Rewrite)> {
    let mut file = File::open(path).at(path)?;
    let len = file.metadata().at(path)?.len();
    let mut tmp_name = path.as_os_str().to_owned();
    tmp_name.push(".repair");
    let mut scanner = Scanner {
        path: path.to_owned(),
        tmp: PathBuf::from(tmp_name),
        out: None,
        deferred: Vec::new(),
        content: FileContent { path: path.to_owned(), ..FileContent::default() },
        type_names: HashMap::new(),
        chunks_dropped: 0,
        messages_dropped: 0,
    };
    // No record can be longer than the file: a garbled length at the tail is refused, not
    // allocated.
    let options =
        LinearReaderOptions::default().with_skip_end_magic(true).with_emit_chunks(true).with_record_length_limit(usize::try_from(len).unwrap_or(usize::MAX));
    let mut reader = LinearReader::new_with_options(options);
    let mut pos = (mcap::MAGIC.len() as u64).min(len);
    let stopped = loop {
        match reader.next_event() {
            None => break "end of file".to_owned(),
            Some(Err(e)) => break format!("{e} after byte {pos}"),
            Some(Ok(LinearReadEvent::ReadRequest(n))) => {
                let read = file.read(reader.insert(n)).at(path)?;
                reader.notify_read(read);
            }
            Some(Ok(LinearReadEvent::Record { opcode, data })) => {
                let end = pos + 9 + data.len() as u64;
                match mcap::parse_record(opcode, data) {
                    Err(e) => break format!("unreadable record (opcode {opcode:#04x}) at byte {pos}: {e}"),
                    Ok(Record::DataEnd(_) | Record::Footer(_)) => {
                        pos = end;
                        break "end of the data section".to_owned();
                    }
                    Ok(Record::Chunk { header, .. }) => scanner.chunk(header, data, pos)?,
                    Ok(record) => scanner.record(record, Compression::None)?,
                }
                pos = end;
            }
        }
    };
    if scanner.messages_dropped > 0 {
        tracing::warn!(file = %path.display(), messages = scanner.messages_dropped, "repair: messages without a channel record dropped");
    }
    scanner.out(Compression::None)?;
    let Scanner { tmp, out, content, chunks_dropped, .. } = scanner;
    let rewrite = Rewrite { path: path.to_owned(), tmp, writer: out.expect("created above"), chunks_dropped, bytes_discarded: len - pos, stopped };
    Ok((content, rewrite))
}

/// The bag's metadata from what the files hold.
fn bag_metadata(scans: &[Scanned], old: Option<&BagMetadata>) -> BagMetadata {
    let contents: Vec<&FileContent> = scans
        .iter()
        .filter_map(|s| match s {
            Scanned::Intact(c) | Scanned::Rewrite(c, _) => Some(c),
            Scanned::Skipped(_) => None,
        })
        .collect();
    let recorded = contents
        .iter()
        .rev()
        .filter_map(|c| c.rosbag2.as_deref())
        .find_map(|text| BagMetadata::from_yaml(text).map_err(|e| tracing::warn!(error = %e, "repair: unreadable rosbag2 record")).ok());
    let source = recorded.as_ref().or(old);
    let mut md = BagMetadata::empty(source.map_or("", |s| s.ros_distro.as_str()), source.map(|s| s.custom_data.clone()).unwrap_or_default());
    if let Some(source) = source {
        md.compression_format = source.compression_format.clone();
        md.compression_mode = source.compression_mode.clone();
    }
    let mut topic_index: HashMap<String, usize> = HashMap::new();
    let (mut start, mut end): (Option<u64>, u64) = (None, 0);
    for content in contents {
        for (id, topic) in &content.channels {
            let count = content.counts.get(id).copied().unwrap_or(0);
            match topic_index.get(&topic.name) {
                Some(&i) => md.topics[i].message_count += count,
                None => {
                    topic_index.insert(topic.name.clone(), md.topics.len());
                    md.topics.push(TopicInformation { topic: topic.clone(), message_count: count });
                }
            }
        }
        let name = storage::file_name(&content.path);
        let info: FileInformation = writer::file_information(&name, content.start, content.end, content.count);
        md.files.push(info);
        md.relative_file_paths.push(name);
        md.message_count += content.count;
        if let Some(s) = content.start {
            start = Some(start.map_or(s, |x| x.min(s)));
            end = end.max(content.end);
        }
    }
    if let Some(start) = start {
        md.starting_time_ns = start;
        md.duration_ns = end - start;
    }
    md
}
