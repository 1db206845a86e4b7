//! The planner: the worker thread that does the socket's work whose cost grows with the
//! input or waits on the disk — parsing an upload, building and densely checking its plan,
//! preparing a plan to start (its approach built and checked, and the copy the daemon keeps
//! of what runs), the sampled-data check of new gains (tens of ms on the LWR) and, when it
//! passes, their flexible check over `[robot.elastic]` (tens of ms with the defaults), opening a
//! recording's first file and finishing a recording (its queue written out, the file
//! closed) — so that the hub goes on answering, publishing the status and feeding the
//! watchdog meanwhile. Jobs are done one at a time, in the order they came; each comes back
//! to the hub as a [`Done`] with the reply it owes.

use super::hub::trajectory_error;
use super::protocol::{ErrorCode, RpcError, UploadParams};
use crate::control::{
    ControlError, Desired, ElasticRange, FlexibleCheck, GainCheck, Gains, Hierarchy, Law,
    SampledData,
};
use crate::daemon::{N, Status};
use crate::model::Model;
use crate::record::{RecordConfig, RecordError, RecordSummary, Recorder, RecordingInfo};
use crate::rt::Backlog;
use crate::trajectory::{Plan, Summary, TrajectoryError, TrajectoryLimits, Upload};
use serde_json::Value;
use std::sync::{Arc, Mutex, mpsc};
use tokio::sync::oneshot;

/// An uploaded plan, kept by the hub and used by the planner (only the planner locks it: a
/// plan caches its last segment, so it is not `Sync`).
pub(super) type SharedPlan = Arc<Mutex<Plan<N>>>;

/// Where a request's answer goes.
pub(super) type Reply = oneshot::Sender<Result<Value, RpcError>>;

/// Work for the planner.
pub(super) enum Job {
    /// Parse, build and check an upload; `taught`: the beginning of a `teach` answer whose
    /// recorded motion this is.
    Upload { params: UploadParams, taught: Option<Box<Value>>, reply: Reply },
    /// Make the plan of trajectory `id` begin at `from`, directly or over an approach of
    /// `blend` seconds.
    Start { id: u64, plan: SharedPlan, from: Box<Desired<N>>, blend: Option<f64>, start: Started },
    /// Run the sampled-data check of `gains`, then (if it passes) the flexible one.
    Gains(Box<NewGains>),
    /// Check `gains` (those in force) at the FRI period the KRC reports \[s\]; if they pass,
    /// later gains are checked at it.
    Period { period: f64, gains: Box<Gains<N>> },
    /// Open a recording (its directory, first file, queue and thread).
    Open { config: Box<RecordConfig>, info: Box<RecordingInfo>, backlog: Backlog, reply: Reply },
    /// Finish `recorder` with `last` as its closing status; `answer` is the reply's
    /// beginning.
    Close { recorder: Box<Recorder>, last: Box<Status>, answer: Value, reply: Reply },
}

/// New gains to check, and what the hub needs back to set them.
pub(super) struct NewGains {
    /// The gains (every level).
    pub gains: Gains<N>,
    /// Their ramp [s].
    pub ramp: f64,
    /// The levels the request named, in its order (to point at the one that failed).
    pub named: Vec<usize>,
    /// The answer.
    pub reply: Reply,
}

/// What the hub keeps of a start while it is prepared, and gets back with it.
pub(super) struct Started {
    /// The switch time on the running trajectory, if one runs.
    pub after: Option<f64>,
    /// The duration of what will run [s].
    pub duration: f64,
    /// The hub's count of holds, stops and disengages when the start was asked for.
    pub epoch: u64,
    /// The answer.
    pub reply: Reply,
}

