//! Loop statistics and `/diagnostics`: every node reports its tick rate (from the hardware
//! stamps, and from the wall clock), the time it spent per tick, overruns and its own
//! counters (stale or rejected inputs), once per reporting window.

use std::time::{Duration, Instant};

use crate::middleware::Publisher;
use l04_msgs::builtin_interfaces::Time;
use l04_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use l04_msgs::std_msgs::Header;

/// Per-window tick statistics. `record` is allocation-free; `summary` is called once a window.
#[derive(Clone, Debug)]
pub struct LoopStats {
    budget: Duration,
    window_ticks: u64,
    window_first_stamp_s: Option<f64>,
    window_last_stamp_s: f64,
    window_wall_start: Instant,
    busy_sum: Duration,
    busy_max: Duration,
    window_overruns: u64,
    /// Start of the previous tick (wall) and its stamp: the period and its jitter.
    last_start: Option<(Instant, f64)>,
    period_sum_s: f64,
    periods: u64,
    jitter_sq_sum_s2: f64,
    jitter_max_s: f64,
    pub total_ticks: u64,
    pub total_overruns: u64,
}

/// One window's figures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopSummary {
    pub ticks: u64,
    /// Ticks per second of hardware (or sim) time.
    pub rate_hz: f64,
    /// Ticks per second of wall time (differs from `rate_hz` in lockstep sim).
    pub wall_rate_hz: f64,
    pub busy_mean_us: f64,
    pub busy_max_us: f64,
    pub overruns: u64,
    /// Mean wall time between tick starts.
    pub period_mean_us: f64,
    /// Deviation of each wall period from its stamp period (the hardware's): rms and worst.
    pub jitter_rms_us: f64,
    pub jitter_max_us: f64,
}

impl LoopStats {
    /// `budget`: the compute time per tick beyond which a tick counts as an overrun.
    pub fn new(budget: Duration) -> Self {
        Self {
            budget,
            window_ticks: 0,
            window_first_stamp_s: None,
            window_last_stamp_s: 0.0,
            window_wall_start: Instant::now(),
            busy_sum: Duration::ZERO,
            busy_max: Duration::ZERO,
            window_overruns: 0,
            last_start: None,
            period_sum_s: 0.0,
            periods: 0,
            jitter_sq_sum_s2: 0.0,
            jitter_max_s: 0.0,
            total_ticks: 0,
            total_overruns: 0,
        }
    }

    /// One tick stamped `stamp_s` that took `busy` to compute.
    pub fn record(&mut self, stamp_s: f64, busy: Duration) {
        let started = Instant::now().checked_sub(busy).unwrap_or_else(Instant::now);
        self.record_started(stamp_s, started, busy);
    }

    /// [`record`](Self::record) with the tick's wall start given (tests, replays).
    pub fn record_started(&mut self, stamp_s: f64, started: Instant, busy: Duration) {
        if let Some((last, last_stamp_s)) = self.last_start {
            let period_s = started.saturating_duration_since(last).as_secs_f64();
            let jitter_s = period_s - (stamp_s - last_stamp_s);
            self.period_sum_s += period_s;
            self.periods += 1;
            self.jitter_sq_sum_s2 += jitter_s * jitter_s;
            self.jitter_max_s = self.jitter_max_s.max(jitter_s.abs());
        }
        self.last_start = Some((started, stamp_s));
        self.window_first_stamp_s.get_or_insert(stamp_s);
        self.window_last_stamp_s = stamp_s;
        self.window_ticks += 1;
        self.total_ticks += 1;
        self.busy_sum += busy;
        self.busy_max = self.busy_max.max(busy);
        if busy > self.budget {
            self.window_overruns += 1;
            self.total_overruns += 1;
        }
    }

    /// Stamp time covered by the current window.
    pub fn window_span_s(&self) -> f64 {
        self.window_first_stamp_s.map_or(0.0, |first| self.window_last_stamp_s - first)
    }

