//! Bags written to a temp dir, read back field by field, and checked at the MCAP level with
//! the mcap crate directly: the layout `ros2 bag record -s mcap` produces.

mod common;

use std::collections::BTreeMap;
use std::time::Duration;

use common::*;
use l04_bag::definitions::DELIMITER;
use l04_bag::metadata::{METADATA_FILE, NO_MESSAGES_START};
use l04_bag::qos::{self, QosProfile};
use l04_bag::{BagError, BagMetadata, BagReader, BagWriter, Compression, MessageFilter, MessageMeta, WriterOptions};
use l04_msgs::RosMessage;
use l04_msgs::l04_msgs::GaitState;
use l04_msgs::sensor_msgs::{Imu, JointState};
use mcap::records::Record;

const JOINT_STATE_HASH: &str = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e";

/// 1 kHz joint states and IMU, a 40 Hz gait state (every 25th tick), `n` ticks.
fn write_suite_bag(dir: &std::path::Path, options: WriterOptions, n: u64) -> BagMetadata {
    let mut bag = BagWriter::create(dir, options).unwrap();
    let joints = bag.add_topic::<JointState>("/joint_states", &[QosProfile::default()]).unwrap();
    let imu_topic = bag.add_topic::<Imu>("/imu/data", &[QosProfile::default().best_effort()]).unwrap();
    let gait = bag.add_topic::<GaitState>("/gait/state", &[QosProfile::default().transient_local().keep_last(1)]).unwrap();
    for i in 0..n {
        let t = T0 + i * PERIOD_NS;
        bag.write_message(joints, t, &joint_state(i)).unwrap();
        bag.write_message(imu_topic, t + 1000, &imu(i)).unwrap();
        if i % 25 == 0 {
            bag.write_message(gait, t + 2000, &gait_state(i)).unwrap();
        }
    }
    bag.close().unwrap()
}

fn check_suite_bag(dir: &std::path::Path, n: u64) {
    let reader = BagReader::open(dir).unwrap();
    let md = reader.metadata();
    let gait_count = n.div_ceil(25);
    assert_eq!(md.message_count, 2 * n + gait_count);
    assert_eq!(md.starting_time_ns, T0);
    assert_eq!(md.duration_ns, (n - 1) * PERIOD_NS + 1000);
    let counts: Vec<(&str, &str, u64)> = md.topics.iter().map(|t| (t.topic.name.as_str(), t.topic.type_name.as_str(), t.message_count)).collect();
    assert_eq!(
        counts,
        [("/joint_states", "sensor_msgs/msg/JointState", n), ("/imu/data", "sensor_msgs/msg/Imu", n), ("/gait/state", "l04_msgs/msg/GaitState", gait_count)]
    );
    assert_eq!(md.topic("/joint_states").unwrap().topic.type_description_hash, JOINT_STATE_HASH);
    assert_eq!(md.topic("/imu/data").unwrap().topic.type_description_hash, Imu::type_hash().unwrap());
    assert_eq!(md.topic("/imu/data").unwrap().topic.offered_qos_profiles, [QosProfile::default().best_effort()]);

    // Every message, in log-time order, every field as written.
    let (mut joints, mut imus, mut gaits) = (0u64, 0u64, 0u64);
    let mut last = 0;
    for m in reader.messages().unwrap() {
        let m = m.unwrap();
        assert!(m.log_time >= last, "log-time order");
        last = m.log_time;
        assert_eq!(m.publish_time, m.log_time);
        assert_eq!(&m.data[..4], &[0, 1, 0, 0], "CDR little-endian encapsulation");
        match m.topic.name.as_str() {
            "/joint_states" => {
                assert_eq!(m.log_time, T0 + joints * PERIOD_NS);
                assert_eq!(m.sequence as u64, joints + 1);
                assert_eq!(m.decode::<JointState>().unwrap(), joint_state(joints));
                joints += 1;
            }
            "/imu/data" => {
                assert_eq!(m.log_time, T0 + imus * PERIOD_NS + 1000);
                assert_eq!(m.decode::<Imu>().unwrap(), imu(imus));
                imus += 1;
            }
            "/gait/state" => {
                assert_eq!(m.decode::<GaitState>().unwrap(), gait_state(gaits * 25));
                gaits += 1;
            }
            other => panic!("unexpected topic {other}"),
        }
    }
    assert_eq!((joints, imus, gaits), (n, n, gait_count));
}

