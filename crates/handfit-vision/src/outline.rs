//! The silhouette outline as a measurement: distance residuals in both directions between the
//! model's projected outline and the silhouette's boundary, linearised at every linearisation
//! point of the tracker's (iterated) update ([`Residuals`]).
//!
//! Generative hand trackers measure a silhouette this way (de La Gorce et al. 2011;
//! Tagliasacchi et al. 2015): instead of a few features matched to fingers by discrete
//! choices, every stretch of the outline pulls the model.
//!
//! - **Model to data.** Points sampled along the model's outline (the two sides of every
//!   link's capsule, the fingertip caps, the palm hull's edges) where it is the outline of the
//!   union (not inside another shape of the model): the residual is the silhouette's signed
//!   distance at the point, `h(x) = D(p(x))`, measured `0`. `D` is negative inside, positive
//!   outside, bilinear between pixel centres; its row is `∇D(p)ᵀ ∂p/∂x`.
//! - **Data to model.** Points sampled along the silhouette's boundary: each is matched to
//!   the nearest model outline point (recomputed at every linearisation point, as ICP does),
//!   and the residual is the boundary point's offset along that model point's outward
//!   normal `n`: `h(x) = n·p(x)`, measured `n·b`.
//!
//! Only the model's points are functions of the state; the link radii are measured px for the
//! frame ([`OutlineResiduals::new`]). Where the silhouette is cut by the image frame, or
//! where the forearm joins the palm (the palm box's wrist face), there is no boundary to
//! measure: those samples are left out. A residual beyond [`OutlineConfig::max_distance_px`]
//! has no reliable correspondence and is left out too.
//!
//! **Windows from the prediction** ([`OutlineConfig::predicted_windows`], opt-in): each
//! residual is kept within `k` of its predicted std, `sqrt(σ_r² + g P̄ gᵀ)` with `g` its row
//! and `P̄` the prediction's covariance ([`OutlineResiduals::with_prediction`]), between the
//! fixed gate and [`OutlineConfig::window_cap_px`]. On the foreign set the kept points'
//! predicted std is about 1.4 px, below the residual's own 2.4 px, so the windows seldom
//! pass the gate (`docs/findings/image-path.md`, "The outline's windows from the
//! prediction").
//!
//! **Unexplained silhouette** ([`OutlineConfig::unexplained_to_tips`], opt-in). A boundary
//! point beyond its window from every model point, outside the model and past a knuckle line
//! (along the wrist-to-knuckles axis) is silhouette no part of the model explains: a finger
//! the model holds folded inside the silhouette, or locked onto a neighbour's protrusion,
//! leaves one, and the two directions above are silent there (model to data sees only the
//! model's outline outside the silhouette; data to model drops it as beyond the gate). At
//! the true state of the foreign set such points are almost absent; at the tracks they are
//! 2 % (two fingers) and 5 % (five) of the boundary. Each is matched to the fingertip cap of
//! the finger whose knuckle is nearest: the residual `u·(tip + r u)` measured `u·b`, `u` the
//! direction from the tip to the point, with a robust std that grows with the residual
//! beyond `k σ_r` (a far match pulls no harder than a near one).
//!
//! **Noise.** Each residual's std is the boundary's position std
//! ([`OutlineConfig::boundary_std_px`]) inflated for the correlation of neighbouring samples:
//! the shape mismatch between the model's capsules and a real outline (tapering, rounded
//! palms) is the same for samples closer than [`OutlineConfig::correlation_px`], so `L / Δ`
//! samples spaced `Δ` apart carry about one sample's information: each variance is multiplied
//! by `max(1, L / Δ)`. The two directions measure the same boundary where model and data
//! agree, so each carries twice the variance (together they count once).

use handfit_core::geometry::HandGeometry;
use handfit_core::layout::{EntryKind, StateLayout};
use handfit_core::measurement::{
    linearise_hand, LinearisedHand, LinearisedPoint, LocalGrad, LocalJac, Residuals, ScalarEntry, SparseRow,
    MAX_ROW_NNZ,
};
use handfit_core::model::HandModel;
use handfit_core::observation::EntryId;
use std::sync::Arc;

use nalgebra::{DMatrix, DVector, Point2, Vector2};
use statrs::distribution::{ChiSquared, ContinuousCDF};

use crate::error::{Result, VisionError};
use crate::mask::Mask;
use crate::render::{Capsule, ConvexPolygon};

/// The least cosine between a model outline point's outward normal and the silhouette's
/// outward normal (the signed distance's gradient) for the two to be one boundary: cos 60°.
/// Samples 4 px apart on a cap of a 4 px radius turn by about 57°, so a boundary within the
/// same limb's sampling agrees; the far side of a finger, or a neighbour's edge met across a
/// gap, faces the opposite way.
pub const NORMAL_AGREEMENT: f64 = 0.5;

/// Which entries of the feature record enter the update beside the outline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecordUse {
    /// The whole record (default).
    #[default]
    All,
    /// The wrist and the fingertips only (the features the paper finds reliably: the
    /// silhouette's convex ends and the wrist).
    WristAndTips,
    /// The outline alone.
    None,
}

/// Settings of the outline measurement ([`OutlineResiduals`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutlineConfig {
    /// Spacing of the samples along the model's outline and along the silhouette's boundary
    /// (px, default 4: a finger a dozen px wide gets several samples across its cap).
    pub spacing_px: f64,
    /// Std of a boundary position (px, default 1: the pixel grid's 1/√12 px and about a
    /// pixel of a real edge's irregularity).
    pub boundary_std_px: f64,
    /// Length along the outline over which the model's shape mismatch is shared (px,
    /// default 12, about a finger's width: a capsule's side differs from a tapering
    /// finger's by one smooth offset over such a stretch).
    pub correlation_px: f64,
    /// Residuals larger than this (px) are left out (default 10): beyond it the nearest
    /// boundary is seldom the same limb's, and the distance's linearisation has no basin.
    /// With [`predicted_windows`](Self::predicted_windows) it is the windows' floor.
    pub max_distance_px: f64,
    /// Include the data-to-model direction (default true).
    pub data_to_model: bool,
    /// The feature record's entries used beside the outline.
    pub record: RecordUse,
    /// Model-to-data residuals only where the model's outline lies outside the silhouette,
    /// and data-to-model residuals only where the boundary point faces the model's outline
    /// (default true). Where the model's outline lies inside the silhouette, the data's
    /// boundary there may be merged with a neighbouring finger's or hidden, and the signed
    /// distance measures the wrong edge; the data-to-model direction measures that case.
    pub one_sided: bool,
    /// Let the outline inform the shape (link lengths, palm size) as well as the pose
    /// (default true). With `false` each row keeps only its pose columns: the outline
    /// tracks the pose given the shape, and the shape is learnt from the record alone (the
    /// model's capsules and box differ from a real hand's outline by a mismatch that does
    /// not average out over frames).
    pub shape: bool,
    /// Measure each link's radius at both its ends from the silhouette across the predicted
    /// link ([`measure_radii`]): the outline's fingers then taper as the silhouette's do.
    /// With `false` (default) every link has the rough stage's calibrated width, one scale
    /// for the whole hand, and a tapering finger's cap lies beyond its tip by the taper.
    pub measured_radii: bool,
    /// Add to each residual's variance the second-order change of its model point over ±1σ
    /// of the prediction's finger angles (default false; [`OutlineResiduals::with_curvature`]).
    /// Near a fold a link's outline moves with its length to first order and hardly with its
    /// flexion, so the linearised update takes a length change for what a flexion does; the
    /// added variance is what that first-order model leaves out.
    pub curvature: bool,
    /// Size each residual's window from the prediction (default false;
    /// [`OutlineResiduals::with_prediction`]): a residual is kept while
    /// `|r| ≤ k · sqrt(σ_r² + g P̄ gᵀ)`, `g` its row and `P̄` the prediction's covariance, `k`
    /// the square root of the χ²₁ quantile of [`window_probability`](Self::window_probability),
    /// never below [`max_distance_px`](Self::max_distance_px) (where the prediction is tight
    /// the fixed gate's reason still holds) nor beyond
    /// [`window_cap_px`](Self::window_cap_px). Without a prediction the fixed gate.
    pub predicted_windows: bool,
    /// The probability of the χ²₁ window ([`predicted_windows`](Self::predicted_windows);
    /// default 0.997: `k` ≈ 2.97, three std).
    pub window_probability: f64,
    /// The largest window (px, default 20; [`predicted_windows`](Self::predicted_windows)):
    /// half the distance between two neighbouring fingers' knuckles of the two-finger
    /// model at the project's image scale (half of a 80 px palm's width). Beyond it a
    /// nearest-point match may be the neighbour's, and the linearisation has no basin.
    pub window_cap_px: f64,
    /// Silhouette the model leaves unexplained pulls the fingertips (default false): a
    /// boundary point beyond its window from every model outline point, outside the model,
    /// and past the knuckle line, is matched to the fingertip cap of the finger whose
    /// knuckle is nearest ([`OutlineResiduals`]'s module docs, "Unexplained silhouette").
    pub unexplained_to_tips: bool,
}

