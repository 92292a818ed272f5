//! Shared setup of the integration tests: the paper's experiment (§6–7).

use handfit::core::constraints::ConstraintSet;
use handfit::core::gaussian::Gaussian;
use handfit::core::layout::StateLayout;
use handfit::core::model::HandModel;
use handfit::core::sim::{paper_hand_shape, MotionConfig, ObservedEntries, RoughPrior, SimConfig, SimFrame, Simulator};
use handfit::core::tracker::{
    Estimate, FixedLagSmoother, ObsNoise, ProcessNoise, SmootherConfig, Tracker, TrackerConfig,
};
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// The paper's true observation noise: 1 px / 0.01 rad / 1 px.
pub const TRUE_NOISE: ObsNoise = ObsNoise { position: 1.0, angle: 0.01, offset: 1.0 };

/// Process noise for the simulator's default motion: about twice the rms acceleration of
/// the true (sinusoidal) motion, because that acceleration is correlated over many frames and a
/// white-acceleration model with the same rms under-predicts the constant-velocity model's
/// error; with 1× the pose, and through it the shape, become over-confident (measured: shape
/// ±2σ coverage over frames 40–80 is 0.83 at 2× and 3×, 0.77 at 1× and 0.51 at 0.5×).
pub fn process_noise() -> ProcessNoise {
    ProcessNoise { translation: 0.2, quaternion: 0.002, angle: 0.06, ..ProcessNoise::default() }
}

/// One run of the experiment: estimates per frame and the truth per frame.
pub struct Run {
    pub estimates: Vec<Estimate>,
    pub truths: Vec<DVector<f64>>,
    pub tracker: Tracker,
    /// The observation of each frame.
    #[allow(dead_code, reason = "read by the experiments in examples/ (the batch MAP)")]
    pub observations: Vec<handfit::core::observation::Observation>,
    /// The tracker's initial mean and covariance.
    #[allow(dead_code, reason = "read by the experiments in examples/ (the batch MAP, the orbit oracle)")]
    pub prior: Gaussian,
}

/// One run's settings: the paper's experiment by default ([`Setup::paper`]).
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
    /// Estimate with a fixed-lag smoother wrapping the filter (`None`: the filter's own
    /// estimates).
    pub smoother: Option<SmootherConfig>,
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
            smoother: None,
        }
    }
}

/// A run before its first frame: the truth's simulator, the filter's prior and settings, and
/// the random stream the prior was drawn from (the experiments in `examples/` change these
/// before [`finish`]).
pub struct Prepared {
    pub model: HandModel,
    pub cons: ConstraintSet,
    pub sim: Simulator,
    #[allow(dead_code, reason = "read by the experiments in examples/")]
    pub sim_config: SimConfig,
    /// The true shape.
    #[allow(dead_code, reason = "read by the experiments in examples/")]
    pub shape: Vec<f64>,
    pub mean: DVector<f64>,
    pub cov: DMatrix<f64>,
    pub config: TrackerConfig,
    #[allow(dead_code, reason = "read by the experiments in examples/")]
    pub rng: StdRng,
    /// Per-frame truths that replace the simulator's (observed through it); `None`: the
    /// simulator's own motion.
    pub truths: Option<Vec<DVector<f64>>>,
}

/// [`prepare_with`] under Table 1 and the paper's true noise [`TRUE_NOISE`].
pub fn prepare(setup: &Setup) -> Prepared {
    prepare_with(setup, |c| c, TRUE_NOISE)
}

/// Draws a run's truth and prior: the rough prior built under the whole of Table 1, then the
/// truth and the filter obey `constraints(Table 1)`; the simulator observes with `true_noise`
/// and the filter assumes `variance_factor` times its variance.
pub fn prepare_with(
    setup: &Setup,
    constraints: impl FnOnce(ConstraintSet) -> ConstraintSet,
    true_noise: ObsNoise,
) -> Prepared {
    let model = HandModel::two_finger();
    let l = model.layout();
    let cons = ConstraintSet::paper_table1(&l).unwrap();
    let mut rng = StdRng::seed_from_u64(setup.seed ^ 0x5eed);
    let prior_cfg = RoughPrior::default();
    let fallback = paper_hand_shape(setup.r03).expect("a finite r_0_3");
    let Gaussian { mut mean, cov } = prior_cfg.build(&model, &cons, &vec![0.0; l.dim()], &fallback).unwrap();
    let cons = constraints(cons);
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
    let sim_config =
        SimConfig { seed: setup.seed, noise: true_noise, observed: setup.observed, ..SimConfig::default() };
    let sim = Simulator::new(&model, &cons, &shape, sim_config).unwrap();
    let truth0 = sim.truth_at(0);
    for i in l.pose().chain(l.velocity()) {
        mean[i] = truth0[i] + Normal::new(0.0, cov[(i, i)].sqrt()).unwrap().sample(&mut rng);
    }
    let mut config = setup.config;
    config.process_noise = setup.process_noise;
    config.obs_noise = true_noise.scaled_variance(setup.variance_factor);
    if setup.fixed_scale {
        config.fixed_scale = Some(sim_config.motion.scale);
    }
    Prepared { model, cons, sim, sim_config, shape, mean, cov, config, rng, truths: None }
}

