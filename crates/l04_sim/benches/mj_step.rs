//! One `mj_step` of the L04 model standing under PD (the fake hardware's per-tick cost).

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use l04_math::TargetClamp;
use l04_sim::L04Sim;

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let params = l04_params::Params::load(&root.join("params")).unwrap();
    let mut sim = L04Sim::load(&root.join("models/l04.xml"), &params.robot).unwrap();
    let pd = params.robot.joint_pd(TargetClamp::PositionOnly);
    let target = params.robot.default_positions();
    // Settle onto the floor first so contacts are active, as in a real run.
    for _ in 0..1000 {
        sim.step_pd(&pd, &target).unwrap();
    }
    c.bench_function("mj_step (L04 standing under PD, 4 contacts)", |b| b.iter(|| sim.step_pd(&pd, black_box(&target)).unwrap()));
}

criterion_group! {
    name = sim;
    config = Criterion::default().sample_size(60).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(sim);
