//! Binary silhouette masks: the [`Mask`] type, and segmenting a [`DecodedImage`] into one —
//! a threshold for silhouettes, background difference ([`BackgroundConfig`]) or skin colour
//! ([`SkinConfig`]) for colour frames, chosen by [`Segment`] and carried over a sequence by
//! a [`Segmenter`].
//!
//! [`DecodedImage`]: crate::DecodedImage

mod background;
mod clean;
mod edge;
mod runs;
mod segment;
mod silhouette;
mod skin;

pub use background::{BackgroundConfig, BackgroundModel, DEFAULT_FALSE_ALARM, DEFAULT_SHADOW_RATIO, MIN_NOISE_LEVEL};
pub use clean::{fill_holes, largest_component, open_close};
pub use edge::{EDGE_BAND, EDGE_WINDOW, MIN_HAND_PIXELS, MIXED_HAND_FRACTION, RIM_SHADING};
pub use segment::{Method, Segment, Segmenter};
pub use silhouette::{load_silhouette, mask_from_image, AlphaMode, MaskConfig, Polarity, Threshold};
pub use skin::{
    chroma_601, SkinConfig, SkinModel, DEFAULT_FORGETTING, DEFAULT_SKIN_COV, DEFAULT_SKIN_MEAN,
    DEFAULT_SKIN_PROBABILITY, MIN_ADAPT_PIXELS, MIN_CHROMA_STD, TRIM_PROBABILITY, TRIM_STEPS,
};

use nalgebra::Point2;

use crate::error::{Result, VisionError};
use crate::geometry::Pixel;
use crate::load::MEMORY_ORIGIN;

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
}

/// A binary image: `true` = foreground (hand), row-major.
///
/// Pixel (i, j) — column i, row j — covers [i, i+1) × [j, j+1) in image coordinates
/// (origin at the top-left corner of the top-left pixel, u right, v down; DESIGN §2), so
/// its centre is (i + 0.5, j + 0.5). Everything outside the image reads as background.
#[derive(Clone, PartialEq, Eq)]
pub struct Mask {
    width: u32,
    height: u32,
    data: Vec<bool>,
}

/// An axis-aligned rectangle of pixels, inclusive bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    /// Smallest column.
    pub i_min: u32,
    /// Smallest row.
    pub j_min: u32,
    /// Largest column.
    pub i_max: u32,
    /// Largest row.
    pub j_max: u32,
}

impl std::fmt::Debug for Mask {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Mask {{ {}x{}, {} foreground }}", self.width, self.height, self.count())
    }
}

impl Mask {
    /// An all-background mask of `width × height` bytes. Infallible, like `vec!`: a size
    /// that comes from a user goes through [`check_image_size`](crate::check_image_size)
    /// first (as the renderer and the synthetic sequences do).
    pub fn new(width: u32, height: u32) -> Self {
        Self { width, height, data: vec![false; width as usize * height as usize] }
    }

    /// Test helper: a mask from text rows, `#` = foreground.
    #[cfg(test)]
    pub(crate) fn from_rows(rows: &[&str]) -> Self {
        let w = rows.first().map_or(0, |r| r.len()) as u32;
        Mask::from_fn(w, rows.len() as u32, |i, j| rows[j as usize].as_bytes()[i as usize] == b'#')
    }

    /// A mask whose pixel (i, j) is `f(i, j)`, evaluated in row-major order.
    pub fn from_fn(width: u32, height: u32, mut f: impl FnMut(u32, u32) -> bool) -> Self {
        let mut data = Vec::with_capacity(width as usize * height as usize);
        for j in 0..height {
            for i in 0..width {
                data.push(f(i, j));
            }
        }
        Self { width, height, data }
    }

    /// A mask from row-major values.
    ///
    /// # Errors
    /// [`VisionError::PlaneSize`] if `data.len() != width * height`.
    pub fn from_vec(width: u32, height: u32, data: Vec<bool>) -> Result<Self> {
        let expected = u64::from(width) * u64::from(height);
        if data.len() as u64 != expected {
            return Err(VisionError::PlaneSize {
                origin: MEMORY_ORIGIN.to_string(),
                plane: "mask",
                width,
                height,
                len: data.len(),
                expected,
            });
        }
        Ok(Self { width, height, data })
    }

    /// A mask from a gray image: non-zero pixels are foreground.
    pub fn from_gray_image(image: &image::GrayImage) -> Self {
        Self { width: image.width(), height: image.height(), data: image.as_raw().iter().map(|&v| v != 0).collect() }
    }

    /// The mask as a gray image: foreground 255, background 0.
    pub fn to_gray_image(&self) -> image::GrayImage {
        let raw = self.data.iter().map(|&v| if v { 255 } else { 0 }).collect();
        image::GrayImage::from_raw(self.width, self.height, raw).unwrap_or_default()
    }

    /// Width, px.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height, px.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The values, row-major.
    pub fn as_slice(&self) -> &[bool] {
        &self.data
    }

    /// Pixel (i, j); `false` outside the image.
    #[inline]
    pub fn get(&self, i: i32, j: i32) -> bool {
        if i < 0 || j < 0 || i as u32 >= self.width || j as u32 >= self.height {
            return false;
        }
        self.data[j as usize * self.width as usize + i as usize]
    }

    /// Pixel `p`; `false` outside the image.
    #[inline]
    pub fn at(&self, p: Pixel) -> bool {
        self.get(p.i, p.j)
    }

