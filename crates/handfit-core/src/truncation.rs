//! Distribution truncation of a Gaussian by linear constraints (DESIGN.md §6, paper §4.2).
//!
//! Each constraint `l ≤ φᵀx ≤ u` cuts N(q, Q) in turn. With `σ = √(φᵀQφ)`,
//! `α = (l − φᵀq)/σ`, `β = (u − φᵀq)/σ` and the truncated standard normal's mean ν
//! and variance v on [α, β], the update only changes the direction φ and is rank one:
//! `g = Qφ/σ`, `q ← q + ν g`, `Q ← Q − (1 − v) g gᵀ` — algebraically equal to the
//! paper's eigendecomposition form (eq. 19–27, kept here as
//! [`truncate_reference`] for tests and benchmarks) at O(n²) instead of O(n³).

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::constraints::{ConstraintRef, ConstraintSet};
use crate::error::{CoreError, Result};
use crate::truncnorm::truncnorm_moments;

/// Default skip threshold c_skip: a constraint farther than this many standard
/// deviations on every bounded side is not applied (paper §4.2).
pub const DEFAULT_SKIP: f64 = 3.0;

/// Variances `φᵀQφ` at or below this (in the constraint's squared units) mean the form is
/// already known exactly; such a constraint is skipped (it cannot be cut further).
pub const MIN_FORM_VARIANCE: f64 = 1e-24;

/// Floor on the variance ratio v kept along φ after a cut (an equality or extremely
/// narrow constraint would otherwise make Q singular).
pub const MIN_VARIANCE_RATIO: f64 = 1e-12;

/// A constraint that acted during a truncation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActedConstraint {
    /// Index of the constraint in its set.
    pub index: usize,
    /// Normalised lower distance α (−∞ if no lower bound).
    pub alpha: f64,
    /// Normalised upper distance β (+∞ if no upper bound).
    pub beta: f64,
    /// Mean shift ν along φ, in standard deviations.
    pub nu: f64,
    /// Variance ratio v kept along φ (0 < v ≤ 1).
    pub variance_ratio: f64,
}

/// Scratch memory for [`truncate_sequential`] and [`truncate_mean`] (so the per-frame loop
/// allocates nothing). A clone keeps the buffers' capacity.
#[derive(Debug, Default)]
pub struct TruncationWorkspace {
    g: Vec<f64>,
    /// The cuts' directions `g_k`, one after another, and their factors `1 − v_k`
    /// ([`truncate_mean`]).
    cuts: Vec<f64>,
    shrink: Vec<f64>,
}

impl Clone for TruncationWorkspace {
    fn clone(&self) -> Self {
        use crate::tracker::clone_with_capacity as keep;
        TruncationWorkspace { g: keep(&self.g), cuts: keep(&self.cuts), shrink: keep(&self.shrink) }
    }
}

/// Normalised bounds (α, β) of constraint `k` under N(mean, cov), and σ.
#[inline]
fn normalised_bounds(set: &ConstraintSet, k: usize, mean: &[f64], cov: &DMatrix<f64>) -> (f64, f64, f64) {
    form_bounds(&set.get(k), mean, |i, j| cov[(i, j)])
}

/// (α, β, φᵀQφ) of constraint `c` with `entry(i, j)` giving the lower-triangle entry
/// `Q[i, j]` (i ≥ j) of the covariance.
#[inline]
fn form_bounds(c: &ConstraintRef<'_>, mean: &[f64], entry: impl Fn(usize, usize) -> f64) -> (f64, f64, f64) {
    let mut var = 0.0;
    for (a, (&i, &ci)) in c.indices.iter().zip(c.coefficients).enumerate() {
        var += ci * ci * entry(i, i);
        for (&j, &cj) in c.indices[..a].iter().zip(c.coefficients) {
            var += 2.0 * ci * cj * entry(i, j);
        }
    }
    let sigma = var.max(0.0).sqrt();
    let value = c.value(mean);
    ((c.lower - value) / sigma, (c.upper - value) / sigma, var)
}

