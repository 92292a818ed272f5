use handfit_core::constraints::ConstraintSet;
use handfit_core::gaussian::Gaussian;
use handfit_core::model::HandModel;
use handfit_core::prior::RoughPrior;
use nalgebra::DVector;

use crate::error::VisionError;
use crate::guided::GuidedConfig;
use crate::rough::RoughConfig;

use super::*;
use handfit_core::sim::paper_hand_shape;

fn pipeline(config: PipelineConfig) -> (Pipeline, DVector<f64>) {
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    let layout = model.layout();
    let mut pose = DVector::zeros(layout.dim());
    pose[layout.tx()] = 160.0;
    pose[layout.ty()] = 200.0;
    pose[layout.q(0)] = 0.8f64.sqrt();
    let shape = paper_hand_shape(35.0).expect("shape");
    let Gaussian { mut mean, mut cov } =
        RoughPrior::default().build(&model, &cons, pose.as_slice(), &shape).expect("prior");
    // A learnt shape: the truth, narrowed well below the prior.
    for (i, v) in layout.shape().zip(&shape) {
        mean[i] = *v;
        cov[(i, i)] *= 0.01;
    }
    let p = Pipeline::with_prior(model, cons, mean.clone(), cov, config).expect("pipeline");
    (p, mean)
}

#[test]
fn a_restart_keeps_the_scale_free_shape_with_inflated_capped_variances() {
    let config = PipelineConfig {
        recovery: RecoveryConfig { keep_shape: Some(4.0), ..RecoveryConfig::default() },
        ..PipelineConfig::default()
    };
    let (p, learnt) = pipeline(config);
    let layout = p.model().layout();
    // A restart belief at scale 0.5 (the tracker's is 0.8) with the prior's shape.
    let mut state = learnt.clone();
    state[layout.q(0)] = 0.5f64.sqrt();
    let reset = p.belief_around(&state).expect("belief");
    let Gaussian { mean, cov } = p.keep_shape(reset.clone());
    let tracker_cov = p.tracker().expect("tracker").cov();
    for i in layout.shape() {
        // s·r kept: 0.8 r_old = 0.5 r_new.
        assert!((0.5 * mean[i] - 0.8 * learnt[i]).abs() < 1e-9, "entry {i}");
        let k2 = (0.8f64 / 0.5).powi(2);
        let want = (4.0 * k2 * tracker_cov[(i, i)]).min(reset.cov[(i, i)]);
        assert!((cov[(i, i)] - want).abs() <= 1e-9 * want, "entry {i}: {} vs {want}", cov[(i, i)]);
        assert!(cov[(i, i)] <= reset.cov[(i, i)] * (1.0 + 1e-12));
        for j in layout.pose() {
            assert_eq!(cov[(i, j)], 0.0);
        }
    }
    assert!(cov.clone().cholesky().is_some(), "not positive definite");
    // The pose part is the restart's.
    for i in layout.pose() {
        assert_eq!(mean[i], reset.mean[i]);
    }
    // Without the setting the restart belief is returned as it is.
    let (p, _) = pipeline(PipelineConfig::default());
    assert_eq!(p.keep_shape(reset.clone()), reset);
}

#[test]
fn recovery_and_observe_settings_are_validated() {
    let bad = [
        PipelineConfig {
            recovery: RecoveryConfig { keep_shape: Some(0.5), ..RecoveryConfig::default() },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig { gate_probability: Some(1.0), ..ObserveConfig::default() },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig { anchor_std_px: Some(-1.0), ..ObserveConfig::default() },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig {
                noise_adaptation: Some(NoiseAdaptationConfig { samples: 8, min_samples: 16 }),
                ..ObserveConfig::default()
            },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig {
                noise_adaptation: Some(NoiseAdaptationConfig { samples: 8, min_samples: 0 }),
                ..ObserveConfig::default()
            },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig {
                rough: RoughConfig { budget_frames: 0, ..RoughConfig::default() },
                ..ObserveConfig::default()
            },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig {
                rough: RoughConfig { innovation_probability: 1.0, ..RoughConfig::default() },
                ..ObserveConfig::default()
            },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig {
                rough: RoughConfig { prediction_iou: Some(1.5), ..RoughConfig::default() },
                ..ObserveConfig::default()
            },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig {
                rough: RoughConfig { gated_refine_start: Some(0.0), ..RoughConfig::default() },
                ..ObserveConfig::default()
            },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig {
                guided: Some(GuidedConfig { stations: 2, ..GuidedConfig::default() }),
                ..ObserveConfig::default()
            },
            ..PipelineConfig::default()
        },
    ];
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    for config in bad {
        let e = Pipeline::new(model.clone(), cons.clone(), config).expect_err("refused");
        assert!(matches!(e, VisionError::InvalidConfig { .. }), "{e}");
    }
}

