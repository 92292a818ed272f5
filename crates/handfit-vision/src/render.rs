//! The model's silhouette for a state (DESIGN §8): the palm as the projected box, the
//! links as capsules, an optional forearm.
//!
//! Shapes, in image coordinates (px), from [`HandGeometry::from_state`]:
//! - **palm**: the convex hull of the box's 8 projected corners
//!   ([`HandGeometry::palm_corners`]);
//! - **link k of finger f** (k = 1..3): the capsule (all points within a radius of a
//!   segment) around the projected segment `p_f(k−1) → p_fk`, of width
//!   `s · widths[k−1] · width_scale`: [`FingerSpec::widths`] are px *at unit scale*, so
//!   they are multiplied by the weak-perspective scale `s = |q|²` like every other length
//!   of the model. A fingertip's silhouette therefore ends half a width beyond `p_f3`;
//! - **forearm** (optional, [`ForearmConfig`]): a band from the wrist point `t` away from
//!   the knuckles (along the projected hand −x axis) to beyond the image frame, as wide at
//!   the wrist as a fraction of the palm's projected extent there and widening with
//!   distance, so the silhouette narrows at the wrist as a real one does.
//!
//! A pixel is foreground when its centre (i + 0.5, j + 0.5) lies in a shape (DESIGN §2).
//! Rasterisation is by rows: every shape is convex, so its intersection with a row is one
//! interval, computed in closed form and filled as a slice — no per-pixel tests, no
//! allocation beyond the shapes themselves (a handful of points).
//!
//! [`FingerSpec::widths`]: handfit_core::model::FingerSpec::widths

use handfit_core::geometry::HandGeometry;
use handfit_core::model::HandModel;
use nalgebra::{Point2, Vector2};

use crate::error::{Result, VisionError};
use crate::mask::{Mask, PixelRect};

/// The forearm band of [`RenderConfig::forearm`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForearmConfig {
    /// Width at the wrist as a fraction of the palm's projected extent across the forearm
    /// direction at the wrist end of the box (default 0.75; below 1 the wrist is a narrowing).
    pub width_ratio: f64,
    /// Width gained per px of distance from the wrist (default 0.15).
    pub widening: f64,
}

impl Default for ForearmConfig {
    fn default() -> Self {
        Self { width_ratio: 0.75, widening: 0.15 }
    }
}

/// Settings of the renderer.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// Draw a forearm from the wrist to beyond the image frame (default: none).
    pub forearm: Option<ForearmConfig>,
    /// Factor on every link width (default 1).
    pub width_scale: f64,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self { forearm: None, width_scale: 1.0 }
    }
}

impl RenderConfig {
    /// The default with a forearm ([`ForearmConfig::default`]).
    pub fn with_forearm() -> Self {
        Self { forearm: Some(ForearmConfig::default()), ..Self::default() }
    }

    /// Checks the documented ranges.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let check = |field: &'static str, value: f64, ok: bool, reason: &'static str| {
            if ok {
                Ok(())
            } else {
                Err(VisionError::InvalidConfig { field, value: handfit_core::error::format_number(value), reason })
            }
        };
        check("width_scale", self.width_scale, self.width_scale.is_finite() && self.width_scale > 0.0, "must be > 0")?;
        if let Some(f) = self.forearm {
            check(
                "forearm.width_ratio",
                f.width_ratio,
                f.width_ratio.is_finite() && f.width_ratio > 0.0,
                "must be > 0",
            )?;
            check("forearm.widening", f.widening, f.widening.is_finite() && f.widening >= 0.0, "must be >= 0")?;
        }
        Ok(())
    }
}

/// A capsule: the points within `radius` of the segment `a`–`b` (px).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// One end of the centre segment.
    pub a: Point2<f64>,
    /// The other end.
    pub b: Point2<f64>,
    /// Radius, px.
    pub radius: f64,
}