/// `skip` must be positive (and not NaN).
fn check_skip(skip: f64) -> Result<()> {
    if skip > 0.0 {
        Ok(())
    } else {
        Err(CoreError::InvalidParameter { name: "skip".into(), reason: "must be positive".into(), value: skip })
    }
}

/// The truncated standard normal's moments on [α, β] for constraint `label`, or the
/// numerical error that none are left.
fn moments(label: &str, alpha: f64, beta: f64) -> Result<crate::truncnorm::TruncMoments> {
    truncnorm_moments(alpha, beta).ok_or_else(|| CoreError::Numerical {
        stage: "truncation".into(),
        reason: format!("constraint {label:?}: no moments for α = {alpha}, β = {beta}"),
    })
}

/// Whether a constraint with normalised bounds (α, β) is far on every bounded side.
#[inline]
pub fn is_far(alpha: f64, beta: f64, skip: f64) -> bool {
    (alpha.is_infinite() || alpha < -skip) && (beta.is_infinite() || beta > skip)
}

/// Whether any constraint of `set` would cut N(mean, cov) as the first of a sequential
/// truncation (O(terms) per constraint: a cheap test that lets callers skip copying a
/// covariance that no constraint would change).
pub fn would_act(mean: &DVector<f64>, cov: &DMatrix<f64>, set: &ConstraintSet, skip: f64) -> bool {
    (0..set.len()).any(|k| {
        let (alpha, beta, var) = normalised_bounds(set, k, mean.as_slice(), cov);
        var > MIN_FORM_VARIANCE && !is_far(alpha, beta, skip)
    })
}

/// Truncates N(mean, cov) by every constraint of `set` in order (rank-one form).
///
/// Constraints far from the mean ([`is_far`] with `skip`) and forms with no variance are
/// skipped before any O(n) work. `acted` is cleared and receives the constraints that
/// cut. Only `cov`'s values are used as given; it stays exactly symmetric.
///
/// # Errors
/// Dimension mismatch, a non-positive or NaN `skip`, or a truncation with no
/// probability mass left (a NaN moment).
pub fn truncate_sequential(
    mean: &mut DVector<f64>,
    cov: &mut DMatrix<f64>,
    set: &ConstraintSet,
    skip: f64,
    ws: &mut TruncationWorkspace,
    acted: &mut Vec<ActedConstraint>,
) -> Result<()> {
    truncate_with(mean, cov, set, skip, false, ws, acted)
}

/// Like [`truncate_sequential`], but only constraints whose bounds the mean violates
/// (α > 0 or β < 0) act. The tracker uses this for shape-only constraints on its
/// recursive belief: it pulls a mean that left the feasible set back in without
/// re-cutting, every frame, tails that an earlier frame already cut.
pub fn truncate_violated(
    mean: &mut DVector<f64>,
    cov: &mut DMatrix<f64>,
    set: &ConstraintSet,
    skip: f64,
    ws: &mut TruncationWorkspace,
    acted: &mut Vec<ActedConstraint>,
) -> Result<()> {
    truncate_with(mean, cov, set, skip, true, ws, acted)
}

