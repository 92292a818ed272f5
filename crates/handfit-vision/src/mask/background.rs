//! Background difference: the hand is what a background frame without it does not explain.
//!
//! The colour test follows Horprasert, Harwood and Davis (1999, "A statistical approach for
//! real-time robust background subtraction and shadow detection"): each pixel's colour `I`
//! is compared with its background colour `E` (both RGB on the 0–255 scale) by the
//! brightness ratio `a = I·E / E·E` and the chromatic residual `c = |I − a E|`. A shadow or
//! a change of the lighting scales `E` (a < 1 or a ≈ the global gain) and leaves `c` at the
//! camera's noise; a hand changes the colour's direction, or its brightness beyond that.
//!
//! Per frame, with `g` the median ratio over the image (the global lighting gain), a
//! pixel's brightness is explained by the background when `a` lies in
//! `[SHADOW_RATIO·g, g]` ([`BackgroundConfig::shadow_ratio`]): the residual is
//! `r = |I − clamp(a, shadow_ratio·g, g) E|`, which is `c` inside the band. The camera noise
//! `σ` (per channel) comes from the frame itself: the chromatic residual of a background
//! pixel has two degrees of freedom, so `c/σ` is Rayleigh distributed with median
//! `σ √(2 ln 2)`; `σ` is that median over the image, then again over the pixels the first
//! pass kept as background. A pixel is hand where `r² > σ² χ²₂(1 − p)` with the false-alarm
//! probability `p` per pixel ([`BackgroundConfig::false_alarm`]; 1e-4, about 8 stray pixels
//! in a 320 × 240 frame, which the clean-up removes). The pixels along the mask's edge are
//! then tested again by how much of each is hand ([`super::edge`]): a soft edge does not
//! grow a rim of pixels that only differ beyond the noise.

use std::path::PathBuf;

use super::edge::refine_soft_edges;
use super::Mask;
use crate::error::{Result, VisionError};
use crate::guided::chi2_2_quantile;
use crate::load::{load_png, DecodedImage};

/// Default [`BackgroundConfig::false_alarm`].
pub const DEFAULT_FALSE_ALARM: f64 = 1e-4;
/// Default [`BackgroundConfig::shadow_ratio`]: a hand's cast shadow under room light keeps
/// the ambient part of the light, well above 40 % of the background's brightness
/// (Horprasert et al. fit the lower bound per scene; 0.4 is a conservative fixed one).
pub const DEFAULT_SHADOW_RATIO: f64 = 0.4;
/// Smallest noise level the test uses, levels of 255: the rounding of 8-bit values alone
/// leaves a std of 1/√12 ≈ 0.29 per channel, so a noise-free frame is not tested against
/// zero.
pub const MIN_NOISE_LEVEL: f64 = 0.5;
/// √(2 ln 2): the median of a Rayleigh variable with unit scale.
const RAYLEIGH_MEDIAN: f64 = 1.177_410_022_515_474_7;

/// Settings of background-difference segmentation ([`Segment::Background`](super::Segment::Background)).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BackgroundConfig {
    /// A frame of the same scene without the hand (PNG; default none).
    pub path: Option<PathBuf>,
    /// Otherwise the per-pixel median of this many first frames of the sequence (default 0:
    /// none). The frames are tracked as well; the median is the background only where the
    /// hand leaves each pixel free in more than half of them.
    pub frames: usize,
    /// False-alarm probability of the per-pixel test (default [`DEFAULT_FALSE_ALARM`]).
    pub false_alarm: f64,
    /// Darkest brightness, as a fraction of the background's (times the global gain), that
    /// still counts as the background in shadow (default [`DEFAULT_SHADOW_RATIO`]).
    pub shadow_ratio: f64,
}

impl Default for BackgroundConfig {
    fn default() -> Self {
        Self { path: None, frames: 0, false_alarm: DEFAULT_FALSE_ALARM, shadow_ratio: DEFAULT_SHADOW_RATIO }
    }
}

