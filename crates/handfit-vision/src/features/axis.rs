//! Axis fits of the silhouette between two points: what per-segment finger axes need.

use nalgebra::{Point2, Vector2};

use super::section::cross_section;
use crate::fit::{fit_line, LineFit};
use crate::geometry::{perp, Pixel};
use crate::mask::Mask;

/// Residual standard deviation floor of axis fits, px: the spread of a uniform
/// quantisation error of one pixel (1/√12).
pub const QUANTISATION_SIGMA_PX: f64 = 0.288_675_134_594_812_9;

/// The band half-width used around a protrusion of median width `width` (px):
/// `0.75 · width + 1`, wide enough for a finger whose axis guess is off by a quarter of
/// its width, narrow enough to leave its neighbours out.
pub fn band_half_width(width: f64) -> f64 {
    0.75 * width + 1.0
}

/// Chord midpoints of the silhouette across the band of half-width `half_width` about the
/// segment `from`–`to`, one per pixel of length. Chords that run past the band's edge
/// (where the silhouette is wider than the band: a palm, a neighbour) are left out.
fn band_midpoints(mask: &Mask, from: Point2<f64>, dir: Vector2<f64>, length: f64, half_width: f64) -> Vec<Point2<f64>> {
    let n = perp(dir);
    let mut out = Vec::with_capacity(length as usize + 1);
    let mut s = 0.5;
    while s < length {
        let q = from + dir * s;
        s += 1.0;
        // The point of the band's centre line, or the nearest inside point across it.
        let Some(t0) = std::iter::once(0.0)
            .chain((1..).map(|k| f64::from(k) * 0.5).take_while(|&t| t <= half_width).flat_map(|t| [t, -t]))
            .find(|&t| mask.contains(q + n * t))
        else {
            continue;
        };
        let Some(cs) = cross_section(mask, q + n * t0, n, 2.0 * half_width + 1.0, s) else { continue };
        let [a, b] = cs.ends();
        if cs.clipped || cs.at_frame || (a - q).dot(&n).abs() > half_width || (b - q).dot(&n).abs() > half_width {
            continue;
        }
        out.push(cs.centre);
    }
    out
}

/// The total-least-squares axis of the silhouette in the band between `from` and `to`.
///
/// The band is the rectangle of half-width `half_width` (px) about the segment; the fit
/// uses the midpoints of the silhouette's chords across it (one per pixel of length,
/// leaving out chords wider than the band), then repeats once with the band re-centred
/// on the first fit. The line is directed from `from` toward `to`; its uncertainty comes
/// from the midpoints' residuals, floored at [`QUANTISATION_SIGMA_PX`].
///
/// Returns `None` if `from` and `to` are less than 2 px apart, any coordinate is not
/// finite, `half_width` is not positive, or fewer than 3 chords fit in the band.
pub fn fit_axis_between(mask: &Mask, from: Point2<f64>, to: Point2<f64>, half_width: f64) -> Option<LineFit> {
    let finite = [from.x, from.y, to.x, to.y, half_width].iter().all(|v| v.is_finite());
    let length = (to - from).norm();
    if !finite || half_width <= 0.0 || length < 2.0 {
        return None;
    }
    let dir = (to - from) / length;
    let first = fit_line(&band_midpoints(mask, from, dir, length, half_width), QUANTISATION_SIGMA_PX)?.oriented(dir);
    let (a, b) = (first.project(from), first.project(to));
    let again = (b - a).norm();
    if again < 2.0 {
        return Some(first);
    }
    let second = fit_line(&band_midpoints(mask, a, (b - a) / again, again, half_width), QUANTISATION_SIGMA_PX);
    Some(second.map_or(first, |l| l.oriented(dir)))
}

