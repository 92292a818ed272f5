//! The observation function h(x) and its analytic Jacobian (DESIGN.md §4).
//!
//! Scalar entries of an [`Observation`] are visited in a fixed order: the wrist
//! (u, v); then for each finger f its joints j = 0..3 (u, v) followed by its axes
//! j = 0..3 (α, ρ); then the palm lines e = 0, 1 (α, ρ). Only present entries appear.
//! Each entry depends on at most [`MAX_ROW_NNZ`] states (t, q, the finger's angles
//! and lengths, palm_w, palm_h), so its Jacobian row is stored sparsely.

use nalgebra::{DMatrix, DVector, Matrix2x3, SMatrix, Vector2, Vector3};

use crate::error::{CoreError, Result};
use crate::geometry::{quat_scale_derivatives, quat_scale_matrix, quaternion_of, top_rows};
use crate::layout::StateLayout;
use crate::model::{abduction_matrix, HandModel};
use crate::observation::{wrap_angle, EntryId, LineObs, Observation, PointObs};

/// Most states one scalar entry depends on: tx, ty, q0..q3, θ_f0..θ_f3, r_f1..r_f3, palm_w, palm_h.
pub const MAX_ROW_NNZ: usize = 15;

/// A projected segment shorter than this (px) has no direction; its axis entry is skipped.
pub const MIN_LINE_LENGTH: f64 = 1e-9;

/// The Jacobian of an image point in a local column block of [`MAX_ROW_NNZ`] states (see
/// [`LinearisedHand`]); a column map turns a row of it into a [`SparseRow`].
pub type LocalJac = SMatrix<f64, 2, MAX_ROW_NNZ>;
/// One row of a [`LocalJac`].
pub type LocalGrad = SMatrix<f64, 1, MAX_ROW_NNZ>;
/// (α, ρ) with their local gradients.
type LineLin = [(f64, LocalGrad); 2];

// Local column order of a finger's Jacobian block.
const L_T: usize = 0;
const L_Q: usize = 2;
const L_THETA: usize = 6;
const L_R: usize = 10;
const L_W: usize = 13;
const L_H: usize = 14;

/// A sparse Jacobian row: `len` (index, value) pairs, indices ascending within a finger block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SparseRow {
    /// Number of stored entries.
    pub len: usize,
    /// State indices.
    pub idx: [usize; MAX_ROW_NNZ],
    /// Partial derivatives `∂h/∂x_idx`.
    pub val: [f64; MAX_ROW_NNZ],
}

impl SparseRow {
    /// The row of state indices `map[k]` with values `grad[k]`, zeros left out. `map` gives
    /// the state index of each local column ([`LinearisedFinger::map`],
    /// [`LinearisedHand::palm_map`]); its indices must be distinct where `grad` is non-zero.
    pub fn from_local(grad: &LocalGrad, map: &[usize; MAX_ROW_NNZ]) -> Self {
        let mut row = SparseRow { len: 0, idx: [0; MAX_ROW_NNZ], val: [0.0; MAX_ROW_NNZ] };
        for (k, &g) in grad.iter().enumerate() {
            if g != 0.0 {
                row.idx[row.len] = map[k];
                row.val[row.len] = g;
                row.len += 1;
            }
        }
        row
    }
    /// The stored (index, value) pairs.
    pub fn entries(&self) -> impl Iterator<Item = (usize, f64)> + '_ {
        self.idx[..self.len].iter().copied().zip(self.val[..self.len].iter().copied())
    }
    /// `row · v`.
    pub fn dot(&self, v: &[f64]) -> f64 {
        self.entries().map(|(i, a)| a * v[i]).sum()
    }
}

/// One scalar entry of a linearised observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScalarEntry {
    /// Which entry.
    pub id: EntryId,
    /// Observed value.
    pub y: f64,
    /// Predicted value h(x).
    pub h: f64,
    /// Per-entry noise std if the observation gave one.
    pub std: Option<f64>,
    /// Jacobian row ∂h/∂x at the linearisation point.
    pub row: SparseRow,
}

impl ScalarEntry {
    /// Innovation `y − h`, wrapped to (−π, π] for angles.
    pub fn innovation(&self) -> f64 {
        let d = self.y - self.h;
        if self.id.is_angle() {
            wrap_angle(d)
        } else {
            d
        }
    }
}