    /// The window's figures; starts a new window.
    pub fn summary(&mut self) -> LoopSummary {
        let span = self.window_span_s();
        let wall = self.window_wall_start.elapsed().as_secs_f64();
        let ticks = self.window_ticks;
        // n ticks span n − 1 periods.
        let rate = |t: f64| if t > 0.0 && ticks > 1 { (ticks - 1) as f64 / t } else { 0.0 };
        let s = LoopSummary {
            ticks,
            rate_hz: rate(span),
            wall_rate_hz: if wall > 0.0 { ticks as f64 / wall } else { 0.0 },
            busy_mean_us: if ticks > 0 { self.busy_sum.as_secs_f64() * 1e6 / ticks as f64 } else { 0.0 },
            busy_max_us: self.busy_max.as_secs_f64() * 1e6,
            overruns: self.window_overruns,
            period_mean_us: if self.periods > 0 { self.period_sum_s * 1e6 / self.periods as f64 } else { 0.0 },
            jitter_rms_us: if self.periods > 0 { (self.jitter_sq_sum_s2 / self.periods as f64).sqrt() * 1e6 } else { 0.0 },
            jitter_max_us: self.jitter_max_s * 1e6,
        };
        // The next window's first period runs from this window's last tick.
        *self = Self { total_ticks: self.total_ticks, total_overruns: self.total_overruns, last_start: self.last_start, ..Self::new(self.budget) };
        s
    }
}

/// Severity of a diagnostic status (diagnostic_msgs levels).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    Ok,
    Warn,
    Error,
}

/// Publishes one `DiagnosticStatus` named `<node>: <what>` per call.
pub struct Diagnostics {
    publisher: Publisher<DiagnosticArray>,
    name: String,
    hardware_id: String,
    endpoints: Option<crate::middleware::Endpoints>,
}

impl Diagnostics {
    pub fn new(publisher: Publisher<DiagnosticArray>, node: &str, hardware_id: &str) -> Self {
        Self { publisher, name: format!("{node}: loop"), hardware_id: hardware_id.to_owned(), endpoints: None }
    }

    /// Also report these endpoints' error counts ([`NodeShell::diagnostics`](crate::NodeShell::diagnostics)):
    /// `io_errors` (the sum) and, per endpoint with errors, `<kind>_errors <topic>`.
    pub fn with_endpoints(mut self, endpoints: crate::middleware::Endpoints) -> Self {
        self.endpoints = Some(endpoints);
        self
    }

    pub fn publish(&self, stamp: Time, level: Level, message: &str, loop_summary: &LoopSummary, extra: &[(&str, String)]) {
        let mut values = vec![
            kv("ticks", loop_summary.ticks),
            kv("rate_hz", format!("{:.1}", loop_summary.rate_hz)),
            kv("wall_rate_hz", format!("{:.1}", loop_summary.wall_rate_hz)),
            kv("loop_time_mean_us", format!("{:.1}", loop_summary.busy_mean_us)),
            kv("loop_time_max_us", format!("{:.1}", loop_summary.busy_max_us)),
            kv("overruns", loop_summary.overruns),
            kv("period_mean_us", format!("{:.1}", loop_summary.period_mean_us)),
            kv("jitter_rms_us", format!("{:.1}", loop_summary.jitter_rms_us)),
            kv("jitter_max_us", format!("{:.1}", loop_summary.jitter_max_us)),
        ];
        values.extend(extra.iter().map(|(k, v)| kv(k, v)));
        if let Some(endpoints) = &self.endpoints {
            let endpoints = endpoints.lock().unwrap_or_else(|e| e.into_inner());
            values.push(kv("io_errors", endpoints.iter().map(|e| e.count()).sum::<u64>()));
            for e in endpoints.iter().filter(|e| e.count() > 0) {
                values.push(kv(&format!("{}_errors {}", e.kind(), e.topic()), e.count()));
            }
        }
        let status = DiagnosticStatus {
            level: match level {
                Level::Ok => DiagnosticStatus::OK,
                Level::Warn => DiagnosticStatus::WARN,
                Level::Error => DiagnosticStatus::ERROR,
            },
            name: self.name.clone(),
            message: message.to_owned(),
            hardware_id: self.hardware_id.clone(),
            values,
        };
        let msg = DiagnosticArray { header: Header { stamp, frame_id: String::new() }, status: vec![status] };
        if let Err(e) = self.publisher.publish(msg) {
            tracing::warn!("diagnostics not published: {e:?}");
        }
    }
}