impl Capsule {
    /// Distance of `p` from the centre segment, px.
    pub fn segment_distance(&self, p: Point2<f64>) -> f64 {
        let ab = self.b - self.a;
        let l2 = ab.norm_squared();
        let t = if l2 > 0.0 { ((p - self.a).dot(&ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
        (p - (self.a + ab * t)).norm()
    }

    /// Whether `p` lies in the capsule.
    pub fn contains(&self, p: Point2<f64>) -> bool {
        self.segment_distance(p) <= self.radius
    }

    /// Area, px²: `2 r L + π r²`.
    pub fn area(&self) -> f64 {
        2.0 * self.radius * (self.b - self.a).norm() + std::f64::consts::PI * self.radius * self.radius
    }

    /// The capsule prepared for [`CapsuleRows::interval`].
    fn rows(&self) -> CapsuleRows {
        let r = self.radius;
        let ab = self.b - self.a;
        let len = ab.norm();
        let mut slabs = [Slab::Level { ky: 0.0, lower: 0.0, upper: 0.0 }; 2];
        if len > 1e-12 {
            let d = ab / len;
            let n = Vector2::new(-d.y, d.x);
            // 0 ≤ d·(p − a) ≤ len and −r ≤ n·(p − a) ≤ r, each linear in u (or not in u).
            for (slab, (k, lower, upper)) in slabs.iter_mut().zip([(d, 0.0, len), (n, -r, r)]) {
                *slab = if k.x.abs() > 1e-12 {
                    let (e0, e1) = (self.a.x + lower / k.x, self.a.x + upper / k.x);
                    Slab::Sloped { lo: e0.min(e1), hi: e0.max(e1), slope: k.y / k.x }
                } else {
                    Slab::Level { ky: k.y, lower, upper }
                };
            }
        }
        CapsuleRows { a: self.a, b: self.b, r2: r * r, has_rect: len > 1e-12, slabs }
    }

    fn v_range(&self) -> (f64, f64) {
        (self.a.y.min(self.b.y) - self.radius, self.a.y.max(self.b.y) + self.radius)
    }
}

/// A convex polygon with its vertices in order (either orientation), at most 8 of them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConvexPolygon {
    vertices: [Point2<f64>; 8],
    len: usize,
}

impl ConvexPolygon {
    /// The convex hull of up to 8 points (Andrew's monotone chain); collinear points dropped.
    pub fn hull(points: &[Point2<f64>]) -> Self {
        // On the stack: at most 8 points, a chain of at most 2 × 8 + 1.
        let mut pts = [Point2::origin(); 8];
        let mut n = 0;
        for &p in points.iter().take(8) {
            pts[n] = p;
            n += 1;
        }
        let pts = &mut pts[..n];
        pts.sort_unstable_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
        let mut m = 0;
        for k in 0..pts.len() {
            if m == 0 || pts[k] != pts[m - 1] {
                pts[m] = pts[k];
                m += 1;
            }
        }
        let pts = &pts[..m];
        let cross = |o: Point2<f64>, a: Point2<f64>, b: Point2<f64>| (a - o).perp(&(b - o));
        let mut hull = [Point2::origin(); 17];
        let mut len = 0;
        if pts.len() < 3 {
            hull[..pts.len()].copy_from_slice(pts);
            len = pts.len();
        } else {
            for pass in 0..2 {
                let start = len;
                for k in 0..pts.len() {
                    let p = if pass == 0 { pts[k] } else { pts[pts.len() - 1 - k] };
                    while len >= start + 2 && cross(hull[len - 2], hull[len - 1], p) <= 0.0 {
                        len -= 1;
                    }
                    hull[len] = p;
                    len += 1;
                }
                len -= 1;
            }
        }
        Self::from_convex(&hull[..len])
    }

    /// A polygon from vertices already in convex order (at most 8 are used).
    pub fn from_convex(points: &[Point2<f64>]) -> Self {
        let mut out = [Point2::origin(); 8];
        let len = points.len().min(8);
        out[..len].copy_from_slice(&points[..len]);
        Self { vertices: out, len }
    }

    /// The vertices.
    pub fn vertices(&self) -> &[Point2<f64>] {
        &self.vertices[..self.len]
    }

    /// Area, px² (shoelace).
    pub fn area(&self) -> f64 {
        let v = self.vertices();
        let n = v.len();
        if n < 3 {
            return 0.0;
        }
        0.5 * (0..n).map(|k| v[k].coords.perp(&v[(k + 1) % n].coords)).sum::<f64>().abs()
    }

    /// Whether `p` lies inside or on the boundary.
    pub fn contains(&self, p: Point2<f64>) -> bool {
        let v = self.vertices();
        let n = v.len();
        if n < 3 {
            return false;
        }
        let mut sign = 0.0;
        for k in 0..n {
            let c = (v[(k + 1) % n] - v[k]).perp(&(p - v[k]));
            if c != 0.0 {
                if sign != 0.0 && c.signum() != sign {
                    return false;
                }
                sign = c.signum();
            }
        }
        true
    }

    /// Distance of `p` from the polygon, px (0 inside or on it).
    pub fn distance(&self, p: Point2<f64>) -> f64 {
        let v = self.vertices();
        match v.len() {
            0 => f64::INFINITY,
            1 => (p - v[0]).norm(),
            _ if v.len() >= 3 && self.contains(p) => 0.0,
            n => (0..n)
                .map(|k| Capsule { a: v[k], b: v[(k + 1) % n], radius: 0.0 }.segment_distance(p))
                .fold(f64::INFINITY, f64::min),
        }
    }

    /// The polygon prepared for [`PolygonRows::interval`].
    fn rows(&self) -> PolygonRows {
        let pts = self.vertices();
        let n = pts.len();
        let mut edges = [Edge::default(); 8];
        if n >= 3 {
            for (k, e) in edges.iter_mut().enumerate().take(n) {
                let (a, b) = (pts[k], pts[(k + 1) % n]);
                let (vmin, vmax) = (a.y.min(b.y), a.y.max(b.y));
                *e = if (b.y - a.y).abs() < 1e-12 {
                    Edge { vmin, vmax, flat: true, x0: a.x.min(b.x), x1: a.x.max(b.x), y0: a.y, slope: 0.0 }
                } else {
                    Edge { vmin, vmax, flat: false, x0: a.x, x1: a.x, y0: a.y, slope: (b.x - a.x) / (b.y - a.y) }
                };
            }
        }
        PolygonRows { edges, len: if n >= 3 { n } else { 0 } }
    }

    fn v_range(&self) -> (f64, f64) {
        self.vertices().iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.y), b.max(p.y)))
    }
}

