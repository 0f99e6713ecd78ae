//! recorder: records the suite's topics into a rosbag2 bag (see the library docs).
//! Subscribes the topics of params/recorder.yaml (raw CDR); publishes `/diagnostics`.
//! SIGINT/SIGTERM finish the bag (summary, footer, metadata.yaml); after a SIGKILL,
//! `l04 bag repair DIR` restores it from the chunks on disk.

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use clap::Parser;
use l04_bag::{MessageMeta, QosProfile, TopicMetadata};
use l04_msgs::builtin_interfaces::Time;
use l04_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use l04_msgs::std_msgs::Header;
use l04_recorder::{
    QueueError, QueuedMessage, RecorderConfig, RecorderParams, TopicTracker, WriterHandle, adapt_to_offers, bag_dir, counts_table, offered_profile,
    subscription_qos,
};
use l04_ros::Publisher;
use l04_ros::raw::{DiscoveredPublisher, RawEndpoints, RawSubscription, now_ns};
use l04_ros::{CommonArgs, NodeError, NodeShell, RosArgs, Setup, topics};
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};

/// Records topics into a rosbag2 bag (MCAP). Parameters: params/recorder.yaml.
#[derive(Parser, Debug)]
#[command(name = "recorder", version)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    /// The bag directory (overrides the `output` parameter) [default: rosbag2_YYYY_MM_DD-HH_MM_SS]
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Write the per-topic counts as JSON here at exit.
    #[arg(long)]
    summary: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    l04_ros::node_main(run)
}

