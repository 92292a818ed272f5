//! The window's cost and its Gauss–Newton solve: priors, robust observation terms,
//! normal equations, the Laplace covariance and the marginalisation of the first frame.

use nalgebra::{DMatrix, DVector};

use super::factors::{add_entries, add_fixed_scale, add_limits, chain_projection, project_quaternion, state_columns};
use super::window::SmoothingWindow;
use crate::error::{CoreError, Result};
use crate::tracker::fixed_scale::enforce_fixed_scale;

impl SmoothingWindow {
    /// The priors' part of the window cost (the first state's prior and the accelerations').
    pub(super) fn prior_cost(&self, theta: &DVector<f64>) -> f64 {
        let (d, m) = self.dims();
        let mut cost = self.first_state_cost(theta);
        for j in 0..self.frames.len().saturating_sub(1) {
            for i in 0..m {
                cost += self.acceleration_term(theta.as_slice(), d + m * j + i, i, None);
            }
        }
        cost
    }

    /// The first state's prior part of the window cost.
    pub(super) fn first_state_cost(&self, theta: &DVector<f64>) -> f64 {
        let d = self.model.layout().dim();
        let dx = &self.prior_mean - theta.rows(0, d);
        dx.dot(&(&self.prior_info * &dx))
    }

    /// The prior term of the acceleration `theta[c]` of pose coordinate `i`: its cost
    /// (squared normalised value) and, with `normal`, its Gauss–Newton rows. With
    /// [`SmootherConfig::scale_invariant_motion`] a quaternion acceleration is normalised by
    /// `σ_q·|q₀|`, `q₀` the first state's quaternion (`theta[..]`'s), so its residual
    /// `r = a/(σ_q|q₀|)` also has the derivatives `−r q₀ₚ/|q₀|²` on q₀, and is unchanged
    /// along the scale orbit (a and q₀ both × √c).
    pub(super) fn acceleration_term(
        &self,
        theta: &[f64],
        c: usize,
        i: usize,
        normal: Option<(&mut DMatrix<f64>, &mut DVector<f64>)>,
    ) -> f64 {
        let quaternion = self.model.layout().quaternion();
        if !(self.config.scale_invariant_motion && quaternion.contains(&i)) {
            let w = 1.0 / self.accel_std[i];
            let r = theta[c] * w;
            if let Some((a, g)) = normal {
                a[(c, c)] += w * w;
                g[c] -= r * w;
            }
            return r * r;
        }
        // A first quaternion of (numerically) zero length is no scale at all: the cost is
        // huge there, so the line search turns away from it.
        let s0 = quaternion.clone().map(|p| theta[p] * theta[p]).sum::<f64>().max(1e-12);
        let w = 1.0 / (self.accel_std[i] * s0.sqrt());
        let r = theta[c] * w;
        if let Some((a, g)) = normal {
            a[(c, c)] += w * w;
            g[c] -= w * r;
            for p in quaternion.clone() {
                let jp = -r * theta[p] / s0;
                a[(c, p)] += w * jp;
                a[(p, c)] += w * jp;
                g[p] -= jp * r;
                for p2 in quaternion.clone() {
                    a[(p, p2)] += jp * (-r * theta[p2] / s0);
                }
            }
        }
        r * r
    }