/// The shapes a state draws, in image coordinates (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct HandShapes {
    /// The palm: hull of the projected box.
    pub palm: ConvexPolygon,
    /// `links[f][k − 1]`: link k of finger f.
    pub links: Vec<[Capsule; 3]>,
    /// The forearm band, if configured.
    pub forearm: Option<ConvexPolygon>,
    /// The geometry they were made from.
    pub geometry: HandGeometry,
}

impl HandShapes {
    /// The shapes of state `x` of `model`.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] for a bad `config`; [`VisionError::Core`] if `x` does
    /// not fit the model (wrong length, not finite).
    pub fn new(model: &HandModel, x: &[f64], config: &RenderConfig) -> Result<Self> {
        config.validate()?;
        let geometry = HandGeometry::from_state(model, x)
            .map_err(|source| VisionError::Core { context: "render: the state does not fit the model", source })?;
        Ok(Self::from_geometry(model, geometry, config))
    }

    /// The shapes of an already computed geometry (`config` assumed valid).
    pub fn from_geometry(model: &HandModel, geometry: HandGeometry, config: &RenderConfig) -> Self {
        let s = geometry.scale;
        let palm = ConvexPolygon::hull(&geometry.palm_corners.map(Point2::from));
        let links = model
            .fingers
            .iter()
            .zip(&geometry.joints)
            .map(|(spec, p)| {
                let cap = |k: usize| Capsule {
                    a: Point2::from(p[k - 1]),
                    b: Point2::from(p[k]),
                    radius: 0.5 * s * spec.widths[k - 1] * config.width_scale,
                };
                [cap(1), cap(2), cap(3)]
            })
            .collect();
        let forearm = config.forearm.map(|f| forearm_band(&geometry, &f));
        Self { palm, links, forearm, geometry }
    }

