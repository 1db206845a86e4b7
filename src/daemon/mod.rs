//! The daemon: the FRI session state machine and its cycle (what `lwrd run` and `lwrd demo`
//! run on the real-time thread), independent of the transport so that it can be tested
//! against the simulated KRC in process.

mod session;

pub use session::{
    Counters, Fault, GravityCompensation, N, Request, Session, SessionConfig, State, krl,
};