/// Camera terms shared by every entry: `G = L M(q)`, `∂G/∂q_k`, `t`.
struct Camera {
    g: Matrix2x3<f64>,
    dg: [Matrix2x3<f64>; 4],
    t: Vector2<f64>,
}

impl Camera {
    fn new(layout: &StateLayout, x: &[f64]) -> Self {
        let q = quaternion_of(layout, x);
        let dm = quat_scale_derivatives(q);
        Camera {
            g: top_rows(&quat_scale_matrix(q)),
            dg: [top_rows(&dm[0]), top_rows(&dm[1]), top_rows(&dm[2]), top_rows(&dm[3])],
            t: Vector2::new(x[layout.tx()], x[layout.ty()]),
        }
    }
    /// Image point of hand-frame point `p` with its t and q Jacobian columns filled.
    fn point(&self, p: &Vector3<f64>) -> (Vector2<f64>, LocalJac) {
        let mut jac = LocalJac::zeros();
        jac[(0, L_T)] = 1.0;
        jac[(1, L_T + 1)] = 1.0;
        for k in 0..4 {
            jac.set_column(L_Q + k, &(self.dg[k] * p));
        }
        (self.g * p + self.t, jac)
    }
}

/// A finger's four projected joint points with their local Jacobians.
struct FingerLin {
    p: [Vector2<f64>; 4],
    jac: [LocalJac; 4],
    map: [usize; MAX_ROW_NNZ],
}

fn local_map(layout: &StateLayout, f: usize) -> [usize; MAX_ROW_NNZ] {
    let mut map = [0; MAX_ROW_NNZ];
    map[L_T] = layout.tx();
    map[L_T + 1] = layout.ty();
    for k in 0..4 {
        map[L_Q + k] = layout.q(k);
        map[L_THETA + k] = layout.theta(f, k);
    }
    for k in 1..=3 {
        map[L_R + k - 1] = layout.r(f, k);
    }
    map[L_W] = layout.palm_w();
    map[L_H] = layout.palm_h();
    map
}

fn finger_lin(model: &HandModel, layout: &StateLayout, cam: &Camera, x: &[f64], f: usize) -> FingerLin {
    let spec = &model.fingers[f];
    let w = x[layout.palm_w()];
    let h = x[layout.palm_h()];
    let a = x[layout.theta(f, 0)];
    let r0 = spec.rest_matrix();
    let c = r0 * abduction_matrix(a);
    let (sa, ca) = a.sin_cos();
    let dc = r0 * nalgebra::Matrix3::new(-sa, 0.0, -ca, 0.0, 0.0, 0.0, ca, 0.0, -sa);
    let gc = cam.g * c;
    let gdc = cam.g * dc;
    let base = Vector3::new(spec.bx * h, 0.0, spec.bz * w);
    let mut cos_k = [Vector3::zeros(); 4];
    let mut sin_k = [Vector3::zeros(); 4];
    let mut r = [0.0; 4];
    let mut phi = 0.0;
    for k in 1..=3 {
        phi += x[layout.theta(f, k)];
        r[k] = x[layout.r(f, k)];
        cos_k[k] = Vector3::new(phi.cos(), phi.sin(), 0.0);
        sin_k[k] = Vector3::new(-phi.sin(), phi.cos(), 0.0);
    }
    let col_w = cam.g * Vector3::new(0.0, 0.0, spec.bz);
    let col_h = cam.g * Vector3::new(spec.bx, 0.0, 0.0);
    let mut p = [Vector2::zeros(); 4];
    let mut jac = [LocalJac::zeros(); 4];
    let mut d = Vector3::zeros();
    for j in 0..4 {
        if j > 0 {
            d += r[j] * cos_k[j];
        }
        let (pj, mut jj) = cam.point(&(base + c * d));
        jj.set_column(L_THETA, &(gdc * d));
        for l in 1..=j {
            let mut dd = Vector3::zeros();
            for k in l..=j {
                dd += r[k] * sin_k[k];
            }
            jj.set_column(L_THETA + l, &(gc * dd));
            jj.set_column(L_R + l - 1, &(gc * cos_k[l]));
        }
        jj.set_column(L_W, &col_w);
        jj.set_column(L_H, &col_h);
        p[j] = pj;
        jac[j] = jj;
    }
    FingerLin { p, jac, map: local_map(layout, f) }
}

