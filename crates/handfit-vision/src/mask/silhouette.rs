//! From a decoded image to a clean silhouette mask.

use std::path::Path;

use super::background::BackgroundConfig;
use super::clean::{fill_holes_in_place, largest_component_in_place, open_close_in_place};
use super::segment::{Segment, Segmenter};
use super::skin::SkinConfig;
use super::{Connectivity, Mask};
use crate::error::{Result, VisionError};
use crate::load::{load_png, BitDepth, DecodedImage};

/// How the luminance threshold is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Threshold {
    /// Otsu's level (imageproc's `otsu_level`) on an 8-bit version of the luminance:
    /// 8-bit images as they are, 16-bit images stretched linearly from their minimum to
    /// their maximum onto 0..=255.
    #[default]
    Otsu,
    /// A fixed level as a fraction of full scale in [0, 1]: a pixel is bright when its
    /// luminance exceeds `level · max` (max = 255 or 65535).
    Level(f64),
}

/// Which side of the threshold is the hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Polarity {
    /// The class that touches fewer pixels of the image frame is the hand (a forearm cut
    /// by the frame touches far fewer than the background does); a tie, or a class that is
    /// empty (a uniform image), counts as bright.
    #[default]
    Auto,
    /// The hand is brighter than the background.
    Bright,
    /// The hand is darker than the background.
    Dark,
}

/// Whether an alpha channel is taken as the mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlphaMode {
    /// Use alpha when present and not constant (opacity above half scale = hand);
    /// otherwise threshold the luminance.
    #[default]
    Auto,
    /// Always threshold the luminance.
    Ignore,
}

/// Settings of [`mask_from_image`] and of a [`Segmenter`]. The defaults suit a silhouette,
/// or a hand on a plain background; colour frames from a camera take
/// [`Segment::Background`] or [`Segment::Skin`] (DESIGN.md §8).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaskConfig {
    /// Threshold choice (default Otsu).
    pub threshold: Threshold,
    /// Foreground polarity (default auto).
    pub polarity: Polarity,
    /// Alpha handling (default auto).
    pub alpha: AlphaMode,
    /// Radius of the diamond-shaped structuring element of the open-then-close clean-up,
    /// px (see [`open_close`](super::open_close)); 0 turns clean-up off. Default 1.
    pub cleanup_radius: u8,
    /// Adjacency of the kept foreground component (default eight).
    pub connectivity: Connectivity,
    /// Fill background regions that do not reach the image frame (default true).
    pub fill_holes: bool,
    /// How the hand is told from the rest (default [`Segment::Auto`]: the luminance
    /// threshold above, or background difference when a background is configured).
    pub segment: Segment,
    /// Background-difference settings ([`Segment::Background`]).
    pub background: BackgroundConfig,
    /// Skin-colour settings ([`Segment::Skin`]).
    pub skin: SkinConfig,
}

impl Default for MaskConfig {
    fn default() -> Self {
        Self {
            threshold: Threshold::Otsu,
            polarity: Polarity::Auto,
            alpha: AlphaMode::Auto,
            cleanup_radius: 1,
            connectivity: Connectivity::Eight,
            fill_holes: true,
            segment: Segment::Auto,
            background: BackgroundConfig::default(),
            skin: SkinConfig::default(),
        }
    }
}

impl MaskConfig {
    /// Checks the documented ranges.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] for a level outside [0, 1] or not finite, and for the
    /// background and skin settings out of range ([`BackgroundConfig::validate`],
    /// [`SkinConfig::validate`]).
    pub fn validate(&self) -> Result<()> {
        self.background.validate()?;
        self.skin.validate()?;
        if let Threshold::Level(level) = self.threshold {
            if !(0.0..=1.0).contains(&level) {
                return Err(VisionError::InvalidConfig {
                    field: "threshold.level",
                    value: handfit_core::error::format_number(level),
                    reason: "must be a fraction of full scale in [0, 1]",
                });
            }
        }
        Ok(())
    }
}

