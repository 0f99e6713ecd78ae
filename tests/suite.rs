//! The node suite as real processes over real DDS against fake_hw in lockstep: standing,
//! hanging walk, faults, determinism. Each test starts fake_hw, bridge, gait and pd in its
//! own ROS domain on loopback (launch_scripts/test.sh also puts the whole run in a fresh
//! network namespace) and watches them with a probe node. Tests run one at a time: each
//! suite already loads both cores. With `RMW_IMPLEMENTATION=rmw_zenoh_cpp` the same tests
//! run over Zenoh (launch.rs); the DDS- and Zenoh-interop tests pin their middleware.

use std::sync::Mutex;
use std::time::Duration;

use l04_math::Side;
use l04_msgs::geometry_msgs::{PoseArray, Twist};
use l04_msgs::l04_msgs::{ControlMode, GaitState, JointTargets, PolicyAction};
use l04_msgs::nav_msgs::Odometry;
use l04_ros::{Middleware, Subscription, topics};
use l04_tests::launch::{Probe, Suite, read_json, ros_args};

static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn drain<M: l04_msgs::RosMessage + 'static>(sub: &Subscription<M>, out: &mut Vec<M>) {
    for m in sub.messages() {
        out.push(m);
    }
}

/// Spins the probe until `name` exits by itself (or `timeout`), calling `each` on every wake-up.
fn run_until_exit(suite: &mut Suite, probe: &mut Probe, name: &str, timeout: Duration, mut each: impl FnMut(&mut Probe)) {
    let deadline = std::time::Instant::now() + timeout;
    while suite.wait(name, Duration::ZERO).is_none() {
        suite.assert_alive(name);
        assert!(std::time::Instant::now() < deadline, "{name} did not finish in {timeout:?}\n{}", suite.logs());
        probe.spin_until(Duration::from_millis(50), |p| {
            each(p);
            false
        });
    }
    probe.spin_until(Duration::from_millis(200), |p| {
        each(p);
        false
    });
}

/// pd's parameters for a stand on /clock, its input wait short (a fault test: a missing input
/// shows at once).
const STAND_ON_SIM_TIME: &[&str] = &["startup_mode:=stand", "stand_ramp_s:=0.3", "use_sim_time:=true", "input_wait_s:=0.05"];

/// fake_hw's parameters in the determinism tests: sensor noise on (its stream is part of the
/// state hash) and a 2 s lockstep timeout (a stall of this shared VM is not a missed tick).
const NOISY_LOCKSTEP: [&str; 3] = ["lockstep_timeout_s:=2.0", "initial_joint_noise:=0.01", "imu_gyro_noise_radps:=0.01"];

/// The publisher's rate over sim time: one over the median stamp interval, so a sample the
/// probe lost (Zenoh on a loaded machine dropped ~5 of 840 gait states once) does not read as
/// a slower publisher; delivery is asserted apart, by counts.
fn rate_hz(stamps: &[f64]) -> f64 {
    let mut intervals: Vec<f64> = stamps.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
    intervals.sort_by(f64::total_cmp);
    1.0 / intervals[intervals.len() / 2]
}

#[test]
fn damping_then_stand_holds_20_s_with_every_topic_at_rate() {
    let _serial = serial();
    let mut suite = Suite::new("stand");
    let summary = suite.path("summary.json");
    let summary_arg = summary.to_str().unwrap().to_owned();
    suite
        // A 2 s lockstep timeout, as the determinism tests have: a stall of this shared VM
        // (steal time) must not count as a missed deadline; a command lost still does.
        .spawn("fake_hw", &["--summary", &summary_arg, "--ros-args", "-p", "duration_s:=21.0", "-p", "lockstep_timeout_s:=2.0"])
        .spawn_controllers(&ros_args(&["startup_mode:=stand", "startup_delay_s:=0.3", "use_sim_time:=true", "input_wait_s:=0.05"]));
    let mut probe = Probe::new(&suite);
    let odom_sub = probe.subscribe(&topics::SIM_ODOM);
    let mode_sub = probe.subscribe(&topics::MODE);
    let js_sub = probe.subscribe(&topics::JOINT_STATES);
    let gs_sub = probe.subscribe(&topics::GAIT_STATE);
    let (mut odom, mut modes, mut js, mut gs) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    run_until_exit(&mut suite, &mut probe, "fake_hw", Duration::from_secs(240), |_| {
        drain(&odom_sub, &mut odom);
        drain(&mode_sub, &mut modes);
        drain(&js_sub, &mut js);
        drain(&gs_sub, &mut gs);
    });
    let logs = suite.logs();

    // Damping first, then stand from the startup rule, and nothing else.
    let sequence: Vec<(u8, u64)> = modes.iter().map(|m| (m.mode, m.tick)).collect();
    assert_eq!(sequence.first().map(|s| s.0), Some(ControlMode::DAMPING), "{sequence:?}\n{logs}");
    let stand = modes.iter().find(|m| m.mode == ControlMode::STAND).unwrap_or_else(|| panic!("never stood: {sequence:?}\n{logs}"));
    assert!((295..=305).contains(&stand.tick), "stand began at slot {}", stand.tick);
    assert!(modes.iter().all(|m| m.mode != ControlMode::DAMPING || m.tick < stand.tick), "fell back to damping: {sequence:?}\n{logs}");

    // The base height: nominal = the keyframe's; after the ramp (0.3 + 1.5 s) within 2 cm, always.
    let t = |o: &Odometry| o.header.stamp.as_secs_f64();
    let nominal = odom.first().expect("no ground truth").pose.pose.position.z;
    let sag = odom.iter().filter(|o| t(o) < 1.8).map(|o| nominal - o.pose.pose.position.z).fold(0.0, f64::max);
    let standing: Vec<&Odometry> = odom.iter().filter(|o| t(o) >= 1.8).collect();
    let worst = standing.iter().map(|o| (o.pose.pose.position.z - nominal).abs()).fold(0.0, f64::max);
    let span = t(standing.last().unwrap()) - t(standing[0]);
    println!("stand: nominal base height {nominal:.4} m, sag in damping {sag:.4} m, worst deviation over {span:.1} s standing {worst:.4} m");
    assert!(span >= 19.0, "only {span} s of standing observed");
    assert!(worst < 0.02, "base height off by {worst} m\n{logs}");

    // Rates, from the stamps the probe received and from each node's own diagnostics.
    let js_stamps: Vec<f64> = js.iter().map(|m| m.header.stamp.as_secs_f64()).collect();
    let gs_stamps: Vec<f64> = gs.iter().map(|m| m.header.stamp.as_secs_f64()).collect();
    let odom_stamps: Vec<f64> = odom.iter().map(t).collect();
    let (js_hz, gs_hz, odom_hz) = (rate_hz(&js_stamps), rate_hz(&gs_stamps), rate_hz(&odom_stamps));
    println!("rates over sim time: joint_states {js_hz:.1} Hz ({} msgs), gait/state {gs_hz:.2} Hz ({} msgs), sim/odom {odom_hz:.1} Hz", js.len(), gs.len());
    assert!(js.len() >= 20_900, "joint_states: {} of 21000 received", js.len());
    assert!((js_hz - 1000.0).abs() < 1.0, "{js_hz}");
    assert!((gs_hz - 40.0).abs() < 0.1, "{gs_hz}");
    assert!(gs.len() >= 830, "gait/state: {} of 840 received", gs.len());
    assert!((odom_hz - 100.0).abs() < 0.5, "{odom_hz}");
    for node in ["fake_hw", "bridge", "gait", "pd"] {
        let status = format!("{node}: loop");
        let hz = probe.diag_value(&status, "rate_hz").unwrap_or_else(|| panic!("no diagnostics from {node}: {:?}", probe.diag.keys()));
        println!("{node}: {hz} Hz (diagnostics), loop time mean {:?} us", probe.diag_value(&status, "loop_time_mean_us"));
        assert!((hz - 1000.0).abs() < 2.0, "{node} runs at {hz} Hz");
    }
    let s = read_json(&summary);
    println!("fake_hw summary: {s}");
    assert_eq!(s["ticks"], 21_000);
    assert_eq!(s["counters"]["missed_deadlines"], 0, "{logs}");
    assert_eq!(s["counters"]["watchdog_trips"], 0);
}

/// What a node logs when it takes a fallback that makes one lockstep run differ from another.
const LOCKSTEP_FALLBACKS: [&str; 5] = [
    "no policy action within",             // gait stepped on the prior alone
    "no policy action for",                // pd stopped the walk
    "did not arrive within input_wait_s",  // pd computed on older inputs
    "had not arrived within input_wait_s", // the policy observed older inputs
    "stepping anyway",                     // fake_hw missed a deadline
];

/// No node of `suite` took a lockstep fallback (their whole logs, not the tails): the first
/// thing to say when two runs differ.
fn assert_no_lockstep_fallback(suite: &Suite) {
    for node in ["fake_hw", "bridge", "gait", "pd", "policy", "chain"] {
        let log = suite.log(node);
        let taken: Vec<&str> = log.lines().filter(|l| LOCKSTEP_FALLBACKS.iter().any(|f| l.contains(f))).collect();
        assert!(taken.is_empty(), "{node} took a lockstep fallback: {taken:#?}\n{}", suite.logs());
    }
}

/// Runs the standing scenario with a push for `seconds` and returns fake_hw's summary.
fn lockstep_run(test: &str, seed: u64, seconds: f64) -> serde_json::Value {
    let mut suite = Suite::new(test);
    let summary = suite.path("summary.json");
    let (summary_arg, seed_arg, duration_arg) = (summary.to_str().unwrap().to_owned(), format!("seed:={seed}"), format!("duration_s:={seconds}"));
    let mut params = vec![duration_arg.as_str(), seed_arg.as_str()];
    params.extend(NOISY_LOCKSTEP);
    params.push("pushes:=[{time_s: 1.0, duration_s: 0.1, force_n: [0.0, 40.0, 0.0]}]");
    suite
        .spawn("fake_hw", &[&["--summary", summary_arg.as_str()][..], &ros_args(&params)].concat())
        // A bit-identical run needs every tick's own inputs: wait up to the lockstep timeout for
        // them (a late sample on a loaded machine took the 50 ms fallback once, docs/log).
        .spawn_controllers(&ros_args(&["startup_mode:=stand", "stand_ramp_s:=0.5", "use_sim_time:=true", "input_wait_s:=2.0"]));
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    let status = loop {
        if let Some(status) = suite.wait("fake_hw", Duration::from_millis(100)) {
            break status;
        }
        suite.assert_alive("fake_hw");
        assert!(std::time::Instant::now() < deadline, "fake_hw hung\n{}", suite.logs());
    };
    assert!(status.success(), "{}", suite.logs());
    assert_no_lockstep_fallback(&suite);
    read_json(&summary)
}

#[test]
fn two_lockstep_runs_with_one_seed_end_in_the_same_state() {
    let _serial = serial();
    let a = lockstep_run("determinism-a", 7, 2.0);
    let b = lockstep_run("determinism-b", 7, 2.0);
    let c = lockstep_run("determinism-c", 8, 2.0);
    println!("seed 7: {} and {}; seed 8: {}", a["state_hash"], b["state_hash"], c["state_hash"]);
    assert_eq!(a["counters"]["missed_deadlines"], 0);
    assert_eq!(a["state_hash"], b["state_hash"], "same seed, different end state");
    assert_ne!(a["state_hash"], c["state_hash"], "the seed changes nothing: the test could not fail");
}