    /// Whether the point `p` is drawn.
    pub fn contains(&self, p: Point2<f64>) -> bool {
        self.palm.contains(p)
            || self.links.iter().flatten().any(|c| c.contains(p))
            || self.forearm.as_ref().is_some_and(|f| f.contains(p))
    }

    /// Draws the shapes into `mask` (without clearing it); returns the rectangle of rows
    /// and columns touched, `None` if nothing fell inside the image.
    pub fn draw(&self, mask: &mut Mask) -> Option<PixelRect> {
        let (w, h) = (mask.width(), mask.height());
        let mut rect: Option<PixelRect> = None;
        let data = mask.data_mut();
        self.for_each_span(w, h, |j, i0, i1| {
            let row = j as usize * w as usize;
            data[row + i0 as usize..=row + i1 as usize].fill(true);
            rect = Some(match rect {
                None => PixelRect { i_min: i0, j_min: j, i_max: i1, j_max: j },
                Some(r) => PixelRect {
                    i_min: r.i_min.min(i0),
                    j_min: r.j_min.min(j),
                    i_max: r.i_max.max(i1),
                    j_max: r.j_max.max(j),
                },
            });
        });
        rect
    }

    /// Calls `span(j, i0, i1)` for every row interval of every shape that falls inside a
    /// `width × height` image: pixels `i0..=i1` of row `j` have their centres in that
    /// shape. Exactly the pixels [`HandShapes::draw`] sets, shape by shape (palm, forearm,
    /// links), so intervals of different shapes may overlap.
    pub fn for_each_span(&self, width: u32, height: u32, mut span: impl FnMut(u32, u32, u32)) {
        let (w, h) = (f64::from(width), f64::from(height));
        let palm = self.palm.rows();
        shape_spans(self.palm.v_range(), w, h, |v| palm.interval(v), &mut span);
        if let Some(f) = &self.forearm {
            let forearm = f.rows();
            shape_spans(f.v_range(), w, h, |v| forearm.interval(v), &mut span);
        }
        for c in self.links.iter().flatten() {
            let link = c.rows();
            shape_spans(c.v_range(), w, h, |v| link.interval(v), &mut span);
        }
    }
}

/// One of a capsule's two slabs as seen along a row: the u-range `lo − slope·t ..= hi −
/// slope·t` at `t = v − a.y` (`Sloped`), or a condition on the row alone (`Level`: the
/// row is inside when `lower ≤ ky·t ≤ upper`).
#[derive(Debug, Clone, Copy)]
enum Slab {
    Sloped { lo: f64, hi: f64, slope: f64 },
    Level { ky: f64, lower: f64, upper: f64 },
}

/// A capsule's row intervals with the per-capsule work (direction, normal, divisions) done
/// once ([`Capsule::rows`]).
#[derive(Debug, Clone, Copy)]
struct CapsuleRows {
    a: Point2<f64>,
    b: Point2<f64>,
    r2: f64,
    has_rect: bool,
    slabs: [Slab; 2],
}

impl CapsuleRows {
    /// The u-interval of the row at height `v`: the union of the two end discs' and the
    /// rectangle's intervals (one interval: the capsule is convex).
    #[inline]
    fn interval(&self, v: f64) -> Option<(f64, f64)> {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for c in [self.a, self.b] {
            let dv = v - c.y;
            let h2 = self.r2 - dv * dv;
            if h2 >= 0.0 {
                let h = h2.sqrt();
                lo = lo.min(c.x - h);
                hi = hi.max(c.x + h);
            }
        }
        if self.has_rect {
            let t = v - self.a.y;
            let mut rlo = f64::NEG_INFINITY;
            let mut rhi = f64::INFINITY;
            let mut empty = false;
            for slab in &self.slabs {
                match *slab {
                    Slab::Sloped { lo, hi, slope } => {
                        rlo = rlo.max(lo - slope * t);
                        rhi = rhi.min(hi - slope * t);
                    }
                    Slab::Level { ky, lower, upper } => empty |= !(lower..=upper).contains(&(ky * t)),
                }
            }
            if !empty && rlo <= rhi {
                lo = lo.min(rlo);
                hi = hi.max(rhi);
            }
        }
        (lo <= hi).then_some((lo, hi))
    }
}

