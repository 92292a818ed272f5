use handfit_core::measurement::{linearise_hand, LinearisedHand, LocalGrad, Residuals, ScalarEntry};
use handfit_core::model::HandModel;
use std::sync::Arc;

use nalgebra::{DMatrix, DVector, Point2, Vector2};

use super::radii::Tapered;
use super::residuals::Prediction;
use super::unexplained::Unexplained;
use super::*;
use crate::mask::Mask;
use crate::render::{render_silhouette_with, ConvexPolygon, RenderConfig};
use crate::synthetic::midrange_states;

/// True states of simulated motions of `model` fitted to 320 × 240.
fn states(model: &HandModel, seed: u64, frames: &[usize]) -> Vec<Vec<f64>> {
    midrange_states(model, seed, frames).into_iter().map(|x| x.as_slice().to_vec()).collect()
}

fn entries(model: &HandModel, x: &[f64], field: &Arc<SilhouetteField>, config: OutlineConfig) -> Vec<ScalarEntry> {
    let radii = OutlineResiduals::radii_of(model, x, 1.0).expect("radii");
    let res = OutlineResiduals::new(Arc::clone(field), radii, config);
    let mut out = Vec::new();
    res.linearise_append(model, x, &mut out).expect("linearise");
    out
}

/// A silhouette of state `x` drawn with tapering links (`radii[f][k − 1]` at the link's
/// two ends) and the palm box's hull.
fn tapered_mask(model: &HandModel, x: &[f64], radii: &[[LinkRadii; 3]]) -> Mask {
    let lin = linearise_hand(model, x).expect("lin");
    let palm = ConvexPolygon::hull(&lin.palm_corners.map(|c| Point2::from(c.p)));
    let links: Vec<Tapered> = lin
        .fingers
        .iter()
        .zip(radii)
        .flat_map(|(fl, r)| {
            (1..=3).map(move |k| Tapered {
                a: Point2::from(fl.joints[k - 1].p),
                b: Point2::from(fl.joints[k].p),
                ra: r[k - 1][0],
                rb: r[k - 1][1],
            })
        })
        .collect();
    let mut mask = Mask::new(320, 240);
    for j in 0..240u32 {
        for i in 0..320u32 {
            let p = Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
            if palm.contains(p) || links.iter().any(|l| l.signed_distance(p) <= 0.0) {
                mask.set(i, j, true);
            }
        }
    }
    mask
}

/// A taper like a real finger's: the radius falls to 0.6 of the knuckle's at the tip.
fn tapering(calibrated: &[[f64; 3]]) -> Vec<[LinkRadii; 3]> {
    let at = [1.0, 0.88, 0.75, 0.6];
    calibrated.iter().map(|r| [0, 1, 2].map(|k| [r[0] * at[k], r[0] * at[k + 1]])).collect()
}

#[test]
fn measured_radii_follow_a_tapering_finger() {
    // The calibration is 30 % wide; the measurement must find the drawn taper anyway.
    let (mut errors, mut calibration_errors) = (Vec::new(), Vec::new());
    for model in [HandModel::two_finger(), HandModel::five_finger()] {
        for x in states(&model, 7, &[0, 9, 21, 33, 47, 58]) {
            let truth = tapering(&OutlineResiduals::radii_of(&model, &x, 1.0).expect("radii"));
            let mask = tapered_mask(&model, &x, &truth);
            let field = SilhouetteField::from_mask(&mask, 4.0, 10.0);
            let wide = OutlineResiduals::radii_of(&model, &x, 1.3).expect("radii");
            let measured = measure_radii(&model, &x, &field, &wide).expect("measure");
            for ((m, t), w) in measured.iter().zip(&truth).zip(&wide) {
                for k in 0..3 {
                    for end in 0..2 {
                        errors.push((m[k][end] - t[k][end]).abs());
                        calibration_errors.push((w[k] - t[k][end]).abs());
                    }
                }
            }
        }
    }
    let median = |v: &[f64]| handfit_core::stats::median(v).expect("links measured");
    let (e, c) = (median(&errors), median(&calibration_errors));
    let within = errors.iter().filter(|e| **e <= 1.0).count() as f64 / errors.len() as f64;
    assert!(e < 0.5 && within > 0.8, "median error {e:.2} px, {within:.2} within 1 px (calibration {c:.2} px)");
    assert!(c > 2.0 * e, "the calibration alone is off by {c:.2} px, the measurement by {e:.2}");
}

