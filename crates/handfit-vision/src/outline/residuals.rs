//! The outline's residuals in both directions ([`OutlineResiduals`]): the model's outline
//! points at a linearisation point, their visibility, the windows and the curvature term.

use handfit_core::geometry::HandGeometry;
use handfit_core::layout::{EntryKind, StateLayout};
use handfit_core::measurement::{
    linearise_hand, LinearisedHand, LocalGrad, LocalJac, Residuals, ScalarEntry, SparseRow, MAX_ROW_NNZ,
};
use handfit_core::model::HandModel;
use handfit_core::observation::EntryId;
use std::sync::Arc;

use nalgebra::{DMatrix, DVector, Point2, Vector2};
use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::config::OutlineConfig;
use super::field::SilhouetteField;
use super::radii::{LinkRadii, Tapered};
use super::unexplained::Unexplained;
use crate::error::{Result, VisionError};
use crate::render::{Capsule, ConvexPolygon, RenderConfig};

/// The least cosine between a model outline point's outward normal and the silhouette's
/// outward normal (the signed distance's gradient) for the two to be one boundary: cos 60°.
/// Samples 4 px apart on a cap of a 4 px radius turn by about 57°, so a boundary within the
/// same limb's sampling agrees; the far side of a finger, or a neighbour's edge met across a
/// gap, faces the opposite way.
pub const NORMAL_AGREEMENT: f64 = 0.5;

/// A point of the model's outline: position, Jacobian in a local column block, outward
/// normal.
#[derive(Debug, Clone, Copy)]
pub(super) struct OutlinePoint {
    pub(super) p: Vector2<f64>,
    pub(super) jac: LocalJac,
    pub(super) map: [usize; MAX_ROW_NNZ],
    pub(super) normal: Vector2<f64>,
    /// Which shape it lies on: `1 + 3 f + (k − 1)` for link k of finger f, 0 for the palm.
    shape: usize,
    /// Where on its shape, to place it again at another state.
    at: PointAt,
}

/// Where an [`OutlinePoint`] lies on its shape.
#[derive(Debug, Clone, Copy)]
enum PointAt {
    /// On link `k` of finger `f`, at `t` of the way from joint `k − 1` to joint `k`, `offset`
    /// px along the link's left normal.
    Side { f: usize, k: usize, t: f64, offset: f64 },
    /// On finger `f`'s fingertip cap of radius `r`, at angle `phi` from the last link's
    /// direction toward its left normal.
    Cap { f: usize, phi: f64, r: f64 },
    /// On the palm (it does not move with the finger angles).
    Palm,
}

impl PointAt {
    /// The finger whose angles move the point.
    fn finger(&self) -> Option<usize> {
        match *self {
            PointAt::Side { f, .. } | PointAt::Cap { f, .. } => Some(f),
            PointAt::Palm => None,
        }
    }

    /// The point on hand geometry `g`.
    fn position(&self, g: &HandGeometry) -> Vector2<f64> {
        let frame = |a: Vector2<f64>, b: Vector2<f64>| {
            let z = b - a;
            let d = z.try_normalize(1e-12).unwrap_or(Vector2::new(1.0, 0.0));
            (z, d, Vector2::new(-d.y, d.x))
        };
        match *self {
            PointAt::Side { f, k, t, offset } => {
                let (a, b) = (g.joints[f][k - 1], g.joints[f][k]);
                let (z, _, n) = frame(a, b);
                a + z * t + n * offset
            }
            PointAt::Cap { f, phi, r } => {
                let (a, b) = (g.joints[f][2], g.joints[f][3]);
                let (_, d, n) = frame(a, b);
                b + (d * phi.cos() + n * phi.sin()) * r
            }
            PointAt::Palm => Vector2::zeros(),
        }
    }
}

