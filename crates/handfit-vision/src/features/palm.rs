//! The palm: the silhouette's largest inscribed circle, found without a full distance
//! transform.
//!
//! Each foreground pixel's distance to the background is bounded by its distances along
//! its column and its row (two cheap sweeps each). Pixels are visited in decreasing order
//! of that bound and their exact distance is found by scanning their row's column
//! distances outward only as far as can still beat the best so far; the search stops
//! once no bound can reach the plateau below the best. On a hand that touches a few
//! hundred pixels instead of the whole box; if it would touch more than a quarter of the
//! foreground, the full transform ([`inside_distance_from_mask`]) is used instead, so the
//! cost stays linear in the pixels.

use nalgebra::Point2;

use super::distance::{inside_distance_from_columns, ColumnDistances, InsideDistance};
use crate::geometry::Pixel;
use crate::mask::Mask;

/// The palm: the silhouette's largest inscribed circle.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Palm {
    /// Centre (u, v), continuous image coordinates, px: the centroid of the pixel centres
    /// whose inside distance is within the plateau tolerance of the maximum (the
    /// connected plateau around the maximum), or the maximum's pixel centre if that
    /// centroid falls off the plateau. Along a palm with parallel sides the largest
    /// circle can slide; this is the middle of where it can.
    pub centre: Point2<f64>,
    /// Radius, px: the distance from `centre` to the nearest background pixel centre,
    /// minus [`RADIUS_OFFSET_PX`]. The silhouette's continuous edge lies between the last
    /// foreground and the first background pixel centre, so the raw distance exceeds the
    /// edge's by 0–1 px: by about half a pixel for an edge along the grid, by little for a
    /// curved or oblique one; the offset centres that range (error within about ±0.5 px).
    pub radius: f64,
}

/// Subtracted from the distance to the nearest background pixel centre to estimate the
/// distance to the silhouette's continuous edge, px (see [`Palm::radius`]).
pub const RADIUS_OFFSET_PX: f64 = 0.25;

/// The palm of `mask` from its inside distances `dist`; `None` for an empty mask.
/// `plateau_px` is the tolerance below the maximum distance (px) of the plateau whose
/// centroid is the centre.
///
/// Circles that touch the image frame are passed over when any other exists: where a
/// forearm leaves the image, the widest circle is often the forearm's, held only by the
/// frame; the palm's is held by the silhouette's own edges.
pub fn palm_from_distance(mask: &Mask, dist: &InsideDistance, plateau_px: f64) -> Option<Palm> {
    let (peak, best_sq) = dist.argmax_inside_frame(mask.width(), mask.height()).or_else(|| dist.argmax())?;
    Some(palm_from_peak(mask, peak, best_sq, |q| dist.squared(q.i, q.j), plateau_px))
}

/// The same palm as [`palm_from_distance`], from the mask alone (see the module notes);
/// `None` for an empty mask.
pub fn palm_from_mask(mask: &Mask, plateau_px: f64) -> Option<Palm> {
    palm_from_columns(mask, &ColumnDistances::from_mask(mask)?, plateau_px, &mut PalmScratch::default())
}

/// The per-pixel buffers of [`palm_from_columns`], kept by the caller so that a frame
/// allocates neither (their contents are overwritten).
#[derive(Debug, Clone, Default)]
pub(crate) struct PalmScratch {
    /// Each box cell's bound, `min(row run, column distance)`.
    bound: Vec<u32>,
    /// The box cells by decreasing bound.
    order: Vec<u32>,
}

