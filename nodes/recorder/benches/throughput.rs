//! Recorder throughput through the real writer-thread path: messages go into the
//! recorder's bounded queue ([`WriterHandle`]) and the writer thread writes them with
//! `l04_bag::BagWriter` (MCAP records, chunking, compression, file I/O) to a bag on disk.
//! JointState-sized messages (16 joints with names, position, velocity, effort: the
//! suite's `/joint_states`), with each compression.
//!
//! Two figures per compression:
//! - drain: the producer blocks when the queue is full, so the rate is the writer's;
//! - 1 kHz × K: the producer offers messages at a fixed wall rate with `try_send`, as the node
//!   does; drops must be zero well above the suite's rate.
//!
//! `cargo bench -p l04_recorder --bench throughput [-- MESSAGES]` (default 200 000).

use std::sync::Arc;
use std::time::{Duration, Instant};

use l04_bag::{Compression, MessageMeta, QosProfile, TopicMetadata, WriterOptions};
use l04_msgs::RosMessage;
use l04_msgs::sensor_msgs::JointState;
use l04_recorder::{QueueError, QueuedMessage, WriterHandle};

/// A JointState of the suite's size, its values varying like a running robot's.
fn joint_state(k: u64) -> Vec<u8> {
    let names = [
        "hip_yaw_l",
        "hip_yaw_r",
        "hip_roll_l",
        "hip_roll_r",
        "hip_pitch_l",
        "hip_pitch_r",
        "rod_front_l",
        "rod_back_l",
        "rod_front_r",
        "rod_back_r",
        "waist_yaw",
        "shoulder_l",
        "shoulder_r",
        "elbow_l",
        "elbow_r",
        "neck",
    ];
    let t = k as f64 * 1e-3;
    let mut state = JointState::default();
    state.header.stamp = l04_msgs::builtin_interfaces::Time::from_secs_f64(t);
    state.name = names.iter().map(|n| (*n).to_owned()).collect();
    state.position = (0..16).map(|j| (t * 3.0 + j as f64).sin() * 0.3).collect();
    state.velocity = (0..16).map(|j| (t * 3.0 + j as f64).cos() * 0.9).collect();
    state.effort = (0..16).map(|j| ((t * 7.0 + j as f64).sin() * 12.0 * 1000.0).round() / 1000.0).collect();
    l04_bag::cdr::serialize(&state).expect("serializes")
}

fn topic() -> Arc<TopicMetadata> {
    Arc::new(TopicMetadata {
        name: "/joint_states".into(),
        type_name: JointState::type_name(),
        serialization_format: "cdr".into(),
        offered_qos_profiles: vec![QosProfile::default()],
        type_description_hash: JointState::type_hash().expect("hash"),
    })
}

fn dir_size(dir: &std::path::Path) -> u64 {
    std::fs::read_dir(dir).map(|it| it.filter_map(Result::ok).filter_map(|e| e.metadata().ok()).map(|m| m.len()).sum()).unwrap_or(0)
}

struct Run {
    msgs_per_s: f64,
    mb_per_s: f64,
    bag_bytes: u64,
}

/// Queue `n` messages as fast as the writer takes them; the time includes closing the bag.
fn drain(root: &std::path::Path, compression: Compression, messages: &[Vec<u8>]) -> Run {
    let dir = root.join(format!("drain_{compression:?}"));
    let options = WriterOptions { compression, ..WriterOptions::default() };
    let handle = WriterHandle::spawn(&dir, options, Some(Duration::from_secs(1)), 100_000).expect("bag");
    let topic = topic();
    let bytes: u64 = messages.iter().map(|m| m.len() as u64).sum();
    let started = Instant::now();
    for (k, data) in messages.iter().enumerate() {
        let t = 1_700_000_000_000_000_000 + k as u64 * 1_000_000;
        let meta = MessageMeta { log_time: t, publish_time: t, sequence: k as u32 + 1 };
        handle.send(QueuedMessage { topic: Arc::clone(&topic), meta, data: data.clone() }).expect("writer alive");
    }
    let report = handle.finish().expect("bag closed");
    let s = started.elapsed().as_secs_f64();
    assert_eq!(report.metadata.message_count, messages.len() as u64);
    Run { msgs_per_s: messages.len() as f64 / s, mb_per_s: bytes as f64 / s / 1e6, bag_bytes: dir_size(&dir) }
}

/// Offers messages at `rate_hz` (absolute deadlines, batches of 1 ms) with `try_send`, as the
/// node's reader thread does; returns the drops.
fn paced(root: &std::path::Path, compression: Compression, data: &[u8], rate_hz: u64, seconds: u64) -> (u64, u64) {
    let dir = root.join(format!("paced_{compression:?}_{rate_hz}"));
    let options = WriterOptions { compression, ..WriterOptions::default() };
    let handle = WriterHandle::spawn(&dir, options, Some(Duration::from_secs(1)), 100_000).expect("bag");
    let topic = topic();
    let per_ms = rate_hz / 1000;
    let start = l04_ros::ticker::monotonic_ns();
    let (mut sent, mut dropped) = (0u64, 0u64);
    for ms in 0..seconds * 1000 {
        l04_ros::ticker::sleep_until_monotonic_ns(start + ms as i64 * 1_000_000);
        for _ in 0..per_ms {
            let t = 1_700_000_000_000_000_000 + sent * 1_000;
            let meta = MessageMeta { log_time: t, publish_time: t, sequence: sent as u32 + 1 };
            match handle.try_send(QueuedMessage { topic: Arc::clone(&topic), meta, data: data.to_vec() }) {
                Ok(()) => {}
                Err(QueueError::Full) => dropped += 1,
                Err(QueueError::Stopped) => panic!("writer stopped"),
            }
            sent += 1;
        }
    }
    let report = handle.finish().expect("bag closed");
    assert_eq!(report.metadata.message_count, sent - dropped);
    (sent, dropped)
}

fn main() {
    let n: usize = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(200_000);
    let root = std::env::var_os("L04_BENCH_DIR").map(std::path::PathBuf::from).unwrap_or_else(|| "target/bench-bags".into());
    std::fs::create_dir_all(&root).expect("bench dir");
    let scratch = tempfile::tempdir_in(&root).expect("temp dir");
    let messages: Vec<Vec<u8>> = (0..n as u64).map(joint_state).collect();
    let size = messages[0].len();
    println!("recorder writer path: {n} JointState messages of {size} B (CDR with header), bag on {}", root.display());
    println!("{:<5} {:>12} {:>9} {:>11} {:>7}", "comp", "msgs/s", "MB/s", "bag bytes", "ratio");
    for compression in [Compression::None, Compression::Lz4, Compression::Zstd] {
        let r = drain(scratch.path(), compression, &messages);
        let raw_bytes = (size * n) as f64;
        println!(
            "{:<5} {:>12.0} {:>9.1} {:>11} {:>7.2}",
            format!("{compression:?}").to_lowercase(),
            r.msgs_per_s,
            r.mb_per_s,
            r.bag_bytes,
            raw_bytes / r.bag_bytes as f64
        );
    }
    // The suite's full rate is ~9 messages per 1 ms tick of ~0.3-1.6 kB; 20 kHz of
    // JointStates is twice the suite's message rate at its largest message.
    for compression in [Compression::None, Compression::Zstd] {
        let (sent, dropped) = paced(scratch.path(), compression, &messages[0], 20_000, 3);
        println!("paced 20 kHz for 3 s, {}: {sent} offered, {dropped} dropped", format!("{compression:?}").to_lowercase());
    }
}