fn truncate_with(
    mean: &mut DVector<f64>,
    cov: &mut DMatrix<f64>,
    set: &ConstraintSet,
    skip: f64,
    violated_only: bool,
    ws: &mut TruncationWorkspace,
    acted: &mut Vec<ActedConstraint>,
) -> Result<()> {
    let d = set.dim();
    check_sizes(mean, cov, d)?;
    check_skip(skip)?;
    acted.clear();
    // Room for every constraint at once, so later frames never grow the list.
    acted.reserve(set.len());
    ws.g.resize(d, 0.0);
    for k in 0..set.len() {
        let (alpha, beta, var) = normalised_bounds(set, k, mean.as_slice(), cov);
        if var <= MIN_FORM_VARIANCE || is_far(alpha, beta, skip) || (violated_only && alpha <= 0.0 && beta >= 0.0) {
            continue;
        }
        let m = moments(set.get(k).label, alpha, beta)?;
        let sigma = var.sqrt();
        let c = set.get(k);
        let g = &mut ws.g;
        g.fill(0.0);
        for (&j, &cj) in c.indices.iter().zip(c.coefficients) {
            crate::linalg::sym_column_axpy(cov, j, cj / sigma, g);
        }
        let v = m.variance.max(MIN_VARIANCE_RATIO);
        let shrink = 1.0 - v;
        for (mi, gi) in mean.iter_mut().zip(g.iter()) {
            *mi += m.mean * gi;
        }
        crate::linalg::rank_n_downdate_lower(cov, [&g[..]], [shrink]);
        acted.push(ActedConstraint { index: k, alpha, beta, nu: m.mean, variance_ratio: v });
    }
    if !acted.is_empty() {
        crate::linalg::mirror_lower(cov);
    }
    Ok(())
}

/// Exactly (bit for bit) the mean [`truncate_sequential`] gives, without forming or
/// changing a covariance: `cov` is read only (its lower triangle).
///
/// [`truncate_sequential`] downdates the lower triangle by `Q[r, c] −= g[r] · ((1 − v) g[c])`
/// once per cut, in order, and later cuts read only the entries their sparse forms touch
/// (φᵀQφ and the columns `Q φ`). Here those entries are formed on demand by replaying the
/// same operations on the one entry, so the mean costs O(d · terms · cuts) instead of an
/// O(d²) copy and an O(d²) downdate per cut — what the linearisation point and the reported
/// mean need every frame.
///
/// # Errors
/// As [`truncate_sequential`].
pub fn truncate_mean(
    mean: &mut DVector<f64>,
    cov: &DMatrix<f64>,
    set: &ConstraintSet,
    skip: f64,
    ws: &mut TruncationWorkspace,
    acted: &mut Vec<ActedConstraint>,
) -> Result<()> {
    let d = set.dim();
    check_sizes(mean, cov, d)?;
    check_skip(skip)?;
    acted.clear();
    acted.reserve(set.len());
    ws.cuts.clear();
    ws.cuts.reserve(set.len() * d);
    ws.shrink.clear();
    ws.shrink.reserve(set.len());
    ws.g.resize(d, 0.0);
    let data = cov.as_slice();
    for k in 0..set.len() {
        let (cuts, shrink) = (&ws.cuts, &ws.shrink);
        // Lower-triangle entry (r ≥ c) after the cuts so far, as the in-place downdate has it.
        let entry = |r: usize, c: usize| -> f64 {
            let mut v = data[c * d + r];
            for (g, &w) in cuts.chunks_exact(d).zip(shrink) {
                let cc = w * g[c];
                if cc != 0.0 {
                    v -= 0.0 + g[r] * cc;
                }
            }
            v
        };
        let c = set.get(k);
        let (alpha, beta, var) = form_bounds(&c, mean.as_slice(), entry);
        if var <= MIN_FORM_VARIANCE || is_far(alpha, beta, skip) {
            continue;
        }
        let m = moments(c.label, alpha, beta)?;
        let sigma = var.sqrt();
        let g = &mut ws.g;
        g.fill(0.0);
        for (&j, &cj) in c.indices.iter().zip(c.coefficients) {
            // As `sym_column_axpy`: rows above j from row j, the rest from column j.
            let v = cj / sigma;
            for (i, o) in g.iter_mut().enumerate() {
                *o += v * if i < j { entry(j, i) } else { entry(i, j) };
            }
        }
        let v = m.variance.max(MIN_VARIANCE_RATIO);
        for (mi, gi) in mean.iter_mut().zip(g.iter()) {
            *mi += m.mean * gi;
        }
        ws.cuts.extend_from_slice(g);
        ws.shrink.push(1.0 - v);
        acted.push(ActedConstraint { index: k, alpha, beta, nu: m.mean, variance_ratio: v });
    }
    Ok(())
}

