//! An upload as parsed, before it is checked against a hierarchy: JSON (both forms) or CSV
//! (joint space). See [the module docs](super) for the format.

use super::TrajectoryError;
use super::limits::TrajectoryLimits;
use serde::Deserialize;

/// One timed waypoint of a level, in the level's coordinates.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// Time since the plan's start \[s\].
    pub t: f64,
    /// Position: translation \[m\], unit quaternion `[w, x, y, z]`, planar angle \[rad\] or
    /// joint values \[rad\].
    pub x: Vec<f64>,
    /// Velocity (angular velocity in the base frame [rad/s] for orientation); `None`: by the
    /// velocity rule.
    pub dx: Option<Vec<f64>>,
    /// Acceleration (angular acceleration [rad/s²] for orientation); `None`: zero.
    pub ddx: Option<Vec<f64>>,
}

/// One level of the per-level form.
#[derive(Debug, Clone, PartialEq)]
pub enum LevelUpload {
    /// `{"hold": true}`: the level keeps its value at the start.
    Hold,
    /// `{"waypoints": [...]}`.
    Waypoints(Vec<Waypoint>),
}

/// One point of the joint-space form (like ROS `JointTrajectoryPoint`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointPoint {
    /// Time since the plan's start \[s\] (`time_from_start`).
    pub t: f64,
    /// Joint positions \[rad\], in the order of `joint_names` (default: the model's order).
    pub q: Vec<f64>,
    /// Joint velocities [rad/s]; `None`: by the velocity rule.
    pub qd: Option<Vec<f64>>,
    /// Joint accelerations [rad/s²]; `None`: zero.
    pub qdd: Option<Vec<f64>>,
}

/// The joint-space form.
#[derive(Debug, Clone, PartialEq)]
pub struct JointUpload {
    /// The joints of the columns of `q`, `qd`, `qdd` (URDF names); `None`: the model's order.
    pub joint_names: Option<Vec<String>>,
    /// The points.
    pub points: Vec<JointPoint>,
    /// Parsed from CSV: the 1-based line of each point, counting every line of the text
    /// (header, comments, blank lines), so that [`Plan::build`](super::Plan::build)'s
    /// errors name the cell (`line 4, column q5`) rather than `points[2].q[4]`. `None` for
    /// JSON.
    pub lines: Option<Vec<usize>>,
}

