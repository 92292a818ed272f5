//! Python bindings of handfit: the `handfit._handfit` extension module.
//!
//! Bindings only: every function validates and converts its arguments (any array-like
//! becomes float64; float64 arrays are read in place), calls `handfit-core` with the GIL
//! released, and converts the result back (one copy into a new numpy array). No
//! algorithm lives here. Errors of the core become the exception hierarchy of
//! `errors` (the `HandfitError` family); no Python input reaches a panic.
//!
//! Each area registers its names in `register`; the vision functions
//! (`load_silhouette`, `extract_features`, `render_silhouette`, `observe`, `track_pngs`)
//! in `vision::register`, top-level `handfit.` names through `python/handfit/__init__.py`.
#![deny(missing_docs)]
// Library code returns errors and logs through `log`; unit tests may unwrap and print.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout))]
#![forbid(unsafe_code)]

mod convert;
mod errors;
mod estimate;
mod model;
mod noise;
mod numerics;
mod observation;
mod sim;
mod tracker;
mod vision;

use pyo3::prelude::*;

/// handfit's native core: hand model, constraints, truncation, the constrained EKF
/// tracker, the synthetic-sequence simulator and the silhouette vision pipeline. Import
/// `handfit` instead.
#[pymodule]
fn _handfit(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // The size limits of the core and the vision crate, as they are (one place each).
    m.add("MAX_FINGERS", handfit_core::model::MAX_FINGERS)?;
    m.add("MAX_IMAGE_WIDTH", handfit_vision::MAX_WIDTH)?;
    m.add("MAX_IMAGE_HEIGHT", handfit_vision::MAX_HEIGHT)?;
    errors::register(m)?;
    m.add_class::<model::PyHandModel>()?;
    m.add_class::<model::PyConstraints>()?;
    m.add_class::<noise::PyObsNoise>()?;
    m.add_class::<noise::PyProcessNoise>()?;
    m.add_class::<tracker::PyTracker>()?;
    m.add_class::<tracker::PyFixedLagSmoother>()?;
    m.add_class::<estimate::PyEstimate>()?;
    m.add_class::<estimate::PyHypothesis>()?;
    m.add_class::<estimate::PyStepDiagnostics>()?;
    m.add_class::<estimate::PyActedConstraint>()?;
    observation::register(m)?;
    numerics::register(m)?;
    sim::register(m)?;
    vision::register(m)?;
    Ok(())
}
