//! Model-guided measurement (the RAPiD family: Harris 1992) and the χ² validation gate.
//!
//! [`observation_guided`] measures each finger segment where the tracker's prediction
//! says it is, instead of assigning silhouette protrusions to fingers first:
//!
//! - **Segment axes.** At [`GuidedConfig::stations`] points along each predicted segment
//!   `p_f(j−1) → p_fj` (j = 1..3) the silhouette is searched along the segment's normal,
//!   over the predicted standard deviation of that point's normal offset (from the
//!   prediction's covariance, [`GuidedConfig::window_sigmas`]) plus the expected half
//!   width. The chord of the silhouette nearest to the predicted point is kept if its
//!   width is a finger's ([`GuidedConfig::width_range`] × the width calibrated from the
//!   silhouette's own protrusions, see below): a chord across the palm, across two
//!   touching fingers or cut by the window is not a segment. The chord's *midpoint* is
//!   the measurement: for any finger whose cross-section is symmetric about its axis —
//!   capsules, tapering cones, round caps — the midpoint lies on the axis whatever the
//!   width, so no model width enters. A total-least-squares line through the midpoints
//!   is the segment's axis `(α, ρ)` with its full covariance (α and ρ are strongly
//!   correlated away from the image origin).
//! - **Fingertips.** From the distal segment's last midpoint the silhouette is followed
//!   along the fitted axis to its end `e`; the cap's radius `r` is half the chord at
//!   `e − r₀ û` (r₀: half the last station's chord), and `p_f3 = e − r û` — the
//!   silhouette's tip moved back by the cap radius measured *there*, not by a model width
//!   (DESIGN §8).
//! - **Wrist and palm lines** come from the feature path (the paper's features), where
//!   they are found.
//!
//! Widths are calibrated, not assumed: the expected chord width of link k is the model's
//! link width × the rough stage's width factor, which scales the model's widths to the
//! silhouette's measured protrusion widths ([`crate::rough::RoughResult::width_scale`]).
//!
//! [`gate_observation`] then drops every entry block (a point's u and v, a line's α and ρ)
//! whose innovation against the prediction is implausible: its squared Mahalanobis
//! distance `νᵀ (H P Hᵀ + R)⁻¹ ν` beyond the χ²₂ quantile of
//! [`ObserveConfig::gate_probability`](crate::pipeline::ObserveConfig::gate_probability)
//! — the classic validation gate of tracking (Bar-Shalom & Fortmann). It applies to
//! either measurement path.

use handfit_core::measurement::{linearize_into, project, ScalarEntry};
use handfit_core::model::HandModel;
use handfit_core::observation::{wrap_angle, LineObs, ObsNoise, Observation, PointObs};
use nalgebra::{DMatrix, DVector, Point2, Vector2};

use crate::error::{Result, VisionError};
use crate::features::section::{cross_section, edge_distance, Stop};
use crate::fit::fit_line;
use crate::mask::Mask;

