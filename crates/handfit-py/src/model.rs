//! `HandModel` and `Constraints`.

use handfit_core::constraints::{Constraint, ConstraintSet};
use handfit_core::layout::StateLayout;
use handfit_core::model::HandModel;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PySlice};

use crate::convert::{mat_out, matrix, vec_out, vector};
use crate::errors::{value_error, CoreResultExt};

/// The articulated hand: F fingers (4 joint angles, 3 links each) on a box palm.
///
/// The state vector is `[pose (m), pose velocity (m), shape (n)]` with `m = 6 + 4F` and
/// `n = 3F + 3`; `state_names` lists its entries (`tx, ty, q0..q3, theta_f_j, ...,
/// <pose>_dot, r_f_k, palm_w, palm_h, palm_d`). Lengths are pixels, angles radians.
///
/// Build one with `HandModel.two_finger()` (the paper's model, 37 states),
/// `HandModel.five_finger()` (70 states) or `HandModel.from_toml(path)`.
#[pyclass(name = "HandModel", module = "handfit", frozen, eq)]
#[derive(Debug, Clone, PartialEq)]
pub struct PyHandModel {
    pub(crate) inner: HandModel,
}

impl PyHandModel {
    pub(crate) fn layout(&self) -> StateLayout {
        self.inner.layout()
    }
}

fn slice<'py>(py: Python<'py>, r: std::ops::Range<usize>) -> Bound<'py, PySlice> {
    PySlice::new(py, r.start as isize, r.end as isize, 1)
}

#[pymethods]
impl PyHandModel {
    /// The paper's two-finger model (bx = 1, 1; bz = −1/4, +1/4; no rest rotation).
    #[staticmethod]
    fn two_finger() -> Self {
        PyHandModel { inner: HandModel::two_finger() }
    }

    /// The five-finger preset: index..little, then the thumb (bx = 0.3, bz = −0.5, R0 = Rab(−45°)).
    #[staticmethod]
    fn five_finger() -> Self {
        PyHandModel { inner: HandModel::five_finger() }
    }

    /// Reads a model from a TOML file.
    ///
    /// Args:
    ///     path: The file (str or os.PathLike).
    ///
    /// Raises:
    ///     HandfitIOError: The file cannot be read.
    ///     HandfitValueError: The document cannot be parsed or describes an invalid model
    ///         (one of more than `MAX_FINGERS` fingers among them).
    #[staticmethod]
    fn from_toml(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Self> {
        let inner = py.detach(|| HandModel::from_toml_file(&path)).py_err()?;
        Ok(PyHandModel { inner })
    }

    /// Parses a model from TOML text (same format as `from_toml`).
    ///
    /// Raises:
    ///     HandfitValueError: The text cannot be parsed or describes an invalid model
    ///         (one of more than `MAX_FINGERS` fingers among them).
    #[staticmethod]
    fn from_toml_str(text: &str) -> PyResult<Self> {
        Ok(PyHandModel { inner: HandModel::from_toml_str(text).py_err()? })
    }

    /// The model as TOML text (readable by `from_toml_str`).
    fn to_toml(&self) -> String {
        self.inner.to_toml_string()
    }

    /// Writes the model as TOML to `path`.
    ///
    /// Raises:
    ///     HandfitIOError: The file cannot be written.
    fn write_toml(&self, py: Python<'_>, path: std::path::PathBuf) -> PyResult<()> {
        py.detach(|| self.inner.to_toml_file(&path)).py_err()
    }

    /// Model name (e.g. "two_finger").
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// Number of fingers F.
    #[getter]
    fn finger_count(&self) -> usize {
        self.inner.finger_count()
    }

    /// Finger names in state order.
    #[getter]
    fn finger_names(&self) -> Vec<String> {
        self.inner.fingers.iter().map(|f| f.name.clone()).collect()
    }

    /// State dimension d = 2(6 + 4F) + 3F + 3.
    #[getter]
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }

    /// Every state name, in state order (DESIGN.md §3).
    #[getter]
    fn state_names(&self) -> Vec<String> {
        self.inner.state_names()
    }