/// Finger `f`'s four joint points at `x` with its joint angles replaced by `angles`, in the
/// camera frame relative to the wrist: `M(q) P_fj`, so that `t` plus the first two
/// coordinates is the projected point (no Jacobians; the curvature inflation's secants,
/// `tracker/curvature.rs`).
pub(crate) fn finger_points(model: &HandModel, x: &[f64], f: usize, angles: [f64; 4]) -> [Vector3<f64>; 4] {
    let layout = model.layout();
    let g = quat_scale_matrix(quaternion_of(&layout, x));
    let spec = &model.fingers[f];
    let c = spec.rest_matrix() * abduction_matrix(angles[0]);
    let base = Vector3::new(spec.bx * x[layout.palm_h()], 0.0, spec.bz * x[layout.palm_w()]);
    let (mut d, mut phi) = (Vector3::zeros(), 0.0);
    let mut p = [Vector3::zeros(); 4];
    for (j, pj) in p.iter_mut().enumerate() {
        if j > 0 {
            phi += angles[j];
            d += x[layout.r(f, j)] * Vector3::new(phi.cos(), phi.sin(), 0.0);
        }
        *pj = g * (base + c * d);
    }
    p
}

/// `(α, ρ)` of the directed line from `a` to `b` (ρ through b) and their gradients.
fn line_lin(pa: &Vector2<f64>, ja: &LocalJac, pb: &Vector2<f64>, jb: &LocalJac) -> Option<[(f64, LocalGrad); 2]> {
    let z = pb - pa;
    let n2 = z.norm_squared();
    let n = n2.sqrt();
    if !(n > MIN_LINE_LENGTH) {
        return None;
    }
    let dz = jb - ja;
    let dzu = dz.row(0);
    let dzv = dz.row(1);
    let alpha = z.y.atan2(z.x);
    let dalpha = (dzv * z.x - dzu * z.y) / n2;
    let cr = z.y * pb.x - z.x * pb.y;
    let dcr = dzv * pb.x + jb.row(0) * z.y - dzu * pb.y - jb.row(1) * z.x;
    let zdz = dzu * z.x + dzv * z.y;
    let drho = dcr / n - zdz * (cr / (n2 * n));
    Some([(alpha, dalpha), (cr / n, drho)])
}

/// `(α, ρ)` of the directed line from `a` to `b`, ρ through `b` (DESIGN.md §4).
pub fn line_params(a: Vector2<f64>, b: Vector2<f64>) -> Option<(f64, f64)> {
    let z = b - a;
    let n = z.norm();
    (n > MIN_LINE_LENGTH).then(|| (z.y.atan2(z.x), (z.y * b.x - z.x * b.y) / n))
}

/// A projected model point and its Jacobian in a local column block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearisedPoint {
    /// Image position (px).
    pub p: Vector2<f64>,
    /// `∂p/∂x` in the block's local columns.
    pub jac: LocalJac,
}

/// One finger's projected joints `p_f0..p_f3` with their Jacobians.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearisedFinger {
    /// Joints j = 0 (knuckle) ..3 (fingertip).
    pub joints: [LinearisedPoint; 4],
    /// State index of each local column: tx, ty, q0..q3, θ_f0..θ_f3, r_f1..r_f3, palm_w,
    /// palm_h.
    pub map: [usize; MAX_ROW_NNZ],
}

/// The model's projected points with their Jacobians at one state: the input of measurement
/// functions outside this crate (the vision crate's silhouette outline) that are functions
/// of these points. Each point's Jacobian is a dense 2 × [`MAX_ROW_NNZ`] block over the
/// states it can depend on; [`SparseRow::from_local`] with the block's map gives a row.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearisedHand {
    /// Weak-perspective scale `s = |q|²`.
    pub scale: f64,
    /// `∂s/∂x` in the local columns (non-zero only at q0..q3, which every map places in
    /// the same local columns).
    pub scale_grad: LocalGrad,
    /// Wrist image point `t` (in the columns of `palm_map`).
    pub wrist: LinearisedPoint,
    /// Every finger.
    pub fingers: Vec<LinearisedFinger>,
    /// The palm box's 8 corners, indexed as [`HandGeometry::palm_corners`](crate::geometry::HandGeometry::palm_corners).
    pub palm_corners: [LinearisedPoint; 8],
    /// Local column map of the wrist and the palm corners: tx, ty, q0..q3, palm_d (in the
    /// first flexion column), palm_w, palm_h; the other columns are zero in their Jacobians.
    pub palm_map: [usize; MAX_ROW_NNZ],
}

