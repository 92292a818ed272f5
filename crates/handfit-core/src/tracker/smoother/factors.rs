//! The window cost's rows: observation entries under the robust loss, kept constraints,
//! the fixed scale, and how a frame's state depends on the window variables.

use nalgebra::{DMatrix, DVector};

use crate::layout::StateLayout;
use crate::measurement::ScalarEntry;
use crate::observation::wrap_angle;
use crate::observation::ObsNoise;

/// Adds linearised entries: returns the sum of their robust losses and, with `info = Some((h,
/// g, used))`, adds their state-space information `Σ w hᵀh / s²` to `h`, `Σ w h r / s` to `g`
/// (r normalised, w the robust weight) and the states they touch to `used`.
pub(super) fn add_entries(
    entries: &[ScalarEntry],
    noise: &ObsNoise,
    huber_k: Option<f64>,
    mut info: Option<FrameInfo>,
) -> f64 {
    let mut cost = 0.0;
    for e in entries {
        let s = e.std.unwrap_or_else(|| noise.std_for(&e.id));
        let r = if e.id.is_angle() { wrap_angle(e.y - e.h) } else { e.y - e.h } / s;
        let (loss, w) = huber(r, huber_k);
        cost += loss;
        if let Some(info) = info.as_mut() {
            add_row(info, || e.row.entries(), r, s, w);
        }
    }
    cost
}

/// A frame's normal equations in state space while they are formed: information, gradient
/// (in the residual's direction), and the states touched so far.
pub(super) type FrameInfo<'a> = (&'a mut DMatrix<f64>, &'a mut DVector<f64>, &'a mut Vec<usize>);

/// Adds one residual: normalised value `r`, model Jacobian row `row()` (state index, ∂h/∂x)
/// of a quantity with std `s`, and robust weight `w`: `g += w·(row/s)·r`,
/// `H += w·(row/s)(row/s)ᵀ`.
pub(super) fn add_row<I: Iterator<Item = (usize, f64)>>(
    info: &mut FrameInfo,
    row: impl Fn() -> I,
    r: f64,
    s: f64,
    w: f64,
) {
    let (h, g, used) = info;
    for (i, vi) in row() {
        if !used.contains(&i) {
            used.push(i);
        }
        g[i] += w * vi / s * r;
        for (j, vj) in row() {
            h[(i, j)] += w * vi * vj / (s * s);
        }
    }
}

/// A kept constraint, penalised where a window state leaves it.
#[derive(Debug, Clone)]
pub(super) struct Limit {
    /// Its terms: (state index, coefficient).
    pub(super) terms: Vec<(usize, f64)>,
    /// Lower bound (−∞ when absent).
    pub(super) lower: f64,
    /// Upper bound (+∞ when absent).
    pub(super) upper: f64,
    /// Std of its penalty (in the constraint form's units).
    pub(super) std: f64,
}

/// Std of a kept constraint's penalty, relative to the constraint form's std under the
/// initial covariance.
pub(super) const LIMIT_STD: f64 = 1e-3;

/// The violated limits at one frame's state `x` as rows in the form of [`add_entries`].
pub(super) fn add_limits(limits: &[Limit], x: &DVector<f64>, mut info: Option<FrameInfo>) -> f64 {
    let mut cost = 0.0;
    for limit in limits {
        let v: f64 = limit.terms.iter().map(|&(i, a)| a * x[i]).sum();
        let gap = if v > limit.upper {
            limit.upper - v
        } else if v < limit.lower {
            limit.lower - v
        } else {
            continue;
        };
        let r = gap / limit.std;
        cost += r * r;
        if let Some(info) = info.as_mut() {
            add_row(info, || limit.terms.iter().copied(), r, limit.std, 1.0);
        }
    }
    cost
}

/// Relative std of the fixed scale's two pseudo-observations per frame (of `s₀`; with
/// [`SmootherConfig::fixed_scale_pins`](super::SmootherConfig::fixed_scale_pins)): tight
/// enough that the lengths move by 1e-5 of themselves at most, loose enough that the
/// Gauss–Newton matrix stays well conditioned after its Jacobi scaling.
pub(super) const FIXED_SCALE_STD: f64 = 1e-5;

/// The fixed scale held at one frame's state `x`, as two pseudo-observations in the form of
/// [`add_entries`]: `|q|² = s₀` and `q·q̇ = 0` (the filter's projection,
/// `tracker/fixed_scale.rs`), each with std `FIXED_SCALE_STD · s₀`. Returns their cost.
pub(super) fn add_fixed_scale(l: &StateLayout, x: &DVector<f64>, s0: f64, info: Option<FrameInfo>) -> f64 {
    let sd = FIXED_SCALE_STD * s0;
    let q = l.quaternion();
    let norm = q.clone().map(|i| x[i] * x[i]).sum::<f64>();
    let tangent = q.clone().map(|i| x[i] * x[l.vel(i)]).sum::<f64>();
    let (r_norm, r_tangent) = ((s0 - norm) / sd, -tangent / sd);
    if let Some(mut info) = info {
        add_row(&mut info, || q.clone().map(|i| (i, 2.0 * x[i])), r_norm, sd, 1.0);
        add_row(&mut info, || q.clone().flat_map(|i| [(i, x[l.vel(i)]), (l.vel(i), x[i])]), r_tangent, sd, 1.0);
    }
    r_norm * r_norm + r_tangent * r_tangent
}

