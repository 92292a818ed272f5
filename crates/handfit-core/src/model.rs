//! The articulated hand model (DESIGN.md §2): fingers, bases, rest rotations, presets.

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};
use crate::layout::StateLayout;

/// Tolerance on `R0ᵀR0 = I` and `det R0 = 1` when a model is validated.
pub const ROTATION_TOLERANCE: f64 = 1e-9;

/// Most fingers a model may have, hence at most [`MAX_STATE_DIM`] states;
/// [`HandModel::validate`] (which every loader and the tracker call) refuses more, and
/// [`Observation::validate`](crate::observation::Observation::validate) an observation for more.
///
/// A real hand has 5 fingers; 10 leaves room for research models (two hands' worth, extra
/// digits) while the tracker's step stays near a millisecond (measured at 10 fingers in
/// `docs/findings/settings.md`). Its dense covariance work grows as the cube of the state
/// dimension (`15 + 11 F`): 100 fingers would cost some 700 times as much per step.
pub const MAX_FINGERS: usize = 10;

/// Most states a model may have: [`MAX_FINGERS`] fingers' layout (`15 + 11 F`).
pub const MAX_STATE_DIM: usize = StateLayout::new(MAX_FINGERS).dim();

/// One finger: where it sits on the palm, how it is turned at rest, how wide it is drawn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FingerSpec {
    /// Human-readable name ("index", "thumb", ...); only used in messages and plots.
    #[serde(default)]
    pub name: String,
    /// Knuckle position along the palm length, as a fraction of `palm_h`.
    pub bx: f64,
    /// Knuckle position across the palm width, as a fraction of `palm_w`.
    pub bz: f64,
    /// Fixed rest rotation `R0_f` (row-major 3×3, orthonormal, det +1) applied before abduction.
    #[serde(default = "identity_rows")]
    pub rest_rotation: [[f64; 3]; 3],
    /// Render widths of links 1..3 (px at unit scale); used by the silhouette renderer only.
    #[serde(default = "default_widths")]
    pub widths: [f64; 3],
}

fn identity_rows() -> [[f64; 3]; 3] {
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
}

fn default_widths() -> [f64; 3] {
    [14.0, 12.0, 11.0]
}

/// The articulated hand: F fingers on a box palm (DESIGN.md §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandModel {
    /// Model name (e.g. "two_finger").
    #[serde(default)]
    pub name: String,
    /// The fingers in state order.
    #[serde(rename = "finger")]
    pub fingers: Vec<FingerSpec>,
}

/// `Rab(a)` of DESIGN.md §2: abduction about the hand y axis, positive from +x toward +z.
pub fn abduction_matrix(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c)
}

impl FingerSpec {
    /// An ordinary finger (identity rest rotation) at base fractions `(bx, bz)`.
    pub fn new(name: &str, bx: f64, bz: f64) -> Self {
        FingerSpec { name: name.into(), bx, bz, rest_rotation: identity_rows(), widths: default_widths() }
    }
    /// The rest rotation as a matrix.
    pub fn rest_matrix(&self) -> Matrix3<f64> {
        let r = &self.rest_rotation;
        Matrix3::new(r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2])
    }
}

impl HandModel {
    /// The paper's two-finger model: bx = 1, 1; bz = −1/4, +1/4; R0 = I.
    pub fn two_finger() -> Self {
        HandModel {
            name: "two_finger".into(),
            fingers: vec![FingerSpec::new("finger_0", 1.0, -0.25), FingerSpec::new("finger_1", 1.0, 0.25)],
        }
    }

    /// The five-finger preset: index..little at bx = 1, bz = −0.375, −0.125, 0.125, 0.375;
    /// the thumb last at bx = 0.3, bz = −0.5 with R0 = Rab(−45°).
    pub fn five_finger() -> Self {
        let mut fingers: Vec<FingerSpec> = ["index", "middle", "ring", "little"]
            .iter()
            .zip([-0.375, -0.125, 0.125, 0.375])
            .map(|(n, bz)| FingerSpec::new(n, 1.0, bz))
            .collect();
        fingers[3].widths = [12.0, 10.0, 9.0];
        let r = abduction_matrix((-45.0f64).to_radians());
        let mut thumb = FingerSpec::new("thumb", 0.3, -0.5);
        thumb.rest_rotation =
            [[r[(0, 0)], r[(0, 1)], r[(0, 2)]], [r[(1, 0)], r[(1, 1)], r[(1, 2)]], [r[(2, 0)], r[(2, 1)], r[(2, 2)]]];
        thumb.widths = [18.0, 16.0, 14.0];
        fingers.push(thumb);
        HandModel { name: "five_finger".into(), fingers }
    }