#[test]
fn joint_state_schema_is_rosbag2_full_text() {
    let catalog = l04_bag::TypeCatalog::builtin();
    let def = catalog.definition("sensor_msgs/msg/JointState").unwrap();
    let text = |t: &str| catalog.text(t).unwrap().to_owned();
    // rosbag2's format: main text, then per dependency "\n" + 80 '=' + "\nMSG: pkg/Name\n" + text.
    let expected = format!(
        "{}\n{DELIMITER}\nMSG: std_msgs/Header\n{}\n{DELIMITER}\nMSG: builtin_interfaces/Time\n{}",
        text("sensor_msgs/msg/JointState"),
        text("std_msgs/msg/Header"),
        text("builtin_interfaces/msg/Time")
    );
    assert_eq!(DELIMITER.len(), 80);
    assert_eq!(def.encoding, "ros2msg");
    assert_eq!(def.text, expected);
    assert!(def.text.contains("builtin_interfaces/Time stamp") && def.text.contains("int32 sec"));
    assert_eq!(catalog.type_hash("sensor_msgs/msg/JointState").unwrap(), JOINT_STATE_HASH);
}

#[test]
fn round_trip_every_compression() {
    let tmp = tempfile::tempdir().unwrap();
    for compression in [Compression::None, Compression::Zstd, Compression::Lz4] {
        let dir = tmp.path().join(format!("bag_{}", compression.as_str()));
        let options = WriterOptions { compression, chunk_size: 64 * 1024, ..WriterOptions::default() };
        let n = 3000;
        let written = write_suite_bag(&dir, options, n);
        check_suite_bag(&dir, n);

        // metadata.yaml is what close() returned.
        assert_eq!(BagMetadata::read(&dir).unwrap(), written);
        let name = dir.file_name().unwrap().to_str().unwrap().to_owned();
        assert_eq!(written.relative_file_paths, [format!("{name}_0.mcap")]);
        assert_eq!((written.compression_format.as_str(), written.compression_mode.as_str()), ("", ""));
        assert_eq!(written.ros_distro, "kilted");
        assert_eq!(written.files[0].message_count, written.message_count);

        // Chunks carry the requested compression; the data is smaller when compressed.
        let reader = BagReader::open(&dir).unwrap();
        let files = reader.files();
        assert_eq!(files.len(), 1);
        assert_eq!(files[0].compressions, [compression.as_str().to_owned()]);
        assert!(files[0].chunk_count > 5, "64 KiB chunks: {}", files[0].chunk_count);
        let raw_bytes: u64 = 3000 * 2 * 200;
        if compression == Compression::None {
            assert!(files[0].size_bytes > raw_bytes);
        } else {
            assert!(files[0].size_bytes < raw_bytes / 2, "{compression:?}: {} bytes", files[0].size_bytes);
        }
    }
}