/// Runs `setup` ([`prepare`], then [`finish`]).
pub fn run(setup: &Setup) -> Run {
    finish(setup, prepare(setup))
}

/// Tracks a prepared run over `setup.frames` frames (with `setup.smoother` if given).
pub fn finish(setup: &Setup, p: Prepared) -> Run {
    let Prepared { model, cons, mut sim, mean, cov, config, truths: replaced, .. } = p;
    let prior = Gaussian { mean: mean.clone(), cov: cov.clone() };
    let mut smoother = setup
        .smoother
        .map(|c| FixedLagSmoother::new(model.clone(), cons.clone(), mean.clone(), cov.clone(), config, c).unwrap());
    let mut tracker = Tracker::new(model, cons, mean, cov, config).unwrap();
    let mut estimates = Vec::new();
    let mut truths = Vec::new();
    let mut observations = Vec::new();
    for k in 0..setup.frames {
        let SimFrame { mut truth, mut observation, .. } = sim.next_frame();
        if let Some(t) = &replaced {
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

/// Squared normalised error of `mean`'s entries `range` against `truth` under `cov` (∞ when
/// that block of `cov` is not positive definite).
pub fn block_nees(mean: &DVector<f64>, cov: &DMatrix<f64>, truth: &DVector<f64>, range: std::ops::Range<usize>) -> f64 {
    let n = range.len();
    let err = DVector::from_iterator(n, range.clone().map(|i| mean[i] - truth[i]));
    let p = DMatrix::from_fn(n, n, |a, b| cov[(range.start + a, range.start + b)]);
    p.cholesky().map(|c| err.dot(&c.solve(&err))).unwrap_or(f64::INFINITY)
}

/// The consistency figures of a set of runs ([`measure`]).
pub struct Consistency {
    /// Mean and median of the shape block's NEES at the final frame, and the two-sided 95 %
    /// interval of that mean for a consistent filter.
    pub mean_nees: f64,
    pub median_nees: f64,
    pub interval: (f64, f64),
    pub coverage: Vec<f64>,
    /// ±2σ coverage of the scale s and of each scale-free length s·r.
    pub scale_coverage: f64,
    pub scale_free_coverage: Vec<f64>,
}

/// Shape-block NEES at the final frame over `seeds` sequences of `frames` frames, with the
/// true shape drawn from the prior and the filter using the true noise.
pub fn measure(seeds: u64, frames: usize, fixed_scale: bool, variance_factor: f64) -> Consistency {
    measure_with(seeds, frames, fixed_scale, variance_factor, |_| {})
}

/// [`measure`] with the setup adjusted by `adjust` before each run.
pub fn measure_with(
    seeds: u64,
    frames: usize,
    fixed_scale: bool,
    variance_factor: f64,
    adjust: impl Fn(&mut Setup),
) -> Consistency {
    measure_by(seeds, frames, fixed_scale, variance_factor, adjust, run)
}

/// [`measure_with`] with each adjusted setup run by `runner` instead of [`run`].
pub fn measure_by(
    seeds: u64,
    frames: usize,
    fixed_scale: bool,
    variance_factor: f64,
    adjust: impl Fn(&mut Setup),
    mut runner: impl FnMut(&Setup) -> Run,
) -> Consistency {
    let mut nees = Vec::new();
    let mut cover = [0.0; 9];
    let mut count = 0.0;
    let mut scale_in = 0.0;
    let mut sf_in = [0.0; 9];
    for seed in 0..seeds {
        let mut s = Setup::paper(37.5, fixed_scale);
        s.seed = 1000 + seed;
        s.frames = frames;
        s.variance_factor = variance_factor;
        s.shape_from_prior = true;
        adjust(&mut s);
        let run = runner(&s);
        let l = run.tracker.layout();
        let sh = l.shape();
        let e = run.estimates.last().unwrap();
        let t = run.truths.last().unwrap();
        nees.push(block_nees(&e.mean, &e.cov, t, sh.clone()));
        for k in 5..frames {
            for (n, i) in sh.clone().enumerate() {
                let (m, v) = (run.estimates[k].mean[i], run.estimates[k].cov[(i, i)]);
                if (m - run.truths[k][i]).abs() <= 2.0 * v.sqrt() {
                    cover[n] += 1.0;
                }
            }
            count += 1.0;
            let e = &run.estimates[k];
            let t = &run.truths[k];
            let st: f64 = l.quaternion().map(|q| t[q] * t[q]).sum();
            scale_in += ((e.scale - st).abs() <= 2.0 * e.scale_std) as u8 as f64;
            for (n, i) in sh.clone().enumerate() {
                let sf = &e.scale_free[n];
                sf_in[n] += ((sf.value - st * t[i]).abs() <= 2.0 * sf.std) as u8 as f64;
            }
        }
    }
    let n = seeds as f64;
    // A consistent filter's summed NEES is χ² with 9 degrees of freedom per sequence.
    let sum = ChiSquared::new(9.0 * n).unwrap();
    let q = |p: f64| sum.inverse_cdf(p) / n;
    let mut sorted = nees.clone();
    sorted.sort_by(f64::total_cmp);
    Consistency {
        mean_nees: nees.iter().sum::<f64>() / n,
        median_nees: sorted[sorted.len() / 2],
        interval: (q(0.025), q(0.975)),
        coverage: cover.iter().map(|c| c / count).collect(),
        scale_coverage: scale_in / count,
        scale_free_coverage: sf_in.iter().map(|c| c / count).collect(),
    }
}

/// The true scale `s = |q|²` of a state.
pub fn s_true(l: &StateLayout, truth: &DVector<f64>) -> f64 {
    l.quaternion().map(|q| truth[q] * truth[q]).sum()
}

/// RMSE (degrees) over frames 10.. of both fingers' angles `theta_f_j`, j in `joints`.
pub fn angle_rmse_deg(run: &Run, joints: std::ops::Range<usize>) -> f64 {
    let l = run.tracker.layout();
    let (mut se, mut n) = (0.0, 0.0);
    for k in 10..run.estimates.len() {
        for f in 0..2 {
            for j in joints.clone() {
                let i = l.theta(f, j);
                se += (run.estimates[k].mean[i] - run.truths[k][i]).powi(2);
                n += 1.0;
            }
        }
    }
    (se / n).sqrt().to_degrees()
}

/// The paper runs of one hand over draws `7..7 + n` (initial pose and noise), scale fixed or
/// free, each setup passed through `adjust` first (which sees the seed already set).
pub fn draws(r03: f64, fixed_scale: bool, n: u64, adjust: impl Fn(&mut Setup)) -> impl Iterator<Item = (u64, Run)> {
    draws_by(r03, fixed_scale, n, adjust, run)
}

/// [`draws`] with each adjusted setup run by `runner` instead of [`run`].
pub fn draws_by(
    r03: f64,
    fixed_scale: bool,
    n: u64,
    adjust: impl Fn(&mut Setup),
    runner: impl Fn(&Setup) -> Run,
) -> impl Iterator<Item = (u64, Run)> {
    (7..7 + n).map(move |seed| {
        let mut setup = Setup::paper(r03, fixed_scale);
        setup.seed = seed;
        adjust(&mut setup);
        (seed, runner(&setup))
    })
}

/// The palm facing the camera (the simulator's default motion turned 90° about the hand's x
/// axis, small rotations about it): where depth-ambiguous segments spawn mirrored hypotheses.
pub fn facing_camera_motion() -> MotionConfig {
    let h = std::f64::consts::FRAC_PI_4;
    MotionConfig {
        base_rotation: [h.cos(), h.sin(), 0.0, 0.0],
        rotation_amplitude: [0.05, 0.05, 0.05],
        ..MotionConfig::default()
    }
}

/// A run started at the truth: the paper's hand of `r_0_3` = 35 px under Table 1, simulated
/// from `seed` on `motion` with [`TRUE_NOISE`], the rough prior's covariance around the first
/// true state with the pose and velocity at the truth, and the tracker's settings (filter
/// variance twice the true one, [`process_noise`]).
pub struct AtTruth {
    pub model: HandModel,
    pub cons: ConstraintSet,
    pub sim: Simulator,
    pub mean: DVector<f64>,
    pub cov: DMatrix<f64>,
    pub config: TrackerConfig,
}

/// [`AtTruth`] of `seed` on `motion`.
pub fn start_at_truth(seed: u64, motion: MotionConfig) -> AtTruth {
    let model = HandModel::two_finger();
    let l = model.layout();
    let cons = ConstraintSet::paper_table1(&l).unwrap();
    let shape = paper_hand_shape(35.0).expect("a finite r_0_3");
    let sim =
        Simulator::new(&model, &cons, &shape, SimConfig { seed, motion, noise: TRUE_NOISE, ..SimConfig::default() })
            .unwrap();
    let truth0 = sim.truth_at(0);
    let Gaussian { mut mean, cov } = RoughPrior::default().build(&model, &cons, truth0.as_slice(), &shape).unwrap();
    for i in l.pose().chain(l.velocity()) {
        mean[i] = truth0[i];
    }
    let config = TrackerConfig {
        obs_noise: TRUE_NOISE.scaled_variance(2.0),
        process_noise: process_noise(),
        ..TrackerConfig::default()
    };
    AtTruth { model, cons, sim, mean, cov, config }
}
