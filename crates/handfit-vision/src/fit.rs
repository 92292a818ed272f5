//! Total-least-squares line fits and the (α, ρ) line convention of DESIGN §4.

use nalgebra::{Point2, Vector2};

/// A directed image line in DESIGN §4's parametrisation: `alpha = atan2(z_v, z_u)` of its
/// direction z (radians, in (−π, π]) and `rho = (z_v p_u − z_u p_v) / |z|` for any point
/// p on it (px). Reversing the direction adds π to `alpha` and negates `rho`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LineParams {
    /// Direction angle, rad, in (−π, π].
    pub alpha: f64,
    /// Signed offset, px.
    pub rho: f64,
}

impl LineParams {
    /// The line through `p` with direction `z` (need not be unit; must not be zero).
    pub fn through(p: Point2<f64>, z: Vector2<f64>) -> Self {
        let norm = z.norm();
        // atan2 returns −π for (−1, −0.0); the convention's range is (−π, π].
        Self { alpha: wrap_angle(z.y.atan2(z.x)), rho: (z.y * p.x - z.x * p.y) / norm }
    }

    /// Unit direction (cos α, sin α).
    pub fn direction(&self) -> Vector2<f64> {
        Vector2::new(self.alpha.cos(), self.alpha.sin())
    }

    /// Signed distance of `p` from the line, px: positive on the side of (sin α, −cos α),
    /// i.e. to the left of the direction as seen on screen (v down).
    pub fn signed_distance(&self, p: Point2<f64>) -> f64 {
        self.alpha.sin() * p.x - self.alpha.cos() * p.y - self.rho
    }
}

/// Wraps an angle to (−π, π].
///
/// Not yet [`handfit_core::observation::wrap_angle`], which returns an angle already in
/// (−π, π) exactly where this one rounds a negative one through +2π: measured on
/// 2026-12-24, the vision crate on core's loses seed 13 of
/// `vision_e2e::lost_tracks_are_recovered` (131 px, no restart), and core on this one
/// breaks the bench's mirror invariance (`bench_with_the_truth_mirrored_gives_the_same_worst_error`).
/// Over many runs the vision crate on core's also tracked worse by default: `handfit bench
/// fixtures/foreign --starts 0,10,20`, two-finger median 6.98 → 10.63 px (12 → 15 of 30
/// beyond 10 px); 64 own-renderer sequences, 4.35 → 5.01 px two-finger, 7.41 → 8.43 px
/// five-finger. One wrapping waits for a measurement of how far rounding alone moves those
/// medians.
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut w = a.rem_euclid(two_pi);
    if w > std::f64::consts::PI {
        w -= two_pi;
    }
    w
}

/// A total-least-squares line fit with its uncertainty.
///
/// `alpha`, `rho` follow [`LineParams`]. The uncertainties treat the points' residuals
/// perpendicular to the line as independent with the residual variance
/// `s² = max(Σr² / (n − 2), floor²)`:
/// `sigma_alpha² = s² / Σt²` (t: along-line coordinates about the centroid),
/// `sigma_rho² = s² / n + (ẑ·c)² sigma_alpha²` and `cov_alpha_rho = (ẑ·c) sigma_alpha²`
/// (c: centroid, ẑ: unit direction), since ρ is taken through the centroid.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LineFit {
    /// Direction angle, rad, in (−π, π].
    pub alpha: f64,
    /// Signed offset, px.
    pub rho: f64,
    /// Standard deviation of `alpha`, rad.
    pub sigma_alpha: f64,
    /// Standard deviation of `rho`, px.
    pub sigma_rho: f64,
    /// Covariance of `alpha` and `rho`, rad·px.
    pub cov_alpha_rho: f64,
    /// Root-mean-square perpendicular residual, px (before any floor).
    pub rms: f64,
    /// Number of points fitted.
    pub n: usize,
    /// Centroid of the points (a point on the line), px.
    pub centroid: Point2<f64>,
    /// Root-mean-square spread of the points along the line about the centroid, px.
    pub spread: f64,
}

impl LineFit {
    /// The line as (α, ρ).
    pub fn params(&self) -> LineParams {
        LineParams { alpha: self.alpha, rho: self.rho }
    }

    /// Unit direction (cos α, sin α).
    pub fn direction(&self) -> Vector2<f64> {
        Vector2::new(self.alpha.cos(), self.alpha.sin())
    }

    /// The same line directed the other way (α + π, −ρ; covariance sign flips).
    pub fn reversed(&self) -> Self {
        Self {
            alpha: wrap_angle(self.alpha + std::f64::consts::PI),
            rho: -self.rho,
            cov_alpha_rho: -self.cov_alpha_rho,
            ..*self
        }
    }

    /// The line directed so that its direction has a non-negative dot product with `toward`.
    pub fn oriented(self, toward: Vector2<f64>) -> Self {
        if self.direction().dot(&toward) < 0.0 {
            self.reversed()
        } else {
            self
        }
    }

    /// The foot of the perpendicular from `p` onto the line.
    pub fn project(&self, p: Point2<f64>) -> Point2<f64> {
        let d = self.direction();
        self.centroid + d * (p - self.centroid).dot(&d)
    }

    /// Coordinate of `p` along the line's direction, measured from the centroid, px.
    pub fn along(&self, p: Point2<f64>) -> f64 {
        (p - self.centroid).dot(&self.direction())
    }
}

