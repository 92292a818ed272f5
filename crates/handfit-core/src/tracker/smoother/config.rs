//! [`SmootherConfig`]: the smoother's settings.

/// Settings of a [`FixedLagSmoother`](super::FixedLagSmoother).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SmootherConfig {
    /// Frames in the window (≥ 1). Over the consistency test's 20 sequences of 80 frames the
    /// shape block's mean NEES (9 dimensions) was 9.22 at lag 5, 8.82 at lag 10 and 9.17 at
    /// lag 15, the smallest ±2σ coverage of an entry 0.867, 0.921 and 0.861 (without
    /// [`constrained`](Self::constrained): 10.68, 9.00, 9.51, and 9.48 at lag 20; 0.838,
    /// 0.918, 0.883, 0.879). A lag of 1 is a window of the latest frame alone, the previous
    /// one marginalised: an iterated filter whose every frame is relinearised to convergence
    /// and then predicted by the constant-velocity model.
    pub lag: usize,
    /// Gauss–Newton iterations per window at most (≥ 1).
    pub max_iterations: usize,
    /// Report the marginal mode along the scale orbit instead of the joint MAP
    /// ([`SmoothingWindow`](super::SmoothingWindow)'s `orbit_mode`): default `true`; `false` for the plain window MAP.
    pub orbit_mean: bool,
    /// The quaternion accelerations' prior relative to the scale: std `σ_q·|q₀|` (`q₀` the
    /// window's first quaternion) instead of `σ_q`. A hand's angular acceleration does not
    /// depend on its distance from the camera, and `q = √s·(unit quaternion)`, so the
    /// relative form is the physical one; with it the motion model holds no information on
    /// the unobservable scale, and the window cost is exactly invariant along the scale orbit
    /// except for the first state's prior. With the absolute form (`false`, the filter's)
    /// the accelerations' magnitude pulls the scale, by an amount that depends on the lag
    /// and on how well the process noise matches the motion. Default `true`.
    pub scale_invariant_motion: bool,
    /// Keep the tracker's constraints (joint limits, couplings, shape bounds) in every window
    /// MAP, at each frame's state, by an exterior penalty
    /// ([`SmoothingWindow::keep_constraints`](super::SmoothingWindow::keep_constraints)); the reported covariance stays the
    /// information of the data and the priors alone, so it does not shrink along a bound
    /// the MAP rests on. Default `true`. Measured on the paper's draws: the scale-free
    /// lengths' rms error 0.57–1.11 px instead of 0.68–1.51 (the filter: 0.48–1.06).
    pub constrained: bool,
    /// Report the moments of the window's Gaussian truncated by the kept constraints (the
    /// filter's kind of reported belief: [`truncate_sequential`](crate::truncation::truncate_sequential)
    /// with the tracker's skip distance) instead of the constrained MAP with the penalty-free
    /// band. Only with [`constrained`](Self::constrained). Default `false`. Measured: tighter
    /// bands (consistency NEES 9.52 against 8.82), a less accurate point estimate where the
    /// truth rides a bound (`docs/findings/consistency.md`).
    pub truncate_reported: bool,
    /// With a fixed scale ([`TrackerConfig::fixed_scale`](crate::tracker::TrackerConfig::fixed_scale)):
    /// hold it by two tight pseudo-observations at every window frame, `|q|² = s₀` and
    /// `q·q̇ = 0` (std 1e-5·s₀; the earlier form), instead of projecting. Default `false`: each
    /// frame's entries see the quaternion projected onto `|q|² = s₀`, so they carry no
    /// information along its radial direction, and the reported belief and the marginalised
    /// prior are projected as the filter's are. The pins of the window's earlier frames,
    /// under a motion model linear in q, pinned rotation directions of the latest frame
    /// (`docs/findings/honest-bands.md`).
    pub fixed_scale_pins: bool,
    /// Inflate each frame's finger entries, wherever the window linearises them (the MAP's
    /// iterations, the covariance, the marginalised frame), by their curvature over ±1σ of the
    /// filter's covariance at that frame along each finger's joint angles (the filter's
    /// [`CurvatureInflation::Fingers`](crate::tracker::CurvatureInflation::Fingers)): a
    /// segment the window's estimate sees nearly end-on otherwise gives its line angle an
    /// information of 1/(projected length)² that holds only within a fraction of a pixel.
    /// Frames pushed without the filter's covariance
    /// ([`SmoothingWindow::push`](super::SmoothingWindow::push)) get none. Default `true`.
    pub curvature_inflation: bool,
}

impl Default for SmootherConfig {
    fn default() -> Self {
        SmootherConfig {
            lag: 10,
            max_iterations: 30,
            orbit_mean: true,
            scale_invariant_motion: true,
            constrained: true,
            truncate_reported: false,
            fixed_scale_pins: false,
            curvature_inflation: true,
        }
    }
}
