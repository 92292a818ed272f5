//! What a step reports: the estimate, its hypotheses and the step's diagnostics.

use nalgebra::{DMatrix, DVector};

use crate::gaussian::Gaussian;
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

/// One state entry's band from the moments of the hypotheses' mixture
/// ([`Estimate::mixture_angles`]).
#[derive(Debug, Clone, PartialEq)]
pub struct MixtureBand {
    /// State name of the entry (`theta_0_1`, …).
    pub name: String,
    /// The mixture's mean of the entry.
    pub mean: f64,
    /// The mixture's standard deviation of the entry.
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

    /// Whether more than one hypothesis carries weight (a normalised weight above 0): then
    /// [`mean`](Self::mean) and [`cov`](Self::cov) are the most probable component's, and
    /// [`mixture`](Self::mixture) gives the band of the whole mixture.
    pub fn is_mixture(&self) -> bool {
        self.hypotheses.iter().filter(|h| h.weight > 0.0).count() > 1
    }

    /// The moments of the mixture of every hypothesis the tracker carries (at most
    /// `max_hypotheses`, each with its normalised weight): `μ = Σ wᵢ mᵢ` and
    /// `Σ wᵢ (Pᵢ + (mᵢ − μ)(mᵢ − μ)ᵀ)`. With one hypothesis (or none) these are
    /// [`mean`](Self::mean) and [`cov`](Self::cov) themselves. The hypotheses are the
    /// depth-mirrored segment poses of DESIGN.md §7; the two-finger model's relabelling mirror
    /// is not carried as a hypothesis, so it never enters.
    pub fn mixture(&self) -> Gaussian {
        mixture_moments(&self.hypotheses).unwrap_or_else(|| Gaussian::new(self.mean.clone(), self.cov.clone()))
    }

    /// Every joint angle's (`theta_f_j`, rad) mean and std from [`mixture`](Self::mixture), in
    /// state order.
    pub fn mixture_angles(&self) -> Vec<MixtureBand> {
        let m = self.mixture();
        (0..self.layout.fingers())
            .flat_map(|f| (0..4).map(move |j| (f, j)))
            .map(|(f, j)| {
                let i = self.layout.theta(f, j);
                MixtureBand {
                    name: self.layout.name(i).unwrap_or_default(),
                    mean: m.mean[i],
                    std: m.cov[(i, i)].max(0.0).sqrt(),
                }
            })
            .collect()
    }
}

