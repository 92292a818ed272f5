//! Tracker settings.

use serde::{Deserialize, Serialize};

use super::ambiguity;
use super::fixed_scale::FIXED_SCALE_REL_STD;
use super::noise::ProcessNoise;
use super::update::UpdateMethod;
use crate::error::{CoreError, Result};
use crate::observation::ObsNoise;
use crate::truncation::DEFAULT_SKIP;

/// Tracker settings. Every field has a documented default ([`TrackerConfig::default`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// Process noise (default [`ProcessNoise::default`]).
    pub process_noise: ProcessNoise,
    /// Observation noise assumed by the filter (default [`ObsNoise::default`]).
    pub obs_noise: ObsNoise,
    /// Truncation skip threshold c_skip (default 3).
    pub skip: f64,
    /// Most hypotheses kept (default 4; 1 disables the multiple-hypothesis logic).
    pub max_hypotheses: usize,
    /// Known weak-perspective scale `s = |q|²` to hold fixed (default: free).
    pub fixed_scale: Option<f64>,
    /// κ below which a segment is depth-ambiguous (default 0.25, see [`ambiguity`]).
    pub ambiguity_threshold: f64,
    /// A hypothesis whose mean violates a constraint by more than this many of its std
    /// is rejected (default 3).
    pub reject_threshold: f64,
    /// Two hypotheses merge when no state entry differs by more than this many
    /// (pooled) standard deviations (default 1).
    pub merge_distance: f64,
    /// Hypotheses whose normalised weight falls below this are pruned (default 1e-3).
    pub prune_weight: f64,
    /// Linearisation of the update (default: iterated, 3 linearisations).
    pub update: UpdateMethod,
    /// Huber threshold k (normalised innovation units) beyond which an entry is
    /// down-weighted (default 4; `None` = plain Gaussian update). Consistent innovations
    /// exceed 4σ with probability 6e-5, so this only acts on outliers and lost tracks.
    pub robust_threshold: Option<f64>,
    /// How the pose constraints (joint limits) enter the recursion (default
    /// [`LimitFeedback::WhenViolated`]; the paper's is [`LimitFeedback::EveryFrame`]).
    pub pose_limits: LimitFeedback,
    /// Inflate entries' noise variance by the second-order term of h over the prior's
    /// spread (default [`CurvatureInflation::Off`]; see `docs/findings/honest-bands.md` for
    /// what each form does and does not fix).
    pub curvature_inflation: CurvatureInflation,
    /// After the update, give each flexion angle whose posterior lies within `skip` of its
    /// std of a joint limit the moments of its exact posterior along the update's regression
    /// line on it, where the angle's own entries are in the record and fit their prediction
    /// (a χ² gate; default off; `tracker/fold.rs`, `docs/findings/honest-bands.md`, "At the
    /// joint limits" and "The fold correction's gate"). Up to 41 linearisations per such angle
    /// and frame.
    pub fold_correction: bool,
    /// Which entries the fold correction moves (default [`FoldScope::State`], the whole
    /// regression line; only read with [`fold_correction`](Self::fold_correction) on).
    pub fold_scope: FoldScope,
}

/// Which entries the fold correction moves along the update's regression line on a corrected
/// flexion angle (`tracker/fold.rs`).
///
/// The exact posterior along the line is taken over the angle alone: the likelihood's bend at
/// a fold is a property of that finger's entries. Along the whole line the correction also
/// moves every entry the posterior correlates with the angle (the scale and the lengths
/// among them) by their regression on it, so a fold's second-order term, seen through the
/// correlations the linearised update left, also reaches the hand's shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FoldScope {
    /// The whole regression line: every entry by its regression on the angle (the moments of
    /// the exact posterior along the line).
    #[default]
    State,
    /// The corrected finger's block only: its four joint angles and their velocities move by
    /// their regression on the angle; every other entry (the palm's pose, the other fingers,
    /// the scale and the shape) keeps its mean and covariance, as a Schmidt (consider) update
    /// keeps the states it does not estimate. The cross covariances are those of a Joseph
    /// update with that restricted gain where the band narrows, and are left as they were
    /// where it widens; either way the covariance stays positive semi-definite.
    Finger,
    /// The pose and its velocities (the palm's position and rotation, every joint angle),
    /// without the quaternion's component along `q/|q|`: the scale (to first order) and the
    /// shape keep their means and variances, in the same Schmidt form as
    /// [`Finger`](Self::Finger).
    Pose,
    /// The whole line without the quaternion's component along `q/|q|`: every entry moves
    /// by its regression on the angle but the scale, which keeps its mean and variance to
    /// first order (the Schmidt form of [`Finger`](Self::Finger)). With the scale held
    /// fixed ([`TrackerConfig::fixed_scale`]) it is not estimated, and this is
    /// [`State`](Self::State).
    AllButScale,
}

