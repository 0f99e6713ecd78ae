//! The recorder and `l04 bag` as real processes over real DDS on loopback, like the suite
//! tests (one ROS domain per run; launch_scripts/test.sh puts the run in a fresh network
//! namespace). One lockstep hanging-walk run of 3 s is recorded by three recorders at once:
//! - A is stopped with SIGTERM: its bag must open with `BagReader`, hold every message the
//!   publishers sent (their own counters: fake_hw's and bridge's summaries, and each
//!   publisher's DDS sequence numbers 1..=N), byte for byte what was sent;
//! - B (64 KiB chunks, no periodic flush) is SIGKILLed: `l04 bag repair` restores it, and
//!   what is lost is the open chunk: at most 64 KiB of the newest messages;
//! - C (flush every 0.2 s) is SIGKILLed after the run went quiet: the repair restores all but
//!   what arrived in its last flush period.
//!
//! Then `l04 bag play` of A's `/joint_states` drives a probe subscriber, whose arrival times
//! are compared with the recorded ones.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use l04_bag::{BagMessage, BagReader};
use l04_msgs::geometry_msgs::{Twist, Vector3};
use l04_msgs::l04_msgs::{ControlMode, GaitState, JointEfforts, JointTargets, MotorCommand, MotorState};
use l04_msgs::nav_msgs::Odometry;
use l04_msgs::rosgraph_msgs::Clock;
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_ros::topics;
use l04_tests::launch::{Probe, Suite, read_json};
use serde::Serialize;
use serde::de::DeserializeOwned;

static SERIAL: Mutex<()> = Mutex::new(());

const RECORDERS: [&str; 3] = ["recorder_a", "recorder_b", "recorder_c"];

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// What the recording run left behind (the processes are gone, the files stay).
struct Recording {
    _dir: tempfile::TempDir,
    bags: [PathBuf; 3],
    recorder_summary: serde_json::Value,
    fake_hw: serde_json::Value,
    bridge: serde_json::Value,
    /// The /cmd_vel the probe published, as sent.
    twist: Twist,
    /// The output of `l04 bag repair` on B and C.
    repair_b: String,
    repair_c: String,
    logs: String,
}

fn repair(bag: &Path) -> String {
    let out = std::process::Command::new(l04_tests::launch::binary("l04")).args(["bag", "repair"]).arg(bag).output().expect("l04 bag repair");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "l04 bag repair failed: {text}{}", String::from_utf8_lossy(&out.stderr));
    text
}