    /// The window's cost at `theta`, and with `normal = Some((a, g))` also its Gauss–Newton
    /// normal equations `a δ = g`.
    pub(super) fn evaluate(
        &mut self,
        theta: &DVector<f64>,
        mut normal: Option<(&mut DMatrix<f64>, &mut DVector<f64>)>,
    ) -> f64 {
        let (d, m) = self.dims();
        let len = self.frames.len();
        let noise = self.obs_noise;
        let huber_k = self.robust_threshold;
        let mut cost = 0.0;
        // Prior on the first state.
        let dx = &self.prior_mean - theta.rows(0, d);
        let info_dx = &self.prior_info * &dx;
        cost += dx.dot(&info_dx);
        if let Some((a, g)) = normal.as_mut() {
            a.fill(0.0);
            g.fill(0.0);
            a.view_mut((0, 0), (d, d)).copy_from(&self.prior_info);
            g.rows_mut(0, d).copy_from(&info_dx);
        }
        // Accelerations.
        for j in 0..len.saturating_sub(1) {
            for i in 0..m {
                let rows = normal.as_mut().map(|(a, g)| (&mut **a, &mut **g));
                cost += self.acceleration_term(theta.as_slice(), d + m * j + i, i, rows);
            }
        }
        // Observations: per frame, the entries' information in state space (each entry touches
        // at most 15 states), then mapped once onto the window variables through the frame's
        // ∂x_k/∂θ (a pose entry reaches the first state, its velocity and the earlier
        // accelerations): far fewer products than expanding every entry's row.
        let mut entries = std::mem::take(&mut self.entries);
        let mut hk = std::mem::replace(&mut self.hk, DMatrix::zeros(0, 0));
        let mut gk = std::mem::replace(&mut self.gk, DVector::zeros(0));
        let mut used = std::mem::take(&mut self.used);
        if hk.nrows() != d {
            hk = DMatrix::zeros(d, d);
            gk = DVector::zeros(d);
        }
        let l = self.model.layout();
        for k in 0..len {
            let mut x = self.state(theta, k);
            used.clear();
            if self.penalize {
                let info = normal.is_some().then_some((&mut hk, &mut gk, &mut used));
                cost += add_limits(&self.limits, &x, info);
            }
            let projection = match self.fixed_scale {
                Some(s0) if self.config.fixed_scale_pins => {
                    let info = normal.is_some().then_some((&mut hk, &mut gk, &mut used));
                    cost += add_fixed_scale(&l, &x, s0, info);
                    None
                }
                Some(s0) => project_quaternion(&l, &mut x, s0),
                None => None,
            };
            if self.frames[k].linearise(&self.model, x.as_slice(), &mut entries) {
                if self.config.curvature_inflation {
                    self.frames[k].inflate(&self.model, &noise, &x, &mut entries);
                }
                let info = normal.is_some().then_some((&mut hk, &mut gk, &mut used));
                cost += add_entries(&entries, &noise, huber_k, info);
            }
            if let (Some(j), true) = (projection, normal.is_some()) {
                chain_projection((&mut hk, &mut gk, &mut used), l.quaternion().start, &j);
            }
            let Some((a, g)) = normal.as_mut() else { continue };
            for &p in &used {
                for (cp, ap) in state_columns(p, k, d, m) {
                    g[cp] += ap * gk[p];
                    for &q in &used {
                        let h = hk[(p, q)];
                        if h == 0.0 {
                            continue;
                        }
                        for (cq, aq) in state_columns(q, k, d, m) {
                            a[(cp, cq)] += ap * aq * h;
                        }
                    }
                }
            }
            for &p in &used {
                gk[p] = 0.0;
                for &q in &used {
                    hk[(p, q)] = 0.0;
                }
            }
        }
        self.entries = entries;
        self.hk = hk;
        self.gk = gk;
        self.used = used;
        cost
    }

    /// Gauss–Newton over the window from the filter's trajectory.
    pub(super) fn solve(&mut self) -> Result<()> {
        self.penalize = !self.limits.is_empty();
        let out = self.solve_inner();
        self.penalize = false;
        out?;
        if !self.limits.is_empty() {
            // The covariance from the information of the data and priors alone.
            let theta = self.theta.clone();
            let mut a = DMatrix::zeros(theta.len(), theta.len());
            let mut g = DVector::zeros(theta.len());
            self.evaluate(&theta, Some((&mut a, &mut g)));
            self.information = a;
        }
        Ok(())
    }