/// One polygon edge for row intervals: at rows `vmin..=vmax` it meets the row at
/// `u = x0 + slope·(v − y0)`, or spans `x0..=x1` if it is flat.
#[derive(Debug, Clone, Copy, Default)]
struct Edge {
    vmin: f64,
    vmax: f64,
    flat: bool,
    x0: f64,
    x1: f64,
    y0: f64,
    slope: f64,
}

/// A convex polygon's row intervals with the edge slopes computed once
/// ([`ConvexPolygon::rows`]); no edges for fewer than 3 vertices.
#[derive(Debug, Clone, Copy)]
struct PolygonRows {
    edges: [Edge; 8],
    len: usize,
}

impl PolygonRows {
    /// The u-interval of the row at height `v`, if the row meets the polygon.
    #[inline]
    fn interval(&self, v: f64) -> Option<(f64, f64)> {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for e in &self.edges[..self.len] {
            if v < e.vmin || v > e.vmax {
                continue;
            }
            if e.flat {
                lo = lo.min(e.x0);
                hi = hi.max(e.x1);
            } else {
                let u = e.x0 + e.slope * (v - e.y0);
                lo = lo.min(u);
                hi = hi.max(u);
            }
        }
        (lo <= hi).then_some((lo, hi))
    }
}

/// The pixel spans of one convex shape with rows in `range` (v, px) and row intervals
/// `interval(v)` (u, px) in a `w × h` image: a pixel is in when its centre is.
#[inline]
fn shape_spans(
    range: (f64, f64),
    w: f64,
    h: f64,
    interval: impl Fn(f64) -> Option<(f64, f64)>,
    span: &mut impl FnMut(u32, u32, u32),
) {
    let j0 = ceil(range.0 - 0.5).max(0.0);
    let j1 = floor(range.1 - 0.5).min(h - 1.0);
    if !(j0 <= j1) {
        return;
    }
    let last = w as i32 - 1;
    for j in j0 as u32..=j1 as u32 {
        let Some((lo, hi)) = interval(f64::from(j) + 0.5) else { continue };
        // ceil / floor of the clamped value: the clamp bounds are integers, so this is
        // the clamp of the ceil / floor (intervals are finite).
        let i0 = ceil_small((lo - 0.5).clamp(-1.0, w)).max(0);
        let i1 = floor_small((hi - 0.5).clamp(-1.0, w)).min(last);
        if i0 <= i1 {
            span(j, i0 as u32, i1 as u32);
        }
    }
}

/// `x.ceil()` as an integer for |x| < 2^31, branch-free.
#[inline]
fn ceil_small(x: f64) -> i32 {
    let t = x as i32;
    t + i32::from(f64::from(t) < x)
}

/// `x.floor()` as an integer for |x| < 2^31, branch-free.
#[inline]
fn floor_small(x: f64) -> i32 {
    let t = x as i32;
    t - i32::from(f64::from(t) > x)
}

/// Below this magnitude an f64 rounds exactly through `i64` (2^52: every larger f64 is an
/// integer).
const EXACT_INTEGER: f64 = 4_503_599_627_370_496.0;

/// `x.floor()` without the libm call that baseline x86-64 (no SSE4.1 `roundsd`) makes;
/// the same value for every input (NaN and huge values go to `f64::floor`).
#[inline]
fn floor(x: f64) -> f64 {
    if x.abs() < EXACT_INTEGER {
        let t = x as i64 as f64;
        if t > x {
            t - 1.0
        } else {
            t
        }
    } else {
        x.floor()
    }
}

/// `x.ceil()`, as [`floor`].
#[inline]
fn ceil(x: f64) -> f64 {
    if x.abs() < EXACT_INTEGER {
        let t = x as i64 as f64;
        if t < x {
            t + 1.0
        } else {
            t
        }
    } else {
        x.ceil()
    }
}

