//! Integer-pixel polygon helpers: convex hull (as indices), convexity defects, areas.
//!
//! Contours are sequences of [`Pixel`]s whose polygon runs through the pixel centres.
//! Everything here is exact integer arithmetic except the defect depth.

use nalgebra::{Point2, Vector2};

/// A pixel: column `i`, row `j`; it covers [i, i+1) × [j, j+1) (DESIGN §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
pub struct Pixel {
    /// Column (u direction).
    pub i: i32,
    /// Row (v direction).
    pub j: i32,
}

impl Pixel {
    /// Pixel (i, j).
    pub const fn new(i: i32, j: i32) -> Self {
        Self { i, j }
    }

    /// Its centre (i + 0.5, j + 0.5) in continuous image coordinates.
    pub fn centre(self) -> Point2<f64> {
        Point2::new(f64::from(self.i) + 0.5, f64::from(self.j) + 0.5)
    }

    /// The pixel holding the continuous point `p` (⌊u⌋, ⌊v⌋), saturating at `i32` limits.
    pub fn containing(p: Point2<f64>) -> Self {
        Self { i: p.x.floor() as i32, j: p.y.floor() as i32 }
    }
}

/// 2-D cross product `a × b = a_u b_v − a_v b_u` (positive when b is clockwise from a
/// on screen, v pointing down).
#[inline]
pub fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// `v` turned by +90° in (u, v) coordinates: (−v_v, v_u) (clockwise on screen).
#[inline]
pub fn perp(v: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-v.y, v.x)
}

#[inline]
fn cross_i(o: Pixel, a: Pixel, b: Pixel) -> i64 {
    let (ax, ay) = (i64::from(a.i - o.i), i64::from(a.j - o.j));
    let (bx, by) = (i64::from(b.i - o.i), i64::from(b.j - o.j));
    ax * by - ay * bx
}

/// Twice the signed area of the closed polygon through `points` (shoelace in (u, v)).
/// Positive means clockwise on screen (v down); pixel centres and corners give the same value.
pub fn signed_area2(points: &[Pixel]) -> i64 {
    let n = points.len();
    (0..n)
        .map(|k| {
            let (a, b) = (points[k], points[(k + 1) % n]);
            i64::from(a.i) * i64::from(b.j) - i64::from(b.i) * i64::from(a.j)
        })
        .sum()
}

/// Whether every pair of consecutive points, the last and the first included, are equal
/// or 8-neighbours: the polygon is a closed chain of pixels.
pub fn is_closed_chain(points: &[Pixel]) -> bool {
    let n = points.len();
    (0..n).all(|k| {
        let (a, b) = (points[k], points[(k + 1) % n]);
        (a.i - b.i).abs() <= 1 && (a.j - b.j).abs() <= 1
    })
}

/// Indices of the convex hull's vertices among `points`, in increasing index order —
/// for a contour, the order in which the contour visits them. Collinear points on hull
/// edges are not vertices; of repeated points the first index is used. O(n log n)
/// (Andrew's monotone chain). Fewer than three distinct points: all distinct ones.
pub fn convex_hull_indices(points: &[Pixel]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by_key(|&k| (points[k].i, points[k].j, k));
    order.dedup_by_key(|k| points[*k]);
    if order.len() < 3 {
        return order;
    }
    let mut hull: Vec<usize> = Vec::with_capacity(order.len() + 1);
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &usize>> =
            if pass == 0 { Box::new(order.iter()) } else { Box::new(order.iter().rev()) };
        for &k in iter {
            while hull.len() >= start + 2
                && cross_i(points[hull[hull.len() - 2]], points[hull[hull.len() - 1]], points[k]) <= 0
            {
                hull.pop();
            }
            hull.push(k);
        }
        hull.pop(); // the last point of each chain starts the other one
    }
    hull.sort_unstable();
    hull.dedup();
    hull
}

/// A concavity of a contour between two consecutive hull vertices.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ConvexityDefect {
    /// Contour index of the hull vertex where the concavity starts.
    pub start: usize,
    /// Contour index of the hull vertex where it ends (cyclically after `start`).
    pub end: usize,
    /// Contour index of the point farthest from the hull edge `start`–`end`.
    pub far: usize,
    /// Distance of `far` from the line through `start` and `end`, px.
    pub depth: f64,
}

