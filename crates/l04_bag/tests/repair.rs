//! Crashed recordings: files cut at arbitrary offsets (what a SIGKILL leaves: the finished
//! chunks, no summary), damaged chunks, a split bag killed mid-file, and a real SIGKILL of a
//! writing process. `repair` must restore every complete chunk's messages, no more, no less.

mod common;

use std::collections::BTreeMap;
use std::fs;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use l04_bag::metadata::METADATA_FILE;
use l04_bag::{BagError, BagReader, BagWriter, Compression, QosProfile, RepairOutcome, WriterOptions, repair};
use l04_msgs::l04_msgs::GaitState;
use l04_msgs::sensor_msgs::JointState;

/// A recording in progress: its file, copied after every finished chunk.
struct Recording {
    /// File bytes at the end (every finished chunk, no summary).
    bytes: Vec<u8>,
    /// (file length, messages in it) after the header and after each finished chunk.
    flushes: Vec<(usize, u64)>,
    /// Joint-state index of the n-th message: the gait state comes every 10th tick.
    topics_of: Vec<&'static str>,
}

fn options(compression: Compression) -> WriterOptions {
    WriterOptions {
        compression,
        chunk_size: 8 * 1024,
        custom_data: BTreeMap::from([("robot".to_owned(), "l04".to_owned())]),
        ros_distro: "kilted".to_owned(),
        ..WriterOptions::default()
    }
}

/// Writes `n` ticks and copies the open file's bytes before closing it.
fn record(dir: &Path, compression: Compression, n: u64) -> Recording {
    let mut bag = BagWriter::create(dir, options(compression)).unwrap();
    let joints = bag.add_topic::<JointState>("/joint_states", &[QosProfile::default()]).unwrap();
    let gait = bag.add_topic::<GaitState>("/gait/state", &[QosProfile::default().transient_local()]).unwrap();
    let path = bag.stats().current_file;
    let mut flushes = vec![(file_len(&path) as usize, 0)];
    let mut topics_of = Vec::new();
    for i in 0..n {
        bag.write_message(joints, T0 + i * PERIOD_NS, &joint_state(i)).unwrap();
        topics_of.push("/joint_states");
        if i % 10 == 0 {
            bag.write_message(gait, T0 + i * PERIOD_NS + 1, &gait_state(i)).unwrap();
            topics_of.push("/gait/state");
        }
        let on_disk = bag.stats().messages_on_disk;
        if on_disk != flushes.last().unwrap().1 {
            flushes.push((file_len(&path) as usize, on_disk));
        }
    }
    // What a SIGKILL now would leave on disk.
    let bytes = fs::read(&path).unwrap();
    assert_eq!(bytes.len(), flushes.last().unwrap().0, "everything flushed is in the file, nothing more");
    bag.close().unwrap();
    Recording { bytes, flushes, topics_of }
}

/// A bag directory holding `bytes` as its one file.
fn cut_bag(root: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let dir = root.join(name);
    fs::create_dir(&dir).unwrap();
    fs::write(dir.join(format!("{name}_0.mcap")), bytes).unwrap();
    dir
}

