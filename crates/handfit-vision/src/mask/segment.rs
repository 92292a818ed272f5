//! Choosing the segmentation of a frame, and the state a sequence carries: the
//! background, and the skin model as it adapts.

use std::fmt;

use super::background::{foreground_by_difference, BackgroundModel};
use super::silhouette::{clean_silhouette, mask_by_threshold, MaskConfig};
use super::skin::SkinModel;
use super::Mask;
use crate::error::{Result, VisionError};
use crate::load::DecodedImage;

/// How the hand is told from the rest of a frame ([`MaskConfig::segment`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Segment {
    /// A silhouette (a 1-bit or 2-level image, or a varying alpha channel) is thresholded;
    /// otherwise background difference when a background is configured or set, else the
    /// luminance threshold as for [`Segment::Threshold`]. The choice is logged (info) when
    /// it changes.
    #[default]
    Auto,
    /// The alpha or luminance threshold of [`MaskConfig`] (for silhouettes, and a bright or
    /// dark hand on a plain background).
    Threshold,
    /// Difference from a background frame without the hand
    /// ([`BackgroundConfig`](super::BackgroundConfig)): any background, a fixed camera.
    Background,
    /// Skin colour ([`SkinConfig`](super::SkinConfig)): a moving camera or no background
    /// frame, a background without skin-coloured regions.
    Skin,
}

impl Segment {
    /// The names the CLI and the Python binding take: `auto`, `threshold`, `background`,
    /// `skin` (the serde names).
    pub const NAMES: [&'static str; 4] = ["auto", "threshold", "background", "skin"];

    /// This segmentation's name (one of [`Segment::NAMES`]).
    pub fn name(self) -> &'static str {
        match self {
            Segment::Auto => "auto",
            Segment::Threshold => "threshold",
            Segment::Background => "background",
            Segment::Skin => "skin",
        }
    }

    /// The segmentation of one of [`Segment::NAMES`].
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] for any other name.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "auto" => Ok(Segment::Auto),
            "threshold" => Ok(Segment::Threshold),
            "background" => Ok(Segment::Background),
            "skin" => Ok(Segment::Skin),
            other => Err(VisionError::InvalidConfig {
                field: "mask.segment",
                value: other.to_string(),
                reason: "must be auto, threshold, background or skin",
            }),
        }
    }
}

/// The method a [`Segmenter`] used for a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Alpha or luminance threshold.
    Threshold,
    /// Background difference.
    Background,
    /// Skin colour.
    Skin,
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Method::Threshold => "threshold",
            Method::Background => "background difference",
            Method::Skin => "skin colour",
        })
    }
}

/// Segmentation over a sequence: [`MaskConfig`] plus the background and the skin model.
///
/// A [`Pipeline`](crate::pipeline::Pipeline) holds one, and after each tracked frame
/// hands it the tracked model's silhouette ([`Segmenter::adapt`]).
#[derive(Debug, Clone)]
pub struct Segmenter {
    config: MaskConfig,
    background: Option<BackgroundModel>,
    skin: SkinModel,
    last: Option<Method>,
    /// The silhouette clean-up's second buffer, reused from frame to frame.
    scratch: Vec<bool>,
}

/// Whether `image` is a silhouette already: at most two luminance values (1-bit, or any
/// 2-level image), or an alpha channel that varies.
fn is_silhouette(image: &DecodedImage) -> bool {
    if image.alpha().is_some_and(|a| a.iter().any(|&v| v != a[0])) {
        return true;
    }
    let luma = image.luma();
    let first = luma.first().copied().unwrap_or(0);
    let other = luma.iter().copied().find(|&v| v != first);
    // Folds without an early exit, which the compiler vectorises: on a silhouette (the
    // common case) every pixel is read either way.
    let level_count_within_two =
        other.is_none_or(|o| luma.iter().fold(true, |all, &v| all & ((v == first) | (v == o))));
    let gray = image.rgb().is_none_or(|rgb| rgb.iter().fold(true, |all, p| all & (p[0] == p[1]) & (p[1] == p[2])));
    level_count_within_two && gray
}

