//! Shared setup of the integration tests: the paper's experiment (§6–7).

use handfit::core::constraints::ConstraintSet;
use handfit::core::gaussian::Gaussian;
use handfit::core::layout::StateLayout;
use handfit::core::model::HandModel;
use handfit::core::sim::{paper_hand_shape, ObservedEntries, RoughPrior, SimConfig, SimFrame, Simulator};
use handfit::core::tracker::{
    Estimate, FixedLagSmoother, ObsNoise, ProcessNoise, SmootherConfig, Tracker, TrackerConfig,
};
use nalgebra::DVector;
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// The paper's true observation noise: 1 px / 0.01 rad / 1 px.
pub const TRUE_NOISE: ObsNoise = ObsNoise { position: 1.0, angle: 0.01, offset: 1.0 };

/// Process noise for the simulator's default motion: about twice the rms acceleration of
/// the true (sinusoidal) motion, because that acceleration is correlated over many frames and a
/// white-acceleration model with the same rms under-predicts the constant-velocity model's
/// error; with 1× the pose, and through it the shape, become over-confident (measured: shape
/// ±2σ coverage over frames 40–80 is 0.83 at 2× and 3×, 0.77 at 1× and 0.51 at 0.5×).
///
/// `PERTURB_NOISE=e` scales the angle noise by 1 + e: with e about 1e-13 a rounding-level
/// change of the update, to measure how far a test's figures move with one.
pub fn process_noise() -> ProcessNoise {
    let perturb = std::env::var("PERTURB_NOISE").ok().and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    ProcessNoise { translation: 0.2, quaternion: 0.002, angle: 0.06 * (1.0 + perturb), ..ProcessNoise::default() }
}

/// One run of the experiment: estimates per frame and the truth per frame.
pub struct Run {
    pub estimates: Vec<Estimate>,
    pub truths: Vec<DVector<f64>>,
    pub tracker: Tracker,
    /// The observation of each frame.
    pub observations: Vec<handfit::core::observation::Observation>,
    /// The tracker's initial mean and covariance.
    pub prior: (DVector<f64>, nalgebra::DMatrix<f64>),
}

pub struct Setup {
    pub r03: f64,
    pub seed: u64,
    pub frames: usize,
    pub fixed_scale: bool,
    /// Filter observation variance relative to the true one (the paper uses 2).
    pub variance_factor: f64,
    /// Draw the true shape from the prior (for consistency tests) instead of the paper's hand.
    pub shape_from_prior: bool,
    pub config: TrackerConfig,
    /// Process noise of the filter (default [`process_noise`]).
    pub process_noise: ProcessNoise,
    /// Entries the simulator observes (default: the paper's set).
    pub observed: ObservedEntries,
    /// Diagnostics: start the filter at the true shape with this std (px) and the scale fixed
    /// at the truth, so that only the pose is estimated (`None`: the rough prior).
    pub known_shape_std: Option<f64>,
    /// Diagnostics: true and filter observation variance both multiplied by this (default 1).
    pub noise_variance_scale: f64,
    /// Diagnostics: which shape constraints of Table 1 the truth and the tracker obey
    /// (`All`; the prior is always built from the whole table).
    pub shape_constraints: ShapeConstraints,
    /// Diagnostics: the true pose follows the filter's own constant-velocity model with its
    /// process noise (white acceleration, drawn per frame; trajectories that leave the
    /// constraints are redrawn), starting at rest at the simulator's first pose.
    pub cv_truth: bool,
    /// Estimate with a fixed-lag smoother wrapping the filter (`None`: the filter's own
    /// estimates).
    pub smoother: Option<SmootherConfig>,
}

/// Which of Table 1's constraints on the shape are kept (diagnostics).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShapeConstraints {
    /// The whole table.
    All,
    /// Single-entry bounds only (no couplings between lengths).
    BoundsOnly,
    /// None: only the pose constraints.
    None,
}

fn filtered(cons: &ConstraintSet, l: &StateLayout, keep: ShapeConstraints) -> ConstraintSet {
    let mut out = ConstraintSet::for_layout(l);
    for c in cons.iter() {
        let shape = c.indices.iter().any(|&i| i >= 2 * l.pose_dim());
        let keep = match keep {
            ShapeConstraints::All => true,
            ShapeConstraints::BoundsOnly => !shape || c.indices.len() == 1,
            ShapeConstraints::None => !shape,
        };
        if keep {
            out.push(handfit::core::constraints::Constraint {
                label: c.label.to_string(),
                terms: c.terms().collect(),
                lower: c.lower.is_finite().then_some(c.lower),
                upper: c.upper.is_finite().then_some(c.upper),
            })
            .unwrap();
        }
    }
    out
}

impl Setup {
    pub fn paper(r03: f64, fixed_scale: bool) -> Self {
        Setup {
            r03,
            seed: 7,
            frames: 56,
            fixed_scale,
            variance_factor: 2.0,
            shape_from_prior: false,
            config: TrackerConfig::default(),
            process_noise: process_noise(),
            observed: ObservedEntries::paper(),
            known_shape_std: None,
            noise_variance_scale: 1.0,
            shape_constraints: ShapeConstraints::All,
            cv_truth: false,
            smoother: None,
        }
    }
}

