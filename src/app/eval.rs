//! `lwrd model` and `lwrd control`: a model's joints, limits and frames, and the model's and
//! a controller's quantities at one state, printed (a table or JSON).

use super::Result;
use crate::model::{Armature, FrameId, Model, ModelConfig, ModelEvaluation, ModelInfo};
use clap::{Args, Subcommand};
use nalgebra::SVector;
use std::path::PathBuf;

/// `lwrd control`'s subcommands.
#[derive(Debug, Subcommand)]
pub enum ControlCommand {
    /// The torque a hierarchy commands at one state, with Λ, B, Ḃ, μ, τ_μ, F and the level
    /// energies, as JSON.
    Eval {
        /// The hierarchy file (levels, tasks, gains; it names its model file).
        #[arg(long)]
        hierarchy: PathBuf,
        /// A model configuration file to use instead of the hierarchy's own.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Joint positions [rad or m], comma separated.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, required = true)]
        q: Vec<f64>,
        /// Joint velocities (default zero).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        dq: Vec<f64>,
        /// Desired values per level (JSON, see docs/models.md); default: hold every level
        /// where it is.
        #[arg(long)]
        des: Option<PathBuf>,
        /// The control law.
        #[arg(long, value_enum, default_value = "hierarchical")]
        law: LawChoice,
        /// Leave out the γ terms (the higher levels' desired motion fed forward).
        #[arg(long)]
        no_gamma: bool,
        /// Case 1 (no external-force feedback) or 2 (compensate lower levels' external
        /// forces, using --tau-ext) of (33).
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=2))]
        case: u8,
        /// Feedback gain on the external torque for feedback linearisation (1, 0.95, 0).
        #[arg(long, default_value_t = 1.0)]
        external_feedback: f64,
        /// External joint torque estimate [N·m], comma separated (default zero).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        tau_ext: Vec<f64>,
        /// Floor of the pivot ratios d_j / ḡ_i (dimensionless, 0 to 0.1): a level below it
        /// is reported singular (`controller.min_pivot`).
        #[arg(long, default_value_t = crate::control::Singularity::DEFAULT_MIN_PIVOT)]
        min_pivot: f64,
        /// Raise the pivots below the floor to it: the damped fallback
        /// (`controller.singularity = "damped"`).
        #[arg(long)]
        damped: bool,
        /// Indent the JSON.
        #[arg(long)]
        pretty: bool,
    },
}

/// `--law`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum LawChoice {
    /// The hierarchical impedance tracking law of Dietrich & Ott.
    Hierarchical,
    /// Feedback linearisation with Λ_des = I.
    FeedbackLinearisation,
}

/// `lwrd model`'s subcommands.
#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Joints, limits, masses and frames of a model.
    Info {
        /// A URDF file (or use --config).
        urdf: Option<PathBuf>,
        /// Where the model comes from.
        #[command(flatten)]
        source: ModelSource,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// M, C, g, the RNEA torque, a frame's pose, Jacobian and J̇ at one state, as JSON.
    Eval {
        /// A URDF file (or use --config).
        #[arg(long)]
        urdf: Option<PathBuf>,
        /// Where the model comes from.
        #[command(flatten)]
        source: ModelSource,
        /// Joint positions [rad or m], comma separated.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, required = true)]
        q: Vec<f64>,
        /// Joint velocities [rad/s or m/s] (default zero).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        dq: Vec<f64>,
        /// Joint accelerations [rad/s² or m/s²] for the RNEA torque (default zero).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        ddq: Vec<f64>,
        /// The frame whose pose and Jacobian to print.
        #[arg(long, default_value = "tcp")]
        frame: String,
        /// Indent the JSON (default: one line, for scripts and `jq`).
        #[arg(long)]
        pretty: bool,
    },
}

/// Where the model comes from and what to change in it.
#[derive(Debug, Args)]
pub struct ModelSource {
    /// A model configuration file with a [model] table (URDF, gravity, armature, payload).
    #[arg(long, conflicts_with = "urdf")]
    pub config: Option<PathBuf>,
    /// Gravity [m/s²] in the base frame, `x,y,z` (default 0,0,-9.81 or the config's).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, num_args = 1)]
    pub gravity: Option<Vec<f64>>,
    /// Armature [kg·m²]: one value for all joints or one per joint (default 0 or the config's).
    #[arg(long, value_delimiter = ',', num_args = 1)]
    pub armature: Option<Vec<f64>>,
}

