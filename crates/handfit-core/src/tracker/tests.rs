use super::*;
use crate::measurement::{jacobian, observed_entries, predict_entries, project};
use crate::observation::wrap_angle;
use nalgebra::{DMatrix, DVector};

/// A two-finger state with bent fingers and a turned palm (also for the tracker's other rooms' tests).
pub(super) fn state() -> (HandModel, DVector<f64>) {
    let model = HandModel::two_finger();
    let l = model.layout();
    let mut x = DVector::zeros(l.dim());
    x[l.tx()] = 120.0;
    x[l.ty()] = 100.0;
    let a: f64 = 0.35;
    x[l.q(0)] = a.cos();
    x[l.q(1)] = a.sin();
    for f in 0..2 {
        x[l.theta(f, 1)] = 0.4;
        x[l.theta(f, 2)] = 0.3;
        x[l.theta(f, 3)] = 0.25;
        x[l.r(f, 1)] = 62.0;
        x[l.r(f, 2)] = 40.0;
        x[l.r(f, 3)] = 35.0;
    }
    x[l.palm_w()] = 75.0;
    x[l.palm_h()] = 88.0;
    x[l.palm_d()] = 20.0;
    (model, x)
}

fn prior_cov(d: usize) -> DMatrix<f64> {
    let a = DMatrix::from_fn(d, d, |i, j| (((i * 13 + j * 7) % 17) as f64 - 8.0) * 0.01);
    &a * a.transpose() + DMatrix::from_diagonal(&DVector::from_fn(d, |i, _| 0.01 + 0.001 * i as f64))
}

#[test]
fn sequential_update_equals_dense_ekf() {
    let (model, x) = state();
    let d = x.len();
    let p = prior_cov(d);
    let mut obs = project(&model, x.as_slice()).unwrap();
    // Perturb the observation a little so the innovation is non-zero.
    if let Some(w) = obs.wrist.as_mut() {
        w.u += 0.7;
    }
    obs.axes[1][2].as_mut().unwrap().rho -= 0.5;
    let noise = ObsNoise::default();
    let config =
        TrackerConfig { obs_noise: noise, update: UpdateMethod::Ekf, max_hypotheses: 1, ..TrackerConfig::default() };
    let mut t = Tracker::new(model.clone(), ConstraintSet::new(d), x.clone(), p.clone(), config).unwrap();
    t.update(&obs).unwrap();
    // Dense reference: K = P Hᵀ (H P Hᵀ + R)⁻¹.
    let h = jacobian(&model, x.as_slice(), &obs).unwrap();
    let hx = predict_entries(&model, x.as_slice(), &obs).unwrap();
    let y = observed_entries(&model, x.as_slice(), &obs).unwrap();
    let mut ent = Vec::new();
    crate::measurement::linearize_into(&model, x.as_slice(), &obs, &mut ent).unwrap();
    let r =
        DMatrix::from_diagonal(&DVector::from_iterator(ent.len(), ent.iter().map(|e| noise.std_for(&e.id).powi(2))));
    let nu = DVector::from_iterator(
        ent.len(),
        (0..ent.len()).map(|i| if ent[i].id.is_angle() { wrap_angle(y[i] - hx[i]) } else { y[i] - hx[i] }),
    );
    let (xm, pm, s) = dense_free_scale_update(&model, &x, &p, &h, &r, &nu);
    assert!((t.mean() - &xm).amax() < 1e-9, "{}", (t.mean() - &xm).amax());
    assert!((t.cov() - &pm).amax() < 1e-9);
    let e = t.estimate();
    let nis = nu.dot(&(s.clone().try_inverse().unwrap() * &nu));
    assert!((e.diagnostics.nis - nis).abs() < 1e-6 * nis.max(1.0));
    assert_eq!(e.diagnostics.entries.len(), obs.scalar_count());
}