fn record() -> Recording {
    let mut suite = Suite::new("recorder");
    let dir = tempfile::tempdir().expect("temp dir");
    let bags = ["a", "b", "c"].map(|n| dir.path().join(format!("bag_{n}")));
    let path = |p: &Path| p.to_str().unwrap().to_owned();
    let (summary_rec, summary_hw, summary_bridge) = (dir.path().join("recorder.json"), dir.path().join("fake_hw.json"), dir.path().join("bridge.json"));
    // Three recorders, each its own process name.
    suite.spawn_named("recorder_a", "recorder", &["-o", &path(&bags[0]), "--summary", &path(&summary_rec)]);
    suite.spawn_named("recorder_b", "recorder", &["-o", &path(&bags[1]), "--ros-args", "-p", "chunk_size_bytes:=65536", "-p", "flush_interval_s:=0.0"]);
    suite.spawn_named("recorder_c", "recorder", &["-o", &path(&bags[2]), "--ros-args", "-p", "flush_interval_s:=0.2"]);
    for name in RECORDERS {
        suite.wait_for_log(name, &[" recorder: recording bag="], Duration::from_secs(20));
    }
    let mut probe = Probe::new(&suite);
    let cmd_pub = probe.shell.advertise(&topics::CMD_VEL).expect("cmd_vel publisher");
    suite
        .spawn("bridge", &["--summary", &path(&summary_bridge)])
        .spawn("gait", &[])
        .spawn("pd", &["--ros-args", "-p", "startup_mode:=walk", "-p", "stand_ramp_s:=0.3", "-p", "input_wait_s:=0.05", "-p", "use_sim_time:=true"]);
    // Every recorder has matched the controllers' publishers (they publish nothing before
    // fake_hw's first tick, but pd's latched mode) and the probe's /cmd_vel.
    let deadline = Instant::now() + Duration::from_secs(30);
    let running = ["bridge", "gait", "pd", "you"];
    let awaited: Vec<String> = topics::ALL.iter().filter(|t| running.contains(&t.from)).map(|t| t.ros_name()).collect();
    assert_eq!(awaited.len(), 8, "{awaited:?}");
    loop {
        let matched = RECORDERS.iter().all(|name| {
            let log = suite.log(name);
            awaited.iter().all(|t| log.contains(&format!("topic={t} publishers=1")))
        });
        if matched {
            break;
        }
        assert!(Instant::now() < deadline, "the recorders never saw every controller publisher\n{}", suite.logs());
        probe.spin_until(Duration::from_millis(100), |_| false);
    }
    let twist = Twist { linear: Vector3 { x: 0.25, y: -0.125, z: 0.0 }, angular: Vector3 { x: 0.0, y: 0.0, z: 0.5 } };
    cmd_pub.publish(twist).expect("cmd_vel published");
    // fake_hw starts once every recorder (and bridge, pd) matched its publishers: the
    // recorders see tick 0.
    let waits = ["hw/motor_state=4", "hw/imu=4", "/clock=4", "sim/odom=3", "sim/feet=3"];
    let mut args = vec!["--summary".to_owned(), path(&summary_hw)];
    for w in waits {
        args.extend(["--wait-for-subscribers".to_owned(), w.to_owned()]);
    }
    args.extend(["--ros-args", "-p", "fixed_base:=true", "-p", "duration_s:=3.0", "-p", "lockstep_timeout_s:=2.0", "-p", "seed:=3"].map(String::from));
    suite.spawn("fake_hw", &args.iter().map(String::as_str).collect::<Vec<_>>());
    let deadline = Instant::now() + Duration::from_secs(120);
    let status = loop {
        if let Some(status) = suite.wait("fake_hw", Duration::ZERO) {
            break status;
        }
        suite.assert_alive("fake_hw");
        assert!(Instant::now() < deadline, "fake_hw did not finish\n{}", suite.logs());
        probe.spin_until(Duration::from_millis(50), |_| false);
    };
    assert!(status.success(), "fake_hw failed\n{}", suite.logs());
    assert!(suite.log("fake_hw").contains("every awaited subscriber matched"), "{}", suite.log("fake_hw"));
    // The controllers stop (bridge writes its summary); their last messages reach the recorders.
    for name in ["pd", "gait", "bridge"] {
        assert!(suite.terminate(name, Duration::from_secs(10)).is_some_and(|s| s.success()), "{name} did not stop\n{}", suite.logs());
    }
    probe.spin_until(Duration::from_millis(1000), |_| false);
    // A: SIGTERM (clean stop). B, C: SIGKILL.
    let a = suite.terminate("recorder_a", Duration::from_secs(20));
    assert!(a.is_some_and(|s| s.success()), "recorder A did not stop cleanly: {a:?}\n{}", suite.logs());
    suite.kill("recorder_b");
    suite.kill("recorder_c");
    let logs = suite.logs();
    let repair_b = repair(&bags[1]);
    let repair_c = repair(&bags[2]);
    Recording {
        bags,
        recorder_summary: read_json(&summary_rec),
        fake_hw: read_json(&summary_hw),
        bridge: read_json(&summary_bridge),
        twist,
        repair_b,
        repair_c,
        logs,
        _dir: dir,
    }
}

fn recording() -> &'static Recording {
    static RECORDING: OnceLock<Recording> = OnceLock::new();
    RECORDING.get_or_init(record)
}

fn messages(bag: &Path) -> Vec<BagMessage> {
    let reader = BagReader::open(bag).unwrap_or_else(|e| panic!("{}: {e}", bag.display()));
    reader.messages().expect("messages").map(|m| m.expect("message")).collect()
}

fn by_topic(messages: &[BagMessage]) -> BTreeMap<String, Vec<&BagMessage>> {
    let mut out: BTreeMap<String, Vec<&BagMessage>> = BTreeMap::new();
    for m in messages {
        out.entry(m.topic.name.clone()).or_default().push(m);
    }
    out
}

/// The CDR bytes a publisher puts on the wire for `value`: the encoding; on DDS padded with
/// zeros to a multiple of 4 bytes (the RTPS payload alignment the receiver gets too), on
/// Zenoh as it is (rmw_zenoh's payload has no RTPS padding).
fn wire_bytes<M: Serialize>(value: &M) -> Vec<u8> {
    let mut bytes = l04_bag::cdr::serialize(value).unwrap();
    if l04_tests::launch::middleware() == l04_ros::Middleware::Dds {
        bytes.resize(bytes.len().next_multiple_of(4), 0);
    }
    bytes
}

/// Every message decodes as `M`, and encodes back to the very bytes recorded.
fn decode_all<M: DeserializeOwned + Serialize>(list: &[&BagMessage]) -> Vec<M> {
    list.iter()
        .map(|m| {
            let v: M = m.decode().unwrap_or_else(|e| panic!("{}: {e}", m.topic.name));
            assert_eq!(wire_bytes(&v), m.data, "{}: re-encoding differs from the recorded bytes", m.topic.name);
            v
        })
        .collect()
}

/// The recorded sequence numbers of a single-publisher topic are 1..=N.
fn assert_sequences_complete(topic: &str, list: &[&BagMessage]) {
    let mut seqs: Vec<u32> = list.iter().map(|m| m.sequence).collect();
    seqs.sort_unstable();
    let expected: Vec<u32> = (1..=list.len() as u32).collect();
    assert!(seqs == expected, "{topic}: sequence numbers are not 1..={}: first {:?}, last {:?}", list.len(), seqs.first(), seqs.last());
}

