//! `Estimate`, `Hypothesis`, `StepDiagnostics` and `ActedConstraint`: read-only views of
//! what a tracker step reports. Arrays are copied out on each attribute access.

use handfit_core::constraints::ConstraintSet;
use handfit_core::tracker::{Estimate, HypothesisEvent, HypothesisSummary, StepDiagnostics};
use handfit_core::truncation::ActedConstraint;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{mat_out, vec_out};
use crate::errors::CoreResultExt;

/// A constraint that cut the belief during a step.
#[pyclass(name = "ActedConstraint", module = "handfit", frozen, get_all)]
#[derive(Debug, Clone)]
pub struct PyActedConstraint {
    /// Index of the constraint in the tracker's set.
    index: usize,
    /// Its label.
    label: String,
    /// Normalised lower distance α (−inf if no lower bound).
    alpha: f64,
    /// Normalised upper distance β (+inf if no upper bound).
    beta: f64,
    /// Mean shift ν along φ, in standard deviations.
    nu: f64,
    /// Variance ratio v kept along φ (0 < v ≤ 1).
    variance_ratio: f64,
}

#[pymethods]
impl PyActedConstraint {
    fn __repr__(&self) -> String {
        format!(
            "ActedConstraint(index={}, label={:?}, alpha={:.4}, beta={:.4}, nu={:.4}, variance_ratio={:.4})",
            self.index, self.label, self.alpha, self.beta, self.nu, self.variance_ratio
        )
    }
}

fn acted_list(acted: &[ActedConstraint], set: &ConstraintSet) -> Vec<PyActedConstraint> {
    acted
        .iter()
        .map(|a| PyActedConstraint {
            index: a.index,
            label: if a.index < set.len() { set.get(a.index).label.to_string() } else { String::new() },
            alpha: a.alpha,
            beta: a.beta,
            nu: a.nu,
            variance_ratio: a.variance_ratio,
        })
        .collect()
}

/// Diagnostics of the latest step, for the reported (most probable) hypothesis.
#[pyclass(name = "StepDiagnostics", module = "handfit", frozen)]
#[derive(Debug, Clone)]
pub struct PyStepDiagnostics {
    inner: StepDiagnostics,
    acted: Vec<PyActedConstraint>,
    acted_after_update: Vec<PyActedConstraint>,
}