/// The dense EKF update with noise covariance `r` followed by the free-scale transport of
/// the symmetry direction, `T = I + (N(x⁺) − N(x⁻)) nᵀ`, `n = 2q⁻/|q⁻|²` (written out
/// densely): `(x⁺, P⁺, S)`.
fn dense_free_scale_update(
    model: &HandModel,
    x: &DVector<f64>,
    p: &DMatrix<f64>,
    h: &DMatrix<f64>,
    r: &DMatrix<f64>,
    nu: &DVector<f64>,
) -> (DVector<f64>, DMatrix<f64>, DMatrix<f64>) {
    let d = x.len();
    let s = h * p * h.transpose() + r;
    let k = p * h.transpose() * s.clone().try_inverse().unwrap();
    let xm = x + &k * nu;
    let pm = p - &k * &s * k.transpose();
    let l = model.layout();
    let null = |v: &DVector<f64>| scale_null(&l, v);
    let q2: f64 = l.quaternion().map(|i| x[i] * x[i]).sum();
    let mut dual = DVector::zeros(d);
    for i in l.quaternion() {
        dual[i] = 2.0 * x[i] / q2;
    }
    let tm = DMatrix::identity(d, d) + (null(&xm) - null(x)) * dual.transpose();
    (xm, &tm * pm * tm.transpose(), s)
}

#[test]
fn correlated_line_noise_equals_the_dense_update_with_the_full_covariance() {
    // Lines with their own (std_α, std_ρ, cov): the sequential update with the decorrelated
    // offset must equal the batch EKF whose R has the 2×2 blocks.
    let (model, x) = state();
    let d = x.len();
    let p = prior_cov(d);
    let mut obs = project(&model, x.as_slice()).unwrap();
    obs.wrist = None;
    obs.joints.clear();
    let mut blocks = Vec::new();
    for (n, l) in obs.axes.iter_mut().flatten().flatten().chain(obs.palm_lines.iter_mut().flatten()).enumerate() {
        let (sa, sr) = (0.004 + 0.001 * n as f64, 0.6 + 0.1 * n as f64);
        let c = if n % 2 == 0 { 0.9 } else { -0.7 } * sa * sr;
        l.std_alpha = Some(sa);
        l.std_rho = Some(sr);
        l.cov_alpha_rho = Some(c);
        l.rho += 0.3 * (n as f64 - 2.0);
        l.alpha = wrap_angle(l.alpha + 0.002);
        blocks.push((sa, sr, c));
    }
    let config = TrackerConfig {
        update: UpdateMethod::Ekf,
        max_hypotheses: 1,
        robust_threshold: None,
        ..TrackerConfig::default()
    };
    let mut t = Tracker::new(model.clone(), ConstraintSet::new(d), x.clone(), p.clone(), config).unwrap();
    t.update(&obs).unwrap();
    // Dense reference on the raw (α, ρ) entries: the line's true ρ and α predictions.
    let mut raw = obs.clone();
    raw.axes
        .iter_mut()
        .flatten()
        .flatten()
        .chain(raw.palm_lines.iter_mut().flatten())
        .for_each(|l| l.cov_alpha_rho = None);
    let h = jacobian(&model, x.as_slice(), &raw).unwrap();
    let hx = predict_entries(&model, x.as_slice(), &raw).unwrap();
    let y = observed_entries(&model, x.as_slice(), &raw).unwrap();
    let m = y.len();
    assert_eq!(m, 2 * blocks.len());
    let mut r = DMatrix::zeros(m, m);
    for (b, &(sa, sr, c)) in blocks.iter().enumerate() {
        r[(2 * b, 2 * b)] = sa * sa;
        r[(2 * b + 1, 2 * b + 1)] = sr * sr;
        r[(2 * b, 2 * b + 1)] = c;
        r[(2 * b + 1, 2 * b)] = c;
    }
    let nu = DVector::from_fn(m, |i, _| if i % 2 == 0 { wrap_angle(y[i] - hx[i]) } else { y[i] - hx[i] });
    let (xm, pm, _) = dense_free_scale_update(&model, &x, &p, &h, &r, &nu);
    assert!((t.mean() - &xm).amax() < 1e-8, "mean differs by {}", (t.mean() - &xm).amax());
    assert!((t.cov() - &pm).amax() < 1e-9, "cov differs by {}", (t.cov() - &pm).amax());
}

