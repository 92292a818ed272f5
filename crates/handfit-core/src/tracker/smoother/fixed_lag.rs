//! [`FixedLagSmoother`](super::FixedLagSmoother): a [`Tracker`](crate::tracker::Tracker) and a [`SmoothingWindow`] fed with its steps.

use nalgebra::{DMatrix, DVector};

use super::config::SmootherConfig;
use super::window::SmoothingWindow;
use crate::constraints::ConstraintSet;
use crate::error::Result;
use crate::model::HandModel;
use crate::observation::Observation;
use crate::tracker::estimate::Estimate;
use crate::tracker::{Tracker, TrackerConfig};

/// A fixed-lag smoother wrapping a [`Tracker`](crate::tracker::Tracker) (see the [module docs](super)): the filter and
/// a [`SmoothingWindow`] fed with its steps.
#[derive(Debug, Clone)]
pub struct FixedLagSmoother {
    pub(super) tracker: Tracker,
    pub(super) window: SmoothingWindow,
    pub(super) estimate: Option<Estimate>,
}

impl FixedLagSmoother {
    /// A smoother around the filter [`Tracker::new`] builds from the same arguments. The
    /// initial Gaussian `(mean, cov)` is the belief on the state at the first frame that
    /// [`step`](Self::step) is given, as for the filter (that first step updates without
    /// predicting, as [`Tracker::update`]); it is the first window's prior as given, before
    /// any constraint cut.
    ///
    /// # Errors
    /// Those of [`Tracker::new`] and [`SmoothingWindow::new`].
    pub fn new(
        model: HandModel,
        constraints: ConstraintSet,
        mean: DVector<f64>,
        cov: DMatrix<f64>,
        tracker_config: TrackerConfig,
        config: SmootherConfig,
    ) -> Result<Self> {
        let mut window = SmoothingWindow::new(model.clone(), &tracker_config, config, &mean, &cov)?;
        if config.constrained {
            window.keep_constraints(&constraints, &cov);
        }
        let tracker = Tracker::new(model, constraints, mean, cov, tracker_config)?;
        Ok(FixedLagSmoother { tracker, window, estimate: None })
    }

    /// The wrapped filter (its estimate is the window's starting trajectory).
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// The settings.
    pub fn config(&self) -> &SmootherConfig {
        self.window.config()
    }

    /// Frames in the current window.
    pub fn window_len(&self) -> usize {
        self.window.len()
    }

    /// Gauss–Newton iterations of the latest window.
    pub fn last_iterations(&self) -> usize {
        self.window.last_iterations()
    }

    /// Final cost of the latest window.
    pub fn last_cost(&self) -> f64 {
        self.window.last_cost()
    }

    /// The latest estimate, if a frame has been processed.
    pub fn estimate(&self) -> Option<&Estimate> {
        self.estimate.as_ref()
    }

    /// Frames at which the window could not be solved and restarted at the filter's belief.
    pub fn restarts(&self) -> usize {
        self.window.restarts()
    }

    /// Takes one frame: the filter steps (the first frame: updates only), the window
    /// gains the frame and is solved, and, when full, its first frame is marginalised.
    /// Returns the belief on the latest frame: the window MAP and its Laplace covariance,
    /// a single hypothesis, and the filter step's diagnostics. If the window cannot be
    /// solved (a Gauss–Newton system that is not positive definite), it restarts at the
    /// filter's belief ([`SmoothingWindow::restart_at`]; counted by
    /// [`restarts`](Self::restarts)) and that belief is returned.
    ///
    /// # Errors
    /// The tracker's errors for a bad observation (nothing changes) or a numerical
    /// breakdown of the filter.
    pub fn step(&mut self, obs: &Observation) -> Result<Estimate> {
        if self.window.is_empty() && self.estimate.is_none() {
            self.tracker.update(obs)?;
        } else {
            self.tracker.advance(obs)?;
        }
        let estimate = self.window.step(obs, &self.tracker.estimate())?;
        self.estimate = Some(estimate.clone());
        Ok(estimate)
    }
}
