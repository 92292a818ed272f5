//! Distribution truncation of a Gaussian by linear constraints (DESIGN.md §6, paper §4.2).
//!
//! Each constraint `l ≤ φᵀx ≤ u` cuts N(q, Q) in turn. With `σ = √(φᵀQφ)`,
//! `α = (l − φᵀq)/σ`, `β = (u − φᵀq)/σ` and the truncated standard normal's mean ν
//! and variance v on [α, β], the update only changes the direction φ and is rank one:
//! `g = Qφ/σ`, `q ← q + ν g`, `Q ← Q − (1 − v) g gᵀ` — algebraically equal to the
//! paper's eigendecomposition form (eq. 19–27, kept here as
//! [`truncate_reference`] for tests and benchmarks) at O(n²) instead of O(n³).
//!
//! Nothing depends on a row's scale or the covariance's absolute size (DESIGN.md §6,
//! "Scale"): rows are normalised by an exact power of two, "known exactly" is a relative
//! test, far tails and priors much wider than their bounds keep their exact variance
//! ratio, and cuts that keep less than [`PROJECTED_CUT_BELOW`] of the variance are applied
//! in a projected form that does not cancel.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::constraints::{ConstraintRef, ConstraintSet};
use crate::error::{CoreError, Result};
use crate::gaussian::Gaussian;
use crate::truncnorm::truncnorm_moments;

/// Default skip threshold c_skip: a constraint farther than this many standard
/// deviations on every bounded side is not applied (paper §4.2).
pub const DEFAULT_SKIP: f64 = 3.0;

/// A form is treated as known exactly, and its constraint skipped (it cannot be cut
/// further), when its variance `φᵀQφ` is at or below this fraction of `(Σ|φᵢ|√Qᵢᵢ)²` (the
/// variance it would have were its terms perfectly correlated: the rest is rounding), or,
/// with the mean inside the bounds, of the square of the larger finite bound's magnitude
/// (a spread below the bounds' resolution; this is what stops repeated truncation from
/// shrinking a pinned form without end). Both are relative, so they do not depend on the
/// units of the row or of the state; a mean outside its bounds is always pulled in.
pub const MIN_FORM_RELATIVE_VARIANCE: f64 = 1e-24;

/// Floor on the variance ratio v kept along φ after a cut: the smallest positive normal
/// number, which only keeps it from being zero. The floor that keeps Q usable is
/// relative to the bounds instead (DESIGN.md §6, "Scale"): a floor relative to the
/// prior would break the uniform limit of a wide prior, and leave a correlated box's
/// later cuts room to move the mean out of an earlier slab (by about `v` times the
/// distance moved).
pub const MIN_VARIANCE_RATIO: f64 = f64::MIN_POSITIVE;

/// The variance ratio a cut of `form` keeps: the exact `v` on `[α, β]`, floored at the
/// bounds' resolution — a kept variance of [`MIN_FORM_RELATIVE_VARIANCE`] times the
/// squared magnitude of the finite bounds, where a form inside them counts as known
/// exactly — unless that exceeds the prior's variance or the interval's uniform variance
/// `(β − α)²/12`. (Without it, an infeasible set cut over and over drives Q singular.)
#[inline]
fn kept_variance_ratio(form: &Form, v: f64) -> f64 {
    let w = form.beta - form.alpha;
    let resolution = MIN_FORM_RELATIVE_VARIANCE * form.magnitude * form.magnitude / form.var;
    v.max(resolution.min(w * w / 12.0).min(1.0)).max(MIN_VARIANCE_RATIO)
}

