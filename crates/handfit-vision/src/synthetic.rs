//! Synthetic silhouette sequences: the simulator's true states drawn by the renderer,
//! optionally damaged — for tests, benchmarks and demonstrations (PNG + truth).
//!
//! [`upright_motion`] fits the simulator's motion to an image: the wrist near the bottom
//! edge (room for a forearm to leave it), the hand pointing up, the palm turned about its
//! long axis by a given roll (0°: the flexion plane is the image plane; 90°: the palm
//! faces the camera), the scale chosen so that the straight hand fits.

use handfit_core::model::HandModel;
use handfit_core::sim::{MotionConfig, Simulator};
use nalgebra::{DVector, UnitQuaternion, Vector3};

use crate::error::{Result, VisionError};
use crate::mask::{mask_from_image, Mask, MaskConfig};
use crate::render::{render_into, RenderConfig};
use crate::sketch::{degrade, gray_from_mask, Degradation};

/// How frames are drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticConfig {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Renderer settings (e.g. a forearm).
    pub render: RenderConfig,
    /// Damage: boundary noise, specks, holes ([`degrade`], its seed offset by the frame
    /// index), then a noisy gray image thresholded back by [`mask_from_image`] with
    /// [`MaskConfig::default`]. `None`: the rendered mask as it is.
    pub damage: Option<Degradation>,
}

impl SyntheticConfig {
    /// 320 × 240, forearm, no damage.
    pub fn qvga() -> Self {
        Self { width: 320, height: 240, render: RenderConfig::with_forearm(), damage: None }
    }
}

/// One frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticFrame {
    /// Frame index.
    pub frame: usize,
    /// The true state.
    pub truth: DVector<f64>,
    /// The silhouette.
    pub mask: Mask,
}

/// A simulator's motion of `model` with true shape `shape` (`r_f_k`…, `palm_w, palm_h,
/// palm_d`) fitted to a `width × height` image: hand pointing up (hand x → −v), palm
/// rolled about hand x by `roll_deg` (° ; rolls of ±15°, turns of ±12° about the palm
/// normal and ±8° about hand z on top), wrist at 88 % of the height with ±4 % translation,
/// scale such that the palm and the longest straight finger fill the rest with a margin.
pub fn upright_motion(width: u32, height: u32, model: &HandModel, shape: &[f64], roll_deg: f64) -> MotionConfig {
    let (w, h) = (f64::from(width), f64::from(height));
    let l = model.layout();
    let palm_h = shape.get(3 * l.fingers() + 1).copied().unwrap_or(0.0);
    let finger = (0..l.fingers()).map(|f| shape.iter().skip(3 * f).take(3).sum::<f64>()).fold(0.0, f64::max);
    let wrist_v = 0.88 * h;
    let amplitude = 0.04 * h;
    let room = wrist_v - amplitude - 0.08 * h;
    let scale = if palm_h + finger > 0.0 { (room / (palm_h + finger)).min(1.0) } else { 1.0 };
    let base = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_2)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll_deg.to_radians());
    let q = base.quaternion();
    MotionConfig {
        centre: [0.5 * w, wrist_v],
        translation_amplitude: amplitude,
        base_rotation: [q.w, q.i, q.j, q.k],
        rotation_amplitude: [15f64.to_radians(), 12f64.to_radians(), 8f64.to_radians()],
        scale,
        ..MotionConfig::default()
    }
}