/// The outline measurement of one frame: a [`SilhouetteField`] and the link radii (px) the
/// model's capsules have in it.
#[derive(Debug, Clone)]
pub struct OutlineResiduals {
    field: Arc<SilhouetteField>,
    /// `radii[f][k − 1]`: link k of finger f at its two ends.
    radii: Vec<[LinkRadii; 3]>,
    pub(super) config: OutlineConfig,
    /// Per finger, its angles' principal directions over ±1σ (full-state vectors; empty:
    /// no curvature term, [`OutlineResiduals::with_curvature`]).
    directions: Vec<(usize, DVector<f64>)>,
    /// The prediction's covariance, for the windows ([`OutlineResiduals::with_prediction`]).
    prediction: Option<Prediction>,
}

/// The square root of the χ²₁ quantile of `probability` (the normal's two-sided quantile);
/// `None` outside (0, 1).
fn chi2_1_root(probability: f64) -> Option<f64> {
    let q = ChiSquared::new(1.0).ok()?.inverse_cdf(probability);
    (q.is_finite() && q > 0.0).then(|| q.sqrt())
}

/// What the windows take from the prediction ([`OutlineResiduals::with_prediction`]).
#[derive(Debug, Clone)]
pub(super) struct Prediction {
    /// The prediction's covariance `P̄` (the full state's).
    pub(super) cov: DMatrix<f64>,
    /// The window's multiple of the residual's predicted std: `sqrt(χ²₁⁻¹(p))`.
    pub(super) k: f64,
}

impl Prediction {
    /// The predicted variance `g P̄ gᵀ` of a residual whose local row is `g` in the columns
    /// `map` (px²).
    pub(super) fn variance(&self, g: &LocalGrad, map: &[usize; MAX_ROW_NNZ]) -> f64 {
        let mut v = 0.0;
        for (a, &ga) in g.iter().enumerate() {
            if ga == 0.0 {
                continue;
            }
            for (b, &gb) in g.iter().enumerate() {
                if gb != 0.0 {
                    v += ga * gb * self.cov[(map[a], map[b])];
                }
            }
        }
        v.max(0.0)
    }
}

impl OutlineResiduals {
    /// The measurement of `field` with link radii `radii[f][k − 1]` (px, held fixed while
    /// the state moves: they are measured for the frame, e.g. from the rough stage's
    /// rendering, [`OutlineResiduals::radii_of`]).
    pub fn new(field: Arc<SilhouetteField>, radii: Vec<[f64; 3]>, config: OutlineConfig) -> Self {
        let radii = radii.into_iter().map(|r| r.map(|r| [r, r])).collect();
        Self { field, radii, config, directions: Vec::new(), prediction: None }
    }

    /// The measurement of `field` with tapering links: `radii[f][k − 1]` holds link k's
    /// radius at its proximal and its distal end (px, e.g. from [`measure_radii`](super::measure_radii)); between
    /// them the radius is linear along the link.
    pub fn tapered(field: Arc<SilhouetteField>, radii: Vec<[LinkRadii; 3]>, config: OutlineConfig) -> Self {
        Self { field, radii, config, directions: Vec::new(), prediction: None }
    }

    /// The same measurement with its windows sized from the prediction's covariance `cov`
    /// ([`OutlineConfig::predicted_windows`]; without that switch, or with a `cov` that does
    /// not fit the model's state, the fixed gate stays). Each residual `r` with row `g` and
    /// std `σ_r` is kept while `|r| ≤ clamp(k · sqrt(σ_r² + g P̄ gᵀ), max_distance_px,
    /// window_cap_px)`: where the prediction is uncertain along the residual, its true value
    /// may lie farther than the fixed gate.
    pub fn with_prediction(mut self, model: &HandModel, cov: &DMatrix<f64>) -> Self {
        let dim = model.layout().dim();
        self.prediction = None;
        if !self.config.predicted_windows || cov.nrows() != dim || cov.ncols() != dim {
            return self;
        }
        if let Some(k) = chi2_1_root(self.config.window_probability) {
            self.prediction = Some(Prediction { cov: cov.clone(), k });
        }
        self
    }

