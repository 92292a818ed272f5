//! The end-to-end image-path setup shared by `vision_e2e`'s tests and the `vision_sweep`
//! example: a two-finger sequence drawn by the renderer (320 × 240, forearm leaving the
//! bottom border) → PNG bytes → silhouette → features → rough pose → observation record →
//! tracker, 60 frames, the tracker set up as in the paper's experiment (`common`), and the
//! statistics over seeds that the tests bound.

use super::common::{lengths, median, process_noise, TRUE_NOISE};
use handfit::core::constraints::ConstraintSet;
use handfit::core::gaussian::Gaussian;
use handfit::core::model::HandModel;
use handfit::core::sim::{paper_hand_shape, RoughPrior, SimConfig, Simulator};
use handfit::core::tracker::{Estimate, TrackerConfig};
use handfit::vision::pipeline::{FrameResult, Pipeline, PipelineConfig};
use handfit::vision::sketch::Degradation;
use handfit::vision::synthetic::{png_from_mask, upright_motion, SyntheticConfig, SyntheticSequence};
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// Frames of every sequence.
pub const FRAMES: usize = 60;
/// The palm's roll about the hand's long axis (degrees) of [`upright_motion`].
pub const ROLL_DEG: f64 = 65.0;

/// The end of one run.
pub struct Outcome {
    pub last: Estimate,
    pub truth: DVector<f64>,
    /// Frames where the pipeline restarted the tracker (lost or drifting track).
    pub restarts: usize,
}

/// One seed's sequence: the model, Table 1, the hand of `r_0_3` = 35 px, its simulator on the
/// upright motion, and the tracker's prior — the paper's rough prior (shape at the centre of
/// Table 1's ranges) with the pose and velocity drawn near the truth — and configuration.
pub struct Sequence {
    pub model: HandModel,
    pub cons: ConstraintSet,
    pub sim: Simulator,
    pub mean: DVector<f64>,
    pub cov: DMatrix<f64>,
    pub tracker: TrackerConfig,
}

/// [`Sequence`] of `seed`, the scale fixed at its true value or free.
pub fn sequence(fixed_scale: bool, seed: u64) -> Sequence {
    let model = HandModel::two_finger();
    let l = model.layout();
    let cons = ConstraintSet::paper_table1(&l).unwrap();
    let shape = paper_hand_shape(35.0).expect("a finite r_0_3");
    let motion = upright_motion(320, 240, &model, &shape, ROLL_DEG);
    let sim_cfg = SimConfig { seed, motion, noise: TRUE_NOISE, ..SimConfig::default() };
    let sim = Simulator::new(&model, &cons, &shape, sim_cfg).unwrap();
    let truth0 = sim.truth_at(0);
    let mut rng = StdRng::seed_from_u64(seed ^ 0x5eed);
    let Gaussian { mut mean, cov } = RoughPrior::default().build(&model, &cons, &vec![0.0; l.dim()], &shape).unwrap();
    for i in l.pose().chain(l.velocity()) {
        mean[i] = truth0[i] + Normal::new(0.0, cov[(i, i)].sqrt()).unwrap().sample(&mut rng);
    }
    let tracker = TrackerConfig {
        process_noise: process_noise(),
        obs_noise: TRUE_NOISE.scaled_variance(2.0),
        fixed_scale: fixed_scale.then_some(motion.scale),
        ..TrackerConfig::default()
    };
    Sequence { model, cons, sim, mean, cov, tracker }
}

/// Runs seed `seed`'s sequence through the pipeline on the record alone and one track
/// ([`PipelineConfig::record_only`], the paper's path), its configuration adjusted by
/// `adjust`; `on_frame` sees every frame's result with the frame's truth.
pub fn run_with(
    fixed_scale: bool,
    damage: Option<Degradation>,
    seed: u64,
    adjust: impl Fn(&mut PipelineConfig),
    mut on_frame: impl FnMut(&FrameResult, &DVector<f64>),
) -> Outcome {
    let Sequence { model, cons, sim, mean, cov, tracker } = sequence(fixed_scale, seed);
    let config = SyntheticConfig { damage, ..SyntheticConfig::qvga() };
    let frames = SyntheticSequence::new(model.clone(), sim, config).unwrap();
    let mut config = PipelineConfig { tracker, ..PipelineConfig::record_only() };
    adjust(&mut config);
    let mut pipeline = Pipeline::with_prior(model, cons, mean, cov, config).unwrap();
    let (mut last, mut truth) = (None, None);
    let mut restarts = 0;
    let mut times = Vec::new();
    for frame in frames.frames(FRAMES) {
        let frame = frame.unwrap();
        let png = png_from_mask(&frame.mask).unwrap();
        let result = pipeline.step_png(&png).unwrap();
        times.push((result.timings.total.as_secs_f64() * 1e3, result.timings.rough.as_secs_f64() * 1e3));
        restarts += usize::from(result.reinitialised);
        on_frame(&result, &frame.truth);
        last = Some(result.estimate);
        truth = Some(frame.truth);
    }
    times.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (total, rough) = times[times.len() / 2];
    println!("median frame {total:.1} ms (rough stage {rough:.1} ms), slowest {:.1} ms", times[times.len() - 1].0);
    Outcome { last: last.unwrap(), truth: truth.unwrap(), restarts }
}