/// Masks of a rendered two-finger motion (320 × 240, forearm).
fn rendered_masks(seed: u64, frames: usize) -> Vec<Mask> {
    use crate::synthetic::{upright_motion, SyntheticConfig, SyntheticSequence};
    use handfit_core::sim::{SimConfig, Simulator};
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    let shape = paper_hand_shape(35.0).expect("shape");
    let motion = upright_motion(320, 240, &model, &shape, 10.0);
    let sim = Simulator::new(&model, &cons, &shape, SimConfig { seed, motion, ..SimConfig::default() }).expect("sim");
    let seq = SyntheticSequence::new(model, sim, SyntheticConfig::qvga()).expect("sequence");
    seq.frames(frames).map(|f| f.expect("frame").mask).collect()
}

#[test]
fn several_tracks_report_the_best_fitting_one_and_repeat_exactly() {
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    let config = PipelineConfig {
        observe: ObserveConfig { outline: Some(crate::outline::OutlineConfig::default()), ..ObserveConfig::default() },
        tracks: TracksConfig { count: 3, seed: 5, ..TracksConfig::default() },
        ..PipelineConfig::default()
    };
    let masks = rendered_masks(4, 8);
    // The other tracks, and the first frame's finger grids, run in parallel on the calling
    // rayon pool: one run on three threads, and below one on a single thread, which takes
    // them one after another.
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
        pool.install(|| {
            let mut p = Pipeline::new(model.clone(), cons.clone(), config.clone()).expect("pipeline");
            let results: Vec<FrameResult> = masks.iter().map(|m| p.step_mask(m).expect("frame")).collect();
            (p, results)
        })
    };
    let (p, results) = run(3);
    assert_eq!(p.others.len(), 2, "two more tracks");
    assert_eq!(p.fits.len(), 3);
    // The other tracks start from the search's next-best guesses: other poses, each
    // with the first frame's prior spread around it.
    let start = p.start.as_ref().expect("start").clone();
    let layout = p.model.layout();
    // A track started from a search's guess keeps the shape the search started from and is
    // at rest; a draw from the prior (fewer distinct guesses than tracks) moves both.
    let guessed = |s: &Gaussian| layout.shape().chain(layout.velocity()).all(|i| s.mean[i] == start.mean[i]);
    let mut from_guesses = 0;
    for (k, o) in p.others.iter().enumerate() {
        let s = o.start.as_ref().expect("start");
        let pose = |m: &nalgebra::DVector<f64>| {
            nalgebra::DVector::from_iterator(layout.pose_dim(), layout.pose().map(|i| m[i]))
        };
        assert!((pose(&s.mean) - pose(&start.mean)).norm() > 1e-6, "track {} starts where track 0 does", k + 1);
        if guessed(s) {
            from_guesses += 1;
            let want = p.belief_around(&s.mean).expect("belief");
            assert!((&s.cov - &want.cov).amax() < 1e-9, "track {} is not started from a search's guess", k + 1);
        } else {
            assert!((&s.cov - &start.cov).amax() < 1e-12, "track {}: a draw keeps the prior's spread", k + 1);
        }
    }
    log::debug!("{from_guesses} of 2 tracks start from a search's guess");
    assert!(p.candidates.is_empty(), "the candidates are used up");
    // The starts are distinct hypotheses: no two project within the outline's gate of
    // each other, up to the mirror relabelling.
    let starts: Vec<&nalgebra::DVector<f64>> = std::iter::once(&start.mean)
        .chain(p.others.iter().filter_map(|o| o.start.as_ref().filter(|s| guessed(s)).map(|s| &s.mean)))
        .collect();
    for a in 0..starts.len() {
        for b in a + 1..starts.len() {
            let d = super::tracks::projected_distance(&p.model, starts[a], starts[b]).expect("distance");
            assert!(d > p.distinct_px(), "tracks {a} and {b} start {d:.2} px apart");
        }
    }
    // The last frame reports the track with the least mean fit, and its estimate is that
    // track's own.
    let last = results.last().expect("frames");
    let mean_fit = |&(sum, n): &(f64, usize)| sum / n as f64;
    let least = (0..3).min_by(|&a, &b| mean_fit(&p.fits[a]).total_cmp(&mean_fit(&p.fits[b]))).expect("tracks");
    assert_eq!(last.track, least);
    let chosen = if least == 0 { p.tracker() } else { p.others[least - 1].tracker() };
    let own = chosen.expect("tracker").estimate();
    assert!((&own.mean - &last.estimate.mean).norm() < 1e-12, "the reported estimate is the chosen track's");
    // Every track's estimate, in the order `track` names them.
    let all = p.track_estimates();
    assert_eq!(all.len(), 3);
    assert!((&all[least].mean - &last.estimate.mean).norm() < 1e-12, "track_estimates()[track] is the reported one");
    // Seeded: a second run repeats every frame, whether the tracks step in parallel or
    // one after another.
    let (_, again) = run(1);
    for (a, b) in results.iter().zip(&again) {
        assert_eq!(a.track, b.track);
        assert_eq!(a.estimate.mean, b.estimate.mean);
        assert_eq!(a.estimate.cov, b.estimate.cov);
    }
    // One track: none other is made and every frame is track 0.
    let mut single =
        Pipeline::new(model, cons, PipelineConfig { tracks: TracksConfig { count: 1, ..config.tracks }, ..config })
            .expect("pipeline");
    for m in &masks {
        assert_eq!(single.step_mask(m).expect("frame").track, 0);
    }
    assert!(single.others.is_empty());
}