    /// The window's multiple of a residual's std: `sqrt(χ²₁⁻¹(p))` of
    /// [`OutlineConfig::window_probability`] (about 2.97 at the default 0.997).
    pub(super) fn window_k(&self) -> f64 {
        match &self.prediction {
            Some(p) => p.k,
            None => chi2_1_root(self.config.window_probability).unwrap_or(3.0),
        }
    }

    /// The window of a residual with local row `g` in columns `map` and std `std` (px):
    /// the fixed gate without a prediction ([`OutlineResiduals::with_prediction`]).
    fn window(&self, g: &LocalGrad, map: &[usize; MAX_ROW_NNZ], std: f64) -> f64 {
        let floor = self.config.max_distance_px;
        match &self.prediction {
            None => floor,
            Some(p) => {
                let w = p.k * (std * std + p.variance(g, map)).sqrt();
                w.clamp(floor, self.config.window_cap_px.max(floor))
            }
        }
    }

    /// The same measurement with each residual's variance raised by its model point's
    /// second-order change over the finger angles' spread in `cov` (the prediction's
    /// covariance): along each principal direction `u` of a finger's 4 × 4 angle block
    /// (scaled to ±1σ), the point's second difference `p(x + u) + p(x − u) − 2 p(x)` along
    /// its normal, `c`, adds `½ Σ c²` to the boundary variance (the diagonal part of the
    /// second-order filter's `½ tr(H P H P)`, as the tracker's curvature inflation takes it).
    /// Directions whose variance is not positive are left out.
    pub fn with_curvature(mut self, model: &HandModel, cov: &DMatrix<f64>) -> Self {
        let layout = model.layout();
        self.directions.clear();
        if cov.nrows() != layout.dim() || cov.ncols() != layout.dim() {
            return self;
        }
        for f in 0..layout.fingers() {
            let idx = [0, 1, 2, 3].map(|j| layout.theta(f, j));
            let block = nalgebra::Matrix4::from_fn(|a, b| cov[(idx[a], idx[b])]);
            let eig = block.symmetric_eigen();
            for (a, &lambda) in eig.eigenvalues.iter().enumerate() {
                if !(lambda > 0.0 && lambda.is_finite()) {
                    continue;
                }
                let mut u = DVector::zeros(layout.dim());
                for (j, &i) in idx.iter().enumerate() {
                    u[i] = eig.eigenvectors[(j, a)] * lambda.sqrt();
                }
                self.directions.push((f, u));
            }
        }
        self
    }

    /// Per outline point, the variance its curvature over the directions adds (px²; zeros
    /// without directions, or where a perturbed state leaves the model).
    fn curvature_variance(&self, model: &HandModel, x: &[f64], outline: &[OutlinePoint]) -> Vec<f64> {
        let mut var = vec![0.0; outline.len()];
        if self.directions.is_empty() {
            return var;
        }
        let Ok(g0) = HandGeometry::from_state(model, x) else { return var };
        // One geometry and one state per side, filled in place for every direction.
        let (mut gp, mut gm) = (HandGeometry::empty(), HandGeometry::empty());
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        for (f, u) in &self.directions {
            for (i, ((p, m), &xi)) in xp.iter_mut().zip(xm.iter_mut()).zip(x).enumerate() {
                (*p, *m) = (xi + u[i], xi - u[i]);
            }
            if gp.set_from_state(model, &xp).is_err() || gm.set_from_state(model, &xm).is_err() {
                continue;
            }
            for (v, o) in var.iter_mut().zip(outline) {
                if o.at.finger() != Some(*f) {
                    continue;
                }
                let c = o.at.position(&gp) + o.at.position(&gm) - 2.0 * o.at.position(&g0);
                *v += 0.5 * o.normal.dot(&c).powi(2);
            }
        }
        var
    }

    /// The same measurement with another boundary std
    /// ([`OutlineConfig::boundary_std_px`], px; e.g. as the noise adaptation learnt it).
    pub fn with_boundary_std(mut self, std_px: f64) -> Self {
        self.config.boundary_std_px = std_px;
        self
    }

