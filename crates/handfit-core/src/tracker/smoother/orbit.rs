//! The scale orbit of a window: the symmetry `c ↦ g_c(θ)` and the marginal mode along it.

use nalgebra::DVector;

use super::window::SmoothingWindow;

impl SmoothingWindow {
    /// The mode of the window posterior's marginal along the scale orbit through the MAP:
    /// `c ↦ g_c(θ̂)` (q, q̇ and the q accelerations × √c, the shape × 1/c) leaves every
    /// observation's cost unchanged, so along the orbit only the priors change, and in
    /// coordinates (c, a slice across the orbit) the posterior density carries the volume
    /// factor `|det G_c| / c`: `c^(4 − n_shape − 1)` from the first state (its 8 q and q̇
    /// entries × √c, the shape × 1/c, and dc/c), times `c^(2·(len − 1))` from the 4(len − 1)
    /// q accelerations × √c when their prior is absolute; a relative prior's normaliser
    /// `(σ_q|q₀|)^−1` per entry cancels that part, and its cost is constant along the orbit.
    /// The joint MAP ignores the factor; the marginal mode is
    /// `argmax −½ C_prior(g_c θ̂) + power · ln c`, found by golden-section search on [0.5, 2].
    /// Measured (absolute prior, lag 10): without it all nine absolute lengths ended about
    /// +0.45σ high on average over the consistency test's sequences, with it +0.06…+0.17σ.
    pub(super) fn orbit_mode(&self) -> f64 {
        let l = self.model.layout();
        // q and q̇ of the first state (8 entries) × √c, the shape × 1/c, dc/c; the
        // accelerations' 4 per frame × √c unless their prior is relative, whose normaliser
        // then cancels them.
        let accelerations =
            if self.config.scale_invariant_motion { 0.0 } else { 2.0 * self.frames.len().saturating_sub(1) as f64 };
        let power = 4.0 + accelerations - l.shape_dim() as f64 - 1.0;
        let f = |c: f64| -0.5 * self.prior_cost(&self.orbit(&self.theta, c)) + power * c.ln();
        let (mut lo, mut hi) = (0.5f64, 2.0f64);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut a, mut b) = (hi - g * (hi - lo), lo + g * (hi - lo));
        let (mut fa, mut fb) = (f(a), f(b));
        for _ in 0..80 {
            if fa > fb {
                hi = b;
                b = a;
                fb = fa;
                a = hi - g * (hi - lo);
                fa = f(a);
            } else {
                lo = a;
                a = b;
                fa = fb;
                b = lo + g * (hi - lo);
                fb = f(b);
            }
        }
        0.5 * (lo + hi)
    }

    /// The scale symmetry's action on window variables: q, q̇ and the q accelerations × √c,
    /// the shape × 1/c.
    pub(super) fn orbit(&self, theta: &DVector<f64>, c: f64) -> DVector<f64> {
        let l = self.model.layout();
        let (d, m) = (l.dim(), l.pose_dim());
        let mut t = theta.clone();
        let k = c.sqrt();
        for i in l.quaternion() {
            t[i] *= k;
            t[m + i] *= k;
            let mut j = d + i;
            while j < t.len() {
                t[j] *= k;
                j += m;
            }
        }
        for i in l.shape() {
            t[i] /= c;
        }
        t
    }
}
