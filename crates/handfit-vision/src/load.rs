//! PNG decoding into a luminance plane (plus alpha), with size and allocation limits.
//!
//! Every PNG colour type the `image` crate decodes is accepted — gray, gray + alpha, RGB,
//! RGBA, palette (expanded by the decoder), 8 and 16 bit — and reduced to one luminance
//! plane (Rec. 709 weights, as the `image` crate uses), an optional alpha plane and, for
//! colour files, the RGB values (for colour segmentation, [`crate::mask::Segmenter`]), all
//! at the file's own bit depth. The header's size is checked against [`MAX_WIDTH`] ×
//! [`MAX_HEIGHT`] *before* the decoder runs, so a header that lies about its size is an
//! error, never an allocation; the decoder itself runs under [`image::Limits`] as a
//! second line of defence.

use std::io::{Cursor, Read};
use std::path::Path;

use image::{DynamicImage, ImageError, ImageFormat, ImageReader};

use crate::error::{Result, VisionError};

/// Largest accepted image width, px: of a decoded PNG, and of an image made in memory
/// (rendering, synthetic sequences; [`check_image_size`]). 8192 × 8192 is 64 MiB of mask.
pub const MAX_WIDTH: u32 = 8192;
/// Largest accepted image height, px (as [`MAX_WIDTH`]).
pub const MAX_HEIGHT: u32 = 8192;

/// Checks an image size asked for in memory against [`MAX_WIDTH`] × [`MAX_HEIGHT`], before
/// anything is allocated; `what` names the caller in the error.
///
/// # Errors
/// [`VisionError::SizeLimit`] above either limit.
pub fn check_image_size(what: &'static str, width: u32, height: u32) -> Result<()> {
    if width > MAX_WIDTH || height > MAX_HEIGHT {
        return Err(VisionError::SizeLimit { what, width, height, max_width: MAX_WIDTH, max_height: MAX_HEIGHT });
    }
    Ok(())
}
/// Most memory the decoder may allocate at once, bytes (256 MiB).
pub const MAX_ALLOC_BYTES: u64 = 256 * 1024 * 1024;
/// Largest file [`load_png`] reads, bytes (256 MiB).
pub const MAX_FILE_BYTES: u64 = 256 * 1024 * 1024;
/// Smallest accepted image width, px: anything narrower cannot hold a hand.
pub const MIN_WIDTH: u32 = 16;
/// Smallest accepted image height, px.
pub const MIN_HEIGHT: u32 = 16;
/// The `origin` of images and masks that do not come from a file.
pub const MEMORY_ORIGIN: &str = "<memory>";

pub(crate) const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

/// Bit depth of a [`DecodedImage`]'s planes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum BitDepth {
    /// Values 0..=255.
    Eight,
    /// Values 0..=65535.
    Sixteen,
}

impl BitDepth {
    /// The largest value of this depth (255 or 65535).
    pub fn max_value(self) -> u16 {
        match self {
            BitDepth::Eight => u8::MAX as u16,
            BitDepth::Sixteen => u16::MAX,
        }
    }

    /// Number of bits (8 or 16).
    pub fn bits(self) -> u8 {
        match self {
            BitDepth::Eight => 8,
            BitDepth::Sixteen => 16,
        }
    }
}

/// A decoded image reduced to what silhouette extraction needs: luminance and alpha.
///
/// Planes are row-major, `width * height` values at [`BitDepth`] `bit_depth`; pixel
/// (i, j) (column i, row j) covers [i, i+1) × [j, j+1) in image coordinates (DESIGN §2).
/// Construct with [`load_png`], [`decode_png`] or [`DecodedImage::new`], which validate.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedImage {
    origin: String,
    width: u32,
    height: u32,
    bit_depth: BitDepth,
    luma: Vec<u16>,
    alpha: Option<Vec<u16>>,
    rgb: Option<Vec<[u16; 3]>>,
}

