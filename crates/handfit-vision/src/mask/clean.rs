//! Mask clean-up: morphological open/close, the largest connected component, hole filling.
//!
//! All passes are O(pixels) over flat buffers; the components come from runs (`runs.rs`).

use super::runs::run_components;
use super::{Connectivity, Mask, PixelRect};

/// The largest connected foreground component (ties: the first in row-major order);
/// an empty mask stays empty. Run-based (`run_components`).
pub fn largest_component(mask: &Mask, connectivity: Connectivity) -> Mask {
    let mut out = mask.clone();
    largest_component_in_place(&mut out, connectivity);
    out
}

/// [`largest_component`] in place: the mask's runs are found first, then its bounding
/// box's rows are cleared and the largest component's runs set again (no new mask).
pub(crate) fn largest_component_in_place(mask: &mut Mask, connectivity: Connectivity) {
    let Some(bb) = mask.bounding_box() else {
        return;
    };
    let c = run_components(mask, true, connectivity, bb);
    let mut sizes = vec![0usize; c.runs.len()];
    for (run, &r) in c.runs.iter().zip(&c.root) {
        sizes[r as usize] += run.len();
    }
    // The largest; among equals the smallest root, i.e. the first in row-major order.
    let best = sizes.iter().enumerate().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0))).map_or(0, |(k, _)| k) as u32;
    let w = mask.width() as usize;
    let data = mask.data_mut();
    // Outside the box every pixel is background already.
    for j in bb.j_min as usize..=bb.j_max as usize {
        data[j * w + bb.i_min as usize..=j * w + bb.i_max as usize].fill(false);
    }
    for (run, &r) in c.runs.iter().zip(&c.root) {
        if r == best {
            let row = run.j as usize * w;
            data[row + run.i0 as usize..=row + run.i1 as usize].fill(true);
        }
    }
}

/// Fills holes: background components (with the dual of `connectivity`) that do not
/// touch the image frame become foreground.
///
/// Works in the foreground's bounding box grown by one pixel: everything outside it is
/// background connected to the frame, and so is every background pixel on the grown
/// box's border (outside the bounding box, or on the frame). So the holes are the
/// background components inside the grown box (`run_components`) that do not reach its
/// border. O(pixels of the box).
pub fn fill_holes(mask: &Mask, connectivity: Connectivity) -> Mask {
    let mut out = mask.clone();
    fill_holes_in_place(&mut out, connectivity);
    out
}

/// [`fill_holes`] in place (the holes are found before any is filled).
pub(crate) fn fill_holes_in_place(mask: &mut Mask, connectivity: Connectivity) {
    let Some(bb) = mask.bounding_box() else {
        return;
    };
    let (w, h) = (mask.width(), mask.height());
    let grown = PixelRect {
        i_min: bb.i_min.saturating_sub(1),
        j_min: bb.j_min.saturating_sub(1),
        i_max: (bb.i_max + 1).min(w - 1),
        j_max: (bb.j_max + 1).min(h - 1),
    };
    let c = run_components(mask, false, connectivity.dual(), grown);
    let mut open = vec![false; c.runs.len()];
    for (run, &r) in c.runs.iter().zip(&c.root) {
        if run.j == grown.j_min || run.j == grown.j_max || run.i0 == grown.i_min || run.i1 == grown.i_max {
            open[r as usize] = true;
        }
    }
    let data = mask.data_mut();
    for (run, &r) in c.runs.iter().zip(&c.root) {
        if !open[r as usize] {
            let row = run.j as usize * w as usize;
            data[row + run.i0 as usize..=row + run.i1 as usize].fill(true);
        }
    }
}

