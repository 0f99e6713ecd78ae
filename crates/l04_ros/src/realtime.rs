//! Real-time set-up of a 1 kHz loop thread: SCHED_FIFO priority, CPU affinity, `mlockall`
//! and a pre-faulted stack. Each step the process may not take (no CAP_SYS_NICE, no
//! RLIMIT_RTPRIO/RLIMIT_MEMLOCK, a CPU that does not exist) is a warning and the loop runs at
//! normal priority: a robot that cannot get real-time scheduling should still hold its pose
//! in damping, not refuse to start.

use serde::{Deserialize, Serialize};

/// The `realtime:` block of a 1 kHz node's parameters. The defaults ask for nothing, so
/// simulation and CI run as plain processes; `params/robot_rt.yaml` turns it on for the robot.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeParams {
    /// SCHED_FIFO priority of the loop thread, 1–99; 0 keeps SCHED_OTHER.
    pub fifo_priority: u8,
    /// CPUs the loop thread may run on (empty: any).
    pub cpus: Vec<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`: no page fault in the loop once it runs.
    pub lock_memory: bool,
    /// Stack pre-faulted before the loop starts (KiB; 0: none).
    pub prefault_stack_kib: usize,
}

/// What [`apply`] got and what it had to give up.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RealtimeReport {
    pub fifo_priority: Option<u8>,
    pub cpus: Vec<usize>,
    pub memory_locked: bool,
    /// One line per request the process could not satisfy (also logged as a warning).
    pub warnings: Vec<String>,
}

impl RealtimeReport {
    /// Whether everything that was asked for was granted.
    pub fn complete(&self) -> bool {
        self.warnings.is_empty()
    }
}

/// Applies `params` to the calling thread (call it on the loop thread, before the loop).
/// Never fails: a refused step is a warning in the report and in the log.
pub fn apply(params: &RealtimeParams) -> RealtimeReport {
    let mut report = RealtimeReport::default();
    let warn = |report: &mut RealtimeReport, what: String| {
        tracing::warn!("real-time: {what}; running without it");
        report.warnings.push(what);
    };

    if params.lock_memory {
        // SAFETY: mlockall has no memory-safety preconditions.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            report.memory_locked = true;
        } else {
            warn(&mut report, format!("mlockall refused ({}; raise LimitMEMLOCK)", std::io::Error::last_os_error()));
        }
    }
    if params.prefault_stack_kib > 0 {
        prefault_stack(params.prefault_stack_kib);
    }
    if !params.cpus.is_empty() {
        match set_affinity(&params.cpus) {
            Ok(()) => report.cpus = params.cpus.clone(),
            Err(e) => warn(&mut report, format!("CPU affinity {:?} refused ({e})", params.cpus)),
        }
    }
    if params.fifo_priority > 0 {
        let priority = params.fifo_priority.min(99);
        let sp = libc::sched_param { sched_priority: i32::from(priority) };
        // SAFETY: `sp` is a valid sched_param; pid 0 is the calling thread.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &sp) } == 0 {
            report.fifo_priority = Some(priority);
        } else {
            warn(&mut report, format!("SCHED_FIFO {priority} refused ({}; raise LimitRTPRIO or grant CAP_SYS_NICE)", std::io::Error::last_os_error()));
        }
    }
    if report.fifo_priority.is_some() || report.memory_locked || !report.cpus.is_empty() {
        tracing::info!(fifo = ?report.fifo_priority, cpus = ?report.cpus, memory_locked = report.memory_locked, "real-time set-up");
    }
    report
}

fn set_affinity(cpus: &[usize]) -> Result<(), String> {
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET only write inside it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let max = 8 * std::mem::size_of::<libc::cpu_set_t>();
    for &cpu in cpus {
        if cpu >= max {
            return Err(format!("CPU {cpu} is beyond the {max} a cpu_set_t holds"));
        }
        // SAFETY: `cpu` < the set's capacity (checked above).
        unsafe { libc::CPU_SET(cpu, &mut set) };
    }
    // SAFETY: `set` is a valid cpu_set_t of the size passed; pid 0 is the calling thread.
    if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error().to_string())
    }
}

/// Touches `kib` KiB of stack, so that the loop's deepest calls do not page-fault later
/// (with `mlockall(MCL_FUTURE)` the pages then stay resident).
#[inline(never)]
fn prefault_stack(kib: usize) {
    const CHUNK: usize = 16 * 1024;
    let chunk = [0u8; CHUNK];
    std::hint::black_box(&chunk);
    if kib > CHUNK / 1024 {
        prefault_stack(kib - CHUNK / 1024);
    }
}

/// The calling thread's scheduling policy and priority (for reports and tests).
pub fn current_scheduling() -> (i32, i32) {
    let mut sp = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread; `sp` is writable.
    let policy = unsafe { libc::sched_getscheduler(0) };
    unsafe { libc::sched_getparam(0, &mut sp) };
    (policy, sp.sched_priority)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_asked_nothing_done() {
        let report = apply(&RealtimeParams::default());
        assert_eq!(report, RealtimeReport::default());
        assert!(report.complete());
    }

    #[test]
    fn an_impossible_request_is_a_warning_not_an_error() {
        // On its own thread: the test must not change the test harness's scheduling.
        std::thread::spawn(|| {
            let before = current_scheduling();
            let report = apply(&RealtimeParams { cpus: vec![100_000], ..RealtimeParams::default() });
            assert_eq!(report.warnings.len(), 1, "{report:?}");
            assert!(report.warnings[0].contains("CPU 100000"), "{report:?}");
            assert!(report.cpus.is_empty());
            assert_eq!(current_scheduling(), before);
        })
        .join()
        .unwrap();
    }

    #[test]
    fn fifo_is_granted_or_reported() {
        std::thread::spawn(|| {
            let report = apply(&RealtimeParams { fifo_priority: 10, cpus: vec![0], prefault_stack_kib: 64, ..RealtimeParams::default() });
            match report.fifo_priority {
                // Granted (root or CAP_SYS_NICE): the thread really runs SCHED_FIFO 10.
                Some(p) => assert_eq!(current_scheduling(), (libc::SCHED_FIFO, i32::from(p))),
                // Refused: said so, and the thread kept its normal policy.
                None => {
                    assert!(report.warnings.iter().any(|w| w.contains("SCHED_FIFO")), "{report:?}");
                    assert_eq!(current_scheduling().0, libc::SCHED_OTHER);
                }
            }
        })
        .join()
        .unwrap();
    }
}
