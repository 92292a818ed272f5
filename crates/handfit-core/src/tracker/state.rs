//! Per-hypothesis state and the split of the user's constraints (internal).

use nalgebra::{DMatrix, DVector};

use crate::constraints::ConstraintSet;
use crate::truncation::ActedConstraint;
use crate::util::clone_with_capacity;

/// One hypothesis with its buffers (kept for reuse when it dies).
#[derive(Debug)]
pub(crate) struct Hypothesis {
    pub id: u64,
    pub log_weight: f64,
    pub mean: DVector<f64>,
    pub cov: DMatrix<f64>,
    pub prior_mean: DVector<f64>,
    pub prior_cov: DMatrix<f64>,
    pub acted: Vec<ActedConstraint>,
    pub acted_after: Vec<ActedConstraint>,
    /// The reported mean (reporting constraints applied), valid unless `out_same`; the
    /// reported covariance is formed on demand (`Tracker::cov`, `Tracker::estimate`).
    pub out_mean: DVector<f64>,
    /// No reporting constraint acted: the reported belief is the recursion's (no copy made).
    pub out_same: bool,
    pub acted_static: Vec<ActedConstraint>,
    pub log_z_static: f64,
    pub skipped: usize,
    pub iterations: usize,
    pub log_likelihood: f64,
}

impl Clone for Hypothesis {
    fn clone(&self) -> Self {
        Hypothesis {
            id: self.id,
            log_weight: self.log_weight,
            mean: self.mean.clone(),
            cov: self.cov.clone(),
            prior_mean: self.prior_mean.clone(),
            prior_cov: self.prior_cov.clone(),
            acted: clone_with_capacity(&self.acted),
            acted_after: clone_with_capacity(&self.acted_after),
            out_mean: self.out_mean.clone(),
            out_same: self.out_same,
            acted_static: clone_with_capacity(&self.acted_static),
            log_z_static: self.log_z_static,
            skipped: self.skipped,
            iterations: self.iterations,
            log_likelihood: self.log_likelihood,
        }
    }
}

impl Hypothesis {
    /// Mean of the reported belief.
    pub(crate) fn reported_mean(&self) -> &DVector<f64> {
        if self.out_same {
            &self.mean
        } else {
            &self.out_mean
        }
    }

    pub(crate) fn new(id: u64, mean: DVector<f64>, cov: DMatrix<f64>) -> Self {
        Hypothesis {
            id,
            log_weight: 0.0,
            out_mean: mean.clone(),
            out_same: false,
            prior_mean: mean.clone(),
            prior_cov: cov.clone(),
            mean,
            cov,
            acted: Vec::new(),
            acted_after: Vec::new(),
            acted_static: Vec::new(),
            log_z_static: 0.0,
            skipped: 0,
            iterations: 0,
            log_likelihood: 0.0,
        }
    }
    /// Makes `self` an exact copy of `other` (id, weights, buffers, diagnostics) in its own
    /// buffers: no allocation once the lists have the capacity.
    pub(crate) fn assign_from(&mut self, other: &Hypothesis) {
        self.copy_from(other);
        self.id = other.id;
        self.acted_after.clone_from(&other.acted_after);
    }
    pub(crate) fn copy_from(&mut self, other: &Hypothesis) {
        self.log_weight = other.log_weight;
        self.mean.copy_from(&other.mean);
        self.cov.copy_from(&other.cov);
        self.prior_mean.copy_from(&other.prior_mean);
        self.prior_cov.copy_from(&other.prior_cov);
        self.acted.clone_from(&other.acted);
        self.acted_after.clear();
        self.out_mean.copy_from(&other.out_mean);
        self.out_same = other.out_same;
        self.acted_static.clone_from(&other.acted_static);
        self.log_z_static = other.log_z_static;
        self.skipped = other.skipped;
        self.iterations = other.iterations;
        self.log_likelihood = other.log_likelihood;
    }
}

/// A subset of the user's constraints with the map back to their indices.
#[derive(Debug, Clone)]
pub(crate) struct SplitSet {
    pub set: ConstraintSet,
    pub index: Vec<usize>,
}

impl SplitSet {
    pub(crate) fn from_filter(
        all: &ConstraintSet,
        keep: impl Fn(&crate::constraints::ConstraintRef<'_>) -> bool,
    ) -> Self {
        let mut set = ConstraintSet::new(all.dim());
        let mut index = Vec::new();
        for (k, c) in all.iter().enumerate().filter(|(_, c)| keep(c)) {
            // The constraint was valid in `all`, so it is valid here.
            let _ = set.push(crate::constraints::Constraint {
                label: c.label.to_string(),
                terms: c.terms().collect(),
                lower: c.lower.is_finite().then_some(c.lower),
                upper: c.upper.is_finite().then_some(c.upper),
            });
            index.push(k);
        }
        SplitSet { set, index }
    }
    /// Rewrites the acted constraints' indices to the user's numbering.
    pub fn renumber(&self, acted: &mut [ActedConstraint]) {
        for a in acted {
            a.index = self.index[a.index];
        }
    }
}