/// The convexity defects of the closed polygon `points` with hull `hull` (increasing
/// indices, as from [`convex_hull_indices`]), like OpenCV's `convexityDefects`: for each
/// pair of cyclically consecutive hull vertices with contour points between them, the
/// deepest such point. Defects of zero depth are left out. O(n).
pub fn convexity_defects(points: &[Pixel], hull: &[usize]) -> Vec<ConvexityDefect> {
    let n = points.len();
    let mut out = Vec::new();
    if hull.len() < 2 || hull.iter().any(|&k| k >= n) {
        return out;
    }
    // Points inside the hull lie on the interior side of its edges, whose sign depends
    // on the polygon's orientation; a degenerate (zero-area) polygon uses |cross|.
    let orientation = signed_area2(points).signum();
    for (k, &start) in hull.iter().enumerate() {
        let end = hull[(k + 1) % hull.len()];
        let gap = (end + n - start) % n;
        if gap < 2 {
            continue;
        }
        let (a, b) = (points[start], points[end]);
        let chord = Vector2::new(f64::from(b.i - a.i), f64::from(b.j - a.j));
        let len = chord.norm();
        let mut best = (0i64, start);
        for step in 1..gap {
            let idx = (start + step) % n;
            let d = if len > 0.0 {
                let c = cross_i(a, b, points[idx]);
                if orientation == 0 {
                    c.abs()
                } else {
                    orientation * c
                }
            } else {
                let (dx, dy) = (i64::from(points[idx].i - a.i), i64::from(points[idx].j - a.j));
                dx * dx + dy * dy
            };
            if d > best.0 {
                best = (d, idx);
            }
        }
        if best.0 > 0 {
            let depth = if len > 0.0 { best.0 as f64 / len } else { (best.0 as f64).sqrt() };
            out.push(ConvexityDefect { start, end, far: best.1, depth });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn px(v: &[(i32, i32)]) -> Vec<Pixel> {
        v.iter().map(|&(i, j)| Pixel::new(i, j)).collect()
    }

    /// A clockwise-on-screen "U": a square with a notch cut into its top edge.
    fn notched() -> Vec<Pixel> {
        px(&[(0, 0), (2, 0), (3, 3), (4, 0), (6, 0), (6, 6), (0, 6)])
    }

    #[test]
    fn hull_of_a_notched_square_skips_the_notch() {
        let pts = notched();
        // (2, 0) and (4, 0) lie on the hull edge (0, 0)–(6, 0): not vertices.
        assert_eq!(convex_hull_indices(&pts), vec![0, 4, 5, 6]);
        assert!(signed_area2(&pts) > 0, "clockwise on screen has positive area");
    }

    #[test]
    fn hull_drops_collinear_and_repeated_points() {
        let pts = px(&[(0, 0), (1, 0), (2, 0), (2, 2), (2, 2), (1, 1), (0, 2)]);
        assert_eq!(convex_hull_indices(&pts), vec![0, 2, 3, 6]);
        assert_eq!(convex_hull_indices(&px(&[(1, 1), (1, 1)])), vec![0]);
        assert_eq!(convex_hull_indices(&px(&[(0, 0), (1, 1), (2, 2)])), vec![0, 2]);
    }

    #[test]
    fn defect_of_the_notch_is_its_tip() {
        let pts = notched();
        let hull = convex_hull_indices(&pts);
        let defects = convexity_defects(&pts, &hull);
        assert_eq!(defects.len(), 1);
        let d = defects[0];
        assert_eq!((d.start, d.end, d.far), (0, 4, 2));
        assert!((d.depth - 3.0).abs() < 1e-12);
    }

    #[test]
    fn defects_wrap_around_the_start_of_the_contour() {
        // The same notched square, started in the middle of the notch.
        let mut pts = notched();
        pts.rotate_left(2);
        let hull = convex_hull_indices(&pts);
        let defects = convexity_defects(&pts, &hull);
        assert_eq!(defects.len(), 1);
        assert_eq!(pts[defects[0].far], Pixel::new(3, 3));
        assert!((defects[0].depth - 3.0).abs() < 1e-12);
        // And traversed the other way round.
        pts.reverse();
        let defects = convexity_defects(&pts, &convex_hull_indices(&pts));
        assert_eq!(defects.len(), 1);
        assert_eq!(pts[defects[0].far], Pixel::new(3, 3));
    }

    #[test]
    fn closed_chain_and_area_of_a_pixel_ring() {
        let ring = px(&[(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (1, 2), (0, 2), (0, 1)]);
        assert!(is_closed_chain(&ring));
        assert_eq!(signed_area2(&ring), 8);
        assert!(!is_closed_chain(&px(&[(0, 0), (2, 0)])));
        let mut ccw = ring.clone();
        ccw.reverse();
        assert_eq!(signed_area2(&ccw), -8);
    }

    #[test]
    fn perp_and_cross_follow_screen_orientation() {
        let u = Vector2::new(1.0, 0.0);
        assert_eq!(perp(u), Vector2::new(0.0, 1.0));
        assert!(cross(u, perp(u)) > 0.0);
    }
}