#[test]
fn hanging_walk_alternates_the_feet_and_the_sites_follow_the_filtered_ik() {
    let _serial = serial();
    let params = l04_tests::params();
    let mut suite = Suite::new("hanging-walk");
    suite
        .spawn("fake_hw", &["--ros-args", "-p", "fixed_base:=true", "-p", "duration_s:=5.0", "-p", "ground_truth_decimation:=5"])
        .spawn_controllers(&ros_args(&["startup_mode:=walk", "stand_ramp_s:=0.5", "input_wait_s:=0.05", "use_sim_time:=true"]));
    let mut probe = Probe::new(&suite);
    let feet_sub = probe.subscribe(&topics::SIM_FEET);
    let targets_sub = probe.subscribe(&topics::JOINT_TARGETS);
    let mode_sub = probe.subscribe(&topics::MODE);
    let (mut feet, mut targets, mut modes) = (Vec::new(), Vec::new(), Vec::new());
    run_until_exit(&mut suite, &mut probe, "fake_hw", Duration::from_secs(120), |_| {
        drain(&feet_sub, &mut feet);
        drain(&targets_sub, &mut targets);
        drain(&mode_sub, &mut modes);
    });
    let logs = suite.logs();
    let walk = modes.iter().find(|m| m.mode == ControlMode::WALK).unwrap_or_else(|| panic!("never walked: {modes:?}\n{logs}"));
    let walk_s = walk.header.stamp.as_secs_f64();
    let t = |s: &l04_msgs::builtin_interfaces::Time| s.as_secs_f64();

    // Foot depth below the COM point (paper frame: z down) of each foot, while walking.
    let ff = params.gait.feedforward();
    let swing = ff.z_max_m - ff.z_min_m;
    let walking: Vec<&PoseArray> = feet.iter().filter(|f| t(&f.header.stamp) > walk_s + 0.5).collect();
    assert!(walking.len() > 300, "{} foot samples\n{logs}", walking.len());
    for side in Side::BOTH {
        let i = side as usize;
        let depth: Vec<f64> = walking.iter().map(|f| -f.poses[i].position.z).collect();
        let lift = depth.iter().cloned().fold(f64::MIN, f64::max) - depth.iter().cloned().fold(f64::MAX, f64::min);
        println!("{side:?} foot lift {lift:.4} m of {swing:.3} m commanded");
        assert!(lift >= 0.75 * swing, "{side:?} foot lifts {lift} m, needs {} m\n{logs}", 0.75 * swing);
    }
    // Alternation: when one foot is high (above 0.7 of the lift; the 4 Hz filter keeps a
    // 0.18 s swing from reaching all of it) the other is on the ground.
    let mut alternations = 0;
    let mut last_high: Option<usize> = None;
    for f in &walking {
        let depth = [-f.poses[0].position.z, -f.poses[1].position.z];
        for i in 0..2 {
            let other = 1 - i;
            if depth[i] < ff.z_max_m - 0.7 * swing && depth[other] > ff.z_max_m - 0.2 * swing {
                if last_high.is_some_and(|l| l != i) {
                    alternations += 1;
                }
                last_high = Some(i);
            }
        }
    }
    let expected = ((5.0 - walk_s - 0.5) / (ff.period_s / 2.0)) as i32;
    println!("{alternations} alternations of the high foot (≈{expected} half-periods)");
    assert!(alternations >= expected - 2, "{alternations} alternations\n{logs}");

    // Each site follows the FK of the filtered target the PD stage received one tick earlier,
    // with the lag the PD law itself implies (τ = kp (q* − q) − kd q̇ trails a moving target
    // by about kd/kp): find the best lag, then the residual error at that lag is the tracking.
    let model = params.robot.leg_model();
    let by_slot: std::collections::HashMap<u64, &JointTargets> = targets.iter().map(|g| (g.tick, g)).collect();
    let error_at = |lag_ticks: u64| {
        let (mut sum_sq, mut worst, mut n) = (0.0, 0.0f64, 0usize);
        for f in &walking {
            let slot = (t(&f.header.stamp) * 1000.0).round() as u64;
            let Some(target) = by_slot.get(&(slot - 1 - lag_ticks)) else { continue };
            let legs = model.forward(&params.robot.lower_from_canonical(&target.position));
            for side in Side::BOTH {
                let p = f.poses[side as usize].position;
                let want = legs[side].foot_m;
                let err = ((p.x - want[0]).powi(2) + (p.y - want[1]).powi(2) + (-p.z - want[2]).powi(2)).sqrt();
                worst = worst.max(err);
                sum_sq += err * err;
                n += 1;
            }
        }
        ((sum_sq / n.max(1) as f64).sqrt(), worst, n / 2)
    };
    let (rms0, worst0, _) = error_at(0);
    let (lag, (rms, worst, compared)) = (0..=40).map(|lag| (lag, error_at(lag))).min_by(|a, b| a.1.0.total_cmp(&b.1.0)).expect("lags");
    println!(
        "foot sites vs FK(filtered IK target): no lag rms {:.2} mm / worst {:.2} mm; best lag {lag} ms: rms {:.2} mm / worst {:.2} mm ({compared} samples)",
        rms0 * 1e3,
        worst0 * 1e3,
        rms * 1e3,
        worst * 1e3
    );
    assert!(compared > 300, "{compared} samples matched by stamp");
    assert!(lag <= 30, "the sites trail their targets by {lag} ms\n{logs}");
    // PD tracking error grows with the gait's speed: the 0.18 s swing and 0.10 m sway of
    // gait.yaml measure 5.4 mm rms / 10.4 mm worst (the 0.32 s swing and 0.02 m sway before: < 3 / 6).
    assert!(rms < 0.008 && worst < 0.015, "sites {rms} m rms / {worst} m worst from their targets at lag {lag} ms\n{logs}");
}

/// The hanging rig walking, for the fault tests.
fn hanging_walk(suite: &mut Suite, extra_fake_hw: &[&str]) {
    let mut args = vec!["--ros-args", "-p", "fixed_base:=true", "-p", "duration_s:=30.0"];
    args.extend_from_slice(extra_fake_hw);
    suite.spawn("fake_hw", &args).spawn_controllers(&ros_args(&["startup_mode:=walk", "stand_ramp_s:=0.3", "input_wait_s:=0.05", "use_sim_time:=true"]));
}

fn wait_for_mode(probe: &mut Probe, modes_sub: &Subscription<ControlMode>, modes: &mut Vec<ControlMode>, mode: u8, timeout: Duration) -> bool {
    probe.spin_until(timeout, |_| {
        drain(modes_sub, modes);
        modes.iter().any(|m| m.mode == mode)
    })
}

#[test]
fn killing_gait_while_walking_damps_within_20_ms_of_the_last_target() {
    let _serial = serial();
    let mut suite = Suite::new("kill-gait");
    hanging_walk(&mut suite, &[]);
    let mut probe = Probe::new(&suite);
    let mode_sub = probe.subscribe(&topics::MODE);
    let targets_sub = probe.subscribe(&topics::JOINT_TARGETS);
    let mut modes = Vec::new();
    assert!(wait_for_mode(&mut probe, &mode_sub, &mut modes, ControlMode::WALK, Duration::from_secs(60)), "never walked\n{}", suite.logs());
    let mut targets = Vec::new();
    probe.spin_until(Duration::from_secs(1), |_| {
        drain(&targets_sub, &mut targets);
        false
    });
    suite.kill("gait");
    modes.clear();
    let damped = wait_for_mode(&mut probe, &mode_sub, &mut modes, ControlMode::DAMPING, Duration::from_secs(30));
    drain(&targets_sub, &mut targets);
    assert!(damped, "pd never damped after gait died\n{}", suite.logs());
    let last_target = targets.iter().map(|t| t.tick).max().expect("targets before the kill");
    let damping = modes.iter().find(|m| m.mode == ControlMode::DAMPING).unwrap();
    let delay_ms = damping.tick as i64 - last_target as i64;
    println!("gait killed: last target at slot {last_target}, damping at slot {} ({delay_ms} ms later): {}", damping.tick, damping.reason);
    assert!(damping.reason.contains("joint target"), "{}", damping.reason);
    // Stale 20 ms after the last target's stamp (it was applied 1 ms after it).
    assert!((1..=20).contains(&delay_ms), "damping {delay_ms} ms after the last target");
}

#[test]
fn killing_the_bridge_makes_the_drivers_damp() {
    let _serial = serial();
    let mut suite = Suite::new("kill-bridge");
    let summary = suite.path("summary.json");
    let summary_arg = summary.to_str().unwrap().to_owned();
    suite
        .spawn("fake_hw", &["--summary", &summary_arg, "--ros-args", "-p", "duration_s:=30.0", "-p", "lockstep_timeout_s:=0.02"])
        .spawn_controllers(&ros_args(STAND_ON_SIM_TIME));
    let mut probe = Probe::new(&suite);
    let mode_sub = probe.subscribe(&topics::MODE);
    let mut modes = Vec::new();
    assert!(wait_for_mode(&mut probe, &mode_sub, &mut modes, ControlMode::STAND, Duration::from_secs(60)), "never stood\n{}", suite.logs());
    probe.spin_until(Duration::from_secs(1), |_| false);
    suite.kill("bridge");
    modes.clear();
    // With no commands each tick waits out the lockstep timeout; 20 ticks of sim time later
    // the drivers damp, and pd (on /clock) sees the states stop.
    let damped = probe.spin_until(Duration::from_secs(30), |_| {
        drain(&mode_sub, &mut modes);
        suite.log("fake_hw").contains("drivers damp")
    });
    assert!(damped, "fake_hw never damped\n{}", suite.logs());
    assert!(wait_for_mode(&mut probe, &mode_sub, &mut modes, ControlMode::DAMPING, Duration::from_secs(10)), "pd kept its mode\n{}", suite.logs());
    assert!(suite.terminate("fake_hw", Duration::from_secs(10)).is_some_and(|s| s.success()), "{}", suite.logs());
    let s = read_json(&summary);
    println!("after the bridge died: {}", s["counters"]);
    assert_eq!(s["counters"]["watchdog_trips"], 1);
    assert!(s["counters"]["missed_deadlines"].as_u64().unwrap() >= 20);
    assert!(s["counters"]["damped_ticks"].as_u64().unwrap() >= 1);
    let pd_reason = &modes.iter().find(|m| m.mode == ControlMode::DAMPING).unwrap().reason;
    assert!(pd_reason.contains("no joint state"), "{pd_reason}");
}

/// A driver process on the shared-memory link outlives its chain: the chain killed, the
/// drivers damp; a new chain opens the same link (the dead one's ports cleaned up) and the
/// drivers take its commands.
#[test]
fn a_chain_killed_on_the_shared_memory_link_is_replaced_and_the_drivers_take_the_new_one() {
    let _serial = serial();
    let mut suite = Suite::new("shm-replace");
    let summary = suite.path("summary.json");
    let summary_arg = summary.to_str().unwrap().to_owned();
    let link = format!("l04_test_{}_replace", std::process::id());
    let pd: Vec<String> = STAND_ON_SIM_TIME.iter().map(|a| format!("pd.{a}")).collect();
    let pd: Vec<&str> = pd.iter().map(String::as_str).collect();
    let chain_args = [&["--hardware", "shm", "--shm-link", link.as_str()][..], &ros_args(&pd)].concat();
    suite.spawn_named("chain1", "chain", &chain_args);
    // Lockstep with a 20 ms timeout: unanswered, each tick waits 20 ms (the robot hangs).
    let hw = ["duration_s:=20.0", "lockstep_timeout_s:=0.02", "fixed_base:=true"];
    suite.spawn("fake_hw", &[&["--link", "shm", "--shm-link", link.as_str(), "--summary", summary_arg.as_str()][..], &ros_args(&hw)].concat());
    let mut probe = Probe::new(&suite);
    let mode_sub = probe.subscribe(&topics::MODE);
    let mut modes = Vec::new();
    assert!(wait_for_mode(&mut probe, &mode_sub, &mut modes, ControlMode::STAND, Duration::from_secs(60)), "never stood\n{}", suite.logs());
    suite.kill("chain1");
    let damped = probe.spin_until(Duration::from_secs(30), |_| suite.log("fake_hw").contains("drivers damp"));
    assert!(damped, "fake_hw never damped\n{}", suite.logs());
    suite.spawn_named("chain2", "chain", &chain_args);
    modes.clear();
    assert!(wait_for_mode(&mut probe, &mode_sub, &mut modes, ControlMode::STAND, Duration::from_secs(60)), "the new chain never stood\n{}", suite.logs());
    // The rest of the 20 s: seconds when the new chain's commands are taken, many minutes
    // at 20 ms a tick when not.
    let status = suite.wait("fake_hw", Duration::from_secs(120)).unwrap_or_else(|| panic!("the drivers took no command of the new chain\n{}", suite.logs()));
    assert!(status.success(), "{}", suite.logs());
    suite.terminate("chain2", Duration::from_secs(5));
    let s = read_json(&summary);
    println!("the chain replaced on the shared-memory link: {}", s["counters"]);
    assert_eq!(s["counters"]["watchdog_trips"], 1, "damped once, when the first chain died");
    assert_eq!(s["counters"]["malformed"], 0);
    assert!(s["counters"]["accepted"].as_u64().unwrap() > 10_000, "{}", s["counters"]);
}