    /// The link radii the renderer draws for state `x` with `width_scale` (half of
    /// `s · widths[k − 1] · width_scale`, see [`crate::render`]).
    ///
    /// # Errors
    /// [`VisionError::Core`] if `x` does not fit the model.
    pub fn radii_of(model: &HandModel, x: &[f64], width_scale: f64) -> Result<Vec<[f64; 3]>> {
        Self::radii_with(model, x, &RenderConfig { width_scale, ..RenderConfig::default() })
    }

    /// The link radii `render` draws for state `x` (half of `s · widths[k − 1] ·
    /// width_scale`, `s` the state's scale or [`RenderConfig::held_scale`]; e.g. the rough
    /// stage's [`RoughResult::render`](crate::rough::RoughResult::render)).
    ///
    /// # Errors
    /// [`VisionError::Core`] if `x` does not fit the model.
    pub fn radii_with(model: &HandModel, x: &[f64], render: &RenderConfig) -> Result<Vec<[f64; 3]>> {
        let lin = linearise_hand(model, x)
            .map_err(|source| VisionError::Core { context: "outline: the state does not fit the model", source })?;
        let s = render.held_scale.unwrap_or(lin.scale);
        Ok(model.fingers.iter().map(|f| [0, 1, 2].map(|k| 0.5 * s * f.widths[k] * render.width_scale)).collect())
    }

    pub(super) fn link_radii(&self, f: usize, k: usize) -> LinkRadii {
        self.radii.get(f).map_or([0.0, 0.0], |r| r[k - 1])
    }

    /// The model's outline points at the linearised hand `lin`, visible ones only.
    pub(super) fn outline(&self, lin: &LinearisedHand) -> Vec<OutlinePoint> {
        let mut points = self.outline_all(lin);
        self.retain_visible(lin, &mut points);
        points
    }

    /// Every outline point of every shape, visible or not.
    pub(super) fn outline_all(&self, lin: &LinearisedHand) -> Vec<OutlinePoint> {
        let spacing = self.config.spacing_px;
        let corners = lin.palm_corners.map(|c| Point2::from(c.p));
        let mut points = Vec::new();
        // Fingers: both sides of every link, and the cap beyond the fingertip.
        for (f, fl) in lin.fingers.iter().enumerate() {
            for k in 1..=3 {
                let (a, b) = (&fl.joints[k - 1], &fl.joints[k]);
                let [ra, rb] = self.link_radii(f, k);
                let z = b.p - a.p;
                let len = z.norm();
                if !(len > 1e-6 && ra > 0.0 && rb > 0.0) {
                    continue;
                }
                let d = z / len;
                let n = Vector2::new(-d.y, d.x);
                let dz = b.jac - a.jac;
                // ∂d = (I − d dᵀ) ∂z / |z|, ∂n = perp(∂d).
                let dd = (nalgebra::Matrix2::identity() - d * d.transpose()) * dz / len;
                let mut dn = LocalJac::zeros();
                dn.set_row(0, &(-dd.row(1)));
                dn.set_row(1, &dd.row(0));
                let stations = ((len / spacing).ceil() as usize).max(1);
                for s in 0..stations {
                    let t = (s as f64 + 0.5) / stations as f64;
                    // The radius is held fixed while the state moves, so ∂p has no radius term.
                    let r = ra + (rb - ra) * t;
                    for side in [-1.0, 1.0] {
                        let p = a.p + z * t + n * (side * r);
                        let jac = a.jac + dz * t + dn * (side * r);
                        let at = PointAt::Side { f, k, t, offset: side * r };
                        points.push(OutlinePoint {
                            p,
                            jac,
                            map: fl.map,
                            normal: n * side,
                            shape: 1 + 3 * f + k - 1,
                            at,
                        });
                    }
                }
                if k == 3 {
                    // The cap: a half circle of the tip's radius beyond the tip, sampled at
                    // about the same spacing.
                    let r = rb;
                    let arc = std::f64::consts::PI * r;
                    let count = ((arc / spacing).ceil() as usize).max(1);
                    for c in 0..count {
                        let phi = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * (c as f64 + 0.5) / count as f64;
                        let (sp, cp) = phi.sin_cos();
                        let e = d * cp + n * sp;
                        let jac = b.jac + (dd * cp + dn * sp) * r;
                        let at = PointAt::Cap { f, phi, r };
                        points.push(OutlinePoint {
                            p: b.p + e * r,
                            jac,
                            map: fl.map,
                            normal: e,
                            shape: 1 + 3 * f + 2,
                            at,
                        });
                    }
                }
            }
        }
        // Palm: the hull's edges, but not those on the wrist face (corners with x = 0).
        let centroid = corners.iter().fold(Vector2::zeros(), |acc, c| acc + c.coords) / 8.0;
        for i in 0..8 {
            for j in (i + 1)..8 {
                if i & 4 == 0 && j & 4 == 0 {
                    continue;
                }
                let (ci, cj) = (lin.palm_corners[i].p, lin.palm_corners[j].p);
                let e = cj - ci;
                let len = e.norm();
                if !(len > 1e-6) {
                    continue;
                }
                let mut n = Vector2::new(-e.y, e.x) / len;
                if n.dot(&(centroid - ci)) > 0.0 {
                    n = -n;
                }
                // A hull edge has every corner on its inner side.
                let tol = 1e-9 * (1.0 + len);
                if (0..8).any(|m| n.dot(&(lin.palm_corners[m].p - ci)) > tol) {
                    continue;
                }
                let stations = ((len / spacing).ceil() as usize).max(1);
                for s in 0..stations {
                    let t = (s as f64 + 0.5) / stations as f64;
                    let p = ci + e * t;
                    let jac = lin.palm_corners[i].jac * (1.0 - t) + lin.palm_corners[j].jac * t;
                    points.push(OutlinePoint { p, jac, map: lin.palm_map, normal: n, shape: 0, at: PointAt::Palm });
                }
            }
        }
        points
    }

