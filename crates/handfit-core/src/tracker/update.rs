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

use crate::error::{CoreError, Result};
use crate::layout::StateLayout;
use crate::measurement::{linearize_into, Residuals, ScalarEntry};
use crate::model::HandModel;
use crate::observation::ObsNoise;
use crate::observation::{wrap_angle, Observation};

/// How the measurement update linearises h.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum UpdateMethod {
    /// The paper's EKF: one linearisation at the prediction.
    Ekf,
    /// Iterated EKF (Gauss–Newton on the MAP cost): relinearise at the latest posterior
    /// mean up to `max_iterations` times, stopping when the step's largest change falls
    /// below `tolerance`, measured for each state entry in units of its prior std (so one
    /// threshold fits pixels, radians and lengths alike).
    Iterated {
        /// Most linearisations per update (≥ 1; 1 is the plain EKF).
        max_iterations: usize,
        /// Convergence tolerance on the mean change, in prior standard deviations.
        tolerance: f64,
    },
}

impl Default for UpdateMethod {
    fn default() -> Self {
        UpdateMethod::Iterated { max_iterations: 3, tolerance: 0.1 }
    }
}

/// Scratch memory of the update, reused every frame.
#[derive(Debug, Clone, Default)]
pub(crate) struct UpdateWorkspace {
    pub entries: Vec<ScalarEntry>,
    pub b: Vec<f64>,
    pub cols: Vec<f64>,
    pub x_prior: DVector<f64>,
    pub p_prior: DMatrix<f64>,
    pub x_lin: DVector<f64>,
    pub x_best: DVector<f64>,
    pub p_best: DMatrix<f64>,
    pub null: DVector<f64>,
    pub delta: DVector<f64>,
    pub fold: super::fold::FoldWorkspace,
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
        ws.null = DVector::zeros(d);
        ws.delta = DVector::zeros(d);
    }
    ws.b.resize(d, 0.0);
    ws.cols.resize(BLOCK * d, 0.0);
}

/// Entries processed together: their `P hᵀ` columns are formed against the same `P` (and
/// corrected for the block's earlier entries), then `P` is downdated once by the whole
/// block ([`crate::linalg::rank_n_downdate_lower`]). Algebraically this is exactly the
/// one-at-a-time sequential update; it only reads and writes `P` a quarter as often.
const BLOCK: usize = 4;