    pub(super) fn solve_inner(&mut self) -> Result<()> {
        let mut theta = self.start_from_filter();
        let n = theta.len();
        let mut a = DMatrix::zeros(n, n);
        let mut g = DVector::zeros(n);
        let mut cost = self.evaluate(&theta, Some((&mut a, &mut g)));
        let mut used = 0;
        for it in 0..self.config.max_iterations {
            used = it + 1;
            let Some(ch) = Factor::new(&a) else {
                return Err(numerical("the window's Gauss–Newton system is not positive definite"));
            };
            let delta = ch.solve(&g);
            let mut step = 1.0;
            let mut accepted = None;
            for _ in 0..20 {
                let trial = &theta + &delta * step;
                let c = self.evaluate(&trial, None);
                if c <= cost {
                    accepted = Some((trial, c));
                    break;
                }
                step *= 0.5;
            }
            let Some((trial, c)) = accepted else { break };
            let progress = cost - c > 1e-9 * cost.max(1.0);
            theta = trial;
            cost = self.evaluate(&theta, Some((&mut a, &mut g)));
            if !progress {
                break;
            }
        }
        self.theta = theta;
        self.information = a;
        self.iterations = used;
        self.cost = cost;
        Ok(())
    }

    /// Laplace covariance of the state at local frame `k` of the latest window.
    pub(super) fn marginal_cov(&mut self, k: usize) -> Result<DMatrix<f64>> {
        let n = self.theta.len();
        let ch = Factor::new(&self.information)
            .ok_or_else(|| numerical("the window's information is not positive definite"))?;
        let map = self.state_map(k, n);
        let x = ch.solve(&map.transpose());
        let cov = &map * x;
        Ok((&cov + cov.transpose()) * 0.5)
    }

    /// Marginalises the window's first frame onto the next frame's state.
    pub(super) fn marginalise_first(&mut self) -> Result<()> {
        let (d, m) = self.dims();
        let n = d + m;
        // The first state and the acceleration out of it. A one-frame window (lag 1) has no
        // such acceleration among its variables: its factor is then the acceleration's prior
        // alone, whose mode is zero, and the marginalisation is the filter's prediction from
        // the window's (iterated) belief.
        let mut theta0 = DVector::<f64>::zeros(n);
        let held = self.theta.len().min(n);
        theta0.rows_mut(0, held).copy_from(&self.theta.rows(0, held));
        let x0 = theta0.rows(0, d).into_owned();
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut g = DVector::<f64>::zeros(n);
        let info_dx = &self.prior_info * (&self.prior_mean - &x0);
        a.view_mut((0, 0), (d, d)).copy_from(&self.prior_info);
        g.rows_mut(0, d).copy_from(&info_dx);
        for i in 0..m {
            self.acceleration_term(theta0.as_slice(), d + i, i, Some((&mut a, &mut g)));
        }
        let mut entries = std::mem::take(&mut self.entries);
        let (mut hk, mut gk) = (DMatrix::zeros(d, d), DVector::zeros(d));
        let mut used = Vec::new();
        // The fixed scale's pseudo-observations stay out of the marginalised factor: linearised
        // here they would pin q along this frame's radial direction for good, and as q turns
        // that stale pin becomes a pinned rotation (the trap the filter's fixed-scale
        // projection avoids). Every frame in the window holds the scale itself: pinned, or
        // its entries projected (then the new prior is projected below, as the filter's).
        let l = self.model.layout();
        let mut xl = x0.clone();
        let projection = match self.fixed_scale {
            Some(s0) if !self.config.fixed_scale_pins => project_quaternion(&l, &mut xl, s0),
            _ => None,
        };
        if self.frames[0].linearise(&self.model, xl.as_slice(), &mut entries) {
            if self.config.curvature_inflation {
                self.frames[0].inflate(&self.model, &self.obs_noise, &xl, &mut entries);
            }
            add_entries(&entries, &self.obs_noise, self.robust_threshold, Some((&mut hk, &mut gk, &mut used)));
        }
        if let Some(j) = projection {
            chain_projection((&mut hk, &mut gk, &mut used), l.quaternion().start, &j);
        }
        let mut top = a.view_mut((0, 0), (d, d));
        top += &hk;
        let mut top_g = g.rows_mut(0, d);
        top_g += &gk;
        self.entries = entries;
        let ch =
            a.cholesky().ok_or_else(|| numerical("the marginalised frame's information is not positive definite"))?;
        let mean0 = &theta0 + ch.solve(&g);
        let cov0 = ch.inverse();
        // x_{start+1} = B (x_start, a_start): the constant-velocity step with the acceleration.
        let mut b = DMatrix::<f64>::zeros(d, n);
        for i in 0..d {
            b[(i, i)] = 1.0;
        }
        for i in 0..m {
            b[(i, m + i)] = 1.0;
            b[(i, d + i)] = 0.5;
            b[(m + i, d + i)] = 1.0;
        }
        let cov = &b * cov0 * b.transpose();
        let mut cov = (&cov + cov.transpose()) * 0.5;
        for i in self.model.layout().shape() {
            cov[(i, i)] += self.shape_var;
        }
        let mut new_mean = &b * mean0;
        if let (Some(s0), false) = (self.fixed_scale, self.config.fixed_scale_pins) {
            enforce_fixed_scale(&mut new_mean, &mut cov, &l, s0);
        }
        self.prior_info = information(cov, "marginalised prior")?;
        self.prior_mean = new_mean;
        self.frames.pop_front();
        Ok(())
    }
}

