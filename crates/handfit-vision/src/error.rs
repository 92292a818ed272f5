//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong between a PNG file and a [`Features`](crate::Features) value.
///
/// Variants that concern an image carry its `origin`: the file path as given to
/// [`load_png`](crate::load_png) / [`load_silhouette`](crate::load_silhouette), or
/// [`MEMORY_ORIGIN`](crate::MEMORY_ORIGIN) for bytes and images made in memory, so every
/// message names the file it is about.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VisionError {
    /// The file could not be opened or read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file as given.
        path: PathBuf,
        /// The operating system's reason.
        #[source]
        source: std::io::Error,
    },

    /// The file is larger than [`MAX_FILE_BYTES`](crate::MAX_FILE_BYTES); it was not read whole.
    #[error("{}: file is larger than the limit of {limit} bytes", path.display())]
    FileTooLarge {
        /// The file as given.
        path: PathBuf,
        /// The limit in bytes.
        limit: u64,
    },

    /// The input holds no bytes at all.
    #[error("{origin}: empty file (0 bytes), not a PNG image")]
    EmptyFile {
        /// Where the bytes came from.
        origin: String,
    },

    /// The input does not start with the PNG signature.
    #[error("{origin}: not a PNG image (starts with {found}{})", kind.map(|k| format!("; looks like {k}")).unwrap_or_default())]
    NotPng {
        /// Where the bytes came from.
        origin: String,
        /// The first bytes (at most 8) in hexadecimal.
        found: String,
        /// The format the bytes look like, when recognised (e.g. `"JPEG"`).
        kind: Option<&'static str>,
    },

    /// The PNG stream ends before the image is complete.
    #[error("{origin}: truncated PNG ({len} bytes): {message}")]
    Truncated {
        /// Where the bytes came from.
        origin: String,
        /// Number of bytes present.
        len: usize,
        /// The decoder's description.
        message: String,
    },

    /// A stream of concatenated PNGs ([`PngStream`](crate::stream::PngStream)) ends inside a
    /// frame: the frames before it are whole, this one is not.
    #[error("{origin}: the stream ends inside frame {frame}, which starts at byte {offset}: {len} bytes of it arrived ({message})")]
    StreamTruncated {
        /// The stream's name (`<stdin>`).
        origin: String,
        /// The frame's index (0-based; the number of whole frames before it).
        frame: usize,
        /// Byte offset of the frame's first byte in the stream.
        offset: u64,
        /// The frame's bytes that arrived.
        len: usize,
        /// Where in the frame the stream ended.
        message: String,
    },

    /// A frame of a PNG stream is larger than [`MAX_FILE_BYTES`](crate::MAX_FILE_BYTES), the
    /// limit of a PNG file; it was not read whole.
    #[error("{origin}: frame is larger than the limit of {limit} bytes")]
    StreamFrameTooLarge {
        /// The frame (stream name, index and byte offset).
        origin: String,
        /// The limit in bytes.
        limit: u64,
    },

    /// The PNG stream is malformed (bad chunk, CRC, zlib data, header field…).
    #[error("{origin}: corrupt PNG: {message}")]
    Corrupt {
        /// Where the bytes came from.
        origin: String,
        /// The decoder's description.
        message: String,
    },

    /// The header claims a size above [`MAX_WIDTH`](crate::MAX_WIDTH) ×
    /// [`MAX_HEIGHT`](crate::MAX_HEIGHT); rejected before any pixel buffer is allocated.
    #[error("{origin}: image of {width}x{height} px exceeds the limit of {max_width}x{max_height} px")]
    TooLarge {
        /// Where the image came from.
        origin: String,
        /// Claimed width, px.
        width: u32,
        /// Claimed height, px.
        height: u32,
        /// Largest accepted width, px.
        max_width: u32,
        /// Largest accepted height, px.
        max_height: u32,
    },

    /// An image asked for in memory (a rendered silhouette, a synthetic sequence's frames) is
    /// larger than [`MAX_WIDTH`](crate::MAX_WIDTH) × [`MAX_HEIGHT`](crate::MAX_HEIGHT), the
    /// decoder's own limit; rejected before any pixel buffer is allocated
    /// ([`check_image_size`](crate::check_image_size)).
    #[error("{what}: an image of {width}x{height} px exceeds the limit of {max_width}x{max_height} px")]
    SizeLimit {
        /// What asked for the image (e.g. `"render_silhouette"`).
        what: &'static str,
        /// Requested width, px.
        width: u32,
        /// Requested height, px.
        height: u32,
        /// Largest accepted width, px.
        max_width: u32,
        /// Largest accepted height, px.
        max_height: u32,
    },

    /// Decoding would need more memory than [`MAX_ALLOC_BYTES`](crate::MAX_ALLOC_BYTES).
    #[error("{origin}: decoding a {width}x{height} px image needs more than the limit of {limit} bytes")]
    AllocationLimit {
        /// Where the image came from.
        origin: String,
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
        /// The allocation limit in bytes.
        limit: u64,
    },

    /// The image is smaller than [`MIN_WIDTH`](crate::MIN_WIDTH) ×
    /// [`MIN_HEIGHT`](crate::MIN_HEIGHT): too small to hold a hand.
    #[error(
        "{origin}: image of {width}x{height} px is too small to hold a hand (minimum {min_width}x{min_height} px)"
    )]
    TooSmall {
        /// Where the image came from.
        origin: String,
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
        /// Smallest accepted width, px.
        min_width: u32,
        /// Smallest accepted height, px.
        min_height: u32,
    },

    /// A frame of a sequence whose size differs from the first frame's.
    #[error("{origin}: frame is {width}x{height} px but {first} is {first_width}x{first_height} px; all frames must have one size")]
    FrameSizeMismatch {
        /// The frame that differs.
        origin: String,
        /// Its width, px.
        width: u32,
        /// Its height, px.
        height: u32,
        /// The sequence's first frame.
        first: String,
        /// The first frame's width, px.
        first_width: u32,
        /// The first frame's height, px.
        first_height: u32,
    },

    /// The decoder produced a pixel layout this crate does not handle.
    #[error("{origin}: unsupported pixel format {format}")]
    UnsupportedFormat {
        /// Where the image came from.
        origin: String,
        /// The decoder's name for the format.
        format: String,
    },

    /// A plane given in memory does not match the stated size.
    #[error("{origin}: {plane} plane has {len} values, expected {width}x{height} = {expected}")]
    PlaneSize {
        /// Where the image came from.
        origin: String,
        /// Which plane (`"luma"`, `"alpha"`, `"mask"`).
        plane: &'static str,
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
        /// Number of values given.
        len: usize,
        /// Number of values needed.
        expected: u64,
    },

    /// A value exceeds the maximum of the stated bit depth.
    #[error("{origin}: value {value} at index {index} exceeds the {bits}-bit maximum")]
    ValueRange {
        /// Where the image came from.
        origin: String,
        /// The offending value.
        value: u16,
        /// Its index in the plane (row-major).
        index: usize,
        /// The bit depth.
        bits: u8,
    },

    /// After thresholding and clean-up no pixel is foreground.
    #[error("{origin}: no foreground ({detail})")]
    NoForeground {
        /// Where the image or mask came from.
        origin: String,
        /// What was found, e.g. the threshold and the image's value range.
        detail: String,
    },

    /// After thresholding every pixel is foreground: nothing to separate a hand from.
    #[error("{origin}: everything is foreground ({detail})")]
    AllForeground {
        /// Where the image came from.
        origin: String,
        /// What was found, e.g. the threshold and the image's value range.
        detail: String,
    },

    /// The silhouette's largest inscribed circle is smaller than the configured minimum.
    #[error(
        "palm not found: largest inscribed circle has radius {radius:.2} px, below the minimum of {minimum:.2} px"
    )]
    PalmTooSmall {
        /// The radius found, px.
        radius: f64,
        /// [`FeatureConfig::min_palm_radius_px`](crate::FeatureConfig::min_palm_radius_px).
        minimum: f64,
    },

    /// A `handfit-core` operation failed: a state or covariance that does not fit the
    /// model, an observation the tracker rejects, a numerical breakdown in the filter.
    #[error("{context}: {source}")]
    Core {
        /// What was being done.
        context: &'static str,
        /// The core's error, with its offending values.
        #[source]
        source: handfit_core::CoreError,
    },

    /// A configuration value is out of its documented range (numbers in `value` formatted
    /// with [`handfit_core::error::format_number`]).
    #[error("invalid configuration: {field} = {value}: {reason}")]
    InvalidConfig {
        /// The field's name.
        field: &'static str,
        /// The value given.
        value: String,
        /// The documented range.
        reason: &'static str,
    },

    /// The background frame of background-difference segmentation could not be loaded.
    #[error("background {}: {source}", path.display())]
    BackgroundUnreadable {
        /// The background file as given.
        path: PathBuf,
        /// Why it could not be loaded (read or decoding error).
        #[source]
        source: Box<VisionError>,
    },

    /// A frame's size differs from its background's.
    #[error("{origin}: frame is {width}x{height} but the background ({background}) is {background_width}x{background_height}")]
    BackgroundSizeMismatch {
        /// The frame.
        origin: String,
        /// The frame's width, px.
        width: u32,
        /// The frame's height, px.
        height: u32,
        /// Where the background came from (its file, or the frames of its median).
        background: String,
        /// The background's width, px.
        background_width: u32,
        /// The background's height, px.
        background_height: u32,
    },

    /// The background is to be the per-pixel median of the first `needed` frames, but the
    /// sequence has only `got`.
    #[error("background from the median of the first {needed} frames, but there are only {got}")]
    TooFewBackgroundFrames {
        /// Frames asked for.
        needed: usize,
        /// Frames available.
        got: usize,
    },

    /// Background-difference segmentation was asked for with no background: none was
    /// configured (a file, or a number of frames for the median) nor set.
    #[error(
        "{origin}: background segmentation needs a background (a background frame, or the median of the first frames)"
    )]
    NoBackground {
        /// The frame.
        origin: String,
    },
}

/// Shorthand for this crate's results.
pub type Result<T> = std::result::Result<T, VisionError>;

#[cfg(test)]
mod tests {
    use crate::FeatureConfig;

    #[test]
    fn configuration_messages_print_no_long_numbers() {
        let config = FeatureConfig { palm_edge_start: 1e-7, palm_edge_end: 3e300, ..FeatureConfig::default() };
        let m = config.validate().unwrap_err().to_string();
        assert!(m.contains("1e-7, 3e300") && m.len() < 150, "{m}");
    }
}
