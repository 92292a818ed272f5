//! The EKF measurement update (paper eq. 17–18) as sequential scalar updates.
//!
//! R is diagonal, so the batch update equals processing the present scalar entries one
//! after another against the same linearisation. Each scalar costs O(d·nnz) for `b = P hᵀ`
//! and O(d²/2) for `P ← P − b bᵀ/s` (written to both triangles, so P stays exactly
//! symmetric); `s ≥ r > 0` always. This is the optimal-gain form, algebraically equal to
//! the Joseph form for the Kalman gain. The sum of the sequential innovations' squared
//! normalised values is the NIS, and their log densities sum to the innovation
//! log-likelihood.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::noise::ObsNoise;
use crate::error::{CoreError, Result};
use crate::measurement::{linearize_into, ScalarEntry};
use crate::model::HandModel;
use crate::observation::{wrap_angle, Observation};

/// How the measurement update linearises h.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum UpdateMethod {
    /// The paper's EKF: one linearisation at the prediction.
    Ekf,
    /// Iterated EKF (Gauss–Newton on the MAP cost): relinearise at the latest posterior
    /// mean up to `max_iterations` times, stopping when the step's largest change falls
    /// below `tolerance` (in state units).
    Iterated {
        /// Most linearisations per update (≥ 1; 1 is the plain EKF).
        max_iterations: usize,
        /// Convergence tolerance on the mean change.
        tolerance: f64,
    },
}

impl Default for UpdateMethod {
    fn default() -> Self {
        UpdateMethod::Iterated { max_iterations: 3, tolerance: 1e-4 }
    }
}

/// Scratch memory of the update, reused every frame.
#[derive(Debug, Clone, Default)]
pub(crate) struct UpdateWorkspace {
    pub entries: Vec<ScalarEntry>,
    pub b: Vec<f64>,
    pub x_prior: DVector<f64>,
    pub p_prior: DMatrix<f64>,
    pub x_lin: DVector<f64>,
    pub x_best: DVector<f64>,
    pub p_best: DMatrix<f64>,
}

/// Result of one update.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct UpdateOutcome {
    pub nis: f64,
    pub log_likelihood: f64,
    pub skipped: usize,
    pub iterations: usize,
}

fn ensure_shapes(ws: &mut UpdateWorkspace, d: usize) {
    if ws.x_prior.len() != d {
        ws.x_prior = DVector::zeros(d);
        ws.x_lin = DVector::zeros(d);
        ws.x_best = DVector::zeros(d);
        ws.p_prior = DMatrix::zeros(d, d);
        ws.p_best = DMatrix::zeros(d, d);
    }
    ws.b.resize(d, 0.0);
}

/// One sequential pass over `entries` (linearised at `x_lin`), from prior `(x, p)` in place.
fn sequential_pass(
    entries: &[ScalarEntry],
    noise: &ObsNoise,
    huber: Option<f64>,
    x_lin: &DVector<f64>,
    x: &mut DVector<f64>,
    p: &mut DMatrix<f64>,
    b: &mut [f64],
) -> Result<(f64, f64)> {
    let (mut nis, mut ll) = (0.0, 0.0);
    for e in entries {
        b.fill(0.0);
        for (k, v) in e.row.entries() {
            crate::linalg::sym_column_axpy(p, k, v, b);
        }
        let r = e.std.unwrap_or_else(|| noise.std_for(&e.id));
        let mut s = r * r;
        let mut pred = e.h;
        for (k, v) in e.row.entries() {
            s += v * b[k];
            pred += v * (x[k] - x_lin[k]);
        }
        if !(s.is_finite() && s > 0.0) {
            return Err(CoreError::Numerical {
                stage: "update".into(),
                reason: format!("innovation variance of {} is {s}", e.id.label()),
            });
        }
        let mut innov = e.y - pred;
        if e.id.is_angle() {
            innov = wrap_angle(innov);
        }
        let z = innov.abs() / s.sqrt();
        nis += z * z;
        // Huber weighting: beyond `k` normalised units the entry counts as if its innovation
        // variance were s·z/k, which bounds its pull on the state to k standard deviations
        // and its covariance reduction accordingly (outliers, lost linearisations).
        let (s_used, loss) = match huber {
            Some(k) if z > k => (s * z / k, k * z - 0.5 * k * k),
            _ => (s, 0.5 * z * z),
        };
        let s = s_used;
        let gain = innov / s;
        for (xi, bi) in x.iter_mut().zip(b.iter()) {
            *xi += bi * gain;
        }
        crate::linalg::rank_one_downdate_lower(p, b, 1.0 / s);
        ll -= 0.5 * (2.0 * std::f64::consts::PI * s).ln() + loss;
    }
    crate::linalg::mirror_lower(p);
    Ok((nis, ll))
}