/// The forearm band of `geometry`: from the wrist along the projected −x axis.
fn forearm_band(g: &HandGeometry, f: &ForearmConfig) -> ConvexPolygon {
    let t = Point2::from(g.wrist);
    // The projected hand x axis: from the wrist end of the box to its knuckle end.
    let x_img = (g.palm_edges[0][1] + g.palm_edges[1][1] - g.palm_edges[0][0] - g.palm_edges[1][0]) * 0.5;
    let away = (-x_img).try_normalize(1e-9).unwrap_or(Vector2::new(0.0, 1.0));
    let n = Vector2::new(-away.y, away.x);
    // The wrist end's corners are those with ix = 0 (indices 0..4).
    let across = g.palm_corners[..4].iter().map(|c| n.dot(&(c - g.wrist)));
    let (lo, hi) = across.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let half = 0.5 * f.width_ratio * (hi - lo).max(0.0);
    // Far enough to leave any image this renderer is asked for (at most 2^16 px a side).
    let reach = 1.5 * 65536.0;
    let far_half = half + 0.5 * f.widening * reach;
    let end = t + away * reach;
    ConvexPolygon::from_convex(&[t + n * half, end + n * far_half, end - n * far_half, t - n * half])
}

/// Renders the silhouette of state `x` of `model` into a new `width × height` mask, with
/// the default [`RenderConfig`] (no forearm). See the module docs for the shapes.
///
/// # Errors
/// [`VisionError::SizeLimit`] for a size above [`MAX_WIDTH`](crate::MAX_WIDTH) ×
/// [`MAX_HEIGHT`](crate::MAX_HEIGHT) (nothing is allocated); [`VisionError::Core`] if `x`
/// does not fit the model (wrong length, not finite).
pub fn render_silhouette(model: &HandModel, x: &[f64], width: u32, height: u32) -> Result<Mask> {
    render_silhouette_with(model, x, width, height, &RenderConfig::default())
}

/// [`render_silhouette`] with settings (e.g. a forearm).
///
/// # Errors
/// As [`render_silhouette`], and [`VisionError::InvalidConfig`] for a bad `config`.
pub fn render_silhouette_with(
    model: &HandModel,
    x: &[f64],
    width: u32,
    height: u32,
    config: &RenderConfig,
) -> Result<Mask> {
    crate::check_image_size("render_silhouette", width, height)?;
    let mut mask = Mask::new(width, height);
    render_into(&mut mask, model, x, config)?;
    Ok(mask)
}

