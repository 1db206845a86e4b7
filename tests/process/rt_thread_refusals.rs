//! The RT setup's refusals, provoked by dropping CAP_SYS_NICE and CAP_IPC_LOCK on a test
//! thread: EPERM for SCHED_FIFO, the memlock limit for mlockall, as warnings
//! (`require_rt = false`) or errors (`true`, the body not run).
//!
//! In the binary of the tests that change the process: nothing in it calls `mlockall`, whose
//! `MCL_FUTURE` would make every later mapping (a new thread's stack) fail on a thread
//! without CAP_IPC_LOCK.

use lwrd::rt::{RtConfig, RtError, SchedPolicy, spawn};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Clears CAP_SYS_NICE and CAP_IPC_LOCK from the calling thread's effective set (Linux
/// capabilities are per thread; threads spawned from it inherit the reduced set). Returns
/// false when that is not possible.
fn drop_rt_capabilities() -> bool {
    #[repr(C)]
    struct Header {
        version: u32,
        pid: i32,
    }
    #[repr(C)]
    #[derive(Clone, Copy)]
    struct Data {
        effective: u32,
        permitted: u32,
        inheritable: u32,
    }
    const VERSION_3: u32 = 0x2008_0522;
    const CAP_IPC_LOCK: u32 = 14;
    const CAP_SYS_NICE: u32 = 23;
    let mut header = Header { version: VERSION_3, pid: 0 };
    let mut data = [Data { effective: 0, permitted: 0, inheritable: 0 }; 2];
    // SAFETY: capget/capset with a v3 header read/write exactly two data structs.
    unsafe {
        if libc::syscall(libc::SYS_capget, &mut header, data.as_mut_ptr()) != 0 {
            return false;
        }
        data[0].effective &= !((1 << CAP_IPC_LOCK) | (1 << CAP_SYS_NICE));
        libc::syscall(libc::SYS_capset, &mut header, data.as_ptr()) == 0
    }
}

fn rlimit(resource: libc::__rlimit_resource_t) -> u64 {
    let mut limit = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit writes the struct.
    assert_eq!(unsafe { libc::getrlimit(resource, &mut limit) }, 0);
    limit.rlim_cur
}

/// Without the rights (capabilities dropped on a test thread), the refusals are reported
/// as they would be on an unprivileged machine: EPERM for SCHED_FIFO, the memlock limit for
/// mlockall. On machines that never had the rights this checks the same thing.
#[test]
fn refusals_without_rt_rights_are_warnings_or_errors_as_configured() {
    let _alone = crate::alone();
    let rtprio = rlimit(libc::RLIMIT_RTPRIO);
    let memlock = rlimit(libc::RLIMIT_MEMLOCK);
    if rtprio >= 80 || memlock == libc::RLIM_INFINITY {
        eprintln!(
            "SKIP: RLIMIT_RTPRIO = {rtprio}, RLIMIT_MEMLOCK = {memlock}: these limits grant \
             SCHED_FIFO 80 / mlockall without capabilities, so no refusal can be provoked"
        );
        return;
    }
    std::thread::spawn(move || {
        if !drop_rt_capabilities() {
            eprintln!("SKIP: capset refused; the refusal paths are not exercised");
            return;
        }
        let tolerant = RtConfig::default();
        let report = lwrd::rt::configure_current_thread(&tolerant).unwrap();
        eprintln!("without rights: {report}");
        assert_eq!(report.policy, SchedPolicy::Other);
        assert_eq!(report.priority, 0);
        assert!(!report.memory_locked && !report.is_realtime());
        let fifo = report.warnings.iter().find(|w| w.contains("SCHED_FIFO")).unwrap();
        assert!(fifo.contains("SCHED_FIFO at priority 80 refused: EPERM"), "{fifo}");
        assert!(fifo.contains("CAP_SYS_NICE") && fifo.contains("LimitRTPRIO=80"), "{fifo}");
        let mlock = report.warnings.iter().find(|w| w.contains("mlockall")).unwrap();
        assert!(mlock.contains(&format!("RLIMIT_MEMLOCK is {memlock} bytes")), "{mlock}");
        assert!(mlock.contains("LimitMEMLOCK=infinity"), "{mlock}");

        let strict = RtConfig { require_rt: true, ..RtConfig::default() };
        let error = lwrd::rt::configure_current_thread(&strict).unwrap_err();
        assert!(matches!(error, RtError::MemlockLimit { .. }), "{error:?}");

        // Through spawn (the new thread inherits the reduced capabilities): the body must
        // not run.
        let strict_fifo = RtConfig { lock_memory: false, ..strict };
        let ran = Arc::new(AtomicBool::new(false));
        let ran_in = Arc::clone(&ran);
        let error = spawn("lwrd-rt-noperm", &strict_fifo, move || {
            ran_in.store(true, Ordering::SeqCst);
        })
        .unwrap_err();
        assert_eq!(
            error,
            RtError::SchedFifo { priority: 80, errno: lwrd::rt::Errno(libc::EPERM) },
            "{error}"
        );
        assert!(!ran.load(Ordering::SeqCst));
    })
    .join()
    .unwrap();
}
