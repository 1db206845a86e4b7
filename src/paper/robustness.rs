//! How far the law holds on the flexible LWR (`lwrd paper robustness`): experiment #1 with
//! Table III and γ, on the elastic plant behind the KRC's joint-torque loop, as the joint
//! stiffness, the torque loop's gain, the armature the controller assumes, the control
//! period, an extra cycle of command delay, encoder noise (with and without the velocity
//! low-pass) and a payload the controller does not know vary — one at a time around the
//! nominal robot, and all at once in a Monte Carlo.
//!
//! Each case is one closed-loop run ([`Run::simulate`](super::Run::simulate) with a
//! [`Drive`]): *stable* when it completes with every level's error under
//! [`STABLE_BOUND`], *tracking* when also under [`ERROR_BOUND`]. Beside it, the sampled-data
//! gain check ([`GainCheck`]) of the controller's own (rigid) model at the start pose with
//! the case's period, latency and filter, margin 1: where the check says stable and the
//! simulation does not, the case counts as a disagreement. And the flexible check
//! ([`flexible_margin`]): the case's whole loop, springs and torque loop included,
//! linearised at rest at the start pose; its disagreements are counted apart.
//!
//! The cases are numbered (the one-at-a-time cases first, then the draws), and a draw
//! depends only on the seed and its number, so a study splits into shards (`--shard I/N`
//! takes the cases whose number is `I − 1` modulo `N`) whose rows, merged
//! ([`Study::merge`]), are those of one run: the summary is computed from the merged rows
//! alone.

use super::lwr::exp1;
use super::run::{Drive, Measurement, Run};
use super::{PaperError, Setup};
use crate::control::{Controller, GainCheck, SampledData};
use crate::model::{LWR_Q0, Payload};
use crate::sim::krc::{KrcConfig, PerJoint, TorqueLoopConfig};
use crate::sim::peer::ElasticConfig;
use crate::sim::{
    ELASTIC_STEP, ElasticJoints, FlexibleLoop, FlexibleMargin, Plant, flexible_margin,
};
use nalgebra::{Matrix3, SVector, Vector3};
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Largest error per level for a run to count as tracking: 1 cm, 0.05 rad, 0.05 rad
/// (about 40 times what the nominal flexible robot shows).
pub const ERROR_BOUND: [f64; 3] = [0.01, 0.05, 0.05];

/// Largest error per level for a run to count as stable: 10 cm, 1 rad, 1 rad. A loop that
/// goes beyond (within the run, torques saturated at the drives) has lost the task, not
/// just accuracy.
pub const STABLE_BOUND: [f64; 3] = [0.1, 1.0, 1.0];

/// Cutoff of the velocity low-pass in the noise-with-filter cases \[Hz\].
pub const FILTER_HZ: f64 = 100.0;

/// What varies, at one case.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Joint stiffness `K` of every joint [N·m/rad] (the drive damping keeps its ratio).
    pub stiffness: f64,
    /// The torque loop's gain `k_T` (`B_θ = B / (1 + k_T)`).
    pub torque_gain: f64,
    /// The armature the controller's model assumes per joint [kg·m²].
    pub armature: f64,
    /// Control period \[ms\].
    pub period_ms: u32,
    /// Extra periods of command delay.
    pub delay: usize,
    /// Encoder noise \[rad\] (standard deviation).
    pub noise_std: f64,
    /// Velocity low-pass cutoff \[Hz\] (`None`: plain differences).
    pub cutoff_hz: Option<f64>,
    /// A payload at the TCP the controller does not know \[kg\] (a 0.1 m cube's inertia).
    pub payload: f64,
}

impl Point {
    /// The nominal robot and daemon: `config/sim.toml`'s joints and loop, the shipped
    /// armature (0.01 kg·m²), 1 ms, no delay, no noise, plain differences, no payload.
    pub const NOMINAL: Self = Self {
        stiffness: 1e4,
        torque_gain: 2.0,
        armature: 0.01,
        period_ms: 1,
        delay: 0,
        noise_std: 0.0,
        cutoff_hz: None,
        payload: 0.0,
    };
}