/// Below this variance ratio v the cut is applied in its projected form (see
/// [`truncate_sequential`]): `Q − (1 − v) g gᵀ` alone loses about `ε/v` of the kept
/// variance to cancellation (all of it once `1 − v` rounds to 1). Above it, the plain
/// rank-one form is already good to `1e-10` relative.
pub const PROJECTED_CUT_BELOW: f64 = 1e-6;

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
    /// `A φ` of a projected cut ([`truncate_sequential`]).
    r: Vec<f64>,
    /// The cuts' directions `g_k`, one after another, and their factors `1 − v_k`
    /// ([`truncate_mean`]).
    cuts: Vec<f64>,
    shrink: Vec<f64>,
    /// Per cut, its projection step if it had one ([`truncate_mean`]); the vectors `r_k` of
    /// the projected cuts one after another in `proj_r`.
    proj: Vec<Option<Projection>>,
    proj_r: Vec<f64>,
}

/// The projection step of one cut with a small variance ratio: `A ← A − (r gᵀ + g rᵀ)/σ +
/// coef · g gᵀ`, `r` at `start` in [`TruncationWorkspace::proj_r`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Projection {
    start: usize,
    sigma: f64,
    coef: f64,
    /// A single-entry row's index `k` and `v σ / φ̂ₖ`: its row and column of Q end as
    /// exactly `v Q[:, k]` = that factor times `g`.
    pin: Option<(usize, f64)>,
}

/// The pinned row and column of a projected cut by a single-entry row (see [`Projection`]).
#[inline]
fn single_entry_pin(c: &ConstraintRef<'_>, scale: f64, sigma: f64, v: f64) -> Option<(usize, f64)> {
    match (c.indices, c.coefficients) {
        ([k], [ck]) => Some((*k, v * sigma / (ck / scale))),
        _ => None,
    }
}

impl Clone for TruncationWorkspace {
    fn clone(&self) -> Self {
        use crate::util::clone_with_capacity as keep;
        TruncationWorkspace {
            g: keep(&self.g),
            r: keep(&self.r),
            cuts: keep(&self.cuts),
            shrink: keep(&self.shrink),
            proj: keep(&self.proj),
            proj_r: keep(&self.proj_r),
        }
    }
}

/// A constraint's row seen under N(mean, cov), in the row's normalised units.
#[derive(Debug, Clone, Copy)]
struct Form {
    /// Normalised lower and upper distances α, β.
    alpha: f64,
    beta: f64,
    /// `φ̂ᵀQφ̂` of the normalised row `φ̂ = φ/scale`.
    var: f64,
    /// The power of two the row and its bounds are divided by (the largest coefficient's
    /// binary order of magnitude): exact, so rows of ordinary size keep every bit, and
    /// neither `φᵀQφ` nor the bounds over- or underflow for rows scaled by 1e±150.
    scale: f64,
    /// Whether the form is known exactly up to rounding ([`MIN_FORM_RELATIVE_VARIANCE`]).
    exact: bool,
    /// The largest finite normalised bound's magnitude.
    magnitude: f64,
}

/// The power of two at or below `max |c|` (`c` finite, not all zero), or that maximum
/// itself if it is subnormal.
#[inline]
fn row_scale(coefficients: &[f64]) -> f64 {
    let m = coefficients.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    let p = f64::from_bits(m.to_bits() & 0x7ff0_0000_0000_0000);
    if p == 0.0 {
        m
    } else {
        p
    }
}

/// The [`Form`] of constraint `k` under N(mean, cov).
#[inline]
fn normalised_bounds(set: &ConstraintSet, k: usize, mean: &[f64], cov: &DMatrix<f64>) -> Form {
    form_bounds(&set.get(k), mean, |i, j| cov[(i, j)])
}

