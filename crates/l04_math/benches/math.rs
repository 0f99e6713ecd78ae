//! Per-call cost of the math on the control path: FK, IK, and one 1 kHz gait tick
//! (feedforward + IK + filter). Geometry from the shipped params/ would need the params
//! crate; a fixed geometry of the same size keeps this bench dependency-free.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use l04_math::{
    Feedforward, FeedforwardParams, FilterKind, FirstSwing, Interval, LegGeometry, LegLimits, LowPass, LowPassDesign, SeededRng, Side, VirtualLegModel,
};

fn model() -> VirtualLegModel {
    VirtualLegModel::new(
        LegGeometry { com_to_o_m: 0.17, hip_a_m: 0.065, hip_b_m: 0.085, hip_c_m: 0.035, rod_spacing_m: 0.10 },
        LegLimits {
            hip_yaw_rad: Interval::symmetric(0.4),
            hip_roll_rad: Interval::symmetric(0.3),
            hip_pitch_rad: Interval::symmetric(0.7),
            rod_m: Interval::new(0.38, 0.70),
            leg_length_m: Interval::new(0.42, 0.66),
        },
    )
    .unwrap()
}

fn benches(c: &mut Criterion) {
    let m = model();
    let mut rng = SeededRng::new(7);
    let poses: Vec<_> = (0..1024).map(|_| m.sample_flat_foot_joints(&mut rng, 1e-4)).collect();
    let targets: Vec<_> = poses.iter().map(|j| m.forward_placement(j)).collect();

    let mut i = 0;
    c.bench_function("fk (both legs)", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(m.forward(black_box(&poses[i])))
        })
    });
    c.bench_function("ik (both legs, shared roll/yaw)", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(m.inverse(black_box(&targets[i])))
        })
    });

    let ff_params = FeedforwardParams {
        period_s: 0.6,
        double_support_fraction: 0.2,
        z_max_m: 0.835,
        z_min_m: 0.785,
        sway_m: 0.02,
        sway_lead_fraction: 0.0,
        x_m: 0.0,
        first_swing: FirstSwing::Left,
        apply_prior: true,
        stride_gain: 1.0,
        turn_gain: 3.0,
        turn_max_rad: 0.5,
        turn_fade_mps: 0.0,
        turn_settle_steps: 0,
    };
    let mut ff = Feedforward::new(ff_params).unwrap();
    ff.start(Side::Left);
    let design = LowPassDesign { kind: FilterKind::FirstOrder, cutoff_hz: 4.0, sample_period_s: 0.001 };
    let mut filter = LowPass::<8>::new(design, [0.0; 8]).unwrap();
    c.bench_function("gait tick: feedforward + ik + filter (8 joints)", |b| {
        b.iter(|| {
            let sample = ff.step(black_box(0.001));
            let ik = m.inverse(&sample.placement).unwrap();
            black_box(*filter.step(&ik.joints.to_array()))
        })
    });
}

criterion_group! {
    name = math;
    config = Criterion::default().sample_size(60).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(math);