impl BackgroundConfig {
    /// Whether a background is configured (a file or a number of frames).
    pub fn is_configured(&self) -> bool {
        self.path.is_some() || self.frames > 0
    }

    /// Checks the documented ranges.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] for a false-alarm probability outside (0, 0.5) or a
    /// shadow ratio outside (0, 1].
    pub fn validate(&self) -> Result<()> {
        if !(self.false_alarm > 0.0 && self.false_alarm < 0.5) {
            return Err(VisionError::InvalidConfig {
                field: "mask.background.false_alarm",
                value: handfit_core::error::format_number(self.false_alarm),
                reason: "must be a probability in (0, 0.5)",
            });
        }
        if !(self.shadow_ratio > 0.0 && self.shadow_ratio <= 1.0) {
            return Err(VisionError::InvalidConfig {
                field: "mask.background.shadow_ratio",
                value: handfit_core::error::format_number(self.shadow_ratio),
                reason: "must be in (0, 1]",
            });
        }
        Ok(())
    }
}

/// A background: RGB per pixel on the 0–255 scale, and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct BackgroundModel {
    origin: String,
    width: u32,
    height: u32,
    rgb: Vec<[f32; 3]>,
}

/// The image's colours on the 0–255 scale (a gray image as equal channels).
pub(crate) fn rgb_255(image: &DecodedImage) -> Vec<[f32; 3]> {
    let scale = 255.0 / f32::from(image.bit_depth().max_value());
    match image.rgb() {
        Some(rgb) => rgb.iter().map(|p| p.map(|v| f32::from(v) * scale)).collect(),
        None => image.luma().iter().map(|&v| [f32::from(v) * scale; 3]).collect(),
    }
}

impl BackgroundModel {
    /// The background of one frame without the hand.
    pub fn from_image(image: &DecodedImage) -> Self {
        Self { origin: image.origin().to_string(), width: image.width(), height: image.height(), rgb: rgb_255(image) }
    }

    /// Loads a background frame.
    ///
    /// # Errors
    /// [`VisionError::BackgroundUnreadable`] with the loading error inside.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        load_png(path)
            .map(|image| Self::from_image(&image))
            .map_err(|e| VisionError::BackgroundUnreadable { path: path.to_path_buf(), source: Box::new(e) })
    }

    /// The per-pixel, per-channel median of `frames` (the lower middle value for an even
    /// count, so that the result is one of the observed values).
    ///
    /// # Errors
    /// [`VisionError::TooFewBackgroundFrames`] for no frames;
    /// [`VisionError::BackgroundSizeMismatch`] if a frame's size differs from the first's.
    pub fn median_of(frames: &[DecodedImage]) -> Result<Self> {
        let first = frames.first().ok_or(VisionError::TooFewBackgroundFrames { needed: 1, got: 0 })?;
        let (width, height) = (first.width(), first.height());
        let planes: Vec<Vec<[f32; 3]>> = frames
            .iter()
            .map(|f| {
                if (f.width(), f.height()) != (width, height) {
                    return Err(size_mismatch(f, first.origin(), width, height));
                }
                Ok(rgb_255(f))
            })
            .collect::<Result<_>>()?;
        let mut column = Vec::with_capacity(frames.len());
        let rgb = (0..planes[0].len())
            .map(|k| {
                std::array::from_fn(|ch| {
                    column.clear();
                    column.extend(planes.iter().map(|p| p[k][ch]));
                    column.sort_by(f32::total_cmp);
                    column[(column.len() - 1) / 2]
                })
            })
            .collect();
        let origin = format!("median of {} frames from {}", frames.len(), first.origin());
        Ok(Self { origin, width, height, rgb })
    }

    /// Where the background came from.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// Width and height, px.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

