//! The search space of the rough stage: the prediction's principal directions, the prior
//! penalty, candidate generation and the compass-search refinement.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use handfit_core::layout::StateLayout;

/// Eigenvalues below this fraction of the largest are treated as zero (directions the
/// prediction holds fixed, such as the scale in fixed-scale tracking).
const EIGEN_FLOOR: f64 = 1e-10;

/// Searched entries held on the stack by [`Basis::distance2`] (more fall back to a slower
/// path).
const MAX_SEARCHED: usize = 64;

/// Directions [`Basis::distance2`] projects on at a time (a multiple of 2, the SIMD width of
/// baseline x86-64; at most [`MAX_SEARCHED`], of which it is a divisor).
const BLOCK: usize = 8;

/// The prediction restricted to the searched entries, in principal axes.
#[derive(Debug, Clone)]
pub(crate) struct Basis {
    /// Full-state indices searched.
    pub indices: Vec<usize>,
    /// Prediction mean (full state).
    pub mean: DVector<f64>,
    /// Principal directions, largest variance first: `directions[(k, r)]` is entry r (of
    /// `indices`) of direction k, so that an entry's components along every direction
    /// lie together (what [`Basis::distance2`] walks); zero rows after the `sigmas.len()`
    /// directions pad them to a multiple of [`BLOCK`].
    pub directions: DMatrix<f64>,
    /// Their standard deviations.
    pub sigmas: Vec<f64>,
}

impl Basis {
    /// The principal axes of `cov` over the pose entries (and the shape entries when
    /// `with_shape`).
    pub fn new(layout: &StateLayout, mean: &DVector<f64>, cov: &DMatrix<f64>, with_shape: bool) -> Self {
        let mut indices: Vec<usize> = layout.pose().collect();
        if with_shape {
            indices.extend(layout.shape());
        }
        let n = indices.len();
        let sub = DMatrix::from_fn(n, n, |a, b| 0.5 * (cov[(indices[a], indices[b])] + cov[(indices[b], indices[a])]));
        let eig = SymmetricEigen::new(sub);
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let top = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
        let keep: Vec<usize> = order
            .into_iter()
            .filter(|&k| eig.eigenvalues[k].is_finite() && eig.eigenvalues[k] > EIGEN_FLOOR * top)
            .collect();
        let rows = keep.len().div_ceil(BLOCK) * BLOCK;
        let directions =
            DMatrix::from_fn(rows, n, |c, r| if c < keep.len() { eig.eigenvectors[(r, keep[c])] } else { 0.0 });
        let sigmas = keep.iter().map(|&k| eig.eigenvalues[k].sqrt()).collect();
        Self { indices, mean: mean.clone(), directions, sigmas }
    }

    /// Number of principal directions.
    pub fn len(&self) -> usize {
        self.sigmas.len()
    }

    /// `x += z · σ_k · v_k`.
    pub fn step(&self, x: &mut [f64], k: usize, z: f64) {
        let a = z * self.sigmas[k];
        for (r, &i) in self.indices.iter().enumerate() {
            x[i] += a * self.directions[(k, r)];
        }
    }

    /// Squared Mahalanobis distance of `x` from the mean within the principal subspace.
    pub fn distance2(&self, x: &[f64]) -> f64 {
        let n = self.indices.len();
        let mean = self.mean.as_slice();
        // x − mean over the searched entries, on the stack for any model of up to
        // MAX_SEARCHED entries (five fingers: 44).
        let mut buf = [0.0; MAX_SEARCHED];
        let dx: &[f64] = if n <= MAX_SEARCHED {
            for (d, &i) in buf.iter_mut().zip(&self.indices) {
                *d = x[i] - mean[i];
            }
            &buf[..n]
        } else {
            return self.distance2_direct(x);
        };
        // z_k = Σ_r v_k[r] dx[r], each sum in the order of r, for BLOCK directions at a time
        // in registers (independent sums, which the compiler puts two to a register; the
        // directions are padded with zero ones to a multiple of BLOCK). A sum starts at +0
        // where the iterator's sum starts at −0, which gives +0 for −0 + −0: z_k's sign,
        // which z_k² does not see.
        let k = self.sigmas.len();
        let rows = self.directions.nrows();
        let mut sums = [0.0; MAX_SEARCHED];
        for (b, out) in sums[..rows].chunks_exact_mut(BLOCK).enumerate() {
            let mut acc = [0.0; BLOCK];
            for (v, &d) in self.directions.as_slice().chunks_exact(rows).zip(dx) {
                for (a, &v) in acc.iter_mut().zip(&v[b * BLOCK..(b + 1) * BLOCK]) {
                    *a += v * d;
                }
            }
            out.copy_from_slice(&acc);
        }
        let z = &sums[..k];
        z.iter()
            .zip(&self.sigmas)
            .map(|(&z, &sigma)| {
                let z = z / sigma;
                z * z
            })
            .sum()
    }

    /// [`Basis::distance2`] without the stack buffer.
    fn distance2_direct(&self, x: &[f64]) -> f64 {
        (0..self.len())
            .map(|k| {
                let z: f64 = self
                    .indices
                    .iter()
                    .enumerate()
                    .map(|(r, &i)| self.directions[(k, r)] * (x[i] - self.mean[i]))
                    .sum::<f64>()
                    / self.sigmas[k];
                z * z
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance2_is_the_mahalanobis_distance() {
        let layout = StateLayout::new(2);
        let d = layout.dim();
        let mean = DVector::from_fn(d, |i, _| (i as f64 * 0.37).sin());
        let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(3);
        let cov = handfit_core::testing::random_spd(d, &mut rng);
        let basis = Basis::new(&layout, &mean, &cov, true);
        let mut x = mean.clone();
        for k in 0..basis.len() {
            basis.step(x.as_mut_slice(), k, 0.1 * k as f64 - 0.5);
        }
        let idx = &basis.indices;
        let sub = DMatrix::from_fn(idx.len(), idx.len(), |r, c| cov[(idx[r], idx[c])]);
        let dx = DVector::from_fn(idx.len(), |r, _| x[idx[r]] - mean[idx[r]]);
        let want = (dx.transpose() * sub.try_inverse().expect("SPD") * &dx)[0];
        let got = basis.distance2(x.as_slice());
        assert!((got - want).abs() < 1e-9 * want.max(1.0), "{got} vs {want}");
        assert_eq!(got.to_bits(), basis.distance2_direct(x.as_slice()).to_bits());
    }
}
