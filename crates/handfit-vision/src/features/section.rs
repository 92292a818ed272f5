//! Cross-sections: the silhouette's extent along a line through a point, to sub-pixel
//! precision, and the centre line they trace.

use handfit_core::stats::median_in_place;
use nalgebra::{Point2, Vector2};

use crate::mask::Mask;

/// One cross-section of the silhouette: the chord through a point along `normal`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CrossSection {
    /// Midpoint of the chord (u, v), px.
    pub centre: Point2<f64>,
    /// Unit direction of the chord.
    pub normal: Vector2<f64>,
    /// Chord length, px: from one crossing of the silhouette's edge to the other.
    pub width: f64,
    /// Distance along the walk that produced it, px (from a fingertip, or from the palm
    /// centre for the wrist).
    pub s: f64,
    /// Whether the chord was cut at the search limit on either side (then `width` is a
    /// lower bound).
    pub clipped: bool,
    /// Whether an end of the chord is the image frame rather than the silhouette's edge
    /// (then `width` is a lower bound too).
    pub at_frame: bool,
}

/// Where a ray from inside the silhouette stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Stop {
    /// At the silhouette's edge, inside the image.
    Edge,
    /// At the image frame, the silhouette going on beyond it.
    Frame,
    /// At the search limit, still inside.
    Limit,
}

impl CrossSection {
    /// The chord's two ends, `centre ∓ normal · width / 2`.
    pub fn ends(&self) -> [Point2<f64>; 2] {
        let h = self.normal * (0.5 * self.width);
        [self.centre - h, self.centre + h]
    }
}

/// Distance from `p` (inside) along the unit vector `dir` to the silhouette's edge, and
/// what stopped it. Exact for the pixelated mask: the ray is followed pixel by pixel
/// (Amanatides & Woo's grid traversal) to the first background pixel, and the distance is
/// where it enters that pixel.
pub(crate) fn edge_distance(mask: &Mask, p: Point2<f64>, dir: Vector2<f64>, max_t: f64) -> (f64, Stop) {
    let (mut i, mut j) = (p.x.floor() as i32, p.y.floor() as i32);
    let axis = |pos: f64, cell: i32, d: f64| -> (i32, f64, f64) {
        if d > 0.0 {
            (1, (f64::from(cell) + 1.0 - pos) / d, 1.0 / d)
        } else if d < 0.0 {
            (-1, (pos - f64::from(cell)) / -d, -1.0 / d)
        } else {
            (0, f64::INFINITY, f64::INFINITY)
        }
    };
    let (step_i, mut next_i, delta_i) = axis(p.x, i, dir.x);
    let (step_j, mut next_j, delta_j) = axis(p.y, j, dir.y);
    loop {
        let t = next_i.min(next_j);
        if t > max_t || t.is_nan() {
            return (max_t, Stop::Limit);
        }
        if next_i < next_j {
            i += step_i;
            next_i += delta_i;
        } else {
            j += step_j;
            next_j += delta_j;
        }
        if !mask.get(i, j) {
            let outside = i < 0 || j < 0 || i as u32 >= mask.width() || j as u32 >= mask.height();
            return (t, if outside { Stop::Frame } else { Stop::Edge });
        }
    }
}

/// The chord through `p` along the unit `normal`, searched at most `max_half` px each
/// way; `None` if `p` is background.
pub(crate) fn cross_section(
    mask: &Mask,
    p: Point2<f64>,
    normal: Vector2<f64>,
    max_half: f64,
    s: f64,
) -> Option<CrossSection> {
    if !mask.contains(p) {
        return None;
    }
    let (plus, stop_plus) = edge_distance(mask, p, normal, max_half);
    let (minus, stop_minus) = edge_distance(mask, p, -normal, max_half);
    Some(CrossSection {
        centre: p + normal * (0.5 * (plus - minus)),
        normal,
        width: plus + minus,
        s,
        clipped: stop_plus == Stop::Limit || stop_minus == Stop::Limit,
        at_frame: stop_plus == Stop::Frame || stop_minus == Stop::Frame,
    })
}

/// Running median of `values` over a centred window of `window` samples (shrunk at the ends).
pub(crate) fn running_median(values: &[f64], window: usize) -> Vec<f64> {
    let half = window / 2;
    // Each window is copied into one reused buffer and its median selected there.
    let mut scratch = Vec::with_capacity((2 * half + 1).min(values.len()));
    (0..values.len())
        .map(|k| {
            scratch.clear();
            scratch.extend_from_slice(&values[k.saturating_sub(half)..(k + half + 1).min(values.len())]);
            median_in_place(&mut scratch).unwrap_or(0.0)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chord_of_a_tilted_band_has_its_width_and_centre() {
        // Band of half-width 4 about the line through (30, 30) at 30°.
        let a = 30f64.to_radians();
        let z = Vector2::new(a.cos(), a.sin());
        let n = Vector2::new(-z.y, z.x);
        let c = Point2::new(30.0, 30.0);
        let mask = Mask::from_fn(60, 60, |i, j| {
            let p = Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
            (p - c).dot(&n).abs() <= 4.0
        });
        let cs = cross_section(&mask, c + n * 1.5, n, 20.0, 0.0).expect("inside");
        // The digital band's edge lies between the last inside and first outside centres:
        // within ±0.75 px of the continuous edge on each side for this angle.
        assert!((cs.width - 8.0).abs() < 1.5, "{cs:?}");
        assert!((cs.centre - c).dot(&n).abs() < 0.75, "{cs:?}");
        assert!(!cs.clipped && !cs.at_frame);
        // Along the band from near the right border, the chord runs out of the image.
        let framed = cross_section(&mask, c + z * 30.0, z, 20.0, 0.0).expect("inside");
        assert!(framed.at_frame, "{framed:?}");
        assert!(cross_section(&mask, Point2::new(2.0, 50.0), n, 20.0, 0.0).is_none());
        let clipped = cross_section(&mask, c, z, 5.0, 0.0).expect("inside");
        assert!(clipped.clipped && (clipped.width - 10.0).abs() < 1e-12);
        let [e0, e1] = cs.ends();
        assert!(((e1 - e0).norm() - cs.width).abs() < 1e-9);
    }

    #[test]
    fn running_medians_shrink_their_window_at_the_ends() {
        assert_eq!(running_median(&[1.0, 9.0, 2.0, 3.0, 8.0], 3), vec![5.0, 2.0, 3.0, 3.0, 5.5]);
    }
}
