//! Outer-border following (Suzuki & Abe's step 3) on one 8-connected component.
//!
//! Hand-written rather than imageproc's `find_contours` (equal, pixel for pixel up to start
//! and direction, on a framed copy of the mask:
//! `features::contour::tests::outer_contour_equals_imageproc_find_contours_on_random_masks`):
//! it follows the one border the features need, where `find_contours` traces every border of
//! the image and starts no outer border in column 0; on the benchmark's silhouettes it is
//! 35–900× faster (docs/findings/library-or-reason.md).

use nalgebra::Point2;

use crate::geometry::{signed_area2, Pixel};
use crate::mask::Mask;

/// A closed outer contour: the boundary pixels of one 8-connected foreground component,
/// in order, clockwise on screen (positive [`signed_area2`] in (u, v)); the last pixel is
/// an 8-neighbour of the first (not repeated). Its polygon runs through pixel centres,
/// so it lies half a pixel inside the silhouette's edge. A pixel on a one-pixel-wide
/// part is visited once per side.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Contour {
    pixels: Vec<Pixel>,
}

impl Contour {
    /// The pixels in order.
    pub fn pixels(&self) -> &[Pixel] {
        &self.pixels
    }

    /// Number of contour pixels.
    pub fn len(&self) -> usize {
        self.pixels.len()
    }

    /// Whether the contour has no pixels (never true for a traced contour).
    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    /// Centre of contour pixel `k`, taken cyclically (`k` modulo the length).
    /// Returns the origin for an empty contour.
    pub fn point(&self, k: usize) -> Point2<f64> {
        if self.pixels.is_empty() {
            return Point2::origin();
        }
        self.pixels[k % self.pixels.len()].centre()
    }
}

/// Neighbour offsets, clockwise on screen starting at west.
const DIRS: [(i32, i32); 8] = [(-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1)];

fn dir_index(from: Pixel, to: Pixel) -> usize {
    let d = (to.i - from.i, to.j - from.j);
    DIRS.iter().position(|&o| o == d).unwrap_or(0)
}

fn step(p: Pixel, k: usize) -> Pixel {
    let (di, dj) = DIRS[k % 8];
    Pixel::new(p.i + di, p.j + dj)
}

/// Follows the border through `p0` that separates it from its west neighbour (which
/// must be background). Outer borders come out counter-clockwise on screen (negative
/// area), hole borders clockwise.
fn follow(mask: &Mask, p0: Pixel) -> Vec<Pixel> {
    // 3.1: clockwise from the west neighbour, the first foreground neighbour.
    let Some(first) = (0..8).map(|k| step(p0, k)).find(|&q| mask.at(q)) else {
        return vec![p0];
    };
    let mut out = vec![p0];
    let (mut i2, mut i3) = (first, p0);
    // Each pixel is visited at most four times (once per side); the cap only guards.
    let cap = 4 * mask.as_slice().len() + 16;
    for _ in 0..cap {
        // 3.3: counter-clockwise around i3, starting after i2, the first foreground pixel.
        let start = dir_index(i3, i2);
        let i4 = (1..=8).map(|k| step(i3, (start + 8 - k) % 8)).find(|&q| mask.at(q)).unwrap_or(i3);
        // 3.5: back at the start, about to repeat the first move.
        if i4 == p0 && i3 == first {
            break;
        }
        out.push(i4);
        i2 = i3;
        i3 = i4;
    }
    out
}

