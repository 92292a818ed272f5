//! `Observation` and the observation function: `project`, `jacobian`, `predict_entries`,
//! `observed_entries`, `entry_labels`.

use handfit_core::measurement;
use handfit_core::observation::{LineObs, Observation, PointObs};
use pyo3::prelude::*;

use crate::convert::{array_out, fixed, mat_out, vec_out, vector};
use crate::errors::{value_error, CoreResultExt};
use crate::model::PyHandModel;

/// One frame's observation record (DESIGN.md §4). NaN marks a missing entry; every
/// argument may be None (nothing of that kind observed).
///
/// Args:
///     wrist: Wrist image position t = (u, v), shape (2,), px.
///     joints: Projected joint points p_fj, shape (F, 4, 2) (j = 0 knuckle .. 3
///         fingertip), px.
///     axes: Segment axis lines (α, ρ), shape (F, 4, 2): j = 0 the line wrist → knuckle,
///         j ≥ 1 the line p_f(j−1) → p_fj; α in rad (directed toward the fingertip),
///         ρ in px.
///     palm_lines: The palm's long edges (α, ρ), shape (2, 2): e = 0 at z = −palm_w/2,
///         e = 1 at +palm_w/2, directed wrist → knuckles.
///     wrist_std: Noise std of the wrist (px) overriding the tracker's ObsNoise, or None
///         (a NaN is an error, not the default).
///     joints_std: Per-joint std, shape (F, 4), NaN = the tracker's default.
///     axes_std: Per-axis (std α, std ρ), shape (F, 4, 2), NaN = default.
///     palm_lines_std: Per-edge (std α, std ρ), shape (2, 2), NaN = default.
///     fingers: F, needed only when both `joints` and `axes` are None (the getters
///         then return NaN arrays of that many fingers; default 0); at most
///         `MAX_FINGERS`, as every F.
///
/// An entry is missing when all its values are NaN; a half-missing entry (one of u, v
/// NaN) is an error. The attributes return new arrays with NaN for missing entries.
///
/// Raises:
///     HandfitValueError: Wrong shapes, F disagreeing between arguments or above
///         `MAX_FINGERS`, infinite values, a half-missing entry, or a non-positive std.
#[pyclass(name = "Observation", module = "handfit", frozen, eq)]
#[derive(Debug, Clone, PartialEq)]
pub struct PyObservation {
    pub(crate) inner: Observation,
    pub(crate) fingers: usize,
}

impl PyObservation {
    /// Wraps a core record for a model with `fingers` fingers.
    pub(crate) fn from_core(inner: Observation, fingers: usize) -> Self {
        PyObservation { inner, fingers }
    }
}

/// `Some(value)` unless NaN.
fn std_of(v: f64) -> Option<f64> {
    (!v.is_nan()).then_some(v)
}

/// A pair of values as an entry: both NaN → missing, one NaN → error.
fn pair(what: &str, a: f64, b: f64) -> PyResult<Option<(f64, f64)>> {
    match (a.is_nan(), b.is_nan()) {
        (true, true) => Ok(None),
        (false, false) => Ok(Some((a, b))),
        _ => Err(value_error("HalfMissing", format!("{what}: one value is NaN and the other is not ({a}, {b}); give both or mark the entry missing with two NaNs"))),
    }
}

fn point(what: &str, u: f64, v: f64, std: f64) -> PyResult<Option<PointObs>> {
    Ok(pair(what, u, v)?.map(|(u, v)| PointObs { u, v, std: std_of(std) }))
}

fn line(what: &str, alpha: f64, rho: f64, sa: f64, sr: f64) -> PyResult<Option<LineObs>> {
    Ok(pair(what, alpha, rho)?.map(|(alpha, rho)| LineObs {
        alpha,
        rho,
        std_alpha: std_of(sa),
        std_rho: std_of(sr),
        cov_alpha_rho: None,
    }))
}

/// An optional array read once: its shape and row-major values; None → None.
struct Arg {
    fingers: usize,
    values: Vec<f64>,
}

fn opt_fixed(obj: Option<&Bound<'_, PyAny>>, what: &str, dims: &[Option<usize>]) -> PyResult<Option<Arg>> {
    match obj {
        Some(o) if !o.is_none() => {
            let (shape, values) = fixed(o, what, dims)?;
            Ok(Some(Arg { fingers: shape[0], values }))
        }
        _ => Ok(None),
    }
}

