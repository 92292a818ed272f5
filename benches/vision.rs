//! The vision stages (the latency targets, BENCHMARKS.md) on rendered, degraded silhouettes:
//!
//! - `vision/features_320x240`, `vision/features_640x480`: `features_from_mask` on a mask
//!   decoded from a PNG (the decode and the silhouette extraction are outside the timing —
//!   the same work as OpenCV's contour/hull/defects/distance-transform/fitLine pipeline in
//!   `benches/compare.py`, which reads the same PNGs);
//! - `vision/silhouette_320x240` (extra): PNG bytes → silhouette (`decode_png`, then
//!   `mask_from_image`: Otsu threshold, open/close clean-up, largest component, holes
//!   filled), the first part of `pipeline/frame_320x240`;
//! - `vision/rough_320x240`: `rough_pose` at the tracker's prediction (after predict and
//!   truncate) for the frame, with a reused workspace;
//! - `vision/spans_320x240`: one of the rough stage's renderings without its comparison:
//!   `HandShapes::set_from_state` at the frame's prediction and `HandShapes::for_each_span`;
//! - `pipeline/frame_320x240`: `Pipeline::step_png` on the frame's PNG bytes in memory:
//!   decode, silhouette, features, predict + truncate, rough stage, assembly, update and
//!   the estimate, on the paper's path (the feature record alone, one track:
//!   `PipelineConfig::record_only`), as every id below but `default_frame_320x240`;
//! - `pipeline/outline_frame_320x240`: the same with the outline measurement
//!   (`observe.outline`, its defaults), one track, tracked with it from the same prior;
//! - `pipeline/default_frame_320x240`: the default pipeline (the outline measurement, five
//!   tracks), tracked with it from the same prior (tracks 1.. drawn from it); frames that
//!   restart a track are left out;
//! - `pipeline/foreign_frame_320x240`, `pipeline/foreign_five_frame_320x240`: the record
//!   path (first frame searched, no prior given) on a foreign sequence's frames read
//!   from [`FOREIGN`] (two fingers) and [`FOREIGN_FIVE`] (five fingers; drawn by another
//!   renderer): frames [`WARM_UP`].. [`WARM_UP`] + [`FRAMES`], each with the state before
//!   it; a frame that restarts the track (a full search) is left out of the cycle;
//! - `pipeline/when_needed_frame_320x240`, `pipeline/when_needed_outline_frame_320x240`,
//!   `pipeline/when_needed_foreign_frame_320x240`: `frame_320x240`, `outline_frame_320x240`
//!   and `foreign_frame_320x240` with the rough stage's search only where needed
//!   (`observe.rough.every = "when_needed"`), tracked so from the start (frames that
//!   restart left out): the cycle holds the frames that search and those that pass the
//!   prediction on, in the proportion the schedule gives them.
//!
//! Inputs: the end-to-end test's sequence (`tests/integration/vision_e2e.rs`: two fingers,
//! the paper's hand B, seed 7, roll 65°, a forearm leaving the bottom border) drawn with
//! the degradations of the vision tests ([`Degradation::default`] with seed 21: boundary
//! noise, specks, holes, gray noise thresholded back). The tracker runs [`WARM_UP`] frames
//! from PNG bytes first; the rough and pipeline ids cycle through the next [`FRAMES`]
//! frames, each with the pipeline's state just before it (cloned outside the timing).
//!
//! The feature masks are the sequence's frame [`FEATURE_FRAME`] at both sizes; they are
//! also committed as `fixtures/bench/mask_{320x240,640x480}.png` for `compare.py`. The
//! setup checks that the fixtures still are those masks; `REGENERATE=1` rewrites them.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::measurement::WallTime;
use criterion::{BatchSize, BenchmarkGroup, Criterion};
use handfit::core::constraints::ConstraintSet;
use handfit::core::gaussian::Gaussian;
use handfit::core::model::HandModel;
use handfit::core::sim::Simulator;
use handfit::core::sim::{paper_hand_shape, RoughPrior, SimConfig};
use handfit::core::tracker::TrackerConfig;
use handfit::vision::outline::OutlineConfig;
use handfit::vision::pipeline::{ObserveConfig, Pipeline, PipelineConfig};
use handfit::vision::render::{HandShapes, RenderConfig};
use handfit::vision::rough::{rough_pose, RoughConfig, RoughEvery, RoughWorkspace};
use handfit::vision::sketch::Degradation;
use handfit::vision::synthetic::{png_from_mask, upright_motion, SyntheticConfig, SyntheticSequence};
use handfit::vision::{decode_png, features_from_mask, mask_from_image, FeatureConfig, Features, Mask, MaskConfig};
use nalgebra::{DMatrix, DVector};

