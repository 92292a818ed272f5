//! Rasterisation by rows: each convex shape's interval on a row in closed form, filled as
//! a slice.
//!
//! The intervals of up to [`BATCH`] rows are computed first, into two arrays, by loops
//! without a branch per row, and only then turned into pixel columns and handed on a batch
//! at a time (`shape_spans`). Each loop computes its rows' intervals bit for bit as the
//! per-row definitions [`CapsuleRows::interval`] and `PolygonRows::interval` do (the same
//! arithmetic in the same order; a select in place of each `if`; the tests compare every
//! row and every span with them). The rows of a batch are independent, so the processor
//! overlaps them and the compiler pairs two rows in one SIMD register, instead of waiting
//! on each row's chain of a square root, minima and a rounding. This is hand-written
//! rather than taken from a rasteriser crate (`imageproc::drawing` fills polygons and
//! circles into an image): the scorer needs the spans, not pixels, bit-identical to the
//! renderer's, for thousands of candidates per frame. Measured one candidate at a time
//! (`vision/spans_320x240`, and `rough_320x240`, `pipeline/frame_320x240`): BENCHMARKS.md,
//! "Pipeline ids".
//!
//! The branch-free minimum `if x < acc { x } else { acc }` equals `acc.min(x)` whenever
//! `acc` is not NaN, which holds: every accumulator starts at ±∞ and only ever takes a value
//! that compared below (above) it.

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

    /// The intervals of rows `j0, j0 + 1, …` (centres at `j + 0.5`) into `lo` and `hi` (as
    /// many as `lo` holds, at most [`BATCH`]); a row the capsule misses gets `lo > hi`. Bit
    /// for bit [`CapsuleRows::interval`].
    pub(super) fn fill(&self, j0: u32, lo: &mut [f64], hi: &mut [f64]) {
        if let Some(fast) = self.moderate() {
            fast.fill(j0, lo, hi);
            return;
        }
        // A link parallel to an image axis, of zero length or far out: row by row.
        for (k, (l, h)) in lo.iter_mut().zip(hi.iter_mut()).enumerate() {
            (*l, *h) = self.interval(row_centre(j0, k)).unwrap_or((f64::INFINITY, f64::NEG_INFINITY));
        }
    }

    /// The capsule for [`ModerateCapsule::fill`] if it has a rectangle with two sloped slabs
    /// and every number below [`MODERATE`].
    fn moderate(&self) -> Option<ModerateCapsule> {
        let [Slab::Sloped { lo: lo0, hi: hi0, slope: s0 }, Slab::Sloped { lo: lo1, hi: hi1, slope: s1 }] = self.slabs
        else {
            return None;
        };
        let (a, b, r2) = (self.a, self.b, self.r2);
        let numbers = [a.x, a.y, b.x, b.y, r2, lo0, hi0, s0, lo1, hi1, s1];
        (self.has_rect && numbers.iter().all(|x| x.abs() < MODERATE)).then_some(ModerateCapsule {
            a,
            b,
            r2,
            slabs: [(lo0, hi0, s0), (lo1, hi1, s1)],
        })
    }
}

/// A capsule with a rectangle between two sloped slabs and every number below [`MODERATE`]
/// ([`CapsuleRows::moderate`]).
#[derive(Debug, Clone, Copy)]
struct ModerateCapsule {
    a: Point2<f64>,
    b: Point2<f64>,
    r2: f64,
    /// `(lo, hi, slope)` of each slab, as [`Slab::Sloped`].
    slabs: [(f64, f64, f64); 2],
}

impl ModerateCapsule {
    /// [`CapsuleRows::fill`] without a branch per row. Every value is finite, save a disc's
    /// square root off the disc's rows (NaN), which `min_or(x, f64::MAX)` turns into "no
    /// disc" where [`CapsuleRows::interval`] tests `h2 ≥ 0`; `min_or` / `max_or` equal
    /// `f64::min` / `max` on the rest. A row without a disc or the rectangle ends with
    /// `lo = MAX > hi = MIN` instead of `∞ > −∞`: the same outcome, and no comparison with ∞
    /// for the compiler to expand into two. Not inlined, so that the loop is compiled on
    /// its own (as two rows at a time).
    #[inline(never)]
    fn fill(&self, j0: u32, lo: &mut [f64], hi: &mut [f64]) {
        let first = row_centre(j0, 0);
        for (k, (l, h)) in lo.iter_mut().zip(hi.iter_mut()).enumerate() {
            (*l, *h) = self.interval(batch_row_centre(first, k));
        }
    }