impl DecodedImage {
    /// An image from planes made in memory.
    ///
    /// `origin` names it in error messages (use [`MEMORY_ORIGIN`] if nothing better).
    ///
    /// # Errors
    /// [`VisionError::TooSmall`] / [`VisionError::TooLarge`] outside [`MIN_WIDTH`]..=[`MAX_WIDTH`]
    /// (and the same for heights); [`VisionError::PlaneSize`] if a plane's length is not
    /// `width * height`; [`VisionError::ValueRange`] if a value exceeds the bit depth.
    pub fn new(
        origin: impl Into<String>,
        width: u32,
        height: u32,
        bit_depth: BitDepth,
        luma: Vec<u16>,
        alpha: Option<Vec<u16>>,
    ) -> Result<Self> {
        let origin = origin.into();
        check_size(&origin, width, height)?;
        let expected = u64::from(width) * u64::from(height);
        for (plane, values) in std::iter::once(("luma", Some(&luma))).chain([("alpha", alpha.as_ref())]) {
            let Some(values) = values else { continue };
            if values.len() as u64 != expected {
                return Err(VisionError::PlaneSize { origin, plane, width, height, len: values.len(), expected });
            }
            let max = bit_depth.max_value();
            // The largest value first (a loop the compiler vectorises), the offending index
            // only if there is one.
            if values.iter().copied().max().is_some_and(|m| m > max) {
                if let Some((index, &value)) = values.iter().enumerate().find(|(_, &v)| v > max) {
                    return Err(VisionError::ValueRange { origin, value, index, bits: bit_depth.bits() });
                }
            }
        }
        Ok(Self { origin, width, height, bit_depth, luma, alpha, rgb: None })
    }

    /// A colour image from row-major RGB values made in memory; the luminance plane is their
    /// Rec. 709 luma, as for a decoded RGB file.
    ///
    /// # Errors
    /// As [`DecodedImage::new`] (the RGB plane is checked like the others).
    pub fn from_rgb(
        origin: impl Into<String>,
        width: u32,
        height: u32,
        bit_depth: BitDepth,
        rgb: Vec<[u16; 3]>,
        alpha: Option<Vec<u16>>,
    ) -> Result<Self> {
        let origin = origin.into();
        check_size(&origin, width, height)?;
        let expected = u64::from(width) * u64::from(height);
        if rgb.len() as u64 != expected {
            return Err(VisionError::PlaneSize { origin, plane: "rgb", width, height, len: rgb.len(), expected });
        }
        let max = bit_depth.max_value();
        if let Some((index, &value)) = rgb.iter().flatten().enumerate().find(|(_, &v)| v > max) {
            return Err(VisionError::ValueRange { origin, value, index: index / 3, bits: bit_depth.bits() });
        }
        let luma = rgb.iter().map(|&[r, g, b]| luma709(r, g, b)).collect();
        let mut image = Self::new(origin, width, height, bit_depth, luma, alpha)?;
        image.rgb = Some(rgb);
        Ok(image)
    }

    /// An 8-bit gray image from a row-major `u8` plane (a convenience over [`DecodedImage::new`]).
    ///
    /// # Errors
    /// As [`DecodedImage::new`].
    pub fn from_gray8(origin: impl Into<String>, width: u32, height: u32, gray: &[u8]) -> Result<Self> {
        let luma = gray.iter().map(|&v| u16::from(v)).collect();
        Self::new(origin, width, height, BitDepth::Eight, luma, None)
    }

    /// Where the image came from: the file path, or [`MEMORY_ORIGIN`].
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// Width, px.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height, px.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Bit depth of both planes.
    pub fn bit_depth(&self) -> BitDepth {
        self.bit_depth
    }

    /// Luminance, row-major, `width * height` values in `0..=bit_depth.max_value()`.
    pub fn luma(&self) -> &[u16] {
        &self.luma
    }

    /// Alpha (opacity), if the file has an alpha channel; same layout as [`DecodedImage::luma`].
    pub fn alpha(&self) -> Option<&[u16]> {
        self.alpha.as_deref()
    }