/// One subscribed topic.
struct Recorded {
    name: String,
    type_name: String,
    sub: RawSubscription,
    /// What enters the bag; set at the first message (the offers known then).
    metadata: Option<Arc<TopicMetadata>>,
    latched: bool,
    tracker: TopicTracker,
    take_errors: u64,
}

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    let Setup { config: params, ros, .. } = l04_ros::setup::<RecorderParams>("recorder", "recorder.yaml", &cli.common, ros)?;
    let cfg = params.validate().map_err(NodeError::node)?;
    let declared = l04_ros::Declared::read_only(l04_ros::params::flatten(&params));
    let context = l04_ros::open_context()?;
    let (mut shell, _read_only) = NodeShell::with_parameters_in(context.clone(), "recorder", ros, declared)?;
    let raw = RawEndpoints::new(&shell)?;
    let diagnostics = shell.advertise(&topics::DIAGNOSTICS)?;

    let started = Instant::now();
    let dir = bag_dir(cli.output.as_deref().or(cfg.output.as_deref()), &jiff::ZonedDateTime::now());
    let writer = WriterHandle::spawn(&dir, cfg.writer.clone(), cfg.flush_interval, cfg.queue_capacity).map_err(NodeError::node)?;
    let mut poll = Poll::new().map_err(NodeError::node)?;
    let mut events = Events::with_capacity(256);
    let mut recorded: Vec<Recorded> = Vec::new();
    for t in topics::ALL.iter().filter(|t| cfg.selection.selects(&t.ros_name())) {
        let qos = subscription_qos(true, t.latched(), cfg.reader_depth);
        subscribe(&raw, &mut poll, &mut recorded, &t.ros_name(), &t.full_type(), &qos, t.latched())?;
    }
    tracing::info!(
        bag = %dir.display(),
        compression = ?cfg.writer.compression,
        chunk_size = cfg.writer.chunk_size,
        flush_interval_s = cfg.flush_interval.map_or(0.0, |d| d.as_secs_f64()),
        topics = recorded.len(),
        "recording"
    );

    let catalog = l04_bag::TypeCatalog::builtin();
    let mut refused_types: Vec<String> = Vec::new();
    let mut announced: HashMap<String, usize> = HashMap::new();
    let mut offers: HashMap<String, Vec<DiscoveredPublisher>> = HashMap::new();
    let mut next_discovery = Instant::now();
    let mut next_diagnostics = Instant::now() + cfg.diagnostics_period.unwrap_or(Duration::from_secs(1));
    let mut writer_failed = false;

    while shell.running() {
        // EINTR (a signal) is a normal wake-up: the loop checks `running()`.
        let _ = poll.poll(&mut events, Some(Duration::from_millis(20)));
        // Drain the subscriptions that woke the poll; every topic on a timeout (the
        // readiness is edge-triggered: a sample that arrived while draining is taken then).
        let ready: Vec<usize> = if events.is_empty() {
            (0..recorded.len()).collect()
        } else {
            let mut r: Vec<usize> = events.iter().map(|e| e.token().0).filter(|&i| i < recorded.len()).collect();
            r.sort_unstable();
            r.dedup();
            r
        };
        for &i in &ready {
            let t = &mut recorded[i];
            loop {
                match t.sub.take() {
                    Ok(Some(sample)) => {
                        if t.metadata.is_none() {
                            // Its first message: the offers DDS discovery knows now (a fresh look,
                            // once per topic) go into the bag with the topic.
                            let now_offered: Vec<DiscoveredPublisher> = raw.discovered_publishers().into_iter().filter(|p| p.topic == t.name).collect();
                            t.metadata = Some(Arc::new(topic_metadata(t, &now_offered, &catalog)));
                        }
                        let Some(metadata) = &t.metadata else { continue };
                        let meta = MessageMeta {
                            log_time: sample.received_ns,
                            publish_time: sample.source_ns.unwrap_or(sample.received_ns),
                            sequence: sample.sequence as u32,
                        };
                        let queued = writer.try_send(QueuedMessage { topic: Arc::clone(metadata), meta, data: sample.data });
                        if queued == Err(QueueError::Stopped) {
                            writer_failed = true;
                        }
                        t.tracker.record(sample.writer, sample.sequence, queued.is_ok());
                    }
                    Ok(None) => break,
                    Err(e) => {
                        t.take_errors += 1;
                        tracing::warn!(topic = %t.name, error = %e, "a sample could not be taken");
                    }
                }
            }
        }
        if writer_failed || writer.stopped() {
            break;
        }
        let now = Instant::now();
        if now >= next_discovery {
            next_discovery = now + cfg.discovery_period;
            offers.clear();
            for p in raw.discovered_publishers() {
                offers.entry(p.topic.clone()).or_default().push(p);
            }
            for (name, list) in &offers {
                let known = recorded.iter().any(|t| &t.name == name);
                if known {
                    let n = list.len();
                    if announced.insert(name.clone(), n) != Some(n) {
                        tracing::info!(topic = %name, publishers = n, "publishers on a recorded topic");
                    }
                    continue;
                }
                if !cfg.discover || !cfg.selection.selects(name) || refused_types.contains(name) {
                    continue;
                }
                let Some(type_name) = list.iter().find_map(|p| p.type_name.clone()) else { continue };
                if catalog.definition(&type_name).is_err() {
                    if !refused_types.contains(name) {
                        tracing::info!(topic = %name, %type_name, "not recorded: the type is not in the message catalog");
                        refused_types.push(name.clone());
                    }
                    continue;
                }
                let offered: Vec<(bool, bool)> = list.iter().map(|p| (is_reliable(&p.qos), is_latched(&p.qos))).collect();
                let Some((reliable, latched)) = adapt_to_offers(&offered) else { continue };
                let qos = subscription_qos(reliable, latched, cfg.reader_depth);
                tracing::info!(topic = %name, %type_name, reliable, latched, "discovered: recording");
                // One odd topic on the graph must not end the recording of the others.
                if let Err(e) = subscribe(&raw, &mut poll, &mut recorded, name, &type_name, &qos, latched) {
                    tracing::warn!(topic = %name, %type_name, "not recorded: {e}");
                    refused_types.push(name.clone());
                }
            }
        }
        if let Some(period) = cfg.diagnostics_period
            && now >= next_diagnostics
        {
            next_diagnostics = now + period;
            publish_diagnostics(&diagnostics, &cfg, &writer, &recorded);
        }
    }

    let shared = Arc::clone(&writer.shared);
    let bag = writer.finish();
    let (cpu_user_s, cpu_system_s) = cpu_times();
    let wall_s = started.elapsed().as_secs_f64();
    let rows: Vec<_> = recorded
        .iter()
        .map(|t| {
            let in_bag = bag.as_ref().ok().and_then(|r| r.metadata.topic(&t.name)).map_or(0, |i| i.message_count);
            (t.name.clone(), t.type_name.clone(), t.tracker.counts.clone(), in_bag)
        })
        .collect();
    let received: u64 = rows.iter().map(|r| r.2.received).sum();
    let dropped: u64 = rows.iter().map(|r| r.2.dropped).sum();
    let summary = serde_json::json!({
        "bag": dir.display().to_string(),
        "closed": bag.is_ok(),
        "messages_received": received,
        "messages_written": shared.written.load(Ordering::Relaxed),
        "dropped": dropped,
        "wall_s": wall_s,
        "cpu_user_s": cpu_user_s,
        "cpu_system_s": cpu_system_s,
        "topics": rows.iter().map(|(name, type_name, c, in_bag)| (name.clone(), serde_json::json!({
            "type": type_name, "received": c.received, "in_bag": in_bag, "dropped": c.dropped, "gaps": c.gaps,
            "before_match": c.before_match, "publishers": c.publishers,
        }))).collect::<serde_json::Map<_, _>>(),
    });
    l04_ros::node::write_summary(cli.summary.as_deref(), &summary).map_err(NodeError::node)?;
    eprint!("{}", counts_table(&rows));
    let report = bag.map_err(NodeError::node)?;
    tracing::info!(
        bag = %report.dir.display(),
        messages = report.metadata.message_count,
        files = report.metadata.files.len(),
        received,
        dropped,
        cpu_share = (cpu_user_s + cpu_system_s) / wall_s.max(1e-9),
        "recorder stopped: bag closed"
    );
    Ok(())
}

