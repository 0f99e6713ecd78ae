//! `l04-train --eval --randomize`: one seeded draw of train.yaml's randomisation per run, so a
//! robustness sweep (tools/robustness.sh) is reproducible and really varies the physics.

use std::path::PathBuf;

use l04_train::config::TrainConfig;
use l04_train::eval::evaluate;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn a_randomised_evaluation_is_its_seeds_and_differs_from_nominal() {
    let model = std::fs::read(root().join("models/policy.onnx")).unwrap();
    let full = TrainConfig::load(&root().join("params/train.yaml")).unwrap().randomization.at_level(1.0);
    let run = |seed, physics| evaluate(&root().join("params"), &root().join("models/l04.xml"), Some(&model), [0.0; 3], 3.0, seed, physics).unwrap();
    let (a, b, c) = (run(5, Some(&full)), run(5, Some(&full)), run(6, Some(&full)));
    // Compared as printed: a figure with no meaning here (cost of transport at zero speed)
    // is NaN, and NaN != NaN.
    assert_eq!(format!("{a:?}"), format!("{b:?}"), "same seed, different physics");
    assert_ne!(a, c, "the seed draws nothing");
    assert_ne!(a, run(5, None), "randomised = nominal");
}

#[test]
fn a_schedule_walks_each_command_in_turn_in_one_episode() {
    use l04_train::eval::{Segment, evaluate_schedule};
    let model = std::fs::read(root().join("models/policy.onnx")).unwrap();
    let schedule = [Segment { command: [0.0; 3], seconds: 3.0 }, Segment { command: [0.3, 0.0, 0.0], seconds: 4.0 }];
    let mut trace = Vec::new();
    let figures = evaluate_schedule(&root().join("params"), &root().join("models/l04.xml"), Some(&model), &schedule, 1, None, Some(&mut trace)).unwrap();
    assert_eq!(figures.len(), 2, "{figures:?}");
    // The trace is the steps the figures were made of: 40 Hz, per segment, same means.
    for (k, f) in figures.iter().enumerate() {
        let rows: Vec<_> = trace.iter().filter(|r| r.segment == k).collect();
        assert_eq!(rows.len(), (f.walked_s * 40.0).round() as usize, "segment {k}");
        let mean_wz = rows.iter().map(|r| r.state.yaw_rate_radps).sum::<f64>() / rows.len() as f64;
        assert!((mean_wz - f.mean_velocity[2]).abs() < 1e-12, "segment {k}: {mean_wz} against {}", f.mean_velocity[2]);
    }
    assert!(trace.windows(2).all(|w| w[1].time_s > w[0].time_s), "time runs on through the segments");
    let columns = l04_train::eval::TraceRow::CSV_HEADER.split(',').count();
    assert!(trace.iter().all(|r| r.csv().split(',').count() == columns));
    assert_eq!(figures.iter().map(|f| f.command).collect::<Vec<_>>(), [[0.0; 3], [0.3, 0.0, 0.0]]);
    assert!(figures.iter().all(|f| !f.fell && f.walked_s >= 3.0));
    // In place, then the second command (ramping in) walks forward.
    assert!(figures[0].mean_velocity[0].abs() < 0.03 && figures[1].mean_velocity[0] > 0.15, "{figures:?}");
}

#[test]
fn a_stand_at_any_phase_stepping_in_place_or_walking_stops_and_stands_without_a_fall() {
    use l04_train::eval::{StopCause, run_stop};
    let bytes = std::fs::read(root().join("models/policy.onnx")).unwrap();
    let mut mlp = l04_policy::Mlp::from_bytes(&bytes).unwrap();
    let mut env = l04_train::env::L04Env::new(&root().join("params"), &root().join("models/l04.xml")).unwrap();
    let period = env.params().gait.feedforward().period_s;
    let mut bins = std::collections::BTreeSet::new();
    for command in [[0.0; 3], [0.3, 0.0, 0.0]] {
        for k in 0..8 {
            let s = run_stop(&mut env, &mut mlp, command, StopCause::Stand, 3.0 + period * k as f64 / 8.0, 2.5, 1).unwrap();
            assert!(!s.fell, "{command:?}, stop {k}: {s:?}");
            assert!(s.stopped_after_s < 3.0, "{command:?}, stop {k}: the gait took {} s to stand", s.stopped_after_s);
            bins.insert((s.phase * 8.0).floor() as usize);
        }
    }
    assert!(bins.len() >= 8, "the stops covered the phase bins {bins:?}");
}

#[test]
fn a_push_caught_standing_ends_in_pd_s_stand_ramp_as_deployed() {
    use l04_train::env::{Standing, Termination};
    let bytes = std::fs::read(root().join("models/policy.onnx")).unwrap();
    let mut mlp = l04_policy::Mlp::from_bytes(&bytes).unwrap();
    let mut env = l04_train::env::L04Env::new(&root().join("params"), &root().join("models/l04.xml")).unwrap();
    // 60 N forward: the stance alone cannot hold it (docs/status.md), so pd steps.
    env.set_pushes(vec![l04_fake_hw::Push { time_s: 1.0, duration_s: 0.1, force_n: [60.0, 0.0, 0.0] }]);
    env.reset_standing(1).unwrap();
    while env.time_s() < 3.0 && env.tick_standing().unwrap() == Standing::Up {}
    assert_eq!(env.catches(), 1, "no catch by 3 s");
    let mut obs: Vec<f32> = env.catch_step().unwrap().iter().map(|&v| v as f32).collect();
    let mut out = [0.0f32; l04_math::ACTION_SIZE];
    let stood = loop {
        assert!(env.time_s() < 10.0, "still stepping at 10 s");
        mlp.run(&obs, &mut out).unwrap();
        match env.step(&out.map(f64::from)).unwrap().1 {
            Some(t) => break t,
            None => obs = env.observe().unwrap().iter().map(|&v| v as f32).collect(),
        }
    };
    assert_eq!(stood, Termination::Stood);
    // The episode started on the stand keyframe without a ramp; the stand after a catch
    // ramps from the stopped stance as pd.yaml says (without it pd caught again at once).
    let ramp_s = env.stand_ramp_remaining_s();
    assert!(ramp_s > 0.5, "stand ramp left after the catch: {ramp_s} s");
}
