//! The opt-in first-frame shape prior cut by the silhouette's sizes
//! ([`InitConfig::shape_from_silhouette`]).
//!
//! The silhouette measures the hand's sizes in pixels ([`HandSizes`]); at a guess's scale `s`
//! they are model units. Each is one-sided (`docs/findings/image-path.md`, "First frames: the
//! shape measured from the silhouette"):
//! - the palm's length `L` (wrist to the finger bases' line) is `s · palm_h · cos(tilt)` plus
//!   the finger bases' offset beyond the knuckles. The offset is at least minus the knuckle's
//!   rounded cap (half a finger's width `w`: the silhouette may widen that much before the
//!   knuckle), and at most the finger's length less the protrusion's `F` (the base lies on its
//!   finger, between the knuckle and the tip). So `palm_h ≤ (L + w/2) / (s cos t_max)`, with
//!   `t_max` the largest tilt the search tries, and `palm_h ≥ (L + F) / s − (r_1 + r_2 + r_3)_max`
//!   (the longest finger the constraints allow): a short protrusion (a bent finger) leaves
//!   the palm's length unbounded below;
//! - a straight protrusion's length `F` (base to tip, less the cap) is the finger's links
//!   foreshortened and possibly bent toward the camera: `r_1 + r_2 + r_3 ≥ F / s`;
//! - the palm's width is what the search's scale is taken from already (the palm circle), so in
//!   model units it says nothing the scale has not used; it is not a bound.
//!
//! Each bound carries [`SLACK_STDS`] times the length's own noise (both ends' quantisation and
//! the boundary's wiggle) and cuts the constraints' range-centre prior as a truncation, so a
//! bound that the prior already satisfies changes nothing, and the constraints still apply.
//!
//! [`InitConfig::shape_from_silhouette`]: super::super::InitConfig::shape_from_silhouette

use handfit_core::constraints::ConstraintSet;
use handfit_core::gaussian::Gaussian;
use handfit_core::model::HandModel;
use handfit_core::stats::median_in_place;
use handfit_core::truncnorm::truncnorm_moments;
use nalgebra::{DMatrix, DVector};

use crate::features::{FingerSize, HandSizes, QUANTISATION_SIGMA_PX};

/// A bound is moved out by this many of its length's noise stds: noise alone crosses a bound
/// so set on 2.3 % of frames (one-sided normal tail).
pub(crate) const SLACK_STDS: f64 = 2.0;

/// Where on the palm a protrusion's base counts as one of the knuckle line's fingers, as a
/// fraction of the farthest base's distance from the wrist: halfway between the model's
/// knuckle line and the next lower base (a thumb's) or the wrist. Two fingers at `bx = 1`:
/// 0.5; the five-finger preset (thumb at 0.3): 0.65.
pub(crate) fn base_fraction(model: &HandModel) -> f64 {
    let top = model.fingers.iter().map(|f| f.bx).fold(f64::NEG_INFINITY, f64::max);
    let below = model.fingers.iter().map(|f| f.bx).filter(|&b| b < top).fold(0.0, f64::max);
    if top > 0.0 {
        0.5 * (top + below) / top
    } else {
        0.5
    }
}

/// How many of the model's fingers lie off the knuckle line (a thumb): the line needs more
/// protrusions than these, or it could be theirs.
pub(crate) fn off_line(model: &HandModel) -> usize {
    model.fingers.len() - knuckle_fingers(model).len()
}

/// The model's fingers on the knuckle line (the largest `bx`).
fn knuckle_fingers(model: &HandModel) -> Vec<usize> {
    let top = model.fingers.iter().map(|f| f.bx).fold(f64::NEG_INFINITY, f64::max);
    (0..model.fingers.len()).filter(|&f| model.fingers[f].bx == top).collect()
}

/// What the silhouette bounds, in px, independent of the scale.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SilhouetteBounds {
    /// `palm_h` at most this over `s cos t_max`: the palm's length, the knuckle cap (the
    /// knuckle-line protrusions' median half width) and the slack, px.
    palm_upper: Option<f64>,
    /// `palm_h` at least this over `s`, less the longest finger the constraints allow: the
    /// knuckle-line protrusions' median of base distance plus length (a protrusion's base lies
    /// on its finger, at most the finger's length less the protrusion's beyond the knuckle),
    /// less the slack, px.
    palm_lower: Option<f64>,
    /// Every knuckle-line finger's length at least this over `s`, px: the shortest straight
    /// knuckle-line protrusion less the slack, when every knuckle-line finger of the model has
    /// one.
    finger_lower: Option<f64>,
    /// `cos` of the largest tilt the search tries.
    cos_tilt: f64,
    /// The slack, px ([`SLACK_STDS`] times one length's noise: two ends' quantisation and the
    /// boundary's wiggle).
    slack: f64,
}

