//! The smoothing window: its state, the frames it holds, and its public face (push a frame,
//! restart, reset, what the last solve did).

use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector};

use super::config::SmootherConfig;
use super::factors::{state_columns, Limit, LIMIT_STD};
use super::solve::information;
use crate::constraints::ConstraintSet;
use crate::error::{CoreError, Result};
use crate::gaussian::Gaussian;
use crate::measurement::{linearize_into, ScalarEntry, SharedResiduals};
use crate::model::HandModel;
use crate::observation::Observation;
use crate::tracker::estimate::{scale_quantities, Estimate, HypothesisSummary};
use crate::tracker::{ObsNoise, TrackerConfig};

/// Per frame of the window: what was observed (the record and any residuals beside it) and
/// the filter's mean after it.
#[derive(Clone)]
pub(super) struct Frame {
    pub(super) observation: Observation,
    pub(super) extra: Option<SharedResiduals>,
    pub(super) filter_mean: DVector<f64>,
    /// The filter's covariance after the frame, kept for
    /// [`SmootherConfig::curvature_inflation`] (`None` without it, or when not given).
    pub(super) filter_cov: Option<DMatrix<f64>>,
}

impl std::fmt::Debug for Frame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Frame")
            .field("observation", &self.observation)
            .field("extra", &self.extra.as_ref().map(|_| "residuals"))
            .field("filter_mean", &self.filter_mean)
            .field("filter_cov", &self.filter_cov)
            .finish()
    }
}

impl Frame {
    /// The frame's entries linearised at `x` into `out` (cleared first): the record's, then
    /// the residuals'. `false` if the record cannot be linearised there (nothing to add); a
    /// failure of the residuals leaves the record's entries alone.
    pub(super) fn linearise(&self, model: &HandModel, x: &[f64], out: &mut Vec<ScalarEntry>) -> bool {
        if linearize_into(model, x, &self.observation, out).is_err() {
            return false;
        }
        if let Some(extra) = &self.extra {
            let n = out.len();
            if extra.linearise_append(model, x, out).is_err() {
                out.truncate(n);
            }
        }
        true
    }

    /// Inflates the record's finger entries in `entries` (linearised at `x`) by their
    /// curvature over ±1σ of the filter's covariance at the frame, along each finger's joint
    /// angles (the filter's [`CurvatureInflation::Fingers`](crate::tracker::CurvatureInflation::Fingers),
    /// `tracker/curvature.rs`); unchanged without a covariance.
    pub(super) fn inflate(&self, model: &HandModel, noise: &ObsNoise, x: &DVector<f64>, entries: &mut [ScalarEntry]) {
        if let Some(cov) = &self.filter_cov {
            crate::tracker::curvature::inflate_finger_blocks(model, noise, x, cov, entries, false);
        }
    }
}

/// The smoothing window on its own: the last `lag` frames' observations and the filter's
/// means after them, solved jointly ([module docs](super)). [`FixedLagSmoother`](super::FixedLagSmoother) pairs it with
/// its own [`Tracker`](crate::tracker::Tracker); a caller that runs the filter's steps itself (the vision pipeline,
/// which predicts, searches and updates in between) feeds it with [`push`](Self::push).
#[derive(Debug, Clone)]
pub struct SmoothingWindow {
    pub(super) model: HandModel,
    pub(super) obs_noise: ObsNoise,
    pub(super) robust_threshold: Option<f64>,
    pub(super) config: SmootherConfig,
    /// The tracker's fixed scale `s₀`, held in every window frame (`None`: free).
    pub(super) fixed_scale: Option<f64>,
    /// The tracker's skip distance of a constraint cut.
    pub(super) skip: f64,
    /// Constraints the window MAP keeps (exterior penalty): terms, lower, upper, std.
    pub(super) limits: Vec<Limit>,
    /// The kept constraints, to cut the reported belief with (with `skip`;
    /// [`SmootherConfig::truncate_reported`]).
    pub(super) cut: Option<ConstraintSet>,
    /// Whether `evaluate` adds the limits' penalties (the solve's iterations) or not (the
    /// information the covariance is read from).
    pub(super) penalize: bool,
    /// Acceleration std per pose coordinate.
    pub(super) accel_std: Vec<f64>,
    /// Shape variance added per marginalised frame (px²): the filter's random walk and floor.
    pub(super) shape_var: f64,
    /// Belief on the window's first state: mean and information (inverse covariance).
    pub(super) prior_mean: DVector<f64>,
    pub(super) prior_info: DMatrix<f64>,
    pub(super) frames: VecDeque<Frame>,
    /// The latest window's variables, its Gauss–Newton matrix there (the information of the
    /// variables), its Gauss–Newton iterations and final cost.
    pub(super) theta: DVector<f64>,
    pub(super) information: DMatrix<f64>,
    pub(super) iterations: usize,
    pub(super) cost: f64,
    pub(super) entries: Vec<ScalarEntry>,
    /// Per-frame scratch of `evaluate`: information and gradient in state space, and the
    /// states the frame's entries touch.
    pub(super) hk: DMatrix<f64>,
    pub(super) gk: DVector<f64>,
    pub(super) used: Vec<usize>,
    pub(super) restarts: usize,
}

