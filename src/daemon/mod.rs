//! The daemon: the FRI session state machine and its cycle (what `lwrd run` and `lwrd demo`
//! run on the real-time thread), independent of the transport so that it can be tested
//! against the simulated KRC in process. The real-time core: it knows the model, the
//! controller, the trajectories, the RT plumbing and the FRI datagrams, and nothing of
//! sockets, files or front ends (those are the rooms above it).

mod config;
mod cycle;
mod host;
mod session;

pub use config::{
    ConfigError, ControllerSection, DaemonConfig, ElasticSection, RobotSection, SILENCE_TIMEOUT,
    START_TIMEOUT, SafetySection, SessionSection,
};
pub use cycle::{
    CyclePhases, CycleRecord, Evidence, Exit, FAULT_EVIDENCE, FaultInput, FaultOutput, FaultReport,
    LoopCommand, LoopEnd, ModelCheck, SHUTDOWN_SILENCE, ScheduledPlan, Status, echo, fault_channel,
    run,
};
pub use host::{DEFAULT_SWITCH_LEAD, Daemon, DaemonError};

pub use session::{
    Cancel, Counters, Fault, GravityCompensation, LastRequest, N, Outcome, REORDER_WINDOW, Request,
    Session, SessionConfig, State, same_period,
};