/// The [`Form`] of constraint `c` with `entry(i, j)` giving the lower-triangle entry
/// `Q[i, j]` (i ≥ j) of the covariance.
#[inline]
fn form_bounds(c: &ConstraintRef<'_>, mean: &[f64], entry: impl Fn(usize, usize) -> f64) -> Form {
    let scale = row_scale(c.coefficients);
    let (mut var, mut spread, mut value) = (0.0, 0.0, 0.0);
    for (a, (&i, &ci)) in c.indices.iter().zip(c.coefficients).enumerate() {
        let ci = ci / scale;
        let qii = entry(i, i);
        var += ci * ci * qii;
        spread += ci.abs() * qii.max(0.0).sqrt();
        value += ci * mean[i];
        for (&j, &cj) in c.indices[..a].iter().zip(c.coefficients) {
            var += 2.0 * ci * (cj / scale) * entry(i, j);
        }
    }
    let sigma = var.max(0.0).sqrt();
    let (lower, upper) = (c.lower / scale, c.upper / scale);
    // Known exactly: the form's spread is rounding noise of its terms' spreads, or, with
    // the mean inside the bounds, below the resolution of the values involved (a mean
    // outside is always pulled in, however narrow the prior).
    let inside = lower <= value && value <= upper;
    let magnitude = [lower, upper].iter().filter(|v| v.is_finite()).fold(0.0f64, |m, v| m.max(v.abs()));
    let exact = var <= MIN_FORM_RELATIVE_VARIANCE * spread * spread
        || (inside && var <= MIN_FORM_RELATIVE_VARIANCE * magnitude * magnitude);
    Form { alpha: (lower - value) / sigma, beta: (upper - value) / sigma, var, scale, exact, magnitude }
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
        let f = normalised_bounds(set, k, mean.as_slice(), cov);
        !f.exact && !is_far(f.alpha, f.beta, skip)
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
    truncate_with(mean, cov, set, skip, Acts::Always, ws, acted)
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
    truncate_with(mean, cov, set, skip, Acts::Violated { tolerance: 0.0 }, ws, acted)
}

/// Like [`truncate_violated`], and constraints that hold less than half the belief's mass
/// act too (with the mean inside, a range cut at both ends that the belief's band spans);
/// for a bound on one side only the two rules agree. The tracker's recursion under
/// [`LimitFeedback::WhenMostlyOutside`](crate::tracker::LimitFeedback::WhenMostlyOutside).
///
/// # Errors
/// As [`truncate_sequential`].
pub fn truncate_mostly_outside(
    mean: &mut DVector<f64>,
    cov: &mut DMatrix<f64>,
    set: &ConstraintSet,
    skip: f64,
    ws: &mut TruncationWorkspace,
    acted: &mut Vec<ActedConstraint>,
) -> Result<()> {
    truncate_with(mean, cov, set, skip, Acts::MostlyOutside, ws, acted)
}

/// Which constraints of a set act in [`truncate_with`] (beyond the far and exact ones, which
/// never do).
#[derive(Debug, Clone, Copy)]
enum Acts {
    /// Every one ([`truncate_sequential`]).
    Always,
    /// Those whose bounds the mean violates by more than `tolerance` (in stds).
    Violated { tolerance: f64 },
    /// Those the mean violates, and those whose range holds less than half the belief
    /// ([`truncate_mostly_outside`]).
    MostlyOutside,
}

impl Acts {
    /// Whether a constraint with normalised bounds `alpha`, `beta` is left alone.
    fn holds(self, alpha: f64, beta: f64) -> bool {
        match self {
            Acts::Always => false,
            Acts::Violated { tolerance } => alpha <= tolerance && beta >= -tolerance,
            // A bound the mean holds is left alone, unless the range keeps less than half of
            // the belief (then the cut is what the range says, not a tail).
            Acts::MostlyOutside => {
                alpha <= 0.0 && beta >= 0.0 && crate::truncnorm::log_normal_mass(alpha, beta) >= -std::f64::consts::LN_2
            }
        }
    }
}

