//! The observation record of DESIGN.md §4: every entry optional.

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};

/// An observed image point (px), with an optional per-entry noise std (px) that
/// overrides [`ObsNoise::position`] (the tracker's default) for this entry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PointObs {
    /// Horizontal image coordinate (px, rightward).
    pub u: f64,
    /// Vertical image coordinate (px, downward).
    pub v: f64,
    /// Noise std for this entry (px); `None` uses the tracker's default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std: Option<f64>,
}

/// An observed directed line `(α, ρ)`: `α = atan2(z_v, z_u)` of its direction (rad),
/// `ρ = (z_v p_u − z_u p_v)/|z|` for a point p on it (px); optional per-entry stds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LineObs {
    /// Direction angle (rad), in (−π, π].
    pub alpha: f64,
    /// Signed offset (px).
    pub rho: f64,
    /// Noise std of α (rad); `None` uses the tracker's default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std_alpha: Option<f64>,
    /// Noise std of ρ (px); `None` uses the tracker's default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std_rho: Option<f64>,
    /// Noise covariance of α and ρ (rad·px), when both stds are given. A line fitted on a
    /// segment far from the image origin has strongly correlated α and ρ (ρ is measured
    /// from the origin, so an error in α moves it by the lever arm); with the covariance the
    /// tracker uses the offset at the segment instead of throwing most of it away. The
    /// update then replaces the ρ entry by the decorrelated `ρ − k α`, `k = cov/σ_α²`, of
    /// variance `σ_ρ² − cov²/σ_α²`, which is exactly the 2×2 correlated update.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cov_alpha_rho: Option<f64>,
}

impl PointObs {
    /// A point with the default noise.
    pub fn new(u: f64, v: f64) -> Self {
        PointObs { u, v, std: None }
    }
}

impl LineObs {
    /// A line with the default noise.
    pub fn new(alpha: f64, rho: f64) -> Self {
        LineObs { alpha, rho, std_alpha: None, std_rho: None, cov_alpha_rho: None }
    }
}

/// One frame's observations. Missing (occluded, not found) entries are `None`.
///
/// `joints` and `axes` are either empty (nothing of that kind observed) or hold one
/// `[_; 4]` array per finger (j = 0 knuckle .. 3 fingertip, resp. segment j).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Observation {
    /// Wrist image position `t`.
    pub wrist: Option<PointObs>,
    /// Projected joint points `p_fj`.
    pub joints: Vec<[Option<PointObs>; 4]>,
    /// Segment axes: j ≥ 1 the line through `p_f(j−1) → p_fj`, j = 0 the line wrist → knuckle.
    pub axes: Vec<[Option<LineObs>; 4]>,
    /// Palm long edges (e = 0 at z = −w/2, e = 1 at +w/2), directed wrist → knuckles.
    pub palm_lines: [Option<LineObs>; 2],
}

/// What one scalar entry of an observation is (for diagnostics and noise selection).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum EntryId {
    /// Wrist coordinate c (0 = u, 1 = v).
    Wrist(u8),
    /// Joint point `p_fj`, coordinate c.
    Joint {
        /// Finger.
        f: u8,
        /// Joint (3 = fingertip).
        j: u8,
        /// 0 = u, 1 = v.
        c: u8,
    },
    /// Segment axis of finger f, segment j; c = 0 is α, 1 is ρ.
    Axis {
        /// Finger.
        f: u8,
        /// Segment.
        j: u8,
        /// 0 = α, 1 = ρ.
        c: u8,
    },
    /// Palm edge e; c = 0 is α, 1 is ρ.
    PalmLine {
        /// Edge.
        e: u8,
        /// 0 = α, 1 = ρ.
        c: u8,
    },
    /// Scalar residual k of a measurement outside the record
    /// ([`Residuals`](crate::measurement::Residuals)).
    Residual(u32),
}

impl EntryId {
    /// Whether this entry is an angle (innovations wrap to (−π, π]).
    pub fn is_angle(&self) -> bool {
        matches!(self, EntryId::Axis { c: 0, .. } | EntryId::PalmLine { c: 0, .. })
    }
    /// A short label such as `"axis_1_2.alpha"` or `"joint_0_3.u"`.
    pub fn label(&self) -> String {
        let uv = |c: u8| if c == 0 { "u" } else { "v" };
        let ar = |c: u8| if c == 0 { "alpha" } else { "rho" };
        match *self {
            EntryId::Wrist(c) => format!("wrist.{}", uv(c)),
            EntryId::Joint { f, j, c } => format!("joint_{f}_{j}.{}", uv(c)),
            EntryId::Axis { f, j, c } => format!("axis_{f}_{j}.{}", ar(c)),
            EntryId::PalmLine { e, c } => format!("palm_line_{e}.{}", ar(c)),
            EntryId::Residual(k) => format!("residual_{k}"),
        }
    }
}

