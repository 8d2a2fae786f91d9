//! The absolute-deadline periodic timer of the one process that keeps time.

use super::{now_ns, NodeError, TautNode};

/// The tick of an absolute-deadline [`PeriodicTimer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TimerTick {
    /// Index k of the deadline reached: start + k·period.
    pub k: u64,
    /// Deadlines skipped because the caller was later than a whole period.
    pub missed: u64,
}

/// A periodic timer on absolute deadlines start + k·period (CLOCK_MONOTONIC,
/// `clock_nanosleep(TIMER_ABSTIME)`): no drift, whatever the loop body costs.
#[derive(Debug, Clone)]
pub struct PeriodicTimer {
    start_ns: u64,
    period_ns: u64,
    k: u64,
}

impl PeriodicTimer {
    /// A timer whose deadline 0 is `start_ns`. `period_ns` must be > 0.
    pub fn new(start_ns: u64, period_ns: u64) -> Result<Self, NodeError> {
        if period_ns == 0 {
            return Err(NodeError::Config("timer period must be > 0 ns".into()));
        }
        Ok(Self {
            start_ns,
            period_ns,
            k: 0,
        })
    }

    /// Absolute time of deadline `k`, ns.
    pub fn deadline_ns(&self, k: u64) -> u64 {
        self.start_ns + k * self.period_ns
    }

    /// Advances to the next deadline after a loop body that ended at `now`: normally
    /// k+1; when `now` is already past later deadlines, those are skipped and counted
    /// (no burst of catch-up ticks). Pure: the caller sleeps until `deadline_ns(k)`.
    pub fn advance(&mut self, now: u64) -> TimerTick {
        let mut next = self.k + 1;
        let mut missed = 0;
        if now > self.deadline_ns(next) {
            let behind = (now - self.start_ns) / self.period_ns;
            missed = behind - self.k;
            next = behind + 1;
        }
        self.k = next;
        TimerTick { k: next, missed }
    }

    /// Sleeps until the next deadline; returns it, or `None` when shutdown is requested.
    pub fn wait_next(&mut self, node: &TautNode) -> Option<TimerTick> {
        let tick = self.advance(now_ns());
        let d = self.deadline_ns(tick.k);
        let ts = libc::timespec {
            tv_sec: (d / 1_000_000_000) as libc::time_t,
            tv_nsec: (d % 1_000_000_000) as libc::c_long,
        };
        loop {
            // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be null
            // with TIMER_ABSTIME.
            let rc = unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &ts,
                    core::ptr::null_mut(),
                )
            };
            if node.shutdown_requested() {
                return None;
            }
            if rc != libc::EINTR {
                return Some(tick);
            }
        }
    }
}
