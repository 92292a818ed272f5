//! # handfit
//!
//! Hand pose and shape from monocular silhouettes, after Shimada, Shirai, Kuno and Miura
//! ("Precise Gesture Estimation with Automatic Shape Adjustment to Individual User"): a
//! constrained EKF with distribution truncation, multiple hypotheses and exact
//! truncated-normal moments. This facade re-exports the member crates:
//! [`core`] (model, constraints, truncation, tracker, simulator) and [`vision`]
//! (PNG silhouettes to features and observation records).
//!
//! ```
//! use handfit::core::constraints::ConstraintSet;
//! use handfit::core::gaussian::Gaussian;
//! use handfit::core::model::HandModel;
//! use handfit::core::prior::RoughPrior;
//! use handfit::core::sim::{paper_hand_shape, SimConfig, Simulator};
//! use handfit::core::tracker::{Tracker, TrackerConfig};
//!
//! let model = HandModel::two_finger();
//! let cons = ConstraintSet::paper_table1(&model.layout()).unwrap();
//! let shape = paper_hand_shape(35.0).expect("a finite r_0_3");
//! let mut sim = Simulator::new(&model, &cons, &shape, SimConfig::default()).unwrap();
//! let first = sim.truth_at(0);
//! // Rough prior: the centre of each Table 1 range, std = range / 4; pose from frame 0.
//! let Gaussian { mean, cov } = RoughPrior::default().build(&model, &cons, first.as_slice(), &shape).unwrap();
//! let config = TrackerConfig { fixed_scale: Some(1.0), ..TrackerConfig::default() };
//! let mut tracker = Tracker::new(model, cons, mean, cov, config).unwrap();
//! let mut last = None;
//! for frame in sim.take(40) {
//!     last = Some(tracker.step(&frame.observation).unwrap());
//! }
//! let est = last.unwrap();
//! let r03 = est.get("r_0_3").unwrap();
//! let sd = est.std_of("r_0_3").unwrap();
//! println!("r_0_3 = {r03:.2} ± {:.2} px (2σ, truth 35)", 2.0 * sd);
//! assert!((r03 - 35.0).abs() < 3.0 && sd < 2.0, "r_0_3 = {r03} ± {sd}");
//! ```
#![forbid(unsafe_code)]
#![deny(missing_docs)]
// Library code returns errors and logs through `log`; unit tests may unwrap and print.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout))]

pub use handfit_core as core;
pub use handfit_vision as vision;
