//! Exact Euclidean distance transform of a mask's inside, and the palm as its largest
//! inscribed circle.

use nalgebra::Point2;

use crate::geometry::Pixel;
use crate::mask::Mask;

/// Squared Euclidean distance from each foreground pixel's centre to the nearest
/// background pixel's centre, px², computed in f64 (exact: integer values) with
/// Felzenszwalb & Huttenlocher's linear-time algorithm on the mask's bounding box.
/// Pixels outside the image count as background, so the distance is to the visible
/// silhouette's edge; background pixels read 0.
#[derive(Debug, Clone)]
pub struct InsideDistance {
    i0: i32,
    j0: i32,
    w: usize,
    h: usize,
    sq: Vec<f64>,
}

impl InsideDistance {
    /// Squared distance at pixel (i, j), px²; 0 for background and outside the image.
    pub fn squared(&self, i: i32, j: i32) -> f64 {
        let (a, b) = (i - self.i0, j - self.j0);
        if a < 0 || b < 0 || a as usize >= self.w || b as usize >= self.h {
            return 0.0;
        }
        self.sq[b as usize * self.w + a as usize]
    }

    /// Distance at pixel (i, j), px.
    pub fn distance(&self, i: i32, j: i32) -> f64 {
        self.squared(i, j).sqrt()
    }

    /// The pixel of largest distance (the first in row-major order among equals) and its
    /// squared distance; `None` for an empty mask.
    pub fn argmax(&self) -> Option<(Pixel, f64)> {
        let (k, &best) = self.sq.iter().enumerate().fold((0, &0.0), |acc, x| if x.1 > acc.1 { x } else { acc });
        (best > 0.0).then(|| (self.pixel(k), best))
    }

    /// Like [`InsideDistance::argmax`], among the pixels whose nearest background is a real
    /// pixel of the image, not the virtual background beyond the image frame (their
    /// inscribed circle does not touch the frame); `None` if there is no such pixel.
    pub fn argmax_inside_frame(&self, width: u32, height: u32) -> Option<(Pixel, f64)> {
        let (w, h) = (i64::from(width), i64::from(height));
        let mut best: Option<(usize, f64)> = None;
        for (k, &d2) in self.sq.iter().enumerate() {
            if d2 <= best.map_or(0.0, |b| b.1) {
                continue;
            }
            let p = self.pixel(k);
            let (i, j) = (i64::from(p.i), i64::from(p.j));
            let frame = (i + 1).min(j + 1).min(w - i).min(h - j) as f64;
            if d2 < frame * frame {
                best = Some((k, d2));
            }
        }
        best.map(|(k, d2)| (self.pixel(k), d2))
    }

    fn pixel(&self, k: usize) -> Pixel {
        Pixel::new(self.i0 + (k % self.w.max(1)) as i32, self.j0 + (k / self.w.max(1)) as i32)
    }
}