    /// Index of a state name.
    ///
    /// Raises:
    ///     UnknownNameError: The model has no such state.
    fn index(&self, name: &str) -> PyResult<usize> {
        self.layout().require(name).py_err()
    }

    /// Slice of the pose entries in the state vector.
    #[getter]
    fn pose_slice<'py>(&self, py: Python<'py>) -> Bound<'py, PySlice> {
        slice(py, self.layout().pose())
    }

    /// Slice of the pose-velocity entries.
    #[getter]
    fn velocity_slice<'py>(&self, py: Python<'py>) -> Bound<'py, PySlice> {
        slice(py, self.layout().velocity())
    }

    /// Slice of the shape entries (link lengths, then palm_w, palm_h, palm_d).
    #[getter]
    fn shape_slice<'py>(&self, py: Python<'py>) -> Bound<'py, PySlice> {
        slice(py, self.layout().shape())
    }

    /// The model's default constraints: Table 1 of the paper for two fingers, the
    /// five-finger default for five, flexion limits and palm bounds otherwise.
    fn default_constraints(&self) -> PyResult<PyConstraints> {
        Ok(PyConstraints { inner: self.inner.default_constraints().py_err()?, layout: Some(self.layout()) })
    }

    fn __repr__(&self) -> String {
        format!(
            "HandModel(name={:?}, fingers={}, state_dim={})",
            self.inner.name,
            self.inner.finger_count(),
            self.inner.state_dim()
        )
    }
}

/// Linear constraints `lower_k ≤ phi_kᵀ x ≤ upper_k` on the state (DESIGN.md §5).
///
/// `Constraints(phi, lower, upper)` builds a set from dense rows `phi` (K, d) and bounds
/// (K,), ±inf for an absent bound. Sets that know their model (from a preset, from TOML,
/// `Constraints.empty(model)`, or arrays whose width is a model's state dimension) also
/// accept constraints by state name (`add_bound`, `add_difference`, ...). A tracker keeps
/// its own copy: changing a set later does not change a tracker built from it.
#[pyclass(name = "Constraints", module = "handfit")]
#[derive(Debug, Clone)]
pub struct PyConstraints {
    pub(crate) inner: ConstraintSet,
    layout: Option<StateLayout>,
}

/// The layout whose dimension is `dim` (d = 15 + 11F), if any.
fn layout_for_dim(dim: usize) -> Option<StateLayout> {
    (dim > 15 && (dim - 15) % 11 == 0).then(|| StateLayout::new((dim - 15) / 11))
}

/// A lower bound with −inf meaning "none" (other values go to the core's checks).
fn lower_bound(v: Option<f64>) -> Option<f64> {
    v.filter(|v| *v != f64::NEG_INFINITY)
}

/// An upper bound with +inf meaning "none".
fn upper_bound(v: Option<f64>) -> Option<f64> {
    v.filter(|v| *v != f64::INFINITY)
}

impl PyConstraints {
    pub(crate) fn from_set(inner: ConstraintSet) -> Self {
        let layout = layout_for_dim(inner.dim());
        PyConstraints { inner, layout }
    }

    fn named(&self) -> PyResult<StateLayout> {
        self.layout.ok_or_else(|| {
            value_error(
                "NoStateNames",
                format!("constraints of dimension {} belong to no hand model, so state names cannot be used; give phi rows instead", self.inner.dim()),
            )
        })
    }

    /// Applies `change` to a copy and keeps it only if it succeeds and stays feasible.
    fn edit(&mut self, change: impl FnOnce(&mut ConstraintSet) -> handfit_core::error::Result<()>) -> PyResult<()> {
        let mut next = self.inner.clone();
        change(&mut next).py_err()?;
        next.check_feasible().py_err()?;
        self.inner = next;
        Ok(())
    }
}