/// The [`LinearisedHand`] of state `x`.
///
/// # Errors
/// [`CoreError::DimensionMismatch`] for a wrong state length, [`CoreError::NonFinite`] for a
/// non-finite state.
pub fn linearise_hand(model: &HandModel, x: &[f64]) -> Result<LinearisedHand> {
    let layout = model.layout();
    if x.len() != layout.dim() {
        return Err(CoreError::dim("state vector", layout.dim(), x.len()));
    }
    crate::error::check_finite("state vector", x)?;
    let cam = Camera::new(&layout, x);
    let q = quaternion_of(&layout, x);
    let mut scale_grad = LocalGrad::zeros();
    for k in 0..4 {
        scale_grad[L_Q + k] = 2.0 * q[k];
    }
    let fingers = (0..model.finger_count())
        .map(|f| {
            let fl = finger_lin(model, &layout, &cam, x, f);
            let joints = [0, 1, 2, 3].map(|j| LinearisedPoint { p: fl.p[j], jac: fl.jac[j] });
            LinearisedFinger { joints, map: fl.map }
        })
        .collect();
    let mut palm_map = local_map(&layout, 0);
    palm_map[L_THETA] = layout.palm_d();
    for k in 1..4 {
        palm_map[L_THETA + k] = layout.palm_d();
    }
    for k in 0..3 {
        palm_map[L_R + k] = layout.palm_d();
    }
    let (w, h, d) = (x[layout.palm_w()], x[layout.palm_h()], x[layout.palm_d()]);
    let palm_corners = std::array::from_fn(|i| {
        let (ix, iy, iz) = (i & 4 != 0, i & 2 != 0, i & 1 != 0);
        let (fx, fy, fz) = (f64::from(u8::from(ix)), if iy { 0.5 } else { -0.5 }, if iz { 0.5 } else { -0.5 });
        let (p, mut jac) = cam.point(&Vector3::new(fx * h, fy * d, fz * w));
        jac.set_column(L_THETA, &(cam.g * Vector3::new(0.0, fy, 0.0)));
        jac.set_column(L_W, &(cam.g * Vector3::new(0.0, 0.0, fz)));
        jac.set_column(L_H, &(cam.g * Vector3::new(fx, 0.0, 0.0)));
        LinearisedPoint { p, jac }
    });
    let (_, mut wrist_jac) = cam.point(&Vector3::zeros());
    for k in 0..4 {
        wrist_jac.set_column(L_Q + k, &Vector2::zeros());
    }
    Ok(LinearisedHand {
        scale: q.iter().map(|v| v * v).sum(),
        scale_grad,
        wrist: LinearisedPoint { p: cam.t, jac: wrist_jac },
        fingers,
        palm_corners,
        palm_map,
    })
}

/// Scalar measurements beyond an [`Observation`] record, given to the tracker's update
/// ([`Tracker::update_with`](crate::tracker::Tracker::update_with)) as functions of the
/// state: each call linearises them at `x` (the iterated update calls again at each new
/// linearisation point). The vision crate's silhouette outline is one.
pub trait Residuals {
    /// Appends the residuals linearised at `x` to `out` (without clearing it). Each entry's
    /// `id` should be [`EntryId::Residual`], its `std` set (the observation noise settings
    /// do not cover these), `h` the prediction at `x`, `y` the measured value and `row`
    /// `∂h/∂x`.
    ///
    /// # Errors
    /// Whatever the implementation finds wrong with `x` or its data.
    fn linearise_append(&self, model: &HandModel, x: &[f64], out: &mut Vec<ScalarEntry>) -> Result<()>;
}

/// Residuals a [`SmoothingWindow`](crate::tracker::SmoothingWindow) keeps with their frame and
/// re-linearises at every Gauss–Newton iterate of every window that holds the frame: shared,
/// so that the frame's data are held once.
pub type SharedResiduals = std::sync::Arc<dyn Residuals + Send + Sync>;

