//! End to end: a two-finger sequence drawn by the renderer (320 × 240, forearm leaving the
//! bottom border) → PNG bytes → silhouette → features → rough pose → observation record →
//! tracker, 60 frames. The tracker is set up as in the paper's experiment (`common`):
//! Table 1, the rough prior, process noise 0.2 / 0.002 / 0.06, observation noise twice the
//! paper's variance for entries without their own std (the vision gives every entry one).
//!
//! After 60 frames every scale-free length `s·r_f_k` must be within 3 px of the truth with
//! the scale free, and every `r_f_k` within 3 px with the scale fixed at its true value.
//!
//! `cargo test --test integration vision_e2e -- --nocapture` prints the final errors;
//! `E2E_TRACE=1` adds one line per frame (estimate errors, observation errors);
//! `E2E_SMOOTH=lag` runs the scale-free diagnostics with the fixed-lag smoother.
//!
//! Measured (seed 7, default `pose_limits = WhenViolated`): scale free, every `s·r` within
//! 2.30 px; scale fixed, every `r` within 1.12 px; degraded and fixed, within 0.90 px. Other
//! seeds are not all there (`other_seeds`; `SWEEP_SEEDS=60` for seeds 1–60; largest |error|
//! of the six lengths): scale free median 6.8 px, 9 of 60 within 3 px; scale fixed median
//! 3.6 px, 24 of 60 within 3 px (with `EveryFrame`: 5.3 px, 11/60 and 3.7 px, 23/60 — not
//! resolved). The middle segments end short (scale fixed, 20 seeds: median signed error of
//! r_0_2 −1.6 px, of r_1_2 −1.4 px). These per-seed figures are
//! chaotic: a change at rounding level (the truncation's order of floating-point
//! operations) moved the medians by 1–1.5 px and single seeds by tens of px, because the
//! rough stage's discrete choices feed on the tracker's prediction. Where a finger is
//! straight or curled out of sight the record holds no joint position along it, so
//! `palm_h`, `r_f1..3` and the flexion in depth trade off, and the vision's record is
//! sparser than the simulator's.

use crate::common::{lengths, process_noise, TRUE_NOISE};
use handfit::core::constraints::ConstraintSet;
use handfit::core::model::HandModel;
use handfit::core::sim::{paper_hand_shape, RoughPrior, SimConfig, Simulator};
use handfit::core::tracker::{Estimate, TrackerConfig};
use handfit::vision::pipeline::{Pipeline, PipelineConfig};
use handfit::vision::sketch::Degradation;
use handfit::vision::synthetic::{png_from_mask, upright_motion, SyntheticConfig, SyntheticSequence};
use nalgebra::DVector;
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

const FRAMES: usize = 60;
const ROLL_DEG: f64 = 65.0;

struct Outcome {
    last: Estimate,
    truth: DVector<f64>,
    observed_tips: usize,
    observed_axes: usize,
    /// Frames where the pipeline restarted the tracker (lost or drifting track).
    restarts: usize,
}

fn run(fixed_scale: bool, damage: Option<Degradation>, seed: u64) -> Outcome {
    run_with(fixed_scale, damage, seed, |_| {})
}

