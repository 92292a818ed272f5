//! The palm when a forearm enters the image: the largest inscribed circle *beyond* the
//! wrist's narrowing, seen from the forearm's cut by the image frame.
//!
//! The largest inscribed circle of the whole silhouette is the palm's only while the palm
//! is the widest part. A palm seen nearly edge-on (its thickness toward the camera's side)
//! is narrower than a forearm that widens toward the elbow, and the largest circle then
//! sits in the forearm. Walking into the silhouette from the cut, the half-width (the
//! largest inside distance at each geodesic distance from the cut) shrinks along the
//! forearm to the wrist, grows again over the palm and falls off along the fingers. The
//! narrowings cut that profile into bulges; a largest circle held next to the cut, with a
//! narrowing beyond it, is the forearm's, and the palm is the largest circle of the
//! heaviest bulge beyond the first narrowing ([`palm_levels`]).
//!
//! Cost: one inside distance transform and one geodesic walk (Dijkstra on the 8-connected
//! foreground, with a bucket queue) per frame with a forearm, linear in the silhouette's pixels.

use super::distance::InsideDistance;
use super::palm::{palm_from_peak, Palm};
use super::section::running_median;
use super::wrist::Forearm;
use super::Contour;
use crate::geometry::Pixel;
use crate::mask::Mask;

/// Chamfer weights of an axis-parallel and a diagonal step (5–7: at most 8 % longer than
/// Euclidean; the levels only need to cross the silhouette, not to be exact).
const STEP_AXIS: u32 = 5;
const STEP_DIAGONAL: u32 = 7;

/// A widening after a narrowing counts when the half-width grows by at least this much, px…
const MIN_RISE_PX: f64 = 1.0;
/// …and by at least this fraction of the narrowing's half-width.
const MIN_RISE_FRACTION: f64 = 0.1;
/// A bulge beyond a narrowing can be the palm only if its half-width reaches this
/// fraction of the largest before the narrowing (a bump along a finger cannot).
const PALM_MIN_FRACTION: f64 = 0.5;
/// The largest circle is the forearm's only if its centre lies within this many of its
/// radii…
const NEAR_CUT_RADII: f64 = 1.5;
/// …plus this many px of the cut (geodesically).
const NEAR_CUT_PX: f64 = 2.0;
/// Running-median window of the half-width profile, px (odd).
const PROFILE_SMOOTHING: usize = 5;

/// The foreground pixels of the cut: the contour points along the forearm's arc that are
/// in the mask (the geodesic walk's seeds).
fn cut_pixels<'a>(mask: &'a Mask, contour: &'a Contour, forearm: &Forearm) -> impl Iterator<Item = Pixel> + 'a {
    let n = contour.len();
    let start = forearm.arc.start;
    (0..forearm.arc.len(n)).map(move |k| contour.pixels()[(start + k) % n]).filter(|&p| mask.at(p))
}

/// Geodesic distances from the cut ([`geodesic_from_cut`]) over the mask's bounding box
/// (framed by one pixel on each side): every pixel the walk can reach (the foreground) lies
/// in it, so the image around it need neither be stored nor scanned.
#[derive(Debug, Clone, PartialEq)]
struct Geodesic<'a> {
    /// Top-left pixel of the box (may lie outside the image, by one).
    i0: i32,
    j0: i32,
    /// Box width, px (0 for an empty mask).
    w: usize,
    /// `dist[(j − j0) · w + (i − i0)]`, px (chamfer 5–7); `u32::MAX` where not reached.
    dist: &'a [u32],
}

impl Geodesic<'_> {
    /// The distance at pixel `p`; `u32::MAX` where not reached (and outside the box).
    fn at(&self, p: Pixel) -> u32 {
        let (c, r) = (p.i - self.i0, p.j - self.j0);
        if c < 0 || r < 0 || c as usize >= self.w {
            return u32::MAX;
        }
        self.dist.get(r as usize * self.w + c as usize).copied().unwrap_or(u32::MAX)
    }

    /// The pixels reached, in row-major order, with their distances.
    fn reached(&self) -> impl Iterator<Item = (Pixel, u32)> + '_ {
        let w = self.w.max(1);
        self.dist
            .iter()
            .enumerate()
            .filter(|(_, &g)| g != u32::MAX)
            .map(move |(at, &g)| (Pixel::new(self.i0 + (at % w) as i32, self.j0 + (at / w) as i32), g))
    }
}