/// Opening then closing with a diamond of the given radius (imageproc's `L1` morphology;
/// radius 1 is the pixel and its four edge neighbours). Removes specks and one-pixel
/// bumps and fills pinholes and one-pixel notches; unlike a square, the diamond still
/// fits in a thin diagonal finger (a 3×3 square needs a band 4.2 px wide at 45°).
/// Pixels outside the image count as neither, so a silhouette cut by the frame is not
/// eroded from the frame side. `radius == 0` returns the mask unchanged.
///
/// The diamond of radius r is the r-fold sum of the 4-neighbour cross, so each of the four
/// passes is r cross steps over the image (with the frame rule above, the same result as
/// imageproc's distance-transform morphology, about ten times faster).
pub fn open_close(mask: &Mask, radius: u8) -> Mask {
    let mut out = mask.clone();
    open_close_in_place(&mut out, radius, &mut Vec::new());
    out
}

/// [`open_close`] in place, with `scratch` (its contents overwritten) as the second
/// buffer of the passes: once it is as large as the mask, nothing is allocated.
pub(crate) fn open_close_in_place(mask: &mut Mask, radius: u8, scratch: &mut Vec<bool>) {
    if radius == 0 {
        return;
    }
    let (w, h) = (mask.width() as usize, mask.height() as usize);
    // Every pixel of the destination is written by each pass: resized, not cleared.
    scratch.resize(mask.data.len(), false);
    let (a, b) = (&mut mask.data, scratch);
    for erode in [true, false, false, true] {
        for _ in 0..radius {
            cross_step(a, b, w, h, erode);
            std::mem::swap(a, b);
        }
    }
    // Each swap exchanges the two vectors, so after every pass the mask holds the result
    // (in its own allocation again after the 4 × radius passes, which would not matter).
}