#[test]
fn nan_from_the_imu_never_reaches_a_motor_command() {
    let _serial = serial();
    let mut suite = Suite::new("nan-imu");
    let summary = suite.path("summary.json");
    let summary_arg = summary.to_str().unwrap().to_owned();
    suite
        .spawn("fake_hw", &["--summary", &summary_arg, "--ros-args", "-p", "duration_s:=3.0", "-p", "fault_nan_imu_at_s:=2.0"])
        .spawn_controllers(&ros_args(STAND_ON_SIM_TIME));
    let mut probe = Probe::new(&suite);
    let command_sub = probe.subscribe(&topics::HW_MOTOR_COMMAND);
    let mode_sub = probe.subscribe(&topics::MODE);
    let (mut commands, mut modes) = (Vec::new(), Vec::new());
    run_until_exit(&mut suite, &mut probe, "fake_hw", Duration::from_secs(60), |_| {
        drain(&command_sub, &mut commands);
        drain(&mode_sub, &mut modes);
    });
    let s = read_json(&summary);
    let bad = commands.iter().filter(|c| c.effort.iter().any(|e| !e.is_finite())).count();
    let refused = probe.diag_value("bridge: loop", "refused_imus").unwrap_or(0.0);
    let damping = modes.iter().find(|m| m.mode == ControlMode::DAMPING && m.tick > 0);
    println!("NaN IMU from 2.0 s: {} commands seen, {bad} non-finite; bridge refused {refused} IMU samples; pd: {damping:?}", commands.len());
    assert!(commands.len() >= 2900, "{} commands", commands.len());
    assert_eq!(bad, 0);
    assert_eq!(s["counters"]["malformed"], 0, "fake_hw received a non-finite command");
    assert!(refused >= 900.0, "bridge refused {refused}");
    let damping = damping.unwrap_or_else(|| panic!("pd did not damp: {modes:?}\n{}", suite.logs()));
    assert!(damping.reason.contains("IMU") && (2000..=2020).contains(&damping.tick), "{damping:?}");
}

#[test]
fn a_bad_param_file_stops_the_node_naming_file_and_key() {
    let _serial = serial();
    let mut suite = Suite::new("bad-params");
    let pd_file = suite.path("pd.yaml");
    let text = std::fs::read_to_string(l04_tests::params_dir().join("pd.yaml")).unwrap();
    std::fs::write(&pd_file, text.replacen("tilt_limit_rad: 0.6", "tilt_limit_rad: steep", 1)).unwrap();
    let pd_arg = pd_file.to_str().unwrap().to_owned();
    suite.spawn("pd", &["--ros-args", "--params-file", &pd_arg]);
    let status = suite.wait("pd", Duration::from_secs(20)).expect("pd kept running on a bad params file");
    let log = suite.log("pd");
    println!("pd: {status}: {}", log.trim());
    assert!(!status.success());
    assert!(log.contains(&pd_arg) && log.contains("tilt_limit_rad"), "{log}");

    // The same for the shared robot description: a motor for a joint that does not exist.
    let dir = suite.params_copy();
    let hw = dir.join("hardware.yaml");
    let text = std::fs::read_to_string(&hw).unwrap();
    std::fs::write(&hw, text.replacen("joint: hip_yaw,", "joint: hip_yew,", 1)).unwrap();
    let dir_arg = dir.to_str().unwrap().to_owned();
    suite.spawn("bridge", &["--params-dir", &dir_arg]);
    let status = suite.wait("bridge", Duration::from_secs(20)).expect("bridge kept running on a bad hardware.yaml");
    let log = suite.log("bridge");
    println!("bridge: {status}: {}", log.trim());
    assert!(!status.success());
    assert!(log.contains("hardware.yaml") && log.contains("motors[7].joint") && log.contains("hip_yew"), "{log}");
}

#[test]
fn a_real_ros2_peer_sees_the_graph_reads_every_topic_and_calls_stand() {
    let _serial = serial();
    // DDS whatever the environment says: the rclpy peer speaks Fast DDS.
    let mut suite = Suite::on("ros2-peer", Middleware::Dds);
    suite.spawn("fake_hw", &ros_args(&["duration_s:=120.0"])).spawn_controllers(&ros_args(&["use_sim_time:=true", "input_wait_s:=0.05"]));
    suite.spawn_policy(&l04_tests::workspace_root().join("models/policy.onnx"));
    // What the peer publishes back with its colcon-built type, heard by our l04_msgs.
    let mut probe = Probe::new(&suite);
    let peer_actions = probe.subscribe_named::<PolicyAction>("/ros2_peer/action", topics::POLICY_ACTION.qos.profile());
    // As a user's `ros2 topic echo` meets it: the suite up first (bridge and fake_hw have
    // their endpoints; a node that died starting fails here, with its log).
    suite.wait_for_log("fake_hw", &["fake_hw up"], Duration::from_secs(30));
    suite.wait_for_log("bridge", &["bridge up"], Duration::from_secs(30));
    let peer = l04_tests::peer_with_l04_msgs("ros2_peer.py")
        .env("ROS_DOMAIN_ID", suite.domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env_remove("RMW_IMPLEMENTATION")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("running the rclpy peer");
    // The probe listens while the peer runs: read after the peer had exited, it heard none of
    // the samples (RustDDS drops a gone writer's unread samples, it seems).
    let mut heard = Vec::new();
    let mut peer = Some(peer);
    let mut output = None;
    while output.is_none() {
        probe.spin_until(Duration::from_millis(100), |_| {
            heard.extend(peer_actions.messages());
            false
        });
        let running = peer.as_mut().expect("until it exits");
        if running.try_wait().expect("peer status").is_some() {
            output = Some(peer.take().expect("once").wait_with_output().expect("peer output"));
        }
    }
    let output = output.expect("the peer exited");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let report: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap_or(""))
        .unwrap_or_else(|e| panic!("peer output is not JSON ({e}):\n{stdout}\n{}\n{}", String::from_utf8_lossy(&output.stderr), suite.logs()));
    println!(
        "rclpy peer saw: nodes {}, {} topics, {} joint_states, stand {}",
        report["nodes"],
        report["topics"].as_object().map_or(0, |t| t.len()),
        report["joint_states"],
        report["stand"]
    );
    suite.assert_alive("");
    let nodes: Vec<&str> = report["nodes"].as_array().unwrap().iter().filter_map(|n| n.as_str()).collect();
    // Fast DDS's own complaints, if any, are on the peer's stderr (the suite's logs follow
    // from its drop on a failure).
    let peer_stderr = String::from_utf8_lossy(&output.stderr);
    for node in ["fake_hw", "bridge", "gait", "pd"] {
        assert!(nodes.contains(&node), "rclpy does not see {node}: {nodes:?}\nrclpy stderr:\n{peer_stderr}");
    }
    for (topic, ty) in [
        ("/joint_states", "sensor_msgs/msg/JointState"),
        ("/imu/data", "sensor_msgs/msg/Imu"),
        ("/hw/imu", "sensor_msgs/msg/Imu"),
        ("/hw/motor_state", "l04_msgs/msg/MotorState"),
        ("/hw/motor_command", "l04_msgs/msg/MotorCommand"),
        ("/joint_targets", "l04_msgs/msg/JointTargets"),
        ("/joint_efforts", "l04_msgs/msg/JointEfforts"),
        ("/gait/state", "l04_msgs/msg/GaitState"),
        ("/l04/mode", "l04_msgs/msg/ControlMode"),
        ("/clock", "rosgraph_msgs/msg/Clock"),
        ("/sim/feet", "geometry_msgs/msg/PoseArray"),
        ("/sim/odom", "nav_msgs/msg/Odometry"),
        ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
    ] {
        let types = &report["topics"][topic];
        if topic == "/clock" {
            // ros2-client 0.12.1's spinner declares its own /clock reader typed
            // builtin_interfaces/msg/Time (upstream bug; docs/architecture.md): ours is the Clock.
            assert!(types.as_array().is_some_and(|t| t.iter().any(|t| t == ty)), "{topic}: {types}");
        } else {
            assert_eq!(types, &serde_json::json!([ty]), "{topic}: rclpy sees {types}, expected exactly {ty}");
        }
    }
    assert!(report["services"]["/l04/stand"].as_array().is_some_and(|t| t.iter().any(|t| t == "std_srvs/srv/Trigger")), "services: {}", report["services"]);
    assert!(report["joint_states"].as_u64().unwrap() >= 200, "{} joint_states\nrclpy stderr:\n{peer_stderr}", report["joint_states"]);
    let names: Vec<String> = l04_tests::joint_names();
    assert_eq!(report["names"], serde_json::json!(names));
    assert_eq!(report["stand"]["success"], true, "{}\n{}", report["stand"], suite.logs());
    assert!(report["stand"]["message"].as_str().unwrap().contains("stand"));
    // The latched mode reaches a late joiner, and the stand follows (it may come after the reply).
    let modes = report["mode"].as_array().expect("modes");
    assert!(!modes.is_empty(), "no latched /l04/mode");
    assert_eq!(modes.last().unwrap()["mode"], ControlMode::STAND, "/l04/mode after /l04/stand: {modes:?}");

    // Every custom topic decoded by the types colcon generated from msgs/l04_msgs.
    let custom = &report["custom"];
    for (topic, summary) in custom.as_object().expect("custom topics") {
        assert!(summary["count"].as_u64().unwrap() >= 40, "{topic}: {summary}\n{peer_stderr}");
        assert_eq!(summary["finite"], true, "{topic}: {summary}");
    }
    let gait = &custom["/gait/state"];
    assert_eq!(gait["phases_in_range"], true, "{gait}");
    // Policy steps are gait.yaml's decimation apart (1 kHz / 40 Hz); a reliable stream skips none.
    assert_eq!(gait["tick_steps"], serde_json::json!([l04_tests::params().gait.decimation]), "{gait}");
    let action = &custom["/policy/action"];
    assert_eq!(action["sizes"], serde_json::json!([6]), "{action}");
    assert_eq!(action["answer_gait_ticks"], true, "{action}");
    let motors = l04_tests::params().hardware.params.motors.len();
    for (topic, size) in [("/joint_targets", names.len()), ("/joint_efforts", names.len()), ("/hw/motor_state", motors), ("/hw/motor_command", motors)] {
        assert_eq!(custom[topic]["sizes"], serde_json::json!([size]), "{topic}: {}", custom[topic]);
        assert_eq!(custom[topic]["ticks_increase"], true, "{topic}: {}", custom[topic]);
    }
    assert_eq!(report["published"], 5, "the probe never matched the peer's publisher");
    heard.extend(peer_actions.messages());
    assert_eq!(heard.iter().map(|a| a.gait_tick).collect::<Vec<_>>(), [25, 50, 75, 100, 125], "the peer's actions, in order");
    assert!(heard.iter().all(|a| a.action == [0.01, -0.02, 0.03, -0.04, 0.05, -0.06] && a.command == [0.3, 0.0, -0.1]), "{heard:?}");

    // ROS 2 parameter services: pd's parameters are listed and readable, a gain scale is
    // tuned live (and pd applies it), a start-up-only parameter is refused with the reason.
    let listed = report["pd_parameters"].as_array().cloned().unwrap_or_default();
    for name in ["kp_scale", "tilt_limit_rad", "stand_ramp_s", "state_timeout_s"] {
        assert!(listed.iter().any(|n| n == name), "pd does not list {name}: {listed:?}");
    }
    assert_eq!(report["pd_values"], serde_json::json!([1.0, 0.6]));
    assert_eq!(report["set_kp_scale"], serde_json::json!([true]));
    assert_eq!(report["kp_scale_after"], 0.8);
    assert_eq!(report["set_timeout"][0]["ok"], false, "{report}");
    assert!(report["set_timeout"][0]["reason"].as_str().unwrap().contains("start-up only"), "{}", report["set_timeout"]);
    assert!(suite.log("pd").contains("parameter kp_scale = Double(0.8)"), "{}", suite.log("pd"));
}

#[test]
fn a_plain_zenoh_peer_reads_joint_states_on_the_exact_rmw_zenoh_key_and_is_heard() {
    // Zenoh whatever the environment says: this is the rmw_zenoh interop check.
    let _serial = serial();
    let python = l04_tests::peer_python();
    let mut suite = Suite::on("zenoh-peer", Middleware::Zenoh);
    suite.spawn("fake_hw", &ros_args(&["duration_s:=120.0"])).spawn_controllers(&ros_args(&["use_sim_time:=true", "input_wait_s:=0.05"]));
    let mut probe = Probe::new(&suite);
    let twists = probe.subscribe_named::<Twist>("/zenoh_peer/cmd_vel", topics::CMD_VEL.qos.profile());
    let output = std::process::Command::new(&python)
        .arg(l04_tests::workspace_root().join("tests/zenoh_peer.py"))
        .arg(l04_tests::launch::router_endpoint(suite.domain))
        .arg(suite.domain.to_string())
        .args(["fake_hw", "bridge", "gait", "pd"])
        .output()
        .expect("running the zenoh peer");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let report: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap_or(""))
        .unwrap_or_else(|e| panic!("peer output is not JSON ({e}):\n{stdout}\n{}\n{}", String::from_utf8_lossy(&output.stderr), suite.logs()));
    println!("zenoh peer saw: {report}");
    // The key carries the real hash (rosbags computed it, not our code).
    assert_eq!(
        report["joint_states_key"],
        format!("{}/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e", suite.domain)
    );
    // Zenoh's sessions too: every socket on loopback (zenoh.yaml, the suite's endpoints).
    let sockets = suite.bound_sockets();
    assert!(!sockets.is_empty() && l04_tests::launch::reachable_from_the_network(&sockets).is_empty(), "{sockets:?}");
    let publishers = report["joint_states_publishers"].as_array().expect("tokens");
    assert_eq!(publishers.len(), 1, "{publishers:?}");
    let token = publishers[0].as_str().unwrap();
    assert!(token.contains("/bridge/%joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13ee3a3"), "{token}");
    let nodes: Vec<&str> = report["nodes"].as_array().unwrap().iter().filter_map(|n| n.as_str()).collect();
    for node in ["fake_hw", "bridge", "gait", "pd"] {
        assert!(nodes.contains(&node), "the peer does not see {node}: {nodes:?}");
    }
    assert!(report["joint_states"].as_u64().unwrap() >= 300, "{report}\n{}", suite.logs());
    assert_eq!(report["names"], serde_json::json!(l04_tests::joint_names()));
    assert_eq!(report["positions_finite"], true);
    assert_eq!(report["stamps_increase"], true);
    assert_eq!(report["attachment_sizes"], serde_json::json!([33]));
    assert_eq!(report["sequence_increases"], true);
    // And the other way: our subscription (wildcard hash) hears the plain peer.
    let mut heard = Vec::new();
    probe.spin_until(Duration::from_secs(2), |_| {
        for t in twists.messages() {
            heard.push(t);
        }
        heard.len() >= 20
    });
    assert_eq!(heard.len(), 20, "heard {} of the peer's 20 twists", heard.len());
    assert!(heard.iter().all(|t| t.linear.x == 0.125 && t.angular.z == -0.25));
}

