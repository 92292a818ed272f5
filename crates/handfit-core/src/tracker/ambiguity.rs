//! Depth ambiguity of a segment (paper §5, eq. 28) and the depth-mirrored pose.
//!
//! For segment j of finger f (rotated by the flexion θ_fj about the axis
//! `a = R̂ R0 Rab(θ_f0) e_z`), the image velocity of its end point per unit of θ_fj is
//! `s·r_fj·L u`, where `u = R̂ R0 Rab (−sin φ_j, cos φ_j, 0)` is the unit direction of
//! motion in the camera frame. Its normalised size `κ = |L u| ∈ [0, 1]` is the paper's
//! `∂h_i/∂θ_i` divided by its largest possible value: κ ≈ 0 when the flexion plane holds
//! the viewing direction and the segment lies near the image plane. The mirrored pose
//! turns θ_fj (only) by `δ = −2ψ`, where ψ is the segment's angle out of the image
//! plane measured in its rotation plane, so that the segment's projection is kept and
//! its depth reversed.

use nalgebra::Vector3;

use crate::geometry::{quat_scale_matrix, quaternion_of};
use crate::model::{abduction_matrix, HandModel};

/// A segment whose normalised image sensitivity κ is below this is ambiguous in depth
/// (κ = |sin ψ|: 0.25 means the segment is within about 14.5° of the image plane, with
/// its flexion plane holding the viewing direction).
pub const DEFAULT_AMBIGUITY_THRESHOLD: f64 = 0.25;

/// A mirrored hypothesis is only created if it turns the joint by at least this (rad);
/// closer mirrors are near-duplicates of their parent.
pub const MIN_MIRROR_ANGLE: f64 = 0.05;

/// The ambiguity of one segment at a state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentAmbiguity {
    /// Finger.
    pub finger: usize,
    /// Flexion joint / segment (1..3).
    pub joint: usize,
    /// Normalised sensitivity κ ∈ [0, 1] of the segment's projection to θ_fj.
    pub kappa: f64,
    /// The turn of θ_fj (rad) that mirrors the segment in depth.
    pub mirror_delta: f64,
}

/// κ and the mirror turn for segment `joint` (1..3) of finger `f` at state `x`.
pub fn segment_ambiguity(model: &HandModel, x: &[f64], f: usize, joint: usize) -> Option<SegmentAmbiguity> {
    let l = model.layout();
    if f >= model.finger_count() || !(1..=3).contains(&joint) || x.len() != l.dim() {
        return None;
    }
    let q = quaternion_of(&l, x);
    let s: f64 = q.iter().map(|v| v * v).sum();
    if !(s > 0.0) {
        return None;
    }
    let rot = quat_scale_matrix(q) / s;
    let c = rot * model.fingers[f].rest_matrix() * abduction_matrix(x[l.theta(f, 0)]);
    let phi: f64 = (1..=joint).map(|k| x[l.theta(f, k)]).sum();
    let w = c * Vector3::new(phi.cos(), phi.sin(), 0.0);
    let u = c * Vector3::new(-phi.sin(), phi.cos(), 0.0);
    let a = c * Vector3::z();
    let kappa = (u.x * u.x + u.y * u.y).sqrt().min(1.0);
    // Rotation plane basis with b1 × b2 = a: b2 = depth axis with its a-component removed.
    let depth = Vector3::z();
    let b2 = depth - a * a.dot(&depth);
    let n = b2.norm();
    if n < 1e-9 {
        // The flexion plane is the image plane: no depth ambiguity.
        return Some(SegmentAmbiguity { finger: f, joint, kappa, mirror_delta: 0.0 });
    }
    let b2 = b2 / n;
    let b1 = b2.cross(&a);
    let psi = w.dot(&b2).atan2(w.dot(&b1));
    Some(SegmentAmbiguity { finger: f, joint, kappa, mirror_delta: -2.0 * psi })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::HandGeometry;

    fn palm_facing_camera(model: &HandModel, theta1: f64) -> Vec<f64> {
        let l = model.layout();
        let mut x = crate::testing::straight_state(model);
        // Rotation by 90° about hand x: hand y (palm normal) → camera depth.
        let h = std::f64::consts::FRAC_PI_4;
        x[l.q(0)] = h.cos();
        x[l.q(1)] = h.sin();
        x[l.theta(0, 1)] = theta1;
        x
    }

    #[test]
    fn straight_finger_facing_camera_is_ambiguous_and_mirror_keeps_projection() {
        let model = HandModel::two_finger();
        let l = model.layout();
        let x = palm_facing_camera(&model, 0.2);
        let amb = segment_ambiguity(&model, &x, 0, 1).unwrap();
        assert!((amb.kappa - 0.2f64.sin()).abs() < 1e-12, "κ = |sin ψ|: {}", amb.kappa);
        assert!((amb.mirror_delta.abs() - 0.4).abs() < 1e-12);
        let mut y = x.clone();
        y[l.theta(0, 1)] += amb.mirror_delta;
        assert!((y[l.theta(0, 1)] + 0.2).abs() < 1e-12, "mirror is −θ");
        let gx = HandGeometry::from_state(&model, &x).unwrap();
        let gy = HandGeometry::from_state(&model, &y).unwrap();
        assert!((gx.joints[0][1] - gy.joints[0][1]).norm() < 1e-9, "segment projection kept");
        assert!((gx.joints_camera[0][1].z + gy.joints_camera[0][1].z).abs() < 1e-9, "depth reversed");
    }

    #[test]
    fn finger_in_image_plane_flexing_in_plane_is_not_ambiguous() {
        let model = HandModel::two_finger();
        let l = model.layout();
        let mut x = palm_facing_camera(&model, 0.2);
        x[l.q(0)] = 1.0;
        x[l.q(1)] = 0.0;
        let amb = segment_ambiguity(&model, &x, 0, 1).unwrap();
        assert!((amb.kappa - 1.0).abs() < 1e-12);
        assert_eq!(amb.mirror_delta, 0.0);
    }
}
