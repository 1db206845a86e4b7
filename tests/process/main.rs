//! The integration tests that change the whole process, in a binary of their own beside
//! `tests/it`: [`rt_systemd`] sets and removes environment variables and raises SIGTERM and
//! SIGINT; [`rt_thread_refusals`] drops a thread's capabilities and must run where nothing
//! has called `mlockall` (whose `MCL_FUTURE` would make every later mapping, a new thread's
//! stack, fail on a thread without CAP_IPC_LOCK). Each test holds [`alone`] throughout, so
//! that neither runs beside the other.

use std::sync::{Mutex, MutexGuard};

mod rt_systemd;
mod rt_thread_refusals;

/// Held by every test of this binary for its whole run: one at a time.
pub(crate) fn alone() -> MutexGuard<'static, ()> {
    static ALONE: Mutex<()> = Mutex::new(());
    ALONE.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}
