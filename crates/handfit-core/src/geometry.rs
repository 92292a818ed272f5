//! Forward kinematics and weak-perspective projection (DESIGN.md §2).
//!
//! Hand frame H: origin at the wrist, x toward the knuckles, z across the palm,
//! y the palm normal toward the inner side. Joint points
//! `P_fj = b_f + R0_f Rab(θ_f0) d_fj` with `d_fj = Σ_{k≤j} r_fk (cos φ_k, sin φ_k, 0)`,
//! `φ_k = Σ_{l≤k} θ_fl`. Image: `p = L M(q) P + t`, `M(q) = |q|² R(q/|q|)`.

use nalgebra::{Matrix2x3, Matrix3, Vector2, Vector3};

use crate::error::{CoreError, Result};
use crate::layout::StateLayout;
use crate::model::{abduction_matrix, HandModel};

/// The quaternion-scale matrix `M(q)` of DESIGN.md §2 (q0 scalar, q not normalised).
pub fn quat_scale_matrix(q: [f64; 4]) -> Matrix3<f64> {
    let [a, b, c, d] = q;
    Matrix3::new(
        a * a + b * b - c * c - d * d,
        2.0 * (b * c - a * d),
        2.0 * (b * d + a * c),
        2.0 * (b * c + a * d),
        a * a - b * b + c * c - d * d,
        2.0 * (c * d - a * b),
        2.0 * (b * d - a * c),
        2.0 * (c * d + a * b),
        a * a - b * b - c * c + d * d,
    )
}

/// Partial derivatives `∂M/∂q_k`, k = 0..3.
pub fn quat_scale_derivatives(q: [f64; 4]) -> [Matrix3<f64>; 4] {
    let [a, b, c, d] = q;
    let two = 2.0;
    [
        Matrix3::new(a, -d, c, d, a, -b, -c, b, a) * two,
        Matrix3::new(b, c, d, c, -b, -a, d, a, -b) * two,
        Matrix3::new(-c, b, a, b, c, d, -a, d, -c) * two,
        Matrix3::new(-d, -a, b, a, -d, c, b, c, d) * two,
    ]
}

/// The first two rows of a 3×3 matrix (`L M`).
pub(crate) fn top_rows(m: &Matrix3<f64>) -> Matrix2x3<f64> {
    m.fixed_rows::<2>(0).into_owned()
}

/// Reads the quaternion of a state vector.
pub(crate) fn quaternion_of(layout: &StateLayout, x: &[f64]) -> [f64; 4] {
    let q = layout.quaternion().start;
    [x[q], x[q + 1], x[q + 2], x[q + 3]]
}

/// The hand's geometry for one state: 3-D points in the hand frame and the camera
/// frame, and their weak-perspective image projections.
#[derive(Debug, Clone, PartialEq)]
pub struct HandGeometry {
    /// Weak-perspective scale `s = |q|²`.
    pub scale: f64,
    /// Wrist image position `t` (px).
    pub wrist: Vector2<f64>,
    /// Joint points `P_fj` in the hand frame, j = 0 (knuckle) ..3 (fingertip).
    pub joints_hand: Vec<[Vector3<f64>; 4]>,
    /// `M(q) P_fj` (camera frame, scaled, relative to the wrist; z is depth, away from the camera).
    pub joints_camera: Vec<[Vector3<f64>; 4]>,
    /// Projected joint points `p_fj` (px).
    pub joints: Vec<[Vector2<f64>; 4]>,
    /// The palm box's 8 corners projected (px): index bits (x: 0 → 0, 1 → palm_h;
    /// y: 0 → −d/2, 1 → +d/2; z: 0 → −w/2, 1 → +w/2) as `corner[4·ix + 2·iy + iz]`.
    pub palm_corners: [Vector2<f64>; 8],
    /// Palm edge segments in the mid-plane, e = 0 at z = −w/2 and e = 1 at +w/2,
    /// each as (wrist end, knuckle end) in the image (px).
    pub palm_edges: [[Vector2<f64>; 2]; 2],
}

impl HandGeometry {
    /// Computes the geometry of state `x` for `model`.
    ///
    /// # Errors
    /// [`CoreError::DimensionMismatch`] if `x` has the wrong length,
    /// [`CoreError::NonFinite`] if it holds NaN or infinity.
    pub fn from_state(model: &HandModel, x: &[f64]) -> Result<Self> {
        let mut g = Self::empty();
        g.set_from_state(model, x)?;
        Ok(g)
    }

    /// A geometry of no finger at the origin, to be filled by [`HandGeometry::set_from_state`].
    pub fn empty() -> Self {
        HandGeometry {
            scale: 0.0,
            wrist: Vector2::zeros(),
            joints_hand: Vec::new(),
            joints_camera: Vec::new(),
            joints: Vec::new(),
            palm_corners: [Vector2::zeros(); 8],
            palm_edges: [[Vector2::zeros(); 2]; 2],
        }
    }