/// One erosion (`erode`) or dilation of `src` by the 4-neighbour cross into `dst`
/// (`w × h`, row-major); neighbours outside the image are ignored.
fn cross_step(src: &[bool], dst: &mut [bool], w: usize, h: usize, erode: bool) {
    let op = |x: bool, y: bool| if erode { x & y } else { x | y };
    for j in 0..h {
        let c = &src[j * w..(j + 1) * w];
        let up = if j > 0 { &src[(j - 1) * w..j * w] } else { c };
        let down = if j + 1 < h { &src[(j + 1) * w..(j + 2) * w] } else { c };
        let o = &mut dst[j * w..(j + 1) * w];
        for (((o, &x), &u), &d) in o.iter_mut().zip(c).zip(up).zip(down) {
            *o = op(op(x, u), d);
        }
        if w > 1 {
            for (o, &l) in o[1..].iter_mut().zip(&c[..w - 1]) {
                *o = op(*o, l);
            }
            for (o, &r) in o[..w - 1].iter_mut().zip(&c[1..]) {
                *o = op(*o, r);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::small_masks;
    use proptest::prelude::*;

    #[test]
    fn largest_component_respects_connectivity() {
        let m = Mask::from_rows(&["##....", "##....", "..#...", "...###", "...###"]);
        // Eight-connected: everything is one component of 11 pixels.
        assert_eq!(largest_component(&m, Connectivity::Eight).count(), 11);
        // Four-connected: the 2x3 block wins.
        let four = largest_component(&m, Connectivity::Four);
        assert_eq!(four.count(), 6);
        assert!(four.get(3, 3) && !four.get(0, 0) && !four.get(2, 2));
        assert_eq!(largest_component(&Mask::new(4, 4), Connectivity::Eight).count(), 0);
    }

    #[test]
    fn holes_fill_but_bays_do_not() {
        let m = Mask::from_rows(&["######", "#..#.#", "####.#", "......"]);
        let filled = fill_holes(&m, Connectivity::Eight);
        assert!(filled.get(1, 1) && filled.get(2, 1), "enclosed hole filled");
        assert!(!filled.get(4, 1) && !filled.get(4, 2), "bay open to the bottom row stays");
        // A diagonal gap: with 8-connected foreground the background is 4-connected, so
        // the pixel at (1, 1) is a hole even though it touches open background diagonally.
        let d = Mask::from_rows(&["###.", "#.#.", "##..", "...."]);
        assert!(fill_holes(&d, Connectivity::Eight).get(1, 1));
        assert!(!fill_holes(&d, Connectivity::Four).get(1, 1));
    }

    #[test]
    fn open_close_removes_specks_and_closes_pinholes() {
        let mut m = Mask::from_fn(20, 20, |i, j| (4..16).contains(&i) && (4..16).contains(&j));
        m.set(9, 9, false);
        m.set(1, 1, true);
        let c = open_close(&m, 1);
        assert!(c.get(9, 9) && !c.get(1, 1));
        // The diamond rounds each of the square's corners by one pixel.
        assert_eq!(c.count(), 144 - 4);
        assert!(!c.get(4, 4) && c.get(5, 4) && c.get(4, 5));
        // Touching the frame survives (the frame is not background).
        let edge = Mask::from_fn(20, 20, |i, _| i < 6);
        assert_eq!(open_close(&edge, 1), edge);
        assert_eq!(open_close(&m, 0), m);
    }

    /// imageproc's labelling (`connected_components`) of the pixels equal to `value`:
    /// (labels, sizes), label 0 = "not of `value`", component `k` (in the row-major order of
    /// its first pixel) labelled `k + 1`. The reference for the run-based passes.
    fn label(mask: &Mask, value: bool, connectivity: Connectivity) -> (Vec<u32>, Vec<usize>) {
        use imageproc::region_labelling::{connected_components, Connectivity as Conn};
        let image = Mask::from_fn(mask.width(), mask.height(), |i, j| mask.get(i as i32, j as i32) == value);
        let conn = match connectivity {
            Connectivity::Four => Conn::Four,
            Connectivity::Eight => Conn::Eight,
        };
        let raw = connected_components(&image.to_gray_image(), conn, image::Luma([0u8]));
        let mut order: Vec<u32> = Vec::new();
        let mut rename = std::collections::HashMap::new();
        let labels: Vec<u32> = raw
            .pixels()
            .map(|p| match p[0] {
                0 => 0,
                l => *rename.entry(l).or_insert_with(|| {
                    order.push(l);
                    order.len() as u32
                }),
            })
            .collect();
        let mut sizes = vec![0usize; order.len()];
        for &l in labels.iter().filter(|&&l| l > 0) {
            sizes[l as usize - 1] += 1;
        }
        (labels, sizes)
    }

    /// imageproc's morphology: the reference for [`open_close`].
    fn open_close_imageproc(mask: &Mask, radius: u8) -> Mask {
        use imageproc::distance_transform::Norm;
        let mut gray = mask.to_gray_image();
        imageproc::morphology::open_mut(&mut gray, Norm::L1, radius);
        imageproc::morphology::close_mut(&mut gray, Norm::L1, radius);
        Mask::from_gray_image(&gray)
    }

    /// Labelling every background component: the reference for [`fill_holes`].
    fn fill_holes_by_labels(mask: &Mask, connectivity: Connectivity) -> Mask {
        let (w, h) = (mask.width() as usize, mask.height() as usize);
        let (labels, sizes) = label(mask, false, connectivity.dual());
        let mut touches = vec![false; sizes.len() + 1];
        for j in 0..h {
            for i in 0..w {
                if i == 0 || j == 0 || i + 1 == w || j + 1 == h {
                    touches[labels[j * w + i] as usize] = true;
                }
            }
        }
        let mut out = mask.clone();
        for (o, &l) in out.data_mut().iter_mut().zip(&labels) {
            if l != 0 && !touches[l as usize] {
                *o = true;
            }
        }
        out
    }

    /// Labelling every component: the reference for [`largest_component`].
    fn largest_by_labels(mask: &Mask, connectivity: Connectivity) -> Mask {
        let (labels, sizes) = label(mask, true, connectivity);
        let mut out = Mask::new(mask.width(), mask.height());
        let Some(best) = sizes.iter().enumerate().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0))).map(|(k, _)| k)
        else {
            return out;
        };
        for (o, &l) in out.data_mut().iter_mut().zip(&labels) {
            *o = l == best as u32 + 1;
        }
        out
    }

    #[test]
    fn ties_go_to_the_component_whose_first_pixel_comes_first() {
        // Row-major order of the components' first pixels.
        let tie = Mask::from_rows(&["...##", "##.##", "##..."]);
        assert!(largest_component(&tie, Connectivity::Four).get(3, 0));
        assert_eq!(largest_component(&tie, Connectivity::Four), largest_by_labels(&tie, Connectivity::Four));
    }

    #[test]
    fn one_pixel_masks_are_left_as_they_are() {
        for value in [false, true] {
            let m = Mask::from_fn(1, 1, |_, _| value);
            for c in [Connectivity::Eight, Connectivity::Four] {
                assert_eq!(largest_component(&m, c), m, "{c:?}");
                assert_eq!(fill_holes(&m, c), m, "{c:?}");
            }
            for radius in 1..=3 {
                assert_eq!(open_close(&m, radius), m, "radius {radius}");
            }
        }
    }

    /// imageproc's open-then-close; an all-foreground mask as it is (no background to erode
    /// from; imageproc's distance transform empties an all-foreground image smaller than the
    /// radius, e.g. 1 × 1 at radius 2, so it is no reference there).
    fn open_close_imageproc_or_self(m: &Mask, radius: u8) -> Mask {
        if m.count() == m.width() as usize * m.height() as usize {
            m.clone()
        } else {
            open_close_imageproc(m, radius)
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]

        #[test]
        fn largest_component_equals_labelling_on_random_masks(m in small_masks()) {
            // imageproc's labelling panics on a 1 × 1 foreground image (its union-find);
            // `one_pixel_masks_are_left_as_they_are` covers that size.
            prop_assume!(m.width() * m.height() > 1);
            for c in [Connectivity::Eight, Connectivity::Four] {
                prop_assert_eq!(largest_component(&m, c), largest_by_labels(&m, c), "{:?}", c);
            }
        }

        #[test]
        fn open_close_equals_imageproc_morphology_on_random_masks(m in small_masks()) {
            for radius in 1..=3 {
                prop_assert_eq!(open_close(&m, radius), open_close_imageproc_or_self(&m, radius), "radius {}", radius);
            }
        }

        #[test]
        fn the_clean_up_in_place_with_a_used_scratch_equals_new_masks(a in small_masks(), b in small_masks()) {
            // The scratch holds another mask's passes (another size, other pixels) first.
            let mut scratch = Vec::new();
            let mut first = a.clone();
            open_close_in_place(&mut first, 2, &mut scratch);
            for radius in 1..=3 {
                let mut m = b.clone();
                open_close_in_place(&mut m, radius, &mut scratch);
                prop_assert_eq!(&m, &open_close_imageproc_or_self(&b, radius), "radius {}", radius);
            }
            for c in [Connectivity::Eight, Connectivity::Four] {
                prop_assume!(b.width() * b.height() > 1);
                let (mut largest, mut filled) = (b.clone(), b.clone());
                largest_component_in_place(&mut largest, c);
                fill_holes_in_place(&mut filled, c);
                prop_assert_eq!(largest, largest_by_labels(&b, c), "{:?}", c);
                prop_assert_eq!(filled, fill_holes_by_labels(&b, c), "{:?}", c);
            }
        }

        #[test]
        fn fill_holes_equals_labelling_on_random_masks(m in small_masks()) {
            prop_assume!(m.width() * m.height() > 1);
            for c in [Connectivity::Eight, Connectivity::Four] {
                prop_assert_eq!(fill_holes(&m, c), fill_holes_by_labels(&m, c), "{:?}", c);
            }
        }
    }
}