#[test]
fn the_number_of_tracks_is_validated() {
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    for count in [0, MAX_TRACKS + 1] {
        let config =
            PipelineConfig { tracks: TracksConfig { count, ..TracksConfig::default() }, ..PipelineConfig::default() };
        let e = Pipeline::new(model.clone(), cons.clone(), config).expect_err("refused");
        assert!(matches!(e, VisionError::InvalidConfig { field: "tracks.count", .. }), "{e}");
    }
}

#[test]
fn the_mixture_and_median_reports_keep_the_best_tracks_pose_and_summarise_the_tracks_shape() {
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    let tracks = |report| TracksConfig { count: 3, seed: 5, report, ..TracksConfig::default() };
    let config = |report| PipelineConfig {
        observe: ObserveConfig { outline: Some(crate::outline::OutlineConfig::default()), ..ObserveConfig::default() },
        tracks: tracks(report),
        ..PipelineConfig::default()
    };
    let masks = rendered_masks(4, 8);
    let mut best = Pipeline::new(model.clone(), cons.clone(), config(TrackReport::BestFit)).expect("pipeline");
    let mut mixed = Pipeline::new(model.clone(), cons.clone(), config(TrackReport::Mixture)).expect("pipeline");
    let mut median = Pipeline::new(model.clone(), cons.clone(), config(TrackReport::Median)).expect("pipeline");
    let pair = handfit_core::mirror::mirror_pairing(&model).expect("two-finger mirror");
    for m in &masks {
        let b = best.step_mask(m).expect("frame");
        let x = mixed.step_mask(m).expect("frame");
        let d = median.step_mask(m).expect("frame");
        assert_eq!((b.track, &b.estimate.mean, &b.estimate.cov), (d.track, &d.estimate.mean, &d.estimate.cov));
        assert_eq!(d.estimate.hypotheses.len(), 3);
        // The report changes nothing the tracks do: the same track, the same pose.
        assert_eq!(b.track, x.track);
        assert_eq!(b.estimate.mean, x.estimate.mean);
        assert_eq!(b.estimate.cov, x.estimate.cov);
        // One hypothesis per track, equal weights.
        assert_eq!(x.estimate.hypotheses.len(), 3);
        assert!(x.estimate.is_mixture());
        assert!(x.estimate.hypotheses.iter().all(|h| (h.weight - 1.0 / 3.0).abs() < 1e-15));
        // Each length is the mean of the tracks' lengths in the reported track's labelling
        // (the labelling nearer in the image), and its variance is the tracks' mean variance
        // plus their spread.
        let all = mixed.track_estimates();
        let reference = &all[x.track];
        for s in x.estimate.scale_free.iter() {
            let of = |e: &Estimate| {
                let plain = super::tracks::projected_distance(&model, &e.mean, &reference.mean).expect("distance");
                let direct = super::tracks::joint_distance(&model, &e.mean, &reference.mean).expect("distance");
                // Mirrored where the plain labelling is not the nearer one.
                let name = &s.name;
                let source = if direct > plain {
                    let layout = model.layout();
                    let i = layout.index_of(name).expect("name");
                    match (0..2).flat_map(|f| (1..=3).map(move |j| (f, j))).find(|&(f, j)| layout.r(f, j) == i) {
                        Some((f, j)) => format!("r_{}_{j}", pair[f]),
                        None => name.clone(),
                    }
                } else {
                    name.clone()
                };
                let l = e.scale_free_of(&source).expect("length");
                (l.value, l.std)
            };
            let v: Vec<(f64, f64)> = all.iter().map(of).collect();
            let m = v.iter().map(|x| x.0).sum::<f64>() / 3.0;
            let var = v.iter().map(|x| x.1 * x.1 + (x.0 - m).powi(2)).sum::<f64>() / 3.0;
            assert!((s.value - m).abs() < 1e-9, "{}: {} against {m}", s.name, s.value);
            assert!((s.std - var.sqrt()).abs() < 1e-9, "{}: std {} against {}", s.name, s.std, var.sqrt());
            // The median report: the middle track's length, and its band the median variance
            // plus the tracks' spread by the small-sample MAD (the same tracks: the report
            // changes nothing the tracks do).
            let r = d.estimate.scale_free_of(&s.name).expect("median's length");
            let mut values: Vec<f64> = v.iter().map(|x| x.0).collect();
            values.sort_by(f64::total_cmp);
            let mut variances: Vec<f64> = v.iter().map(|x| x.1 * x.1).collect();
            variances.sort_by(f64::total_cmp);
            let mut deviations: Vec<f64> = values.iter().map(|x| (x - values[1]).abs()).collect();
            deviations.sort_by(f64::total_cmp);
            let spread = 1.495 * 1.4826 * deviations[1];
            assert!((r.value - values[1]).abs() < 1e-9, "{}: median {} against {}", s.name, r.value, values[1]);
            let want = (variances[1] + spread * spread).sqrt();
            assert!((r.std - want).abs() < 1e-9, "{}: median's std {} against {want}", s.name, r.std);
        }
    }
}

