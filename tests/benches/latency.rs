//! Sensor → torque latency of the 1 kHz chain, separate processes over DDS vs composed in
//! one process (`chain`) vs composed with the simulator in the chain's thread
//! (`fake_hw --chain`, the in-process hardware interface) vs composed with the simulator in
//! another process behind the shared-memory link (`chain --hardware shm`, `fake_hw --link
//! shm`, iceoryx2), as a bench binary that prints a table
//! (`cargo bench -p l04_tests --bench latency`; build the nodes first: cargo build --release).
//!
//! Each run stands the robot for 10 000 measured ticks after a 1000-tick warm-up and reads
//! two measurements from the processes' own `--summary` files:
//! - hw round trip (fake_hw): from publishing tick k's motor state to receiving the motor
//!   command for tick k. Separate: 4 DDS hops (hw → bridge → pd → bridge → hw); composed: 2;
//!   in-process: none (from reading tick k's state to writing its command, one thread);
//!   shared memory: 2 iceoryx2 samples, each with its wake-up event.
//! - state → command (bridge runtime, the same code in both modes): from taking tick k's
//!   motor state to handing its motor command to DDS. Separate: includes the two internal
//!   hops bridge → pd → bridge; composed: the in-process chain. For the composed chain also
//!   inputs → command: from the tick's state and IMU both in hand to the command sent.
//! - policy round trip (gait, the composed chains only): from the start of a policy step's
//!   tick in gait (its joint state in hand) to the policy's action for it applied, with the
//!   policy node (models/policy.onnx) stepping in place: observation, inference, two hops.
//!
//! Goals: separate p99 < 500 µs (issue 3), composed p99 state → command < 50 µs (issue 6);
//! in-process hw round trip p99 < 50 µs, state → command p99 < 20 µs with FIFO, 0 missed
//! real-time ticks (issue 23).
//!
//! Runs in real time (absolute 1 kHz deadlines), in lockstep (as fast as the chain answers),
//! and in real time with SCHED_FIFO + mlockall where the machine grants them; the separate
//! chain in real time also with the recorder writing every topic to a bag (issue 5: the
//! recorder must not slow the control loop).

use std::time::Duration;

use l04_tests::launch::{Suite, read_json};

#[derive(Clone, Copy, PartialEq)]
enum Chain {
    Separate,
    Composed,
    InProcess,
    SharedMemory,
}

struct Run {
    hw: serde_json::Value,
    bridge: serde_json::Value,
}

fn run(chain: Chain, pacing: &str, fifo: bool, record: bool, policy: bool) -> Run {
    let label = format!("latency-{pacing}-{}-{fifo}-{record}-{policy}", chain.name());
    let mut suite = Suite::new(&label);
    let model = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/policy.onnx");
    if policy {
        let model_arg = format!("model_file:={}", model.display());
        suite.spawn("policy", &["--ros-args", "-p", &model_arg, "-p", "input_wait_s:=0.0005"]);
    }
    if record {
        // Started first, as a user starts `ros2 bag record` before the robot.
        let bag = suite.path("bag");
        suite.spawn("recorder", &["-o", bag.to_str().unwrap()]);
    }
    let (hw_summary, bridge_summary) = (suite.path("hw.json"), suite.path("bridge.json"));
    let (hw_arg, bridge_arg) = (hw_summary.to_str().unwrap().to_owned(), bridge_summary.to_str().unwrap().to_owned());
    // The torque loop above the simulator's: fake_hw 70, the chain 80 (as params/robot_rt.yaml).
    let rt = |prefix: &str, prio: u8| -> Vec<String> {
        if fifo {
            vec!["-p".into(), format!("{prefix}realtime.fifo_priority:={prio}"), "-p".into(), format!("{prefix}realtime.lock_memory:=true")]
        } else {
            vec![]
        }
    };
    // Standing, or stepping in place with the policy (damping 0.2 s → stand 0.5 s → walk;
    // real-time waits below a tick, as sim.sh --realtime).
    let pd_args: Vec<String> = if policy {
        ["startup_mode:=walk", "startup_delay_s:=0.2", "stand_ramp_s:=0.5", "use_sim_time:=true", "policy_timeout_s:=0.2"].map(String::from).to_vec()
    } else {
        ["startup_mode:=stand", "use_sim_time:=true"].map(String::from).to_vec()
    };
    let gait_args: Vec<String> =
        if policy { vec!["expect_policy:=true".into(), "action_wait_s:=0.0009".into(), format!("standby_model_file:={}", model.display())] } else { vec![] };
    // `-p` for each, the component's name in front in the composed chains ("pd.", "gait.").
    let params = |prefix: &str, args: &[String]| -> Vec<String> { args.iter().flat_map(|a| ["-p".to_owned(), format!("{prefix}{a}")]).collect() };
    let composed = |shm: Option<&str>| -> Vec<String> {
        let mut args = vec!["--summary".to_owned(), bridge_arg.clone()];
        if let Some(link) = shm {
            args.extend(["--hardware".into(), "shm".into(), "--shm-link".into(), link.to_owned()]);
        }
        args.push("--ros-args".into());
        args.extend(params("pd.", &pd_args));
        args.extend(params("gait.", &gait_args));
        args.extend(rt("pd.", 80));
        args
    };
    // Each run its own shared-memory link (iceoryx2 services are machine-wide).
    let link = format!("l04_bench_{}_{}", std::process::id(), label.replace(|c: char| !c.is_ascii_alphanumeric(), "_"));
    let chain_name = match chain {
        Chain::Separate => {
            let mut pd = vec!["--ros-args".to_owned()];
            pd.extend(params("", &pd_args));
            pd.extend(rt("", 80));
            let mut bridge = vec!["--summary".to_owned(), bridge_arg.clone(), "--ros-args".into()];
            bridge.extend(rt("", 80));
            let mut gait = vec!["--ros-args".to_owned()];
            gait.extend(params("", &gait_args));
            gait.extend(rt("", 80));
            suite.spawn("bridge", &strs(&bridge)).spawn("gait", &strs(&gait)).spawn("pd", &strs(&pd));
            "bridge"
        }
        Chain::Composed => {
            suite.spawn("chain", &strs(&composed(None)));
            "chain"
        }
        Chain::SharedMemory => {
            suite.spawn("chain", &strs(&composed(Some(&link))));
            "chain"
        }
        Chain::InProcess => "fake_hw",
    };
    let mut hw = vec!["--summary".to_owned(), hw_arg, "--latency-warmup-ticks".into(), "1000".into()];
    // In-process the loop is the chain's: pd's realtime block, every parameter named.
    let hw_prefix = if chain == Chain::InProcess { "fake_hw." } else { "" };
    match chain {
        Chain::InProcess => hw.push("--chain".into()),
        Chain::SharedMemory => hw.extend(["--link".into(), "shm".into(), "--shm-link".into(), link]),
        Chain::Separate | Chain::Composed => {}
    }
    hw.push("--ros-args".into());
    hw.extend(["-p".into(), format!("{hw_prefix}pacing:={pacing}"), "-p".into(), format!("{hw_prefix}duration_s:=11.0")]);
    if chain == Chain::InProcess {
        hw.extend(params("pd.", &pd_args));
        hw.extend(params("gait.", &gait_args));
        hw.extend(rt("pd.", 80));
    } else {
        hw.extend(rt("", 70));
    }
    suite.spawn("fake_hw", &strs(&hw));
    let status = suite.wait("fake_hw", Duration::from_secs(120)).unwrap_or_else(|| panic!("fake_hw hung\n{}", suite.logs()));
    assert!(status.success(), "{}", suite.logs());
    if chain != Chain::InProcess {
        suite.terminate(chain_name, Duration::from_secs(5));
    }
    if record {
        suite.terminate("recorder", Duration::from_secs(5));
    }
    if policy {
        suite.terminate("policy", Duration::from_secs(5));
    }
    let fifo_refused = suite.log(chain_name).contains("SCHED_FIFO") && suite.log(chain_name).contains("refused");
    if fifo && fifo_refused {
        println!("  (this machine refused SCHED_FIFO: the FIFO rows ran at normal priority)");
    }
    let hw = read_json(&hw_summary);
    let bridge = if chain == Chain::InProcess { hw["chain"].clone() } else { read_json(&bridge_summary) };
    Run { hw, bridge }
}