/// The true scale `s = |q|²` of a state.
pub fn scale_of(l: &handfit::core::layout::StateLayout, x: &DVector<f64>) -> f64 {
    l.quaternion().map(|i| x[i] * x[i]).sum()
}

/// Largest |error| over the six link lengths at the last frame: the scale-free `s·r` with
/// the scale free, `r` with it fixed (px).
pub fn worst_error(o: &Outcome, fixed_scale: bool) -> f64 {
    let l = o.last.layout;
    let s_true = scale_of(&l, &o.truth);
    lengths(l)
        .map(|(name, i)| {
            if fixed_scale {
                (o.last.mean[i] - o.truth[i]).abs()
            } else {
                (o.last.scale_free_of(&name).unwrap().value - s_true * o.truth[i]).abs()
            }
        })
        .fold(0.0, f64::max)
}

/// One seed's run in a sweep.
#[derive(Debug, Clone, Copy)]
pub struct SeedRun {
    pub seed: u64,
    /// [`worst_error`] (px).
    pub worst_px: f64,
    /// Frames with a restart.
    pub restarts: usize,
}

/// The figures of a sweep that its tests bound: statistics over the seeds, so that a
/// change at rounding level, which moves single seeds by tens of px (`vision_e2e`'s
/// docs), moves them little.
pub struct SweepStats {
    pub median_px: f64,
    /// Seeds whose worst error exceeds the bound asked for.
    pub beyond: usize,
    pub restarts: usize,
}

/// [`SweepStats`] of `runs`, counting the seeds beyond `bound_px`.
pub fn stats(runs: &[SeedRun], bound_px: f64) -> SweepStats {
    let w: Vec<f64> = runs.iter().map(|r| r.worst_px).collect();
    SweepStats {
        median_px: median(&w),
        beyond: runs.iter().filter(|r| r.worst_px > bound_px).count(),
        restarts: runs.iter().map(|r| r.restarts).sum(),
    }
}

/// Runs every seed of `seeds` (on as many threads as the machine has) and scores each.
pub fn sweep(
    seeds: impl IntoIterator<Item = u64>,
    fixed_scale: bool,
    damage: impl Fn(u64) -> Option<Degradation> + Sync,
    adjust: impl Fn(&mut PipelineConfig) + Sync,
) -> Vec<SeedRun> {
    let seeds: Vec<u64> = seeds.into_iter().collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(seeds.len().max(1));
    let mut runs: Vec<SeedRun> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut out = Vec::new();
                    while let Some(&seed) = seeds.get(next.fetch_add(1, std::sync::atomic::Ordering::Relaxed)) {
                        let o = run_with(fixed_scale, damage(seed), seed, &adjust, |_, _| {});
                        out.push(SeedRun { seed, worst_px: worst_error(&o, fixed_scale), restarts: o.restarts });
                    }
                    out
                })
            })
            .collect();
        workers.into_iter().flat_map(|w| w.join().expect("a sweep worker")).collect()
    });
    runs.sort_by_key(|r| r.seed);
    let line: Vec<String> = runs.iter().map(|r| format!("{}: {:.2} px/{}", r.seed, r.worst_px, r.restarts)).collect();
    println!("sweep (scale {}): {}", if fixed_scale { "fixed" } else { "free" }, line.join(", "));
    runs
}

/// The degradation of seed `seed`'s silhouettes (boundary noise, specks, holes).
pub fn degraded(seed: u64) -> Option<Degradation> {
    Some(Degradation { seed: seed + 20, ..Degradation::default() })
}

/// Seeds beyond which a sweep's worst error counts as far off (px): five times the
/// acceptance's 3 px, well above what a track that follows the hand ends with on these
/// sequences and below what a lost one does.
pub const FAR_PX: f64 = 15.0;

/// A run whose worst error exceeds this has lost the hand (px): the lost tracks measured
/// before the pipeline's recovery ended at 174–1059 px, tracks that follow the hand within
/// tens of px.
pub const LOST_PX: f64 = 100.0;