/// Settings of [`observation_guided`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuidedConfig {
    /// Search stations per segment (default 5, at least 3: a line through the midpoints
    /// needs three to have a residual).
    pub stations: usize,
    /// Stations lie in this fraction range of the segment (default [0.2, 0.8]): within a
    /// fifth of a joint the neighbouring link's cap or the joint's crease bends the
    /// outline, so the chord there is not across this link alone.
    pub span: [f64; 2],
    /// Fewest accepted stations for a segment's axis (default 3).
    pub min_stations: usize,
    /// The normal search reaches this many predicted standard deviations of the station's
    /// normal offset beyond the expected half width (default 3: the 99.7 % interval).
    pub window_sigmas: f64,
    /// A chord counts as the segment's if its width lies in this range × the expected
    /// link width (default [0.5, 1.6]). Below: a speck or a sliver at a crossing. Real
    /// fingers taper toward the tip to about 0.6 of the knuckle's width, so the lower
    /// bound leaves room below that; two fingers side by side measure two widths, so the
    /// upper bound stays clear of 2.
    pub width_range: [f64; 2],
    /// Std of one chord midpoint, px (default 0.7): each edge is the outline quantised to
    /// pixels with about a pixel of noise, independent on the two sides, so the midpoint
    /// scatters by about 1/√2 px.
    pub midpoint_std_px: f64,
    /// Factor on the fitted lines' stds (default 1.5: neighbouring stations see the same
    /// outline wiggle, so they are not independent).
    pub sigma_factor: f64,
    /// Segments whose projection is shorter than this are not measured, px (default 6:
    /// five stations on fewer pixels repeat the same chords).
    pub min_segment_px: f64,
    /// A segment's midpoints must lie within this many midpoint stds (rms) of their fitted
    /// line (default 3): stations that met different limbs do not line up.
    pub straightness_sigmas: f64,
    /// Measure fingertips (default true).
    pub tips: bool,
    /// Relative std of the cap radius taken off a fingertip (default 0.15: real caps are
    /// not exact half discs).
    pub cap_uncertainty: f64,
    /// Where the fingers are searched for (default [`SearchCentre::Prediction`]).
    pub centre: SearchCentre,
}

/// The state whose projected fingers [`observation_guided`] searches along.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SearchCentre {
    /// The tracker's prediction.
    #[default]
    Prediction,
    /// The rough stage's best candidate (its silhouette match around the prediction); the
    /// windows are still sized by the prediction's covariance.
    Rough,
}

impl Default for GuidedConfig {
    fn default() -> Self {
        Self {
            stations: 5,
            span: [0.2, 0.8],
            min_stations: 3,
            window_sigmas: 3.0,
            width_range: [0.5, 1.6],
            midpoint_std_px: 0.7,
            sigma_factor: 1.5,
            min_segment_px: 6.0,
            straightness_sigmas: 3.0,
            tips: true,
            cap_uncertainty: 0.15,
            centre: SearchCentre::Prediction,
        }
    }
}

impl GuidedConfig {
    /// Checks the documented ranges.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, value: String, reason: &'static str| {
            Err(VisionError::InvalidConfig { field, value, reason })
        };
        if self.stations < 3 {
            return bad("guided.stations", self.stations.to_string(), "must be at least 3");
        }
        if !(3..=self.stations).contains(&self.min_stations) {
            return bad("guided.min_stations", self.min_stations.to_string(), "must be in 3..=stations");
        }
        let [a, b] = self.span;
        if !(0.0 <= a && a < b && b <= 1.0) {
            return bad("guided.span", format!("[{a}, {b}]"), "need 0 <= start < end <= 1");
        }
        let [lo, hi] = self.width_range;
        if !(lo > 0.0 && lo < hi && hi.is_finite()) {
            return bad("guided.width_range", format!("[{lo}, {hi}]"), "need 0 < low < high, finite");
        }
        for (field, v) in [
            ("guided.window_sigmas", self.window_sigmas),
            ("guided.midpoint_std_px", self.midpoint_std_px),
            ("guided.sigma_factor", self.sigma_factor),
            ("guided.straightness_sigmas", self.straightness_sigmas),
            ("guided.min_segment_px", self.min_segment_px),
            ("guided.cap_uncertainty", self.cap_uncertainty),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v.to_string(), "must be finite and >= 0");
            }
        }
        if !(self.sigma_factor > 0.0) {
            return bad("guided.sigma_factor", self.sigma_factor.to_string(), "must be > 0");
        }
        Ok(())
    }
}

/// The prediction's covariance of every projected joint: `S = J P Jᵀ` with `J` the
/// Jacobian of all joints `p_fj` (rows `(4f + j)·2 + c`, c = 0 for u, 1 for v).
struct JointCovariance {
    s: DMatrix<f64>,
}

