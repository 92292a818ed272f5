//! A step that fails part-way leaves the tracker (and the smoother around it) exactly as it
//! was before the call: predict → truncate → update is one transaction.
//!
//! The failure provoked here is real: a per-entry noise std of 1e200 is positive and
//! finite, so the observation validates, but its square overflows and the update stops with
//! "innovation variance … is inf" after the prediction, the truncation and the update of
//! the entries before it have changed the belief.

use crate::common::*;
use handfit::core::error::CoreError;
use handfit::core::measurement::{Residuals, ScalarEntry};
use handfit::core::model::HandModel;
use handfit::core::observation::Observation;
use handfit::core::sim::Simulator;
use handfit::core::tracker::{FixedLagSmoother, SmootherConfig, Tracker, TrackerConfig};
use nalgebra::{DMatrix, DVector};
use std::cell::Cell;

/// A std that validates (positive, finite) but whose square overflows.
const OVERFLOWING_STD: f64 = 1e200;

/// `obs` with the std of its last present line entry made [`OVERFLOWING_STD`], so that
/// the entries before it are processed first.
fn poisoned(obs: &Observation) -> Observation {
    let mut o = obs.clone();
    let last = o
        .palm_lines
        .iter_mut()
        .rev()
        .chain(o.axes.iter_mut().rev().flat_map(|a| a.iter_mut().rev()))
        .find_map(Option::as_mut)
        .expect("the simulated observation has a line");
    last.std_rho = Some(OVERFLOWING_STD);
    o
}

fn bits(m: &DMatrix<f64>) -> Vec<u64> {
    m.iter().map(|v| v.to_bits()).collect()
}

fn vbits(v: &DVector<f64>) -> Vec<u64> {
    v.iter().map(|v| v.to_bits()).collect()
}

/// A tracker and simulator with the palm facing the camera (where the depth-ambiguous
/// segments spawn mirrored hypotheses), as in the ambiguity test.
fn facing_camera(max_hypotheses: usize) -> (Tracker, Simulator) {
    let AtTruth { model, cons, sim, mean, cov, config } = start_at_truth(3, facing_camera_motion());
    let config = TrackerConfig { max_hypotheses, ..config };
    (Tracker::new(model, cons, mean, cov, config).unwrap(), sim)
}

/// Asserts that `t` is bit for bit the state `before` describes.
fn assert_unchanged(t: &Tracker, before: &Tracker) {
    assert_eq!(t.frame(), before.frame(), "frame");
    assert_eq!(t.hypothesis_count(), before.hypothesis_count(), "hypothesis count");
    assert_eq!(vbits(t.mean()), vbits(before.mean()), "mean");
    assert_eq!(bits(&t.cov()), bits(&before.cov()), "covariance");
    // Every hypothesis (ids, weights, means, covariances) and the latest diagnostics.
    assert_eq!(format!("{:?}", t.estimate()), format!("{:?}", before.estimate()), "estimate");
}

/// Steps `t` and an untouched copy `before` with the same next frames and asserts they stay
/// identical (hidden state such as the next hypothesis id and the last observation).
fn assert_continues_alike(t: &mut Tracker, before: &mut Tracker, sim: &mut Simulator, frames: usize) {
    for _ in 0..frames {
        let obs = sim.next_frame().observation;
        let (a, b) = (t.step(&obs).unwrap(), before.step(&obs).unwrap());
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "the step after the failed one");
    }
}

#[test]
fn a_step_failing_in_the_update_leaves_the_tracker_bit_for_bit_unchanged() {
    let (mut t, mut sim) = facing_camera(1);
    for _ in 0..5 {
        t.step(&sim.next_frame().observation).unwrap();
    }
    let mut before = t.clone();
    let bad = poisoned(&sim.next_frame().observation);
    bad.validate(2).expect("the crafted observation is valid");
    let e = t.step(&bad).unwrap_err();
    assert!(matches!(e, CoreError::Numerical { .. }) && e.to_string().contains("innovation variance"), "{e}");
    assert_unchanged(&t, &before);
    let e = t.advance(&bad).unwrap_err();
    assert!(matches!(e, CoreError::Numerical { .. }), "{e}");
    assert_unchanged(&t, &before);
    // `update` alone (no prediction) as well.
    assert!(matches!(t.update(&bad), Err(CoreError::Numerical { .. })));
    assert_unchanged(&t, &before);
    assert_continues_alike(&mut t, &mut before, &mut sim, 3);
}