#[test]
fn empty_observation_is_a_pure_prediction() {
    let (model, x) = state();
    let l = model.layout();
    let d = x.len();
    let p = prior_cov(d);
    let config = TrackerConfig::default();
    let mut t = Tracker::new(model, ConstraintSet::new(d), x.clone(), p.clone(), config).unwrap();
    let e = t.step(&Observation::empty()).unwrap();
    let mut a = DMatrix::<f64>::identity(d, d);
    for i in 0..l.pose_dim() {
        a[(i, i + l.pose_dim())] = 1.0;
    }
    assert!((&e.mean - &a * &x).amax() < 1e-12);
    let expected = &a * &p * a.transpose() + config.process_noise.matrix(&l);
    assert!((&e.cov - expected).amax() < 1e-12);
    assert_eq!(e.frame, 1);
    assert!(e.diagnostics.entries.is_empty());
}

#[test]
fn fixed_scale_holds_the_scale() {
    let (model, x) = state();
    let l = model.layout();
    let d = x.len();
    let config = TrackerConfig { fixed_scale: Some(1.2), ..TrackerConfig::default() };
    let mut t = Tracker::new(model.clone(), ConstraintSet::new(d), x.clone(), prior_cov(d), config).unwrap();
    let obs = project(&model, x.as_slice()).unwrap();
    for _ in 0..5 {
        let e = t.step(&obs).unwrap();
        assert!((e.scale - 1.2).abs() < 1e-9, "{}", e.scale);
        assert!(e.scale_std < 1e-3);
        let dot: f64 = l.quaternion().map(|i| e.mean[i] * e.mean[i + l.pose_dim()]).sum();
        assert!(dot.abs() < 1e-9);
    }
}

/// The reported cuts move the mean along the covariance's tangent directions of q, and a
/// finite step along a tangent leaves the manifold `|q|² = s₀`: with a fixed scale the
/// reported mean is put back on it, and its covariance through the same projection.
#[test]
fn fixed_scale_holds_the_scale_through_the_reported_cuts() {
    let (model, x) = state();
    let l = model.layout();
    let d = x.len();
    let s0 = l.quaternion().map(|i| x[i] * x[i]).sum::<f64>();
    let p = prior_cov(d);
    let i = l.theta(0, 1);
    // A limit 2σ below the mean: the report cuts it, the recursion keeps it (WhenViolated).
    let upper = x[i] - 2.0 * p[(i, i)].sqrt();
    let mut cons = ConstraintSet::new(d);
    cons.bound(&l, "theta_0_1", None, Some(upper)).unwrap();
    let config = TrackerConfig {
        fixed_scale: Some(s0),
        max_hypotheses: 1,
        pose_limits: LimitFeedback::WhenViolated,
        ..TrackerConfig::default()
    };
    let t = Tracker::new(model, cons, x, p, config).unwrap();
    // The cut alone, as the report made it before the projection, leaves the manifold ...
    let (m0, p0) = (t.hyps[0].mean.clone(), t.hyps[0].cov.clone());
    let cut = crate::truncation::truncate_gaussian(&m0, &p0, t.constraints(), t.config().skip).unwrap();
    let off = l.quaternion().map(|k| cut.gaussian.mean[k].powi(2)).sum::<f64>() - s0;
    assert!(off.abs() > 1e-6, "the test needs a cut that turns q: |q|² − s₀ = {off}");
    // ... the reported belief does not.
    let e = t.estimate();
    assert!((e.scale - s0).abs() < 1e-12, "reported scale {} against {s0}", e.scale);
    let dot: f64 = l.quaternion().map(|k| e.mean[k] * e.mean[k + l.pose_dim()]).sum();
    assert!(dot.abs() < 1e-12, "q·q̇ = {dot}");
    assert!(e.mean[i] < upper, "the cut still holds: {} against {upper}", e.mean[i]);
    assert!(e.scale_std < 1e-3 * s0, "the radial variance is removed: scale std {}", e.scale_std);
    let c = t.cov();
    assert!((&c - c.transpose()).amax() < 1e-12);
}