/// Geodesic distance from the cut to every foreground pixel of the palm's component, in
/// px (chamfer 5–7), over the mask's bounding box.
///
/// Dijkstra's walk with a bucket queue (Dial's algorithm) instead of a binary heap: the
/// steps weigh 5 or 7, so every distance waiting in the queue lies within 7 of the one
/// being taken, and [`BUCKETS`] buckets indexed by distance modulo their count hold them
/// in order. The distances are the same as the heap's (shortest paths are unique as
/// numbers, whatever order ties are taken in); the walk is linear in the pixels instead of
/// linear-logarithmic: a tracked frame of `fixtures/two_finger` takes 2.2 % fewer
/// instructions (38.27 → 37.43 M, `python3 benches/instructions.py`; records identical).
/// Held on the bounding box rather than the whole image, the distances are written and
/// scanned over the box's pixels only (see [`Geodesic`]); the box is framed by one row and
/// column of background on each side, with the foreground copied into it, so a neighbour is
/// one offset from its pixel and needs no test against the image's edges. Both together:
/// `palm_beyond_forearm`'s own instructions per tracked frame of `fixtures/two_finger`
/// 2.87 → 1.55 M (records identical). Hand-written rather than a graph crate's Dijkstra
/// (`petgraph`) for the same reason as the bucket queue: the graph is the mask itself, and
/// building it as nodes and edges would cost more than the walk.
///
/// The framed foreground and the distances are written into the caller's buffers
/// ([`GeodesicScratch`]), so that a frame allocates neither.
fn geodesic_from_cut<'a>(
    mask: &Mask,
    contour: &Contour,
    forearm: &Forearm,
    scratch: &'a mut GeodesicScratch,
) -> Geodesic<'a> {
    let GeodesicScratch { inside, dist } = scratch;
    let Some(bb) = mask.bounding_box() else {
        return Geodesic { i0: 0, j0: 0, w: 0, dist: &[] };
    };
    // The framed box: columns i0..i0 + w, rows j0..j0 + h.
    let (i0, j0) = (bb.i_min as i32 - 1, bb.j_min as i32 - 1);
    let w = (bb.i_max - bb.i_min + 3) as usize;
    let h = (bb.j_max - bb.j_min + 3) as usize;
    let index = |i: i32, j: i32| (j - j0) as usize * w + (i - i0) as usize;
    inside.clear();
    inside.resize(w * h, false);
    let (data, stride) = (mask.as_slice(), mask.width() as usize);
    for j in bb.j_min as usize..=bb.j_max as usize {
        let row = &data[j * stride + bb.i_min as usize..=j * stride + bb.i_max as usize];
        let at = index(bb.i_min as i32, j as i32);
        inside[at..at + row.len()].copy_from_slice(row);
    }
    let (ws, axis, diagonal) = (w as isize, STEP_AXIS, STEP_DIAGONAL);
    let neighbours = [
        (1, axis),
        (-1, axis),
        (ws, axis),
        (-ws, axis),
        (ws + 1, diagonal),
        (-ws + 1, diagonal),
        (ws - 1, diagonal),
        (-ws - 1, diagonal),
    ];
    dist.clear();
    dist.resize(w * h, u32::MAX);
    let mut buckets: [Vec<usize>; BUCKETS] = Default::default();
    let mut waiting = 0usize;
    for p in cut_pixels(mask, contour, forearm) {
        let at = index(p.i, p.j);
        if dist[at] != 0 {
            dist[at] = 0;
            buckets[0].push(at);
            waiting += 1;
        }
    }
    let mut d = 0u32;
    while waiting > 0 {
        let slot = d as usize % BUCKETS;
        while let Some(at) = buckets[slot].pop() {
            waiting -= 1;
            if dist[at] != d {
                continue; // reached more cheaply since it was queued
            }
            for (offset, step) in neighbours {
                // Within the framed box: `at` is foreground, so never on its frame.
                let q = at.wrapping_add_signed(offset);
                if !inside[q] {
                    continue;
                }
                let nd = d + step;
                if nd < dist[q] {
                    dist[q] = nd;
                    buckets[nd as usize % BUCKETS].push(q);
                    waiting += 1;
                }
            }
        }
        d += 1;
    }
    Geodesic { i0, j0, w, dist }
}

