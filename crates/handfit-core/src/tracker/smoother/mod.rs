//! Fixed-lag smoothing on top of the filter: the consistent estimator of the shape.
//!
//! The filter's linearisation of each past frame is frozen at that frame's estimate. Where
//! one view barely constrains a direction (the scale, an abduction pointing at the camera,
//! a length seen end-on) those frozen linearisations add information the data do not hold,
//! and the filter's shape block ends over-confident (mean NEES 12.7 for 9 dimensions over
//! the 20 sequences of `tests/integration/consistency.rs`). The same problem solved in batch,
//! every frame linearised at one estimate, is consistent. [`FixedLagSmoother`] does that
//! over a sliding window of the last `lag` frames:
//!
//! - the variables are the window's first state and the white accelerations of the
//!   constant-velocity model between its frames (DESIGN.md §3), so the motion model holds
//!   exactly and the window's states are linear in the variables;
//! - the cost is the prior on the first state, the accelerations' prior (the quaternion's
//!   relative to the scale, [`SmootherConfig::scale_invariant_motion`]) and every frame's
//!   observation entries (their noise from the tracker's [`ObsNoise`](super::ObsNoise) or the
//!   entry's own std), with any residuals the frame came with
//!   ([`SmoothingWindow::push_with`]: the vision crate's silhouette outline, kept with its
//!   frame and re-linearised like the record), under the filter's robust loss (Huber beyond
//!   [`TrackerConfig::robust_threshold`](super::TrackerConfig::robust_threshold) normalised
//!   units: a line whose direction flips while its segment is seen end-on otherwise puts
//!   hundreds of σ into its offset ρ and takes the whole window with it), minimised by
//!   Gauss–Newton (iteratively reweighted) with a step-halving line search, every frame
//!   relinearised at each iterate; the reported belief on the latest frame is the window
//!   MAP's state there and its Laplace covariance (with the robust weights), moved along the
//!   scale orbit to the marginal mode (`SmoothingWindow::orbit_mode`: the joint MAP misses
//!   the orbit's volume factor);
//! - when the window is full, its first frame is marginalised: the factors on
//!   (first state, first acceleration) — prior, that frame's observation, the acceleration's
//!   prior — linearised at the window MAP give a Gaussian, pushed through the motion model
//!   onto the next frame's state, which becomes the next window's prior;
//! - every window's Gauss–Newton starts from the wrapped [`Tracker`](super::Tracker)'s trajectory (its
//!   estimate at the window's first frame with its latest shape, and its velocity changes as
//!   accelerations). The filter keeps the constraints and the depth-mirrored hypotheses, so
//!   it picks the branch of each depth ambiguity; the window refines within that branch.
//!   (Warm-starting each window from the previous window's solution instead let a flexion
//!   follow its depth-mirrored branch past its joint limit in 7 of the 20 sequences.)
//!
//! The window MAP keeps the tracker's constraints at every frame of the window by an exterior
//! penalty ([`SmootherConfig::constrained`], default on), and the reported covariance is the
//! information of the data and priors alone, so a band does not collapse onto a bound the MAP
//! rests on (it is the conservative side: a truncated posterior would be narrower). The
//! marginalised frame's factor leaves the penalties out, and the orbit move after the MAP
//! ignores them, so a reported mean may lie slightly outside a bound. The shape is constant
//! within the window; the filter's shape random walk (and its floor) enters once per
//! marginalised frame, so over a long run the shape gets the filter's variance per frame.
//!
//! With a fixed scale ([`TrackerConfig::fixed_scale`](super::TrackerConfig::fixed_scale)) every
//! frame's entries see its quaternion projected onto `|q|² = s₀` (`√s₀ q/|q|`, rows chained
//! through the projection's Jacobian), so they carry no information along its radial
//! direction; the reported belief and the marginalised prior are projected as the filter's
//! are (`tracker/fixed_scale.rs`), and there is no orbit to move along. The earlier form,
//! two tight pseudo-observations `|q|² = s₀` and `q·q̇ = 0` at every frame
//! ([`SmootherConfig::fixed_scale_pins`]), pinned rotation directions of the latest frame
//! through the pins of the earlier ones under the motion model, which is linear in q.
//!
//! Each frame's finger entries are inflated by their curvature over ±1σ of the filter's
//! belief at that frame along each finger's joint angles, wherever the window linearises them
//! ([`SmootherConfig::curvature_inflation`], default on): a segment that the window's
//! estimate sees nearly end-on gives its line angle an information of 1/(projected length)²
//! that holds only within a fraction of a pixel. Measured on the depth-ambiguity sequences of
//! `examples/depth_ambiguity/` in `docs/findings/honest-bands.md`.
//!
//! Measured with the defaults over those 20 sequences: shape mean NEES 8.82, inside the 95 %
//! interval 7.24–10.95 (the filter: 12.65); details in `docs/findings/consistency.md`.
//! A window whose Gauss–Newton system is not positive definite restarts at the filter's
//! belief ([`SmoothingWindow::restart_at`]) instead of failing.
//!
//! Cost: a dense Gauss–Newton system of `d + m (lag − 1)` variables (two fingers, lag 10:
//! 244) per iteration, so milliseconds per frame where the filter takes microseconds; the
//! per-frame work allocates. Use the filter for speed and this for honest uncertainty.

mod config;
mod factors;
mod fixed_lag;
mod orbit;
mod solve;
mod window;

pub use config::SmootherConfig;
pub use fixed_lag::FixedLagSmoother;
pub use window::SmoothingWindow;

#[cfg(test)]
mod tests;
