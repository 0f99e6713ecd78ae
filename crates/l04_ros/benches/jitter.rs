//! 1 kHz loop jitter with and without SCHED_FIFO (`cargo bench -p l04_ros --bench jitter`).
//!
//! The loop of the 1 kHz nodes: the absolute-deadline [`Ticker`], on its own thread, 5000
//! ticks per case. Printed: the deviation of each wake-up period from 1 ms (p50, p99, max)
//! and the deadlines already passed at wake-up. Cases: SCHED_OTHER and SCHED_FIFO 80 (+
//! mlockall), each on an idle machine and with one busy thread per core at normal priority
//! (a recorder, a build, a browser on the onboard computer). Where the machine refuses
//! SCHED_FIFO the report says so and the FIFO rows are normal-priority runs.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use l04_ros::realtime::{RealtimeParams, apply};
use l04_ros::{LatencyHistogram, Ticker};

const TICKS: usize = 5000;

fn case(fifo: bool) -> (LatencyHistogram, u64, bool) {
    std::thread::spawn(move || {
        let params = if fifo {
            RealtimeParams { fifo_priority: 80, lock_memory: true, prefault_stack_kib: 256, ..Default::default() }
        } else {
            RealtimeParams::default()
        };
        let report = apply(&params);
        let granted = !fifo || report.fifo_priority.is_some();
        let mut hist = LatencyHistogram::new(20_000);
        let mut ticker = Ticker::new(Duration::from_millis(1));
        ticker.wait();
        let mut last = Instant::now();
        for _ in 0..TICKS {
            ticker.wait();
            let now = Instant::now();
            let period = now - last;
            last = now;
            hist.record(if period > Duration::from_millis(1) { period - Duration::from_millis(1) } else { Duration::from_millis(1) - period });
        }
        (hist, ticker.missed, granted)
    })
    .join()
    .expect("bench thread")
}

fn main() {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("1 kHz ticker, {TICKS} ticks per case, |period − 1 ms| ({cores} cores)");
    for load in [false, true] {
        let stop = Arc::new(AtomicBool::new(false));
        let hogs: Vec<_> = (0..if load { cores } else { 0 })
            .map(|_| {
                let stop = Arc::clone(&stop);
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                    }
                })
            })
            .collect();
        for fifo in [false, true] {
            let (h, missed, granted) = case(fifo);
            let sched = match (fifo, granted) {
                (false, _) => "SCHED_OTHER",
                (true, true) => "SCHED_FIFO 80",
                (true, false) => "FIFO refused",
            };
            println!(
                "{:>13} {:>11}: jitter p50 {:>4} µs, p99 {:>5} µs, max {:>6} µs; {missed} deadlines passed at wake-up",
                sched,
                if load { "loaded" } else { "idle" },
                h.percentile_us(0.5),
                h.percentile_us(0.99),
                h.max_us()
            );
        }
        stop.store(true, Ordering::Relaxed);
        for h in hogs {
            let _ = h.join();
        }
    }
}