#[test]
fn a_tapered_outline_fits_a_tapering_silhouette() {
    // The 90th percentile of |residual| at the true state, with the drawn taper and with
    // one radius per link (the knuckle's), over both models and several poses.
    let (mut tapered, mut constant) = (Vec::new(), Vec::new());
    for model in [HandModel::two_finger(), HandModel::five_finger()] {
        for x in states(&model, 2, &[3, 19, 41]) {
            let truth = tapering(&OutlineResiduals::radii_of(&model, &x, 1.0).expect("radii"));
            let field = Arc::new(SilhouetteField::from_mask(&tapered_mask(&model, &x, &truth), 4.0, 10.0));
            let knuckle: Vec<[f64; 3]> = truth.iter().map(|r| [r[0][0]; 3]).collect();
            for (res, into) in [
                (OutlineResiduals::tapered(Arc::clone(&field), truth.clone(), OutlineConfig::default()), &mut tapered),
                (OutlineResiduals::new(Arc::clone(&field), knuckle, OutlineConfig::default()), &mut constant),
            ] {
                let mut out = Vec::new();
                res.linearise_append(&model, &x, &mut out).expect("linearise");
                into.extend(out.iter().map(|e| (e.y - e.h).abs()));
            }
        }
    }
    let p90 = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() * 9 / 10]
    };
    let (t, c) = (p90(&mut tapered), p90(&mut constant));
    assert!(t < 1.0 && c > t + 0.5, "90th percentile {t:.2} px tapered, {c:.2} px with the knuckle's radius");
}

#[test]
fn the_curvature_term_is_second_order_and_only_on_the_spread_fingers_residuals() {
    let model = HandModel::two_finger();
    let l = model.layout();
    let mut x = states(&model, 4, &[12]).remove(0);
    // Finger 0 straight (a fold of every flexion), drawn a little off so that its
    // residuals are not all zero.
    for j in 1..4 {
        x[l.theta(0, j)] = 0.0;
    }
    let mut drawn = x.clone();
    drawn[l.tx()] += 2.0;
    drawn[l.theta(0, 1)] = 0.15;
    let mask = render_silhouette_with(&model, &drawn, 320, 240, &RenderConfig::default()).expect("render");
    let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, 10.0));
    let radii = OutlineResiduals::radii_of(&model, &x, 1.0).expect("radii");
    let plain = OutlineResiduals::new(Arc::clone(&field), radii, OutlineConfig::default());
    let linearise = |r: &OutlineResiduals| {
        let mut out = Vec::new();
        r.linearise_append(&model, &x, &mut out).expect("linearise");
        out
    };
    let base = linearise(&plain);
    let std0 = OutlineConfig::default().residual_std();
    assert!(base.iter().all(|e| e.std == Some(std0)));
    // Spread on finger 0's flexions only.
    let spread = |sigma: f64| {
        let mut cov = DMatrix::<f64>::zeros(l.dim(), l.dim());
        for j in 1..4 {
            cov[(l.theta(0, j), l.theta(0, j))] = sigma * sigma;
        }
        linearise(&plain.clone().with_curvature(&model, &cov))
    };
    let on_finger = |e: &ScalarEntry, f: usize| e.row.entries().any(|(i, _)| (0..4).any(|j| i == l.theta(f, j)));
    let added = |entries: &[ScalarEntry]| -> f64 {
        entries.iter().map(|e| (e.std.expect("std") / std0).powi(2) - 1.0).sum::<f64>()
    };
    let (wide, narrow) = (spread(0.2), spread(0.1));
    for entries in [&wide, &narrow] {
        // The same residuals, only their stds change, and only on finger 0.
        assert_eq!(entries.len(), base.len());
        for (e, b) in entries.iter().zip(&base) {
            assert_eq!((e.y, e.h, e.row), (b.y, b.h, b.row));
            if !on_finger(e, 0) {
                assert_eq!(e.std, b.std, "a residual off finger 0 changed: {:?}", e.id);
            }
        }
    }
    let (a_wide, a_narrow) = (added(&wide), added(&narrow));
    assert!(a_wide > 0.0, "no curvature at a straight finger");
    // The second difference grows with σ², its square with σ⁴: halving σ divides the
    // added variance by about 16 (a first-order term would give 4).
    let ratio = a_wide / a_narrow;
    assert!(ratio > 10.0 && ratio < 20.0, "halving σ divides the added variance by {ratio:.2}");
    // No spread, no change.
    let none = linearise(&plain.clone().with_curvature(&model, &DMatrix::zeros(l.dim(), l.dim())));
    assert_eq!(none, base);
}

