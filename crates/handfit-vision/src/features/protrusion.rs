//! Protrusions (finger candidates): radial maxima of the contour about the palm,
//! each followed from its tip toward the palm by cross-sections until the silhouette widens.

use handfit_core::stats::median_in_place;
use nalgebra::{Point2, Vector2};

use super::axis::{band_half_width, fit_axis_between, QUANTISATION_SIGMA_PX};
use super::contour::Contour;
use super::palm::Palm;
use super::section::{cross_section, edge_distance, CrossSection};
use super::FeatureConfig;
use crate::fit::{fit_line, LineFit};
use crate::geometry::perp;
use crate::mask::Mask;

/// A cyclic, inclusive range of contour indices: `start`, `start + 1`, …, `end` (mod n).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ContourArc {
    /// First index.
    pub start: usize,
    /// Last index.
    pub end: usize,
}

impl ContourArc {
    /// Number of indices in the arc on a contour of `n` points.
    pub fn len(&self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.end + n - self.start) % n + 1
        }
    }

    /// Whether index `k` lies in the arc on a contour of `n` points.
    pub fn contains(&self, k: usize, n: usize) -> bool {
        n > 0 && (k + n - self.start) % n < self.len(n)
    }
}

/// A finger candidate: something narrow that sticks out of the palm.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Protrusion {
    /// The silhouette's tip (u, v), px: where the fitted axis leaves the silhouette at the
    /// far end. (The finger's last joint lies about half a width behind it, DESIGN §8.)
    pub tip: Point2<f64>,
    /// Where it leaves the palm (u, v), px: the midpoint of the last cross-section before
    /// the silhouette widens (by [`FeatureConfig::base_width_factor`]), projected onto the
    /// axis. Between two fingers that chord joins the valley points.
    pub base: Point2<f64>,
    /// Median cross-section width, px, leaving out the rounded cap.
    pub width: f64,
    /// `|tip − base|`, px.
    pub length: f64,
    /// Total-least-squares axis of the cross-sections' midpoints, directed base → tip,
    /// (α, ρ) as in DESIGN §4, uncertainty from the residuals.
    pub axis: LineFit,
    /// The cross-sections from the tip (s = 0) toward the palm, one per pixel, the first
    /// ones past the base included.
    pub samples: Vec<CrossSection>,
    /// Number of `samples` up to and including the base.
    pub base_sample: usize,
    /// The part of the contour that outlines it (tip to the base on both sides).
    pub arc: ContourArc,
    /// Contour index of the radial maximum it was found from.
    pub tip_index: usize,
}

impl Protrusion {
    /// Unit direction of the axis, base → tip.
    pub fn direction(&self) -> Vector2<f64> {
        self.axis.direction()
    }

    /// [`fit_axis_between`] with this protrusion's band width ([`band_half_width`] of its width).
    pub fn fit_axis_between(&self, mask: &Mask, from: Point2<f64>, to: Point2<f64>) -> Option<LineFit> {
        fit_axis_between(mask, from, to, band_half_width(self.width))
    }
}

/// Running sums for the principal direction of a growing point set.
#[derive(Default)]
struct Scatter {
    n: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    sxy: f64,
    syy: f64,
}

impl Scatter {
    fn add(&mut self, d: Vector2<f64>) {
        self.n += 1.0;
        self.sx += d.x;
        self.sy += d.y;
        self.sxx += d.x * d.x;
        self.sxy += d.x * d.y;
        self.syy += d.y * d.y;
    }

    fn direction(&self) -> Option<Vector2<f64>> {
        let (mx, my) = (self.sx / self.n, self.sy / self.n);
        let cxx = self.sxx / self.n - mx * mx;
        let cxy = self.sxy / self.n - mx * my;
        let cyy = self.syy / self.n - my * my;
        (cxx + cyy > 1e-9).then(|| {
            let theta = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
            Vector2::new(theta.cos(), theta.sin())
        })
    }
}