    /// The red, green and blue values of a colour file (`None` for gray files and planes
    /// made with [`DecodedImage::new`]); same layout and depth as [`DecodedImage::luma`].
    pub fn rgb(&self) -> Option<&[[u16; 3]]> {
        self.rgb.as_deref()
    }
}

/// Reads and decodes a PNG file.
///
/// # Errors
/// [`VisionError::Io`] if the file cannot be read, [`VisionError::FileTooLarge`] above
/// [`MAX_FILE_BYTES`], and every error of [`decode_png`], each naming the file.
pub fn load_png(path: impl AsRef<Path>) -> Result<DecodedImage> {
    let path = path.as_ref();
    let io_error = |source| VisionError::Io { path: path.to_path_buf(), source };
    let file = std::fs::File::open(path).map_err(io_error)?;
    let mut bytes = Vec::new();
    file.take(MAX_FILE_BYTES + 1).read_to_end(&mut bytes).map_err(io_error)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(VisionError::FileTooLarge { path: path.to_path_buf(), limit: MAX_FILE_BYTES });
    }
    decode_png_from(&bytes, path.display().to_string())
}

/// Width and height of a PNG file from its header (signature and IHDR), without decoding
/// it: the first 24 bytes are read.
///
/// # Errors
/// [`VisionError::Io`], and the header errors of [`decode_png`] ([`VisionError::EmptyFile`],
/// [`VisionError::NotPng`] with what the file looks like instead, [`VisionError::Truncated`],
/// [`VisionError::Corrupt`]), each naming the file.
pub fn png_file_size(path: impl AsRef<Path>) -> Result<(u32, u32)> {
    let path = path.as_ref();
    let io_error = |source| VisionError::Io { path: path.to_path_buf(), source };
    let mut head = Vec::with_capacity(24);
    std::fs::File::open(path).map_err(io_error)?.take(24).read_to_end(&mut head).map_err(io_error)?;
    header_size(&head, &path.display().to_string())
}

/// Checks, from their headers, that every frame of a sequence is a PNG of the size of the
/// first; returns that size (`None` for no frames). The CLI and
/// [`track_pngs`](crate::pipeline::track_pngs) run it before any frame is decoded, so a
/// sequence that changes size fails up front, naming the file and both sizes.
///
/// # Errors
/// Those of [`png_file_size`], and [`VisionError::FrameSizeMismatch`].
pub fn check_frame_sizes<P: AsRef<Path>>(paths: &[P]) -> Result<Option<(u32, u32)>> {
    let mut first: Option<(u32, u32, &Path)> = None;
    for p in paths {
        let p = p.as_ref();
        let (width, height) = png_file_size(p)?;
        match first {
            None => first = Some((width, height, p)),
            Some((first_width, first_height, f)) if (width, height) != (first_width, first_height) => {
                return Err(VisionError::FrameSizeMismatch {
                    origin: p.display().to_string(),
                    width,
                    height,
                    first: f.display().to_string(),
                    first_width,
                    first_height,
                });
            }
            Some(_) => {}
        }
    }
    Ok(first.map(|(w, h, _)| (w, h)))
}

/// Decodes PNG bytes held in memory; errors name the origin [`MEMORY_ORIGIN`].
///
/// # Errors
/// [`VisionError::EmptyFile`], [`VisionError::NotPng`] (wrong signature),
/// [`VisionError::Truncated`], [`VisionError::Corrupt`], [`VisionError::TooLarge`] (checked
/// on the header, before decoding), [`VisionError::AllocationLimit`],
/// [`VisionError::TooSmall`], [`VisionError::UnsupportedFormat`].
pub fn decode_png(bytes: &[u8]) -> Result<DecodedImage> {
    decode_png_from(bytes, MEMORY_ORIGIN.to_string())
}

