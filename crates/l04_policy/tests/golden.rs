//! The Rust evaluator against onnxruntime on committed fixtures (written by
//! tools/export_policy.py, golden outputs by onnxruntime: tests/fixtures/make.sh).

use std::path::{Path, PathBuf};

use l04_policy::{Activation, Mlp, PolicyError};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

fn check_golden(model: &str) -> f32 {
    let mut mlp = Mlp::load(&fixture(&format!("{model}.onnx"))).unwrap_or_else(|e| panic!("{model}: {e}"));
    let worst = check_golden_with(model, &mut mlp);
    mlp.use_portable_kernel();
    worst.max(check_golden_with(model, &mut mlp))
}

fn check_golden_with(model: &str, mlp: &mut Mlp) -> f32 {
    let text = std::fs::read_to_string(fixture(&format!("{model}.golden.json"))).unwrap();
    let golden: serde_json::Value = serde_json::from_str(&text).unwrap();
    let rows = golden["observations"].as_array().unwrap();
    let mut worst = 0.0f32;
    let mut out = vec![0.0f32; mlp.output_size];
    for (obs, want) in rows.iter().zip(golden["actions"].as_array().unwrap()) {
        let obs: Vec<f32> = obs.as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
        mlp.run(&obs, &mut out).unwrap();
        for (got, want) in out.iter().zip(want.as_array().unwrap()) {
            worst = worst.max((got - want.as_f64().unwrap() as f32).abs());
        }
    }
    println!("{model}: {} rows, worst |rust − onnxruntime| = {worst:e} (fma kernel: {})", rows.len(), mlp.uses_fma());
    assert!(worst < 1e-5, "{model}: {worst}");
    worst
}

#[test]
fn every_activation_matches_onnxruntime() {
    for model in ["mlp_elu", "mlp_relu", "mlp_tanh", "mlp_leakyrelu"] {
        check_golden(model);
    }
}

#[test]
fn baked_normalisation_and_matmul_add_match_onnxruntime() {
    check_golden("mlp_norm_matmul");
    let mlp = Mlp::load(&fixture("mlp_norm_matmul.onnx")).unwrap();
    assert_eq!(mlp.widths, [10, 16, 16, 6], "Sub/Div folded into the first layer, Add into each MatMul");
    assert_eq!(mlp.activations, [Activation::Elu(0.5), Activation::Elu(0.5)]);
}

#[test]
fn shapes_names_and_layers_are_read_from_the_file() {
    let mlp = Mlp::load(&fixture("mlp_elu.onnx")).unwrap();
    assert_eq!((mlp.input_name.as_str(), mlp.input_size), ("obs", 10));
    assert_eq!((mlp.output_name.as_str(), mlp.output_size), ("actions", 6));
    assert_eq!(mlp.widths, [10, 16, 16, 6]);
    assert!(mlp.producer.starts_with("l04-export-policy"));
}

#[test]
fn wrong_sizes_at_run_time_are_errors() {
    let mut mlp = Mlp::load(&fixture("mlp_relu.onnx")).unwrap();
    let mut out = [0.0f32; 6];
    assert!(matches!(mlp.run(&[0.0; 9], &mut out), Err(PolicyError::InputLength { found: 9, expected: 10 })));
    assert!(matches!(mlp.run(&[0.0; 10], &mut [0.0; 5]), Err(PolicyError::OutputLength { found: 5, expected: 6 })));
}

#[test]
fn unsupported_operators_and_shapes_are_refused_clearly() {
    let err = Mlp::load(&fixture("unsupported_softmax.onnx")).unwrap_err();
    assert!(matches!(&err, PolicyError::Unsupported { op, .. } if op == "Softmax"), "{err}");
    assert!(err.to_string().contains("`Softmax` is not supported"), "{err}");
    let err = Mlp::load(&fixture("wrong_shape.onnx")).unwrap_err();
    assert!(matches!(&err, PolicyError::Shape { name, .. } if name == "obs"), "{err}");
    let err = Mlp::from_bytes(b"definitely not protobuf").unwrap_err();
    assert!(matches!(err, PolicyError::Decode(_) | PolicyError::NoGraph), "{err}");
}

#[test]
fn fast_exp_is_within_float_precision_of_exp() {
    let mut worst = 0.0f64;
    for i in 0..=200_000 {
        let x = -87.0 + 175.0 * i as f64 / 200_000.0;
        let got = f64::from(l04_policy::mlp::fast_exp(x as f32));
        let want = (x as f32 as f64).exp();
        worst = worst.max(((got - want) / want).abs());
    }
    println!("fast_exp worst relative error on [-87, 88]: {worst:e}");
    assert!(worst < 5e-7, "{worst}");
}
