//! Malformed CDR, seeded and bounded: for every message type the suite exchanges, a real
//! encoding with bits flipped, spans overwritten, cut or extended, sequence lengths set huge,
//! and plain random bytes. Decoding returns a value or an error — never a panic, never an
//! allocation sized by a length field the bytes cannot hold.

use std::panic::{AssertUnwindSafe, catch_unwind};

use l04_math::{Corruption, SeededRng};
use l04_msgs::cdr::{deserialize, serialize};
use l04_msgs::{builtin_interfaces, diagnostic_msgs, geometry_msgs, l04_msgs as suite, nav_msgs, rosgraph_msgs, sensor_msgs, std_msgs, std_srvs};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// The common corruptions ([`SeededRng::corrupt`]), a 4-byte field (a sequence or string
/// length, most likely) set near u32::MAX, or plain random bytes behind a valid header.
fn corrupt(bytes: &[u8], rng: &mut SeededRng) -> Vec<u8> {
    let mut out = bytes.to_vec();
    match (rng.uniform() * 5.0) as u32 {
        0 => rng.corrupt(&mut out, Corruption::Flips, 8),
        1 => rng.corrupt(&mut out, Corruption::Garbage, 16),
        2 => rng.corrupt(&mut out, Corruption::Cut, 0),
        3 if out.len() >= 8 => {
            let i = 4 + 4 * rng.index((out.len() - 4) / 4);
            let end = (i + 4).min(out.len());
            out[i..end].iter_mut().for_each(|b| *b = 0xff);
        }
        _ => {
            out = vec![0x00, 0x01, 0x00, 0x00];
            out.extend((0..(rng.uniform() * 64.0) as usize).map(|_| (rng.uniform() * 256.0) as u8));
        }
    }
    out
}

fn fuzz<T: Serialize + DeserializeOwned>(name: &str, value: T, rng: &mut SeededRng, failures: &mut Vec<String>) -> (usize, usize) {
    let bytes = serialize(&value).unwrap();
    assert!(deserialize::<T>(&bytes).is_ok(), "{name}: the valid encoding does not decode");
    let (mut decoded, mut refused) = (0, 0);
    for case in 0..300 {
        let bad = corrupt(&bytes, rng);
        match catch_unwind(AssertUnwindSafe(|| deserialize::<T>(&bad).is_ok())) {
            Err(_) => failures.push(format!("{name} case {case}: decoding panicked on {bad:02x?}")),
            Ok(true) => decoded += 1,
            Ok(false) => refused += 1,
        }
    }
    (decoded, refused)
}

#[test]
fn malformed_cdr_of_every_message_type_decodes_or_is_refused_never_a_panic() {
    let mut rng = SeededRng::new(11);
    let mut failures = Vec::new();
    let header = || std_msgs::Header { stamp: builtin_interfaces::Time { sec: 12, nanosec: 345 }, frame_id: "base".into() };
    let names = |n: usize| (0..n).map(|i| format!("joint_{i}")).collect::<Vec<_>>();
    let mut tally = Vec::new();
    macro_rules! each {
        ($($name:literal => $value:expr),* $(,)?) => {
            $( tally.push(($name, fuzz($name, $value, &mut rng, &mut failures))); )*
        };
    }
    each! {
        "sensor_msgs/JointState" => sensor_msgs::JointState { header: header(), name: names(16), position: vec![0.1; 16], velocity: vec![0.2; 16], effort: vec![0.3; 16] },
        "sensor_msgs/Imu" => sensor_msgs::Imu { header: header(), ..Default::default() },
        "geometry_msgs/Twist" => geometry_msgs::Twist::default(),
        "nav_msgs/Odometry" => nav_msgs::Odometry { header: header(), child_frame_id: "base".into(), ..Default::default() },
        "rosgraph_msgs/Clock" => rosgraph_msgs::Clock::default(),
        "diagnostic_msgs/DiagnosticArray" => diagnostic_msgs::DiagnosticArray {
            header: header(),
            status: vec![diagnostic_msgs::DiagnosticStatus { name: "pd".into(), message: "ok".into(), values: vec![diagnostic_msgs::KeyValue { key: "ticks".into(), value: "1".into() }], ..Default::default() }],
        },
        "l04_msgs/MotorState" => suite::MotorState { header: header(), ..Default::default() },
        "l04_msgs/MotorCommand" => suite::MotorCommand { header: header(), ..Default::default() },
        "l04_msgs/JointTargets" => suite::JointTargets { header: header(), position: vec![0.5; 16], ..Default::default() },
        "l04_msgs/GaitState" => suite::GaitState { header: header(), feedforward_joints: vec![0.1; 8], ..Default::default() },
        "l04_msgs/JointEfforts" => suite::JointEfforts { header: header(), ..Default::default() },
        "l04_msgs/ControlMode" => suite::ControlMode { header: header(), reason: "walk requested".into(), ..Default::default() },
        "l04_msgs/PolicyAction" => suite::PolicyAction { header: header(), ..Default::default() },
        "std_srvs/Trigger_Response" => std_srvs::TriggerResponse { success: true, message: "standing".into() },
    }
    for (name, (decoded, refused)) in &tally {
        println!("{name}: {refused} refused, {decoded} decoded of 300");
    }
    assert!(tally.iter().all(|(_, (_, refused))| *refused > 0), "a type refused nothing: the corruption did not reach the decoder");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