impl Chain {
    fn name(self) -> &'static str {
        match self {
            Chain::Separate => "separate",
            Chain::Composed => "composed",
            Chain::InProcess => "in-process",
            Chain::SharedMemory => "shared memory",
        }
    }
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

fn figures(v: &serde_json::Value) -> String {
    format!("p50 {:>5} µs  p99 {:>5} µs  max {:>6} µs", v["p50_us"], v["p99_us"], v["max_us"])
}

fn main() {
    println!("sensor → torque, 10 000 ticks standing after 1000 warm-up (this machine: 2 cores, shared)");
    let runs = [("realtime", false, false), ("lockstep", false, false), ("realtime", true, false), ("realtime", false, true), ("realtime", true, true)];
    for (pacing, fifo, record) in runs {
        let chains: &[Chain] = if record {
            &[Chain::Separate, Chain::InProcess, Chain::SharedMemory]
        } else {
            &[Chain::Separate, Chain::Composed, Chain::InProcess, Chain::SharedMemory]
        };
        for &chain in chains {
            let r = run(chain, pacing, fifo, record, false);
            let t = &r.hw["timing"];
            let sched = if fifo { "FIFO" } else { "other" };
            let name = if record { format!("{} + recorder", chain.name()) } else { chain.name().to_owned() };
            println!(
                "{pacing:>8} {sched:>5} {name}: hw round trip {} | state → command {} | {:.1} Hz, {} missed real-time ticks, {} late commands",
                figures(&serde_json::json!({"p50_us": t["latency_p50_us"], "p99_us": t["latency_p99_us"], "max_us": t["latency_max_us"]})),
                figures(&r.bridge["state_to_command"]),
                t["achieved_rate_hz"].as_f64().unwrap_or(0.0),
                t["realtime_missed_ticks"],
                r.hw["counters"]["late"],
            );
            if chain != Chain::Separate {
                println!("{:>24} inputs → command {}", "", figures(&r.bridge["inputs_to_command"]));
            }
        }
    }
    println!("stepping in place with the policy (models/policy.onnx), real time, SCHED_FIFO:");
    for chain in [Chain::Composed, Chain::InProcess, Chain::SharedMemory] {
        let r = run(chain, "realtime", true, false, true);
        let t = &r.hw["timing"];
        println!(
            "{:>14}: policy round trip {} ({} steps) | hw round trip p99 {} µs | {} missed real-time ticks",
            chain.name(),
            figures(&r.bridge["policy_round_trip"]),
            r.bridge["policy_round_trip"]["samples"],
            t["latency_p99_us"],
            t["realtime_missed_ticks"],
        );
    }
}
