//! One full tracker step, `Tracker::advance` (predict → truncate → update with the paper's
//! observation set), on frames streamed from the simulator after the warm-up.
//!
//! - `step/*`: one hypothesis, the default (iterated) update;
//! - `step_ekf/*`: one hypothesis, the paper's plain EKF update (one linearisation);
//! - `step_estimate/*`: `Tracker::step`, i.e. `step/*` plus building the `Estimate` (what
//!   the Python `Tracker.step` wraps);
//! - `step_hyp/two_finger`: two live hypotheses (palm facing the camera, see
//!   [`two_hypothesis_steps`]);
//! - `step_curvature/{off,full,fingers}`: `step/two_finger`'s update with each form of
//!   `TrackerConfig::curvature_inflation`, the palm facing the camera.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{BatchSize, Bencher, Criterion, SamplingMode};
use handfit::core::observation::Observation;
use handfit::core::tracker::{CurvatureInflation, Tracker, TrackerConfig, UpdateMethod};

use crate::setup::{palm_facing_camera, scenario, scenario_with, tracker_config, Hand, Scenario};

/// How one frame is stepped.
#[derive(Clone, Copy)]
enum Call {
    /// `Tracker::advance`.
    Advance,
    /// `Tracker::step` (advance and build the estimate).
    Step,
}

/// `step/*`, `step_ekf/*`, `step_estimate/*`, `step_curvature/*`, `step_hyp/two_finger`.
pub fn benches(c: &mut Criterion) {
    let groups = [
        ("step", UpdateMethod::default(), Call::Advance),
        ("step_ekf", UpdateMethod::Ekf, Call::Advance),
        ("step_estimate", UpdateMethod::default(), Call::Step),
    ];
    for (group_name, update, call) in groups {
        let mut group = c.benchmark_group(group_name);
        // Frames differ in cost (the iterated update relinearises one to three times):
        // equal-length windows per sample keep the samples comparable.
        group.sampling_mode(SamplingMode::Flat);
        for hand in [Hand::Two, Hand::Five] {
            let s = scenario(hand, update, 1);
            group.bench_function(hand.id(), |b| stream_steps(b, &s, call));
        }
        group.finish();
    }

    // The curvature inflation's forms on the palm-facing-camera sequence, in one group so
    // that their ratio comes from one run.
    let mut group = c.benchmark_group("step_curvature");
    group.sampling_mode(SamplingMode::Flat);
    for (id, form) in [
        ("off", CurvatureInflation::Off),
        ("full", CurvatureInflation::Full),
        ("fingers", CurvatureInflation::Fingers),
        ("fingers_damped", CurvatureInflation::FingersDamped),
    ] {
        let config = TrackerConfig { curvature_inflation: form, ..tracker_config(UpdateMethod::default(), 4) };
        let s = scenario_with(Hand::Two, palm_facing_camera(), config);
        group.bench_function(id, |b| stream_steps(b, &s, Call::Advance));
    }
    group.finish();

    let steps = two_hypothesis_steps();
    let mut group = c.benchmark_group("step_hyp");
    let mut next = 0;
    group.bench_function(Hand::Two.id(), |b| {
        b.iter_batched(
            || {
                let (tracker, obs) = &steps[next % steps.len()];
                next += 1;
                (tracker.clone(), obs)
            },
            |(mut tracker, obs)| {
                tracker.advance(black_box(obs)).expect("two-hypothesis step");
                tracker
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

/// Times `iters` consecutive `advance` (or `step`) calls on the scenario's frames.
///
/// The stream continues across criterion's samples (a cursor into the recorded frames), so
/// every sample times a window of consecutive frames and, over a run, every frame counts
/// alike; with flat sampling the windows have equal length. When the recorded frames run
/// out, the warmed-up tracker is cloned again outside the measurement and its first frame
/// is stepped untimed, so the clone's scratch buffers settle outside it too.
fn stream_steps(b: &mut Bencher<'_>, s: &Scenario, call: Call) {
    let fresh = || {
        let mut tracker = s.tracker.clone();
        tracker.advance(&s.frames[0]).expect("untimed first step");
        tracker
    };
    let mut tracker = fresh();
    let mut next = 1;
    b.iter_custom(|iters| {
        let mut total = Duration::ZERO;
        let mut left = iters as usize;
        while left > 0 {
            if next == s.frames.len() {
                tracker = fresh();
                next = 1;
            }
            let n = left.min(s.frames.len() - next);
            let start = Instant::now();
            for obs in &s.frames[next..next + n] {
                match call {
                    Call::Advance => tracker.advance(black_box(obs)).expect("step"),
                    Call::Step => drop(black_box(tracker.step(black_box(obs)).expect("step"))),
                }
            }
            total += start.elapsed();
            next += n;
            left -= n;
        }
        total
    });
}

/// Tracker states with two live hypotheses, each with the next observation, such that two
/// hypotheses are still alive after that step (cap 2, so no third is tried).
///
/// The palm faces the camera (`setup::palm_facing_camera`), so a flexion becomes
/// depth-ambiguous now and then and the tracker carries the mirrored branch for a few
/// frames; the steps with two hypotheses before and after are collected from the recorded
/// frames. About one step in ten qualifies with the shared seed.
pub fn two_hypothesis_steps() -> Vec<(Tracker, Observation)> {
    let s = scenario_with(Hand::Two, palm_facing_camera(), tracker_config(UpdateMethod::default(), 2));
    let mut tracker = s.tracker;
    let mut steps = Vec::new();
    for obs in s.frames {
        let before = (tracker.hypothesis_count() == 2).then(|| tracker.clone());
        tracker.advance(&obs).expect("facing-camera step");
        if let Some(t) = before.filter(|_| tracker.hypothesis_count() == 2) {
            steps.push((t, obs));
        }
    }
    assert!(steps.len() >= 5, "only {} two-hypothesis steps in the facing-camera sequence", steps.len());
    steps
}