/// Reads the repaired bag and checks it holds exactly the first `expected` messages written,
/// every field intact.
fn check_recovered(dir: &Path, rec: &Recording, expected: u64, compression: Compression, has_first_record: bool) {
    let reader = BagReader::open(dir).unwrap();
    let md = reader.metadata();
    assert_eq!(md.message_count, expected, "{}", dir.display());
    let (mut joints, mut gaits) = (0u64, 0u64);
    for (k, m) in reader.messages().unwrap().enumerate() {
        let m = m.unwrap();
        assert_eq!(m.topic.name, rec.topics_of[k]);
        match rec.topics_of[k] {
            "/joint_states" => {
                assert_eq!(m.decode::<JointState>().unwrap(), joint_state(joints));
                assert_eq!((m.sequence as u64, m.log_time), (joints + 1, T0 + joints * PERIOD_NS));
                joints += 1;
            }
            _ => {
                assert_eq!(m.decode::<GaitState>().unwrap(), gait_state(gaits * 10));
                gaits += 1;
            }
        }
    }
    assert_eq!(joints + gaits, expected);
    if expected > 0 {
        assert_eq!(md.starting_time_ns, T0);
        let names: Vec<&str> = md.topics.iter().map(|t| t.topic.name.as_str()).collect();
        assert_eq!(names, ["/joint_states", "/gait/state"]);
        let joint_topic = &md.topic("/joint_states").unwrap().topic;
        assert_eq!(joint_topic.type_name, "sensor_msgs/msg/JointState");
        assert_eq!(joint_topic.type_description_hash, "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e");
        assert_eq!(md.topic("/gait/state").unwrap().topic.offered_qos_profiles, [QosProfile::default().transient_local()]);
        assert_eq!(md.topic("/joint_states").unwrap().message_count, joints);
        assert_eq!(reader.files()[0].compressions, [compression.as_str().to_owned()]);
    }
    // From the rosbag2 record written when the file was opened (unless the cut precedes it).
    if !has_first_record {
        assert_eq!((md.ros_distro.as_str(), md.custom_data.len()), ("", 0));
        return;
    }
    assert_eq!((md.ros_distro.as_str(), md.custom_data.get("robot").map(String::as_str)), ("kilted", Some("l04")));
}

#[test]
fn truncated_file_keeps_every_complete_chunk() {
    let tmp = tempfile::tempdir().unwrap();
    for compression in [Compression::None, Compression::Zstd, Compression::Lz4] {
        let rec = record(&tmp.path().join(format!("src_{}", compression.as_str())), compression, 2000);
        assert!(rec.flushes.len() > 8, "{compression:?}: {} chunks", rec.flushes.len() - 1);
        let (len0, _) = rec.flushes[0];
        let mut cuts: Vec<(usize, u64)> = vec![
            (5, 0),                                           // inside the magic
            (30, 0),                                          // inside the header record
            (len0, 0),                                        // header and first rosbag2 record, no chunk yet
            (len0 + 20, 0),                                   // inside the first chunk: its channels are lost with it
            (rec.bytes.len(), rec.flushes.last().unwrap().1), // every chunk, no summary
        ];
        for k in [1, 3, rec.flushes.len() / 2, rec.flushes.len() - 2] {
            let (len, messages) = rec.flushes[k];
            let next = rec.flushes[k + 1].0;
            cuts.push((len, messages)); // exactly at a chunk boundary
            cuts.push((len + 20, messages)); // inside the next chunk record's header
            cuts.push((next - 1, rec.flushes[k + 1].1)); // in the last message index: chunk complete
            if compression == Compression::None {
                cuts.push((len + (next - len) / 2, messages)); // in the middle of the chunk data
            }
        }
        for (i, &(cut, expected)) in cuts.iter().enumerate() {
            let name = format!("cut_{}_{i}", compression.as_str());
            let dir = cut_bag(tmp.path(), &name, &rec.bytes[..cut]);
            assert!(BagReader::open(&dir).is_err(), "no metadata.yaml before the repair");
            let report = repair(&dir).unwrap();
            assert_eq!(report.files.len(), 1);
            let RepairOutcome::Rewritten { messages, chunks_dropped, bytes_discarded, stopped } = &report.files[0].outcome else {
                panic!("{name}: {:?}", report.files[0].outcome)
            };
            assert_eq!((*messages, *chunks_dropped), (expected, 0), "{name} cut at {cut}: {stopped}");
            assert!(*bytes_discarded <= 8 * 1024 + 1024, "{name}: {bytes_discarded} bytes discarded");
            assert_eq!(report.metadata.relative_file_paths, [format!("{name}_0.mcap")]);
            check_recovered(&dir, &rec, expected, compression, cut >= len0);
            // A second repair finds the file intact and changes nothing.
            let yaml = fs::read_to_string(dir.join(METADATA_FILE)).unwrap();
            let again = repair(&dir).unwrap();
            assert_eq!(again.files[0].outcome, RepairOutcome::Intact { messages: expected });
            assert_eq!(fs::read_to_string(dir.join(METADATA_FILE)).unwrap(), yaml);
        }
    }
}

