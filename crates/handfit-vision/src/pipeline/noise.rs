//! The record's noise learnt from the sequence's own innovations
//! ([`NoiseAdaptationConfig`]): each entry kind's claimed variance is scaled by the factor
//! that makes its innovations at the prediction as large as the filter says they are.
//!
//! The assembly's stds are a model of the project's own silhouettes. On another
//! appearance (a rounded palm, tapering fingers, a camera's mask) an entry kind can err
//! several times more than it claims, and the filter then takes its information at face
//! value: the bands narrow far below the error. The innovation `ν = y − h(x̄)` of an entry at
//! the prediction has variance `Hᵢ P̄ Hᵢᵀ + λ rᵢ²` if the entry's true noise is `λ` times
//! the claimed variance `rᵢ²` (covariance matching, Mehra 1970). For every kind `λ` is the
//! value at which the median of `νᵢ² / (Hᵢ P̄ Hᵢᵀ + λ rᵢ²)` over the kind's recent entries is
//! the χ²₁ median: a median, so the gross outliers the robust update already limits do not
//! set it. `λ` never goes below 1: a record is never trusted beyond what it claims.

use std::collections::VecDeque;

use handfit_core::measurement::{linearize_into, Residuals, ScalarEntry};
use handfit_core::observation::{EntryId, LineObs, ObsNoise, Observation, PointObs};
use nalgebra::{DMatrix, DVector};

use crate::error::{Result, VisionError};
#[cfg(doc)]
use crate::outline::OutlineConfig;

/// Median of the χ² distribution with one degree of freedom (statrs gives the same to
/// 1e-10; a constant here because the adaptation runs every frame).
const CHI2_1_MEDIAN: f64 = 0.454_936_423_119_572_7;

/// Largest variance factor: an entry kind `10⁴` times noisier than claimed (100 × its
/// std) carries no usable information, and the bisection needs a finite bracket.
const MAX_FACTOR: f64 = 1e4;

/// Settings of the noise adaptation (`observe.noise_adaptation`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseAdaptationConfig {
    /// Entries of one kind kept for its median (the most recent; default 256). The sample
    /// median's relative standard error is about `1.25·√2/√n` of a χ²₁ median's spread,
    /// 11 % at 256, and the memory stays bounded however long the sequence is.
    pub samples: usize,
    /// Entries of a kind needed before its factor leaves 1 (default 16): below that the
    /// median's standard error exceeds a third of its value.
    pub min_samples: usize,
}

impl Default for NoiseAdaptationConfig {
    fn default() -> Self {
        Self { samples: 256, min_samples: 16 }
    }
}

impl NoiseAdaptationConfig {
    /// Checks the documented ranges.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] naming the field.
    pub fn validate(&self) -> Result<()> {
        if self.min_samples == 0 || self.samples < self.min_samples {
            return Err(VisionError::InvalidConfig {
                field: "observe.noise_adaptation",
                value: format!("samples {}, min_samples {}", self.samples, self.min_samples),
                reason: "min_samples must be ≥ 1 and samples ≥ min_samples",
            });
        }
        Ok(())
    }
}

/// The entry kinds whose noise is learnt apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum EntryKind {
    Wrist,
    Tip,
    Joint,
    AxisAngle,
    AxisOffset,
    PalmAngle,
    PalmOffset,
    /// The outline's residuals ([`crate::outline`]), one kind: their std is one boundary std.
    Outline,
}

const KINDS: usize = 8;

impl EntryKind {
    fn of(id: &EntryId) -> Self {
        match *id {
            EntryId::Wrist(_) => Self::Wrist,
            EntryId::Joint { j: 3, .. } => Self::Tip,
            EntryId::Joint { .. } => Self::Joint,
            EntryId::Axis { c: 0, .. } => Self::AxisAngle,
            EntryId::Axis { .. } => Self::AxisOffset,
            EntryId::PalmLine { c: 0, .. } => Self::PalmAngle,
            EntryId::PalmLine { .. } => Self::PalmOffset,
            EntryId::Residual(_) => Self::Outline,
        }
    }
}

/// One entry's innovation statistics: `ν²`, `Hᵢ P̄ Hᵢᵀ`, `rᵢ²`.
#[derive(Debug, Clone, Copy)]
struct Sample {
    nu2: f64,
    predicted: f64,
    claimed: f64,
}

/// The running adaptation of one track.
#[derive(Debug, Clone)]
pub(super) struct NoiseAdaptation {
    config: NoiseAdaptationConfig,
    samples: [VecDeque<Sample>; KINDS],
    factors: [f64; KINDS],
    entries: Vec<ScalarEntry>,
    ratios: Vec<f64>,
}