#[test]
fn scale_free_lengths_are_s_times_r() {
    let (model, x) = state();
    let d = x.len();
    let t =
        Tracker::new(model.clone(), ConstraintSet::new(d), x.clone(), prior_cov(d), TrackerConfig::default()).unwrap();
    let e = t.estimate();
    let s: f64 = model.layout().quaternion().map(|i| x[i] * x[i]).sum();
    let r = e.scale_free_of("r_0_3").unwrap();
    assert!((r.value - s * 35.0).abs() < 1e-9);
    // First-order std against finite differences of s·r over the covariance.
    let l = model.layout();
    let mut grad = DVector::zeros(d);
    for i in l.quaternion() {
        grad[i] = 2.0 * x[i] * 35.0;
    }
    grad[l.r(0, 3)] = s;
    let var = grad.dot(&(prior_cov(d) * &grad));
    assert!((r.std - var.sqrt()).abs() < 1e-9);
    assert_eq!(e.get("r_0_3"), Some(35.0));
    assert!(e.std_of("nope").is_none());
}

/// `N(x) = (q/2, q̇/2, −r, −palm)` (DESIGN.md §7).
fn scale_null(l: &StateLayout, x: &DVector<f64>) -> DVector<f64> {
    let mut n = DVector::zeros(l.dim());
    super::update::scale_null_into(l, x, &mut n);
    n
}

#[test]
fn every_row_annihilates_its_own_symmetry_direction() {
    // The exact invariance behind the free-scale handling: h(x) is unchanged along N(x).
    let (model, x) = state();
    let l = model.layout();
    let obs = project(&model, x.as_slice()).unwrap();
    let h = jacobian(&model, x.as_slice(), &obs).unwrap();
    let n = scale_null(&l, &x);
    let hn = &h * &n;
    assert!(hn.amax() < 1e-9 * h.amax(), "{}", hn.amax());
}

#[test]
fn information_along_the_symmetry_direction_never_grows() {
    // Without process noise and without constraints nothing may inform the unobservable
    // scale direction: I = N(x)ᵀ P⁻¹ N(x) at the current mean stays what the prior gave,
    // through iterated updates at shifting linearisation points and predictions (the
    // predict maps N(x) to N(Ax), the update annihilates N(x⁻) and the transport moves it
    // to N(x⁺)). A plain EKF in these coordinates gains information here every frame.
    let (model, x) = state();
    let l = model.layout();
    let d = x.len();
    let p = prior_cov(d);
    let zero = ProcessNoise { translation: 0.0, quaternion: 0.0, angle: 0.0, shape: 0.0, shape_floor: 0.0 };
    let config =
        TrackerConfig { process_noise: zero, max_hypotheses: 1, robust_threshold: None, ..TrackerConfig::default() };
    let mut truth = x.clone();
    // A true hand with other lengths, so that every update moves the mean.
    for f in 0..2 {
        truth[l.r(f, 2)] += 2.0;
        truth[l.theta(f, 1)] += 0.05;
    }
    let info = |t: &Tracker| {
        let n = scale_null(&l, t.mean());
        let pinv = t.cov().clone().cholesky().unwrap().inverse();
        n.dot(&(&pinv * &n))
    };
    let mut t = Tracker::new(model.clone(), ConstraintSet::new(d), x.clone(), p, config).unwrap();
    let i0 = info(&t);
    for k in 0..12 {
        truth[l.theta(0, 2)] = 0.3 + 0.02 * k as f64;
        let obs = project(&model, truth.as_slice()).unwrap();
        t.step(&obs).unwrap();
        let ik = info(&t);
        assert!((ik - i0).abs() <= 1e-6 * i0, "frame {k}: information along N {ik} (prior {i0})");
    }
}