/// The ticks sorted, each once: tick 0 may come more than once (fake_hw offers it again every
/// 50 ms until the first command, on a slow start-up, and the chain answers each copy; the
/// publishers' counters hold every one), no other tick may repeat.
fn each_tick_once_but_the_start(topic: &str, mut ticks: Vec<u64>) -> Vec<u64> {
    ticks.sort_unstable();
    let repeated: Vec<u64> = ticks.windows(2).filter(|w| w[0] == w[1]).map(|w| w[0]).collect();
    assert!(repeated.iter().all(|&t| t == 0), "{topic}: ticks recorded twice: {repeated:?}");
    ticks.dedup();
    ticks
}

#[test]
fn a_recorded_lockstep_run_holds_every_message_sent_and_sigterm_closes_the_bag() {
    let _serial = serial();
    let r = recording();
    let reader = BagReader::open(&r.bags[0]).unwrap_or_else(|e| panic!("bag A does not open: {e}\n{}", r.logs));
    let md = reader.metadata();
    let all = messages(&r.bags[0]);
    let topics = by_topic(&all);
    println!("bag A: {} messages in {} files, {:.3} s", md.message_count, md.files.len(), md.duration_ns as f64 * 1e-9);
    // (b) metadata.yaml agrees with the file, topic by topic, and with the recorder's own counts.
    assert_eq!(md.message_count as usize, all.len());
    for t in &md.topics {
        let n = topics.get(&t.topic.name).map_or(0, Vec::len) as u64;
        assert_eq!(t.message_count, n, "{}: metadata.yaml says {}, the file holds {n}", t.topic.name, t.message_count);
        let s = &r.recorder_summary["topics"][&t.topic.name];
        assert_eq!(s["in_bag"], n, "{}: {s}", t.topic.name);
        assert_eq!((s["dropped"].as_u64(), s["gaps"].as_u64(), s["before_match"].as_u64()), (Some(0), Some(0), Some(0)), "{}: {s}", t.topic.name);
    }
    assert_eq!(r.recorder_summary["dropped"], 0);
    let s = &r.recorder_summary;
    let cpu = s["cpu_user_s"].as_f64().unwrap() + s["cpu_system_s"].as_f64().unwrap();
    println!(
        "recorder A: {} messages, CPU {cpu:.2} s over {:.1} s alive ({:.0} % of one core, start-up and discovery included)",
        s["messages_received"],
        s["wall_s"].as_f64().unwrap(),
        100.0 * cpu / s["wall_s"].as_f64().unwrap()
    );

    // (a) counts equal what each publisher sent: fake_hw's and bridge's own counters.
    let published = &r.fake_hw["published"];
    let count = |t: &str| topics.get(t).map_or(0, Vec::len) as u64;
    let mut table = Vec::new();
    for (topic, sent) in [
        ("/hw/motor_state", published["/hw/motor_state"].as_u64()),
        ("/hw/imu", published["/hw/imu"].as_u64()),
        ("/clock", published["/clock"].as_u64()),
        ("/sim/odom", published["/sim/odom"].as_u64()),
        ("/sim/feet", published["/sim/feet"].as_u64()),
        ("/joint_states", r.bridge["states"].as_u64()),
        ("/imu/data", r.bridge["imus"].as_u64()),
        ("/hw/motor_command", r.bridge["commands"].as_u64()),
    ] {
        let sent = sent.unwrap_or_else(|| panic!("no counter for {topic}: {} {}", r.fake_hw, r.bridge));
        table.push(format!("{topic} {}/{sent}", count(topic)));
        assert_eq!(count(topic), sent, "{topic}: {} in the bag, the publisher sent {sent}\n{}", count(topic), r.logs);
    }
    // gait and pd keep no summary: each answers every joint state once (lockstep), and
    // their DDS sequence numbers say they sent exactly that many.
    let ticks = r.fake_hw["ticks"].as_u64().unwrap();
    assert_eq!(ticks, 3000);
    for topic in ["/joint_targets", "/joint_efforts"] {
        table.push(format!("{topic} {}/{}", count(topic), count("/joint_states")));
        assert_eq!(count(topic), count("/joint_states"), "{topic}");
    }
    assert_eq!(count("/gait/state"), 3000 / 25, "gait/state at 40 Hz over 3 s");
    println!("bag A vs publishers' counters: {}", table.join(", "));
    // Single-publisher topics: the publisher's sequence numbers 1..=N, none missing.
    for (topic, list) in &topics {
        if topic != "/diagnostics" {
            assert_sequences_complete(topic, list);
        }
    }

    // Every message decodes with the right values (and re-encodes to the recorded bytes).
    let states: Vec<JointState> = decode_all(&topics["/joint_states"]);
    let slots = each_tick_once_but_the_start("/joint_states", states.iter().map(|s| l04_ros::tick_slot(&s.header.stamp, 1000)).collect());
    assert_eq!((slots[0], *slots.last().unwrap()), (0, 2999), "/joint_states covers ticks 0..2999");
    assert!(states.iter().all(|s| s.name.len() == 16 && s.position.len() == 16 && s.position.iter().all(|p| p.is_finite())));
    let motor: Vec<MotorState> = decode_all(&topics["/hw/motor_state"]);
    assert!(motor.windows(2).all(|w| w[1].header.stamp.as_secs_f64() >= w[0].header.stamp.as_secs_f64()));
    decode_all::<Imu>(&topics["/hw/imu"]);
    decode_all::<Imu>(&topics["/imu/data"]);
    let commands: Vec<MotorCommand> = decode_all(&topics["/hw/motor_command"]);
    let command_ticks = each_tick_once_but_the_start("/hw/motor_command", commands.iter().map(|c| c.tick).collect());
    assert_eq!(command_ticks, (0..3000).collect::<Vec<u64>>(), "one motor command per tick");
    let targets: Vec<JointTargets> = decode_all(&topics["/joint_targets"]);
    assert_eq!(targets.iter().map(|t| t.tick).max(), Some(2999));
    decode_all::<JointEfforts>(&topics["/joint_efforts"]);
    decode_all::<GaitState>(&topics["/gait/state"]);
    decode_all::<Clock>(&topics["/clock"]);
    decode_all::<Odometry>(&topics["/sim/odom"]);
    decode_all::<l04_msgs::geometry_msgs::PoseArray>(&topics["/sim/feet"]);
    decode_all::<l04_msgs::diagnostic_msgs::DiagnosticArray>(&topics["/diagnostics"]);
    let modes: Vec<ControlMode> = decode_all(&topics["/l04/mode"]);
    assert!(modes.iter().any(|m| m.mode == ControlMode::WALK), "{modes:?}");
    // The raw path records the bytes the publisher sent: the probe's /cmd_vel.
    let cmd = &topics["/cmd_vel"];
    assert_eq!(cmd.len(), 1);
    assert_eq!(cmd[0].data, wire_bytes(&r.twist), "the recorded bytes are not what was sent");
    // The bag's topics carry their type hashes and the offered QoS (latched mode).
    let mode_topic = md.topic("/l04/mode").unwrap();
    assert_eq!(mode_topic.topic.type_description_hash, <ControlMode as l04_msgs::RosMessage>::type_hash().unwrap());
    assert_eq!(mode_topic.topic.offered_qos_profiles, vec![l04_bag::QosProfile::default().transient_local()]);
    assert_eq!(md.topic("/joint_states").unwrap().topic.offered_qos_profiles, vec![l04_bag::QosProfile::default()]);
}