#[test]
fn damaged_chunk_is_dropped_and_the_rest_kept() {
    let tmp = tempfile::tempdir().unwrap();
    let rec = record(&tmp.path().join("src"), Compression::None, 1000);
    let k = 3;
    let ((start, before), (end, after)) = (rec.flushes[k], rec.flushes[k + 1]);
    let mut bytes = rec.bytes.clone();
    // Inside the chunk data (the message indexes follow it): the chunk CRC no longer matches.
    bytes[start + (end - start) / 2] ^= 0x55;
    // And garbage after the last chunk, as a torn write might leave.
    bytes.extend_from_slice(&[0x06, 0xff, 0xff, 0xff, 0x7f, 0, 0, 0, 0, 1, 2, 3]);
    let dir = cut_bag(tmp.path(), "damaged", &bytes);
    let report = repair(&dir).unwrap();
    let total = rec.flushes.last().unwrap().1;
    let RepairOutcome::Rewritten { messages, chunks_dropped, bytes_discarded, .. } = report.files[0].outcome.clone() else { panic!() };
    assert_eq!((messages, chunks_dropped, bytes_discarded), (total - (after - before), 1, 12));
    // Every kept message is intact (the reader decodes them all).
    let reader = BagReader::open(&dir).unwrap();
    let mut n = 0;
    for m in reader.messages().unwrap() {
        let m = m.unwrap();
        if m.topic.name == "/joint_states" {
            assert_eq!(m.decode::<JointState>().unwrap(), joint_state(m.sequence as u64 - 1));
        }
        n += 1;
    }
    assert_eq!(n, messages);
}

#[test]
fn complete_bag_repair_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("whole");
    let mut options = options(Compression::Zstd);
    options.max_file_size = Some(32 * 1024);
    let mut bag = BagWriter::create(&dir, options).unwrap();
    let joints = bag.add_topic::<JointState>("/joint_states", &[QosProfile::default()]).unwrap();
    for i in 0..3000 {
        bag.write_message(joints, T0 + i * PERIOD_NS, &joint_state(i)).unwrap();
    }
    let md = bag.close().unwrap();
    assert!(md.files.len() >= 3);
    let yaml = fs::read_to_string(dir.join(METADATA_FILE)).unwrap();
    let files: Vec<Vec<u8>> = md.files.iter().map(|f| fs::read(dir.join(&f.path)).unwrap()).collect();

    fs::remove_file(dir.join(METADATA_FILE)).unwrap();
    let report = repair(&dir).unwrap();
    assert!(report.files.iter().all(|f| matches!(f.outcome, RepairOutcome::Intact { .. })));
    assert_eq!(report.metadata, md);
    assert_eq!(fs::read_to_string(dir.join(METADATA_FILE)).unwrap(), yaml, "the same metadata.yaml, byte for byte");
    for (f, bytes) in md.files.iter().zip(&files) {
        assert_eq!(&fs::read(dir.join(&f.path)).unwrap(), bytes, "{} untouched", f.path);
    }
}

#[test]
fn split_bag_killed_in_its_last_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("live");
    let mut options = options(Compression::Lz4);
    options.max_file_size = Some(40 * 1024);
    let mut bag = BagWriter::create(&dir, options).unwrap();
    let joints = bag.add_topic::<JointState>("/joint_states", &[QosProfile::default()]).unwrap();
    let mut i = 0;
    while bag.stats().files < 4 {
        bag.write_message(joints, T0 + i * PERIOD_NS, &joint_state(i)).unwrap();
        i += 1;
    }
    // Into the fourth file, past a few chunks.
    let chunks_before = bag.stats().messages_on_disk;
    while bag.stats().messages_on_disk < chunks_before + 200 {
        bag.write_message(joints, T0 + i * PERIOD_NS, &joint_state(i)).unwrap();
        i += 1;
    }
    let on_disk = bag.stats().messages_on_disk;
    // Kill now: copy the directory as it is (three finished files, the fourth open).
    let killed = tmp.path().join("killed");
    fs::create_dir(&killed).unwrap();
    for entry in fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        fs::copy(&p, killed.join(p.file_name().unwrap())).unwrap();
    }
    drop(bag);
    assert!(!killed.join(METADATA_FILE).exists());

    let report = repair(&killed).unwrap();
    let outcomes: Vec<bool> = report.files.iter().map(|f| matches!(f.outcome, RepairOutcome::Intact { .. })).collect();
    assert_eq!(outcomes, [true, true, true, false]);
    let md = &report.metadata;
    assert_eq!(md.message_count, on_disk);
    assert_eq!(md.relative_file_paths, (0..4).map(|k| format!("live_{k}.mcap")).collect::<Vec<_>>());
    let reader = BagReader::open(&killed).unwrap();
    for (k, m) in reader.messages().unwrap().enumerate() {
        let m = m.unwrap();
        assert_eq!(m.decode::<JointState>().unwrap(), joint_state(k as u64));
    }
    assert_eq!(reader.messages().unwrap().count() as u64, on_disk);
}