#[test]
fn observability_consistent_update_away_from_the_prior_mean_equals_the_dense_form() {
    // Linearised at a point other than the prior mean (as when shape constraints move the
    // linearisation point): every row is first changed on its own support to annihilate
    // N(x⁻), then the dense EKF with those rows, then the transport.
    let (model, x) = state();
    let l = model.layout();
    let d = x.len();
    let p = prior_cov(d);
    let mut x_lin = x.clone();
    x_lin[l.r(0, 2)] += 1.5;
    x_lin[l.palm_w()] -= 2.0;
    x_lin[l.theta(1, 1)] += 0.05;
    let mut truth = x.clone();
    truth[l.r(1, 2)] += 1.0;
    let obs = project(&model, truth.as_slice()).unwrap();
    let noise = ObsNoise::default();
    let (xs, ps) = plain_ekf_update(&model, &obs, &noise, &x_lin, &x, &p, true, &[]);
    let mut h = jacobian(&model, x_lin.as_slice(), &obs).unwrap();
    let n = scale_null(&l, &x);
    for mut row in h.row_iter_mut() {
        let big = row.amax();
        let support: Vec<usize> = (0..d).filter(|&i| row[i].abs() > 1e-12 * big).collect();
        let n2: f64 = support.iter().map(|&i| n[i] * n[i]).sum();
        let c: f64 = (0..d).map(|i| row[i] * n[i]).sum();
        if n2 == 0.0 {
            continue; // the wrist: its rows touch t only, where N is zero
        }
        for &i in &support {
            row[i] -= c / n2 * n[i];
        }
    }
    let hx = predict_entries(&model, x_lin.as_slice(), &obs).unwrap();
    let y = observed_entries(&model, x_lin.as_slice(), &obs).unwrap();
    let mut ent = Vec::new();
    crate::measurement::linearize_into(&model, x_lin.as_slice(), &obs, &mut ent).unwrap();
    let r =
        DMatrix::from_diagonal(&DVector::from_iterator(ent.len(), ent.iter().map(|e| noise.std_for(&e.id).powi(2))));
    let nu0 = DVector::from_iterator(
        ent.len(),
        (0..ent.len()).map(|i| if ent[i].id.is_angle() { wrap_angle(y[i] - hx[i]) } else { y[i] - hx[i] }),
    );
    let nu = nu0 - &h * (&x - &x_lin);
    let (xm, pm, _) = dense_free_scale_update(&model, &x, &p, &h, &r, &nu);
    assert!((&xs - &xm).amax() < 1e-9, "mean differs by {}", (&xs - &xm).amax());
    assert!((&ps - &pm).amax() < 1e-9, "cov differs by {}", (&ps - &pm).amax());
}

/// A tracker whose single pose constraint on `θ_0_1` lies 0.5σ above its feasible mean;
/// calling `truncate()` again repeats the same frame's cut.
fn tracker_near_a_limit(pose_limits: LimitFeedback) -> (Tracker, usize, f64) {
    let (model, x) = state();
    let l = model.layout();
    let d = x.len();
    let p = prior_cov(d);
    let i = l.theta(0, 1);
    let upper = x[i] + 0.5 * p[(i, i)].sqrt();
    let mut cons = ConstraintSet::new(d);
    cons.bound(&l, "theta_0_1", None, Some(upper)).unwrap();
    let config = TrackerConfig { max_hypotheses: 1, pose_limits, ..TrackerConfig::default() };
    (Tracker::new(model, cons, x, p, config).unwrap(), i, upper)
}

#[test]
fn pose_limits_every_frame_compound_the_same_cut() {
    let (mut t, i, _) = tracker_near_a_limit(LimitFeedback::EveryFrame);
    let mut last = t.cov()[(i, i)];
    for _ in 0..5 {
        t.truncate().unwrap();
        let v = t.cov()[(i, i)];
        assert!(v < 0.99 * last, "the paper's form cuts the same tail again: {v} vs {last}");
        last = v;
    }
}

