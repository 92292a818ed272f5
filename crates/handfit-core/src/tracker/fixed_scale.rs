//! Fixed-scale mode: the weak-perspective scale `s = |q|²` is known and held.
//!
//! The state then lives on the manifold `|q|² = s₀`, `q·q̇ = 0` (no scale rate). After each
//! prediction the mean is projected onto it, `q ← √s₀ q/|q|`, `q̇ ← q̇ − (q·q̇/s₀) q`, and the
//! covariance is mapped through the Jacobian `T` of that projection, `P ← T P Tᵀ`: the
//! variance along the *current* radial directions of q and q̇ is removed and the
//! tangential (rotation) variance is kept. A tiny variance ([`FIXED_SCALE_REL_STD`]) is put
//! back along the two radial directions so that the covariance stays positive definite.
//!
//! Why not condition on a pseudo-measurement `|q|² = s₀` with a tiny noise (the first
//! version of this module): the covariance remembers every earlier frame's pinned radial
//! direction, and as q turns those pins together pin a rotation, information nobody
//! measured (`docs/findings/consistency.md#the-scale-symmetry`).
//! The projection has no memory of earlier radial directions, so nothing accumulates.

use nalgebra::{DMatrix, DVector};

use crate::layout::StateLayout;

/// Relative std (of `|q|²` and `q·q̇`, relative to s₀) left after the fixed-scale
/// projection; non-zero only to keep the covariance strictly positive definite.
pub const FIXED_SCALE_REL_STD: f64 = 1e-4;

/// The mean's projection onto the manifold, and what its Jacobian needs.
struct Projected {
    /// Radial unit vector of q before the projection.
    u: [f64; 4],
    /// √s₀ / |q|.
    k: f64,
    /// q after the projection.
    qp: [f64; 4],
    /// q̇ before the projection.
    qd: [f64; 4],
    /// q'·q̇ (q̇ before the projection).
    dot: f64,
}

/// Projects the mean `x` onto the manifold in place (`q ← √s₀ q/|q|`, `q̇ ← q̇ − (q·q̇/s₀) q`);
/// `None` (and `x` untouched) where `q = 0` or `s₀ ≤ 0`.
fn project_mean(x: &mut DVector<f64>, layout: &StateLayout, s0: f64) -> Option<Projected> {
    let m = layout.pose_dim();
    let q0 = layout.quaternion().start;
    let q: [f64; 4] = std::array::from_fn(|a| x[q0 + a]);
    let qd: [f64; 4] = std::array::from_fn(|a| x[q0 + m + a]);
    let n2: f64 = q.iter().map(|v| v * v).sum();
    if !(n2 > 0.0 && s0 > 0.0) {
        return None;
    }
    let n = n2.sqrt();
    let u: [f64; 4] = std::array::from_fn(|a| q[a] / n); // radial unit vector
    let k = s0.sqrt() / n;
    let qp: [f64; 4] = std::array::from_fn(|a| k * q[a]);
    let dot: f64 = (0..4).map(|a| qp[a] * qd[a]).sum();
    let qdp: [f64; 4] = std::array::from_fn(|a| qd[a] - dot / s0 * qp[a]);
    for a in 0..4 {
        x[q0 + a] = qp[a];
        x[q0 + m + a] = qdp[a];
    }
    Some(Projected { u, k, qp, qd, dot })
}

/// Projects a reported mean onto the manifold (the mean part of [`enforce_fixed_scale`],
/// bit for bit). The reported cuts move the mean along the covariance's tangent
/// directions, and a finite step along a tangent of the sphere leaves it: a cut that turns
/// q by 8° moves |q|² by 0.5 %.
pub(crate) fn project_reported_mean(x: &mut DVector<f64>, layout: &StateLayout, s0: f64) {
    let _ = project_mean(x, layout, s0);
}

