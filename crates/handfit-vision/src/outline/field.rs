//! The silhouette's signed distance field and its sampled boundary ([`SilhouetteField`]).

use nalgebra::{Point2, Vector2};

use crate::mask::Mask;

/// The silhouette's boundary as unit pixel edges in a spatial grid, for exact signed
/// distances (px; negative inside), and points sampled along it: what [`OutlineResiduals`](super::OutlineResiduals)
/// measures against.
///
/// Hand-written rather than imageproc's `euclidean_squared_distance_transform`: the
/// residuals need the distance only within [`OutlineConfig::max_distance_px`](super::OutlineConfig::max_distance_px) of the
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
    pub(super) fn near_frame(&self, p: Point2<f64>, margin: f64) -> bool {
        p.x < margin || p.y < margin || p.x > f64::from(self.width) - margin || p.y > f64::from(self.height) - margin
    }
}