/// EKF (or iterated EKF) update of `(x, p)` in place with the entries present in `obs`,
/// first linearised at `x_lin0` (then, when iterating, at the latest posterior mean).
#[allow(clippy::too_many_arguments)] // one call site; the inputs are all distinct roles
pub(crate) fn ekf_update(
    model: &HandModel,
    obs: &Observation,
    noise: &ObsNoise,
    method: UpdateMethod,
    huber: Option<f64>,
    x_lin0: &DVector<f64>,
    x: &mut DVector<f64>,
    p: &mut DMatrix<f64>,
    ws: &mut UpdateWorkspace,
) -> Result<UpdateOutcome> {
    let d = x.len();
    ensure_shapes(ws, d);
    let iterations = match method {
        UpdateMethod::Ekf => 1,
        UpdateMethod::Iterated { max_iterations, .. } => max_iterations.max(1),
    };
    let tolerance = match method {
        UpdateMethod::Iterated { tolerance, .. } => tolerance,
        UpdateMethod::Ekf => 0.0,
    };
    ws.x_prior.copy_from(x);
    ws.x_lin.copy_from(x_lin0);
    if iterations > 1 {
        ws.p_prior.copy_from(p);
    }
    let mut out = UpdateOutcome::default();
    let mut last_residual = f64::INFINITY;
    let mut best = out;
    for it in 0..iterations {
        if it > 0 {
            ws.x_lin.copy_from(x);
        }
        let skipped = linearize_into(model, ws.x_lin.as_slice(), obs, &mut ws.entries)?;
        if ws.entries.is_empty() {
            return Ok(out);
        }
        if it > 0 {
            // Gauss–Newton guard: stop when relinearising at the latest posterior fits the
            // observation worse than the previous linearisation point did (divergence).
            let residual = normalised_residual(&ws.entries, noise);
            if residual > last_residual {
                if it >= 2 {
                    x.copy_from(&ws.x_best);
                    p.copy_from(&ws.p_best);
                    out = best;
                }
                break;
            }
            last_residual = residual;
            ws.x_best.copy_from(x);
            ws.p_best.copy_from(p);
            best = out;
            x.copy_from(&ws.x_prior);
            p.copy_from(&ws.p_prior);
        } else {
            last_residual = normalised_residual(&ws.entries, noise);
        }
        out.skipped = skipped;
        let (nis, ll) = sequential_pass(&ws.entries, noise, huber, &ws.x_lin, x, p, &mut ws.b)?;
        out.nis = nis;
        out.log_likelihood = ll;
        out.iterations = it + 1;
        let change = x.iter().zip(ws.x_lin.iter()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        if it + 1 < iterations && change < tolerance {
            break;
        }
    }
    Ok(out)
}

/// `Σ ((y − h)/r)²` of linearised entries at their linearisation point.
fn normalised_residual(entries: &[ScalarEntry], noise: &ObsNoise) -> f64 {
    entries
        .iter()
        .map(|e| {
            let r = e.std.unwrap_or_else(|| noise.std_for(&e.id));
            (e.innovation() / r).powi(2)
        })
        .sum()
}