#[test]
fn pose_limits_when_violated_cut_the_reported_belief_once() {
    let (mut t, i, upper) = tracker_near_a_limit(LimitFeedback::WhenViolated);
    let (m0, p0) = (t.hyps[0].mean.clone(), t.hyps[0].cov.clone());
    let crate::truncation::Truncated { gaussian: crate::gaussian::Gaussian { mean: want_m, cov: want_p }, acted } =
        crate::truncation::truncate_gaussian(&m0, &p0, t.constraints(), t.config().skip).unwrap();
    assert_eq!(acted.len(), 1);
    for _ in 0..5 {
        t.truncate().unwrap();
        // The recursion is untouched (its mean is feasible) ...
        assert!((&t.hyps[0].mean - &m0).amax() < 1e-12);
        assert!((&t.hyps[0].cov - &p0).amax() < 1e-12);
        // ... and the reported belief is the recursion cut once, every frame the same.
        assert!((t.mean() - &want_m).amax() < 1e-12);
        assert!((t.cov() - &want_p).amax() < 1e-12);
        assert!(t.mean()[i] < upper);
    }
}

#[test]
fn pose_limits_when_violated_pull_a_violating_mean_back() {
    let (mut t, i, upper) = tracker_near_a_limit(LimitFeedback::WhenViolated);
    let sd = t.hyps[0].cov[(i, i)].sqrt();
    t.hyps[0].mean[i] = upper + 0.5 * sd;
    t.truncate().unwrap();
    assert!(t.hyps[0].mean[i] < upper, "recursion mean {} vs bound {upper}", t.hyps[0].mean[i]);
    assert!(t.hyps[0].cov[(i, i)] < sd * sd);
    let d = t.estimate().diagnostics;
    assert_eq!(d.acted.iter().filter(|a| a.index == 0).count(), 1, "acted listed once: {:?}", d.acted);
}

/// A tracker whose `θ_0_1` is bounded on both sides by a range of `width` of its std,
/// centred on its mean (inside) when `two_sided`, else only from above at half that width.
fn tracker_in_a_range(pose_limits: LimitFeedback, width: f64, two_sided: bool) -> (Tracker, usize) {
    let (model, x) = state();
    let l = model.layout();
    let d = x.len();
    let p = prior_cov(d);
    let i = l.theta(0, 1);
    let half = 0.5 * width * p[(i, i)].sqrt();
    let mut cons = ConstraintSet::new(d);
    cons.bound(&l, "theta_0_1", two_sided.then_some(x[i] - half), Some(x[i] + half)).unwrap();
    let config = TrackerConfig { max_hypotheses: 1, pose_limits, ..TrackerConfig::default() };
    (Tracker::new(model, cons, x, p, config).unwrap(), i)
}

#[test]
fn pose_limits_when_mostly_outside_cut_a_belief_wider_than_its_range_once() {
    // A range of 1σ about the mean holds 38 % of the belief: cut, to about a uniform's std
    // over the range, and not again (the cut belief's range holds more than half of it).
    let (mut t, i) = tracker_in_a_range(LimitFeedback::WhenMostlyOutside, 1.0, true);
    let v0 = t.hyps[0].cov[(i, i)];
    t.truncate().unwrap();
    let v1 = t.hyps[0].cov[(i, i)];
    assert!(v1 < 0.2 * v0, "the recursion's variance {v1} against {v0} before");
    t.truncate().unwrap();
    assert_eq!(t.hyps[0].cov[(i, i)], v1, "cut again");
    // `WhenViolated` leaves that recursion alone (its mean holds both bounds).
    let (mut t, i) = tracker_in_a_range(LimitFeedback::WhenViolated, 1.0, true);
    let (m0, p0) = (t.hyps[0].mean.clone(), t.hyps[0].cov.clone());
    t.truncate().unwrap();
    assert_eq!((&t.hyps[0].mean, &t.hyps[0].cov[(i, i)]), (&m0, &p0[(i, i)]));
    // A range of 2σ holds 68 %, and a bound on one side half-way holds 69 %: left alone by both.
    for (width, two_sided) in [(2.0, true), (1.0, false)] {
        for mode in [LimitFeedback::WhenViolated, LimitFeedback::WhenMostlyOutside] {
            let (mut t, _) = tracker_in_a_range(mode, width, two_sided);
            let (m0, p0) = (t.hyps[0].mean.clone(), t.hyps[0].cov.clone());
            t.truncate().unwrap();
            assert_eq!((&t.hyps[0].mean, &t.hyps[0].cov), (&m0, &p0), "{mode:?}, width {width}, {two_sided}");
        }
    }
}

