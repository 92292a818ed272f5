//! The renderer, without golden images: areas against the analytic box + capsule area,
//! symmetry, scaling, agreement with the point-in-shape test and with
//! `handfit_core::measurement::project`.

use handfit_core::constraints::ConstraintSet;
use handfit_core::measurement::project;
use handfit_core::model::HandModel;
use handfit_core::sim::{paper_hand_shape, SimConfig, Simulator};
use handfit_vision::render::{render_into, render_silhouette, render_silhouette_with, HandShapes, RenderConfig};
use handfit_vision::synthetic::upright_motion;
use handfit_vision::Mask;
use nalgebra::Point2;
use std::f64::consts::{FRAC_PI_4, PI};

/// Two straight fingers of equal widths `width` on a palm seen face-on: q turns the hand
/// 90° about its x axis (palm normal y into depth, z onto the image's v axis).
fn face_on(width: f64, scale: f64) -> (HandModel, Vec<f64>) {
    let mut model = HandModel::two_finger();
    for f in &mut model.fingers {
        f.widths = [width; 3];
    }
    let l = model.layout();
    let mut x = vec![0.0; l.dim()];
    let k = scale.sqrt();
    x[l.q(0)] = k * FRAC_PI_4.cos();
    x[l.q(1)] = k * FRAC_PI_4.sin();
    x[l.tx()] = 40.0;
    x[l.ty()] = 120.0;
    for f in 0..2 {
        x[l.r(f, 1)] = 30.0;
        x[l.r(f, 2)] = 20.0;
        x[l.r(f, 3)] = 15.0;
    }
    x[l.palm_w()] = 40.0;
    x[l.palm_h()] = 50.0;
    x[l.palm_d()] = 10.0;
    (model, x)
}

#[test]
fn area_matches_box_plus_capsules() {
    let (model, x) = face_on(10.0, 1.0);
    let mask = render_silhouette(&model, &x, 320, 240).expect("render");
    // Palm 50 × 40; each finger one capsule of length 65 and radius 5 whose knuckle half
    // disc lies inside the palm: 2 r L + π r² / 2 outside it.
    let (r, len) = (5.0, 65.0);
    let expected = 50.0 * 40.0 + 2.0 * (2.0 * r * len + PI * r * r / 2.0);
    let area = mask.count() as f64;
    assert!((area - expected).abs() < 0.02 * expected, "area {area}, analytic {expected}");
}

#[test]
fn doubling_the_scale_quadruples_the_area() {
    let (model, x1) = face_on(10.0, 1.0);
    let (_, x2) = face_on(10.0, 2.0);
    let a1 = render_silhouette(&model, &x1, 400, 300).expect("render").count() as f64;
    let a2 = render_silhouette(&model, &x2, 400, 300).expect("render").count() as f64;
    assert!((a2 / a1 - 4.0).abs() < 0.08, "area ratio {}", a2 / a1);
}

#[test]
fn a_symmetric_pose_renders_a_symmetric_mask() {
    let (model, mut x) = face_on(10.0, 1.0);
    let l = model.layout();
    x[l.theta(0, 0)] = -0.2;
    x[l.theta(1, 0)] = 0.2;
    for f in 0..2 {
        x[l.theta(f, 1)] = 0.4;
        x[l.theta(f, 2)] = 0.3;
    }
    let mask = render_silhouette(&model, &x, 320, 240).expect("render");
    // Mirror about v = 120 (ty): row j ↔ row 239 − j.
    let mut mismatch = 0;
    for j in 0..240 {
        for i in 0..320 {
            mismatch += usize::from(mask.get(i, j) != mask.get(i, 239 - j));
        }
    }
    assert!(mask.count() > 2000);
    assert!(mismatch <= mask.count() / 200, "{mismatch} of {} pixels break the symmetry", mask.count());
}

/// True states of the two-finger model on the qvga upright motion.
fn simulated_states(frames: usize) -> (HandModel, Vec<nalgebra::DVector<f64>>) {
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    let shape = paper_hand_shape(40.0).expect("a finite r_0_3");
    let motion = upright_motion(320, 240, &model, &shape, 65.0);
    let sim =
        Simulator::new(&model, &cons, &shape, SimConfig { seed: 3, motion, ..SimConfig::default() }).expect("sim");
    let states = (0..frames).map(|k| sim.truth_at(3 * k)).collect();
    (model, states)
}