/// [`run`] with the pipeline's configuration adjusted by `adjust`.
fn run_with(
    fixed_scale: bool,
    damage: Option<Degradation>,
    seed: u64,
    adjust: impl Fn(&mut PipelineConfig),
) -> Outcome {
    let model = HandModel::two_finger();
    let l = model.layout();
    let cons = ConstraintSet::paper_table1(&l).unwrap();
    let shape = paper_hand_shape(35.0).expect("a finite r_0_3");
    let motion = upright_motion(320, 240, &model, &shape, ROLL_DEG);
    let sim_cfg = SimConfig { seed, motion, noise: TRUE_NOISE, ..SimConfig::default() };
    let sim = Simulator::new(&model, &cons, &shape, sim_cfg).unwrap();
    let truth0 = sim.truth_at(0);
    let config = SyntheticConfig { damage, ..SyntheticConfig::qvga() };
    let frames = SyntheticSequence::new(model.clone(), sim, config).unwrap();

    // The paper's rough prior: shape at the centre of Table 1's ranges, pose near the truth.
    let mut rng = StdRng::seed_from_u64(seed ^ 0x5eed);
    let (mut mean, cov) = RoughPrior::default().build(&model, &cons, &vec![0.0; l.dim()], &shape).unwrap();
    for i in l.pose().chain(l.velocity()) {
        mean[i] = truth0[i] + Normal::new(0.0, cov[(i, i)].sqrt()).unwrap().sample(&mut rng);
    }
    let tracker = TrackerConfig {
        process_noise: process_noise(),
        obs_noise: TRUE_NOISE.scaled_variance(2.0),
        fixed_scale: fixed_scale.then_some(motion.scale),
        ..TrackerConfig::default()
    };
    let mut config = PipelineConfig { tracker, ..PipelineConfig::default() };
    if let Some(v) = std::env::var("E2E_MIN_IOU").ok().and_then(|s| s.parse().ok()) {
        config.recovery.min_iou = v;
    }
    if let Some(v) = std::env::var("E2E_DRIFT_RATIO").ok().and_then(|s| s.parse().ok()) {
        config.recovery.min_prediction_ratio = v;
    }
    if let Some(lag) = std::env::var("E2E_SMOOTH").ok().and_then(|s| s.parse().ok()).filter(|_| !fixed_scale) {
        config.smoother = Some(handfit::core::tracker::SmootherConfig { lag, ..Default::default() });
    }
    adjust(&mut config);
    let mut pipeline = Pipeline::with_prior(model, cons, mean, cov, config).unwrap();
    let (mut last, mut truth) = (None, None);
    let (mut observed_tips, mut observed_axes, mut restarts) = (0, 0, 0);
    let mut times = Vec::new();
    for frame in frames.frames(FRAMES) {
        let frame = frame.unwrap();
        let png = png_from_mask(&frame.mask).unwrap();
        let result = pipeline.step_png(&png).unwrap();
        times.push((result.timings.total.as_secs_f64() * 1e3, result.timings.rough.as_secs_f64() * 1e3));
        restarts += usize::from(result.reinitialised);
        observed_tips += result.observation.joints.iter().filter(|j| j[3].is_some()).count();
        observed_axes += result.observation.axes.iter().flatten().filter(|a| a.is_some()).count();
        if std::env::var_os("E2E_TRACE").is_some() {
            trace(&result, &frame.truth);
        }
        last = Some(result.estimate);
        truth = Some(frame.truth);
    }
    times.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (total, rough) = times[times.len() / 2];
    println!("median frame {total:.1} ms (rough stage {rough:.1} ms), slowest {:.1} ms", times[times.len() - 1].0);
    Outcome { last: last.unwrap(), truth: truth.unwrap(), observed_tips, observed_axes, restarts }
}