impl Default for OutlineConfig {
    fn default() -> Self {
        Self {
            spacing_px: 4.0,
            boundary_std_px: 1.0,
            correlation_px: 12.0,
            max_distance_px: 10.0,
            data_to_model: true,
            record: RecordUse::All,
            one_sided: true,
            shape: true,
            measured_radii: false,
            curvature: false,
            predicted_windows: false,
            window_probability: 0.997,
            window_cap_px: 20.0,
            unexplained_to_tips: false,
        }
    }
}

impl OutlineConfig {
    /// Checks the documented ranges.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let positive = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(VisionError::InvalidConfig {
                    field,
                    value: handfit_core::error::format_number(v),
                    reason: "must be finite and > 0",
                })
            }
        };
        positive("observe.outline.spacing_px", self.spacing_px)?;
        positive("observe.outline.boundary_std_px", self.boundary_std_px)?;
        positive("observe.outline.correlation_px", self.correlation_px)?;
        positive("observe.outline.max_distance_px", self.max_distance_px)?;
        positive("observe.outline.window_cap_px", self.window_cap_px)?;
        if !(self.window_probability > 0.0 && self.window_probability < 1.0) {
            return Err(VisionError::InvalidConfig {
                field: "observe.outline.window_probability",
                value: handfit_core::error::format_number(self.window_probability),
                reason: "must be in (0, 1)",
            });
        }
        if self.predicted_windows && self.window_cap_px < self.max_distance_px {
            return Err(VisionError::InvalidConfig {
                field: "observe.outline.window_cap_px",
                value: handfit_core::error::format_number(self.window_cap_px),
                reason: "must be at least max_distance_px (the windows' floor) with predicted_windows",
            });
        }
        if self.spacing_px < 0.5 {
            return Err(VisionError::InvalidConfig {
                field: "observe.outline.spacing_px",
                value: handfit_core::error::format_number(self.spacing_px),
                reason: "must be at least 0.5 (half a pixel; finer samples repeat the same pixels)",
            });
        }
        Ok(())
    }

    /// How far from the boundary the silhouette's distance field must find distances (px):
    /// the largest window, [`window_cap_px`](Self::window_cap_px) with
    /// [`predicted_windows`](Self::predicted_windows), else
    /// [`max_distance_px`](Self::max_distance_px).
    pub fn field_reach_px(&self) -> f64 {
        if self.predicted_windows {
            self.window_cap_px.max(self.max_distance_px)
        } else {
            self.max_distance_px
        }
    }

    /// Each residual's std: the boundary std inflated for correlated neighbours and for the
    /// two directions measuring the same boundary (see the module docs).
    pub fn residual_std(&self) -> f64 {
        let correlated = (self.correlation_px / self.spacing_px).max(1.0);
        let directions = if self.data_to_model { 2.0 } else { 1.0 };
        self.boundary_std_px * (correlated * directions).sqrt()
    }
}

/// The silhouette's boundary as unit pixel edges in a spatial grid, for exact signed
/// distances (px; negative inside), and points sampled along it: what [`OutlineResiduals`]
/// measures against.
///
/// Hand-written rather than imageproc's `euclidean_squared_distance_transform`: the
/// residuals need the distance only within [`OutlineConfig::max_distance_px`] of the
/// boundary and only at a few hundred points. With the two whole-frame transforms (inside
/// and outside) building the field took 4.4 ms per 320 × 240 frame, against 0.36 ms for
/// this grid of pixel edges; linearising the residuals takes 0.35 ms with it (0.14 ms with
/// the transforms' lookups): `cargo run --release --example outline_cost`, on the 2-vCPU
/// AMD EPYC under a load of 4–5. The distance to the pixel edges is also exact where the
/// transform's pixel centres are half a pixel off the boundary.
#[derive(Debug, Clone)]
pub struct SilhouetteField {
    width: u32,
    height: u32,
    /// Foreground per pixel, row-major.
    inside: Vec<bool>,
    /// Boundary edges: midpoint and direction (unit, along u or v), with the outward normal.
    edges: Vec<BoundaryEdge>,
    /// The edges by grid cell ([`GRID_CELL_PX`]): cell k holds `order[start[k]..start[k + 1]]`.
    start: Vec<u32>,
    order: Vec<u32>,
    cells_u: usize,
    cells_v: usize,
    reach: f64,
    boundary: Vec<Point2<f64>>,
    /// The outward normal of each boundary point's pixel edge.
    boundary_normals: Vec<Vector2<f64>>,
}

/// One unit pixel edge between a foreground pixel and a background 4-neighbour.
#[derive(Debug, Clone, Copy)]
struct BoundaryEdge {
    mid: Point2<f64>,
    /// Outward normal (from the foreground pixel to the background one).
    normal: Vector2<f64>,
}

/// Side of the grid cells that index the boundary edges (px): about the sample spacing's
/// double, so a search within the 10 px default reach visits 3 × 3 to 4 × 4 cells.
const GRID_CELL_PX: f64 = 8.0;