#[test]
fn after_a_sigkill_the_repair_restores_all_but_the_open_chunk() {
    let _serial = serial();
    let r = recording();
    // /diagnostics differs between the recorders (each records the others' status).
    let a: Vec<BagMessage> = messages(&r.bags[0]).into_iter().filter(|m| m.topic.name != "/diagnostics").collect();
    for (bag, repair_text, chunk) in [(&r.bags[1], &r.repair_b, Some(65_536u64)), (&r.bags[2], &r.repair_c, None)] {
        println!("l04 bag repair {}:\n{repair_text}", bag.display());
        assert!(repair_text.contains("rewritten"), "{repair_text}");
        let kept: Vec<BagMessage> = messages(bag).into_iter().filter(|m| m.topic.name != "/diagnostics").collect();
        let kept_keys: std::collections::HashSet<(String, u32, Vec<u8>)> = kept.iter().map(|m| (m.topic.name.clone(), m.sequence, m.data.clone())).collect();
        // What the repaired bag holds is what A holds, minus a tail.
        let lost: Vec<&BagMessage> = a.iter().filter(|m| !kept_keys.contains(&(m.topic.name.clone(), m.sequence, m.data.clone()))).collect();
        assert_eq!(kept.len() + lost.len(), a.len(), "{}: holds messages A does not", bag.display());
        let lost_bytes: u64 = lost.iter().map(|m| m.data.len() as u64 + 31).sum();
        println!("{}: {} of {} messages restored; lost {} messages, {lost_bytes} bytes with record overhead", bag.display(), kept.len(), a.len(), lost.len());
        let md = BagReader::open(bag).unwrap();
        let diagnostics = md.metadata().topic("/diagnostics").map_or(0, |t| t.message_count);
        assert_eq!(md.metadata().message_count - diagnostics, kept.len() as u64);
        for (topic, list) in by_topic(&kept) {
            if topic != "/diagnostics" {
                assert_sequences_complete(&topic, &list);
            }
        }
        match chunk {
            // B: no periodic flush; the chunk open at the kill (< 64 KiB) is the loss.
            Some(limit) => {
                // Usually the open chunk's messages are lost; on a loaded machine the kill can
                // land just after a chunk closed (seen once): nothing lost is within the bound.
                if lost.is_empty() {
                    println!("B lost nothing: the kill came right after a chunk closed");
                }
                assert!(lost_bytes <= limit, "B lost {lost_bytes} bytes, more than one {limit}-byte chunk");
            }
            // C: flushed every 0.2 s and killed after the run went quiet: nothing older than a
            // flush period (+ 0.3 s of scheduling on a loaded machine) before A's end is lost
            // (a node still logging, e.g. the policy's stale-sensor warnings, may land in the
            // last open period).
            None => {
                let end = a.iter().map(|m| m.log_time).max().unwrap_or(0);
                let old: Vec<String> = lost
                    .iter()
                    .filter(|m| end - m.log_time > 500_000_000)
                    .map(|m| format!("{} ({:.2} s before the end)", m.topic.name, (end - m.log_time) as f64 * 1e-9))
                    .collect();
                assert!(old.is_empty(), "C lost {} messages older than its flush period: {old:?}", old.len());
                if !lost.is_empty() {
                    println!("C lost {} messages of its last flush period: {:?}", lost.len(), lost.iter().map(|m| m.topic.name.as_str()).collect::<Vec<_>>());
                }
            }
        }
    }
}