/// The outer contour of the 8-connected foreground component holding `seed`, or `None`
/// if `seed` is background.
///
/// Walks left from `seed` to the first pixel with background on its west and follows
/// that border; if it surrounds a hole, the walk goes on across the hole (past any
/// islands inside it) to the component's pixel on the hole's far side. So holes in the
/// mask are harmless. O(border length · holes crossed).
pub fn outer_contour_from_mask(mask: &Mask, seed: Pixel) -> Option<Contour> {
    if !mask.at(seed) {
        return None;
    }
    let mut i = seed.i;
    loop {
        while mask.get(i - 1, seed.j) {
            i -= 1;
        }
        let mut pixels = follow(mask, Pixel::new(i, seed.j));
        if signed_area2(&pixels) <= 0 {
            pixels.reverse();
            return Some(Contour { pixels });
        }
        // A hole border: its pixel on this row nearest to the left is where the
        // component resumes beyond the hole.
        let resume = pixels.iter().filter(|p| p.j == seed.j && p.i < i).map(|p| p.i).max()?;
        i = resume;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::is_closed_chain;

    #[test]
    fn square_contour_is_its_ring_clockwise() {
        let m = Mask::from_rows(&[".....", ".###.", ".###.", ".###.", "....."]);
        let c = outer_contour_from_mask(&m, Pixel::new(2, 2)).expect("contour");
        assert_eq!(c.len(), 8);
        assert!(is_closed_chain(c.pixels()));
        assert!(signed_area2(c.pixels()) > 0);
        assert!(!c.pixels().contains(&Pixel::new(2, 2)));
    }

    #[test]
    fn holes_are_crossed_and_thin_parts_visited_twice() {
        let m = Mask::from_rows(&[
            "..........",
            ".########.",
            ".#......#.",
            ".#.####.#.",
            ".#......#.",
            ".########.",
            "....#.....",
            "....#.....",
        ]);
        // Seed inside the inner bar: its own outer border is the bar's ring.
        let bar = outer_contour_from_mask(&m, Pixel::new(4, 3)).expect("bar");
        assert_eq!(bar.len(), 6);
        // Seed on the frame's right side: the walk crosses the hole to the outer border.
        let outer = outer_contour_from_mask(&m, Pixel::new(8, 3)).expect("frame");
        assert!(is_closed_chain(outer.pixels()));
        assert!(signed_area2(outer.pixels()) > 0);
        let tail = outer.pixels().iter().filter(|p| **p == Pixel::new(4, 6)).count();
        assert_eq!(tail, 2, "the one-pixel tail is walked down and up");
        assert!(outer.pixels().contains(&Pixel::new(4, 7)));
        assert!(!outer.pixels().iter().any(|p| p.j == 3 && (3..=6).contains(&p.i)));
    }

    /// Whether `a` is `b` up to the starting pixel and the direction.
    fn same_cycle(a: &[Pixel], b: &[Pixel]) -> bool {
        let n = a.len();
        let rev: Vec<Pixel> = b.iter().rev().copied().collect();
        n == b.len()
            && (0..n).any(|s| (0..n).all(|k| a[k] == b[(k + s) % n]) || (0..n).all(|k| a[k] == rev[(k + s) % n]))
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(96))]

        /// The criterion for following borders by hand: on random masks, every component's outer
        /// contour (seeded at each of its pixels on a few rows) is imageproc's `find_contours`
        /// outer border of that component, pixel for pixel up to start and direction, once the
        /// mask is framed by a background pixel (imageproc starts no outer border in column 0:
        /// unframed, a component touching the left edge comes out as a hole border or not at
        /// all). Measured (`cargo run --release -p handfit-vision --example library_calls`):
        /// imageproc traces every border of the image, so on the benchmark's 320 × 240
        /// silhouette it takes tens of times as long as this one border.
        #[test]
        fn outer_contour_equals_imageproc_find_contours_on_random_masks(m in crate::testing::small_masks()) {
            use imageproc::contours::{find_contours, BorderType};
            let framed = image::GrayImage::from_fn(m.width() + 2, m.height() + 2, |i, j| {
                image::Luma([if m.get(i as i32 - 1, j as i32 - 1) { 255 } else { 0 }])
            });
            let borders: Vec<Vec<Pixel>> = find_contours::<i32>(&framed)
                .into_iter()
                .filter(|c| c.border_type == BorderType::Outer)
                .map(|c| c.points.iter().map(|p| Pixel::new(p.x - 1, p.y - 1)).collect())
                .collect();
            let (mut seeds, mut compared) = (0, 0);
            for j in (0..m.height() as i32).step_by(3) {
                for i in 0..m.width() as i32 {
                    seeds += usize::from(m.get(i, j));
                    let Some(c) = outer_contour_from_mask(&m, Pixel::new(i, j)) else { continue };
                    let theirs = borders.iter().find(|b| b.contains(&c.pixels()[0]));
                    proptest::prop_assert!(
                        theirs.is_some_and(|b| same_cycle(c.pixels(), b)),
                        "seed ({}, {}): {:?} vs {:?}",
                        i, j, c.pixels(), theirs
                    );
                    compared += 1;
                }
            }
            // Every foreground seed gives a contour to compare.
            proptest::prop_assert_eq!(compared, seeds);
        }
    }

    #[test]
    fn single_pixel_and_background_seed() {
        let m = Mask::from_rows(&["...", ".#.", "..."]);
        assert_eq!(outer_contour_from_mask(&m, Pixel::new(1, 1)).expect("dot").len(), 1);
        assert!(outer_contour_from_mask(&m, Pixel::new(0, 0)).is_none());
        let full = Mask::from_fn(4, 3, |_, _| true);
        let c = outer_contour_from_mask(&full, Pixel::new(2, 1)).expect("full");
        assert_eq!(c.len(), 10);
        assert!(is_closed_chain(c.pixels()));
    }
}
