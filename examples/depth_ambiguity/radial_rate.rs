//! `--radial-rate`: how much of the error-state χ² (`Estimate::rotation_error_state_nees`,
//! the quaternion's velocity kept as its four entries) the velocity's radial direction
//! `(0, q/|q|)` carries, and whether the belief's band there is the fixed-scale projection's
//! placeholder.
//!
//! With the scale fixed, mean and truth both have `q·q̇ = 0`, so the error along the
//! velocity's radial unit `g = (0, u)` (u = q/|q| of the mean) is `−(u − uₜ)·q̇ₜ`, the
//! rotation's error times the rate. The belief ties it to the rest through the linearised
//! condition `q̇·δq + q·δq̇ = 0` and leaves only the projection's placeholder
//! ([`FIXED_SCALE_REL_STD`] · √s₀ in q̇) for what that condition does not explain. The
//! split of the Gaussian χ² `eᵀP⁻¹e` into g's part given the rest and the rest is
//! `(gᵀP⁻¹e)² / (gᵀP⁻¹g)` plus the χ² of the other directions; g's std given the rest is
//! `1/√(gᵀP⁻¹g)` and the truth's error there given the rest is `gᵀP⁻¹e / gᵀP⁻¹g`. The
//! quaternion's own radial direction holds its placeholder alone (the projection removes
//! its correlations), so conditioning on it changes nothing here, and the split applies to
//! the error-state χ² to first order: its `d − 1` coordinates are the state's without that
//! direction (the rotation's error taken as its log rather than as the 4-D difference).

use handfit::core::layout::StateLayout;
use handfit::core::tracker::{Estimate, FIXED_SCALE_REL_STD};
use nalgebra::DVector;

/// Per frame: g's part of the χ² given the rest, g's std given the rest and the truth's error
/// there given the rest, g's marginal std and the truth's error along g, the error-state χ².
#[derive(Clone, Copy)]
struct Frame {
    part: f64,
    cond_std: f64,
    cond_error: f64,
    std: f64,
    error: f64,
    error_state: f64,
}

/// One sequence's means over its frames (the sequences in seed order: each adds one, empty
/// ones none, which the depth-ambiguity sequences never are).
struct SequenceMeans {
    /// g's part of the χ² given the rest.
    part: f64,
    /// The error-state χ² (`d − 1` dimensions, not per dimension).
    error_state: f64,
}

/// The split's sums over the counted frames of one method.
#[derive(Default)]
pub struct RadialRate {
    /// Each sequence's means.
    sequences: Vec<SequenceMeans>,
    /// Every counted frame.
    frames: Vec<Frame>,
    /// The current sequence's frames.
    current: Vec<Frame>,
}

impl RadialRate {
    /// Adds one frame of `est` against `truth` (skipped where the covariance is not positive
    /// definite or the error-state figure fails).
    pub fn add(&mut self, l: &StateLayout, est: &Estimate, truth: &DVector<f64>) {
        let d = l.dim();
        let q = l.quaternion();
        let norm = q.clone().map(|i| est.mean[i] * est.mean[i]).sum::<f64>().sqrt();
        let (Some(chol), Ok(error_state)) = (est.cov.clone().cholesky(), est.rotation_error_state_nees(truth)) else {
            return;
        };
        let mut g = DVector::<f64>::zeros(d);
        for i in q {
            g[l.vel(i)] = est.mean[i] / norm;
        }
        let e = &est.mean - truth;
        let pg = chol.solve(&g);
        let (a, b) = (pg.dot(&e), pg.dot(&g));
        self.current.push(Frame {
            part: a * a / b,
            cond_std: 1.0 / b.sqrt(),
            cond_error: a / b,
            std: g.dot(&(&est.cov * &g)).sqrt(),
            error: g.dot(&e),
            error_state,
        });
    }

    /// Closes the current sequence.
    pub fn end_sequence(&mut self) {
        if self.current.is_empty() {
            return;
        }
        let n = self.current.len() as f64;
        let part = self.current.iter().map(|f| f.part).sum::<f64>() / n;
        let error_state = self.current.iter().map(|f| f.error_state).sum::<f64>() / n;
        self.sequences.push(SequenceMeans { part, error_state });
        self.frames.append(&mut self.current);
    }

    /// Prints the split (`s0` the fixed scale).
    pub fn print(&self, s0: f64) {
        let upper_median = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            if v.is_empty() {
                f64::NAN
            } else {
                v[v.len() / 2]
            }
        };
        let rms = |f: fn(&Frame) -> f64| {
            (self.frames.iter().map(|x| f(x).powi(2)).sum::<f64>() / self.frames.len().max(1) as f64).sqrt()
        };
        println!("  the velocity's radial direction (0, q/|q|), per frame (each sequence's mean, the median over sequences):");
        let parts: Vec<f64> = self.sequences.iter().map(|s| s.part).collect();
        println!(
            "    its part of the error-state chi2 given the rest: median {:.2} (range {:.2} to {:.2}); the error-state \
             chi2: median {:.2}; without the direction (the rest): median {:.2}",
            upper_median(parts.clone()),
            parts.iter().copied().fold(f64::INFINITY, f64::min),
            parts.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            upper_median(self.sequences.iter().map(|s| s.error_state).collect()),
            upper_median(self.sequences.iter().map(|s| s.error_state - s.part).collect())
        );
        let each: Vec<String> = self
            .sequences
            .iter()
            .enumerate()
            .map(|(seed, s)| format!("{seed}: {:.2}/{:.2}", s.part, s.error_state))
            .collect();
        println!("    per sequence (seed: its part / the error-state chi2): {}", each.join(", "));
        println!(
            "    std given the rest: median {:.3e} (the placeholder FIXED_SCALE_REL_STD * sqrt(s0) = {:.3e}); \
             the truth's error there given the rest: RMS {:.3e}",
            upper_median(self.frames.iter().map(|f| f.cond_std).collect()),
            FIXED_SCALE_REL_STD * s0.sqrt(),
            rms(|f| f.cond_error)
        );
        println!(
            "    marginal std: median {:.3e}; the truth's error along it: RMS {:.3e} ({} frames)",
            upper_median(self.frames.iter().map(|f| f.std).collect()),
            rms(|f| f.error),
            self.frames.len()
        );
    }
}