/// The factors of the one-at-a-time study, each with its levels `(value, point)` (the
/// nominal among them).
pub fn factors() -> Vec<(&'static str, Vec<(f64, Point)>)> {
    let n = Point::NOMINAL;
    let vary =
        |f: &dyn Fn(f64) -> Point, values: &[f64]| values.iter().map(|&v| (v, f(v))).collect();
    vec![
        (
            "joint stiffness [N·m/rad]",
            vary(&|v| Point { stiffness: v, ..n }, &[1e3, 3e3, 5e3, 1e4, 2e4, 3e4]),
        ),
        (
            "torque gain k_T",
            vary(&|v| Point { torque_gain: v, ..n }, &[0.0, 0.5, 1.0, 1.5, 2.0, 5.0, 10.0]),
        ),
        (
            "assumed armature [kg·m²]",
            vary(&|v| Point { armature: v, ..n }, &[0.0, 0.003, 0.01, 0.03, 0.1]),
        ),
        ("control period [ms]", vary(&|v| Point { period_ms: v as u32, ..n }, &[1.0, 2.0])),
        ("command delay [cycles]", vary(&|v| Point { delay: v as usize, ..n }, &[0.0, 1.0])),
        (
            "encoder noise [rad], differences",
            vary(&|v| Point { noise_std: v, ..n }, &[0.0, 1e-5, 3e-5, 1e-4]),
        ),
        (
            "encoder noise [rad], 100 Hz low-pass",
            vary(
                &|v| Point { noise_std: v, cutoff_hz: Some(FILTER_HZ), ..n },
                &[0.0, 1e-5, 3e-5, 1e-4],
            ),
        ),
        ("unknown payload [kg]", vary(&|v| Point { payload: v, ..n }, &[0.0, 0.5, 1.0, 2.0, 3.0])),
    ]
}

/// Monte Carlo draw `index` of `seed`: every factor at once, `K` log-uniform in
/// [3e3, 3e4], `k_T` in [0, 10], the armature in [0, 0.1], the period 1 or 2 ms, 0 or 1
/// cycle of delay, noise in [0, 1e-4] rad, with or without the low-pass, a payload in
/// [0, 2] kg.
pub fn draw(seed: u64, index: u64) -> Point {
    let mut rng =
        rand::rngs::ChaCha8Rng::seed_from_u64(seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    Point {
        stiffness: 10f64.powf(rng.random_range(3e3f64.log10()..=3e4f64.log10())),
        torque_gain: rng.random_range(0.0..=10.0),
        armature: rng.random_range(0.0..=0.1),
        period_ms: if rng.random_bool(0.5) { 1 } else { 2 },
        delay: usize::from(rng.random_bool(0.5)),
        noise_std: rng.random_range(0.0..=1e-4),
        cutoff_hz: rng.random_bool(0.5).then_some(FILTER_HZ),
        payload: rng.random_range(0.0..=2.0),
    }
}

/// One case's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The case's number.
    pub index: usize,
    /// The one-at-a-time factor, or `None` for a Monte Carlo draw.
    pub factor: Option<String>,
    /// The factor's value there.
    pub value: Option<f64>,
    /// Where.
    pub point: Point,
    /// Completed with every level's error under [`STABLE_BOUND`].
    pub stable: bool,
    /// Stable with every level's error under [`ERROR_BOUND`].
    pub tracks: bool,
    /// Why not, if not (the simulation's failure, or the level over its bound).
    pub failure: Option<String>,
    /// Largest error per level (m, rad, rad) up to the end or the failure.
    pub max_error: Vec<f64>,
    /// Largest |τ| the controller asked for [N·m].
    pub max_torque: f64,
    /// The sampled-data check's smallest margin at the start pose; `None` where the
    /// controller's model puts the start pose under the singularity floor
    /// (`controller.min_pivot`: the daemon would fault there at once, and the check has no
    /// level to judge) — with no armature, level 2's pivot ratio there is 9.2e-3.
    pub check_margin: Option<f64>,
    /// The flexible loop's margin at the start pose ([`crate::sim::flexible_margin`]: the
    /// loop of this case linearised at rest, springs and torque loop included); `None`
    /// where it cannot be linearised.
    pub flexible_margin: Option<f64>,
}

impl Row {
    /// The check says stable (margin ≥ 1) where the flexible simulation does not.
    pub fn disagrees(&self) -> bool {
        self.check_margin.is_some_and(|m| m >= 1.0) && !self.stable
    }