use crate::setup::{process_noise, TRUE_NOISE};

/// Frames tracked before the timed frames.
pub const WARM_UP: usize = 20;

/// Frames the rough and pipeline ids cycle through.
pub const FRAMES: usize = 20;

/// The frame whose mask the feature ids time.
pub const FEATURE_FRAME: usize = 24;

/// Seed of the simulated motion (as `vision_e2e`).
const SEED: u64 = 7;

/// Palm roll of the sequence, degrees (as `vision_e2e`).
const ROLL_DEG: f64 = 65.0;

/// The foreign sequence of `pipeline/foreign_frame_320x240` (two fingers), below the
/// repository root.
const FOREIGN: &str = "fixtures/foreign/two_04";

/// The foreign sequence of `pipeline/foreign_five_frame_320x240` (five fingers).
const FOREIGN_FIVE: &str = "fixtures/foreign/five_00";

/// `vision/*` and `pipeline/*`.
pub fn benches(c: &mut Criterion) {
    let features = FeatureConfig::default();
    let mut group = c.benchmark_group("vision");
    for (width, height) in [(320, 240), (640, 480)] {
        let mask = feature_mask(width, height);
        group.bench_function(format!("features_{width}x{height}"), |b| {
            b.iter(|| features_from_mask(black_box(&mask), &features).expect("features"))
        });
    }
    let frames = tracked_frames(PipelineConfig::record_only(), true);
    let mask_config = MaskConfig::default();
    let mut next = 0;
    group.bench_function("silhouette_320x240", |b| {
        b.iter(|| {
            let png = &frames[next % frames.len()].png;
            next += 1;
            mask_from_image(&decode_png(black_box(png)).expect("decode"), &mask_config).expect("silhouette")
        })
    });
    let rough = RoughConfig::default();
    let model = HandModel::two_finger();
    let mut workspace = RoughWorkspace::default();
    let mut next = 0;
    group.bench_function("rough_320x240", |b| {
        b.iter(|| {
            let f = &frames[next % frames.len()];
            next += 1;
            rough_pose(&f.mask, &f.features, &model, black_box(&f.mean), &f.cov, &rough, &mut workspace)
                .expect("rough pose")
        })
    });
    // One rendering of the rough stage's candidates, without the comparison: the shapes of
    // the frame's prediction and their row spans.
    let mut shapes = HandShapes::empty();
    let render = RenderConfig::default();
    let mut next = 0;
    group.bench_function("spans_320x240", |b| {
        b.iter(|| {
            let f = &frames[next % frames.len()];
            next += 1;
            shapes.set_from_state(&model, black_box(f.mean.as_slice()), &render).expect("shapes");
            let mut pixels = 0u32;
            shapes.for_each_span(320, 240, |_, i0, i1| pixels += i1 - i0 + 1);
            pixels
        })
    });
    group.finish();

    let mut group = c.benchmark_group("pipeline");
    bench_steps(&mut group, "frame_320x240", &frames);
    let outline = PipelineConfig {
        observe: ObserveConfig { outline: Some(OutlineConfig::default()), ..ObserveConfig::default() },
        ..PipelineConfig::record_only()
    };
    bench_steps(&mut group, "outline_frame_320x240", &tracked_frames(outline.clone(), false));
    bench_steps(&mut group, "default_frame_320x240", &tracked_frames(PipelineConfig::default(), false));
    bench_steps(&mut group, "foreign_frame_320x240", &foreign_frames(FOREIGN, HandModel::two_finger(), false));
    bench_steps(
        &mut group,
        "foreign_five_frame_320x240",
        &foreign_frames(FOREIGN_FIVE, HandModel::five_finger(), false),
    );
    let when_needed = |config: PipelineConfig| {
        let mut config = config;
        config.observe.rough.every = RoughEvery::WhenNeeded;
        config
    };
    bench_steps(
        &mut group,
        "when_needed_frame_320x240",
        &tracked_frames(when_needed(PipelineConfig::record_only()), false),
    );
    bench_steps(&mut group, "when_needed_outline_frame_320x240", &tracked_frames(when_needed(outline), false));
    bench_steps(
        &mut group,
        "when_needed_foreign_frame_320x240",
        &foreign_frames(FOREIGN, HandModel::two_finger(), true),
    );
    group.finish();
}