/// Checks one entry's values and stds; the name is only built when something is wrong,
/// so validation allocates nothing on good input.
fn check_entry(name: impl Fn() -> String, values: [(&str, f64); 2], stds: [(&str, Option<f64>); 2]) -> Result<()> {
    for (field, v) in values {
        if !v.is_finite() {
            return Err(CoreError::NonFinite { what: format!("{}.{field}", name()), index: 0, value: v });
        }
    }
    for (field, s) in stds {
        if let Some(v) = s {
            if !(v.is_finite() && v > 0.0) {
                return Err(CoreError::InvalidParameter {
                    name: format!("{}.{field}", name()),
                    reason: "a per-entry noise std must be positive and finite".into(),
                    value: v,
                });
            }
        }
    }
    Ok(())
}

/// A line's α–ρ covariance must come with both stds and leave the 2×2 noise covariance
/// positive definite (|correlation| < 1).
fn check_line_covariance(name: &dyn Fn() -> String, l: &LineObs) -> Result<()> {
    let Some(c) = l.cov_alpha_rho else { return Ok(()) };
    let invalid = |reason: &str| CoreError::InvalidParameter {
        name: format!("{}.cov_alpha_rho", name()),
        reason: reason.into(),
        value: c,
    };
    if !c.is_finite() {
        return Err(invalid("must be finite"));
    }
    let (Some(sa), Some(sr)) = (l.std_alpha, l.std_rho) else {
        return Err(invalid("needs both std_alpha and std_rho"));
    };
    if !(c.abs() < sa * sr * (1.0 - 1e-12)) {
        return Err(invalid("|cov| must be below std_alpha · std_rho (a positive definite 2×2 noise)"));
    }
    Ok(())
}

impl Observation {
    /// An observation with nothing in it (a pure prediction step).
    pub fn empty() -> Self {
        Observation::default()
    }

    /// Number of scalar entries present.
    pub fn scalar_count(&self) -> usize {
        let points = self.wrist.is_some() as usize + self.joints.iter().flatten().filter(|p| p.is_some()).count();
        let lines =
            self.axes.iter().flatten().filter(|l| l.is_some()).count() + self.palm_lines.iter().flatten().count();
        2 * (points + lines)
    }

    /// Whether no entry is present.
    pub fn is_empty(&self) -> bool {
        self.scalar_count() == 0
    }