impl ModelSource {
    fn config(&self, urdf: Option<PathBuf>) -> Result<ModelConfig> {
        let mut config = match (&self.config, urdf) {
            (Some(path), _) => ModelConfig::load(path)?,
            (None, Some(urdf)) => ModelConfig::from_toml_str(&format!(
                "[model]\nurdf = {}",
                toml::Value::String(urdf.display().to_string())
            ))?,
            (None, None) => return Err("give a URDF file or --config FILE".into()),
        };
        if let Some(g) = &self.gravity {
            config.gravity = g
                .as_slice()
                .try_into()
                .map_err(|_| format!("--gravity needs 3 values x,y,z, got {}", g.len()))?;
        }
        if let Some(a) = &self.armature {
            config.armature =
                if a.len() == 1 { Armature::Uniform(a[0]) } else { Armature::PerJoint(a.clone()) };
        }
        Ok(config)
    }
}

/// A command that needs the model's size at compile time; [`dispatch`] picks it at run time.
trait WithModel {
    fn run<const N: usize>(self, model: Model<N>) -> Result<()>;
}

/// Loads the model of `config` with its number of joints and runs `command` on it.
fn dispatch(config: &ModelConfig, command: impl WithModel) -> Result<()> {
    match crate::model::count_dof(&config.urdf)? {
        6 => command.run(config.build::<6>()?),
        7 => command.run(config.build::<7>()?),
        n => Err(format!(
            "{} has {n} moving joints; this build supports 6 (planar6) and 7 (LWR)",
            config.urdf.display()
        )
        .into()),
    }
}

struct Info {
    json: bool,
}

impl WithModel for Info {
    fn run<const N: usize>(self, model: Model<N>) -> Result<()> {
        let info = ModelInfo::new(&model);
        if self.json {
            println!("{}", serde_json::to_string_pretty(&info)?);
            return Ok(());
        }
        let [gx, gy, gz] = info.gravity;
        println!(
            "{}: {} moving joints, moving mass {:.4} kg, gravity ({gx}, {gy}, {gz}) m/s²",
            info.robot, info.dof, info.total_mass
        );
        println!(
            "{:>2}  {:<18} {:<9} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9}",
            "#", "joint", "kind", "lower", "upper", "velocity", "effort", "armature", "body [kg]"
        );
        let limit = |x: Option<f64>| x.map_or("-".to_owned(), |v| format!("{v:.4}"));
        for (k, j) in info.joints.iter().enumerate() {
            println!(
                "{:>2}  {:<18} {:<9} {:>9} {:>9} {:>9.4} {:>8.1} {:>8.4} {:>9.4}",
                k + 1,
                j.name,
                j.kind,
                limit(j.position[0]),
                limit(j.position[1]),
                j.velocity,
                j.effort,
                j.armature,
                j.body_mass
            );
        }
        println!(
            "units: rad, rad/s, N·m for revolute joints; m, m/s, N for prismatic; kg·m² armature"
        );
        let frames: Vec<String> = info
            .frames
            .iter()
            .map(|(f, b)| format!("{f} (on {})", b.as_deref().unwrap_or("base")))
            .collect();
        println!("frames: {}", frames.join(", "));
        Ok(())
    }
}

struct Eval {
    q: Vec<f64>,
    dq: Vec<f64>,
    ddq: Vec<f64>,
    frame: String,
    pretty: bool,
}

/// A joint vector from a command-line list: empty means zero; the length must be `N` and
/// every value finite.
fn joint_vector<const N: usize>(name: &str, values: &[f64]) -> Result<SVector<f64, N>> {
    if let Some(k) = values.iter().position(|x| !x.is_finite()) {
        return Err(format!("--{name}[{k}] is {}, not a finite number", values[k]).into());
    }
    match values.len() {
        0 => Ok(SVector::zeros()),
        n if n == N => Ok(SVector::from_column_slice(values)),
        n => Err(format!("--{name} has {n} values, the model has {N} joints").into()),
    }
}

