//! Skin colour: a Gaussian in the chroma plane (Cb, Cr) of ITU-R BT.601 YCbCr.
//!
//! Chroma from RGB on the 0–255 scale, full range (the JFIF form of BT.601):
//! `Cb = 128 − 0.168736 R − 0.331264 G + 0.5 B`, `Cr = 128 + 0.5 R − 0.418688 G − 0.081312 B`.
//! Luma is left out, so the model tolerates shading. A pixel is skin where its squared
//! Mahalanobis distance from the model's mean lies within the χ²₂ quantile of
//! [`SkinConfig::probability`]: under the model a skin pixel passes with that probability.
//!
//! The default model is the box that Chai and Ngan (1999, "Face segmentation using
//! skin-color map in videophone applications") found for skin of many tones, Cb ∈ [77, 127]
//! and Cr ∈ [133, 173], read as a Gaussian whose ±2σ span the box: mean (102, 153), std
//! 12.5 and 10. A user's skin and lighting lie somewhere in it; [`SkinModel::adapt`]
//! re-estimates the model from pixels inside the tracked hand.

use nalgebra::{Matrix2, Vector2};

use super::background::rgb_255;
use super::Mask;
use crate::error::{Result, VisionError};
use crate::guided::chi2_2_quantile;
use crate::load::DecodedImage;

/// Default [`SkinConfig::mean`]: the centre of Chai and Ngan's box (module docs).
pub const DEFAULT_SKIN_MEAN: [f64; 2] = [102.0, 153.0];
/// Default [`SkinConfig::cov`]: the box's half-widths as 2σ (module docs).
pub const DEFAULT_SKIN_COV: [[f64; 2]; 2] = [[12.5 * 12.5, 0.0], [0.0, 10.0 * 10.0]];
/// Default [`SkinConfig::probability`]: a skin pixel under the model is missed once in a
/// hundred (isolated misses inside the hand are filled as holes).
pub const DEFAULT_SKIN_PROBABILITY: f64 = 0.99;
/// Default [`SkinConfig::forgetting`]: each tracked frame's estimate weighs 0.2 against the
/// model so far, a memory of about five frames — a skin tone that drifts with the lighting
/// is followed within a few frames, one frame's misplaced silhouette moves it by a fifth.
pub const DEFAULT_FORGETTING: f64 = 0.2;
/// Fewest pixels a re-estimate needs (a 15 × 15 patch); a smaller silhouette leaves the
/// model as it is.
pub const MIN_ADAPT_PIXELS: usize = 225;
/// Concentration steps of [`SkinModel::estimate`] after its median start: two take a
/// minority of background pixels out (each step keeps the samples near the last estimate).
pub const TRIM_STEPS: usize = 2;
/// Mass of the Gaussian that a concentration step keeps ([`SkinModel::estimate`]): 0.99, so
/// a skin pixel is dropped once in a hundred.
pub const TRIM_PROBABILITY: f64 = 0.99;
/// Smallest chroma std of an estimated model, levels: the rounding of 8-bit RGB alone
/// spreads the chroma by about this, so a flat-coloured hand does not give a model that
/// rejects its own noise.
pub const MIN_CHROMA_STD: f64 = 1.0;

/// Settings of skin-colour segmentation ([`Segment::Skin`](super::Segment::Skin)).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SkinConfig {
    /// Mean (Cb, Cr) of the initial model, levels of 255 (default [`DEFAULT_SKIN_MEAN`]).
    pub mean: [f64; 2],
    /// Covariance of (Cb, Cr), levels² (default [`DEFAULT_SKIN_COV`]).
    pub cov: [[f64; 2]; 2],
    /// Probability mass of the model that counts as skin (default
    /// [`DEFAULT_SKIN_PROBABILITY`]; threshold its χ²₂ quantile).
    pub probability: f64,
    /// Re-estimate the model from each tracked frame (default true).
    pub adapt: bool,
    /// Weight of each frame's estimate against the model so far, in (0, 1] (default
    /// [`DEFAULT_FORGETTING`]).
    pub forgetting: f64,
}