/// [`palm_from_mask`] from the mask's column distances (the first pass of its inside
/// distance, which [`features_from_mask`](super::features_from_mask) keeps for the
/// transform when it needs it), in the buffers of `scratch`.
pub(crate) fn palm_from_columns(
    mask: &Mask,
    columns: &ColumnDistances,
    plateau_px: f64,
    scratch: &mut PalmScratch,
) -> Option<Palm> {
    let (i0, j0, w, h) = (columns.i0, columns.j0, columns.w, columns.h);
    let data = mask.as_slice();
    let stride = mask.width() as usize;
    let row_of = |r: usize| &data[(j0 + r) * stride + i0..(j0 + r) * stride + i0 + w];
    // Distances in pixels to the nearest background along the column (g) and the row
    // (then the bound min(g, row)), with virtual background around the box.
    let g = &columns.g;
    // Every entry of `bound` is written below, and every entry of `order` that is read
    // (the foreground's cells by bound): both resized, not cleared.
    let PalmScratch { bound, order } = scratch;
    bound.resize(w * h, 0);
    for r in 0..h {
        let (row, fg_row, g_row) = (&mut bound[r * w..(r + 1) * w], row_of(r), &g[r * w..(r + 1) * w]);
        let mut run = 0u32;
        for (out, &fg) in row.iter_mut().zip(fg_row) {
            run = if fg { run + 1 } else { 0 };
            *out = run;
        }
        run = 0;
        for ((out, &fg), &gv) in row.iter_mut().zip(fg_row).zip(g_row).rev() {
            run = if fg { run + 1 } else { 0 };
            *out = (*out).min(run).min(gv);
        }
    }
    let top = bound.iter().copied().max().unwrap_or(0) as usize;
    if top == 0 {
        return None;
    }
    // Foreground cells by decreasing bound: a counting sort into one flat array.
    let mut starts = vec![0usize; top + 2];
    for &b in bound.iter() {
        starts[b as usize + 1] += 1;
    }
    for b in 1..starts.len() {
        starts[b] += starts[b - 1];
    }
    order.resize(bound.len(), 0);
    let mut fill = starts.clone();
    // The background's cells (bound 0) are never visited below: they are left out, and
    // `order[..starts[1]]` is never read.
    for (k, &b) in bound.iter().enumerate() {
        if b != 0 {
            order[fill[b as usize]] = k as u32;
            fill[b as usize] += 1;
        }
    }
    // Exact squared distance of box cell k: the nearest background along the row's
    // column distances, virtual background columns at −1 and w included.
    let exact = |k: usize| -> f64 {
        let (c, r) = ((k % w) as i64, k / w);
        let row = &g[r * w..(r + 1) * w];
        let mut best = ((c + 1) * (c + 1)).min((w as i64 - c) * (w as i64 - c));
        let mut delta = 0i64;
        while delta * delta < best {
            for cc in [c - delta, c + delta] {
                if (0..w as i64).contains(&cc) {
                    let gv = i64::from(row[cc as usize]);
                    best = best.min(delta * delta + gv * gv);
                }
            }
            delta += 1;
        }
        best as f64
    };
    let (width, height) = (i64::from(mask.width()), i64::from(mask.height()));
    let pixel = |k: usize| Pixel::new((i0 + k % w) as i32, (j0 + k / w) as i32);
    let inside_frame = |p: Pixel, d2: f64| {
        let (i, j) = (i64::from(p.i), i64::from(p.j));
        let frame = (i + 1).min(j + 1).min(width - i).min(height - j) as f64;
        d2 < frame * frame
    };
    let budget = (bound.len() - starts[1]) / 4 + 64;
    let mut known: Vec<(u32, f64)> = Vec::new();
    let mut best_any: Option<(usize, f64)> = None;
    let mut best_in: Option<(usize, f64)> = None;
    for b in (1..=top).rev() {
        let reach = best_in.map(|x| x.1.sqrt() - plateau_px);
        if reach.is_some_and(|r| (b as f64) < r) {
            break;
        }
        if known.len() > budget {
            // Not a hand-like shape (e.g. everything held by the frame): go linear.
            return palm_from_distance(mask, &inside_distance_from_columns(columns), plateau_px);
        }
        for &k in &order[starts[b]..starts[b + 1]] {
            let d2 = exact(k as usize);
            known.push((k, d2));
            if beats(best_any, k as usize, d2) {
                best_any = Some((k as usize, d2));
            }
            if beats(best_in, k as usize, d2) && inside_frame(pixel(k as usize), d2) {
                best_in = Some((k as usize, d2));
            }
        }
    }
    let (k, best_sq) = best_in.or(best_any)?;
    known.sort_unstable_by_key(|e| e.0);
    let lookup = |q: Pixel| {
        let (c, r) = (i64::from(q.i) - i0 as i64, i64::from(q.j) - j0 as i64);
        if c < 0 || r < 0 || c >= w as i64 || r >= h as i64 {
            return 0.0;
        }
        let key = (r as usize * w + c as usize) as u32;
        known.binary_search_by_key(&key, |e| e.0).map_or(0.0, |at| known[at].1)
    };
    Some(palm_from_peak(mask, pixel(k), best_sq, lookup, plateau_px))
}

/// Whether (k, d2) beats `best`: larger, or as large and earlier in row-major order (as
/// the full transform's argmax).
fn beats(best: Option<(usize, f64)>, k: usize, d2: f64) -> bool {
    best.is_none_or(|b| d2 > b.1 || (d2 == b.1 && k < b.0))
}