#[pymethods]
impl PyConstraints {
    /// Builds a set from dense rows.
    ///
    /// Args:
    ///     phi: Forms, shape (K, d); zero coefficients are dropped.
    ///     lower: Lower bounds, shape (K,); -inf for none.
    ///     upper: Upper bounds, shape (K,); +inf for none.
    ///
    /// Raises:
    ///     HandfitValueError: Shapes disagree, a row has no bound or no non-zero
    ///         coefficient, a bound or coefficient is NaN, lower > upper, or the set is
    ///         recognisably infeasible.
    #[new]
    fn new(
        py: Python<'_>,
        phi: &Bound<'_, PyAny>,
        lower: &Bound<'_, PyAny>,
        upper: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let phi = matrix(phi, "phi")?;
        let (lower, upper) = (vector(lower, "lower")?, vector(upper, "upper")?);
        let set = py
            .detach(|| {
                let set = ConstraintSet::from_dense(&phi, lower.as_slice(), upper.as_slice())?;
                set.check_feasible()?;
                Ok(set)
            })
            .py_err()?;
        Ok(Self::from_set(set))
    }

    /// Same as `Constraints(phi, lower, upper)`.
    #[staticmethod]
    fn from_arrays(
        py: Python<'_>,
        phi: &Bound<'_, PyAny>,
        lower: &Bound<'_, PyAny>,
        upper: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        Self::new(py, phi, lower, upper)
    }

    /// An empty set for `model` (no constraint acts).
    #[staticmethod]
    fn empty(model: &PyHandModel) -> Self {
        let layout = model.layout();
        PyConstraints { inner: ConstraintSet::for_layout(&layout), layout: Some(layout) }
    }

    /// The paper's Table 1 for the two-finger model, plus broad palm bounds.
    #[staticmethod]
    fn paper_table1() -> PyResult<Self> {
        let layout = StateLayout::new(2);
        Ok(PyConstraints { inner: ConstraintSet::paper_table1(&layout).py_err()?, layout: Some(layout) })
    }

    /// Reads constraints by state name from a TOML file (angles in radians, or in
    /// degrees under keys ending in `_deg`).
    ///
    /// Args:
    ///     path: The file (str or os.PathLike).
    ///     model: The model whose state names the file uses.
    ///
    /// Raises:
    ///     HandfitIOError: The file cannot be read.
    ///     UnknownNameError: A name the model does not have.
    ///     HandfitValueError: The document cannot be parsed, or a constraint is malformed
    ///         or infeasible.
    #[staticmethod]
    fn from_toml(py: Python<'_>, path: std::path::PathBuf, model: &PyHandModel) -> PyResult<Self> {
        let layout = model.layout();
        let inner = py.detach(|| ConstraintSet::from_toml_file(&path, &layout)).py_err()?;
        Ok(PyConstraints { inner, layout: Some(layout) })
    }

    /// Parses constraints from TOML text (same format as `from_toml`).
    #[staticmethod]
    fn from_toml_str(text: &str, model: &PyHandModel) -> PyResult<Self> {
        let layout = model.layout();
        Ok(PyConstraints { inner: ConstraintSet::from_toml_str(text, &layout).py_err()?, layout: Some(layout) })
    }

    /// The set as TOML text, by state name (angles in radians).
    fn to_toml(&self) -> PyResult<String> {
        Ok(self.inner.to_toml_string(&self.named()?))
    }

