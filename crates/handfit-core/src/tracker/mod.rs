//! The constrained EKF tracker with multiple hypotheses (DESIGN.md §7, paper §4–5).
//!
//! Per frame and per hypothesis: predict (constant velocity) → truncate the prediction
//! by the constraints → EKF update with the present entries. Where a segment is
//! ambiguous in depth ([`ambiguity`]), a depth-mirrored hypothesis is spawned and both
//! are updated; hypotheses violating a constraint by more than the rejection threshold
//! are rejected, survivors truncated, weights updated from the innovation likelihood,
//! near-duplicates merged and the count capped. The reported estimate is the most
//! probable hypothesis.
//!
//! [`Tracker::advance`] is the allocation-free core (after warm-up, with one
//! hypothesis); [`Tracker::step`] also builds an [`Estimate`].

pub mod ambiguity;
mod config;
mod curvature;
mod estimate;
mod fixed_scale;
mod fold;
mod fold_gate;
mod hypotheses;
mod nees;
mod noise;
mod rollback;
pub mod smoother;
mod state;
mod update;

use nalgebra::{DMatrix, DVector};

/// Defined beside the observation it describes; this path stays for the tracker's users.
pub use crate::observation::ObsNoise;
pub use config::{CurvatureInflation, FoldScope, LimitFeedback, TrackerConfig, MAX_FIXED_SCALE};
pub use estimate::{Estimate, HypothesisEvent, HypothesisSummary, MixtureBand, ScaleFreeLength, StepDiagnostics};
pub use fixed_scale::FIXED_SCALE_REL_STD;
pub use noise::{ProcessNoise, DEFAULT_SHAPE_NOISE, SHAPE_VARIANCE_FLOOR};
pub use smoother::{FixedLagSmoother, SmootherConfig, SmoothingWindow};
pub(crate) use state::{Hypothesis, SplitSet};
pub use update::UpdateMethod;

use crate::constraints::ConstraintSet;
use crate::error::{CoreError, Result};
use crate::layout::StateLayout;
use crate::measurement::Residuals;
use crate::model::HandModel;
use crate::observation::Observation;
use crate::truncation::{
    truncate_mean, truncate_mostly_outside, truncate_sequential, truncate_violated, would_act, ActedConstraint,
    TruncationWorkspace,
};
use crate::util::clone_with_capacity;

pub use crate::gaussian::SYMMETRY_TOLERANCE;

/// The constrained multiple-hypothesis EKF.
///
/// Cloning keeps the capacity of every internal buffer, so a clone of a warmed-up tracker
/// steps without allocating too.
#[derive(Debug)]
pub struct Tracker {
    model: HandModel,
    layout: StateLayout,
    constraints: ConstraintSet,
    /// Constraints on pose entries (rejection of hypotheses).
    dynamic: SplitSet,
    /// Cut every frame's prediction (the pose constraints, or none).
    every: SplitSet,
    /// Cut the recursion when its mean violates them.
    violated: SplitSet,
    /// Applied once per frame to the linearisation point and the reported belief.
    report: SplitSet,
    config: TrackerConfig,
    /// The flexion angles and their limits, for [`TrackerConfig::fold_correction`] (empty
    /// when off).
    folds: Vec<fold::FlexionBound>,
    lin_mean: DVector<f64>,
    scratch_acted: Vec<ActedConstraint>,
    hyps: Vec<Hypothesis>,
    spare: Vec<Hypothesis>,
    next_id: u64,
    frame: usize,
    trunc_ws: TruncationWorkspace,
    upd_ws: update::UpdateWorkspace,
    events: Vec<HypothesisEvent>,
    last_obs: Observation,
    /// The state before the running operation, put back if it fails ([`rollback`]).
    saved: rollback::Snapshot,
}