impl JointCovariance {
    fn new(model: &HandModel, mean: &DVector<f64>, cov: &DMatrix<f64>) -> Result<Self> {
        let full = project(model, mean.as_slice()).map_err(core("guided: projection of the prediction"))?;
        let joints_only = Observation { joints: full.joints, ..Observation::default() };
        let j = handfit_core::measurement::jacobian(model, mean.as_slice(), &joints_only)
            .map_err(core("guided: joint Jacobian"))?;
        let jp = &j * cov;
        Ok(Self { s: &jp * j.transpose() })
    }

    /// Variance of `n · ((1 − λ) p_f(j−1) + λ p_fj)` under the prediction.
    fn station_variance(&self, f: usize, j: usize, lambda: f64, n: Vector2<f64>) -> f64 {
        let r0 = (4 * f + j - 1) * 2;
        let r1 = (4 * f + j) * 2;
        let w =
            [(r0, (1.0 - lambda) * n.x), (r0 + 1, (1.0 - lambda) * n.y), (r1, lambda * n.x), (r1 + 1, lambda * n.y)];
        let mut v = 0.0;
        for &(a, wa) in &w {
            for &(b, wb) in &w {
                v += wa * wb * self.s[(a, b)];
            }
        }
        v.max(0.0)
    }

    /// Variance of `n · p_fj`.
    fn joint_variance(&self, f: usize, j: usize, n: Vector2<f64>) -> f64 {
        let r = (4 * f + j) * 2;
        (n.x * n.x * self.s[(r, r)] + 2.0 * n.x * n.y * self.s[(r, r + 1)] + n.y * n.y * self.s[(r + 1, r + 1)])
            .max(0.0)
    }
}

fn core(context: &'static str) -> impl Fn(handfit_core::CoreError) -> VisionError {
    move |source| VisionError::Core { context, source }
}

/// One accepted station: the chord's midpoint and width.
#[derive(Debug, Clone, Copy)]
struct Station {
    mid: Point2<f64>,
    width: f64,
}

/// The chord of the silhouette along `n` through the predicted point `a`, nearest to `a`
/// within `reach` px, if its width lies in `[lo, hi]`.
fn station_chord(mask: &Mask, a: Point2<f64>, n: Vector2<f64>, reach: f64, lo: f64, hi: f64) -> Option<Station> {
    // Half-pixel samples find every run at least a pixel wide; each run is then measured
    // exactly from its middle by the grid traversal.
    let step = 0.5;
    let k_max = (reach / step).ceil() as i32;
    let mut best: Option<(f64, Station)> = None;
    let mut k = -k_max;
    while k <= k_max {
        let t = f64::from(k) * step;
        if !mask.contains(a + n * t) {
            k += 1;
            continue;
        }
        let start = t;
        let mut end = t;
        while k < k_max && mask.contains(a + n * (f64::from(k + 1) * step)) {
            k += 1;
            end = f64::from(k) * step;
        }
        k += 1;
        let Some(cs) = cross_section(mask, a + n * (0.5 * (start + end)), n, hi.max(1.0) * 1.5, 0.0) else { continue };
        if cs.clipped || cs.at_frame || cs.width < lo || cs.width > hi {
            continue;
        }
        let off = (cs.centre - a).dot(&n).abs();
        if off <= reach && best.is_none_or(|(b, _)| off < b) {
            best = Some((off, Station { mid: cs.centre, width: cs.width }));
        }
    }
    best.map(|(_, s)| s)
}

