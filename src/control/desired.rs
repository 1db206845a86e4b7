//! Desired values per level as JSON, for `lwrd control eval`:
//!
//! ```json
//! {"levels": [
//!   {"x": [0.48, -0.30, 0.41], "dx": [0.1, 0.0, 0.0], "ddx": [0.0, 0.0, 0.0]},
//!   {"x": [0.0, 1.0, 0.0, 0.0]},
//!   {}
//! ]}
//! ```
//!
//! One entry per level, in order. `x` is the level's coordinates (an orientation level takes a
//! unit quaternion `w, x, y, z`); a missing `x` holds the level where it is; missing `dx`,
//! `ddx` are zero (angular velocity and acceleration for orientation levels).

use super::ControlError;
use super::hierarchy::Hierarchy;
use super::law::Desired;
use super::task::Task;
use nalgebra::{Quaternion, UnitQuaternion};
use serde::Deserialize;

/// One level's desired values.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LevelDesired {
    /// Coordinates (orientation: `w, x, y, z`).
    pub x: Option<Vec<f64>>,
    /// Velocity.
    pub dx: Option<Vec<f64>>,
    /// Acceleration.
    pub ddx: Option<Vec<f64>>,
}

/// The desired-values file.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesiredConfig {
    /// One entry per level.
    pub levels: Vec<LevelDesired>,
}

impl DesiredConfig {
    /// Parses the JSON.
    ///
    /// # Errors
    /// [`ControlError::Config`] with the parser's message (line and column).
    pub fn from_json(text: &str) -> Result<Self, ControlError> {
        serde_json::from_str(text).map_err(|e| ControlError::Config {
            key: "desired".into(),
            value: "<json>".into(),
            reason: e.to_string(),
        })
    }

    /// The stacked [`Desired`] for `hierarchy`, starting from `hold` (the values that keep
    /// every level where it is).
    ///
    /// # Errors
    /// [`ControlError::Config`] naming `levels[i].x|dx|ddx` when a level is missing or extra,
    /// a length is wrong, a value is not finite, or a quaternion is not of unit length.
    pub fn resolve<const N: usize>(
        &self,
        hierarchy: &Hierarchy<N>,
        hold: &Desired<N>,
    ) -> Result<Desired<N>, ControlError> {
        let levels = hierarchy.levels();
        if self.levels.len() != levels.len() {
            return Err(ControlError::Config {
                key: "levels".into(),
                value: format!("{} entries", self.levels.len()),
                reason: format!(
                    "the hierarchy has {} levels; give one entry per level",
                    levels.len()
                ),
            });
        }
        let mut desired = *hold;
        for (i, (level, given)) in levels.iter().zip(&self.levels).enumerate() {
            let (o, m) = (level.offset, level.dim());
            let orientation = matches!(level.task, Task::Orientation { .. });
            let check = |name: &str, v: &[f64], len: usize, what: &str| {
                let key = format!("levels[{}].{name}", i + 1);
                if v.len() != len {
                    return Err(ControlError::Config {
                        key,
                        value: format!("{v:?}"),
                        reason: format!(
                            "level {} ({}) needs {len} values{what}",
                            i + 1,
                            level.name
                        ),
                    });
                }
                if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
                    return Err(ControlError::Config {
                        key,
                        value: format!("{v:?}"),
                        reason: format!("{bad} is not a finite number"),
                    });
                }
                Ok(())
            };
            if let Some(x) = &given.x {
                if orientation {
                    check("x", x, 4, " (a unit quaternion w, x, y, z)")?;
                    let q = Quaternion::new(x[0], x[1], x[2], x[3]);
                    if (q.norm() - 1.0).abs() > 1e-6 {
                        return Err(ControlError::Config {
                            key: format!("levels[{}].x", i + 1),
                            value: format!("{x:?}"),
                            reason: format!(
                                "a unit quaternion is needed; this one has norm {}",
                                q.norm()
                            ),
                        });
                    }
                    desired.orientation[i] = UnitQuaternion::new_normalize(q);
                } else {
                    check("x", x, m, "")?;
                    desired.x.rows_mut(o, m).copy_from_slice(x);
                }
            }
            for (name, values, target) in
                [("dx", &given.dx, &mut desired.dx), ("ddx", &given.ddx, &mut desired.ddx)]
            {
                if let Some(v) = values {
                    check(name, v, m, "")?;
                    target.rows_mut(o, m).copy_from_slice(v);
                }
            }
        }
        Ok(desired)
    }
}