/// Cross-sections from `tip` along `d0` until the silhouette widens past
/// `base_width_factor` × the median width so far (two samples in a row, on a 3-sample
/// median), leaves the silhouette, or runs `max_length · R` px. Returns the samples and
/// the index of the last one before the widening.
fn walk_from_tip(
    mask: &Mask,
    tip: Point2<f64>,
    d0: Vector2<f64>,
    radius: f64,
    cfg: &FeatureConfig,
) -> (Vec<CrossSection>, usize) {
    let max_steps = (cfg.max_length * radius).ceil() as usize + 1;
    let max_half = cfg.max_width * radius + 2.0;
    let mut d = d0;
    let mut samples: Vec<CrossSection> = Vec::new();
    let mut accepted: Vec<f64> = Vec::new();
    // The latter half of `accepted`, copied here for its median.
    let mut scratch: Vec<f64> = Vec::new();
    let mut latter_half_median = |accepted: &[f64]| {
        scratch.clear();
        scratch.extend_from_slice(&accepted[accepted.len() / 2..]);
        median_in_place(&mut scratch).unwrap_or(0.0)
    };
    let mut scatter = Scatter::default();
    let mut exceed = 0usize;
    let mut centre = tip;
    for step in 0..max_steps {
        let q = if step == 0 { tip } else { centre + d };
        let n = perp(d);
        // Noise can pinch a thin finger so that the step lands just outside: look up to
        // 2 px to either side before calling it the end.
        let found = [0.0, 0.5, -0.5, 1.0, -1.0, 1.5, -1.5, 2.0, -2.0]
            .iter()
            .find_map(|&t| cross_section(mask, q + n * t, n, max_half, step as f64));
        let Some(cs) = found else { break };
        let k = samples.len();
        // Reference: the median accepted width over the latter half of the walk so far,
        // so that the rounded cap (narrow, near the tip) does not lower it.
        let wide = cs.clipped
            || cs.at_frame
            || (k >= 3 && {
                let recent =
                    median_in_place(&mut [samples[k - 2].width, samples[k - 1].width, cs.width]).unwrap_or(0.0);
                recent > cfg.base_width_factor * latter_half_median(&accepted)
            });
        centre = cs.centre;
        samples.push(cs);
        if wide {
            exceed += 1;
            if exceed >= 2 {
                break;
            }
            continue;
        }
        exceed = 0;
        accepted.push(cs.width);
        scatter.add(cs.centre - tip);
        if scatter.n >= 5.0 {
            if let Some(dir) = scatter.direction() {
                d = if dir.dot(&d) < 0.0 { -dir } else { dir };
            }
        }
    }
    let mut base = samples.len().saturating_sub(1 + exceed);
    // The 3-sample median lets the first wide sample through; step back over it.
    let reference = latter_half_median(&accepted);
    while base > 0 && samples[base].width > cfg.base_width_factor * reference {
        base -= 1;
    }
    (samples, base)
}

/// Protrusion candidates of `contour` about `palm`, longest radial excess first, then
/// deduplicated by contour ownership. `excluded[k]` marks contour points that cannot be
/// tips (on the image frame). The result is unordered.
pub(crate) fn find_protrusions(
    mask: &Mask,
    contour: &Contour,
    palm: &Palm,
    excluded: &[bool],
    cfg: &FeatureConfig,
) -> Vec<Protrusion> {
    let n = contour.len();
    let radius = palm.radius;
    if n < 8 || radius <= 0.0 {
        return Vec::new();
    }
    let r: Vec<f64> = (0..n).map(|k| (contour.point(k) - palm.centre).norm()).collect();
    let w = ((cfg.tip_window * radius).round() as usize).clamp(2, ((n - 1) / 2).max(1));
    let min_r = radius * (1.0 + cfg.tip_min_excess);
    let mut candidates: Vec<usize> = (0..n)
        .filter(|&k| {
            !excluded.get(k).copied().unwrap_or(false)
                && r[k] >= min_r
                && (1..=w).all(|m| r[k] > r[(k + n - m) % n] && r[k] >= r[(k + m) % n])
        })
        .collect();
    candidates.sort_by(|&a, &b| r[b].total_cmp(&r[a]));

    let mut owned = vec![false; n];
    let mut out = Vec::new();
    for k in candidates {
        if owned[k] {
            continue;
        }
        let Some(p) = protrusion_from_tip(mask, contour, palm, k, w, cfg) else { continue };
        for step in 0..p.arc.len(n) {
            owned[(p.arc.start + step) % n] = true;
        }
        out.push(p);
    }
    out
}

