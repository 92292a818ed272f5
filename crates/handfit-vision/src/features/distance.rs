//! Exact Euclidean distance transform of a mask's inside.
//!
//! Hand-written rather than imageproc's `euclidean_squared_distance_transform` (the same
//! algorithm, equal pixel for pixel: `features::distance::tests::matches_imageproc_on_random_masks`):
//! this one works in the mask's bounding box and treats the image's outside as background,
//! where imageproc needs an inverted, framed copy of the whole image; on the benchmark's
//! silhouettes it is 3–45× faster (docs/findings/library-or-reason.md).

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

    /// The buffer of squared distances, for reuse ([`inside_distance_from_columns_in`]).
    pub(crate) fn into_buffer(self) -> Vec<f64> {
        self.sq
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

/// The first pass of the transform: each foreground pixel's distance in rows to the
/// nearest background pixel in its column, over the mask's bounding box with a virtual
/// background row above and below it. What the palm search ([`palm_from_mask`]) also starts
/// from, so a frame that needs both computes it once (a tracked frame of
/// `fixtures/two_finger`, which needs both, 34.98 → 34.58 M instructions).
///
/// [`palm_from_mask`]: super::palm_from_mask
#[derive(Debug, Clone)]
pub(crate) struct ColumnDistances {
    /// Top-left pixel of the box.
    pub(crate) i0: usize,
    pub(crate) j0: usize,
    /// Box size, px.
    pub(crate) w: usize,
    pub(crate) h: usize,
    /// `g[r * w + c]`, rows; 0 for background.
    pub(crate) g: Vec<u32>,
}

impl ColumnDistances {
    /// The column distances of `mask`; `None` for an empty mask.
    pub(crate) fn from_mask(mask: &Mask) -> Option<Self> {
        Self::from_mask_in(mask, Vec::new())
    }

    /// [`ColumnDistances::from_mask`] in the buffer `g` (whatever it holds is overwritten):
    /// once it is as large as the box, nothing is allocated ([`FeatureScratch`]).
    ///
    /// [`FeatureScratch`]: super::FeatureScratch
    pub(crate) fn from_mask_in(mask: &Mask, mut g: Vec<u32>) -> Option<Self> {
        let bb = mask.bounding_box()?;
        let (i0, j0) = (bb.i_min as usize, bb.j_min as usize);
        let w = (bb.i_max - bb.i_min + 1) as usize;
        let h = (bb.j_max - bb.j_min + 1) as usize;
        let data = mask.as_slice();
        let stride = mask.width() as usize;
        let row_of = |r: usize| &data[(j0 + r) * stride + i0..(j0 + r) * stride + i0 + w];
        // Every entry is written by the first pass below: resized, not cleared.
        g.resize(w * h, 0);
        for r in 0..h {
            let (done, rest) = g.split_at_mut(r * w);
            let above = if r == 0 { None } else { Some(&done[(r - 1) * w..]) };
            for ((out, &fg), c) in rest[..w].iter_mut().zip(row_of(r)).zip(0..) {
                *out = if fg { above.map_or(1, |a| a[c] + 1) } else { 0 };
            }
        }
        // The virtual background row below the box.
        for v in &mut g[(h - 1) * w..] {
            *v = (*v).min(1);
        }
        for r in (0..h.saturating_sub(1)).rev() {
            let (head, tail) = g.split_at_mut((r + 1) * w);
            for (out, &below) in head[r * w..].iter_mut().zip(&tail[..w]) {
                *out = (*out).min(below + 1);
            }
        }
        Some(Self { i0, j0, w, h, g })
    }
}

/// The [`InsideDistance`] of `mask`. O(pixels of the bounding box); an empty mask gives
/// an empty map.
pub fn inside_distance_from_mask(mask: &Mask) -> InsideDistance {
    match ColumnDistances::from_mask(mask) {
        Some(columns) => inside_distance_from_columns(&columns),
        None => InsideDistance { i0: 0, j0: 0, w: 0, h: 0, sq: Vec::new() },
    }
}

/// The [`InsideDistance`] from the column pass ([`ColumnDistances::from_mask`]): the row
/// pass on the squared column distances.
pub(crate) fn inside_distance_from_columns(columns: &ColumnDistances) -> InsideDistance {
    inside_distance_from_columns_in(columns, Vec::new())
}

/// [`inside_distance_from_columns`] in the buffer `sq` (whatever it holds is overwritten),
/// as [`ColumnDistances::from_mask_in`].
pub(crate) fn inside_distance_from_columns_in(columns: &ColumnDistances, mut sq: Vec<f64>) -> InsideDistance {
    let (w, h, g) = (columns.w, columns.h, &columns.g);
    // Row pass on the squared column distances, each row over its foreground's columns
    // a..=b with a background column on each side (f = 0 at a − 1 and b + 1, the pixel
    // there or the virtual background beyond the box). Every column outside a..=b is
    // background too, and farther from any pixel inside than a − 1 or b + 1, so its
    // parabola lies above theirs there: the envelope over a − 1..=b + 1 is the whole row's.
    // The same numbers as the row's full width: the values are integers below 2^53 and the
    // breakpoints rationals of denominator at most 2 (w + 1), which the floats order
    // exactly, so either way each pixel gets the exact minimum. (Rows of a hand's box
    // are mostly narrower than the box: `inside_distance_from_columns_in`'s own
    // instructions per tracked frame of `fixtures/two_finger` 1.28 → 0.56 M.)
    let mut f = vec![0.0f64; w + 2];
    let mut out = vec![0.0f64; w + 2];
    let mut v = vec![0usize; w + 2];
    let mut z = vec![0.0f64; w + 3];
    // Every row is written below (a background row as zeros): resized, not cleared.
    sq.resize(w * h, 0.0);
    for r in 0..h {
        let (gr, row) = (&g[r * w..(r + 1) * w], &mut sq[r * w..(r + 1) * w]);
        let (Some(a), Some(b)) = (gr.iter().position(|&x| x != 0), gr.iter().rposition(|&x| x != 0)) else {
            row.fill(0.0);
            continue;
        };
        let n = b - a + 1;
        let (f, out) = (&mut f[..n + 2], &mut out[..n + 2]);
        f[0] = 0.0;
        f[n + 1] = 0.0;
        for (fc, &gc) in f[1..=n].iter_mut().zip(&gr[a..=b]) {
            let gc = f64::from(gc);
            *fc = gc * gc;
        }
        lower_envelope(f, out, &mut v, &mut z);
        row[..a].fill(0.0);
        row[b + 1..].fill(0.0);
        for ((o, &gc), &e) in row[a..=b].iter_mut().zip(&gr[a..=b]).zip(&out[1..=n]) {
            *o = if gc == 0 { 0.0 } else { e };
        }
    }
    InsideDistance { i0: columns.i0 as i32, j0: columns.j0 as i32, w, h, sq }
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

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(96))]

        /// The criterion for the hand-written transform: equal, pixel for pixel, to imageproc's
        /// `euclidean_squared_distance_transform` (which needs the inverted, framed copy of
        /// [`reference`]). Measured (`cargo run --release -p handfit-vision --example
        /// library_calls`): on the benchmark's silhouettes this one is 3–45× faster (it works in
        /// the mask's bounding box; imageproc's over the whole framed image).
        #[test]
        fn matches_imageproc_on_random_masks(mask in crate::testing::small_masks()) {
            let (w, h) = (mask.width(), mask.height());
            let dist = inside_distance_from_mask(&mask);
            let want = reference(&mask);
            for j in 0..h {
                for i in 0..w {
                    let got = dist.squared(i as i32, j as i32);
                    proptest::prop_assert_eq!(got, want[(j * w + i) as usize], "at ({}, {})", i, j);
                }
            }
        }
    }
}
