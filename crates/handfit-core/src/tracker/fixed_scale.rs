//! Fixed-scale mode: the weak-perspective scale `s = |q|²` is known and held.
//!
//! The mean is projected onto `|q|² = s₀`, `q·q̇ = 0` (no scale rate), and the covariance
//! loses its variance along the two constraint gradients by zero-mean pseudo-measurements
//! with a tiny noise (so that it stays positive definite, see [`FIXED_SCALE_REL_STD`]).

use nalgebra::{DMatrix, DVector};

use crate::layout::StateLayout;

/// Relative std (of `|q|²` and `q·q̇`, relative to s₀) left after the fixed-scale
/// projection; non-zero only to keep the covariance strictly positive definite.
pub const FIXED_SCALE_REL_STD: f64 = 1e-4;

/// Applies the projection to `(x, p)` in place; `b` is scratch of length d.
pub(crate) fn enforce_fixed_scale(
    x: &mut DVector<f64>,
    p: &mut DMatrix<f64>,
    layout: &StateLayout,
    s0: f64,
    b: &mut Vec<f64>,
) {
    let m = layout.pose_dim();
    let qi = layout.quaternion();
    let n2: f64 = qi.clone().map(|i| x[i] * x[i]).sum();
    if !(n2 > 0.0) {
        return;
    }
    let k = (s0 / n2).sqrt();
    for i in qi.clone() {
        x[i] *= k;
    }
    let dot: f64 = qi.clone().map(|i| x[i] * x[i + m]).sum();
    for i in qi.clone() {
        x[i + m] -= dot / s0 * x[i];
    }
    let d = x.len();
    b.resize(d, 0.0);
    let r = (FIXED_SCALE_REL_STD * s0).powi(2);
    // Gradient rows: ∂|q|²/∂x = 2q on q; ∂(q·q̇)/∂x = q̇ on q, q on q̇.
    let mut rows: [[(usize, f64); 8]; 2] = [[(0, 0.0); 8]; 2];
    for (a, i) in qi.clone().enumerate() {
        rows[0][a] = (i, 2.0 * x[i]);
        rows[1][a] = (i, x[i + m]);
        rows[1][4 + a] = (i + m, x[i]);
    }
    for row in &rows {
        b.fill(0.0);
        for &(kk, v) in row.iter().filter(|t| t.1 != 0.0) {
            crate::linalg::sym_column_axpy(p, kk, v, b);
        }
        let s: f64 = row.iter().map(|&(kk, v)| v * b[kk]).sum::<f64>() + r;
        if !(s > 0.0) {
            continue;
        }
        crate::linalg::rank_one_downdate_lower(p, b, 1.0 / s);
    }
    crate::linalg::mirror_lower(p);
}