/// A parsed upload.
#[derive(Debug, Clone, PartialEq)]
pub enum Upload {
    /// One entry per hierarchy level.
    Levels(Vec<LevelUpload>),
    /// Joint space, mapped onto every level by forward kinematics.
    Joints(JointUpload),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LevelDocument {
    hold: Option<bool>,
    waypoints: Option<Vec<Waypoint>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Document {
    version: u64,
    levels: Option<Vec<LevelDocument>>,
    joint_names: Option<Vec<String>>,
    points: Option<Vec<JointPoint>>,
}

fn check_size(bytes: usize, limits: &TrajectoryLimits) -> Result<(), TrajectoryError> {
    if bytes > limits.max_bytes {
        return Err(TrajectoryError::TooLarge { bytes, max: limits.max_bytes });
    }
    Ok(())
}

impl Upload {
    /// Parses a JSON upload of either form.
    ///
    /// # Errors
    /// [`TrajectoryError::TooLarge`] above `limits.max_bytes`; [`TrajectoryError::Json`] with
    /// serde's message (unknown or missing fields, wrong types) and its line and column;
    /// [`TrajectoryError::Version`] unless `"version": 1`; [`TrajectoryError::Form`] unless
    /// exactly one of `levels` and `points` is given (and `joint_names` only with `points`);
    /// [`TrajectoryError::LevelForm`] for a level that is not exactly one of
    /// `{"hold": true}` and `{"waypoints": [...]}`.
    pub fn from_json(text: &str, limits: &TrajectoryLimits) -> Result<Self, TrajectoryError> {
        check_size(text.len(), limits)?;
        let doc: Document = serde_json::from_str(text).map_err(|e| TrajectoryError::Json {
            message: e.to_string(),
            line: e.line(),
            column: e.column(),
        })?;
        if doc.version != 1 {
            return Err(TrajectoryError::Version { found: doc.version });
        }
        match (doc.levels, doc.points) {
            (Some(levels), None) => {
                if doc.joint_names.is_some() {
                    return Err(TrajectoryError::Form {
                        field: "joint_names".into(),
                        reason: "joint_names belongs to the joint-space form (with points)".into(),
                    });
                }
                let levels = levels
                    .into_iter()
                    .enumerate()
                    .map(|(i, l)| match (l.hold, l.waypoints) {
                        (Some(true), None) => Ok(LevelUpload::Hold),
                        (None, Some(w)) => Ok(LevelUpload::Waypoints(w)),
                        (hold, waypoints) => Err(TrajectoryError::LevelForm {
                            field: format!("levels[{}]", i + 1),
                            reason: match (hold, waypoints) {
                                (Some(_), Some(_)) => "has both hold and waypoints",
                                (Some(false), None) => "has \"hold\": false and no waypoints",
                                _ => "has neither hold nor waypoints",
                            },
                        }),
                    })
                    .collect::<Result<_, _>>()?;
                Ok(Upload::Levels(levels))
            }
            (None, Some(points)) => Ok(Upload::Joints(JointUpload {
                joint_names: doc.joint_names,
                points,
                lines: None,
            })),
            (Some(_), Some(_)) => Err(TrajectoryError::Form {
                field: "points".into(),
                reason: "has both levels and points; give one form".into(),
            }),
            (None, None) => Err(TrajectoryError::Form {
                field: "levels".into(),
                reason: "has neither levels (per level) nor points (joint space)".into(),
            }),
        }
    }

    /// Parses a joint-space CSV upload for a robot with `dof` joints: columns
    /// `t,q1..qn[,qd1..qdn[,qdd1..qddn]]`, one point per row, an optional header row with
    /// exactly these names, `#` comment lines, surrounding spaces ignored. Each point keeps
    /// its line ([`JointUpload::lines`]).
    ///
    /// # Errors
    /// [`TrajectoryError::TooLarge`] above `limits.max_bytes`; [`TrajectoryError::Csv`] naming
    /// the line (1-based, counting every line of the text, as an editor shows it) and the
    /// column by its header name, for a malformed row, a wrong number of columns, a header
    /// that is not the expected one, or a cell that is not a number.
    pub fn from_csv(
        text: &str,
        dof: usize,
        limits: &TrajectoryLimits,
    ) -> Result<Self, TrajectoryError> {
        check_size(text.len(), limits)?;
        let names = |columns: usize| -> Vec<String> {
            let mut n = vec!["t".to_owned()];
            for prefix in ["q", "qd", "qdd"].iter().take((columns - 1) / dof) {
                n.extend((1..=dof).map(|k| format!("{prefix}{k}")));
            }
            n
        };
        let allowed = [1 + dof, 1 + 2 * dof, 1 + 3 * dof];
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(text.as_bytes());
        let mut lines = Lines::new(text);
        let mut points = Vec::new();
        let mut point_lines = Vec::new();
        let mut columns = None;
        for (row, record) in reader.records().enumerate() {
            let record = record.map_err(|e| TrajectoryError::Csv {
                line: e.position().map_or(1, |p| lines.of_record_at(p.byte() as usize)),
                column: None,
                message: e.to_string(),
            })?;
            let line = record.position().map_or(1, |p| lines.of_record_at(p.byte() as usize));
            let csv_error = |column: Option<&str>, message: String| TrajectoryError::Csv {
                line,
                column: column.map(str::to_owned),
                message,
            };
            let count = record.len();
            if !allowed.contains(&count) {
                return Err(csv_error(
                    None,
                    format!(
                        "{count} columns; expected {} (t, q1..q{dof}), {} (and qd1..qd{dof}) or \
                         {} (and qdd1..qdd{dof})",
                        allowed[0], allowed[1], allowed[2]
                    ),
                ));
            }
            if let Some(c) = columns.filter(|&c| c != count) {
                return Err(csv_error(
                    None,
                    format!("{count} columns, but the rows above have {c}"),
                ));
            }
            columns = Some(count);
            let names = names(count);
            let header = row == 0 && record[0].parse::<f64>().is_err();
            if header {
                if let Some((k, got)) = record.iter().enumerate().find(|&(k, got)| got != names[k])
                {
                    return Err(csv_error(
                        Some(&names[k]),
                        format!(
                            "the header has {got:?} here; expected {:?} (header: {})",
                            names[k],
                            names.join(",")
                        ),
                    ));
                }
                continue;
            }
            let mut values = Vec::with_capacity(count);
            for (k, cell) in record.iter().enumerate() {
                values.push(cell.parse::<f64>().map_err(|_| {
                    csv_error(Some(&names[k]), format!("{cell:?} is not a number"))
                })?);
            }
            let part = |i: usize| values[1 + i * dof..1 + (i + 1) * dof].to_vec();
            points.push(JointPoint {
                t: values[0],
                q: part(0),
                qd: (count > 1 + dof).then(|| part(1)),
                qdd: (count > 1 + 2 * dof).then(|| part(2)),
            });
            point_lines.push(line);
        }
        Ok(Upload::Joints(JointUpload { joint_names: None, points, lines: Some(point_lines) }))
    }
}

/// The line of a CSV record from the byte where the `csv` reader began to read it (before the
/// blank and comment lines it skips): 1-based, counting every line of the text.
struct Lines<'a> {
    text: &'a [u8],
    /// Bytes counted, and the newlines among them.
    counted: usize,
    newlines: usize,
}

impl<'a> Lines<'a> {
    fn new(text: &'a str) -> Self {
        Self { text: text.as_bytes(), counted: 0, newlines: 0 }
    }