impl Default for SkinConfig {
    fn default() -> Self {
        Self {
            mean: DEFAULT_SKIN_MEAN,
            cov: DEFAULT_SKIN_COV,
            probability: DEFAULT_SKIN_PROBABILITY,
            adapt: true,
            forgetting: DEFAULT_FORGETTING,
        }
    }
}

impl SkinConfig {
    /// Checks the documented ranges.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] for a covariance that is not symmetric positive
    /// definite, a probability outside (0, 1) or a forgetting factor outside (0, 1].
    pub fn validate(&self) -> Result<()> {
        let [[a, b], [c, d]] = self.cov;
        if !(a > 0.0 && d > 0.0 && b == c && a * d - b * c > 0.0 && a.is_finite() && d.is_finite()) {
            return Err(VisionError::InvalidConfig {
                field: "mask.skin.cov",
                value: format!("{:?}", self.cov),
                reason: "must be symmetric positive definite",
            });
        }
        if !self.mean.iter().all(|m| m.is_finite()) {
            return Err(VisionError::InvalidConfig {
                field: "mask.skin.mean",
                value: format!("{:?}", self.mean),
                reason: "must be finite",
            });
        }
        if !(self.probability > 0.0 && self.probability < 1.0) {
            return Err(VisionError::InvalidConfig {
                field: "mask.skin.probability",
                value: handfit_core::error::format_number(self.probability),
                reason: "must be in (0, 1)",
            });
        }
        if !(self.forgetting > 0.0 && self.forgetting <= 1.0) {
            return Err(VisionError::InvalidConfig {
                field: "mask.skin.forgetting",
                value: handfit_core::error::format_number(self.forgetting),
                reason: "must be in (0, 1]",
            });
        }
        Ok(())
    }
}

/// A Gaussian skin model over (Cb, Cr), levels of 255.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkinModel {
    /// Mean (Cb, Cr).
    pub mean: Vector2<f64>,
    /// Covariance, symmetric positive definite.
    pub cov: Matrix2<f64>,
}

/// BT.601 full-range chroma (Cb, Cr) of an RGB triple on the 0–255 scale.
pub fn chroma_601(rgb: [f32; 3]) -> Vector2<f64> {
    let [r, g, b] = rgb.map(f64::from);
    Vector2::new(128.0 - 0.168_736 * r - 0.331_264 * g + 0.5 * b, 128.0 + 0.5 * r - 0.418_688 * g - 0.081_312 * b)
}

impl SkinModel {
    /// The initial model of `config`.
    pub fn from_config(config: &SkinConfig) -> Self {
        let [[a, b], [c, d]] = config.cov;
        Self { mean: Vector2::new(config.mean[0], config.mean[1]), cov: Matrix2::new(a, b, c, d) }
    }

    /// The raw foreground: pixels within the χ²₂ quantile of `probability`, and a
    /// description for error messages.
    pub(crate) fn foreground(&self, image: &DecodedImage, probability: f64) -> Result<(Mask, String)> {
        let info = self.cov.try_inverse().unwrap_or_else(Matrix2::zeros);
        let limit = chi2_2_quantile(probability);
        let raw = rgb_255(image)
            .into_iter()
            .map(|p| {
                let d = chroma_601(p) - self.mean;
                d.dot(&(info * d)) <= limit
            })
            .collect();
        let detail = format!(
            "skin colour within χ²₂({probability}) of (Cb, Cr) = ({:.1}, {:.1}), std ({:.1}, {:.1})",
            self.mean.x,
            self.mean.y,
            self.cov[(0, 0)].sqrt(),
            self.cov[(1, 1)].sqrt()
        );
        Ok((Mask::from_vec(image.width(), image.height(), raw)?, detail))
    }