#[test]
fn playing_a_bag_drives_a_subscriber_with_the_recorded_timing() {
    let _serial = serial();
    let r = recording();
    let recorded: HashMap<u64, u64> = by_topic(&messages(&r.bags[0]))["/joint_states"]
        .iter()
        .map(|m| {
            let s: JointState = m.decode().unwrap();
            (l04_ros::tick_slot(&s.header.stamp, 1000), m.log_time)
        })
        .collect();
    let mut suite = Suite::new("bag-play");
    // The player runs SCHED_FIFO (`--rt`, as robot.sh --rt runs the nodes), and so does the
    // subscriber measuring it: this VM is shared, and at normal priority the arrivals measure
    // the scheduler's wake-ups (where SCHED_FIFO is refused, both warn and run normally).
    let rt = l04_ros::realtime::apply(&l04_ros::RealtimeParams { fifo_priority: 10, ..Default::default() });
    println!("subscriber SCHED_FIFO: {:?}", rt.fifo_priority);
    let mut probe = Probe::new(&suite);
    let js = probe.subscribe(&topics::JOINT_STATES);
    let bag = r.bags[0].to_str().unwrap().to_owned();
    suite.spawn("l04", &["bag", "play", &bag, "--topics", "/joint_states", "--delay", "0.2", "--wait-for-subscribers", "1", "--rt", "10"]);
    let mut arrivals: Vec<(u64, Instant)> = Vec::with_capacity(3000);
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut exited_at: Option<Instant> = None;
    loop {
        probe.shell.wait(Duration::from_millis(20));
        for s in js.messages() {
            arrivals.push((l04_ros::tick_slot(&s.header.stamp, 1000), Instant::now()));
        }
        if exited_at.is_none() && suite.wait("l04", Duration::ZERO).is_some() {
            exited_at = Some(Instant::now());
        }
        // After the player exits, a last second for what is still on the way.
        if arrivals.len() >= recorded.len() || exited_at.is_some_and(|t| t.elapsed() > Duration::from_secs(1)) {
            break;
        }
        assert!(Instant::now() < deadline, "l04 bag play did not finish\n{}", suite.logs());
    }
    let status = suite.wait("l04", Duration::from_secs(10));
    let log = suite.log("l04");
    println!("{}", log.trim());
    assert!(status.is_some_and(|s| s.success()), "l04 bag play: {status:?}\n{log}");
    assert_eq!(arrivals.len(), recorded.len(), "the subscriber got {} of {} messages\n{log}", arrivals.len(), recorded.len());
    // Error of each arrival against the recorded timing, relative to the first message (the
    // constant DDS latency cancels; its jitter is part of the error).
    let (slot0, t0) = arrivals[0];
    let log0 = recorded[&slot0];
    let mut errors_us: Vec<f64> = arrivals
        .iter()
        .map(|(slot, at)| {
            let want = (recorded[slot] - log0) as f64 * 1e-3;
            let got = at.duration_since(t0).as_secs_f64() * 1e6;
            got - want
        })
        .collect();
    // Align on the median error (the first message's own latency is noise in the origin).
    let mut sorted = errors_us.clone();
    sorted.sort_by(f64::total_cmp);
    let offset = sorted[sorted.len() / 2];
    for e in &mut errors_us {
        *e = (*e - offset).abs();
    }
    errors_us.sort_by(f64::total_cmp);
    let at = |p: f64| errors_us[((p * errors_us.len() as f64).ceil() as usize).clamp(1, errors_us.len()) - 1];
    let within_1ms = errors_us.iter().filter(|e| **e <= 1000.0).count();
    println!(
        "bag play, /joint_states at rate 1, {} messages: timing error at the subscriber median {:.0} µs, p99 {:.0} µs, worst {:.0} µs; {within_1ms} within 1 ms",
        errors_us.len(),
        at(0.5),
        at(0.99),
        errors_us[errors_us.len() - 1]
    );
    // Pacing, not a latency target (the machine is shared: a cold CI run once saw p99 11.8 ms
    // from a few scheduler stalls). Played in a burst or at a wrong rate, the median error would
    // be hundreds of ms over these 3 s; the tail bound catches a drift of the later messages.
    assert!(at(0.5) < 1000.0 && at(0.95) < 20_000.0, "playback timing off: median {} µs, p95 {} µs", at(0.5), at(0.95));
    // --clock: the bag's time on /clock at the asked rate, instead of the recorded /clock
    // (fake_hw's sim time, which would go back to 0 s).
    let md = BagReader::open(&r.bags[0]).unwrap().metadata().clone();
    let (start, end) = (md.starting_time_ns, md.end_time_ns().unwrap());
    let offset_s = (md.duration_ns as f64 * 1e-9 - 1.0).max(0.0);
    let clock_sub = probe.subscribe(&topics::CLOCK);
    suite.spawn_named(
        "l04_clock",
        "l04",
        &[
            "bag",
            "play",
            &bag,
            "--topics",
            "/clock",
            "/l04/mode",
            "--clock",
            "100",
            "--start-offset",
            &format!("{offset_s:.3}"),
            "--delay",
            "0.2",
            "--wait-for-subscribers",
            "1",
        ],
    );
    let mut clocks = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while suite.wait("l04_clock", Duration::ZERO).is_none() {
        assert!(Instant::now() < deadline, "l04 bag play --clock did not finish\n{}", suite.logs());
        probe.shell.wait(Duration::from_millis(20));
        for c in clock_sub.messages() {
            clocks.push(c.clock.sec as u64 * 1_000_000_000 + u64::from(c.clock.nanosec));
        }
    }
    probe.spin_until(Duration::from_millis(300), |_| false);
    for c in clock_sub.messages() {
        clocks.push(c.clock.sec as u64 * 1_000_000_000 + u64::from(c.clock.nanosec));
    }
    println!("bag play --clock 100 over the last {:.2} s: {} /clock messages", md.duration_ns as f64 * 1e-9 - offset_s, clocks.len());
    assert!((80..=110).contains(&clocks.len()), "{} /clock messages in ~1 s at 100 Hz\n{}", clocks.len(), suite.log("l04_clock"));
    assert!(clocks.windows(2).all(|w| w[1] > w[0]), "/clock does not advance");
    assert!(
        clocks.iter().all(|&c| c >= start && c <= end + 20_000_000),
        "/clock outside the bag's time [{start}, {end}]: {:?}",
        (clocks.first(), clocks.last())
    );
    // How close to real time it played (both sides SCHED_FIFO when allowed) is a figure, not an
    // assertion: docs/recording.md has the measured spread; a shared VM's stalls are not the
    // player's fault.
    let scheduling = if rt.fifo_priority.is_some() && !log.contains("SCHED_FIFO") { "both SCHED_FIFO" } else { "normal priority" };
    println!("{} of {} messages more than 1 ms off ({scheduling})", errors_us.len() - within_1ms, errors_us.len());
}