fn truncate_with(
    mean: &mut DVector<f64>,
    cov: &mut DMatrix<f64>,
    set: &ConstraintSet,
    skip: f64,
    acts: Acts,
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
        let f = normalised_bounds(set, k, mean.as_slice(), cov);
        let (alpha, beta) = (f.alpha, f.beta);
        if f.exact || is_far(alpha, beta, skip) || acts.holds(alpha, beta) {
            continue;
        }
        let m = moments(set.get(k).label, alpha, beta)?;
        let sigma = f.var.sqrt();
        let c = set.get(k);
        let g = &mut ws.g;
        g.fill(0.0);
        for (&j, &cj) in c.indices.iter().zip(c.coefficients) {
            crate::linalg::sym_column_axpy(cov, j, cj / f.scale / sigma, g);
        }
        let v = kept_variance_ratio(&f, m.variance);
        for (mi, gi) in mean.iter_mut().zip(g.iter()) {
            *mi += m.mean * gi;
        }
        settle_inside(mean.as_mut_slice(), &c, f.scale, sigma, g);
        if v >= PROJECTED_CUT_BELOW {
            crate::linalg::rank_n_downdate_lower(cov, [&g[..]], [1.0 - v]);
        } else {
            // A = Q − g gᵀ, then A ← P A Pᵀ with P = I − g φ̂ᵀ/σ (exact arithmetic leaves A
            // unchanged; in floating point it removes the rounding residue along φ̂ that
            // would otherwise swamp v σ²), then the kept variance v g gᵀ.
            crate::linalg::rank_n_downdate_lower(cov, [&g[..]], [1.0]);
            ws.r.resize(d, 0.0);
            ws.r.fill(0.0);
            for (&j, &cj) in c.indices.iter().zip(c.coefficients) {
                crate::linalg::sym_column_axpy(cov, j, cj / f.scale / 1.0, &mut ws.r);
            }
            let t = form_dot(&c, f.scale, &ws.r);
            crate::linalg::project_lower(cov, g, &ws.r, sigma, t / (sigma * sigma) + v);
            if let Some((k, factor)) = single_entry_pin(&c, f.scale, sigma, v) {
                crate::linalg::pin_lower(cov, k, factor, g);
            }
        }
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
    ws.proj.clear();
    ws.proj.reserve(set.len());
    ws.proj_r.clear();
    ws.g.resize(d, 0.0);
    ws.r.resize(d, 0.0);
    let data = cov.as_slice();
    for k in 0..set.len() {
        let c = set.get(k);
        let f = {
            let cuts = Cuts { data, d, ws };
            form_bounds(&c, mean.as_slice(), |r, col| cuts.entry(r, col))
        };
        let (alpha, beta) = (f.alpha, f.beta);
        if f.exact || is_far(alpha, beta, skip) {
            continue;
        }
        let m = moments(c.label, alpha, beta)?;
        let sigma = f.var.sqrt();
        let mut g = std::mem::take(&mut ws.g);
        g.fill(0.0);
        Cuts { data, d, ws }.sym_column_axpy(&c, f.scale, sigma, &mut g);
        let v = kept_variance_ratio(&f, m.variance);
        for (mi, gi) in mean.iter_mut().zip(g.iter()) {
            *mi += m.mean * gi;
        }
        settle_inside(mean.as_mut_slice(), &c, f.scale, sigma, &g);
        ws.cuts.extend_from_slice(&g);
        ws.proj.push(None);
        if v >= PROJECTED_CUT_BELOW {
            ws.shrink.push(1.0 - v);
        } else {
            // As in `truncate_with`: the full downdate, then the projection step, whose `r`
            // is read with the downdate already applied.
            ws.shrink.push(1.0);
            let mut r = std::mem::take(&mut ws.r);
            r.fill(0.0);
            Cuts { data, d, ws }.sym_column_axpy(&c, f.scale, 1.0, &mut r);
            let t = form_dot(&c, f.scale, &r);
            let start = ws.proj_r.len();
            ws.proj_r.extend_from_slice(&r);
            ws.r = r;
            if let Some(last) = ws.proj.last_mut() {
                let pin = single_entry_pin(&c, f.scale, sigma, v);
                *last = Some(Projection { start, sigma, coef: t / (sigma * sigma) + v, pin });
            }
        }
        ws.g = g;
        acted.push(ActedConstraint { index: k, alpha, beta, nu: m.mean, variance_ratio: v });
    }
    Ok(())
}