impl FoldScope {
    /// Both scopes, in the order of the enum.
    pub const ALL: [FoldScope; 4] = [FoldScope::State, FoldScope::Finger, FoldScope::Pose, FoldScope::AllButScale];

    /// Parses `"state"`, `"finger"`, `"pose"` or `"all_but_scale"`.
    ///
    /// # Errors
    /// [`CoreError::Parse`] for another name.
    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name).ok_or_else(|| CoreError::Parse {
            what: "fold_scope".into(),
            message: format!("{name:?} is none of \"state\", \"finger\", \"pose\", \"all_but_scale\""),
        })
    }
    /// The name [`parse`](Self::parse) accepts (the serde name too).
    pub fn name(self) -> &'static str {
        match self {
            FoldScope::State => "state",
            FoldScope::Finger => "finger",
            FoldScope::Pose => "pose",
            FoldScope::AllButScale => "all_but_scale",
        }
    }
}

/// Which entries the update inflates by their curvature over the prior's spread, and along
/// which directions (`tracker/curvature.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CurvatureInflation {
    /// None: the plain (iterated) EKF update.
    #[default]
    Off,
    /// Every record entry along every principal direction of the prior: an
    /// eigendecomposition of P and 2·d linearisations per linearisation point (about 8× the
    /// step's cost; allocates).
    Full,
    /// Each finger's joint and axis entries along the principal directions of the prior's
    /// block over that finger's four joint angles (where a flexion near ±90° out of the image
    /// plane bends h): a 4 × 4 eigendecomposition and 8 projections of the finger per finger;
    /// no allocation.
    Fingers,
    /// [`Fingers`](Self::Fingers) with each direction's secant taken over the spread the
    /// entry's own update leaves along it instead of the prior's: nearly nothing where h is
    /// measured and nearly linear (off the folds), the same as `Fingers` where the entry
    /// hardly sees the direction or bends as much as it moves. The same cost; no allocation.
    FingersDamped,
}

impl CurvatureInflation {
    /// Every form, in the order of the enum.
    pub const ALL: [CurvatureInflation; 4] = [
        CurvatureInflation::Off,
        CurvatureInflation::Full,
        CurvatureInflation::Fingers,
        CurvatureInflation::FingersDamped,
    ];

    /// Parses `"off"`, `"full"`, `"fingers"` or `"fingers_damped"` (also with `-`).
    ///
    /// # Errors
    /// [`CoreError::Parse`] for another name.
    pub fn parse(name: &str) -> Result<Self> {
        let key = name.replace('-', "_");
        Self::ALL.into_iter().find(|c| c.name() == key).ok_or_else(|| CoreError::Parse {
            what: "curvature_inflation".into(),
            message: format!("{name:?} is none of \"off\", \"full\", \"fingers\", \"fingers_damped\""),
        })
    }
    /// The name [`parse`](Self::parse) accepts (the serde name too).
    pub fn name(self) -> &'static str {
        match self {
            CurvatureInflation::Off => "off",
            CurvatureInflation::Full => "full",
            CurvatureInflation::Fingers => "fingers",
            CurvatureInflation::FingersDamped => "fingers_damped",
        }
    }
}

