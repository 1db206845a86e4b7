//! What `lwrd control eval` prints: the torque at one state and the quantities behind it,
//! as plain serialisable data (matrices as row-major nested arrays).

use super::law::{Controller, Desired, Law};
use nalgebra::{SMatrix, SVector};
use serde::Serialize;

fn rows<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

fn block<const N: usize>(m: &SMatrix<f64, N, N>, o: usize, k: usize) -> Vec<Vec<f64>> {
    (o..o + k).map(|i| (o..o + k).map(|j| m[(i, j)]).collect()).collect()
}

fn part<const N: usize>(v: &SVector<f64, N>, o: usize, k: usize) -> Vec<f64> {
    v.rows(o, k).iter().copied().collect()
}

fn vector<const N: usize>(v: &SVector<f64, N>) -> Vec<f64> {
    v.iter().copied().collect()
}

/// One level at one state.
#[derive(Debug, Clone, Serialize)]
pub struct LevelEvaluation {
    /// Label.
    pub name: String,
    /// First stacked row.
    pub offset: usize,
    /// Dimension `m_i`.
    pub dim: usize,
    /// Position error `x̃_i`.
    pub error: Vec<f64>,
    /// Velocity error `ẋ_i − ẋ_i,des`.
    pub velocity_error: Vec<f64>,
    /// Task force `F_i` (feedback linearisation: commanded acceleration).
    pub force: Vec<f64>,
    /// Energy `V_i` (41) \[J\].
    pub energy: f64,
    /// `Λ_i`.
    pub lambda: Vec<Vec<f64>>,
    /// `μ_ii`.
    pub mu: Vec<Vec<f64>>,
    /// `D_i` as used.
    pub damping: Vec<Vec<f64>>,
    /// Smallest pivot of the factorisation of `G` in this level (as used).
    pub min_pivot: f64,
    /// Smallest pivot ratio `d_j / ḡ_i` in this level (dimensionless, before any raising).
    pub pivot_ratio: f64,
    /// The ratio is below the floor: the level is (nearly) singular here.
    pub singular: bool,
}

/// The controller at one state.
#[derive(Debug, Clone, Serialize)]
pub struct ControlEvaluation {
    /// `hierarchical` or `feedback-linearisation`, with its options.
    pub law: String,
    /// Joint positions.
    pub q: Vec<f64>,
    /// Joint velocities.
    pub dq: Vec<f64>,
    /// Commanded torque `τ` [N·m] (gravity included).
    pub tau: Vec<f64>,
    /// `τ − g`: what goes into `addJntTrq` when the robot compensates gravity itself.
    pub tau_minus_gravity: Vec<f64>,
    /// `g(q)`.
    pub gravity: Vec<f64>,
    /// `τ_μ`.
    pub tau_mu: Vec<f64>,
    /// `q̇ᵀ τ_μ` \[W\], zero to round-off.
    pub tau_mu_power: f64,
    /// `false` when a level's pivot ratio is below the floor here.
    pub well_conditioned: bool,
    /// The floor of the pivot ratios (`--min-pivot`).
    pub min_pivot: f64,
    /// Whether the damped fallback raised the pivots below the floor (`--damped`).
    pub damped: bool,
    /// The levels.
    pub levels: Vec<LevelEvaluation>,
    /// `A`.
    pub a: Vec<Vec<f64>>,
    /// `B`.
    pub b: Vec<Vec<f64>>,
    /// `Ḃ`.
    pub b_dot: Vec<Vec<f64>>,
    /// `J̄`.
    pub jbar: Vec<Vec<f64>>,
    /// `J̄̇`.
    pub jbar_dot: Vec<Vec<f64>>,
    /// `Λ`.
    pub lambda: Vec<Vec<f64>>,
    /// `μ`.
    pub mu: Vec<Vec<f64>>,
}

impl ControlEvaluation {
    /// Runs one step of `controller` and describes it.
    pub fn new<const N: usize>(
        controller: &mut Controller<N>,
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        desired: &Desired<N>,
        tau_ext: Option<&SVector<f64, N>>,
    ) -> Self {
        let out = *controller.step(q, dq, desired, tau_ext);
        // The rates too, which feedback linearisation does not compute (for the hierarchical
        // law this computes them again, to the same bits).
        let mut d = controller.decoupling;
        d.update_rates(controller.hierarchy(), &controller.sweep().coriolis);
        let gravity = controller.sweep().gravity;
        let floor = controller.singularity();
        let law = match controller.law() {
            Law::Hierarchical { gamma, compensate_external } => format!(
                "hierarchical ({}, case {})",
                if gamma { "with γ" } else { "without γ" },
                if compensate_external { 2 } else { 1 }
            ),
            Law::FeedbackLinearisation { external_feedback } => {
                format!("feedback-linearisation (external feedback {external_feedback})")
            }
        };
        let levels = controller
            .hierarchy()
            .levels()
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let (o, k) = (l.offset, l.dim());
                LevelEvaluation {
                    name: l.name.clone(),
                    offset: o,
                    dim: k,
                    error: part(&out.error, o, k),
                    velocity_error: part(&out.velocity_error, o, k),
                    force: part(&out.force, o, k),
                    energy: out.energy[i],
                    lambda: block(&d.lambda, o, k),
                    mu: block(&d.mu, o, k),
                    damping: block(&out.damping, o, k),
                    min_pivot: out.min_pivot[i],
                    pivot_ratio: out.pivot_ratio[i],
                    singular: out.pivot_ratio[i].is_nan() || out.pivot_ratio[i] < floor.min_pivot,
                }
            })
            .collect();
        Self {
            law,
            q: vector(q),
            dq: vector(dq),
            tau: vector(&out.tau),
            tau_minus_gravity: vector(&(out.tau - gravity)),
            gravity: vector(&gravity),
            tau_mu: vector(&out.tau_mu),
            tau_mu_power: dq.dot(&out.tau_mu),
            well_conditioned: out.well_conditioned,
            min_pivot: floor.min_pivot,
            damped: floor.damped,
            levels,
            a: rows(&d.a),
            b: rows(&d.b),
            b_dot: rows(&d.b_dot),
            jbar: rows(&d.jbar),
            jbar_dot: rows(&d.jbar_dot),
            lambda: rows(&d.lambda),
            mu: rows(&d.mu),
        }
    }
}
