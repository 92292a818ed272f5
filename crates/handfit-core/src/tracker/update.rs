//! The EKF measurement update (paper eq. 17–18) as sequential scalar updates.
//!
//! R is diagonal, so the batch update equals processing the present scalar entries one
//! after another against the same linearisation. Each scalar costs O(d·nnz) for `b = P hᵀ`
//! and O(d²/2) for `P ← P − b bᵀ/s` (written to both triangles, so P stays exactly
//! symmetric); `s ≥ r > 0` always. This is the optimal-gain form, algebraically equal to
//! the Joseph form for the Kalman gain. The sum of the sequential innovations' squared
//! normalised values is the NIS, and their log densities sum to the innovation
//! log-likelihood.
//!
//! No entry depends on the velocities, so the passes run on the observed block `o` (pose and
//! shape, 23 of 37 states for two fingers) alone, and the velocities `v` follow once at the
//! end by regression on `o`: with `Kᵀ = P⁻ₒₒ⁻¹ P⁻ₒᵥ` and `ΔP = P⁻ₒₒ − P⁺ₒₒ`,
//! `x⁺ᵥ = x⁻ᵥ + K (x⁺ₒ − x⁻ₒ)`, `P⁺ₒᵥ = P⁻ₒᵥ − ΔP Kᵀ`, `P⁺ᵥᵥ = P⁻ᵥᵥ − K ΔP Kᵀ` — exactly the
//! full update (the measurement leaves `v`'s regression on `o` unchanged), at a fraction of
//! the cost when the iterated update makes several passes.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::noise::ObsNoise;
use crate::error::{CoreError, Result};
use crate::layout::StateLayout;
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
    /// The full prior mean and the full linearisation point.
    pub x_prior: DVector<f64>,
    pub x_lin: DVector<f64>,
    pub null: DVector<f64>,
    pub delta: DVector<f64>,
    /// Full index of each observed-block (compact) index, and of each velocity.
    pub o_index: Vec<usize>,
    pub v_index: Vec<usize>,
    /// The observed block: mean, covariance, prior, linearisation point, best pass, null.
    pub xo: DVector<f64>,
    pub po: DMatrix<f64>,
    pub xo_prior: DVector<f64>,
    pub po_prior: DMatrix<f64>,
    pub xo_lin: DVector<f64>,
    pub xo_best: DVector<f64>,
    pub po_best: DMatrix<f64>,
    pub null_o: DVector<f64>,
    /// The velocities' regression (v × o and v × v): P ᵥₒ, P ᵥᵥ, K, KΔP, and the storage of
    /// the Cholesky factor of P⁻ₒₒ.
    pub p_vo: DMatrix<f64>,
    pub p_vv: DMatrix<f64>,
    pub k: DMatrix<f64>,
    pub kdp: DMatrix<f64>,
    pub chol: Option<DMatrix<f64>>,
    /// Regressed velocities of the latest pass and of the one before.
    pub v_new: DVector<f64>,
    pub v_lin: DVector<f64>,
}

/// Result of one update.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct UpdateOutcome {
    pub nis: f64,
    pub log_likelihood: f64,
    pub skipped: usize,
    pub iterations: usize,
}

fn ensure_shapes(ws: &mut UpdateWorkspace, layout: &StateLayout) {
    let d = layout.dim();
    if ws.x_prior.len() != d {
        ws.o_index = layout.pose().chain(layout.shape()).collect();
        ws.v_index = layout.velocity().collect();
        let (o, v) = (ws.o_index.len(), ws.v_index.len());
        ws.x_prior = DVector::zeros(d);
        ws.x_lin = DVector::zeros(d);
        ws.null = DVector::zeros(d);
        ws.delta = DVector::zeros(d);
        ws.xo = DVector::zeros(o);
        ws.po = DMatrix::zeros(o, o);
        ws.xo_prior = DVector::zeros(o);
        ws.po_prior = DMatrix::zeros(o, o);
        ws.xo_lin = DVector::zeros(o);
        ws.xo_best = DVector::zeros(o);
        ws.po_best = DMatrix::zeros(o, o);
        ws.null_o = DVector::zeros(o);
        ws.p_vo = DMatrix::zeros(v, o);
        ws.p_vv = DMatrix::zeros(v, v);
        ws.k = DMatrix::zeros(v, o);
        ws.kdp = DMatrix::zeros(v, o);
        ws.chol = Some(DMatrix::zeros(o, o));
        ws.v_new = DVector::zeros(v);
        ws.v_lin = DVector::zeros(v);
    }
    ws.b.resize(d, 0.0);
    ws.cols.resize(BLOCK * ws.o_index.len(), 0.0);
}