impl NoiseAdaptation {
    pub(super) fn new(config: NoiseAdaptationConfig) -> Self {
        Self {
            config,
            samples: std::array::from_fn(|_| VecDeque::with_capacity(config.samples)),
            factors: [1.0; KINDS],
            entries: Vec::new(),
            ratios: Vec::new(),
        }
    }

    /// The variance factor of a kind (1 until it has enough entries).
    pub(super) fn factor(&self, kind: EntryKind) -> f64 {
        self.factors[kind as usize]
    }

    /// Adds the record's innovations at the prediction `(mean, cov)` and re-estimates the
    /// factors of the kinds it holds. `obs` carries the claimed stds (`noise` where it gives
    /// none).
    pub(super) fn learn(
        &mut self,
        model: &handfit_core::model::HandModel,
        mean: &DVector<f64>,
        cov: &DMatrix<f64>,
        obs: &Observation,
        noise: &ObsNoise,
    ) -> Result<()> {
        linearize_into(model, mean.as_slice(), obs, &mut self.entries)
            .map_err(|source| VisionError::Core { context: "noise adaptation: the record's innovations", source })?;
        self.absorb(cov, noise);
        Ok(())
    }

    /// Adds the outline residuals' innovations at the prediction `(mean, cov)` and
    /// re-estimates their factor. A residual's std is its boundary std inflated for the
    /// correlated neighbours that share its error ([`OutlineConfig::residual_std`]); that
    /// inflation discounts their joint information, not one residual's spread, so each
    /// residual is compared with the boundary std `marginal_std_px`.
    pub(super) fn learn_residuals(
        &mut self,
        model: &handfit_core::model::HandModel,
        mean: &DVector<f64>,
        cov: &DMatrix<f64>,
        residuals: &dyn Residuals,
        marginal_std_px: f64,
    ) -> Result<()> {
        self.entries.clear();
        residuals
            .linearise_append(model, mean.as_slice(), &mut self.entries)
            .map_err(|source| VisionError::Core { context: "noise adaptation: the outline's innovations", source })?;
        for e in &mut self.entries {
            e.std = Some(marginal_std_px);
        }
        self.absorb(cov, &ObsNoise::default());
        Ok(())
    }

    /// The linearised entries in `self.entries` into their kinds' samples, and the touched
    /// kinds' factors.
    fn absorb(&mut self, cov: &DMatrix<f64>, noise: &ObsNoise) {
        let mut touched = [false; KINDS];
        for e in &self.entries {
            let kind = EntryKind::of(&e.id);
            let mut predicted = 0.0;
            for (a, va) in e.row.entries() {
                for (b, vb) in e.row.entries() {
                    predicted += va * cov[(a, b)] * vb;
                }
            }
            let r = e.std.unwrap_or_else(|| noise.std_for(&e.id));
            let nu = e.innovation();
            if !(nu.is_finite() && predicted.is_finite() && r > 0.0) {
                continue;
            }
            let q = &mut self.samples[kind as usize];
            if q.len() == self.config.samples {
                q.pop_front();
            }
            q.push_back(Sample { nu2: nu * nu, predicted: predicted.max(0.0), claimed: r * r });
            touched[kind as usize] = true;
        }
        for k in 0..KINDS {
            if touched[k] && self.samples[k].len() >= self.config.min_samples {
                self.factors[k] = matched_factor(&self.samples[k], &mut self.ratios);
            }
        }
        log::debug!("noise factors (wrist, tip, joint, axis α, axis ρ, palm α, palm ρ, outline): {:.2?}", self.factors);
    }