fn check_sizes(mean: &DVector<f64>, cov: &DMatrix<f64>, d: usize) -> Result<()> {
    if mean.len() != d {
        return Err(CoreError::dim("mean", d, mean.len()));
    }
    if cov.nrows() != d || cov.ncols() != d {
        return Err(CoreError::dim("covariance (rows)", d, if cov.nrows() != d { cov.nrows() } else { cov.ncols() }));
    }
    Ok(())
}

/// Convenience form of [`truncate_sequential`] that validates and copies its inputs and
/// returns `(mean, cov, acted)`.
///
/// # Errors
/// Besides those of [`truncate_sequential`]: a non-finite mean or covariance, or a
/// covariance that is not symmetric positive definite (see
/// [`check_gaussian`](crate::gaussian::check_gaussian)).
pub fn truncate_gaussian(
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    set: &ConstraintSet,
    skip: f64,
) -> Result<(DVector<f64>, DMatrix<f64>, Vec<ActedConstraint>)> {
    check_sizes(mean, cov, set.dim())?;
    let mut c = crate::gaussian::check_gaussian("truncation input", mean, cov, |i| format!("entry {i}"))?;
    let mut m = mean.clone();
    let mut acted = Vec::new();
    truncate_sequential(&mut m, &mut c, set, skip, &mut TruncationWorkspace::default(), &mut acted)?;
    Ok((m, c, acted))
}

/// The paper's eigendecomposition form (eq. 19–27), generalised to two-sided bounds:
/// `TWTᵀ = Q`, a Householder reflection R with `R W^½ Tᵀ φ ∝ e₁`, the cut along the
/// first axis of the whitened space, and the inverse transform. O(n³) per constraint;
/// a reference for tests and the benchmark ratio, not for production use.
pub fn truncate_reference(
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    set: &ConstraintSet,
    skip: f64,
) -> Result<(DVector<f64>, DMatrix<f64>)> {
    let d = set.dim();
    check_sizes(mean, cov, d)?;
    let mut q = mean.clone();
    let mut qc = cov.clone();
    for k in 0..set.len() {
        let (alpha, beta, var) = normalised_bounds(set, k, q.as_slice(), &qc);
        if var <= MIN_FORM_VARIANCE || is_far(alpha, beta, skip) {
            continue;
        }
        let m = truncnorm_moments(alpha, beta).ok_or_else(|| CoreError::Numerical {
            stage: "reference truncation".into(),
            reason: format!("α = {alpha}, β = {beta}"),
        })?;
        let eig = SymmetricEigen::new(qc.clone());
        let t = &eig.eigenvectors;
        let w_half = DVector::from_iterator(d, eig.eigenvalues.iter().map(|w| w.max(0.0).sqrt()));
        let mut phi = DVector::zeros(d);
        for (i, a) in set.get(k).terms() {
            phi[i] = a;
        }
        // u = W^½ Tᵀ φ, |u| = σ; R reflects u/σ onto e₁.
        let u = (t.transpose() * &phi).component_mul(&w_half);
        let sigma = u.norm();
        let mut hv = u / sigma;
        hv[0] -= 1.0;
        let hn = hv.norm_squared();
        let mut r = DMatrix::<f64>::identity(d, d);
        if hn > 1e-300 {
            r -= &hv * hv.transpose() * (2.0 / hn);
        }
        // B = T W^½ Rᵀ maps whitened coordinates back.
        let b = t * DMatrix::from_diagonal(&w_half) * r.transpose();
        let mut mu = DVector::zeros(d);
        mu[0] = m.mean;
        let mut s = DMatrix::<f64>::identity(d, d);
        s[(0, 0)] = m.variance.max(MIN_VARIANCE_RATIO);
        q = &b * mu + q;
        qc = &b * s * b.transpose();
    }
    Ok((q, qc))
}

#[cfg(test)]
mod tests;
