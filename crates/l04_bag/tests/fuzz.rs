//! Corrupted bags, seeded and bounded (a fuzz run in CI's time): bytes flipped, spans
//! overwritten with garbage, files cut, garbage appended, in a real recording. The reader and
//! `repair` return a result for every one of them — never a panic — and `repair` never
//! claims more messages than were written.

mod common;

use std::collections::BTreeMap;
use std::fs;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use common::*;
use l04_bag::{BagReader, BagWriter, Compression, QosProfile, RepairOutcome, WriterOptions, repair};
use l04_math::{Corruption, SeededRng};
use l04_msgs::l04_msgs::GaitState;
use l04_msgs::sensor_msgs::JointState;

const MESSAGES: u64 = 400;

/// A closed bag (summary and all) of `MESSAGES` joint states and their gait states.
fn recorded(dir: &Path, compression: Compression) -> (Vec<u8>, u64) {
    let options = WriterOptions { compression, chunk_size: 4 * 1024, custom_data: BTreeMap::new(), ..WriterOptions::default() };
    let mut bag = BagWriter::create(dir, options).unwrap();
    let joints = bag.add_topic::<JointState>("/joint_states", &[QosProfile::default()]).unwrap();
    let gait = bag.add_topic::<GaitState>("/gait/state", &[QosProfile::default()]).unwrap();
    let path = bag.stats().current_file;
    let mut written = 0;
    for i in 0..MESSAGES {
        bag.write_message(joints, T0 + i * PERIOD_NS, &joint_state(i)).unwrap();
        written += 1;
        if i % 10 == 0 {
            bag.write_message(gait, T0 + i * PERIOD_NS + 1, &gait_state(i)).unwrap();
            written += 1;
        }
    }
    bag.close().unwrap();
    (fs::read(path).unwrap(), written)
}

/// One seeded corruption of `bytes`: the common ones ([`SeededRng::corrupt`]) or garbage
/// appended (a writer killed mid-record leaves a tail).
fn corrupt(bytes: &[u8], rng: &mut SeededRng) -> (Vec<u8>, String) {
    let mut out = bytes.to_vec();
    let what = match (rng.uniform() * 4.0) as u32 {
        0 => {
            rng.corrupt(&mut out, Corruption::Flips, 16);
            "bits flipped".to_owned()
        }
        1 => {
            rng.corrupt(&mut out, Corruption::Garbage, 512);
            "a span of garbage".to_owned()
        }
        2 => {
            rng.corrupt(&mut out, Corruption::Cut, 0);
            format!("cut at {}", out.len())
        }
        _ => {
            let n = 1 + (rng.uniform() * 256.0) as usize;
            out.extend((0..n).map(|_| (rng.uniform() * 256.0) as u8));
            format!("{n} bytes appended")
        }
    };
    (out, what)
}

#[test]
fn corrupted_bags_give_errors_or_repairs_never_a_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = SeededRng::new(20261218);
    let (mut failures, mut repaired, mut refused) = (Vec::new(), 0, 0);
    for (c, compression) in [Compression::None, Compression::Zstd, Compression::Lz4].into_iter().enumerate() {
        let (bytes, written) = recorded(&tmp.path().join(format!("source_{c}")), compression);
        for case in 0..60 {
            let (bad, what) = corrupt(&bytes, &mut rng);
            let dir = tmp.path().join(format!("case_{c}_{case}"));
            fs::create_dir(&dir).unwrap();
            fs::write(dir.join(format!("case_{c}_{case}_0.mcap")), &bad).unwrap();
            let label = format!("{compression:?}, {what}");
            // The reader: an error or messages, each an error or a message.
            let read = catch_unwind(AssertUnwindSafe(|| {
                if let Ok(reader) = BagReader::open(&dir)
                    && let Ok(messages) = reader.messages()
                {
                    messages.take(10 * MESSAGES as usize).for_each(drop);
                }
            }));
            if read.is_err() {
                failures.push(format!("{label}: the reader panicked"));
                continue;
            }
            match catch_unwind(AssertUnwindSafe(|| repair(&dir))) {
                Err(_) => failures.push(format!("{label}: repair panicked")),
                Ok(Err(_)) => refused += 1,
                Ok(Ok(report)) => {
                    repaired += 1;
                    if report.metadata.message_count > written {
                        failures.push(format!("{label}: repair claims {} of {written} messages", report.metadata.message_count));
                    }
                    // What repair wrote opens again.
                    if let Err(e) = catch_unwind(AssertUnwindSafe(|| BagReader::open(&dir).map(|r| r.messages().map(|m| m.count())))) {
                        failures.push(format!("{label}: the repaired bag panics the reader: {e:?}"));
                    }
                }
            }
        }
    }
    println!("180 corrupted bags: {repaired} repaired, {refused} refused with an error");
    assert!(failures.is_empty(), "{} of 180 cases:\n{}", failures.len(), failures.join("\n"));
}