fn protrusion_from_tip(
    mask: &Mask,
    contour: &Contour,
    palm: &Palm,
    k: usize,
    w: usize,
    cfg: &FeatureConfig,
) -> Option<Protrusion> {
    let n = contour.len();
    let radius = palm.radius;
    let tip_px = contour.point(k);
    // Initial direction: from the tip toward the centroid of the contour around it.
    let cap =
        (0..=2 * w).fold(Vector2::zeros(), |acc, m| acc + contour.point(k + n - w + m).coords) / (2 * w + 1) as f64;
    let toward = Point2::from(cap) - tip_px;
    let d0 = if toward.norm() > 0.5 { toward.normalize() } else { (palm.centre - tip_px).try_normalize(1e-9)? };
    let (samples, base_idx) = walk_from_tip(mask, tip_px, d0, radius, cfg);
    if base_idx < 2 {
        return None;
    }
    let body = &samples[..=base_idx];
    let w0 = median_in_place(&mut body.iter().map(|s| s.width).collect::<Vec<_>>()).unwrap_or(0.0);
    let mut beyond_cap: Vec<f64> = body.iter().filter(|s| s.s >= 0.5 * w0).map(|s| s.width).collect();
    let width = if beyond_cap.is_empty() { w0 } else { median_in_place(&mut beyond_cap).unwrap_or(0.0) };
    if !(width >= 1.0 && width <= cfg.max_width * radius) {
        return None;
    }
    // A first axis from the walk's midpoints past the cap (whose chords are sensitive to
    // the walk's early direction) and before the widening …
    let pts: Vec<Point2<f64>> =
        body.iter().filter(|s| s.s >= 0.5 * width && s.width <= 1.25 * width).map(|s| s.centre).collect();
    let first = fit_line(&pts, QUANTISATION_SIGMA_PX)?.oriented(tip_px - body[base_idx].centre);
    let tip_along = |axis: &LineFit| {
        // Where the axis leaves the silhouette, marching out from inside the finger.
        let dir = axis.direction();
        let start =
            [body[2.min(base_idx)].centre, tip_px].into_iter().map(|p| axis.project(p)).find(|&p| mask.contains(p));
        match start {
            Some(s) => s + dir * edge_distance(mask, s, dir, 2.0 * width + 4.0).0,
            None => axis.project(tip_px) + dir * 0.5,
        }
    };
    // … then chords perpendicular to it across the band from the base to the tip.
    let tip0 = tip_along(&first);
    let axis = fit_axis_between(mask, first.project(body[base_idx].centre), tip0, band_half_width(width))
        .unwrap_or(first)
        .oriented(first.direction());
    let dir = axis.direction();
    let tip = tip_along(&axis);
    let base = axis.project(body[base_idx].centre);
    let length = (tip - base).norm();
    if length < cfg.min_length * radius {
        return None;
    }
    // The contour arc: from the tip both ways while the contour stays beyond the base
    // line and within the finger's band.
    let n_axis = perp(dir);
    let lateral = 0.75 * width + 2.0;
    let within = |m: usize| {
        let d = contour.point(m) - base;
        d.dot(&dir) >= -1.0 && d.dot(&n_axis).abs() <= lateral
    };
    let mut start_k = k;
    while (k + n - start_k) % n < n / 2 && within((start_k + n - 1) % n) {
        start_k = (start_k + n - 1) % n;
    }
    let mut end_k = k;
    while (end_k + n - k) % n < n / 2 && within((end_k + 1) % n) {
        end_k = (end_k + 1) % n;
    }
    Some(Protrusion {
        tip,
        base,
        width,
        length,
        axis,
        base_sample: base_idx + 1,
        samples,
        arc: ContourArc { start: start_k, end: end_k },
        tip_index: k,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arcs_wrap() {
        let a = ContourArc { start: 8, end: 1 };
        assert_eq!(a.len(10), 4);
        assert!(a.contains(9, 10) && a.contains(0, 10) && a.contains(1, 10) && !a.contains(2, 10));
        let b = ContourArc { start: 3, end: 3 };
        assert_eq!(b.len(10), 1);
        assert!(b.contains(3, 10) && !b.contains(4, 10));
    }

    #[test]
    fn scatter_direction_of_a_line() {
        let mut s = Scatter::default();
        for k in 0..10 {
            s.add(Vector2::new(f64::from(k), 2.0 * f64::from(k)));
        }
        let d = s.direction().expect("direction");
        assert!((d.y / d.x - 2.0).abs() < 1e-9);
        assert!(Scatter { n: 1.0, ..Scatter::default() }.direction().is_none());
    }
}