impl WithModel for Eval {
    fn run<const N: usize>(self, model: Model<N>) -> Result<()> {
        let q = joint_vector::<N>("q", &self.q)?;
        let dq = joint_vector::<N>("dq", &self.dq)?;
        let ddq = joint_vector::<N>("ddq", &self.ddq)?;
        let frame: FrameId = model.frame_id(&self.frame)?;
        let evaluation = ModelEvaluation::new(&model, &q, &dq, &ddq, frame);
        let json = if self.pretty {
            serde_json::to_string_pretty(&evaluation)?
        } else {
            serde_json::to_string(&evaluation)?
        };
        println!("{json}");
        Ok(())
    }
}

struct ControlEval {
    hierarchy: crate::control::HierarchyConfig,
    q: Vec<f64>,
    dq: Vec<f64>,
    des: Option<crate::control::DesiredConfig>,
    law: crate::control::Law,
    tau_ext: Vec<f64>,
    singularity: crate::control::Singularity,
    pretty: bool,
}

impl WithModel for ControlEval {
    fn run<const N: usize>(self, model: Model<N>) -> Result<()> {
        use crate::control::{ControlEvaluation, Controller, Hierarchy};
        let q = joint_vector::<N>("q", &self.q)?;
        let dq = joint_vector::<N>("dq", &self.dq)?;
        let tau_ext = joint_vector::<N>("tau-ext", &self.tau_ext)?;
        let hierarchy = Hierarchy::new(&self.hierarchy, &model)?;
        let mut controller = Controller::new(model, hierarchy, self.law);
        controller.set_singularity(self.singularity);
        let hold = controller.hold(&q);
        let desired = match &self.des {
            Some(d) => d.resolve(controller.hierarchy(), &hold)?,
            None => hold,
        };
        let evaluation = ControlEvaluation::new(&mut controller, &q, &dq, &desired, Some(&tau_ext));
        let json = if self.pretty {
            serde_json::to_string_pretty(&evaluation)?
        } else {
            serde_json::to_string(&evaluation)?
        };
        println!("{json}");
        Ok(())
    }
}

/// `lwrd model`.
///
/// # Errors
/// A model that does not load, or a state that does not fit it.
pub fn model(command: ModelCommand) -> Result<()> {
    match command {
        ModelCommand::Info { urdf, source, json } => dispatch(&source.config(urdf)?, Info { json }),
        ModelCommand::Eval { urdf, source, q, dq, ddq, frame, pretty } => {
            dispatch(&source.config(urdf)?, Eval { q, dq, ddq, frame, pretty })
        }
    }
}

/// `lwrd control`.
///
/// # Errors
/// A hierarchy, model or desired file that does not load, or a state that does not fit.
pub fn control(command: ControlCommand) -> Result<()> {
    match command {
        ControlCommand::Eval {
            hierarchy,
            model,
            q,
            dq,
            des,
            law,
            no_gamma,
            case,
            external_feedback,
            tau_ext,
            min_pivot,
            damped,
            pretty,
        } => {
            let singularity = crate::control::Singularity::new(min_pivot, damped)?;
            let hierarchy = crate::control::HierarchyConfig::load(&hierarchy)?;
            let model_path = model.or_else(|| hierarchy.model.clone()).ok_or(
                "the hierarchy file names no model: add `model = \"...\"` or pass --model",
            )?;
            let des = match des {
                Some(path) => Some(crate::control::DesiredConfig::from_json(
                    &std::fs::read_to_string(&path)
                        .map_err(|e| format!("cannot read {}: {e}", path.display()))?,
                )?),
                None => None,
            };
            let law = match law {
                LawChoice::Hierarchical => crate::control::Law::Hierarchical {
                    gamma: !no_gamma,
                    compensate_external: case == 2,
                },
                LawChoice::FeedbackLinearisation => {
                    crate::control::Law::FeedbackLinearisation { external_feedback }
                }
            };
            let eval = ControlEval { hierarchy, q, dq, des, law, tau_ext, singularity, pretty };
            dispatch(&ModelConfig::load(&model_path)?, eval)
        }
    }
}