/// Segments `image` and cleans the result into one silhouette.
///
/// Steps: the raw foreground of [`MaskConfig::segment`] — alpha or luminance threshold,
/// background difference or skin colour — then the open-then-close clean-up, the largest
/// connected component, hole filling. One image on its own: a background from the median
/// of frames, and skin adaptation, need a [`Segmenter`] that sees the sequence.
///
/// # Errors
/// [`VisionError::InvalidConfig`] (see [`MaskConfig::validate`]);
/// [`VisionError::NoForeground`] if nothing is foreground after thresholding or after
/// clean-up; [`VisionError::AllForeground`] if everything is. Both name the image's origin
/// and say which threshold and value range were found. Background difference: those of
/// [`Segmenter::new`] and [`Segmenter::mask`].
pub fn mask_from_image(image: &DecodedImage, config: &MaskConfig) -> Result<Mask> {
    Segmenter::new(config)?.mask(image)
}

/// The luminance (or alpha) threshold of [`MaskConfig`], cleaned: today's silhouette path.
pub(crate) fn mask_by_threshold(image: &DecodedImage, config: &MaskConfig, scratch: &mut Vec<bool>) -> Result<Mask> {
    let (w, h) = (image.width(), image.height());
    let (raw, detail) = match image.alpha().filter(|a| config.alpha == AlphaMode::Auto && !is_constant(a)) {
        Some(alpha) => {
            let half = image.bit_depth().max_value() / 2;
            let data = alpha.iter().map(|&a| a > half).collect();
            (data, format!("alpha above {half}"))
        }
        None => threshold_luma(image, config),
    };
    clean_silhouette(Mask::from_vec(w, h, raw)?, config, image.origin(), &detail, scratch)
}

/// The clean-up every segmentation shares: a raw foreground that is neither empty nor
/// everything, the open-then-close, the largest component and (if configured) hole
/// filling, and the same check after them. `detail` says how `raw` was made, for errors.
/// Each step works in `raw` itself (the open-then-close with `scratch` as its second
/// buffer, reused from frame to frame by a [`Segmenter`](super::Segmenter)), where
/// making a new mask per step cost four zeroed or copied buffers of the image's size per
/// frame.
pub(crate) fn clean_silhouette(
    raw: Mask,
    config: &MaskConfig,
    origin: &str,
    detail: &str,
    scratch: &mut Vec<bool>,
) -> Result<Mask> {
    check_extremes(&raw, origin, detail)?;
    let mut mask = raw;
    open_close_in_place(&mut mask, config.cleanup_radius, scratch);
    largest_component_in_place(&mut mask, config.connectivity);
    if config.fill_holes {
        fill_holes_in_place(&mut mask, config.connectivity);
    }
    check_extremes(&mask, origin, &format!("{detail}, after clean-up with radius {}", config.cleanup_radius))?;
    Ok(mask)
}

/// [`load_png`] then [`mask_from_image`].
///
/// # Errors
/// Every error of both, naming the file.
pub fn load_silhouette(path: impl AsRef<Path>, config: &MaskConfig) -> Result<Mask> {
    mask_from_image(&load_png(path)?, config)
}

fn is_constant(values: &[u16]) -> bool {
    values.first().is_none_or(|&v0| values.iter().all(|&v| v == v0))
}

fn check_extremes(mask: &Mask, origin: &str, detail: &str) -> Result<()> {
    let count = mask.count();
    if count == 0 {
        return Err(VisionError::NoForeground { origin: origin.to_string(), detail: detail.to_string() });
    }
    if count == mask.as_slice().len() {
        return Err(VisionError::AllForeground { origin: origin.to_string(), detail: detail.to_string() });
    }
    Ok(())
}