#[pymethods]
impl PyStepDiagnostics {
    /// Labels of the scalar entries used, in order (e.g. `"axis_0_2.alpha"`).
    #[getter]
    fn entries(&self) -> Vec<String> {
        self.inner.entries.iter().map(|e| e.label()).collect()
    }
    /// Innovations y − h(x̄) at the truncated prediction (angles wrapped), shape (k,).
    #[getter]
    fn innovation<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec_out(py, self.inner.innovation.as_slice()).into_any()
    }
    /// Innovation covariance S = H P̄ Hᵀ + R at the prediction, shape (k, k).
    #[getter]
    fn innovation_cov<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        mat_out(py, &self.inner.innovation_cov).into_any()
    }
    /// Normalised innovation squared (χ² with k degrees of freedom when consistent).
    #[getter]
    fn nis(&self) -> f64 {
        self.inner.nis
    }
    /// Log-likelihood of the innovations.
    #[getter]
    fn log_likelihood(&self) -> f64 {
        self.inner.log_likelihood
    }
    /// Constraints that cut the prediction.
    #[getter]
    fn acted(&self) -> Vec<PyActedConstraint> {
        self.acted.clone()
    }
    /// Constraints that cut after the update (survivor truncation).
    #[getter]
    fn acted_after_update(&self) -> Vec<PyActedConstraint> {
        self.acted_after_update.clone()
    }
    /// Hypothesis events of the step, as dicts with a `"kind"` key: `"created"`
    /// (parent, child, finger, joint), `"rejected"` (id, constraint), `"merged"` (kept,
    /// absorbed) or `"dropped"` (id).
    #[getter]
    fn events<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.inner
            .events
            .iter()
            .map(|e| {
                let d = PyDict::new(py);
                match *e {
                    HypothesisEvent::Created { parent, child, finger, joint } => {
                        d.set_item("kind", "created")?;
                        d.set_item("parent", parent)?;
                        d.set_item("child", child)?;
                        d.set_item("finger", finger)?;
                        d.set_item("joint", joint)?;
                    }
                    HypothesisEvent::Rejected { id, constraint } => {
                        d.set_item("kind", "rejected")?;
                        d.set_item("id", id)?;
                        d.set_item("constraint", constraint)?;
                    }
                    HypothesisEvent::Merged { kept, absorbed } => {
                        d.set_item("kind", "merged")?;
                        d.set_item("kept", kept)?;
                        d.set_item("absorbed", absorbed)?;
                    }
                    HypothesisEvent::Dropped { id } => {
                        d.set_item("kind", "dropped")?;
                        d.set_item("id", id)?;
                    }
                }
                Ok(d)
            })
            .collect()
    }
    /// Observation entries skipped because their projected segment had no length.
    #[getter]
    fn skipped_entries(&self) -> usize {
        self.inner.skipped_entries
    }
    /// Linearisations used by the update (1 for the plain EKF).
    #[getter]
    fn iterations(&self) -> usize {
        self.inner.iterations
    }
    fn __repr__(&self) -> String {
        format!(
            "StepDiagnostics(entries={}, nis={:.3}, log_likelihood={:.3}, acted={}, events={}, iterations={})",
            self.inner.entries.len(),
            self.inner.nis,
            self.inner.log_likelihood,
            self.acted.len(),
            self.inner.events.len(),
            self.inner.iterations
        )
    }
}

/// One hypothesis of the tracker's mixture.
#[pyclass(name = "Hypothesis", module = "handfit", frozen)]
#[derive(Debug, Clone)]
pub struct PyHypothesis {
    inner: HypothesisSummary,
}

#[pymethods]
impl PyHypothesis {
    /// Stable identifier (creation order).
    #[getter]
    fn id(&self) -> u64 {
        self.inner.id
    }
    /// Normalised weight (the weights of all hypotheses sum to 1).
    #[getter]
    fn weight(&self) -> f64 {
        self.inner.weight
    }
    /// Mean state, shape (d,).
    #[getter]
    fn mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec_out(py, self.inner.mean.as_slice()).into_any()
    }
    /// Covariance, shape (d, d).
    #[getter]
    fn cov<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        mat_out(py, &self.inner.cov).into_any()
    }
    fn __repr__(&self) -> String {
        format!("Hypothesis(id={}, weight={:.4})", self.inner.id, self.inner.weight)
    }
}

/// The tracker's estimate after a step: the most probable hypothesis (mean, covariance,
/// scale and scale-free lengths), all hypotheses and the step's diagnostics.
///
/// `estimate["r_0_3"]` is the mean of one state entry (UnknownNameError, a KeyError, for
/// a name the model does not have); `estimate.std_of("r_0_3")` its std.
#[pyclass(name = "Estimate", module = "handfit", frozen)]
#[derive(Debug, Clone)]
pub struct PyEstimate {
    inner: Estimate,
    acted: Vec<PyActedConstraint>,
    acted_after_update: Vec<PyActedConstraint>,
}

impl PyEstimate {
    /// Wraps a core estimate; `set` gives the labels of the constraints that acted.
    pub(crate) fn new(inner: Estimate, set: &ConstraintSet) -> Self {
        let acted = acted_list(&inner.diagnostics.acted, set);
        let acted_after_update = acted_list(&inner.diagnostics.acted_after_update, set);
        PyEstimate { inner, acted, acted_after_update }
    }

    fn index(&self, name: &str) -> PyResult<usize> {
        self.inner.layout.require(name).py_err()
    }
}