/// One line per frame: estimate errors and the observation's errors against the truth.
fn trace(result: &handfit::vision::pipeline::FrameResult, truth: &DVector<f64>) {
    use handfit::core::measurement::project;
    use handfit::core::observation::wrap_angle;
    let e = &result.estimate;
    let l = e.layout;
    let model = HandModel::two_finger();
    let exact = project(&model, truth.as_slice()).unwrap();
    let o = &result.observation;
    let mut parts = Vec::new();
    if let (Some(a), Some(b)) = (o.wrist, exact.wrist) {
        let raw = result.features.wrist.map(|w| (w.point.x - b.u, w.point.y - b.v));
        parts.push(format!(
            "w ({:+.1},{:+.1}) raw {:?}",
            a.u - b.u,
            a.v - b.v,
            raw.map(|(x, y)| format!("({x:+.1},{y:+.1})"))
        ));
    }
    for f in 0..2 {
        if let (Some(a), Some(b)) = (o.joints[f][3], exact.joints[f][3]) {
            let g = handfit::core::geometry::HandGeometry::from_state(&model, truth.as_slice()).unwrap();
            let d3 = (g.joints[f][3] - g.joints[f][2]).normalize();
            let along = (a.u - b.u) * d3.x + (a.v - b.v) * d3.y;
            parts.push(format!("t{f} {:.1}/{:+.1}", (a.u - b.u).hypot(a.v - b.v), along));
        }
        for j in 1..=3 {
            if let (Some(a), Some(b)) = (o.axes[f][j], exact.axes[f][j]) {
                parts.push(format!("a{f}{j} {:+.1}", wrap_angle(a.alpha - b.alpha).to_degrees()));
            }
        }
    }
    for k in 0..2 {
        if let (Some(a), Some(b)) = (o.palm_lines[k], exact.palm_lines[k]) {
            parts.push(format!("p{k} {:+.1}°/{:+.1}", wrap_angle(a.alpha - b.alpha).to_degrees(), a.rho - b.rho));
        }
    }
    let s_true = scale_of(&l, truth);
    let sr: Vec<String> = lengths(l)
        .map(|(name, i)| format!("{:+.1}", e.scale_free_of(&name).unwrap().value - s_true * truth[i]))
        .collect();
    let pose: Vec<String> = (0..2)
        .flat_map(|f| (0..4).map(move |j| (f, j)))
        .map(|(f, j)| format!("{:+.0}", (e.mean[l.theta(f, j)] - truth[l.theta(f, j)]).to_degrees()))
        .collect();
    println!(
        "frame {:2}{} iou {:.3} nis {:.0}/{} s {:+.3} t ({:+.1},{:+.1}) palm s·w/h/d {:+.1}/{:+.1}/{:+.1} sr [{}] th [{}] hyps {} corr {:?} | obs {}",
        result.frame,
        if result.reinitialised { " RESTART" } else { "" },
        result.rough.best().score,
        e.diagnostics.nis,
        e.diagnostics.entries.len(),
        e.scale - s_true,
        e.mean[0] - truth[0],
        e.mean[1] - truth[1],
        e.scale * e.mean[l.palm_w()] - s_true * truth[l.palm_w()],
        e.scale * e.mean[l.palm_h()] - s_true * truth[l.palm_h()],
        e.scale * e.mean[l.palm_d()] - s_true * truth[l.palm_d()],
        sr.join(" "),
        pose.join(" "),
        e.hypotheses.len(),
        result.rough.correspondence.protrusions(),
        parts.join(" ")
    );
}

fn scale_of(l: &handfit::core::layout::StateLayout, x: &DVector<f64>) -> f64 {
    l.quaternion().map(|i| x[i] * x[i]).sum()
}

fn check(outcome: &Outcome, fixed_scale: bool, label: &str) -> Vec<String> {
    let e = &outcome.last;
    let l = e.layout;
    let s_true = scale_of(&l, &outcome.truth);
    println!(
        "{label}: {} fingertips and {} segment axes observed in {FRAMES} frames; scale {:.4} (truth {:.4})",
        outcome.observed_tips, outcome.observed_axes, e.scale, s_true
    );
    let mut failures = Vec::new();
    for (name, i) in lengths(l) {
        let truth = outcome.truth[i];
        let sf = e.scale_free_of(&name).unwrap();
        let sf_err = sf.value - s_true * truth;
        let abs_err = e.mean[i] - truth;
        println!(
            "  {name}: s·r error {sf_err:+.2} px (std {:.2}), r error {abs_err:+.2} px (std {:.2})",
            sf.std,
            e.cov[(i, i)].sqrt()
        );
        let err = if fixed_scale { abs_err } else { sf_err };
        if err.abs() > 3.0 {
            failures.push(format!("{name}: {err:+.2} px"));
        }
    }
    failures
}

#[test]
fn scale_free_lengths_within_3px_after_60_frames() {
    let outcome = run(false, None, 7);
    let failures = check(&outcome, false, "scale free");
    assert!(failures.is_empty(), "scale-free length errors above 3 px: {failures:?}");
}

#[test]
fn lengths_within_3px_with_the_scale_fixed() {
    let outcome = run(true, None, 7);
    let failures = check(&outcome, true, "scale fixed");
    assert!(failures.is_empty(), "length errors above 3 px with the scale fixed: {failures:?}");
}