    /// Keeps the points on the outline of the union: not inside another shape by more than
    /// half a pixel, not at the image frame.
    fn retain_visible(&self, lin: &LinearisedHand, points: &mut Vec<OutlinePoint>) {
        let capsules = self.capsules(lin);
        let palm = ConvexPolygon::hull(&lin.palm_corners.map(|c| Point2::from(c.p)));
        let margin = 0.5;
        points.retain(|o| {
            let p = Point2::from(o.p);
            if self.field.near_frame(p, 1.0) {
                return false;
            }
            let in_palm = o.shape != 0 && palm.contains(p) && !palm_edge_within(&palm, p, margin);
            let in_link =
                capsules.iter().enumerate().any(|(c, cap)| 1 + c != o.shape && cap.signed_distance(p) < -margin);
            !(in_palm || in_link)
        });
    }

    /// The links' (tapered) capsules, finger-major.
    pub(super) fn capsules(&self, lin: &LinearisedHand) -> Vec<Tapered> {
        let mut capsules = Vec::new();
        for (f, fl) in lin.fingers.iter().enumerate() {
            for k in 1..=3 {
                let [ra, rb] = self.link_radii(f, k);
                capsules.push(Tapered { a: Point2::from(fl.joints[k - 1].p), b: Point2::from(fl.joints[k].p), ra, rb });
            }
        }
        capsules
    }
}

/// Whether `p` (inside `palm`) lies within `margin` of its boundary.
fn palm_edge_within(palm: &ConvexPolygon, p: Point2<f64>, margin: f64) -> bool {
    let v = palm.vertices();
    let n = v.len();
    (0..n).any(|k| Capsule { a: v[k], b: v[(k + 1) % n], radius: 0.0 }.segment_distance(p) < margin)
}

/// The row of a local gradient; without the shape columns if `pose_only`.
pub(super) fn row_of(grad: &LocalGrad, map: &[usize; MAX_ROW_NNZ], layout: &StateLayout, pose_only: bool) -> SparseRow {
    let mut row = SparseRow::from_local(grad, map);
    if pose_only {
        let mut kept = 0;
        for k in 0..row.len {
            if !matches!(layout.kind(row.idx[k]), Some(EntryKind::Length | EntryKind::Palm)) {
                row.idx[kept] = row.idx[k];
                row.val[kept] = row.val[k];
                kept += 1;
            }
        }
        row.len = kept;
    }
    row
}

