//! recorder: records the suite's topics into a rosbag2 bag (see the library docs).
//! Subscribes the topics of params/recorder.yaml (raw CDR); publishes `/diagnostics`.
//! SIGINT/SIGTERM finish the bag (summary, footer, metadata.yaml); after a SIGKILL,
//! `l04 bag repair DIR` restores it from the chunks on disk.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use clap::Parser;
use l04_msgs::builtin_interfaces::Time;
use l04_msgs::diagnostic_msgs::DiagnosticArray;
use l04_msgs::std_msgs::Header;
use l04_recorder::intake::{Discovery, RecordedTopic, diagnostics_status};
use l04_recorder::{RecorderParams, WriterHandle, bag_dir, counts_table, subscription_qos};
use l04_ros::raw::{RawEndpoints, RawSubscription, now_ns};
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

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    let Setup { config: params, ros, .. } = l04_ros::setup::<RecorderParams>("recorder", "recorder.yaml", &cli.common, ros)?;
    let cfg = params.validate().map_err(NodeError::node)?;
    let declared = l04_ros::Declared::read_only(l04_ros::params::flatten(&params));
    let context = l04_ros::open_context()?;
    let (mut shell, _read_only) = NodeShell::with_parameters_in(context.clone(), "recorder", ros, declared)?;
    let raw = shell.raw_endpoints()?;
    let diagnostics = shell.advertise(&topics::DIAGNOSTICS)?;

    let started = Instant::now();
    let dir = bag_dir(cli.output.as_deref().or(cfg.output.as_deref()), &jiff::ZonedDateTime::now());
    let writer = WriterHandle::spawn(&dir, cfg.writer.clone(), cfg.flush_interval, cfg.queue_capacity).map_err(NodeError::node)?;
    let mut poll = Poll::new().map_err(NodeError::node)?;
    let mut events = Events::with_capacity(256);
    // Index i: poll token i, subscription i, topic i.
    let (mut subs, mut recorded): (Vec<RawSubscription>, Vec<RecordedTopic>) = (Vec::new(), Vec::new());
    for t in topics::ALL.iter().filter(|t| cfg.selection.selects(&t.ros_name())) {
        let qos = subscription_qos(true, t.latched(), cfg.reader_depth);
        subs.push(subscribe(&raw, &mut poll, subs.len(), &t.ros_name(), &t.full_type(), &qos)?);
        recorded.push(RecordedTopic::new(&t.ros_name(), &t.full_type(), t.latched()));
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
    let mut discovery = Discovery::default();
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
                match subs[i].take() {
                    Ok(Some(sample)) => {
                        if t.take(sample, || raw.discovered_publishers(), &catalog, |m| writer.try_send(m)).is_err() {
                            writer_failed = true;
                        }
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
            for new in discovery.review(raw.discovered_publishers(), &recorded, &cfg, &catalog) {
                match subscribe(&raw, &mut poll, subs.len(), &new.name, &new.type_name, &new.qos) {
                    Ok(sub) => {
                        subs.push(sub);
                        recorded.push(RecordedTopic::new(&new.name, &new.type_name, new.latched));
                    }
                    Err(e) => {
                        tracing::warn!(topic = %new.name, type_name = %new.type_name, "not recorded: {e}");
                        discovery.refuse(&new.name);
                    }
                }
            }
        }
        if let Some(period) = cfg.diagnostics_period
            && now >= next_diagnostics
        {
            next_diagnostics = now + period;
            let status = diagnostics_status(&recorded, &cfg, &writer.shared, writer.dir());
            let msg = DiagnosticArray { header: Header { stamp: Time::from_nanos(now_ns()), frame_id: String::new() }, status: vec![status] };
            if let Err(e) = diagnostics.publish(msg) {
                tracing::warn!("diagnostics not published: {e:?}");
            }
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

/// A raw subscription registered with the poll as `token`.
fn subscribe(
    raw: &RawEndpoints,
    poll: &mut Poll,
    token: usize,
    name: &str,
    type_name: &str,
    qos: &ros2_client::QosProfile,
) -> Result<RawSubscription, NodeError> {
    let mut sub = raw.subscribe(name, type_name, qos).map_err(NodeError::node)?;
    poll.registry().register(&mut sub, Token(token), Interest::READABLE).map_err(NodeError::node)?;
    Ok(sub)
}