/// Compact index of full index `i` (an observed-block entry: pose or shape).
#[inline]
fn compact(layout: &StateLayout, i: usize) -> usize {
    let m = layout.pose_dim();
    if i < m {
        i
    } else {
        debug_assert!(i >= 2 * m, "a Jacobian row touches velocity {i}");
        i - m
    }
}

/// Entries processed together: their `P hᵀ` columns are formed against the same `P` (and
/// corrected for the block's earlier entries), then `P` is downdated once by the whole
/// block ([`crate::linalg::rank_n_downdate_lower`]). Algebraically this is exactly the
/// one-at-a-time sequential update; it only reads and writes `P` a quarter as often.
const BLOCK: usize = 4;

/// One sequential pass over `entries` (linearised at `x_lin`), from prior `(x, p)` in place.
/// `cols` is scratch of length `BLOCK · d`.
#[inline(never)]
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
    let x_lin = x_lin.as_slice();
    let x = x.as_mut_slice();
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
    free_scale: bool,
) -> Result<UpdateOutcome> {
    let layout = model.layout();
    ensure_shapes(ws, &layout);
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
    // The observed block.
    let o = ws.o_index.len();
    let m = layout.pose_dim();
    gather_observed(m, x.as_slice(), ws.xo.as_mut_slice());
    gather_observed(m, x_lin0.as_slice(), ws.xo_lin.as_mut_slice());
    gather_observed(m, ws.null.as_slice(), ws.null_o.as_mut_slice());
    let d = x.len();
    for (a, &j) in ws.o_index.iter().enumerate() {
        gather_observed(m, &p.as_slice()[j * d..(j + 1) * d], &mut ws.po.as_mut_slice()[a * o..(a + 1) * o]);
    }
    ws.xo_prior.copy_from(&ws.xo);
    ws.po_prior.copy_from(&ws.po);
    velocity_gain(ws, p)?;
    let mut out = UpdateOutcome::default();
    let mut last_residual = f64::INFINITY;
    let mut best = out;
    for it in 0..iterations {
        if it > 0 {
            ws.xo_lin.copy_from(&ws.xo);
            scatter_observed(m, ws.xo.as_slice(), ws.x_lin.as_mut_slice());
        }
        let skipped = linearize_into(model, ws.x_lin.as_slice(), obs, &mut ws.entries)?;
        if ws.entries.is_empty() {
            if it == 0 {
                return Ok(out);
            }
            // Nothing left to relinearise at: keep the previous pass.
            break;
        }
        for e in &mut ws.entries {
            for k in 0..e.row.len {
                e.row.idx[k] = compact(&layout, e.row.idx[k]);
            }
        }
        if oc {
            annihilate(&mut ws.entries, &ws.null_o);
        }
        if it > 0 {
            // Gauss–Newton guard: stop when relinearising at the latest posterior fits the
            // observation worse than the previous linearisation point did (divergence).
            let residual = normalised_residual(&ws.entries, noise);
            if residual > last_residual {
                if it >= 2 {
                    std::mem::swap(&mut ws.xo, &mut ws.xo_best);
                    std::mem::swap(&mut ws.po, &mut ws.po_best);
                    out = best;
                }
                break;
            }
            last_residual = residual;
            // Keep this pass's result by swapping buffers (no copy), then restart from the prior.
            std::mem::swap(&mut ws.xo, &mut ws.xo_best);
            std::mem::swap(&mut ws.po, &mut ws.po_best);
            best = out;
            ws.xo.copy_from(&ws.xo_prior);
            ws.po.copy_from(&ws.po_prior);
        } else {
            last_residual = normalised_residual(&ws.entries, noise);
        }
        out.skipped = skipped;
        let (nis, ll) = sequential_pass(&ws.entries, noise, huber, &ws.xo_lin, &mut ws.xo, &mut ws.po, &mut ws.cols)?;
        out.nis = nis;
        out.log_likelihood = ll;
        out.iterations = it + 1;
        if it + 1 < iterations {
            // Largest change of the step in units of the prior std of each entry, the
            // velocities' (by their regression) included.
            let mut change =
                (0..o).map(|a| (ws.xo[a] - ws.xo_lin[a]).abs() / ws.po_prior[(a, a)].sqrt()).fold(0.0, f64::max);
            let mut v_new = std::mem::take(&mut ws.v_new);
            regressed_velocities(ws, ws.x_prior.as_slice(), v_new.as_mut_slice());
            for (b, &j) in ws.v_index.iter().enumerate() {
                let before = if it == 0 { x_lin0[j] } else { ws.v_lin[b] };
                change = change.max((v_new[b] - before).abs() / p[(j, j)].sqrt());
            }
            ws.v_lin.copy_from(&v_new);
            ws.v_new = v_new;
            if change < tolerance {
                break;
            }
        }
    }
    regress_velocities(ws, x, p)?;
    if oc {
        transport_scale_direction(&layout, &ws.x_prior, &ws.null, x, p, &mut ws.delta, &mut ws.b);
    }
    Ok(out)
}

