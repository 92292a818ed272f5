use nalgebra::{DMatrix, DVector};

use super::*;
use crate::constraints::ConstraintSet;
use crate::error::CoreError;
use crate::gaussian::Gaussian;
use crate::model::HandModel;
use crate::observation::Observation;
use crate::sim::{paper_hand_shape, RoughPrior, SimConfig, Simulator};
use crate::tracker::ProcessNoise;
use crate::tracker::{Estimate, TrackerConfig};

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
    let Gaussian { mean, cov } = RoughPrior::default()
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
    // Every reported state has |q|² = s₀ and q·q̇ = 0, the reported band has no width left
    // along the radial q direction but the filter's placeholder (`FIXED_SCALE_REL_STD`, as the
    // filter's projection leaves it; the pinned form's 1e-5), and the window goes
    // on solving after marginalisations (a stale radial pin left in the marginalised
    // prior would instead pin the rotation: the shape band collapses; see the
    // integration test `consistency::fixed_scale_smoother_*`).
    let (model, cons, mean, cov, config, obs) = setup(16);
    let s0 = 1.0;
    let config = TrackerConfig { fixed_scale: Some(s0), ..config };
    let mut s =
        FixedLagSmoother::new(model, cons, mean, cov, config, SmootherConfig { lag: 5, ..Default::default() }).unwrap();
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
        let placeholder = crate::tracker::FIXED_SCALE_REL_STD * s0 * (1.0 + 1e-6);
        assert!(var.sqrt() <= placeholder, "std of |q|² {}", var.sqrt());
        assert!(e.scale_std <= placeholder && (e.scale - s0).abs() < 1e-4);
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
        let mut s = FixedLagSmoother::new(model.clone(), cons.clone(), mean.clone(), cov.clone(), config, sc).unwrap();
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
    // Unconstrained: a kept constraint's penalty is not part of the cost evaluated here. No
    // curvature inflation: its variances depend on the iterate, so the iterations end at a
    // fixed point of the reweighting rather than at the minimum of one cost.
    let plain = SmootherConfig { lag: 20, constrained: false, curvature_inflation: false, ..SmootherConfig::default() };
    let (mut s, obs) = smoother_with(plain, 9);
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
    // acceleration prior, no curvature inflation) and no constraints: the filter's own model. On this
    // well-observed sequence the estimate then stays inside the filter's ±2σ band
    // (measured: within 0.55σ on the shape, 0.89σ on the pose).
    let (model, _, mean, cov, config, obs) = setup(14);
    let none = ConstraintSet::for_layout(&model.layout());
    let plain = SmootherConfig {
        lag: 1,
        orbit_mean: false,
        scale_invariant_motion: false,
        constrained: false,
        curvature_inflation: false,
        ..SmootherConfig::default()
    };
    let mut s = FixedLagSmoother::new(model, none, mean, cov, config, plain).unwrap();
    let l = s.tracker().layout();
    for (k, o) in obs.iter().enumerate() {
        let e = s.step(o).unwrap();
        let (mut m, mut p) = (e.mean.clone(), e.cov.clone());
        crate::tracker::noise::predict_in_place(&mut m, &mut p, &l, &config.process_noise);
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
    // Unconstrained and without the curvature inflation, so that the MAP is stationary along
    // the orbit (the inflation's iterations end at a fixed point of the reweighting).
    let absolute = SmootherConfig {
        lag: 20,
        scale_invariant_motion: false,
        constrained: false,
        curvature_inflation: false,
        ..SmootherConfig::default()
    };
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
                assert!((a[(k, j)] - expected[(k, j)]).abs() <= 1e-5 * expected.amax(), "coordinate {i}: ({k}, {j})");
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
    let Gaussian { mean: m0, cov: c0 } = w.push(&obs[0], &mean).unwrap();
    let Gaussian { mean: m, cov: c } = w.restart_at(&m0, &c0).unwrap();
    assert_eq!((w.len(), w.restarts()), (1, 1));
    // One frame without an observation: the belief is the prior itself.
    assert!((&m - &m0).amax() < 1e-9 * m0.amax(), "mean");
    assert!((&c - &c0).amax() < 1e-9 * c0.amax(), "covariance");
    // And the window goes on from there.
    let m1 = w.push(&obs[1], &m0).unwrap().mean;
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

/// A frame's entries handed to the window as residuals beside an empty record (as the
/// vision pipeline's outline is) give the same beliefs as the record itself, before and after
/// the window is full: every Gauss–Newton iterate and the marginalised frame's factor
/// re-linearise them exactly as the record's.
#[test]
fn residuals_beside_the_record_smooth_as_the_record_does() {
    use crate::tracker::tests::AsResiduals;
    use crate::tracker::Tracker;
    let (model, cons, mean, cov, config, obs) = setup(9);
    let sc = SmootherConfig { lag: 4, ..SmootherConfig::default() };
    let mut filter = Tracker::new(model.clone(), cons, mean.clone(), cov.clone(), config).unwrap();
    let mut record = SmoothingWindow::new(model.clone(), &config, sc, &mean, &cov).unwrap();
    let mut residuals = SmoothingWindow::new(model, &config, sc, &mean, &cov).unwrap();
    for (k, o) in obs.iter().enumerate() {
        if k > 0 {
            filter.predict().unwrap();
        }
        filter.update(o).unwrap();
        let fm = filter.mean().clone();
        let a = record.push(o, &fm).unwrap();
        let extra: crate::measurement::SharedResiduals = std::sync::Arc::new(AsResiduals(o.clone(), config.obs_noise));
        let b = residuals.push_with(&Observation::empty(), extra, &fm).unwrap();
        let scale = 1.0 + a.mean.amax();
        assert!((&a.mean - &b.mean).amax() < 1e-7 * scale, "frame {k}: means differ by {}", (&a.mean - &b.mean).amax());
        assert!((&a.cov - &b.cov).amax() < 1e-7 * a.cov.amax(), "frame {k}: covariances differ");
        if k == 0 {
            // The data moved the belief (the comparison is not of two priors).
            assert!((&a.mean - &mean).amax() > 1e-3);
        }
    }
    assert!(record.len() < obs.len(), "frames were marginalised: {} in the window", record.len());
}
