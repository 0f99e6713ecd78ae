//! Environment throughput: policy steps per second of [`l04_train::env::L04Env`] (each step
//! = 25 ticks of MuJoCo + pd + gait at 1 kHz), zero residual, on 1 thread and on every core
//! (one env per thread). `cargo run --release -p l04_train --bin l04-env-bench`.

use std::path::PathBuf;
use std::time::Instant;

use l04_train::env::L04Env;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Steps `steps` policy steps (resetting on termination); returns (steps, resets, seconds).
fn run(steps: usize, seed: u64) -> (usize, usize, f64) {
    let mut env = L04Env::new(&root().join("params"), &root().join("models/l04.xml")).expect("env");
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
    let steps = 2000;
    let (n, resets, s) = run(steps, 1);
    println!("1 thread: {n} policy steps in {s:.2} s = {:.0} steps/s ({:.0} ticks/s), {resets} resets", n as f64 / s, n as f64 * 25.0 / s);
    let threads = std::thread::available_parallelism().map_or(1, |t| t.get());
    let start = Instant::now();
    let total: usize = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads).map(|t| scope.spawn(move || run(steps, 100 + t as u64).0)).collect();
        handles.into_iter().map(|h| h.join().expect("thread")).sum()
    });
    let s = start.elapsed().as_secs_f64();
    println!("{threads} threads: {total} policy steps in {s:.2} s = {:.0} steps/s", total as f64 / s);
}
