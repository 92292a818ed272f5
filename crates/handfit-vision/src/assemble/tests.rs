use super::*;
use crate::fit::fit_line;
use nalgebra::Point2;

#[test]
fn line_covariance_keeps_the_offset_at_the_segment() {
    // A segment far from the image origin: α's error moves ρ by the lever arm, so the
    // reported ρ std is large, while the decorrelated offset ρ − kα (what the tracker
    // uses when the covariance is kept) is known to the chords' own scatter.
    let pts: Vec<Point2<f64>> =
        (0..40).map(|i| Point2::new(200.0 + i as f64 * 0.5, 150.0 + 0.2 * ((i * 7) % 5) as f64 - 0.4)).collect();
    let fit = fit_line(&pts, 0.0).unwrap();
    let off = line_obs(&fit, &AssembleConfig::default(), 0.0);
    assert!(off.cov_alpha_rho.is_none());
    let cfg = AssembleConfig { line_covariance: true, ..AssembleConfig::default() };
    let on = line_obs(&fit, &cfg, 0.0);
    let (sa, sr, c) = (on.std_alpha.unwrap(), on.std_rho.unwrap(), on.cov_alpha_rho.unwrap());
    assert_eq!((sa, sr), (off.std_alpha.unwrap(), off.std_rho.unwrap()));
    let mut obs = handfit_core::observation::Observation::empty();
    obs.palm_lines[0] = Some(on);
    obs.validate(2).unwrap();
    let decorrelated = (sr * sr - c * c / (sa * sa)).sqrt();
    assert!(decorrelated < 0.5 * sr, "decorrelated {decorrelated} vs σ_ρ {sr}");
    assert!(decorrelated >= cfg.offset_floor_px * (1.0 - 1e-9), "{decorrelated}");
}
