//! Environment throughput: policy steps per second of [`l04_train::env::L04Env`] (each step
//! = 25 ticks of MuJoCo + pd + gait at 1 kHz), zero residual, on 1 thread and on every core
//! (one env per thread). `cargo run --release -p l04_train --bin l04-env-bench [-- --model MJCF]`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Parser;
use l04_train::env::L04Env;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[derive(Parser)]
#[command(name = "l04-env-bench", about = "Training-env throughput: policy steps per second on 1 thread and on every core")]
struct Cli {
    /// The MJCF model (e.g. a variant with other contacts or solver settings).
    #[arg(long, default_value_os_t = root().join("models/l04.xml"))]
    model: PathBuf,
    /// Policy steps per thread.
    #[arg(long, default_value_t = 2000)]
    steps: usize,
}

/// Steps `steps` policy steps (resetting on termination); returns (steps, resets, seconds).
fn run(model: &Path, steps: usize, seed: u64) -> (usize, usize, f64) {
    let mut env = L04Env::new(&root().join("params"), model).expect("env");
    env.reset(seed, [0.0; 3]).expect("reset");
    let start = Instant::now();
    let mut resets = 0;
    for _ in 0..steps {
        let (_, done) = env.step(&[0.0; 6]).expect("step");
        if done.is_some() {
            resets += 1;
            env.reset(seed + resets as u64, [0.0; 3]).expect("reset");
        }
    }
    (steps, resets, start.elapsed().as_secs_f64())
}

fn main() {
    let cli = Cli::parse();
    let steps = cli.steps;
    let (n, resets, s) = run(&cli.model, steps, 1);
    println!("1 thread: {n} policy steps in {s:.2} s = {:.0} steps/s ({:.0} ticks/s), {resets} resets", n as f64 / s, n as f64 * 25.0 / s);
    let threads = std::thread::available_parallelism().map_or(1, |t| t.get());
    let model = cli.model.as_path();
    let start = Instant::now();
    let total: usize = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads).map(|t| scope.spawn(move || run(model, steps, 100 + t as u64).0)).collect();
        handles.into_iter().map(|h| h.join().expect("thread")).sum()
    });
    let s = start.elapsed().as_secs_f64();
    println!("{threads} threads: {total} policy steps in {s:.2} s = {:.0} steps/s", total as f64 / s);
}