/// A job done.
pub(super) enum Done {
    /// An upload's plan and summary, or what was wrong; `taught` as given.
    Upload {
        result: Result<(Plan<N>, Summary), RpcError>,
        taught: Option<Box<Value>>,
        reply: Reply,
    },
    /// A plan to hand to the RT thread and the copy to keep of it, or what was wrong.
    Start { id: u64, result: Result<(Plan<N>, Plan<N>), RpcError>, start: Started },
    /// The checks of new gains (the rigid one, then the flexible one), passed or not.
    Gains { result: Result<(GainCheck, FlexibleCheck), RpcError>, gains: Box<NewGains> },
    /// The checks at a new FRI period: passed, or why not (naming the period).
    Period { period: f64, result: Result<(), String> },
    /// A recording opened with `config`, or why not.
    Open { result: Result<Box<Recorder>, RpcError>, config: Box<RecordConfig>, reply: Reply },
    /// A recording finished, or why not.
    Close { result: Result<RecordSummary, RpcError>, answer: Value, reply: Reply },
}

/// What the planner checks and builds against (its own copies, taken when it starts).
pub(super) struct Basis {
    /// The hierarchy (its tasks; the gains in a check are the request's).
    pub hierarchy: Hierarchy<N>,
    /// The robot model.
    pub model: Model<N>,
    /// `[trajectory]`.
    pub limits: TrajectoryLimits,
    /// The control law, for the gain check.
    pub law: Law,
    /// The loop's period, latency and margins, for the gain check.
    pub sampled: SampledData,
    /// The elastic joints and torque loop, for the flexible check.
    pub elastic: ElasticRange<N>,
}

/// The planner thread's handle; the thread ends when this is dropped (after the job it is
/// doing).
pub(super) struct Planner {
    jobs: mpsc::Sender<Job>,
    done: mpsc::Receiver<Done>,
    /// Uploads handed over and not come back yet.
    pub uploads_in_flight: usize,
}

impl Planner {
    /// Starts the thread with its own copies of what plans are built and gains checked
    /// against.
    ///
    /// # Panics
    /// If the thread cannot be spawned.
    pub(super) fn spawn(basis: Basis) -> Self {
        let (jobs, inbox) = mpsc::channel::<Job>();
        let (outbox, done) = mpsc::channel();
        std::thread::Builder::new()
            .name("lwrd-planner".into())
            .spawn(move || {
                let Basis { hierarchy, model, limits, law, mut sampled, elastic } = basis;
                // The rigid check (the fast first filter), then the flexible one.
                let check = |gains: &Gains<N>, sampled: &SampledData| {
                    let mut checked = hierarchy.clone();
                    checked.set_gains(gains);
                    let rigid = GainCheck::run(&model, &checked, law, sampled);
                    rigid.verify()?;
                    let flexible = FlexibleCheck::run(&model, &checked, law, sampled, &elastic)?;
                    flexible.verify()?;
                    Ok::<_, ControlError>((rigid, flexible))
                };
                for job in inbox {
                    let done = match job {
                        Job::Upload { params, taught, reply } => {
                            let result = guarded(ErrorCode::InvalidTrajectory, || {
                                build(params, &hierarchy, &model, &limits)
                            });
                            Done::Upload { result, taught, reply }
                        }
                        Job::Start { id, plan, from, blend, start } => {
                            let result = guarded(ErrorCode::InvalidTrajectory, || {
                                let plan =
                                    plan.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                                match blend {
                                    Some(seconds) => {
                                        plan.with_approach(&from, seconds).map(|p| p.0)
                                    }
                                    None => plan.begin(&from),
                                }
                                .map(|plan| {
                                    let copy = plan.clone();
                                    (plan, copy)
                                })
                                .map_err(|e| trajectory_error(&e, "params.trajectory"))
                            });
                            Done::Start { id, result, start }
                        }
                        Job::Gains(gains) => {
                            let result = guarded(ErrorCode::InvalidGains, || {
                                check(&gains.gains, &sampled)
                                    .map_err(|e| margin_error(&e, &gains.named))
                            });
                            Done::Gains { result, gains }
                        }
                        Job::Period { period, gains } => {
                            let invalid = |e: ControlError| {
                                RpcError::new(ErrorCode::InvalidGains, e.to_string())
                            };
                            let result = guarded(ErrorCode::InvalidGains, || {
                                let at = sampled.at_period(period).map_err(invalid)?;
                                check(&gains, &at).map_err(invalid)?;
                                Ok(at)
                            });
                            let result = result.map(|at| sampled = at).map_err(|e| e.message);
                            Done::Period { period, result }
                        }
                        Job::Open { config, info, backlog, reply } => {
                            let result = guarded(ErrorCode::RecordingFailed, || {
                                Recorder::spawn(&config, *info, &backlog)
                                    .map(Box::new)
                                    .map_err(recording_failed)
                            });
                            Done::Open { result, config, reply }
                        }
                        Job::Close { recorder, last, answer, reply } => {
                            let result = guarded(ErrorCode::RecordingFailed, || {
                                recorder.finish(&last).map_err(recording_failed)
                            });
                            Done::Close { result, answer, reply }
                        }
                    };
                    if outbox.send(done).is_err() {
                        break; // the hub is gone
                    }
                }
            })
            .expect("spawning the planner thread");
        Self { jobs, done, uploads_in_flight: 0 }
    }

