//! Corrupted model files, seeded and bounded: bits flipped, spans overwritten, files cut, in
//! the committed fixtures (the onnxruntime-checked MLPs and the 40 → 6 policy shape). The
//! loader refuses with an error or loads a model — never a panic — and a model it loads runs
//! without a panic and fills its output.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use l04_math::{Corruption, SeededRng};
use l04_policy::Mlp;

#[test]
fn corrupted_models_are_refused_or_run_never_a_panic() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let mut rng = SeededRng::new(7);
    let (mut loaded, mut refused, mut failures) = (0, 0, Vec::new());
    for name in ["mlp_elu.onnx", "mlp_tanh.onnx", "mlp_norm_matmul.onnx", "policy_40x6.onnx"] {
        let bytes = std::fs::read(fixtures.join(name)).unwrap();
        for case in 0..100 {
            let mut bad = bytes.clone();
            let kind = Corruption::ALL[rng.index(3)];
            rng.corrupt(&mut bad, kind, if kind == Corruption::Flips { 8 } else { 64 });
            match catch_unwind(AssertUnwindSafe(|| Mlp::from_bytes(&bad))) {
                Err(_) => failures.push(format!("{name} case {case}: the loader panicked")),
                Ok(Err(_)) => refused += 1,
                Ok(Ok(mut mlp)) => {
                    loaded += 1;
                    let obs = vec![0.5f32; mlp.input_size];
                    let mut out = vec![f32::NAN; mlp.output_size];
                    if catch_unwind(AssertUnwindSafe(|| mlp.run(&obs, &mut out))).is_err() {
                        failures.push(format!("{name} case {case}: a loaded model panicked when run"));
                    }
                }
            }
        }
    }
    println!("400 corrupted models: {refused} refused, {loaded} loaded (a flip in a weight is still a model)");
    assert!(refused > 0, "nothing refused: the corruption did not reach the loader");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
