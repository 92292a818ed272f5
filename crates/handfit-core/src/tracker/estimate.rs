//! What a step reports: the estimate, its hypotheses and the step's diagnostics.

use nalgebra::{DMatrix, DVector};

use crate::layout::StateLayout;
use crate::observation::EntryId;
use crate::truncation::ActedConstraint;

/// A scale-free length `s·r` (px as seen at the current scale) with its std.
#[derive(Debug, Clone, PartialEq)]
pub struct ScaleFreeLength {
    /// State name of the length (`r_0_1`, …, `palm_d`).
    pub name: String,
    /// `s · value` (px).
    pub value: f64,
    /// Its standard deviation (px), by first-order propagation.
    pub std: f64,
}

/// One hypothesis as reported.
#[derive(Debug, Clone, PartialEq)]
pub struct HypothesisSummary {
    /// Stable identifier (creation order).
    pub id: u64,
    /// Normalised weight (the weights of all hypotheses sum to 1).
    pub weight: f64,
    /// Mean state.
    pub mean: DVector<f64>,
    /// Covariance.
    pub cov: DMatrix<f64>,
}

/// What happened to hypotheses during one step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HypothesisEvent {
    /// `child` was created from `parent` by mirroring segment `joint` of `finger` in depth.
    Created {
        /// Parent id.
        parent: u64,
        /// New id.
        child: u64,
        /// Finger.
        finger: usize,
        /// Joint (1..3).
        joint: usize,
    },
    /// `id` was rejected because constraint `constraint` was violated by more than the
    /// rejection threshold.
    Rejected {
        /// Rejected id.
        id: u64,
        /// Index of the violated constraint.
        constraint: usize,
    },
    /// `absorbed` was merged into `kept` (near-duplicates).
    Merged {
        /// Surviving id.
        kept: u64,
        /// Merged-away id.
        absorbed: u64,
    },
    /// `id` was dropped to respect the hypothesis cap.
    Dropped {
        /// Dropped id.
        id: u64,
    },
}

/// Diagnostics of the latest step, for the reported (most probable) hypothesis.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepDiagnostics {
    /// The scalar entries used, in order.
    pub entries: Vec<EntryId>,
    /// Innovations `y − h(x̄)` at the (truncated) prediction, angles wrapped.
    pub innovation: DVector<f64>,
    /// Innovation covariance `S = H P̄ Hᵀ + R` at the prediction.
    pub innovation_cov: DMatrix<f64>,
    /// Normalised innovation squared (NIS); χ² with `entries.len()` degrees of freedom
    /// for a consistent filter.
    pub nis: f64,
    /// Log-likelihood of the innovations.
    pub log_likelihood: f64,
    /// Constraints that cut the prediction.
    pub acted: Vec<ActedConstraint>,
    /// Constraints that cut after the update (survivor truncation).
    pub acted_after_update: Vec<ActedConstraint>,
    /// Hypothesis creation, rejection, merging and dropping in this step.
    pub events: Vec<HypothesisEvent>,
    /// Observation entries skipped because their projected segment had no length.
    pub skipped_entries: usize,
    /// Linearisations used by the update (1 for the plain EKF).
    pub iterations: usize,
}

/// The tracker's estimate after a step.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// Frame counter (number of steps taken).
    pub frame: usize,
    /// State layout (names and indices).
    pub layout: StateLayout,
    /// Mean of the most probable hypothesis.
    pub mean: DVector<f64>,
    /// Its covariance.
    pub cov: DMatrix<f64>,
    /// Weak-perspective scale `s = |q|²` and its std.
    pub scale: f64,
    /// Std of the scale.
    pub scale_std: f64,
    /// Scale-free lengths `s·r` for every shape entry, in state order.
    pub scale_free: Vec<ScaleFreeLength>,
    /// All hypotheses, most probable first.
    pub hypotheses: Vec<HypothesisSummary>,
    /// Diagnostics of the step.
    pub diagnostics: StepDiagnostics,
}

impl Estimate {
    /// Mean of a state entry by name.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.layout.index_of(name).map(|i| self.mean[i])
    }
    /// Standard deviation of a state entry by name.
    pub fn std_of(&self, name: &str) -> Option<f64> {
        self.layout.index_of(name).map(|i| self.cov[(i, i)].max(0.0).sqrt())
    }
    /// Standard deviations of every entry.
    pub fn std(&self) -> DVector<f64> {
        DVector::from_iterator(self.mean.len(), (0..self.mean.len()).map(|i| self.cov[(i, i)].max(0.0).sqrt()))
    }
    /// The scale-free length of a shape entry by name.
    pub fn scale_free_of(&self, name: &str) -> Option<&ScaleFreeLength> {
        self.scale_free.iter().find(|s| s.name == name)
    }
}

/// Scale, its std, and the scale-free lengths for `(mean, cov)`.
pub(crate) fn scale_quantities(
    layout: &StateLayout,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
) -> (f64, f64, Vec<ScaleFreeLength>) {
    let qi = layout.quaternion();
    let s: f64 = qi.clone().map(|i| mean[i] * mean[i]).sum();
    let mut var_s = 0.0;
    for a in qi.clone() {
        for b in qi.clone() {
            var_s += 4.0 * mean[a] * mean[b] * cov[(a, b)];
        }
    }
    let lengths = layout
        .shape()
        .map(|k| {
            // ∇(s·r) = (2 q r on q, s on r).
            let r = mean[k];
            let mut var = s * s * cov[(k, k)];
            for a in qi.clone() {
                var += 2.0 * s * 2.0 * mean[a] * r * cov[(a, k)];
                for b in qi.clone() {
                    var += 4.0 * mean[a] * mean[b] * r * r * cov[(a, b)];
                }
            }
            ScaleFreeLength { name: layout.name(k).unwrap_or_default(), value: s * r, std: var.max(0.0).sqrt() }
        })
        .collect();
    (s, var_s.max(0.0).sqrt(), lengths)
}
