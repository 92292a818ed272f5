//! The fold correction (opt-in, [`TrackerConfig::fold_correction`]): each flexion angle near
//! one of its joint limits gets the moments of its exact posterior along the update's
//! regression line, where the linearised update misplaces it.
//!
//! Near a fold (a segment in the image plane, `θ ≈ 0`) the entries depend on the flexion only
//! to second order (a projected length goes as `cos θ`), so the likelihood is close to a
//! Gaussian in `θ²`, flat over `|θ| ≲ θ̂` and even in θ. The iterated update converges on
//! a mode `θ̂ ≈ √(2|n|/L)` that the noise n makes, and its Laplace width there,
//! `r/(L θ̂)`, puts a truth at the fold `2|n|/r` of its std away: twice the noise's own z.
//! Measured on the depth-ambiguity sequences, the prediction of θ_0_1 is +1.6σ inside the
//! bound where the truth lies below 5°, with the velocity unbiased and with the shape known
//! (`docs/findings/honest-bands.md`, "At the joint limits").
//!
//! The correction: with `N(m, P)` the update's posterior and `L_lin` the likelihood of its
//! last linearisation (so that `N(m, P) ∝ prior · L_lin`), along the posterior's regression
//! line on the angle, `x(θ) = m + g (θ − mᵢ)`, `g = P eᵢ / Pᵢᵢ` (the Gaussian's conditional
//! mean of every entry given θ, along which its density is the marginal `N(θ; mᵢ, Pᵢᵢ)`),
//! the exact posterior is `N(θ; mᵢ, Pᵢᵢ) · L(x(θ)) / L_lin(x(θ))`. Its mean μ and variance v
//! (a grid over ±[`GRID_REACH`] std) replace the angle's by the rank-one moment update
//! `m ← m + g (μ − mᵢ)`, `P ← P + g gᵀ (v − Pᵢᵢ)`, the form of a truncation's. The limit
//! itself is not applied here (the recursion keeps its limits as
//! [`LimitFeedback`](super::LimitFeedback) says); where h is linear along the line the ratio
//! is 1 and nothing changes.
//!
//! The gate: an angle is corrected only where its own entries (those whose linearised row
//! carries it) are in the record, and their prior innovations fit their prediction: the χ²
//! `νᵀ S⁻¹ ν`, `S = H P⁻ Hᵀ + R` over those k entries, within its [`FIT_LEVEL`](super::fold_gate::FIT_LEVEL) quantile
//! with k degrees of freedom. The fold is a property of those entries (they see θ only to
//! second order), and the exact likelihood the correction integrates is only the right one
//! where the record is what the model predicts. Without the gate, on the image path, most
//! corrections were of angles with no entry of their own, moved along the regression line by
//! the curvature of the other entries (palm lines, the other fingers), and the largest ones
//! of angles whose entries missed their prediction by far (`docs/findings/honest-bands.md`,
//! "The fold correction's gate").
//!
//! [`TrackerConfig::fold_correction`]: super::TrackerConfig::fold_correction

use nalgebra::{DMatrix, DVector};

use crate::error::Result;
use crate::measurement::{linearize_into, ScalarEntry};
use crate::model::HandModel;
use crate::observation::{wrap_angle, ObsNoise, Observation};

use super::fold_gate::{own_entries_fit, Prior, MAX_OWN_ENTRIES};

/// The grid's half-width in the posterior's std: the exact posterior along the line is the
/// Gaussian times a likelihood ratio, and beyond 6σ the Gaussian's factor (e^−18) leaves no
/// mass a ratio of the sizes met here could lift.
const GRID_REACH: f64 = 6.0;

/// Grid points over ±[`GRID_REACH`] (a step of 0.3σ: the moments of a smooth density on such a
/// grid are exact to well under 1 % of the variance).
const GRID_POINTS: usize = 41;

/// The least variance, in the posterior's own units, the grid resolves: a third of its step as
/// a std. An exact posterior narrower than that is sharply measured along the line, where the
/// linearisation holds, and is left alone.
const MIN_GRID_VARIANCE: f64 = 0.01;

/// One flexion angle and its joint limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FlexionBound {
    /// The angle's state index.
    pub index: usize,
    /// Its bounds (either may be infinite).
    pub lower: f64,
    pub upper: f64,
}

