//! The validated plan: one piecewise quintic track per hierarchy level, built and checked off
//! the real-time thread, evaluated on it.

use super::TrajectoryError;
use super::limits::TrajectoryLimits;
use super::segment::{RotationKnot, Track, VectorKnot, knot_velocity, rotation_between};
use super::upload::{JointUpload, LevelUpload, Upload, Waypoint};
use crate::control::{Desired, Hierarchy, Task, wrap_angle};
use crate::model::{FrameKinematics, Model};
use nalgebra::{Quaternion, SMatrix, SVector, UnitQuaternion, Vector3};
use serde::Serialize;

/// The spacing of the dense check of a built plan against its bounds \[s\]: the control period.
pub const CHECK_PERIOD: f64 = 1e-3;

/// Largest deviation of a quaternion's norm from 1 that is accepted (and normalised away).
pub const UNIT_TOLERANCE: f64 = 1e-6;

/// The kind of a level's task, which decides its coordinates, units and bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// Translation along some base axes \[m\].
    Translation,
    /// Full orientation (unit quaternion; angular velocity) \[rad\].
    Orientation,
    /// Rotation about the base z axis \[rad\].
    PlanarOrientation,
    /// Joint positions \[rad\].
    Joints,
}

impl Kind {
    fn of(task: &Task) -> Self {
        match task {
            Task::Translation { .. } => Kind::Translation,
            Task::Orientation { .. } => Kind::Orientation,
            Task::PlanarOrientation { .. } => Kind::PlanarOrientation,
            Task::Joints { .. } => Kind::Joints,
        }
    }

    /// Units of position, velocity and acceleration.
    pub fn units(self) -> [&'static str; 3] {
        match self {
            Kind::Translation => ["m", "m/s", "m/s²"],
            _ => ["rad", "rad/s", "rad/s²"],
        }
    }

    /// The `[trajectory]` table of its bounds.
    fn limits_key(self) -> &'static str {
        match self {
            Kind::Translation => "translation",
            Kind::Orientation | Kind::PlanarOrientation => "orientation",
            Kind::Joints => "joints",
        }
    }
}

/// Which form the plan was uploaded in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Form {
    /// Waypoints per hierarchy level.
    Levels,
    /// Joint-space points, mapped onto the levels by forward kinematics.
    Joints,
}

/// What the plan holds one level to, and what it was built from.
#[derive(Debug, Clone)]
struct LevelSpec {
    /// 1-based level number.
    level: usize,
    name: String,
    kind: Kind,
    offset: usize,
    dim: usize,
    /// `{"hold": true}`: one knot, anchored at the start.
    hold: bool,
    /// Waypoints given (points of the joint-space form).
    waypoints: usize,
    /// Speed bound: of the norm (one value) or per joint (joint levels).
    velocity: Vec<f64>,
    /// Acceleration bound: of the norm or of every joint.
    acceleration: f64,
    /// Start tolerance.
    tolerance: f64,
    /// Joint levels: each coordinate's joint name and position limits.
    joints: Vec<(String, f64, f64)>,
}

/// Peaks of one level in a plan's summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LevelSummary {
    /// 1-based level number.
    pub level: usize,
    /// The level's name in the hierarchy.
    pub name: String,
    /// Its task kind.
    pub kind: Kind,
    /// Held at its value at the start.
    pub hold: bool,
    /// Waypoints given (the joint-space form: its points).
    pub waypoints: usize,
    /// Quintic segments built.
    pub segments: usize,
    /// Peak speed over the dense check: `|ẋ|` (translation, `|ω|` orientation) or the
    /// largest joint speed (joint levels).
    pub peak_velocity: f64,
    /// Unit of `peak_velocity`.
    pub velocity_unit: &'static str,
    /// Peak acceleration, the same norm.
    pub peak_acceleration: f64,
    /// Unit of `peak_acceleration`.
    pub acceleration_unit: &'static str,
}

/// What a built plan is: form, duration and per-level peaks (for the upload's reply).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The upload's form.
    pub form: Form,
    /// Duration \[s\] (the last waypoint's time, plus any approach).
    pub duration: f64,
    /// Segments of all levels.
    pub segments: usize,
    /// One entry per level.
    pub levels: Vec<LevelSummary>,
}

