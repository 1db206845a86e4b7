//! The RT thread's setup: SCHED_FIFO read back, affinity, mlockall, prefaulted stack, and
//! `require_rt` deciding between refusing to start and warning.
//!
//! CI machines and containers usually refuse SCHED_FIFO and mlockall (EPERM); every test
//! passes either way, checking what was obtained when it was, and the refusal's wording
//! when it was not.

use lwrd::rt::{RtConfig, RtError, SchedPolicy, spawn};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

fn read_back_policy() -> (SchedPolicy, i32) {
    let (policy, params) =
        thread_priority::thread_schedule_policy_param(thread_priority::thread_native_id())
            .expect("pthread_getschedparam");
    let policy = match policy {
        thread_priority::ThreadSchedulePolicy::Realtime(
            thread_priority::RealtimeThreadSchedulePolicy::Fifo,
        ) => SchedPolicy::Fifo,
        thread_priority::ThreadSchedulePolicy::Realtime(_) => SchedPolicy::RoundRobin,
        thread_priority::ThreadSchedulePolicy::Normal(_) => SchedPolicy::Other,
    };
    (policy, params.sched_priority)
}

#[test]
fn without_require_rt_the_body_runs_and_refusals_are_warnings() {
    let config = RtConfig::default();
    let rt = spawn("lwrd-rt-test", &config, || {
        let name = std::thread::current().name().map(str::to_owned);
        (read_back_policy(), name)
    })
    .expect("require_rt = false never refuses to start");
    let report = rt.report().clone();
    eprintln!("{report}");
    let ((policy, priority), name) = rt.join().expect("body ran");
    assert_eq!(name.as_deref(), Some("lwrd-rt-test"));
    assert_eq!(report.thread, "lwrd-rt-test");
    // The report says what the thread really had.
    assert_eq!((report.policy, report.priority), (policy, priority));
    if report.policy == SchedPolicy::Fifo {
        assert_eq!(report.priority, 80);
        assert!(!report.warnings.iter().any(|w| w.contains("SCHED_FIFO")), "{report}");
    } else {
        assert!(
            report.warnings.iter().any(|w| w.contains("SCHED_FIFO at priority 80 refused")),
            "a refused SCHED_FIFO must be a warning: {report}"
        );
        eprintln!("SKIP: SCHED_FIFO refused here, so the FIFO read-back is not checked");
    }
    if report.memory_locked {
        assert!(!report.warnings.iter().any(|w| w.contains("mlockall")), "{report}");
    } else {
        assert!(report.warnings.iter().any(|w| w.contains("mlockall")), "{report}");
    }
    for w in &report.warnings {
        assert!(w.contains("rt.require_rt = false"), "warnings say why the body runs: {w}");
    }
    assert_eq!(report.stack_prefaulted, 512 << 10);
    assert!(report.signals_blocked);
    assert!(!report.affinity.is_empty(), "the allowed CPUs are read back");
}

#[test]
fn with_require_rt_it_either_gets_fifo_or_names_the_refusal() {
    let config = RtConfig { require_rt: true, ..RtConfig::default() };
    let ran = Arc::new(AtomicBool::new(false));
    let ran_in = Arc::clone(&ran);
    match spawn("lwrd-rt-req", &config, move || {
        ran_in.store(true, Ordering::SeqCst);
        read_back_policy()
    }) {
        Ok(rt) => {
            let report = rt.report().clone();
            eprintln!("granted: {report}");
            assert_eq!(report.policy, SchedPolicy::Fifo);
            assert_eq!(report.priority, 80);
            assert!(report.memory_locked);
            assert!(report.is_realtime());
            assert!(report.warnings.is_empty(), "{report}");
            assert_eq!(rt.join().unwrap(), (SchedPolicy::Fifo, 80));
            assert!(ran.load(Ordering::SeqCst));
        }
        Err(error) => {
            let text = error.to_string();
            eprintln!("refused (as expected without RT rights): {text}");
            assert!(
                matches!(
                    error,
                    RtError::SchedFifo { priority: 80, .. }
                        | RtError::Mlockall { .. }
                        | RtError::MemlockLimit { .. }
                ),
                "{error:?}"
            );
            assert!(text.contains("SCHED_FIFO") || text.contains("mlockall"), "{text}");
            assert!(text.contains("errno") || text.contains("RLIMIT_MEMLOCK"), "{text}");
            assert!(!ran.load(Ordering::SeqCst), "the body must not run after a refusal");
        }
    }
}