/// Unit tests' true states: a simulated motion of `model` fitted to 320 × 240
/// ([`upright_motion`], roll 10°), the shape at its constraints' range centres (40, 80, 90
/// and 20 px where a range is open), drawn with `seed`, at `frames`.
#[cfg(test)]
pub(crate) fn midrange_states(model: &HandModel, seed: u64, frames: &[usize]) -> Vec<DVector<f64>> {
    use handfit_core::sim::SimConfig;
    let cons = model.default_constraints().expect("constraints");
    let l = model.layout();
    let mid = |i: usize, fallback: f64| {
        let (lo, hi) = cons.entry_bounds(i);
        if lo.is_finite() && hi.is_finite() {
            0.5 * (lo + hi)
        } else {
            fallback
        }
    };
    let mut shape = Vec::new();
    for f in 0..l.fingers() {
        for k in 1..=3 {
            shape.push(mid(l.r(f, k), 40.0));
        }
    }
    shape.extend([mid(l.palm_w(), 80.0), mid(l.palm_h(), 90.0), mid(l.palm_d(), 20.0)]);
    let motion = upright_motion(320, 240, model, &shape, 10.0);
    let sim = Simulator::new(model, &cons, &shape, SimConfig { seed, motion, ..SimConfig::default() }).expect("sim");
    frames.iter().map(|&k| sim.truth_at(k)).collect()
}

/// Frames of a simulated sequence, drawn on demand (random access; nothing is stored).
#[derive(Debug, Clone)]
pub struct SyntheticSequence {
    model: HandModel,
    sim: Simulator,
    config: SyntheticConfig,
}

impl SyntheticSequence {
    /// A sequence of `sim`'s true states of `model`, drawn as `config` says.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] for a bad render setting or an image size of 0;
    /// [`VisionError::SizeLimit`] for one above [`MAX_WIDTH`](crate::MAX_WIDTH) ×
    /// [`MAX_HEIGHT`](crate::MAX_HEIGHT).
    pub fn new(model: HandModel, sim: Simulator, config: SyntheticConfig) -> Result<Self> {
        config.render.validate()?;
        crate::check_image_size("synthetic sequence", config.width, config.height)?;
        if config.width == 0 || config.height == 0 {
            return Err(VisionError::InvalidConfig {
                field: "width, height",
                value: format!("{}x{}", config.width, config.height),
                reason: "must be positive",
            });
        }
        Ok(Self { model, sim, config })
    }

    /// The model.
    pub fn model(&self) -> &HandModel {
        &self.model
    }

    /// Frame `k`.
    ///
    /// # Errors
    /// [`VisionError::Core`] if the simulator's state does not fit the model; the errors of
    /// [`mask_from_image`] if damage leaves no silhouette.
    pub fn frame(&self, k: usize) -> Result<SyntheticFrame> {
        let truth = self.sim.truth_at(k);
        let mut mask = Mask::new(self.config.width, self.config.height);
        render_into(&mut mask, &self.model, truth.as_slice(), &self.config.render)?;
        if let Some(d) = &self.config.damage {
            let d = Degradation { seed: d.seed.wrapping_add(k as u64).wrapping_mul(0x9E37_79B9), ..*d };
            let damaged = degrade(&mask, &d);
            let gray = gray_from_mask(&damaged, 205, 45, 25, d.seed ^ 0xABCD)?;
            mask = mask_from_image(&gray, &MaskConfig::default())?;
        }
        Ok(SyntheticFrame { frame: k, truth, mask })
    }

    /// Frames `0..n`, drawn one at a time.
    pub fn frames(&self, n: usize) -> impl Iterator<Item = Result<SyntheticFrame>> + '_ {
        (0..n).map(|k| self.frame(k))
    }
}

/// `mask` as an 8-bit gray PNG (foreground 255).
///
/// # Errors
/// [`VisionError::Corrupt`] if the encoder fails (it does not for valid sizes).
pub fn png_from_mask(mask: &Mask) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    let encoder = image::codecs::png::PngEncoder::new(&mut bytes);
    image::ImageEncoder::write_image(
        encoder,
        &mask.as_slice().iter().map(|&v| if v { 255u8 } else { 0 }).collect::<Vec<_>>(),
        mask.width(),
        mask.height(),
        image::ExtendedColorType::L8,
    )
    .map_err(|e| VisionError::Corrupt { origin: crate::MEMORY_ORIGIN.to_string(), message: e.to_string() })?;
    Ok(bytes)
}