/// The committed 40 → 6 fixture policy with params/'s contract written into it.
fn fixture_policy_with_contract(dir: &std::path::Path) -> std::path::PathBuf {
    fixture_policy_with_edited_contract(dir, |_| {})
}

/// The fixture policy with params/'s contract, edited by `edit` before it is written.
fn fixture_policy_with_edited_contract(dir: &std::path::Path, edit: impl FnOnce(&mut std::collections::BTreeMap<String, String>)) -> std::path::PathBuf {
    use prost::Message;
    let root = l04_tests::workspace_root();
    let params = l04_tests::params();
    let policy = l04_params::load_policy(&root.join("params"), &params.robot).unwrap();
    let bytes = std::fs::read(root.join("crates/l04_policy/tests/fixtures/policy_40x6.onnx")).unwrap();
    let mut model = l04_policy::onnx::ModelProto::decode(bytes.as_slice()).unwrap();
    let mut contract = policy.contract(&params.robot, &params.gait, &params.hardware);
    edit(&mut contract);
    model.metadata_props = contract.into_iter().map(|(key, value)| l04_policy::onnx::StringStringEntryProto { key, value }).collect();
    let path = dir.join(format!("policy-{}.onnx", model.metadata_props.len() + dir.read_dir().map_or(0, Iterator::count)));
    std::fs::write(&path, model.encode_to_vec()).unwrap();
    path
}

#[test]
fn with_a_policy_in_the_loop_every_step_is_answered_and_applied_to_its_tick() {
    let _serial = serial();
    let mut suite = Suite::new("policy-loop");
    let model = fixture_policy_with_contract(suite.dir.path());
    let model_arg = format!("model_file:={}", model.display());
    let standby_arg = format!("standby_model_file:={}", model.display());
    let summary = suite.path("summary.json");
    let summary_arg = summary.to_str().unwrap().to_owned();
    suite
        .spawn("fake_hw", &["--summary", &summary_arg, "--ros-args", "-p", "fixed_base:=true", "-p", "duration_s:=4.0", "-p", "lockstep_timeout_s:=2.0"])
        .spawn("bridge", &[])
        .spawn("gait", &["--ros-args", "-p", "expect_policy:=true", "-p", "action_wait_s:=0.05", "-p", &standby_arg])
        .spawn("policy", &["--ros-args", "-p", &model_arg, "-p", "input_wait_s:=0.05"])
        .spawn("pd", &["--ros-args", "-p", "startup_mode:=walk", "-p", "stand_ramp_s:=0.5", "-p", "input_wait_s:=0.05", "-p", "use_sim_time:=true"]);
    let mut probe = Probe::new(&suite);
    let gs_sub = probe.subscribe(&topics::GAIT_STATE);
    let action_sub = probe.subscribe(&topics::POLICY_ACTION);
    // A user steering as `ros2 topic pub -r 10 /cmd_vel ...` would: 0.3 m/s forward, 2 m/s asked sideways (clamped).
    let cmd_pub = probe.shell.advertise(&topics::CMD_VEL).unwrap();
    let twist = l04_msgs::geometry_msgs::Twist {
        linear: l04_msgs::geometry_msgs::Vector3 { x: 0.3, y: 2.0, z: 0.0 },
        angular: l04_msgs::geometry_msgs::Vector3::default(),
    };
    let (mut states, mut actions) = (Vec::new(), Vec::new());
    let mut last_sent = std::time::Instant::now();
    run_until_exit(&mut suite, &mut probe, "fake_hw", Duration::from_secs(120), |_| {
        drain(&gs_sub, &mut states);
        drain(&action_sub, &mut actions);
        if last_sent.elapsed() > Duration::from_millis(100) {
            let _ = cmd_pub.publish(twist);
            last_sent = std::time::Instant::now();
        }
    });
    let logs = suite.logs();
    assert!(suite.log("policy").contains("contract matches params/"), "{logs}");
    let diag = |key: &str| probe.diag.get("policy: loop").and_then(|d| d.get(key)).cloned().unwrap_or_default();
    let command = diag("command");
    println!("policy's smoothed command at the end: {command}");
    let values: Vec<f64> = command.trim_matches(['[', ']']).split(',').filter_map(|v| v.trim().parse().ok()).collect();
    let want = [0.3, 0.2, 0.0]; // vx as sent; vy clamped to cmd_vel.max[1] = 0.2; wz 0
    assert!(values.len() == 3 && values.iter().zip(want).all(|(v, w)| (v - w).abs() < 1e-9), "command {command}");
    let answered: std::collections::HashMap<u64, [f64; 6]> = actions.iter().map(|a| (a.gait_tick, a.action)).collect();
    // Every policy step but the last (fake_hw stopped) got its action, stamped with its tick.
    let steps: Vec<u64> = states.iter().map(|s| s.tick).collect();
    let unanswered: Vec<u64> = steps[..steps.len() - 1].iter().copied().filter(|t| !answered.contains_key(t)).collect();
    println!("{} policy steps, {} actions, unanswered: {unanswered:?}", steps.len(), actions.len());
    assert!(steps.len() >= 155, "{} policy steps in 4 s", steps.len());
    // fake_hw does not wait for the policy: gait's very first state can go out before the
    // middleware matched one of the policy's subscriptions (.ci/run: once on DDS, tick 0
    // unanswered and nothing logged; once on Zenoh, tick 0's IMU sample not in, "no IMU
    // sample yet"). What the policy received it answered: none skipped, at most the first
    // step missing or awaiting its inputs.
    assert_eq!(diag("skipped"), "0", "the policy skipped steps\n{logs}");
    assert!(["0", "1"].contains(&diag("awaiting_inputs").as_str()), "{} steps awaited their first inputs\n{logs}", diag("awaiting_inputs"));
    assert!(unanswered.is_empty() || unanswered == [steps[0]], "steps without an action: {unanswered:?}\n{logs}");
    for a in &actions {
        let s = states.iter().find(|s| s.tick == a.gait_tick).expect("an action for a step that was published");
        assert_eq!(a.header.stamp, s.header.stamp, "the action carries its step's stamp");
    }
    // The residual gait reports at step T + 25 is the action that answered step T.
    let mut checked = 0;
    // residual_tick 0: none applied (standing, where the policy's answers are refused, and
    // the first stepping state).
    for s in states.iter().skip(1).filter(|s| s.residual_tick != 0) {
        let Some(action) = answered.get(&s.residual_tick) else { continue };
        assert_eq!(s.residual_tick + 25, s.tick, "step {} applied the answer to {}", s.tick, s.residual_tick);
        assert_eq!(&s.residual, action);
        checked += 1;
    }
    let stepping = states.iter().filter(|s| s.mode == GaitState::STEPPING).count();
    assert!(stepping >= 100 && checked + 3 >= stepping, "{checked} of {stepping} stepping steps carried the previous step's action");
    assert!(actions.iter().any(|a| a.action.iter().any(|v| *v != 0.0)), "the fixture policy must act");
    let s = read_json(&summary);
    assert_eq!(s["counters"]["missed_deadlines"], 0, "{logs}");
    println!("policy in the loop: {checked} steps applied their answer; fake_hw {}", s["counters"]);
}

#[test]
fn the_mode_services_latch_estop_until_damp() {
    let _serial = serial();
    mode_services_latch_estop_until_damp("mode-services", false);
    // The composed chain polls pd's services only when its shell says a request came.
    mode_services_latch_estop_until_damp("mode-services-composed", true);
}

fn mode_services_latch_estop_until_damp(test: &str, composed: bool) {
    let mut suite = Suite::new(test);
    // Hanging: damping after the e-stop must not let the robot fall (a fall would damp again).
    suite.spawn("fake_hw", &["--ros-args", "-p", "duration_s:=60.0", "-p", "fixed_base:=true"]);
    let pd_args = ["startup_mode:=stand", "stand_ramp_s:=0.3", "use_sim_time:=true", "input_wait_s:=0.05"];
    let prefix = if composed { "pd." } else { "" };
    let mut args = vec!["--ros-args".to_owned()];
    for a in pd_args {
        args.extend(["-p".into(), format!("{prefix}{a}")]);
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    if composed {
        suite.spawn("chain", &args);
    } else {
        suite.spawn_controllers(&args);
    }
    let mut probe = Probe::new(&suite);
    let mode_sub = probe.subscribe(&topics::MODE);
    let mut modes = Vec::new();
    assert!(wait_for_mode(&mut probe, &mode_sub, &mut modes, ControlMode::STAND, Duration::from_secs(60)), "never stood\n{}", suite.logs());
    let call = |probe: &mut Probe, service: &str| probe.trigger(service, Duration::from_secs(10)).unwrap_or_else(|| panic!("{service} did not answer"));
    let estop = call(&mut probe, "l04/estop");
    assert!(estop.success, "{}", estop.message);
    let refused = call(&mut probe, "l04/stand");
    assert!(!refused.success && refused.message.contains("e-stop is latched"), "{}", refused.message);
    assert!(call(&mut probe, "l04/damp").success);
    let stand = call(&mut probe, "l04/stand");
    assert!(stand.success && stand.message == "mode: stand", "{}", stand.message);
    // (Walk gating by the ramp is a unit test: lockstep runs faster than the wall-clock calls.)
    probe.spin_until(Duration::from_secs(2), |_| false);
    drain(&mode_sub, &mut modes);
    let sequence: Vec<u8> = modes.iter().map(|m| m.mode).collect();
    println!("modes: {sequence:?}");
    let tail: Vec<u8> = sequence.iter().copied().skip_while(|m| *m != ControlMode::ESTOP).collect();
    assert_eq!(tail, [ControlMode::ESTOP, ControlMode::DAMPING, ControlMode::STAND], "{sequence:?}\n{}", suite.logs());
}

/// A copy of params/ with `edit` applied to hardware.yaml's text: the hardware as it really
/// is, when it differs from what params/ says (for fake_hw, which reports in its conventions).
fn params_with_hardware(dir: &std::path::Path, edit: impl FnOnce(String) -> String) -> std::path::PathBuf {
    let src = l04_tests::workspace_root().join("params");
    let out = dir.join("params-actual");
    std::fs::create_dir_all(&out).unwrap();
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, out.join(path.file_name().unwrap())).unwrap();
    }
    let hw = out.join("hardware.yaml");
    let edited = edit(std::fs::read_to_string(&hw).unwrap());
    std::fs::write(&hw, edited).unwrap();
    out
}

/// fake_hw hanging in real time (as at bring-up), bridge and pd in damping; then
/// `l04 preflight` with `args`. Returns whether it passed and what it printed.
fn preflight(test: &str, fake_hw_args: &[&str], preflight_args: &[&str]) -> (bool, String) {
    let mut suite = Suite::new(test);
    let mut hw = vec![];
    hw.extend_from_slice(fake_hw_args);
    hw.extend_from_slice(&["--ros-args", "-p", "pacing:=realtime", "-p", "fixed_base:=true", "-p", "duration_s:=60.0"]);
    suite.spawn("fake_hw", &hw).spawn("bridge", &[]).spawn("pd", &[]);
    let mut args = vec!["preflight"];
    args.extend_from_slice(preflight_args);
    suite.spawn("l04", &args);
    let status = suite.wait("l04", Duration::from_secs(60)).unwrap_or_else(|| panic!("preflight hung\n{}", suite.logs()));
    let out = suite.log("l04");
    println!("--- {test} ---\n{out}");
    (status.success(), out)
}