/// The foreground pixels whose centres lie in the band of half-width `half_width` about
/// the segment `from`–`to` (between the two perpendiculars through its ends), row-major.
/// Empty for non-finite input or a degenerate segment.
pub fn pixels_between(mask: &Mask, from: Point2<f64>, to: Point2<f64>, half_width: f64) -> Vec<Pixel> {
    let length = (to - from).norm();
    let finite = [from.x, from.y, to.x, to.y, half_width].iter().all(|v| v.is_finite());
    if !finite || length <= 0.0 || half_width < 0.0 {
        return Vec::new();
    }
    let dir = (to - from) / length;
    let n = perp(dir);
    let corners = [from + n * half_width, from - n * half_width, to + n * half_width, to - n * half_width];
    let lo_u = corners.iter().map(|c| c.x).fold(f64::INFINITY, f64::min).floor().max(0.0);
    let hi_u = corners.iter().map(|c| c.x).fold(f64::NEG_INFINITY, f64::max).ceil().min(f64::from(mask.width()));
    let lo_v = corners.iter().map(|c| c.y).fold(f64::INFINITY, f64::min).floor().max(0.0);
    let hi_v = corners.iter().map(|c| c.y).fold(f64::NEG_INFINITY, f64::max).ceil().min(f64::from(mask.height()));
    let mut out = Vec::new();
    for j in lo_v as i32..hi_v as i32 {
        for i in lo_u as i32..hi_u as i32 {
            let p = Pixel::new(i, j);
            let d = p.centre() - from;
            let (t, o) = (d.dot(&dir), d.dot(&n));
            if mask.at(p) && (0.0..=length).contains(&t) && o.abs() <= half_width {
                out.push(p);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::LineParams;

    /// A finger-like band of half-width 5 at angle `a` through `c`, attached to a big blob.
    fn finger(a: f64, c: Point2<f64>) -> Mask {
        let z = Vector2::new(a.cos(), a.sin());
        let n = perp(z);
        Mask::from_fn(120, 100, |i, j| {
            let p = Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
            let d = p - c;
            let t = d.dot(&z);
            ((-5.0..=40.0).contains(&t) && d.dot(&n).abs() <= 5.0) || (p - (c - z * 20.0)).norm() < 18.0
        })
    }

    #[test]
    fn axis_between_recovers_a_tilted_band_despite_an_offset_guess() {
        for deg in [-80.0f64, -33.0, 0.0, 12.5, 47.0, 135.0] {
            let a = deg.to_radians();
            let c = Point2::new(60.0, 50.0);
            let z = Vector2::new(a.cos(), a.sin());
            let mask = finger(a, c);
            // Guess offset by 2 px sideways and tilted by 4°.
            let g = (a + 4f64.to_radians()).sin_cos();
            let from = c + perp(z) * 2.0 + z * 5.0;
            let to = from + Vector2::new(g.1, g.0) * 28.0;
            let fit = fit_axis_between(&mask, from, to, band_half_width(10.0)).expect("fit");
            let truth = LineParams::through(c, z);
            assert!((fit.alpha - truth.alpha).abs() < 0.5f64.to_radians(), "{deg}: {fit:?}");
            // ρ itself scales the angle error by the distance from the origin; compare
            // the lines where the data are instead.
            for t in [-12.0, 0.0, 12.0] {
                let off = truth.signed_distance(fit.centroid + fit.direction() * t);
                assert!(off.abs() < 0.3, "{deg}: {off} at {t}: {fit:?}");
            }
            assert!(fit.sigma_alpha > 0.0 && fit.sigma_alpha < 0.02 && fit.n >= 20);
        }
    }

    #[test]
    fn degenerate_requests_are_none() {
        let mask = finger(0.0, Point2::new(60.0, 50.0));
        let p = Point2::new(60.0, 50.0);
        assert!(fit_axis_between(&mask, p, p + Vector2::new(1.0, 0.0), 5.0).is_none());
        assert!(fit_axis_between(&mask, p, Point2::new(f64::NAN, 0.0), 5.0).is_none());
        assert!(fit_axis_between(&mask, p, p + Vector2::new(10.0, 0.0), 0.0).is_none());
        assert!(fit_axis_between(&Mask::new(50, 50), p, p + Vector2::new(10.0, 0.0), 5.0).is_none());
    }

    #[test]
    fn pixels_between_takes_the_band() {
        let mask = Mask::from_fn(40, 40, |_, _| true);
        let px = pixels_between(&mask, Point2::new(10.0, 20.0), Point2::new(20.0, 20.0), 2.0);
        // Columns 10..=19 (centres 10.5..19.5), rows 18..=21 (centres 18.5..21.5).
        assert_eq!(px.len(), 40);
        assert!(px.iter().all(|p| (10..=19).contains(&p.i) && (18..=21).contains(&p.j)));
        assert!(pixels_between(&mask, Point2::new(1.0, 1.0), Point2::new(1.0, 1.0), 2.0).is_empty());
    }
}
