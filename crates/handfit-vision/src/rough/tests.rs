//! The width calibrations ([`WidthCalibration`]) on synthetic hands whose fingers taper and
//! are thicker than the model's by a factor and by an added thickness.

use handfit_core::geometry::HandGeometry;
use handfit_core::model::HandModel;
use nalgebra::{DVector, Point2};

use super::*;
use crate::features::{features_from_mask, FeatureConfig};
use crate::outline::OutlineResiduals;
use crate::render::ConvexPolygon;
use crate::synthetic::midrange_states;

/// The drawn hand's radius at the four joints of a finger, as fractions of the knuckle's: a
/// taper steeper than the model's widths (14, 12, 11), as real fingers have.
const TAPER: [f64; 4] = [1.0, 0.9, 0.78, 0.62];

/// The drawn knuckle radius over the model's first link radius `½ s ρ₁`: inside the
/// default calibration's bounds, so that its ratio and the silhouette's agree undilated.
const THICKER: f64 = 1.8;

/// The thickness added by the dilation of [`silhouette_widths_follow_an_added_thickness`]
/// (px): enough to take the ratio past the default's bound.
const ADDED: f64 = 3.0;

/// True states of a simulated motion of `model` on 320 × 240 (the outline tests' states).
fn states(model: &HandModel, frames: &[usize]) -> Vec<DVector<f64>> {
    midrange_states(model, 5, frames)
}

/// The drawn radii of link k of finger f at its two ends (px): [`THICKER`] × the model's
/// knuckle radius, tapering as [`TAPER`].
fn drawn_radii(model: &HandModel, g: &HandGeometry) -> Vec<[[f64; 2]; 3]> {
    model
        .fingers
        .iter()
        .map(|spec| {
            let knuckle = THICKER * 0.5 * g.scale * spec.widths[0];
            [0, 1, 2].map(|k| [knuckle * TAPER[k], knuckle * TAPER[k + 1]])
        })
        .collect()
}

/// The silhouette of state `x`: the palm box's hull and tapering links (the union of discs
/// whose radius runs linearly along each link), every part dilated by `added` px (a point
/// within `added` of the palm, or within `radius + added` of a link's axis).
fn hand_mask(model: &HandModel, x: &[f64], added: f64) -> Mask {
    let g = HandGeometry::from_state(model, x).expect("geometry");
    let palm = ConvexPolygon::hull(&g.palm_corners.map(Point2::from));
    let radii = drawn_radii(model, &g);
    let mut mask = Mask::new(320, 240);
    for j in 0..240u32 {
        for i in 0..320u32 {
            let p = Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
            let in_link = g.joints.iter().zip(&radii).any(|(joints, r)| {
                (1..=3).any(|k| {
                    let (a, b) = (Point2::from(joints[k - 1]), Point2::from(joints[k]));
                    let ab = b - a;
                    let t = ((p - a).dot(&ab) / ab.norm_squared().max(1e-12)).clamp(0.0, 1.0);
                    (p - (a + ab * t)).norm() <= r[k - 1][0] + (r[k - 1][1] - r[k - 1][0]) * t + added
                })
            });
            if in_link || palm.distance(p) <= added {
                mask.set(i, j, true);
            }
        }
    }
    mask
}

/// The rough stage's result with `calibration` at the prediction `x` (no search).
fn matched(model: &HandModel, x: &DVector<f64>, mask: &Mask, calibration: WidthCalibration) -> RoughResult {
    let features = features_from_mask(mask, &FeatureConfig::default()).expect("features");
    let config = RoughConfig { width_calibration: calibration, ..RoughConfig::default() };
    prediction_match(mask, &features, model, x, &config, &mut RoughWorkspace::default()).expect("match")
}

/// The mean over fingers and links of the radii a result draws at `x` (px).
fn mean_radius(model: &HandModel, x: &DVector<f64>, r: &RoughResult) -> f64 {
    let radii = OutlineResiduals::radii_with(model, x.as_slice(), &r.render()).expect("radii");
    radii.iter().flatten().sum::<f64>() / (3 * radii.len()) as f64
}

/// `x` with its scale `s = |q|²` multiplied by `factor`.
fn rescaled(model: &HandModel, x: &DVector<f64>, factor: f64) -> DVector<f64> {
    let mut y = x.clone();
    for k in 0..4 {
        y[model.layout().q(k)] *= factor.sqrt();
    }
    y
}