#[test]
fn preflight_passes_a_healthy_robot_and_names_each_fault() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let good = fixture_policy_with_contract(dir.path());
    let good_arg = good.to_str().unwrap();

    let (ok, out) = preflight("preflight-ok", &[], &["--model", good_arg]);
    assert!(ok, "a healthy hanging robot failed preflight:\n{out}");
    assert!(out.contains("ok    e-stop") && out.contains("ok    policy") && out.contains("ok    imu"), "{out}");

    // A hardware topic missing: the IMU's driver publishes elsewhere.
    let (ok, out) = preflight("preflight-no-imu", &["--ros-args", "-r", "hw/imu:=hw/imu_unplugged"], &["--model", good_arg]);
    assert!(!ok && out.contains("FAIL  hw/imu") && out.contains("not publishing"), "{out}");
    assert!(out.contains("ok    hw/motor_state"), "only the IMU is missing:\n{out}");
    // pd does not wait tick after tick for an IMU that has gone: its e-stop still answers.
    assert!(out.contains("ok    e-stop"), "{out}");

    // The IMU mounted the other way up from what hardware.yaml says.
    let flipped = params_with_hardware(dir.path(), |t| t.replace("mount_rpy_deg: [180.0, 0.0, 90.0]", "mount_rpy_deg: [0.0, 0.0, 90.0]"));
    let flipped_arg = flipped.to_str().unwrap().to_owned();
    let (ok, out) = preflight("preflight-imu-flipped", &["--params-dir", &flipped_arg], &["--model", good_arg]);
    assert!(!ok && out.contains("FAIL  imu") && out.contains("upside down"), "{out}");
    let _ = std::fs::remove_dir_all(&flipped);

    // An encoder zero offset changed (a motor swapped without recalibration): hip_yaw reads
    // (6.0 − 3.0)/6 = 0.5 rad, beyond its ±0.4 range.
    let shifted = params_with_hardware(dir.path(), |t| t.replace("gear: 6.0, zero_offset: 3.0", "gear: 6.0, zero_offset: 6.0"));
    let shifted_arg = shifted.to_str().unwrap().to_owned();
    let (ok, out) = preflight("preflight-joint-range", &["--params-dir", &shifted_arg], &["--model", good_arg]);
    assert!(!ok && out.contains("FAIL  joint limits") && out.contains("hip_yaw = 0.5"), "{out}");

    // A policy exported for other action scales.
    let other = fixture_policy_with_edited_contract(dir.path(), |c| {
        c.insert("l04.action_scale".into(), "0.1,0.1,0.1,0.1,0.1,0.1".into());
    });
    let (ok, out) = preflight("preflight-contract", &[], &["--model", other.to_str().unwrap()]);
    assert!(!ok && out.contains("FAIL  policy") && out.contains("l04.action_scale"), "{out}");
    // Every other check of that run passed: the refusal is the policy's alone.
    assert_eq!(out.matches("FAIL").count(), 2, "the FAIL line and the summary only:\n{out}");
}

/// How a test runs the 1 kHz chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ChainAs {
    /// bridge, gait and pd as processes, fake_hw behind the topics.
    Separate,
    /// `chain`, fake_hw behind the topics.
    Composed,
    /// `fake_hw --chain`: the chain calls the simulator in its own thread.
    InProcess,
    /// `chain --hardware shm`, fake_hw behind the shared-memory link (`--link shm`).
    SharedMemory,
}

/// The hanging rig walking in lockstep for 3 s with noise, the 1 kHz chain run `how`;
/// fake_hw's summary, and the canonical messages a probe counted.
fn hanging_walk_run(test: &str, how: ChainAs) -> (serde_json::Value, [Seen; 5]) {
    let mut suite = Suite::new(test);
    let summary = suite.path("summary.json");
    let summary_arg = summary.to_str().unwrap().to_owned();
    let mut probe = Probe::new(&suite);
    let js = probe.subscribe(&topics::JOINT_STATES);
    let imu = probe.subscribe(&topics::IMU_DATA);
    let targets = probe.subscribe(&topics::JOINT_TARGETS);
    let efforts = probe.subscribe(&topics::JOINT_EFFORTS);
    let gait = probe.subscribe(&topics::GAIT_STATE);
    // Tick for tick: every tick waits for its own inputs up to the lockstep timeout.
    let pd_args = ["startup_mode:=walk", "stand_ramp_s:=0.3", "input_wait_s:=2.0", "use_sim_time:=true"];
    let hw_args = [&["duration_s:=3.0", "seed:=7", "fixed_base:=true"][..], &NOISY_LOCKSTEP].concat();
    let named = |component: &str, args: &[&str]| args.iter().map(|a| format!("{component}.{a}")).collect::<Vec<_>>();
    // iceoryx2's services are machine-wide: a link of this run's own.
    let link = format!("l04_test_{}_{test}", std::process::id()).replace('-', "_");
    match how {
        ChainAs::Separate => {
            suite.spawn_controllers(&ros_args(&pd_args));
        }
        ChainAs::Composed | ChainAs::SharedMemory => {
            let pd = named("pd", &pd_args);
            let pd: Vec<&str> = pd.iter().map(String::as_str).collect();
            let link_args: &[&str] = if how == ChainAs::SharedMemory { &["--hardware", "shm", "--shm-link", link.as_str()] } else { &[] };
            suite.spawn("chain", &[link_args, &ros_args(&pd)].concat());
        }
        ChainAs::InProcess => {}
    }
    // The observers discover the chain's publishers before fake_hw's first tick. In-process
    // those come up with fake_hw, which holds tick 0 until the probe subscribes to its
    // hw/motor_state, and the probe does so once it has discovered them (on a loaded machine
    // CI's probe once first heard the in-process chain at tick 2801, or not at all).
    let observed = [topics::JOINT_STATES.name, topics::IMU_DATA.name, topics::JOINT_TARGETS.name, topics::JOINT_EFFORTS.name, topics::GAIT_STATE.name];
    let discovered = |probe: &mut Probe, suite: &Suite| {
        if let Err(missing) = probe.await_publishers(&observed, Duration::from_secs(60)) {
            panic!("the probe discovered no publisher of {missing:?}\n{}", suite.logs());
        }
    };
    let mut _gate = None;
    match how {
        ChainAs::InProcess => {
            let params = [named("fake_hw", &hw_args), named("pd", &pd_args)].concat();
            let params: Vec<&str> = params.iter().map(String::as_str).collect();
            let wait = ["--wait-for-subscribers", "hw/motor_state=1", "--wait-timeout-s", "60"];
            suite.spawn("fake_hw", &[&["--chain", "--summary", summary_arg.as_str()][..], &wait, &ros_args(&params)].concat());
            discovered(&mut probe, &suite);
            _gate = Some(probe.subscribe(&topics::HW_MOTOR_STATE));
        }
        ChainAs::SharedMemory => {
            discovered(&mut probe, &suite);
            probe.spin_until(Duration::from_millis(500), |_| false);
            suite.spawn("fake_hw", &[&["--link", "shm", "--shm-link", link.as_str(), "--summary", summary_arg.as_str()][..], &ros_args(&hw_args)].concat());
        }
        ChainAs::Separate | ChainAs::Composed => {
            // And they match them: the chain's first messages come at tick 0.
            discovered(&mut probe, &suite);
            probe.spin_until(Duration::from_millis(500), |_| false);
            suite.spawn("fake_hw", &[&["--summary", summary_arg.as_str()][..], &ros_args(&hw_args)].concat());
        }
    }
    // Per topic: messages seen, and the tick of the first.
    let mut seen = [Seen::default(); 5];
    run_until_exit(&mut suite, &mut probe, "fake_hw", Duration::from_secs(120), |_| {
        for m in js.messages() {
            seen[0].add(&m.header.stamp);
        }
        for m in imu.messages() {
            seen[1].add(&m.header.stamp);
        }
        for m in targets.messages() {
            seen[2].add(&m.header.stamp);
        }
        for m in efforts.messages() {
            seen[3].add(&m.header.stamp);
        }
        for m in gait.messages() {
            seen[4].add(&m.header.stamp);
        }
    });
    (read_json(&summary), seen)
}

/// What a probe saw of one topic.
#[derive(Clone, Copy, Debug, Default)]
struct Seen {
    count: usize,
    first_tick: Option<u64>,
}

impl Seen {
    fn add(&mut self, stamp: &l04_msgs::builtin_interfaces::Time) {
        self.count += 1;
        self.first_tick.get_or_insert(l04_ros::tick_slot(stamp, 1000));
    }

    /// Nothing lost from the first message on, at `every` ticks per message over `ticks`.
    fn complete(&self, ticks: u64, every: u64) -> bool {
        let first = self.first_tick.unwrap_or(ticks);
        self.count as u64 + 2 >= (ticks - first.min(ticks)) / every
    }
}

#[test]
fn the_composed_chain_walks_tick_for_tick_like_the_separate_processes() {
    let _serial = serial();
    let (separate, seen_separate) = hanging_walk_run("walk-separate", ChainAs::Separate);
    let (composed, seen_composed) = hanging_walk_run("walk-composed", ChainAs::Composed);
    let (in_process, seen_in_process) = hanging_walk_run("walk-in-process", ChainAs::InProcess);
    let (shm, seen_shm) = hanging_walk_run("walk-shm", ChainAs::SharedMemory);
    println!(
        "hanging walk 3 s: separate {} / composed {} / in-process {} / shared memory {}; seen (joint_states, imu/data, joint_targets, joint_efforts, gait/state): {seen_separate:?} / {seen_composed:?} / {seen_in_process:?} / {seen_shm:?}",
        separate["state_hash"], composed["state_hash"], in_process["state_hash"], shm["state_hash"]
    );
    for run in [&composed, &in_process, &shm] {
        assert_eq!(run["counters"]["missed_deadlines"], 0);
    }
    assert_eq!(separate["state_hash"], composed["state_hash"], "the in-process handoff changed what the robot did");
    assert_eq!(separate["state_hash"], in_process["state_hash"], "the in-process hardware changed what the robot did");
    assert_eq!(separate["state_hash"], shm["state_hash"], "the shared-memory link changed what the robot did");
    // With the hardware in the loop's thread nothing on the way from state to command
    // allocates, and the observers' copies go out from the offload worker's pool.
    let allocs = &in_process["chain"]["allocations_per_tick"];
    assert!(allocs["ticks"].as_u64().unwrap() > 1000, "{allocs}");
    assert_eq!(allocs["state_to_command"].as_f64(), Some(0.0), "{allocs}");
    // Observers see every canonical topic at full rate (40 Hz for gait/state): 3000 ticks,
    // lockstep, reliable QoS, the chain matched before the first tick. In-process the topics
    // go out too, but a lockstep sim at 5-25 kHz outruns a KeepLast(10) reader on a loaded
    // machine (a probe once got 108 of the last 1333 joint states): docs/deploy.md.
    // Over shared memory the lockstep sim runs at 5-7 kHz and outruns the readers the same
    // way (a fresh clone's Zenoh run lost 15 of 3000 joint efforts).
    for (i, (((s, c), p), m)) in seen_separate.iter().zip(&seen_composed).zip(&seen_in_process).zip(&seen_shm).enumerate() {
        let every = if i == 4 { 25 } else { 1 };
        let from_start = |x: &Seen| x.first_tick.is_some_and(|t| t < 2 * every);
        assert!(from_start(s) && from_start(c) && p.first_tick.is_some() && m.first_tick.is_some(), "topic {i}: first ticks {s:?} / {c:?} / {p:?} / {m:?}");
        assert!(s.complete(3000, every) && c.complete(3000, every), "topic {i}: separate {s:?}, composed {c:?}");
    }
}

/// The whole suite with the committed policy stepping in place for 3 s in lockstep; fake_hw's
/// summary and every node's log. `load`: two threads of this process spin all the while.
fn lockstep_walk_with_the_policy(test: &str, load: bool) -> (serde_json::Value, String) {
    let model = l04_tests::workspace_root().join("models/policy.onnx");
    let mut suite = Suite::new(test);
    let summary = suite.path("summary.json");
    let summary_arg = summary.to_str().unwrap().to_owned();
    suite.spawn_walking_controllers(&[], &model);
    // The policy's first action answers the first step only if it has matched gait by then.
    suite.wait_for_log("policy", &["policy up"], Duration::from_secs(30));
    std::thread::sleep(Duration::from_secs(2));
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let spinners: Vec<_> = (0..if load { 2 } else { 0 })
        .map(|_| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut x = 0u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            })
        })
        .collect();
    suite.spawn(
        "fake_hw",
        &[
            "--summary",
            &summary_arg,
            "--wait-for-subscribers",
            "hw/motor_state=1",
            "--wait-for-subscribers",
            "hw/imu=1",
            "--wait-for-subscribers",
            "/clock=1",
            "--ros-args",
            "-p",
            "duration_s:=4.0",
            "-p",
            "lockstep_timeout_s:=2.0",
        ],
    );
    let status = suite.wait("fake_hw", Duration::from_secs(180));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for s in spinners {
        s.join().unwrap();
    }
    assert!(status.is_some_and(|s| s.success()), "fake_hw failed or hung\n{}", suite.logs());
    assert_no_lockstep_fallback(&suite);
    (read_json(&summary), suite.logs())
}