/// The model-guided observation record of `mask` at the prediction N(`mean`, `cov`) (see
/// the module docs): segment axes and fingertips measured along the predicted fingers,
/// with the wrist and palm lines of `features_obs` (the feature path's record) kept.
/// `width_scale` is the rough stage's factor from the model's link widths to the
/// silhouette's ([`crate::rough::RoughResult::width_scale`]).
///
/// # Errors
/// [`VisionError::InvalidConfig`] for a bad `config`; [`VisionError::Core`] if the
/// prediction does not fit the model.
pub fn observation_guided(
    mask: &Mask,
    model: &HandModel,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    width_scale: f64,
    features_obs: &Observation,
    config: &GuidedConfig,
) -> Result<Observation> {
    config.validate()?;
    let geometry = handfit_core::geometry::HandGeometry::from_state(model, mean.as_slice())
        .map_err(core("guided: geometry of the prediction"))?;
    let jc = JointCovariance::new(model, mean, cov)?;
    let fingers = model.finger_count();
    let mut obs = Observation {
        wrist: features_obs.wrist,
        joints: vec![[None; 4]; fingers],
        axes: vec![[None; 4]; fingers],
        palm_lines: features_obs.palm_lines,
    };
    let scale = geometry.scale;
    let mut mids = Vec::with_capacity(config.stations);
    let mut widths = Vec::with_capacity(config.stations);
    for (f, spec) in model.fingers.iter().enumerate() {
        let p = &geometry.joints[f];
        for j in 1..4 {
            let (p0, p1) = (Point2::from(p[j - 1]), Point2::from(p[j]));
            let z = p1 - p0;
            let len = z.norm();
            if !(len >= config.min_segment_px) {
                continue;
            }
            let u = z / len;
            let n = Vector2::new(-u.y, u.x);
            let w = scale * spec.widths[j - 1] * width_scale;
            let (lo, hi) = (config.width_range[0] * w, config.width_range[1] * w);
            mids.clear();
            widths.clear();
            for k in 0..config.stations {
                let t = k as f64 / (config.stations - 1) as f64;
                let lambda = config.span[0] + (config.span[1] - config.span[0]) * t;
                let a = p0 + z * lambda;
                let sigma = jc.station_variance(f, j, lambda, n).sqrt();
                let reach = config.window_sigmas * sigma + 0.5 * hi;
                if let Some(st) = station_chord(mask, a, n, reach, lo, hi) {
                    mids.push(st.mid);
                    widths.push(st.width);
                }
            }
            if mids.len() < config.min_stations {
                continue;
            }
            let Some(fit) = fit_line(&mids, config.midpoint_std_px) else { continue };
            // Midpoints of one straight segment scatter by their own noise; stations that
            // hit different limbs (a crossing, a neighbour, a bent joint) do not line up.
            if fit.rms > config.straightness_sigmas * config.midpoint_std_px {
                continue;
            }
            let fit = fit.oriented(u);
            let k = config.sigma_factor;
            obs.axes[f][j] = Some(LineObs {
                alpha: fit.alpha,
                rho: fit.rho,
                std_alpha: Some(k * fit.sigma_alpha),
                std_rho: Some(k * fit.sigma_rho),
                cov_alpha_rho: Some(k * k * fit.cov_alpha_rho),
            });
            if j == 3 && config.tips {
                obs.joints[f][3] = tip(mask, &fit, &mids, &widths, p1, &jc, f, config);
            }
        }
    }
    Ok(obs)
}