    /// The flexible check says stable (margin ≥ 1) where the flexible simulation does not.
    pub fn flexible_disagrees(&self) -> bool {
        self.flexible_margin.is_some_and(|m| m >= 1.0) && !self.stable
    }
}

/// A case: its one-at-a-time factor and value (`None` for a draw), and its point.
pub type Case = (Option<(String, f64)>, Point);

/// A study's set-up: what every shard must share.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Monte Carlo draws.
    pub draws: usize,
    /// Their seed.
    pub seed: u64,
    /// Simulated time per run \[s\].
    pub duration: f64,
}

impl Plan {
    /// Every case: the one-at-a-time points (with their factor and value), then the draws.
    pub fn cases(&self) -> Vec<Case> {
        let mut cases: Vec<Case> = factors()
            .into_iter()
            .flat_map(|(name, points)| {
                points.into_iter().map(move |(v, p)| (Some((name.to_owned(), v)), p))
            })
            .collect();
        cases.extend((0..self.draws as u64).map(|i| (None, draw(self.seed, i))));
        cases
    }
}

/// A shard's (or a whole study's) rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Study {
    /// The set-up.
    pub plan: Plan,
    /// Cases in all.
    pub cases: usize,
    /// The rows this holds, by case number.
    pub rows: Vec<Row>,
}

/// `I/N` of `--shard`: this is shard `index` (1-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// 1..=count.
    pub index: usize,
    /// Shards in all, 1..=10 000.
    pub count: usize,
}

impl Shard {
    /// The whole study as one shard.
    pub const WHOLE: Self = Self { index: 1, count: 1 };

    /// Whether case (or draw) number `i` (0-based) is this shard's: `i ≡ index − 1`
    /// (mod `count`).
    pub fn holds(&self, i: usize) -> bool {
        i % self.count == self.index - 1
    }
}