/// The palm around the maximum `peak` (squared distance `best_sq`), with `lookup` giving
/// the squared inside distance of a pixel (0 for unknown or background).
pub(crate) fn palm_from_peak(
    mask: &Mask,
    peak: Pixel,
    best_sq: f64,
    lookup: impl Fn(Pixel) -> f64,
    plateau_px: f64,
) -> Palm {
    let best = best_sq.sqrt();
    let floor = (best - plateau_px).max(0.0);
    let floor_sq = floor * floor;
    // Flood the 8-connected plateau from the peak.
    let mut stack = vec![peak];
    let mut seen = std::collections::HashSet::new();
    seen.insert(peak);
    let (mut sum, mut count) = (nalgebra::Vector2::zeros(), 0usize);
    while let Some(p) = stack.pop() {
        sum += p.centre().coords;
        count += 1;
        for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
            let q = Pixel::new(p.i + di, p.j + dj);
            if lookup(q) >= floor_sq && floor_sq > 0.0 && seen.insert(q) {
                stack.push(q);
            }
        }
    }
    let centroid = Point2::from(sum / count as f64);
    let centre = if seen.contains(&Pixel::containing(centroid)) { centroid } else { peak.centre() };
    // The nearest background pixel centre (the frame's virtual pixels included) lies
    // within best + 1.5 px of the centre: scan that square. O(R²).
    let reach = (best + 2.0).ceil() as i32;
    let (ci, cj) = (centre.x.floor() as i32, centre.y.floor() as i32);
    let mut nearest_sq = f64::INFINITY;
    for j in cj - reach..=cj + reach {
        for i in ci - reach..=ci + reach {
            if !mask.get(i, j) {
                let d = Pixel::new(i, j).centre() - centre;
                nearest_sq = nearest_sq.min(d.norm_squared());
            }
        }
    }
    let nearest = if nearest_sq.is_finite() { nearest_sq.sqrt() } else { best };
    Palm { centre, radius: (nearest - RADIUS_OFFSET_PX).max(0.0) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::inside_distance_from_mask;

    #[test]
    fn disc_palm_centre_and_radius() {
        let (cu, cv, r) = (30.3, 24.8, 14.0);
        let mask = Mask::from_fn(64, 50, |i, j| {
            (f64::from(i) + 0.5 - cu).powi(2) + (f64::from(j) + 0.5 - cv).powi(2) <= r * r
        });
        let palm = palm_from_distance(&mask, &inside_distance_from_mask(&mask), 0.5).expect("palm");
        assert!((palm.centre.x - cu).abs() < 0.6 && (palm.centre.y - cv).abs() < 0.6, "{palm:?}");
        assert!((palm.radius - r).abs() <= 0.5, "{palm:?}");
    }

    #[test]
    fn plateau_centroid_of_a_long_bar_is_its_middle() {
        let mask = Mask::from_fn(60, 20, |i, j| (5..55).contains(&i) && (4..14).contains(&j));
        let palm = palm_from_distance(&mask, &inside_distance_from_mask(&mask), 0.5).expect("palm");
        assert!((palm.centre.x - 30.0).abs() < 1e-9 && (palm.centre.y - 9.0).abs() < 1e-9, "{palm:?}");
        // The bar's edges are 5 px from its middle; the nearest background centre is 5.52 px
        // away (half a pixel beyond an edge along the grid, half a pixel along it).
        assert!((palm.radius - 5.0).abs() < 0.3, "{palm:?}");
        let empty = Mask::new(20, 20);
        assert!(palm_from_distance(&empty, &inside_distance_from_mask(&empty), 0.5).is_none());
    }

    #[test]
    fn fast_palm_equals_the_full_transform() {
        let mut rng = crate::sketch::SplitMix64::new(99);
        for trial in 0..40 {
            let (w, h) = (20 + rng.below(70), 20 + rng.below(70));
            let blobs: Vec<(f64, f64, f64, f64)> = (0..1 + rng.below(4))
                .map(|_| {
                    let (u, v) = (rng.next_f64() * f64::from(w), rng.next_f64() * f64::from(h));
                    (u, v, 2.0 + rng.next_f64() * 20.0, 2.0 + rng.next_f64() * 20.0)
                })
                .collect();
            let noise = rng.next_f64() * 0.05;
            let mask = Mask::from_fn(w, h, |i, j| {
                let (u, v) = (f64::from(i) + 0.5, f64::from(j) + 0.5);
                blobs.iter().any(|&(cu, cv, a, b)| ((u - cu) / a).powi(2) + ((v - cv) / b).powi(2) <= 1.0)
                    ^ (rng.next_f64() < noise)
            });
            let full = palm_from_distance(&mask, &inside_distance_from_mask(&mask), 1.0);
            assert_eq!(palm_from_mask(&mask, 1.0), full, "trial {trial}");
        }
    }
}
