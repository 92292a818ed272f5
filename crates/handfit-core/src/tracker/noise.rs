//! Process and observation noise (DESIGN.md §3, §4) and the constant-velocity prediction.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};
use crate::layout::{EntryKind, StateLayout};

/// Variance (px² per frame) added to every shape entry on top of `ProcessNoise::shape²`,
/// for numerical health only: it keeps the shape block from collapsing to a singular
/// matrix over very long sequences. Small enough to be invisible in any estimate
/// (1e-10 px² per frame is 1e-6 px² after 10,000 frames). Configurable in
/// [`ProcessNoise::shape_floor`].
pub const SHAPE_VARIANCE_FLOOR: f64 = 1e-10;

/// Default shape random-walk std (px per frame), [`ProcessNoise::shape`].
///
/// The true shape does not change, but the filter's own per-frame errors in what it learns
/// about the shape are not white (the same small bias frame after frame), so a static shape
/// converges on that bias and over long runs its band stops covering the truth. A random walk
/// of 0.01 px per frame bounds what the filter claims at what those errors support, with
/// the long runs' NEES inside its 99 % interval (`docs/findings/honest-bands.md`,
/// `cargo run --release --example long_run`).
pub const DEFAULT_SHAPE_NOISE: f64 = 0.01;

/// Per-frame white-acceleration noise std per pose group (DESIGN.md §3).
///
/// Each pose coordinate and its velocity receive `σ² [[1/4, 1/2], [1/2, 1]]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProcessNoise {
    /// Wrist translation acceleration std (px / frame²).
    pub translation: f64,
    /// Quaternion component acceleration std (1 / frame²).
    pub quaternion: f64,
    /// Joint angle acceleration std (rad / frame²).
    pub angle: f64,
    /// Shape random-walk std (px / frame); [`DEFAULT_SHAPE_NOISE`] by default. The true shape
    /// is time-invariant; the random walk stands for the filter's own systematic errors.
    pub shape: f64,
    /// Extra shape variance per frame (px²), see [`SHAPE_VARIANCE_FLOOR`].
    pub shape_floor: f64,
}

impl Default for ProcessNoise {
    fn default() -> Self {
        ProcessNoise {
            translation: 1.0,
            quaternion: 0.005,
            angle: 0.02,
            shape: DEFAULT_SHAPE_NOISE,
            shape_floor: SHAPE_VARIANCE_FLOOR,
        }
    }
}

impl ProcessNoise {
    /// Checks that every std is ≥ 0 and finite.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("process_noise.translation", self.translation),
            ("process_noise.quaternion", self.quaternion),
            ("process_noise.angle", self.angle),
            ("process_noise.shape", self.shape),
            ("process_noise.shape_floor", self.shape_floor),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CoreError::InvalidParameter {
                    name: name.into(),
                    reason: "must be ≥ 0 and finite".into(),
                    value: v,
                });
            }
        }
        Ok(())
    }

    /// The white-acceleration std of pose entry `i`: `translation`, `quaternion` or `angle`
    /// by the entry's kind (an index outside the pose gets `angle`).
    pub fn pose_std(&self, layout: &StateLayout, i: usize) -> f64 {
        match layout.kind(i) {
            Some(EntryKind::Translation) => self.translation,
            Some(EntryKind::Quaternion) => self.quaternion,
            _ => self.angle,
        }
    }

    /// The dense process noise covariance U (for reference and tests).
    pub fn matrix(&self, layout: &StateLayout) -> DMatrix<f64> {
        let d = layout.dim();
        let mut u = DMatrix::zeros(d, d);
        add_process_noise(&mut u, layout, self);
        u
    }
}

/// `P ← P + U`, touching only the non-zero entries of U.
pub(crate) fn add_process_noise(p: &mut DMatrix<f64>, layout: &StateLayout, noise: &ProcessNoise) {
    let m = layout.pose_dim();
    for i in 0..m {
        let s2 = noise.pose_std(layout, i).powi(2);
        p[(i, i)] += 0.25 * s2;
        p[(i, i + m)] += 0.5 * s2;
        p[(i + m, i)] += 0.5 * s2;
        p[(i + m, i + m)] += s2;
    }
    let shape_var = noise.shape * noise.shape + noise.shape_floor;
    for i in layout.shape() {
        p[(i, i)] += shape_var;
    }
}

/// Constant-velocity prediction in place: `x ← A x`, `P ← A P Aᵀ + U` with
/// `A = [[I, I, 0], [0, I, 0], [0, 0, I]]` (DESIGN.md §3). O(m·d), exactly symmetric.
pub(crate) fn predict_in_place(x: &mut DVector<f64>, p: &mut DMatrix<f64>, layout: &StateLayout, noise: &ProcessNoise) {
    let m = layout.pose_dim();
    let d = layout.dim();
    for i in 0..m {
        x[i] += x[i + m];
    }
    // Pose–pose block: P_pp + P_pv + P_vp + P_vv, written symmetrically.
    for j in 0..m {
        for i in j..m {
            let v = (p[(i, j)] + p[(i + m, j)]) + (p[(i, j + m)] + p[(i + m, j + m)]);
            p[(i, j)] = v;
            p[(j, i)] = v;
        }
    }
    // Pose rows against velocity and shape columns: P_pk + P_vk for k ≥ m.
    for k in m..d {
        for i in 0..m {
            let v = p[(i, k)] + p[(i + m, k)];
            p[(i, k)] = v;
            p[(k, i)] = v;
        }
    }
    add_process_noise(p, layout, noise);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn predict_equals_dense_a_p_at_plus_u() {
        let layout = StateLayout::new(2);
        let d = layout.dim();
        let m = layout.pose_dim();
        let a_fill = DMatrix::from_fn(d, d, |i, j| ((i * 7 + j * 3) % 11) as f64 * 0.1 - 0.4);
        let p0 = &a_fill * a_fill.transpose() + DMatrix::identity(d, d);
        let x0 = DVector::from_fn(d, |i, _| i as f64 * 0.5);
        let mut a = DMatrix::<f64>::identity(d, d);
        for i in 0..m {
            a[(i, i + m)] = 1.0;
        }
        let noise = ProcessNoise { translation: 2.0, quaternion: 0.01, angle: 0.05, shape: 0.1, shape_floor: 0.0 };
        let expected_p = &a * &p0 * a.transpose() + noise.matrix(&layout);
        let expected_x = &a * &x0;
        let (mut x, mut p) = (x0.clone(), p0.clone());
        predict_in_place(&mut x, &mut p, &layout, &noise);
        assert!((&x - expected_x).amax() < 1e-12);
        assert!((&p - &expected_p).amax() < 1e-10);
        assert_eq!(p, p.transpose());
        // U's pairs: σ² [[1/4, 1/2], [1/2, 1]].
        let u = noise.matrix(&layout);
        let i = layout.theta(1, 2);
        assert!((u[(i, i)] - 0.25 * 0.0025).abs() < 1e-15);
        assert!((u[(i, i + m)] - 0.5 * 0.0025).abs() < 1e-15);
        assert!((u[(i + m, i + m)] - 0.0025).abs() < 1e-15);
        assert!((u[(layout.r(0, 1), layout.r(0, 1))] - 0.01).abs() < 1e-15);
    }
}