#[pymethods]
impl PyEstimate {
    /// Frame counter (number of steps taken).
    #[getter]
    fn frame(&self) -> usize {
        self.inner.frame
    }
    /// Mean state, shape (d,).
    #[getter]
    fn mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec_out(py, self.inner.mean.as_slice()).into_any()
    }
    /// Covariance, shape (d, d).
    #[getter]
    fn cov<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        mat_out(py, &self.inner.cov).into_any()
    }
    /// Standard deviations sqrt(diag(cov)), shape (d,).
    #[getter]
    fn std<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec_out(py, self.inner.std().as_slice()).into_any()
    }
    /// State names in order.
    #[getter]
    fn state_names(&self) -> Vec<String> {
        self.inner.layout.names()
    }
    /// Weak-perspective scale s = |q|².
    #[getter]
    fn scale(&self) -> f64 {
        self.inner.scale
    }
    /// Std of the scale (first-order).
    #[getter]
    fn scale_std(&self) -> f64 {
        self.inner.scale_std
    }
    /// Scale-free lengths s·r (px as seen) for every shape entry: dict name → (value, std).
    #[getter]
    fn scale_free<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for s in &self.inner.scale_free {
            d.set_item(&s.name, (s.value, s.std))?;
        }
        Ok(d)
    }
    /// All hypotheses, most probable first.
    #[getter]
    fn hypotheses(&self) -> Vec<PyHypothesis> {
        self.inner.hypotheses.iter().map(|h| PyHypothesis { inner: h.clone() }).collect()
    }
    /// True when more than one hypothesis carries weight: `mean`, `cov` and `std` are then
    /// the most probable component's band of a mixture, and `mixture_mean`, `mixture_cov`
    /// and `mixture_angles` the whole mixture's.
    #[getter]
    fn mixture(&self) -> bool {
        self.inner.is_mixture()
    }
    /// Mean of the mixture of all hypotheses, Σ wᵢ mᵢ, shape (d,); `mean` when `mixture` is
    /// false.
    #[getter]
    fn mixture_mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        vec_out(py, self.inner.mixture().mean.as_slice()).into_any()
    }
    /// Covariance of the mixture of all hypotheses, Σ wᵢ (Pᵢ + (mᵢ − μ)(mᵢ − μ)ᵀ), shape
    /// (d, d); `cov` when `mixture` is false.
    #[getter]
    fn mixture_cov<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        mat_out(py, &self.inner.mixture().cov).into_any()
    }
    /// Every joint angle's band from the mixture's moments: dict name → (mean, std), rad,
    /// in state order (the record's `mixture_angles`).
    #[getter]
    fn mixture_angles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for b in self.inner.mixture_angles() {
            d.set_item(&b.name, (b.mean, b.std))?;
        }
        Ok(d)
    }
    /// Diagnostics of the step.
    #[getter]
    fn diagnostics(&self) -> PyStepDiagnostics {
        PyStepDiagnostics {
            inner: self.inner.diagnostics.clone(),
            acted: self.acted.clone(),
            acted_after_update: self.acted_after_update.clone(),
        }
    }
    /// Std of one state entry.
    ///
    /// Raises:
    ///     UnknownNameError: The model has no such state.
    fn std_of(&self, name: &str) -> PyResult<f64> {
        let i = self.index(name)?;
        Ok(self.inner.cov[(i, i)].max(0.0).sqrt())
    }
    fn __getitem__(&self, name: &str) -> PyResult<f64> {
        Ok(self.inner.mean[self.index(name)?])
    }
    fn __contains__(&self, name: &str) -> bool {
        self.inner.layout.index_of(name).is_some()
    }
    fn __repr__(&self) -> String {
        format!(
            "Estimate(frame={}, hypotheses={}, mixture={}, scale={:.4})",
            self.inner.frame,
            self.inner.hypotheses.len(),
            if self.inner.is_mixture() { "True" } else { "False" },
            self.inner.scale
        )
    }
}
