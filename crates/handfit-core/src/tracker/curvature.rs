//! Curvature inflation of the update's noise (opt-in, [`TrackerConfig::curvature_inflation`]:
//! every entry along every direction, or the finger blocks alone, over the prior's spread or
//! damped to the spread each entry's update leaves).
//!
//! Where h bends strongly within the prior's spread (a segment's projected length
//! `L cos θ` near a fold, the scale against the out-of-plane tilt), the linearised update
//! takes a step along a direction the view barely constrains and keeps its information as if
//! it had been measured. The second-order filter adds `½ tr(Hᵢ P Hᵢ P)` (Hᵢ the Hessian of
//! entry i) to each entry's noise variance. Here it is estimated along P's principal
//! directions `uₐ = √λₐ vₐ`: the central second difference `cᵢₐ = h(x + uₐ) + h(x − uₐ) −
//! 2 h(x)` is `uₐᵀ Hᵢ uₐ` for a quadratic h, and `½ Σₐ cᵢₐ²` is the diagonal part of the
//! trace in P's eigenbasis (the cross terms are left out). Differences at ±1σ rather than
//! infinitesimal ones are the secant curvature over the prior's spread, which is what a
//! statistical linearisation would see.
//!
//! [`TrackerConfig::curvature_inflation`]: super::TrackerConfig::curvature_inflation

use nalgebra::{DMatrix, DVector, Matrix4, Vector2, Vector3};

use crate::error::Result;
use crate::measurement::{finger_points, line_params, linearize_into, ScalarEntry};
use crate::model::HandModel;
use crate::observation::{wrap_angle, EntryId, ObsNoise, Observation};

/// Principal directions whose variance is below this fraction of the largest are left out
/// (they cannot bend h measurably).
const MIN_RELATIVE_VARIANCE: f64 = 1e-12;

/// Sets each record entry's std to `√(r² + ½ Σₐ cᵢₐ²)` (see the module docs), with P = `p`
/// the prior covariance and the differences taken about `x_lin`. Entries beyond the
/// record (`Residual`) and entries whose perturbed linearisation is missing keep their noise.
pub(crate) fn inflate_by_curvature(
    model: &HandModel,
    obs: &Observation,
    noise: &ObsNoise,
    x_lin: &DVector<f64>,
    p: &DMatrix<f64>,
    entries: &mut [ScalarEntry],
) -> Result<()> {
    let eig = p.clone().symmetric_eigen();
    let top = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
    let mut acc = vec![0.0; entries.len()];
    let (mut plus, mut minus) = (Vec::new(), Vec::new());
    for (a, &lambda) in eig.eigenvalues.iter().enumerate() {
        if !(lambda > MIN_RELATIVE_VARIANCE * top) {
            continue;
        }
        let u = eig.eigenvectors.column(a) * lambda.sqrt();
        let xp = x_lin + &u;
        let xm = x_lin - &u;
        if linearize_into(model, xp.as_slice(), obs, &mut plus).is_err()
            || linearize_into(model, xm.as_slice(), obs, &mut minus).is_err()
        {
            continue;
        }
        let (mut ip, mut im) = (0, 0);
        for (n, e) in entries.iter().enumerate() {
            while ip < plus.len() && plus[ip].id != e.id {
                ip += 1;
            }
            while im < minus.len() && minus[im].id != e.id {
                im += 1;
            }
            if ip >= plus.len() || im >= minus.len() {
                break;
            }
            let (dp, dm) = (plus[ip].h - e.h, minus[im].h - e.h);
            let c = if e.id.is_angle() { wrap_angle(dp) + wrap_angle(dm) } else { dp + dm };
            acc[n] += c * c;
        }
    }
    for (e, extra) in entries.iter_mut().zip(acc) {
        if extra > 0.0 {
            let r = e.std.unwrap_or_else(|| noise.std_for(&e.id));
            e.std = Some((r * r + 0.5 * extra).sqrt());
        }
    }
    Ok(())
}