/// The fingertip `p_f3` from the distal segment's fitted axis (module docs).
#[allow(clippy::too_many_arguments)] // one call site; distinct roles
fn tip(
    mask: &Mask,
    fit: &crate::fit::LineFit,
    mids: &[Point2<f64>],
    widths: &[f64],
    predicted: Point2<f64>,
    jc: &JointCovariance,
    f: usize,
    config: &GuidedConfig,
) -> Option<PointObs> {
    let u = fit.direction();
    // The accepted midpoint farthest along the axis: inside the finger.
    let (last, w_last) =
        mids.iter().zip(widths).max_by(|a, b| fit.along(*a.0).total_cmp(&fit.along(*b.0))).map(|(m, w)| (*m, *w))?;
    if !mask.contains(last) {
        return None;
    }
    let sigma_along = jc.joint_variance(f, 3, u).sqrt();
    let reach = (predicted - last).dot(&u).max(0.0) + config.window_sigmas * sigma_along + w_last;
    let (t, stop) = edge_distance(mask, last, u, reach);
    if stop != Stop::Edge {
        return None;
    }
    let end = last + u * t;
    let r0 = 0.5 * w_last;
    let back = end - u * r0;
    let n = Vector2::new(-u.y, u.x);
    let r = match cross_section(mask, back, n, 2.0 * w_last, 0.0) {
        Some(cs) if !cs.clipped && !cs.at_frame && cs.width <= w_last * 1.5 => 0.5 * cs.width,
        _ => r0,
    };
    let p = end - u * r.min(t);
    let std = (config.midpoint_std_px.powi(2) + (config.cap_uncertainty * r).powi(2)).sqrt() * config.sigma_factor;
    Some(PointObs { u: p.x, v: p.y, std: Some(std) })
}

/// What [`gate_observation`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GateStats {
    /// Entry blocks (points, lines) tested.
    pub tested: usize,
    /// Blocks dropped.
    pub rejected: usize,
}

/// The χ² quantile with 2 degrees of freedom: `−2 ln(1 − p)` (exact).
pub fn chi2_2_quantile(p: f64) -> f64 {
    -2.0 * (-p).ln_1p()
}

/// Drops each block of `obs` (wrist, each joint, each axis, each palm line) whose squared
/// Mahalanobis innovation at the prediction N(`mean`, `cov`) exceeds the χ²₂ quantile of
/// `probability` (module docs). `noise` supplies the std of entries that carry none (the
/// tracker's [`ObsNoise`]).
///
/// # Errors
/// [`VisionError::InvalidConfig`] for a probability outside (0, 1);
/// [`VisionError::Core`] for a prediction or record that does not fit the model.
pub fn gate_observation(
    model: &HandModel,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    obs: &Observation,
    noise: &ObsNoise,
    probability: f64,
) -> Result<(Observation, GateStats)> {
    if !(probability > 0.0 && probability < 1.0) {
        return Err(VisionError::InvalidConfig {
            field: "observe.gate_probability",
            value: probability.to_string(),
            reason: "must be in (0, 1)",
        });
    }
    let limit = chi2_2_quantile(probability);
    let mut stats = GateStats::default();
    let mut entries: Vec<ScalarEntry> = Vec::with_capacity(2);
    let mut out = obs.clone();
    let mut test = |single: Observation, stats: &mut GateStats| -> Result<bool> {
        linearize_into(model, mean.as_slice(), &single, &mut entries).map_err(core("gate: linearisation"))?;
        if entries.is_empty() {
            return Ok(true);
        }
        stats.tested += 1;
        let d2 = mahalanobis2(&entries, cov, noise);
        let keep = d2.is_some_and(|d2| d2 <= limit);
        if !keep {
            stats.rejected += 1;
        }
        Ok(keep)
    };
    let fingers = model.finger_count();
    if let Some(w) = obs.wrist {
        if !test(Observation { wrist: Some(w), ..Observation::default() }, &mut stats)? {
            out.wrist = None;
        }
    }
    for f in 0..obs.joints.len() {
        for j in 0..4 {
            if let Some(p) = obs.joints[f][j] {
                let mut joints = vec![[None; 4]; fingers];
                joints[f][j] = Some(p);
                if !test(Observation { joints, ..Observation::default() }, &mut stats)? {
                    out.joints[f][j] = None;
                }
            }
        }
    }
    for f in 0..obs.axes.len() {
        for j in 0..4 {
            if let Some(l) = obs.axes[f][j] {
                let mut axes = vec![[None; 4]; fingers];
                axes[f][j] = Some(l);
                if !test(Observation { axes, ..Observation::default() }, &mut stats)? {
                    out.axes[f][j] = None;
                }
            }
        }
    }
    for e in 0..2 {
        if let Some(l) = obs.palm_lines[e] {
            let mut palm_lines = [None; 2];
            palm_lines[e] = Some(l);
            if !test(Observation { palm_lines, ..Observation::default() }, &mut stats)? {
                out.palm_lines[e] = None;
            }
        }
    }
    Ok((out, stats))
}

