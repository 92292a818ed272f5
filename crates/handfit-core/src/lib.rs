//! # handfit-core
//!
//! The numerical heart of handfit: the articulated hand model of Shimada, Shirai, Kuno and
//! Miura ("Precise Gesture Estimation with Automatic Shape Adjustment to Individual User"),
//! its weak-perspective observation model with an analytic Jacobian, linear constraint
//! knowledge, exact truncated-normal moments, distribution truncation and the constrained
//! multiple-hypothesis EKF that estimates pose *and* shape from a monocular sequence.
//! Conventions (frames, state names and order, the observation record) are those of the
//! project's `DESIGN.md`.
//!
//! | module | what |
//! |---|---|
//! | [`model`], [`layout`] | fingers, presets, state names and indices |
//! | [`geometry`], [`measurement`] | kinematics, projection, h(x) and ∂h/∂x |
//! | [`observation`] | the observation record (every entry optional) |
//! | [`mirror`] | the two-finger model's mirror relabelling |
//! | [`constraints`] | `l ≤ φᵀx ≤ u`, Table 1, TOML |
//! | [`truncnorm`], [`truncation`] | exact moments, rank-one sequential truncation |
//! | [`tracker`] | predict → truncate → update, hypotheses, estimates |
//! | [`sim`] | seeded synthetic sequences |
//!
//! ```
//! use handfit_core::constraints::ConstraintSet;
//! use handfit_core::measurement::project;
//! use handfit_core::model::HandModel;
//! use handfit_core::gaussian::Gaussian;
//! use handfit_core::truncation::{truncate_gaussian, Truncated, DEFAULT_SKIP};
//! use nalgebra::{DMatrix, DVector};
//!
//! let model = HandModel::two_finger();
//! let l = model.layout();
//! let mut x = DVector::zeros(l.dim());
//! x[l.q(0)] = 1.0; // identity rotation, scale 1
//! x[l.tx()] = 40.0;
//! x[l.ty()] = 120.0;
//! for f in 0..2 {
//!     x[l.r(f, 1)] = 60.0;
//!     x[l.r(f, 2)] = 40.0;
//!     x[l.r(f, 3)] = 35.0;
//! }
//! x[l.palm_w()] = 80.0;
//! x[l.palm_h()] = 90.0;
//! x[l.palm_d()] = 20.0;
//! // Straight fingers at identity: the fingertip of finger 0 is 90 + 135 px right of the wrist.
//! let obs = project(&model, x.as_slice()).unwrap();
//! let tip = obs.joints[0][3].unwrap();
//! assert!((tip.u - 265.0).abs() < 1e-9 && (tip.v - 120.0).abs() < 1e-9);
//!
//! // A rough belief about r_0_3 cut by Table 1 (25 ≤ r_0_3 ≤ 50, ...).
//! let cons = ConstraintSet::paper_table1(&l).unwrap();
//! let mut cov = DMatrix::identity(l.dim(), l.dim());
//! cov[(l.r(0, 3), l.r(0, 3))] = 15.0f64.powi(2);
//! x[l.r(0, 3)] = 48.0;
//! let Truncated { gaussian: Gaussian { mean: m, cov: c }, acted } = truncate_gaussian(&x, &cov, &cons, DEFAULT_SKIP).unwrap();
//! assert!(!acted.is_empty());
//! assert!(m[l.r(0, 3)] < 48.0 && c[(l.r(0, 3), l.r(0, 3))] < 15.0f64.powi(2));
//! ```
#![forbid(unsafe_code)]
#![deny(missing_docs)]
// Library code returns errors and logs through `log`; unit tests may unwrap and print.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout))]

pub mod constraints;
pub mod error;
pub mod gaussian;
pub mod geometry;
pub mod layout;
mod linalg;
pub mod measurement;
pub mod mirror;
pub mod model;
pub mod observation;
pub mod prior;
pub mod sim;
pub mod stats;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod tracker;
pub mod truncation;
pub mod truncnorm;
mod util;

pub use error::{CoreError, Result};