    /// The Gaussian of the chroma of `image`'s pixels inside `inside`, estimated robustly,
    /// its stds floored at [`MIN_CHROMA_STD`]; `None` with fewer than [`MIN_ADAPT_PIXELS`]
    /// pixels or for masks of another size.
    ///
    /// A tracked silhouette a few pixels off takes in some background (and eroding it would
    /// leave out the hand's darker rim, whose chroma is smaller: the model would then miss
    /// it), so the estimate starts from the coordinate-wise median and MAD and then takes [`TRIM_STEPS`]
    /// concentration steps: the mean and covariance of the samples within the χ²₂ quantile
    /// of [`TRIM_PROBABILITY`] of the last estimate, the covariance divided by that
    /// truncation's consistency factor `P(χ²₄ ≤ q) / P(χ²₂ ≤ q)` (exact for Gaussian samples).
    pub fn estimate(image: &DecodedImage, inside: &Mask) -> Option<Self> {
        if (inside.width(), inside.height()) != (image.width(), image.height()) {
            return None;
        }
        let samples: Vec<Vector2<f64>> = rgb_255(image)
            .into_iter()
            .zip(inside.as_slice())
            .filter(|(_, &keep)| keep)
            .map(|(p, _)| chroma_601(p))
            .collect();
        if samples.len() < MIN_ADAPT_PIXELS {
            return None;
        }
        let (cb, cr): (Vec<f64>, Vec<f64>) = samples.iter().map(|s| (s.x, s.y)).unzip();
        let robust = |v: &[f64]| {
            let m = handfit_core::stats::median(v).unwrap_or(0.0);
            let s = handfit_core::stats::mad(v).unwrap_or(0.0) * handfit_core::stats::MAD_TO_STD;
            (m, s.max(MIN_CHROMA_STD))
        };
        let ((mb, sb), (mr, sr)) = (robust(&cb), robust(&cr));
        let mut model = Self { mean: Vector2::new(mb, mr), cov: Matrix2::new(sb * sb, 0.0, 0.0, sr * sr) };
        let q = chi2_2_quantile(TRIM_PROBABILITY);
        // P(χ²₄ ≤ q) = 1 − e^(−q/2)(1 + q/2); P(χ²₂ ≤ q) = TRIM_PROBABILITY.
        let consistency = (1.0 - (-q / 2.0).exp() * (1.0 + q / 2.0)) / TRIM_PROBABILITY;
        for _ in 0..TRIM_STEPS {
            let Some(info) = model.cov.try_inverse() else { break };
            let kept: Vec<&Vector2<f64>> = samples
                .iter()
                .filter(|s| {
                    let d = *s - model.mean;
                    d.dot(&(info * d)) <= q
                })
                .collect();
            if kept.len() < MIN_ADAPT_PIXELS {
                break;
            }
            let n = kept.len() as f64;
            let mean = kept.iter().copied().sum::<Vector2<f64>>() / n;
            let mut cov =
                kept.iter().map(|s| (*s - mean) * (*s - mean).transpose()).sum::<Matrix2<f64>>() / (n * consistency);
            for k in 0..2 {
                cov[(k, k)] = cov[(k, k)].max(MIN_CHROMA_STD * MIN_CHROMA_STD);
            }
            model = Self { mean, cov };
        }
        Some(model)
    }

    /// The model blended with a frame's estimate `new` of weight `forgetting`: the moments
    /// of the mixture `(1 − λ) self + λ new`, so a mean that moves widens the covariance by
    /// `λ (1 − λ) δ δᵀ` while it moves.
    pub fn blend(&self, new: &SkinModel, forgetting: f64) -> Self {
        let l = forgetting;
        let delta = new.mean - self.mean;
        Self {
            mean: self.mean + l * delta,
            cov: (1.0 - l) * self.cov + l * new.cov + l * (1.0 - l) * delta * delta.transpose(),
        }
    }