/// The values of finger `f`'s record entries at projected joint points `p` (wrist at `t`):
/// joint j coordinate c at `2j + c`, axis j's (α, ρ) at `8 + 2j + c` (NaN for a degenerate
/// line).
fn finger_values(camera: &[Vector3<f64>; 4], t: Vector2<f64>) -> [f64; 16] {
    let p: [Vector2<f64>; 4] = std::array::from_fn(|j| camera[j].xy() + t);
    let mut v = [f64::NAN; 16];
    for j in 0..4 {
        v[2 * j] = p[j].x;
        v[2 * j + 1] = p[j].y;
        let from = if j == 0 { t } else { p[j - 1] };
        if let Some((alpha, rho)) = line_params(from, p[j]) {
            v[8 + 2 * j] = alpha;
            v[9 + 2 * j] = rho;
        }
    }
    v
}

/// The finger-block forms ([`CurvatureInflation::Fingers`], [`CurvatureInflation::FingersDamped`]):
/// for each finger, the principal directions `uₐ = √λₐ vₐ` of P's 4 × 4 block over its joint
/// angles, and the secants `cᵢₐ = h(x + uₐ) + h(x − uₐ) − 2 h(x)` of that finger's joint and
/// axis entries only (its angles move no other entry).
///
/// Undamped, each such entry's std becomes `√(r² + Ωᵢ)`, `Ωᵢ = ½ Σₐ cᵢₐ²`, as in
/// [`inflate_by_curvature`]. Damped (`damped`), each direction's secant is taken over the
/// spread the entry's own update leaves along it rather than over the prior's: with
/// `sᵢₐ = (h(x + uₐ) − h(x − uₐ))/2` the entry's first-order change over ±1σ, its update with
/// the undamped noise `r² + Ωᵢ` leaves the share `wᵢₐ = (r² + Ωᵢ)/(sᵢₐ² + r² + Ωᵢ)` of the
/// variance along `uₐ`, a secant scales with the variance it is taken over, and the entry's
/// std becomes `√(r² + ½ Σₐ (wᵢₐ cᵢₐ)²)`. Where h is nearly linear and measured
/// (`sᵢₐ² ≫ r²`, off the folds) the iterated update relinearises within that narrow spread and
/// the term nearly vanishes; where the entry hardly sees the direction (`sᵢₐ → 0`, at a fold)
/// or bends as much as it moves (`cᵢₐ² ≳ sᵢₐ²`) it stays the undamped one. `wᵢₐ` uses the
/// undamped noise, so it bounds from above the share the damped update leaves.
///
/// The rotation, the palm and the other blocks' directions are left out. No allocation.
///
/// [`CurvatureInflation::Fingers`]: super::CurvatureInflation::Fingers
/// [`CurvatureInflation::FingersDamped`]: super::CurvatureInflation::FingersDamped
pub(crate) fn inflate_finger_blocks(
    model: &HandModel,
    noise: &ObsNoise,
    x_lin: &DVector<f64>,
    p: &DMatrix<f64>,
    entries: &mut [ScalarEntry],
    damped: bool,
) {
    let l = model.layout();
    let x = x_lin.as_slice();
    let t = Vector2::new(x[l.tx()], x[l.ty()]);
    for f in 0..model.finger_count() {
        let idx: [usize; 4] = std::array::from_fn(|j| l.theta(f, j));
        let eig = Matrix4::from_fn(|a, b| p[(idx[a], idx[b])]).symmetric_eigen();
        let top = eig.eigenvalues.max();
        let angles: [f64; 4] = std::array::from_fn(|j| x[idx[j]]);
        // Finger f's entries at x, and at x ± uₐ (None: a direction too narrow to bend h).
        // A line's offset is centred on its own value at x, not the entry's `h`: an entry
        // decorrelated from its angle (`LineObs::cov_alpha_rho`) carries ρ − kα there.
        let at_x = finger_values(&finger_points(model, x, f, angles), t);
        let mut moved = [None::<[[f64; 16]; 2]>; 4];
        for (a, slot) in moved.iter_mut().enumerate() {
            let lambda = eig.eigenvalues[a];
            if !(lambda > MIN_RELATIVE_VARIANCE * top) {
                continue;
            }
            let u = eig.eigenvectors.column(a) * lambda.sqrt();
            let at = |sign: f64| {
                let pts = finger_points(model, x, f, std::array::from_fn(|j| angles[j] + sign * u[j]));
                finger_values(&pts, t)
            };
            *slot = Some([at(1.0), at(-1.0)]);
        }
        for e in entries.iter_mut() {
            let k = match e.id {
                EntryId::Joint { f: ef, j, c } if usize::from(ef) == f => 2 * usize::from(j) + usize::from(c),
                EntryId::Axis { f: ef, j, c } if usize::from(ef) == f => 8 + 2 * usize::from(j) + usize::from(c),
                _ => continue,
            };
            let centre = if matches!(e.id, EntryId::Axis { c: 1, .. }) { at_x[k] } else { e.h };
            // Per direction: the secant c and the squared first-order change s² over ±1σ.
            let mut secants = [None::<(f64, f64)>; 4];
            for (slot, [plus, minus]) in secants.iter_mut().zip(moved.iter()).filter_map(|(s, m)| m.map(|m| (s, m))) {
                let (dp, dm) = (plus[k] - centre, minus[k] - centre);
                let (c, s) = if e.id.is_angle() {
                    (wrap_angle(dp) + wrap_angle(dm), 0.5 * (wrap_angle(dp) - wrap_angle(dm)))
                } else {
                    (dp + dm, 0.5 * (dp - dm))
                };
                if c.is_finite() && s.is_finite() {
                    *slot = Some((c, s * s));
                }
            }
            let undamped = 0.5 * secants.iter().flatten().map(|(c, _)| c * c).sum::<f64>();
            if !(undamped > 0.0) {
                continue;
            }
            let r = e.std.unwrap_or_else(|| noise.std_for(&e.id));
            let extra = if damped {
                let v = r * r + undamped;
                0.5 * secants
                    .iter()
                    .flatten()
                    .map(|&(c, s2)| {
                        let w = v / (s2 + v);
                        (w * c).powi(2)
                    })
                    .sum::<f64>()
            } else {
                undamped
            };
            e.std = Some((r * r + extra).sqrt());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measurement::project;

    /// The test state's noise-free record, with a prior of rank one along flexion angle
    /// `theta_0_j` (std σ).
    struct AlongOneAngle {
        model: HandModel,
        x: DVector<f64>,
        obs: Observation,
        noise: ObsNoise,
        p: DMatrix<f64>,
        k: usize,
    }

    impl AlongOneAngle {
        fn new(j: usize, sigma: f64) -> Self {
            let (model, x) = crate::tracker::tests::state();
            let l = model.layout();
            let obs = project(&model, x.as_slice()).expect("a valid state");
            let k = l.theta(0, j);
            let mut p = DMatrix::identity(l.dim(), l.dim()) * 1e-30;
            p[(k, k)] = sigma * sigma;
            AlongOneAngle { model, x, obs, noise: ObsNoise::default(), p, k }
        }
        /// The record's entries linearised with the angle moved by `dt`.
        fn entries(&self, dt: f64) -> Vec<ScalarEntry> {
            let mut y = self.x.clone();
            y[self.k] += dt;
            let mut out = Vec::new();
            linearize_into(&self.model, y.as_slice(), &self.obs, &mut out).expect("linearised");
            out
        }
    }

    /// With P of rank one along a flexion angle (std σ), each entry's added variance is
    /// `½ (h(x + σe) + h(x − σe) − 2h(x))²`, and for small σ that is `½ (σ² ∂²h/∂θ²)²`.
    #[test]
    fn added_variance_is_half_the_squared_second_difference_along_the_prior() {
        let sigma = 0.05;
        let setup = AlongOneAngle::new(2, sigma);
        let AlongOneAngle { model, x, obs, noise, p, .. } = &setup;
        let mut entries = setup.entries(0.0);
        let plain: Vec<f64> = entries.iter().map(|e| noise.std_for(&e.id)).collect();
        inflate_by_curvature(model, obs, noise, x, p, &mut entries).expect("inflated");
        let eps = 1e-3;
        let (hp, hm) = (setup.entries(eps), setup.entries(-eps));
        let mut bent = 0;
        for (n, e) in entries.iter().enumerate() {
            let second = (hp[n].h + hm[n].h - 2.0 * e.h) / (eps * eps);
            let expected = 0.5 * (sigma * sigma * second).powi(2);
            let added = e.std.map_or(0.0, |s| s * s - plain[n] * plain[n]);
            assert!(
                (added - expected).abs() <= 0.05 * expected + 1e-12 * plain[n] * plain[n],
                "{}: added {added:e}, expected {expected:e}",
                e.id.label()
            );
            bent += usize::from(expected > 1e-6 * plain[n] * plain[n]);
        }
        assert!(bent > 0, "the flexion bends some entry");
    }

    /// With a prior whose only spread is in one finger's angles the finger-block form takes
    /// the same secants as the full one: the same added variances, entry by entry.
    #[test]
    fn the_finger_blocks_agree_with_the_full_form_along_a_flexion() {
        let (model, x) = crate::tracker::tests::state();
        let l = model.layout();
        let obs = project(&model, x.as_slice()).expect("a valid state");
        let noise = ObsNoise::default();
        let mut p = DMatrix::identity(l.dim(), l.dim()) * 1e-30;
        let (a, b) = (l.theta(1, 1), l.theta(1, 2));
        let (sa, sb, rho) = (0.08, 0.05, 0.6);
        p[(a, a)] = sa * sa;
        p[(b, b)] = sb * sb;
        p[(a, b)] = rho * sa * sb;
        p[(b, a)] = rho * sa * sb;
        let mut full = Vec::new();
        linearize_into(&model, x.as_slice(), &obs, &mut full).expect("linearised");
        let mut fingers = full.clone();
        inflate_by_curvature(&model, &obs, &noise, &x, &p, &mut full).expect("inflated");
        inflate_finger_blocks(&model, &noise, &x, &p, &mut fingers, false);
        let mut bent = 0;
        for (f, b) in full.iter().zip(&fingers) {
            let (sf, sb) =
                (f.std.unwrap_or_else(|| noise.std_for(&f.id)), b.std.unwrap_or_else(|| noise.std_for(&b.id)));
            assert!((sf - sb).abs() <= 1e-9 * sf, "{}: full {sf}, finger block {sb}", f.id.label());
            bent += usize::from(b.std.is_some());
        }
        assert!(bent > 0, "the flexions bend some entry");
    }

    /// Along a prior of rank one in a flexion angle (std σ) the damped form adds
    /// `½ (w c)²`, `c = h(x + σe) + h(x − σe) − 2h(x)`, `w = (r² + ½c²)/(s² + r² + ½c²)`,
    /// `s = (h(x + σe) − h(x − σe))/2`: never more than the undamped form, much less for an
    /// entry that measures the angle nearly linearly, and the same for one that does not see it.
    #[test]
    fn the_damped_finger_blocks_take_the_secant_over_the_spread_the_entry_leaves() {
        let sigma = 0.1;
        let setup = AlongOneAngle::new(1, sigma);
        let AlongOneAngle { model, x, noise, p, .. } = &setup;
        let plain = setup.entries(0.0);
        let (mut undamped, mut damped) = (plain.clone(), plain.clone());
        inflate_finger_blocks(model, noise, x, p, &mut undamped, false);
        inflate_finger_blocks(model, noise, x, p, &mut damped, true);
        let (hp, hm) = (setup.entries(sigma), setup.entries(-sigma));
        let (mut checked, mut much_less) = (0, 0);
        for n in 0..plain.len() {
            let id = plain[n].id;
            if !matches!(id, EntryId::Joint { f: 0, .. } | EntryId::Axis { f: 0, .. }) {
                continue;
            }
            let diff = |a: f64, b: f64| if id.is_angle() { wrap_angle(a - b) } else { a - b };
            // An axis offset is centred on the finger's own line (the entries here carry no
            // decorrelation, so that is `h`).
            let (dp, dm) = (diff(hp[n].h, plain[n].h), diff(hm[n].h, plain[n].h));
            let (c, s) = (dp + dm, 0.5 * (dp - dm));
            let r2 = noise.std_for(&id).powi(2);
            let w = (r2 + 0.5 * c * c) / (s * s + r2 + 0.5 * c * c);
            let expected = 0.5 * (w * c).powi(2);
            let added = |e: &ScalarEntry| e.std.map_or(0.0, |v| v * v - r2);
            let (a_damped, a_undamped) = (added(&damped[n]), added(&undamped[n]));
            assert!(
                (a_damped - expected).abs() <= 1e-9 * expected.max(r2),
                "{}: damped adds {a_damped:e}, expected {expected:e}",
                id.label()
            );
            assert!(a_damped <= a_undamped * (1.0 + 1e-12), "{}: {a_damped:e} > {a_undamped:e}", id.label());
            checked += 1;
            much_less += usize::from(a_damped < 0.1 * a_undamped);
        }
        assert!(checked > 0, "finger 0 has entries");
        assert!(much_less > 0, "some entry measures the flexion nearly linearly");
    }
}