impl SmoothingWindow {
    /// An empty window for `model` with the noises and robust threshold of `tracker_config`
    /// and the prior `(mean, cov)` on the first frame it will be given.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] for a lag or an iteration count of 0, a fixed scale
    /// that is not positive and finite, or a pose acceleration std that is not;
    /// the errors of [`validate_gaussian`](crate::tracker::validate_gaussian) for a bad prior.
    pub fn new(
        model: HandModel,
        tracker_config: &TrackerConfig,
        config: SmootherConfig,
        mean: &DVector<f64>,
        cov: &DMatrix<f64>,
    ) -> Result<Self> {
        for (name, v) in [("smoother.lag", config.lag), ("smoother.max_iterations", config.max_iterations)] {
            if v == 0 {
                return Err(CoreError::InvalidParameter {
                    name: name.into(),
                    reason: "must be at least 1".into(),
                    value: 0.0,
                });
            }
        }
        if let Some(s0) = tracker_config.fixed_scale.filter(|s0| !(s0.is_finite() && *s0 > 0.0)) {
            return Err(CoreError::InvalidParameter {
                name: "fixed_scale".into(),
                reason: "a fixed scale must be positive and finite".into(),
                value: s0,
            });
        }
        let layout = model.layout();
        let accel_std: Vec<f64> = layout.pose().map(|i| tracker_config.process_noise.pose_std(&layout, i)).collect();
        if let Some((i, &v)) = accel_std.iter().enumerate().find(|(_, v)| !(v.is_finite() && **v > 0.0)) {
            return Err(CoreError::InvalidParameter {
                name: format!("process_noise (acceleration std of {})", layout.name(i).unwrap_or_default()),
                reason: "the smoother needs a positive, finite acceleration std for every pose entry".into(),
                value: v,
            });
        }
        let mut w = SmoothingWindow {
            model,
            obs_noise: tracker_config.obs_noise,
            robust_threshold: tracker_config.robust_threshold,
            config,
            fixed_scale: tracker_config.fixed_scale,
            skip: tracker_config.skip,
            limits: Vec::new(),
            cut: None,
            penalize: false,
            accel_std,
            shape_var: tracker_config.process_noise.shape.powi(2) + tracker_config.process_noise.shape_floor,
            prior_mean: DVector::zeros(0),
            prior_info: DMatrix::zeros(0, 0),
            frames: VecDeque::new(),
            theta: DVector::zeros(0),
            information: DMatrix::zeros(0, 0),
            iterations: 0,
            cost: 0.0,
            entries: Vec::new(),
            hk: DMatrix::zeros(0, 0),
            gk: DVector::zeros(0),
            used: Vec::new(),
            restarts: 0,
        };
        w.reset(mean, cov)?;
        Ok(w)
    }

    /// Keeps `constraints` in every window MAP, each frame's state, by an exterior quadratic
    /// penalty with std 1e-3 × the constraint form's std under `cov` (the initial
    /// covariance); the reported covariance is read from the information without them, and
    /// the marginalised frame's factor leaves them out. [`new`](Self::new) keeps none;
    /// [`FixedLagSmoother`](super::FixedLagSmoother) and the vision pipeline call this with
    /// [`SmootherConfig::constrained`].
    pub fn keep_constraints(&mut self, constraints: &ConstraintSet, cov: &DMatrix<f64>) {
        if self.config.truncate_reported {
            self.cut = Some(constraints.clone());
        }
        self.limits = constraints
            .iter()
            .map(|c| {
                let terms: Vec<(usize, f64)> = c.terms().collect();
                let var: f64 = terms.iter().map(|&(i, a)| a * a * cov[(i, i)]).sum();
                Limit { terms, lower: c.lower, upper: c.upper, std: LIMIT_STD * var.sqrt().max(1e-12) }
            })
            .collect();
    }

    /// Empties the window; `(mean, cov)` becomes the prior on the next frame pushed (as after
    /// a tracker's [`reset`](crate::tracker::Tracker::reset)).
    ///
    /// # Errors
    /// Those of [`validate_gaussian`](crate::tracker::validate_gaussian); the window is unchanged.
    pub fn reset(&mut self, mean: &DVector<f64>, cov: &DMatrix<f64>) -> Result<()> {
        let cov = crate::tracker::validate_gaussian(&self.model.layout(), mean, cov)?;
        self.prior_info = information(cov, "initial covariance")?;
        self.prior_mean = mean.clone();
        self.frames.clear();
        Ok(())
    }

