//! MCAP file helpers shared by the reader and the repair.

use std::fs::{self, File};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::McapError;
use mcap::records::Record;
use mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};

use crate::error::{BagError, Context, Result};
use crate::metadata::{CDR, TopicMetadata};
use crate::qos;
use crate::writer::{QOS_KEY, ROSBAG2_RECORD, SERIALIZED_METADATA_KEY, TYPE_HASH_KEY};

/// The summary of a finished MCAP file, `None` when the file has none or its footer is
/// damaged (an unfinished recording). Only an I/O error is an error.
pub(crate) fn read_summary(path: &Path, file: &mut File) -> Result<Option<mcap::Summary>> {
    let size = file.metadata().at(path)?.len();
    // No summary record is longer than the file: a damaged length is refused, not allocated.
    let limit = usize::try_from(size).unwrap_or(usize::MAX);
    let mut reader = SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(size).with_record_length_limit(limit));
    while let Some(event) = reader.next_event() {
        match event {
            Ok(SummaryReadEvent::ReadRequest(n)) => {
                let read = file.read(reader.insert(n)).at(path)?;
                reader.notify_read(read);
            }
            Ok(SummaryReadEvent::SeekRequest(to)) => {
                let at = file.seek(to).at(path)?;
                reader.notify_seeked(at);
            }
            Err(McapError::Io(e)) => return Err(BagError::Io { path: path.to_owned(), source: e }),
            Err(e) => {
                tracing::debug!(file = %path.display(), error = %e, "no readable summary");
                return Ok(None);
            }
        }
    }
    let summary = reader.finish();
    if summary.is_some() && !summary_crc_matches(path, file, size)? {
        tracing::warn!(file = %path.display(), "summary CRC mismatch: the summary is damaged");
        return Ok(None);
    }
    Ok(summary)
}

/// The footer's `summary_crc` (CRC32 of the summary section through the footer's
/// `summary_offset_start`) against the bytes; true when the footer carries none (0). A flipped
/// bit in the statistics would otherwise be believed (repair once called a 440-message file
/// intact with 67 M messages).
fn summary_crc_matches(path: &Path, file: &mut File, size: u64) -> Result<bool> {
    const FOOTER_BODY: u64 = 20; // summary_start, summary_offset_start (u64), summary_crc (u32)
    let magic = mcap::MAGIC.len() as u64;
    let Some(body_at) = size.checked_sub(magic + FOOTER_BODY) else { return Ok(false) };
    let mut body = [0u8; FOOTER_BODY as usize];
    file.seek(SeekFrom::Start(body_at)).at(path)?;
    file.read_exact(&mut body).at(path)?;
    let summary_start = u64::from_le_bytes(body[..8].try_into().expect("8 bytes"));
    let saved = u32::from_le_bytes(body[16..].try_into().expect("4 bytes"));
    let crc_at = body_at + 16;
    if saved == 0 || summary_start == 0 {
        return Ok(true);
    }
    if summary_start > crc_at {
        return Ok(false);
    }
    file.seek(SeekFrom::Start(summary_start)).at(path)?;
    let mut hasher = crc32fast::Hasher::new();
    let (mut left, mut buf) = (crc_at - summary_start, vec![0u8; 64 * 1024]);
    while left > 0 {
        let n = left.min(buf.len() as u64) as usize;
        file.read_exact(&mut buf[..n]).at(path)?;
        hasher.update(&buf[..n]);
        left -= n as u64;
    }
    Ok(hasher.finalize() == saved)
}

/// `len` bytes at `offset`, or None when the span (an index's, read from the file) reaches
/// past the file's end: a damaged length is refused, never allocated.
pub(crate) fn read_span(path: &Path, file: &mut File, offset: u64, len: u64) -> Result<Option<Vec<u8>>> {
    let size = file.metadata().at(path)?.len();
    if offset.checked_add(len).is_none_or(|end| end > size) {
        return Ok(None);
    }
    let mut buf = vec![0; usize::try_from(len).unwrap_or(0)];
    file.seek(SeekFrom::Start(offset)).at(path)?;
    file.read_exact(&mut buf).at(path)?;
    Ok(Some(buf))
}

/// The `serialized_metadata` of the last `rosbag2` record the summary indexes.
pub(crate) fn rosbag2_metadata(path: &Path, file: &mut File, summary: &mcap::Summary) -> Result<Option<String>> {
    let Some(index) = summary.metadata_indexes.iter().rev().find(|m| m.name == ROSBAG2_RECORD) else { return Ok(None) };
    let Some(buf) = read_span(path, file, index.offset, index.length)? else { return Ok(None) };
    // The index covers the whole record: opcode and length, then the body.
    let parsed = match buf.split_first() {
        Some((&op, rest)) if rest.len() >= 8 => mcap::parse_record(op, &rest[8..]),
        _ => Err(McapError::BadIndex),
    };
    match parsed {
        Ok(Record::Metadata(m)) => Ok(m.metadata.get(SERIALIZED_METADATA_KEY).cloned()),
        Ok(_) | Err(_) => {
            tracing::warn!(file = %path.display(), "the rosbag2 metadata index points at no metadata record");
            Ok(None)
        }
    }
}

/// A topic's metadata from its channel; QoS that does not parse is logged and left empty.
pub(crate) fn topic_from_channel(path: &Path, channel: &mcap::Channel) -> TopicMetadata {
    let offered_qos_profiles = match channel.metadata.get(QOS_KEY).map(|y| qos::profiles_from_yaml(y)) {
        Some(Ok(profiles)) => profiles,
        Some(Err(e)) => {
            tracing::warn!(file = %path.display(), topic = %channel.topic, error = %e, "unreadable offered_qos_profiles");
            Vec::new()
        }
        None => Vec::new(),
    };
    let serialization_format = if channel.message_encoding.is_empty() { CDR.to_owned() } else { channel.message_encoding.clone() };
    TopicMetadata {
        name: channel.topic.clone(),
        type_name: channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
        serialization_format,
        offered_qos_profiles,
        type_description_hash: channel.metadata.get(TYPE_HASH_KEY).cloned().unwrap_or_default(),
    }
}

/// The `.mcap` files of a bag directory in split order: by the number after the last `_`
/// (`bag_10` after `bag_9`), then by name.
pub(crate) fn mcap_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for entry in fs::read_dir(dir).at(dir)? {
        let path = entry.at(dir)?.path();
        if path.extension().is_some_and(|e| e == "mcap") && path.is_file() {
            files.push(path);
        }
    }
    files.sort_by_key(|p| {
        let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or_default().to_owned();
        let index = stem.rsplit_once('_').and_then(|(_, n)| n.parse::<u64>().ok()).unwrap_or(u64::MAX);
        (index, stem)
    });
    Ok(files)
}

/// The file name of `path` as a string (metadata.yaml's relative paths).
pub(crate) fn file_name(path: &Path) -> String {
    path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}