/// The silhouettes of the first `frames` frames of a foreign sequence in `fixtures/foreign`.
fn foreign_masks(sequence: &str, frames: usize) -> Vec<Mask> {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/foreign").join(sequence);
    (0..frames)
        .map(|k| {
            let path = dir.join(format!("frame_{k:04}.png"));
            crate::load_silhouette(&path, &crate::MaskConfig::default()).expect("foreign frame")
        })
        .collect()
}

#[test]
fn a_track_that_merges_with_another_restarts_at_a_distinct_pose() {
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    let config = PipelineConfig {
        observe: ObserveConfig { outline: Some(crate::outline::OutlineConfig::default()), ..ObserveConfig::default() },
        tracks: TracksConfig { count: 2, ..TracksConfig::default() },
        ..PipelineConfig::default()
    };
    let masks = foreign_masks("two_00", super::tracks::MERGE_SEARCH_FRAMES + 2);
    let mut p = Pipeline::new(model.clone(), cons, config).expect("pipeline");
    p.step_mask(&masks[0]).expect("frame 0");
    // Track 1 made a copy of track 0: one hypothesis carried twice.
    let mut twin = p.clone();
    twin.others.clear();
    twin.fits.clear();
    twin.config.tracks = TracksConfig::default();
    p.others[0] = twin;
    p.fits[1] = p.fits[0];
    let distance = |p: &Pipeline| {
        let all = p.track_estimates();
        super::tracks::projected_distance(&model, &all[0].mean, &all[1].mean).expect("distance")
    };
    let bound = p.config.tracker.obs_noise.position;
    for (k, m) in masks.iter().enumerate().skip(1) {
        p.step_mask(m).expect("frame");
        if p.frame() < super::tracks::MERGE_SEARCH_FRAMES {
            assert!(distance(&p) < 1e-9, "frame {k}: the twins stay one track until the search");
        }
    }
    assert_eq!(p.last_merge_search, super::tracks::MERGE_SEARCH_FRAMES, "the merge was searched once");
    let d = distance(&p);
    assert!(d > bound, "after the search the tracks are {d:.3} px apart");
    assert_eq!(p.others[0].frame(), p.frame(), "the restarted track counts the sequence's frames");
}