#[test]
fn repair_refuses_what_is_not_a_bag() {
    let tmp = tempfile::tempdir().unwrap();
    assert!(matches!(repair(tmp.path()), Err(BagError::NoFiles(_))));
    fs::write(tmp.path().join("x_0.mcap"), b"not an mcap file at all").unwrap();
    let report = repair(tmp.path()).unwrap();
    assert!(matches!(report.files[0].outcome, RepairOutcome::Skipped { .. }));
    assert_eq!(report.metadata.message_count, 0);
    assert!(report.metadata.files.is_empty());
}

const CHILD_ENV: &str = "L04_BAG_KILL_CHILD_DIR";
const KILL_CHUNK: u64 = 16 * 1024;

/// Run as a child process by `sigkill_loses_at_most_the_open_chunk` (a no-op otherwise):
/// records joint states until killed, printing how many are on disk after every chunk.
#[test]
fn kill_child_writer() {
    let Some(dir) = std::env::var_os(CHILD_ENV) else { return };
    let options = WriterOptions { compression: Compression::Lz4, chunk_size: KILL_CHUNK, ..WriterOptions::default() };
    let mut bag = BagWriter::create(PathBuf::from(dir), options).unwrap();
    let joints = bag.add_topic::<JointState>("/joint_states", &[QosProfile::default()]).unwrap();
    let mut on_disk = 0;
    for i in 0..10_000_000 {
        bag.write_message(joints, T0 + i * PERIOD_NS, &joint_state(i)).unwrap();
        if bag.stats().messages_on_disk != on_disk {
            on_disk = bag.stats().messages_on_disk;
            println!("on_disk {on_disk}");
        }
        if i % 100 == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    std::thread::sleep(Duration::from_secs(600));
}

#[test]
fn sigkill_loses_at_most_the_open_chunk() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sigkill");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["kill_child_writer", "--exact", "--nocapture", "--test-threads=1"])
        .env(CHILD_ENV, &dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut reported = 0u64;
    while reported < 3000 {
        assert!(Instant::now() < deadline, "the child reported only {reported} messages on disk");
        let line = lines.next().expect("the child ended early").unwrap();
        if let Some(n) = line.strip_prefix("on_disk ") {
            reported = n.parse().unwrap();
        }
    }
    child.kill().unwrap(); // SIGKILL: no destructor, no summary, no metadata.yaml
    child.wait().unwrap();
    // Lines already in the pipe were printed before the kill.
    for line in lines {
        if let Some(n) = line.unwrap().strip_prefix("on_disk ") {
            reported = n.parse().unwrap();
        }
    }
    assert!(!dir.join(METADATA_FILE).exists());

    let report = repair(&dir).unwrap();
    let recovered = report.message_count();
    // Everything reported on disk survives; at most one more chunk (flushed, not yet printed).
    let per_chunk = KILL_CHUNK / 250 + 1;
    assert!(recovered >= reported && recovered <= reported + per_chunk, "reported {reported}, recovered {recovered}");
    let reader = BagReader::open(&dir).unwrap();
    let mut k = 0;
    for m in reader.messages().unwrap() {
        assert_eq!(m.unwrap().decode::<JointState>().unwrap(), joint_state(k));
        k += 1;
    }
    assert_eq!(k, recovered);
}