/// Puts a mean that a cut left a few ulp outside its bounds (the rounding of a mean moved
/// from far away) back inside: a single-entry row by setting the entry to the bound, any
/// other by one more step along `g`. The cut's mean ν lies strictly inside [α, β], so this
/// changes nothing but rounding.
fn settle_inside(mean: &mut [f64], c: &ConstraintRef<'_>, scale: f64, sigma: f64, g: &[f64]) {
    let value = c.indices.iter().zip(c.coefficients).fold(0.0, |acc, (&i, &ci)| acc + ci / scale * mean[i]);
    let (lower, upper) = (c.lower / scale, c.upper / scale);
    let target = value.clamp(lower, upper);
    if target == value || !target.is_finite() {
        return;
    }
    if let ([k], [ck]) = (c.indices, c.coefficients) {
        let ck = ck / scale;
        let mut x = target / ck;
        // At most an ulp or two off the bound after the division.
        for _ in 0..4 {
            let y = ck * x;
            if y > upper {
                x = next_toward(x, ck < 0.0);
            } else if y < lower {
                x = next_toward(x, ck > 0.0);
            } else {
                break;
            }
        }
        mean[*k] = x;
    } else {
        let step = (target - value) / sigma;
        for (mi, gi) in mean.iter_mut().zip(g) {
            *mi += step * gi;
        }
    }
}

/// The neighbouring float of a finite `x`, above it if `up` (`f64::next_up`/`next_down`
/// need Rust 1.86; the workspace supports 1.85).
fn next_toward(x: f64, up: bool) -> f64 {
    if x == 0.0 {
        let tiny = f64::from_bits(1);
        return if up { tiny } else { -tiny };
    }
    let bits = x.to_bits();
    f64::from_bits(if (x > 0.0) == up { bits + 1 } else { bits - 1 })
}

/// `φ̂ᵀ r` for the row `c` divided by `scale`.
#[inline]
fn form_dot(c: &ConstraintRef<'_>, scale: f64, r: &[f64]) -> f64 {
    c.indices.iter().zip(c.coefficients).map(|(&j, &cj)| cj / scale * r[j]).fold(0.0, |acc, x| acc + x)
}

/// The covariance after the cuts recorded so far in a [`TruncationWorkspace`], entry by
/// entry, exactly as the in-place updates of [`truncate_sequential`] form it.
struct Cuts<'a> {
    data: &'a [f64],
    d: usize,
    ws: &'a TruncationWorkspace,
}

impl Cuts<'_> {
    /// Lower-triangle entry (r ≥ c) after the cuts so far, as the in-place updates have it.
    #[inline]
    fn entry(&self, r: usize, c: usize) -> f64 {
        let d = self.d;
        let mut v = self.data[c * d + r];
        for ((g, &w), proj) in self.ws.cuts.chunks_exact(d).zip(&self.ws.shrink).zip(&self.ws.proj) {
            let cc = w * g[c];
            if cc != 0.0 {
                v -= 0.0 + g[r] * cc;
            }
            if let Some(p) = proj {
                let pr = &self.ws.proj_r[p.start..p.start + d];
                if g[c] != 0.0 || pr[c] != 0.0 {
                    v = crate::linalg::projected_entry(v, g[r], g[c], pr[r], pr[c], p.sigma, p.coef);
                }
                match p.pin {
                    Some((k, factor)) if r == k => v = factor * g[c],
                    Some((k, factor)) if c == k => v = factor * g[r],
                    _ => {}
                }
            }
        }
        v
    }

    /// `out += Q φ / scale / sigma` as [`crate::linalg::sym_column_axpy`] forms it column by
    /// column: rows above j from row j, the rest from column j.
    fn sym_column_axpy(&self, c: &ConstraintRef<'_>, scale: f64, sigma: f64, out: &mut [f64]) {
        for (&j, &cj) in c.indices.iter().zip(c.coefficients) {
            let v = cj / scale / sigma;
            for (i, o) in out.iter_mut().enumerate() {
                *o += v * if i < j { self.entry(j, i) } else { self.entry(i, j) };
            }
        }
    }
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