/// Foreground by luminance, and a description of the threshold for error messages.
fn threshold_luma(image: &DecodedImage, config: &MaskConfig) -> (Vec<bool>, String) {
    let luma = image.luma();
    let max_value = image.bit_depth().max_value();
    let lo = luma.iter().copied().min().unwrap_or(0);
    let hi = luma.iter().copied().max().unwrap_or(0);
    let range = format!("luma in {lo}..={hi} of {max_value}");
    let (bright, how): (Vec<bool>, String) = if lo == hi {
        // Uniform: no threshold separates anything; call it bright if above half scale.
        (vec![lo > max_value / 2; luma.len()], "uniform image".to_string())
    } else {
        match config.threshold {
            Threshold::Level(level) => {
                let cut = level * f64::from(max_value);
                (luma.iter().map(|&v| f64::from(v) > cut).collect(), format!("level {cut:.1}"))
            }
            Threshold::Otsu => {
                let to_eight = || -> Vec<u8> {
                    match image.bit_depth() {
                        BitDepth::Eight => luma.iter().map(|&v| v as u8).collect(),
                        BitDepth::Sixteen => {
                            let span = u32::from(hi - lo);
                            luma.iter().map(|&v| ((u32::from(v - lo) * 255 + span / 2) / span) as u8).collect()
                        }
                    }
                };
                // The samples lent to the image for Otsu's level and taken back, not copied.
                let (level, eight) = match image::GrayImage::from_raw(image.width(), image.height(), to_eight()) {
                    Some(g) => (imageproc::contrast::otsu_level(&g), g.into_raw()),
                    // Not reached (the planes hold width × height samples).
                    None => (127, to_eight()),
                };
                let scale = if image.bit_depth() == BitDepth::Eight { "" } else { " on the stretched 8-bit scale" };
                (eight.iter().map(|&v| v > level).collect(), format!("Otsu level {level}{scale}"))
            }
        }
    };
    let n_bright = super::count_true(&bright);
    let bright_is_hand = match config.polarity {
        Polarity::Bright => true,
        Polarity::Dark => false,
        Polarity::Auto if n_bright == 0 || n_bright == bright.len() => true,
        Polarity::Auto => {
            // Each pixel of the frame once: the first and last rows, then the first and last
            // columns of the rows between.
            let (w, h) = (image.width() as usize, image.height() as usize);
            let mut on_frame = [0usize; 2];
            let rows: &[usize] = match h {
                0 => &[],
                1 => &[0],
                _ => &[0, h - 1],
            };
            for &j in rows {
                for &b in &bright[j * w..(j + 1) * w] {
                    on_frame[usize::from(b)] += 1;
                }
            }
            for j in 1..h.saturating_sub(1) {
                on_frame[usize::from(bright[j * w])] += 1;
                if w > 1 {
                    on_frame[usize::from(bright[j * w + w - 1])] += 1;
                }
            }
            on_frame[1] <= on_frame[0]
        }
    };
    let side = if bright_is_hand { "bright" } else { "dark" };
    let data = if bright_is_hand { bright } else { bright.into_iter().map(|b| !b).collect() };
    (data, format!("{how}, {side} foreground, {range}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::load::MEMORY_ORIGIN;

    fn disc_image(w: u32, h: u32, fg: u8, bg: u8) -> DecodedImage {
        let data: Vec<u8> = (0..h)
            .flat_map(|j| (0..w).map(move |i| (i, j)))
            .map(|(i, j)| {
                let (du, dv) = (f64::from(i) + 0.5 - 20.0, f64::from(j) + 0.5 - 16.0);
                if du * du + dv * dv < 100.0 {
                    fg
                } else {
                    bg
                }
            })
            .collect();
        DecodedImage::from_gray8(MEMORY_ORIGIN, w, h, &data).expect("valid test image")
    }

    #[test]
    fn polarity_auto_finds_bright_and_dark_hands() {
        let cfg = MaskConfig::default();
        let bright = mask_from_image(&disc_image(40, 32, 220, 20), &cfg).expect("bright disc");
        let dark = mask_from_image(&disc_image(40, 32, 20, 220), &cfg).expect("dark disc");
        assert_eq!(bright, dark);
        assert!(bright.get(20, 16) && !bright.get(0, 0));
        let forced = MaskConfig { polarity: Polarity::Dark, ..cfg.clone() };
        // Forcing the wrong polarity keeps the background, whose hole (the disc) is filled.
        assert!(matches!(
            mask_from_image(&disc_image(40, 32, 220, 20), &forced),
            Err(VisionError::AllForeground { .. })
        ));
    }

    #[test]
    fn fixed_level_and_sixteen_bit() {
        let img8 = disc_image(40, 32, 200, 50);
        let luma16: Vec<u16> = img8.luma().iter().map(|&v| v * 257).collect();
        let img16 = DecodedImage::new("x16", 40, 32, BitDepth::Sixteen, luma16, None).expect("valid");
        let otsu8 = mask_from_image(&img8, &MaskConfig::default()).expect("8-bit");
        let otsu16 = mask_from_image(&img16, &MaskConfig::default()).expect("16-bit");
        assert_eq!(otsu8, otsu16);
        let level = MaskConfig { threshold: Threshold::Level(0.5), ..MaskConfig::default() };
        assert_eq!(mask_from_image(&img16, &level).expect("level"), otsu8);
        let bad = MaskConfig { threshold: Threshold::Level(1.5), ..MaskConfig::default() };
        assert!(matches!(mask_from_image(&img8, &bad), Err(VisionError::InvalidConfig { .. })));
    }

    #[test]
    fn varying_alpha_carries_the_mask() {
        let img = disc_image(40, 32, 255, 0);
        let alpha: Vec<u16> = img.luma().to_vec();
        let flat: Vec<u16> = vec![128; img.luma().len()];
        let with_alpha = DecodedImage::new("a", 40, 32, BitDepth::Eight, flat.clone(), Some(alpha)).expect("valid");
        assert!(mask_from_image(&with_alpha, &MaskConfig::default()).expect("alpha").get(20, 16));
        let ignore = MaskConfig { alpha: AlphaMode::Ignore, ..MaskConfig::default() };
        let err = mask_from_image(&with_alpha, &ignore).expect_err("uniform luma");
        assert!(matches!(err, VisionError::AllForeground { .. } | VisionError::NoForeground { .. }));
        // Constant alpha is ignored: the luminance decides.
        let opaque =
            DecodedImage::new("o", 40, 32, BitDepth::Eight, img.luma().to_vec(), Some(vec![255; 1280])).expect("valid");
        assert!(mask_from_image(&opaque, &MaskConfig::default()).expect("luma").get(20, 16));
    }

    #[test]
    fn uniform_images_name_the_origin() {
        let black = DecodedImage::from_gray8("black.png", 16, 16, &[0; 256]).expect("valid");
        let white = DecodedImage::from_gray8("white.png", 16, 16, &[255; 256]).expect("valid");
        let e = mask_from_image(&black, &MaskConfig::default()).expect_err("black");
        assert!(matches!(e, VisionError::NoForeground { .. }) && e.to_string().contains("black.png"), "{e}");
        let e = mask_from_image(&white, &MaskConfig::default()).expect_err("white");
        assert!(matches!(e, VisionError::AllForeground { .. }) && e.to_string().contains("white.png"), "{e}");
    }

    #[test]
    fn config_round_trips_through_serde() {
        let cfg = MaskConfig { threshold: Threshold::Level(0.25), polarity: Polarity::Dark, ..MaskConfig::default() };
        let json = serde_json::to_string(&cfg).expect("serialize");
        assert_eq!(serde_json::from_str::<MaskConfig>(&json).expect("deserialize"), cfg);
        assert_eq!(serde_json::from_str::<MaskConfig>("{}").expect("defaults"), MaskConfig::default());
    }
}