impl SilhouetteField {
    /// The field of `mask`, with boundary points about `spacing_px` apart; distances are
    /// found within `reach_px` of the boundary ([`signed_distance`](Self::signed_distance)
    /// is `None` farther away).
    ///
    /// The boundary is made of the unit edges between a foreground pixel and a background
    /// 4-neighbour; where the silhouette meets the image frame there is no boundary.
    pub fn from_mask(mask: &Mask, spacing_px: f64, reach_px: f64) -> Self {
        let (w, h) = (mask.width(), mask.height());
        let mut inside = Vec::with_capacity(w as usize * h as usize);
        for j in 0..h as i32 {
            for i in 0..w as i32 {
                inside.push(mask.get(i, j));
            }
        }
        let mut edges = Vec::new();
        for j in 0..h as i32 {
            for i in 0..w as i32 {
                if !mask.get(i, j) {
                    continue;
                }
                for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                    let (ni, nj) = (i + di, j + dj);
                    let outside = ni < 0 || nj < 0 || ni >= w as i32 || nj >= h as i32;
                    if outside || mask.get(ni, nj) {
                        continue;
                    }
                    let normal = Vector2::new(f64::from(di), f64::from(dj));
                    let mid = Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5) + 0.5 * normal;
                    edges.push(BoundaryEdge { mid, normal });
                }
            }
        }
        // Boundary samples: the first edge midpoint found per cell `spacing` wide.
        let cell = spacing_px.max(0.5);
        let (sw, sh) = ((f64::from(w) / cell).ceil() as usize + 1, (f64::from(h) / cell).ceil() as usize + 1);
        let mut taken = vec![false; sw * sh];
        let (mut boundary, mut boundary_normals) = (Vec::new(), Vec::new());
        for e in &edges {
            let c = (e.mid.y / cell) as usize * sw + (e.mid.x / cell) as usize;
            if !taken[c] {
                taken[c] = true;
                boundary.push(e.mid);
                boundary_normals.push(e.normal);
            }
        }
        // The edges by grid cell (counting sort).
        let cells_u = (f64::from(w) / GRID_CELL_PX).ceil() as usize + 1;
        let cells_v = (f64::from(h) / GRID_CELL_PX).ceil() as usize + 1;
        let cell_of = |p: Point2<f64>| (p.y / GRID_CELL_PX) as usize * cells_u + (p.x / GRID_CELL_PX) as usize;
        let mut start = vec![0u32; cells_u * cells_v + 1];
        for e in &edges {
            start[cell_of(e.mid) + 1] += 1;
        }
        for k in 1..start.len() {
            start[k] += start[k - 1];
        }
        let mut fill = start.clone();
        let mut order = vec![0u32; edges.len()];
        for (n, e) in edges.iter().enumerate() {
            let c = cell_of(e.mid);
            order[fill[c] as usize] = n as u32;
            fill[c] += 1;
        }
        let reach = if reach_px.is_finite() { reach_px.max(0.0) } else { f64::from(w.max(h)) };
        Self { width: w, height: h, inside, edges, start, order, cells_u, cells_v, reach, boundary, boundary_normals }
    }

    /// The signed distance from image point `p` to the nearest boundary edge (negative
    /// inside the silhouette) and its gradient (unit: away from the nearest boundary point,
    /// outward on the boundary itself); `None` outside the image or beyond the reach.
    pub fn signed_distance(&self, p: Point2<f64>) -> Option<(f64, Vector2<f64>)> {
        if !(p.x >= 0.0 && p.y >= 0.0 && p.x < f64::from(self.width) && p.y < f64::from(self.height)) {
            return None;
        }
        let r = self.reach + 0.5;
        let lo_u = ((p.x - r) / GRID_CELL_PX).floor().max(0.0) as usize;
        let lo_v = ((p.y - r) / GRID_CELL_PX).floor().max(0.0) as usize;
        let hi_u = (((p.x + r) / GRID_CELL_PX).floor() as usize).min(self.cells_u - 1);
        let hi_v = (((p.y + r) / GRID_CELL_PX).floor() as usize).min(self.cells_v - 1);
        let mut best: Option<(f64, Vector2<f64>, Vector2<f64>)> = None;
        for cv in lo_v..=hi_v {
            for cu in lo_u..=hi_u {
                let k = cv * self.cells_u + cu;
                for &n in &self.order[self.start[k] as usize..self.start[k + 1] as usize] {
                    let e = &self.edges[n as usize];
                    // The edge runs ±0.5 px along the tangent from its midpoint.
                    let t = Vector2::new(-e.normal.y, e.normal.x);
                    let d = p - e.mid;
                    let along = d.dot(&t).clamp(-0.5, 0.5);
                    let offset = d - t * along;
                    let dist2 = offset.norm_squared();
                    if best.as_ref().is_none_or(|b| dist2 < b.0) {
                        best = Some((dist2, offset, e.normal));
                    }
                }
            }
        }
        let (dist2, offset, normal) = best?;
        let dist = dist2.sqrt();
        if dist > self.reach {
            return None;
        }
        let inside = self.inside[p.y as usize * self.width as usize + p.x as usize];
        let sign = if inside { -1.0 } else { 1.0 };
        let grad = if dist > 1e-9 { offset * (sign / dist) } else { normal };
        Some((sign * dist, grad))
    }

    /// The boundary points.
    pub fn boundary(&self) -> &[Point2<f64>] {
        &self.boundary
    }

    /// The outward normal at each boundary point (that of its pixel edge: the signed
    /// distance's gradient there).
    pub fn boundary_normals(&self) -> &[Vector2<f64>] {
        &self.boundary_normals
    }

    /// Whether image point `p` lies in a foreground pixel (false outside the image).
    pub fn is_inside(&self, p: Point2<f64>) -> bool {
        p.x >= 0.0
            && p.y >= 0.0
            && p.x < f64::from(self.width)
            && p.y < f64::from(self.height)
            && self.inside[p.y as usize * self.width as usize + p.x as usize]
    }

    /// Whether `p` lies within `margin` px of the image frame (or beyond it).
    fn near_frame(&self, p: Point2<f64>, margin: f64) -> bool {
        p.x < margin || p.y < margin || p.x > f64::from(self.width) - margin || p.y > f64::from(self.height) - margin
    }
}