fn kv(key: &str, value: impl ToString) -> KeyValue {
    KeyValue { key: key.to_owned(), value: value.to_string() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_comes_from_stamps_and_overruns_from_the_budget() {
        let mut s = LoopStats::new(Duration::from_micros(500));
        // 1001 ticks 1 ms apart = 1 s of stamps; two of them too slow.
        for k in 0..=1000u64 {
            let busy = if k % 500 == 7 { Duration::from_micros(900) } else { Duration::from_micros(100) };
            s.record(k as f64 * 1e-3, busy);
        }
        let w = s.summary();
        assert_eq!(w.ticks, 1001);
        assert!((w.rate_hz - 1000.0).abs() < 1e-6, "{}", w.rate_hz);
        assert_eq!(w.overruns, 2);
        assert!((w.busy_max_us - 900.0).abs() < 1e-6);
        // The next window starts empty, the totals carry on.
        assert_eq!(s.summary().ticks, 0);
        assert_eq!((s.total_ticks, s.total_overruns), (1001, 2));
    }

    #[test]
    fn jitter_is_the_wall_period_against_the_stamp_period() {
        let mut s = LoopStats::new(Duration::from_micros(500));
        let t0 = Instant::now();
        // Stamps 1 ms apart; wall starts 1 ms apart except one tick 300 µs late (so the next
        // period is 300 µs short): deviations 0, +300, −300, 0 µs.
        let wall_us = [0u64, 1000, 2300, 3000, 4000];
        for (k, us) in wall_us.iter().enumerate() {
            s.record_started(k as f64 * 1e-3, t0 + Duration::from_micros(*us), Duration::from_micros(50));
        }
        let w = s.summary();
        assert!((w.period_mean_us - 1000.0).abs() < 1e-6, "{w:?}");
        assert!((w.jitter_max_us - 300.0).abs() < 1e-6, "{w:?}");
        assert!((w.jitter_rms_us - (2.0f64 * 300.0 * 300.0 / 4.0).sqrt()).abs() < 1e-6, "{w:?}");
    }
}

/// Latency histogram with 1 µs buckets up to `max_us` (larger values land in the last
/// bucket, the exact maximum is kept): exact percentiles, no allocation after `new`.
#[derive(Clone, Debug)]
pub struct LatencyHistogram {
    buckets: Vec<u32>,
    count: u64,
    max_us: u64,
}

impl LatencyHistogram {
    pub fn new(max_us: usize) -> Self {
        Self { buckets: vec![0; max_us + 1], count: 0, max_us: 0 }
    }

    pub fn record(&mut self, latency: Duration) {
        let us = latency.as_micros().min(u128::from(u64::MAX)) as u64;
        let i = (us as usize).min(self.buckets.len() - 1);
        self.buckets[i] = self.buckets[i].saturating_add(1);
        self.count += 1;
        self.max_us = self.max_us.max(us);
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn max_us(&self) -> u64 {
        self.max_us
    }

    /// `{samples, p50_us, p99_us, max_us}` for summaries.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({"samples": self.count, "p50_us": self.percentile_us(0.5), "p99_us": self.percentile_us(0.99), "max_us": self.max_us})
    }

    /// The smallest latency (µs) that at least `p` (0..=1) of the samples do not exceed.
    pub fn percentile_us(&self, p: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((p.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (us, &n) in self.buckets.iter().enumerate() {
            seen += u64::from(n);
            if seen >= rank {
                return if us == self.buckets.len() - 1 { self.max_us } else { us as u64 };
            }
        }
        self.max_us
    }
}

#[cfg(test)]
mod latency_tests {
    use super::*;

    #[test]
    fn percentiles_are_exact_at_microsecond_resolution() {
        let mut h = LatencyHistogram::new(1000);
        // 1..=100 µs once each: p50 = 50, p99 = 99, max = 100.
        for us in 1..=100 {
            h.record(Duration::from_micros(us));
        }
        assert_eq!((h.percentile_us(0.5), h.percentile_us(0.99), h.max_us()), (50, 99, 100));
        // Beyond the range: counted in the last bucket, reported with the exact maximum.
        h.record(Duration::from_millis(50));
        assert_eq!(h.percentile_us(1.0), 50_000);
        assert_eq!(h.count(), 101);
    }
}