#[test]
fn silhouette_widths_follow_an_added_thickness() {
    // Dilated by 3 px, every drawn link is 3 px thicker in radius; the hand is 1.8 times
    // the model's widths at the knuckle, so with 3 px more its ratio passes the default's
    // bound.
    for model in [HandModel::two_finger(), HandModel::five_finger()] {
        let (mut silhouette, mut model_ratio) = (Vec::new(), Vec::new());
        for x in states(&model, &[0, 14, 29, 43]) {
            let (thin, thick) = (hand_mask(&model, x.as_slice(), 0.0), hand_mask(&model, x.as_slice(), ADDED));
            let pair = |c| (matched(&model, &x, &thin, c), matched(&model, &x, &thick, c));
            let (a, b) = pair(WidthCalibration::Silhouette);
            if a.width_scale == 1.0 || b.width_scale == 1.0 {
                continue; // no finger matched in one of them: nothing was measured
            }
            silhouette.push(mean_radius(&model, &x, &b) - mean_radius(&model, &x, &a));
            // Held in px: a candidate twice as large draws the same links.
            let s = HandGeometry::from_state(&model, x.as_slice()).expect("geometry").scale;
            assert_eq!(b.held_scale, Some(s));
            assert_eq!(mean_radius(&model, &rescaled(&model, &x, 2.0), &b), mean_radius(&model, &x, &b));
            let (a, b) = pair(WidthCalibration::ModelRatio);
            model_ratio.push(mean_radius(&model, &x, &b) - mean_radius(&model, &x, &a));
            assert!(mean_radius(&model, &rescaled(&model, &x, 2.0), &b) > 1.9 * mean_radius(&model, &x, &b));
        }
        assert!(silhouette.len() >= 3, "{}: {} states measured", model.name, silhouette.len());
        let added = handfit_core::stats::median(&silhouette).expect("measured");
        let bounded = handfit_core::stats::median(&model_ratio).expect("measured");
        assert!((added - ADDED).abs() < 0.5, "{}: the silhouette's calibration adds {added:.2} px", model.name);
        assert!(bounded < added - 0.5, "{}: the bounded ratio adds {bounded:.2} px, not less", model.name);
    }
}

#[test]
fn silhouette_widths_match_a_tapering_finger() {
    // The calibrated links of a finger that tapers more steeply than the model's widths:
    // their mean radius is the drawn finger's mean within 15 %, where the model's own widths
    // are off by more than 40 %. (The calibration shares the protrusion's median width among
    // the links; that median lies beyond the finger's middle, so on this taper the mean comes
    // out 4–14 % thin.)
    for model in [HandModel::two_finger(), HandModel::five_finger()] {
        let (mut errors, mut uncalibrated) = (Vec::new(), Vec::new());
        for x in states(&model, &[3, 17, 31, 46]) {
            let mask = hand_mask(&model, x.as_slice(), 0.0);
            let r = matched(&model, &x, &mask, WidthCalibration::Silhouette);
            let radii = OutlineResiduals::radii_with(&model, x.as_slice(), &r.render()).expect("radii");
            let unit = OutlineResiduals::radii_of(&model, x.as_slice(), 1.0).expect("radii");
            let g = HandGeometry::from_state(&model, x.as_slice()).expect("geometry");
            let drawn = drawn_radii(&model, &g);
            for (f, m) in r.correspondence.fingers.iter().enumerate() {
                if m.protrusion.is_none() || !m.tip_visible {
                    continue;
                }
                let truth = drawn[f].iter().map(|e| 0.5 * (e[0] + e[1])).sum::<f64>() / 3.0;
                errors.push(radii[f].iter().sum::<f64>() / 3.0 / truth - 1.0);
                uncalibrated.push(unit[f].iter().sum::<f64>() / 3.0 / truth - 1.0);
            }
        }
        assert!(errors.len() >= 4, "{}: {} fingers matched", model.name, errors.len());
        let median = |v: &[f64]| handfit_core::stats::median(v).expect("matched");
        let (e, u) = (median(&errors), median(&uncalibrated));
        assert!(e.abs() < 0.15, "{}: the calibrated mean radius is off by {:.1} %", model.name, 100.0 * e);
        assert!(u.abs() > 0.4, "{}: the model's widths are off by only {:.1} %", model.name, 100.0 * u);
    }
}

#[test]
fn without_a_match_the_silhouette_calibration_keeps_the_models_widths() {
    let model = HandModel::two_finger();
    let x = states(&model, &[0]).remove(0);
    let empty = Mask::new(320, 240);
    let features = features_from_mask(&hand_mask(&model, x.as_slice(), 0.0), &FeatureConfig::default()).expect("f");
    let config = RoughConfig { width_calibration: WidthCalibration::Silhouette, ..RoughConfig::default() };
    let none = Features { protrusions: Vec::new(), ..features };
    let r = prediction_match(&empty, &none, &model, &x, &config, &mut RoughWorkspace::default()).expect("match");
    assert_eq!(r.width_scale, 1.0);
    let unit = OutlineResiduals::radii_of(&model, x.as_slice(), 1.0).expect("radii");
    assert_eq!(OutlineResiduals::radii_with(&model, x.as_slice(), &r.render()).expect("radii"), unit);
}
