//! Mask clean-up: morphological open/close, the largest connected component, hole filling.
//!
//! All passes are O(pixels) over flat buffers; labelling uses an explicit stack, no recursion.

use imageproc::distance_transform::Norm;

use super::Mask;

/// Pixel adjacency for connected components.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Connectivity {
    /// Edge neighbours only (N, E, S, W).
    Four,
    /// Edge and corner neighbours (the default for foreground; background then uses four).
    #[default]
    Eight,
}

impl Connectivity {
    /// The dual adjacency, used for the background so that foreground and background
    /// components do not cross each other.
    pub fn dual(self) -> Self {
        match self {
            Connectivity::Four => Connectivity::Eight,
            Connectivity::Eight => Connectivity::Four,
        }
    }

    fn offsets(self) -> &'static [(i32, i32)] {
        match self {
            Connectivity::Four => &[(1, 0), (-1, 0), (0, 1), (0, -1)],
            Connectivity::Eight => &[(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, 1), (1, -1), (-1, -1)],
        }
    }
}

/// Labels the components of pixels equal to `value`; returns (labels, sizes) with label
/// 0 = "not of `value`" and component `k` having label `k + 1`.
fn label(mask: &Mask, value: bool, connectivity: Connectivity) -> (Vec<u32>, Vec<usize>) {
    let (w, h) = (mask.width() as i32, mask.height() as i32);
    let data = mask.as_slice();
    let mut labels = vec![0u32; data.len()];
    let mut sizes = Vec::new();
    let mut stack: Vec<(i32, i32)> = Vec::new();
    for start in 0..data.len() {
        if data[start] != value || labels[start] != 0 {
            continue;
        }
        let id = sizes.len() as u32 + 1;
        let mut size = 0usize;
        labels[start] = id;
        stack.push(((start % w as usize) as i32, (start / w as usize) as i32));
        while let Some((i, j)) = stack.pop() {
            size += 1;
            for &(di, dj) in connectivity.offsets() {
                let (ni, nj) = (i + di, j + dj);
                if ni < 0 || nj < 0 || ni >= w || nj >= h {
                    continue;
                }
                let k = nj as usize * w as usize + ni as usize;
                if data[k] == value && labels[k] == 0 {
                    labels[k] = id;
                    stack.push((ni, nj));
                }
            }
        }
        sizes.push(size);
    }
    (labels, sizes)
}

/// The largest connected foreground component (ties: the first in row-major order);
/// an empty mask stays empty.
pub fn largest_component(mask: &Mask, connectivity: Connectivity) -> Mask {
    let (labels, sizes) = label(mask, true, connectivity);
    let mut out = Mask::new(mask.width(), mask.height());
    let Some(best) = sizes.iter().enumerate().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0))).map(|(k, _)| k) else {
        return out;
    };
    let id = best as u32 + 1;
    for (o, &l) in out.data_mut().iter_mut().zip(&labels) {
        *o = l == id;
    }
    out
}

/// Fills holes: background components (with the dual of `connectivity`) that do not
/// touch the image frame become foreground.
pub fn fill_holes(mask: &Mask, connectivity: Connectivity) -> Mask {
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

/// Opening then closing with a diamond of the given radius (imageproc's `L1` morphology;
/// radius 1 is the pixel and its four edge neighbours). Removes specks and one-pixel
/// bumps and fills pinholes and one-pixel notches; unlike a square, the diamond still
/// fits in a thin diagonal finger (a 3×3 square needs a band 4.2 px wide at 45°).
/// Pixels outside the image count as neither, so a silhouette cut by the frame is not
/// eroded from the frame side. `radius == 0` returns the mask unchanged.
pub fn open_close(mask: &Mask, radius: u8) -> Mask {
    if radius == 0 {
        return mask.clone();
    }
    let mut gray = mask.to_gray_image();
    imageproc::morphology::open_mut(&mut gray, Norm::L1, radius);
    imageproc::morphology::close_mut(&mut gray, Norm::L1, radius);
    Mask::from_gray_image(&gray)
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