/// The moments of the mixture of `hypotheses` with their weights as given (a tracker's
/// normalised weights sum to 1), or `None` for fewer than two hypotheses or hypotheses of
/// different dimensions.
fn mixture_moments(hypotheses: &[HypothesisSummary]) -> Option<Gaussian> {
    let first = hypotheses.first()?;
    if hypotheses.len() < 2 {
        return None;
    }
    let d = first.mean.len();
    if hypotheses.iter().any(|h| h.mean.len() != d || h.cov.shape() != (d, d)) {
        return None;
    }
    let mut mean = DVector::<f64>::zeros(d);
    for h in hypotheses {
        mean += &h.mean * h.weight;
    }
    let mut cov = DMatrix::<f64>::zeros(d, d);
    for h in hypotheses {
        let dx = &h.mean - &mean;
        cov += (&h.cov + &dx * dx.transpose()) * h.weight;
    }
    Some(Gaussian { mean, cov })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::gaussian;
    use proptest::prelude::*;

    /// An estimate of the two-finger layout whose hypotheses are `parts` with `weights`,
    /// reporting the first.
    fn estimate_of(parts: &[Gaussian], weights: &[f64]) -> Estimate {
        let layout = crate::model::HandModel::two_finger().layout();
        let hypotheses = parts
            .iter()
            .zip(weights)
            .enumerate()
            .map(|(i, (g, &weight))| HypothesisSummary {
                id: i as u64,
                weight,
                mean: g.mean.clone(),
                cov: g.cov.clone(),
            })
            .collect();
        let (scale, scale_std, scale_free) = scale_quantities(&layout, &parts[0].mean, &parts[0].cov);
        Estimate {
            frame: 1,
            layout,
            mean: parts[0].mean.clone(),
            cov: parts[0].cov.clone(),
            scale,
            scale_std,
            scale_free,
            hypotheses,
            diagnostics: StepDiagnostics::default(),
        }
    }

    const D: usize = 37;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        /// The mixture's moments are the weighted moments, here as `E[x xᵀ] − μ μᵀ` with
        /// `E[x xᵀ] = Σ wᵢ (Pᵢ + mᵢ mᵢᵀ)` (another way to the same covariance).
        #[test]
        fn the_mixture_has_the_weighted_moments(
            parts in prop::collection::vec(gaussian(D), 2..5),
            raw in prop::collection::vec(0.01..1.0f64, 4),
        ) {
            let total: f64 = raw[..parts.len()].iter().sum();
            let weights: Vec<f64> = raw[..parts.len()].iter().map(|w| w / total).collect();
            let est = estimate_of(&parts, &weights);
            let m = est.mixture();
            let mut mean = DVector::zeros(D);
            let mut second = DMatrix::zeros(D, D);
            for (g, w) in parts.iter().zip(&weights) {
                mean += &g.mean * *w;
                second += (&g.cov + &g.mean * g.mean.transpose()) * *w;
            }
            let cov = second - &mean * mean.transpose();
            prop_assert!((&m.mean - &mean).amax() <= 1e-12, "{} vs {}", m.mean, mean);
            prop_assert!((&m.cov - &cov).amax() <= 1e-11, "{} vs {}", m.cov, cov);
            prop_assert!(est.is_mixture());
            for b in est.mixture_angles() {
                let i = est.layout.require(&b.name).unwrap();
                prop_assert_eq!(b.mean, m.mean[i]);
                prop_assert_eq!(b.std, m.cov[(i, i)].sqrt());
            }
        }

        /// The flag is set exactly when more than one hypothesis carries weight; without a
        /// second weighted hypothesis the mixture is the reported component itself.
        #[test]
        fn the_mixture_flag_counts_the_weighted_hypotheses(
            a in gaussian(D), b in gaussian(D), w in 0.01..0.99f64,
        ) {
            let one = estimate_of(std::slice::from_ref(&a), &[1.0]);
            prop_assert!(!one.is_mixture());
            prop_assert_eq!(one.mixture(), a.clone());
            let unweighted = estimate_of(&[a.clone(), b.clone()], &[1.0, 0.0]);
            prop_assert!(!unweighted.is_mixture());
            prop_assert_eq!(&unweighted.mixture().mean, &a.mean);
            let two = estimate_of(&[a.clone(), b], &[1.0 - w, w]);
            prop_assert!(two.is_mixture());
            // Its angle bands are those of all the hypotheses: wider than a's alone where the
            // means differ.
            let l = two.layout;
            let i = l.theta(0, 1);
            let spread = two.mixture_angles()[1].std.powi(2);
            let within = (1.0 - w) * a.cov[(i, i)] + w * two.hypotheses[1].cov[(i, i)];
            prop_assert!(spread >= within * (1.0 - 1e-12), "{} < {}", spread, within);
        }
    }

    #[test]
    fn the_mixture_bands_name_every_joint_angle_in_state_order() {
        use rand::SeedableRng;
        let cov = crate::testing::random_spd(D, &mut rand::rngs::StdRng::seed_from_u64(3));
        let g = Gaussian::new(DVector::from_element(D, 0.5), cov);
        let est = estimate_of(std::slice::from_ref(&g), &[1.0]);
        let names: Vec<String> = est.mixture_angles().into_iter().map(|b| b.name).collect();
        let expect: Vec<String> = (0..2).flat_map(|f| (0..4).map(move |j| format!("theta_{f}_{j}"))).collect();
        assert_eq!(names, expect);
    }
}