pub(crate) fn decode_png_from(bytes: &[u8], origin: String) -> Result<DecodedImage> {
    let (width, height) = header_size(bytes, &origin)?;
    check_size(&origin, width, height)?;
    let mut reader = ImageReader::with_format(Cursor::new(bytes), ImageFormat::Png);
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_WIDTH);
    limits.max_image_height = Some(MAX_HEIGHT);
    limits.max_alloc = Some(MAX_ALLOC_BYTES);
    reader.limits(limits);
    let decoded = reader.decode().map_err(|e| decode_error(e, &origin, bytes.len(), width, height))?;
    planes_from_dynamic(decoded, origin)
}

/// The size claimed by the IHDR chunk, after checking the signature.
pub(crate) fn header_size(bytes: &[u8], origin: &str) -> Result<(u32, u32)> {
    if bytes.is_empty() {
        return Err(VisionError::EmptyFile { origin: origin.to_string() });
    }
    let head = &bytes[..bytes.len().min(8)];
    if head != &PNG_SIGNATURE[..head.len()] || bytes.len() < 8 {
        let found = head.iter().map(|b| format!("{b:02x}")).collect::<Vec<_>>().join(" ");
        let kind = match head {
            [0xff, 0xd8, 0xff, ..] => Some("JPEG"),
            [b'G', b'I', b'F', b'8', ..] => Some("GIF"),
            [b'B', b'M', ..] => Some("BMP"),
            [b'R', b'I', b'F', b'F', ..] => Some("RIFF (WebP?)"),
            _ if head == &PNG_SIGNATURE[..head.len()] => Some("a PNG signature cut short"),
            _ => None,
        };
        return Err(VisionError::NotPng { origin: origin.to_string(), found, kind });
    }
    // Signature (8), chunk length (4), "IHDR" (4), width (4), height (4).
    if bytes.len() < 24 {
        return Err(VisionError::Truncated {
            origin: origin.to_string(),
            len: bytes.len(),
            message: "the file ends inside the IHDR header".to_string(),
        });
    }
    if &bytes[12..16] != b"IHDR" {
        return Err(VisionError::Corrupt {
            origin: origin.to_string(),
            message: format!("first chunk is {:?}, not IHDR", String::from_utf8_lossy(&bytes[12..16])),
        });
    }
    let be = |at: usize| u32::from_be_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    let (width, height) = (be(16), be(20));
    if width == 0 || height == 0 {
        return Err(VisionError::Corrupt {
            origin: origin.to_string(),
            message: format!("IHDR claims a {width}x{height} image"),
        });
    }
    Ok((width, height))
}

pub(crate) fn check_size(origin: &str, width: u32, height: u32) -> Result<()> {
    if width > MAX_WIDTH || height > MAX_HEIGHT {
        return Err(VisionError::TooLarge {
            origin: origin.to_string(),
            width,
            height,
            max_width: MAX_WIDTH,
            max_height: MAX_HEIGHT,
        });
    }
    if width < MIN_WIDTH || height < MIN_HEIGHT {
        return Err(VisionError::TooSmall {
            origin: origin.to_string(),
            width,
            height,
            min_width: MIN_WIDTH,
            min_height: MIN_HEIGHT,
        });
    }
    Ok(())
}

fn decode_error(error: ImageError, origin: &str, len: usize, width: u32, height: u32) -> VisionError {
    let origin = origin.to_string();
    match error {
        ImageError::IoError(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
            VisionError::Truncated { origin, len, message: e.to_string() }
        }
        ImageError::Limits(limit) => match limit.kind() {
            image::error::LimitErrorKind::DimensionError => {
                VisionError::TooLarge { origin, width, height, max_width: MAX_WIDTH, max_height: MAX_HEIGHT }
            }
            _ => VisionError::AllocationLimit { origin, width, height, limit: MAX_ALLOC_BYTES },
        },
        ImageError::Unsupported(e) => VisionError::UnsupportedFormat { origin, format: e.to_string() },
        other => VisionError::Corrupt { origin, message: other.to_string() },
    }
}

