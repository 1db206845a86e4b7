//! The `[model]` section of a configuration file: which URDF, gravity, armature, payload.
//!
//! ```toml
//! [model]
//! urdf = "../models/kuka_lwr4plus.urdf"   # relative to this file
//! gravity = [0.0, 0.0, -9.81]             # m/s² in base (default)
//! armature = 0.01                         # kg·m² per joint, or a list of N values (default 0)
//! [model.payload]                         # optional
//! frame = "tcp"                           # default "tcp"
//! mass = 0.5                              # kg
//! com = [0.0, 0.0, 0.04]                  # m, in the frame (default 0)
//! inertia = [1e-4, 0.0, 0.0, 1e-4, 0.0, 1e-4]  # kg·m² about the COM: ixx ixy ixz iyy iyz izz
//! ```

use super::{Model, ModelError, Payload};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Reflected rotor inertia: one value for every joint, or one per joint.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum Armature {
    /// The same value [kg·m² or kg] on every joint.
    Uniform(f64),
    /// One value per joint, base outwards.
    PerJoint(Vec<f64>),
}

impl Default for Armature {
    fn default() -> Self {
        Self::Uniform(0.0)
    }
}

/// A payload rigidly attached to a frame.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadConfig {
    /// The frame it is attached to.
    #[serde(default = "default_payload_frame")]
    pub frame: String,
    /// Mass \[kg\].
    pub mass: f64,
    /// Centre of mass \[m\] in the frame.
    #[serde(default)]
    pub com: [f64; 3],
    /// Inertia about the centre of mass [kg·m²], frame axes: `ixx ixy ixz iyy iyz izz`.
    #[serde(default)]
    pub inertia: [f64; 6],
}

fn default_payload_frame() -> String {
    "tcp".to_owned()
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -super::STANDARD_GRAVITY]
}

/// The `[model]` section.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// The URDF file; a relative path is relative to the configuration file.
    pub urdf: PathBuf,
    /// Gravity [m/s²] in `base`.
    #[serde(default = "default_gravity")]
    pub gravity: [f64; 3],
    /// Reflected rotor inertia per joint (`docs/control-law.md` §10).
    #[serde(default)]
    pub armature: Armature,
    /// An optional payload.
    #[serde(default)]
    pub payload: Option<PayloadConfig>,
}

impl ModelConfig {
    /// Reads the `[model]` table of a TOML file (other tables are ignored here) and makes
    /// `urdf` absolute against the file's folder.
    ///
    /// # Errors
    /// [`ModelError::BadSetting`] naming the file and what is wrong with it.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let bad = |reason: String| ModelError::BadSetting {
            key: "model".to_owned(),
            value: path.display().to_string(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let mut config = Self::from_toml_str(&text).map_err(|e| match e {
            ModelError::BadSetting { reason, .. } => bad(reason),
            other => other,
        })?;
        if config.urdf.is_relative() {
            config.urdf = path.parent().unwrap_or(Path::new(".")).join(&config.urdf);
        }
        Ok(config)
    }

    /// Parses the `[model]` table of a TOML document.
    ///
    /// # Errors
    /// [`ModelError::BadSetting`] with the parser's message (which names the key).
    pub fn from_toml_str(text: &str) -> Result<Self, ModelError> {
        #[derive(Deserialize)]
        struct File {
            model: ModelConfig,
        }
        toml::from_str::<File>(text).map(|f| f.model).map_err(|e| ModelError::BadSetting {
            key: "model".to_owned(),
            value: "<toml>".to_owned(),
            reason: e.message().to_owned(),
        })
    }

    /// Loads the URDF and applies gravity, armature and payload.
    ///
    /// # Errors
    /// Any [`ModelError`] of loading the URDF, or a [`ModelError::BadSetting`] /
    /// [`ModelError::BadArmature`] / [`ModelError::BadInertial`] naming the setting.
    pub fn build<const N: usize>(&self) -> Result<Model<N>, ModelError> {
        let mut model = Model::<N>::from_urdf_file(&self.urdf)?;
        self.apply(&mut model)?;
        Ok(model)
    }

    /// Applies gravity, armature and payload to a loaded model; on error the model is
    /// unchanged.
    ///
    /// # Errors
    /// As [`ModelConfig::build`].
    pub fn apply<const N: usize>(&self, model: &mut Model<N>) -> Result<(), ModelError> {
        let mut updated = model.clone();
        if self.gravity.iter().any(|g| !g.is_finite()) {
            return Err(ModelError::BadSetting {
                key: "model.gravity".to_owned(),
                value: format!("{:?}", self.gravity),
                reason: "every component must be finite".to_owned(),
            });
        }
        updated.set_gravity(Vector3::from(self.gravity));
        let armature: [f64; N] = match &self.armature {
            Armature::Uniform(a) => [*a; N],
            Armature::PerJoint(v) => {
                v.as_slice().try_into().map_err(|_| ModelError::BadSetting {
                    key: "model.armature".to_owned(),
                    value: format!("{v:?}"),
                    reason: format!(
                        "needs one value or {N} values (one per joint), got {}",
                        v.len()
                    ),
                })?
            }
        };
        updated.set_armature(armature)?;
        let payload = match &self.payload {
            None => None,
            Some(p) => {
                let [ixx, ixy, ixz, iyy, iyz, izz] = p.inertia;
                let payload = Payload {
                    mass: p.mass,
                    com: Vector3::from(p.com),
                    inertia: Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz),
                };
                Some((updated.frame_id(&p.frame)?, payload))
            }
        };
        updated.set_payload(payload)?;
        *model = updated;
        Ok(())
    }
}