/// How the constraints on pose entries (joint limits, the ones that move with the hand)
/// act on the recursive belief. Shape-only constraints always act as in
/// [`LimitFeedback::WhenViolated`].
///
/// The moment-matched Gaussian of a cut keeps mass beyond the bound, so cutting the
/// prediction every frame cuts the same tail again and again: with the truth resting on a
/// bound the belief ends inside it and over-confident. [`WhenViolated`](LimitFeedback::WhenViolated)
/// keeps the recursion free of such repeated cuts and applies the limits to the
/// linearisation point and the reported belief instead (the shape-only constraints have
/// always been handled so).
///
/// On the consistency test's sequences `EveryFrame` about doubles the shape block's NEES;
/// through the vision pipeline the two are not told apart (docs/findings/consistency.md,
/// "What the filter gets wrong").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LimitFeedback {
    /// Truncate every frame's prediction by the pose constraints (paper §4.2, DESIGN.md §7
    /// read literally).
    EveryFrame,
    /// Cut the recursion only by constraints its mean violates; every constraint is
    /// applied to the linearisation point and the reported belief, once per frame.
    #[default]
    WhenViolated,
    /// [`WhenViolated`](LimitFeedback::WhenViolated), and the recursion is also cut by every
    /// constraint that holds less than half its mass with the mean inside: a belief whose
    /// band spans the whole range (for a range cut at both ends, wider than about 0.74 of
    /// the range as a std). For a bound on one side only that is the same rule, so
    /// `WhenViolated` and this differ only where a belief has grown wider than its range,
    /// on predictions alone (a run of frames without entries): the Gaussian then puts most
    /// of its mass outside the range, and an update linearised there can take its mean
    /// dozens of its narrowed stds beyond the limits, where the reported cuts move every
    /// correlated entry, scale included (`docs/findings/honest-bands.md`, "Frames without
    /// entries"). Cutting it once adds what the limits say, and the cut belief (about a
    /// uniform's std over the range) is not cut again until it has grown past the rule.
    WhenMostlyOutside,
}

impl LimitFeedback {
    /// Parses `"every_frame"` / `"when_violated"` (also with `-`).
    ///
    /// # Errors
    /// [`CoreError::Parse`] for another name.
    pub fn parse(name: &str) -> Result<Self> {
        match name.replace('-', "_").as_str() {
            "every_frame" => Ok(LimitFeedback::EveryFrame),
            "when_violated" => Ok(LimitFeedback::WhenViolated),
            "when_mostly_outside" => Ok(LimitFeedback::WhenMostlyOutside),
            _ => Err(CoreError::Parse {
                what: "pose_limits".into(),
                message: format!("{name:?} is none of \"every_frame\", \"when_violated\", \"when_mostly_outside\""),
            }),
        }
    }
    /// The name [`parse`](Self::parse) accepts.
    pub fn name(self) -> &'static str {
        match self {
            LimitFeedback::EveryFrame => "every_frame",
            LimitFeedback::WhenViolated => "when_violated",
            LimitFeedback::WhenMostlyOutside => "when_mostly_outside",
        }
    }
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            process_noise: ProcessNoise::default(),
            obs_noise: ObsNoise::default(),
            skip: DEFAULT_SKIP,
            max_hypotheses: 4,
            fixed_scale: None,
            ambiguity_threshold: ambiguity::DEFAULT_AMBIGUITY_THRESHOLD,
            reject_threshold: 3.0,
            merge_distance: 1.0,
            prune_weight: 1e-3,
            update: UpdateMethod::default(),
            robust_threshold: Some(4.0),
            pose_limits: LimitFeedback::default(),
            curvature_inflation: CurvatureInflation::Off,
            fold_correction: false,
            fold_scope: FoldScope::State,
        }
    }
}