/// `out ← full[o]`: the observed block (pose, then shape) of a full-length slice.
#[inline]
fn gather_observed(m: usize, full: &[f64], out: &mut [f64]) {
    out[..m].copy_from_slice(&full[..m]);
    out[m..].copy_from_slice(&full[2 * m..]);
}

/// `full[o] ← compact`, the inverse of [`gather_observed`].
#[inline]
fn scatter_observed(m: usize, compact: &[f64], full: &mut [f64]) {
    full[..m].copy_from_slice(&compact[..m]);
    full[2 * m..].copy_from_slice(&compact[m..]);
}

/// `a ← a − b` element-wise on equally shaped matrices.
#[inline]
fn sub_assign(a: &mut DMatrix<f64>, b: &DMatrix<f64>) {
    for (x, y) in a.as_mut_slice().iter_mut().zip(b.as_slice()) {
        *x -= y;
    }
}

/// The velocities' regression gain on the observed block, `K = P⁻ᵥₒ P⁻ₒₒ⁻¹` (into `ws.k`,
/// with `P⁻ᵥₒ` kept in `ws.p_vo`; see the module docs). The velocity-by-observed matrices
/// are held v × o, so every kernel here and in [`regress_velocities`] is an axpy along a
/// contiguous column of length v.
#[inline(never)]
fn velocity_gain(ws: &mut UpdateWorkspace, p: &DMatrix<f64>) -> Result<()> {
    let (o, v, d) = (ws.o_index.len(), ws.v_index.len(), p.nrows());
    let m = v;
    let mut chol_store = ws.chol.take().unwrap_or_else(|| DMatrix::zeros(o, o));
    chol_store.copy_from(&ws.po_prior);
    let Some(chol) = nalgebra::linalg::Cholesky::new(chol_store) else {
        return Err(CoreError::Numerical {
            stage: "update".into(),
            reason: "the observed block of the prior covariance is not positive definite".into(),
        });
    };
    // K = P⁻ᵥₒ P⁻ₒₒ⁻¹ (v × o), starting from P⁻ᵥₒ: column a is rows m..2m of full column o[a].
    {
        let pd = p.as_slice();
        let k = ws.k.as_mut_slice();
        for (a, &j) in ws.o_index.iter().enumerate() {
            k[a * v..(a + 1) * v].copy_from_slice(&pd[j * d + m..j * d + 2 * m]);
        }
        ws.p_vo.copy_from(&ws.k);
        crate::linalg::right_solve_cholesky_in_place(chol.l_dirty(), &mut ws.k);
    }
    ws.chol = Some(chol.unpack_dirty());
    Ok(())
}