/// The shards' numbered items as one set: every shard of the same `plan` (the first one's,
/// compared with `==`), each item (numbered by `index`) held exactly once, `total(plan)` of
/// them. Returns the plan and the items by number. [`Study::merge`] and the planar Monte
/// Carlo's merge ([`super::MonteCarloDraws::merge`]) both join their shards with it.
///
/// # Errors
/// [`PaperError::Usage`] for no shards, shards of different plans (naming both), an item
/// held twice or missing (naming it).
pub(crate) fn merge_parts<P: PartialEq + std::fmt::Debug, R>(
    parts: impl IntoIterator<Item = (P, Vec<R>)>,
    index: impl Fn(&R) -> usize,
    total: impl Fn(&P) -> usize,
) -> Result<(P, Vec<R>), PaperError> {
    let mut iter = parts.into_iter();
    let (plan, mut rows) = iter.next().ok_or_else(|| PaperError::Usage("no shards".into()))?;
    for (other, more) in iter {
        if other != plan {
            return Err(PaperError::Usage(format!(
                "shards of different studies: {plan:?} and {other:?}"
            )));
        }
        rows.extend(more);
    }
    rows.sort_by_key(&index);
    for (k, r) in rows.iter().enumerate() {
        let i = index(r);
        if i != k {
            let what = if i < k { "held twice" } else { "missing" };
            let case = if i < k { i } else { k };
            return Err(PaperError::Usage(format!("case {case} is {what} in the shards")));
        }
    }
    let total = total(&plan);
    if rows.len() != total {
        return Err(PaperError::Usage(format!("the shards hold {} of {total} cases", rows.len())));
    }
    Ok((plan, rows))
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("a shard is I/N with 1 ≤ I ≤ N ≤ 10000, got '{s}'");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) =
            (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if !(1..=10_000).contains(&count) || !(1..=count).contains(&index) {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

/// The flexible LWR of a case: the links of `model-lwr.toml` without armature, the
/// payload, `config/sim.toml`'s elastic joints with the case's stiffness (the drive damping
/// keeping its ratio), at the start pose, and the torque loop with the case's gain at
/// 3 kHz for a control period of `period` \[s\].
///
/// # Errors
/// A model file that does not load, or parameters the plant or the loop refuse.
pub fn flexible_robot(
    setup: &Setup,
    point: &Point,
    period: f64,
) -> Result<(Plant<7>, Drive<7>), PaperError> {
    let mut truth = setup.lwr_model("model-lwr.toml")?;
    truth.set_armature([0.0; 7])?;
    if point.payload > 0.0 {
        let side = 0.1;
        let i = point.payload * side * side / 6.0;
        let payload = Payload {
            mass: point.payload,
            com: Vector3::new(0.0, 0.0, 0.05),
            inertia: Matrix3::from_diagonal_element(i),
        };
        truth.set_payload(Some((truth.frame_id("tcp")?, payload)))?;
    }
    let nominal = ElasticConfig::default();
    let per_joint =
        |v: &PerJoint, key: &str| v.resolve(key).map_err(|e| PaperError::Usage(e.to_string()));
    let scale = point.stiffness / Point::NOMINAL.stiffness;
    let joints = ElasticJoints {
        stiffness: SVector::from_element(point.stiffness),
        damping: SVector::from(per_joint(&nominal.damping, "damping")?) * scale.sqrt(),
        motor_inertia: SVector::from(per_joint(&nominal.motor_inertia, "motor_inertia")?),
    };
    let mut plant = Plant::new(truth, SVector::from(LWR_Q0), SVector::zeros())?;
    plant.set_elastic(joints)?;
    // The simulated KRC's torque loop (its rate and damping), with the case's gain.
    let krc = KrcConfig::default();
    let ticks = (period * 1e3).round().max(1.0) as usize * krc.servo_ticks_per_ms as usize;
    let tick = period / ticks as f64;
    plant.set_substeps(plant.elastic_substeps(tick, ELASTIC_STEP, usize::MAX).unwrap_or(1));
    let config =
        TorqueLoopConfig { torque_gain: PerJoint::Uniform(point.torque_gain), ..krc.torque_loop };
    let spec =
        config.torque_loop(&joints.motor_inertia).map_err(|e| PaperError::Usage(e.to_string()))?;
    Ok((
        plant,
        Drive { control: spec.controller(&joints).map_err(crate::sim::SimError::from)?, ticks },
    ))
}

/// Case `point`'s closed loop: experiment #1 with Table III on the flexible robot, the
/// controller assuming the case's armature, for `plan.duration`.
///
/// # Errors
/// A configuration file that does not load or a parameter the plant refuses.
pub fn case_run(setup: &Setup, plan: &Plan, point: &Point) -> Result<Run<7>, PaperError> {
    let period = f64::from(point.period_ms) * 1e-3;
    let mut run = exp1(setup, false, plan.duration)?.swap_remove(0);
    // The controller: Table III on the shipped model with the armature it assumes.
    let mut model = setup.lwr_model("model-lwr.toml")?;
    model.set_armature([point.armature; 7])?;
    let hierarchy = setup.hierarchy("hierarchy-lwr.toml", &model)?;
    let mut controller = Controller::new(model, hierarchy, run.controller.law());
    run.trajectory.base = controller.hold(&SVector::from(LWR_Q0));
    run.controller = controller;
    let (plant, drive) = flexible_robot(setup, point, period)?;
    run.drive = Some(drive);
    run.plant = plant;
    run.period = period;
    run.delay = point.delay;
    run.measurement = Measurement::Robot { cutoff_hz: point.cutoff_hz, noise_std: point.noise_std };
    run.record = false;
    Ok(run)
}

/// The flexible check of `run` (a [`case_run`], or any run on the flexible robot) at the
/// start pose: its loop, springs and
/// torque loop included, linearised at rest ([`flexible_margin`]); `None` where it cannot
/// be linearised.
pub fn flexible_check(run: &Run<7>) -> Option<FlexibleMargin> {
    let drive = run.drive.as_ref()?;
    let sampling = FlexibleLoop {
        period: run.period,
        ticks: drive.ticks,
        delay: run.delay,
        velocity_cutoff_hz: match run.measurement {
            Measurement::Robot { cutoff_hz, .. } => cutoff_hz,
            Measurement::Ideal => None,
        },
    };
    flexible_margin(&run.plant, &drive.control, &run.controller, &sampling, &SVector::from(LWR_Q0))
        .ok()
}

/// Runs case `point` (number `index`).
///
/// # Errors
/// A configuration file that does not load or a parameter the plant refuses; an unstable
/// run is a row, not an error.
pub fn run_case(
    setup: &Setup,
    plan: &Plan,
    index: usize,
    factor: Option<(String, f64)>,
    point: Point,
) -> Result<Row, PaperError> {
    let period = f64::from(point.period_ms) * 1e-3;
    let mut run = case_run(setup, plan, &point)?;
    run.label = format!("case {index}");
    // The check of the controller's own model.
    let latency = if point.delay > 0 { period } else { SampledData::DEFAULT_LATENCY.min(period) };
    let sampled = SampledData::new(period, 1.0, point.cutoff_hz, latency, 1)?;
    let check = GainCheck::at_poses(
        run.controller.model(),
        run.controller.hierarchy(),
        run.controller.law(),
        &sampled,
        &[SVector::from(LWR_Q0)],
    );
    let check_margin = check.worst().map(|l| l.margin);
    let flexible_margin = flexible_check(&run).map(|m| m.gain_margin);
    let (stable, tracks, failure, max_error, max_torque) = match run.simulate() {
        Ok(outcome) => {
            let errors: Vec<f64> = outcome.summary.levels.iter().map(|l| l.max_error).collect();
            let over =
                |bound: [f64; 3]| errors.iter().zip(bound).position(|(e, b)| e.is_nan() || *e > b);
            let (unstable, lost) = (over(STABLE_BOUND), over(ERROR_BOUND));
            let failure = match (unstable, lost) {
                (Some(l), _) => Some(format!(
                    "unstable: level {} error {:.3e} > {}",
                    l + 1,
                    errors[l],
                    STABLE_BOUND[l]
                )),
                (None, Some(l)) => Some(format!(
                    "lost track: level {} error {:.3e} > {}",
                    l + 1,
                    errors[l],
                    ERROR_BOUND[l]
                )),
                (None, None) => None,
            };
            (unstable.is_none(), lost.is_none(), failure, errors, outcome.summary.max_torque)
        }
        Err(e) => (false, false, Some(e.to_string()), vec![f64::NAN; 3], f64::NAN),
    };
    let (factor, value) = factor.map_or((None, None), |(f, v)| (Some(f), Some(v)));
    Ok(Row {
        index,
        factor,
        value,
        point,
        stable,
        tracks,
        failure,
        max_error,
        max_torque,
        check_margin,
        flexible_margin,
    })
}

impl Study {
    /// Runs the cases of `shard` (all with `None`) on every core.
    ///
    /// # Errors
    /// The first case that cannot be set up.
    pub fn run(setup: &Setup, plan: Plan, shard: Option<Shard>) -> Result<Self, PaperError> {
        let cases = plan.cases();
        let shard = shard.unwrap_or(Shard::WHOLE);
        let mine: Vec<(usize, Case)> =
            cases.iter().cloned().enumerate().filter(|(i, _)| shard.holds(*i)).collect();
        let rows = mine
            .into_par_iter()
            .map(|(i, (factor, point))| run_case(setup, &plan, i, factor, point))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { plan, cases: cases.len(), rows })
    }

    /// The shards' rows as one study.
    ///
    /// # Errors
    /// [`PaperError::Usage`] for shards of different plans, a case held twice or missing.
    pub fn merge(shards: Vec<Self>) -> Result<Self, PaperError> {
        let parts = shards.into_iter().map(|s| ((s.plan, s.cases), s.rows));
        let ((plan, cases), rows) = merge_parts(parts, |r| r.index, |(_, cases)| *cases)?;
        Ok(Self { plan, cases, rows })
    }

    /// Whether this holds every case.
    pub fn complete(&self) -> bool {
        self.rows.len() == self.cases
    }
}

/// One factor of the one-at-a-time study.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FactorSummary {
    /// The factor.
    pub name: String,
    /// Its rows, in the order of its levels.
    pub rows: Vec<Row>,
    /// The nearest levels below and above the nominal value where the loop is unstable,
    /// if any.
    pub breaks_below: Option<f64>,
    /// See `breaks_below`.
    pub breaks_above: Option<f64>,
    /// The nearest levels below and above the nominal value where it loses track, if any.
    pub loses_track_below: Option<f64>,
    /// See `loses_track_below`.
    pub loses_track_above: Option<f64>,
}

