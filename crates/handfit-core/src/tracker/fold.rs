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
//! With [`FoldScope::Finger`](super::FoldScope::Finger) the line and the moment update are
//! restricted to the corrected finger's block B (its four angles and their velocities):
//! `g_B` is `g` with every other entry zeroed, the line `x(θ) = m + g_B (θ − mᵢ)` holds the
//! rest at its mean, and the mean moves by `g_B (μ − mᵢ)`. Where the band narrows
//! (`v < Pᵢᵢ`) the covariance is a Joseph update by the pseudo-measurement of θ that gives
//! the variance v, with its gain restricted to B, a Schmidt (consider) update:
//! `P ← P + (v − Pᵢᵢ)(g_B g_Bᵀ + g_B g_Rᵀ + g_R g_Bᵀ)`, `g_R = g − g_B`, positive
//! semi-definite by the Joseph form, the rest's block unchanged. Where it widens the
//! rest's cross covariances are left as they were: `P ← P + (v − Pᵢᵢ) g_B g_Bᵀ`, a positive
//! semi-definite term added. With `g_R = 0` both are the whole line's update.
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
use super::FoldScope;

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
    /// The angle's finger.
    pub finger: usize,
    /// Which entries the correction moves.
    pub scope: FoldScope,
}

/// Scratch of the correction, reused every frame.
#[derive(Debug, Clone, Default)]
pub(crate) struct FoldWorkspace {
    pub at_point: Vec<ScalarEntry>,
    pub point: DVector<f64>,
    pub gain: DVector<f64>,
    /// The gain restricted to the corrected finger's block (the whole gain without one).
    pub block_gain: DVector<f64>,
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
        ws.block_gain = DVector::zeros(d);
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
        restrict_gain(model, b, x, &ws.gain, &mut ws.block_gain);
        let step = 2.0 * GRID_REACH / (GRID_POINTS - 1) as f64;
        let mut top = f64::NEG_INFINITY;
        for n in 0..GRID_POINTS {
            let t = -GRID_REACH + step * n as f64;
            let delta = t * s;
            ws.point.copy_from(x);
            ws.point.axpy(delta, &ws.block_gain, 1.0);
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
        // m ← m + g_B (μ − mᵢ), in the angle's std units μ = mᵢ + s·t̄; P ← P + c·(g_B g_Bᵀ
        // + g_B g_Rᵀ + g_R g_Bᵀ) with c = v − Pᵢᵢ where the band narrows, P + c·g_B g_Bᵀ
        // where it widens (module docs; with g_B = g both are P + c·g gᵀ).
        x.axpy(mean_t * s, &ws.block_gain, 1.0);
        covariance_update(p, &ws.gain, &ws.block_gain, var * (var_t - 1.0));
        corrected += 1;
    }
    Ok(corrected)
}

/// The regression gain `gain` restricted to what `b.scope` moves (module docs), into `out`.
fn restrict_gain(model: &HandModel, b: &FlexionBound, x: &DVector<f64>, gain: &DVector<f64>, out: &mut DVector<f64>) {
    let l = model.layout();
    match b.scope {
        FoldScope::State => out.copy_from(gain),
        FoldScope::Finger => {
            out.fill(0.0);
            for j in 0..4 {
                for k in [l.theta(b.finger, j), l.vel(l.theta(b.finger, j))] {
                    out[k] = gain[k];
                }
            }
        }
        FoldScope::Pose => {
            out.fill(0.0);
            let shape = l.shape().start;
            out.rows_mut(0, shape).copy_from(&gain.rows(0, shape));
            without_scale(l.quaternion(), x, gain, out);
        }
        FoldScope::AllButScale => {
            out.copy_from(gain);
            without_scale(l.quaternion(), x, gain, out);
        }
    }
}