#[test]
fn the_policy_is_part_of_lockstep_two_walks_end_in_the_same_state_even_under_load() {
    // The policy's actions are waited for like every other input, each node waiting less than
    // the one waiting for it (launch.rs): under load the run only slows down, no node takes
    // its fallback and the robot ends in the idle run's state, bit for bit.
    let _serial = serial();
    let (idle, idle_logs) = lockstep_walk_with_the_policy("policy-lockstep-idle", false);
    let (loaded, loaded_logs) = lockstep_walk_with_the_policy("policy-lockstep-loaded", true);
    println!("stepping in place with the policy, 3.3 s: idle {} / under load {}", idle["state_hash"], loaded["state_hash"]);
    for (summary, logs) in [(&idle, &idle_logs), (&loaded, &loaded_logs)] {
        assert_eq!(summary["counters"]["missed_deadlines"], 0, "{logs}");
        assert!(summary["base_position_m"][2].as_f64().unwrap() > 0.7, "fell\n{logs}");
    }
    assert_eq!(idle["state_hash"], loaded["state_hash"], "the load changed what the robot did");
}

#[test]
fn the_gateway_lets_the_network_steer_and_stop_the_robot_and_nothing_else() {
    use l04_msgs::geometry_msgs::Twist;
    let _serial = serial();
    let mut suite = Suite::new("gateway");
    // The network side: another domain, on loopback here (the robot's Wi-Fi address there).
    let remote_domain = suite.domain + 30;
    let remote_arg = format!("remote_domain_id:={remote_domain}");
    suite
        .spawn("fake_hw", &["--ros-args", "-p", "pacing:=realtime", "-p", "fixed_base:=true", "-p", "duration_s:=60.0"])
        .spawn_controllers(&[])
        .spawn("gateway", &["--ros-args", "-p", &remote_arg, "-p", "remote_interfaces:=[127.0.0.1]", "-p", "allow_walk:=false"]);
    let mut robot = Probe::new(&suite);
    let cmd_seen = robot.subscribe(&topics::CMD_VEL);
    let mut remote = Probe::on_dds_domain(remote_domain);
    let js = remote.subscribe(&topics::JOINT_STATES);
    let modes = remote.subscribe(&topics::MODE);
    let targets = remote.subscribe(&topics::JOINT_TARGETS);
    let hw_state = remote.subscribe(&topics::HW_MOTOR_STATE);
    let cmd = remote.shell.advertise(&topics::CMD_VEL).unwrap();

    // Telemetry: joint states at the telemetry rate, not 1 kHz.
    let mut stamps = Vec::new();
    assert!(
        remote.spin_until(Duration::from_secs(10), |_| {
            for m in js.messages() {
                stamps.push(m.header.stamp.as_secs_f64());
            }
            stamps.len() >= 100
        }),
        "{} joint states on the network side\n{}",
        stamps.len(),
        suite.logs()
    );
    let hz = rate_hz(&stamps);
    assert!((hz - 50.0).abs() < 2.0, "network-side joint_states at {hz:.1} Hz");
    // Every socket on loopback (the gateway's network side included: its remote_interfaces
    // here), so nothing sent to the robot's other addresses reaches a node (issue 25).
    let sockets = suite.bound_sockets();
    for process in ["fake_hw", "bridge", "gait", "pd", "gateway"] {
        assert!(sockets.iter().any(|s| s.process == process), "no socket of {process} found: {sockets:?}");
    }
    let open = l04_tests::launch::reachable_from_the_network(&sockets);
    assert!(open.is_empty(), "sockets bound beyond loopback: {open:?}");

    // Steering: a too-fast command arrives clamped to the remote limits.
    let mut fast = Twist::default();
    (fast.linear.x, fast.angular.z) = (1.0, -2.0);
    let mut seen: Vec<Twist> = Vec::new();
    let got = robot.spin_until(Duration::from_secs(5), |_| {
        let _ = cmd.publish(fast);
        drain(&cmd_seen, &mut seen);
        !seen.is_empty()
    });
    assert!(got, "no remote cmd_vel reached the robot\n{}", suite.logs());
    assert_eq!((seen[0].linear.x, seen[0].linear.y, seen[0].angular.z), (0.3, 0.0, -0.5));
    // A non-finite command never reaches the robot.
    let mut nan = Twist::default();
    nan.linear.x = f64::NAN;
    for _ in 0..5 {
        let _ = cmd.publish(nan);
    }
    robot.spin_until(Duration::from_millis(500), |_| {
        drain(&cmd_seen, &mut seen);
        false
    });
    assert!(seen.iter().all(|t| t.linear.x.is_finite()), "a NaN command was forwarded");

    // Stopping: e-stop and damp answer through the gateway; walk is not offered.
    let r = remote.trigger("/l04/estop", Duration::from_secs(5)).expect("remote e-stop answered");
    assert!(r.success, "{}", r.message);
    let mut mode_msgs = Vec::new();
    assert!(wait_for_mode(&mut remote, &modes, &mut mode_msgs, ControlMode::ESTOP, Duration::from_secs(3)), "{mode_msgs:?}");
    assert!(remote.trigger("/l04/damp", Duration::from_secs(5)).is_some_and(|r| r.success));
    assert!(remote.trigger("/l04/walk", Duration::from_millis(1500)).is_none(), "walk is not allowed from the network");

    // Nothing of the 1 kHz loop crossed.
    assert!(matches!(targets.take(), Ok(None)) && matches!(hw_state.take(), Ok(None)), "internal topics reached the network side");
    println!(
        "gateway: joint_states {hz:.1} Hz on the network side, cmd_vel (1.0, -2.0) -> (0.3, -0.5), e-stop and damp answered, walk refused, no internal topic"
    );
}

#[test]
fn the_training_env_steps_the_robot_exactly_as_the_deployed_suite_does() {
    // The trainer's env (crates/l04_train) against fake_hw + bridge + gait + pd over DDS,
    // lockstep, from the same start, walking with a zero residual for 0.801 s: the same
    // simulator state, bit for bit. The policy learns on exactly what the robot runs.
    let _serial = serial();
    let mut suite = Suite::new("env-vs-suite");
    let summary = suite.path("summary.json");
    let summary_arg = summary.to_str().unwrap().to_owned();
    suite.spawn("fake_hw", &["--summary", &summary_arg, "--ros-args", "-p", "duration_s:=0.801", "-p", "lockstep_timeout_s:=2.0"]).spawn_controllers(
        &ros_args(&[
            "startup_mode:=walk",
            "stand_ramp_s:=0.0",
            "startup_delay_s:=0.0",
            "use_sim_time:=true",
            // Bit for bit needs every tick's own inputs: wait up to the lockstep timeout for them
            // (with 50 ms a cold CI's Zenoh rerun once diverged; pd logs each fallback).
            "input_wait_s:=2.0",
        ]),
    );
    let status = suite.wait("fake_hw", Duration::from_secs(120)).unwrap_or_else(|| panic!("fake_hw hung\n{}", suite.logs()));
    assert!(status.success(), "{}", suite.logs());
    assert_no_lockstep_fallback(&suite);
    let deployed = read_json(&summary);
    assert_eq!(deployed["counters"]["missed_deadlines"], 0);
    // The same with the simulator in the chain's thread (`fake_hw --chain`, no DDS to the drivers).
    let mut in_process = Suite::new("env-vs-in-process");
    let in_process_summary = in_process.path("summary.json");
    let in_process_arg = in_process_summary.to_str().unwrap().to_owned();
    let in_process_params = ["fake_hw.duration_s:=0.801", "pd.startup_mode:=walk", "pd.stand_ramp_s:=0.0", "pd.startup_delay_s:=0.0", "pd.use_sim_time:=true"];
    in_process.spawn("fake_hw", &[&["--chain", "--summary", in_process_arg.as_str()][..], &ros_args(&in_process_params)].concat());
    let status = in_process.wait("fake_hw", Duration::from_secs(120)).unwrap_or_else(|| panic!("fake_hw --chain hung\n{}", in_process.logs()));
    assert!(status.success(), "{}", in_process.logs());
    assert_no_lockstep_fallback(&in_process);
    let in_process = read_json(&in_process_summary);
    assert_eq!(in_process["counters"]["missed_deadlines"], 0);

    let root = l04_tests::workspace_root();
    let mut env = l04_train::env::L04Env::new(&root.join("params"), &root.join("models/l04.xml")).unwrap();
    env.reset(0, [0.0; 3]).unwrap();
    // A policy step at tick 800 leaves 801 simulator steps behind it, as fake_hw's 0.801 s.
    while env.tick() < 801 {
        let (_, done) = env.step(&[0.0; 6]).unwrap();
        assert!(done.is_none(), "the env ended its episode at tick {}", env.tick());
    }
    assert_eq!(env.tick(), 801);
    let trained_on = format!("{:016x}", env.state_hash());
    println!("state after 801 ticks: deployed suite {} / in-process {} / training env {trained_on}", deployed["state_hash"], in_process["state_hash"]);
    assert_eq!(deployed["state_hash"].as_str(), Some(trained_on.as_str()), "the training env and the deployed suite diverged\n{}", suite.logs());
    assert_eq!(in_process["state_hash"].as_str(), Some(trained_on.as_str()), "the training env and the in-process chain diverged");
}

// ---- The committed policy walking (issue 7): the full chain over DDS, lockstep, on fake_hw.

/// What one walk with `models/policy.onnx` looked like, from fake_hw's ground truth.
struct Walk {
    /// `sim/odom` from the moment pd entered walk plus `settle_s`, for `seconds`.
    odom: Vec<Odometry>,
    /// pd left walk (its fall detector) before the end.
    fell: bool,
    logs: String,
}

/// Yaw of an odometry pose (rad).
fn yaw(o: &Odometry) -> f64 {
    let q = &o.pose.pose.orientation;
    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
}

impl Walk {
    fn span_s(&self) -> f64 {
        self.odom.last().unwrap().header.stamp.as_secs_f64() - self.odom[0].header.stamp.as_secs_f64()
    }