/// Squared distances along one line of `f` (Felzenszwalb & Huttenlocher 2012, §2);
/// `v`, `z` are scratch buffers of length ≥ n and n + 1.
fn lower_envelope(f: &[f64], out: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    let meet = |q: usize, p: usize| {
        let (qf, pf) = (q as f64, p as f64);
        ((f[q] + qf * qf) - (f[p] + pf * pf)) / (2.0 * (qf - pf))
    };
    for q in 1..n {
        // z[0] = −∞ ends the loop at k = 0 at the latest (all f are finite).
        let mut s = meet(q, v[k]);
        while s <= z[k] {
            k -= 1;
            s = meet(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, o) in out.iter_mut().enumerate().take(n) {
        let qf = q as f64;
        while z[k + 1] < qf {
            k += 1;
        }
        let d = qf - v[k] as f64;
        *o = d * d + f[v[k]];
    }
}

/// The [`InsideDistance`] of `mask`. O(pixels of the bounding box); an empty mask gives
/// an empty map.
pub fn inside_distance_from_mask(mask: &Mask) -> InsideDistance {
    let Some(bb) = mask.bounding_box() else {
        return InsideDistance { i0: 0, j0: 0, w: 0, h: 0, sq: Vec::new() };
    };
    let (i0, j0) = (bb.i_min as usize, bb.j_min as usize);
    let w = (bb.i_max - bb.i_min + 1) as usize;
    let h = (bb.j_max - bb.j_min + 1) as usize;
    let data = mask.as_slice();
    let stride = mask.width() as usize;
    // Column pass: distance (in rows) to the nearest background pixel in the same column,
    // with a virtual background row above and below the box.
    let mut g = vec![0.0f64; w * h];
    for r in 0..h {
        let row = &data[(j0 + r) * stride + i0..(j0 + r) * stride + i0 + w];
        for (c, &fg) in row.iter().enumerate() {
            g[r * w + c] = if !fg {
                0.0
            } else if r == 0 {
                1.0
            } else {
                g[(r - 1) * w + c] + 1.0
            };
        }
    }
    for r in (0..h).rev() {
        for c in 0..w {
            let below = if r + 1 == h { 1.0 } else { g[(r + 1) * w + c] + 1.0 };
            if g[r * w + c] > below {
                g[r * w + c] = below;
            }
        }
    }
    // Row pass on the squared column distances, with a virtual background column on
    // each side (f = 0 at positions 0 and w + 1).
    let mut f = vec![0.0f64; w + 2];
    let mut out = vec![0.0f64; w + 2];
    let mut v = vec![0usize; w + 2];
    let mut z = vec![0.0f64; w + 3];
    let mut sq = vec![0.0f64; w * h];
    for r in 0..h {
        let gr = &g[r * w..(r + 1) * w];
        if gr.iter().all(|&x| x == 0.0) {
            continue;
        }
        for c in 0..w {
            f[c + 1] = gr[c] * gr[c];
        }
        lower_envelope(&f, &mut out, &mut v, &mut z);
        for c in 0..w {
            sq[r * w + c] = if gr[c] == 0.0 { 0.0 } else { out[c + 1] };
        }
    }
    InsideDistance { i0: i0 as i32, j0: j0 as i32, w, h, sq }
}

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
            if dist.squared(q.i, q.j) >= floor_sq && floor_sq > 0.0 && seen.insert(q) {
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
    Some(Palm { centre, radius: (nearest - RADIUS_OFFSET_PX).max(0.0) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, Luma};

    /// Reference: imageproc's transform (distance to the nearest *non-zero* pixel) on the
    /// inverted mask with a one-pixel background border.
    fn reference(mask: &Mask) -> Vec<f64> {
        let (w, h) = (mask.width(), mask.height());
        let inverted = GrayImage::from_fn(w + 2, h + 2, |i, j| {
            let inside = i >= 1 && j >= 1 && mask.get(i as i32 - 1, j as i32 - 1);
            Luma([if inside { 0 } else { 255 }])
        });
        let d = imageproc::distance_transform::euclidean_squared_distance_transform(&inverted);
        (0..h).flat_map(|j| (0..w).map(move |i| (i, j))).map(|(i, j)| d.get_pixel(i + 1, j + 1)[0]).collect()
    }

    #[test]
    fn matches_imageproc_on_irregular_masks() {
        let mut state = 12345u64;
        for trial in 0..6 {
            let mask = Mask::from_fn(37, 29, |i, j| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let blob = (f64::from(i) - 18.0).powi(2) / 150.0 + (f64::from(j) - 14.0).powi(2) / 60.0 < 1.0;
                blob ^ ((state >> 33) % (5 + trial) == 0) || (trial == 5 && i == 0)
            });
            let dist = inside_distance_from_mask(&mask);
            let want = reference(&mask);
            for j in 0..29 {
                for i in 0..37 {
                    let got = dist.squared(i, j);
                    assert_eq!(got, want[(j * 37 + i) as usize], "trial {trial} at ({i}, {j})");
                }
            }
        }
    }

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
}