fn palm_line_lin(layout: &StateLayout, cam: &Camera, x: &[f64], e: usize) -> Option<(LineLin, [usize; MAX_ROW_NNZ])> {
    let w = x[layout.palm_w()];
    let h = x[layout.palm_h()];
    let side = if e == 0 { -0.5 } else { 0.5 };
    let col_w = cam.g * Vector3::new(0.0, 0.0, side);
    let (pa, mut ja) = cam.point(&Vector3::new(0.0, 0.0, side * w));
    let (pb, mut jb) = cam.point(&Vector3::new(h, 0.0, side * w));
    ja.set_column(L_W, &col_w);
    jb.set_column(L_W, &col_w);
    jb.set_column(L_H, &(cam.g * Vector3::new(1.0, 0.0, 0.0)));
    line_lin(&pa, &ja, &pb, &jb).map(|l| (l, local_map(layout, 0)))
}

fn push_point(
    out: &mut Vec<ScalarEntry>,
    obs: &PointObs,
    p: &Vector2<f64>,
    jac: &LocalJac,
    map: &[usize; MAX_ROW_NNZ],
    id: impl Fn(u8) -> EntryId,
) {
    for c in 0..2 {
        out.push(ScalarEntry {
            id: id(c as u8),
            y: if c == 0 { obs.u } else { obs.v },
            h: p[c],
            std: obs.std,
            row: SparseRow::from_local(&jac.row(c).into_owned(), map),
        });
    }
}

fn push_line(
    out: &mut Vec<ScalarEntry>,
    obs: &LineObs,
    lin: &[(f64, LocalGrad); 2],
    map: &[usize; MAX_ROW_NNZ],
    id: impl Fn(u8) -> EntryId,
) {
    let [(h_alpha, g_alpha), (h_rho, g_rho)] = lin;
    out.push(ScalarEntry {
        id: id(0),
        y: obs.alpha,
        h: *h_alpha,
        std: obs.std_alpha,
        row: SparseRow::from_local(g_alpha, map),
    });
    let rho = match (obs.cov_alpha_rho, obs.std_alpha, obs.std_rho) {
        (Some(c), Some(sa), Some(sr)) => {
            // Decorrelated offset ρ − kα (see `LineObs::cov_alpha_rho`); the α prediction is
            // taken on the observation's side of the ±π cut so the combined innovation is
            // (ρ − h_ρ) − k·wrap(α − h_α).
            let k = c / (sa * sa);
            let h_alpha_near = obs.alpha - wrap_angle(obs.alpha - h_alpha);
            ScalarEntry {
                id: id(1),
                y: obs.rho - k * obs.alpha,
                h: h_rho - k * h_alpha_near,
                std: Some((sr * sr - k * c).max(0.0).sqrt()),
                row: SparseRow::from_local(&(g_rho - g_alpha * k), map),
            }
        }
        _ => ScalarEntry { id: id(1), y: obs.rho, h: *h_rho, std: obs.std_rho, row: SparseRow::from_local(g_rho, map) },
    };
    out.push(rho);
}