#[test]
fn the_outline_fit_is_small_at_the_truth_and_grows_with_a_lost_finger() {
    let model = HandModel::two_finger();
    let l = model.layout();
    for x in states(&model, 6, &[8, 30, 52]) {
        let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::default()).expect("render");
        let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, 30.0));
        let at_truth = outline_fit(&model, &field, &x, 1.0, 10.0).expect("fit").expect("points");
        // Finger 1 folded back over the palm: its silhouette is left unexplained.
        let mut folded = x.clone();
        folded[l.theta(1, 1)] = -folded[l.theta(1, 1)] - 2.5;
        let lost = outline_fit(&model, &field, &folded, 1.0, 10.0).expect("fit").expect("points");
        // At the truth only the palm's wrist face (no model outline there) and the pixel
        // grid leave distances.
        assert!(at_truth < 4.0, "at the truth {at_truth:.2} px²");
        assert!(lost > 3.0 * at_truth, "lost finger {lost:.2} px² against {at_truth:.2}");
    }
}

/// The Gauss–Newton step of `entries` on the columns `cols` alone (a weak prior of
/// `1 / prior²` information on each keeps it defined where no row touches them).
fn step_on(entries: &[ScalarEntry], cols: &[usize], prior: f64) -> Vec<f64> {
    let n = cols.len();
    let mut a = DMatrix::<f64>::identity(n, n) / (prior * prior);
    let mut b = DVector::<f64>::zeros(n);
    for e in entries {
        let w = 1.0 / e.std.expect("std").powi(2);
        let g: Vec<f64> = cols.iter().map(|c| e.row.entries().find(|(i, _)| i == c).map_or(0.0, |(_, v)| v)).collect();
        for r in 0..n {
            b[r] += w * g[r] * (e.y - e.h);
            for c in 0..n {
                a[(r, c)] += w * g[r] * g[c];
            }
        }
    }
    a.cholesky().expect("positive definite").solve(&b).iter().copied().collect()
}