/// The one finger count F that every (F, ...) argument and `fingers` agree on.
fn finger_count(given: Option<usize>, args: &[(&str, &Option<Arg>)]) -> PyResult<usize> {
    let mut known: Option<(usize, &str)> = given.map(|f| (f, "fingers"));
    for (what, arg) in args {
        if let Some(a) = arg {
            match known {
                Some((k, other)) if k != a.fingers => {
                    return Err(value_error(
                        "DimensionMismatch",
                        format!("{what} has {} fingers but {other} has {k}", a.fingers),
                    ));
                }
                _ => known = Some((a.fingers, what)),
            }
        }
    }
    Ok(known.map_or(0, |k| k.0))
}

fn points_from(values: &[f64], stds: Option<&[f64]>, fingers: usize) -> PyResult<Vec<[Option<PointObs>; 4]>> {
    let mut out = Vec::with_capacity(fingers);
    for f in 0..fingers {
        let mut js = [None; 4];
        for (j, slot) in js.iter_mut().enumerate() {
            let k = f * 4 + j;
            let s = stds.map_or(f64::NAN, |s| s[k]);
            *slot = point(&format!("joints[{f}][{j}]"), values[2 * k], values[2 * k + 1], s)?;
        }
        out.push(js);
    }
    Ok(out)
}

fn lines_from(
    values: &[f64],
    stds: Option<&[f64]>,
    count: usize,
    name: impl Fn(usize) -> String,
) -> PyResult<Vec<Option<LineObs>>> {
    (0..count)
        .map(|k| {
            let (sa, sr) = stds.map_or((f64::NAN, f64::NAN), |s| (s[2 * k], s[2 * k + 1]));
            line(&name(k), values[2 * k], values[2 * k + 1], sa, sr)
        })
        .collect()
}