impl Clone for Tracker {
    fn clone(&self) -> Self {
        let mut upd_ws = self.upd_ws.clone();
        upd_ws.entries = clone_with_capacity(&self.upd_ws.entries);
        upd_ws.fold.at_point = clone_with_capacity(&self.upd_ws.fold.at_point);
        let mut last_obs = self.last_obs.clone();
        last_obs.joints = clone_with_capacity(&self.last_obs.joints);
        last_obs.axes = clone_with_capacity(&self.last_obs.axes);
        Tracker {
            model: self.model.clone(),
            layout: self.layout,
            constraints: self.constraints.clone(),
            dynamic: self.dynamic.clone(),
            every: self.every.clone(),
            violated: self.violated.clone(),
            report: self.report.clone(),
            config: self.config,
            folds: self.folds.clone(),
            lin_mean: self.lin_mean.clone(),
            scratch_acted: clone_with_capacity(&self.scratch_acted),
            hyps: clone_with_capacity(&self.hyps),
            spare: clone_with_capacity(&self.spare),
            next_id: self.next_id,
            frame: self.frame,
            trunc_ws: self.trunc_ws.clone(),
            upd_ws,
            events: clone_with_capacity(&self.events),
            last_obs,
            saved: self.saved.clone(),
        }
    }
}

/// Checks a user-given mean and covariance for a model: the checks of
/// [`check_gaussian`](crate::gaussian::check_gaussian) (sizes, finite, symmetric, positive
/// definite) and the magnitude bound of
/// [`check_prior_magnitudes`](crate::gaussian::check_prior_magnitudes) (every mean entry and
/// std at most [`MAX_PRIOR_MAGNITUDE`](crate::gaussian::MAX_PRIOR_MAGNITUDE)); returns the
/// covariance made exactly symmetric.
///
/// # Errors
/// [`CoreError::DimensionMismatch`], [`CoreError::NonFinite`],
/// [`CoreError::NotPositiveDefinite`], and [`CoreError::InvalidParameter`] naming an entry
/// beyond the magnitude bound.
pub fn validate_gaussian(layout: &StateLayout, mean: &DVector<f64>, cov: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let d = layout.dim();
    if mean.len() != d {
        return Err(CoreError::dim("initial mean", d, mean.len()));
    }
    let name = |i: usize| layout.name(i).unwrap_or_default();
    let cov = crate::gaussian::check_gaussian("initial", mean, cov, name)?;
    crate::gaussian::check_prior_magnitudes("initial", mean, &cov, name)?;
    Ok(cov)
}