    /// Dense form `(phi (K, d), lower (K,), upper (K,))`, ±inf for absent bounds.
    fn to_arrays<'py>(&self, py: Python<'py>) -> (Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>) {
        let (phi, lower, upper) = self.inner.to_dense();
        (mat_out(py, &phi).into_any(), vec_out(py, &lower).into_any(), vec_out(py, &upper).into_any())
    }

    /// Adds `lower ≤ x[name] ≤ upper` (None: no bound on that side).
    ///
    /// Raises:
    ///     UnknownNameError: No such state.
    ///     HandfitValueError: No bound, NaN, lower > upper, or the set becomes infeasible
    ///         (the set is then left unchanged).
    #[pyo3(signature = (name, lower=None, upper=None))]
    fn add_bound(&mut self, name: &str, lower: Option<f64>, upper: Option<f64>) -> PyResult<()> {
        let i = self.named()?.require(name).py_err()?;
        self.edit(|s| {
            s.push(Constraint {
                label: name.to_string(),
                terms: vec![(i, 1.0)],
                lower: lower_bound(lower),
                upper: upper_bound(upper),
            })
        })
    }

    /// Adds `lower ≤ x[a] − x[b] ≤ upper`.
    #[pyo3(signature = (a, b, lower=None, upper=None))]
    fn add_difference(&mut self, a: &str, b: &str, lower: Option<f64>, upper: Option<f64>) -> PyResult<()> {
        let layout = self.named()?;
        self.edit(|s| s.difference(&layout, a, b, lower_bound(lower), upper_bound(upper)))
    }

    /// Adds `|x[a] − x[b]| ≤ max`.
    fn add_abs_difference(&mut self, a: &str, b: &str, max: f64) -> PyResult<()> {
        let layout = self.named()?;
        self.edit(|s| s.abs_difference(&layout, a, b, max))
    }

    /// Adds a general form `lower ≤ Σ terms[name]·x[name] ≤ upper`.
    ///
    /// Args:
    ///     terms: Coefficients by state name, e.g. `{"r_0_1": 1.0, "r_0_2": 1.0}`.
    ///     lower: Lower bound or None.
    ///     upper: Upper bound or None.
    ///     label: Label used in messages and diagnostics (default: the terms).
    #[pyo3(signature = (terms, lower=None, upper=None, label=None))]
    fn add_linear(
        &mut self,
        terms: &Bound<'_, PyDict>,
        lower: Option<f64>,
        upper: Option<f64>,
        label: Option<String>,
    ) -> PyResult<()> {
        let layout = self.named()?;
        let mut parsed = Vec::with_capacity(terms.len());
        for (k, v) in terms.iter() {
            let name: String = k.extract()?;
            let coef: f64 = v.extract()?;
            parsed.push((layout.require(&name).py_err()?, coef, name));
        }
        let label =
            label.unwrap_or_else(|| parsed.iter().map(|(_, c, n)| format!("{c}*{n}")).collect::<Vec<_>>().join(" + "));
        let terms = parsed.into_iter().map(|(i, c, _)| (i, c)).collect();
        self.edit(|s| s.push(Constraint { label, terms, lower: lower_bound(lower), upper: upper_bound(upper) }))
    }

    /// Appends every constraint of `other` (same dimension).
    fn extend(&mut self, other: &PyConstraints) -> PyResult<()> {
        self.edit(|s| s.extend(&other.inner))
    }

    /// A quick sufficient infeasibility check (box of single-entry bounds, interval
    /// arithmetic for the other forms).
    ///
    /// Raises:
    ///     HandfitValueError: The set is provably infeasible.
    fn check_feasible(&self) -> PyResult<()> {
        self.inner.check_feasible().py_err()
    }

    /// Largest violation `max(l − φᵀx, φᵀx − u, 0)` at state `x`.
    ///
    /// Raises:
    ///     HandfitValueError: `x` has the wrong size or a NaN or infinite entry (kind
    ///         "NonFinite": a NaN form would otherwise read as no violation).
    fn max_violation(&self, x: &Bound<'_, PyAny>) -> PyResult<f64> {
        let x = vector(x, "x")?;
        if x.len() != self.inner.dim() {
            return Err(value_error(
                "DimensionMismatch",
                format!("x: expected size {}, got {}", self.inner.dim(), x.len()),
            ));
        }
        self.inner.max_violation(x.as_slice()).py_err()
    }

    /// State dimension d.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    /// Constraint labels in order.
    #[getter]
    fn labels(&self) -> Vec<String> {
        self.inner.iter().map(|c| c.label.to_string()).collect()
    }

    /// A copy of the set.
    fn copy(&self) -> Self {
        self.clone()
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __repr__(&self) -> String {
        format!("Constraints(len={}, dim={})", self.inner.len(), self.inner.dim())
    }
}