/// Renders into a caller's mask (cleared first; its size is the image size), reusing its
/// buffer. Returns the rectangle that was drawn, `None` if the hand lies outside the image.
///
/// # Errors
/// As [`render_silhouette_with`]; the mask is left cleared on error.
pub fn render_into(mask: &mut Mask, model: &HandModel, x: &[f64], config: &RenderConfig) -> Result<Option<PixelRect>> {
    mask.data_mut().fill(false);
    let shapes = HandShapes::new(model, x, config)?;
    Ok(shapes.draw(mask))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_holds_every_point_and_is_convex() {
        let mut state = 3u64;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 40) % 21) as f64 - 10.0
        };
        for trial in 0..500 {
            let n = 1 + trial % 8;
            let pts: Vec<Point2<f64>> = (0..n).map(|_| Point2::new(next(), next())).collect();
            let hull = ConvexPolygon::hull(&pts);
            let v = hull.vertices();
            assert!(v.iter().all(|p| pts.contains(p)), "trial {trial}: {v:?} from {pts:?}");
            if v.len() >= 3 {
                assert!(pts.iter().all(|&p| hull.contains(p)), "trial {trial}: {v:?} misses a point of {pts:?}");
                let k = v.len();
                // Strictly convex, counter-clockwise in (u, v): every turn is positive.
                assert!((0..k).all(|i| (v[(i + 1) % k] - v[i]).perp(&(v[(i + 2) % k] - v[(i + 1) % k])) > 0.0));
            }
        }
    }

    #[test]
    fn fast_floor_and_ceil_are_std() {
        let mut xs = vec![0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5, -2.5, 1e300, -1e300, f64::MAX, f64::MIN];
        xs.extend([f64::INFINITY, f64::NEG_INFINITY, f64::EPSILON, -f64::EPSILON, 4.5e15, -4.5e15, 9.9e15]);
        xs.extend([EXACT_INTEGER, -EXACT_INTEGER, EXACT_INTEGER - 0.5, 1.0 - f64::EPSILON, -1.0 + f64::EPSILON / 2.0]);
        let mut state = 7u64;
        for _ in 0..10_000 {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let u = (state >> 11) as f64 / (1u64 << 53) as f64;
            xs.push((u - 0.5) * 2f64.powi((state % 60) as i32));
        }
        for x in xs {
            assert_eq!(floor(x), x.floor(), "floor({x:e})");
            assert_eq!(ceil(x), x.ceil(), "ceil({x:e})");
        }
        assert!(floor(f64::NAN).is_nan() && ceil(f64::NAN).is_nan());
        for x in [0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5, -2.5, 1e9, -1e9, 1.0 - f64::EPSILON, -f64::EPSILON] {
            assert_eq!(f64::from(ceil_small(x)), x.ceil(), "ceil_small({x:e})");
            assert_eq!(f64::from(floor_small(x)), x.floor(), "floor_small({x:e})");
        }
    }

    #[test]
    fn capsule_rows_match_point_tests() {
        let c = Capsule { a: Point2::new(20.3, 10.7), b: Point2::new(41.9, 33.2), radius: 4.6 };
        let shapes = HandShapes {
            palm: ConvexPolygon::from_convex(&[]),
            links: vec![[c, c, c]],
            forearm: None,
            geometry: HandGeometry::from_state(&HandModel::two_finger(), &two_finger_state()).expect("geometry"),
        };
        let mut mask = Mask::new(64, 48);
        shapes.draw(&mut mask);
        for j in 0..48 {
            for i in 0..64 {
                let p = Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
                if (c.segment_distance(p) - c.radius).abs() > 1e-9 {
                    assert_eq!(mask.get(i, j), c.contains(p), "({i}, {j})");
                }
            }
        }
        assert!((mask.count() as f64 - c.area()).abs() < 0.03 * c.area());
    }

    #[test]
    fn hull_and_polygon_rows() {
        let p = ConvexPolygon::hull(&[
            Point2::new(0.0, 0.0),
            Point2::new(10.0, 0.0),
            Point2::new(5.0, 2.0),
            Point2::new(10.0, 8.0),
            Point2::new(0.0, 8.0),
        ]);
        assert_eq!(p.vertices().len(), 4);
        assert!((p.area() - 80.0).abs() < 1e-12);
        assert!(p.contains(Point2::new(5.0, 5.0)) && !p.contains(Point2::new(11.0, 5.0)));
        let mut mask = Mask::new(20, 20);
        let shapes = HandShapes {
            palm: p,
            links: Vec::new(),
            forearm: None,
            geometry: HandGeometry::from_state(&HandModel::two_finger(), &two_finger_state()).expect("geometry"),
        };
        assert_eq!(shapes.draw(&mut mask), Some(PixelRect { i_min: 0, j_min: 0, i_max: 9, j_max: 7 }));
        assert_eq!(mask.count(), 80);
    }

    fn two_finger_state() -> Vec<f64> {
        let model = HandModel::two_finger();
        let l = model.layout();
        let mut x = vec![0.0; l.dim()];
        x[l.q(0)] = 1.0;
        x[l.tx()] = 40.0;
        x[l.ty()] = 60.0;
        for f in 0..2 {
            x[l.r(f, 1)] = 30.0;
            x[l.r(f, 2)] = 20.0;
            x[l.r(f, 3)] = 15.0;
        }
        x[l.palm_w()] = 40.0;
        x[l.palm_h()] = 50.0;
        x[l.palm_d()] = 10.0;
        x
    }

    #[test]
    fn bad_input_is_an_error() {
        let model = HandModel::two_finger();
        assert!(matches!(render_silhouette(&model, &[0.0; 3], 10, 10), Err(VisionError::Core { .. })));
        let bad = RenderConfig { width_scale: 0.0, ..RenderConfig::default() };
        assert!(matches!(
            render_silhouette_with(&model, &two_finger_state(), 10, 10, &bad),
            Err(VisionError::InvalidConfig { .. })
        ));
    }
}