    /// The line of the record whose read began at byte `start` (records come in order).
    fn of_record_at(&mut self, start: usize) -> usize {
        let text = self.text;
        let mut b = start.min(text.len());
        // What the reader skips before a record: line terminators, and `#` comment lines.
        while b < text.len() {
            match text[b] {
                b'\r' | b'\n' => b += 1,
                b'#' => {
                    b = text[b..]
                        .iter()
                        .position(|&c| c == b'\n')
                        .map_or(text.len(), |n| b + n + 1);
                }
                _ => break,
            }
        }
        if b < self.counted {
            (self.counted, self.newlines) = (0, 0);
        }
        self.newlines += text[self.counted..b].iter().filter(|&&c| c == b'\n').count();
        self.counted = b;
        self.newlines + 1
    }
}

impl JointUpload {
    /// `e` naming the CSV's cell instead of the point's field, if the points came from CSV
    /// (see [`TrajectoryError::field`]); unchanged otherwise.
    pub(super) fn locate(&self, mut e: TrajectoryError) -> TrajectoryError {
        let Some(lines) = self.lines.as_deref().filter(|l| l.len() == self.points.len()) else {
            return e;
        };
        let t = e.time();
        if let Some(field) = e.field_mut()
            && let Some(cell) = self.cell(lines, field, t)
        {
            *field = cell;
        }
        e
    }

    /// The CSV cell of a joint-space field (`points[2].q[4]`, `points[2].qd`, `points`), or
    /// of a level's bound exceeded at time `t`; `lines`: of the points.
    fn cell(&self, lines: &[usize], field: &str, t: Option<f64>) -> Option<String> {
        if let Some(rest) = field.strip_prefix("points[") {
            let (j, rest) = rest.split_once(']')?;
            let line = *lines.get(j.parse::<usize>().ok()?.checked_sub(1)?)?;
            let dof = self.points[0].q.len();
            let column = match rest.strip_prefix('.') {
                None if rest.is_empty() => return Some(format!("line {line}")),
                None => return None,
                Some("t") => "column t".to_owned(),
                Some(v @ ("q" | "qd" | "qdd")) => format!("columns {v}1..{v}{dof}"),
                Some(element) => {
                    let (v, k) = element.split_once('[')?;
                    format!("column {v}{}", k.strip_suffix(']')?)
                }
            };
            return Some(format!("line {line}, {column}"));
        }
        if field != "points" && !field.starts_with("levels[") {
            return None;
        }
        let Some(t) = t.filter(|_| !lines.is_empty()) else {
            return Some("the CSV".to_owned());
        };
        // Between the points around `t`, or at one (within rounding of the dense check's
        // times).
        let at = |j: usize| (self.points[j].t - t).abs() <= 1e-9;
        let k = self.points.partition_point(|p| p.t < t).min(lines.len() - 1);
        Some(match k.checked_sub(1) {
            _ if at(k) => format!("line {}", lines[k]),
            Some(before) if at(before) => format!("line {}", lines[before]),
            Some(before) if t < self.points[k].t => {
                format!("between lines {} and {}", lines[before], lines[k])
            }
            _ => format!("line {}", lines[k]),
        })
    }
}