/// Linearises `h` at `x` for the entries present in `obs`, appending to `out` (cleared first).
///
/// Allocation free once `out` has grown to the record's size. Axis entries whose
/// projected segment is shorter than [`MIN_LINE_LENGTH`] are skipped (their direction
/// is undefined); the return value is the number skipped.
///
/// # Errors
/// Wrong state length, non-finite state, or an observation that fails
/// [`Observation::validate`].
pub fn linearize_into(model: &HandModel, x: &[f64], obs: &Observation, out: &mut Vec<ScalarEntry>) -> Result<usize> {
    let layout = model.layout();
    if x.len() != layout.dim() {
        return Err(CoreError::dim("state vector", layout.dim(), x.len()));
    }
    crate::error::check_finite("state vector", x)?;
    obs.validate(model.finger_count())?;
    out.clear();
    out.reserve(obs.scalar_count());
    let cam = Camera::new(&layout, x);
    let mut skipped = 0;
    let map0 = local_map(&layout, 0);
    if let Some(w) = &obs.wrist {
        let (_, mut jac) = cam.point(&Vector3::zeros());
        for k in 0..4 {
            jac.set_column(L_Q + k, &Vector2::zeros());
        }
        push_point(out, w, &cam.t, &jac, &map0, EntryId::Wrist);
    }
    let mut t_jac = LocalJac::zeros();
    t_jac[(0, L_T)] = 1.0;
    t_jac[(1, L_T + 1)] = 1.0;
    for f in 0..model.finger_count() {
        let joints = obs.joints.get(f);
        let axes = obs.axes.get(f);
        let any = joints.is_some_and(|js| js.iter().any(Option::is_some))
            || axes.is_some_and(|a| a.iter().any(Option::is_some));
        if !any {
            continue;
        }
        let fl = finger_lin(model, &layout, &cam, x, f);
        if let Some(js) = joints {
            for (j, p) in js.iter().enumerate() {
                if let Some(p) = p {
                    push_point(out, p, &fl.p[j], &fl.jac[j], &fl.map, |c| EntryId::Joint { f: f as u8, j: j as u8, c });
                }
            }
        }
        if let Some(ls) = axes {
            for (j, l) in ls.iter().enumerate() {
                if let Some(l) = l {
                    let (pa, ja) = if j == 0 { (&cam.t, &t_jac) } else { (&fl.p[j - 1], &fl.jac[j - 1]) };
                    match line_lin(pa, ja, &fl.p[j], &fl.jac[j]) {
                        Some(lin) => push_line(out, l, &lin, &fl.map, |c| EntryId::Axis { f: f as u8, j: j as u8, c }),
                        None => skipped += 1,
                    }
                }
            }
        }
    }
    for (e, l) in obs.palm_lines.iter().enumerate() {
        if let Some(l) = l {
            match palm_line_lin(&layout, &cam, x, e) {
                Some((lin, map)) => push_line(out, l, &lin, &map, |c| EntryId::PalmLine { e: e as u8, c }),
                None => skipped += 1,
            }
        }
    }
    Ok(skipped)
}

/// The complete noise-free observation of state `x`: every entry present (DESIGN.md §4).
///
/// Axes of segments with zero projected length are `None`.
pub fn project(model: &HandModel, x: &[f64]) -> Result<Observation> {
    let g = crate::geometry::HandGeometry::from_state(model, x)?;
    let pt = |p: &Vector2<f64>| Some(PointObs::new(p.x, p.y));
    let ln = |a: Vector2<f64>, b: Vector2<f64>| line_params(a, b).map(|(al, rho)| LineObs::new(al, rho));
    let joints = g.joints.iter().map(|js| [pt(&js[0]), pt(&js[1]), pt(&js[2]), pt(&js[3])]).collect();
    let axes =
        g.joints.iter().map(|js| [ln(g.wrist, js[0]), ln(js[0], js[1]), ln(js[1], js[2]), ln(js[2], js[3])]).collect();
    let palm_lines = [ln(g.palm_edges[0][0], g.palm_edges[0][1]), ln(g.palm_edges[1][0], g.palm_edges[1][1])];
    Ok(Observation { wrist: pt(&g.wrist), joints, axes, palm_lines })
}

/// h(x) for the entries present in `obs`, in the order of the module docs.
pub fn predict_entries(model: &HandModel, x: &[f64], obs: &Observation) -> Result<DVector<f64>> {
    let mut out = Vec::new();
    linearize_into(model, x, obs, &mut out)?;
    Ok(DVector::from_iterator(out.len(), out.iter().map(|e| e.h)))
}

/// The observed values of the entries present in `obs`, in the same order as [`predict_entries`].
pub fn observed_entries(model: &HandModel, x: &[f64], obs: &Observation) -> Result<DVector<f64>> {
    let mut out = Vec::new();
    linearize_into(model, x, obs, &mut out)?;
    Ok(DVector::from_iterator(out.len(), out.iter().map(|e| e.y)))
}

/// Dense Jacobian ∂h/∂x (rows: present entries in module order; columns: state).
pub fn jacobian(model: &HandModel, x: &[f64], obs: &Observation) -> Result<DMatrix<f64>> {
    let mut out = Vec::new();
    linearize_into(model, x, obs, &mut out)?;
    let mut jac = DMatrix::zeros(out.len(), x.len());
    for (i, e) in out.iter().enumerate() {
        for (k, v) in e.row.entries() {
            jac[(i, k)] += v;
        }
    }
    Ok(jac)
}

#[cfg(test)]
pub(crate) mod tests;