/// `Pipeline::step_png` on `frames` in turn, each from the state before it.
fn bench_steps(group: &mut BenchmarkGroup<'_, WallTime>, id: &str, frames: &[TrackedFrame]) {
    assert!(!frames.is_empty(), "{id}: no frame to time");
    let mut next = 0;
    group.bench_function(id, |b| {
        b.iter_batched_ref(
            || {
                let f = &frames[next % frames.len()];
                next += 1;
                (f.pipeline.clone(), &f.png)
            },
            |(pipeline, png)| pipeline.step_png(black_box(png.as_slice())).expect("pipeline step"),
            BatchSize::SmallInput,
        )
    });
}

/// The record path (with `when_needed`, the rough stage's search only where needed)
/// over the first [`WARM_UP`] + [`FRAMES`] frames of the foreign sequence `sequence` (read
/// from the fixtures), keeping the last [`FRAMES`] that did not restart the track.
fn foreign_frames(sequence: &str, model: HandModel, when_needed: bool) -> Vec<TrackedFrame> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(sequence);
    let cons = model.default_constraints().expect("the model's constraints");
    let mut config = PipelineConfig::record_only();
    if when_needed {
        config.observe.rough.every = RoughEvery::WhenNeeded;
    }
    let mut pipeline = Pipeline::new(model, cons, config).expect("pipeline");
    let mut frames = Vec::with_capacity(FRAMES);
    for k in 0..WARM_UP + FRAMES {
        let path = dir.join(format!("frame_{k:04}.png"));
        let png = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let before = pipeline.clone();
        let result = before.clone().step_png(png.as_slice()).expect("pipeline step");
        pipeline.step_png(png.as_slice()).expect("pipeline step");
        if k >= WARM_UP && !result.reinitialised {
            let mask = mask_from_image(&decode_png(&png).expect("decode"), &MaskConfig::default()).expect("silhouette");
            let mut prediction = before.tracker().expect("tracker").clone();
            prediction.predict().and_then(|()| prediction.truncate()).expect("prediction");
            frames.push(TrackedFrame {
                features: features_from_mask(&mask, &FeatureConfig::default()).expect("features"),
                png,
                mask,
                mean: prediction.mean().clone(),
                cov: prediction.cov().clone(),
                pipeline: before,
            });
        }
    }
    frames
}

/// One timed frame and the state before it.
struct TrackedFrame {
    /// The frame as PNG bytes.
    png: Vec<u8>,
    /// Its silhouette (decoded from `png`) and features.
    mask: Mask,
    features: Features,
    /// The tracker's prediction for the frame (after predict and truncate).
    mean: DVector<f64>,
    cov: DMatrix<f64>,
    /// The pipeline before the frame.
    pipeline: Pipeline,
}

/// The benchmark sequence at `width × height` (the end-to-end test's motion, degraded).
fn sequence(width: u32, height: u32) -> SyntheticSequence {
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("Table 1");
    let shape = paper_hand_shape(35.0).expect("a finite r_0_3");
    let motion = upright_motion(width, height, &model, &shape, ROLL_DEG);
    let sim = Simulator::new(
        &model,
        &cons,
        &shape,
        SimConfig { seed: SEED, motion, noise: TRUE_NOISE, ..SimConfig::default() },
    )
    .expect("simulator");
    let damage = Some(Degradation { seed: 21, ..Degradation::default() });
    let config = SyntheticConfig { width, height, damage, ..SyntheticConfig::qvga() };
    SyntheticSequence::new(model, sim, config).expect("sequence")
}