/// Takes from `out` the quaternion's part of `gain` along `q/|q|` at the mean `x` (the scale's
/// first-order change; `q` the quaternion's range).
fn without_scale(q: std::ops::Range<usize>, x: &DVector<f64>, gain: &DVector<f64>, out: &mut DVector<f64>) {
    let norm2 = x.rows(q.start, 4).norm_squared();
    if norm2 > 0.0 {
        let along = x.rows(q.start, 4).dot(&gain.rows(q.start, 4)) / norm2;
        for k in q {
            out[k] -= along * x[k];
        }
    }
}

/// `P ← P + c·(g_B g_Bᵀ + g_B g_Rᵀ + g_R g_Bᵀ)` for `c < 0` (the band narrows: a Joseph
/// update with the gain restricted to the block), `P + c·g_B g_Bᵀ` for `c ≥ 0` (it widens),
/// with `g` the whole regression gain, `g_B` its restriction to the moved block and
/// `g_R = g − g_B` (module docs). `c ≥ −Pᵢᵢ` (a variance v ≥ 0) keeps P positive
/// semi-definite.
fn covariance_update(p: &mut DMatrix<f64>, gain: &DVector<f64>, block_gain: &DVector<f64>, c: f64) {
    let narrows = c < 0.0;
    for col in 0..p.ncols() {
        let (gb_c, gr_c) = (block_gain[col], gain[col] - block_gain[col]);
        for row in col..p.nrows() {
            let (gb_r, gr_r) = (block_gain[row], gain[row] - block_gain[row]);
            // `c * g * g` in this order: the whole line's update (g_R = 0) as it was.
            let mut v = p[(row, col)] + c * gb_r * gb_c;
            if narrows {
                v += c * (gb_r * gr_c + gr_r * gb_c);
            }
            p[(row, col)] = v;
            p[(col, row)] = v;
        }
    }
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
        let bounds = [FlexionBound {
            index: k,
            lower: 0.0,
            upper: std::f64::consts::FRAC_PI_2,
            finger: 0,
            scope: FoldScope::State,
        }];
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
        let bounds = [FlexionBound {
            index: k0,
            lower: 0.0,
            upper: std::f64::consts::FRAC_PI_2,
            finger: 0,
            scope: FoldScope::State,
        }];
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

    /// The regression gain of `p` on entry 0 and its restriction to the entries `block`.
    fn gains(p: &DMatrix<f64>, block: &[usize]) -> (DVector<f64>, DVector<f64>) {
        let g = p.column(0) / p[(0, 0)];
        let mut gb = DVector::zeros(g.len());
        for &k in block {
            gb[k] = g[k];
        }
        (g, gb)
    }

    /// Where the band narrows, subtracting along the block's gain alone (`P + c·g_B g_Bᵀ`)
    /// can leave P indefinite when the angle is correlated with the rest: here θ and one
    /// other entry at correlation 0.99, the angle's variance cut to 1 %. The Joseph form's
    /// cross terms keep it positive definite, give the angle its new variance, and leave the
    /// rest's variance alone.
    #[test]
    fn a_narrowed_band_in_the_block_keeps_the_covariance_positive_definite() {
        let mut p = DMatrix::from_row_slice(2, 2, &[1.0, 0.99, 0.99, 1.0]);
        let (g, gb) = gains(&p, &[0]);
        let c = -0.99;
        let naive = &p + &gb * gb.transpose() * c;
        assert!(naive.determinant() < 0.0, "the naive update is indefinite: {naive}");
        covariance_update(&mut p, &g, &gb, c);
        assert!(p.clone().cholesky().is_some(), "{p}");
        assert!((p[(0, 0)] - 0.01).abs() < 1e-15 && p[(1, 1)] == 1.0, "{p}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

        /// Over random covariances and changes of the angle's variance from nearly all of it
        /// taken (v → 0) to four times widened: the update keeps P symmetric positive
        /// semi-definite, sets the angle's variance to v, leaves the rest's block bit for bit,
        /// and with the block holding every correlated entry it is the whole line's update.
        #[test]
        fn the_covariance_update_keeps_the_rest_and_stays_positive_semi_definite(
            raw in proptest::collection::vec(-1.0..1.0f64, 64),
            ratio in 0.001..4.0f64,
        ) {
            let a = DMatrix::from_row_slice(8, 8, &raw);
            let p0 = &a * a.transpose() + DMatrix::identity(8, 8) * 0.05;
            let block = [0, 1, 2];
            let (g, gb) = gains(&p0, &block);
            let c = p0[(0, 0)] * (ratio - 1.0);
            let mut p = p0.clone();
            covariance_update(&mut p, &g, &gb, c);
            proptest::prop_assert!((&p - p.transpose()).amax() == 0.0);
            let min = p.clone().symmetric_eigen().eigenvalues.min();
            proptest::prop_assert!(min >= -1e-12 * p0.amax(), "smallest eigenvalue {min:.3e}");
            proptest::prop_assert!((p[(0, 0)] - ratio * p0[(0, 0)]).abs() <= 1e-12 * p0[(0, 0)]);
            for r in 3..8 {
                for k in 3..8 {
                    proptest::prop_assert!(p[(r, k)] == p0[(r, k)]);
                }
            }
            // The whole block: the whole line's rank-one update.
            let mut whole = p0.clone();
            covariance_update(&mut whole, &g, &g, c);
            let expected = &p0 + &g * g.transpose() * c;
            proptest::prop_assert!((&whole - &expected).amax() <= 1e-12 * p0.amax());
        }
    }

    /// The finger's scope on the tracker's update: a prior that couples θ_0_1 to the scale
    /// (the quaternion), to finger 0's proximal length and to finger 1's flexion moves all
    /// of them under the whole line's correction; restricted to finger 0's block, every entry
    /// outside it keeps its mean and its covariance with every other such entry, the angle
    /// is still corrected, and the covariance stays positive definite.
    #[test]
    fn the_finger_scope_moves_only_the_corrected_fingers_block() {
        let (model, truth, obs) = facing_camera();
        let l = model.layout();
        let k = l.theta(0, 1);
        let coupled = [l.q(0), l.r(0, 1), l.theta(1, 1)];
        let mut prior = truth.clone();
        prior[k] = 0.15;
        let mut p: DMatrix<f64> = DMatrix::identity(l.dim(), l.dim()) * 1e-6;
        p[(k, k)] = 0.01;
        p[(coupled[0], coupled[0])] = 1e-4;
        p[(coupled[1], coupled[1])] = 4.0;
        p[(coupled[2], coupled[2])] = 0.01;
        for (&c, rho) in coupled.iter().zip([0.4, 0.5, 0.6f64]) {
            let cov = rho * (p[(k, k)] * p[(c, c)]).sqrt();
            p[(k, c)] = cov;
            p[(c, k)] = cov;
        }
        assert!(p.clone().cholesky().is_some());
        let noise = ObsNoise::default();
        let bound =
            |scope| [FlexionBound { index: k, lower: 0.0, upper: std::f64::consts::FRAC_PI_2, finger: 0, scope }];
        let update = |folds: &[FlexionBound]| {
            crate::tracker::tests::plain_ekf_update(&model, &obs, &noise, &prior, &prior, &p, false, folds)
        };
        let (x_plain, p_plain) = update(&[]);
        let (x_state, p_state) = update(&bound(FoldScope::State));
        let (x_finger, p_finger) = update(&bound(FoldScope::Finger));
        let block: Vec<usize> = (0..4).flat_map(|j| [l.theta(0, j), l.vel(l.theta(0, j))]).collect();
        let rest: Vec<usize> = (0..l.dim()).filter(|i| !block.contains(i)).collect();
        let moved = |x: &DVector<f64>, p: &DMatrix<f64>| {
            rest.iter().map(|&r| (x[r] - x_plain[r]).abs() / p_plain[(r, r)].sqrt()).fold(0.0, f64::max).max(
                rest.iter()
                    .flat_map(|&r| rest.iter().map(move |&c| (r, c)))
                    .map(|(r, c)| (p[(r, c)] - p_plain[(r, c)]).abs())
                    .fold(0.0, f64::max),
            )
        };
        assert!(moved(&x_state, &p_state) > 1e-3, "the whole line moves the rest ({:.2e})", moved(&x_state, &p_state));
        assert_eq!(moved(&x_finger, &p_finger), 0.0, "the finger's scope leaves the rest");
        let s = p_plain[(k, k)].sqrt();
        assert!(
            (x_finger[k] - x_plain[k]).abs() > 0.05 * s || (p_finger[(k, k)] / p_plain[(k, k)] - 1.0).abs() > 0.05,
            "the angle is corrected: {:.4} ± {:.4} against {:.4} ± {s:.4}",
            x_finger[k],
            p_finger[(k, k)].sqrt(),
            x_plain[k]
        );
        assert!(p_finger.clone().cholesky().is_some(), "positive definite");
    }

    /// All but the scale: a prior that couples θ_0_1 to the scale (the quaternion's radial
    /// direction `u = q/|q|`) and to finger 0's proximal length. The whole line moves the
    /// scale `|q|²`; without the scale the quaternion's move is orthogonal to u and the
    /// scale's variance `uᵀ P_qq u` is kept (both to rounding), while the length still moves
    /// with the corrected angle.
    #[test]
    fn all_but_the_scale_moves_the_shape_and_leaves_the_scale() {
        let (model, truth, obs) = facing_camera();
        let l = model.layout();
        let (k, r) = (l.theta(0, 1), l.r(0, 1));
        let q = l.quaternion();
        let u = truth.rows(q.start, 4).normalize();
        let mut prior = truth.clone();
        prior[k] = 0.15;
        let mut p: DMatrix<f64> = DMatrix::identity(l.dim(), l.dim()) * 1e-6;
        p[(k, k)] = 0.01;
        p[(r, r)] = 4.0;
        let (sk, sr, sq) = (0.1, 2.0, 0.02);
        p[(k, r)] = 0.5 * sk * sr;
        p[(r, k)] = p[(k, r)];
        for a in 0..4 {
            for b in 0..4 {
                p[(q.start + a, q.start + b)] += sq * sq * u[a] * u[b];
            }
            p[(k, q.start + a)] = 0.5 * sk * sq * u[a];
            p[(q.start + a, k)] = p[(k, q.start + a)];
        }
        assert!(p.clone().cholesky().is_some());
        let noise = ObsNoise::default();
        let update = |scope| {
            let folds = [FlexionBound { index: k, lower: 0.0, upper: std::f64::consts::FRAC_PI_2, finger: 0, scope }];
            crate::tracker::tests::plain_ekf_update(&model, &obs, &noise, &prior, &prior, &p, false, &folds)
        };
        let (x_plain, p_plain) =
            crate::tracker::tests::plain_ekf_update(&model, &obs, &noise, &prior, &prior, &p, false, &[]);
        // The scale's direction at the mean the correction starts from.
        let u = x_plain.rows(q.start, 4).normalize();
        let scale_moves = |x: &DVector<f64>, p: &DMatrix<f64>| {
            let dq = x.rows(q.start, 4) - x_plain.rows(q.start, 4);
            let var = |p: &DMatrix<f64>| (u.transpose() * p.view((q.start, q.start), (4, 4)) * &u)[0];
            (dq.dot(&u).abs() / sq, (var(p) / var(&p_plain) - 1.0).abs())
        };
        let (x_state, p_state) = update(FoldScope::State);
        let (x_no, p_no) = update(FoldScope::AllButScale);
        let (mean_state, var_state) = scale_moves(&x_state, &p_state);
        let (mean_no, var_no) = scale_moves(&x_no, &p_no);
        assert!(
            mean_state > 1e-3 || var_state > 1e-3,
            "the whole line moves the scale: {mean_state:.2e}, {var_state:.2e}"
        );
        assert!(mean_no < 1e-12 && var_no < 1e-9, "the scale is left: {mean_no:.2e}, {var_no:.2e}");
        assert!((x_no[r] - x_plain[r]).abs() > 1e-3 * sr, "the length moves: {} against {}", x_no[r], x_plain[r]);
        assert!(p_no.clone().cholesky().is_some(), "positive definite");
    }
}
