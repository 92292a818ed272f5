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
//!   entry's own std) under the filter's robust loss (Huber beyond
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
//! - every window's Gauss–Newton starts from the wrapped [`Tracker`]'s trajectory (its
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
//! frame of the window holds it by two tight pseudo-observations, `|q|² = s₀` and `q·q̇ = 0`
//! (std 1e-5·s₀), and there is no orbit to move along. They stay out of the marginalised
//! prior: linearised there, they would pin q along the leaving frame's radial direction for
//! good, and as q turns that stale pin becomes a pinned rotation.
//!
//! Measured with the defaults over those 20 sequences: shape mean NEES 8.82, inside the 95 %
//! interval 7.24–10.95 (the filter: 12.65); details in `docs/findings/consistency.md`.
//! A window whose Gauss–Newton system is not positive definite restarts at the filter's
//! belief ([`SmoothingWindow::restart_at`]) instead of failing.
//!
//! Cost: a dense Gauss–Newton system of `d + m (lag − 1)` variables (two fingers, lag 10:
//! 244) per iteration, so milliseconds per frame where the filter takes microseconds; the
//! per-frame work allocates. Use the filter for speed and this for honest uncertainty.

use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector};

use super::estimate::{scale_quantities, Estimate, HypothesisSummary};
use super::{Tracker, TrackerConfig};
use crate::constraints::ConstraintSet;
use crate::error::{CoreError, Result};
use crate::measurement::{linearize_into, ScalarEntry};
use crate::model::HandModel;
use crate::observation::{wrap_angle, Observation};

/// Settings of a [`FixedLagSmoother`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SmootherConfig {
    /// Frames in the window (≥ 1). Over the consistency test's 20 sequences of 80 frames the
    /// shape block's mean NEES (9 dimensions) was 9.22 at lag 5, 8.82 at lag 10 and 9.17 at
    /// lag 15, the smallest ±2σ coverage of an entry 0.867, 0.921 and 0.861 (without
    /// [`constrained`](Self::constrained): 10.68, 9.00, 9.51, and 9.48 at lag 20; 0.838,
    /// 0.918, 0.883, 0.879). A lag of 1 is a window of the latest frame alone, the previous
    /// one marginalised: an iterated filter whose every frame is relinearised to convergence
    /// and then predicted by the constant-velocity model.
    pub lag: usize,
    /// Gauss–Newton iterations per window at most (≥ 1).
    pub max_iterations: usize,
    /// Report the marginal mode along the scale orbit instead of the joint MAP
    /// ([`SmoothingWindow`]'s `orbit_mode`): default `true`; `false` for the plain window MAP.
    pub orbit_mean: bool,
    /// The quaternion accelerations' prior relative to the scale: std `σ_q·|q₀|` (`q₀` the
    /// window's first quaternion) instead of `σ_q`. A hand's angular acceleration does not
    /// depend on its distance from the camera, and `q = √s·(unit quaternion)`, so the
    /// relative form is the physical one; with it the motion model holds no information on
    /// the unobservable scale, and the window cost is exactly invariant along the scale orbit
    /// except for the first state's prior. With the absolute form (`false`, the filter's)
    /// the accelerations' magnitude pulls the scale, by an amount that depends on the lag
    /// and on how well the process noise matches the motion. Default `true`.
    pub scale_invariant_motion: bool,
    /// Keep the tracker's constraints (joint limits, couplings, shape bounds) in every window
    /// MAP, at each frame's state, by an exterior penalty
    /// ([`SmoothingWindow::keep_constraints`]); the reported covariance stays the
    /// information of the data and the priors alone, so it does not shrink along a bound
    /// the MAP rests on. Default `true`. Measured on the paper's draws: the scale-free
    /// lengths' rms error 0.57–1.11 px instead of 0.68–1.51 (the filter: 0.48–1.06).
    pub constrained: bool,
    /// Report the moments of the window's Gaussian truncated by the kept constraints (the
    /// filter's kind of reported belief: [`truncate_sequential`](crate::truncation::truncate_sequential)
    /// with the tracker's skip distance) instead of the constrained MAP with the penalty-free
    /// band. Only with [`constrained`](Self::constrained). Default `false`. Measured: tighter
    /// bands (consistency NEES 9.52 against 8.82), a less accurate point estimate where the
    /// truth rides a bound (`docs/findings/consistency.md`).
    pub truncate_reported: bool,
}

impl Default for SmootherConfig {
    fn default() -> Self {
        SmootherConfig {
            lag: 10,
            max_iterations: 30,
            orbit_mean: true,
            scale_invariant_motion: true,
            constrained: true,
            truncate_reported: false,
        }
    }
}

/// Per frame of the window: what was observed and the filter's mean after it.
#[derive(Debug, Clone)]
struct Frame {
    observation: Observation,
    filter_mean: DVector<f64>,
}

/// The smoothing window on its own: the last `lag` frames' observations and the filter's
/// means after them, solved jointly ([module docs](self)). [`FixedLagSmoother`] pairs it with
/// its own [`Tracker`]; a caller that runs the filter's steps itself (the vision pipeline,
/// which predicts, searches and updates in between) feeds it with [`push`](Self::push).
#[derive(Debug, Clone)]
pub struct SmoothingWindow {
    model: HandModel,
    obs_noise: super::ObsNoise,
    robust_threshold: Option<f64>,
    config: SmootherConfig,
    /// The tracker's fixed scale `s₀`, held in every window frame (`None`: free).
    fixed_scale: Option<f64>,
    /// The tracker's skip distance of a constraint cut.
    skip: f64,
    /// Constraints the window MAP keeps (exterior penalty): terms, lower, upper, std.
    limits: Vec<Limit>,
    /// The kept constraints, to cut the reported belief with (with `skip`;
    /// [`SmootherConfig::truncate_reported`]).
    cut: Option<ConstraintSet>,
    /// Whether `evaluate` adds the limits' penalties (the solve's iterations) or not (the
    /// information the covariance is read from).
    penalize: bool,
    /// Acceleration std per pose coordinate.
    accel_std: Vec<f64>,
    /// Shape variance added per marginalised frame (px²): the filter's random walk and floor.
    shape_var: f64,
    /// Belief on the window's first state: mean and information (inverse covariance).
    prior_mean: DVector<f64>,
    prior_info: DMatrix<f64>,
    frames: VecDeque<Frame>,
    /// The latest window's variables, its Gauss–Newton matrix there (the information of the
    /// variables), its Gauss–Newton iterations and final cost.
    theta: DVector<f64>,
    information: DMatrix<f64>,
    iterations: usize,
    cost: f64,
    entries: Vec<ScalarEntry>,
    /// Per-frame scratch of `evaluate`: information and gradient in state space, and the
    /// states the frame's entries touch.
    hk: DMatrix<f64>,
    gk: DVector<f64>,
    used: Vec<usize>,
    restarts: usize,
}

