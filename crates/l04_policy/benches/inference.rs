//! Inference latency of exported MLPs, printed as median and p99 over 20 000 single-observation
//! runs per model (a bench binary, not criterion: the figures are compared with onnxruntime's
//! from tools/bench_policy.py on the same files, in the same run of tools/bench_policy.sh).
//!
//! `L04_POLICY_MODELS=dir cargo bench -p l04_policy --bench inference` (every *.onnx in dir);
//! without the variable it times the committed test fixtures.

use std::path::PathBuf;
use std::time::Instant;

use l04_policy::Mlp;

fn stats(mut d: Vec<f64>) -> (f64, f64) {
    d.sort_by(f64::total_cmp);
    (d[d.len() / 2], d[d.len() * 99 / 100])
}

fn main() {
    let dir = std::env::var_os("L04_POLICY_MODELS").map(PathBuf::from).unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures"));
    let mut models: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "onnx"))
        .collect();
    models.sort();
    for path in models {
        let Ok(mut mlp) = Mlp::load(&path) else { continue };
        for portable in [false, true] {
            if portable {
                mlp.use_portable_kernel();
            }
            let obs: Vec<f32> = (0..mlp.input_size).map(|i| ((i * 37 % 11) as f32 - 5.0) * 0.2).collect();
            let mut out = vec![0.0f32; mlp.output_size];
            for _ in 0..2000 {
                mlp.run(&obs, &mut out).unwrap();
            }
            let mut times = Vec::with_capacity(20_000);
            for _ in 0..20_000 {
                let t = Instant::now();
                mlp.run(std::hint::black_box(&obs), &mut out).unwrap();
                times.push(t.elapsed().as_secs_f64() * 1e6);
            }
            let (p50, p99) = stats(times);
            let kernel = if mlp.uses_fma() { "avx2+fma" } else { "portable" };
            println!(
                "rust  {:<28} {:>22} {kernel:<9} median {p50:7.2} µs  p99 {p99:7.2} µs",
                path.file_name().unwrap().to_string_lossy(),
                mlp.widths.iter().map(ToString::to_string).collect::<Vec<_>>().join("-")
            );
        }
    }
}