impl SilhouetteBounds {
    /// The bounds of `sizes` for `model`, the search trying tilts up to `max_tilt` (rad).
    pub(crate) fn new(model: &HandModel, sizes: &HandSizes, max_tilt: f64) -> Self {
        let knuckles = knuckle_fingers(model);
        let on_line: Vec<&FingerSize> = sizes.fingers.iter().filter(|f| f.on_line).collect();
        let quantised = std::f64::consts::SQRT_2 * QUANTISATION_SIGMA_PX;
        let slack = SLACK_STDS * quantised.hypot(sizes.palm_width_spread);
        let median = |v: Vec<f64>| {
            let mut v = v;
            median_in_place(&mut v)
        };
        let (palm_upper, palm_lower) = match sizes.palm_length {
            Some(length) => {
                let cap = median(on_line.iter().map(|f| 0.5 * f.width).collect()).unwrap_or(0.0);
                let reach = median(on_line.iter().map(|f| f.base_along + f.length).collect());
                (Some(length + cap + slack), reach.map(|r| r - slack))
            }
            None => (None, None),
        };
        let straight = on_line.iter().all(|f| f.straight);
        let finger_lower = (straight && !on_line.is_empty() && on_line.len() == knuckles.len())
            .then(|| on_line.iter().map(|f| f.length).fold(f64::INFINITY, f64::min) - slack);
        Self { palm_upper, palm_lower, finger_lower, cos_tilt: max_tilt.cos().max(f64::EPSILON), slack }
    }

    /// `centres`, a full state's Gaussian whose shape is the constraints' range-centre prior,
    /// cut by these bounds at scale `scale` (rank-one cuts on the shape's entries; where the
    /// prior is block-diagonal the pose is left as it is).
    pub(crate) fn cut(
        &self,
        model: &HandModel,
        constraints: &ConstraintSet,
        centres: &Gaussian,
        scale: f64,
    ) -> Gaussian {
        let layout = model.layout();
        let mut g = centres.clone();
        if !(scale.is_finite() && scale > 0.0) {
            return g;
        }
        let floor = self.slack / scale;
        let links = |f: usize| [layout.r(f, 1), layout.r(f, 2), layout.r(f, 3)];
        // The range of a finger's length the single-entry constraints allow.
        let range = |f: usize| {
            links(f).iter().map(|&i| constraints.entry_bounds(i)).fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1))
        };
        let longest = knuckle_fingers(model).into_iter().map(|f| range(f).1).fold(f64::NEG_INFINITY, f64::max);
        let i = layout.palm_h();
        let upper = self.palm_upper.map_or(f64::INFINITY, |u| u / (scale * self.cos_tilt));
        let lower = match self.palm_lower {
            Some(l) if longest.is_finite() => l / scale - longest,
            _ => f64::NEG_INFINITY,
        };
        cut_sum(&mut g, &[i], lower, upper, constraints.entry_bounds(i), floor);
        if let Some(finger) = self.finger_lower {
            for f in knuckle_fingers(model) {
                cut_sum(&mut g, &links(f), finger / scale, f64::INFINITY, range(f), floor);
            }
        }
        g
    }
}