#[test]
fn a_failed_step_with_several_hypotheses_restores_them_and_their_ids() {
    let (mut t, mut sim) = facing_camera(4);
    let mut frames = 0;
    while t.hypothesis_count() < 2 {
        t.step(&sim.next_frame().observation).unwrap();
        frames += 1;
        assert!(frames < 60, "no second hypothesis within 60 frames");
    }
    let mut before = t.clone();
    let e = t.step(&poisoned(&sim.next_frame().observation)).unwrap_err();
    assert!(matches!(e, CoreError::Numerical { .. }), "{e}");
    assert_unchanged(&t, &before);
    assert_continues_alike(&mut t, &mut before, &mut sim, 10);
}

#[test]
fn a_smoother_step_that_fails_changes_nothing() {
    let (t, mut sim) = facing_camera(1);
    let sc = SmootherConfig { lag: 4, ..SmootherConfig::default() };
    let (mean, cov) = (t.mean().clone(), t.cov());
    let mut s = FixedLagSmoother::new(t.model().clone(), t.constraints().clone(), mean, cov, *t.config(), sc).unwrap();
    for _ in 0..6 {
        s.step(&sim.next_frame().observation).unwrap();
    }
    let mut before = s.clone();
    let e = s.step(&poisoned(&sim.next_frame().observation)).unwrap_err();
    assert!(matches!(e, CoreError::Numerical { .. }), "{e}");
    assert_unchanged(s.tracker(), before.tracker());
    assert_eq!(s.window_len(), before.window_len(), "window length");
    assert_eq!((s.restarts(), s.last_iterations()), (before.restarts(), before.last_iterations()));
    assert_eq!(format!("{:?}", s.estimate()), format!("{:?}", before.estimate()), "smoothed estimate");
    for _ in 0..3 {
        let obs = sim.next_frame().observation;
        let (a, b) = (s.step(&obs).unwrap(), before.step(&obs).unwrap());
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "the smoother's step after the failed one");
    }
}

/// Residuals that add nothing but fail from their `fail_at`-th linearisation on (counting
/// from 0), so that the iterated update has already moved the belief with the record's
/// entries when they fail at call 1.
struct FailingResiduals {
    fail_at: usize,
    calls: Cell<usize>,
}

impl FailingResiduals {
    fn new(fail_at: usize) -> Self {
        FailingResiduals { fail_at, calls: Cell::new(0) }
    }
}

impl Residuals for FailingResiduals {
    fn linearise_append(
        &self,
        _model: &HandModel,
        _x: &[f64],
        _out: &mut Vec<ScalarEntry>,
    ) -> handfit::core::error::Result<()> {
        let k = self.calls.get();
        self.calls.set(k + 1);
        if k >= self.fail_at {
            return Err(CoreError::Numerical { stage: "test residuals".into(), reason: format!("call {k}") });
        }
        Ok(())
    }
}

#[test]
fn the_with_variants_that_fail_leave_the_tracker_bit_for_bit_unchanged() {
    let (mut t, mut sim) = facing_camera(4);
    for _ in 0..5 {
        t.step(&sim.next_frame().observation).unwrap();
    }
    let mut before = t.clone();
    let obs = sim.next_frame().observation;
    let is_ours = |e: &CoreError| matches!(e, CoreError::Numerical { stage, .. } if stage == "test residuals");
    // Failing at the first linearisation: after the prediction and the truncation.
    let e = t.step_with(&obs, &FailingResiduals::new(0)).unwrap_err();
    assert!(is_ours(&e), "{e}");
    assert_unchanged(&t, &before);
    let e = t.advance_with(&obs, &FailingResiduals::new(0)).unwrap_err();
    assert!(is_ours(&e), "{e}");
    assert_unchanged(&t, &before);
    // Failing at the second linearisation of the iterated update: the first pass has
    // updated the belief with the record's entries by then.
    let late = FailingResiduals::new(1);
    let e = t.step_with(&obs, &late).unwrap_err();
    assert!(is_ours(&e) && late.calls.get() >= 2, "{e}");
    assert_unchanged(&t, &before);
    let late = FailingResiduals::new(1);
    let e = t.update_with(&obs, &late).unwrap_err();
    assert!(is_ours(&e) && late.calls.get() >= 2, "{e}");
    assert_unchanged(&t, &before);
    // A poisoned record with residuals that never fail: the record's own failure.
    let e = t.step_with(&poisoned(&obs), &FailingResiduals::new(usize::MAX)).unwrap_err();
    assert!(matches!(e, CoreError::Numerical { .. }) && !is_ours(&e), "{e}");
    assert_unchanged(&t, &before);
    assert_continues_alike(&mut t, &mut before, &mut sim, 3);
}