/// Most violated-only passes [`truncate_gaussian`] follows its sequential pass with. Over
/// 20 000 random correlated boxes with means 0.1 to 1e8 σ away, 3 were the most needed
/// (DESIGN.md §6).
pub const MAX_SETTLE_PASSES: usize = 32;

/// How far outside a row, in its current standard deviations, the mean must lie for a
/// settling pass of [`truncate_gaussian`] to cut it again: a violation at the rounding
/// level of the mean is not one (a cut from there would move the mean by about 0.8 σ).
pub const SETTLE_TOLERANCE: f64 = 1e-9;

/// The result of [`truncate_gaussian`]: the truncated Gaussian's moment match and the
/// constraints that acted.
#[derive(Debug, Clone)]
pub struct Truncated {
    /// Mean and covariance after the truncation.
    pub gaussian: Gaussian,
    /// The cuts made: the first pass's, then the settling passes'.
    pub acted: Vec<ActedConstraint>,
}

/// Convenience form of [`truncate_sequential`] that validates and copies its inputs and
/// returns the truncated Gaussian with the constraints that acted.
///
/// A later constraint can move the mean out of an earlier one's slab (DESIGN.md §6), so
/// the sequential pass is followed by [`truncate_violated`] passes until every constraint
/// holds to [`SETTLE_TOLERANCE`] (at most [`MAX_SETTLE_PASSES`]; `acted` lists the first
/// pass's cuts, then the later ones'). For a single constraint, or a set whose pass leaves every row satisfied,
/// this is [`truncate_sequential`].
///
/// # Errors
/// Besides those of [`truncate_sequential`]: a non-finite mean or covariance, or a
/// covariance that is not symmetric positive definite (see
/// [`check_gaussian`](crate::gaussian::check_gaussian)).
pub fn truncate_gaussian(mean: &DVector<f64>, cov: &DMatrix<f64>, set: &ConstraintSet, skip: f64) -> Result<Truncated> {
    check_sizes(mean, cov, set.dim())?;
    let mut c = crate::gaussian::check_gaussian("truncation input", mean, cov, |i| format!("entry {i}"))?;
    let mut m = mean.clone();
    let mut acted = Vec::new();
    let mut ws = TruncationWorkspace::default();
    truncate_sequential(&mut m, &mut c, set, skip, &mut ws, &mut acted)?;
    let mut more = Vec::new();
    for _ in 0..MAX_SETTLE_PASSES {
        truncate_with(&mut m, &mut c, set, skip, Acts::Violated { tolerance: SETTLE_TOLERANCE }, &mut ws, &mut more)?;
        if more.is_empty() {
            break;
        }
        acted.extend_from_slice(&more);
    }
    Ok(Truncated { gaussian: Gaussian::new(m, c), acted })
}

/// The paper's eigendecomposition form (eq. 19–27), generalised to two-sided bounds:
/// `TWTᵀ = Q`, a Householder reflection R with `R W^½ Tᵀ φ ∝ e₁`, the cut along the
/// first axis of the whitened space, and the inverse transform. O(n³) per constraint;
/// a reference for tests and the benchmark ratio, not for production use.
pub fn truncate_reference(mean: &DVector<f64>, cov: &DMatrix<f64>, set: &ConstraintSet, skip: f64) -> Result<Gaussian> {
    let d = set.dim();
    check_sizes(mean, cov, d)?;
    let mut q = mean.clone();
    let mut qc = cov.clone();
    for k in 0..set.len() {
        let f = normalised_bounds(set, k, q.as_slice(), &qc);
        let (alpha, beta) = (f.alpha, f.beta);
        if f.exact || is_far(alpha, beta, skip) {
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
            phi[i] = a / f.scale;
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
        s[(0, 0)] = kept_variance_ratio(&f, m.variance);
        q = &b * mu + q;
        qc = &b * s * b.transpose();
    }
    Ok(Gaussian::new(q, qc))
}

#[cfg(test)]
mod tests;