#[test]
fn a_finger_folded_inside_the_silhouette_is_pulled_out_only_by_the_unexplained_term() {
    let model = HandModel::two_finger();
    let l = model.layout();
    {
        let x = states(&model, 6, &[8]).remove(0);
        // The silhouette: finger 1 straight, drawn tapering (not the model's capsules).
        let mut drawn = x.clone();
        for j in 1..4 {
            drawn[l.theta(1, j)] = 0.05;
        }
        let radii = tapering(&OutlineResiduals::radii_of(&model, &drawn, 1.0).expect("radii"));
        let field = Arc::new(SilhouetteField::from_mask(&tapered_mask(&model, &drawn, &radii), 4.0, 10.0));
        // The model: finger 1 folded back over the palm, inside the silhouette.
        let mut folded = drawn.clone();
        for (j, a) in [(1, 1.5), (2, 1.5), (3, 1.2)] {
            folded[l.theta(1, j)] = a;
        }
        let cols: Vec<usize> = (1..4).map(|j| l.theta(1, j)).collect();
        let tip = |x: &[f64]| linearise_hand(&model, x).expect("lin").fingers[1].joints[3].p;
        // Ten Gauss–Newton steps on finger 1's flexions, re-linearised at each (as the
        // iterated update does); how far its tip ends from the drawn tip (px).
        let fit = |config: OutlineConfig| {
            let r = OutlineResiduals::tapered(Arc::clone(&field), radii.clone(), config);
            let mut x = folded.clone();
            let mut first = None;
            for _ in 0..10 {
                let mut out = Vec::new();
                r.linearise_append(&model, &x, &mut out).expect("linearise");
                let step = step_on(&out, &cols, 0.5);
                first.get_or_insert_with(|| step.clone());
                for (c, d) in cols.iter().zip(&step) {
                    x[*c] += d;
                }
            }
            ((tip(&x) - tip(&drawn)).norm(), first.unwrap_or_default())
        };
        let before = (tip(&folded) - tip(&drawn)).norm();
        let (old, old_step) = fit(OutlineConfig::default());
        let (new, _) = fit(OutlineConfig { unexplained_to_tips: true, ..OutlineConfig::default() });
        // The old residuals are silent on the folded finger: no step at all.
        assert!(old_step.iter().all(|d| *d == 0.0) && old == before, "old: step {old_step:?}, tip {old:.1} px");
        // The new ones pull it out of the palm: its tip ends less than half as far off.
        assert!(before > 100.0 && new < 0.5 * before, "tip {before:.1} px off folded, {new:.1} px after the fit");
    }
}

#[test]
fn unexplained_rows_match_finite_differences() {
    for model in [HandModel::two_finger(), HandModel::five_finger()] {
        let l = model.layout();
        let x = states(&model, 3, &[17]).remove(0);
        let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::default()).expect("render");
        let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, 10.0));
        let radii = OutlineResiduals::radii_of(&model, &x, 1.0).expect("radii");
        let config = OutlineConfig { unexplained_to_tips: true, ..OutlineConfig::default() };
        let res = OutlineResiduals::new(Arc::clone(&field), radii, config);
        let lin = linearise_hand(&model, &x).expect("lin");
        let un = Unexplained::new(&res, &lin);
        // Points beyond every fingertip, along the hand's axis: each is matched to a tip,
        // that of the finger whose angles its row holds.
        let mut checked = 0;
        for f in 0..l.fingers() {
            let tip = lin.fingers[f].joints[3].p;
            let Some((b, e)) = [25.0, 40.0, 60.0].iter().find_map(|&d| {
                let b = tip + un.axis * d + Vector2::new(3.0, -2.0);
                un.entry(b, &l, false).map(|e| (b, e))
            }) else {
                continue;
            };
            let finger = (0..l.fingers())
                .find(|&c| e.row.entries().any(|(i, _)| (0..4).any(|j| i == l.theta(c, j))))
                .expect("a finger's row");
            let t0 = lin.fingers[finger].joints[3].p;
            let u = (b - t0).normalize();
            let tip_at = |y: &[f64]| linearise_hand(&model, y).expect("lin").fingers[finger].joints[3].p;
            for i in 0..x.len() {
                let hstep = 1e-5 * (1.0 + x[i].abs());
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[i] += hstep;
                xm[i] -= hstep;
                // h(x) = u·tip(x) + r, u held for the linearisation point.
                let fd = u.dot(&(tip_at(&xp) - tip_at(&xm))) / (2.0 * hstep);
                let an = e.row.entries().filter(|(c, _)| *c == i).map(|(_, v)| v).sum::<f64>();
                assert!((fd - an).abs() < 1e-5 * (1.0 + fd.abs()), "{}: column {i}: {an} against {fd}", model.name);
            }
            assert!((e.h - u.dot(&t0) - res.link_radii(finger, 3)[1]).abs() < 1e-9);
            checked += 1;
        }
        assert!(checked > l.fingers() / 2, "{}: {checked} fingers checked", model.name);
    }
}