#[pymethods]
impl PyObservation {
    #[new]
    #[pyo3(signature = (wrist=None, joints=None, axes=None, palm_lines=None, *, wrist_std=None, joints_std=None, axes_std=None, palm_lines_std=None, fingers=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        wrist: Option<&Bound<'_, PyAny>>,
        joints: Option<&Bound<'_, PyAny>>,
        axes: Option<&Bound<'_, PyAny>>,
        palm_lines: Option<&Bound<'_, PyAny>>,
        wrist_std: Option<f64>,
        joints_std: Option<&Bound<'_, PyAny>>,
        axes_std: Option<&Bound<'_, PyAny>>,
        palm_lines_std: Option<&Bound<'_, PyAny>>,
        fingers: Option<usize>,
    ) -> PyResult<Self> {
        const POINTS: [Option<usize>; 3] = [None, Some(4), Some(2)];
        let joints = opt_fixed(joints, "joints", &POINTS)?;
        let axes = opt_fixed(axes, "axes", &POINTS)?;
        let joints_std = opt_fixed(joints_std, "joints_std", &[None, Some(4)])?;
        let axes_std = opt_fixed(axes_std, "axes_std", &POINTS)?;
        let nf = finger_count(
            fingers,
            &[("joints", &joints), ("axes", &axes), ("joints_std", &joints_std), ("axes_std", &axes_std)],
        )?;

        let mut obs = Observation::empty();
        if let Some(s) = wrist_std.filter(|s| s.is_nan()) {
            // NaN marks "the default" inside the std arrays only; the scalar has None for that.
            return Err(value_error(
                "InvalidParameter",
                format!("wrist_std: must be a positive finite std, or None for the tracker's default (got {s})"),
            ));
        }
        if let Some(w) = opt_fixed(wrist, "wrist", &[Some(2)])? {
            obs.wrist = point("wrist", w.values[0], w.values[1], wrist_std.unwrap_or(f64::NAN))?;
        }
        if let Some(j) = joints {
            obs.joints = points_from(&j.values, joints_std.as_ref().map(|s| s.values.as_slice()), nf)?;
        }
        if let Some(a) = axes {
            let flat = lines_from(&a.values, axes_std.as_ref().map(|s| s.values.as_slice()), 4 * nf, |k| {
                format!("axes[{}][{}]", k / 4, k % 4)
            })?;
            obs.axes = flat.chunks(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
        }
        if let Some(p) = opt_fixed(palm_lines, "palm_lines", &[Some(2), Some(2)])? {
            let s = opt_fixed(palm_lines_std, "palm_lines_std", &[Some(2), Some(2)])?;
            let l = lines_from(&p.values, s.as_ref().map(|s| s.values.as_slice()), 2, |e| format!("palm_lines[{e}]"))?;
            obs.palm_lines = [l[0], l[1]];
        }
        obs.validate(nf).py_err()?;
        Ok(PyObservation { inner: obs, fingers: nf })
    }

    /// An observation with nothing in it (a pure prediction step).
    ///
    /// Args:
    ///     fingers: F of the (NaN) arrays, at most `MAX_FINGERS`.
    ///
    /// Raises:
    ///     HandfitValueError: More than `MAX_FINGERS` fingers.
    #[staticmethod]
    #[pyo3(signature = (fingers=0))]
    fn empty(fingers: usize) -> PyResult<Self> {
        let inner = Observation::empty();
        inner.validate(fingers).py_err()?;
        Ok(PyObservation { inner, fingers })
    }

    /// Number of fingers F of the arrays.
    #[getter]
    fn fingers(&self) -> usize {
        self.fingers
    }

    /// Wrist position, shape (2,), NaN if missing.
    #[getter]
    fn wrist<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let w = self.inner.wrist.map_or([f64::NAN; 2], |p| [p.u, p.v]);
        vec_out(py, &w).into_any()
    }

    /// Joint points, shape (F, 4, 2), NaN where missing.
    #[getter]
    fn joints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let data = per_finger_pairs(&self.inner.joints, self.fingers, |p| [p.u, p.v]);
        Ok(array_out(py, &[self.fingers, 4, 2], data)?.into_any())
    }

    /// Segment axes (α, ρ), shape (F, 4, 2), NaN where missing.
    #[getter]
    fn axes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let data = per_finger_pairs(&self.inner.axes, self.fingers, |l| [l.alpha, l.rho]);
        Ok(array_out(py, &[self.fingers, 4, 2], data)?.into_any())
    }

    /// Palm edges (α, ρ), shape (2, 2), NaN where missing.
    #[getter]
    fn palm_lines<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut data = vec![f64::NAN; 4];
        for (e, l) in self.inner.palm_lines.iter().enumerate() {
            if let Some(l) = l {
                data[2 * e] = l.alpha;
                data[2 * e + 1] = l.rho;
            }
        }
        Ok(array_out(py, &[2, 2], data)?.into_any())
    }

    /// Wrist noise std override (px), or None.
    #[getter]
    fn wrist_std(&self) -> Option<f64> {
        self.inner.wrist.and_then(|p| p.std)
    }

    /// Per-joint std overrides, shape (F, 4), NaN = the tracker's default.
    #[getter]
    fn joints_std<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut data = vec![f64::NAN; self.fingers * 4];
        for (f, js) in self.inner.joints.iter().enumerate().take(self.fingers) {
            for (j, p) in js.iter().enumerate() {
                if let Some(s) = p.and_then(|p| p.std) {
                    data[f * 4 + j] = s;
                }
            }
        }
        Ok(array_out(py, &[self.fingers, 4], data)?.into_any())
    }

    /// Per-axis (std α, std ρ) overrides, shape (F, 4, 2), NaN = default.
    #[getter]
    fn axes_std<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut data = vec![f64::NAN; self.fingers * 8];
        for (f, ls) in self.inner.axes.iter().enumerate().take(self.fingers) {
            for (j, l) in ls.iter().enumerate() {
                if let Some(l) = l {
                    data[f * 8 + 2 * j] = l.std_alpha.unwrap_or(f64::NAN);
                    data[f * 8 + 2 * j + 1] = l.std_rho.unwrap_or(f64::NAN);
                }
            }
        }
        Ok(array_out(py, &[self.fingers, 4, 2], data)?.into_any())
    }

    /// Per-edge (std α, std ρ) overrides, shape (2, 2), NaN = default.
    #[getter]
    fn palm_lines_std<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut data = vec![f64::NAN; 4];
        for (e, l) in self.inner.palm_lines.iter().enumerate() {
            if let Some(l) = l {
                data[2 * e] = l.std_alpha.unwrap_or(f64::NAN);
                data[2 * e + 1] = l.std_rho.unwrap_or(f64::NAN);
            }
        }
        Ok(array_out(py, &[2, 2], data)?.into_any())
    }

    /// Number of scalar entries present (2 per point or line).
    #[getter]
    fn entry_count(&self) -> usize {
        self.inner.scalar_count()
    }

    /// Whether no entry is present.
    fn is_empty(&self) -> bool {
        self.inner.is_empty()
    }

    fn __repr__(&self) -> String {
        format!("Observation(fingers={}, entries={})", self.fingers, self.inner.scalar_count())
    }
}