    /// The row at `v`: `(lo, hi)`, `lo > hi` if the row misses the capsule. (A function of
    /// its own: written inside the loop of [`ModerateCapsule::fill`], the compiler pairs the
    /// two discs of a row instead of two rows, with a branch per row.)
    #[inline]
    fn interval(&self, v: f64) -> (f64, f64) {
        let (a, b, r2) = (self.a, self.b, self.r2);
        let [(lo0, hi0, s0), (lo1, hi1, s1)] = self.slabs;
        let (dva, dvb) = (v - a.y, v - b.y);
        let (ra, rb) = ((r2 - dva * dva).sqrt(), (r2 - dvb * dvb).sqrt());
        let disc_lo = min_or(min_or(a.x - ra, f64::MAX), min_or(b.x - rb, f64::MAX));
        let disc_hi = max_or(max_or(a.x + ra, f64::MIN), max_or(b.x + rb, f64::MIN));
        let slab_lo = max_or(lo0 - s0 * dva, lo1 - s1 * dva);
        let slab_hi = min_or(hi0 - s0 * dva, hi1 - s1 * dva);
        let in_rect = slab_lo <= slab_hi;
        let lo = if in_rect { min_or(slab_lo, disc_lo) } else { disc_lo };
        let hi = if in_rect { max_or(slab_hi, disc_hi) } else { disc_hi };
        (lo, hi)
    }
}

/// A capsule whose coordinates, squared radius and slab terms all lie below this magnitude
/// takes [`CapsuleRows::fill`]'s shorter path: its row arithmetic (rows below 2^17) can
/// neither overflow nor make a NaN other than a disc's square root off the disc.
const MODERATE: f64 = 1e100;

/// `x < y ? x : y`: `f64::min` for non-NaN operands, `y` when either is NaN (one SIMD
/// minimum on x86-64).
#[inline]
fn min_or(x: f64, y: f64) -> f64 {
    if x < y {
        x
    } else {
        y
    }
}

/// `x > y ? x : y`, as [`min_or`].
#[inline]
fn max_or(x: f64, y: f64) -> f64 {
    if x > y {
        x
    } else {
        y
    }
}

/// Rows per batch of [`shape_spans`].
pub(super) const BATCH: usize = 32;

/// The centre of row `j0 + k`: `f64::from(j0 + k) + 0.5`.
#[inline]
fn row_centre(j0: u32, k: usize) -> f64 {
    f64::from(j0 + k as u32) + 0.5
}

/// The centre of row `j0 + k` for `k < BATCH` as `row_centre`, computed as `(j0 + 0.5) + k`
/// from a signed count, which the compiler vectorises (a `u32` conversion it does not):
/// both are exact for any row below 2^52.
#[inline]
fn batch_row_centre(first_centre: f64, k: usize) -> f64 {
    first_centre + f64::from(k as i32)
}

/// `acc.min(x)` where `take`, `acc` otherwise (`acc` never NaN: see the module docs).
#[inline]
fn select_min(take: bool, acc: f64, x: f64) -> f64 {
    // `&`, not `&&`: no branch, so the loops stay vectorisable.
    if take & (x < acc) {
        x
    } else {
        acc
    }
}