/// `νᵀ (H P Hᵀ + R)⁻¹ ν` of a block of linearised entries (`None` if S is not positive definite).
pub(crate) fn mahalanobis2(entries: &[ScalarEntry], cov: &DMatrix<f64>, noise: &ObsNoise) -> Option<f64> {
    let m = entries.len();
    let d = cov.nrows();
    let mut ph = DMatrix::<f64>::zeros(d, m);
    for (c, e) in entries.iter().enumerate() {
        for (k, v) in e.row.entries() {
            for i in 0..d {
                ph[(i, c)] += cov[(i, k)] * v;
            }
        }
    }
    let mut s = DMatrix::<f64>::zeros(m, m);
    let mut nu = DVector::<f64>::zeros(m);
    for (a, ea) in entries.iter().enumerate() {
        for b in 0..m {
            s[(a, b)] = ea.row.entries().map(|(k, v)| v * ph[(k, b)]).sum::<f64>();
        }
        let r = ea.std.unwrap_or_else(|| noise.std_for(&ea.id));
        s[(a, a)] += r * r;
        let mut innov = ea.y - ea.h;
        if ea.id.is_angle() {
            innov = wrap_angle(innov);
        }
        nu[a] = innov;
    }
    let chol = s.cholesky()?;
    Some(nu.dot(&chol.solve(&nu)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use handfit_core::constraints::ConstraintSet;
    use handfit_core::prior::RoughPrior;
    use handfit_core::sim::paper_hand_shape;

    fn straight_state(model: &HandModel) -> DVector<f64> {
        use nalgebra::{UnitQuaternion, Vector3};
        let layout = model.layout();
        let mut x = DVector::zeros(layout.dim());
        x[layout.tx()] = 120.0;
        x[layout.ty()] = 300.0;
        // Scale 0.8, hand x along −v (fingers up), the palm facing the camera (rolled 90°
        // about the hand's long axis), so the two fingers stand side by side.
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_2)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
        let q = rot.quaternion() * 0.8f64.sqrt();
        for (k, v) in [q.w, q.i, q.j, q.k].into_iter().enumerate() {
            x[layout.q(k)] = v;
        }
        let shape = paper_hand_shape(35.0).expect("shape");
        for (i, v) in layout.shape().zip(shape) {
            x[i] = v;
        }
        for f in 0..model.finger_count() {
            x[layout.theta(f, 1)] = 0.15;
            x[layout.theta(f, 2)] = 0.1;
        }
        x
    }

    fn prior(model: &HandModel, x: &DVector<f64>) -> DMatrix<f64> {
        let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
        let shape: Vec<f64> = x.as_slice()[model.layout().shape()].to_vec();
        RoughPrior::default().build(model, &cons, x.as_slice(), &shape).expect("prior").cov
    }

    /// A silhouette of tapering fingers with round caps at every joint (not the project's
    /// capsules): each link's radius falls linearly from `r0` to `r1`.
    fn tapered(model: &HandModel, x: &DVector<f64>, r_base: f64) -> Mask {
        let g = handfit_core::geometry::HandGeometry::from_state(model, x.as_slice()).expect("geometry");
        let radii = [1.0, 0.9, 0.78, 0.62].map(|k| k * r_base);
        let palm = crate::render::ConvexPolygon::hull(&g.palm_corners.map(Point2::from));
        Mask::from_fn(240, 320, |i, j| {
            let p = Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
            if palm.contains(p) {
                return true;
            }
            g.joints.iter().any(|js| {
                (1..4).any(|k| {
                    let (a, b) = (Point2::from(js[k - 1]), Point2::from(js[k]));
                    let ab = b - a;
                    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
                    let r = radii[k - 1] + (radii[k] - radii[k - 1]) * t;
                    (p - (a + ab * t)).norm() <= r
                })
            })
        })
    }

    #[test]
    fn tapering_fingers_give_their_axes_and_tips() {
        let model = HandModel::two_finger();
        let x = straight_state(&model);
        let cov = prior(&model, &x);
        // Widths unlike the model's: a base radius of 6 px tapering to 3.7 px.
        let mask = tapered(&model, &x, 6.0);
        let spec_w = model.fingers[0].widths[1] * 0.8;
        let width_scale = (2.0 * 6.0 * 0.84) / spec_w; // calibrated to the middle link's mean width
        let obs =
            observation_guided(&mask, &model, &x, &cov, width_scale, &Observation::default(), &GuidedConfig::default())
                .expect("guided");
        let truth = project(&model, x.as_slice()).expect("projection");
        let mut axes = 0;
        for f in 0..2 {
            for j in 1..4 {
                let (Some(m), Some(t)) = (obs.axes[f][j], truth.axes[f][j]) else { continue };
                axes += 1;
                assert!(wrap_angle(m.alpha - t.alpha).abs() < 2f64.to_radians(), "axis {f},{j}: {m:?} vs {t:?}");
                // Offset at the segment (ρ is taken at the origin; compare at the joint).
                let p = Point2::from(
                    handfit_core::geometry::HandGeometry::from_state(&model, x.as_slice()).expect("g").joints[f][j],
                );
                let d = crate::fit::LineParams { alpha: m.alpha, rho: m.rho }.signed_distance(p);
                assert!(d.abs() < 0.75, "axis {f},{j} off the joint by {d}");
            }
            let (Some(m), Some(t)) = (obs.joints[f][3], truth.joints[f][3]) else { panic!("finger {f}: no tip") };
            let e = ((m.u - t.u).powi(2) + (m.v - t.v).powi(2)).sqrt();
            assert!(e < 1.5, "tip {f} off by {e}");
        }
        assert!(axes >= 5, "only {axes} axes measured");
    }

    #[test]
    fn the_gate_drops_gross_outliers_only() {
        let model = HandModel::two_finger();
        let x = straight_state(&model);
        let cov = prior(&model, &x) * 0.01;
        let truth = project(&model, x.as_slice()).expect("projection");
        let noise = ObsNoise::default();
        let (kept, stats) = gate_observation(&model, &x, &cov, &truth, &noise, 0.999).expect("gate");
        assert_eq!(stats.rejected, 0);
        assert_eq!(kept, truth);
        let mut bad = truth.clone();
        if let Some(p) = bad.joints[1][3].as_mut() {
            p.u += 40.0;
        }
        let (kept, stats) = gate_observation(&model, &x, &cov, &bad, &noise, 0.999).expect("gate");
        assert_eq!(stats.rejected, 1);
        assert!(kept.joints[1][3].is_none() && kept.joints[0][3].is_some());
        assert!(gate_observation(&model, &x, &cov, &bad, &noise, 1.0).is_err());
    }

    #[test]
    fn chi2_quantile_with_two_degrees_is_exact() {
        // P(χ²₂ ≤ q) = 1 − exp(−q/2); and statrs' general quantile agrees (the closed form
        // is kept: exact and dependency-free in the library).
        use statrs::distribution::{ChiSquared, ContinuousCDF};
        let chi2 = ChiSquared::new(2.0).unwrap();
        for p in [0.5, 0.9, 0.99, 0.999] {
            let q = chi2_2_quantile(p);
            assert!((1.0 - (-q / 2.0).exp() - p).abs() < 1e-12);
            assert!((chi2.inverse_cdf(p) - q).abs() < 1e-9 * q, "p {p}: statrs {} vs {q}", chi2.inverse_cdf(p));
        }
    }
}