impl Tracker {
    /// Builds a tracker.
    ///
    /// # Errors
    /// - [`CoreError::InvalidModel`] for a bad model;
    /// - [`CoreError::DimensionMismatch`] if the constraints, mean or covariance do not
    ///   fit the model's state dimension;
    /// - [`CoreError::NonFinite`], [`CoreError::NotPositiveDefinite`] for a bad initial
    ///   Gaussian;
    /// - [`CoreError::Infeasible`] for constraints that contradict each other;
    /// - [`CoreError::InvalidParameter`] for a bad setting.
    pub fn new(
        model: HandModel,
        constraints: ConstraintSet,
        mean: DVector<f64>,
        cov: DMatrix<f64>,
        config: TrackerConfig,
    ) -> Result<Self> {
        model.validate()?;
        config.validate()?;
        let layout = model.layout();
        if constraints.dim() != layout.dim() {
            return Err(CoreError::dim("constraint set", layout.dim(), constraints.dim()));
        }
        constraints.check_feasible()?;
        let cov = validate_gaussian(&layout, &mean, &cov)?;
        let s: f64 = layout.quaternion().map(|i| mean[i] * mean[i]).sum();
        if !(s > 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "initial mean q".into(),
                reason: "the quaternion must be non-zero".into(),
                value: s,
            });
        }
        let mut hyp = Hypothesis::new(0, mean, cov);
        if let Some(s0) = config.fixed_scale {
            fixed_scale::enforce_fixed_scale(&mut hyp.mean, &mut hyp.cov, &layout, s0);
        }
        let mut hyps = Vec::with_capacity(2 * config.max_hypotheses);
        hyps.push(hyp);
        let shape_start = layout.shape().start;
        let is_pose = |c: &crate::constraints::ConstraintRef<'_>| c.indices.iter().any(|&i| i < shape_start);
        let dynamic = SplitSet::from_filter(&constraints, is_pose);
        let static_ = SplitSet::from_filter(&constraints, |c| !is_pose(c));
        let (every, violated, report) = match config.pose_limits {
            LimitFeedback::EveryFrame => (dynamic.clone(), static_.clone(), static_),
            LimitFeedback::WhenViolated | LimitFeedback::WhenMostlyOutside => {
                let all = SplitSet::from_filter(&constraints, |_| true);
                (SplitSet::from_filter(&constraints, |_| false), all.clone(), all)
            }
        };
        let folds = if config.fold_correction {
            // With the scale held fixed it is not estimated: nothing to leave alone.
            let scope = match config.fold_scope {
                FoldScope::AllButScale if config.fixed_scale.is_some() => FoldScope::State,
                scope => scope,
            };
            (0..model.finger_count())
                .flat_map(|f| (1..4).map(move |j| (f, layout.theta(f, j))))
                .map(|(f, index)| {
                    let (lower, upper) = constraints.entry_bounds(index);
                    fold::FlexionBound { index, lower, upper, finger: f, scope }
                })
                .filter(|b| b.lower.is_finite() || b.upper.is_finite())
                .collect()
        } else {
            Vec::new()
        };
        let d = layout.dim();
        let mut t = Tracker {
            model,
            layout,
            constraints,
            dynamic,
            every,
            violated,
            report,
            config,
            folds,
            lin_mean: DVector::zeros(d),
            scratch_acted: Vec::new(),
            hyps,
            spare: Vec::new(),
            next_id: 1,
            frame: 0,
            trunc_ws: TruncationWorkspace::default(),
            upd_ws: update::UpdateWorkspace::default(),
            events: Vec::new(),
            last_obs: Observation::empty(),
            saved: rollback::Snapshot::default(),
        };
        t.finish()?;
        Ok(t)
    }

    /// The model.
    pub fn model(&self) -> &HandModel {
        &self.model
    }
    /// The constraint set.
    pub fn constraints(&self) -> &ConstraintSet {
        &self.constraints
    }
    /// The settings.
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }
    /// The state layout.
    pub fn layout(&self) -> StateLayout {
        self.layout
    }
    /// Number of steps taken.
    pub fn frame(&self) -> usize {
        self.frame
    }
    /// Number of live hypotheses.
    pub fn hypothesis_count(&self) -> usize {
        self.hyps.len()
    }
    /// Mean of the most probable hypothesis (with the shape constraints applied).
    #[allow(clippy::misnamed_getters)] // reports the shape-truncated belief, not the recursion's
    pub fn mean(&self) -> &DVector<f64> {
        self.hyps[0].reported_mean()
    }
    /// Covariance of the most probable hypothesis (with the reporting constraints
    /// applied), formed on demand: the per-frame loop keeps only the reported mean and the
    /// cuts' masses, so [`advance`](Self::advance) never pays for this O(d²) copy and cut.
    pub fn cov(&self) -> DMatrix<f64> {
        self.reported_cov_of(&self.hyps[0])
    }

    /// The reported covariance of `h`: its recursive covariance cut by the reporting
    /// constraints in place and in order (`finish` formed the same cuts' mean, bit for bit,
    /// with [`truncate_mean`]).
    fn reported_cov_of(&self, h: &Hypothesis) -> DMatrix<f64> {
        let mut cov = h.cov.clone();
        if h.out_same {
            return cov;
        }
        let mut mean = h.mean.clone();
        let cut = truncate_sequential(
            &mut mean,
            &mut cov,
            &self.report.set,
            self.config.skip,
            &mut TruncationWorkspace::default(),
            &mut Vec::new(),
        );
        // The same cuts already succeeded in `finish` (same operations on the same input);
        // should one fail here all the same, the uncut covariance is the conservative answer.
        if cut.is_err() {
            cov.copy_from(&h.cov);
        } else if let Some(s0) = self.config.fixed_scale {
            // Back onto the manifold, as `finish` put the reported mean.
            fixed_scale::enforce_fixed_scale(&mut mean, &mut cov, &self.layout, s0);
        }
        cov
    }

    /// Applies the reporting constraints (the shape-only ones, and with
    /// [`LimitFeedback::WhenViolated`] also the pose ones) once to every hypothesis'
    /// recursive belief to produce the reported belief, and ranks the hypotheses.
    pub(crate) fn finish(&mut self) -> Result<()> {
        let single = self.hyps.len() == 1;
        for h in &mut self.hyps {
            if !would_act(&h.mean, &h.cov, &self.report.set, self.config.skip) {
                h.out_same = true;
                h.acted_static.clear();
                h.log_z_static = 0.0;
                continue;
            }
            h.out_same = false;
            h.out_mean.copy_from(&h.mean);
            truncate_mean(
                &mut h.out_mean,
                &h.cov,
                &self.report.set,
                self.config.skip,
                &mut self.trunc_ws,
                &mut h.acted_static,
            )?;
            if let Some(s0) = self.config.fixed_scale {
                fixed_scale::project_reported_mean(&mut h.out_mean, &self.layout, s0);
            }
            self.report.renumber(&mut h.acted_static);
            h.log_z_static = if single {
                0.0
            } else {
                h.acted_static.iter().map(|a| crate::truncnorm::log_normal_mass(a.alpha, a.beta)).sum()
            };
        }
        self.hyps.sort_unstable_by(|a, b| (b.log_weight + b.log_z_static).total_cmp(&(a.log_weight + a.log_z_static)));
        Ok(())
    }

    /// The recursion's linearisation point for hypothesis `i`: its prior with the reporting
    /// constraints applied (into `lin_mean`).
    pub(crate) fn linearisation_point(&mut self, i: usize) -> Result<()> {
        let h = &self.hyps[i];
        self.lin_mean.copy_from(&h.mean);
        if !would_act(&h.mean, &h.cov, &self.report.set, self.config.skip) {
            return Ok(());
        }
        truncate_mean(
            &mut self.lin_mean,
            &h.cov,
            &self.report.set,
            self.config.skip,
            &mut self.trunc_ws,
            &mut self.scratch_acted,
        )
    }

    /// Prediction of every hypothesis: `x ← A x`, `P ← A P Aᵀ + U` (and the fixed-scale
    /// projection when the scale is fixed). Increments the frame counter.
    ///
    /// # Errors
    /// [`CoreError::Numerical`] if a reporting cut fails; the tracker is then left as it was
    /// before the call (frame counter included).
    pub fn predict(&mut self) -> Result<()> {
        self.transaction(|t| {
            t.predict_inner();
            t.finish()
        })
    }

    fn predict_inner(&mut self) {
        self.events.clear();
        for h in &mut self.hyps {
            noise::predict_in_place(&mut h.mean, &mut h.cov, &self.layout, &self.config.process_noise);
            if let Some(s0) = self.config.fixed_scale {
                fixed_scale::enforce_fixed_scale(&mut h.mean, &mut h.cov, &self.layout, s0);
            }
            h.acted.clear();
            h.acted_after.clear();
        }
        self.frame += 1;
    }

    /// Truncation of every hypothesis by the constraints (DESIGN.md §6). The probability
    /// mass each cut keeps enters the hypothesis weight.
    ///
    /// # Errors
    /// [`CoreError::Numerical`] if a cut keeps no probability mass; the tracker is then left
    /// as it was before the call.
    pub fn truncate(&mut self) -> Result<()> {
        self.transaction(|t| {
            t.truncate_inner()?;
            t.finish()
        })
    }

    fn truncate_inner(&mut self) -> Result<()> {
        let single = self.hyps.len() == 1;
        let free = self.config.fixed_scale.is_none().then_some(&self.layout);
        for h in &mut self.hyps {
            cut_recursion(
                h,
                false,
                &self.every,
                Some(&self.violated),
                self.config.pose_limits == LimitFeedback::WhenMostlyOutside,
                self.config.skip,
                &mut self.trunc_ws,
                &mut self.scratch_acted,
                free,
                &mut self.upd_ws,
            )?;
            // Weights only matter relative to other hypotheses (a spawned child starts from its
            // parent's weight), so with one hypothesis the constraint masses are not needed.
            if single {
                continue;
            }
            for a in &h.acted {
                h.log_weight += crate::truncnorm::log_normal_mass(a.alpha, a.beta);
            }
        }
        Ok(())
    }

    /// Measurement update of every hypothesis with the present entries of `obs`,
    /// including hypothesis creation, rejection, survivor truncation, weighting, merging
    /// and capping. An empty observation changes nothing.
    ///
    /// # Errors
    /// [`CoreError::DimensionMismatch`] / [`CoreError::NonFinite`] /
    /// [`CoreError::InvalidParameter`] for a bad observation; [`CoreError::Numerical`] on
    /// numerical breakdown. After any error the tracker is exactly as it was before the call.
    pub fn update(&mut self, obs: &Observation) -> Result<()> {
        self.transaction(|t| t.update_in_place(obs, None))
    }

    /// [`update`](Self::update) with measurements beyond the record: `extra` is linearised
    /// with the record's entries at every linearisation point of the (iterated) update. The
    /// record alone decides hypothesis creation and the estimate's observation diagnostics
    /// ([`Estimate`]'s NIS covers the record's entries only).
    ///
    /// # Errors
    /// Those of [`update`](Self::update), and whatever `extra` reports. After any error the
    /// tracker is exactly as it was before the call.
    pub fn update_with(&mut self, obs: &Observation, extra: &dyn Residuals) -> Result<()> {
        self.transaction(|t| t.update_in_place(obs, Some(extra)))
    }

    /// [`update`](Self::update) / [`update_with`](Self::update_with) without the transaction.
    fn update_in_place(&mut self, obs: &Observation, extra: Option<&dyn Residuals>) -> Result<()> {
        obs.validate(self.model.finger_count())?;
        copy_observation(&mut self.last_obs, obs);
        for h in &mut self.hyps {
            h.prior_mean.copy_from(&h.mean);
            h.prior_cov.copy_from(&h.cov);
            h.skipped = 0;
            h.iterations = 0;
            h.log_likelihood = 0.0;
        }
        if !obs.is_empty() || extra.is_some() {
            self.update_hypotheses(obs, extra)?;
        }
        self.finish()
    }

    /// One full step without building an [`Estimate`]: predict → truncate → update.
    /// Allocation free in steady state with one hypothesis.
    ///
    /// # Errors
    /// Those of [`update`](Self::update) and [`truncate`](Self::truncate). After any error
    /// the tracker is exactly as it was before the call: the frame counter, every
    /// hypothesis (mean, covariance, weight), the hypothesis ids, the latest events and
    /// observation, and so the estimate.
    pub fn advance(&mut self, obs: &Observation) -> Result<()> {
        self.advance_transaction(obs, None)
    }

    /// predict → truncate → update (with `extra`) as one transaction.
    fn advance_transaction(&mut self, obs: &Observation, extra: Option<&dyn Residuals>) -> Result<()> {
        obs.validate(self.model.finger_count())?;
        self.transaction(|t| {
            t.predict_inner();
            t.truncate_inner()?;
            t.update_in_place(obs, extra)
        })
    }

    /// [`advance`](Self::advance) with measurements beyond the record ([`update_with`](Self::update_with)).
    ///
    /// # Errors
    /// Those of [`advance`](Self::advance), and whatever `extra` reports. After any error the
    /// tracker is exactly as it was before the call.
    pub fn advance_with(&mut self, obs: &Observation, extra: &dyn Residuals) -> Result<()> {
        self.advance_transaction(obs, Some(extra))
    }

    /// One full step (predict → truncate → update) returning the estimate.
    ///
    /// # Errors
    /// Those of [`advance`](Self::advance); the tracker is then left as it was.
    pub fn step(&mut self, obs: &Observation) -> Result<Estimate> {
        self.advance(obs)?;
        Ok(self.estimate())
    }

    /// [`step`](Self::step) with measurements beyond the record ([`update_with`](Self::update_with)).
    ///
    /// # Errors
    /// Those of [`step`](Self::step), and whatever `extra` reports; the tracker is then left
    /// as it was.
    pub fn step_with(&mut self, obs: &Observation, extra: &dyn Residuals) -> Result<Estimate> {
        self.advance_with(obs, extra)?;
        Ok(self.estimate())
    }

    /// The current estimate: the most probable hypothesis, all hypotheses and the latest
    /// step's diagnostics.
    pub fn estimate(&self) -> Estimate {
        let best = &self.hyps[0];
        let best_cov = self.reported_cov_of(best);
        let (scale, scale_std, scale_free) = estimate::scale_quantities(&self.layout, best.reported_mean(), &best_cov);
        let top = best.log_weight + best.log_z_static;
        let total: f64 = self.hyps.iter().map(|h| (h.log_weight + h.log_z_static - top).exp()).sum();
        let hypotheses = self
            .hyps
            .iter()
            .enumerate()
            .map(|(i, h)| HypothesisSummary {
                id: h.id,
                weight: (h.log_weight + h.log_z_static - top).exp() / total,
                mean: h.reported_mean().clone(),
                cov: if i == 0 { best_cov.clone() } else { self.reported_cov_of(h) },
            })
            .collect();
        Estimate {
            frame: self.frame,
            layout: self.layout,
            mean: best.reported_mean().clone(),
            cov: best_cov,
            scale,
            scale_std,
            scale_free,
            hypotheses,
            diagnostics: self.diagnostics_for(best),
        }
    }

    fn diagnostics_for(&self, h: &Hypothesis) -> StepDiagnostics {
        let mut entries = Vec::new();
        let mut acted = h.acted.clone();
        for a in &h.acted_static {
            if !acted.iter().any(|b| b.index == a.index) {
                acted.push(*a);
            }
        }
        let acted_after = h.acted_after.clone();
        let mut diag = StepDiagnostics {
            acted,
            acted_after_update: acted_after,
            events: self.events.clone(),
            skipped_entries: h.skipped,
            iterations: h.iterations,
            log_likelihood: h.log_likelihood,
            ..StepDiagnostics::default()
        };
        if self.last_obs.is_empty()
            || crate::measurement::linearize_into(&self.model, h.prior_mean.as_slice(), &self.last_obs, &mut entries)
                .is_err()
        {
            return diag;
        }
        let k = entries.len();
        let d = self.layout.dim();
        let mut ph = DMatrix::<f64>::zeros(d, k);
        for (c, e) in entries.iter().enumerate() {
            for (i, v) in e.row.entries() {
                for r in 0..d {
                    ph[(r, c)] += h.prior_cov[(r, i)] * v;
                }
            }
        }
        let mut s = DMatrix::<f64>::zeros(k, k);
        for (a, ea) in entries.iter().enumerate() {
            for b in 0..k {
                s[(a, b)] = ea.row.entries().map(|(i, v)| v * ph[(i, b)]).sum();
            }
            let r = ea.std.unwrap_or_else(|| self.config.obs_noise.std_for(&ea.id));
            s[(a, a)] += r * r;
        }
        let s = (&s + s.transpose()) * 0.5;
        let nu = DVector::from_iterator(k, entries.iter().map(|e| e.innovation()));
        diag.nis = s.clone().cholesky().map(|c| nu.dot(&c.solve(&nu))).unwrap_or(f64::NAN);
        diag.entries = entries.iter().map(|e| e.id).collect();
        diag.innovation = nu;
        diag.innovation_cov = s;
        diag
    }

    /// Replaces the belief by a single hypothesis N(mean, cov) (validated as in [`new`](Self::new)).
    ///
    /// # Errors
    /// Those of [`validate_gaussian`]; [`CoreError::Numerical`] if a reporting cut of the
    /// new belief fails. After an error the tracker is as it was before the call.
    pub fn reset(&mut self, mean: DVector<f64>, cov: DMatrix<f64>) -> Result<()> {
        let cov = validate_gaussian(&self.layout, &mean, &cov)?;
        self.transaction(|t| t.reset_in_place(&mean, &cov))
    }

    /// [`reset`](Self::reset) of a validated belief, without its transaction.
    fn reset_in_place(&mut self, mean: &DVector<f64>, cov: &DMatrix<f64>) -> Result<()> {
        while self.hyps.len() > 1 {
            if let Some(h) = self.hyps.pop() {
                self.spare.push(h);
            }
        }
        let h = &mut self.hyps[0];
        h.mean.copy_from(mean);
        h.cov.copy_from(cov);
        h.log_weight = 0.0;
        if let Some(s0) = self.config.fixed_scale {
            fixed_scale::enforce_fixed_scale(&mut h.mean, &mut h.cov, &self.layout, s0);
        }
        self.events.clear();
        self.finish()
    }
}