#[test]
fn predicted_windows_widen_with_the_prediction_between_the_gate_and_the_cap() {
    let model = HandModel::two_finger();
    let l = model.layout();
    let x = states(&model, 5, &[20]).remove(0);
    let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::default()).expect("render");
    let config = OutlineConfig { predicted_windows: true, ..OutlineConfig::default() };
    let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, config.field_reach_px()));
    let radii = OutlineResiduals::radii_of(&model, &x, 1.0).expect("radii");
    // The model 15 px to the right of its silhouette: beyond the 10 px gate.
    let mut moved = x.clone();
    moved[l.tx()] += 15.0;
    let count = |cov: Option<DMatrix<f64>>, config: OutlineConfig| {
        let mut r = OutlineResiduals::new(Arc::clone(&field), radii.clone(), config);
        if let Some(c) = cov {
            r = r.with_prediction(&model, &c);
        }
        let mut out = Vec::new();
        r.linearise_append(&model, &moved, &mut out).expect("linearise");
        out
    };
    let plain = count(None, OutlineConfig::default());
    // A tight prediction: every window at the floor, the fixed gate's entries.
    let tight = DMatrix::<f64>::identity(l.dim(), l.dim()) * 1e-6;
    assert_eq!(count(Some(tight), config), plain);
    // A prediction uncertain in tx by 5 px: windows of about 3 · sqrt(2.45² + 5²) ≈ 16.5 px.
    let mut wide = DMatrix::<f64>::identity(l.dim(), l.dim()) * 1e-6;
    wide[(l.tx(), l.tx())] = 25.0;
    let widened = count(Some(wide.clone()), config);
    let far = |v: &[ScalarEntry]| v.iter().filter(|e| (e.y - e.h).abs() > 10.0).count();
    assert_eq!(far(&plain), 0);
    assert!(far(&widened) > 10, "{} entries beyond 10 px", far(&widened));
    // The cap holds however wide the prediction.
    wide[(l.tx(), l.tx())] = 1e6;
    let capped = count(Some(wide), OutlineConfig { window_cap_px: 12.0, ..config });
    assert!(capped.iter().all(|e| (e.y - e.h).abs() <= 12.0 + 1e-9));
    // The switch off: the prediction is not used.
    let off = count(Some(DMatrix::identity(l.dim(), l.dim()) * 1e6), OutlineConfig::default());
    assert_eq!(off, plain);
    // The predicted variance is the row's g P gᵀ over the full state.
    let p = DMatrix::<f64>::from_fn(l.dim(), l.dim(), |i, j| if i == j { 1.0 + i as f64 } else { 0.1 });
    let pred = Prediction { cov: p.clone(), k: 3.0 };
    let lin = linearise_hand(&model, &x).expect("lin");
    let o = OutlineResiduals::new(Arc::clone(&field), radii.clone(), config).outline(&lin)[3];
    let g: LocalGrad = o.normal.transpose() * o.jac;
    let mut dense = DVector::<f64>::zeros(l.dim());
    for (c, &col) in o.map.iter().enumerate() {
        dense[col] += g[c];
    }
    let want = (dense.transpose() * &p * &dense)[(0, 0)];
    assert!((pred.variance(&g, &o.map) - want).abs() < 1e-9 * want, "{} against {want}", pred.variance(&g, &o.map));
}