/// A point of the model's outline: position, Jacobian in a local column block, outward
/// normal.
#[derive(Debug, Clone, Copy)]
struct OutlinePoint {
    p: Vector2<f64>,
    jac: LocalJac,
    map: [usize; MAX_ROW_NNZ],
    normal: Vector2<f64>,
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

/// The radii of one link at its two ends (px): `[at joint k − 1, at joint k]`.
pub type LinkRadii = [f64; 2];

/// The outline measurement of one frame: a [`SilhouetteField`] and the link radii (px) the
/// model's capsules have in it.
#[derive(Debug, Clone)]
pub struct OutlineResiduals {
    field: Arc<SilhouetteField>,
    /// `radii[f][k − 1]`: link k of finger f at its two ends.
    radii: Vec<[LinkRadii; 3]>,
    config: OutlineConfig,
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
struct Prediction {
    /// The prediction's covariance `P̄` (the full state's).
    cov: DMatrix<f64>,
    /// The window's multiple of the residual's predicted std: `sqrt(χ²₁⁻¹(p))`.
    k: f64,
}

impl Prediction {
    /// The predicted variance `g P̄ gᵀ` of a residual whose local row is `g` in the columns
    /// `map` (px²).
    fn variance(&self, g: &LocalGrad, map: &[usize; MAX_ROW_NNZ]) -> f64 {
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
    /// radius at its proximal and its distal end (px, e.g. from [`measure_radii`]); between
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
    fn window_k(&self) -> f64 {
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
        let lin = linearise_hand(model, x)
            .map_err(|source| VisionError::Core { context: "outline: the state does not fit the model", source })?;
        Ok(model.fingers.iter().map(|f| [0, 1, 2].map(|k| 0.5 * lin.scale * f.widths[k] * width_scale)).collect())
    }

    fn link_radii(&self, f: usize, k: usize) -> LinkRadii {
        self.radii.get(f).map_or([0.0, 0.0], |r| r[k - 1])
    }

    /// The model's outline points at the linearised hand `lin`, visible ones only.
    fn outline(&self, lin: &LinearisedHand) -> Vec<OutlinePoint> {
        let mut points = self.outline_all(lin);
        self.retain_visible(lin, &mut points);
        points
    }

    /// Every outline point of every shape, visible or not.
    fn outline_all(&self, lin: &LinearisedHand) -> Vec<OutlinePoint> {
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
    fn capsules(&self, lin: &LinearisedHand) -> Vec<Tapered> {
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

/// How well state `x`'s model outline fits the silhouette of `field` (px²): the mean of the
/// squared distances, model to silhouette (every visible outline point) and silhouette to
/// model (every boundary point), without the one-sided selection and each truncated at
/// `gate` px. The link radii are measured from the silhouette across the state's links
/// ([`measure_radii`], calibrated at `width_scale`). Zero where model and silhouette agree;
/// a lost limb adds up to `gate²` per point it leaves unexplained. `None` where no point
/// could be measured. A model point farther from the silhouette than `field` reaches
/// ([`SilhouetteField::from_mask`]) is left out, so the field should reach well beyond
/// `gate`.
///
/// # Errors
/// [`VisionError::Core`] if `x` does not fit the model.
pub fn outline_fit(
    model: &HandModel,
    field: &Arc<SilhouetteField>,
    x: &[f64],
    width_scale: f64,
    gate: f64,
) -> Result<Option<f64>> {
    let config = OutlineConfig { one_sided: false, max_distance_px: f64::INFINITY, ..OutlineConfig::default() };
    let calibrated = OutlineResiduals::radii_of(model, x, width_scale)?;
    let radii = measure_radii(model, x, field, &calibrated)?;
    let res = OutlineResiduals::tapered(Arc::clone(field), radii, config);
    let mut out: Vec<ScalarEntry> = Vec::new();
    res.linearise_append(model, x, &mut out)
        .map_err(|source| VisionError::Core { context: "outline fit: the state does not fit the model", source })?;
    if out.is_empty() {
        return Ok(None);
    }
    let sum: f64 = out.iter().map(|e| (e.y - e.h).abs().min(gate).powi(2)).sum();
    Ok(Some(sum / out.len() as f64))
}

/// How far beyond its gate [`outline_fit`]'s field should find distances, as a multiple of
/// the gate: a model point farther from the silhouette than the field reaches is left out of
/// the fit rather than counted at the gate, so the field must reach past where a lost limb's
/// points lie (a finger's length beyond the silhouette, about three gates of 10 px on a
/// 320 × 240 hand).
pub const OUTLINE_FIT_REACH: f64 = 3.0;

/// [`outline_fit`] of state `x` on `mask`, its field built here (reaching
/// [`OUTLINE_FIT_REACH`] gates): for one state; several states of one frame share one
/// field with [`outline_fit`].
///
/// # Errors
/// As [`outline_fit`].
pub fn outline_fit_on_mask(
    model: &HandModel,
    mask: &Mask,
    x: &[f64],
    width_scale: f64,
    gate: f64,
) -> Result<Option<f64>> {
    let field =
        Arc::new(SilhouetteField::from_mask(mask, OutlineConfig::default().spacing_px, OUTLINE_FIT_REACH * gate));
    outline_fit(model, &field, x, width_scale, gate)
}

/// A link's tapered capsule: the union of the discs whose radius runs linearly from `ra`
/// at `a` to `rb` at `b` along the segment.
#[derive(Debug, Clone, Copy)]
struct Tapered {
    a: Point2<f64>,
    b: Point2<f64>,
    ra: f64,
    rb: f64,
}

impl Tapered {
    /// About the signed distance of `p` from the capsule's outline (negative inside): the
    /// distance to the nearest point of the segment less the radius there.
    fn signed_distance(&self, p: Point2<f64>) -> f64 {
        let ab = self.b - self.a;
        let l2 = ab.norm_squared();
        let t = if l2 > 0.0 { ((p - self.a).dot(&ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
        (p - (self.a + ab * t)).norm() - (self.ra + (self.rb - self.ra) * t)
    }
}

/// Where along a link its width is measured ([`measure_radii`]), as fractions of its
/// length: away from the joints, where the neighbouring links' caps and the palm overlap it.
pub const WIDTH_STATIONS: [f64; 5] = [0.2, 0.35, 0.5, 0.65, 0.8];

/// How far a measured radius may lie from the calibrated one, as a factor either way: a
/// finger's width differs from the hand's calibrated width by less than a factor of two,
/// so a boundary farther out belongs to a merged neighbour or another limb.
pub const WIDTH_FACTOR: f64 = 2.0;

/// Step of the walk across a link to the silhouette's boundary (px): a quarter pixel, so
/// the walk's own error is below the pixel grid's.
pub const WIDTH_STEP_PX: f64 = 0.25;

/// Each link's radius at both its ends, measured from the silhouette across the links of
/// state `x` (the frame's best pose, e.g. the rough stage's): at [`WIDTH_STATIONS`] along
/// each link, half the silhouette's width across it, walking from the link's axis to the
/// boundary on both sides (the sum of the two distances does not depend on where across the
/// finger the axis lies), then a straight line fitted along the link through those
/// half-widths.
///
/// A station is left out where its axis point is not in the silhouette or lies in another
/// link or the palm, or where either walk ends beyond [`WIDTH_FACTOR`] times the calibrated
/// radius `calibrated[f][k − 1]` or inside another link (the boundary there is not this
/// link's). A link with fewer than three stations takes their mean; every end is held
/// within [`WIDTH_FACTOR`] of the calibrated radius. A link with none (merged with its
/// neighbour, hidden, folded) takes its calibrated radius scaled as its finger's measured
/// links are on average, or, with none measured on the finger, as the hand's are.
///
/// # Errors
/// [`VisionError::Core`] if `x` does not fit the model.
pub fn measure_radii(
    model: &HandModel,
    x: &[f64],
    field: &SilhouetteField,
    calibrated: &[[f64; 3]],
) -> Result<Vec<[LinkRadii; 3]>> {
    let lin = linearise_hand(model, x)
        .map_err(|source| VisionError::Core { context: "outline: the state does not fit the model", source })?;
    let palm = ConvexPolygon::hull(&lin.palm_corners.map(|c| Point2::from(c.p)));
    let mut links = Vec::new();
    for (f, fl) in lin.fingers.iter().enumerate() {
        for k in 1..=3 {
            let r = calibrated.get(f).map_or(0.0, |r| r[k - 1]);
            links.push(Tapered { a: Point2::from(fl.joints[k - 1].p), b: Point2::from(fl.joints[k].p), ra: r, rb: r });
        }
    }
    // Per link: the measured radii at its two ends, where any station was measured.
    let mut measured: Vec<Option<LinkRadii>> = Vec::with_capacity(links.len());
    for (me, link) in links.iter().enumerate() {
        let r0 = link.ra;
        let z = link.b - link.a;
        let len = z.norm();
        if !(len > 1e-6 && r0 > 0.0) {
            measured.push(None);
            continue;
        }
        let n = Vector2::new(-z.y, z.x) / len;
        let in_other = |p: Point2<f64>| links.iter().enumerate().any(|(c, l)| c != me && l.signed_distance(p) < 0.0);
        let reach = WIDTH_FACTOR * r0;
        let steps = (reach / WIDTH_STEP_PX).ceil() as usize;
        let mut samples: Vec<(f64, f64)> = Vec::with_capacity(WIDTH_STATIONS.len());
        for &t in &WIDTH_STATIONS {
            let c = link.a + z * t;
            if !field.is_inside(c) || in_other(c) || palm.contains(c) {
                continue;
            }
            // The distance to the first background point, half a step back; none where the
            // walk ends beyond the reach or the boundary lies against another link.
            let walk = |dir: Vector2<f64>| -> Option<f64> {
                let d = (1..=steps).map(|m| m as f64 * WIDTH_STEP_PX).find(|&d| !field.is_inside(c + dir * d))?;
                let d = d - 0.5 * WIDTH_STEP_PX;
                (!in_other(c + dir * (d + 1.0))).then_some(d)
            };
            if let (Some(dp), Some(dm)) = (walk(n), walk(-n)) {
                samples.push((t, 0.5 * (dp + dm)));
            }
        }
        let clamp = |v: f64| v.clamp(r0 / WIDTH_FACTOR, r0 * WIDTH_FACTOR);
        measured.push(match samples.len() {
            0 => None,
            1 | 2 => {
                let m = samples.iter().map(|s| s.1).sum::<f64>() / samples.len() as f64;
                Some([clamp(m), clamp(m)])
            }
            cnt => {
                let cnt = cnt as f64;
                let tm = samples.iter().map(|s| s.0).sum::<f64>() / cnt;
                let rm = samples.iter().map(|s| s.1).sum::<f64>() / cnt;
                let stt = samples.iter().map(|s| (s.0 - tm).powi(2)).sum::<f64>();
                let slope = samples.iter().map(|s| (s.0 - tm) * (s.1 - rm)).sum::<f64>() / stt;
                Some([clamp(rm - slope * tm), clamp(rm + slope * (1.0 - tm))])
            }
        });
    }
    // A link without a measurement keeps its calibrated radius scaled by the ratio of
    // measured to calibrated radius of its finger's measured links, or else of the hand's.
    let ratio = |range: std::ops::Range<usize>| -> Option<f64> {
        let r: Vec<f64> = range
            .filter_map(|c| measured[c].map(|m| 0.5 * (m[0] + m[1]) / links[c].ra))
            .filter(|r| r.is_finite())
            .collect();
        (!r.is_empty()).then(|| r.iter().sum::<f64>() / r.len() as f64)
    };
    let hand = ratio(0..links.len()).unwrap_or(1.0);
    let mut out = Vec::with_capacity(lin.fingers.len());
    for f in 0..lin.fingers.len() {
        let finger = ratio(3 * f..3 * f + 3).unwrap_or(hand);
        out.push([0, 1, 2].map(|k| {
            let c = 3 * f + k;
            measured[c].unwrap_or([links[c].ra * finger, links[c].rb * finger])
        }));
    }
    Ok(out)
}

/// The row of a local gradient; without the shape columns if `pose_only`.
fn row_of(grad: &LocalGrad, map: &[usize; MAX_ROW_NNZ], layout: &StateLayout, pose_only: bool) -> SparseRow {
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

/// The fingertips that silhouette left unexplained is matched to
/// ([`OutlineConfig::unexplained_to_tips`]), at one linearisation point.
struct Unexplained {
    /// The model's shapes, to leave out boundary points inside the model.
    capsules: Vec<Tapered>,
    palm: ConvexPolygon,
    /// The wrist and the unit direction from it to the knuckles' centre.
    wrist: Vector2<f64>,
    axis: Vector2<f64>,
    /// Per finger: knuckle, fingertip (with its Jacobian and column map), the tip's radius.
    fingers: Vec<TipOf>,
    /// The std of a residual at its least (px) and the largest normalised residual `c` a
    /// residual reaches (its std grows as `|r| / c` beyond `c σ`).
    std: f64,
    c: f64,
}

/// One finger's knuckle and fingertip ([`Unexplained`]).
struct TipOf {
    knuckle: Vector2<f64>,
    tip: LinearisedPoint,
    map: [usize; MAX_ROW_NNZ],
    radius: f64,
}

impl Unexplained {
    fn new(res: &OutlineResiduals, lin: &LinearisedHand) -> Self {
        let fingers: Vec<TipOf> = lin
            .fingers
            .iter()
            .enumerate()
            .map(|(f, fl)| TipOf {
                knuckle: fl.joints[0].p,
                tip: fl.joints[3],
                map: fl.map,
                radius: res.link_radii(f, 3)[1],
            })
            .collect();
        let wrist = lin.wrist.p;
        let centre = fingers.iter().fold(Vector2::zeros(), |acc, t| acc + t.knuckle) / fingers.len().max(1) as f64;
        let axis = (centre - wrist).try_normalize(1e-9).unwrap_or(Vector2::new(1.0, 0.0));
        Self {
            capsules: res.capsules(lin),
            palm: ConvexPolygon::hull(&lin.palm_corners.map(|c| Point2::from(c.p))),
            wrist,
            axis,
            fingers,
            std: res.config.residual_std(),
            c: res.window_k(),
        }
    }

    /// The residual that matches boundary point `b` (no model outline point within its
    /// window) to a fingertip's cap, or `None` where `b` lies inside the model or on the
    /// palm's side of every knuckle line. The finger: the one whose knuckle is nearest among
    /// those `b` lies beyond (along the wrist-to-knuckles axis). The residual: the point of
    /// its tip's cap that faces `b`, `h = u·(tip + r u)`, measured `u·b`, `u` the unit
    /// direction from the tip to `b` (held for the linearisation point, as a nearest-point
    /// match is).
    fn entry(&self, b: Vector2<f64>, layout: &StateLayout, pose_only: bool) -> Option<ScalarEntry> {
        let p = Point2::from(b);
        if self.palm.contains(p) || self.capsules.iter().any(|c| c.signed_distance(p) < 0.0) {
            return None;
        }
        let along = (b - self.wrist).dot(&self.axis);
        let t = self
            .fingers
            .iter()
            .filter(|t| along > (t.knuckle - self.wrist).dot(&self.axis))
            .min_by(|a, c| (a.knuckle - b).norm_squared().total_cmp(&(c.knuckle - b).norm_squared()))?;
        let u = (b - t.tip.p).try_normalize(1e-9)?;
        let h = u.dot(&t.tip.p) + t.radius;
        let y = u.dot(&b);
        // Robust: a residual beyond `c σ` counts as `c σ` would (its std grows with it), so a
        // far, possibly wrong match pulls no harder than a near one.
        let std = self.std.max((y - h).abs() / self.c);
        let g: LocalGrad = u.transpose() * t.tip.jac;
        Some(ScalarEntry { id: EntryId::Residual(0), y, h, std: Some(std), row: row_of(&g, &t.map, layout, pose_only) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::{render_silhouette_with, RenderConfig};
    use crate::synthetic::upright_motion;
    use handfit_core::sim::{SimConfig, Simulator};

    /// True states of simulated motions of `model` fitted to 320 × 240.
    fn states(model: &HandModel, seed: u64, frames: &[usize]) -> Vec<Vec<f64>> {
        let cons = model.default_constraints().expect("constraints");
        let l = model.layout();
        let mid = |i: usize, fallback: f64| {
            let (lo, hi) = cons.entry_bounds(i);
            if lo.is_finite() && hi.is_finite() {
                0.5 * (lo + hi)
            } else {
                fallback
            }
        };
        let mut shape = Vec::new();
        for f in 0..l.fingers() {
            for k in 1..=3 {
                shape.push(mid(l.r(f, k), 40.0));
            }
        }
        shape.extend([mid(l.palm_w(), 80.0), mid(l.palm_h(), 90.0), mid(l.palm_d(), 20.0)]);
        let motion = upright_motion(320, 240, model, &shape, 10.0);
        let sim =
            Simulator::new(model, &cons, &shape, SimConfig { seed, motion, ..SimConfig::default() }).expect("sim");
        frames.iter().map(|&k| sim.truth_at(k).as_slice().to_vec()).collect()
    }

    fn entries(model: &HandModel, x: &[f64], field: &Arc<SilhouetteField>, config: OutlineConfig) -> Vec<ScalarEntry> {
        let radii = OutlineResiduals::radii_of(model, x, 1.0).expect("radii");
        let res = OutlineResiduals::new(Arc::clone(field), radii, config);
        let mut out = Vec::new();
        res.linearise_append(model, x, &mut out).expect("linearise");
        out
    }

    /// A silhouette of state `x` drawn with tapering links (`radii[f][k − 1]` at the link's
    /// two ends) and the palm box's hull.
    fn tapered_mask(model: &HandModel, x: &[f64], radii: &[[LinkRadii; 3]]) -> Mask {
        let lin = linearise_hand(model, x).expect("lin");
        let palm = ConvexPolygon::hull(&lin.palm_corners.map(|c| Point2::from(c.p)));
        let links: Vec<Tapered> = lin
            .fingers
            .iter()
            .zip(radii)
            .flat_map(|(fl, r)| {
                (1..=3).map(move |k| Tapered {
                    a: Point2::from(fl.joints[k - 1].p),
                    b: Point2::from(fl.joints[k].p),
                    ra: r[k - 1][0],
                    rb: r[k - 1][1],
                })
            })
            .collect();
        let mut mask = Mask::new(320, 240);
        for j in 0..240u32 {
            for i in 0..320u32 {
                let p = Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
                if palm.contains(p) || links.iter().any(|l| l.signed_distance(p) <= 0.0) {
                    mask.set(i, j, true);
                }
            }
        }
        mask
    }

    /// A taper like a real finger's: the radius falls to 0.6 of the knuckle's at the tip.
    fn tapering(calibrated: &[[f64; 3]]) -> Vec<[LinkRadii; 3]> {
        let at = [1.0, 0.88, 0.75, 0.6];
        calibrated.iter().map(|r| [0, 1, 2].map(|k| [r[0] * at[k], r[0] * at[k + 1]])).collect()
    }

    #[test]
    fn measured_radii_follow_a_tapering_finger() {
        // The calibration is 30 % wide; the measurement must find the drawn taper anyway.
        let (mut errors, mut calibration_errors) = (Vec::new(), Vec::new());
        for model in [HandModel::two_finger(), HandModel::five_finger()] {
            for x in states(&model, 7, &[0, 9, 21, 33, 47, 58]) {
                let truth = tapering(&OutlineResiduals::radii_of(&model, &x, 1.0).expect("radii"));
                let mask = tapered_mask(&model, &x, &truth);
                let field = SilhouetteField::from_mask(&mask, 4.0, 10.0);
                let wide = OutlineResiduals::radii_of(&model, &x, 1.3).expect("radii");
                let measured = measure_radii(&model, &x, &field, &wide).expect("measure");
                for ((m, t), w) in measured.iter().zip(&truth).zip(&wide) {
                    for k in 0..3 {
                        for end in 0..2 {
                            errors.push((m[k][end] - t[k][end]).abs());
                            calibration_errors.push((w[k] - t[k][end]).abs());
                        }
                    }
                }
            }
        }
        let median = |v: &[f64]| handfit_core::stats::median(v).expect("links measured");
        let (e, c) = (median(&errors), median(&calibration_errors));
        let within = errors.iter().filter(|e| **e <= 1.0).count() as f64 / errors.len() as f64;
        assert!(e < 0.5 && within > 0.8, "median error {e:.2} px, {within:.2} within 1 px (calibration {c:.2} px)");
        assert!(c > 2.0 * e, "the calibration alone is off by {c:.2} px, the measurement by {e:.2}");
    }

    #[test]
    fn a_tapered_outline_fits_a_tapering_silhouette() {
        // The 90th percentile of |residual| at the true state, with the drawn taper and with
        // one radius per link (the knuckle's), over both models and several poses.
        let (mut tapered, mut constant) = (Vec::new(), Vec::new());
        for model in [HandModel::two_finger(), HandModel::five_finger()] {
            for x in states(&model, 2, &[3, 19, 41]) {
                let truth = tapering(&OutlineResiduals::radii_of(&model, &x, 1.0).expect("radii"));
                let field = Arc::new(SilhouetteField::from_mask(&tapered_mask(&model, &x, &truth), 4.0, 10.0));
                let knuckle: Vec<[f64; 3]> = truth.iter().map(|r| [r[0][0]; 3]).collect();
                for (res, into) in [
                    (
                        OutlineResiduals::tapered(Arc::clone(&field), truth.clone(), OutlineConfig::default()),
                        &mut tapered,
                    ),
                    (OutlineResiduals::new(Arc::clone(&field), knuckle, OutlineConfig::default()), &mut constant),
                ] {
                    let mut out = Vec::new();
                    res.linearise_append(&model, &x, &mut out).expect("linearise");
                    into.extend(out.iter().map(|e| (e.y - e.h).abs()));
                }
            }
        }
        let p90 = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() * 9 / 10]
        };
        let (t, c) = (p90(&mut tapered), p90(&mut constant));
        assert!(t < 1.0 && c > t + 0.5, "90th percentile {t:.2} px tapered, {c:.2} px with the knuckle's radius");
    }

    #[test]
    fn the_curvature_term_is_second_order_and_only_on_the_spread_fingers_residuals() {
        let model = HandModel::two_finger();
        let l = model.layout();
        let mut x = states(&model, 4, &[12]).remove(0);
        // Finger 0 straight (a fold of every flexion), drawn a little off so that its
        // residuals are not all zero.
        for j in 1..4 {
            x[l.theta(0, j)] = 0.0;
        }
        let mut drawn = x.clone();
        drawn[l.tx()] += 2.0;
        drawn[l.theta(0, 1)] = 0.15;
        let mask = render_silhouette_with(&model, &drawn, 320, 240, &RenderConfig::default()).expect("render");
        let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, 10.0));
        let radii = OutlineResiduals::radii_of(&model, &x, 1.0).expect("radii");
        let plain = OutlineResiduals::new(Arc::clone(&field), radii, OutlineConfig::default());
        let linearise = |r: &OutlineResiduals| {
            let mut out = Vec::new();
            r.linearise_append(&model, &x, &mut out).expect("linearise");
            out
        };
        let base = linearise(&plain);
        let std0 = OutlineConfig::default().residual_std();
        assert!(base.iter().all(|e| e.std == Some(std0)));
        // Spread on finger 0's flexions only.
        let spread = |sigma: f64| {
            let mut cov = DMatrix::<f64>::zeros(l.dim(), l.dim());
            for j in 1..4 {
                cov[(l.theta(0, j), l.theta(0, j))] = sigma * sigma;
            }
            linearise(&plain.clone().with_curvature(&model, &cov))
        };
        let on_finger = |e: &ScalarEntry, f: usize| e.row.entries().any(|(i, _)| (0..4).any(|j| i == l.theta(f, j)));
        let added = |entries: &[ScalarEntry]| -> f64 {
            entries.iter().map(|e| (e.std.expect("std") / std0).powi(2) - 1.0).sum::<f64>()
        };
        let (wide, narrow) = (spread(0.2), spread(0.1));
        for entries in [&wide, &narrow] {
            // The same residuals, only their stds change, and only on finger 0.
            assert_eq!(entries.len(), base.len());
            for (e, b) in entries.iter().zip(&base) {
                assert_eq!((e.y, e.h, e.row), (b.y, b.h, b.row));
                if !on_finger(e, 0) {
                    assert_eq!(e.std, b.std, "a residual off finger 0 changed: {:?}", e.id);
                }
            }
        }
        let (a_wide, a_narrow) = (added(&wide), added(&narrow));
        assert!(a_wide > 0.0, "no curvature at a straight finger");
        // The second difference grows with σ², its square with σ⁴: halving σ divides the
        // added variance by about 16 (a first-order term would give 4).
        let ratio = a_wide / a_narrow;
        assert!(ratio > 10.0 && ratio < 20.0, "halving σ divides the added variance by {ratio:.2}");
        // No spread, no change.
        let none = linearise(&plain.clone().with_curvature(&model, &DMatrix::zeros(l.dim(), l.dim())));
        assert_eq!(none, base);
    }

    #[test]
    fn the_outline_fit_is_small_at_the_truth_and_grows_with_a_lost_finger() {
        let model = HandModel::two_finger();
        let l = model.layout();
        for x in states(&model, 6, &[8, 30, 52]) {
            let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::default()).expect("render");
            let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, 30.0));
            let at_truth = outline_fit(&model, &field, &x, 1.0, 10.0).expect("fit").expect("points");
            // Finger 1 folded back over the palm: its silhouette is left unexplained.
            let mut folded = x.clone();
            folded[l.theta(1, 1)] = -folded[l.theta(1, 1)] - 2.5;
            let lost = outline_fit(&model, &field, &folded, 1.0, 10.0).expect("fit").expect("points");
            // At the truth only the palm's wrist face (no model outline there) and the pixel
            // grid leave distances.
            assert!(at_truth < 4.0, "at the truth {at_truth:.2} px²");
            assert!(lost > 3.0 * at_truth, "lost finger {lost:.2} px² against {at_truth:.2}");
        }
    }

    /// The Gauss–Newton step of `entries` on the columns `cols` alone (a weak prior of
    /// `1 / prior²` information on each keeps it defined where no row touches them).
    fn step_on(entries: &[ScalarEntry], cols: &[usize], prior: f64) -> Vec<f64> {
        let n = cols.len();
        let mut a = DMatrix::<f64>::identity(n, n) / (prior * prior);
        let mut b = DVector::<f64>::zeros(n);
        for e in entries {
            let w = 1.0 / e.std.expect("std").powi(2);
            let g: Vec<f64> =
                cols.iter().map(|c| e.row.entries().find(|(i, _)| i == c).map_or(0.0, |(_, v)| v)).collect();
            for r in 0..n {
                b[r] += w * g[r] * (e.y - e.h);
                for c in 0..n {
                    a[(r, c)] += w * g[r] * g[c];
                }
            }
        }
        a.cholesky().expect("positive definite").solve(&b).iter().copied().collect()
    }

    #[test]
    fn a_finger_folded_inside_the_silhouette_is_pulled_out_only_by_the_unexplained_term() {
        let model = HandModel::two_finger();
        let l = model.layout();
        {
            let x = states(&model, 6, &[8]).remove(0);
            // The silhouette: finger 1 straight, drawn tapering (not the model's capsules).
            let mut drawn = x.clone();
            for j in 1..4 {
                drawn[l.theta(1, j)] = 0.05;
            }
            let radii = tapering(&OutlineResiduals::radii_of(&model, &drawn, 1.0).expect("radii"));
            let field = Arc::new(SilhouetteField::from_mask(&tapered_mask(&model, &drawn, &radii), 4.0, 10.0));
            // The model: finger 1 folded back over the palm, inside the silhouette.
            let mut folded = drawn.clone();
            for (j, a) in [(1, 1.5), (2, 1.5), (3, 1.2)] {
                folded[l.theta(1, j)] = a;
            }
            let cols: Vec<usize> = (1..4).map(|j| l.theta(1, j)).collect();
            let tip = |x: &[f64]| linearise_hand(&model, x).expect("lin").fingers[1].joints[3].p;
            // Ten Gauss–Newton steps on finger 1's flexions, re-linearised at each (as the
            // iterated update does); how far its tip ends from the drawn tip (px).
            let fit = |config: OutlineConfig| {
                let r = OutlineResiduals::tapered(Arc::clone(&field), radii.clone(), config);
                let mut x = folded.clone();
                let mut first = None;
                for _ in 0..10 {
                    let mut out = Vec::new();
                    r.linearise_append(&model, &x, &mut out).expect("linearise");
                    let step = step_on(&out, &cols, 0.5);
                    first.get_or_insert_with(|| step.clone());
                    for (c, d) in cols.iter().zip(&step) {
                        x[*c] += d;
                    }
                }
                ((tip(&x) - tip(&drawn)).norm(), first.unwrap_or_default())
            };
            let before = (tip(&folded) - tip(&drawn)).norm();
            let (old, old_step) = fit(OutlineConfig::default());
            let (new, _) = fit(OutlineConfig { unexplained_to_tips: true, ..OutlineConfig::default() });
            // The old residuals are silent on the folded finger: no step at all.
            assert!(old_step.iter().all(|d| *d == 0.0) && old == before, "old: step {old_step:?}, tip {old:.1} px");
            // The new ones pull it out of the palm: its tip ends less than half as far off.
            assert!(before > 100.0 && new < 0.5 * before, "tip {before:.1} px off folded, {new:.1} px after the fit");
        }
    }

    #[test]
    fn unexplained_rows_match_finite_differences() {
        for model in [HandModel::two_finger(), HandModel::five_finger()] {
            let l = model.layout();
            let x = states(&model, 3, &[17]).remove(0);
            let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::default()).expect("render");
            let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, 10.0));
            let radii = OutlineResiduals::radii_of(&model, &x, 1.0).expect("radii");
            let config = OutlineConfig { unexplained_to_tips: true, ..OutlineConfig::default() };
            let res = OutlineResiduals::new(Arc::clone(&field), radii, config);
            let lin = linearise_hand(&model, &x).expect("lin");
            let un = Unexplained::new(&res, &lin);
            // Points beyond every fingertip, along the hand's axis: each is matched to a tip,
            // that of the finger whose angles its row holds.
            let mut checked = 0;
            for f in 0..l.fingers() {
                let tip = lin.fingers[f].joints[3].p;
                let Some((b, e)) = [25.0, 40.0, 60.0].iter().find_map(|&d| {
                    let b = tip + un.axis * d + Vector2::new(3.0, -2.0);
                    un.entry(b, &l, false).map(|e| (b, e))
                }) else {
                    continue;
                };
                let finger = (0..l.fingers())
                    .find(|&c| e.row.entries().any(|(i, _)| (0..4).any(|j| i == l.theta(c, j))))
                    .expect("a finger's row");
                let t0 = lin.fingers[finger].joints[3].p;
                let u = (b - t0).normalize();
                let tip_at = |y: &[f64]| linearise_hand(&model, y).expect("lin").fingers[finger].joints[3].p;
                for i in 0..x.len() {
                    let hstep = 1e-5 * (1.0 + x[i].abs());
                    let (mut xp, mut xm) = (x.clone(), x.clone());
                    xp[i] += hstep;
                    xm[i] -= hstep;
                    // h(x) = u·tip(x) + r, u held for the linearisation point.
                    let fd = u.dot(&(tip_at(&xp) - tip_at(&xm))) / (2.0 * hstep);
                    let an = e.row.entries().filter(|(c, _)| *c == i).map(|(_, v)| v).sum::<f64>();
                    assert!((fd - an).abs() < 1e-5 * (1.0 + fd.abs()), "{}: column {i}: {an} against {fd}", model.name);
                }
                assert!((e.h - u.dot(&t0) - res.link_radii(finger, 3)[1]).abs() < 1e-9);
                checked += 1;
            }
            assert!(checked > l.fingers() / 2, "{}: {checked} fingers checked", model.name);
        }
    }

    #[test]
    fn predicted_windows_widen_with_the_prediction_between_the_gate_and_the_cap() {
        let model = HandModel::two_finger();
        let l = model.layout();
        let x = states(&model, 5, &[20]).remove(0);
        let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::default()).expect("render");
        let config = OutlineConfig { predicted_windows: true, ..OutlineConfig::default() };
        let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, config.field_reach_px()));
        let radii = OutlineResiduals::radii_of(&model, &x, 1.0).expect("radii");
        // The model 15 px to the right of its silhouette: beyond the 10 px gate.
        let mut moved = x.clone();
        moved[l.tx()] += 15.0;
        let count = |cov: Option<DMatrix<f64>>, config: OutlineConfig| {
            let mut r = OutlineResiduals::new(Arc::clone(&field), radii.clone(), config);
            if let Some(c) = cov {
                r = r.with_prediction(&model, &c);
            }
            let mut out = Vec::new();
            r.linearise_append(&model, &moved, &mut out).expect("linearise");
            out
        };
        let plain = count(None, OutlineConfig::default());
        // A tight prediction: every window at the floor, the fixed gate's entries.
        let tight = DMatrix::<f64>::identity(l.dim(), l.dim()) * 1e-6;
        assert_eq!(count(Some(tight), config), plain);
        // A prediction uncertain in tx by 5 px: windows of about 3 · sqrt(2.45² + 5²) ≈ 16.5 px.
        let mut wide = DMatrix::<f64>::identity(l.dim(), l.dim()) * 1e-6;
        wide[(l.tx(), l.tx())] = 25.0;
        let widened = count(Some(wide.clone()), config);
        let far = |v: &[ScalarEntry]| v.iter().filter(|e| (e.y - e.h).abs() > 10.0).count();
        assert_eq!(far(&plain), 0);
        assert!(far(&widened) > 10, "{} entries beyond 10 px", far(&widened));
        // The cap holds however wide the prediction.
        wide[(l.tx(), l.tx())] = 1e6;
        let capped = count(Some(wide), OutlineConfig { window_cap_px: 12.0, ..config });
        assert!(capped.iter().all(|e| (e.y - e.h).abs() <= 12.0 + 1e-9));
        // The switch off: the prediction is not used.
        let off = count(Some(DMatrix::identity(l.dim(), l.dim()) * 1e6), OutlineConfig::default());
        assert_eq!(off, plain);
        // The predicted variance is the row's g P gᵀ over the full state.
        let p = DMatrix::<f64>::from_fn(l.dim(), l.dim(), |i, j| if i == j { 1.0 + i as f64 } else { 0.1 });
        let pred = Prediction { cov: p.clone(), k: 3.0 };
        let lin = linearise_hand(&model, &x).expect("lin");
        let o = OutlineResiduals::new(Arc::clone(&field), radii.clone(), config).outline(&lin)[3];
        let g: LocalGrad = o.normal.transpose() * o.jac;
        let mut dense = DVector::<f64>::zeros(l.dim());
        for (c, &col) in o.map.iter().enumerate() {
            dense[col] += g[c];
        }
        let want = (dense.transpose() * &p * &dense)[(0, 0)];
        assert!((pred.variance(&g, &o.map) - want).abs() < 1e-9 * want, "{} against {want}", pred.variance(&g, &o.map));
    }