#[test]
fn rasterisation_agrees_with_the_point_test_and_reuses_its_buffer() {
    let (model, states) = simulated_states(8);
    let cfg = RenderConfig::with_forearm();
    let mut buffer = Mask::new(320, 240);
    for x in &states {
        let shapes = HandShapes::new(&model, x.as_slice(), &cfg).expect("shapes");
        let rect = render_into(&mut buffer, &model, x.as_slice(), &cfg).expect("render").expect("inside");
        assert_eq!(buffer, render_silhouette_with(&model, x.as_slice(), 320, 240, &cfg).expect("render"));
        let mut differ = 0;
        for j in 0..240 {
            for i in 0..320 {
                let p = Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
                differ += usize::from(shapes.contains(p) != buffer.get(i, j));
                if buffer.get(i, j) {
                    assert!(
                        rect.i_min <= i as u32
                            && i as u32 <= rect.i_max
                            && rect.j_min <= j as u32
                            && j as u32 <= rect.j_max
                    );
                }
            }
        }
        // Only pixel centres exactly on an outline may go either way.
        assert!(differ <= 2, "{differ} pixels differ from the point test");
    }
}

#[test]
fn rendered_fingertips_surround_the_projected_tips() {
    let (model, states) = simulated_states(12);
    let cfg = RenderConfig::with_forearm();
    let mut checked = 0;
    for x in &states {
        let mask = render_silhouette_with(&model, x.as_slice(), 320, 240, &cfg).expect("render");
        let obs = project(&model, x.as_slice()).expect("project");
        let shapes = HandShapes::new(&model, x.as_slice(), &cfg).expect("shapes");
        let wrist = obs.wrist.expect("wrist");
        assert!(mask.contains(Point2::new(wrist.u, wrist.v)), "the wrist is drawn (forearm)");
        for f in 0..2 {
            let tip = obs.joints[f][3].expect("tip");
            let p3 = Point2::new(tip.u, tip.v);
            assert!(mask.contains(p3), "finger {f}: p_f3 ({:.1}, {:.1}) not drawn", p3.x, p3.y);
            // Half a width beyond p_f3 along the distal segment the silhouette ends —
            // unless another part of the hand is drawn there.
            let p2 = obs.joints[f][2].expect("joint");
            let Some(d) = (p3 - Point2::new(p2.u, p2.v)).try_normalize(1e-6) else { continue };
            let r = shapes.links[f][2].radius;
            let others = |q: Point2<f64>| {
                shapes.palm.contains(q)
                    || shapes.forearm.as_ref().is_some_and(|a| a.contains(q))
                    || shapes.links.iter().enumerate().any(|(g, l)| {
                        l.iter().enumerate().any(|(k, c)| (g != f || k < 1) && c.segment_distance(q) <= c.radius + 1.0)
                    })
            };
            let inside = p3 + d * (r - 1.0);
            let outside = p3 + d * (r + 1.0);
            if !others(outside) {
                assert!(mask.contains(inside), "finger {f}: the cap ends before r");
                assert!(!mask.contains(outside), "finger {f}: the cap goes on past r");
                checked += 1;
            }
        }
    }
    assert!(checked >= 10, "only {checked} fingertips could be checked");
}

#[test]
fn sizes_above_the_decoders_limit_are_refused_before_any_allocation() {
    // The renderer and the synthetic sequences take their image size from a user: above
    // MAX_WIDTH × MAX_HEIGHT (the PNG decoder's limit) they refuse it, naming the size and
    // the limit, instead of allocating (a 100000 × 100000 render took 19.5 GB). At the
    // limit a render still works.
    use handfit_vision::synthetic::{SyntheticConfig, SyntheticSequence};
    use handfit_vision::{VisionError, MAX_HEIGHT, MAX_WIDTH};
    let (model, x) = face_on(10.0, 1.0);
    for (w, h) in [(MAX_WIDTH + 1, 16), (16, MAX_HEIGHT + 1), (1_000_000, 1_000_000), (u32::MAX, u32::MAX)] {
        match render_silhouette(&model, &x, w, h) {
            Err(e @ VisionError::SizeLimit { width, height, max_width, max_height, .. }) => {
                assert_eq!((width, height, max_width, max_height), (w, h, MAX_WIDTH, MAX_HEIGHT));
                let text = e.to_string();
                assert!(
                    text.contains(&format!("{w}x{h}")) && text.contains(&format!("{MAX_WIDTH}x{MAX_HEIGHT}")),
                    "{text}"
                );
            }
            other => panic!("{w}x{h}: expected SizeLimit, got {other:?}"),
        }
    }
    let edge = render_silhouette(&model, &x, MAX_WIDTH, 16).expect("a render at the width limit");
    assert_eq!((edge.width(), edge.height()), (MAX_WIDTH, 16));
    let cons = ConstraintSet::paper_table1(&model.layout()).unwrap();
    let sim =
        Simulator::new(&model, &cons, &paper_hand_shape(35.0).expect("a finite r_0_3"), SimConfig::default()).unwrap();
    let huge = SyntheticConfig { width: MAX_WIDTH + 1, ..SyntheticConfig::qvga() };
    assert!(matches!(SyntheticSequence::new(model, sim, huge), Err(VisionError::SizeLimit { .. })));
}