#[test]
fn window_settings_are_validated() {
    let ok = OutlineConfig { predicted_windows: true, ..OutlineConfig::default() };
    assert!(ok.validate().is_ok());
    for (bad, field) in [
        (OutlineConfig { window_probability: 1.0, ..ok }, "window_probability"),
        (OutlineConfig { window_probability: f64::NAN, ..ok }, "window_probability"),
        (OutlineConfig { window_cap_px: 0.0, ..ok }, "window_cap_px"),
        (OutlineConfig { window_cap_px: 5.0, ..ok }, "window_cap_px"),
    ] {
        let err = bad.validate().expect_err("out of range");
        assert!(err.to_string().contains(field), "{err}");
    }
    // A cap below the gate is harmless without the windows.
    assert!(OutlineConfig { window_cap_px: 5.0, ..OutlineConfig::default() }.validate().is_ok());
    assert_eq!(ok.field_reach_px(), 20.0);
    assert_eq!(OutlineConfig::default().field_reach_px(), 10.0);
}

#[test]
fn signed_distance_is_zero_on_the_boundary_and_negative_inside() {
    // A 20 × 10 px block: pixels 10..30 × 20..30.
    let mut mask = Mask::new(40, 40);
    for j in 20..30 {
        for i in 10..30 {
            mask.set(i, j, true);
        }
    }
    let field = SilhouetteField::from_mask(&mask, 1.0, 50.0);
    let at = |x: f64, y: f64| field.signed_distance(Point2::new(x, y)).expect("inside the image").0;
    assert!(at(10.0, 25.0).abs() < 1e-12, "left edge");
    assert!(at(30.0, 25.0).abs() < 1e-12, "right edge");
    assert!(at(20.0, 20.0).abs() < 1e-12, "top edge");
    assert!((at(20.0, 25.0) + 5.0).abs() < 1e-12, "inside: 5 px from the top and bottom edges");
    assert!((at(5.5, 25.0) - 4.5).abs() < 1e-12, "outside: 4.5 px left of the block");
    // Beyond a corner: the distance to the corner point.
    assert!((at(7.0, 16.0) - 5.0).abs() < 1e-12, "3-4-5 from the corner (10, 20)");
    // Beyond the reach: nothing.
    assert!(field.signed_distance(Point2::new(39.5, 2.0)).is_some());
    let near = SilhouetteField::from_mask(&mask, 1.0, 3.0);
    assert!(near.signed_distance(Point2::new(5.5, 25.0)).is_none(), "4.5 px is beyond a 3 px reach");
    assert!(near.signed_distance(Point2::new(8.0, 25.0)).is_some());
    // The gradient points outward.
    let (_, g) = field.signed_distance(Point2::new(10.2, 25.0)).expect("in");
    assert!(g.x < -0.9 && g.y.abs() < 1e-9, "{g}");
    let (_, g) = field.signed_distance(Point2::new(10.0, 25.0)).expect("on the edge");
    assert!((g.x + 1.0).abs() < 1e-12 && g.y.abs() < 1e-12, "outward on the boundary: {g}");
    // Boundary points lie on pixel edges between a foreground and a background pixel.
    assert!(!field.boundary().is_empty());
    for b in field.boundary() {
        assert!(at(b.x, b.y).abs() < 0.5 + 1e-9, "{b}");
    }
}

#[test]
fn a_field_with_another_reach_is_the_field_built_with_it() {
    let model = HandModel::two_finger();
    let x = states(&model, 4, &[12]).remove(0);
    let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::default()).expect("render");
    let near = SilhouetteField::from_mask(&mask, 4.0, 10.0);
    for reach in [3.0, 30.0, f64::INFINITY] {
        let (copy, built) = (near.with_reach(reach), SilhouetteField::from_mask(&mask, 4.0, reach));
        assert_eq!(copy.spacing_px(), 4.0);
        assert_eq!(copy.boundary(), built.boundary());
        let (mut found, mut none) = (0, 0);
        for j in 0..60 {
            for i in 0..80 {
                let p = Point2::new(4.0 * f64::from(i) + 0.3, 4.0 * f64::from(j) + 0.7);
                let (a, b) = (copy.signed_distance(p), built.signed_distance(p));
                assert_eq!(a, b, "reach {reach} at {p}");
                if a.is_some() {
                    found += 1;
                } else {
                    none += 1;
                }
            }
        }
        assert!(found > 100, "reach {reach}: {found} distances found");
        assert!(reach.is_infinite() || none > 100, "reach {reach}: {none} beyond it");
    }
}