/// The buffers of [`geodesic_from_cut`] (their contents are overwritten), kept by the
/// caller from frame to frame.
#[derive(Debug, Clone, Default)]
pub(crate) struct GeodesicScratch {
    /// The framed box's foreground.
    inside: Vec<bool>,
    /// The framed box's distances ([`Geodesic::dist`]).
    dist: Vec<u32>,
}

impl GeodesicScratch {
    /// Whether no walk has used the buffers yet.
    #[cfg(test)]
    pub(crate) fn is_empty(&self) -> bool {
        self.dist.is_empty()
    }
}

/// The bucket queue's length: one more than the longest step, so that the distances
/// waiting (all within [`STEP_DIAGONAL`] of the one being taken) fall in distinct buckets.
const BUCKETS: usize = STEP_DIAGONAL as usize + 1;

/// Whether the largest circle's centre can be near the cut in the sense of
/// [`palm_beyond_forearm`], from a lower bound of its geodesic distance: a chamfer 5–7 path
/// is never shorter than 0.9899 × its Euclidean length (the diagonal's 7/(5√2)), and no
/// path is shorter than the straight line to the nearest pixel of the cut. `false` means
/// `palm_beyond_forearm` returns `None` for sure, so the caller can skip the inside
/// distance transform and the geodesic walk (most frames: the palm is well inside).
pub(crate) fn may_lie_next_to_cut(mask: &Mask, contour: &Contour, forearm: &Forearm, palm: &Palm) -> bool {
    let centre = Pixel::containing(palm.centre);
    let nearest = cut_pixels(mask, contour, forearm)
        .map(|p| f64::from(p.i - centre.i).hypot(f64::from(p.j - centre.j)))
        .fold(f64::INFINITY, f64::min);
    // level = ⌊g/5⌋ ≥ g/5 − 1 ≥ 0.9899·nearest − 1.
    let min_diag_ratio = f64::from(STEP_DIAGONAL) / (f64::from(STEP_AXIS) * std::f64::consts::SQRT_2);
    min_diag_ratio * nearest - 1.0 <= NEAR_CUT_RADII * palm.radius + NEAR_CUT_PX
}

/// The palm beyond the wrist's narrowing if `palm` (the largest inscribed circle) lies in
/// the forearm; `None` if it does not (or nothing lies beyond a narrowing).
///
/// `dist` is the mask's inside distance; `plateau_px` as for
/// [`palm_from_distance`](super::palm_from_distance).
pub(crate) fn palm_beyond_forearm(
    mask: &Mask,
    dist: &InsideDistance,
    contour: &Contour,
    forearm: &Forearm,
    palm: &Palm,
    plateau_px: f64,
    scratch: &mut GeodesicScratch,
) -> Option<Palm> {
    let geo = geodesic_from_cut(mask, contour, forearm, scratch);
    let level = |g: u32| (g / STEP_AXIS) as usize;
    let top = geo.reached().map(|(_, g)| level(g)).max()?;
    // Half-width profile: the largest inside distance at each geodesic level.
    let mut half = vec![0.0f64; top + 1];
    for (p, g) in geo.reached() {
        let d = dist.distance(p.i, p.j);
        let b = &mut half[level(g)];
        *b = b.max(d);
    }
    let half = running_median(&half, PROFILE_SMOOTHING);
    // From the cut inward: forearm, wrist (the first narrowing), palm, fingers; fingers
    // touching in the view (their gap filled with the silhouette's holes) or a notch in
    // the forearm's edge make more bulges: the palm is the largest beyond the wrist.
    let bulge = palm_levels(&half)?;
    let centre = Pixel::containing(palm.centre);
    let g_palm = if mask.at(centre) { geo.at(centre) } else { u32::MAX };
    // A forearm's largest circle is held next to the cut (the forearm widens toward it);
    // one farther in, or already in the palm's bulge, is left as it is.
    let near_cut = g_palm != u32::MAX && (level(g_palm) as f64) <= NEAR_CUT_RADII * palm.radius + NEAR_CUT_PX;
    if !near_cut || bulge.contains(&level(g_palm)) {
        return None;
    }
    let in_bulge = |g: u32| g != u32::MAX && bulge.contains(&level(g));
    let beyond = |p: Pixel| -> bool { mask.at(p) && in_bulge(geo.at(p)) };
    let (width, height) = (i64::from(mask.width()), i64::from(mask.height()));
    let mut best: Option<(Pixel, f64, bool)> = None;
    for (p, g) in geo.reached() {
        if !in_bulge(g) {
            continue;
        }
        let d2 = dist.squared(p.i, p.j);
        let (i, j) = (i64::from(p.i), i64::from(p.j));
        let frame = (i + 1).min(j + 1).min(width - i).min(height - j) as f64;
        let inside = d2 < frame * frame;
        // Circles clear of the image frame first, then the larger.
        if best.is_none_or(|(_, b2, b_in)| (inside && !b_in) || (inside == b_in && d2 > b2)) {
            best = Some((p, d2, inside));
        }
    }
    let (peak, best_sq, _) = best?;
    let lookup = |q: Pixel| if beyond(q) { dist.squared(q.i, q.j) } else { 0.0 };
    Some(palm_from_peak(mask, peak, best_sq, lookup, plateau_px))
}