fn size_mismatch(image: &DecodedImage, background: &str, width: u32, height: u32) -> VisionError {
    VisionError::BackgroundSizeMismatch {
        origin: image.origin().to_string(),
        width: image.width(),
        height: image.height(),
        background: background.to_string(),
        background_width: width,
        background_height: height,
    }
}

/// The raw foreground of background difference (module docs), before clean-up, and a
/// description of the test for error messages.
///
/// # Errors
/// [`VisionError::BackgroundSizeMismatch`] if `image` and `background` differ in size.
pub(crate) fn foreground_by_difference(
    image: &DecodedImage,
    background: &BackgroundModel,
    config: &BackgroundConfig,
) -> Result<(Mask, String)> {
    if (image.width(), image.height()) != background.size() {
        return Err(size_mismatch(image, &background.origin, background.width, background.height));
    }
    let frame = rgb_255(image);
    let dot = |a: [f32; 3], b: [f32; 3]| f64::from(a[0] * b[0] + a[1] * b[1] + a[2] * b[2]);
    // A black background pixel has no direction: its brightness ratio is taken against
    // one level per channel, so the whole colour counts as residual.
    let ratios: Vec<f64> = frame.iter().zip(&background.rgb).map(|(&i, &e)| dot(i, e) / dot(e, e).max(3.0)).collect();
    let gain = handfit_core::stats::median(&ratios).unwrap_or(1.0);
    let residual = |k: usize, a: f64| {
        let (i, e) = (frame[k], background.rgb[k]);
        (0..3).map(|ch| (f64::from(i[ch]) - a * f64::from(e[ch])).powi(2)).sum::<f64>()
    };
    let chromatic: Vec<f64> = ratios.iter().enumerate().map(|(k, &a)| residual(k, a).sqrt()).collect();
    let band = |a: f64| a.clamp(config.shadow_ratio * gain, gain);
    let tested: Vec<f64> = ratios.iter().enumerate().map(|(k, &a)| residual(k, band(a))).collect();
    let quantile = chi2_2_quantile(1.0 - config.false_alarm);
    let noise_of = |values: &[f64]| {
        handfit_core::stats::median(values).map_or(MIN_NOISE_LEVEL, |m| (m / RAYLEIGH_MEDIAN).max(MIN_NOISE_LEVEL))
    };
    let first = noise_of(&chromatic);
    let kept: Vec<f64> =
        chromatic.iter().zip(&tested).filter(|(_, &r2)| r2 <= first * first * quantile).map(|(&c, _)| c).collect();
    let sigma = noise_of(&kept);
    let limit = sigma * sigma * quantile;
    let mut raw = Mask::from_vec(image.width(), image.height(), tested.iter().map(|&r2| r2 > limit).collect())?;
    let edges = refine_soft_edges(&mut raw, &frame, &background.rgb, &ratios, limit.sqrt());
    let detail = format!(
        "background difference against {}: noise {sigma:.2} levels, gain {gain:.3}, residual above {:.1} levels, \
         {} of {} edge pixels less than half hand",
        background.origin,
        limit.sqrt(),
        edges.dropped,
        edges.band
    );
    Ok((raw, detail))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::load::BitDepth;

    /// A textured colour scene, a darker disc (the hand's shadow) and, optionally, a
    /// skin-coloured square (the hand), with a global gain and deterministic noise.
    fn scene(hand: bool, gain: f32, seed: u32) -> DecodedImage {
        let (w, h) = (64u32, 48u32);
        let mut state = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
        let mut noise = move || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            (state % 7) as f32 - 3.0
        };
        let rgb = (0..h)
            .flat_map(|j| (0..w).map(move |i| (i, j)))
            .map(|(i, j)| {
                let base = [60.0 + 2.0 * i as f32, 90.0 + (j % 9) as f32 * 8.0, 140.0 - i as f32];
                let shadow = (i as f32 - 44.0).powi(2) + (j as f32 - 30.0).powi(2) < 80.0;
                let in_hand = hand && (20..36).contains(&i) && (12..32).contains(&j);
                let c = if in_hand {
                    [210.0, 150.0, 120.0]
                } else if shadow && hand {
                    base.map(|v| 0.6 * v)
                } else {
                    base
                };
                c.map(|v| (gain * v + noise()).round().clamp(0.0, 255.0) as u16)
            })
            .collect();
        DecodedImage::from_rgb("scene", w, h, BitDepth::Eight, rgb, None).unwrap()
    }

    #[test]
    fn the_hand_differs_and_its_shadow_and_the_lighting_do_not() {
        let background = BackgroundModel::from_image(&scene(false, 1.0, 1));
        let (raw, detail) =
            foreground_by_difference(&scene(true, 1.06, 2), &background, &BackgroundConfig::default()).unwrap();
        let hand = Mask::from_fn(64, 48, |i, j| (20..36).contains(&i) && (12..32).contains(&j));
        let wrong = raw.as_slice().iter().zip(hand.as_slice()).filter(|(a, b)| a != b).count();
        assert!(wrong <= 4, "{wrong} pixels wrong ({detail})");
        // Without the band the shadow is foreground.
        let strict = BackgroundConfig { shadow_ratio: 1.0, ..BackgroundConfig::default() };
        let (raw, _) = foreground_by_difference(&scene(true, 1.0, 2), &background, &strict).unwrap();
        assert!(raw.get(44, 30), "the shadow's centre counts once the band is closed");
    }

    #[test]
    fn the_median_of_frames_removes_a_moving_hand() {
        let frames: Vec<DecodedImage> = (0..5u32)
            .map(|k| {
                let mut img = scene(false, 1.0, 10 + k);
                let mut rgb = img.rgb().unwrap().to_vec();
                for j in 0..48u32 {
                    for i in (k * 12)..(k * 12 + 10) {
                        rgb[(j * 64 + i) as usize] = [220, 160, 130];
                    }
                }
                img = DecodedImage::from_rgb("f", 64, 48, BitDepth::Eight, rgb, None).unwrap();
                img
            })
            .collect();
        let median = BackgroundModel::median_of(&frames).unwrap();
        let clean = BackgroundModel::from_image(&scene(false, 1.0, 99));
        let worst = median.rgb.iter().zip(&clean.rgb).map(|(a, b)| (a[0] - b[0]).abs()).fold(0.0f32, f32::max);
        assert!(worst <= 6.0, "worst channel difference {worst}");
        assert!(median.origin().contains("median of 5 frames"));
    }

    #[test]
    fn sizes_and_frame_counts_are_errors() {
        let background = BackgroundModel::from_image(&scene(false, 1.0, 1));
        let small = DecodedImage::from_gray8("small.png", 32, 32, &[0; 1024]).unwrap();
        let e = foreground_by_difference(&small, &background, &BackgroundConfig::default()).unwrap_err();
        assert!(matches!(e, VisionError::BackgroundSizeMismatch { width: 32, background_width: 64, .. }), "{e}");
        assert!(e.to_string().contains("small.png") && e.to_string().contains("64x48"), "{e}");
        assert!(matches!(BackgroundModel::median_of(&[]), Err(VisionError::TooFewBackgroundFrames { .. })));
        let e = BackgroundModel::median_of(&[scene(false, 1.0, 1), small]).unwrap_err();
        assert!(matches!(e, VisionError::BackgroundSizeMismatch { .. }), "{e}");
        let e = BackgroundModel::load(std::path::Path::new("/nonexistent/bg.png")).unwrap_err();
        assert!(matches!(e, VisionError::BackgroundUnreadable { .. }) && e.to_string().contains("bg.png"), "{e}");
        let bad = BackgroundConfig { false_alarm: 0.0, ..BackgroundConfig::default() };
        assert!(bad.validate().is_err());
        let bad = BackgroundConfig { shadow_ratio: 1.5, ..BackgroundConfig::default() };
        assert!(bad.validate().is_err());
    }
}