impl SmoothingWindow {
    /// An empty window for `model` with the noises and robust threshold of `tracker_config`
    /// and the prior `(mean, cov)` on the first frame it will be given.
    ///
    /// # Errors
    /// [`CoreError::InvalidParameter`] for a lag or an iteration count of 0, a fixed scale
    /// that is not positive and finite, or a pose acceleration std that is not;
    /// the errors of [`validate_gaussian`](super::validate_gaussian) for a bad prior.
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
    /// [`FixedLagSmoother`] and the vision pipeline call this with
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
                (terms, c.lower, c.upper, LIMIT_STD * var.sqrt().max(1e-12))
            })
            .collect();
    }

    /// Empties the window; `(mean, cov)` becomes the prior on the next frame pushed (as after
    /// a tracker's [`reset`](Tracker::reset)).
    ///
    /// # Errors
    /// Those of [`validate_gaussian`](super::validate_gaussian); the window is unchanged.
    pub fn reset(&mut self, mean: &DVector<f64>, cov: &DMatrix<f64>) -> Result<()> {
        let cov = super::validate_gaussian(&self.model.layout(), mean, cov)?;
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
    /// Those of [`validate_gaussian`](super::validate_gaussian).
    pub fn restart_at(&mut self, mean: &DVector<f64>, cov: &DMatrix<f64>) -> Result<(DVector<f64>, DMatrix<f64>)> {
        self.reset(mean, cov)?;
        self.restarts += 1;
        // The window is now that frame alone; its belief is the given one (reported as given,
        // without the orbit's volume factor of a one-frame window).
        self.push(&Observation::empty(), mean)?;
        Ok((mean.clone(), super::validate_gaussian(&self.model.layout(), mean, cov)?))
    }

    /// [`push`](Self::push) of a frame after the filter's step whose estimate is `filter`, as
    /// an [`Estimate`] of that frame (one hypothesis, the filter step's diagnostics); where
    /// the window cannot be solved it [restarts](Self::restart_at) at the filter's belief and
    /// reports that.
    ///
    /// # Errors
    /// Those of [`push`](Self::push) other than a numerical breakdown.
    pub fn step(&mut self, obs: &Observation, filter: &Estimate) -> Result<Estimate> {
        let (mean, cov) = match self.push(obs, &filter.mean) {
            Ok(belief) => belief,
            Err(CoreError::Numerical { .. }) => self.restart_at(&filter.mean, &filter.cov)?,
            Err(e) => return Err(e),
        };
        Ok(smoothed_estimate(filter, mean, cov))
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
    /// when full, marginalises its first frame. Returns the latest frame's MAP state and
    /// Laplace covariance.
    ///
    /// # Errors
    /// [`CoreError::DimensionMismatch`] / the observation's validation errors (nothing
    /// changes); [`CoreError::Numerical`] if a Gauss–Newton system is not positive definite
    /// (the frame stays in the window).
    pub fn push(&mut self, obs: &Observation, filter_mean: &DVector<f64>) -> Result<(DVector<f64>, DMatrix<f64>)> {
        let d = self.model.layout().dim();
        if filter_mean.len() != d {
            return Err(CoreError::dim("filter mean", d, filter_mean.len()));
        }
        obs.validate(self.model.finger_count())?;
        self.frames.push_back(Frame { observation: obs.clone(), filter_mean: filter_mean.clone() });
        self.solve()?;
        let last = self.frames.len() - 1;
        let mut mean = self.state(&self.theta, last);
        let mut cov = self.marginal_cov(last)?;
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
        Ok((mean, cov))
    }

    /// The mode of the window posterior's marginal along the scale orbit through the MAP:
    /// `c ↦ g_c(θ̂)` (q, q̇ and the q accelerations × √c, the shape × 1/c) leaves every
    /// observation's cost unchanged, so along the orbit only the priors change, and in
    /// coordinates (c, a slice across the orbit) the posterior density carries the volume
    /// factor `|det G_c| / c`: `c^(4 − n_shape − 1)` from the first state (its 8 q and q̇
    /// entries × √c, the shape × 1/c, and dc/c), times `c^(2·(len − 1))` from the 4(len − 1)
    /// q accelerations × √c when their prior is absolute; a relative prior's normaliser
    /// `(σ_q|q₀|)^−1` per entry cancels that part, and its cost is constant along the orbit.
    /// The joint MAP ignores the factor; the marginal mode is
    /// `argmax −½ C_prior(g_c θ̂) + power · ln c`, found by golden-section search on [0.5, 2].
    /// Measured (absolute prior, lag 10): without it all nine absolute lengths ended about
    /// +0.45σ high on average over the consistency test's sequences, with it +0.06…+0.17σ.
    fn orbit_mode(&self) -> f64 {
        let l = self.model.layout();
        // q and q̇ of the first state (8 entries) × √c, the shape × 1/c, dc/c; the
        // accelerations' 4 per frame × √c unless their prior is relative, whose normaliser
        // then cancels them.
        let accelerations =
            if self.config.scale_invariant_motion { 0.0 } else { 2.0 * self.frames.len().saturating_sub(1) as f64 };
        let power = 4.0 + accelerations - l.shape_dim() as f64 - 1.0;
        let f = |c: f64| -0.5 * self.prior_cost(&self.orbit(&self.theta, c)) + power * c.ln();
        let (mut lo, mut hi) = (0.5f64, 2.0f64);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut a, mut b) = (hi - g * (hi - lo), lo + g * (hi - lo));
        let (mut fa, mut fb) = (f(a), f(b));
        for _ in 0..80 {
            if fa > fb {
                hi = b;
                b = a;
                fb = fa;
                a = hi - g * (hi - lo);
                fa = f(a);
            } else {
                lo = a;
                a = b;
                fa = fb;
                b = lo + g * (hi - lo);
                fb = f(b);
            }
        }
        0.5 * (lo + hi)
    }

    /// The priors' part of the window cost (the first state's prior and the accelerations').
    fn prior_cost(&self, theta: &DVector<f64>) -> f64 {
        let (d, m) = self.dims();
        let mut cost = self.first_state_cost(theta);
        for j in 0..self.frames.len().saturating_sub(1) {
            for i in 0..m {
                cost += self.acceleration_term(theta.as_slice(), d + m * j + i, i, None);
            }
        }
        cost
    }

    /// The first state's prior part of the window cost.
    fn first_state_cost(&self, theta: &DVector<f64>) -> f64 {
        let d = self.model.layout().dim();
        let dx = &self.prior_mean - theta.rows(0, d);
        dx.dot(&(&self.prior_info * &dx))
    }

    /// The prior term of the acceleration `theta[c]` of pose coordinate `i`: its cost
    /// (squared normalised value) and, with `normal`, its Gauss–Newton rows. With
    /// [`SmootherConfig::scale_invariant_motion`] a quaternion acceleration is normalised by
    /// `σ_q·|q₀|`, `q₀` the first state's quaternion (`theta[..]`'s), so its residual
    /// `r = a/(σ_q|q₀|)` also has the derivatives `−r q₀ₚ/|q₀|²` on q₀, and is unchanged
    /// along the scale orbit (a and q₀ both × √c).
    fn acceleration_term(
        &self,
        theta: &[f64],
        c: usize,
        i: usize,
        normal: Option<(&mut DMatrix<f64>, &mut DVector<f64>)>,
    ) -> f64 {
        let quaternion = self.model.layout().quaternion();
        if !(self.config.scale_invariant_motion && quaternion.contains(&i)) {
            let w = 1.0 / self.accel_std[i];
            let r = theta[c] * w;
            if let Some((a, g)) = normal {
                a[(c, c)] += w * w;
                g[c] -= r * w;
            }
            return r * r;
        }
        // A first quaternion of (numerically) zero length is no scale at all: the cost is
        // huge there, so the line search turns away from it.
        let s0 = quaternion.clone().map(|p| theta[p] * theta[p]).sum::<f64>().max(1e-12);
        let w = 1.0 / (self.accel_std[i] * s0.sqrt());
        let r = theta[c] * w;
        if let Some((a, g)) = normal {
            a[(c, c)] += w * w;
            g[c] -= w * r;
            for p in quaternion.clone() {
                let jp = -r * theta[p] / s0;
                a[(c, p)] += w * jp;
                a[(p, c)] += w * jp;
                g[p] -= jp * r;
                for p2 in quaternion.clone() {
                    a[(p, p2)] += jp * (-r * theta[p2] / s0);
                }
            }
        }
        r * r
    }

    /// The scale symmetry's action on window variables: q, q̇ and the q accelerations × √c,
    /// the shape × 1/c.
    fn orbit(&self, theta: &DVector<f64>, c: f64) -> DVector<f64> {
        let l = self.model.layout();
        let (d, m) = (l.dim(), l.pose_dim());
        let mut t = theta.clone();
        let k = c.sqrt();
        for i in l.quaternion() {
            t[i] *= k;
            t[m + i] *= k;
            let mut j = d + i;
            while j < t.len() {
                t[j] *= k;
                j += m;
            }
        }
        for i in l.shape() {
            t[i] /= c;
        }
        t
    }

    fn dims(&self) -> (usize, usize) {
        let l = self.model.layout();
        (l.dim(), l.pose_dim())
    }

    /// The window's state at local frame `k` (linear in `theta`).
    fn state(&self, theta: &DVector<f64>, k: usize) -> DVector<f64> {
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
    fn state_map(&self, k: usize, n: usize) -> DMatrix<f64> {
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
    fn start_from_filter(&self) -> DVector<f64> {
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

    /// The window's cost at `theta`, and with `normal = Some((a, g))` also its Gauss–Newton
    /// normal equations `a δ = g`.
    fn evaluate(&mut self, theta: &DVector<f64>, mut normal: Option<(&mut DMatrix<f64>, &mut DVector<f64>)>) -> f64 {
        let (d, m) = self.dims();
        let len = self.frames.len();
        let noise = self.obs_noise;
        let huber_k = self.robust_threshold;
        let mut cost = 0.0;
        // Prior on the first state.
        let dx = &self.prior_mean - theta.rows(0, d);
        let info_dx = &self.prior_info * &dx;
        cost += dx.dot(&info_dx);
        if let Some((a, g)) = normal.as_mut() {
            a.fill(0.0);
            g.fill(0.0);
            a.view_mut((0, 0), (d, d)).copy_from(&self.prior_info);
            g.rows_mut(0, d).copy_from(&info_dx);
        }
        // Accelerations.
        for j in 0..len.saturating_sub(1) {
            for i in 0..m {
                let rows = normal.as_mut().map(|(a, g)| (&mut **a, &mut **g));
                cost += self.acceleration_term(theta.as_slice(), d + m * j + i, i, rows);
            }
        }
        // Observations: per frame, the entries' information in state space (each entry touches
        // at most 15 states), then mapped once onto the window variables through the frame's
        // ∂x_k/∂θ (a pose entry reaches the first state, its velocity and the earlier
        // accelerations): far fewer products than expanding every entry's row.
        let mut entries = std::mem::take(&mut self.entries);
        let mut hk = std::mem::replace(&mut self.hk, DMatrix::zeros(0, 0));
        let mut gk = std::mem::replace(&mut self.gk, DVector::zeros(0));
        let mut used = std::mem::take(&mut self.used);
        if hk.nrows() != d {
            hk = DMatrix::zeros(d, d);
            gk = DVector::zeros(d);
        }
        for k in 0..len {
            let x = self.state(theta, k);
            used.clear();
            if let Some(s0) = self.fixed_scale {
                let info = normal.is_some().then_some((&mut hk, &mut gk, &mut used));
                cost += add_fixed_scale(&self.model.layout(), &x, s0, info);
            }
            if self.penalize {
                let info = normal.is_some().then_some((&mut hk, &mut gk, &mut used));
                cost += add_limits(&self.limits, &x, info);
            }
            if linearize_into(&self.model, x.as_slice(), &self.frames[k].observation, &mut entries).is_ok() {
                let info = normal.is_some().then_some((&mut hk, &mut gk, &mut used));
                cost += add_entries(&entries, &noise, huber_k, info);
            }
            let Some((a, g)) = normal.as_mut() else { continue };
            for &p in &used {
                for (cp, ap) in state_columns(p, k, d, m) {
                    g[cp] += ap * gk[p];
                    for &q in &used {
                        let h = hk[(p, q)];
                        if h == 0.0 {
                            continue;
                        }
                        for (cq, aq) in state_columns(q, k, d, m) {
                            a[(cp, cq)] += ap * aq * h;
                        }
                    }
                }
            }
            for &p in &used {
                gk[p] = 0.0;
                for &q in &used {
                    hk[(p, q)] = 0.0;
                }
            }
        }
        self.entries = entries;
        self.hk = hk;
        self.gk = gk;
        self.used = used;
        cost
    }

    /// Gauss–Newton over the window from the filter's trajectory.
    fn solve(&mut self) -> Result<()> {
        self.penalize = !self.limits.is_empty();
        let out = self.solve_inner();
        self.penalize = false;
        out?;
        if !self.limits.is_empty() {
            // The covariance from the information of the data and priors alone.
            let theta = self.theta.clone();
            let mut a = DMatrix::zeros(theta.len(), theta.len());
            let mut g = DVector::zeros(theta.len());
            self.evaluate(&theta, Some((&mut a, &mut g)));
            self.information = a;
        }
        Ok(())
    }

    fn solve_inner(&mut self) -> Result<()> {
        let mut theta = self.start_from_filter();
        let n = theta.len();
        let mut a = DMatrix::zeros(n, n);
        let mut g = DVector::zeros(n);
        let mut cost = self.evaluate(&theta, Some((&mut a, &mut g)));
        let mut used = 0;
        for it in 0..self.config.max_iterations {
            used = it + 1;
            let Some(ch) = Factor::new(&a) else {
                return Err(numerical("the window's Gauss–Newton system is not positive definite"));
            };
            let delta = ch.solve(&g);
            let mut step = 1.0;
            let mut accepted = None;
            for _ in 0..20 {
                let trial = &theta + &delta * step;
                let c = self.evaluate(&trial, None);
                if c <= cost {
                    accepted = Some((trial, c));
                    break;
                }
                step *= 0.5;
            }
            let Some((trial, c)) = accepted else { break };
            let progress = cost - c > 1e-9 * cost.max(1.0);
            theta = trial;
            cost = self.evaluate(&theta, Some((&mut a, &mut g)));
            if !progress {
                break;
            }
        }
        self.theta = theta;
        self.information = a;
        self.iterations = used;
        self.cost = cost;
        Ok(())
    }

    /// Laplace covariance of the state at local frame `k` of the latest window.
    fn marginal_cov(&mut self, k: usize) -> Result<DMatrix<f64>> {
        let n = self.theta.len();
        let ch = Factor::new(&self.information)
            .ok_or_else(|| numerical("the window's information is not positive definite"))?;
        let map = self.state_map(k, n);
        let x = ch.solve(&map.transpose());
        let cov = &map * x;
        Ok((&cov + cov.transpose()) * 0.5)
    }

    /// Marginalises the window's first frame onto the next frame's state.
    fn marginalise_first(&mut self) -> Result<()> {
        let (d, m) = self.dims();
        let n = d + m;
        // The first state and the acceleration out of it. A one-frame window (lag 1) has no
        // such acceleration among its variables: its factor is then the acceleration's prior
        // alone, whose mode is zero, and the marginalisation is the filter's prediction from
        // the window's (iterated) belief.
        let mut theta0 = DVector::<f64>::zeros(n);
        let held = self.theta.len().min(n);
        theta0.rows_mut(0, held).copy_from(&self.theta.rows(0, held));
        let x0 = theta0.rows(0, d).into_owned();
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut g = DVector::<f64>::zeros(n);
        let info_dx = &self.prior_info * (&self.prior_mean - &x0);
        a.view_mut((0, 0), (d, d)).copy_from(&self.prior_info);
        g.rows_mut(0, d).copy_from(&info_dx);
        for i in 0..m {
            self.acceleration_term(theta0.as_slice(), d + i, i, Some((&mut a, &mut g)));
        }
        let mut entries = std::mem::take(&mut self.entries);
        let (mut hk, mut gk) = (DMatrix::zeros(d, d), DVector::zeros(d));
        let mut used = Vec::new();
        // The fixed scale's pseudo-observations stay out of the marginalised factor: linearised
        // here they would pin q along this frame's radial direction for good, and as q turns
        // that stale pin becomes a pinned rotation (the trap the filter's fixed-scale
        // projection avoids). Every frame in the window holds the scale itself.
        if linearize_into(&self.model, x0.as_slice(), &self.frames[0].observation, &mut entries).is_ok() {
            add_entries(&entries, &self.obs_noise, self.robust_threshold, Some((&mut hk, &mut gk, &mut used)));
        }
        let mut top = a.view_mut((0, 0), (d, d));
        top += &hk;
        let mut top_g = g.rows_mut(0, d);
        top_g += &gk;
        self.entries = entries;
        let ch =
            a.cholesky().ok_or_else(|| numerical("the marginalised frame's information is not positive definite"))?;
        let mean0 = &theta0 + ch.solve(&g);
        let cov0 = ch.inverse();
        // x_{start+1} = B (x_start, a_start): the constant-velocity step with the acceleration.
        let mut b = DMatrix::<f64>::zeros(d, n);
        for i in 0..d {
            b[(i, i)] = 1.0;
        }
        for i in 0..m {
            b[(i, m + i)] = 1.0;
            b[(i, d + i)] = 0.5;
            b[(m + i, d + i)] = 1.0;
        }
        let cov = &b * cov0 * b.transpose();
        let mut cov = (&cov + cov.transpose()) * 0.5;
        for i in self.model.layout().shape() {
            cov[(i, i)] += self.shape_var;
        }
        let new_mean = &b * mean0;
        self.prior_info = information(cov, "marginalised prior")?;
        self.prior_mean = new_mean;
        self.frames.pop_front();
        Ok(())
    }
}

/// A fixed-lag smoother wrapping a [`Tracker`] (see the [module docs](self)): the filter and
/// a [`SmoothingWindow`] fed with its steps.
#[derive(Debug, Clone)]
pub struct FixedLagSmoother {
    tracker: Tracker,
    window: SmoothingWindow,
    estimate: Option<Estimate>,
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

/// The smoothed belief `(mean, cov)` as an [`Estimate`] of the filter's frame: one
/// hypothesis, the scale quantities of `(mean, cov)`, the filter step's diagnostics.
fn smoothed_estimate(filter: &Estimate, mean: DVector<f64>, cov: DMatrix<f64>) -> Estimate {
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

/// Adds linearised entries: returns the sum of their robust losses and, with `info = Some((h,
/// g, used))`, adds their state-space information `Σ w hᵀh / s²` to `h`, `Σ w h r / s` to `g`
/// (r normalised, w the robust weight) and the states they touch to `used`.
fn add_entries(
    entries: &[ScalarEntry],
    noise: &super::ObsNoise,
    huber_k: Option<f64>,
    mut info: Option<FrameInfo>,
) -> f64 {
    let mut cost = 0.0;
    for e in entries {
        let s = e.std.unwrap_or_else(|| noise.std_for(&e.id));
        let r = if e.id.is_angle() { wrap_angle(e.y - e.h) } else { e.y - e.h } / s;
        let (loss, w) = huber(r, huber_k);
        cost += loss;
        if let Some(info) = info.as_mut() {
            add_row(info, || e.row.entries(), r, s, w);
        }
    }
    cost
}

/// A frame's normal equations in state space while they are formed: information, gradient
/// (in the residual's direction), and the states touched so far.
type FrameInfo<'a> = (&'a mut DMatrix<f64>, &'a mut DVector<f64>, &'a mut Vec<usize>);

/// Adds one residual: normalised value `r`, model Jacobian row `row()` (state index, ∂h/∂x)
/// of a quantity with std `s`, and robust weight `w`: `g += w·(row/s)·r`,
/// `H += w·(row/s)(row/s)ᵀ`.
fn add_row<I: Iterator<Item = (usize, f64)>>(info: &mut FrameInfo, row: impl Fn() -> I, r: f64, s: f64, w: f64) {
    let (h, g, used) = info;
    for (i, vi) in row() {
        if !used.contains(&i) {
            used.push(i);
        }
        g[i] += w * vi / s * r;
        for (j, vj) in row() {
            h[(i, j)] += w * vi * vj / (s * s);
        }
    }
}

/// A kept constraint: its terms (state index, coefficient), lower and upper bound (±∞ when
/// absent) and its penalty's std.
type Limit = (Vec<(usize, f64)>, f64, f64, f64);

/// Std of a kept constraint's penalty, relative to the constraint form's std under the
/// initial covariance.
const LIMIT_STD: f64 = 1e-3;

/// The violated limits at one frame's state `x` as rows in the form of [`add_entries`].
fn add_limits(limits: &[Limit], x: &DVector<f64>, mut info: Option<FrameInfo>) -> f64 {
    let mut cost = 0.0;
    for (terms, lower, upper, sd) in limits {
        let v: f64 = terms.iter().map(|&(i, a)| a * x[i]).sum();
        let gap = if v > *upper {
            upper - v
        } else if v < *lower {
            lower - v
        } else {
            continue;
        };
        let r = gap / sd;
        cost += r * r;
        if let Some(info) = info.as_mut() {
            add_row(info, || terms.iter().copied(), r, *sd, 1.0);
        }
    }
    cost
}

/// Relative std of the fixed scale's two pseudo-observations per frame (of `s₀`): tight
/// enough that the lengths move by 1e-5 of themselves at most, loose enough that the
/// Gauss–Newton matrix stays well conditioned after its Jacobi scaling.
const FIXED_SCALE_STD: f64 = 1e-5;

/// The fixed scale held at one frame's state `x`, as two pseudo-observations in the form of
/// [`add_entries`]: `|q|² = s₀` and `q·q̇ = 0` (the filter's projection,
/// `tracker/fixed_scale.rs`), each with std `FIXED_SCALE_STD · s₀`. Returns their cost.
fn add_fixed_scale(l: &crate::layout::StateLayout, x: &DVector<f64>, s0: f64, info: Option<FrameInfo>) -> f64 {
    let sd = FIXED_SCALE_STD * s0;
    let q = l.quaternion();
    let norm = q.clone().map(|i| x[i] * x[i]).sum::<f64>();
    let tangent = q.clone().map(|i| x[i] * x[l.vel(i)]).sum::<f64>();
    let (r_norm, r_tangent) = ((s0 - norm) / sd, -tangent / sd);
    if let Some(mut info) = info {
        add_row(&mut info, || q.clone().map(|i| (i, 2.0 * x[i])), r_norm, sd, 1.0);
        add_row(&mut info, || q.clone().flat_map(|i| [(i, x[l.vel(i)]), (l.vel(i), x[i])]), r_tangent, sd, 1.0);
    }
    r_norm * r_norm + r_tangent * r_tangent
}

/// The window variables state `i` of local frame `k` depends on, with `∂x_k[i]/∂θ_c`: a pose
/// entry on the first state's entry, its velocity (× k) and each earlier acceleration
/// (× (k − 1 − j) + ½); a velocity on its first value and each earlier acceleration; a shape
/// entry on itself.
fn state_columns(i: usize, k: usize, d: usize, m: usize) -> impl Iterator<Item = (usize, f64)> {
    let (pose, vel) = (i < m, (m..2 * m).contains(&i));
    let base = if vel { i - m } else { i };
    let first = std::iter::once((i, 1.0));
    let velocity = pose.then_some((m + i, k as f64));
    let accel = (0..if pose || vel { k } else { 0 })
        .map(move |j| (d + m * j + base, if pose { (k - 1 - j) as f64 + 0.5 } else { 1.0 }));
    first.chain(velocity).chain(accel)
}

/// The filter's robust loss of a normalised residual `z` (Huber with threshold `k`, as
/// [`TrackerConfig::robust_threshold`]): `(ρ(z), w)` with `ρ = z²` inside `k` and
/// `2k|z| − k²` beyond, and the iteratively-reweighted least-squares weight `w = ρ'(z) / 2z`
/// (`1` inside, `k/|z|` beyond: the filter's inflation of the entry's variance by `|z|/k`).
fn huber(z: f64, k: Option<f64>) -> (f64, f64) {
    match k {
        Some(k) if z.abs() > k => (2.0 * k * z.abs() - k * k, k / z.abs()),
        _ => (z * z, 1.0),
    }
}

/// The Cholesky factor of a Gauss–Newton matrix after Jacobi scaling (`D A D` with
/// `D = diag(A)^(-1/2)`): a window's variables span px, rad and rad per frame², and an
/// entry of a segment seen nearly end-on has derivatives of 1/length, so the unscaled matrix
/// can be too ill-conditioned for a factorisation that the scaled one survives.
struct Factor {
    ch: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    d: DVector<f64>,
}

impl Factor {
    fn new(a: &DMatrix<f64>) -> Option<Self> {
        let n = a.nrows();
        let d = DVector::from_iterator(n, (0..n).map(|i| a[(i, i)]));
        if !d.iter().all(|v| v.is_finite() && *v > 0.0) {
            return None;
        }
        let d = d.map(|v| 1.0 / v.sqrt());
        let scaled = DMatrix::from_fn(n, n, |i, j| d[i] * a[(i, j)] * d[j]);
        scaled.cholesky().map(|ch| Factor { ch, d })
    }

    /// `A⁻¹ b` for each column of `b`.
    fn solve<C: nalgebra::Dim, S: nalgebra::Storage<f64, nalgebra::Dyn, C>>(
        &self,
        b: &nalgebra::Matrix<f64, nalgebra::Dyn, C, S>,
    ) -> nalgebra::OMatrix<f64, nalgebra::Dyn, C>
    where
        nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<nalgebra::Dyn, C>,
    {
        let mut x = b.clone_owned();
        for mut col in x.column_iter_mut() {
            col.component_mul_assign(&self.d);
        }
        let mut x = self.ch.solve(&x);
        for mut col in x.column_iter_mut() {
            col.component_mul_assign(&self.d);
        }
        x
    }
}

/// `cov⁻¹`, symmetric.
fn information(cov: DMatrix<f64>, what: &str) -> Result<DMatrix<f64>> {
    let ch = cov.cholesky().ok_or_else(|| CoreError::NotPositiveDefinite {
        what: what.into(),
        reason: "Cholesky factorisation failed".into(),
    })?;
    let info = ch.inverse();
    Ok((&info + info.transpose()) * 0.5)
}

fn numerical(reason: &str) -> CoreError {
    CoreError::Numerical { stage: "smoother".into(), reason: reason.into() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{paper_hand_shape, RoughPrior, SimConfig, Simulator};
    use crate::tracker::ProcessNoise;

    /// The paper's two-finger experiment: model, constraints, the rough prior around the
    /// first true pose, a tracker configuration with the consistency tests' process noise,
    /// and `frames` observations.
    fn setup(frames: usize) -> (HandModel, ConstraintSet, DVector<f64>, DMatrix<f64>, TrackerConfig, Vec<Observation>) {
        let model = HandModel::two_finger();
        let l = model.layout();
        let cons = ConstraintSet::paper_table1(&l).unwrap();
        let shape = paper_hand_shape(40.0).expect("a finite r_0_3");
        let mut sim = Simulator::new(&model, &cons, &shape, SimConfig { seed: 11, ..SimConfig::default() }).unwrap();
        let truth0 = sim.truth_at(0);
        let (mean, cov) = RoughPrior::default()
            .build(&model, &cons, truth0.as_slice(), &paper_hand_shape(37.5).expect("a finite r_0_3"))
            .unwrap();
        let config = TrackerConfig {
            process_noise: ProcessNoise { translation: 0.2, quaternion: 0.002, angle: 0.06, ..ProcessNoise::default() },
            ..TrackerConfig::default()
        };
        let obs = (0..frames).map(|_| sim.next_frame().observation).collect();
        (model, cons, mean, cov, config, obs)
    }

    fn smoother(lag: usize, frames: usize) -> (FixedLagSmoother, Vec<Observation>) {
        smoother_with(SmootherConfig { lag, ..SmootherConfig::default() }, frames)
    }

    fn smoother_with(sc: SmootherConfig, frames: usize) -> (FixedLagSmoother, Vec<Observation>) {
        let (model, cons, mean, cov, config, obs) = setup(frames);
        (FixedLagSmoother::new(model, cons, mean, cov, config, sc).unwrap(), obs)
    }

    #[test]
    fn bad_settings_and_observations_are_errors() {
        let (model, cons, mean, cov, config, obs) = setup(2);
        let make = |config: TrackerConfig, sc: SmootherConfig| {
            FixedLagSmoother::new(model.clone(), cons.clone(), mean.clone(), cov.clone(), config, sc)
        };
        for (config, sc, name) in [
            (config, SmootherConfig { lag: 0, ..SmootherConfig::default() }, "smoother.lag"),
            (config, SmootherConfig { max_iterations: 0, ..SmootherConfig::default() }, "smoother.max_iterations"),
            (TrackerConfig { fixed_scale: Some(-1.0), ..config }, SmootherConfig::default(), "fixed_scale"),
        ] {
            match make(config, sc) {
                Err(CoreError::InvalidParameter { name: got, .. }) => assert_eq!(got, name),
                other => panic!("{name}: expected InvalidParameter, got {other:?}"),
            }
        }
        let still = TrackerConfig { process_noise: ProcessNoise { angle: 0.0, ..config.process_noise }, ..config };
        assert!(matches!(make(still, SmootherConfig::default()), Err(CoreError::InvalidParameter { .. })));
        let mut s = make(config, SmootherConfig::default()).unwrap();
        let mut bad = obs[0].clone();
        bad.joints.push([None; 4]);
        assert!(s.step(&bad).is_err());
        assert_eq!(s.window_len(), 0, "a rejected observation leaves the smoother unchanged");
        assert_eq!(s.tracker().frame(), 0);
        s.step(&obs[0]).unwrap();
        assert_eq!(s.window_len(), 1);
    }

    #[test]
    fn a_fixed_scale_holds_in_every_reported_frame_and_the_window_keeps_moving() {
        // Every reported state has |q|² = s₀ and q·q̇ = 0 to the pseudo-observations' std, the
        // reported band has no width left along the radial q direction, and the window goes
        // on solving after marginalisations (a stale radial pin left in the marginalised
        // prior would instead pin the rotation: the shape band collapses; see the
        // integration test `consistency::fixed_scale_smoother_*`).
        let (model, cons, mean, cov, config, obs) = setup(16);
        let s0 = 1.0;
        let config = TrackerConfig { fixed_scale: Some(s0), ..config };
        let mut s =
            FixedLagSmoother::new(model, cons, mean, cov, config, SmootherConfig { lag: 5, ..Default::default() })
                .unwrap();
        let l = s.tracker().layout();
        for o in &obs {
            let e = s.step(o).unwrap();
            let q: Vec<usize> = l.quaternion().collect();
            let norm: f64 = q.iter().map(|&i| e.mean[i] * e.mean[i]).sum();
            let tangent: f64 = q.iter().map(|&i| e.mean[i] * e.mean[l.vel(i)]).sum();
            assert!((norm - s0).abs() < 1e-4, "|q|² = {norm}");
            assert!(tangent.abs() < 1e-4, "q·q̇ = {tangent}");
            // Variance of |q|² to first order: 4 qᵀ P_qq q.
            let var: f64 =
                q.iter().map(|&i| q.iter().map(|&j| 4.0 * e.mean[i] * e.cov[(i, j)] * e.mean[j]).sum::<f64>()).sum();
            assert!(var.sqrt() < 1e-4 * s0, "std of |q|² {}", var.sqrt());
            assert!(e.scale_std < 1e-4 && (e.scale - s0).abs() < 1e-4);
            assert!(l.shape().all(|i| e.cov[(i, i)] > 0.01), "the shape keeps a band");
        }
        assert_eq!(s.restarts(), 0);
        assert_eq!(s.window_len(), 4);
    }

    /// Two smoothers (settings `a`, `b`, lag 6) over the same 12 frames of a 40 px hand with
    /// the extra bound `r_0_3 ≤ 37`, which the data push against; their final estimates, and
    /// the index of `r_0_3`.
    fn pair_against_a_bound(
        a: SmootherConfig,
        b: SmootherConfig,
    ) -> ((FixedLagSmoother, Estimate), (FixedLagSmoother, Estimate), usize) {
        let (model, mut cons, mean, cov, config, obs) = setup(12);
        let r03 = model.layout().r(0, 3);
        let label = "test: r_0_3 ≤ 37".to_string();
        cons.push(crate::constraints::Constraint { label, terms: vec![(r03, 1.0)], lower: None, upper: Some(37.0) })
            .unwrap();
        let run = |sc: SmootherConfig| {
            let sc = SmootherConfig { lag: 6, ..sc };
            let mut s =
                FixedLagSmoother::new(model.clone(), cons.clone(), mean.clone(), cov.clone(), config, sc).unwrap();
            let last = obs.iter().map(|o| s.step(o).unwrap()).last().unwrap();
            (s, last)
        };
        (run(a), run(b), r03)
    }

    #[test]
    fn kept_constraints_hold_in_the_map_and_leave_the_band_alone() {
        // The kept constraint holds the window MAP at the bound, the unconstrained MAP ends
        // beyond it, and the reported band is the one of the data and priors alone (not
        // collapsed onto the bound).
        let d = SmootherConfig::default();
        let ((kept, a), (free, b), r03) = pair_against_a_bound(d, SmootherConfig { constrained: false, ..d });
        // The reported mean is moved along the scale orbit after the MAP: compare the MAP's
        // own state, and the bands.
        let map_kept = kept.window.state(&kept.window.theta, kept.window.len() - 1);
        let map_free = free.window.state(&free.window.theta, free.window.len() - 1);
        assert!(map_kept[r03] <= 37.0 + 0.01, "kept: r_0_3 {}", map_kept[r03]);
        assert!(map_free[r03] > 37.5, "free: r_0_3 {}", map_free[r03]);
        let (sa, sb) = (a.cov[(r03, r03)].sqrt(), b.cov[(r03, r03)].sqrt());
        assert!(sa > 0.5 * sb && sa < 2.0 * sb, "band {sa} against {sb}");
    }

    #[test]
    fn a_truncated_report_lies_inside_the_kept_bound_with_a_narrower_band() {
        // The reported moments of the window's Gaussian cut by the bound lie inside it and are
        // narrower than the penalty-free band; without the option the report is that band.
        let d = SmootherConfig::default();
        let ((_, a), (_, b), r03) = pair_against_a_bound(SmootherConfig { truncate_reported: true, ..d }, d);
        assert!(a.mean[r03] < 37.0, "cut mean {}", a.mean[r03]);
        assert!(a.cov[(r03, r03)] < 0.8 * b.cov[(r03, r03)], "{} against {}", a.cov[(r03, r03)], b.cov[(r03, r03)]);
        assert!(a.cov.clone().cholesky().is_some());
    }

    #[test]
    fn each_window_ends_at_a_minimum_of_its_cost() {
        // A wrong normal-equation build (a Jacobian entry of the acceleration map, a sign of
        // the gradient) stops Gauss–Newton short of the minimum. (A window longer than the
        // sequence: the solved window is the current one.)
        // Unconstrained: a kept constraint's penalty is not part of the cost evaluated here.
        let (mut s, obs) =
            smoother_with(SmootherConfig { lag: 20, constrained: false, ..SmootherConfig::default() }, 9);
        for o in &obs {
            s.step(o).unwrap();
            let theta = s.window.theta.clone();
            let n = theta.len();
            let mut a = DMatrix::zeros(n, n);
            let mut g = DVector::zeros(n);
            let c0 = s.window.evaluate(&theta, Some((&mut a, &mut g)));
            // The gradient in the metric of the Gauss–Newton matrix: gᵀ A⁻¹ g, the cost the
            // next step could still remove, is tiny against the cost itself.
            let left = g.dot(&a.clone().cholesky().unwrap().solve(&g));
            assert!(left < 1e-6 * c0.max(1.0), "frame {}: {left} of {c0} left", s.tracker().frame());
            for k in [0, n / 3, n - 1] {
                let mut t = theta.clone();
                let h = 1e-3 / a[(k, k)].sqrt();
                t[k] += h;
                assert!(s.window.evaluate(&t, None) >= c0 - 1e-9 * c0, "variable {k}");
                t[k] -= 2.0 * h;
                assert!(s.window.evaluate(&t, None) >= c0 - 1e-9 * c0, "variable {k}");
            }
        }
    }

    /// Over 14 frames a window of `lag` frames (14 − lag + 1 marginalisations) and one window
    /// of all frames must agree on the latest state to a fraction of its std (they differ only
    /// in where the marginalised frames were linearised), and their shape stds' ratio must lie
    /// in `ratio`: double-counting the marginalised frames' information would shrink the band.
    fn assert_marginalising_keeps_the_whole_window_answer(lag: usize, ratio: std::ops::Range<f64>) {
        let frames = 14;
        // Unconstrained: a kept constraint acts on the window's frames but not on the
        // marginalised ones, so the two answers would differ by where a bound acted.
        let map = |lag| SmootherConfig { lag, orbit_mean: false, constrained: false, ..SmootherConfig::default() };
        let (mut short, obs) = smoother_with(map(lag), frames);
        let (mut whole, _) = smoother_with(map(frames + 1), frames);
        let (mut a, mut b) = (None, None);
        for o in &obs {
            a = Some(short.step(o).unwrap());
            b = Some(whole.step(o).unwrap());
        }
        let (a, b) = (a.unwrap(), b.unwrap());
        assert_eq!(short.window_len(), lag - 1);
        assert_eq!(whole.window_len(), frames);
        let l = a.layout;
        for i in l.shape() {
            let (sa, sb) = (a.cov[(i, i)].sqrt(), b.cov[(i, i)].sqrt());
            assert!(
                (a.mean[i] - b.mean[i]).abs() < 0.35 * sb,
                "lag {lag}, {}: {} vs {}",
                l.name(i).unwrap(),
                a.mean[i],
                b.mean[i]
            );
            assert!(ratio.contains(&(sa / sb)), "lag {lag}, {}: std {sa} vs {sb}", l.name(i).unwrap());
        }
    }

    #[test]
    fn marginalising_frames_keeps_the_whole_window_answer() {
        // Measured 0.977–1.000 at lag 4; counting each marginalised frame's observation twice
        // gives 0.887–0.945 on the lengths.
        assert_marginalising_keeps_the_whole_window_answer(4, 0.96..1.04);
    }

    #[test]
    fn windows_of_two_and_three_frames_keep_the_whole_window_answer() {
        // Measured: mean within 0.31σ (lag 2) and 0.12σ (lag 3) of the whole window's, std
        // ratios 0.952–1.009 and 0.968–1.000.
        assert_marginalising_keeps_the_whole_window_answer(2, 0.94..1.04);
        assert_marginalising_keeps_the_whole_window_answer(3, 0.96..1.04);
    }

    #[test]
    fn windows_of_one_to_three_frames_report_finite_positive_definite_beliefs() {
        // Every short window (a lag of 1 has no acceleration among its variables when its
        // only frame is marginalised) solves every frame without a restart, keeps lag − 1
        // frames, and reports a finite mean with a symmetric positive definite covariance.
        for lag in 1..=3 {
            let (mut s, obs) = smoother(lag, 12);
            for (k, o) in obs.iter().enumerate() {
                let e = s.step(o).unwrap();
                assert!(e.mean.iter().all(|v| v.is_finite()), "lag {lag}, frame {k}: mean");
                assert_eq!(e.cov, e.cov.transpose(), "lag {lag}, frame {k}");
                assert!(e.cov.clone().cholesky().is_some(), "lag {lag}, frame {k}: not positive definite");
                assert_eq!(s.window_len(), (k + 1).min(lag - 1), "lag {lag}, frame {k}");
            }
            assert_eq!(s.restarts(), 0, "lag {lag}");
        }
    }

    #[test]
    fn a_one_frame_window_is_an_iterated_filter() {
        // Lag 1: each frame's belief is the Laplace posterior of its own observation under the
        // prediction of the previous frame's belief, and marginalising the frame is the
        // constant-velocity prediction of the reported belief (`noise::predict_in_place`,
        // the filter's). Plain settings (no orbit move, no kept constraints, the absolute
        // acceleration prior) and no constraints: the filter's own model. On this
        // well-observed sequence the estimate then stays inside the filter's ±2σ band
        // (measured: within 0.55σ on the shape, 0.89σ on the pose).
        let (model, _, mean, cov, config, obs) = setup(14);
        let none = ConstraintSet::for_layout(&model.layout());
        let plain = SmootherConfig {
            lag: 1,
            orbit_mean: false,
            scale_invariant_motion: false,
            constrained: false,
            ..SmootherConfig::default()
        };
        let mut s = FixedLagSmoother::new(model, none, mean, cov, config, plain).unwrap();
        let l = s.tracker().layout();
        for (k, o) in obs.iter().enumerate() {
            let e = s.step(o).unwrap();
            let (mut m, mut p) = (e.mean.clone(), e.cov.clone());
            super::super::noise::predict_in_place(&mut m, &mut p, &l, &config.process_noise);
            let w = &s.window;
            // Up to the Gauss–Newton's own tolerance: the marginalisation takes one more step
            // from where the window's iterations stopped (measured 0.06 px at most).
            for i in 0..l.dim() {
                let z = (w.prior_mean[i] - m[i]).abs() / p[(i, i)].sqrt();
                assert!(z < 0.1, "frame {k}, {}: predicted mean {z} σ off", l.name(i).unwrap_or_default());
            }
            // The window's prior information against the predicted covariance: P·I = 1.
            let unit = &p * &w.prior_info;
            assert!((unit - DMatrix::identity(l.dim(), l.dim())).amax() < 1e-5, "frame {k}: predicted covariance");
            let f = s.tracker().estimate();
            for i in 0..l.dim() {
                let z = (e.mean[i] - f.mean[i]).abs() / f.cov[(i, i)].sqrt();
                assert!(z < 2.0, "frame {k}, {}: {z} σ from the filter", l.name(i).unwrap_or_default());
            }
        }
    }

    #[test]
    fn one_wild_line_offset_does_not_take_the_window_with_it() {
        // A segment seen end-on can flip its fitted direction, which flips the sign of its
        // offset ρ: hundreds of σ in one entry. Under the filter's robust loss the window
        // keeps to the other entries; under least squares the shape follows the outlier.
        let frames = 12;
        let (mut clean, obs) = smoother(6, frames);
        let (mut hit, _) = smoother(6, frames);
        let (mut plain, _) = {
            let (model, cons, mean, cov, config, obs) = setup(frames);
            let config = TrackerConfig { robust_threshold: None, ..config };
            (
                FixedLagSmoother::new(
                    model,
                    cons,
                    mean,
                    cov,
                    config,
                    SmootherConfig { lag: 6, ..SmootherConfig::default() },
                )
                .unwrap(),
                obs,
            )
        };
        let (mut a, mut b, mut c) = (None, None, None);
        for (k, o) in obs.iter().enumerate() {
            let mut wild = o.clone();
            if k == 8 {
                let line = wild.axes[1][2].as_mut().expect("axis observed");
                line.rho = -line.rho + 300.0;
            }
            a = Some(clean.step(o).unwrap());
            b = Some(hit.step(&wild).unwrap());
            c = Some(plain.step(&wild).unwrap());
        }
        let (a, b, c) = (a.unwrap(), b.unwrap(), c.unwrap());
        let l = a.layout;
        let moved =
            |e: &Estimate| l.shape().map(|i| (e.mean[i] - a.mean[i]).abs() / a.cov[(i, i)].sqrt()).fold(0.0, f64::max);
        // Measured: 0.56σ robust (the wrapped filter sees the outlier too), 2.93σ without.
        assert!(moved(&b) < 1.0, "robust: the shape moved {} σ", moved(&b));
        assert!(moved(&c) > 3.0 * moved(&b), "least squares moved {} σ, robust {} σ", moved(&c), moved(&b));
    }

    #[test]
    fn with_absolute_motion_the_orbit_mode_is_the_map_at_four_frames_and_a_larger_scale_beyond() {
        // The filter's absolute acceleration prior: along the scale orbit only the priors
        // change, and with 4 frames the volume factor c^(4 + 2·3 − 9 − 1) is 1, so the
        // marginal mode is the MAP itself; with more frames it favours a larger scale
        // (q × √c, lengths × 1/c): the lengths reported shrink.
        let frames = 9;
        // Unconstrained, so that the MAP is stationary along the orbit.
        let absolute =
            SmootherConfig { lag: 20, scale_invariant_motion: false, constrained: false, ..SmootherConfig::default() };
        let (mut orbit, obs) = smoother_with(absolute, frames);
        let (mut map, _) = smoother_with(SmootherConfig { orbit_mean: false, ..absolute }, frames);
        for (k, o) in obs.iter().enumerate() {
            let (a, b) = (orbit.step(o).unwrap(), map.step(o).unwrap());
            let c = orbit.window.orbit_mode();
            let r = a.layout.index_of("r_0_3").unwrap();
            match k + 1 {
                4 => {
                    assert!((c - 1.0).abs() < 1e-6, "4 frames: mode at c = {c}");
                    assert!((a.mean[r] - b.mean[r]).abs() < 1e-4 * b.mean[r]);
                }
                n if n > 4 => {
                    assert!(c > 1.0, "{n} frames: c = {c}");
                    assert!(a.mean[r] < b.mean[r], "{n} frames: r_0_3 {} vs MAP {}", a.mean[r], b.mean[r]);
                    assert!(a.scale > b.scale);
                }
                _ => {}
            }
        }
    }

    #[test]
    fn with_scale_invariant_motion_only_the_first_prior_changes_along_the_orbit() {
        // The relative acceleration prior is exactly invariant along the orbit, so the joint
        // MAP is stationary there under the first state's prior alone, and the volume factor
        // c^(4 − 9 − 1) moves the mode to a smaller scale: the lengths reported grow. An
        // absolute prior (or a wrong normalisation) changes the acceleration cost along the
        // orbit.
        let frames = 9;
        let free = SmootherConfig { lag: 20, constrained: false, ..SmootherConfig::default() };
        let (mut orbit, obs) = smoother_with(free, frames);
        let (mut map, _) = smoother_with(SmootherConfig { orbit_mean: false, ..free }, frames);
        for o in &obs {
            let (a, b) = (orbit.step(o).unwrap(), map.step(o).unwrap());
            let w = &orbit.window;
            if w.len() < 2 {
                continue;
            }
            let accelerations = |c: f64| {
                let t = w.orbit(&w.theta, c);
                w.prior_cost(&t) - w.first_state_cost(&t)
            };
            let a1 = accelerations(1.0);
            assert!(a1 > 0.0);
            for c in [0.6, 0.9, 1.3, 1.9] {
                assert!((accelerations(c) - a1).abs() < 1e-9 * a1, "c = {c}: {} vs {a1}", accelerations(c));
            }
            let c = w.orbit_mode();
            let r = a.layout.index_of("r_0_3").unwrap();
            assert!(c < 1.0, "mode at c = {c}");
            assert!(a.mean[r] > b.mean[r] && a.scale < b.scale);
        }
    }

    #[test]
    fn acceleration_rows_match_finite_differences() {
        // The Gauss–Newton rows of one acceleration term: the gradient −½∇C and, C = r², the
        // matrix JᵀJ = ∇C ∇Cᵀ / (4C), both from central differences of the cost alone.
        let (mut s, obs) = smoother(20, 4);
        for o in &obs {
            s.step(o).unwrap();
        }
        let w = &s.window;
        let theta = w.theta.as_slice().to_vec();
        let (d, m) = w.dims();
        let l = w.model.layout();
        for (i, relative) in [(l.q(1), true), (l.tx(), false), (l.theta(0, 2), false)] {
            let c = d + m + i; // the second frame's acceleration of pose coordinate i
            let n = theta.len();
            let (mut a, mut g) = (DMatrix::zeros(n, n), DVector::zeros(n));
            let cost = w.acceleration_term(&theta, c, i, Some((&mut a, &mut g)));
            let mut grad = DVector::zeros(n);
            for k in 0..n {
                let h = 1e-6 * theta[k].abs().max(1e-3);
                let (mut up, mut down) = (theta.clone(), theta.clone());
                up[k] += h;
                down[k] -= h;
                grad[k] = (w.acceleration_term(&up, c, i, None) - w.acceleration_term(&down, c, i, None)) / (2.0 * h);
            }
            let touched = (0..n).filter(|&k| grad[k].abs() > 1e-12).count();
            assert_eq!(touched, if relative { 5 } else { 1 }, "coordinate {i}");
            let expected = &grad * grad.transpose() / (4.0 * cost);
            for k in 0..n {
                assert!((g[k] + 0.5 * grad[k]).abs() <= 1e-6 * grad.amax(), "coordinate {i}: gradient {k}");
                for j in 0..n {
                    assert!(
                        (a[(k, j)] - expected[(k, j)]).abs() <= 1e-5 * expected.amax(),
                        "coordinate {i}: ({k}, {j})"
                    );
                }
            }
        }
    }

    #[test]
    fn a_restart_continues_from_the_given_belief() {
        let (model, _, mean, cov, config, obs) = setup(6);
        let mut w =
            SmoothingWindow::new(model, &config, SmootherConfig { lag: 3, ..SmootherConfig::default() }, &mean, &cov)
                .unwrap();
        let (m0, c0) = w.push(&obs[0], &mean).unwrap();
        let (m, c) = w.restart_at(&m0, &c0).unwrap();
        assert_eq!((w.len(), w.restarts()), (1, 1));
        // One frame without an observation: the belief is the prior itself.
        assert!((&m - &m0).amax() < 1e-9 * m0.amax(), "mean");
        assert!((&c - &c0).amax() < 1e-9 * c0.amax(), "covariance");
        // And the window goes on from there.
        let (m1, _) = w.push(&obs[1], &m0).unwrap();
        assert!(m1.iter().all(|v| v.is_finite()));
        assert_eq!(w.len(), 2);
        assert!(w.push(&obs[2], &DVector::zeros(3)).is_err(), "a filter mean of the wrong size");
    }

    #[test]
    fn reported_covariances_are_symmetric_positive_definite() {
        let (mut s, obs) = smoother(5, 12);
        for o in &obs {
            let e = s.step(o).unwrap();
            assert_eq!(e.cov, e.cov.transpose());
            assert!(e.cov.clone().cholesky().is_some(), "frame {}", e.frame);
            assert_eq!(e.hypotheses.len(), 1);
            assert!(e.mean.iter().all(|v| v.is_finite()));
        }
        assert_eq!(s.tracker().frame(), 11, "the filter stepped every frame after the first");
    }
}