/// The velocities of `x⁻ᵥ + K (x_o − x⁻ₒ)` into `out` (K from [`velocity_gain`]).
fn regressed_velocities(ws: &UpdateWorkspace, x_prior: &[f64], out: &mut [f64]) {
    let v = ws.v_index.len();
    let m = v;
    out.copy_from_slice(&x_prior[m..2 * m]);
    let k = ws.k.as_slice();
    for a in 0..ws.o_index.len() {
        let dx = ws.xo[a] - ws.xo_prior[a];
        for (xv, &kba) in out.iter_mut().zip(&k[a * v..(a + 1) * v]) {
            *xv += kba * dx;
        }
    }
}

/// Writes the observed block's posterior back and regresses the velocities on it, with the
/// gain [`velocity_gain`] formed from the prior.
#[inline(never)]
fn regress_velocities(ws: &mut UpdateWorkspace, x: &mut DVector<f64>, p: &mut DMatrix<f64>) -> Result<()> {
    let (o, v, d) = (ws.o_index.len(), ws.v_index.len(), x.len());
    let m = v;
    // ΔP = P⁻ₒₒ − P⁺ₒₒ (in po_prior, no longer needed).
    sub_assign(&mut ws.po_prior, &ws.po);
    // KΔP (v × o); P⁺ᵥₒ = P⁻ᵥₒ − KΔP; P⁺ᵥᵥ = P⁻ᵥᵥ − KΔP Kᵀ; x⁺ᵥ = x⁻ᵥ + K (x⁺ₒ − x⁻ₒ).
    crate::linalg::matmul_into(&mut ws.kdp, &ws.k, &ws.po_prior);
    sub_assign(&mut ws.p_vo, &ws.kdp);
    {
        let pd = p.as_mut_slice();
        for b in 0..v {
            ws.p_vv.as_mut_slice()[b * v..(b + 1) * v].copy_from_slice(&pd[(m + b) * d + m..(m + b) * d + 2 * m]);
        }
    }
    crate::linalg::sub_abt_in_place(&mut ws.p_vv, &ws.kdp, &ws.k);
    let xs = x.as_mut_slice();
    let mut v_new = std::mem::take(&mut ws.v_new);
    regressed_velocities(ws, ws.x_prior.as_slice(), v_new.as_mut_slice());
    xs[m..2 * m].copy_from_slice(v_new.as_slice());
    ws.v_new = v_new;
    // Back into the full state: the observed block's columns (their observed rows, then their
    // velocity rows P⁺ᵥₒ), then the velocity columns (observed rows (P⁺ᵥₒ)ᵀ, velocity rows
    // P⁺ᵥᵥ symmetrised).
    scatter_observed(m, ws.xo.as_slice(), xs);
    let pd = p.as_mut_slice();
    let pvo = ws.p_vo.as_slice();
    for (a, &j) in ws.o_index.iter().enumerate() {
        scatter_observed(m, &ws.po.as_slice()[a * o..(a + 1) * o], &mut pd[j * d..(j + 1) * d]);
        pd[j * d + m..j * d + 2 * m].copy_from_slice(&pvo[a * v..(a + 1) * v]);
    }
    for b in 0..v {
        let col = &mut pd[(m + b) * d..(m + b + 1) * d];
        for (a, &j) in ws.o_index.iter().enumerate() {
            col[j] = pvo[a * v + b];
        }
        for c in 0..v {
            col[m + c] = 0.5 * (ws.p_vv[(c, b)] + ws.p_vv[(b, c)]);
        }
    }
    Ok(())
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
#[inline(never)]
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
#[inline(never)]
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

/// `Σ ((y − h)/r)²` of linearised entries at their linearisation point.
#[inline(never)]
fn normalised_residual(entries: &[ScalarEntry], noise: &ObsNoise) -> f64 {
    entries
        .iter()
        .map(|e| {
            let r = e.std.unwrap_or_else(|| noise.std_for(&e.id));
            (e.innovation() / r).powi(2)
        })
        .sum()
}
