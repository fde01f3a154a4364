//! Scheduling of the control-loop thread: what a flight computer would do to hold
//! a 1 kHz loop on a busy CPU (Linux only; elsewhere these report "not
//! available"), and the pacing of a loop against its deadlines.

use std::time::{Duration, Instant};

/// Tick `k` of a real-time loop is due at `epoch + k · period`.
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    epoch: Instant,
    period_ns: u64,
}

impl Pacer {
    pub fn new(epoch: Instant, period_s: f64) -> Self {
        Self {
            epoch,
            period_ns: (1e9 * period_s).round() as u64,
        }
    }

    /// Moves every later tick by `delta_ns` (negative: earlier): how a clock
    /// correction found during the run is slewed in.
    pub fn shift(&mut self, delta_ns: i64) {
        let d = Duration::from_nanos(delta_ns.unsigned_abs());
        self.epoch = if delta_ns >= 0 {
            self.epoch + d
        } else {
            self.epoch.checked_sub(d).unwrap_or(self.epoch)
        };
    }

    /// Sleeps until tick `tick` is due (not at all when it is late: late ticks
    /// run at once, none is skipped). Returns when it started and how late \[s\].
    pub fn wait(&self, tick: u64) -> (Instant, f64) {
        let due = self.epoch + Duration::from_nanos(tick * self.period_ns);
        let now = Instant::now();
        if now < due {
            std::thread::sleep(due - now);
        }
        let start = Instant::now();
        (start, start.saturating_duration_since(due).as_secs_f64())
    }
}

/// Asks for the timer slack of the calling thread to be 1 ns instead of the default
/// 50 µs, so that sleeping until a deadline wakes close to it. Returns whether the
/// kernel agreed.
pub fn tighten_timer_slack() -> bool {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: prctl(PR_SET_TIMERSLACK, n) takes an integer argument and changes
        // only the calling thread's timer slack.
        unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) == 0 }
    }
    #[cfg(not(target_os = "linux"))]
    {
        false
    }
}

/// Puts the calling thread (the control loop; Zenoh's own threads keep their
/// normal priority) under SCHED_FIFO at `priority` (1–99). Needs CAP_SYS_NICE or
/// an `rtprio` limit; the error says why it was refused.
pub fn fifo_priority(priority: i32) -> Result<(), String> {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: pid 0 is the calling thread; `param` is a valid sched_param that
        // outlives the call.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc == 0 {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error().to_string())
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = priority;
        Err("real-time scheduling is only implemented on Linux".into())
    }
}