    /// The record with every entry's std scaled by the square root of its kind's factor
    /// (`noise` where the record gives none).
    pub(super) fn apply(&self, mut obs: Observation, noise: &ObsNoise) -> Observation {
        let point = |p: &mut PointObs, kind: EntryKind, id: EntryId| {
            let f = self.factor(kind);
            if f > 1.0 {
                p.std = Some(p.std.unwrap_or_else(|| noise.std_for(&id)) * f.sqrt());
            }
        };
        let line = |l: &mut LineObs, angle: EntryKind, offset: EntryKind, ids: [EntryId; 2]| {
            let (fa, fr) = (self.factor(angle), self.factor(offset));
            if fa > 1.0 {
                l.std_alpha = Some(l.std_alpha.unwrap_or_else(|| noise.std_for(&ids[0])) * fa.sqrt());
            }
            if fr > 1.0 {
                l.std_rho = Some(l.std_rho.unwrap_or_else(|| noise.std_for(&ids[1])) * fr.sqrt());
            }
            if let Some(c) = l.cov_alpha_rho.as_mut() {
                *c *= (fa * fr).sqrt();
            }
        };
        if let Some(w) = obs.wrist.as_mut() {
            point(w, EntryKind::Wrist, EntryId::Wrist(0));
        }
        for (f, js) in obs.joints.iter_mut().enumerate() {
            for (j, p) in js.iter_mut().enumerate() {
                if let Some(p) = p.as_mut() {
                    let kind = if j == 3 { EntryKind::Tip } else { EntryKind::Joint };
                    point(p, kind, EntryId::Joint { f: f as u8, j: j as u8, c: 0 });
                }
            }
        }
        for (f, ls) in obs.axes.iter_mut().enumerate() {
            for (j, l) in ls.iter_mut().enumerate() {
                if let Some(l) = l.as_mut() {
                    let ids = [0, 1].map(|c| EntryId::Axis { f: f as u8, j: j as u8, c });
                    line(l, EntryKind::AxisAngle, EntryKind::AxisOffset, ids);
                }
            }
        }
        for (e, l) in obs.palm_lines.iter_mut().enumerate() {
            if let Some(l) = l.as_mut() {
                let ids = [0, 1].map(|c| EntryId::PalmLine { e: e as u8, c });
                line(l, EntryKind::PalmAngle, EntryKind::PalmOffset, ids);
            }
        }
        obs
    }
}

/// The factor `λ ≥ 1` at which the median of `ν² / (predicted + λ claimed)` is the χ²₁
/// median (1 if it is already at or below it at `λ = 1`). The median falls as `λ` grows, so
/// the root is bracketed in `[1, MAX_FACTOR]` and found by bisection in `log λ`.
fn matched_factor(samples: &VecDeque<Sample>, ratios: &mut Vec<f64>) -> f64 {
    let mut median_at = |lambda: f64| {
        ratios.clear();
        ratios.extend(samples.iter().map(|s| s.nu2 / (s.predicted + lambda * s.claimed)));
        let mid = ratios.len() / 2;
        let (_, m, _) = ratios.select_nth_unstable_by(mid, f64::total_cmp);
        *m
    };
    if median_at(1.0) <= CHI2_1_MEDIAN {
        return 1.0;
    }
    if median_at(MAX_FACTOR) > CHI2_1_MEDIAN {
        return MAX_FACTOR;
    }
    let (mut lo, mut hi) = (0.0f64, MAX_FACTOR.ln());
    // 40 halvings of a bracket of ln 10⁴ ≈ 9.2 leave 1e-11 in log λ.
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if median_at(mid.exp()) > CHI2_1_MEDIAN {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi)).exp()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;

    fn draws(true_factor: f64, predicted: f64, claimed: f64, n: usize, seed: u64) -> VecDeque<Sample> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let z: f64 = rng.sample(StandardNormal);
                let nu = z * (predicted + true_factor * claimed).sqrt();
                Sample { nu2: nu * nu, predicted, claimed }
            })
            .collect()
    }

    #[test]
    fn the_factor_recovers_a_known_noise_ratio_and_never_goes_below_one() {
        let mut ratios = Vec::new();
        for (truth, seed) in [(1.0, 1), (4.0, 2), (25.0, 3)] {
            let mut found = Vec::new();
            for s in 0..20 {
                found.push(matched_factor(&draws(truth, 0.5, 2.0, 256, 100 * seed + s), &mut ratios));
            }
            found.sort_by(f64::total_cmp);
            let median = found[10];
            if truth > 1.0 {
                // 11 % relative error per estimate; the median of 20 is well inside 15 %.
                assert!((median / truth - 1.0).abs() < 0.15, "truth {truth}: median estimate {median}");
            }
            assert!(found.iter().all(|&f| f >= 1.0), "{found:?}");
        }
        // A record noisier than claimed only through the prediction's spread keeps 1.
        let only_predicted = draws(0.0, 3.0, 1.0, 256, 9);
        let f = matched_factor(&only_predicted, &mut ratios);
        assert_eq!(f, 1.0, "the prediction's own spread is not the record's noise");
    }

    #[test]
    fn a_quarter_of_gross_outliers_moves_the_factor_little() {
        let mut ratios = Vec::new();
        let mut s = draws(4.0, 0.0, 1.0, 256, 5);
        for (k, x) in s.iter_mut().enumerate() {
            if k % 4 == 0 {
                x.nu2 = 1e6;
            }
        }
        let f = matched_factor(&s, &mut ratios);
        // A quarter of outliers moves the median to the 2/3 quantile of the rest: 4 × 0.967 / 0.455 ≈ 8.5
        // at most; the mean-matching estimate would be ~1e5.
        assert!(f > 3.0 && f < 10.0, "{f}");
    }
}