/// Frame `k` of the sequence as PNG bytes and the silhouette decoded from them.
fn png_frame(seq: &SyntheticSequence, k: usize) -> (Vec<u8>, Mask) {
    let png = png_from_mask(&seq.frame(k).expect("frame").mask).expect("png");
    let mask = mask_from_image(&decode_png(&png).expect("decode"), &MaskConfig::default()).expect("silhouette");
    (png, mask)
}

/// The feature ids' mask at `width × height`, checked against (or, with `REGENERATE=1`,
/// written to) its fixture.
fn feature_mask(width: u32, height: u32) -> Mask {
    let (png, mask) = png_frame(&sequence(width, height), FEATURE_FRAME);
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("fixtures/bench/mask_{width}x{height}.png"));
    if std::env::var_os("REGENERATE").is_some() {
        std::fs::write(&path, &png).expect("write the fixture");
    }
    let fixture = std::fs::read(&path).expect("fixtures/bench: run the benchmark once with REGENERATE=1");
    let stored = mask_from_image(&decode_png(&fixture).expect("decode"), &MaskConfig::default()).expect("silhouette");
    assert!(stored == mask, "{} is not the benchmark's mask any more: regenerate it (REGENERATE=1)", path.display());
    mask
}

/// The pipeline (`config` with the benchmark's tracker settings) tracked over [`WARM_UP`]
/// frames from PNG bytes, then the next [`FRAMES`] frames, each with the state before it;
/// with `steady`, a restart anywhere is an error, else the frames that restart are left out.
fn tracked_frames(config: PipelineConfig, steady: bool) -> Vec<TrackedFrame> {
    let seq = sequence(320, 240);
    let model = seq.model().clone();
    let l = model.layout();
    let cons = ConstraintSet::paper_table1(&l).expect("Table 1");
    // The paper's rough prior (shape at the centre of Table 1's ranges), the pose of frame 0.
    let truth0 = seq.frame(0).expect("frame 0").truth;
    let Gaussian { mut mean, cov } = RoughPrior::default()
        .build(&model, &cons, truth0.as_slice(), &paper_hand_shape(35.0).expect("a finite r_0_3"))
        .expect("prior");
    for i in l.pose().chain(l.velocity()) {
        mean[i] = truth0[i];
    }
    let tracker = TrackerConfig {
        process_noise: process_noise(),
        obs_noise: TRUE_NOISE.scaled_variance(2.0),
        ..TrackerConfig::default()
    };
    let config = PipelineConfig { tracker, ..config };
    let mut pipeline = Pipeline::with_prior(model, cons, mean, cov, config).expect("pipeline");
    let mut frames = Vec::with_capacity(FRAMES);
    for k in 0..WARM_UP + FRAMES {
        let (png, mask) = png_frame(&seq, k);
        let restarts = !steady && pipeline.clone().step_png(png.as_slice()).expect("pipeline step").reinitialised;
        if k >= WARM_UP && !restarts {
            let mut prediction = pipeline.tracker().expect("tracker").clone();
            prediction.predict().and_then(|()| prediction.truncate()).expect("prediction");
            let features = features_from_mask(&mask, &FeatureConfig::default()).expect("features");
            frames.push(TrackedFrame {
                png: png.clone(),
                mask,
                features,
                mean: prediction.mean().clone(),
                cov: prediction.cov().clone(),
                pipeline: pipeline.clone(),
            });
        }
        let result = pipeline.step_png(png.as_slice()).expect("pipeline step");
        // The ids time steady-state frames: a track-loss restart (a full search) is not one.
        assert!(!steady || !result.reinitialised, "frame {k} of the benchmark sequence restarted the track");
    }
    frames
}