/// The fixed scale held exactly, without a pin: `x`'s quaternion is replaced by its projection
/// `π(q) = √s₀ q/|q|` onto `|q|² = s₀` (the frame's entries are linearised there), and
/// `J = ∂π/∂q = (√s₀/|q|)(I − u uᵀ)`, `u = q/|q|`, is returned, to chain the entries' rows
/// with ([`chain_projection`]). `None` (and `x` unchanged) for a zero quaternion.
pub(super) fn project_quaternion(l: &StateLayout, x: &mut DVector<f64>, s0: f64) -> Option<[[f64; 4]; 4]> {
    let q0 = l.quaternion().start;
    let n2: f64 = (0..4).map(|a| x[q0 + a] * x[q0 + a]).sum();
    if !(n2 > 0.0 && n2.is_finite()) {
        return None;
    }
    let n = n2.sqrt();
    let u: [f64; 4] = std::array::from_fn(|a| x[q0 + a] / n);
    let k = s0.sqrt() / n;
    for (a, ua) in u.iter().enumerate() {
        x[q0 + a] = s0.sqrt() * ua;
    }
    Some(std::array::from_fn(|a| std::array::from_fn(|c| k * (f64::from(u8::from(a == c)) - u[a] * u[c]))))
}

/// A frame's state-space information chained through the projection of
/// [`project_quaternion`]: `H ← Tᵀ H T`, `g ← Tᵀ g`, with `T` the identity but `J` on the
/// quaternion block (`J` is symmetric). The quaternion's entries join `used` when any is there.
pub(super) fn chain_projection(info: FrameInfo, q0: usize, j: &[[f64; 4]; 4]) {
    let (h, g, used) = info;
    if !(q0..q0 + 4).any(|i| used.contains(&i)) {
        return;
    }
    for i in q0..q0 + 4 {
        if !used.contains(&i) {
            used.push(i);
        }
    }
    for &c in used.iter() {
        let old: [f64; 4] = std::array::from_fn(|b| h[(q0 + b, c)]);
        for a in 0..4 {
            h[(q0 + a, c)] = (0..4).map(|b| j[a][b] * old[b]).sum();
        }
    }
    for &r in used.iter() {
        let old: [f64; 4] = std::array::from_fn(|b| h[(r, q0 + b)]);
        for a in 0..4 {
            h[(r, q0 + a)] = (0..4).map(|b| old[b] * j[b][a]).sum();
        }
    }
    let old: [f64; 4] = std::array::from_fn(|b| g[q0 + b]);
    for a in 0..4 {
        g[q0 + a] = (0..4).map(|b| j[a][b] * old[b]).sum();
    }
}

/// The window variables state `i` of local frame `k` depends on, with `∂x_k[i]/∂θ_c`: a pose
/// entry on the first state's entry, its velocity (× k) and each earlier acceleration
/// (× (k − 1 − j) + ½); a velocity on its first value and each earlier acceleration; a shape
/// entry on itself.
pub(super) fn state_columns(i: usize, k: usize, d: usize, m: usize) -> impl Iterator<Item = (usize, f64)> {
    let (pose, vel) = (i < m, (m..2 * m).contains(&i));
    let base = if vel { i - m } else { i };
    let first = std::iter::once((i, 1.0));
    let velocity = pose.then_some((m + i, k as f64));
    let accel = (0..if pose || vel { k } else { 0 })
        .map(move |j| (d + m * j + base, if pose { (k - 1 - j) as f64 + 0.5 } else { 1.0 }));
    first.chain(velocity).chain(accel)
}

/// The filter's robust loss of a normalised residual `z` (Huber with threshold `k`, as
/// [`TrackerConfig::robust_threshold`]): `(ρ(z), w)` with `ρ = z²` inside `k` and
/// `2k|z| − k²` beyond, and the iteratively-reweighted least-squares weight `w = ρ'(z) / 2z`
/// (`1` inside, `k/|z|` beyond: the filter's inflation of the entry's variance by `|z|/k`).
pub(super) fn huber(z: f64, k: Option<f64>) -> (f64, f64) {
    match k {
        Some(k) if z.abs() > k => (2.0 * k * z.abs() - k * k, k / z.abs()),
        _ => (z * z, 1.0),
    }
}