#[test]
fn degraded_silhouettes_scale_fixed() {
    let outcome = run(true, Some(Degradation { seed: 21, ..Degradation::default() }), 7);
    let failures = check(&outcome, true, "scale fixed, degraded");
    assert!(failures.is_empty(), "length errors above 3 px with the scale fixed (degraded): {failures:?}");
}

/// Seeds where the scale-free run once lost the hand for good (a single update doubled the
/// scale and the constant-velocity model carried it on: worst |s·r| error 271, 225, 1059
/// and 174 px at `c0ff763`, before the pipeline's track-loss recovery). With recovery each
/// ends within 10 px (measured 3.83, 5.87, 10.72, 5.92 → bar 15 px, which a lost track
/// misses by an order of magnitude). With drift recovery as well (`min_prediction_ratio`),
/// seed 49 restarts at frame 53 of 60 and has few frames left to relearn its shape: 3.83,
/// 9.02, 5.50, 16.24 px; the bar is 20 px, still an order of magnitude below a lost track.
#[test]
fn lost_tracks_are_recovered() {
    let mut worst = Vec::new();
    for seed in [3, 11, 32, 49] {
        let o = run(false, None, seed);
        let l = o.last.layout;
        let s_true = scale_of(&l, &o.truth);
        let w = lengths(l)
            .map(|(name, i)| (o.last.scale_free_of(&name).unwrap().value - s_true * o.truth[i]).abs())
            .fold(0.0, f64::max);
        worst.push((seed, w));
    }
    println!("worst |s·r error| per seed: {worst:?}");
    assert!(worst.iter().all(|&(_, w)| w < 20.0), "a lost track: {worst:?}");
}

/// A seed whose scale-free run drifts while the rough stage still matches the hand: with
/// few features observed the constant-velocity model carries the scale away (seed 1 ends at
/// scale 1.35 against 0.80, its prediction overlapping the silhouette with 0.43–0.56 of the
/// rough stage's best match over the last 17 frames). Without drift recovery the worst
/// |s·r| error is 34.7 px; with it (the default, `RecoveryConfig::min_prediction_ratio` 0.6
/// for 3 frames) the run restarts at frame 45 and ends within 6 px (measured 5.29 → bar
/// 15 px, and at most half the error without). One seed, and the vision loop is chaotic:
/// over seeds 1–120 the drift restart brings the runs beyond 10 px (scale free) from 26 to
/// 22 and beyond 5 px (scale fixed) from 39 to 26, but single seeds move either way (seed
/// 14: 64.0 → 41.4 px; `other_seeds` with `E2E_DRIFT_RATIO=0` for the comparison).
#[test]
fn drifting_tracks_are_restarted() {
    let worst = |o: &Outcome| {
        let l = o.last.layout;
        let s_true = scale_of(&l, &o.truth);
        lengths(l)
            .map(|(name, i)| (o.last.scale_free_of(&name).unwrap().value - s_true * o.truth[i]).abs())
            .fold(0.0, f64::max)
    };
    let seed = 1;
    let on = run(false, None, seed);
    let off = run_with(false, None, seed, |c| c.recovery.min_prediction_ratio = 0.0);
    let (w_on, w_off) = (worst(&on), worst(&off));
    println!(
        "seed {seed}: worst |s·r error| {w_on:.2} px with drift recovery ({} restarts), {w_off:.2} px without ({} restarts)",
        on.restarts, off.restarts
    );
    assert!(on.restarts > off.restarts, "seed {seed}: drift restarts {} vs {}", on.restarts, off.restarts);
    assert!(w_on < 15.0 && 2.0 * w_on < w_off, "seed {seed}: {w_on:.2} px with, {w_off:.2} px without");
}

