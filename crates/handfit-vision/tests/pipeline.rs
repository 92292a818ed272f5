//! The pipeline's API: `observe` on one silhouette, `Pipeline` from PNG files and bytes,
//! with and without a prior, errors that leave the tracker untouched, `track_pngs`.

use handfit_core::constraints::ConstraintSet;
use handfit_core::gaussian::Gaussian;
use handfit_core::model::HandModel;
use handfit_core::sim::{paper_hand_shape, RoughPrior, SimConfig, Simulator};
use handfit_vision::pipeline::{observe, track_pngs, ObserveConfig, Pipeline, PipelineConfig};
use handfit_vision::synthetic::{png_from_mask, upright_motion, SyntheticConfig, SyntheticSequence};
use handfit_vision::VisionError;

fn sequence() -> (HandModel, ConstraintSet, SyntheticSequence) {
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    let shape = paper_hand_shape(35.0).expect("a finite r_0_3");
    let motion = upright_motion(320, 240, &model, &shape, 65.0);
    let sim =
        Simulator::new(&model, &cons, &shape, SimConfig { seed: 5, motion, ..SimConfig::default() }).expect("sim");
    let seq = SyntheticSequence::new(model.clone(), sim, SyntheticConfig::qvga()).expect("sequence");
    (model, cons, seq)
}

fn prior(model: &HandModel, cons: &ConstraintSet, truth: &nalgebra::DVector<f64>) -> Gaussian {
    let shape = paper_hand_shape(35.0).expect("a finite r_0_3");
    RoughPrior::default().build(model, cons, truth.as_slice(), &shape).expect("prior")
}

#[test]
fn observe_gives_a_record_the_tracker_accepts() {
    let (model, cons, seq) = sequence();
    let frame = seq.frame(30).expect("frame");
    let Gaussian { mean, cov } = prior(&model, &cons, &frame.truth);
    let (obs, rough) = observe(&frame.mask, &model, &mean, &cov, &ObserveConfig::default()).expect("observe");
    obs.validate(2).expect("a valid record");
    assert!(obs.wrist.is_some() && obs.palm_lines.iter().any(Option::is_some));
    assert!(!rough.candidates.is_empty() && rough.best().score > 0.8, "IoU {}", rough.best().score);
    assert_eq!(rough.correspondence.fingers.len(), 2);
    // Every present entry carries its own std.
    assert!(obs.wrist.and_then(|w| w.std).is_some());
    for a in obs.axes.iter().flatten().flatten() {
        assert!(a.std_alpha.is_some() && a.std_rho.is_some());
    }
    // A prediction of the wrong size is an error naming it.
    let err = observe(&frame.mask, &model, &mean.rows(0, 10).into_owned(), &cov, &ObserveConfig::default())
        .expect_err("wrong size");
    assert!(matches!(err, VisionError::Core { .. }), "{err}");
}

