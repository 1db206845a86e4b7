//! The paper's simulations and experiments reproduced in simulation (`lwrd paper …`):
//! Section VI on the planar robot (simulations #1–#3 and the Monte Carlo study) and
//! Section VII's two LWR experiments, each run with the controllers the paper compares,
//! summarised per level (maximum and mean error, peak energy) and written as CSV time
//! series, a JSON summary and PNG plots.
//!
//! Every run is a closed loop of [`crate::sim::Plant`] (the truth) and
//! [`crate::control::Controller`] (with its own, possibly wrong, model) at a 1 ms period
//! with the torque held over the period ([`Run::simulate`]).

mod lwr;
mod output;
mod planar;
pub mod robustness;
mod run;
mod trajectory;

pub use lwr::{
    EXP2_SPEED as LWR_EXP2_SPEED, exp1 as lwr_exp1, exp2 as lwr_exp2, exp2_loads as lwr_exp2_loads,
};
pub use output::{
    DRAWS_FILE, Draw, MonteCarloDraws, MonteCarloPlan, MonteCarloReport, MonteCarloSummary, Report,
    WindowPeaks, montecarlo, read_draws, read_study, write_montecarlo, write_report,
    write_robustness,
};
pub use planar::{
    desired_start as planar_desired_start, montecarlo_draw, montecarlo_runs, sim1, sim1_start,
    sim2, sim2_mismatch, sim3, sim3_loads, trajectory as planar_trajectory,
};
pub use run::{Drive, LevelSummary, Measurement, Outcome, Run, RunSummary, Trace, Unit};
pub use trajectory::{Profile, Trajectory};

use crate::control::{ControlError, Controller, Hierarchy, HierarchyConfig, Law};
use crate::model::{Model, ModelConfig, ModelError};
use crate::sim::SimError;
use std::path::{Path, PathBuf};

/// What can go wrong running a scenario.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PaperError {
    /// A model file.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A hierarchy file.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// A plant set-up value.
    #[error(transparent)]
    Setup(#[from] SimError),
    /// A run that could not be completed (an unstable loop).
    #[error("run '{run}' failed at t = {t} s: {message}")]
    Sim {
        /// The run.
        run: String,
        /// Simulated time \[s\].
        t: f64,
        /// What the plant said.
        message: String,
    },
    /// Writing an output file.
    #[error("cannot write {path}: {message}")]
    Output {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// An unknown scenario or a bad option.
    #[error("{0}")]
    Usage(String),
}

/// The control period of the planar robot's runs \[s\]. The paper's simulations are
/// (presumably) continuous in time. At 1 kHz with the Table II gains of simulations #2/#3 the
/// point-mass robot's third level runs at `D₃ Λ₃⁻¹ ≈ 1100 s⁻¹`, i.e. `D T / Λ ≈ 1.1` against
/// the zero-order hold's limit of 2, and with the Monte Carlo model errors 19 of 20 runs of
/// the proposed controller diverged (measured; none of feedback linearisation's, whose
/// `Λ_des = I` keeps `D T` small). At 0.5 ms none does, so the planar runs use 0.5 ms.
pub const PLANAR_PERIOD: f64 = 5e-4;

/// Where the configuration files are and how to simulate.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The folder with `model-*.toml` and `hierarchy-*.toml` (the repository's `config/`).
    pub config_dir: PathBuf,
    /// Control period of the planar robot's runs \[s\] (default 0.5 ms, see below).
    pub planar_period: f64,
    /// Control period of the LWR runs \[s\] (default 1 ms, the robot's rate).
    pub lwr_period: f64,
    /// RK4 sub-steps of the plant per control period (default 1: the results do not change
    /// in the fourth digit with more, measured on experiment #1).
    pub substeps: usize,
    /// Low-pass cutoff of the LWR runs' velocity estimate \[Hz\] (`None`: plain differences).
    pub velocity_cutoff_hz: Option<f64>,
    /// The LWR runs on the flexible robot (the simulated KRC's elastic joints and torque
    /// loop, [`robustness::flexible_robot`] at the nominal point) instead of the rigid one.
    pub flexible: bool,
    planar: Model<6>,
}

impl Setup {
    /// A set-up reading the configuration files in `config_dir`.
    ///
    /// # Errors
    /// If `model-planar6.toml` does not load.
    pub fn new(config_dir: &Path) -> Result<Self, PaperError> {
        let planar = ModelConfig::load(&config_dir.join("model-planar6.toml"))?.build()?;
        Ok(Self {
            config_dir: config_dir.to_owned(),
            planar_period: PLANAR_PERIOD,
            lwr_period: 1e-3,
            substeps: 1,
            velocity_cutoff_hz: None,
            flexible: false,
            planar,
        })
    }

    /// The planar robot (`model-planar6.toml`).
    ///
    /// # Errors
    /// Never after [`Setup::new`]; the `Result` keeps the scenario code uniform.
    pub fn planar_model(&self) -> Result<Model<6>, PaperError> {
        Ok(self.planar.clone())
    }

    /// An LWR model file of the configuration folder.
    ///
    /// # Errors
    /// If it does not load.
    pub fn lwr_model(&self, file: &str) -> Result<Model<7>, PaperError> {
        Ok(ModelConfig::load(&self.config_dir.join(file))?.build()?)
    }

    pub(crate) fn hierarchy<const N: usize>(
        &self,
        file: &str,
        model: &Model<N>,
    ) -> Result<Hierarchy<N>, PaperError> {
        let config = HierarchyConfig::load(&self.config_dir.join(file))?;
        Ok(Hierarchy::new(&config, model)?)
    }

    /// A controller of the planar robot with a hierarchy file of the configuration folder.
    ///
    /// # Errors
    /// If the hierarchy does not load.
    pub fn planar_controller(
        &self,
        hierarchy: &str,
        law: Law,
    ) -> Result<Controller<6>, PaperError> {
        let h = self.hierarchy(hierarchy, &self.planar)?;
        Ok(Controller::new(self.planar.clone(), h, law))
    }

    /// A controller of the LWR (`hierarchy-lwr.toml`) on the given model file.
    ///
    /// # Errors
    /// If a file does not load.
    pub fn lwr_controller(&self, model: &str, law: Law) -> Result<Controller<7>, PaperError> {
        let model = self.lwr_model(model)?;
        let h = self.hierarchy("hierarchy-lwr.toml", &model)?;
        Ok(Controller::new(model, h, law))
    }
}