#[test]
fn mcap_layout_is_the_ros2_profile() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("layout");
    let options =
        WriterOptions { compression: Compression::Zstd, custom_data: BTreeMap::from([("run".to_owned(), "walk 3".to_owned())]), ..WriterOptions::default() };
    let md = write_suite_bag(&dir, options, 100);
    let path = dir.join("layout_0.mcap");

    let records = mcap_records(&path);
    let Record::Header(header) = &records[0] else { panic!("first record: {:?}", records[0]) };
    assert_eq!(header.profile, "ros2");

    let summary = mcap_summary(&path);
    assert_eq!(summary.schemas.len(), 3);
    let mut channels: Vec<_> = summary.channels.values().collect();
    channels.sort_by_key(|c| c.id);
    let joints = channels[0];
    assert_eq!((joints.id, joints.topic.as_str(), joints.message_encoding.as_str()), (1, "/joint_states", "cdr"));
    let schema = joints.schema.as_ref().unwrap();
    assert_eq!((schema.name.as_str(), schema.encoding.as_str()), ("sensor_msgs/msg/JointState", "ros2msg"));
    let text = std::str::from_utf8(&schema.data).unwrap();
    let catalog = l04_bag::TypeCatalog::builtin();
    assert_eq!(text, catalog.definition("sensor_msgs/msg/JointState").unwrap().text);
    assert!(text.contains("\nMSG: std_msgs/Header\n") && text.contains("\nMSG: builtin_interfaces/Time\n"));
    let keys: Vec<&str> = joints.metadata.keys().map(String::as_str).collect();
    assert_eq!(keys, ["offered_qos_profiles", "topic_type_hash"]);
    assert_eq!(joints.metadata["topic_type_hash"], JOINT_STATE_HASH);
    assert_eq!(joints.metadata["offered_qos_profiles"], qos::profiles_to_yaml(&[QosProfile::default()]));
    assert!(joints.metadata["offered_qos_profiles"].starts_with("- history: unknown\n  depth: 0\n  reliability: reliable\n"));
    let gait = channels[2];
    assert_eq!(qos::profiles_from_yaml(&gait.metadata["offered_qos_profiles"]).unwrap(), [QosProfile::default().transient_local().keep_last(1)]);

    let stats = summary.stats.as_ref().unwrap();
    assert_eq!(stats.message_count, md.message_count);
    assert_eq!(stats.channel_message_counts[&1], 100);
    assert_eq!(stats.message_start_time, T0);

    // A rosbag2 record at the start (like rosbag2's open) and one at the end with the final
    // metadata: what `ros2 bag info` on the bare .mcap reads.
    let rosbag2: Vec<&BTreeMap<String, String>> = records
        .iter()
        .filter_map(|r| match r {
            Record::Metadata(m) if m.name == "rosbag2" => Some(&m.metadata),
            _ => None,
        })
        .collect();
    assert_eq!(rosbag2.len(), 2);
    let first = BagMetadata::from_yaml(&rosbag2[0]["serialized_metadata"]).unwrap();
    assert_eq!((first.message_count, first.starting_time_ns), (0, NO_MESSAGES_START));
    assert_eq!(first.custom_data["run"], "walk 3");
    let last = BagMetadata::from_yaml(&rosbag2[1]["serialized_metadata"]).unwrap();
    assert_eq!(last, md);
    assert!(rosbag2[1]["serialized_metadata"].starts_with("version: 9\nstorage_identifier: mcap\nduration:\n  nanoseconds: "));
    assert_eq!(summary.metadata_indexes.iter().filter(|m| m.name == "rosbag2").count(), 2);

    // metadata.yaml has rosbag2's layout and no trailing newline (yaml-cpp's).
    let yaml = std::fs::read_to_string(dir.join(METADATA_FILE)).unwrap();
    assert!(yaml.starts_with("rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n"));
    assert!(yaml.contains("\n  custom_data:\n    run: \"walk 3\"\n  ros_distro: kilted"));
    assert!(yaml.contains(&format!("        type_description_hash: {JOINT_STATE_HASH}\n      message_count: 100\n")));
    assert!(yaml.ends_with("ros_distro: kilted"));
}

#[test]
fn split_by_size_names_files_like_rosbag2() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sized");
    let options = WriterOptions { chunk_size: 16 * 1024, max_file_size: Some(100 * 1024), ..WriterOptions::default() };
    let n = 2000;
    let md = write_suite_bag(&dir, options, n);
    let files = md.files.len();
    // ~2000 ticks * ~600 B (JointState ~210 B, Imu ~330 B, record overheads) = ~1.2 MB in 100 KiB files.
    assert!((10..=16).contains(&files), "{files} files");
    let names: Vec<String> = (0..files).map(|i| format!("sized_{i}.mcap")).collect();
    assert_eq!(md.relative_file_paths, names);
    assert_eq!(md.files.iter().map(|f| f.path.clone()).collect::<Vec<_>>(), names);
    assert_eq!(md.files.iter().map(|f| f.message_count).sum::<u64>(), md.message_count);
    let reader = BagReader::open(&dir).unwrap();
    for (i, f) in reader.files().iter().enumerate() {
        assert_eq!(f.path, dir.join(&names[i]));
        // Split before the message that finds the file at the limit: at most one chunk over.
        if i + 1 < files {
            assert!(f.size_bytes >= 100 * 1024 && f.size_bytes < 100 * 1024 + 24 * 1024, "{}: {}", names[i], f.size_bytes);
        }
        assert_eq!(f.message_count, md.files[i].message_count);
        // Every file carries every topic (rosbag2 re-registers them on a split).
        assert_eq!(mcap_summary(&f.path).channels.len(), 3);
    }
    check_suite_bag(&dir, n);
}

#[test]
fn split_by_duration() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("timed");
    let options = WriterOptions { max_file_duration: Some(Duration::from_millis(1000)), ..WriterOptions::default() };
    let n = 3500;
    let md = write_suite_bag(&dir, options, n);
    // 3.5 s of data in files of at most 1 s.
    assert_eq!(md.files.len(), 4);
    for f in &md.files {
        assert!(f.duration_ns <= 1_000_000_000, "{f:?}");
    }
    // The first message more than 1 s after the file start: the IMU sample of tick 1000.
    assert_eq!(md.files[1].starting_time_ns, T0 + 1000 * PERIOD_NS + 1000);
    assert_eq!(md.files.iter().map(|f| f.message_count).sum::<u64>(), md.message_count);
    check_suite_bag(&dir, n);

    // A time window across files, one topic.
    let reader = BagReader::open(&dir).unwrap();
    let filter = MessageFilter { topics: Some(vec!["/joint_states".into()]), start_ns: Some(T0 + 900 * PERIOD_NS), end_ns: Some(T0 + 1100 * PERIOD_NS) };
    let picked: Vec<u64> = reader.messages_with(&filter).unwrap().map(|m| m.unwrap().log_time).collect();
    assert_eq!(picked, (900..1100).map(|i| T0 + i * PERIOD_NS).collect::<Vec<_>>());
}