    #[test]
    fn window_settings_are_validated() {
        let ok = OutlineConfig { predicted_windows: true, ..OutlineConfig::default() };
        assert!(ok.validate().is_ok());
        for (bad, field) in [
            (OutlineConfig { window_probability: 1.0, ..ok }, "window_probability"),
            (OutlineConfig { window_probability: f64::NAN, ..ok }, "window_probability"),
            (OutlineConfig { window_cap_px: 0.0, ..ok }, "window_cap_px"),
            (OutlineConfig { window_cap_px: 5.0, ..ok }, "window_cap_px"),
        ] {
            let err = bad.validate().expect_err("out of range");
            assert!(err.to_string().contains(field), "{err}");
        }
        // A cap below the gate is harmless without the windows.
        assert!(OutlineConfig { window_cap_px: 5.0, ..OutlineConfig::default() }.validate().is_ok());
        assert_eq!(ok.field_reach_px(), 20.0);
        assert_eq!(OutlineConfig::default().field_reach_px(), 10.0);
    }

    #[test]
    fn signed_distance_is_zero_on_the_boundary_and_negative_inside() {
        // A 20 × 10 px block: pixels 10..30 × 20..30.
        let mut mask = Mask::new(40, 40);
        for j in 20..30 {
            for i in 10..30 {
                mask.set(i, j, true);
            }
        }
        let field = SilhouetteField::from_mask(&mask, 1.0, 50.0);
        let at = |x: f64, y: f64| field.signed_distance(Point2::new(x, y)).expect("inside the image").0;
        assert!(at(10.0, 25.0).abs() < 1e-12, "left edge");
        assert!(at(30.0, 25.0).abs() < 1e-12, "right edge");
        assert!(at(20.0, 20.0).abs() < 1e-12, "top edge");
        assert!((at(20.0, 25.0) + 5.0).abs() < 1e-12, "inside: 5 px from the top and bottom edges");
        assert!((at(5.5, 25.0) - 4.5).abs() < 1e-12, "outside: 4.5 px left of the block");
        // Beyond a corner: the distance to the corner point.
        assert!((at(7.0, 16.0) - 5.0).abs() < 1e-12, "3-4-5 from the corner (10, 20)");
        // Beyond the reach: nothing.
        assert!(field.signed_distance(Point2::new(39.5, 2.0)).is_some());
        let near = SilhouetteField::from_mask(&mask, 1.0, 3.0);
        assert!(near.signed_distance(Point2::new(5.5, 25.0)).is_none(), "4.5 px is beyond a 3 px reach");
        assert!(near.signed_distance(Point2::new(8.0, 25.0)).is_some());
        // The gradient points outward.
        let (_, g) = field.signed_distance(Point2::new(10.2, 25.0)).expect("in");
        assert!(g.x < -0.9 && g.y.abs() < 1e-9, "{g}");
        let (_, g) = field.signed_distance(Point2::new(10.0, 25.0)).expect("on the edge");
        assert!((g.x + 1.0).abs() < 1e-12 && g.y.abs() < 1e-12, "outward on the boundary: {g}");
        // Boundary points lie on pixel edges between a foreground and a background pixel.
        assert!(!field.boundary().is_empty());
        for b in field.boundary() {
            assert!(at(b.x, b.y).abs() < 0.5 + 1e-9, "{b}");
        }
    }