/// A validated, preallocated piecewise-polynomial plan for every level of a hierarchy.
///
/// Build it with [`Plan::build`] (off the real-time thread), make it start from the current
/// desired values with [`Plan::begin`] or [`Plan::with_approach`], then evaluate it with
/// [`Plan::at`] every cycle.
#[derive(Debug, Clone)]
pub struct Plan<const N: usize> {
    form: Form,
    duration: f64,
    tracks: Vec<Track>,
    levels: Vec<LevelSpec>,
    max_segments: usize,
    /// Longest approach [s] (`trajectory.max_approach`).
    max_approach: f64,
}

/// The value's length and finiteness.
fn check_values(
    field: &str,
    values: &[f64],
    expected: usize,
    what: &str,
) -> Result<(), TrajectoryError> {
    if values.len() != expected {
        return Err(TrajectoryError::Length {
            field: field.into(),
            len: values.len(),
            expected,
            what: what.into(),
        });
    }
    if let Some((k, &v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(TrajectoryError::NotFinite { field: format!("{field}[{}]", k + 1), value: v });
    }
    Ok(())
}

/// Finite, ≥ 0 for the first and strictly later than `previous` otherwise, at most `max`.
fn check_time(field: &str, t: f64, previous: Option<f64>, max: f64) -> Result<(), TrajectoryError> {
    if !t.is_finite() {
        return Err(TrajectoryError::NotFinite { field: field.into(), value: t });
    }
    if t > max {
        return Err(TrajectoryError::TooLong { field: field.into(), t, max });
    }
    let ok = match previous {
        None => t >= 0.0,
        Some(p) => t > p,
    };
    if ok { Ok(()) } else { Err(TrajectoryError::Time { field: field.into(), t, previous }) }
}

/// Velocity or acceleration at the first or last waypoint, when given, must be zero.
fn check_rest(field: &str, values: Option<&Vec<f64>>) -> Result<(), TrajectoryError> {
    match values {
        Some(v) if v.iter().any(|&x| x != 0.0) => {
            Err(TrajectoryError::MovingBoundary { field: field.into(), value: v.clone() })
        }
        _ => Ok(()),
    }
}

/// A joint value within its limits; `field` names it (made only for the error).
fn check_joint(
    field: impl FnOnce() -> String,
    (name, lower, upper): &(String, f64, f64),
    value: f64,
    t: f64,
) -> Result<(), TrajectoryError> {
    if value < *lower || value > *upper {
        return Err(TrajectoryError::JointLimit {
            field: field(),
            joint: name.clone(),
            value,
            lower: *lower,
            upper: *upper,
            t,
        });
    }
    Ok(())
}

/// Velocities of interior knots without given ones, by [`knot_velocity`]; zero at the ends.
fn rule_velocity(times: &[f64], x: &[Vec<f64>], j: usize, r: usize) -> f64 {
    if j == 0 || j + 1 == times.len() {
        0.0
    } else {
        knot_velocity((times[j - 1], x[j - 1][r]), (times[j], x[j][r]), (times[j + 1], x[j + 1][r]))
    }
}

/// The desired values of every level at `(q, q̇, q̈)`: `x(q)`, `A q̇`, `A q̈ + Ȧ q̇`.
fn forward_kinematics<const N: usize>(
    hierarchy: &Hierarchy<N>,
    model: &Model<N>,
    q: &SVector<f64, N>,
    dq: &SVector<f64, N>,
    ddq: &SVector<f64, N>,
) -> Desired<N> {
    let frame = hierarchy.frame().map(|id| {
        let kinematics = model.kinematics(q, dq);
        let (mut jacobian, mut jacobian_dot) = (SMatrix::zeros(), SMatrix::zeros());
        let pose = kinematics.frame_jacobians(model, id, &mut jacobian, &mut jacobian_dot);
        FrameKinematics { pose, jacobian, jacobian_dot }
    });
    let mut d = Desired::default();
    let (mut a, mut a_dot) = (SMatrix::zeros(), SMatrix::zeros());
    for (i, level) in hierarchy.levels().iter().enumerate() {
        level.task.rows(level.offset, q, frame.as_ref(), &mut a, &mut a_dot, &mut d.x);
        if let Some(f) = &frame {
            d.orientation[i] = UnitQuaternion::from_rotation_matrix(&f.pose.rotation);
        }
    }
    d.dx = a * dq;
    d.ddx = a * ddq + a_dot * dq;
    d
}

impl<const N: usize> Plan<N> {
    /// Checks `upload` against `hierarchy`, `model` and `limits` and builds its plan: per
    /// level quintic segments (see [the module docs](super) for the rules), then a dense check
    /// every [`CHECK_PERIOD`] of joint positions, speeds and accelerations.
    ///
    /// # Errors
    /// A [`TrajectoryError`] naming the level, waypoint and value at fault (see its variants;
    /// for a CSV upload the line and column, see [`TrajectoryError::field`]); `limits`
    /// themselves are validated first ([`TrajectoryLimits::validate`]).
    pub fn build(
        upload: &Upload,
        hierarchy: &Hierarchy<N>,
        model: &Model<N>,
        limits: &TrajectoryLimits,
    ) -> Result<(Self, Summary), TrajectoryError> {
        limits.validate()?;
        let levels: Vec<LevelSpec> = hierarchy
            .levels()
            .iter()
            .enumerate()
            .map(|(i, level)| {
                let kind = Kind::of(&level.task);
                let joints = match &level.task {
                    Task::Joints { joints } => joints
                        .iter()
                        .map(|&k| {
                            let j = &model.joints()[k];
                            (j.name.clone(), j.limits.lower, j.limits.upper)
                        })
                        .collect(),
                    _ => Vec::new(),
                };
                let (velocity, acceleration, tolerance) = match (&level.task, kind) {
                    (Task::Joints { joints }, _) => (
                        joints
                            .iter()
                            .map(|&k| {
                                model.joints()[k].limits.velocity * limits.joints.velocity_fraction
                            })
                            .collect(),
                        limits.joints.acceleration,
                        limits.joints.start_tolerance,
                    ),
                    (_, Kind::Translation) => (
                        vec![limits.translation.velocity],
                        limits.translation.acceleration,
                        limits.translation.start_tolerance,
                    ),
                    _ => (
                        vec![limits.orientation.velocity],
                        limits.orientation.acceleration,
                        limits.orientation.start_tolerance,
                    ),
                };
                LevelSpec {
                    level: i + 1,
                    name: level.name.clone(),
                    kind,
                    offset: level.offset,
                    dim: level.dim(),
                    hold: false,
                    waypoints: 0,
                    velocity,
                    acceleration,
                    tolerance,
                    joints,
                }
            })
            .collect();
        Self::build_levels(upload, hierarchy, model, limits, levels).map_err(|e| match upload {
            // From CSV: the errors name the line and column rather than the point's field.
            Upload::Joints(joints) => joints.locate(e),
            Upload::Levels(_) => e,
        })
    }

    /// [`Plan::build`] once the levels' bounds are known.
    fn build_levels(
        upload: &Upload,
        hierarchy: &Hierarchy<N>,
        model: &Model<N>,
        limits: &TrajectoryLimits,
        mut levels: Vec<LevelSpec>,
    ) -> Result<(Self, Summary), TrajectoryError> {
        let (form, tracks) = match upload {
            Upload::Levels(uploads) => (Form::Levels, level_tracks(uploads, &mut levels, limits)?),
            Upload::Joints(joints) => {
                (Form::Joints, joint_tracks(joints, hierarchy, model, &mut levels, limits)?)
            }
        };
        let duration = tracks.iter().map(Track::end_time).fold(0.0, f64::max);
        let plan = Self {
            form,
            duration,
            tracks,
            levels,
            max_segments: limits.max_segments,
            max_approach: limits.max_approach,
        };
        plan.check_segments()?;
        let summary = plan.check()?;
        Ok((plan, summary))
    }

    /// The desired values of every level at `t` \[s\] since the plan's start: before a level's
    /// first waypoint and after its last it holds that waypoint at rest.
    ///
    /// # Real-time
    /// No allocation, no locks, no system calls. O(1) for increasing `t` (each level caches
    /// its last segment), O(log segments) after a jump. A `NaN` time gives the start.
    pub fn at(&self, t: f64) -> Desired<N> {
        let mut d = Desired::default();
        for track in &self.tracks {
            track.write(t, &mut d);
        }
        d
    }

    /// Duration \[s\].
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The upload's form.
    pub fn form(&self) -> Form {
        self.form
    }

    /// The values at the start (`at(0)`), at rest.
    pub fn start(&self) -> Desired<N> {
        self.at(0.0)
    }

    /// The values at the end (`at(duration)`), at rest.
    pub fn end(&self) -> Desired<N> {
        self.at(self.duration)
    }

    /// Distance of the plan's start from `current`, per level: translation `|Δx|` \[m\],
    /// orientation the rotation angle \[rad\], planar angle `|Δθ|` wrapped to [0, π] \[rad\],
    /// joints the largest `|Δq_k|` \[rad\]; 0 for `hold` levels.
    pub fn start_deviation(&self, current: &Desired<N>) -> Vec<f64> {
        let start = self.start();
        self.levels
            .iter()
            .enumerate()
            .map(|(i, spec)| {
                let (o, m) = (spec.offset, spec.dim);
                let delta = start.x.rows(o, m) - current.x.rows(o, m);
                match spec.kind {
                    _ if spec.hold => 0.0,
                    Kind::Translation => delta.norm(),
                    Kind::Orientation => {
                        rotation_between(&current.orientation[i], &start.orientation[i]).norm()
                    }
                    Kind::PlanarOrientation => wrap_angle(delta[0]).abs(),
                    Kind::Joints => delta.amax(),
                }
            })
            .collect()
    }

    /// The plan to run from `current` without an approach: `hold` levels take their values
    /// from `current`, and every level must start within its start tolerance of `current`.
    ///
    /// # Errors
    /// [`TrajectoryError::StartDeviation`] naming the first level too far away, its distance
    /// and the tolerance.
    pub fn begin(&self, current: &Desired<N>) -> Result<Self, TrajectoryError> {
        let mut plan = self.clone();
        plan.anchor(current);
        for (i, (spec, distance)) in
            plan.levels.iter().zip(plan.start_deviation(current)).enumerate()
        {
            if distance > spec.tolerance {
                return Err(TrajectoryError::StartDeviation {
                    field: format!("levels[{}]", i + 1),
                    name: spec.name.clone(),
                    distance,
                    tolerance: spec.tolerance,
                    unit: spec.kind.units()[0],
                    key: spec.kind.limits_key(),
                });
            }
        }
        Ok(plan)
    }

    /// The plan with an approach of `seconds` prepended: every level moves by a quintic
    /// (orientation: the rotation-vector quintic, SLERP when at rest) from `from`'s position,
    /// velocity and acceleration to the plan's start at rest, then follows the plan `seconds`
    /// later. `hold` levels take their values from `from`; a planar angle approaches the
    /// nearest of its start's 2π-equivalents. The bounds are checked again.
    ///
    /// # Errors
    /// [`TrajectoryError::Approach`] unless `seconds` is positive, finite and at most
    /// `trajectory.max_approach` (the check of the approach takes a step per millisecond); the bound and
    /// joint-limit errors of [`Plan::build`] when the approach is too fast or leaves the joint
    /// range.
    pub fn with_approach(
        &self,
        from: &Desired<N>,
        seconds: f64,
    ) -> Result<(Self, Summary), TrajectoryError> {
        if !(seconds.is_finite() && seconds > 0.0 && seconds <= self.max_approach) {
            return Err(TrajectoryError::Approach { seconds, max: self.max_approach });
        }
        let mut plan = self.clone();
        plan.anchor(from);
        let start = plan.start();
        let mut from = *from;
        for spec in plan.levels.iter().filter(|s| s.kind == Kind::PlanarOrientation) {
            let o = spec.offset;
            from.x[o] = start.x[o] + wrap_angle(from.x[o] - start.x[o]);
        }
        for (track, spec) in plan.tracks.iter_mut().zip(&plan.levels) {
            if !spec.hold {
                track.prepend_approach(&from, seconds);
            }
        }
        plan.duration += seconds;
        plan.check_segments()?;
        let summary = plan.check()?;
        Ok((plan, summary))
    }

    /// `hold` levels take their values from `desired`.
    fn anchor(&mut self, desired: &Desired<N>) {
        for (track, spec) in self.tracks.iter_mut().zip(&self.levels) {
            if spec.hold {
                track.anchor(desired);
            }
        }
    }

    fn check_segments(&self) -> Result<(), TrajectoryError> {
        let count: usize = self.tracks.iter().map(Track::segments).sum();
        if count > self.max_segments {
            return Err(TrajectoryError::TooManySegments { count, max: self.max_segments });
        }
        Ok(())
    }

    /// The dense check every [`CHECK_PERIOD`]: joint positions within their limits, speeds and
    /// accelerations within the bounds; the peaks.
    fn check(&self) -> Result<Summary, TrajectoryError> {
        let steps = (self.duration / CHECK_PERIOD).ceil() as usize;
        let mut peaks = vec![(0.0f64, 0.0f64); self.levels.len()];
        for s in 0..=steps {
            let t = (s as f64 * CHECK_PERIOD).min(self.duration);
            let d = self.at(t);
            for (i, spec) in self.levels.iter().enumerate() {
                if spec.hold {
                    continue;
                }
                let (o, m) = (spec.offset, spec.dim);
                let field = || format!("levels[{}]", i + 1);
                let [_, vu, au] = spec.kind.units();
                let exceeded = |what: String, value: f64, max: f64, velocity: bool| {
                    let (field, unit) = (field(), if velocity { vu } else { au });
                    if velocity {
                        TrajectoryError::VelocityLimit { field, what, value, max, unit, t }
                    } else {
                        TrajectoryError::AccelerationLimit { field, what, value, max, unit, t }
                    }
                };
                let level = || format!("level {} ({})", i + 1, spec.name);
                let (v, a) = if spec.kind == Kind::Joints {
                    for r in 0..m {
                        let joint = &spec.joints[r];
                        check_joint(field, joint, d.x[o + r], t)?;
                        let what = || format!("joint {} of {}", joint.0, level());
                        if d.dx[o + r].abs() > spec.velocity[r] {
                            return Err(exceeded(what(), d.dx[o + r], spec.velocity[r], true));
                        }
                        if d.ddx[o + r].abs() > spec.acceleration {
                            return Err(exceeded(what(), d.ddx[o + r], spec.acceleration, false));
                        }
                    }
                    (d.dx.rows(o, m).amax(), d.ddx.rows(o, m).amax())
                } else {
                    let (v, a) = (d.dx.rows(o, m).norm(), d.ddx.rows(o, m).norm());
                    if v > spec.velocity[0] {
                        return Err(exceeded(level(), v, spec.velocity[0], true));
                    }
                    if a > spec.acceleration {
                        return Err(exceeded(level(), a, spec.acceleration, false));
                    }
                    (v, a)
                };
                peaks[i] = (peaks[i].0.max(v), peaks[i].1.max(a));
            }
        }
        Ok(Summary {
            form: self.form,
            duration: self.duration,
            segments: self.tracks.iter().map(Track::segments).sum(),
            levels: self
                .levels
                .iter()
                .zip(&self.tracks)
                .zip(peaks)
                .enumerate()
                .map(|(i, ((spec, track), (v, a)))| {
                    let [_, velocity_unit, acceleration_unit] = spec.kind.units();
                    LevelSummary {
                        level: i + 1,
                        name: spec.name.clone(),
                        kind: spec.kind,
                        hold: spec.hold,
                        waypoints: spec.waypoints,
                        segments: track.segments(),
                        peak_velocity: v,
                        velocity_unit,
                        peak_acceleration: a,
                        acceleration_unit,
                    }
                })
                .collect(),
        })
    }
}

/// The per-level form's tracks.
fn level_tracks(
    uploads: &[LevelUpload],
    levels: &mut [LevelSpec],
    limits: &TrajectoryLimits,
) -> Result<Vec<Track>, TrajectoryError> {
    if uploads.len() != levels.len() {
        let names: Vec<String> =
            levels.iter().enumerate().map(|(i, l)| format!("{} {}", i + 1, l.name)).collect();
        return Err(TrajectoryError::LevelCount {
            count: uploads.len(),
            expected: levels.len(),
            names: names.join(", "),
        });
    }
    let mut tracks = Vec::with_capacity(levels.len());
    for (i, (upload, spec)) in uploads.iter().zip(levels.iter_mut()).enumerate() {
        let (o, m) = (spec.offset, spec.dim);
        let rotation = spec.kind == Kind::Orientation;
        let waypoints = match upload {
            LevelUpload::Hold => {
                spec.hold = true;
                tracks.push(if rotation {
                    let q = UnitQuaternion::identity();
                    let z = Vector3::zeros();
                    Track::rotation(i, o, &[RotationKnot { t: 0.0, q, w: z, dw: z }])
                } else {
                    let z = vec![0.0; m];
                    Track::vector(
                        i,
                        o,
                        m,
                        &[VectorKnot { t: 0.0, x: z.clone(), dx: z.clone(), ddx: z }],
                    )
                });
                continue;
            }
            LevelUpload::Waypoints(w) => w,
        };
        let field = format!("levels[{}].waypoints", i + 1);
        if waypoints.is_empty() {
            return Err(TrajectoryError::NoWaypoints { field });
        }
        if waypoints.len() > limits.max_waypoints {
            return Err(TrajectoryError::TooManyWaypoints {
                field,
                count: waypoints.len(),
                max: limits.max_waypoints,
            });
        }
        spec.waypoints = waypoints.len();
        let last = waypoints.len() - 1;
        for (j, w) in waypoints.iter().enumerate() {
            let wf = format!("{field}[{}]", j + 1);
            let previous = (j > 0).then(|| waypoints[j - 1].t);
            check_waypoint(&wf, w, spec, previous, limits.max_duration)?;
            if j == 0 || j == last {
                check_rest(&format!("{wf}.dx"), w.dx.as_ref())?;
                check_rest(&format!("{wf}.ddx"), w.ddx.as_ref())?;
            }
        }
        let times: Vec<f64> = waypoints.iter().map(|w| w.t).collect();
        let zeros = |len: usize| vec![0.0; len];
        tracks.push(if rotation {
            let knots: Vec<RotationKnot> = waypoints
                .iter()
                .map(|w| RotationKnot {
                    t: w.t,
                    q: UnitQuaternion::new_normalize(Quaternion::new(
                        w.x[0], w.x[1], w.x[2], w.x[3],
                    )),
                    w: w.dx.as_ref().map_or_else(Vector3::zeros, |v| Vector3::from_column_slice(v)),
                    dw: w
                        .ddx
                        .as_ref()
                        .map_or_else(Vector3::zeros, |v| Vector3::from_column_slice(v)),
                })
                .collect();
            Track::rotation(i, o, &knots)
        } else {
            let x: Vec<Vec<f64>> = waypoints.iter().map(|w| w.x.clone()).collect();
            let knots: Vec<VectorKnot> = waypoints
                .iter()
                .enumerate()
                .map(|(j, w)| VectorKnot {
                    t: w.t,
                    x: w.x.clone(),
                    dx: w.dx.clone().unwrap_or_else(|| {
                        (0..m).map(|r| rule_velocity(&times, &x, j, r)).collect()
                    }),
                    ddx: w.ddx.clone().unwrap_or_else(|| zeros(m)),
                })
                .collect();
            Track::vector(i, o, m, &knots)
        });
    }
    Ok(tracks)
}

/// One waypoint of a level: time, lengths, finiteness, unit quaternion, joint limits.
fn check_waypoint(
    wf: &str,
    w: &Waypoint,
    spec: &LevelSpec,
    previous: Option<f64>,
    max_duration: f64,
) -> Result<(), TrajectoryError> {
    check_time(&format!("{wf}.t"), w.t, previous, max_duration)?;
    let m = spec.dim;
    let what = |n: &str| format!("level {} ({}) has {m} {n}", spec.level, spec.name);
    let xf = format!("{wf}.x");
    match spec.kind {
        Kind::Orientation => {
            let what = format!(
                "level {} ({}) takes a unit quaternion [w, x, y, z]",
                spec.level, spec.name
            );
            check_values(&xf, &w.x, 4, &what)?;
            let norm = w.x.iter().map(|v| v * v).sum::<f64>().sqrt();
            if (norm - 1.0).abs() > UNIT_TOLERANCE {
                return Err(TrajectoryError::Quaternion {
                    field: xf,
                    value: [w.x[0], w.x[1], w.x[2], w.x[3]],
                    norm,
                });
            }
        }
        _ => check_values(&xf, &w.x, m, &what("coordinates"))?,
    }
    for (name, values) in [("dx", &w.dx), ("ddx", &w.ddx)] {
        if let Some(v) = values {
            check_values(&format!("{wf}.{name}"), v, m, &what("velocity and acceleration rows"))?;
        }
    }
    for (r, joint) in spec.joints.iter().enumerate() {
        check_joint(|| format!("{xf}[{}]", r + 1), joint, w.x[r], w.t)?;
    }
    Ok(())
}

/// The joint-space form's tracks: the joint quintic, checked densely in joint space, sampled
/// every `limits.sample_period` (and at every point) with forward kinematics into per-level
/// knots.
fn joint_tracks<const N: usize>(
    upload: &JointUpload,
    hierarchy: &Hierarchy<N>,
    model: &Model<N>,
    levels: &mut [LevelSpec],
    limits: &TrajectoryLimits,
) -> Result<Vec<Track>, TrajectoryError> {
    let points = &upload.points;
    if points.is_empty() {
        return Err(TrajectoryError::NoWaypoints { field: "points".into() });
    }
    if points.len() > limits.max_waypoints {
        return Err(TrajectoryError::TooManyWaypoints {
            field: "points".into(),
            count: points.len(),
            max: limits.max_waypoints,
        });
    }
    let joints = model.joints();
    let known = || joints.iter().map(|j| j.name.as_str()).collect::<Vec<_>>().join(", ");
    // Column c of q, qd, qdd is model joint order[c].
    let mut order: Vec<usize> = (0..N).collect();
    if let Some(names) = &upload.joint_names {
        check_joint_name_count(names.len(), N)?;
        for (c, name) in names.iter().enumerate() {
            let field = format!("joint_names[{}]", c + 1);
            let k = joints.iter().position(|j| &j.name == name).ok_or_else(|| {
                TrajectoryError::JointNames {
                    field: field.clone(),
                    name: name.clone(),
                    reason: format!("no such joint (joints: {})", known()),
                }
            })?;
            if names[..c].contains(name) {
                return Err(TrajectoryError::JointNames {
                    field,
                    name: name.clone(),
                    reason: "appears twice".into(),
                });
            }
            order[c] = k;
        }
    }
    let joint_limits: Vec<(String, f64, f64)> =
        joints.iter().map(|j| (j.name.clone(), j.limits.lower, j.limits.upper)).collect();
    let reorder = |v: &[f64]| {
        let mut out = vec![0.0; N];
        for (c, &k) in order.iter().enumerate() {
            out[k] = v[c];
        }
        out
    };
    let last = points.len() - 1;
    let what = format!("the robot's {N} joints");
    for (j, p) in points.iter().enumerate() {
        let pf = format!("points[{}]", j + 1);
        let previous = (j > 0).then(|| points[j - 1].t);
        check_time(&format!("{pf}.t"), p.t, previous, limits.max_duration)?;
        check_values(&format!("{pf}.q"), &p.q, N, &what)?;
        for (name, values) in [("qd", &p.qd), ("qdd", &p.qdd)] {
            if let Some(v) = values {
                check_values(&format!("{pf}.{name}"), v, N, &what)?;
            }
        }
        for (c, &k) in order.iter().enumerate() {
            check_joint(|| format!("{pf}.q[{}]", c + 1), &joint_limits[k], p.q[c], p.t)?;
        }
        if j == 0 || j == last {
            check_rest(&format!("{pf}.qd"), p.qd.as_ref())?;
            check_rest(&format!("{pf}.qdd"), p.qdd.as_ref())?;
        }
    }
    let times: Vec<f64> = points.iter().map(|p| p.t).collect();
    let q: Vec<Vec<f64>> = points.iter().map(|p| reorder(&p.q)).collect();
    let knots: Vec<VectorKnot> = points
        .iter()
        .enumerate()
        .map(|(j, p)| VectorKnot {
            t: p.t,
            x: q[j].clone(),
            dx: p
                .qd
                .as_deref()
                .map_or_else(|| (0..N).map(|r| rule_velocity(&times, &q, j, r)).collect(), reorder),
            ddx: p.qdd.as_deref().map_or_else(|| vec![0.0; N], reorder),
        })
        .collect();
    let joint_track = Track::vector(0, 0, N, &knots);
    let joint_space = |t: f64| {
        let mut d = Desired::<N>::default();
        joint_track.write(t, &mut d);
        d
    };

    // Joint space, densely: positions, speeds, accelerations.
    let duration = times[last];
    let steps = (duration / CHECK_PERIOD).ceil() as usize;
    for s in 0..=steps {
        let t = (s as f64 * CHECK_PERIOD).min(duration);
        let d = joint_space(t);
        for k in 0..N {
            check_joint(|| "points".into(), &joint_limits[k], d.x[k], t)?;
            let what = || format!("joint {}", joints[k].name);
            let max_v = joints[k].limits.velocity * limits.joints.velocity_fraction;
            if d.dx[k].abs() > max_v {
                return Err(TrajectoryError::VelocityLimit {
                    field: "points".into(),
                    what: what(),
                    value: d.dx[k],
                    max: max_v,
                    unit: "rad/s",
                    t,
                });
            }
            if d.ddx[k].abs() > limits.joints.acceleration {
                return Err(TrajectoryError::AccelerationLimit {
                    field: "points".into(),
                    what: what(),
                    value: d.ddx[k],
                    max: limits.joints.acceleration,
                    unit: "rad/s²",
                    t,
                });
            }
        }
    }

    // Sample times: every segment cut into equal parts of at most the sample period (counted
    // before any is made, so a plan over the segment limit costs nothing).
    let parts: Vec<usize> = times
        .windows(2)
        .map(|w| (((w[1] - w[0]) / limits.sample_period) - 1e-9).ceil().max(1.0) as usize)
        .collect();
    let count = parts.iter().sum::<usize>().saturating_mul(levels.len());
    if count > limits.max_segments {
        return Err(TrajectoryError::TooManySegments { count, max: limits.max_segments });
    }
    let mut samples = vec![times[0]];
    for (w, &parts) in times.windows(2).zip(&parts) {
        let h = w[1] - w[0];
        samples.extend((1..parts).map(|i| w[0] + h * i as f64 / parts as f64));
        samples.push(w[1]);
    }
    let values: Vec<Desired<N>> = samples
        .iter()
        .map(|&t| {
            let d = joint_space(t);
            forward_kinematics(hierarchy, model, &d.x, &d.dx, &d.ddx)
        })
        .collect();
    let mut tracks = Vec::with_capacity(levels.len());
    for (i, spec) in levels.iter_mut().enumerate() {
        spec.waypoints = points.len();
        let (o, m) = (spec.offset, spec.dim);
        let row = |d: &SVector<f64, N>| d.rows(o, m).iter().copied().collect::<Vec<f64>>();
        tracks.push(if spec.kind == Kind::Orientation {
            let knots: Vec<RotationKnot> = samples
                .iter()
                .zip(&values)
                .map(|(&t, d)| RotationKnot {
                    t,
                    q: d.orientation[i],
                    w: d.dx.fixed_rows::<3>(o).into_owned(),
                    dw: d.ddx.fixed_rows::<3>(o).into_owned(),
                })
                .collect();
            Track::rotation(i, o, &knots)
        } else {
            let mut knots: Vec<VectorKnot> = samples
                .iter()
                .zip(&values)
                .map(|(&t, d)| VectorKnot { t, x: row(&d.x), dx: row(&d.dx), ddx: row(&d.ddx) })
                .collect();
            if spec.kind == Kind::PlanarOrientation {
                // atan2 jumps by 2π at ±π: unwrap the angle along the samples.
                for j in 1..knots.len() {
                    let previous = knots[j - 1].x[0];
                    knots[j].x[0] = previous + wrap_angle(knots[j].x[0] - previous);
                }
            }
            Track::vector(i, o, m, &knots)
        });
    }
    Ok(tracks)
}

fn check_joint_name_count(len: usize, dof: usize) -> Result<(), TrajectoryError> {
    if len != dof {
        return Err(TrajectoryError::Length {
            field: "joint_names".into(),
            len,
            expected: dof,
            what: format!("the robot's {dof} joints"),
        });
    }
    Ok(())
}