#[test]
fn explicit_header_fields_and_raw_cdr() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("raw");
    let mut bag = BagWriter::create(&dir, WriterOptions::default()).unwrap();
    let t = bag.add_topic_of_type("/joint_states", "sensor_msgs/msg/JointState", &[]).unwrap();
    let data = l04_bag::cdr::serialize(&joint_state(7)).unwrap();
    // Written out of order: the reader sorts by log time.
    bag.write_with(t, MessageMeta { log_time: T0 + 50, publish_time: T0 + 10, sequence: 42 }, &data).unwrap();
    bag.write_with(t, MessageMeta { log_time: T0 + 20, publish_time: T0 + 5, sequence: 41 }, &data).unwrap();
    let md = bag.close().unwrap();
    assert_eq!((md.starting_time_ns, md.duration_ns), (T0 + 20, 30));
    assert_eq!(md.topics[0].topic.offered_qos_profiles, []);
    let yaml = std::fs::read_to_string(dir.join(METADATA_FILE)).unwrap();
    assert!(yaml.contains("        offered_qos_profiles: []\n"));
    let msgs: Vec<_> = BagReader::open(&dir).unwrap().messages().unwrap().map(Result::unwrap).collect();
    assert_eq!(msgs.iter().map(|m| (m.log_time, m.publish_time, m.sequence)).collect::<Vec<_>>(), [(T0 + 20, T0 + 5, 41), (T0 + 50, T0 + 10, 42)]);
    assert_eq!(msgs[0].data, data);
}

#[test]
fn empty_bag_is_valid() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("empty");
    let mut bag = BagWriter::create(&dir, WriterOptions::default()).unwrap();
    bag.add_topic::<JointState>("/joint_states", &[QosProfile::default()]).unwrap();
    let md = bag.close().unwrap();
    assert_eq!((md.message_count, md.starting_time_ns, md.duration_ns), (0, NO_MESSAGES_START, 0));
    let reader = BagReader::open(&dir).unwrap();
    assert_eq!(reader.metadata().topics[0].message_count, 0);
    assert_eq!(reader.messages().unwrap().count(), 0);
    assert!(reader.metadata().end_time_ns().is_none());
}

#[test]
fn refuses_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bad");
    let mut bag = BagWriter::create(&dir, WriterOptions::default()).unwrap();
    assert!(matches!(BagWriter::create(&dir, WriterOptions::default()), Err(BagError::AlreadyExists(_))));
    let err = bag.add_topic_of_type("/x", "foo_msgs/msg/Bar", &[]).unwrap_err();
    assert!(matches!(&err, BagError::Definition { topic, .. } if topic == "/x"), "{err}");
    assert!(err.to_string().contains("foo_msgs/msg/Bar"));
    assert!(matches!(bag.add_topic_of_type("/x", "sensor_msgs/JointState", &[]), Err(BagError::Definition { .. })));
    assert!(matches!(bag.add_topic::<JointState>("joint_states", &[]), Err(BagError::InvalidTopic { .. })));
    bag.add_topic::<JointState>("/joint_states", &[]).unwrap();
    assert!(matches!(bag.add_topic::<Imu>("/joint_states", &[]), Err(BagError::DuplicateTopic(_))));
    drop(bag);
    // Dropping closes the bag: it is readable.
    assert!(BagReader::open(&dir).is_ok());

    for options in [
        WriterOptions { chunk_size: 0, ..WriterOptions::default() },
        WriterOptions { max_file_size: Some(10), ..WriterOptions::default() },
        WriterOptions { max_file_duration: Some(Duration::ZERO), ..WriterOptions::default() },
    ] {
        assert!(matches!(BagWriter::create(tmp.path().join("never"), options), Err(BagError::InvalidOptions(_))));
    }
    assert!(!tmp.path().join("never").exists());
    let err = BagReader::open(tmp.path().join("missing")).err().unwrap();
    assert!(err.to_string().contains("metadata.yaml"), "{err}");
}

#[test]
fn writer_and_reader_can_move_to_a_recorder_thread() {
    fn send<T: Send>() {}
    send::<BagWriter>();
    send::<BagReader>();
    send::<l04_bag::Messages>();
}