/// The smallest change of the half-width that counts as a widening or a narrowing, px.
fn significant(half_width: f64) -> f64 {
    MIN_RISE_PX.max(MIN_RISE_FRACTION * half_width)
}

/// The levels of the narrowings of the half-width profile `half` (level 0 at the cut):
/// local minima followed by a widening of at least [`significant`] of the minimum to at
/// least [`PALM_MIN_FRACTION`] of the largest half-width before them, after a fall of
/// [`significant`] from the maximum before them (hysteresis, so that the noise of a rising
/// or falling flank is no narrowing). The profile starts rising: the inside distance
/// counts the image frame as background, so it climbs away from the cut.
fn narrowings(half: &[f64]) -> Vec<usize> {
    let mut found = Vec::new();
    // Falling: the running minimum (level, value); rising: the running maximum.
    let mut low = (0, 0.0);
    let mut high = f64::NEG_INFINITY;
    let mut falling = false;
    for (b, &v) in half.iter().enumerate() {
        if falling {
            if v < low.1 {
                low = (b, v);
            } else if v >= low.1 + significant(low.1) {
                let before = half[..low.0].iter().copied().fold(0.0, f64::max);
                if peak_after(half, low.0) >= PALM_MIN_FRACTION * before {
                    found.push(low.0);
                }
                falling = false;
                high = v;
            }
        } else if v > high {
            high = v;
        } else if v <= high - significant(high) {
            falling = true;
            low = (b, v);
        }
    }
    found
}

/// The largest half-width beyond level `from` up to the next significant fall.
fn peak_after(half: &[f64], from: usize) -> f64 {
    let mut high = f64::NEG_INFINITY;
    for &v in &half[from..] {
        if v > high {
            high = v;
        } else if v <= high - significant(high) {
            break;
        }
    }
    high
}