/// Applies the projection to `(x, p)` in place (an 8×8 block on the stack; no scratch).
pub(crate) fn enforce_fixed_scale(x: &mut DVector<f64>, p: &mut DMatrix<f64>, layout: &StateLayout, s0: f64) {
    let m = layout.pose_dim();
    let q0 = layout.quaternion().start;
    let Some(Projected { u, k, qp, qd, dot }) = project_mean(x, layout, s0) else { return };
    // T on (q, q̇): [[J, 0], [A, B]] with J = k (I − u uᵀ), B = I − q' q'ᵀ / s₀,
    // A = −(q' q̇ᵀ + (q'·q̇) I) J / s₀ (q̇ before the projection).
    let mut t = [[0.0f64; 8]; 8];
    let mut jm = [[0.0f64; 4]; 4];
    for a in 0..4 {
        for c in 0..4 {
            jm[a][c] = k * (f64::from(u8::from(a == c)) - u[a] * u[c]);
        }
    }
    for a in 0..4 {
        for c in 0..4 {
            t[a][c] = jm[a][c];
            t[4 + a][4 + c] = f64::from(u8::from(a == c)) - qp[a] * qp[c] / s0;
            let mut acc = 0.0;
            for e in 0..4 {
                let g = qp[a] * qd[e] + if a == e { dot } else { 0.0 };
                acc += g * jm[e][c];
            }
            t[4 + a][c] = -acc / s0;
        }
    }
    let idx: [usize; 8] = std::array::from_fn(|a| if a < 4 { q0 + a } else { q0 + m + a - 4 });
    let d = p.nrows();
    // Rows: P[idx, :] ← T P[idx, :].
    for col in 0..d {
        let old: [f64; 8] = std::array::from_fn(|b| p[(idx[b], col)]);
        for a in 0..8 {
            p[(idx[a], col)] = (0..8).map(|b| t[a][b] * old[b]).sum();
        }
    }
    // Columns: P[:, idx] ← P[:, idx] Tᵀ.
    for row in 0..d {
        let old: [f64; 8] = std::array::from_fn(|b| p[(row, idx[b])]);
        for a in 0..8 {
            p[(row, idx[a])] = (0..8).map(|b| t[a][b] * old[b]).sum();
        }
    }
    // Exact symmetry on the touched rows and columns.
    for &i in &idx {
        for j in 0..d {
            let v = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = v;
            p[(j, i)] = v;
        }
    }
    // The tiny radial variance: std(|q|²) = std(q·q̇) = FIXED_SCALE_REL_STD · s₀.
    let eps = (FIXED_SCALE_REL_STD * s0).powi(2);
    let (eq, ev) = (eps / (4.0 * s0), eps / s0);
    for a in 0..4 {
        for c in 0..4 {
            p[(q0 + a, q0 + c)] += eq * u[a] * u[c];
            p[(q0 + m + a, q0 + m + c)] += ev * u[a] * u[c];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::HandModel;

    /// A random covariance of a tracker's size (entries about 0.01).
    fn spd(d: usize, seed: u64) -> DMatrix<f64> {
        use rand::SeedableRng;
        crate::testing::random_spd(d, &mut rand::rngs::StdRng::seed_from_u64(seed)) * 0.02
    }

    fn state(l: &StateLayout) -> DVector<f64> {
        let mut x = DVector::from_fn(l.dim(), |i, _| 0.01 * i as f64);
        let q0 = l.quaternion().start;
        let m = l.pose_dim();
        for (a, v) in [0.9, 0.35, -0.2, 0.1].iter().enumerate() {
            x[q0 + a] = *v;
            x[q0 + m + a] = [0.01, -0.02, 0.005, 0.03][a];
        }
        x
    }

    #[test]
    fn projection_holds_the_scale_and_removes_only_radial_variance() {
        let l = HandModel::two_finger().layout();
        let (q0, m) = (l.quaternion().start, l.pose_dim());
        let mut x = state(&l);
        let mut p = spd(l.dim(), 3);
        let p_before = p.clone();
        let s0 = 1.3;
        enforce_fixed_scale(&mut x, &mut p, &l, s0);
        let q: Vec<f64> = (0..4).map(|a| x[q0 + a]).collect();
        let n2: f64 = q.iter().map(|v| v * v).sum();
        assert!((n2 - s0).abs() < 1e-12);
        let dot: f64 = (0..4).map(|a| x[q0 + a] * x[q0 + m + a]).sum();
        assert!(dot.abs() < 1e-12);
        assert_eq!(p, p.transpose());
        assert!(p.clone().cholesky().is_some());
        // Variance of |q|² (gradient 2q) is the tiny residual.
        let mut g = DVector::zeros(l.dim());
        for a in 0..4 {
            g[q0 + a] = 2.0 * q[a];
        }
        let var = (g.transpose() * &p * &g)[0];
        assert!((var.sqrt() - FIXED_SCALE_REL_STD * s0).abs() < 1e-6 * s0, "{}", var.sqrt());
        // Entries outside q and q̇ are untouched.
        let touched = |i: usize| (q0..q0 + 4).contains(&i) || (q0 + m..q0 + m + 4).contains(&i);
        for i in 0..l.dim() {
            for j in 0..l.dim() {
                if !touched(i) && !touched(j) {
                    assert_eq!(p[(i, j)], p_before[(i, j)]);
                }
            }
        }
    }

    #[test]
    fn covariance_map_is_the_jacobian_of_the_mean_projection() {
        // T P Tᵀ must equal the covariance of the projected samples to first order: compare
        // with central differences of the mean projection.
        let l = HandModel::two_finger().layout();
        let d = l.dim();
        let x0 = state(&l);
        let s0 = 0.8;
        let project = |x: &DVector<f64>| {
            let mut y = x.clone();
            let mut p = DMatrix::identity(d, d);
            enforce_fixed_scale(&mut y, &mut p, &l, s0);
            y
        };
        let h = 1e-6;
        let mut t = DMatrix::zeros(d, d);
        for j in 0..d {
            let mut a = x0.clone();
            let mut b = x0.clone();
            a[j] += h;
            b[j] -= h;
            let col = (project(&a) - project(&b)) / (2.0 * h);
            t.set_column(j, &col);
        }
        let p0 = spd(d, 5);
        let expected = &t * &p0 * t.transpose();
        let mut x = x0.clone();
        let mut p = p0.clone();
        enforce_fixed_scale(&mut x, &mut p, &l, s0);
        // Up to the tiny radial variance that is added back.
        let err = (&p - &expected).amax();
        assert!(err < 1e-6, "max difference {err}");
    }

    #[test]
    fn a_turning_quaternion_does_not_pin_rotation_directions() {
        // Project at q, turn q by a small rotation without changing P, project again: the
        // variance along the tangential direction of the turn must stay (the old radial pin
        // must not become a rotation pin).
        let l = HandModel::two_finger().layout();
        let d = l.dim();
        let q0 = l.quaternion().start;
        let mut x = state(&l);
        let mut p = DMatrix::identity(d, d) * 1e-2;
        let s0 = 1.0;
        enforce_fixed_scale(&mut x, &mut p, &l, s0);
        let q: Vec<f64> = (0..4).map(|a| x[q0 + a]).collect();
        // A tangential unit direction w (orthogonal to q).
        let mut w = [q[1], -q[0], q[3], -q[2]];
        let nw = w.iter().map(|v| v * v).sum::<f64>().sqrt();
        w.iter_mut().for_each(|v| *v /= nw);
        for a in 0..4 {
            x[q0 + a] += 0.05 * w[a];
        }
        enforce_fixed_scale(&mut x, &mut p, &l, s0);
        let qn: Vec<f64> = (0..4).map(|a| x[q0 + a]).collect();
        let nq = qn.iter().map(|v| v * v).sum::<f64>().sqrt();
        // Tangential direction at the new q in the plane of the turn.
        let dotw: f64 = (0..4).map(|a| w[a] * qn[a] / nq).sum();
        let mut v: Vec<f64> = (0..4).map(|a| w[a] - dotw * qn[a] / nq).collect();
        let nv = v.iter().map(|z| z * z).sum::<f64>().sqrt();
        v.iter_mut().for_each(|z| *z /= nv);
        let var: f64 = (0..4).map(|a| (0..4).map(|c| v[a] * p[(q0 + a, q0 + c)] * v[c]).sum::<f64>()).sum();
        assert!(var > 0.9e-2, "tangential variance {var} (was 1e-2)");
    }
}