#[test]
fn track_reports_parse_their_names_and_refuse_others() {
    for name in TrackReport::NAMES {
        let r = TrackReport::parse(name).expect("a listed name");
        assert_eq!(r.name(), name);
        let read: TracksConfig = serde_json::from_str(&format!("{{\"report\": \"{name}\"}}")).expect("json");
        assert_eq!(read.report, r, "serde and parse agree on {name}");
    }
    assert_eq!(TracksConfig::default().report, TrackReport::Median);
    let e = TrackReport::parse("average").expect_err("unknown");
    assert!(matches!(e, VisionError::InvalidConfig { field: "tracks.report", .. }), "{e}");
}

#[test]
fn tracks_share_a_frames_features_and_field_only_under_the_same_settings() {
    use crate::outline::OutlineConfig;
    let masks = rendered_masks(4, 1);
    let outline = |spacing_px| ObserveConfig {
        outline: Some(OutlineConfig { spacing_px, ..OutlineConfig::default() }),
        ..ObserveConfig::default()
    };
    let (mut with, _) = pipeline(PipelineConfig { observe: outline(4.0), ..PipelineConfig::default() });
    let inputs = with.frame_inputs(&masks[0]).expect("inputs");
    // Derived again by a track of the same settings: the same features and field samples.
    let (mut same, _) = pipeline(PipelineConfig { observe: outline(4.0), ..PipelineConfig::default() });
    assert!(same_frame_inputs(&with.config.observe, &same.config.observe));
    let again = same.frame_inputs(&masks[0]).expect("inputs");
    assert_eq!(inputs.features, again.features);
    let (a, b) = (inputs.field.as_ref().expect("field"), again.field.as_ref().expect("field"));
    assert_eq!(a.boundary(), b.boundary());
    // Other outline spacing, no outline, other feature thresholds: derived by the track itself.
    let (spaced, _) = pipeline(PipelineConfig { observe: outline(6.0), ..PipelineConfig::default() });
    assert!(!same_frame_inputs(&with.config.observe, &spaced.config.observe));
    let (plain, _) = pipeline(PipelineConfig::record_only());
    assert!(!same_frame_inputs(&with.config.observe, &plain.config.observe));
    let mut observe = outline(4.0);
    observe.features.min_palm_radius_px += 1.0;
    let (other, _) = pipeline(PipelineConfig { observe, ..PipelineConfig::default() });
    assert!(!same_frame_inputs(&with.config.observe, &other.config.observe));
}

#[test]
fn the_other_tracks_take_their_own_rough_schedule() {
    use crate::rough::RoughEvery;
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    let config = |rough_every| PipelineConfig {
        tracks: TracksConfig { count: 3, rough_every, ..TracksConfig::default() },
        ..PipelineConfig::default()
    };
    let masks = rendered_masks(4, 6);
    for (rough_every, others) in [(None, RoughEvery::Always), (Some(RoughEvery::WhenNeeded), RoughEvery::WhenNeeded)] {
        let mut p = Pipeline::new(model.clone(), cons.clone(), config(rough_every)).expect("pipeline");
        let mut passed = 0;
        for m in &masks {
            p.step_mask(m).expect("frame");
            passed += p.others.iter().filter(|o| o.since_search > 0).count();
        }
        assert_eq!(p.others.len(), 2);
        assert_eq!(p.config.observe.rough.every, RoughEvery::Always, "track 0 keeps the pipeline's schedule");
        assert!(p.others.iter().all(|o| o.config.observe.rough.every == others), "{rough_every:?}");
        // Passed frames only on the schedule that lets them pass.
        assert_eq!(passed > 0, others == RoughEvery::WhenNeeded, "{rough_every:?}: {passed} passed frames");
    }
}