/// Largest accepted [`TrackerConfig::fixed_scale`]: a fixed scale s holds the quaternion's
/// norm at √s, and a tracker's belief must stay within
/// [`MAX_PRIOR_MAGNITUDE`](crate::gaussian::MAX_PRIOR_MAGNITUDE) = 1e12 to be given back to
/// [`Tracker::reset`](crate::tracker::Tracker::reset) or a smoothing window's restart, so
/// s ≤ 1e24. (Numerically the filter itself ran up to 1e154: the fixed-scale projection's
/// variance `(FIXED_SCALE_REL_STD · s)²` overflows f64 near 1.3e158.) Real scales are near 1.
pub const MAX_FIXED_SCALE: f64 = 1e24;

impl TrackerConfig {
    pub(crate) fn validate(&self) -> Result<()> {
        self.process_noise.validate()?;
        self.obs_noise.validate()?;
        let positive = |name: &str, v: f64| -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(CoreError::InvalidParameter {
                    name: name.into(),
                    reason: "must be positive and finite".into(),
                    value: v,
                })
            }
        };
        positive("skip", self.skip)?;
        positive("reject_threshold", self.reject_threshold)?;
        positive("merge_distance", self.merge_distance)?;
        if !(0.0..1.0).contains(&self.prune_weight) {
            return Err(CoreError::InvalidParameter {
                name: "prune_weight".into(),
                reason: "must be in [0, 1)".into(),
                value: self.prune_weight,
            });
        }
        if !(0.0..=1.0).contains(&self.ambiguity_threshold) {
            return Err(CoreError::InvalidParameter {
                name: "ambiguity_threshold".into(),
                reason: "must be in [0, 1]".into(),
                value: self.ambiguity_threshold,
            });
        }
        if self.max_hypotheses == 0 {
            return Err(CoreError::InvalidParameter {
                name: "max_hypotheses".into(),
                reason: "must be at least 1".into(),
                value: 0.0,
            });
        }
        if let Some(s) = self.fixed_scale {
            if !(s.is_finite() && s > 0.0 && s <= MAX_FIXED_SCALE) {
                return Err(CoreError::InvalidParameter {
                    name: "fixed_scale".into(),
                    reason: format!(
                        "must be positive, finite and at most {} (its covariance, ({FIXED_SCALE_REL_STD} s)² per \
                         entry, must stay finite through the filter)",
                        crate::error::format_number(MAX_FIXED_SCALE)
                    ),
                    value: s,
                });
            }
        }
        if let Some(k) = self.robust_threshold {
            positive("robust_threshold", k)?;
        }
        if let UpdateMethod::Iterated { max_iterations, tolerance } = self.update {
            if max_iterations == 0 {
                return Err(CoreError::InvalidParameter {
                    name: "update.max_iterations".into(),
                    reason: "must be at least 1".into(),
                    value: 0.0,
                });
            }
            if !(tolerance >= 0.0) {
                return Err(CoreError::InvalidParameter {
                    name: "update.tolerance".into(),
                    reason: "must be ≥ 0".into(),
                    value: tolerance,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(config: TrackerConfig) -> String {
        config.validate().expect_err("invalid").to_string()
    }

    #[test]
    fn fixed_scale_bound_is_checked_and_stated() {
        for s in [1e308, f64::INFINITY, 1e25, 0.0, -1.0, f64::NAN] {
            let m = message(TrackerConfig { fixed_scale: Some(s), ..TrackerConfig::default() });
            assert!(m.contains("fixed_scale") && m.contains("at most 1e24"), "{s}: {m}");
            assert!(m.len() < 200, "{m}");
        }
        assert!(TrackerConfig { fixed_scale: Some(1e24), ..TrackerConfig::default() }.validate().is_ok());
    }

    #[test]
    fn each_iterated_setting_is_named_with_its_own_value() {
        let m = message(TrackerConfig {
            update: UpdateMethod::Iterated { max_iterations: 0, tolerance: 0.125 },
            ..TrackerConfig::default()
        });
        assert!(m.contains("max_iterations") && m.contains("(got 0)") && !m.contains("0.125"), "{m}");
        let m = message(TrackerConfig {
            update: UpdateMethod::Iterated { max_iterations: 3, tolerance: -0.5 },
            ..TrackerConfig::default()
        });
        assert!(m.contains("tolerance") && m.contains("-0.5"), "{m}");
    }
}