impl Segmenter {
    /// A segmenter for `config`; loads its background file if one is configured.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] ([`MaskConfig::validate`]);
    /// [`VisionError::BackgroundUnreadable`] for a background file that cannot be loaded.
    pub fn new(config: &MaskConfig) -> Result<Self> {
        config.validate()?;
        let background = config.background.path.as_deref().map(BackgroundModel::load).transpose()?;
        Ok(Self {
            config: config.clone(),
            background,
            skin: SkinModel::from_config(&config.skin),
            last: None,
            scratch: Vec::new(),
        })
    }

    /// The frames still needed for a background from the median of the first frames
    /// ([`BackgroundConfig::frames`](super::BackgroundConfig::frames)): 0 once a
    /// background is known or when none is asked for.
    pub fn background_frames_needed(&self) -> usize {
        if self.background.is_some() {
            0
        } else {
            self.config.background.frames
        }
    }

    /// Sets the background (for example the median of the first frames,
    /// [`BackgroundModel::median_of`]).
    pub fn set_background(&mut self, background: BackgroundModel) {
        self.background = Some(background);
    }

    /// The background, once known.
    pub fn background(&self) -> Option<&BackgroundModel> {
        self.background.as_ref()
    }

    /// The skin model as it stands.
    pub fn skin(&self) -> &SkinModel {
        &self.skin
    }

    /// The method of the last frame segmented.
    pub fn last_method(&self) -> Option<Method> {
        self.last
    }

    fn choose(&self, image: &DecodedImage) -> (Method, &'static str) {
        use Segment as S;
        match self.config.segment {
            S::Threshold => (Method::Threshold, "asked for"),
            S::Background => (Method::Background, "asked for"),
            S::Skin => (Method::Skin, "asked for"),
            S::Auto if is_silhouette(image) => (Method::Threshold, "auto: a 2-level image or alpha is a silhouette"),
            S::Auto if self.background.is_some() || self.config.background.is_configured() => {
                (Method::Background, "auto: a background is configured")
            }
            S::Auto => (Method::Threshold, "auto: no background configured, luminance threshold"),
        }
    }

    /// The silhouette of one frame: the raw foreground of the chosen method (see
    /// [`Segment`]), cleaned as [`mask_from_image`](super::mask_from_image) says.
    ///
    /// # Errors
    /// [`VisionError::NoForeground`] / [`VisionError::AllForeground`] as
    /// [`mask_from_image`](super::mask_from_image); background difference:
    /// [`VisionError::NoBackground`] before a background is known,
    /// [`VisionError::BackgroundSizeMismatch`] for a frame of another size.
    pub fn mask(&mut self, image: &DecodedImage) -> Result<Mask> {
        let (method, reason) = self.choose(image);
        if self.last != Some(method) {
            log::info!("{}: segmentation by {method} ({reason})", image.origin());
            self.last = Some(method);
        }
        match method {
            Method::Threshold => mask_by_threshold(image, &self.config, &mut self.scratch),
            Method::Background => {
                let background = self
                    .background
                    .as_ref()
                    .ok_or_else(|| VisionError::NoBackground { origin: image.origin().to_string() })?;
                let (raw, detail) = foreground_by_difference(image, background, &self.config.background)?;
                clean_silhouette(raw, &self.config, image.origin(), &detail, &mut self.scratch)
            }
            Method::Skin => {
                let (raw, detail) = self.skin.foreground(image, self.config.skin.probability)?;
                clean_silhouette(raw, &self.config, image.origin(), &detail, &mut self.scratch)
            }
        }
    }

    /// Whether [`Segmenter::adapt`] would use a tracked silhouette: the last frame was
    /// segmented by skin colour and [`SkinConfig::adapt`](super::SkinConfig::adapt) is on.
    pub fn adapts(&self) -> bool {
        self.last == Some(Method::Skin) && self.config.skin.adapt
    }