    /// Whether the continuous point `p` = (u, v) lies on a foreground pixel (the pixel
    /// (⌊u⌋, ⌊v⌋)); `false` outside the image and for non-finite points.
    #[inline]
    pub fn contains(&self, p: Point2<f64>) -> bool {
        // Non-negative values truncate to their floor; `floor` itself is a libm call on
        // baseline x86-64.
        if !(p.x >= 0.0 && p.y >= 0.0 && p.x < f64::from(self.width) && p.y < f64::from(self.height)) {
            return false;
        }
        self.data[p.y as usize * self.width as usize + p.x as usize]
    }

    /// Sets pixel (i, j); returns `false` (and changes nothing) outside the image.
    pub fn set(&mut self, i: u32, j: u32, value: bool) -> bool {
        if i >= self.width || j >= self.height {
            return false;
        }
        self.data[j as usize * self.width as usize + i as usize] = value;
        true
    }

    /// Number of foreground pixels.
    pub fn count(&self) -> usize {
        count_true(&self.data)
    }

    /// The smallest rectangle holding every foreground pixel, `None` if there is none.
    pub fn bounding_box(&self) -> Option<PixelRect> {
        let w = self.width as usize;
        let mut rect: Option<PixelRect> = None;
        for (j, row) in self.data.chunks_exact(w.max(1)).enumerate() {
            let Some(first) = first_true(row) else { continue };
            let last = last_true(row).unwrap_or(first);
            let (j, first, last) = (j as u32, first as u32, last as u32);
            rect = Some(match rect {
                None => PixelRect { i_min: first, j_min: j, i_max: last, j_max: j },
                Some(r) => PixelRect { i_min: r.i_min.min(first), j_min: r.j_min, i_max: r.i_max.max(last), j_max: j },
            });
        }
        rect
    }

    /// Whether pixel (i, j) lies on the image's outermost rows or columns.
    #[inline]
    pub fn on_frame(&self, p: Pixel) -> bool {
        p.i == 0 || p.j == 0 || p.i as i64 == i64::from(self.width) - 1 || p.j as i64 == i64::from(self.height) - 1
    }

    pub(crate) fn data_mut(&mut self) -> &mut [bool] {
        &mut self.data
    }
}

/// Pixels [`first_true`] and [`last_true`] test at a time before looking at them one by one.
const SCAN_CHUNK: usize = 16;

/// The index of the first `true` value, as `values.iter().position(|&v| v)`: whole chunks
/// of [`SCAN_CHUNK`] are skipped by an OR of their values (which the compiler folds 16 at a
/// time), only the chunk holding the first `true` is searched value by value. (The
/// bounding box of a frame tested each pixel of its empty rows one at a time.)
fn first_true(values: &[bool]) -> Option<usize> {
    let start = values.chunks_exact(SCAN_CHUNK).take_while(|c| !c.iter().fold(false, |a, &v| a | v)).count();
    let start = start * SCAN_CHUNK;
    values[start..].iter().position(|&v| v).map(|k| start + k)
}

/// The index of the last `true` value, as `values.iter().rposition(|&v| v)`, by chunks from
/// the end as [`first_true`].
fn last_true(values: &[bool]) -> Option<usize> {
    let skipped = values.rchunks_exact(SCAN_CHUNK).take_while(|c| !c.iter().fold(false, |a, &v| a | v)).count();
    values[..values.len() - skipped * SCAN_CHUNK].iter().rposition(|&v| v)
}

/// The number of `true` values: summed as bytes, 255 at a time, so that the compiler adds
/// 16 of them per instruction (a `filter().count()` adds one at a time into a `usize`).
pub(crate) fn count_true(values: &[bool]) -> usize {
    values.chunks(255).map(|chunk| usize::from(chunk.iter().fold(0u8, |n, &v| n + u8::from(v)))).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_and_last_true_are_position_and_rposition() {
        let mut state = 5u64;
        for trial in 0..2000 {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let n = (state >> 33) as usize % 90;
            // Sparse: most trials have long runs of `false`, some none at all.
            let values: Vec<bool> = (0..n)
                .map(|k| {
                    let h =
                        (state ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                    h >> 58 < (trial % 4) as u64
                })
                .collect();
            assert_eq!(first_true(&values), values.iter().position(|&v| v), "trial {trial}: {values:?}");
            assert_eq!(last_true(&values), values.iter().rposition(|&v| v), "trial {trial}: {values:?}");
        }
    }

    #[test]
    fn indexing_and_bounds() {
        let mut m = Mask::new(5, 4);
        assert!(m.set(4, 3, true));
        assert!(!m.set(5, 0, true));
        assert!(m.get(4, 3) && !m.get(-1, 3) && !m.get(5, 3) && !m.get(4, 4));
        assert!(m.contains(Point2::new(4.99, 3.0)));
        assert!(!m.contains(Point2::new(5.0, 3.5)) && !m.contains(Point2::new(f64::NAN, 1.0)));
        assert_eq!(m.count(), 1);
        assert_eq!(m.bounding_box(), Some(PixelRect { i_min: 4, j_min: 3, i_max: 4, j_max: 3 }));
        assert!(Mask::new(3, 3).bounding_box().is_none());
        assert!(Mask::from_vec(2, 2, vec![true; 3]).is_err());
    }

    #[test]
    fn bounding_box_and_gray_round_trip() {
        let m = Mask::from_fn(10, 8, |i, j| (2..=6).contains(&i) && (1..=3).contains(&j) || (i, j) == (1, 5));
        assert_eq!(m.bounding_box(), Some(PixelRect { i_min: 1, j_min: 1, i_max: 6, j_max: 5 }));
        assert_eq!(Mask::from_gray_image(&m.to_gray_image()), m);
    }
}