#[test]
fn the_python_rosbags_reader_opens_the_bag_and_decodes_every_message() {
    let _serial = serial();
    let rec = recording();
    let python = l04_tests::peer_python();
    let script = l04_tests::workspace_root().join("tests/rosbags_read.py");
    let out = std::process::Command::new(&python).arg(&script).arg(&rec.bags[0]).output().expect("python runs");
    assert!(out.status.success(), "rosbags could not read the bag: {}", String::from_utf8_lossy(&out.stderr));
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).expect("the script prints JSON");
    // Per topic, what rosbags decoded = what the Rust reader holds (which the other test
    // holds equal to the publishers' counters).
    let ours = by_topic(&messages(&rec.bags[0]))
        .into_iter()
        .map(|(topic, list)| (topic, (list[0].topic.type_name.clone(), list.len() as u64)))
        .collect::<BTreeMap<_, _>>();
    let theirs = read["topics"]
        .as_object()
        .expect("topics")
        .iter()
        .map(|(topic, t)| (topic.clone(), (t["type"].as_str().unwrap().to_owned(), t["count"].as_u64().unwrap())))
        .collect::<BTreeMap<_, _>>();
    assert_eq!(theirs, ours, "rosbags decoded other topics or counts");
    assert_eq!(theirs["/hw/motor_state"].1, rec.fake_hw["published"]["/hw/motor_state"].as_u64().unwrap());
    // rosbags' own RIHS01 from the recorded schema text equals the suite's hash.
    assert_eq!(read["hashes"]["sensor_msgs/msg/JointState"], "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e");
    assert_eq!(read["hashes"]["l04_msgs/msg/GaitState"].as_str().unwrap(), <GaitState as l04_msgs::RosMessage>::type_hash().unwrap());
    // Field values: the probe's command, and the joint states' names, sizes and stamps.
    let t = &rec.twist;
    assert_eq!(read["cmd_vel"], serde_json::json!([[t.linear.x, t.linear.y, t.angular.z]]));
    let names = l04_tests::joint_names();
    let js = &read["joint_states"];
    assert_eq!(js["names"], serde_json::json!(names));
    assert_eq!(js["last_position_len"], names.len());
    assert_eq!((js["finite"].as_bool(), js["increasing"].as_bool()), (Some(true), Some(true)), "{js}");
}