/// Cuts a hypothesis' recursive belief: every time by `every`, then (if given) by the
/// constraints of `violated` its mean violates (with `mostly_outside`, also by those that
/// hold less than half its mass, [`truncate_mostly_outside`]). The cuts that acted, in the user's
/// numbering, go to `h.acted` (a prediction's) or `h.acted_after` (a survivor's, `after`).
/// With the scale free (`free_scale` given) the covariance's scale direction follows the
/// mean ([`update::with_scale_transport`]; `upd` is its scratch).
#[allow(clippy::too_many_arguments)] // disjoint fields of the tracker, borrowed separately
fn cut_recursion(
    h: &mut Hypothesis,
    after: bool,
    every: &SplitSet,
    violated: Option<&SplitSet>,
    mostly_outside: bool,
    skip: f64,
    ws: &mut TruncationWorkspace,
    scratch: &mut Vec<ActedConstraint>,
    free_scale: Option<&StateLayout>,
    upd: &mut update::UpdateWorkspace,
) -> Result<()> {
    let acted = if after { &mut h.acted_after } else { &mut h.acted };
    update::with_scale_transport(free_scale, upd, &mut h.mean, &mut h.cov, |mean, cov| {
        truncate_sequential(mean, cov, &every.set, skip, ws, acted)?;
        every.renumber(acted);
        if let Some(violated) = violated {
            if mostly_outside {
                truncate_mostly_outside(mean, cov, &violated.set, skip, ws, scratch)?;
            } else {
                truncate_violated(mean, cov, &violated.set, skip, ws, scratch)?;
            }
            violated.renumber(scratch);
            // Room for every constraint, so later frames never grow the list.
            acted.reserve(every.set.len() + violated.set.len());
            acted.extend_from_slice(scratch);
        }
        Ok(())
    })
}

fn copy_observation(dst: &mut Observation, src: &Observation) {
    dst.wrist = src.wrist;
    dst.joints.clear();
    dst.joints.extend_from_slice(&src.joints);
    dst.axes.clear();
    dst.axes.extend_from_slice(&src.axes);
    dst.palm_lines = src.palm_lines;
}

#[cfg(test)]
mod tests;