/// Scratch of the correction, reused every frame.
#[derive(Debug, Clone, Default)]
pub(crate) struct FoldWorkspace {
    pub at_point: Vec<ScalarEntry>,
    pub point: DVector<f64>,
    pub gain: DVector<f64>,
    pub log_weight: Vec<f64>,
    /// The angle's own entries (indices into the linearised entries; the first k used).
    pub own: Vec<usize>,
    /// `P⁻ hₐᵀ` of each own entry, one column of d after another.
    pub own_cols: Vec<f64>,
    /// Their innovations' covariance (k × k, row-major), factorised in place.
    pub own_cov: Vec<f64>,
    /// Their prior innovations, then the whitened ones.
    pub own_innov: Vec<f64>,
}

/// Corrects, one after another, the angles of `bounds` whose posterior `(x, p)` lies within
/// `reach` of its std of a bound and whose own entries fit their prediction from `prior`
/// (the gate, module docs). `lin` are the update's last linearised entries (at `x_lin`),
/// with the noise std the update used; the exact likelihood uses the record's own noise.
/// Entries missing at a grid point, beyond the record, or whose posterior residual is beyond
/// the Huber threshold `huber` count as linear (their ratio is 1). Returns how many angles
/// were corrected.
#[allow(clippy::too_many_arguments)] // one call site, in the update
pub(crate) fn correct_folds(
    model: &HandModel,
    obs: &Observation,
    noise: &ObsNoise,
    huber: Option<f64>,
    bounds: &[FlexionBound],
    reach: f64,
    lin: &[ScalarEntry],
    x_lin: &DVector<f64>,
    prior: Prior<'_>,
    x: &mut DVector<f64>,
    p: &mut DMatrix<f64>,
    ws: &mut FoldWorkspace,
) -> Result<usize> {
    let d = x.len();
    if ws.point.len() != d {
        ws.point = DVector::zeros(d);
        ws.gain = DVector::zeros(d);
    }
    ws.log_weight.resize(GRID_POINTS, 0.0);
    // The gate's buffers at their largest, as lengths (a clone of the tracker keeps them).
    ws.own.resize(MAX_OWN_ENTRIES, 0);
    ws.own_cols.resize(MAX_OWN_ENTRIES * d, 0.0);
    ws.own_cov.resize(MAX_OWN_ENTRIES * MAX_OWN_ENTRIES, 0.0);
    ws.own_innov.resize(MAX_OWN_ENTRIES, 0.0);
    let mut corrected = 0;
    for b in bounds {
        let i = b.index;
        let (m, var) = (x[i], p[(i, i)]);
        let s = var.sqrt();
        if !(s > 0.0) || !((m - b.lower) < reach * s || (b.upper - m) < reach * s) {
            continue;
        }
        if !own_entries_fit(i, lin, x_lin, &prior, noise, ws) {
            continue;
        }
        for k in 0..d {
            ws.gain[k] = p[(k, i)] / var;
        }
        let step = 2.0 * GRID_REACH / (GRID_POINTS - 1) as f64;
        let mut top = f64::NEG_INFINITY;
        for n in 0..GRID_POINTS {
            let t = -GRID_REACH + step * n as f64;
            let delta = t * s;
            ws.point.copy_from(x);
            ws.point.axpy(delta, &ws.gain, 1.0);
            let lw = if linearize_into(model, ws.point.as_slice(), obs, &mut ws.at_point).is_ok() {
                -0.5 * t * t + log_ratio(lin, x_lin, &ws.point, &ws.at_point, noise, huber)
            } else {
                f64::NEG_INFINITY
            };
            ws.log_weight[n] = lw;
            top = top.max(lw);
        }
        if !top.is_finite() {
            continue;
        }
        let grid = ws.log_weight.iter().enumerate().map(|(n, &lw)| (-GRID_REACH + step * n as f64, lw));
        let (mean_t, var_t) = grid_moments(grid, top);
        if !(mean_t.is_finite() && var_t >= MIN_GRID_VARIANCE) {
            continue;
        }
        // m ← m + g (μ − mᵢ), P ← P + g gᵀ (v − Pᵢᵢ), in the angle's std units μ = mᵢ + s·t̄.
        x.axpy(mean_t * s, &ws.gain, 1.0);
        let c = var * (var_t - 1.0);
        for col in 0..d {
            for row in col..d {
                let v = p[(row, col)] + c * ws.gain[row] * ws.gain[col];
                p[(row, col)] = v;
                p[(col, row)] = v;
            }
        }
        corrected += 1;
    }
    Ok(corrected)
}