/// A 60 s lockstep walk of the whole suite with the committed policy, recorded: the bag
/// holds every message its publishers sent, Python's rosbags reads it, `l04 plot` draws it,
/// and replaying the policy offline through the bag gives every recorded action again, bit
/// for bit.
#[test]
fn a_60_s_walk_is_recorded_whole_and_the_policy_replays_bit_for_bit() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let bag = dir.path().join("walk");
    let path = |p: &Path| p.to_str().unwrap().to_owned();
    let (summary_hw, summary_bridge) = (dir.path().join("fake_hw.json"), dir.path().join("bridge.json"));
    let model = l04_tests::workspace_root().join("models/policy.onnx");
    let mut suite = Suite::new("recorder-walk");
    suite.spawn("recorder", &["-o", &path(&bag)]);
    suite.wait_for_log("recorder", &[" recorder: recording bag="], Duration::from_secs(20));
    let mut probe = Probe::new(&suite);
    let cmd_pub = probe.shell.advertise(&topics::CMD_VEL).expect("cmd_vel publisher");
    suite.spawn_walking_controllers(&["--summary", &path(&summary_bridge)], &model);
    let topics = ["/joint_states", "/imu/data", "/joint_targets", "/gait/state", "/policy/action", "/l04/mode", "/cmd_vel"];
    let deadline = Instant::now() + Duration::from_secs(30);
    while !topics.iter().all(|t| suite.log("recorder").contains(&format!("topic={t} publishers=1"))) {
        assert!(Instant::now() < deadline, "the recorder never saw every controller publisher\n{}", suite.logs());
        probe.spin_until(Duration::from_millis(100), |_| false);
    }
    let mut args = vec!["--summary".to_owned(), path(&summary_hw)];
    for w in ["hw/motor_state=2", "hw/imu=2", "/clock=2", "sim/odom=1", "sim/feet=1"] {
        args.extend(["--wait-for-subscribers".to_owned(), w.to_owned()]);
    }
    args.extend(["--ros-args", "-p", "duration_s:=60.0", "-p", "lockstep_timeout_s:=2.0", "-p", "seed:=5"].map(String::from));
    suite.spawn("fake_hw", &args.iter().map(String::as_str).collect::<Vec<_>>());
    // A user steering: forward, then turning, then stop (by wall clock, 10 Hz).
    let started = Instant::now();
    let mut last_sent = started - Duration::from_secs(1);
    let deadline = started + Duration::from_secs(400);
    let status = loop {
        if let Some(status) = suite.wait("fake_hw", Duration::ZERO) {
            break status;
        }
        suite.assert_alive("fake_hw");
        assert!(Instant::now() < deadline, "fake_hw did not finish\n{}", suite.logs());
        if last_sent.elapsed() > Duration::from_millis(100) {
            let (vx, wz) = match started.elapsed().as_secs() {
                0..25 => (0.3, 0.0),
                25..50 => (0.0, 0.4),
                _ => (0.0, 0.0),
            };
            let twist = Twist { linear: Vector3 { x: vx, y: 0.0, z: 0.0 }, angular: Vector3 { x: 0.0, y: 0.0, z: wz } };
            cmd_pub.publish(twist).expect("cmd_vel published");
            last_sent = Instant::now();
        }
        probe.spin_until(Duration::from_millis(20), |_| false);
    };
    assert!(status.success(), "fake_hw failed\n{}", suite.logs());
    for name in ["pd", "policy", "gait", "bridge"] {
        assert!(suite.terminate(name, Duration::from_secs(10)).is_some_and(|s| s.success()), "{name} did not stop\n{}", suite.logs());
    }
    drop(cmd_pub);
    probe.spin_until(Duration::from_millis(1000), |_| false);
    assert!(suite.terminate("recorder", Duration::from_secs(30)).is_some_and(|s| s.success()), "recorder did not stop\n{}", suite.logs());
    let logs = suite.logs();
    let (fake_hw, bridge) = (read_json(&summary_hw), read_json(&summary_bridge));

    // Zero loss: the publishers' own counters, and every single-publisher topic's sequence numbers.
    let all = messages(&bag);
    let topics = by_topic(&all);
    let count = |t: &str| topics.get(t).map_or(0, Vec::len) as u64;
    assert_eq!(fake_hw["ticks"].as_u64(), Some(60_000), "{fake_hw}");
    for (topic, sent) in [
        ("/hw/motor_state", fake_hw["published"]["/hw/motor_state"].as_u64()),
        ("/hw/imu", fake_hw["published"]["/hw/imu"].as_u64()),
        ("/sim/odom", fake_hw["published"]["/sim/odom"].as_u64()),
        ("/joint_states", bridge["states"].as_u64()),
        ("/imu/data", bridge["imus"].as_u64()),
        ("/hw/motor_command", bridge["commands"].as_u64()),
    ] {
        assert_eq!(Some(count(topic)), sent, "{topic}: {} in the bag\n{logs}", count(topic));
    }
    // gait answers every /joint_states, a state fake_hw offered again before the controllers
    // were up included.
    assert_eq!(Some(count("/joint_targets")), bridge["states"].as_u64(), "{logs}");
    assert_eq!(count("/gait/state"), 60_000 / 25);
    for (topic, list) in &topics {
        if !["/diagnostics", "/cmd_vel"].contains(&topic.as_str()) {
            assert_sequences_complete(topic, list);
        }
    }
    // The robot walked the whole minute (no fall: pd never left walk).
    let modes: Vec<ControlMode> = decode_all(&topics["/l04/mode"]);
    assert_eq!(modes.iter().filter(|m| m.mode == ControlMode::WALK).count(), 1, "{modes:?}");
    assert_eq!(modes.last().map(|m| m.mode), Some(ControlMode::WALK), "{modes:?}");
    let actions = count("/policy/action");
    println!("60 s walk: {} messages, {actions} policy actions, {} commands", all.len(), count("/cmd_vel"));

    // Python's rosbags decodes every message; its counts are ours.
    let out = std::process::Command::new(l04_tests::peer_python())
        .arg(l04_tests::workspace_root().join("tests/rosbags_read.py"))
        .arg(&bag)
        .output()
        .expect("python runs");
    assert!(out.status.success(), "rosbags could not read the bag: {}", String::from_utf8_lossy(&out.stderr));
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).expect("the script prints JSON");
    let theirs: BTreeMap<String, u64> = read["topics"].as_object().unwrap().iter().map(|(t, v)| (t.clone(), v["count"].as_u64().unwrap())).collect();
    let ours: BTreeMap<String, u64> = topics.iter().map(|(t, l)| (t.clone(), l.len() as u64)).collect();
    assert_eq!(theirs, ours, "rosbags' counts per topic");
    assert_eq!(read["joint_states"]["increasing"].as_bool(), Some(true));

    // `l04 plot` draws the run's figures from the bag.
    let plots = dir.path().join("plots");
    let out = std::process::Command::new(l04_tests::launch::binary("l04"))
        .arg("--params")
        .arg(l04_tests::params_dir())
        .arg("plot")
        .arg(&bag)
        .arg("--out")
        .arg(&plots)
        .output()
        .expect("l04 runs");
    assert!(out.status.success(), "l04 plot failed: {}", String::from_utf8_lossy(&out.stderr));
    for (file, panels) in [("base.png", 4), ("joints.png", 8), ("torques.png", 8), ("timing.png", 3)] {
        let png = std::fs::read(plots.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 50_000, "{file}: {} bytes", png.len());
        assert!(String::from_utf8_lossy(&out.stdout).contains(&format!("{file} ({panels} panels)")), "{}", String::from_utf8_lossy(&out.stdout));
    }

    // Offline replay: every recorded action again, bit for bit.
    let replay = |model: &Path| {
        let out = std::process::Command::new(l04_tests::launch::binary("l04"))
            .arg("--params")
            .arg(l04_tests::params_dir())
            .args(["bag", "replay-policy"])
            .arg(&bag)
            .arg(model)
            .output()
            .expect("l04 runs");
        (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr))
    };
    let (ok, text) = replay(&model);
    println!("{text}");
    let warnings: Vec<&str> = logs.lines().filter(|l| l.contains("policy") && l.contains("WARN")).collect();
    assert!(ok, "the replay differs from the recording:\n{text}\npolicy's warnings:\n{}", warnings.join("\n"));
    let identical: u64 = text.split("identical bit for bit ").nth(1).and_then(|s| s.split(',').next()).and_then(|s| s.parse().ok()).expect(&text);
    assert!(identical == actions && actions >= 2300, "{identical} identical of {actions} recorded actions\n{text}");
    // A model with the same contract but other weights (a constant answer) is caught.
    let params = l04_tests::params();
    let policy = l04_params::load_policy(&l04_tests::params_dir(), &params.robot).unwrap();
    let contract = policy.contract(&params.robot, &params.gait, &params.hardware);
    let layer = l04_policy::export::DenseLayer {
        inputs: policy.observation.size(),
        outputs: l04_math::ACTION_SIZE,
        weight: vec![0.0; policy.observation.size() * l04_math::ACTION_SIZE],
        bias: vec![0.001; l04_math::ACTION_SIZE],
    };
    let other = dir.path().join("other.onnx");
    let bytes = l04_policy::export::mlp_to_onnx(&l04_policy::export::MlpExport {
        layers: &[layer],
        elu_alpha: 1.0,
        normalize: None,
        metadata: &contract,
        producer: "recorder test",
    });
    std::fs::write(&other, bytes).unwrap();
    let (ok, text) = replay(&other);
    assert!(!ok && text.contains(&format!("{actions} steps differ")), "another model's answers were not all reported:\n{text}");
}
