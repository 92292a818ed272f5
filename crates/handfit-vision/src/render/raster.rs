//! Rasterisation by rows: each convex shape's interval on a row in closed form, filled as
//! a slice.

use nalgebra::Point2;

/// One of a capsule's two slabs as seen along a row: the u-range `lo − slope·t ..= hi −
/// slope·t` at `t = v − a.y` (`Sloped`), or a condition on the row alone (`Level`: the
/// row is inside when `lower ≤ ky·t ≤ upper`).
#[derive(Debug, Clone, Copy)]
pub(super) enum Slab {
    Sloped { lo: f64, hi: f64, slope: f64 },
    Level { ky: f64, lower: f64, upper: f64 },
}

/// A capsule's row intervals with the per-capsule work (direction, normal, divisions) done
/// once ([`Capsule::rows`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct CapsuleRows {
    pub(super) a: Point2<f64>,
    pub(super) b: Point2<f64>,
    pub(super) r2: f64,
    pub(super) has_rect: bool,
    pub(super) slabs: [Slab; 2],
}

impl CapsuleRows {
    /// The u-interval of the row at height `v`: the union of the two end discs' and the
    /// rectangle's intervals (one interval: the capsule is convex).
    #[inline]
    pub(super) fn interval(&self, v: f64) -> Option<(f64, f64)> {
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
pub(super) struct Edge {
    pub(super) vmin: f64,
    pub(super) vmax: f64,
    pub(super) flat: bool,
    pub(super) x0: f64,
    pub(super) x1: f64,
    pub(super) y0: f64,
    pub(super) slope: f64,
}

/// A convex polygon's row intervals with the edge slopes computed once
/// ([`ConvexPolygon::rows`]); no edges for fewer than 3 vertices.
#[derive(Debug, Clone, Copy)]
pub(super) struct PolygonRows {
    pub(super) edges: [Edge; 8],
    pub(super) len: usize,
}

impl PolygonRows {
    /// The u-interval of the row at height `v`, if the row meets the polygon.
    #[inline]
    pub(super) fn interval(&self, v: f64) -> Option<(f64, f64)> {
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
pub(super) fn shape_spans(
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
pub(super) fn ceil_small(x: f64) -> i32 {
    let t = x as i32;
    t + i32::from(f64::from(t) < x)
}

/// `x.floor()` as an integer for |x| < 2^31, branch-free.
#[inline]
pub(super) fn floor_small(x: f64) -> i32 {
    let t = x as i32;
    t - i32::from(f64::from(t) > x)
}

/// Below this magnitude an f64 rounds exactly through `i64` (2^52: every larger f64 is an
/// integer).
pub(super) const EXACT_INTEGER: f64 = 4_503_599_627_370_496.0;

/// `x.floor()` without the libm call that baseline x86-64 (no SSE4.1 `roundsd`) makes;
/// the same value for every input (NaN and huge values go to `f64::floor`).
#[inline]
pub(super) fn floor(x: f64) -> f64 {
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
pub(super) fn ceil(x: f64) -> f64 {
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