/// One sequential pass over `entries` (linearised at `x_lin`), from prior `(x, p)` in place.
/// `cols` is scratch of length `BLOCK · d`.
fn sequential_pass(
    entries: &[ScalarEntry],
    noise: &ObsNoise,
    huber: Option<f64>,
    x_lin: &DVector<f64>,
    x: &mut DVector<f64>,
    p: &mut DMatrix<f64>,
    cols: &mut [f64],
) -> Result<(f64, f64)> {
    let d = x.len();
    let (mut nis, mut ll) = (0.0, 0.0);
    for chunk in entries.chunks(BLOCK) {
        let mut w = [0.0; BLOCK];
        for (n, e) in chunk.iter().enumerate() {
            let (done, rest) = cols.split_at_mut(n * d);
            let b = &mut rest[..d];
            b.fill(0.0);
            for (k, v) in e.row.entries() {
                crate::linalg::sym_column_axpy(p, k, v, b);
            }
            // The block's earlier entries are not in P yet: b ← b − Σₘ wₘ bₘ (bₘᵀ h).
            for (m, bm) in done.chunks_exact(d).enumerate() {
                let c = w[m] * e.row.entries().map(|(k, v)| v * bm[k]).sum::<f64>();
                if c != 0.0 {
                    for (bi, &bmi) in b.iter_mut().zip(bm) {
                        *bi -= c * bmi;
                    }
                }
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
            w[n] = 1.0 / s_used;
            let gain = innov * w[n];
            for (xi, bi) in x.iter_mut().zip(b.iter()) {
                *xi += bi * gain;
            }
            ll -= 0.5 * (2.0 * std::f64::consts::PI * s_used).ln() + loss;
        }
        let c = &cols[..];
        match chunk.len() {
            4 => {
                crate::linalg::rank_n_downdate_lower(p, [&c[..d], &c[d..2 * d], &c[2 * d..3 * d], &c[3 * d..4 * d]], w)
            }
            3 => crate::linalg::rank_n_downdate_lower(p, [&c[..d], &c[d..2 * d], &c[2 * d..3 * d]], [w[0], w[1], w[2]]),
            2 => crate::linalg::rank_n_downdate_lower(p, [&c[..d], &c[d..2 * d]], [w[0], w[1]]),
            _ => crate::linalg::rank_n_downdate_lower(p, [&c[..d]], [w[0]]),
        }
    }
    crate::linalg::mirror_lower(p);
    Ok((nis, ll))
}

/// EKF (or iterated EKF) update of `(x, p)` in place with the entries present in `obs` and
/// the `extra` residuals, first linearised at `x_lin0` (then, when iterating, at the latest
/// posterior mean).
#[allow(clippy::too_many_arguments)] // one call site; the inputs are all distinct roles
pub(crate) fn ekf_update(
    model: &HandModel,
    obs: &Observation,
    extra: Option<&dyn Residuals>,
    noise: &ObsNoise,
    method: UpdateMethod,
    huber: Option<f64>,
    x_lin0: &DVector<f64>,
    x: &mut DVector<f64>,
    p: &mut DMatrix<f64>,
    ws: &mut UpdateWorkspace,
    free_scale: bool,
    curvature: super::CurvatureInflation,
    folds: &[super::fold::FlexionBound],
    fold_reach: f64,
) -> Result<UpdateOutcome> {
    let d = x.len();
    ensure_shapes(ws, d);
    let layout = model.layout();
    // With the scale free, every row is made to annihilate the prior mean's symmetry
    // direction and the covariance is transported to the new mean afterwards (see
    // `annihilate`, `transport_scale_direction`); with the scale fixed there is no such
    // direction left.
    let oc = free_scale;
    if oc {
        scale_null_into(&layout, x, &mut ws.null);
    }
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
    if iterations > 1 || !folds.is_empty() {
        ws.p_prior.copy_from(p);
    }
    let mut out = UpdateOutcome::default();
    let mut last_residual = f64::INFINITY;
    let mut best = out;
    // Whether `ws.entries` are the linearisation of the result (not of a rejected pass).
    let mut entries_of_result = true;
    for it in 0..iterations {
        if it > 0 {
            ws.x_lin.copy_from(x);
        }
        let skipped = linearize_into(model, ws.x_lin.as_slice(), obs, &mut ws.entries)?;
        let prior_p = if it == 0 { &*p } else { &ws.p_prior };
        match curvature {
            super::CurvatureInflation::Off => {}
            super::CurvatureInflation::Full => {
                super::curvature::inflate_by_curvature(model, obs, noise, &ws.x_lin, prior_p, &mut ws.entries)?;
            }
            super::CurvatureInflation::Fingers => {
                super::curvature::inflate_finger_blocks(model, noise, &ws.x_lin, prior_p, &mut ws.entries, false);
            }
            super::CurvatureInflation::FingersDamped => {
                super::curvature::inflate_finger_blocks(model, noise, &ws.x_lin, prior_p, &mut ws.entries, true);
            }
        }
        if let Some(r) = extra {
            r.linearise_append(model, ws.x_lin.as_slice(), &mut ws.entries)?;
        }
        if ws.entries.is_empty() {
            return Ok(out);
        }
        if oc {
            annihilate(&mut ws.entries, &ws.null);
        }
        if it > 0 {
            // Gauss–Newton guard: stop when relinearising at the latest posterior fits the
            // observation worse than the previous linearisation point did (divergence).
            let residual = normalised_residual(&ws.entries, noise);
            if residual > last_residual {
                if it >= 2 {
                    std::mem::swap(x, &mut ws.x_best);
                    std::mem::swap(p, &mut ws.p_best);
                    out = best;
                }
                entries_of_result = false;
                break;
            }
            last_residual = residual;
            // Keep this pass's result by swapping buffers (no copy), then restart from the prior.
            std::mem::swap(x, &mut ws.x_best);
            std::mem::swap(p, &mut ws.p_best);
            best = out;
            x.copy_from(&ws.x_prior);
            p.copy_from(&ws.p_prior);
        } else {
            last_residual = normalised_residual(&ws.entries, noise);
        }
        out.skipped = skipped;
        let (nis, ll) = sequential_pass(&ws.entries, noise, huber, &ws.x_lin, x, p, &mut ws.cols)?;
        out.nis = nis;
        out.log_likelihood = ll;
        out.iterations = it + 1;
        if it + 1 < iterations {
            // Largest change of the step in units of the prior std of each entry.
            let change = (0..d).map(|i| (x[i] - ws.x_lin[i]).abs() / ws.p_prior[(i, i)].sqrt()).fold(0.0, f64::max);
            if change < tolerance {
                break;
            }
        }
    }
    if !folds.is_empty() && entries_of_result {
        super::fold::correct_folds(
            model,
            obs,
            noise,
            huber,
            folds,
            fold_reach,
            &ws.entries,
            &ws.x_lin,
            super::fold_gate::Prior { x: &ws.x_prior, p: &ws.p_prior },
            x,
            p,
            &mut ws.fold,
        )?;
    }
    if oc {
        transport_scale_direction(&layout, &ws.x_prior, &ws.null, x, p, &mut ws.delta, &mut ws.b);
    }
    Ok(out)
}

/// The direction of the exact scale symmetry at `x` (DESIGN.md §7): `N(x) = S x` with
/// `q/2, q̇/2` on the quaternion and its rate, `−r, −palm` on the shape, 0 elsewhere.
pub(crate) fn scale_null_into(layout: &StateLayout, x: &DVector<f64>, out: &mut DVector<f64>) {
    out.fill(0.0);
    let m = layout.pose_dim();
    for i in layout.quaternion() {
        out[i] = 0.5 * x[i];
        out[i + m] = 0.5 * x[i + m];
    }
    for i in layout.shape() {
        out[i] = -x[i];
    }
}

/// Observability-consistent rows: each row is changed, on its own support and by the least
/// amount, so that it annihilates `null` exactly (a row linearised away from the prior mean
/// otherwise carries information along the prior's unobservable scale direction). Entries
/// below 1e-12 of the row's largest are rounding noise of a derivative that is zero
/// analytically (e.g. a palm-line offset's along the line), not support: counting them
/// moved the whole correction onto them.
fn annihilate(entries: &mut [ScalarEntry], null: &DVector<f64>) {
    for e in entries {
        let row = &mut e.row;
        let big = (0..row.len).map(|k| row.val[k].abs()).fold(0.0, f64::max);
        let noise = 1e-12 * big;
        let (mut c, mut n2) = (0.0, 0.0);
        for k in 0..row.len {
            let nk = null[row.idx[k]];
            c += row.val[k] * nk;
            if row.val[k].abs() > noise {
                n2 += nk * nk;
            }
        }
        if n2 > 0.0 && c != 0.0 {
            let f = c / n2;
            for k in 0..row.len {
                if row.val[k].abs() > noise {
                    row.val[k] -= f * null[row.idx[k]];
                }
            }
        }
    }
}

/// Moves the covariance's unobservable scale direction from `N(x⁻)` to `N(x⁺)` after an
/// update changed the mean from `x⁻` to `x⁺`: `P ← T P Tᵀ` with `T = I + (N(x⁺) − N(x⁻)) nᵀ`,
/// `n = 2q⁻/|q⁻|²` (so that `n·N(x⁻) = 1` and `T` is the identity on directions with no
/// scale component). To first order this is the change of base point of a chart in which
/// the symmetry is a translation of the log-scale; without it the next update, which
/// annihilates `N(x⁺)`, informs the stale direction `N(x⁻)` a little every frame.
///
/// `null_prior` is `N(x⁻)` ([`scale_null_into`]); `delta` and `w` are scratch.
pub(crate) fn transport_scale_direction(
    layout: &StateLayout,
    x_prior: &DVector<f64>,
    null_prior: &DVector<f64>,
    x: &DVector<f64>,
    p: &mut DMatrix<f64>,
    delta: &mut DVector<f64>,
    w: &mut [f64],
) {
    let n2: f64 = layout.quaternion().map(|i| x_prior[i] * x_prior[i]).sum();
    if !(n2 > 0.0) {
        return;
    }
    scale_null_into(layout, x, delta);
    *delta -= null_prior;
    w.fill(0.0);
    for i in layout.quaternion() {
        crate::linalg::sym_column_axpy(p, i, 2.0 * x_prior[i] / n2, w);
    }
    let c: f64 = layout.quaternion().map(|i| 2.0 * x_prior[i] / n2 * w[i]).sum();
    let d = p.nrows();
    for j in 0..d {
        for i in j..d {
            let v = delta[i] * w[j] + w[i] * delta[j] + c * delta[i] * delta[j];
            p[(i, j)] += v;
        }
    }
    crate::linalg::mirror_lower(p);
}

/// Runs `cut` on `(x, p)` and then, with the scale free (`layout` given), moves the
/// covariance's scale direction from `N(x)` before the cut to `N(x)` after it
/// ([`transport_scale_direction`]), as the update does for its own step.
///
/// A cut along a form φ with `φ·N(x) = 0` (a joint limit: the angles do not move along the
/// symmetry) adds information along φ only, so the information along `N(x⁻)` is unchanged; but
/// it moves the mean along φ's correlations, scale and lengths included, so without the
/// transport the next frame sees the old information along a direction that is no longer the
/// symmetry's. Over long runs these small turns pile up into information nobody measured.
pub(crate) fn with_scale_transport<T>(
    layout: Option<&StateLayout>,
    ws: &mut UpdateWorkspace,
    x: &mut DVector<f64>,
    p: &mut DMatrix<f64>,
    cut: impl FnOnce(&mut DVector<f64>, &mut DMatrix<f64>) -> Result<T>,
) -> Result<T> {
    let Some(layout) = layout else {
        return cut(x, p);
    };
    ensure_shapes(ws, x.len());
    ws.x_prior.copy_from(x);
    scale_null_into(layout, x, &mut ws.null);
    let out = cut(x, p)?;
    if ws.x_prior != *x {
        transport_scale_direction(layout, &ws.x_prior, &ws.null, x, p, &mut ws.delta, &mut ws.b);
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