    /// Restarts the window at a frame already taken into `(mean, cov)` (the filter's belief
    /// after it): the window becomes that one frame, without an observation, with `(mean,
    /// cov)` as its prior, and `(mean, cov)` is the belief returned. For a frame whose window
    /// cannot be solved ([`push`](Self::push) failed): tracking goes on from the filter.
    ///
    /// # Errors
    /// Those of [`validate_gaussian`](crate::tracker::validate_gaussian).
    pub fn restart_at(&mut self, mean: &DVector<f64>, cov: &DMatrix<f64>) -> Result<Gaussian> {
        self.reset(mean, cov)?;
        self.restarts += 1;
        // The window is now that frame alone; its belief is the given one (reported as given,
        // without the orbit's volume factor of a one-frame window).
        self.push_shared(&Observation::empty(), None, mean, None)?;
        Ok(Gaussian::new(mean.clone(), crate::tracker::validate_gaussian(&self.model.layout(), mean, cov)?))
    }

    /// [`push`](Self::push) of a frame after the filter's step whose estimate is `filter`, as
    /// an [`Estimate`] of that frame (one hypothesis, the filter step's diagnostics); where
    /// the window cannot be solved it [restarts](Self::restart_at) at the filter's belief and
    /// reports that.
    ///
    /// # Errors
    /// Those of [`push`](Self::push) other than a numerical breakdown.
    pub fn step(&mut self, obs: &Observation, filter: &Estimate) -> Result<Estimate> {
        self.step_shared(obs, None, filter)
    }

    /// [`step`](Self::step) with residuals beside the record (as the filter's
    /// [`Tracker::update_with`](crate::tracker::Tracker::update_with) took them): the window
    /// keeps them with the frame and re-linearises them with its record at every iterate.
    ///
    /// # Errors
    /// As [`step`](Self::step).
    pub fn step_with(&mut self, obs: &Observation, extra: SharedResiduals, filter: &Estimate) -> Result<Estimate> {
        self.step_shared(obs, Some(extra), filter)
    }

    fn step_shared(
        &mut self,
        obs: &Observation,
        extra: Option<SharedResiduals>,
        filter: &Estimate,
    ) -> Result<Estimate> {
        let belief = match self.push_shared(obs, extra, &filter.mean, Some(&filter.cov)) {
            Ok(belief) => belief,
            Err(CoreError::Numerical { .. }) => self.restart_at(&filter.mean, &filter.cov)?,
            Err(e) => return Err(e),
        };
        Ok(smoothed_estimate(filter, belief.mean, belief.cov))
    }

    /// Windows restarted by [`restart_at`](Self::restart_at) so far.
    pub fn restarts(&self) -> usize {
        self.restarts
    }

    /// The settings.
    pub fn config(&self) -> &SmootherConfig {
        &self.config
    }

    /// Frames in the window.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether the window holds no frame.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Gauss–Newton iterations of the latest solve.
    pub fn last_iterations(&self) -> usize {
        self.iterations
    }

    /// Final cost of the latest solve (sum of the entries' robust losses and the priors'
    /// squared normalised residuals).
    pub fn last_cost(&self) -> f64 {
        self.cost
    }

    /// Adds a frame — what was observed (an empty observation for a frame without one) and
    /// the filter's mean after it, which starts the Gauss–Newton — solves the window, and,
    /// when full, marginalises its first frame. Returns the latest frame's MAP state (mean) and
    /// Laplace covariance.
    ///
    /// # Errors
    /// [`CoreError::DimensionMismatch`] / the observation's validation errors (nothing
    /// changes); [`CoreError::Numerical`] if a Gauss–Newton system is not positive definite
    /// (the frame stays in the window).
    pub fn push(&mut self, obs: &Observation, filter_mean: &DVector<f64>) -> Result<Gaussian> {
        self.push_shared(obs, None, filter_mean, None)
    }

    /// [`push`](Self::push) with residuals beside the record, kept with the frame (see
    /// [`step_with`](Self::step_with)).
    ///
    /// # Errors
    /// As [`push`](Self::push).
    pub fn push_with(
        &mut self,
        obs: &Observation,
        extra: SharedResiduals,
        filter_mean: &DVector<f64>,
    ) -> Result<Gaussian> {
        self.push_shared(obs, Some(extra), filter_mean, None)
    }

