//! The shapes a state draws: capsules for the links, convex polygons for the palm and the
//! forearm, and [`HandShapes`], all of them for one state.

use handfit_core::geometry::HandGeometry;
use handfit_core::model::HandModel;
use nalgebra::{Point2, Vector2};

use crate::error::{Result, VisionError};
use crate::mask::{Mask, PixelRect};

use super::raster::{shape_spans, CapsuleRows, Edge, PolygonRows, Slab};
use super::{ForearmConfig, RenderConfig};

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
    pub(super) fn rows(&self) -> CapsuleRows {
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

    pub(super) fn v_range(&self) -> (f64, f64) {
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
    pub(super) fn rows(&self) -> PolygonRows {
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

    pub(super) fn v_range(&self) -> (f64, f64) {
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
        let mut shapes = Self { geometry, ..Self::empty() };
        shapes.shapes_from_geometry(model, config);
        shapes
    }

    /// No shapes (an empty palm, no link), to be filled by [`HandShapes::set_from_state`].
    pub fn empty() -> Self {
        Self {
            palm: ConvexPolygon::from_convex(&[]),
            links: Vec::new(),
            forearm: None,
            geometry: HandGeometry::empty(),
        }
    }

    /// The shapes of state `x` of `model` into `self`, reusing its buffers (`config` assumed
    /// valid, as [`HandShapes::from_geometry`]): once they hold the model's fingers, no
    /// allocation. The same shapes as [`HandShapes::new`], bit for bit.
    ///
    /// # Errors
    /// [`VisionError::Core`] if `x` does not fit the model (wrong length, not finite); `self`
    /// is then left as it was.
    pub fn set_from_state(&mut self, model: &HandModel, x: &[f64], config: &RenderConfig) -> Result<()> {
        self.geometry
            .set_from_state(model, x)
            .map_err(|source| VisionError::Core { context: "render: the state does not fit the model", source })?;
        self.shapes_from_geometry(model, config);
        Ok(())
    }

    /// The palm, links and forearm of `self.geometry`.
    fn shapes_from_geometry(&mut self, model: &HandModel, config: &RenderConfig) {
        let geometry = &self.geometry;
        // The scale the widths are drawn at: the state's, or the config's held one.
        let s = config.held_scale.unwrap_or(geometry.scale);
        self.palm = ConvexPolygon::hull(&geometry.palm_corners.map(Point2::from));
        self.links.clear();
        self.links.extend(model.fingers.iter().zip(&geometry.joints).map(|(spec, p)| {
            let cap = |k: usize| Capsule {
                a: Point2::from(p[k - 1]),
                b: Point2::from(p[k]),
                radius: 0.5 * s * spec.widths[k - 1] * config.width_scale,
            };
            [cap(1), cap(2), cap(3)]
        }));
        self.forearm = config.forearm.map(|f| forearm_band(geometry, &f));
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
        self.for_each_row_batch(width, height, |j0, first, last| {
            for ((j, &i0), &i1) in (j0..).zip(first).zip(last) {
                if i0 <= i1 {
                    span(j, i0 as u32, i1 as u32);
                }
            }
        });
    }

    /// [`HandShapes::for_each_span`] by batches of rows, shape by shape:
    /// `batch(j0, first, last)` for rows `j0, j0 + 1, …` of one shape, row `j0 + k` with
    /// pixels `first[k]..=last[k]` (none where `first[k] > last[k]`). What the scorer takes,
    /// so that its per-row bookkeeping is hoisted out of the row loop.
    pub(crate) fn for_each_row_batch(&self, width: u32, height: u32, mut batch: impl FnMut(u32, &[i32], &[i32])) {
        let (w, h) = (f64::from(width), f64::from(height));
        let palm = self.palm.rows();
        shape_spans(self.palm.v_range(), w, h, |j, lo, hi| palm.fill(j, lo, hi), &mut batch);
        if let Some(f) = &self.forearm {
            let forearm = f.rows();
            shape_spans(f.v_range(), w, h, |j, lo, hi| forearm.fill(j, lo, hi), &mut batch);
        }
        for c in self.links.iter().flatten() {
            let link = c.rows();
            shape_spans(c.v_range(), w, h, |j, lo, hi| link.fill(j, lo, hi), &mut batch);
        }
    }
}

/// The forearm band of `geometry`: from the wrist along the projected −x axis.
pub(super) fn forearm_band(g: &HandGeometry, f: &ForearmConfig) -> ConvexPolygon {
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