    /// Re-estimates the model from the pixels inside `inside` ([`SkinModel::estimate`]) and
    /// blends it in ([`SkinModel::blend`]); returns whether it changed.
    pub fn adapt(&mut self, image: &DecodedImage, inside: &Mask, forgetting: f64) -> bool {
        match Self::estimate(image, inside) {
            Some(new) => {
                *self = self.blend(&new, forgetting);
                true
            }
            None => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::load::BitDepth;

    /// A square of `skin` on a gray-blue textured background.
    fn image(skin: [u16; 3]) -> DecodedImage {
        let rgb = (0..48u32)
            .flat_map(|j| (0..64u32).map(move |i| (i, j)))
            .map(|(i, j)| {
                if (16..48).contains(&i) && (8..40).contains(&j) {
                    skin.map(|v| v + (i + j) as u16 % 5)
                } else {
                    [90 + (i % 7) as u16 * 5, 110, 140 + (j % 5) as u16 * 6]
                }
            })
            .collect();
        DecodedImage::from_rgb("skin", 64, 48, BitDepth::Eight, rgb, None).unwrap()
    }

    #[test]
    fn chroma_of_gray_is_neutral_and_of_skin_inside_the_default_box() {
        let gray = chroma_601([100.0; 3]);
        assert!((gray.x - 128.0).abs() < 1e-9 && (gray.y - 128.0).abs() < 1e-9);
        let skin = chroma_601([200.0, 150.0, 120.0]);
        assert!((77.0..=127.0).contains(&skin.x) && (133.0..=173.0).contains(&skin.y), "{skin:?}");
    }

    #[test]
    fn the_default_model_finds_skin_and_adapts_to_a_shifted_tone() {
        let cfg = SkinConfig::default();
        let model = SkinModel::from_config(&cfg);
        let square = Mask::from_fn(64, 48, |i, j| (16..48).contains(&i) && (8..40).contains(&j));
        let (raw, _) = model.foreground(&image([200, 150, 120]), cfg.probability).unwrap();
        assert_eq!(raw, square);
        // A tone outside the default model ((Cb, Cr) ≈ (131, 132)) is missed, until adapted.
        let shifted = image([150, 140, 150]);
        let (raw, _) = model.foreground(&shifted, cfg.probability).unwrap();
        assert!(raw.count() < 50, "{} pixels pass before adaptation", raw.count());
        let mut adapted = model;
        for _ in 0..20 {
            assert!(adapted.adapt(&shifted, &square, cfg.forgetting));
        }
        let (raw, _) = adapted.foreground(&shifted, cfg.probability).unwrap();
        let wrong = raw.as_slice().iter().zip(square.as_slice()).filter(|(a, b)| a != b).count();
        assert!(wrong < 20, "{wrong} pixels wrong after adaptation");
        // Too small a silhouette leaves the model as it is.
        let tiny = Mask::from_fn(64, 48, |i, j| i < 10 && j < 10);
        let mut copy = adapted;
        assert!(!copy.adapt(&shifted, &tiny, 0.5) && copy == adapted);
    }

    #[test]
    fn blending_keeps_the_mixture_moments() {
        let a = SkinModel { mean: Vector2::new(0.0, 0.0), cov: Matrix2::identity() };
        let b = SkinModel { mean: Vector2::new(2.0, 0.0), cov: Matrix2::identity() };
        let m = a.blend(&b, 0.5);
        assert!((m.mean.x - 1.0).abs() < 1e-12);
        // Var of an equal mixture of N(0, 1) and N(2, 1) along x: 1 + 1 = 2.
        assert!((m.cov[(0, 0)] - 2.0).abs() < 1e-12 && (m.cov[(1, 1)] - 1.0).abs() < 1e-12);
        assert_eq!(a.blend(&b, 1.0), b);
    }

    #[test]
    fn bad_settings_are_named() {
        let bad = SkinConfig { cov: [[1.0, 2.0], [2.0, 1.0]], ..SkinConfig::default() };
        assert!(bad.validate().unwrap_err().to_string().contains("mask.skin.cov"));
        let bad = SkinConfig { forgetting: 0.0, ..SkinConfig::default() };
        assert!(bad.validate().unwrap_err().to_string().contains("mask.skin.forgetting"));
        let bad = SkinConfig { probability: 1.0, ..SkinConfig::default() };
        assert!(bad.validate().is_err());
    }
}
