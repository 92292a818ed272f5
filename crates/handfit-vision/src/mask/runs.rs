//! Connected components by runs: each row's maximal runs of one value, joined with the
//! touching runs of the row above by union-find. O(pixels) for the scan, then O(runs) —
//! a silhouette has a few runs per row, so this is far cheaper than a per-pixel flood
//! fill or a full label image.
//!
//! Hand-written rather than imageproc's `connected_components` (the same components:
//! `mask::clean::tests::largest_component_equals_labelling_on_random_masks` and
//! `fill_holes_equals_labelling_on_random_masks` take imageproc's labels as the reference):
//! on the benchmark's silhouettes the largest component is 4–50× and the hole filling
//! 20–160× faster than through imageproc's label image (docs/findings/library-or-reason.md).

use super::{Connectivity, Mask, PixelRect};

/// A maximal run of equal pixels: columns `i0..=i1` of row `j`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Run {
    /// Row.
    pub j: u32,
    /// First column.
    pub i0: u32,
    /// Last column (inclusive).
    pub i1: u32,
}

impl Run {
    /// Number of pixels.
    pub fn len(&self) -> usize {
        (self.i1 - self.i0 + 1) as usize
    }
}

/// The runs of one value inside a rectangle, in row-major order, with their components.
#[derive(Debug, Clone)]
pub(crate) struct RunComponents {
    /// The runs, row by row, left to right.
    pub runs: Vec<Run>,
    /// `root[k]`: the component of run k, named by its first run (the smallest index, so
    /// components are ordered as their first pixels in row-major order).
    pub root: Vec<u32>,
}

fn find(parent: &mut [u32], mut k: u32) -> u32 {
    while parent[k as usize] != k {
        let p = parent[k as usize];
        parent[k as usize] = parent[p as usize];
        k = p;
    }
    k
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        let (lo, hi) = (ra.min(rb), ra.max(rb));
        parent[hi as usize] = lo;
    }
}

/// The components of the pixels equal to `value` within `rect` (pixels outside it do not
/// connect anything), with `connectivity`.
pub(crate) fn run_components(mask: &Mask, value: bool, connectivity: Connectivity, rect: PixelRect) -> RunComponents {
    let w = mask.width() as usize;
    let data = mask.as_slice();
    // Eight-connected runs touch across a corner too.
    let slack = u32::from(connectivity == Connectivity::Eight);
    let mut runs: Vec<Run> = Vec::new();
    let mut parent: Vec<u32> = Vec::new();
    let mut prev = 0..0;
    for j in rect.j_min..=rect.j_max {
        let row = &data[j as usize * w..(j as usize + 1) * w];
        let start = runs.len();
        let mut i = rect.i_min;
        while i <= rect.i_max {
            if row[i as usize] != value {
                i += 1;
                continue;
            }
            let i0 = i;
            while i < rect.i_max && row[i as usize + 1] == value {
                i += 1;
            }
            runs.push(Run { j, i0, i1: i });
            parent.push((runs.len() - 1) as u32);
            i += 1;
        }
        // Join with the previous row's runs that touch (two pointers: both rows are sorted).
        let mut p = prev.start;
        for k in start..runs.len() {
            let cur = runs[k];
            while p < prev.end && runs[p].i1 + slack < cur.i0 {
                p += 1;
            }
            let mut q = p;
            while q < prev.end && runs[q].i0 <= cur.i1 + slack {
                union(&mut parent, k as u32, q as u32);
                q += 1;
            }
        }
        prev = start..runs.len();
    }
    let root = (0..parent.len() as u32).map(|k| find(&mut parent, k)).collect();
    RunComponents { runs, root }
}
