//! Reading a bag: its metadata and its messages in log-time order.

use std::collections::{BTreeSet, HashMap};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::sans_io::{IndexedReadEvent, IndexedReader, IndexedReaderOptions};
use serde::de::DeserializeOwned;

use crate::cdr;
use crate::definitions::MessageDefinition;
use crate::error::{BagError, Context, Result};
use crate::metadata::{BagMetadata, STORAGE_ID, TopicMetadata};
use crate::storage;

/// One recorded message.
#[derive(Clone, Debug, PartialEq)]
pub struct BagMessage {
    pub topic: Arc<TopicMetadata>,
    /// Receive time (ns since the epoch): the order and timing of playback.
    pub log_time: u64,
    pub publish_time: u64,
    pub sequence: u32,
    /// CDR bytes with their encapsulation header, as published.
    pub data: Vec<u8>,
}

impl BagMessage {
    /// Deserializes the CDR data as `M`.
    pub fn decode<M: DeserializeOwned>(&self) -> Result<M> {
        cdr::deserialize(&self.data).map_err(|source| BagError::Cdr { topic: self.topic.name.clone(), source })
    }
}

/// Which messages [`BagReader::messages_with`] yields.
#[derive(Clone, Debug, Default)]
pub struct MessageFilter {
    /// Only these topics (all when `None`).
    pub topics: Option<Vec<String>>,
    /// Only log times at or after this (ns).
    pub start_ns: Option<u64>,
    /// Only log times before this (ns).
    pub end_ns: Option<u64>,
}

/// What one storage file holds, for `bag info`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileSummary {
    pub path: PathBuf,
    pub size_bytes: u64,
    pub message_count: u64,
    pub chunk_count: usize,
    /// The distinct chunk compressions (`""` for none), sorted.
    pub compressions: Vec<String>,
}

struct StorageFile {
    path: PathBuf,
    size: u64,
    summary: Arc<mcap::Summary>,
}

/// An open bag directory. Opening reads `metadata.yaml` and every file's summary; messages
/// are read chunk by chunk as they are iterated, so memory stays around one chunk per file.
pub struct BagReader {
    dir: PathBuf,
    metadata: BagMetadata,
    topics: HashMap<String, Arc<TopicMetadata>>,
    files: Vec<StorageFile>,
}