    /// Checks the record against a model with `fingers` fingers: `fingers` at most
    /// [`MAX_FINGERS`](crate::model::MAX_FINGERS) (no model has more), `joints`/`axes` empty
    /// or of length `fingers`, every present value finite, every per-entry std positive.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] for too many fingers or a non-positive std,
    /// [`CoreError::DimensionMismatch`] for a length other than `fingers`, and the entries'
    /// non-finite value errors.
    pub fn validate(&self, fingers: usize) -> Result<()> {
        if fingers > crate::model::MAX_FINGERS {
            return Err(CoreError::InvalidParameter {
                name: "fingers".into(),
                reason: format!(
                    "an observation is for a model of at most MAX_FINGERS = {} fingers",
                    crate::model::MAX_FINGERS
                ),
                value: fingers as f64,
            });
        }
        for (what, len) in [("observation joints", self.joints.len()), ("observation axes", self.axes.len())] {
            if len != 0 && len != fingers {
                return Err(CoreError::dim(format!("{what} (fingers)"), fingers, len));
            }
        }
        let point = |name: &dyn Fn() -> String, p: &PointObs| {
            check_entry(name, [("u", p.u), ("v", p.v)], [("std", p.std), ("", None)])
        };
        let line = |name: &dyn Fn() -> String, l: &LineObs| {
            check_entry(
                name,
                [("alpha", l.alpha), ("rho", l.rho)],
                [("std_alpha", l.std_alpha), ("std_rho", l.std_rho)],
            )?;
            check_line_covariance(name, l)
        };
        if let Some(p) = &self.wrist {
            point(&|| "wrist".to_string(), p)?;
        }
        for (f, js) in self.joints.iter().enumerate() {
            for (j, p) in js.iter().enumerate() {
                if let Some(p) = p {
                    point(&|| format!("joints[{f}][{j}]"), p)?;
                }
            }
        }
        for (f, ls) in self.axes.iter().enumerate() {
            for (j, l) in ls.iter().enumerate() {
                if let Some(l) = l {
                    line(&|| format!("axes[{f}][{j}]"), l)?;
                }
            }
        }
        for (e, l) in self.palm_lines.iter().enumerate() {
            if let Some(l) = l {
                line(&|| format!("palm_lines[{e}]"), l)?;
            }
        }
        Ok(())
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::PI;
    let mut r = a % (2.0 * PI);
    if r <= -PI {
        r += 2.0 * PI;
    } else if r > PI {
        r -= 2.0 * PI;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_range() {
        for a in [-10.0, -PI, -PI + 1e-9, 0.0, PI, PI + 1e-9, 3.0 * PI, 7.5] {
            let w = wrap_angle(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert!(((a - w) / (2.0 * PI)).fract().abs() < 1e-9 || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9);
        }
        assert_eq!(wrap_angle(-PI), PI);
    }

    #[test]
    fn line_covariance_is_validated() {
        let mut o = Observation::empty();
        let line = |c: Option<f64>, sa: Option<f64>, sr: Option<f64>| LineObs {
            alpha: 0.1,
            rho: 5.0,
            std_alpha: sa,
            std_rho: sr,
            cov_alpha_rho: c,
        };
        o.palm_lines[0] = Some(line(Some(0.009), Some(0.01), Some(1.0)));
        o.validate(2).unwrap();
        for (bad, why) in [
            (line(Some(0.001), None, Some(1.0)), "needs both"),
            (line(Some(0.001), Some(0.01), None), "needs both"),
            (line(Some(0.01), Some(0.01), Some(1.0)), "positive definite"),
            (line(Some(-0.02), Some(0.01), Some(1.0)), "positive definite"),
            (line(Some(f64::NAN), Some(0.01), Some(1.0)), "finite"),
        ] {
            o.palm_lines[0] = Some(bad);
            let e = o.validate(2).unwrap_err();
            assert!(e.to_string().contains("palm_lines[0].cov_alpha_rho") && e.to_string().contains(why), "{e}");
        }
    }

    #[test]
    fn counts_and_validation() {
        let mut o = Observation::empty();
        assert!(o.is_empty());
        o.wrist = Some(PointObs::new(1.0, 2.0));
        o.joints = vec![[None, None, None, Some(PointObs::new(3.0, 4.0))]; 2];
        o.palm_lines[1] = Some(LineObs::new(0.1, 5.0));
        assert_eq!(o.scalar_count(), 2 + 4 + 2);
        o.validate(2).unwrap();
        assert!(matches!(o.validate(3), Err(CoreError::DimensionMismatch { .. })));
        o.joints[1][3] = Some(PointObs::new(f64::NAN, 4.0));
        let e = o.validate(2).unwrap_err();
        assert!(e.to_string().contains("joints[1][3].u"), "{e}");
        o.joints[1][3] = Some(PointObs { u: 1.0, v: 1.0, std: Some(-1.0) });
        assert!(matches!(o.validate(2), Err(CoreError::InvalidParameter { .. })));
    }

    #[test]
    fn an_observation_for_more_fingers_than_any_model_is_refused() {
        // The limit is the model's (MAX_FINGERS): an empty record validates for it and is
        // refused, naming the limit, for one more or for 2^40 fingers.
        let o = Observation::empty();
        o.validate(crate::model::MAX_FINGERS).unwrap();
        for n in [crate::model::MAX_FINGERS + 1, 1 << 40] {
            match o.validate(n) {
                Err(e @ CoreError::InvalidParameter { .. }) => {
                    assert!(e.to_string().contains(&format!("MAX_FINGERS = {}", crate::model::MAX_FINGERS)), "{e}");
                }
                other => panic!("{n} fingers: {other:?}"),
            }
        }
    }
}

/// Observation noise std per kind of entry (DESIGN.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObsNoise {
    /// Image positions (px).
    pub position: f64,
    /// Line angles α (rad).
    pub angle: f64,
    /// Line offsets ρ (px).
    pub offset: f64,
}

impl Default for ObsNoise {
    fn default() -> Self {
        ObsNoise { position: 1.0, angle: 0.01, offset: 1.0 }
    }
}

impl ObsNoise {
    /// Std of an entry of this kind.
    pub fn std_for(&self, id: &EntryId) -> f64 {
        match id {
            EntryId::Wrist(_) | EntryId::Joint { .. } => self.position,
            EntryId::Axis { c: 0, .. } | EntryId::PalmLine { c: 0, .. } => self.angle,
            _ => self.offset,
        }
    }
    /// The same noise with every variance multiplied by `factor` (std by √factor).
    pub fn scaled_variance(&self, factor: f64) -> Self {
        let k = factor.sqrt();
        ObsNoise { position: self.position * k, angle: self.angle * k, offset: self.offset * k }
    }
    /// Checks that every std is positive and finite.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        crate::error::check_positive(&[
            ("obs_noise.position", self.position),
            ("obs_noise.angle", self.angle),
            ("obs_noise.offset", self.offset),
        ])
    }
}