    /// After a tracked frame: re-estimates the skin model from `image`'s pixels inside
    /// `tracked` (the tracked model's silhouette) and blends it in with the forgetting
    /// factor ([`SkinModel::adapt`]). Does nothing unless [`Segmenter::adapts`]; returns
    /// whether the model changed.
    pub fn adapt(&mut self, image: &DecodedImage, tracked: &Mask) -> bool {
        self.adapts() && self.skin.adapt(image, tracked, self.config.skin.forgetting)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::load::BitDepth;

    fn disc(fg: [u16; 3], bg: [u16; 3], textured: bool) -> DecodedImage {
        let rgb = (0..32u32)
            .flat_map(|j| (0..40u32).map(move |i| (i, j)))
            .map(|(i, j)| {
                let inside = (i as f64 - 20.0).powi(2) + (j as f64 - 16.0).powi(2) < 80.0;
                let t = if textured { ((i * 3 + j) % 4) as u16 } else { 0 };
                if inside {
                    fg.map(|v| v + t)
                } else {
                    bg.map(|v| v + t)
                }
            })
            .collect();
        DecodedImage::from_rgb("disc", 40, 32, BitDepth::Eight, rgb, None).unwrap()
    }

    #[test]
    fn names_parse_as_serde_writes_them() {
        for name in Segment::NAMES {
            let parsed = Segment::parse(name).unwrap();
            assert_eq!(parsed.name(), name);
            assert_eq!(serde_json::to_string(&parsed).unwrap(), format!("\"{name}\""));
        }
        assert!(Segment::parse("colour").unwrap_err().to_string().contains("mask.segment"));
    }

    #[test]
    fn auto_thresholds_silhouettes_and_uses_a_configured_background() {
        let two_level = disc([255; 3], [0; 3], false);
        assert!(is_silhouette(&two_level));
        assert!(!is_silhouette(&disc([200, 150, 120], [40, 60, 90], true)));
        assert!(!is_silhouette(&disc([200, 150, 120], [0; 3], false)), "colour is not a silhouette");
        let mut seg = Segmenter::new(&MaskConfig::default()).unwrap();
        let m = seg.mask(&two_level).unwrap();
        assert_eq!(seg.last_method(), Some(Method::Threshold));
        assert!(m.get(20, 16) && !m.get(0, 0));
        seg.set_background(BackgroundModel::from_image(&disc([40, 60, 90], [40, 60, 90], true)));
        let colour = disc([200, 150, 120], [40, 60, 90], true);
        assert_eq!(seg.mask(&colour).unwrap(), m);
        assert_eq!(seg.last_method(), Some(Method::Background));
        // A silhouette stays a silhouette with a background known.
        seg.mask(&two_level).unwrap();
        assert_eq!(seg.last_method(), Some(Method::Threshold));
    }

    #[test]
    fn background_asked_for_without_one_is_an_error_and_skin_adapts_only_when_asked() {
        let cfg = MaskConfig { segment: Segment::Background, ..MaskConfig::default() };
        let mut seg = Segmenter::new(&cfg).unwrap();
        let e = seg.mask(&disc([200, 150, 120], [40, 60, 90], true)).unwrap_err();
        assert!(matches!(e, VisionError::NoBackground { .. }), "{e}");
        let frames =
            MaskConfig { background: super::super::BackgroundConfig { frames: 3, ..Default::default() }, ..cfg };
        assert_eq!(Segmenter::new(&frames).unwrap().background_frames_needed(), 3);

        let skin = MaskConfig { segment: Segment::Skin, ..MaskConfig::default() };
        let mut seg = Segmenter::new(&skin).unwrap();
        let image = disc([200, 150, 120], [40, 60, 90], true);
        let m = seg.mask(&image).unwrap();
        assert!(m.get(20, 16) && !m.get(0, 0));
        let before = *seg.skin();
        assert!(seg.adapt(&image, &m) && *seg.skin() != before, "the disc's tone is learnt");
        let off = MaskConfig { skin: super::super::SkinConfig { adapt: false, ..Default::default() }, ..skin };
        let mut seg = Segmenter::new(&off).unwrap();
        seg.mask(&image).unwrap();
        assert!(!seg.adapts() && !seg.adapt(&image, &m));
    }
}