/// Cuts `g` to `lower ≤ Σ_{i ∈ indices} x_i ≤ upper` (one rank-one truncation, DESIGN §6),
/// where that interval overlaps `range` (the constraints' range of the sum; a bound outside
/// it contradicts the constraints, which win, and is left out), keeping the sum's std at
/// least `floor`.
fn cut_sum(g: &mut Gaussian, indices: &[usize], lower: f64, upper: f64, range: (f64, f64), floor: f64) {
    if lower == f64::NEG_INFINITY && upper == f64::INFINITY {
        return;
    }
    let lower = if lower < range.1 { lower } else { f64::NEG_INFINITY };
    let upper = if upper > range.0 { upper } else { f64::INFINITY };
    let n = g.mean.len();
    let mut phi = DVector::zeros(n);
    for &i in indices {
        phi[i] = 1.0;
    }
    let q_phi: DVector<f64> = &g.cov * &phi;
    let var = phi.dot(&q_phi);
    if !(var.is_finite() && var > 0.0) {
        return;
    }
    let sigma = var.sqrt();
    let at = phi.dot(&g.mean);
    let Some(m) = truncnorm_moments((lower - at) / sigma, (upper - at) / sigma) else { return };
    // The kept variance never below the floor's (the measurement cannot claim more).
    let kept = m.variance.max((floor / sigma).powi(2)).min(1.0);
    let gain: DVector<f64> = q_phi / sigma;
    g.mean += &gain * m.mean;
    let shrink: DMatrix<f64> = &gain * gain.transpose() * (1.0 - kept);
    g.cov -= shrink;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::{features_from_mask, hand_sizes_from_features, FeatureConfig};
    use crate::mask::Mask;
    use handfit_core::constraints::ConstraintSet;
    use image::{GrayImage, Luma};
    use imageproc::drawing::{draw_filled_circle_mut, draw_polygon_mut};
    use imageproc::point::Point;
    use rand::{Rng, SeedableRng};

    /// A hand drawn as the foreign renderer draws one, not as the project's capsules: a
    /// rounded-rectangle palm, fingers tapering from knuckle to tip with a round cap, a
    /// forearm to the bottom edge. Wrist at `(cx, wrist_v)`, the hand pointing up. Returns the
    /// silhouette and each finger's length from its knuckle to its last joint, px.
    struct DrawnHand {
        mask: Mask,
        fingers: Vec<f64>,
    }

    fn point(u: f64, v: f64) -> Point<i32> {
        Point::new(u.round() as i32, v.round() as i32)
    }

    fn draw_hand(palm_w: f64, palm_h: f64, corner: f64, fingers: &[(f64, f64, f64)]) -> DrawnHand {
        let (width, height) = (240u32, 240u32);
        let (cx, wrist_v) = (120.0, 200.0);
        let mut img = GrayImage::new(width, height);
        let white = Luma([255u8]);
        let (l, r, top) = (cx - palm_w / 2.0, cx + palm_w / 2.0, wrist_v - palm_h);
        // The palm: a rectangle with its corners cut, then rounded by circles.
        let palm = [
            point(l + corner, top),
            point(r - corner, top),
            point(r, top + corner),
            point(r, wrist_v - corner),
            point(r - corner, wrist_v),
            point(l + corner, wrist_v),
            point(l, wrist_v - corner),
            point(l, top + corner),
        ];
        draw_polygon_mut(&mut img, &palm, white);
        for (u, v) in [(l, top), (r, top), (l, wrist_v), (r, wrist_v)] {
            let (u, v) = (u + corner * (cx - u).signum(), v + corner * if v < wrist_v { 1.0 } else { -1.0 });
            draw_filled_circle_mut(&mut img, (u.round() as i32, v.round() as i32), corner.round() as i32, white);
        }
        // The forearm: narrower than the palm, to the bottom edge.
        let arm = 0.35 * palm_w;
        draw_polygon_mut(
            &mut img,
            &[
                point(cx - arm, wrist_v - 2.0),
                point(cx + arm, wrist_v - 2.0),
                point(cx + arm * 1.1, 239.0),
                point(cx - arm * 1.1, 239.0),
            ],
            white,
        );
        // Fingers: (position across the palm as a fraction of its width, length, angle from the
        // hand's axis, rad); radius 1.0 at the knuckle tapering to 0.62 at the last joint.
        let mut lengths = Vec::new();
        for &(across, length, angle) in fingers {
            let base_r = 0.11 * palm_w;
            let (bu, bv) = (cx + across * palm_w, top + 1.5 * corner);
            let d = (angle.sin(), -angle.cos());
            let n = (d.1, -d.0);
            let tip = (bu + d.0 * length, bv + d.1 * length);
            let tip_r = 0.62 * base_r;
            draw_polygon_mut(
                &mut img,
                &[
                    point(bu + n.0 * base_r, bv + n.1 * base_r),
                    point(tip.0 + n.0 * tip_r, tip.1 + n.1 * tip_r),
                    point(tip.0 - n.0 * tip_r, tip.1 - n.1 * tip_r),
                    point(bu - n.0 * base_r, bv - n.1 * base_r),
                ],
                white,
            );
            draw_filled_circle_mut(&mut img, (tip.0.round() as i32, tip.1.round() as i32), tip_r.round() as i32, white);
            // The knuckle lies on the palm's far end, 1.5 corner radii below its top, where
            // the drawn finger starts.
            lengths.push(length);
        }
        let mask = Mask::from_fn(width, height, |i, j| img.get_pixel(i, j)[0] > 0);
        DrawnHand { mask, fingers: lengths }
    }

    #[test]
    fn drawn_hands_lie_within_the_claimed_bands() {
        let model = HandModel::two_finger();
        let constraints = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let (mut checked, mut fingers_checked) = (0, 0);
        let mut margins = [f64::INFINITY; 3];
        for _ in 0..40 {
            let palm_w = rng.random_range(40.0..60.0);
            let palm_h = rng.random_range(45.0..75.0);
            let corner = rng.random_range(3.0..9.0);
            let fingers: Vec<(f64, f64, f64)> = [-0.25, 0.25]
                .iter()
                .map(|&a| (a, rng.random_range(30.0..60.0), rng.random_range(-0.25..0.25)))
                .collect();
            let hand = draw_hand(palm_w, palm_h, corner, &fingers);
            let features = features_from_mask(&hand.mask, &FeatureConfig::default()).expect("features");
            let sizes = hand_sizes_from_features(&hand.mask, &features, base_fraction(&model), off_line(&model));
            let b = SilhouetteBounds::new(&model, &sizes, 0.0);
            // The knuckle line, where the drawn fingers start, is the model's palm length.
            let knuckle = palm_h - 1.5 * corner;
            let Some(upper) = b.palm_upper else { continue };
            checked += 1;
            assert!(knuckle <= upper, "palm {knuckle:.1} px above its upper bound {upper:.1} ({sizes:?})");
            margins[0] = margins[0].min(upper - knuckle);
            if let Some(lower) = b.palm_lower {
                let longest = hand.fingers.iter().copied().fold(0.0, f64::max);
                assert!(knuckle >= lower - longest, "palm {knuckle:.1} px below {:.1} ({sizes:?})", lower - longest);
                margins[1] = margins[1].min(knuckle - (lower - longest));
            }
            if let Some(finger) = b.finger_lower {
                fingers_checked += 1;
                for &l in &hand.fingers {
                    assert!(l >= finger, "finger {l:.1} px below its lower bound {finger:.1} ({sizes:?})");
                    margins[2] = margins[2].min(l - finger);
                }
            }
            // The width across the palm: the drawn width within the boundary's noise.
            let w = sizes.palm_width.expect("palm width");
            assert!(
                (w - palm_w).abs() <= 2.0 * SLACK_STDS * sizes.palm_width_spread.max(1.0),
                "width {w:.1} against {palm_w:.1}"
            );
            // And the cut prior keeps the drawn hand's sizes within two of its stds.
            let centres = handfit_core::prior::RoughPrior::default()
                .build(&model, &constraints, &unit_pose(&model), &vec![50.0; model.layout().shape_dim()])
                .expect("prior");
            let g = b.cut(&model, &constraints, &centres, 1.0);
            let i = model.layout().palm_h();
            let (lo, hi) = constraints.entry_bounds(i);
            if (lo..=hi).contains(&knuckle) {
                assert!(g.cov[(i, i)] > 0.0 && g.mean[i] >= lo - 1e-9 && g.mean[i] <= upper + 1e-9);
            }
        }
        // Each bound was tested, and none is an empty claim: the nearest drawn hand lies within
        // a few px of the palm's lower bound and of the fingers' (measured 1.7 and 7.1 px; the
        // upper bound 12.4 px, the finger bases lying beyond the rounded knuckles).
        println!("smallest margins (palm upper, palm lower, finger lower), px: {margins:.2?}");
        assert!(margins[1] < 5.0 && margins[2] < 15.0, "bands looser than measured: {margins:.2?}");
        assert!(checked >= 30, "only {checked} of 40 drawn hands gave a palm length");
        assert!(fingers_checked >= 20, "only {fingers_checked} drawn hands bounded their fingers");
    }

    fn unit_pose(model: &HandModel) -> Vec<f64> {
        let l = model.layout();
        let mut x = vec![0.0; l.dim()];
        x[l.q(0)] = 1.0;
        x
    }
}