    /// [`HandGeometry::from_state`] into `self`, reusing its buffers: once they hold the
    /// model's fingers, no allocation. The same values, bit for bit. On error `self` is left
    /// as it was.
    ///
    /// # Errors
    /// As [`HandGeometry::from_state`].
    pub fn set_from_state(&mut self, model: &HandModel, x: &[f64]) -> Result<()> {
        let layout = model.layout();
        if x.len() != layout.dim() {
            return Err(CoreError::dim("state vector", layout.dim(), x.len()));
        }
        crate::error::check_finite("state vector", x)?;
        let q = quaternion_of(&layout, x);
        let m = quat_scale_matrix(q);
        let t = Vector2::new(x[layout.tx()], x[layout.ty()]);
        let w = x[layout.palm_w()];
        let h = x[layout.palm_h()];
        let d = x[layout.palm_d()];
        let project = |p: &Vector3<f64>| -> Vector2<f64> {
            let c = m * p;
            Vector2::new(c.x, c.y) + t
        };
        self.joints_hand.clear();
        self.joints_camera.clear();
        self.joints.clear();
        for (f, spec) in model.fingers.iter().enumerate() {
            let theta = |j| x[layout.theta(f, j)];
            let r = |k| x[layout.r(f, k)];
            let base = Vector3::new(spec.bx * h, 0.0, spec.bz * w);
            let c = spec.rest_matrix() * abduction_matrix(theta(0));
            let mut pts = [base; 4];
            let mut phi = 0.0;
            let mut dsum = Vector3::zeros();
            for j in 1..=3 {
                phi += theta(j);
                dsum += r(j) * Vector3::new(phi.cos(), phi.sin(), 0.0);
                pts[j] = base + c * dsum;
            }
            self.joints_hand.push(pts);
            self.joints_camera.push(pts.map(|p| m * p));
            self.joints.push(pts.map(|p| project(&p)));
        }
        for (i, corner) in self.palm_corners.iter_mut().enumerate() {
            let px = if i & 4 != 0 { h } else { 0.0 };
            let py = if i & 2 != 0 { d / 2.0 } else { -d / 2.0 };
            let pz = if i & 1 != 0 { w / 2.0 } else { -w / 2.0 };
            *corner = project(&Vector3::new(px, py, pz));
        }
        let edge = |z: f64| [project(&Vector3::new(0.0, 0.0, z)), project(&Vector3::new(h, 0.0, z))];
        self.palm_edges = [edge(-w / 2.0), edge(w / 2.0)];
        self.scale = q.iter().map(|v| v * v).sum();
        self.wrist = t;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::HandModel;

    fn rotation_from_unit(q: [f64; 4]) -> Matrix3<f64> {
        let uq = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
        *uq.to_rotation_matrix().matrix()
    }

    #[test]
    fn m_is_scaled_rotation() {
        for q in [[1.0, 0.0, 0.0, 0.0], [0.9, 0.2, -0.3, 0.4], [0.1, -1.2, 0.5, 0.05]] {
            let n2: f64 = q.iter().map(|v| v * v).sum();
            let n = n2.sqrt();
            let unit = [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
            let expected = rotation_from_unit(unit) * n2;
            assert!((quat_scale_matrix(q) - expected).abs().max() < 1e-12);
        }
    }

    #[test]
    fn m_derivatives_match_finite_differences() {
        let q = [0.7, -0.3, 0.45, 0.2];
        let d = quat_scale_derivatives(q);
        for k in 0..4 {
            let h = 1e-6;
            let mut qp = q;
            let mut qm = q;
            qp[k] += h;
            qm[k] -= h;
            let fd = (quat_scale_matrix(qp) - quat_scale_matrix(qm)) / (2.0 * h);
            assert!((fd - d[k]).abs().max() < 1e-8, "k = {k}");
        }
    }

    #[test]
    fn identity_pose_maps_x_to_u_and_y_to_v() {
        let (model, mut x) = crate::testing::straight_two_finger();
        let l = model.layout();
        x[l.tx()] = 100.0;
        x[l.ty()] = 50.0;
        // Straight fingers: the tip of finger 0 is at u = 100 + 90 + 135, v = 50.
        let g = HandGeometry::from_state(&model, &x).unwrap();
        assert!((g.joints[0][3] - Vector2::new(325.0, 50.0)).norm() < 1e-12);
        assert!((g.joints[0][0] - Vector2::new(190.0, 50.0)).norm() < 1e-12);
        // Flexion toward +y moves the tip toward +v.
        x[l.theta(0, 1)] = 0.3;
        let g = HandGeometry::from_state(&model, &x).unwrap();
        assert!(g.joints[0][3].y > 50.0);
        // Scale: doubling |q|² doubles every offset from the wrist.
        x[l.q(0)] = 2f64.sqrt();
        let g2 = HandGeometry::from_state(&model, &x).unwrap();
        let off1 = g.joints[1][3] - g.wrist;
        let off2 = g2.joints[1][3] - g2.wrist;
        assert!((off2 - 2.0 * off1).norm() < 1e-9);
        assert!((g2.scale - 2.0).abs() < 1e-12);
    }

    #[test]
    fn set_from_state_reuses_the_buffers_and_gives_the_same_geometry() {
        let (model, mut x) = crate::testing::straight_two_finger();
        let l = model.layout();
        let mut g = HandGeometry::from_state(&HandModel::five_finger(), &vec![0.5; 70]).unwrap();
        for k in 0..3 {
            x[l.tx()] = 100.0 + 7.0 * f64::from(k);
            x[l.theta(1, 2)] = 0.2 * f64::from(k);
            x[l.q(2)] = 0.1 * f64::from(k);
            g.set_from_state(&model, &x).unwrap();
            assert_eq!(g, HandGeometry::from_state(&model, &x).unwrap());
        }
        let before = g.clone();
        assert!(g.set_from_state(&model, &[0.0; 3]).is_err());
        assert_eq!(g, before, "left as it was on error");
    }

    #[test]
    fn rejects_bad_state() {
        let model = HandModel::two_finger();
        assert!(matches!(HandGeometry::from_state(&model, &[0.0; 3]), Err(CoreError::DimensionMismatch { .. })));
        let mut x = vec![0.0; 37];
        x[5] = f64::NAN;
        assert!(matches!(HandGeometry::from_state(&model, &x), Err(CoreError::NonFinite { index: 5, .. })));
    }
}
