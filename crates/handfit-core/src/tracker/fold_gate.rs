//! The fold correction's gate ([`super::fold`]): an angle is corrected only where its own
//! entries are in the record and their prior innovations fit their prediction.
//!
//! The k × k innovation covariance is factorised in place in the fold workspace's buffers
//! (sized once, at [`MAX_OWN_ENTRIES`]) rather than by `nalgebra::Cholesky`, which takes an
//! owned matrix: the filter step allocates nothing per frame in steady state (the
//! allocation tests), and k is at most a dozen.

use nalgebra::{DMatrix, DVector};

use crate::measurement::ScalarEntry;
use crate::observation::{wrap_angle, EntryId, ObsNoise};

use super::fold::FoldWorkspace;

/// The quantile of the χ² distribution within which an angle's own prior innovations must lie
/// for the correction to act (the record fits its prediction; see the module docs). A
/// consistent filter's innovations fail it on 1 % of the frames.
pub(super) const FIT_LEVEL: f64 = 0.99;

/// The most entries of its own one angle's fit test takes (the record's joint and axis entries
/// of a finger's segments from the angle's on number at most a dozen); beyond this many the
/// angle is left alone.
pub(super) const MAX_OWN_ENTRIES: usize = 16;

/// The update's prior `N(x_prior, p_prior)`, against which the gate tests the record.
pub(crate) struct Prior<'a> {
    pub x: &'a DVector<f64>,
    pub p: &'a DMatrix<f64>,
}

/// Whether the angle `i` has entries of its own among the record's of `lin` (a nonzero
/// coefficient in the row; at most [`MAX_OWN_ENTRIES`])
/// and their prior innovations `ν = y − h(x_lin) − H (x⁻ − x_lin)` lie within the
/// [`FIT_LEVEL`] quantile of χ² with k degrees of freedom under `S = H P⁻ Hᵀ + R`.
pub(super) fn own_entries_fit(
    i: usize,
    lin: &[ScalarEntry],
    x_lin: &DVector<f64>,
    prior: &Prior<'_>,
    noise: &ObsNoise,
    ws: &mut FoldWorkspace,
) -> bool {
    let mut k = 0;
    for (a, e) in lin.iter().enumerate() {
        // The record's entries only: the extra residuals (the outline's) are not in the exact
        // likelihood the correction integrates either (`log_ratio`).
        if !matches!(e.id, EntryId::Residual(_)) && e.row.entries().any(|(j, v)| j == i && v != 0.0) {
            if k == MAX_OWN_ENTRIES {
                return false;
            }
            ws.own[k] = a;
            k += 1;
        }
    }
    if k == 0 {
        return false;
    }
    let d = x_lin.len();
    for (a, &ea) in ws.own[..k].iter().enumerate() {
        let e = &lin[ea];
        let col = &mut ws.own_cols[a * d..(a + 1) * d];
        col.fill(0.0);
        for (j, v) in e.row.entries() {
            crate::linalg::sym_column_axpy(prior.p, j, v, col);
        }
        let mut nu = e.y - e.h - e.row.entries().map(|(j, v)| v * (prior.x[j] - x_lin[j])).sum::<f64>();
        if e.id.is_angle() {
            nu = wrap_angle(nu);
        }
        ws.own_innov[a] = nu;
    }
    for (a, &ea) in ws.own[..k].iter().enumerate() {
        for b in 0..k {
            let col = &ws.own_cols[b * d..(b + 1) * d];
            let mut v = lin[ea].row.entries().map(|(j, h)| h * col[j]).sum::<f64>();
            if a == b {
                let r = lin[ea].std.unwrap_or_else(|| noise.std_for(&lin[ea].id));
                v += r * r;
            }
            ws.own_cov[a * k + b] = v;
        }
    }
    let Some(chi2) = whitened_norm2(&mut ws.own_cov[..k * k], &mut ws.own_innov[..k], k) else { return false };
    chi2 <= chi2_quantile(k)
}

/// `νᵀ S⁻¹ ν` by an in-place Cholesky factor of the k × k row-major `s` and a forward
/// substitution into `nu`; `None` where `s` is not positive definite.
fn whitened_norm2(s: &mut [f64], nu: &mut [f64], k: usize) -> Option<f64> {
    for c in 0..k {
        let mut diag = s[c * k + c];
        for j in 0..c {
            diag -= s[c * k + j] * s[c * k + j];
        }
        if !(diag > 0.0) {
            return None;
        }
        let l = diag.sqrt();
        s[c * k + c] = l;
        for r in c + 1..k {
            let mut v = s[r * k + c];
            for j in 0..c {
                v -= s[r * k + j] * s[c * k + j];
            }
            s[r * k + c] = v / l;
        }
    }
    let mut sum = 0.0;
    for r in 0..k {
        let mut v = nu[r];
        for j in 0..r {
            v -= s[r * k + j] * nu[j];
        }
        nu[r] = v / s[r * k + r];
        sum += nu[r] * nu[r];
    }
    Some(sum)
}

/// The [`FIT_LEVEL`] quantile of χ² with `k` degrees of freedom (1 ≤ k ≤
/// [`MAX_OWN_ENTRIES`]), computed once for every k: the inverse CDF is a root search, and
/// the gate asks for it for every corrected angle of every frame.
fn chi2_quantile(k: usize) -> f64 {
    use statrs::distribution::{ChiSquared, ContinuousCDF};
    use std::sync::OnceLock;
    static QUANTILES: OnceLock<[f64; MAX_OWN_ENTRIES]> = OnceLock::new();
    let table = QUANTILES.get_or_init(|| {
        std::array::from_fn(|n| ChiSquared::new((n + 1) as f64).map_or(f64::INFINITY, |c| c.inverse_cdf(FIT_LEVEL)))
    });
    table.get(k.wrapping_sub(1)).copied().unwrap_or(f64::INFINITY)
}