/// The complete noise-free observation of state `x` (every entry present; an axis of a
/// segment with zero projected length is missing).
///
/// Args:
///     model: The hand model.
///     x: State, shape (d,).
///
/// Returns:
///     Observation: with F = model.finger_count.
///
/// Raises:
///     HandfitValueError: Wrong length or a non-finite state.
#[pyfunction]
pub fn project(py: Python<'_>, model: &PyHandModel, x: &Bound<'_, PyAny>) -> PyResult<PyObservation> {
    let x = vector(x, "x")?;
    let obs = py.detach(|| measurement::project(&model.inner, x.as_slice())).py_err()?;
    Ok(PyObservation::from_core(obs, model.inner.finger_count()))
}

/// Dense Jacobian ∂h/∂x at `x` for the entries present in `obs`.
///
/// Rows follow the entry order of `entry_labels`: the wrist (u, v); then for each finger f
/// its joints j = 0..3 (u, v) followed by its axes j = 0..3 (α, ρ); then the palm lines
/// e = 0, 1 (α, ρ); only present entries appear, and an axis whose projected segment has
/// no length at `x` is left out.
///
/// Returns:
///     numpy.ndarray: shape (k, d).
///
/// Raises:
///     HandfitValueError: Wrong sizes, non-finite state, or an observation that does not
///         fit the model.
#[pyfunction]
pub fn jacobian<'py>(
    py: Python<'py>,
    model: &PyHandModel,
    x: &Bound<'py, PyAny>,
    obs: &PyObservation,
) -> PyResult<Bound<'py, PyAny>> {
    let x = vector(x, "x")?;
    let jac = py.detach(|| measurement::jacobian(&model.inner, x.as_slice(), &obs.inner)).py_err()?;
    Ok(mat_out(py, &jac).into_any())
}

/// Predicted values h(x) of the entries present in `obs`, in the order of `jacobian`'s rows.
///
/// Returns:
///     numpy.ndarray: shape (k,).
#[pyfunction]
pub fn predict_entries<'py>(
    py: Python<'py>,
    model: &PyHandModel,
    x: &Bound<'py, PyAny>,
    obs: &PyObservation,
) -> PyResult<Bound<'py, PyAny>> {
    let x = vector(x, "x")?;
    let h = py.detach(|| measurement::predict_entries(&model.inner, x.as_slice(), &obs.inner)).py_err()?;
    Ok(vec_out(py, h.as_slice()).into_any())
}

/// Observed values of the entries present in `obs`, in the order of `jacobian`'s rows at `x`.
///
/// Returns:
///     numpy.ndarray: shape (k,).
#[pyfunction]
pub fn observed_entries<'py>(
    py: Python<'py>,
    model: &PyHandModel,
    x: &Bound<'py, PyAny>,
    obs: &PyObservation,
) -> PyResult<Bound<'py, PyAny>> {
    let x = vector(x, "x")?;
    let y = py.detach(|| measurement::observed_entries(&model.inner, x.as_slice(), &obs.inner)).py_err()?;
    Ok(vec_out(py, y.as_slice()).into_any())
}

/// Labels of the entries present in `obs` (e.g. `"wrist.u"`, `"axis_1_2.alpha"`), in the
/// order of `jacobian`'s rows at `x`.
#[pyfunction]
pub fn entry_labels(
    py: Python<'_>,
    model: &PyHandModel,
    x: &Bound<'_, PyAny>,
    obs: &PyObservation,
) -> PyResult<Vec<String>> {
    let x = vector(x, "x")?;
    let mut entries = Vec::new();
    py.detach(|| measurement::linearize_into(&model.inner, x.as_slice(), &obs.inner, &mut entries)).py_err()?;
    Ok(entries.iter().map(|e| e.id.label()).collect())
}

/// Adds the observation classes and functions to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyObservation>()?;
    m.add_function(wrap_pyfunction!(project, m)?)?;
    m.add_function(wrap_pyfunction!(jacobian, m)?)?;
    m.add_function(wrap_pyfunction!(predict_entries, m)?)?;
    m.add_function(wrap_pyfunction!(observed_entries, m)?)?;
    m.add_function(wrap_pyfunction!(entry_labels, m)?)?;
    Ok(())
}

/// Flattens per-finger `[Option<T>; 4]` entries into an (F, 4, 2) buffer, NaN where missing.
fn per_finger_pairs<T>(rows: &[[Option<T>; 4]], fingers: usize, pair: impl Fn(&T) -> [f64; 2]) -> Vec<f64> {
    let mut data = vec![f64::NAN; fingers * 8];
    for (f, row) in rows.iter().enumerate().take(fingers) {
        for (j, entry) in row.iter().enumerate() {
            if let Some(e) = entry {
                data[f * 8 + 2 * j..f * 8 + 2 * j + 2].copy_from_slice(&pair(e));
            }
        }
    }
    data
}
