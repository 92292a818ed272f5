//! The search space of the rough stage: the prediction's principal directions, the prior
//! penalty, candidate generation and the compass-search refinement.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use handfit_core::layout::StateLayout;

/// Eigenvalues below this fraction of the largest are treated as zero (directions the
/// prediction holds fixed, such as the scale in fixed-scale tracking).
const EIGEN_FLOOR: f64 = 1e-10;

/// The prediction restricted to the searched entries, in principal axes.
#[derive(Debug, Clone)]
pub(crate) struct Basis {
    /// Full-state indices searched.
    pub indices: Vec<usize>,
    /// Prediction mean (full state).
    pub mean: DVector<f64>,
    /// Principal directions (columns, over `indices`), largest variance first.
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
        let directions = DMatrix::from_fn(n, keep.len(), |r, c| eig.eigenvectors[(r, keep[c])]);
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
            x[i] += a * self.directions[(r, k)];
        }
    }

    /// Squared Mahalanobis distance of `x` from the mean within the principal subspace.
    pub fn distance2(&self, x: &[f64]) -> f64 {
        (0..self.len())
            .map(|k| {
                let z: f64 = self
                    .indices
                    .iter()
                    .enumerate()
                    .map(|(r, &i)| self.directions[(r, k)] * (x[i] - self.mean[i]))
                    .sum::<f64>()
                    / self.sigmas[k];
                z * z
            })
            .sum()
    }
}