/// Every numeric setting of `config` by its path (`observe.outline.max_distance_px`), from
/// its serialised form, options with a value included.
fn numeric_settings(config: &PipelineConfig) -> Vec<(String, f64)> {
    fn walk(prefix: &str, v: &serde_json::Value, out: &mut Vec<(String, f64)>) {
        match v {
            serde_json::Value::Number(n) => out.push((prefix.to_string(), n.as_f64().expect("a number"))),
            serde_json::Value::Object(o) => {
                for (k, x) in o {
                    walk(&format!("{prefix}.{k}"), x, out);
                }
            }
            serde_json::Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    walk(&format!("{prefix}[{i}]"), x, out);
                }
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk("", &serde_json::to_value(config).expect("serialisable"), &mut out);
    out
}

#[test]
fn the_image_scale_multiplies_every_pixel_setting_and_nothing_else() {
    // With every optional pixel setting given, so that none is skipped as absent.
    let mut base = PipelineConfig::default();
    base.observe.anchor_std_px = Some(2.0);
    base.observe.assemble.fallback_wrist_std_px = Some(3.0);
    let k = 2.5;
    let scaled = base.at_image_scale(k);
    assert_eq!(scaled.image_scale, ImageScale::default(), "applied: the scaled settings are not scaled again");
    // The settings that are lengths in pixels: every `*_px`, and those documented in px
    // without the suffix; the quaternion's by √k, the area-counting prior weight by k².
    let by_k = [
        ".tracker.process_noise.translation",
        ".tracker.obs_noise.position",
        ".tracker.obs_noise.offset",
        ".init.search_translation_std",
    ];
    let by_root = [".tracker.process_noise.quaternion", ".init.search_quaternion_std"];
    let (before, after) = (numeric_settings(&base), numeric_settings(&scaled));
    assert_eq!(before.len(), after.len());
    let mut pixel = 0;
    for ((name, a), (same, b)) in before.iter().zip(&after) {
        assert_eq!(name, same);
        let factor = if name.ends_with("_px") || by_k.contains(&name.as_str()) {
            pixel += 1;
            k
        } else if by_root.contains(&name.as_str()) {
            k.sqrt()
        } else if name == ".observe.rough.prior_weight" {
            k * k
        } else if name == ".mask.cleanup_radius" {
            (a * k).round() / a
        } else if name == ".image_scale" {
            1.0 / a
        } else {
            1.0
        };
        assert!((b - a * factor).abs() <= 1e-12 * (1.0 + a.abs()), "{name}: {a} → {b}, expected × {factor}");
    }
    assert!(pixel >= 20, "only {pixel} pixel settings found");
    // The identity at 1, and validation of the factor.
    assert_eq!(base.at_image_scale(1.0), base);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let config = PipelineConfig { image_scale: ImageScale(bad), ..PipelineConfig::default() };
        let model = HandModel::two_finger();
        let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
        match Pipeline::new(model, cons, config) {
            Err(VisionError::InvalidConfig { field: "image_scale", .. }) => {}
            other => panic!("image_scale {bad}: {:?}", other.map(|_| ())),
        }
    }
}

#[test]
fn a_pipeline_at_an_image_scale_works_in_that_images_pixels() {
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    let config = PipelineConfig { image_scale: ImageScale(2.0), ..PipelineConfig::default() };
    let p = Pipeline::new(model.clone(), cons.clone(), config.clone()).expect("pipeline");
    assert_eq!(p.config(), &config.at_image_scale(2.0));
    assert_eq!(p.config().observe.outline.expect("outline").max_distance_px, 20.0);
    assert_eq!(p.config().mask.cleanup_radius, 2);
    assert_eq!(p.fit_settings().max_distance_px, 20.0);
    // Without an outline the fit's settings are the default outline's at the image scale,
    // on every track.
    let record = PipelineConfig {
        image_scale: ImageScale(2.0),
        tracks: TracksConfig { count: 3, ..TracksConfig::default() },
        ..PipelineConfig::record_only()
    };
    let mut p = Pipeline::new(model.clone(), cons.clone(), record).expect("pipeline");
    for m in &rendered_masks(4, 2) {
        p.step_mask(m).expect("frame");
    }
    assert_eq!(p.others.len(), 2);
    for track in std::iter::once(&p).chain(&p.others) {
        assert_eq!(track.fit_settings().max_distance_px, 20.0);
        assert_eq!(track.distinct_px(), 20.0);
    }
    let plain = Pipeline::new(model, cons, PipelineConfig::record_only()).expect("pipeline");
    assert_eq!(plain.fit_settings().max_distance_px, 10.0);
}