/// The Cholesky factor of a Gauss–Newton matrix after Jacobi scaling (`D A D` with
/// `D = diag(A)^(-1/2)`): a window's variables span px, rad and rad per frame², and an
/// entry of a segment seen nearly end-on has derivatives of 1/length, so the unscaled matrix
/// can be too ill-conditioned for a factorisation that the scaled one survives.
pub(super) struct Factor {
    ch: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    d: DVector<f64>,
}

impl Factor {
    fn new(a: &DMatrix<f64>) -> Option<Self> {
        let n = a.nrows();
        let d = DVector::from_iterator(n, (0..n).map(|i| a[(i, i)]));
        if !d.iter().all(|v| v.is_finite() && *v > 0.0) {
            return None;
        }
        let d = d.map(|v| 1.0 / v.sqrt());
        let scaled = DMatrix::from_fn(n, n, |i, j| d[i] * a[(i, j)] * d[j]);
        scaled.cholesky().map(|ch| Factor { ch, d })
    }

    /// `A⁻¹ b` for each column of `b`.
    fn solve<C: nalgebra::Dim, S: nalgebra::Storage<f64, nalgebra::Dyn, C>>(
        &self,
        b: &nalgebra::Matrix<f64, nalgebra::Dyn, C, S>,
    ) -> nalgebra::OMatrix<f64, nalgebra::Dyn, C>
    where
        nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<nalgebra::Dyn, C>,
    {
        let mut x = b.clone_owned();
        for mut col in x.column_iter_mut() {
            col.component_mul_assign(&self.d);
        }
        let mut x = self.ch.solve(&x);
        for mut col in x.column_iter_mut() {
            col.component_mul_assign(&self.d);
        }
        x
    }
}

/// `cov⁻¹`, symmetric.
pub(super) fn information(cov: DMatrix<f64>, what: &str) -> Result<DMatrix<f64>> {
    let ch = cov.cholesky().ok_or_else(|| CoreError::NotPositiveDefinite {
        what: what.into(),
        reason: "Cholesky factorisation failed".into(),
    })?;
    let info = ch.inverse();
    Ok((&info + info.transpose()) * 0.5)
}

pub(super) fn numerical(reason: &str) -> CoreError {
    CoreError::Numerical { stage: "smoother".into(), reason: reason.into() }
}
