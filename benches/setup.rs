//! Shared setup of the benchmarks (and of `tests/alloc.rs`, which includes this file): the
//! paper's synthetic experiment (DESIGN.md §9) for the two-finger and the five-finger preset.
//!
//! Everything here runs outside the timed closures: it builds a simulator with the paper's
//! observation set and noise, a tracker started from the rough prior, warms the tracker up
//! for [`WARM_UP`] frames and records the next [`STREAM`] observations, so a benchmark can
//! stream consecutive frames through a tracker in steady state.

use handfit::core::constraints::ConstraintSet;
use handfit::core::gaussian::Gaussian;
use handfit::core::model::HandModel;
use handfit::core::observation::Observation;
use handfit::core::sim::{paper_hand_shape, MotionConfig, ObservedEntries, RoughPrior, SimConfig, Simulator};
use handfit::core::tracker::{ObsNoise, ProcessNoise, Tracker, TrackerConfig, UpdateMethod};
use nalgebra::{DMatrix, DVector};

/// Frames processed before a tracker counts as warmed up (and before the truncation input
/// is taken).
pub const WARM_UP: usize = 20;

/// Observations recorded after the warm-up, streamed by the step benchmarks.
pub const STREAM: usize = 200;

/// Simulator seed of every benchmark.
pub const SEED: u64 = 7;

/// The paper's true observation noise: 1 px / 0.01 rad / 1 px (§7).
pub const TRUE_NOISE: ObsNoise = ObsNoise { position: 1.0, angle: 0.01, offset: 1.0 };

/// A true five-finger shape inside `ConstraintSet::five_finger_default` (px): index, middle,
/// ring, little, thumb (`r_f_1..r_f_3`), then `palm_w, palm_h, palm_d`.
pub const FIVE_FINGER_SHAPE: [f64; 18] = [
    62.0, 40.0, 35.0, // index
    66.0, 44.0, 38.0, // middle
    63.0, 41.0, 36.0, // ring
    52.0, 34.0, 28.0, // little
    50.0, 35.0, 30.0, // thumb
    80.0, 90.0, 20.0, // palm
];

/// The two presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hand {
    /// `HandModel::two_finger` with the paper's Table 1.
    Two,
    /// `HandModel::five_finger` with its default constraints.
    Five,
}

impl Hand {
    /// The benchmark id suffix: `two_finger` or `five_finger`.
    pub fn id(self) -> &'static str {
        match self {
            Hand::Two => "two_finger",
            Hand::Five => "five_finger",
        }
    }
    /// The model.
    pub fn model(self) -> HandModel {
        match self {
            Hand::Two => HandModel::two_finger(),
            Hand::Five => HandModel::five_finger(),
        }
    }
    /// Table 1 (two fingers) or the five-finger default constraints.
    pub fn constraints(self) -> ConstraintSet {
        let model = self.model();
        match self {
            Hand::Two => ConstraintSet::paper_table1(&model.layout()).expect("Table 1 fits the two-finger model"),
            Hand::Five => model.default_constraints().expect("the five-finger preset has default constraints"),
        }
    }
    /// The true shape of the simulated hand.
    pub fn shape(self) -> Vec<f64> {
        match self {
            Hand::Two => paper_hand_shape(35.0).expect("a finite r_0_3"),
            Hand::Five => FIVE_FINGER_SHAPE.to_vec(),
        }
    }
}

/// Process noise matched to the simulator's default motion (as in the integration tests).
pub fn process_noise() -> ProcessNoise {
    // No shape random walk: the scenario of benches/numpy_ref.py, which has none.
    ProcessNoise { translation: 0.1, quaternion: 0.001, angle: 0.03, shape: 0.0, ..ProcessNoise::default() }
}

/// The tracker settings of the step benchmarks: the paper's filter noise (twice the true
/// variance), one hypothesis, free scale, the given update method.
pub fn tracker_config(update: UpdateMethod, max_hypotheses: usize) -> TrackerConfig {
    TrackerConfig {
        obs_noise: TRUE_NOISE.scaled_variance(2.0),
        process_noise: process_noise(),
        max_hypotheses,
        update,
        ..TrackerConfig::default()
    }
}

/// A warmed-up tracker and the observations that follow.
pub struct Scenario {
    /// The tracker after [`WARM_UP`] frames.
    pub tracker: Tracker,
    /// The next [`STREAM`] observations, in order.
    pub frames: Vec<Observation>,
}

/// The paper's experiment for `hand` with the given motion and tracker settings: rough prior
/// (shape at the centre of each constrained range, pose and velocity from the truth at frame
/// 0), frame 0 as a plain update, then `WARM_UP − 1` full steps.
pub fn scenario_with(hand: Hand, motion: MotionConfig, config: TrackerConfig) -> Scenario {
    let model = hand.model();
    let l = model.layout();
    let cons = hand.constraints();
    let shape = hand.shape();
    let sim_cfg =
        SimConfig { seed: SEED, motion, noise: TRUE_NOISE, observed: ObservedEntries::paper(), ..SimConfig::default() };
    let mut sim = Simulator::new(&model, &cons, &shape, sim_cfg).expect("simulator");
    let truth0 = sim.truth_at(0);
    let Gaussian { mut mean, cov } =
        RoughPrior::default().build(&model, &cons, truth0.as_slice(), &shape).expect("prior");
    for i in l.pose().chain(l.velocity()) {
        mean[i] = truth0[i];
    }
    let mut tracker = Tracker::new(model, cons, mean, cov, config).expect("tracker");
    tracker.update(&sim.next_frame().observation).expect("first update");
    for _ in 1..WARM_UP {
        tracker.advance(&sim.next_frame().observation).expect("warm-up step");
    }
    let frames = (0..STREAM).map(|_| sim.next_frame().observation).collect();
    Scenario { tracker, frames }
}

/// [`scenario_with`] with the simulator's default motion.
pub fn scenario(hand: Hand, update: UpdateMethod, max_hypotheses: usize) -> Scenario {
    scenario_with(hand, MotionConfig::default(), tracker_config(update, max_hypotheses))
}

/// A realistic predicted Gaussian: the belief of a tracker after [`WARM_UP`] frames of the
/// default scenario (default update, one hypothesis), pushed through the prediction
/// `x ← A x`, `P ← A P Aᵀ + U` (DESIGN.md §3), i.e. what the truncation of frame
/// `WARM_UP + 1` receives.
pub fn predicted_gaussian(hand: Hand) -> (DVector<f64>, DMatrix<f64>) {
    let s = scenario(hand, UpdateMethod::default(), 1);
    let l = s.tracker.layout();
    let (d, m) = (l.dim(), l.pose_dim());
    let mut a = DMatrix::<f64>::identity(d, d);
    for i in 0..m {
        a[(i, i + m)] = 1.0;
    }
    let mean = &a * s.tracker.mean();
    let cov = &a * s.tracker.cov() * a.transpose() + s.tracker.config().process_noise.matrix(&l);
    (mean, (&cov + cov.transpose()) * 0.5)
}

/// Motion with the palm facing the camera (the finger flexion planes hold the viewing
/// direction), as in `tests/integration/ambiguity.rs`: every flexion is depth-ambiguous.
pub fn palm_facing_camera() -> MotionConfig {
    let h = std::f64::consts::FRAC_PI_4;
    MotionConfig {
        base_rotation: [h.cos(), h.sin(), 0.0, 0.0],
        rotation_amplitude: [0.05, 0.05, 0.05],
        ..MotionConfig::default()
    }
}
