//! `l04 bag info | repair | play | replay-policy` (the last in [`crate::replay`]): the recorder's bags (rosbag2, MCAP storage), as
//! `ros2 bag info`, `ros2 bag reindex` and `ros2 bag play` do for a ROS 2 install.
//!
//! Playback publishes each message's recorded CDR bytes as they are, through raw DDS
//! writers ([`l04_ros::raw`]): ros2-client 0.12.1 has no serialized publisher, and
//! deserializing into the suite's Rust types to publish them typed would need a table of
//! every type and would re-encode what the bag holds; the raw path plays any topic of any
//! type the bag has, byte for byte, with the QoS its publishers offered. The schedule is
//! absolute: message k goes out at `start + (t_k − t_0) / rate` on CLOCK_MONOTONIC
//! (`clock_nanosleep` to that deadline), so a late wake-up never shifts the messages after it.

use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, Subcommand};
use l04_bag::{BagMetadata, BagReader, FileSummary, MessageFilter, RepairOutcome, RepairReport};
use l04_recorder::playback_qos;
use l04_ros::raw::{RawError, RawPublisher};
use l04_ros::ticker::{monotonic_ns, sleep_until_monotonic_ns};
use l04_ros::{NodeShell, RosArgs, ShellError};

#[derive(Subcommand)]
pub enum BagCommand {
    /// Files, size, duration, start and end, messages, topics with types and counts.
    Info {
        /// The bag directory.
        bag: PathBuf,
    },
    /// Restore a bag whose recording was killed: every complete chunk on disk is kept, the
    /// summaries and metadata.yaml are rewritten (`ros2 bag reindex` for MCAP).
    Repair { bag: PathBuf },
    /// Publish the bag's messages with their recorded timing (like `ros2 bag play`).
    Play(PlayArgs),
    /// Feed a recorded run's policy inputs through MODEL again and compare every answer with
    /// the recorded /policy/action (bit for bit unless --tolerance). Exit 1 on a difference.
    ReplayPolicy(crate::replay::ReplayArgs),
}

#[derive(Args)]
pub struct PlayArgs {
    /// The bag directory.
    pub bag: PathBuf,
    /// Time factor: 2 plays twice as fast.
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Only these topics (all when omitted).
    #[arg(long, num_args = 1.., value_name = "TOPIC")]
    pub topics: Vec<String>,
    /// Start this many seconds into the bag.
    #[arg(long, default_value_t = 0.0)]
    pub start_offset: f64,
    /// Play again from the start when the end is reached (until Ctrl-C).
    #[arg(long = "loop")]
    pub looped: bool,
    /// Publish /clock (rosgraph_msgs/Clock, the bag's time) at this rate, for sim-time nodes;
    /// a recorded /clock is then not played. Without a value: 40 Hz, as ros2 bag play.
    #[arg(long, num_args = 0..=1, default_missing_value = "40", value_name = "HZ")]
    pub clock: Option<f64>,
    /// Seconds between creating the publishers and the first message (discovery: DDS drops
    /// what is published before a subscriber matched).
    #[arg(long, default_value_t = 0.5)]
    pub delay: f64,
    /// Also wait (up to 10 s more) until every publisher has this many matched subscribers.
    #[arg(long, default_value_t = 0)]
    pub wait_for_subscribers: usize,
    /// Sleep to this long before each message's time, then spin to it (a sleep wakes
    /// ~50-100 µs late here; 0: sleep only).
    #[arg(long, default_value_t = 200)]
    pub spin_us: u64,
    /// SCHED_FIFO priority for the player (and its DDS threads), as robot.sh --rt gives the
    /// nodes; refused without CAP_SYS_NICE / RLIMIT_RTPRIO (a warning, then normal priority).
    #[arg(long, value_name = "PRIORITY")]
    pub rt: Option<u8>,
}