/// The mean and variance of the grid points `(t, log w)`, the weights taken relative to `top`
/// (their largest log weight).
fn grid_moments(points: impl Iterator<Item = (f64, f64)>, top: f64) -> (f64, f64) {
    let (mut w_sum, mut t_sum, mut t2_sum) = (0.0, 0.0, 0.0);
    for (t, lw) in points {
        let w = (lw - top).exp();
        w_sum += w;
        t_sum += w * t;
        t2_sum += w * t * t;
    }
    let mean = t_sum / w_sum;
    (mean, t2_sum / w_sum - mean * mean)
}

/// `log L(x) − log L_lin(x)` over the record's entries of `lin` found at `x` (`at`).
fn log_ratio(
    lin: &[ScalarEntry],
    x_lin: &DVector<f64>,
    x: &DVector<f64>,
    at: &[ScalarEntry],
    noise: &ObsNoise,
    huber: Option<f64>,
) -> f64 {
    let mut sum = 0.0;
    let mut k = 0;
    for e in lin {
        // Both lists are in the record's order; an entry missing at `x` is skipped.
        let Some(j) = at[k..].iter().position(|a| a.id == e.id) else { continue };
        k += j;
        let exact = &at[k];
        let r_lin = e.std.unwrap_or_else(|| noise.std_for(&e.id));
        let r = exact.std.unwrap_or_else(|| noise.std_for(&e.id));
        let mut nu_lin = e.y - e.h - e.row.entries().map(|(j, v)| v * (x[j] - x_lin[j])).sum::<f64>();
        if e.id.is_angle() {
            nu_lin = wrap_angle(nu_lin);
        }
        if huber.is_some_and(|h| (e.innovation() / r_lin).abs() > h) {
            continue;
        }
        let nu = exact.innovation();
        sum += 0.5 * (nu_lin / r_lin).powi(2) - 0.5 * (nu / r).powi(2);
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measurement::project;

    /// The straight two-finger hand turned to face the camera (90° about its x axis), so that
    /// flexion moves the fingertips in depth and θ_0_1 = 0 is a fold; its noise-free record.
    fn facing_camera() -> (HandModel, DVector<f64>, Observation) {
        let (model, x) = crate::testing::straight_two_finger();
        let l = model.layout();
        let mut x = DVector::from_vec(x);
        let h = std::f64::consts::FRAC_PI_4;
        x[l.q(0)] = h.cos();
        x[l.q(1)] = h.sin();
        let obs = project(&model, x.as_slice()).expect("a valid state");
        (model, x, obs)
    }

    /// With a prior of rank one along θ_0_1 the regression line is that angle's axis and the
    /// plain EKF's posterior along it is the prior times the linearised likelihood, so the
    /// corrected moments are those of the prior times the exact likelihood: checked against a
    /// fine quadrature of that product. At the fold the correction moves the mean toward the
    /// truth and widens the band.
    #[test]
    fn at_a_fold_the_corrected_moments_are_the_exact_posteriors_along_the_angle() {
        let (model, truth, obs) = facing_camera();
        let l = model.layout();
        let k = l.theta(0, 1);
        let (m0, s0) = (0.15, 0.1);
        let mut prior = truth.clone();
        prior[k] = m0;
        let mut p = DMatrix::identity(l.dim(), l.dim()) * 1e-30;
        p[(k, k)] = s0 * s0;
        let noise = ObsNoise::default();
        let bounds = [FlexionBound { index: k, lower: 0.0, upper: std::f64::consts::FRAC_PI_2 }];
        let update = |folds: &[FlexionBound]| {
            let (x, cov) =
                crate::tracker::tests::plain_ekf_update(&model, &obs, &noise, &prior, &prior, &p, false, folds);
            (x[k], cov[(k, k)])
        };
        let (plain_mean, plain_var) = update(&[]);
        let (mean, var) = update(&bounds);

        // The exact posterior along θ_0_1: the prior times the record's likelihood.
        let mut entries = Vec::new();
        let (mut x, n) = (prior.clone(), 4001);
        let log_post: Vec<(f64, f64)> = (0..n)
            .map(|i| {
                let t = m0 + s0 * (-8.0 + 16.0 * i as f64 / (n - 1) as f64);
                x[k] = t;
                linearize_into(&model, x.as_slice(), &obs, &mut entries).expect("linearised");
                let ll: f64 =
                    entries.iter().map(|e| -0.5 * (e.innovation() / noise.std_for(&e.id)).powi(2)).sum::<f64>();
                (t, ll - 0.5 * ((t - m0) / s0).powi(2))
            })
            .collect();
        let top = log_post.iter().map(|&(_, v)| v).fold(f64::NEG_INFINITY, f64::max);
        let (exact_mean, exact_var) = grid_moments(log_post.iter().copied(), top);
        let exact_std = exact_var.sqrt();
        println!(
            "plain EKF {plain_mean:.4} ± {:.4}, corrected {mean:.4} ± {:.4}, exact {exact_mean:.4} ± {exact_std:.4}",
            plain_var.sqrt(),
            var.sqrt()
        );
        assert!(
            (mean - exact_mean).abs() < 0.05 * exact_std && (var / exact_var - 1.0).abs() < 0.05,
            "corrected {mean:.4} ± {:.4}, exact {exact_mean:.4} ± {exact_std:.4}",
            var.sqrt()
        );
        // The linearised update misplaces it: its mean is farther from the truth (0) in its
        // own std than the exact posterior's.
        assert!(
            plain_mean / plain_var.sqrt() > exact_mean / exact_std + 0.5,
            "plain {plain_mean:.4} ± {:.4}, exact {exact_mean:.4} ± {exact_std:.4}",
            plain_var.sqrt()
        );
    }

    /// The gate: a correction acts only where the angle's own entries are in the record and
    /// fit their prediction. The prior couples θ_0_1 to θ_1_1 (both 0.15 ± 0.1, correlation
    /// 0.9, truths at the fold 0), so its regression line crosses finger 1's fold, whose
    /// entries bend along it; with finger 0's entries gone or moved far off, the update with
    /// the correction over θ_0_1 is the plain one, and with them in place it is not.
    #[test]
    fn an_angle_without_fitting_entries_of_its_own_is_left_alone() {
        let (model, truth, obs) = facing_camera();
        let l = model.layout();
        let (k0, k1) = (l.theta(0, 1), l.theta(1, 1));
        let mut prior = truth.clone();
        prior[k0] = 0.15;
        prior[k1] = 0.15;
        let mut p = DMatrix::identity(l.dim(), l.dim()) * 1e-30;
        let (s0, rho) = (0.1, 0.9);
        p[(k0, k0)] = s0 * s0;
        p[(k1, k1)] = s0 * s0;
        p[(k0, k1)] = rho * s0 * s0;
        p[(k1, k0)] = rho * s0 * s0;
        let noise = ObsNoise::default();
        let bounds = [FlexionBound { index: k0, lower: 0.0, upper: std::f64::consts::FRAC_PI_2 }];
        let moved = |obs: &Observation| {
            let update = |folds: &[FlexionBound]| {
                crate::tracker::tests::plain_ekf_update(&model, obs, &noise, &prior, &prior, &p, false, folds)
            };
            let ((x_plain, p_plain), (x, p)) = (update(&[]), update(&bounds));
            (x - x_plain).amax().max((p - p_plain).amax())
        };
        assert!(moved(&obs) > 1e-4, "with its entries in place the correction acts ({:.2e})", moved(&obs));

        let mut without = obs.clone();
        for j in 1..4 {
            without.joints[0][j] = None;
            without.axes[0][j] = None;
        }
        assert_eq!(moved(&without), 0.0, "no entry of θ_0_1's own in the record");

        let mut off = obs.clone();
        if let Some(tip) = off.joints[0][3].as_mut() {
            tip.u += 50.0;
        }
        assert_eq!(moved(&off), 0.0, "θ_0_1's fingertip 50 px off its prediction");
    }
}