    fn push_shared(
        &mut self,
        obs: &Observation,
        extra: Option<SharedResiduals>,
        filter_mean: &DVector<f64>,
        filter_cov: Option<&DMatrix<f64>>,
    ) -> Result<Gaussian> {
        let d = self.model.layout().dim();
        if filter_mean.len() != d {
            return Err(CoreError::dim("filter mean", d, filter_mean.len()));
        }
        obs.validate(self.model.finger_count())?;
        let filter_cov = filter_cov.filter(|_| self.config.curvature_inflation).cloned();
        self.frames.push_back(Frame { observation: obs.clone(), extra, filter_mean: filter_mean.clone(), filter_cov });
        self.solve()?;
        let last = self.frames.len() - 1;
        let mut mean = self.state(&self.theta, last);
        let mut cov = self.marginal_cov(last)?;
        if let (Some(s0), false) = (self.fixed_scale, self.config.fixed_scale_pins) {
            crate::tracker::fixed_scale::enforce_fixed_scale(&mut mean, &mut cov, &self.model.layout(), s0);
        }
        if self.config.orbit_mean && self.fixed_scale.is_none() {
            let c = self.orbit_mode();
            mean = self.state(&self.orbit(&self.theta, c), last);
            // The action's Jacobian on the state: the state-sized part of `orbit`.
            let g = self.orbit(&DVector::from_element(mean.len(), 1.0), c);
            let moved = DMatrix::from_fn(cov.nrows(), cov.ncols(), |i, j| g[i] * cov[(i, j)] * g[j]);
            cov = (&moved + moved.transpose()) * 0.5;
        }
        if let Some(set) = &self.cut {
            // Cut a copy: should a cut fail, the uncut belief is the conservative answer.
            let (mut m, mut c) = (mean.clone(), cov.clone());
            let mut ws = crate::truncation::TruncationWorkspace::default();
            if crate::truncation::truncate_sequential(&mut m, &mut c, set, self.skip, &mut ws, &mut Vec::new()).is_ok()
            {
                mean = m;
                cov = c;
            }
        }
        if self.frames.len() >= self.config.lag {
            self.marginalise_first()?;
        }
        Ok(Gaussian::new(mean, cov))
    }

    pub(super) fn dims(&self) -> (usize, usize) {
        let l = self.model.layout();
        (l.dim(), l.pose_dim())
    }

    /// The window's state at local frame `k` (linear in `theta`).
    pub(super) fn state(&self, theta: &DVector<f64>, k: usize) -> DVector<f64> {
        let (d, m) = self.dims();
        let mut x = theta.rows(0, d).into_owned();
        for i in 0..m {
            let mut p = theta[i] + k as f64 * theta[m + i];
            let mut v = theta[m + i];
            for j in 0..k {
                let a = theta[d + m * j + i];
                p += (k - 1 - j) as f64 * a + 0.5 * a;
                v += a;
            }
            x[i] = p;
            x[m + i] = v;
        }
        x
    }

    /// `∂x_k/∂θ` as a dense `d × n` matrix.
    pub(super) fn state_map(&self, k: usize, n: usize) -> DMatrix<f64> {
        let (d, m) = self.dims();
        let mut map = DMatrix::zeros(d, n);
        for i in 0..d {
            for (c, a) in state_columns(i, k, d, m) {
                map[(i, c)] = a;
            }
        }
        map
    }

    /// The filter's trajectory as window variables.
    pub(super) fn start_from_filter(&self) -> DVector<f64> {
        let (d, m) = self.dims();
        let len = self.frames.len();
        let mut theta = DVector::zeros(d + m * (len - 1));
        theta.rows_mut(0, d).copy_from(&self.frames[0].filter_mean);
        let shape = self.model.layout().shape();
        for i in shape {
            theta[i] = self.frames[len - 1].filter_mean[i];
        }
        for j in 0..len - 1 {
            for i in 0..m {
                theta[d + m * j + i] = self.frames[j + 1].filter_mean[m + i] - self.frames[j].filter_mean[m + i];
            }
        }
        theta
    }
}

/// The smoothed belief `(mean, cov)` as an [`Estimate`] of the filter's frame: one
/// hypothesis, the scale quantities of `(mean, cov)`, the filter step's diagnostics.
pub(super) fn smoothed_estimate(filter: &Estimate, mean: DVector<f64>, cov: DMatrix<f64>) -> Estimate {
    let (scale, scale_std, scale_free) = scale_quantities(&filter.layout, &mean, &cov);
    Estimate {
        frame: filter.frame,
        layout: filter.layout,
        hypotheses: vec![HypothesisSummary { id: 0, weight: 1.0, mean: mean.clone(), cov: cov.clone() }],
        mean,
        cov,
        scale,
        scale_std,
        scale_free,
        diagnostics: filter.diagnostics.clone(),
    }
}