/// Waits until the CLOCK_MONOTONIC deadline: an absolute sleep to `spin_ns` before it, then
/// a spin (a sleep alone wakes tens of µs late).
fn wait_until(deadline_ns: i64, spin_ns: i64) {
    sleep_until_monotonic_ns(deadline_ns - spin_ns);
    while monotonic_ns() < deadline_ns {
        std::hint::spin_loop();
    }
}

#[derive(Debug, thiserror::Error)]
pub enum BagCliError {
    #[error("{0}")]
    Bag(#[from] l04_bag::BagError),
    #[error(transparent)]
    Shell(#[from] ShellError),
    #[error(transparent)]
    Raw(#[from] RawError),
    #[error("--{0} must be finite and {1}, got {2}")]
    Arg(&'static str, &'static str, f64),
    #[error("topic {0} is not in the bag (its topics: {1})")]
    NoSuchTopic(String, String),
    #[error(transparent)]
    Params(#[from] l04_params::ParamsError),
    #[error(transparent)]
    Model(#[from] l04_policy_node::LoadError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("plot: {0}")]
    Plot(String),
    #[error("{differing} policy steps differ from the recording ({compared} compared)")]
    ReplayDiffers { differing: usize, compared: usize },
}

/// `params_dir`: the robot description replay-policy builds the observation from.
pub fn run(command: BagCommand, params_dir: PathBuf) -> Result<(), BagCliError> {
    match command {
        BagCommand::Info { bag } => {
            let reader = open(&bag)?;
            print!("{}", info_text(reader.metadata(), &reader.files(), reader.bag_size()));
            Ok(())
        }
        BagCommand::Repair { bag } => {
            let report = l04_bag::repair(&bag)?;
            print!("{}", repair_text(&report));
            Ok(())
        }
        BagCommand::Play(args) => play(args),
        BagCommand::ReplayPolicy(args) => crate::replay::replay_policy(args, params_dir),
    }
}

fn open(bag: &std::path::Path) -> Result<BagReader, BagCliError> {
    BagReader::open(bag).map_err(BagCliError::from)
}

/// `Dec 14 2025 01:02:03.123456789 (1765674123.123456789)`, as `ros2 bag info` prints times
/// (in the machine's time zone).
pub fn format_time(ns: u64) -> String {
    format_time_in(ns, &jiff::tz::TimeZone::system())
}

fn format_time_in(ns: u64, zone: &jiff::tz::TimeZone) -> String {
    let (s, frac) = (ns / 1_000_000_000, ns % 1_000_000_000);
    let local = jiff::Timestamp::from_nanosecond(i128::from(ns))
        .map_or_else(|_| "???".to_owned(), |t| t.to_zoned_datetime(zone.clone()).strftime("%b %d %Y %H:%M:%S").to_string());
    format!("{local}.{frac:09} ({s}.{frac:09})")
}

fn format_size(bytes: u64) -> String {
    let b = bytes as f64;
    match bytes {
        0..1024 => format!("{bytes} B"),
        1024..1_048_576 => format!("{:.1} KiB", b / 1024.0),
        1_048_576..1_073_741_824 => format!("{:.1} MiB", b / 1_048_576.0),
        _ => format!("{:.2} GiB", b / 1_073_741_824.0),
    }
}

/// The `bag info` text.
pub fn info_text(md: &BagMetadata, files: &[FileSummary], bag_size: u64) -> String {
    let label = |s: &str| format!("{s:<19}");
    let mut out = String::new();
    for (i, f) in files.iter().enumerate() {
        let name = f.path.file_name().map_or_else(|| f.path.display().to_string(), |n| n.to_string_lossy().into_owned());
        let compression = match f.compressions.as_slice() {
            [] => "no chunks".to_owned(),
            c => c.iter().map(|c| if c.is_empty() { "none" } else { c.as_str() }).collect::<Vec<_>>().join(", "),
        };
        out.push_str(&format!(
            "{}{name} ({}, {} messages, {} chunks, compression {compression})\n",
            label(if i == 0 { "Files:" } else { "" }),
            format_size(f.size_bytes),
            f.message_count,
            f.chunk_count
        ));
    }
    out.push_str(&format!("{}{}\n", label("Bag size:"), format_size(bag_size)));
    out.push_str(&format!("{}{}\n", label("Storage id:"), md.storage_identifier));
    out.push_str(&format!("{}{}\n", label("ROS Distro:"), md.ros_distro));
    out.push_str(&format!("{}{}.{:09}s\n", label("Duration:"), md.duration_ns / 1_000_000_000, md.duration_ns % 1_000_000_000));
    match md.end_time_ns() {
        Some(end) => {
            out.push_str(&format!("{}{}\n", label("Start:"), format_time(md.starting_time_ns)));
            out.push_str(&format!("{}{}\n", label("End:"), format_time(end)));
        }
        None => out.push_str(&format!("{}(no messages)\n", label("Start:"))),
    }
    out.push_str(&format!("{}{}\n", label("Messages:"), md.message_count));
    let width = md.topics.iter().map(|t| t.topic.name.len()).max().unwrap_or(0);
    let type_width = md.topics.iter().map(|t| t.topic.type_name.len()).max().unwrap_or(0);
    for (i, t) in md.topics.iter().enumerate() {
        out.push_str(&format!(
            "{}Topic: {:<width$} | Type: {:<type_width$} | Count: {} | Serialization Format: {}\n",
            label(if i == 0 { "Topic information:" } else { "" }),
            t.topic.name,
            t.topic.type_name,
            t.message_count,
            t.topic.serialization_format
        ));
    }
    out
}

/// The `bag repair` text: each file's outcome, then the restored totals.
pub fn repair_text(report: &RepairReport) -> String {
    let mut out = String::new();
    for f in &report.files {
        let name = f.path.display();
        match &f.outcome {
            RepairOutcome::Intact { messages } => out.push_str(&format!("{name}: intact, {messages} messages\n")),
            RepairOutcome::Rewritten { messages, chunks_dropped, bytes_discarded, stopped } => out.push_str(&format!(
                "{name}: rewritten, {messages} messages recovered, {chunks_dropped} damaged chunks dropped, {bytes_discarded} bytes of cut-off tail discarded ({stopped})\n"
            )),
            RepairOutcome::Skipped { reason } => out.push_str(&format!("{name}: skipped ({reason})\n")),
        }
    }
    let md = &report.metadata;
    out.push_str(&format!("metadata.yaml rewritten: {} messages in {} files, {} topics\n", md.message_count, md.files.len(), md.topics.len()));
    for t in &md.topics {
        out.push_str(&format!("  {} ({}): {}\n", t.topic.name, t.topic.type_name, t.message_count));
    }
    out
}

/// The playback schedule: when (CLOCK_MONOTONIC ns) a message of bag time `log_time_ns` goes
/// out, for a pass that started at `start_mono_ns` from bag time `first_ns`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    pub start_mono_ns: i64,
    pub first_ns: u64,
    pub rate: f64,
}

impl Schedule {
    pub fn deadline(&self, log_time_ns: u64) -> i64 {
        let offset = log_time_ns.saturating_sub(self.first_ns) as f64 / self.rate;
        self.start_mono_ns + offset.round() as i64
    }

    /// The bag time at monotonic time `mono_ns` (what `/clock` says).
    pub fn bag_time(&self, mono_ns: i64) -> u64 {
        let elapsed = (mono_ns - self.start_mono_ns).max(0) as f64 * self.rate;
        self.first_ns + elapsed.round() as u64
    }
}

/// Lateness of each publish against its deadline, for the end-of-playback line: the
/// suite's 1 µs latency histogram (bounded memory however long a `--loop` plays).
#[derive(Debug)]
pub struct Lateness(l04_ros::stats::LatencyHistogram);

impl Default for Lateness {
    fn default() -> Self {
        // 1 µs buckets to 100 ms; later publishes land in the last one (the worst stays exact).
        Self(l04_ros::stats::LatencyHistogram::new(100_000))
    }
}

impl Lateness {
    pub fn record(&mut self, late_ns: i64) {
        self.0.record(Duration::from_nanos(late_ns.max(0) as u64));
    }

    /// (median, p99, worst) in µs.
    pub fn figures(&self) -> (u64, u64, u64) {
        if self.0.count() == 0 {
            return (0, 0, 0);
        }
        (self.0.percentile_us(0.5), self.0.percentile_us(0.99), self.0.max_us())
    }
}

struct Played {
    name: String,
    publisher: RawPublisher,
}

fn play(args: PlayArgs) -> Result<(), BagCliError> {
    if !(args.rate.is_finite() && args.rate > 0.0) {
        return Err(BagCliError::Arg("rate", "> 0", args.rate));
    }
    if !(args.start_offset.is_finite() && args.start_offset >= 0.0) {
        return Err(BagCliError::Arg("start-offset", ">= 0", args.start_offset));
    }
    if !(0.0..=l04_recorder::MAX_PERIOD_S).contains(&args.delay) {
        return Err(BagCliError::Arg("delay", "0..=86400", args.delay));
    }
    if let Some(hz) = args.clock
        && !(hz.is_finite() && hz > 0.0)
    {
        return Err(BagCliError::Arg("clock", "> 0", hz));
    }
    let reader = open(&args.bag)?;
    let md = reader.metadata().clone();
    let all: Vec<String> = md.topics.iter().map(|t| t.topic.name.clone()).collect();
    for t in &args.topics {
        if !all.contains(t) {
            return Err(BagCliError::NoSuchTopic(t.clone(), all.join(", ")));
        }
    }
    let mut chosen: Vec<&l04_bag::TopicInformation> = md.topics.iter().filter(|t| args.topics.is_empty() || args.topics.contains(&t.topic.name)).collect();
    if args.clock.is_some() && chosen.iter().any(|t| t.topic.name == "/clock") {
        tracing::info!("--clock: the recorded /clock is not played (the player publishes the bag's time)");
        chosen.retain(|t| t.topic.name != "/clock");
    }
    let Some(start_ns) = md.end_time_ns().map(|_| md.starting_time_ns) else {
        println!("{}: no messages to play", args.bag.display());
        return Ok(());
    };

    if let Some(priority) = args.rt {
        // Before the context: the DDS threads it starts inherit the policy.
        l04_ros::realtime::apply(&l04_ros::RealtimeParams { fifo_priority: priority, ..Default::default() });
    }
    let spin_ns = (args.spin_us * 1000) as i64;
    let context = l04_ros::open_context()?;
    let mut shell = NodeShell::with_context(context.clone(), "l04_bag_player", RosArgs::default())?;
    let raw = shell.raw_endpoints()?;
    let mut played = Vec::with_capacity(chosen.len());
    for t in &chosen {
        let qos = playback_qos(&t.topic.offered_qos_profiles, 100);
        played.push(Played { name: t.topic.name.clone(), publisher: raw.publisher(&t.topic.name, &t.topic.type_name, &qos)? });
    }
    let clock_name = "/clock".to_owned();
    let clock_pub = match args.clock {
        Some(_) => Some(raw.publisher("/clock", "rosgraph_msgs/msg/Clock", &playback_qos(&[], 10))?),
        None => None,
    };

    // Discovery: the subscribers must match before the first message.
    let delay_end = std::time::Instant::now() + Duration::from_secs_f64(args.delay);
    while shell.running() && std::time::Instant::now() < delay_end {
        shell.wait(delay_end.saturating_duration_since(std::time::Instant::now()).min(Duration::from_millis(50)));
    }
    if args.wait_for_subscribers > 0 {
        let deadline = std::time::Instant::now() + Duration::from_secs(10);
        let short = || {
            played
                .iter()
                .map(|p| (&p.name, &p.publisher))
                .chain(clock_pub.as_ref().map(|c| (&clock_name, c)))
                .filter(|(_, p)| p.matched_subscriptions() < args.wait_for_subscribers)
                .map(|(name, _)| name.clone())
                .collect::<Vec<_>>()
        };
        while shell.running() && !short().is_empty() && std::time::Instant::now() < deadline {
            shell.wait(Duration::from_millis(20));
        }
        let missing = short();
        if !missing.is_empty() {
            tracing::warn!(topics = ?missing, "playing without every awaited subscriber");
        }
    }

    let first_ns = start_ns + (args.start_offset * 1e9).round() as u64;
    let filter = MessageFilter { topics: Some(chosen.iter().map(|t| t.topic.name.clone()).collect()), start_ns: Some(first_ns), end_ns: None };
    let index: std::collections::HashMap<&str, usize> = played.iter().enumerate().map(|(i, p)| (p.name.as_str(), i)).collect();
    let clock_period_ns = args.clock.map(|hz| (1e9 / hz).round() as i64);
    let mut lateness = Lateness::default();
    let (mut sent, mut failed) = (0u64, 0u64);
    println!(
        "playing {} ({} topics, {:.3} s from {:.3} s) at rate {}{}",
        args.bag.display(),
        played.len(),
        md.duration_ns as f64 * 1e-9 - args.start_offset,
        args.start_offset,
        args.rate,
        if args.looped { ", looped" } else { "" }
    );
    'passes: loop {
        // The pass's clock starts once its first message is read (opening the files and
        // reading the first chunk must not make the first messages late).
        let mut messages = reader.messages_with(&filter)?.peekable();
        let _ = messages.peek();
        let schedule = Schedule { start_mono_ns: monotonic_ns(), first_ns, rate: args.rate };
        let mut next_clock = schedule.start_mono_ns;
        for message in messages {
            let message = message?;
            let deadline = schedule.deadline(message.log_time);
            // /clock ticks due before this message.
            if let (Some(period), Some(clock)) = (clock_period_ns, &clock_pub) {
                while next_clock <= deadline && shell.running() {
                    wait_until(next_clock, spin_ns);
                    publish_clock(clock, schedule.bag_time(next_clock));
                    next_clock += period;
                }
            }
            if !shell.running() {
                break 'passes;
            }
            wait_until(deadline, spin_ns);
            let Some(&i) = index.get(message.topic.name.as_str()) else { continue };
            lateness.record(monotonic_ns() - deadline);
            match played[i].publisher.publish(&message.data) {
                Ok(()) => sent += 1,
                Err(e) => {
                    failed += 1;
                    if failed <= 5 {
                        tracing::warn!(error = %e, "message not published");
                    }
                }
            }
        }
        // /clock runs on to the bag's end (the last messages may be long before it).
        if let (Some(period), Some(clock), Some(end)) = (clock_period_ns, &clock_pub, md.end_time_ns()) {
            let end_deadline = schedule.deadline(end);
            while next_clock <= end_deadline && shell.running() {
                wait_until(next_clock, spin_ns);
                publish_clock(clock, schedule.bag_time(next_clock));
                next_clock += period;
            }
        }
        if !args.looped || !shell.running() {
            break;
        }
    }
    // Let reliable subscribers acknowledge the tail before the writers go away.
    for p in played.iter().map(|p| &p.publisher).chain(clock_pub.as_ref()) {
        p.wait_for_acknowledgments(Duration::from_secs(1));
    }
    let (median, p99, worst) = lateness.figures();
    println!("published {sent} messages ({failed} failed); lateness against the schedule: median {median} µs, p99 {p99} µs, worst {worst} µs");
    Ok(())
}

fn publish_clock(publisher: &RawPublisher, bag_ns: u64) {
    let clock = l04_msgs::rosgraph_msgs::Clock { clock: l04_msgs::builtin_interfaces::Time::from_nanos(bag_ns) };
    match l04_bag::cdr::serialize(&clock) {
        Ok(bytes) => {
            if let Err(e) = publisher.publish(&bytes) {
                tracing::debug!(error = %e, "/clock not published");
            }
        }
        Err(e) => tracing::warn!(error = %e, "/clock not serialized"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_print_as_ros2_bag_info_prints_them() {
        let utc = jiff::tz::TimeZone::UTC;
        assert_eq!(format_time_in(1_765_674_123_123_456_789, &utc), "Dec 14 2025 01:02:03.123456789 (1765674123.123456789)");
        assert_eq!(format_time_in(5, &utc), "Jan 01 1970 00:00:00.000000005 (0.000000005)");
    }
    use l04_bag::{BagWriter, QosProfile, WriterOptions};
    use l04_msgs::sensor_msgs::JointState;

    #[test]
    fn the_schedule_is_absolute_and_scaled_by_the_rate() {
        let s = Schedule { start_mono_ns: 1_000, first_ns: 5_000_000_000, rate: 1.0 };
        assert_eq!(s.deadline(5_000_000_000), 1_000);
        assert_eq!(s.deadline(5_001_000_000), 1_001_000);
        let fast = Schedule { rate: 2.0, ..s };
        assert_eq!(fast.deadline(5_001_000_000), 501_000);
        assert_eq!(fast.bag_time(501_000), 5_001_000_000);
        // Before the first message (start offset): at once, never in the past of the pass.
        assert_eq!(s.deadline(4_000_000_000), 1_000);
    }

    #[test]
    fn lateness_figures_are_percentiles_of_the_samples() {
        let mut l = Lateness::default();
        for us in 1..=100 {
            l.record(us * 1000);
        }
        l.record(-5); // early counts as on time
        assert_eq!(l.figures(), (50, 99, 100));
        assert_eq!(Lateness::default().figures(), (0, 0, 0));
    }

    #[test]
    fn info_lists_files_times_and_topics_like_ros2_bag_info() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bag");
        let mut bag = BagWriter::create(&path, WriterOptions::default()).unwrap();
        let js = bag.add_topic::<JointState>("/joint_states", &[QosProfile::default()]).unwrap();
        let t0 = 1_700_000_000_000_000_000u64;
        for k in 0..3 {
            bag.write_message(js, t0 + k * 1_000_000, &JointState::default()).unwrap();
        }
        bag.close().unwrap();
        let reader = BagReader::open(&path).unwrap();
        let text = info_text(reader.metadata(), &reader.files(), reader.bag_size());
        assert!(text.contains("Files:             bag_0.mcap ("), "{text}");
        assert!(text.contains("Storage id:        mcap"), "{text}");
        assert!(text.contains("Duration:          0.002000000s"), "{text}");
        assert!(text.contains("(1700000000.000000000)") && text.contains("(1700000000.002000000)"), "{text}");
        assert!(text.contains("Messages:          3"), "{text}");
        assert!(text.contains("Topic information: Topic: /joint_states | Type: sensor_msgs/msg/JointState | Count: 3 | Serialization Format: cdr"), "{text}");
    }

    #[test]
    fn repair_prints_what_it_restored() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bag");
        let mut bag = BagWriter::create(&path, WriterOptions::default()).unwrap();
        let js = bag.add_topic::<JointState>("/joint_states", &[QosProfile::default()]).unwrap();
        bag.write_message(js, 1_700_000_000_000_000_000, &JointState::default()).unwrap();
        bag.close().unwrap();
        let text = repair_text(&l04_bag::repair(&path).unwrap());
        assert!(text.contains("intact, 1 messages"), "{text}");
        assert!(text.contains("/joint_states (sensor_msgs/msg/JointState): 1"), "{text}");
    }
}