/// `acc.max(x)` where `take`, `acc` otherwise.
#[inline]
fn select_max(take: bool, acc: f64, x: f64) -> f64 {
    if take & (x > acc) {
        x
    } else {
        acc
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
    /// The u-interval of the row at height `v`, if the row meets the polygon: the definition
    /// that [`PolygonRows::fill`] computes a batch of rows at a time.
    #[cfg(test)]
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

    /// As [`CapsuleRows::fill`], bit for bit `PolygonRows::interval`: the edges one after
    /// another, each over the batch's rows it can meet ([`rows_met`]), skipping an edge
    /// that lies wholly above or below them. (An edge of a convex polygon meets a fraction
    /// of its rows, so most of a batch's rows take two or three edges instead of all: own
    /// instructions per tracked frame of `fixtures/two_finger` 1.68 → 1.30 M.)
    pub(super) fn fill(&self, j0: u32, lo: &mut [f64], hi: &mut [f64]) {
        lo.fill(f64::INFINITY);
        hi.fill(f64::NEG_INFINITY);
        let first = row_centre(j0, 0);
        let last = batch_row_centre(first, lo.len().saturating_sub(1));
        for e in &self.edges[..self.len] {
            if e.vmax < first || e.vmin > last {
                continue;
            }
            let (k0, k1) = rows_met(e.vmin, e.vmax, first, lo.len());
            for (k, (l, h)) in (k0..).zip(lo[k0..k1].iter_mut().zip(hi[k0..k1].iter_mut())) {
                let v = batch_row_centre(first, k);
                let meets = !(v < e.vmin || v > e.vmax);
                let (u0, u1) = if e.flat {
                    (e.x0, e.x1)
                } else {
                    let u = e.x0 + e.slope * (v - e.y0);
                    (u, u)
                };
                *l = select_min(meets, *l, u0);
                *h = select_max(meets, *h, u1);
            }
        }
    }
}

/// The rows `k0..k1` of a batch of `n` rows (centres `first + k`) that an edge over
/// `vmin..=vmax` may meet: every row it meets lies among them (with up to two more at each
/// end), so the rows left out are those the edge's own test would pass over. All `n` rows
/// for bounds that are not finite or far out (where the test itself decides).
#[inline]
fn rows_met(vmin: f64, vmax: f64, first: f64, n: usize) -> (usize, usize) {
    let (a, b) = (vmin - first, vmax - first);
    if !(a.abs() < ROWS_MET_LIMIT && b.abs() < ROWS_MET_LIMIT) {
        return (0, n);
    }
    // Row k < ⌊a⌋ − 1 lies below vmin, row k ≥ ⌈b⌉ + 2 above vmax, whatever the rounding
    // of a and b (an ulp at these magnitudes is far below 1).
    let k1 = ((ceil(b) + 2.0).max(0.0) as usize).min(n);
    let k0 = ((floor(a) - 1.0).max(0.0) as usize).min(k1);
    (k0, k1)
}

/// [`rows_met`] narrows an edge's rows only when its bounds lie within this many px of the
/// batch (rows are below 2^17; polygons of a hand in an image are far inside).
const ROWS_MET_LIMIT: f64 = 1e9;

/// The pixel spans of one convex shape with rows in `range` (v, px) in a `w × h` image, its
/// row intervals (u, px) filled a batch at a time by `fill(j0, lo, hi)` (a row the shape
/// misses with `lo > hi`): a pixel is in when its centre is. Passes each batch of rows
/// `j0, j0 + 1, …` to `batch(j0, first, last)`: row `j0 + k` holds pixels
/// `first[k]..=last[k]`, none where `first[k] > last[k]`.
#[inline]
pub(super) fn shape_spans(
    range: (f64, f64),
    w: f64,
    h: f64,
    fill: impl Fn(u32, &mut [f64], &mut [f64]),
    batch: &mut impl FnMut(u32, &[i32], &[i32]),
) {
    let j0 = ceil(range.0 - 0.5).max(0.0);
    let j1 = floor(range.1 - 0.5).min(h - 1.0);
    if !(j0 <= j1) {
        return;
    }
    let w_last = w - 1.0;
    let (mut lo, mut hi) = ([0.0; BATCH], [0.0; BATCH]);
    let (mut first_col, mut last_col) = ([0i32; BATCH], [0i32; BATCH]);
    let (first, end) = (j0 as u32, j1 as u32 + 1);
    for start in (first..end).step_by(BATCH) {
        let n = (end - start).min(BATCH as u32) as usize;
        let (lo, hi) = (&mut lo[..n], &mut hi[..n]);
        fill(start, lo, hi);
        // ceil / floor of the clamped value: the clamp bounds are integers, so this is the
        // clamp of the ceil / floor (intervals are finite, or ±∞ / ±MAX on a missed row):
        // the first column is `ceil(lo − 0.5)` clamped to `0..=w`, the last `floor(hi −
        // 0.5)` clamped to `−1..=w − 1`, both clamps done on the float (the same integers
        // as clamping to `−1..=w` there and to `0` resp. `w − 1` after the conversion,
        // without two integer selects per row). A missed row (`lo > hi`) gets `first >
        // last`: `ceil(x) > floor(y)` for `x > y`, the clamp keeps that order where it
        // moves either, and the two ranges part the cases where both would clamp alike.
        for ((i0, i1), (&lo, &hi)) in first_col.iter_mut().zip(last_col.iter_mut()).zip(lo.iter().zip(hi.iter())) {
            *i0 = ceil_small((lo - 0.5).clamp(0.0, w));
            *i1 = floor_small((hi - 0.5).clamp(-1.0, w_last));
        }
        batch(start, &first_col[..n], &last_col[..n]);
    }
}

/// `x.ceil()` as an integer for |x| < 2^31, branch-free and without a float-to-integer
/// conversion: `x + ROUNDING` is `ROUNDING` plus `x` rounded to an integer (exactly, for
/// |x| < 2^51), one up where that fell below `x`, and that integer is the low 32 bits of
/// the sum's representation (two's complement). Rust's `x as i32` saturates and maps NaN
/// to 0, which costs a compare and a select per value after the conversion and keeps the
/// compiler from converting a batch of rows two at a time; this is plain float arithmetic
/// and a bit cast (`shape_spans` converts every row of every shape of every candidate).
#[inline]
pub(super) fn ceil_small(x: f64) -> i32 {
    let t = x + ROUNDING;
    // `t + 1` or `t + 0`, as a masked add rather than a select of two sums.
    let c = t + if t - ROUNDING < x { 1.0 } else { 0.0 };
    c.to_bits() as i32
}

/// `x.floor()` as an integer for |x| < 2^31, as [`ceil_small`].
#[inline]
pub(super) fn floor_small(x: f64) -> i32 {
    let t = x + ROUNDING;
    let f = t - if t - ROUNDING > x { 1.0 } else { 0.0 };
    f.to_bits() as i32
}

/// 1.5 · 2^52: a sum with it of any |x| < 2^51 lies in [2^52, 2^53), where the floats are
/// the integers, so the sum is rounded to an integer and its mantissa's low bits hold it.
const ROUNDING: f64 = 6_755_399_441_055_744.0;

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
