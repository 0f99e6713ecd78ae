//! A 1 kHz schedule that sleeps to absolute deadlines (`clock_nanosleep` with TIMER_ABSTIME
//! on CLOCK_MONOTONIC): a late wake-up does not shift every later tick, as a relative sleep
//! would (../shared/brief/FACTS.md, measured on a machine like this one: relative sleeps gave
//! 880 Hz, absolute deadlines 1000.0 Hz; here fake_hw's real-time runs achieve 1000.2–1000.3 Hz).

use std::time::Duration;

/// How far behind the grid may fall before it restarts: 50 ms.
const MAX_BEHIND_NS: i64 = 50_000_000;

/// Absolute-deadline ticker.
pub struct Ticker {
    next: libc::timespec,
    period_ns: i64,
    /// Ticks whose deadline had already passed when `wait` was called.
    pub missed: u64,
}

fn now() -> libc::timespec {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts
}

// time_t and c_long are i32 on 32-bit targets: the casts are needed there.
#[allow(clippy::unnecessary_cast)]
fn add_ns(ts: &mut libc::timespec, ns: i64) {
    let total = ts.tv_nsec as i64 + ns;
    ts.tv_sec += (total.div_euclid(1_000_000_000)) as libc::time_t;
    ts.tv_nsec = total.rem_euclid(1_000_000_000) as _;
}

fn before(a: &libc::timespec, b: &libc::timespec) -> bool {
    (a.tv_sec, a.tv_nsec) < (b.tv_sec, b.tv_nsec)
}

/// CLOCK_MONOTONIC in ns (the clock of [`sleep_until_monotonic_ns`]; `Instant` reads the same clock on Linux).
#[allow(clippy::unnecessary_cast)]
pub fn monotonic_ns() -> i64 {
    let t = now();
    t.tv_sec as i64 * 1_000_000_000 + t.tv_nsec as i64
}

/// Sleeps to an absolute CLOCK_MONOTONIC deadline (returns at once if it has passed): a
/// schedule of many deadlines does not accumulate the wake-up lateness of each sleep.
pub fn sleep_until_monotonic_ns(deadline_ns: i64) {
    let ts = libc::timespec { tv_sec: deadline_ns.div_euclid(1_000_000_000) as libc::time_t, tv_nsec: deadline_ns.rem_euclid(1_000_000_000) as _ };
    loop {
        // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
        if rc != libc::EINTR {
            break;
        }
    }
}

impl Ticker {
    pub fn new(period: Duration) -> Self {
        let period_ns = period.as_nanos().min(i64::MAX as u128) as i64;
        let mut next = now();
        add_ns(&mut next, period_ns);
        Self { next, period_ns, missed: 0 }
    }

    /// Time left until the next deadline (zero if it has passed).
    #[allow(clippy::unnecessary_cast)]
    pub fn until_next(&self) -> Duration {
        let t = now();
        if before(&self.next, &t) {
            return Duration::ZERO;
        }
        let ns = (self.next.tv_sec - t.tv_sec) as i64 * 1_000_000_000 + (self.next.tv_nsec as i64 - t.tv_nsec as i64);
        Duration::from_nanos(ns.max(0) as u64)
    }

    /// Sleeps until the next deadline. A deadline already passed returns at once and counts
    /// a miss; the schedule stays on its absolute grid, so the next ticks catch up and the
    /// long-run rate stays exact. Only after more than `MAX_BEHIND` the grid restarts from now
    /// (a stall of the machine must not turn into a burst of hundreds of ticks).
    pub fn wait(&mut self) {
        let t = now();
        if before(&self.next, &t) {
            self.missed += 1;
            let mut limit = self.next;
            add_ns(&mut limit, MAX_BEHIND_NS);
            if before(&limit, &t) {
                self.next = t;
            }
        } else {
            loop {
                // SAFETY: `self.next` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
                let rc = unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &self.next, std::ptr::null_mut()) };
                if rc != libc::EINTR {
                    break;
                }
            }
        }
        add_ns(&mut self.next, self.period_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    #[test]
    fn a_late_tick_is_caught_up_on_the_absolute_grid() {
        // Behaviour, not timing: ticks at 2, 4, 6, ... ms. After a 7 ms stall at 2 ms the
        // deadlines 4, 6 and 8 ms have passed: staying on the grid, those three waits return
        // at once (three misses) and the ticks catch up. A ticker that restarted its grid
        // after the stall would count one miss only. Sleeps never end early, so at least
        // three misses is certain however loaded the machine is.
        let period = Duration::from_millis(2);
        let mut ticker = Ticker::new(period);
        let start = Instant::now();
        ticker.wait();
        std::thread::sleep(Duration::from_millis(7));
        for _ in 0..9 {
            ticker.wait();
        }
        assert!(ticker.missed >= 3, "missed {}: the grid restarted instead of catching up", ticker.missed);
        assert!(start.elapsed() >= Duration::from_millis(19), "ten ticks of 2 ms cannot take under 20 ms");
    }
}