    /// Mean velocity in the heading frame (forward, left: m/s) and mean yaw rate (rad/s) over
    /// the window, and the standard deviation of the yaw rate's 1 s means.
    fn mean_velocity_and_heading_std(&self) -> ([f64; 3], f64) {
        let (mut v, mut yaw_total) = ([0.0; 2], 0.0);
        let mut per_second: Vec<f64> = Vec::new();
        let t0 = self.odom[0].header.stamp.as_secs_f64();
        for w in self.odom.windows(2) {
            let (a, b) = (&w[0].pose.pose.position, &w[1].pose.pose.position);
            let (s, c) = yaw(&w[0]).sin_cos();
            v[0] += (b.x - a.x) * c + (b.y - a.y) * s;
            v[1] += -(b.x - a.x) * s + (b.y - a.y) * c;
            let dyaw = (yaw(&w[1]) - yaw(&w[0]) + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            yaw_total += dyaw;
            let second = (w[1].header.stamp.as_secs_f64() - t0).floor() as usize;
            if per_second.len() <= second {
                per_second.resize(second + 1, 0.0);
            }
            per_second[second] += dyaw;
        }
        let span = self.span_s();
        let whole = &per_second[..(span.floor() as usize).min(per_second.len())];
        let mean = whole.iter().sum::<f64>() / whole.len().max(1) as f64;
        let std = (whole.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (whole.len().max(2) - 1) as f64).sqrt();
        ([v[0] / span, v[1] / span, yaw_total / span], std)
    }

    /// Horizontal distance between the window's first and last base position (m).
    fn drift_m(&self) -> f64 {
        let (a, b) = (&self.odom[0].pose.pose.position, &self.odom.last().unwrap().pose.pose.position);
        (b.x - a.x).hypot(b.y - a.y)
    }
}

/// Starts the whole suite (fake_hw, bridge, gait, policy with the committed model, pd
/// starting into walk), publishes `command` on /cmd_vel at 10 Hz as `ros2 topic pub -r 10`
/// would, and keeps the ground truth of `seconds` of walking after `settle_s`.
fn walk_with_the_committed_policy(test: &str, command: [f64; 3], settle_s: f64, seconds: f64, fake_hw_extra: &[&str]) -> Walk {
    let model = l04_tests::workspace_root().join("models/policy.onnx");
    assert!(model.exists(), "{} is the suite's default policy", model.display());
    let mut suite = Suite::new(test);
    // pd: 0.2 s damping, 0.5 s stand ramp, then walk; fake_hw runs a little past the window.
    let walk_start_s = 0.7;
    let duration_arg = format!("duration_s:={}", walk_start_s + settle_s + seconds + 0.5);
    let mut fake_hw_args = vec!["--ros-args", "-p", &duration_arg, "-p", "lockstep_timeout_s:=2.0"];
    fake_hw_args.extend_from_slice(fake_hw_extra);
    suite.spawn("fake_hw", &fake_hw_args).spawn_walking_controllers(&[], &model);
    let mut probe = Probe::new(&suite);
    let odom_sub = probe.subscribe(&topics::SIM_ODOM);
    let mode_sub = probe.subscribe(&topics::MODE);
    let cmd_pub = probe.shell.advertise(&topics::CMD_VEL).unwrap();
    let twist = l04_msgs::geometry_msgs::Twist {
        linear: l04_msgs::geometry_msgs::Vector3 { x: command[0], y: command[1], z: 0.0 },
        angular: l04_msgs::geometry_msgs::Vector3 { x: 0.0, y: 0.0, z: command[2] },
    };
    let (mut odom, mut modes) = (Vec::new(), Vec::new());
    let mut last_sent = std::time::Instant::now() - Duration::from_secs(1);
    run_until_exit(&mut suite, &mut probe, "fake_hw", Duration::from_secs(300), |_| {
        drain(&odom_sub, &mut odom);
        drain(&mode_sub, &mut modes);
        if last_sent.elapsed() > Duration::from_millis(100) {
            let _ = cmd_pub.publish(twist);
            last_sent = std::time::Instant::now();
        }
    });
    let logs = suite.logs();
    assert!(suite.log("policy").contains("contract matches params/"), "{logs}");
    let walk = modes.iter().find(|m| m.mode == ControlMode::WALK).unwrap_or_else(|| panic!("never walked: {modes:?}\n{logs}"));
    let fell = modes.iter().any(|m| m.tick > walk.tick && m.mode != ControlMode::WALK);
    let from = walk.header.stamp.as_secs_f64() + settle_s;
    let odom: Vec<Odometry> = odom.into_iter().filter(|o| (from..=from + seconds).contains(&o.header.stamp.as_secs_f64())).collect();
    assert!(fell || odom.len() as f64 >= 0.99 * 100.0 * seconds, "{} ground-truth samples for {seconds} s\n{logs}", odom.len());
    Walk { odom, fell, logs }
}

/// Walks `command` with the committed policy over DDS for 20 s after a 3 s settle: the
/// suite carries the command to the robot, which stays up and moves the asked axis the
/// asked way by at least a third of what was asked (a sign, a scale or a dropped command
/// breaks that). How closely it tracks is the policy's figure, not the suite's: the
/// benchmark judges it by the policy issue's bands (printed here, docs/status.md).
fn assert_walks(test: &str, command: [f64; 3]) {
    let walk = walk_with_the_committed_policy(test, command, 3.0, 20.0, &[]);
    let (mean_velocity, yaw_rate_1s_std) = if walk.fell { ([f64::NAN; 3], f64::NAN) } else { walk.mean_velocity_and_heading_std() };
    let e = l04_train::eval::Evaluation {
        command,
        walked_s: walk.span_s(),
        fell: walk.fell,
        mean_velocity,
        drift_m: walk.drift_m(),
        mean_action_change: 0.0,
        high_frequency_energy: 0.0,
        tracking_rms: Default::default(),
        yaw_rate_1s_std,
        yaw_swing_radps: f64::NAN,
        foot_clearance_m: f64::NAN,
        cost_of_transport: f64::NAN,
    };
    println!(
        "cmd {command:?}: vx {:+.3} vy {:+.3} wz {:+.3}, 1 s yaw-rate std {yaw_rate_1s_std:.3}, drift {:.2} m over {:.1} s",
        mean_velocity[0],
        mean_velocity[1],
        mean_velocity[2],
        e.drift_m,
        walk.span_s()
    );
    println!("against the policy issue's bands: {:?}", l04_train::benchmark::Bands::default().misses(&e));
    assert!(!walk.fell, "{command:?}: fell\n{}", walk.logs);
    for k in (0..3).filter(|&k| command[k] != 0.0) {
        assert!(mean_velocity[k] * command[k].signum() >= command[k].abs() / 3.0, "{command:?}: axis {k} moved {:+.3}\n{}", mean_velocity[k], walk.logs);
    }
}

#[test]
fn the_committed_policy_walks_forward_at_0_3_m_per_s() {
    let _serial = serial();
    assert_walks("walk-forward", [0.3, 0.0, 0.0]);
}

#[test]
fn the_committed_policy_turns_left_in_place_at_0_3_rad_per_s() {
    let _serial = serial();
    assert_walks("walk-turn-left", [0.0, 0.0, 0.3]);
}

#[test]
fn the_committed_policy_turns_right_in_place_at_0_3_rad_per_s() {
    let _serial = serial();
    assert_walks("walk-turn-right", [0.0, 0.0, -0.3]);
}

#[test]
fn the_committed_policy_walks_backward_at_0_3_m_per_s() {
    let _serial = serial();
    assert_walks("walk-backward", [-0.3, 0.0, 0.0]);
}

#[test]
fn the_committed_policy_turns_left_while_walking_at_0_3_m_per_s() {
    let _serial = serial();
    assert_walks("walk-forward-turn-left", [0.3, 0.0, 0.3]);
}

#[test]
fn the_committed_policy_steps_in_place_on_a_zero_command_and_survives_a_push() {
    let _serial = serial();
    // 20 s in place, then (same run) a 0.1 s lateral push of PUSH_N at 21 s, watched for 4 s.
    const PUSH_N: f64 = 60.0;
    let push = format!("pushes:=[{{time_s: 21.7, duration_s: 0.1, force_n: [0.0, {PUSH_N}, 0.0]}}]");
    let walk = walk_with_the_committed_policy("walk-in-place", [0.0; 3], 1.0, 24.0, &["-p", &push]);
    assert!(!walk.fell, "fell stepping in place or after the {PUSH_N} N push\n{}", walk.logs);
    let in_place = Walk {
        odom: walk.odom.iter().filter(|o| o.header.stamp.as_secs_f64() <= walk.odom[0].header.stamp.as_secs_f64() + 20.0).cloned().collect(),
        fell: false,
        logs: String::new(),
    };
    let drift = in_place.drift_m();
    let heights: Vec<f64> = walk.odom.iter().map(|o| o.pose.pose.position.z).collect();
    let lowest = heights.iter().copied().fold(f64::INFINITY, f64::min);
    println!("zero command: drift {drift:.3} m in {:.1} s; {PUSH_N} N lateral push for 0.1 s survived, lowest base {lowest:.3} m", in_place.span_s());
    // Well inside what a walk would cover (0.1 m/s: 2 m); the benchmark's band is the target.
    assert!(drift < 1.0, "drifted {drift} m in 20 s on a zero command");
}

/// The suite walking with the committed policy (pd starting into walk, fake_hw until
/// stopped), `command` on /cmd_vel at 10 Hz from `steer`, and a probe on /l04/mode,
/// gait/state and the ground truth.
struct Steered {
    suite: Suite,
    probe: Probe,
    modes_sub: Subscription<ControlMode>,
    gait_sub: Subscription<GaitState>,
    odom_sub: Subscription<Odometry>,
    cmd_pub: l04_ros::Publisher<Twist>,
    modes: Vec<ControlMode>,
    gait: Option<GaitState>,
    odom: Option<Odometry>,
    twist: Twist,
    last_sent: std::time::Instant,
    /// A process the test killed (not a failure when it is gone).
    killed: &'static str,
}

impl Steered {
    fn new(test: &str, command: [f64; 3]) -> Self {
        Self::with_fake_hw(test, command, &[])
    }

    /// [`new`](Self::new) with more of fake_hw's ROS arguments (e.g. its pushes).
    fn with_fake_hw(test: &str, command: [f64; 3], fake_hw_extra: &[&str]) -> Self {
        let model = l04_tests::workspace_root().join("models/policy.onnx");
        // DDS only: the stop is middleware-independent logic in pd, gait and policy, and the
        // Zenoh rerun of the suite walks forward with the policy (CI time).
        let mut suite = Suite::on(test, Middleware::Dds);
        let summary = suite.path("summary.json").to_str().unwrap().to_owned();
        let mut fake_hw_args = vec!["--summary", &summary, "--ros-args", "-p", "lockstep_timeout_s:=2.0"];
        fake_hw_args.extend_from_slice(fake_hw_extra);
        suite.spawn("fake_hw", &fake_hw_args).spawn_walking_controllers(&[], &model);
        let mut probe = Probe::new(&suite);
        let modes_sub = probe.subscribe(&topics::MODE);
        let gait_sub = probe.subscribe(&topics::GAIT_STATE);
        let odom_sub = probe.subscribe(&topics::SIM_ODOM);
        let cmd_pub = probe.shell.advertise(&topics::CMD_VEL).unwrap();
        let mut steered = Self {
            suite,
            probe,
            modes_sub,
            gait_sub,
            odom_sub,
            cmd_pub,
            modes: Vec::new(),
            gait: None,
            odom: None,
            twist: Twist::default(),
            last_sent: std::time::Instant::now(),
            killed: "",
        };
        steered.steer(command);
        steered
    }

    /// `/cmd_vel` from now on (sent at once, then at 10 Hz).
    fn steer(&mut self, command: [f64; 3]) {
        self.twist = Twist {
            linear: l04_msgs::geometry_msgs::Vector3 { x: command[0], y: command[1], z: 0.0 },
            angular: l04_msgs::geometry_msgs::Vector3 { x: 0.0, y: 0.0, z: command[2] },
        };
        self.last_sent = std::time::Instant::now() - Duration::from_secs(1);
    }

    /// Spins until `seconds` of hardware time have passed since now (panics after `timeout`
    /// of wall time).
    fn hold(&mut self, what: &str, seconds: f64, timeout: Duration) {
        let since = self.now_s();
        self.until(what, timeout, |_, g| g.is_some_and(|g| g.header.stamp.as_secs_f64() - since >= seconds));
    }

    /// The base's ground-truth position (x, y: m) and heading (rad).
    fn pose(&self) -> (f64, f64, f64) {
        let o = self.odom.as_ref().expect("ground truth on sim/odom");
        (o.pose.pose.position.x, o.pose.pose.position.y, yaw(o))
    }

    /// Spins (steering at 10 Hz) until `done` holds for the mode and the latest gait state,
    /// or panics after `timeout` of wall time.
    fn until(&mut self, what: &str, timeout: Duration, mut done: impl FnMut(&[ControlMode], Option<&GaitState>) -> bool) {
        let Self { suite, probe, modes_sub, gait_sub, odom_sub, cmd_pub, modes, gait, odom, twist, last_sent, killed } = self;
        let ok = probe.spin_until(timeout, |_| {
            drain(modes_sub, modes);
            for g in gait_sub.messages() {
                *gait = Some(g);
            }
            if let Some(o) = odom_sub.messages().last() {
                *odom = Some(o);
            }
            if last_sent.elapsed() > Duration::from_millis(100) {
                let _ = cmd_pub.publish(*twist);
                *last_sent = std::time::Instant::now();
            }
            done(modes, gait.as_ref())
        });
        suite.assert_alive(killed);
        assert!(ok, "{what}: not within {timeout:?}; modes {:?}\n{}", modes.iter().map(|m| (m.mode, m.reason.clone())).collect::<Vec<_>>(), suite.logs());
    }

    fn mode(&self) -> Option<u8> {
        self.modes.last().map(|m| m.mode)
    }

    /// The latest gait state's stamp (hardware time, s).
    fn now_s(&self) -> f64 {
        self.gait.as_ref().map_or(0.0, |g| g.header.stamp.as_secs_f64())
    }