#[test]
fn affinity_to_one_cpu_is_read_back_and_a_missing_cpu_is_refused() {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    eprintln!("{cpus} CPUs available");
    let config = RtConfig { cpu: Some(0), lock_memory: false, ..RtConfig::default() };
    let rt = spawn("lwrd-rt-cpu0", &config, || ()).unwrap();
    let report = rt.report().clone();
    rt.join().unwrap();
    if report.warnings.iter().any(|w| w.contains("cpu 0")) {
        eprintln!("SKIP: pinning to cpu 0 is refused here: {report}");
    } else {
        assert_eq!(report.affinity, vec![0], "{report}");
    }

    // A CPU that does not exist: EINVAL from sched_setaffinity.
    let missing = RtConfig { cpu: Some(1000), lock_memory: false, ..RtConfig::default() };
    let rt = spawn("lwrd-rt-cpu-x", &missing, || ()).unwrap();
    let report = rt.report().clone();
    rt.join().unwrap();
    assert!(
        report.warnings.iter().any(|w| w.contains("CPU affinity to cpu 1000 (rt.cpu) refused")),
        "{report}"
    );
    let strict = RtConfig { require_rt: true, ..missing };
    let error = spawn("lwrd-rt-cpu-x", &strict, || ()).unwrap_err();
    assert!(matches!(error, RtError::Affinity { cpu: 1000, .. }), "{error:?}");
    assert!(error.to_string().contains("EINVAL"), "{error}");
}

#[test]
fn without_lock_memory_nothing_is_locked_and_nothing_is_warned() {
    let config = RtConfig {
        lock_memory: false,
        stack_bytes: 256 << 10,
        prefault_stack_bytes: 192 << 10,
        ..RtConfig::default()
    };
    let rt = spawn("lwrd-rt-nolock", &config, || 7).unwrap();
    let report = rt.report().clone();
    assert_eq!(rt.join().unwrap(), 7);
    assert!(!report.memory_locked);
    assert!(!report.warnings.iter().any(|w| w.contains("mlockall")), "{report}");
    assert_eq!(report.stack_prefaulted, 192 << 10);
    assert!(report.to_string().contains("memory NOT locked"));
}

#[test]
fn a_panicking_body_is_reported_by_join() {
    let config = RtConfig { lock_memory: false, ..RtConfig::default() };
    let rt = spawn("lwrd-rt-panic", &config, || -> u32 {
        panic!("a deliberate panic: this test expects it")
    })
    .unwrap();
    assert!(rt.join().is_err());
}

#[test]
fn rt_section_defaults_parse_and_validation_names_key_and_value() {
    let config = RtConfig::default();
    assert_eq!(config.priority, 80);
    assert_eq!(config.cpu, None);
    assert!(config.lock_memory);
    assert!(!config.require_rt);
    assert_eq!(config.prefault_stack_bytes, 512 << 10);
    assert_eq!(config.stack_bytes, 2 << 20);
    config.validate().unwrap();

    #[derive(serde::Deserialize)]
    struct File {
        rt: RtConfig,
    }
    let file: File = toml::from_str(
        "[rt]\npriority = 90\ncpu = 1\nrequire_rt = true\n[rt.queues]\nrecords = 100\n",
    )
    .unwrap();
    assert_eq!(file.rt.priority, 90);
    assert_eq!(file.rt.cpu, Some(1));
    assert!(file.rt.require_rt && file.rt.lock_memory);
    assert_eq!(file.rt.queues.records, 100);
    assert_eq!(file.rt.queues.commands, 64);
    let empty: File = toml::from_str("[rt]\n").unwrap();
    assert_eq!(empty.rt, RtConfig::default());

    let unknown = toml::from_str::<File>("[rt]\npriorty = 90\n").err().unwrap().to_string();
    assert!(unknown.contains("priorty"), "{unknown}");

    let cases: [(RtConfig, &str); 6] = [
        (RtConfig { priority: 0, ..config.clone() }, "rt.priority = 0: must be in 1..=99"),
        (RtConfig { priority: 100, ..config.clone() }, "rt.priority = 100: must be in 1..=99"),
        (RtConfig { cpu: Some(5000), ..config.clone() }, "rt.cpu = 5000"),
        (RtConfig { stack_bytes: 1000, ..config.clone() }, "rt.stack_bytes = 1000"),
        (
            RtConfig { prefault_stack_bytes: 2 << 20, ..config.clone() },
            "rt.prefault_stack_bytes = 2097152: must leave 65536 bytes of rt.stack_bytes = 2097152",
        ),
        (
            RtConfig {
                queues: lwrd::rt::QueueConfig { commands: 0, ..Default::default() },
                ..config.clone()
            },
            "rt.queues.commands = 0",
        ),
    ];
    for (bad, message) in cases {
        let error = bad.validate().unwrap_err().to_string();
        assert!(error.starts_with(message), "{error:?} should start with {message:?}");
        let spawned = spawn("lwrd-rt-bad", &bad, || ()).unwrap_err();
        assert!(matches!(spawned, RtError::Config(_)), "{spawned:?}");
    }
}