/// Total-least-squares (orthogonal) line through `points`: the major eigenvector of their
/// 2×2 scatter matrix. The direction is oriented from the first point toward the last
/// (re-orient with [`LineFit::oriented`]). `sigma_floor` (px, ≥ 0) bounds the residual
/// standard deviation from below in the uncertainties (pixel quantisation makes even a
/// perfect edge scatter by about 1/√12 px).
///
/// Returns `None` for fewer than three points, non-finite points, or points that do not
/// spread along any direction.
pub fn fit_line(points: &[Point2<f64>], sigma_floor: f64) -> Option<LineFit> {
    let n = points.len();
    if n < 3 || points.iter().any(|p| !p.x.is_finite() || !p.y.is_finite()) {
        return None;
    }
    let nf = n as f64;
    let centroid = Point2::from(points.iter().fold(Vector2::zeros(), |acc, p| acc + p.coords) / nf);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let d = p - centroid;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    let half_diff = 0.5 * (sxx - syy);
    let root = half_diff.hypot(sxy);
    let mean = 0.5 * (sxx + syy);
    let (lambda_max, lambda_min) = (mean + root, (mean - root).max(0.0));
    if lambda_max.is_nan() || lambda_max <= 1e-12 {
        return None;
    }
    // Major-axis angle of the scatter matrix [[sxx, sxy], [sxy, syy]].
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let mut dir = Vector2::new(theta.cos(), theta.sin());
    if dir.dot(&(points[n - 1] - points[0])) < 0.0 {
        dir = -dir;
    }
    let s2 = (lambda_min / (nf - 2.0)).max(sigma_floor * sigma_floor);
    let var_alpha = s2 / lambda_max;
    let along_c = dir.dot(&centroid.coords);
    let line = LineParams::through(centroid, dir);
    Some(LineFit {
        alpha: line.alpha,
        rho: line.rho,
        sigma_alpha: var_alpha.sqrt(),
        sigma_rho: (s2 / nf + along_c * along_c * var_alpha).sqrt(),
        cov_alpha_rho: along_c * var_alpha,
        rms: (lambda_min / nf).sqrt(),
        n,
        centroid,
        spread: (lambda_max / nf).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use std::f64::consts::PI;

    #[test]
    fn alpha_rho_follow_design_section_4() {
        // Direction +u through (0, 5): α = 0, ρ = (0·0 − 1·5)/1 = −5.
        let l = LineParams::through(Point2::new(0.0, 5.0), Vector2::new(2.0, 0.0));
        assert_relative_eq!(l.alpha, 0.0);
        assert_relative_eq!(l.rho, -5.0);
        // Direction +v (down) through (3, 0): α = π/2, ρ = 3.
        let l = LineParams::through(Point2::new(3.0, 7.0), Vector2::new(0.0, 1.0));
        assert_relative_eq!(l.alpha, PI / 2.0);
        assert_relative_eq!(l.rho, 3.0);
        assert_relative_eq!(l.signed_distance(Point2::new(4.0, 0.0)), 1.0);
        // The direction (−1, −0) is α = π, not −π.
        assert_relative_eq!(LineParams::through(Point2::new(0.0, 2.0), Vector2::new(-1.0, -0.0)).alpha, PI);
    }

    #[test]
    fn wrap_angle_range() {
        assert_relative_eq!(wrap_angle(PI), PI);
        assert_relative_eq!(wrap_angle(-PI), PI);
        assert_relative_eq!(wrap_angle(3.0 * PI / 2.0), -PI / 2.0);
        assert_relative_eq!(wrap_angle(0.25), 0.25);
    }

    #[test]
    fn exact_points_give_the_line_and_floor_limited_sigma() {
        let a = 0.3f64;
        let z = Vector2::new(a.cos(), a.sin());
        let p0 = Point2::new(10.0, 20.0);
        let pts: Vec<_> = (0..21).map(|k| p0 + z * f64::from(k)).collect();
        let fit = fit_line(&pts, 0.0).expect("fit");
        assert_relative_eq!(fit.alpha, a, epsilon = 1e-12);
        assert_relative_eq!(fit.rho, LineParams::through(p0, z).rho, epsilon = 1e-9);
        assert!(fit.rms < 1e-9 && fit.sigma_alpha < 1e-6);
        let floored = fit_line(&pts, 0.5).expect("fit");
        // Σt² = Σ(k − 10)² = 770 for k = 0..20.
        assert_relative_eq!(floored.sigma_alpha, 0.5 / 770f64.sqrt(), epsilon = 1e-9);
        assert_relative_eq!(fit.reversed().alpha, wrap_angle(a + PI), epsilon = 1e-12);
        assert_relative_eq!(fit.oriented(-z).rho, -fit.rho, epsilon = 1e-12);
    }

    #[test]
    fn sigma_alpha_matches_the_scatter_of_noisy_fits() {
        // Alternating ±e offsets: residual variance e²·n/(n−2), Σt² known.
        let e = 0.4;
        let pts: Vec<_> = (0..40).map(|k| Point2::new(f64::from(k), if k % 2 == 0 { e } else { -e })).collect();
        let fit = fit_line(&pts, 0.0).expect("fit");
        assert!(fit.alpha.abs() < 0.01);
        assert_relative_eq!(fit.rms, e, epsilon = 1e-3);
        let st2: f64 = (0..40).map(|k| (f64::from(k) - 19.5).powi(2)).sum();
        assert_relative_eq!(fit.sigma_alpha, (fit.rms * fit.rms * 40.0 / 38.0 / st2).sqrt(), epsilon = 1e-3);
    }

    #[test]
    fn degenerate_inputs_are_none() {
        assert!(fit_line(&[Point2::new(0.0, 0.0), Point2::new(1.0, 1.0)], 0.0).is_none());
        assert!(fit_line(&[Point2::new(1.0, 1.0); 5], 0.0).is_none());
        assert!(fit_line(&[Point2::new(0.0, 0.0), Point2::new(f64::NAN, 1.0), Point2::new(2.0, 2.0)], 0.0).is_none());
    }
}