#[test]
fn pipeline_from_files_and_bytes_with_and_without_a_prior() {
    let (model, cons, seq) = sequence();
    let dir = std::env::temp_dir().join(format!("handfit-pipeline-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let mut paths = Vec::new();
    for k in 0..6 {
        let frame = seq.frame(k).expect("frame");
        let path = dir.join(format!("frame_{k:03}.png"));
        std::fs::write(&path, png_from_mask(&frame.mask).expect("png")).expect("write");
        paths.push(path);
    }
    // Without a prior: the first frame makes one.
    let mut p = Pipeline::new(model.clone(), cons.clone(), PipelineConfig::default()).expect("pipeline");
    assert!(p.tracker().is_none());
    let first = p.step_png(&paths[0]).expect("first frame");
    assert_eq!(first.frame, 0);
    assert!(p.initial_prior().is_some() && p.tracker().is_some());
    let truth0 = seq.frame(0).expect("frame").truth;
    let l = model.layout();
    let wrist_err = (first.estimate.mean[l.tx()] - truth0[l.tx()]).hypot(first.estimate.mean[l.ty()] - truth0[l.ty()]);
    assert!(wrist_err < 6.0, "first-frame wrist {wrist_err:.2} px off");
    // A bad file is an error and leaves the tracker as it was.
    let before = p.tracker().expect("tracker").mean().clone();
    let err = p.step_png(dir.join("missing.png").as_path()).expect_err("missing file");
    assert!(matches!(err, VisionError::Io { .. }), "{err}");
    let err = p.step_png(&b"not a png"[..]).expect_err("garbage");
    assert!(matches!(err, VisionError::NotPng { .. }), "{err}");
    assert_eq!(p.tracker().expect("tracker").mean(), &before);
    assert_eq!(p.frame(), 1);
    // Bytes work like files.
    let bytes = std::fs::read(&paths[1]).expect("read");
    let second = p.step_png(&bytes).expect("second frame");
    assert_eq!(second.frame, 1);
    assert!(second.timings.total >= second.timings.rough);

    // With a prior, through track_pngs.
    let Gaussian { mean, cov } = prior(&model, &cons, &truth0);
    let estimates =
        track_pngs(&paths, model, cons, Some(Gaussian::new(mean, cov)), PipelineConfig::default()).expect("track");
    assert_eq!(estimates.len(), paths.len());
    let last = estimates.last().expect("estimate");
    let truth = seq.frame(paths.len() - 1).expect("frame").truth;
    assert!((last.mean[l.tx()] - truth[l.tx()]).abs() < 4.0 && (last.mean[l.ty()] - truth[l.ty()]).abs() < 4.0);
    std::fs::remove_dir_all(&dir).ok();
}

/// One track on the record alone (`PipelineConfig::record_only`), so that the pipeline's
/// tracker is the reported one.
#[test]
fn a_skipped_frame_is_a_prediction_and_tracking_goes_on() {
    let (model, cons, seq) = sequence();
    let l = model.layout();
    // Without a belief there is nothing to predict: no estimate, the frame is not counted.
    let mut fresh = Pipeline::new(model.clone(), cons.clone(), PipelineConfig::default()).expect("pipeline");
    assert!(fresh.skip_frame().expect("skip").is_none());
    assert_eq!(fresh.frame(), 0);

    let Gaussian { mean, cov } = prior(&model, &cons, &seq.frame(0).expect("frame").truth);
    let mut p = Pipeline::with_prior(model.clone(), cons, mean, cov, PipelineConfig::record_only()).expect("pipeline");
    for k in 0..3 {
        p.step_mask(&seq.frame(k).expect("frame").mask).expect("frame with hand");
    }
    let posterior = p.tracker().expect("tracker").clone();
    let skipped = p.skip_frame().expect("skip").expect("a prediction");
    assert_eq!(p.frame(), 4, "the skipped frame counts");
    // The estimate is the posterior carried one frame ahead by its velocity, less certain.
    let mut expected = posterior.clone();
    expected.predict().expect("predict");
    expected.truncate().expect("truncate");
    assert_eq!(&skipped.mean, expected.mean());
    let moved = skipped.mean[l.tx()] - posterior.mean()[l.tx()];
    assert!((moved - posterior.mean()[l.vel(l.tx())]).abs() < 0.5, "moved {moved:.3} px");
    assert!(skipped.cov[(l.tx(), l.tx())] > posterior.cov()[(l.tx(), l.tx())]);
    assert_eq!(skipped.hypotheses.len(), posterior.estimate().hypotheses.len(), "hypotheses are kept");
    // The next frame predicts from the skipped one (not from the last posterior).
    let next = p.step_mask(&seq.frame(4).expect("frame").mask).expect("tracking goes on");
    assert_eq!(next.frame, 4);
    let truth = seq.frame(4).expect("frame").truth;
    assert!((next.estimate.mean[l.tx()] - truth[l.tx()]).abs() < 4.0, "{}", next.estimate.mean[l.tx()] - truth[l.tx()]);
}

#[test]
fn a_finger_without_protrusion_gets_its_axes_from_a_good_candidate_but_no_tip() {
    use handfit_core::measurement::project;
    use handfit_vision::assemble::{observation_from_features, AssembleConfig};
    use handfit_vision::rough::{rough_pose, RoughConfig, RoughWorkspace};
    use handfit_vision::{features_from_mask, FeatureConfig};
    let (model, cons, seq) = sequence();
    // A frame where a finger matched to a protrusion has at least two axes fitted.
    let (frame, features, mut rough, matched, f) = (0..40)
        .find_map(|k| {
            let frame = seq.frame(k).expect("frame");
            let Gaussian { mean, cov } = prior(&model, &cons, &frame.truth);
            let features = features_from_mask(&frame.mask, &FeatureConfig::default()).expect("features");
            let mut ws = RoughWorkspace::default();
            let rough = rough_pose(&frame.mask, &features, &model, &mean, &cov, &RoughConfig::default(), &mut ws)
                .expect("rough");
            let obs = observation_from_features(&frame.mask, &features, &model, &rough, &AssembleConfig::default())
                .expect("obs");
            let f = (0..2).find(|&f| {
                rough.correspondence.fingers[f].protrusion.is_some() && obs.axes[f].iter().flatten().count() >= 2
            })?;
            (rough.best().score >= 0.9).then_some((frame, features, rough, obs, f))
        })
        .expect("a frame with a matched, fitted finger");
    // The same finger as if no protrusion had shown it (curled toward the camera, merged).
    rough.correspondence.fingers[f].protrusion = None;
    let never = AssembleConfig { unmatched_finger_min_iou: None, ..AssembleConfig::default() };
    let without = observation_from_features(&frame.mask, &features, &model, &rough, &never).expect("obs");
    assert!(without.axes[f].iter().all(Option::is_none) && without.joints[f][3].is_none());
    let beyond =
        AssembleConfig { unmatched_finger_min_iou: Some(rough.best().score + 1e-6), ..AssembleConfig::default() };
    let without = observation_from_features(&frame.mask, &features, &model, &rough, &beyond).expect("obs");
    assert!(without.axes[f].iter().all(Option::is_none), "the candidate's IoU is below the threshold");
    let unmatched =
        observation_from_features(&frame.mask, &features, &model, &rough, &AssembleConfig::default()).expect("obs");
    assert!(unmatched.joints[f][3].is_none(), "no protrusion, no fingertip");
    assert_eq!(unmatched.axes[f], matched.axes[f], "the same axes, fitted along the candidate's links");
    let exact = project(&model, frame.truth.as_slice()).expect("projection");
    for j in 1..4 {
        if let (Some(a), Some(t)) = (unmatched.axes[f][j], exact.axes[f][j]) {
            assert!(handfit_vision::fit::wrap_angle(a.alpha - t.alpha).abs() < 3f64.to_radians(), "axis {j}");
        }
    }
    let bad = AssembleConfig { unmatched_finger_min_iou: Some(1.5), ..AssembleConfig::default() };
    assert!(observation_from_features(&frame.mask, &features, &model, &rough, &bad).is_err());
}

/// A prediction that has left the hand (here: a prior at 2.5× the scale in the image's
/// corner) is detected by the rough stage's IoU and the tracker restarts from a search of
/// the frame; a given prior is frame 0's belief, so the restart comes at a later frame. With
/// recovery off the same frames stay lost. A bad threshold is a config error.
#[test]
fn a_lost_track_is_detected_and_restarted_from_a_search() {
    let (model, cons, seq) = sequence();
    let l = model.layout();
    let frame0 = seq.frame(0).expect("frame");
    let Gaussian { mut mean, cov } = prior(&model, &cons, &frame0.truth);
    let k = 2.5f64.sqrt();
    for i in l.quaternion() {
        mean[i] *= k;
    }
    mean[l.tx()] = 20.0;
    mean[l.ty()] = 20.0;
    let run = |min_iou: f64| {
        let mut config = PipelineConfig::default();
        config.recovery.min_iou = min_iou;
        if min_iou == 0.0 {
            config.recovery.min_prediction_ratio = 0.0;
        }
        let mut p =
            Pipeline::with_prior(model.clone(), cons.clone(), mean.clone(), cov.clone(), config).expect("pipeline");
        let mut out = Vec::new();
        for k in 0..6 {
            let frame = seq.frame(k).expect("frame");
            let r = p.step_png(&png_from_mask(&frame.mask).expect("png")[..]).expect("step");
            let s_true: f64 = l.quaternion().map(|i| frame.truth[i].powi(2)).sum();
            out.push((r.reinitialised, r.rough.best().score, r.estimate.scale / s_true));
        }
        out
    };
    let on = run(0.6);
    let off = run(0.0);
    assert!(off.iter().all(|o| !o.0), "recovery off never restarts: {off:?}");
    // The given prior misses frame 0 already; it is kept there, and a later frame restarts.
    assert!(!on[0].0 && off[0].1 < 0.3, "the prior kept at the first frame: {on:?} / {off:?}");
    assert_eq!(on.iter().filter(|o| o.0).count(), 1, "one restart, then followed: {on:?}");
    let (_, iou, ratio) = *on.last().expect("frames");
    assert!(iou > 0.8 && (ratio - 1.0).abs() < 0.3, "after the restart IoU {iou:.3}, scale ratio {ratio:.3}: {on:?}");
    let (_, iou_off, ratio_off) = *off.last().expect("frames");
    assert!(iou_off < iou && (ratio_off - 1.0).abs() > (ratio - 1.0).abs(), "lost without recovery: {off:?}");
    println!("with recovery {on:?}\nwithout {off:?}");

    let mut bad = PipelineConfig::default();
    bad.recovery.min_iou = 1.5;
    let err = Pipeline::new(model.clone(), cons.clone(), bad).expect_err("min_iou 1.5");
    assert!(err.to_string().contains("recovery.min_iou"), "{err}");
    let mut bad = PipelineConfig::default();
    bad.recovery.min_prediction_ratio = -0.1;
    let err = Pipeline::new(model.clone(), cons.clone(), bad).expect_err("min_prediction_ratio -0.1");
    assert!(err.to_string().contains("recovery.min_prediction_ratio"), "{err}");
}

#[test]
fn a_smoother_reports_the_window_belief_and_follows_skipped_frames() {
    use handfit_core::tracker::SmootherConfig;
    let (model, cons, seq) = sequence();
    let l = model.layout();
    let frame0 = seq.frame(0).expect("frame");
    let Gaussian { mean, cov } = prior(&model, &cons, &frame0.truth);
    let config = PipelineConfig {
        smoother: Some(SmootherConfig { lag: 4, ..SmootherConfig::default() }),
        ..PipelineConfig::record_only()
    };
    let mut smoothed =
        Pipeline::with_prior(model.clone(), cons.clone(), mean.clone(), cov.clone(), config).expect("pipeline");
    let mut plain =
        Pipeline::with_prior(model.clone(), cons.clone(), mean, cov, PipelineConfig::record_only()).expect("pipeline");
    let mut differs = false;
    for k in 0..7 {
        let (a, b) = if k == 3 {
            let a = smoothed.skip_frame().expect("skip").expect("a belief");
            let b = plain.skip_frame().expect("skip").expect("a belief");
            (a, b)
        } else {
            let png = png_from_mask(&seq.frame(k).expect("frame").mask).expect("png");
            (smoothed.step_png(&png[..]).expect("step").estimate, plain.step_png(&png[..]).expect("step").estimate)
        };
        assert_eq!(a.cov, a.cov.transpose());
        assert!(a.cov.clone().cholesky().is_some(), "frame {k}: SPD");
        assert_eq!(a.hypotheses.len(), 1, "the window's single belief");
        // The wrapped filter is the plain pipeline's, step for step.
        assert_eq!(smoothed.tracker().expect("tracker").mean(), plain.tracker().expect("tracker").mean(), "frame {k}");
        differs |= l.shape().any(|i| (a.mean[i] - b.mean[i]).abs() > 1e-9);
    }
    assert!(differs, "the reported belief is the window's, not the filter's");

    let bad = PipelineConfig {
        smoother: Some(SmootherConfig { lag: 0, ..SmootherConfig::default() }),
        ..PipelineConfig::default()
    };
    let err = Pipeline::new(model.clone(), cons.clone(), bad).expect_err("smoother.lag");
    assert!(err.to_string().contains("smoother.lag"), "{err}");
}

#[test]
fn the_anchor_fills_what_the_measurement_left_out_with_the_rough_match() {
    let (model, cons, seq) = sequence();
    let frame = seq.frame(30).expect("frame");
    let Gaussian { mean, cov } = prior(&model, &cons, &frame.truth);
    let plain = ObserveConfig::default();
    let (obs, _) = observe(&frame.mask, &model, &mean, &cov, &plain).expect("observe");
    let anchored = ObserveConfig { anchor_std_px: Some(5.0), ..ObserveConfig::default() };
    let (with, rough) = observe(&frame.mask, &model, &mean, &cov, &anchored).expect("observe");
    let matched = handfit_core::measurement::project(&model, rough.best().state.as_slice()).expect("projection");
    for f in 0..2 {
        for j in 0..4 {
            let measured = obs.joints.get(f).and_then(|js| js[j]);
            let p = with.joints[f][j].expect("every joint present");
            match measured {
                Some(m) => assert_eq!(p, m, "a measured joint is kept as measured"),
                None => {
                    let a = matched.joints[f][j].expect("projected");
                    assert_eq!((p.u, p.v, p.std), (a.u, a.v, Some(5.0)));
                }
            }
        }
    }
    assert_eq!(with.axes, obs.axes);
    assert_eq!(with.palm_lines, obs.palm_lines);
}

#[test]
fn the_rough_schedule_searches_where_its_triggers_say_and_passes_the_prediction_on_otherwise() {
    use handfit_vision::rough::{RoughConfig, RoughEvery};
    let (model, cons, seq) = sequence();
    let truth0 = seq.frame(0).expect("frame 0").truth;
    let Gaussian { mean, cov } = prior(&model, &cons, &truth0);
    let frames: Vec<_> = (0..16).map(|k| seq.frame(k).expect("frame").mask).collect();
    let scheduled = |rough: RoughConfig| PipelineConfig {
        observe: ObserveConfig { rough, ..PipelineConfig::record_only().observe },
        ..PipelineConfig::record_only()
    };
    let budget = 3;
    let on = scheduled(RoughConfig { every: RoughEvery::WhenNeeded, budget_frames: budget, ..RoughConfig::default() });
    let recovery = on.recovery;
    let mut p = Pipeline::with_prior(model.clone(), cons.clone(), mean.clone(), cov.clone(), on).expect("pipeline");
    let (mut last_search, mut passed_in_a_row, mut passed) = (None::<f64>, 0, 0);
    for (k, mask) in frames.iter().enumerate() {
        let mut prediction = p.tracker().expect("tracker").clone();
        if k > 0 {
            prediction.predict().and_then(|()| prediction.truncate()).expect("prediction");
        }
        let r = p.step_mask(mask).expect("step");
        let rough = &r.rough;
        if rough.reduced {
            assert!(k > 0, "frame 0 searches");
            passed += 1;
            passed_in_a_row += 1;
            assert!(passed_in_a_row < budget, "frame {k}: more than {budget} frames without a search");
            // One rendering: the prediction itself is the match.
            assert_eq!(rough.evaluations, 1, "frame {k}");
            assert_eq!(rough.candidates.len(), 1, "frame {k}");
            assert_eq!(&rough.best().state, prediction.mean(), "frame {k}");
            assert_eq!(rough.best().score, rough.prediction_score, "frame {k}");
            // The overlap trigger let it pass: not lost, not drifting against the last search.
            let last = last_search.expect("a search before");
            let gate = recovery.min_iou.max(recovery.min_prediction_ratio * last);
            assert!(rough.prediction_score >= gate, "frame {k}: IoU {} below {gate}", rough.prediction_score);
        } else {
            assert!(rough.evaluations > 1, "frame {k}");
            last_search = Some(rough.best().score);
            passed_in_a_row = 0;
        }
    }
    assert!(passed > 0, "no frame passed the prediction on");
    // A χ² test at a vanishing probability fails every record: every frame searches.
    let strict = scheduled(RoughConfig {
        every: RoughEvery::WhenNeeded,
        innovation_probability: 1e-9,
        ..RoughConfig::default()
    });
    let mut p = Pipeline::with_prior(model.clone(), cons.clone(), mean.clone(), cov.clone(), strict).expect("pipeline");
    for (k, mask) in frames.iter().enumerate() {
        let r = p.step_mask(mask).expect("step");
        assert!(!r.rough.reduced, "frame {k} passed the prediction on");
    }
    // Always (the default): every frame searches.
    let mut p = Pipeline::with_prior(model, cons, mean, cov, PipelineConfig::default()).expect("pipeline");
    for mask in &frames {
        let r = p.step_mask(mask).expect("step");
        assert!(!r.rough.reduced && r.rough.evaluations > 1);
    }
}

#[test]
fn the_prediction_match_is_the_reduced_rough_stage_without_a_search() {
    use handfit_vision::rough::{prediction_match, rough_pose, RoughConfig, RoughWorkspace};
    use handfit_vision::{features_from_mask, FeatureConfig};
    let (model, cons, seq) = sequence();
    let reduced = RoughConfig { prediction_iou: Some(0.0), gated_refine_start: None, ..RoughConfig::default() };
    let mut ws = RoughWorkspace::default();
    for k in [0, 9, 23] {
        let frame = seq.frame(k).expect("frame");
        // A prediction off the truth, so that the match is not the best the image allows.
        let mut truth = frame.truth.clone();
        truth[model.layout().tx()] += 4.0;
        let Gaussian { mean, cov } = prior(&model, &cons, &truth);
        let features = features_from_mask(&frame.mask, &FeatureConfig::default()).expect("features");
        let gated = rough_pose(&frame.mask, &features, &model, &mean, &cov, &reduced, &mut ws).expect("rough");
        let passed =
            prediction_match(&frame.mask, &features, &model, &mean, &RoughConfig::default(), &mut ws).expect("match");
        assert!(gated.reduced && passed.reduced);
        assert_eq!(passed, gated, "frame {k}");
        assert_eq!((passed.evaluations, passed.candidates.len()), (1, 1));
    }
    // A mean of the wrong size is an error.
    let frame = seq.frame(0).expect("frame");
    let features = features_from_mask(&frame.mask, &FeatureConfig::default()).expect("features");
    let short = nalgebra::DVector::zeros(5);
    let err = prediction_match(&frame.mask, &features, &model, &short, &RoughConfig::default(), &mut ws);
    assert!(matches!(err, Err(VisionError::Core { .. })));
}

/// The drift check reads the prediction's IoU from the rough stage's result instead of
/// rendering the mean again: the two agree bit for bit, searched or not.
#[test]
fn the_rough_stage_reports_the_predictions_own_iou() {
    use handfit_vision::rough::{prediction_match, rough_pose, RoughConfig, RoughWorkspace};
    use handfit_vision::{features_from_mask, FeatureConfig};
    let (model, cons, seq) = sequence();
    let mut ws = RoughWorkspace::default();
    for k in [3, 17] {
        let frame = seq.frame(k).expect("frame");
        let mut truth = frame.truth.clone();
        truth[model.layout().tx()] += 6.0;
        let Gaussian { mean, cov } = prior(&model, &cons, &truth);
        let features = features_from_mask(&frame.mask, &FeatureConfig::default()).expect("features");
        let searched =
            rough_pose(&frame.mask, &features, &model, &mean, &cov, &RoughConfig::default(), &mut ws).expect("rough");
        let rendered = ws.iou_of(&model, mean.as_slice(), searched.width_scale).expect("an IoU");
        assert!(searched.best().score > searched.prediction_score, "frame {k}: the search improved on the mean");
        assert_eq!(searched.prediction_score.to_bits(), rendered.to_bits(), "frame {k}");
        let passed =
            prediction_match(&frame.mask, &features, &model, &mean, &RoughConfig::default(), &mut ws).expect("match");
        let rendered = ws.iou_of(&model, mean.as_slice(), passed.width_scale).expect("an IoU");
        assert_eq!(passed.prediction_score.to_bits(), rendered.to_bits(), "frame {k}");
    }
}