#[test]
fn pose_limit_names_parse() {
    for m in [LimitFeedback::EveryFrame, LimitFeedback::WhenViolated, LimitFeedback::WhenMostlyOutside] {
        assert_eq!(LimitFeedback::parse(m.name()).unwrap(), m);
        assert_eq!(LimitFeedback::parse(&m.name().replace('_', "-")).unwrap(), m);
    }
    assert!(matches!(LimitFeedback::parse("sometimes"), Err(CoreError::Parse { .. })));
}

#[test]
fn curvature_inflation_names_round_trip_and_match_serde() {
    for c in CurvatureInflation::ALL {
        assert_eq!(CurvatureInflation::parse(c.name()).unwrap(), c);
        assert_eq!(CurvatureInflation::parse(&c.name().replace('_', "-")).unwrap(), c);
        assert_eq!(serde_json::to_string(&c).unwrap(), format!("\"{}\"", c.name()));
    }
    assert!(matches!(CurvatureInflation::parse("some"), Err(CoreError::Parse { .. })));
}

/// An observation's own entries as plain [`Residuals`](crate::measurement::Residuals): the
/// record's angles unwrapped to the prediction's branch, each entry's std from the record or
/// the noise settings (shared with the smoother's tests).
pub(crate) struct AsResiduals(pub(crate) Observation, pub(crate) ObsNoise);
impl crate::measurement::Residuals for AsResiduals {
    fn linearise_append(
        &self,
        model: &HandModel,
        x: &[f64],
        out: &mut Vec<crate::measurement::ScalarEntry>,
    ) -> crate::Result<()> {
        let mut own = Vec::new();
        crate::measurement::linearize_into(model, x, &self.0, &mut own)?;
        for (k, mut e) in own.into_iter().enumerate() {
            // The record's angles wrap; keep the residuals' innovations equal by
            // unwrapping y to h's branch (the extra residuals are plain scalars).
            if e.id.is_angle() {
                e.y = e.h + crate::observation::wrap_angle(e.y - e.h);
            }
            e.std = Some(e.std.unwrap_or_else(|| self.1.std_for(&e.id)));
            e.id = crate::observation::EntryId::Residual(k as u32);
            out.push(e);
        }
        Ok(())
    }
}

/// An observation's own entries handed to the update as [`Residuals`] (with the record
/// empty) give the same posterior as the record itself: `update_with` linearises the extra
/// residuals at every linearisation point exactly as the record's.
#[test]
fn residuals_beyond_the_record_update_as_the_record_does() {
    let (model, x) = state();
    let l = model.layout();
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let truth = {
        let mut t = x.clone();
        for f in 0..2 {
            t[l.theta(f, 1)] += rng.random_range(-0.1..0.1);
        }
        t[l.tx()] += 2.0;
        t
    };
    let obs = crate::measurement::project(&model, truth.as_slice()).unwrap();
    let config = TrackerConfig::default();
    let make =
        || Tracker::new(model.clone(), ConstraintSet::new(l.dim()), x.clone(), prior_cov(l.dim()), config).unwrap();
    let (mut a, mut b) = (make(), make());
    a.step(&obs).unwrap();
    b.step_with(&Observation::empty(), &AsResiduals(obs.clone(), config.obs_noise)).unwrap();
    let (ma, mb) = (a.mean().clone(), b.mean().clone());
    assert!((&ma - &mb).amax() < 1e-9 * (1.0 + ma.amax()), "means differ by {}", (&ma - &mb).amax());
    assert!((a.cov() - b.cov()).amax() < 1e-9 * a.cov().amax());
    // And the residuals moved the state at all (not a no-op on both sides).
    assert!((&ma - &x).amax() > 1e-3);
}