/// Rec. 709 luma of an RGB triple at any depth, rounded (`image`'s weights).
fn luma709(r: u16, g: u16, b: u16) -> u16 {
    let y = 2126 * u32::from(r) + 7152 * u32::from(g) + 722 * u32::from(b);
    ((y + 5000) / 10000) as u16
}

fn planes_from_dynamic(image: DynamicImage, origin: String) -> Result<DecodedImage> {
    let (width, height) = (image.width(), image.height());
    // The gray planes from the raw samples (loops the compiler vectorises; a pixel
    // iterator yields one channel slice at a time).
    let (bit_depth, luma, alpha): (BitDepth, Vec<u16>, Option<Vec<u16>>) = match image {
        DynamicImage::ImageLuma8(img) => (BitDepth::Eight, img.as_raw().iter().map(|&v| u16::from(v)).collect(), None),
        DynamicImage::ImageLumaA8(img) => (
            BitDepth::Eight,
            img.as_raw().chunks_exact(2).map(|p| u16::from(p[0])).collect(),
            Some(img.as_raw().chunks_exact(2).map(|p| u16::from(p[1])).collect()),
        ),
        DynamicImage::ImageRgb8(img) => {
            let rgb = img.pixels().map(|p| [p[0].into(), p[1].into(), p[2].into()]).collect();
            return DecodedImage::from_rgb(origin, width, height, BitDepth::Eight, rgb, None);
        }
        DynamicImage::ImageRgba8(img) => {
            let rgb = img.pixels().map(|p| [p[0].into(), p[1].into(), p[2].into()]).collect();
            let alpha = Some(img.pixels().map(|p| u16::from(p[3])).collect());
            return DecodedImage::from_rgb(origin, width, height, BitDepth::Eight, rgb, alpha);
        }
        DynamicImage::ImageLuma16(img) => (BitDepth::Sixteen, img.into_raw(), None),
        DynamicImage::ImageLumaA16(img) => {
            (BitDepth::Sixteen, img.pixels().map(|p| p[0]).collect(), Some(img.pixels().map(|p| p[1]).collect()))
        }
        DynamicImage::ImageRgb16(img) => {
            let rgb = img.pixels().map(|p| [p[0], p[1], p[2]]).collect();
            return DecodedImage::from_rgb(origin, width, height, BitDepth::Sixteen, rgb, None);
        }
        DynamicImage::ImageRgba16(img) => {
            let rgb = img.pixels().map(|p| [p[0], p[1], p[2]]).collect();
            let alpha = Some(img.pixels().map(|p| p[3]).collect());
            return DecodedImage::from_rgb(origin, width, height, BitDepth::Sixteen, rgb, alpha);
        }
        other => {
            return Err(VisionError::UnsupportedFormat { origin, format: format!("{:?}", other.color()) });
        }
    };
    DecodedImage::new(origin, width, height, bit_depth, luma, alpha)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{ImageBuffer, Luma, LumaA, Rgb, Rgba};

    fn png_bytes(image: DynamicImage) -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        image.write_to(&mut out, ImageFormat::Png).expect("encoding a test image");
        out.into_inner()
    }

    #[test]
    fn every_colour_type_and_depth_decodes_to_the_same_luma_scale() {
        let (w, h) = (20u32, 18u32);
        let v8 = |i: u32, j: u32| ((i * 7 + j * 3) % 256) as u8;
        let cases: Vec<(DynamicImage, BitDepth, bool)> = vec![
            (ImageBuffer::from_fn(w, h, |i, j| Luma([v8(i, j)])).into(), BitDepth::Eight, false),
            (ImageBuffer::from_fn(w, h, |i, j| LumaA([v8(i, j), 200])).into(), BitDepth::Eight, true),
            (ImageBuffer::from_fn(w, h, |i, j| Rgb([v8(i, j); 3])).into(), BitDepth::Eight, false),
            (ImageBuffer::from_fn(w, h, |i, j| Rgba([v8(i, j), v8(i, j), v8(i, j), 9])).into(), BitDepth::Eight, true),
            (ImageBuffer::from_fn(w, h, |i, j| Luma([u16::from(v8(i, j)) * 257])).into(), BitDepth::Sixteen, false),
            (
                ImageBuffer::from_fn(w, h, |i, j| LumaA([u16::from(v8(i, j)) * 257, 1000])).into(),
                BitDepth::Sixteen,
                true,
            ),
            (ImageBuffer::from_fn(w, h, |i, j| Rgb([u16::from(v8(i, j)) * 257; 3])).into(), BitDepth::Sixteen, false),
            (ImageBuffer::from_fn(w, h, |i, j| Rgba([u16::from(v8(i, j)) * 257; 4])).into(), BitDepth::Sixteen, true),
        ];
        for (image, depth, has_alpha) in cases {
            let color = image.color();
            let decoded = decode_png(&png_bytes(image)).expect("decodes");
            assert_eq!((decoded.width(), decoded.height()), (w, h), "{color:?}");
            assert_eq!(decoded.bit_depth(), depth, "{color:?}");
            assert_eq!(decoded.alpha().is_some(), has_alpha, "{color:?}");
            assert_eq!(decoded.rgb().is_some(), color.has_color(), "{color:?}");
            let scale = if depth == BitDepth::Eight { 1 } else { 257 };
            for j in 0..h {
                for i in 0..w {
                    let got = decoded.luma()[(j * w + i) as usize];
                    assert_eq!(got, u16::from(v8(i, j)) * scale, "{color:?} at ({i}, {j})");
                }
            }
        }
    }

    #[test]
    fn rgb_luma_uses_rec709_weights() {
        assert_eq!(luma709(255, 0, 0), 54);
        assert_eq!(luma709(0, 255, 0), 182);
        assert_eq!(luma709(0, 0, 255), 18);
        assert_eq!(luma709(65535, 65535, 65535), 65535);
    }

    #[test]
    fn header_checks_come_before_decoding() {
        let mut bytes = png_bytes(ImageBuffer::from_fn(32, 32, |_, _| Luma([7u8])).into());
        bytes[16..20].copy_from_slice(&100_000u32.to_be_bytes());
        assert!(matches!(decode_png(&bytes), Err(VisionError::TooLarge { width: 100_000, .. })));
        bytes[16..20].copy_from_slice(&0u32.to_be_bytes());
        assert!(matches!(decode_png(&bytes), Err(VisionError::Corrupt { .. })));
        assert!(matches!(decode_png(&bytes[..5]), Err(VisionError::NotPng { kind: Some(_), .. })));
        assert!(matches!(decode_png(&bytes[..20]), Err(VisionError::Truncated { .. })));
        assert!(matches!(decode_png(b"GIF89a.."), Err(VisionError::NotPng { kind: Some("GIF"), .. })));
    }

    #[test]
    fn in_memory_planes_are_validated() {
        let ok = DecodedImage::from_gray8(MEMORY_ORIGIN, 16, 16, &[0; 256]);
        assert!(ok.is_ok());
        let short = DecodedImage::from_gray8("x", 16, 16, &[0; 255]);
        assert!(matches!(short, Err(VisionError::PlaneSize { len: 255, expected: 256, .. })));
        let small = DecodedImage::from_gray8("x", 15, 16, &[0; 240]);
        assert!(matches!(small, Err(VisionError::TooSmall { width: 15, .. })));
        let range = DecodedImage::new("x", 16, 16, BitDepth::Eight, vec![256; 256], None);
        assert!(matches!(range, Err(VisionError::ValueRange { value: 256, index: 0, .. })));
        let alpha = DecodedImage::new("x", 16, 16, BitDepth::Eight, vec![1; 256], Some(vec![1; 3]));
        assert!(matches!(alpha, Err(VisionError::PlaneSize { plane: "alpha", .. })));
    }
}