/// The Monte Carlo's aggregates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DrawSummary {
    /// Draws.
    pub draws: usize,
    /// Stable draws.
    pub stable: usize,
    /// Draws that track (within [`ERROR_BOUND`]).
    pub tracking: usize,
    /// Stable draws with each period (1, 2 ms): `[stable, of]`.
    pub by_period: Vec<(u32, usize, usize)>,
    /// Stable draws with 0 and 1 cycle of delay.
    pub by_delay: Vec<(usize, usize, usize)>,
    /// Median and largest error per level over the stable draws.
    pub median_error: Vec<f64>,
    /// See `median_error`.
    pub max_error: Vec<f64>,
}

/// What a study found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The set-up.
    pub plan: Plan,
    /// The one-at-a-time study, factor by factor.
    pub factors: Vec<FactorSummary>,
    /// The Monte Carlo.
    pub montecarlo: DrawSummary,
    /// Cases where the sampled-data check said stable and the flexible simulation did not.
    pub disagreements: Vec<usize>,
    /// Cases where the flexible check said stable and the flexible simulation did not.
    pub flexible_disagreements: Vec<usize>,
}

impl Study {
    /// The summary of a complete study.
    ///
    /// # Errors
    /// [`PaperError::Usage`] if cases are missing (a shard: merge first).
    pub fn summary(&self) -> Result<Summary, PaperError> {
        if !self.complete() {
            return Err(PaperError::Usage(format!(
                "{} of {} cases: merge the shards first (lwrd paper merge)",
                self.rows.len(),
                self.cases
            )));
        }
        let mut factors: Vec<FactorSummary> = Vec::new();
        for row in self.rows.iter().filter(|r| r.factor.is_some()) {
            let name = row.factor.clone().unwrap_or_default();
            match factors.last_mut() {
                Some(f) if f.name == name => f.rows.push(row.clone()),
                _ => factors.push(FactorSummary {
                    name,
                    rows: vec![row.clone()],
                    breaks_below: None,
                    breaks_above: None,
                    loses_track_below: None,
                    loses_track_above: None,
                }),
            }
        }
        for f in &mut factors {
            let nominal = f.rows.iter().position(|r| r.point == Point::NOMINAL).unwrap_or(0);
            let below = |bad: fn(&Row) -> bool| {
                f.rows[..nominal].iter().rev().find(|r| bad(r)).and_then(|r| r.value)
            };
            let above = |bad: fn(&Row) -> bool| {
                f.rows[nominal + 1..].iter().find(|r| bad(r)).and_then(|r| r.value)
            };
            (f.breaks_below, f.breaks_above) = (below(|r| !r.stable), above(|r| !r.stable));
            (f.loses_track_below, f.loses_track_above) =
                (below(|r| !r.tracks), above(|r| !r.tracks));
        }
        let draws: Vec<&Row> = self.rows.iter().filter(|r| r.factor.is_none()).collect();
        let stable: Vec<&&Row> = draws.iter().filter(|r| r.stable).collect();
        let count = |f: &dyn Fn(&Row) -> bool| {
            (
                draws.iter().filter(|r| f(r) && r.stable).count(),
                draws.iter().filter(|r| f(r)).count(),
            )
        };
        let by_period = [1, 2]
            .iter()
            .map(|&p| {
                let (s, n) = count(&|r| r.point.period_ms == p);
                (p, s, n)
            })
            .collect();
        let by_delay = [0, 1]
            .iter()
            .map(|&d| {
                let (s, n) = count(&|r| r.point.delay == d);
                (d, s, n)
            })
            .collect();
        let level = |i: usize| {
            let mut e: Vec<f64> = stable.iter().map(|r| r.max_error[i]).collect();
            e.sort_by(f64::total_cmp);
            (e.get(e.len() / 2).copied().unwrap_or(f64::NAN), e.last().copied().unwrap_or(f64::NAN))
        };
        let montecarlo = DrawSummary {
            draws: draws.len(),
            stable: stable.len(),
            tracking: draws.iter().filter(|r| r.tracks).count(),
            by_period,
            by_delay,
            median_error: (0..3).map(|i| level(i).0).collect(),
            max_error: (0..3).map(|i| level(i).1).collect(),
        };
        let disagreements = self.rows.iter().filter(|r| r.disagrees()).map(|r| r.index).collect();
        let flexible_disagreements =
            self.rows.iter().filter(|r| r.flexible_disagrees()).map(|r| r.index).collect();
        Ok(Summary {
            plan: self.plan.clone(),
            factors,
            montecarlo,
            disagreements,
            flexible_disagreements,
        })
    }
}