impl BagReader {
    /// Opens the bag directory `dir`. A bag whose recording did not finish (no metadata.yaml
    /// or a file without summary) is refused: run [`crate::repair`] on it first.
    pub fn open(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref().to_owned();
        let metadata = BagMetadata::read(&dir)?;
        if metadata.storage_identifier != STORAGE_ID {
            return Err(BagError::Metadata {
                path: dir.join(crate::metadata::METADATA_FILE),
                reason: format!("storage `{}` is not supported (only `{STORAGE_ID}`)", metadata.storage_identifier),
            });
        }
        let mut files = Vec::with_capacity(metadata.relative_file_paths.len());
        for relative in &metadata.relative_file_paths {
            // Older metadata versions stored `<bag>/<file>`; the file name is what counts.
            let name = Path::new(relative).file_name().unwrap_or_else(|| relative.as_ref());
            let path = dir.join(name);
            let mut file = File::open(&path).at(&path)?;
            let size = file.metadata().at(&path)?.len();
            let summary = storage::read_summary(&path, &mut file)?.ok_or_else(|| BagError::NoSummary(path.clone()))?;
            files.push(StorageFile { path, size, summary: Arc::new(summary) });
        }
        let topics = metadata.topics.iter().map(|t| (t.topic.name.clone(), Arc::new(t.topic.clone()))).collect();
        Ok(Self { dir, metadata, topics, files })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The parsed `metadata.yaml`: topics with types and counts, duration, start, files.
    pub fn metadata(&self) -> &BagMetadata {
        &self.metadata
    }

    /// Total size of the storage files in bytes.
    pub fn bag_size(&self) -> u64 {
        self.files.iter().map(|f| f.size).sum()
    }

    /// Per-file figures from the MCAP summaries.
    pub fn files(&self) -> Vec<FileSummary> {
        self.files
            .iter()
            .map(|f| {
                let compressions: BTreeSet<String> = f.summary.chunk_indexes.iter().map(|c| c.compression.clone()).collect();
                FileSummary {
                    path: f.path.clone(),
                    size_bytes: f.size,
                    message_count: f.summary.stats.as_ref().map_or(0, |s| s.message_count),
                    chunk_count: f.summary.chunk_indexes.len(),
                    compressions: compressions.into_iter().collect(),
                }
            })
            .collect()
    }

    /// The schema stored for a message type (`pkg/msg/Name`), from the first file that has it.
    pub fn definition(&self, type_name: &str) -> Option<MessageDefinition> {
        self.files
            .iter()
            .flat_map(|f| f.summary.schemas.values())
            .find(|s| s.name == type_name)
            .map(|s| MessageDefinition { encoding: s.encoding.clone(), text: String::from_utf8_lossy(&s.data).into_owned() })
    }

    /// Every message, in log-time order across all files (file order for equal times).
    pub fn messages(&self) -> Result<Messages> {
        self.messages_with(&MessageFilter::default())
    }

    /// The messages `filter` selects, in log-time order.
    pub fn messages_with(&self, filter: &MessageFilter) -> Result<Messages> {
        let mut cursors = Vec::with_capacity(self.files.len());
        for f in &self.files {
            let mut options = IndexedReaderOptions::new().with_record_length_limit(crate::MAX_CHUNK_BYTES);
            if let Some(topics) = &filter.topics {
                options = options.include_topics(topics.clone());
            }
            if let Some(start) = filter.start_ns {
                options = options.starting_at(start);
            }
            if let Some(end) = filter.end_ns {
                options = options.ending_before(end);
            }
            let reader = IndexedReader::new_with_options(&f.summary, options).at(&f.path)?;
            let channels = f
                .summary
                .channels
                .iter()
                .map(|(&id, channel)| {
                    let topic = self
                        .topics
                        .get(&channel.topic)
                        .cloned()
                        // A channel metadata.yaml does not list is still readable.
                        .unwrap_or_else(|| Arc::new(storage::topic_from_channel(&f.path, channel)));
                    (id, topic)
                })
                .collect();
            let file = File::open(&f.path).at(&f.path)?;
            cursors.push(Cursor { path: f.path.clone(), file, reader, channels, buf: Vec::new(), peeked: None, done: false });
        }
        Ok(Messages { cursors, failed: false })
    }
}

struct Cursor {
    path: PathBuf,
    file: File,
    reader: IndexedReader,
    channels: HashMap<u16, Arc<TopicMetadata>>,
    buf: Vec<u8>,
    peeked: Option<BagMessage>,
    done: bool,
}

impl Cursor {
    fn advance(&mut self) -> Result<Option<BagMessage>> {
        loop {
            let (offset, length) = match self.reader.next_event() {
                None => return Ok(None),
                Some(Err(e)) => return Err(BagError::Mcap { path: self.path.clone(), source: e }),
                Some(Ok(IndexedReadEvent::Message { header, data })) => {
                    let topic = self
                        .channels
                        .get(&header.channel_id)
                        .cloned()
                        .ok_or_else(|| BagError::UnknownChannel { path: self.path.clone(), channel_id: header.channel_id })?;
                    return Ok(Some(BagMessage {
                        topic,
                        log_time: header.log_time,
                        publish_time: header.publish_time,
                        sequence: header.sequence,
                        data: data.to_vec(),
                    }));
                }
                Some(Ok(IndexedReadEvent::ReadChunkRequest { offset, length })) => (offset, length),
            };
            self.buf.resize(length, 0);
            self.file.seek(SeekFrom::Start(offset)).at(&self.path)?;
            self.file.read_exact(&mut self.buf).at(&self.path)?;
            self.reader.insert_chunk_record_data(offset, &self.buf).at(&self.path)?;
        }
    }
}

/// Iterator over a bag's messages in log-time order (a merge of the files' indexed readers).
/// Ends after the first error.
pub struct Messages {
    cursors: Vec<Cursor>,
    failed: bool,
}

impl Iterator for Messages {
    type Item = Result<BagMessage>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        for cursor in &mut self.cursors {
            if cursor.peeked.is_none() && !cursor.done {
                match cursor.advance() {
                    Ok(Some(m)) => cursor.peeked = Some(m),
                    Ok(None) => cursor.done = true,
                    Err(e) => {
                        self.failed = true;
                        return Some(Err(e));
                    }
                }
            }
        }
        let next = self.cursors.iter_mut().filter(|c| c.peeked.is_some()).min_by_key(|c| c.peeked.as_ref().map(|m| m.log_time))?;
        next.peeked.take().map(Ok)
    }
}
