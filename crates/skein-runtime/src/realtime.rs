//! Scheduling of the control-loop thread: what a flight computer would do to hold
//! a 1 kHz loop on a busy CPU. Linux only; elsewhere these report "not available".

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