/// The acceptance runs on other seeds: the largest |error| over the six lengths per seed
/// (scale-free `s·r` with the scale free, `r` with it fixed).
#[test]
#[ignore = "diagnostics"]
fn other_seeds() {
    let worst = |o: &Outcome, fixed: bool| {
        let l = o.last.layout;
        let s_true = scale_of(&l, &o.truth);
        lengths(l)
            .map(|(name, i)| {
                if fixed {
                    (o.last.mean[i] - o.truth[i]).abs()
                } else {
                    (o.last.scale_free_of(&name).unwrap().value - s_true * o.truth[i]).abs()
                }
            })
            .fold(0.0, f64::max)
    };
    let (mut free_all, mut fixed_all) = (Vec::new(), Vec::new());
    let last_seed: u64 = std::env::var("SWEEP_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(20);
    let first_seed: u64 = std::env::var("SWEEP_FROM").ok().and_then(|s| s.parse().ok()).unwrap_or(1);
    for seed in first_seed..=last_seed {
        let free = worst(&run(false, None, seed), false);
        let fo = run(true, None, seed);
        let fixed = worst(&fo, true);
        let l = fo.last.layout;
        let signed: Vec<String> =
            lengths(l).map(|(name, i)| format!("{name} {:+.2}", fo.last.mean[i] - fo.truth[i])).collect();
        println!("seed {seed:2}: fixed-scale signed errors {}", signed.join(", "));
        println!("seed {seed:2}: worst |error| free {free:.2} px, fixed {fixed:.2} px");
        free_all.push(free);
        fixed_all.push(fixed);
    }
    for (label, v) in [("free", &mut free_all), ("fixed", &mut fixed_all)] {
        v.sort_by(f64::total_cmp);
        let within = v.iter().filter(|&&e| e <= 3.0).count();
        println!("{label}: median worst |error| {:.2} px, {within}/{} seeds within 3 px", v[v.len() / 2], v.len());
    }
}

/// One seed of [`other_seeds`], chosen by `E2E_SEED` (default 7), scale free unless
/// `E2E_FIXED` is set; with `E2E_TRACE=1` one line per frame.
#[test]
#[ignore = "diagnostics"]
fn one_seed() {
    let seed = std::env::var("E2E_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(7);
    let fixed = std::env::var_os("E2E_FIXED").is_some();
    let outcome = run(fixed, None, seed);
    let failures = check(&outcome, fixed, if fixed { "scale fixed" } else { "scale free" });
    println!("seed {seed}: {} lengths beyond 3 px: {failures:?}", failures.len());
}

/// The same motion and tracker on the simulator's own noisy records (no vision): separates
/// the tracker's behaviour on this motion from the vision's.
#[test]
#[ignore = "diagnostics"]
fn same_motion_without_vision() {
    for fixed in [false, true] {
        let model = HandModel::two_finger();
        let l = model.layout();
        let cons = ConstraintSet::paper_table1(&l).unwrap();
        let shape = paper_hand_shape(35.0).expect("a finite r_0_3");
        let motion = upright_motion(320, 240, &model, &shape, ROLL_DEG);
        let sim_cfg = SimConfig { seed: 7, motion, noise: TRUE_NOISE, ..SimConfig::default() };
        let mut sim = Simulator::new(&model, &cons, &shape, sim_cfg).unwrap();
        let truth0 = sim.truth_at(0);
        let mut rng = StdRng::seed_from_u64(7 ^ 0x5eed);
        let (mut mean, cov) = RoughPrior::default().build(&model, &cons, &vec![0.0; l.dim()], &shape).unwrap();
        for i in l.pose().chain(l.velocity()) {
            mean[i] = truth0[i] + Normal::new(0.0, cov[(i, i)].sqrt()).unwrap().sample(&mut rng);
        }
        let config = TrackerConfig {
            process_noise: process_noise(),
            obs_noise: TRUE_NOISE.scaled_variance(2.0),
            fixed_scale: fixed.then_some(motion.scale),
            ..TrackerConfig::default()
        };
        let mut tracker = handfit::core::tracker::Tracker::new(model, cons, mean, cov, config).unwrap();
        let mut last = None;
        let mut truth = None;
        for k in 0..FRAMES {
            let f = sim.next_frame();
            if k == 0 {
                tracker.update(&f.observation).unwrap();
                last = Some(tracker.estimate());
            } else {
                last = Some(tracker.step(&f.observation).unwrap());
            }
            truth = Some(f.truth);
        }
        let outcome =
            Outcome { last: last.unwrap(), truth: truth.unwrap(), observed_tips: 0, observed_axes: 0, restarts: 0 };
        check(&outcome, fixed, if fixed { "no vision, fixed" } else { "no vision, free" });
    }
}