#[test]
fn outline_rows_match_finite_differences() {
    for model in [HandModel::two_finger(), HandModel::five_finger()] {
        let x = states(&model, 3, &[17]).remove(0);
        let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::default()).expect("render");
        let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, 10.0));
        let radii = OutlineResiduals::radii_of(&model, &x, 1.0).expect("radii");
        // Model-to-data rows are ∇D·∂p/∂x of a bilinear field: compare the outline points'
        // own Jacobians instead, through the data-to-model form n·p (radii fixed).
        let config = OutlineConfig { max_distance_px: 1e9, ..OutlineConfig::default() };
        let res = OutlineResiduals::new(Arc::clone(&field), radii.clone(), config);
        let lin = linearise_hand(&model, &x).expect("lin");
        let pts = res.outline(&lin);
        assert!(pts.len() > 50, "{}", pts.len());
        let dim = x.len();
        let mut worst: f64 = 0.0;
        for i in 0..dim {
            let h = 1e-5 * (1.0 + x[i].abs());
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[i] += h;
            xm[i] -= h;
            let (lp, lm) = (linearise_hand(&model, &xp).expect("lin"), linearise_hand(&model, &xm).expect("lin"));
            // Recompute every point without the visibility test (the same order).
            let all = |l: &LinearisedHand| {
                let r = OutlineResiduals::new(Arc::clone(&field), radii.clone(), config);
                r.outline_all(l)
            };
            let (pp, pm, p0) = (all(&lp), all(&lm), all(&lin));
            assert_eq!(pp.len(), p0.len());
            for ((a, b), o) in pp.iter().zip(&pm).zip(&p0) {
                let fd = (a.p - b.p) / (2.0 * h);
                let mut an = Vector2::zeros();
                for (c, &col) in o.map.iter().enumerate() {
                    if col == i {
                        an += o.jac.column(c);
                    }
                }
                worst = worst.max((fd - an).norm() / (1.0 + fd.norm()));
            }
        }
        assert!(worst < 1e-5, "{}: worst relative Jacobian error {worst:e}", model.name);
    }
}

#[test]
fn residuals_vanish_at_the_true_state_of_a_rendered_silhouette() {
    for model in [HandModel::two_finger(), HandModel::five_finger()] {
        for x in states(&model, 5, &[0, 11, 23, 37, 52]) {
            let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::with_forearm()).expect("render");
            let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, 10.0));
            let out = entries(&model, &x, &field, OutlineConfig::default());
            assert!(out.len() > 60, "{} residuals", out.len());
            let mut r: Vec<f64> = out.iter().map(|e| (e.y - e.h).abs()).collect();
            r.sort_by(f64::total_cmp);
            let median = r[r.len() / 2];
            let p90 = r[r.len() * 9 / 10];
            assert!(median < 0.5 && p90 < 1.5, "{}: median {median:.2}, p90 {p90:.2} px of {}", model.name, r.len());
        }
    }
}

#[test]
fn residuals_grow_with_a_displaced_state() {
    let model = HandModel::two_finger();
    let x = states(&model, 9, &[30]).remove(0);
    let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::with_forearm()).expect("render");
    let field = Arc::new(SilhouetteField::from_mask(&mask, 4.0, 10.0));
    let l = model.layout();
    let mut moved = x.clone();
    moved[l.tx()] += 3.0;
    let out = entries(&model, &moved, &field, OutlineConfig::default());
    // The whole outline moved 3 px right: the model-to-data residuals on near-vertical
    // sides see it.
    let rms = (out.iter().map(|e| (e.y - e.h).powi(2)).sum::<f64>() / out.len() as f64).sqrt();
    assert!(rms > 1.0, "rms {rms:.2} px");
}