/// The palm's stretch of levels: of the bulges between consecutive narrowings (the last
/// one open-ended) the one of largest sum of squared half-widths over its levels (the
/// area its inscribed circles sweep, with width weighing more than length); before the
/// first narrowing lies the forearm. `None` without a narrowing. Neither width nor length
/// alone: two fingers touching in the view can make a blob as wide as a palm seen
/// edge-on (but shorter), or one longer than the palm (but narrower), and a notch in the
/// forearm's edge makes a short bulge before the wrist.
fn palm_levels(half: &[f64]) -> Option<std::ops::Range<usize>> {
    let cuts = narrowings(half);
    let first = *cuts.first()?;
    let ends = cuts.iter().skip(1).copied().chain(std::iter::once(half.len()));
    let bulges = std::iter::once(first).chain(cuts.iter().skip(1).copied()).zip(ends).map(|(a, b)| a + 1..b);
    let area = |r: &std::ops::Range<usize>| half[r.clone()].iter().map(|h| h * h).sum::<f64>();
    bulges.filter(|r| !r.is_empty()).max_by(|a, b| area(a).total_cmp(&area(b)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::{features_from_mask, inside_distance_from_mask, FeatureConfig, ForearmCut};

    /// A hand pointing right: a forearm from the left border widening toward it (half-width
    /// 9 px at the wrist, 20 px at the border), a palm of half-width `palm_half` from
    /// u = 110 to 160, two fingers.
    fn side_view(palm_half: f64) -> Mask {
        Mask::from_fn(240, 160, |i, j| {
            let (u, v) = (f64::from(i) + 0.5, f64::from(j) + 0.5);
            let arm = u < 110.0 && (v - 80.0).abs() < 9.0 + 11.0 * (110.0 - u) / 110.0;
            let palm = (110.0..160.0).contains(&u) && (v - 80.0).abs() < palm_half;
            let finger = |c: f64| (160.0..200.0).contains(&u) && (v - c).abs() < 3.5;
            arm || palm || finger(80.0 - palm_half + 5.0) || finger(80.0 + palm_half - 5.0)
        })
    }

    #[test]
    fn a_palm_narrower_than_the_forearm_is_found_beyond_the_wrist() {
        let mask = side_view(14.0);
        let dist = inside_distance_from_mask(&mask);
        // The largest circle of the whole silhouette is the forearm's…
        assert!(dist.argmax_inside_frame(240, 160).is_some_and(|(p, _)| p.i < 100));
        // …the features' palm is the palm's, with the cut on the frame or inside it.
        for cut in [ForearmCut::Frame, ForearmCut::Inside] {
            assert_palm_beyond_the_wrist(&mask, &FeatureConfig { forearm_cut: cut, ..FeatureConfig::default() });
        }
    }

    #[test]
    fn a_bitten_frame_column_keeps_the_palm_beyond_the_wrist_with_the_cut_inside() {
        // The frame column and the one beside it bitten across the forearm's middle (28 of
        // its 40 px): on the frame, 6 px are left on either side, short of 0.9 R.
        let base = side_view(14.0);
        let mask = Mask::from_fn(240, 160, |i, j| base.get(i as i32, j as i32) && !(i < 2 && (66..94).contains(&j)));
        let frame = FeatureConfig { forearm_cut: ForearmCut::Frame, ..FeatureConfig::default() };
        let on_frame = features_from_mask(&mask, &frame).expect("features");
        assert!(on_frame.forearm.is_none(), "{:?}", on_frame.forearm);
        let cfg = FeatureConfig { forearm_cut: ForearmCut::Inside, ..FeatureConfig::default() };
        assert_palm_beyond_the_wrist(&mask, &cfg);
    }

    /// The palm (half-width 14) and wrist of [`side_view`]`(14.0)`, found with `cfg`.
    fn assert_palm_beyond_the_wrist(mask: &Mask, cfg: &FeatureConfig) {
        let f = features_from_mask(mask, cfg).expect("features");
        assert!((f.palm.centre.x - 135.0).abs() < 12.0 && (f.palm.centre.y - 80.0).abs() < 1.0, "{:?}", f.palm);
        assert!((f.palm.radius - 14.0).abs() < 1.0, "{:?}", f.palm);
        let wrist = f.wrist.expect("wrist");
        assert!((wrist.point.x - 110.0).abs() < 6.0, "{wrist:?}");
        assert_eq!(f.protrusions.len(), 2, "{:?}", f.protrusions);
    }

    #[test]
    fn a_palm_wider_than_the_forearm_is_left_as_it_is() {
        let mask = side_view(24.0);
        let dist = inside_distance_from_mask(&mask);
        let f = features_from_mask(&mask, &FeatureConfig::default()).expect("features");
        let contour = &f.contour;
        let forearm = f.forearm.as_ref().expect("forearm");
        let mut scratch = GeodesicScratch::default();
        assert!(palm_beyond_forearm(&mask, &dist, contour, forearm, &f.palm, 1.0, &mut scratch).is_none());
        assert!((f.palm.centre.x - 135.0).abs() < 2.0 && (f.palm.radius - 24.0).abs() < 1.0, "{:?}", f.palm);
    }

    #[test]
    fn the_cheap_bound_never_skips_a_palm_next_to_the_cut() {
        // Wherever the geodesic test would call the largest circle "next to the cut", the
        // Euclidean lower bound must say it may be: try the real palm and circles moved
        // along the hand (from the cut to the fingers) on both views.
        for half in [14.0, 24.0] {
            let mask = side_view(half);
            let f = features_from_mask(&mask, &FeatureConfig::default()).expect("features");
            let forearm = f.forearm.as_ref().expect("forearm");
            let mut scratch = GeodesicScratch::default();
            let geo = geodesic_from_cut(&mask, &f.contour, forearm, &mut scratch);
            let mut skipped = 0;
            for u in (2..200).step_by(3) {
                for radius in [5.0, 12.0, 20.0] {
                    let palm = Palm { centre: nalgebra::Point2::new(f64::from(u) + 0.5, 80.5), radius };
                    let c = Pixel::containing(palm.centre);
                    if !mask.at(c) {
                        continue;
                    }
                    let level = (geo.at(c) / STEP_AXIS) as f64;
                    let near = level <= NEAR_CUT_RADII * palm.radius + NEAR_CUT_PX;
                    let may = may_lie_next_to_cut(&mask, &f.contour, forearm, &palm);
                    assert!(may || !near, "u = {u}, r = {radius}: near the cut but skipped");
                    skipped += usize::from(!may);
                }
            }
            assert!(skipped > 20, "the bound skips too little to matter ({skipped})");
        }
    }

    /// The binary-heap Dijkstra the bucket queue replaced, as the reference.
    fn geodesic_by_heap(mask: &Mask, contour: &Contour, forearm: &Forearm) -> Vec<u32> {
        let (w, h) = (mask.width() as usize, mask.height() as usize);
        let mut dist = vec![u32::MAX; w * h];
        let mut heap = std::collections::BinaryHeap::new();
        for p in cut_pixels(mask, contour, forearm) {
            let at = p.j as usize * w + p.i as usize;
            dist[at] = 0;
            heap.push(std::cmp::Reverse((0u32, at)));
        }
        while let Some(std::cmp::Reverse((d, at))) = heap.pop() {
            if d > dist[at] {
                continue;
            }
            let (i, j) = ((at % w) as i32, (at / w) as i32);
            for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                if !mask.get(i + di, j + dj) {
                    continue;
                }
                let q = (j + dj) as usize * w + (i + di) as usize;
                let nd = d + if di != 0 && dj != 0 { STEP_DIAGONAL } else { STEP_AXIS };
                if nd < dist[q] {
                    dist[q] = nd;
                    heap.push(std::cmp::Reverse((nd, q)));
                }
            }
        }
        dist
    }

    #[test]
    fn the_bucket_queue_walks_the_same_distances_as_a_heap() {
        // Side views with holes punched by a seeded generator: paths around obstacles,
        // ties between axis and diagonal routes, pixels the walk never reaches.
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut compared = 0;
        for trial in 0..12 {
            let base = side_view(if trial % 2 == 0 { 14.0 } else { 24.0 });
            let holes: Vec<(f64, f64, f64)> = (0..6 + trial)
                .map(|_| {
                    let u = 20.0 + (next() % 170) as f64;
                    let v = 60.0 + (next() % 40) as f64;
                    (u, v, 1.0 + (next() % 5) as f64)
                })
                .collect();
            let mask = Mask::from_fn(240, 160, |i, j| {
                let (u, v) = (f64::from(i) + 0.5, f64::from(j) + 0.5);
                base.get(i as i32, j as i32) && holes.iter().all(|&(hu, hv, r)| (u - hu).hypot(v - hv) > r)
            });
            let Ok(f) = features_from_mask(&mask, &FeatureConfig::default()) else { continue };
            let Some(forearm) = f.forearm.as_ref() else { continue };
            let mut scratch = GeodesicScratch::default();
            let got = geodesic_from_cut(&mask, &f.contour, forearm, &mut scratch);
            let want = geodesic_by_heap(&mask, &f.contour, forearm);
            let w = mask.width() as usize;
            let got_image: Vec<u32> =
                (0..want.len()).map(|at| got.at(Pixel::new((at % w) as i32, (at / w) as i32))).collect();
            assert_eq!(got_image, want, "trial {trial}");
            assert!(got.reached().count() > 1000, "trial {trial}: too little walked");
            compared += 1;
        }
        assert!(compared >= 8, "only {compared} masks had a forearm");
    }
}