/// CPU time of the whole process (every thread: DDS, reader loop, writer), user and system, s.
fn cpu_times() -> (f64, f64) {
    // SAFETY: a zeroed rusage is a valid out-parameter for getrusage.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `usage` is valid for writing.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return (0.0, 0.0);
    }
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (s(usage.ru_utime), s(usage.ru_stime))
}

fn is_reliable(q: &ros2_client::QosProfile) -> bool {
    matches!(q.reliability, ros2_client::qos::Reliability::Reliable { .. })
}

fn is_latched(q: &ros2_client::QosProfile) -> bool {
    q.durability == ros2_client::qos::Durability::TransientLocal
}

#[allow(clippy::too_many_arguments)]
fn subscribe(
    raw: &RawEndpoints,
    poll: &mut Poll,
    topics: &mut Vec<Recorded>,
    name: &str,
    type_name: &str,
    qos: &ros2_client::QosProfile,
    latched: bool,
) -> Result<(), NodeError> {
    let mut sub = raw.subscribe(name, type_name, qos).map_err(NodeError::node)?;
    poll.registry().register(&mut sub, Token(topics.len()), Interest::READABLE).map_err(NodeError::node)?;
    topics.push(Recorded {
        name: name.to_owned(),
        type_name: type_name.to_owned(),
        sub,
        metadata: None,
        latched,
        tracker: TopicTracker::default(),
        take_errors: 0,
    });
    Ok(())
}

/// The topic as it enters the bag: its type's hash and the offered QoS of the publishers
/// DDS discovery knows now (the subscription's own if discovery has not reported them yet).
fn topic_metadata(t: &Recorded, offers: &[DiscoveredPublisher], catalog: &l04_bag::TypeCatalog) -> TopicMetadata {
    let mut profiles: Vec<QosProfile> = offers.iter().map(|p| offered_profile(&p.qos)).collect();
    if profiles.is_empty() {
        let fallback = QosProfile::default();
        profiles.push(if t.latched { fallback.transient_local() } else { fallback });
    }
    TopicMetadata {
        name: t.name.clone(),
        type_name: t.type_name.clone(),
        serialization_format: "cdr".to_owned(),
        offered_qos_profiles: profiles,
        type_description_hash: catalog.type_hash(&t.type_name).unwrap_or_default(),
    }
}

fn publish_diagnostics(publisher: &Publisher<DiagnosticArray>, cfg: &RecorderConfig, writer: &WriterHandle, topics: &[Recorded]) {
    let kv = |key: &str, value: String| KeyValue { key: key.to_owned(), value };
    let received: u64 = topics.iter().map(|t| t.tracker.counts.received).sum();
    let dropped: u64 = topics.iter().map(|t| t.tracker.counts.dropped).sum();
    let gaps: u64 = topics.iter().map(|t| t.tracker.counts.gaps).sum();
    let written = writer.shared.written.load(Ordering::Relaxed);
    let mut values = vec![
        kv("bag", writer.dir().display().to_string()),
        kv("messages_received", received.to_string()),
        kv("messages_written", written.to_string()),
        kv("messages_on_disk", writer.shared.on_disk.load(Ordering::Relaxed).to_string()),
        kv("bytes_written", writer.shared.bytes.load(Ordering::Relaxed).to_string()),
        kv("queued", received.saturating_sub(dropped).saturating_sub(written).to_string()),
        kv("dropped", dropped.to_string()),
        kv("gaps", gaps.to_string()),
        kv("compression", format!("{:?}", cfg.writer.compression).to_lowercase()),
    ];
    let per_topic: BTreeMap<&str, String> = topics
        .iter()
        .map(|t| {
            let c = &t.tracker.counts;
            (t.name.as_str(), format!("{} received, {} dropped, {} gaps", c.received, c.dropped, c.gaps))
        })
        .collect();
    values.extend(per_topic.into_iter().map(|(name, v)| kv(&format!("topic {name}"), v)));
    let (level, message) = if writer.shared.failed.load(Ordering::Relaxed) {
        (DiagnosticStatus::ERROR, "bag writer failed")
    } else if dropped > 0 || gaps > 0 {
        (DiagnosticStatus::WARN, "recording, messages lost")
    } else {
        (DiagnosticStatus::OK, "recording")
    };
    let status = DiagnosticStatus { level, name: "recorder: bag".to_owned(), message: message.to_owned(), hardware_id: "l04/recorder".to_owned(), values };
    let ns = now_ns();
    let stamp = Time::from_nanos(ns);
    let msg = DiagnosticArray { header: Header { stamp, frame_id: String::new() }, status: vec![status] };
    if let Err(e) = publisher.publish(msg) {
        tracing::warn!("diagnostics not published: {e:?}");
    }
}