    /// A preset by name: `"two_finger"`/`"two-finger"` or `"five_finger"`/`"five-finger"`.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "two_finger" | "two-finger" => Some(Self::two_finger()),
            "five_finger" | "five-finger" => Some(Self::five_finger()),
            _ => None,
        }
    }

    /// Number of fingers F.
    pub fn finger_count(&self) -> usize {
        self.fingers.len()
    }

    /// The state layout of this model.
    pub fn layout(&self) -> StateLayout {
        StateLayout::new(self.fingers.len())
    }

    /// State dimension.
    pub fn state_dim(&self) -> usize {
        self.layout().dim()
    }

    /// All state names in order.
    pub fn state_names(&self) -> Vec<String> {
        self.layout().names()
    }

    /// Checks the model: at least one finger and at most [`MAX_FINGERS`], finite fractions,
    /// orthonormal rest rotations, positive widths.
    ///
    /// # Errors
    /// [`CoreError::InvalidModel`] naming the first problem.
    pub fn validate(&self) -> Result<()> {
        if self.fingers.is_empty() {
            return Err(CoreError::InvalidModel("a model needs at least one finger".into()));
        }
        if self.fingers.len() > MAX_FINGERS {
            return Err(CoreError::InvalidModel(format!(
                "a model of {} fingers ({} states) exceeds the limit of MAX_FINGERS = {MAX_FINGERS} fingers \
                 ({MAX_STATE_DIM} states)",
                self.fingers.len(),
                self.state_dim()
            )));
        }
        for (f, spec) in self.fingers.iter().enumerate() {
            if !(spec.bx.is_finite() && spec.bz.is_finite()) {
                return Err(CoreError::InvalidModel(format!(
                    "finger {f}: bx = {}, bz = {} must be finite",
                    spec.bx, spec.bz
                )));
            }
            if spec.widths.iter().any(|w| !(w.is_finite() && *w > 0.0)) {
                return Err(CoreError::InvalidModel(format!("finger {f}: widths {:?} must be positive", spec.widths)));
            }
            let r = spec.rest_matrix();
            let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
            let det = r.determinant();
            if !(ortho <= ROTATION_TOLERANCE && (det - 1.0).abs() <= ROTATION_TOLERANCE) {
                return Err(CoreError::InvalidModel(format!(
                    "finger {f}: rest_rotation is not a rotation (|RᵀR − I| = {ortho:.3e}, det = {det:.6})"
                )));
            }
        }
        Ok(())
    }

    /// Parses a model from TOML text (see `to_toml_string` for the format) and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let model: HandModel =
            toml::from_str(text).map_err(|e| CoreError::Parse { what: "model TOML".into(), message: e.to_string() })?;
        model.validate()?;
        Ok(model)
    }

    /// Reads a model from a TOML file.
    pub fn from_toml_file(path: impl AsRef<std::path::Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| CoreError::Io { path: path.display().to_string(), message: e.to_string() })?;
        Self::from_toml_str(&text).map_err(|e| match e {
            CoreError::Parse { message, .. } => CoreError::Parse { what: path.display().to_string(), message },
            other => other,
        })
    }

    /// Serialises the model as TOML: a `name` and one `[[finger]]` table per finger with
    /// `name, bx, bz, rest_rotation, widths`.
    pub fn to_toml_string(&self) -> String {
        // Serialising plain numbers and strings cannot fail.
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Writes the model to a TOML file.
    pub fn to_toml_file(&self, path: impl AsRef<std::path::Path>) -> Result<()> {
        let path = path.as_ref();
        std::fs::write(path, self.to_toml_string())
            .map_err(|e| CoreError::Io { path: path.display().to_string(), message: e.to_string() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_match_design() {
        let m = HandModel::two_finger();
        assert_eq!(m.finger_count(), 2);
        assert_eq!((m.fingers[0].bx, m.fingers[0].bz), (1.0, -0.25));
        assert_eq!((m.fingers[1].bx, m.fingers[1].bz), (1.0, 0.25));
        assert_eq!(m.fingers[0].rest_matrix(), Matrix3::identity());
        let f = HandModel::five_finger();
        assert_eq!(f.state_dim(), 70);
        let bz: Vec<f64> = f.fingers.iter().map(|s| s.bz).collect();
        assert_eq!(bz, vec![-0.375, -0.125, 0.125, 0.375, -0.5]);
        assert_eq!(f.fingers[4].bx, 0.3);
        let r = f.fingers[4].rest_matrix();
        // Rab(−45°) turns +x toward −z.
        let x = r * nalgebra::Vector3::x();
        assert!((x.z + (0.5f64).sqrt()).abs() < 1e-12 && (x.x - (0.5f64).sqrt()).abs() < 1e-12);
        m.validate().unwrap();
        f.validate().unwrap();
    }

    #[test]
    fn abduction_sign() {
        let r = abduction_matrix(0.3);
        let x = r * nalgebra::Vector3::x();
        assert!(x.z > 0.0, "positive abduction turns +x toward +z");
    }

    #[test]
    fn toml_round_trip() {
        for m in [HandModel::two_finger(), HandModel::five_finger()] {
            let text = m.to_toml_string();
            let back = HandModel::from_toml_str(&text).unwrap();
            assert_eq!(back, m);
        }
    }

    #[test]
    fn bad_models_are_rejected() {
        assert!(matches!(HandModel::from_toml_str("name = 'x'\nfinger = []"), Err(CoreError::InvalidModel(_))));
        let skew =
            "[[finger]]\nbx = 1.0\nbz = 0.0\nrest_rotation = [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n";
        assert!(matches!(HandModel::from_toml_str(skew), Err(CoreError::InvalidModel(_))));
        assert!(matches!(HandModel::from_toml_str("[[finger]]\nbx = 1.0\n"), Err(CoreError::Parse { .. })));
        assert!(matches!(
            HandModel::from_toml_str("[[finger]]\nbx = 1.0\nbz = 0.0\ncolour = 3\n"),
            Err(CoreError::Parse { .. })
        ));
        let e = HandModel::from_toml_file("/nonexistent/model.toml").unwrap_err();
        assert!(e.to_string().contains("/nonexistent/model.toml"));
    }

    #[test]
    fn models_above_the_finger_limit_are_refused_at_validation() {
        // MAX_FINGERS fingers validate (from TOML too); one more is an InvalidModel naming
        // the limit and the state count, for a loaded TOML and for the tracker alike.
        let model_of = |n: usize| HandModel {
            name: format!("{n} fingers"),
            fingers: (0..n).map(|f| FingerSpec::new(&format!("f{f}"), 1.0, f as f64 / n as f64 - 0.5)).collect(),
        };
        let at = model_of(MAX_FINGERS);
        at.validate().unwrap();
        assert_eq!(at.state_dim(), MAX_STATE_DIM);
        HandModel::from_toml_str(&at.to_toml_string()).unwrap();
        for n in [MAX_FINGERS + 1, 1000] {
            let over = model_of(n);
            for e in [over.validate().unwrap_err(), HandModel::from_toml_str(&over.to_toml_string()).unwrap_err()] {
                let CoreError::InvalidModel(text) = &e else { panic!("{n} fingers: {e:?}") };
                assert!(text.contains(&format!("{n} fingers")), "{text}");
                assert!(text.contains(&format!("MAX_FINGERS = {MAX_FINGERS}")), "{text}");
                assert!(text.contains(&format!("{MAX_STATE_DIM} states")), "{text}");
            }
        }
        let over = model_of(MAX_FINGERS + 1);
        let l = over.layout();
        let r = crate::tracker::Tracker::new(
            over,
            crate::constraints::ConstraintSet::for_layout(&l),
            nalgebra::DVector::zeros(l.dim()),
            nalgebra::DMatrix::identity(l.dim(), l.dim()),
            crate::tracker::TrackerConfig::default(),
        );
        assert!(matches!(r, Err(CoreError::InvalidModel(_))));
    }
}
