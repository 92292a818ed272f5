//! Shared scenarios and error measures for the feature tests.
#![allow(dead_code)]

use handfit_vision::fit::{wrap_angle, LineParams};
use handfit_vision::sketch::{degrade, gray_from_mask, Degradation, FingerSketch, HandSketch, SketchTruth};
use handfit_vision::{features_from_mask, mask_from_image, FeatureConfig, Features, Mask, MaskConfig, Side};
use nalgebra::Point2;

/// One test frame: how it was drawn and damaged.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    pub sketch: HandSketch,
    /// `None`: the clean mask straight into the features; `Some`: degraded, rendered to a
    /// noisy gray image and thresholded by `mask_from_image`.
    pub damage: Option<Degradation>,
}

impl Scenario {
    pub fn open(name: &str, deg: f64, radius: f64, thumb: bool, forearm: bool, damage: Option<u64>) -> Self {
        let sketch =
            HandSketch::open_hand(320, 240, Point2::new(160.0, 132.0), deg.to_radians(), radius, thumb, forearm);
        Self {
            name: name.to_string(),
            sketch,
            damage: damage.map(|seed| Degradation { seed, ..Degradation::default() }),
        }
    }

    /// A squarish palm with two thin parallel-ish fingers, like the paper's two-finger model.
    pub fn thin(name: &str, deg: f64, finger_width: f64, damage: Option<u64>) -> Self {
        let mut sketch =
            HandSketch::open_hand(320, 240, Point2::new(160.0, 140.0), deg.to_radians(), 24.0, false, true);
        sketch.exponent = 8.0;
        sketch.fingers = vec![
            FingerSketch {
                base_x: 25.0,
                base_z: -12.0,
                angle: -0.15,
                length: 55.0,
                base_width: finger_width,
                tip_width: finger_width,
            },
            FingerSketch {
                base_x: 25.0,
                base_z: 12.0,
                angle: 0.12,
                length: 50.0,
                base_width: finger_width,
                tip_width: finger_width,
            },
        ];
        let damage = damage.map(|seed| Degradation { seed, boundary_flip: 0.2, ..Degradation::default() });
        Self { name: name.to_string(), sketch, damage }
    }

    pub fn mask(&self) -> Mask {
        let clean = self.sketch.mask();
        match &self.damage {
            None => clean,
            Some(d) => {
                let damaged = degrade(&clean, d);
                let gray = gray_from_mask(&damaged, 205, 45, 25, d.seed ^ 0xABCD).expect("gray image");
                mask_from_image(&gray, &MaskConfig::default()).expect("silhouette")
            }
        }
    }

    pub fn features(&self) -> Features {
        features_from_mask(&self.mask(), &FeatureConfig::default()).expect("features")
    }
}

/// Errors of one frame's features against the sketch's truth.
#[derive(Debug, Clone, Default)]
pub struct FrameErrors {
    pub expected_fingers: usize,
    pub found_fingers: usize,
    /// Whether the left-to-right order of the protrusions is the sketch's finger order.
    pub order_ok: bool,
    pub tip_px: Vec<f64>,
    pub angle_deg: Vec<f64>,
    /// Largest distance of the truth axis's base and tip points from the fitted axis, px.
    pub axis_offset_px: Vec<f64>,
    pub wrist_px: Option<f64>,
    pub palm_across_px: f64,
    pub palm_along_px: f64,
    pub palm_radius_px: f64,
    pub edge_angle_deg: Vec<f64>,
    /// Largest distance of the fitted edge's ends from the truth edge, px.
    pub edge_offset_px: Vec<f64>,
}

pub fn angle_error_deg(a: f64, b: f64) -> f64 {
    wrap_angle(a - b).abs().to_degrees()
}

pub fn evaluate(sketch: &HandSketch, truth: &SketchTruth, f: &Features) -> FrameErrors {
    let mut e = FrameErrors {
        expected_fingers: truth.fingertips.len(),
        found_fingers: f.protrusions.len(),
        ..FrameErrors::default()
    };
    // Match each protrusion to the nearest truth tip; the order check then asks that the
    // matches are 0, 1, 2, … in the protrusions' order.
    let mut matched = Vec::new();
    for p in &f.protrusions {
        let (k, err) = truth
            .fingertips
            .iter()
            .enumerate()
            .map(|(k, t)| (k, (t - p.tip).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("truth has fingers");
        matched.push(k);
        e.tip_px.push(err);
        let axis = truth.finger_axes[k];
        e.angle_deg.push(angle_error_deg(p.axis.alpha, axis.alpha));
        let finger = &sketch.fingers[k];
        let tip = truth.fingertips[k];
        let base = tip - axis.direction() * finger.length;
        let emerge = base + axis.direction() * (0.3 * finger.length);
        let fitted = p.axis.params();
        e.axis_offset_px.push(fitted.signed_distance(tip).abs().max(fitted.signed_distance(emerge).abs()));
    }
    e.order_ok = matched.iter().enumerate().all(|(i, &k)| i == k) && matched.len() == truth.fingertips.len();
    if let (Some(w), Some(t)) = (&f.wrist, &truth.wrist) {
        e.wrist_px = Some((w.point - t).norm());
    }
    let x = nalgebra::Vector2::new(sketch.angle.cos(), sketch.angle.sin());
    let d = f.palm.centre - truth.palm_centre;
    e.palm_along_px = d.dot(&x).abs();
    e.palm_across_px = (d - x * d.dot(&x)).norm();
    e.palm_radius_px = (f.palm.radius - truth.palm_radius).abs();
    for edge in &f.palm_edges {
        let t: LineParams = truth.palm_edges[if edge.side == Side::Left { 0 } else { 1 }];
        e.edge_angle_deg.push(angle_error_deg(edge.line.alpha, t.alpha));
        e.edge_offset_px.push(t.signed_distance(edge.from).abs().max(t.signed_distance(edge.to).abs()));
    }
    e
}

pub fn median(v: &[f64]) -> f64 {
    handfit_core::stats::median(v).unwrap_or(f64::NAN)
}

pub fn max(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}