    #[test]
    fn outline_rows_match_finite_differences() {
        for model in [HandModel::two_finger(), HandModel::five_finger()] {
            let x = states(&model, 3, &[17]).remove(0);
            let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::default()).expect("render");
            let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, 10.0));
            let radii = OutlineResiduals::radii_of(&model, &x, 1.0).expect("radii");
            // Model-to-data rows are ∇D·∂p/∂x of a bilinear field: compare the outline points'
            // own Jacobians instead, through the data-to-model form n·p (radii fixed).
            let config = OutlineConfig { max_distance_px: 1e9, ..OutlineConfig::default() };
            let res = OutlineResiduals::new(Arc::clone(&field), radii.clone(), config);
            let lin = linearise_hand(&model, &x).expect("lin");
            let pts = res.outline(&lin);
            assert!(pts.len() > 50, "{}", pts.len());
            let dim = x.len();
            let mut worst: f64 = 0.0;
            for i in 0..dim {
                let h = 1e-5 * (1.0 + x[i].abs());
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[i] += h;
                xm[i] -= h;
                let (lp, lm) = (linearise_hand(&model, &xp).expect("lin"), linearise_hand(&model, &xm).expect("lin"));
                // Recompute every point without the visibility test (the same order).
                let all = |l: &LinearisedHand| {
                    let r = OutlineResiduals::new(Arc::clone(&field), radii.clone(), config);
                    r.outline_all(l)
                };
                let (pp, pm, p0) = (all(&lp), all(&lm), all(&lin));
                assert_eq!(pp.len(), p0.len());
                for ((a, b), o) in pp.iter().zip(&pm).zip(&p0) {
                    let fd = (a.p - b.p) / (2.0 * h);
                    let mut an = Vector2::zeros();
                    for (c, &col) in o.map.iter().enumerate() {
                        if col == i {
                            an += o.jac.column(c);
                        }
                    }
                    worst = worst.max((fd - an).norm() / (1.0 + fd.norm()));
                }
            }
            assert!(worst < 1e-5, "{}: worst relative Jacobian error {worst:e}", model.name);
        }
    }

    #[test]
    fn residuals_vanish_at_the_true_state_of_a_rendered_silhouette() {
        for model in [HandModel::two_finger(), HandModel::five_finger()] {
            for x in states(&model, 5, &[0, 11, 23, 37, 52]) {
                let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::with_forearm()).expect("render");
                let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, 10.0));
                let out = entries(&model, &x, &field, OutlineConfig::default());
                assert!(out.len() > 60, "{} residuals", out.len());
                let mut r: Vec<f64> = out.iter().map(|e| (e.y - e.h).abs()).collect();
                r.sort_by(f64::total_cmp);
                let median = r[r.len() / 2];
                let p90 = r[r.len() * 9 / 10];
                assert!(
                    median < 0.5 && p90 < 1.5,
                    "{}: median {median:.2}, p90 {p90:.2} px of {}",
                    model.name,
                    r.len()
                );
            }
        }
    }

    #[test]
    fn residuals_grow_with_a_displaced_state() {
        let model = HandModel::two_finger();
        let x = states(&model, 9, &[30]).remove(0);
        let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::with_forearm()).expect("render");
        let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, 10.0));
        let l = model.layout();
        let mut moved = x.clone();
        moved[l.tx()] += 3.0;
        let out = entries(&model, &moved, &field, OutlineConfig::default());
        // The whole outline moved 3 px right: the model-to-data residuals on near-vertical
        // sides see it.
        let rms = (out.iter().map(|e| (e.y - e.h).powi(2)).sum::<f64>() / out.len() as f64).sqrt();
        assert!(rms > 1.0, "rms {rms:.2} px");
    }
}