/// Top-level records of an MCAP file: (opcode, offset of the body, body length).
fn records(bytes: &[u8]) -> Vec<(u8, usize, usize)> {
    let (mut at, mut out) = (mcap::MAGIC.len(), Vec::new());
    while at + 9 <= bytes.len() && out.last().is_none_or(|r: &(u8, usize, usize)| r.0 != 0x02) {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        out.push((bytes[at], at + 9, len));
        at += 9 + len;
    }
    out
}

/// An MCAP record: opcode, length, body.
fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut out = vec![opcode];
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
    out
}

fn string(s: &str) -> Vec<u8> {
    let mut out = (s.len() as u32).to_le_bytes().to_vec();
    out.extend_from_slice(s.as_bytes());
    out
}

#[test]
fn a_record_length_spelled_by_a_damaged_chunk_is_refused_not_allocated() {
    // A flipped lz4 literal once decompressed into a record length of ~3.8e17: mcap's chunk
    // reader allocated it, an abort no catch_unwind holds (this test process would die).
    // Built by hand: a zstd frame of one raw block holding a message record that claims it.
    const ABSURD: u64 = 378_267_184_327_032_841;
    let mut inner = vec![0x05];
    inner.extend_from_slice(&ABSURD.to_le_bytes());
    inner.extend_from_slice(&[0u8; 16]);
    let mut frame = vec![0x28, 0xb5, 0x2f, 0xfd, 0x00, 0x00]; // magic, no content size, 1 KiB window
    frame.extend_from_slice(&(((inner.len() as u32) << 3) | 1).to_le_bytes()[..3]); // last raw block
    frame.extend_from_slice(&inner);
    let mut chunk = [0u64, 0, inner.len() as u64].map(u64::to_le_bytes).concat();
    chunk.extend_from_slice(&0u32.to_le_bytes()); // no CRC: the length is read before any check
    chunk.extend(string("zstd"));
    chunk.extend_from_slice(&(frame.len() as u64).to_le_bytes());
    chunk.extend_from_slice(&frame);
    let mut file = mcap::MAGIC.to_vec();
    file.extend(record(0x01, &[string("ros2"), string("test")].concat()));
    file.extend(record(0x06, &chunk));
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("absurd_0.mcap"), &file).unwrap();
    let report = repair(tmp.path()).unwrap();
    assert!(matches!(report.files[0].outcome, RepairOutcome::Rewritten { chunks_dropped: 1, .. }), "{:?}", report.files);
}

#[test]
fn a_flipped_bit_in_the_statistics_is_caught_by_the_summary_crc() {
    // Trusted, it made repair call a 440-message file intact with 67 M messages.
    let tmp = tempfile::tempdir().unwrap();
    let (mut bytes, written) = recorded(&tmp.path().join("source"), Compression::Zstd);
    let mut at = mcap::MAGIC.len();
    while bytes[at] != 0x0B {
        at += 9 + u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
    }
    bytes[at + 9 + 3] ^= 1 << 2; // message_count += 2^26
    let dir = tmp.path().join("flipped");
    fs::create_dir(&dir).unwrap();
    fs::write(dir.join("flipped_0.mcap"), &bytes).unwrap();
    let report = repair(&dir).unwrap();
    assert!(matches!(report.files[0].outcome, RepairOutcome::Rewritten { .. }), "{:?}", report.files);
    assert_eq!(report.message_count(), written);
}

#[test]
fn a_damaged_chunk_in_a_finished_bag_is_repaired_not_called_intact() {
    let tmp = tempfile::tempdir().unwrap();
    let (mut bytes, written) = recorded(&tmp.path().join("source"), Compression::Zstd);
    // The last chunk: the first holds the channel records, without which nothing is typed.
    let (_, body, len) = records(&bytes).into_iter().rfind(|r| r.0 == 0x06).expect("a chunk");
    bytes[body + len / 2] ^= 0x10; // inside its compressed records
    let dir = tmp.path().join("damaged");
    fs::create_dir(&dir).unwrap();
    fs::write(dir.join("damaged_0.mcap"), &bytes).unwrap();
    let report = repair(&dir).unwrap();
    assert!(matches!(report.files[0].outcome, RepairOutcome::Rewritten { chunks_dropped: 1, .. }), "{:?}", report.files);
    assert!(report.message_count() < written && report.message_count() > 0, "{} of {written}", report.message_count());
    // What repair wrote reads whole.
    let read = BagReader::open(&dir).unwrap().messages().unwrap().filter(|m| m.is_ok()).count() as u64;
    assert_eq!(read, report.message_count());
}