    /// Hands `job` over.
    pub(super) fn submit(&mut self, job: Job) {
        if matches!(job, Job::Upload { .. }) {
            self.uploads_in_flight += 1;
        }
        // The thread ends only when `jobs` is dropped (a panic in a job is caught there).
        self.jobs.send(job).expect("the planner thread runs while the hub does");
    }

    /// A job done, if one is.
    pub(super) fn try_done(&mut self) -> Option<Done> {
        let done = self.done.try_recv().ok()?;
        if matches!(done, Done::Upload { .. }) {
            self.uploads_in_flight -= 1;
        }
        Some(done)
    }
}

/// `f`'s result, or an error with `code` if it panicked (a bug: the planner goes on with
/// the next job).
fn guarded<T>(code: ErrorCode, f: impl FnOnce() -> Result<T, RpcError>) -> Result<T, RpcError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|_| {
        Err(RpcError::new(
            code,
            "the planner panicked on this request (a bug in lwrd: please report the request)",
        ))
    })
}

/// A failed gain check as `invalid_gains`, pointing at the request's entry for the level
/// (`named`: the levels the request named, in its order); a failed flexible check, which
/// names a corner of `[robot.elastic]` and no level, at `params.levels`.
fn margin_error(e: &ControlError, named: &[usize]) -> RpcError {
    let level = match e {
        ControlError::GainMargin { level, .. } => *level,
        _ => 0,
    };
    let at = named
        .iter()
        .position(|&l| l == level)
        .map_or("params.levels".to_owned(), |k| format!("params.levels[{}]", k + 1));
    RpcError::at(ErrorCode::InvalidGains, at, e.to_string())
}

/// A recorder's error as `recording_failed`.
fn recording_failed(e: RecordError) -> RpcError {
    RpcError::new(ErrorCode::RecordingFailed, e.to_string())
}

/// An upload's plan: parsed (JSON or CSV) and built against the hierarchy, model and limits.
///
/// A refusal of JSON names the field (`params.trajectory.points[2].q[4]`); of CSV, the field
/// is `params.csv` and the message names the cell, `not_finite: line 4, column q4 = NaN: …`
/// (the trajectory error's field is the cell, [`TrajectoryError::field`]).
fn build(
    params: UploadParams,
    hierarchy: &Hierarchy<N>,
    model: &Model<N>,
    limits: &TrajectoryLimits,
) -> Result<(Plan<N>, Summary), RpcError> {
    let (upload, refused): (_, fn(TrajectoryError) -> RpcError) =
        match (params.trajectory, params.csv) {
            (Some(doc), None) => (Upload::from_json(&doc.to_string(), limits), |e| {
                trajectory_error(&e, "params.trajectory")
            }),
            (None, Some(csv)) => (Upload::from_csv(&csv, N, limits), |e| RpcError {
                field: Some("params.csv".into()),
                ..trajectory_error(&e, "params.csv")
            }),
            _ => {
                return Err(RpcError::at(
                    ErrorCode::InvalidParams,
                    "params",
                    "give exactly one of \"trajectory\" (JSON) and \"csv\"",
                ));
            }
        };
    Plan::build(&upload.map_err(refused)?, hierarchy, model, limits).map_err(refused)
}