impl Residuals for OutlineResiduals {
    fn linearise_append(&self, model: &HandModel, x: &[f64], out: &mut Vec<ScalarEntry>) -> handfit_core::Result<()> {
        let lin = linearise_hand(model, x)?;
        let layout = model.layout();
        let pose_only = !self.config.shape;
        let outline = self.outline(&lin);
        let extra = self.curvature_variance(model, x, &outline);
        // Each residual's std: its boundary variance plus its point's curvature, inflated for
        // the correlated neighbours as the boundary std is ([`OutlineConfig::residual_std`]).
        let inflation = self.config.residual_std() / self.config.boundary_std_px;
        let b2 = self.config.boundary_std_px * self.config.boundary_std_px;
        let std_of = |i: usize| (b2 + extra[i]).sqrt() * inflation;
        let mut k = 0u32;
        // Model to data.
        for (i, o) in outline.iter().enumerate() {
            let Some((dist, grad)) = self.field.signed_distance(Point2::from(o.p)) else { continue };
            if self.config.one_sided && dist <= 0.0 {
                continue;
            }
            // The nearest boundary must face the model's outline the same way: moving the
            // point outward must move it away from the silhouette.
            if self.config.one_sided && o.normal.dot(&grad) < NORMAL_AGREEMENT * grad.norm() {
                continue;
            }
            let g: LocalGrad = grad.transpose() * o.jac;
            let std = std_of(i);
            if dist.abs() > self.window(&g, &o.map, std) {
                continue;
            }
            out.push(ScalarEntry {
                id: EntryId::Residual(k),
                y: 0.0,
                h: dist,
                std: Some(std),
                row: row_of(&g, &o.map, &layout, pose_only),
            });
            k += 1;
        }
        // Data to model.
        if self.config.data_to_model && !outline.is_empty() {
            let tips = self.config.unexplained_to_tips.then(|| Unexplained::new(self, &lin));
            for (b, b_normal) in self.field.boundary().iter().zip(self.field.boundary_normals()) {
                if self.field.near_frame(*b, 1.0) {
                    continue;
                }
                let Some((i, o, d2)) = outline
                    .iter()
                    .enumerate()
                    .map(|(i, o)| (i, o, (o.p - b.coords).norm_squared()))
                    .min_by(|a, c| a.2.total_cmp(&c.2))
                else {
                    continue;
                };
                let g: LocalGrad = o.normal.transpose() * o.jac;
                let std = std_of(i);
                if d2.sqrt() > self.window(&g, &o.map, std) {
                    // No model point explains it: a fingertip may (`unexplained_to_tips`).
                    if let Some(entry) = tips.as_ref().and_then(|t| t.entry(b.coords, &layout, pose_only)) {
                        out.push(ScalarEntry { id: EntryId::Residual(k), ..entry });
                        k += 1;
                    }
                    continue;
                }
                // The boundary must face the same way as the model's outline there.
                if self.config.one_sided && o.normal.dot(b_normal) < NORMAL_AGREEMENT {
                    continue;
                }
                // A boundary point beyond the end of the model's sampled outline (past the
                // palm's wrist face, past where a side goes hidden) has no counterpart on it:
                // its offset along the outline exceeds the sample spacing.
                let tangent = Vector2::new(-o.normal.y, o.normal.x);
                if self.config.one_sided && tangent.dot(&(b.coords - o.p)).abs() > self.config.spacing_px {
                    continue;
                }
                out.push(ScalarEntry {
                    id: EntryId::Residual(k),
                    y: o.normal.dot(&b.coords),
                    h: o.normal.dot(&o.p),
                    std: Some(std),
                    row: row_of(&g, &o.map, &layout, pose_only),
                });
                k += 1;
            }
        }
        Ok(())
    }
}