    /// No fall: every mode after the first walk is walk, stopping or stand.
    fn assert_never_fell(&self) {
        let first_walk = self.modes.iter().position(|m| m.mode == ControlMode::WALK).expect("walked");
        // A fall is a fault (tilt, or the watchdogs): pd damps.
        let bad: Vec<_> = self.modes[first_walk..]
            .iter()
            .filter(|m| ![ControlMode::WALK, ControlMode::STOPPING, ControlMode::STAND, ControlMode::CATCH].contains(&m.mode))
            .collect();
        assert!(bad.is_empty(), "{bad:?}\n{}", self.suite.logs());
    }
}

/// `/l04/stand` (as `ros2 service call` sends it) while walking `command`, at 8 phases of
/// the gait cycle, each followed by `/l04/walk`: pd stops (the command winds down, gait
/// stands at double support), then ramps to the stand; no fall.
fn assert_stops_at_every_phase(test: &str, command: [f64; 3]) {
    let mut s = Steered::new(test, command);
    let mut phases = Vec::new();
    for bin in 0..8 {
        s.until("walking", Duration::from_secs(60), |m, g| {
            m.last().is_some_and(|m| m.mode == ControlMode::WALK) && g.is_some_and(|g| g.mode == GaitState::STEPPING)
        });
        let walking_since = s.now_s();
        let in_bin = |g: &GaitState| (g.phase * 8.0).floor() as usize == bin;
        s.until("a walk of 2.5 s, at the phase bin", Duration::from_secs(60), |_, g| {
            g.is_some_and(|g| g.header.stamp.as_secs_f64() - walking_since >= 2.5 && in_bin(g))
        });
        phases.push(s.gait.as_ref().unwrap().phase);
        let r = s.probe.trigger("l04/stand", Duration::from_secs(5)).expect("/l04/stand answered");
        assert!(r.success && r.message == "mode: stopping", "{r:?}");
        s.until("stopping then standing", Duration::from_secs(60), |m, _| m.last().is_some_and(|m| m.mode == ControlMode::STAND));
        let stood = s.modes.last().unwrap().clone();
        assert!(stood.reason.contains("the gait stands"), "the stop timed out: {stood:?}");
        s.hold("standing 1.5 s", 1.5, Duration::from_secs(60));
        s.assert_never_fell();
        let r = s.probe.trigger("l04/walk", Duration::from_secs(5)).expect("/l04/walk answered");
        assert!(r.success, "{r:?}");
    }
    s.assert_never_fell();
    let stops = s.modes.iter().filter(|m| m.mode == ControlMode::STOPPING).count();
    println!("{test}: 8 stops at phases {phases:.2?}: {stops} stopping → stand, no fall");
    assert_eq!(stops, 8);
}

#[test]
fn a_stand_while_stepping_in_place_stops_the_gait_and_stands_at_every_phase() {
    let _serial = serial();
    assert_stops_at_every_phase("stop-in-place", [0.0; 3]);
}

#[test]
fn a_stand_while_walking_forward_stops_the_gait_and_stands_at_every_phase() {
    let _serial = serial();
    assert_stops_at_every_phase("stop-walking", [0.3, 0.0, 0.0]);
}

/// Stood after a walk (`/l04/stand`), then pushed 60 N forward for 0.1 s (the benchmark's
/// push): the capture point leaves the feet, pd steps to catch it (CATCH: gait steps, the
/// policy at a zero command though /cmd_vel asks 0.3 m/s), stops and stands again; no fall,
/// and it does not walk on. With pd.yaml's `catch_step` off the robot falls forward here
/// (the stand's ankle strategy cannot hold it: docs/status.md).
#[test]
fn a_push_while_standing_is_caught_by_a_step_and_it_stands_again() {
    let _serial = serial();
    const PUSH_AT_S: f64 = 8.0;
    let push = format!("pushes:=[{{time_s: {PUSH_AT_S}, duration_s: 0.1, force_n: [60.0, 0.0, 0.0]}}]");
    let mut s = Steered::with_fake_hw("catch-standing", [0.0; 3], &["-p", &push]);
    s.until("walking", Duration::from_secs(60), |m, g| {
        m.last().is_some_and(|m| m.mode == ControlMode::WALK) && g.is_some_and(|g| g.mode == GaitState::STEPPING)
    });
    s.hold("stepping in place", 1.0, Duration::from_secs(60));
    let r = s.probe.trigger("l04/stand", Duration::from_secs(5)).expect("/l04/stand answered");
    assert!(r.success, "{r:?}");
    s.until("standing", Duration::from_secs(60), |m, _| m.last().is_some_and(|m| m.mode == ControlMode::STAND));
    let stood = s.modes.last().unwrap().header.stamp.as_secs_f64();
    assert!(stood < PUSH_AT_S - 1.0, "stood at {stood:.2} s, too late for the push at {PUSH_AT_S} s\n{}", s.suite.logs());
    // /cmd_vel asks to walk: a catch must not take it (only /l04/walk walks).
    s.steer([0.3, 0.0, 0.0]);
    s.until("6 s after the push", Duration::from_secs(120), |_, g| g.is_some_and(|g| g.header.stamp.as_secs_f64() > PUSH_AT_S + 6.0));
    s.assert_never_fell();
    let after: Vec<(u8, String)> = s.modes.iter().filter(|m| m.header.stamp.as_secs_f64() > stood).map(|m| (m.mode, m.reason.clone())).collect();
    assert!(after.len() == 3, "{after:?}\n{}", s.suite.logs());
    assert!(after[0].0 == ControlMode::CATCH && after[0].1.starts_with("pushed"), "{after:?}");
    assert!(after[1].0 == ControlMode::STOPPING && after[1].1.starts_with("caught"), "{after:?}");
    assert!(after[2].0 == ControlMode::STAND && after[2].1.contains("the gait stands"), "{after:?}");
    let caught_s = s.modes.iter().find(|m| m.mode == ControlMode::CATCH).unwrap().header.stamp.as_secs_f64() - PUSH_AT_S;
    assert!((0.0..1.0).contains(&caught_s), "caught {caught_s:.3} s after the push's start");
    println!("pushed 60 N standing: {} ({caught_s:.3} s after the push's start); stood again, no fall", after[0].1);
}

/// The command changes a user makes that toppled earlier policies (benchmark `steering`):
/// from stepping in place to full forward speed, then a reversal 0.3 → −0.3 m/s, through
/// the policy node's /cmd_vel clamp and ramp: no fall, and the start did move the robot
/// forward (the command reached it).
#[test]
fn the_committed_policy_survives_a_start_to_full_speed_and_a_reversal() {
    let _serial = serial();
    let mut s = Steered::new("steer-changes", [0.0; 3]);
    s.until("walking", Duration::from_secs(60), |m, g| {
        m.last().is_some_and(|m| m.mode == ControlMode::WALK) && g.is_some_and(|g| g.mode == GaitState::STEPPING)
    });
    s.hold("stepping in place", 3.0, Duration::from_secs(120));
    let (x0, y0, heading) = s.pose();
    s.steer([0.5, 0.0, 0.0]);
    const START_S: f64 = 6.0;
    s.hold("walking 0.5 m/s", START_S, Duration::from_secs(120));
    let (x1, y1, _) = s.pose();
    let forward_m = (x1 - x0) * heading.cos() + (y1 - y0) * heading.sin();
    s.assert_never_fell();
    s.steer([0.3, 0.0, 0.0]);
    s.hold("walking 0.3 m/s", 4.0, Duration::from_secs(120));
    s.steer([-0.3, 0.0, 0.0]);
    s.hold("reversed to -0.3 m/s", 6.0, Duration::from_secs(120));
    s.assert_never_fell();
    println!("0 -> 0.5 m/s: {forward_m:.2} m forward in {START_S} s; 0.3 -> -0.3 m/s: no fall");
    // A third of what 0.5 m/s covers after /cmd_vel's 1 m/s² ramp: a dropped or
    // mis-signed command fails this, a slower policy than today's does not.
    assert!(forward_m >= 0.5 * (START_S - 0.5) / 3.0, "moved {forward_m:.2} m forward in {START_S} s at 0.5 m/s asked\n{}", s.suite.logs());
}

/// The policy node killed: gait's standby copy of the policy answers the steps it no longer
/// does, pd stops (policy silent) as a stand does, gait steps on while the command winds
/// down and stands at double support, pd stands, the stand holds, and nothing walks again by
/// itself. (Without the standby, on the prior alone, 5–8 of 16 phases fell walking 0.3 m/s:
/// docs/status.md.)
fn assert_policy_loss_stands(name: &str, command: [f64; 3]) {
    let mut s = Steered::new(name, command);
    s.until("walking 3 s", Duration::from_secs(60), |m, g| {
        m.last().is_some_and(|m| m.mode == ControlMode::WALK) && g.is_some_and(|g| g.mode == GaitState::STEPPING && g.header.stamp.as_secs_f64() > 4.0)
    });
    s.probe.drain_diagnostics();
    let before = s.probe.diag.get("gait: loop").and_then(|g| g.get("standby_max_difference_m")).cloned().unwrap_or_default();
    s.suite.kill("policy");
    s.killed = "policy";
    s.until("standing after the policy died", Duration::from_secs(60), |m, _| m.last().is_some_and(|m| m.mode == ControlMode::STAND));
    let killed_at = s.modes.iter().rposition(|m| m.mode == ControlMode::WALK).expect("walked");
    let after: Vec<(u8, String)> = s.modes[killed_at + 1..].iter().map(|m| (m.mode, m.reason.clone())).collect();
    assert!(after[0].0 == ControlMode::STOPPING && after[0].1.contains("policy silent"), "{after:?}");
    assert!(after[1].0 == ControlMode::STAND && after[1].1.contains("the gait stands"), "the stop timed out: {after:?}");
    s.hold("3 s after the stand", 3.0, Duration::from_secs(60));
    s.assert_never_fell();
    assert!(!s.modes[killed_at + 1..].iter().any(|m| m.mode == ControlMode::WALK), "walked again by itself: {:?}", s.modes);
    s.probe.drain_diagnostics();
    let gait = s.probe.diag.get("gait: loop").unwrap_or_else(|| panic!("no diagnostics from gait: {:?}", s.probe.diag.keys()));
    let by_standby: u64 = gait.get("policy_actions_by_standby").and_then(|v| v.parse().ok()).unwrap_or_else(|| panic!("{gait:?}"));
    assert!(by_standby >= 1, "the standby answered no step after the kill: {gait:?}");
    println!(
        "policy killed ({name}): {} → stand, no fall; {by_standby} steps answered by gait's standby (before the kill it differed from the policy by {before} m)",
        after[0].1
    );
}

#[test]
fn losing_the_policy_in_place_the_standby_stops_the_gait_and_it_stands_and_nothing_walks_by_itself() {
    let _serial = serial();
    assert_policy_loss_stands("policy-loss-in-place", [0.0; 3]);
}

#[test]
fn losing_the_policy_walking_forward_the_standby_stops_the_gait_and_it_stands_and_nothing_walks_by_itself() {
    let _serial = serial();
    assert_policy_loss_stands("policy-loss-walking", [0.3, 0.0, 0.0]);
}

#[test]
fn malformed_cdr_on_the_control_topics_is_counted_per_topic_and_changes_nothing() {
    let _serial = serial();
    let mut s = Steered::new("malformed-cdr", [0.0; 3]);
    s.until("walking 2 s", Duration::from_secs(60), |m, g| {
        m.last().is_some_and(|m| m.mode == ControlMode::WALK) && g.is_some_and(|g| g.header.stamp.as_secs_f64() > 3.0)
    });
    // A raw writer on four control topics: a valid encapsulation header, then 3 bytes no
    // message of these types fits in.
    let raw = s.probe.shell.raw_endpoints().unwrap();
    let topics = [
        ("/joint_states", "sensor_msgs/msg/JointState", "pd"),
        ("/hw/motor_state", "l04_msgs/msg/MotorState", "bridge"),
        ("/cmd_vel", "geometry_msgs/msg/Twist", "policy"),
        ("/policy/action", "l04_msgs/msg/PolicyAction", "gait"),
    ];
    let writers: Vec<_> = topics.iter().map(|(t, ty, _)| raw.publisher(t, ty, &l04_ros::qos::control()).unwrap()).collect();
    let garbage = [0x00, 0x01, 0x00, 0x00, 0xde, 0xad, 0xbe];
    for _ in 0..20 {
        for w in &writers {
            let _ = w.publish(&garbage);
        }
        s.hold("50 ms", 0.05, Duration::from_secs(20));
    }
    // Diagnostics come once a second of hardware time: wait for two more rounds.
    s.hold("2 s more", 2.0, Duration::from_secs(30));
    s.probe.drain_diagnostics();
    for (topic, _, node) in topics {
        let status = s.probe.diag.get(&format!("{node}: loop")).unwrap_or_else(|| panic!("no diagnostics from {node}: {:?}", s.probe.diag.keys()));
        let key = format!("decode_errors {topic}");
        let count: u64 = status.get(&key).and_then(|v| v.parse().ok()).unwrap_or_else(|| panic!("{node} has no `{key}`: {status:?}"));
        assert!(count >= 1, "{node}: {key} = {count}");
        assert!(status["io_errors"].parse::<u64>().unwrap() >= count);
    }
    s.assert_never_fell();
    assert_eq!(s.mode(), Some(ControlMode::WALK), "a malformed sample is not a fault: {:?}", s.modes.last());
    assert!(s.suite.terminate("fake_hw", Duration::from_secs(10)).is_some_and(|st| st.success()), "{}", s.suite.logs());
    let summary = read_json(&s.suite.path("summary.json"));
    assert_eq!(summary["counters"]["malformed"], 0, "a motor command came of the garbage");
    println!("malformed CDR x20 on {:?}: counted by pd, bridge, policy, gait; still walking", topics.map(|t| t.0));
}