/// Priors beyond the magnitude bound are refused by the constructor, `reset` and the
/// smoothing window, naming the entry; the bound itself is accepted; a refused `reset`
/// leaves the tracker as it was.
#[test]
fn priors_beyond_the_magnitude_bound_are_refused_naming_the_entry() {
    use crate::gaussian::MAX_PRIOR_MAGNITUDE;
    let (model, x) = state();
    let l = model.layout();
    let d = x.len();
    let cons = || ConstraintSet::new(d);
    let p = prior_cov(d);
    let new = |m: &DVector<f64>, c: &DMatrix<f64>| {
        Tracker::new(model.clone(), cons(), m.clone(), c.clone(), TrackerConfig::default())
    };
    // At the bound: accepted (mean entry and std both exactly MAX_PRIOR_MAGNITUDE).
    let mut edge = x.clone();
    edge[l.tx()] = -MAX_PRIOR_MAGNITUDE;
    let mut edge_cov = p.clone();
    edge_cov[(l.ty(), l.ty())] = MAX_PRIOR_MAGNITUDE * MAX_PRIOR_MAGNITUDE;
    assert!(new(&edge, &edge_cov).is_ok());
    for (big, name) in [(1e308, "tx"), (-1e13, "tx")] {
        let mut m = x.clone();
        m[l.tx()] = big;
        let e = new(&m, &p).unwrap_err();
        let s = e.to_string();
        assert!(matches!(e, CoreError::InvalidParameter { .. }) && s.contains(name) && s.contains("1e12"), "{s}");
    }
    let huge = &p * 1e300;
    let e = new(&x, &huge).unwrap_err().to_string();
    assert!(e.contains("covariance diagonal entry 0 (tx)") && e.contains("1e24"), "{e}");
    let mut one = p.clone();
    let palm = l.palm_w();
    one[(palm, palm)] = 1e25;
    let e = new(&x, &one).unwrap_err().to_string();
    assert!(e.contains("palm_w") && e.contains("1e25"), "{e}");
    // reset refuses it and changes nothing.
    let mut t = new(&x, &p).unwrap();
    t.predict().unwrap();
    let before = format!("{:?}", t.estimate());
    assert!(matches!(t.reset(x.clone(), huge.clone()), Err(CoreError::InvalidParameter { .. })));
    assert_eq!(t.frame(), 1);
    assert_eq!(format!("{:?}", t.estimate()), before);
    // The smoothing window's prior too.
    let w = SmoothingWindow::new(model.clone(), &TrackerConfig::default(), SmootherConfig::default(), &x, &huge);
    assert!(matches!(w, Err(CoreError::InvalidParameter { .. })));
}

/// One plain EKF update (no Huber weighting, no inflation) of `(x, p)` linearised at `x_lin`,
/// with the scale transport when `free_scale` and the fold correction over `folds` (reach 3σ).
#[allow(clippy::too_many_arguments)] // the update's own inputs
pub(crate) fn plain_ekf_update(
    model: &HandModel,
    obs: &Observation,
    noise: &ObsNoise,
    x_lin: &DVector<f64>,
    x: &DVector<f64>,
    p: &DMatrix<f64>,
    free_scale: bool,
    folds: &[super::fold::FlexionBound],
) -> (DVector<f64>, DMatrix<f64>) {
    let (mut x, mut p) = (x.clone(), p.clone());
    let mut ws = super::update::UpdateWorkspace::default();
    super::update::ekf_update(
        model,
        obs,
        None,
        noise,
        UpdateMethod::Ekf,
        None,
        x_lin,
        &mut x,
        &mut p,
        &mut ws,
        free_scale,
        crate::tracker::CurvatureInflation::Off,
        folds,
        3.0,
    )
    .expect("updated");
    (x, p)
}
