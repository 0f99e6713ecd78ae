//! Sensor → torque latency of the node suite over DDS, as a bench binary that prints figures
//! (`cargo bench -p l04_tests --bench latency`; build the nodes first: cargo build --release).
//!
//! Runs fake_hw in real time (1 kHz, absolute deadlines) with bridge, gait and pd as separate
//! processes, standing, for 10 000 measured ticks after a warm-up, and prints fake_hw's own
//! measurement: from publishing tick k's motor state to receiving the motor command for tick k
//! (hw/motor_state → bridge → joint_states → pd → joint_efforts → bridge → hw/motor_command),
//! and the achieved tick rate. Goals (issue 3): p99 < 500 µs, 1000.0 Hz.
//! The second run is lockstep: the same chain as fast as it answers.

use std::time::Duration;

use l04_tests::launch::{Suite, read_json};

fn run(pacing: &str) -> serde_json::Value {
    let mut suite = Suite::new(&format!("latency-{pacing}"));
    let summary = suite.path("summary.json");
    let summary_arg = summary.to_str().unwrap().to_owned();
    let pacing_arg = format!("pacing:={pacing}");
    suite
        .spawn("bridge", &[])
        .spawn("gait", &[])
        .spawn("pd", &["--ros-args", "-p", "startup_mode:=stand", "-p", "use_sim_time:=true"])
        .spawn("fake_hw", &["--summary", &summary_arg, "--latency-warmup-ticks", "1000", "--ros-args", "-p", &pacing_arg, "-p", "duration_s:=11.0"]);
    let status = suite.wait("fake_hw", Duration::from_secs(120)).unwrap_or_else(|| panic!("fake_hw hung\n{}", suite.logs()));
    assert!(status.success(), "{}", suite.logs());
    read_json(&summary)
}

fn main() {
    // `cargo bench` passes --bench; `cargo test --benches` would pass nothing: run either way.
    for pacing in ["realtime", "lockstep"] {
        let s = run(pacing);
        let t = &s["timing"];
        println!(
            "{pacing:>8}: sensor→torque over DDS, {} ticks: p50 {} µs, p99 {} µs, max {} µs; achieved {:.1} Hz ({} missed real-time ticks, {} late commands, {} damped ticks)",
            t["latency_samples"], t["latency_p50_us"], t["latency_p99_us"], t["latency_max_us"], t["achieved_rate_hz"].as_f64().unwrap_or(0.0),
            t["realtime_missed_ticks"], s["counters"]["late"], s["counters"]["damped_ticks"]
        );
    }
}
