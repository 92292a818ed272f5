//! The outline measurement in the pipeline (`ObserveConfig::outline`), over several
//! sequences of the crate's own renderer (two-finger, forearm, degraded boundaries, specks
//! and holes): figures over sequences (median, count beyond a bound), never one seed.
//!
//! `cargo test --release -p handfit-vision --test outline -- --nocapture` prints every
//! sequence's figures.

mod common;

use handfit_core::constraints::ConstraintSet;
use handfit_core::model::HandModel;
use handfit_core::sim::{paper_hand_shape, SimConfig, Simulator};
use handfit_core::tracker::SmootherConfig;
use handfit_vision::outline::OutlineConfig;
use handfit_vision::pipeline::{ObserveConfig, Pipeline, PipelineConfig};
use handfit_vision::sketch::Degradation;
use handfit_vision::synthetic::{upright_motion, SyntheticConfig, SyntheticSequence};
use handfit_vision::VisionError;

const SEEDS: std::ops::RangeInclusive<u64> = 1..=12;
const FRAMES: usize = 40;

/// Final worst |s·r − truth s·r| over the link lengths (px), in the better of the two
/// finger labellings (a two-finger silhouette does not tell its fingers apart), and the
/// restarts.
fn run(seed: u64, config: &PipelineConfig) -> (f64, usize) {
    let model = HandModel::two_finger();
    let l = model.layout();
    let cons = ConstraintSet::paper_table1(&l).expect("table 1");
    let shape = paper_hand_shape(35.0).expect("shape");
    let motion = upright_motion(320, 240, &model, &shape, 65.0);
    let sim = Simulator::new(&model, &cons, &shape, SimConfig { seed, motion, ..SimConfig::default() }).expect("sim");
    let damage = Some(Degradation { seed, boundary_flip: 0.1, specks: 8, holes: 2, ..Degradation::default() });
    let seq = SyntheticSequence::new(model.clone(), sim, SyntheticConfig { damage, ..SyntheticConfig::qvga() })
        .expect("sequence");
    let mut pipeline = Pipeline::new(model.clone(), cons, config.clone()).expect("pipeline");
    let (mut restarts, mut last) = (0, None);
    for frame in seq.frames(FRAMES) {
        let frame = frame.expect("frame");
        let r = pipeline.step_mask(&frame.mask).expect("step");
        restarts += usize::from(r.reinitialised && r.frame > 0);
        last = Some((r.estimate, frame.truth));
    }
    let (est, truth) = last.expect("frames");
    let s: f64 = l.quaternion().map(|i| truth[i] * truth[i]).sum();
    let worst = |swap: bool| {
        (0..2)
            .flat_map(|f| (1..=3).map(move |k| (f, k)))
            .map(|(f, k)| {
                let g = if swap { 1 - f } else { f };
                let got = est.get(&format!("r_{g}_{k}")).expect("length") * est.scale;
                (got - s * truth[l.r(f, k)]).abs()
            })
            .fold(0.0, f64::max)
    };
    (worst(false).min(worst(true)), restarts)
}

fn sweep(config: &PipelineConfig) -> (Vec<f64>, usize) {
    let (mut errors, mut restarts) = (Vec::new(), 0);
    for seed in SEEDS {
        let (e, r) = run(seed, config);
        println!("seed {seed}: worst {e:.2} px, {r} restarts");
        errors.push(e);
        restarts += r;
    }
    (errors, restarts)
}

fn with_outline() -> PipelineConfig {
    PipelineConfig {
        observe: ObserveConfig { outline: Some(OutlineConfig::default()), ..ObserveConfig::default() },
        ..PipelineConfig::record_only()
    }
}

#[test]
fn the_outline_tracks_rendered_sequences_better_than_the_record_alone() {
    let (record, record_restarts) = sweep(&PipelineConfig::record_only());
    let (outline, outline_restarts) = sweep(&with_outline());
    let n = record.len();
    let (mr, mo) = (common::median(&record), common::median(&outline));
    let beyond = |v: &[f64]| v.iter().filter(|&&e| e > 10.0).count();
    println!("record alone: median {mr:.2} px, {} > 10 px, {record_restarts} restarts", beyond(&record));
    println!("outline:      median {mo:.2} px, {} > 10 px, {outline_restarts} restarts", beyond(&outline));
    // Bounds with room for rounding-level changes (measured over these 12 sequences: a
    // median of 1.9 px against the record's 6.0 px, none beyond 10 px, no restart against 6).
    assert!(mo <= 4.5, "outline: median final worst {mo:.2} px over {n} sequences");
    assert!(mo <= 0.75 * mr, "outline: median {mo:.2} px, not clearly below the record's {mr:.2} px");
    assert!(beyond(&outline) <= 1, "outline: {} of {n} sequences beyond 10 px", beyond(&outline));
    assert!(2 * outline_restarts <= n, "outline: {outline_restarts} restarts in {n} sequences");
}

#[test]
fn outline_settings_are_validated() {
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    let mut config = with_outline();
    config.observe.outline = Some(OutlineConfig { spacing_px: 0.1, ..OutlineConfig::default() });
    let err = Pipeline::new(model.clone(), cons.clone(), config.clone()).expect_err("spacing below half a pixel");
    assert!(matches!(&err, VisionError::InvalidConfig { field, .. } if field.contains("spacing_px")), "{err}");
    config.observe.outline = Some(OutlineConfig { max_distance_px: f64::NAN, ..OutlineConfig::default() });
    let err = Pipeline::new(model.clone(), cons.clone(), config.clone()).expect_err("NaN gate");
    assert!(err.to_string().contains("max_distance_px"), "{err}");
    // With the smoother: accepted (the window keeps each frame's outline).
    let config = PipelineConfig { smoother: Some(SmootherConfig::default()), ..with_outline() };
    assert!(Pipeline::new(model, cons, config).is_ok());
}