pub fn run(setup: &Setup) -> Run {
    let model = HandModel::two_finger();
    let l = model.layout();
    let cons = ConstraintSet::paper_table1(&l).unwrap();
    let mut rng = StdRng::seed_from_u64(setup.seed ^ 0x5eed);
    let prior_cfg = RoughPrior::default();
    let fallback = paper_hand_shape(setup.r03).expect("a finite r_0_3");
    let Gaussian { mut mean, cov } = prior_cfg.build(&model, &cons, &vec![0.0; l.dim()], &fallback).unwrap();
    let cons = filtered(&cons, &l, setup.shape_constraints);
    let shape: Vec<f64> = if setup.shape_from_prior {
        loop {
            let mut x = mean.clone();
            for i in l.shape() {
                x[i] += Normal::new(0.0, cov[(i, i)].sqrt()).unwrap().sample(&mut rng);
            }
            if cons.max_violation(x.as_slice()).unwrap() == 0.0 {
                break x.as_slice()[l.shape()].to_vec();
            }
        }
    } else {
        paper_hand_shape(setup.r03).expect("a finite r_0_3")
    };
    let true_noise = TRUE_NOISE.scaled_variance(setup.noise_variance_scale);
    let sim_cfg = SimConfig { seed: setup.seed, noise: true_noise, observed: setup.observed, ..SimConfig::default() };
    let mut sim = Simulator::new(&model, &cons, &shape, sim_cfg).unwrap();
    let truth0 = sim.truth_at(0);
    for i in l.pose().chain(l.velocity()) {
        mean[i] = truth0[i] + Normal::new(0.0, cov[(i, i)].sqrt()).unwrap().sample(&mut rng);
    }
    let mut cov = cov;
    if let Some(sd) = setup.known_shape_std {
        for (n, i) in l.shape().enumerate() {
            mean[i] = shape[n];
            for j in 0..l.dim() {
                cov[(i, j)] = 0.0;
                cov[(j, i)] = 0.0;
            }
            cov[(i, i)] = sd * sd;
        }
    }
    let mut config = setup.config;
    config.process_noise = setup.process_noise;
    config.obs_noise = true_noise.scaled_variance(setup.variance_factor);
    if setup.fixed_scale {
        config.fixed_scale = Some(sim_cfg.motion.scale);
    }
    let cv_truths = setup.cv_truth.then(|| {
        let m = l.pose_dim();
        let std_of = |i: usize| setup.process_noise.pose_std(&l, i);
        let mut draws = 0;
        'draw: loop {
            draws += 1;
            assert!(
                draws <= 10_000,
                "cv_truth: no trajectory of {} frames inside the constraints in 10000 draws",
                setup.frames
            );
            let mut x = truth0.clone();
            for i in l.velocity() {
                x[i] = 0.0;
            }
            let mut out = vec![x.clone()];
            for _ in 1..setup.frames {
                for i in 0..m {
                    let a = Normal::new(0.0, std_of(i)).unwrap().sample(&mut rng);
                    x[i] += x[i + m] + 0.5 * a;
                    x[i + m] += a;
                }
                if setup.fixed_scale {
                    // Keep |q|² at the scale held fixed, and q̇ tangent to that sphere.
                    let s0 = sim_cfg.motion.scale;
                    let n2: f64 = l.quaternion().map(|i| x[i] * x[i]).sum();
                    let k = (s0 / n2).sqrt();
                    l.quaternion().for_each(|i| x[i] *= k);
                    let dot: f64 = l.quaternion().map(|i| x[i] * x[i + m]).sum();
                    l.quaternion().for_each(|i| x[i + m] -= dot / s0 * x[i]);
                }
                if cons.max_violation(x.as_slice()).unwrap() > 0.0 {
                    continue 'draw;
                }
                out.push(x.clone());
            }
            break out;
        }
    });
    if let Some(t) = &cv_truths {
        for i in l.velocity() {
            mean[i] = t[0][i] + Normal::new(0.0, cov[(i, i)].sqrt()).unwrap().sample(&mut rng);
        }
    }
    let prior = (mean.clone(), cov.clone());
    let mut smoother = setup
        .smoother
        .map(|c| FixedLagSmoother::new(model.clone(), cons.clone(), mean.clone(), cov.clone(), config, c).unwrap());
    let mut tracker = Tracker::new(model, cons, mean, cov, config).unwrap();
    let mut estimates = Vec::new();
    let mut truths = Vec::new();
    let mut observations = Vec::new();
    for k in 0..setup.frames {
        let SimFrame { mut truth, mut observation, .. } = sim.next_frame();
        if let Some(t) = &cv_truths {
            truth = t[k].clone();
            observation = sim.observe(&truth);
        }
        if let Some(s) = smoother.as_mut() {
            estimates.push(s.step(&observation).unwrap_or_else(|e| panic!("seed {} frame {k}: {e}", setup.seed)));
        } else if k == 0 {
            tracker.update(&observation).unwrap();
            estimates.push(tracker.estimate());
        } else {
            estimates.push(tracker.step(&observation).unwrap());
        }
        truths.push(truth);
        observations.push(observation);
    }
    if let Some(s) = smoother {
        tracker = s.tracker().clone();
    }
    Run { estimates, truths, tracker, observations, prior }
}

/// Fraction of frames from `from` on where |estimate − truth| ≤ 2σ for entry `i`.
pub fn coverage(run: &Run, i: usize, from: usize) -> f64 {
    let n = run.estimates.len() - from;
    let inside = (from..run.estimates.len())
        .filter(|&k| (run.estimates[k].mean[i] - run.truths[k][i]).abs() <= 2.0 * run.estimates[k].cov[(i, i)].sqrt())
        .count();
    inside as f64 / n as f64
}

/// Every link length `r_f_k` of a layout as (name, state index), f-major.
pub fn lengths(l: StateLayout) -> impl Iterator<Item = (String, usize)> {
    (0..l.fingers()).flat_map(move |f| (1..=3).map(move |k| (format!("r_{f}_{k}"), l.r(f, k))))
}

/// The median of `v` (the mean of the middle two for an even count; NaN if empty).
pub fn median(v: &[f64]) -> f64 {
    handfit::core::stats::median(v).unwrap_or(f64::NAN)
}
