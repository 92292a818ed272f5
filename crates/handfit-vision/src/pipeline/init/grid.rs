//! The finger grid of the first frame's search ([`InitConfig::finger_grid`]): each finger's
//! flexions and abduction on a grid over its joint ranges, one finger at a time or in
//! neighbouring pairs.
//!
//! [`InitConfig::finger_grid`]: super::super::InitConfig::finger_grid

use handfit_core::constraints::ConstraintSet;
use handfit_core::model::HandModel;
use nalgebra::DVector;

/// The finger grid of [`InitConfig::finger_grid`] over a model's fingers.
pub(super) struct FingerGrid<'a> {
    /// The hand model.
    pub(super) model: &'a HandModel,
    /// The constraints whose entry bounds span the grid.
    pub(super) constraints: &'a ConstraintSet,
    /// [`InitConfig::flexion_steps`](super::super::InitConfig::flexion_steps).
    pub(super) flexion_steps: usize,
}

/// The grid configurations of one finger: `[abduction, proximal, distal, distal]`.
type FingerConfig = [f64; 4];

impl FingerGrid<'_> {
    /// Finger `f`'s grid configurations: [`InitConfig::flexion_steps`] values of the proximal
    /// flexion × as many of the two distal ones (held equal) × 3 abductions, each spread
    /// over the constraints' bounds of its entry (0–90° flexions, ±15° abduction where the
    /// constraints give none).
    fn configs(&self, f: usize) -> Vec<FingerConfig> {
        let layout = self.model.layout();
        let steps = self.flexion_steps.max(2);
        let values = |i: usize, n: usize, fallback: (f64, f64)| -> Vec<f64> {
            let (mut lo, mut hi) = self.constraints.entry_bounds(i);
            if !(lo.is_finite() && hi.is_finite()) {
                (lo, hi) = fallback;
            }
            (0..n).map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64).collect()
        };
        let flex = (0.0, std::f64::consts::FRAC_PI_2);
        let abd = values(layout.theta(f, 0), 3, (-15f64.to_radians(), 15f64.to_radians()));
        let prox = values(layout.theta(f, 1), steps, flex);
        let dist = values(layout.theta(f, 2), steps, flex);
        let mut out = Vec::with_capacity(abd.len() * prox.len() * dist.len());
        for &a in &abd {
            for &p in &prox {
                for &d in &dist {
                    out.push([a, p, d, d]);
                }
            }
        }
        out
    }

    /// Sets finger `f` of `x` to `c`.
    fn set(&self, x: &mut DVector<f64>, f: usize, c: FingerConfig) {
        let layout = self.model.layout();
        for (k, v) in c.into_iter().enumerate() {
            x[layout.theta(f, k)] = v;
        }
    }

    /// Finger `f`'s configuration in `x`.
    fn get(&self, x: &DVector<f64>, f: usize) -> FingerConfig {
        let layout = self.model.layout();
        [0, 1, 2, 3].map(|k| x[layout.theta(f, k)])
    }

    /// Sets each finger of `x` to the grid configuration of the highest `score` (of the
    /// whole state), one finger at a time, twice over the fingers; a finger keeps its
    /// configuration where none scores higher. Returns the highest score.
    pub(super) fn search(&self, x: &mut DVector<f64>, mut score: impl FnMut(&[f64]) -> f64) -> f64 {
        let mut best = score(x.as_slice());
        for _ in 0..2 {
            for f in 0..self.model.layout().fingers() {
                let mut chosen = self.get(x, f);
                for c in self.configs(f) {
                    self.set(x, f, c);
                    let v = score(x.as_slice());
                    if v > best {
                        best = v;
                        chosen = c;
                    }
                }
                self.set(x, f, chosen);
            }
        }
        best
    }

    /// Sets each pair of neighbouring fingers of `x` (0 and 1, 1 and 2, …) to the pair of
    /// grid configurations of the highest `score`, over all pairs of the two fingers' grids,
    /// once over the pairs; a pair keeps its configuration where none scores higher.
    /// Returns the highest score. Costs (grid size)² scores per pair.
    pub(super) fn search_pairs(&self, x: &mut DVector<f64>, mut score: impl FnMut(&[f64]) -> f64) -> f64 {
        let mut best = score(x.as_slice());
        for f in 1..self.model.layout().fingers() {
            let (a, b) = (self.configs(f - 1), self.configs(f));
            let mut chosen = (self.get(x, f - 1), self.get(x, f));
            for &ca in &a {
                self.set(x, f - 1, ca);
                for &cb in &b {
                    self.set(x, f, cb);
                    let v = score(x.as_slice());
                    if v > best {
                        best = v;
                        chosen = (ca, cb);
                    }
                }
            }
            self.set(x, f - 1, chosen.0);
            self.set(x, f, chosen.1);
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A score that only a joint move of two neighbouring fingers improves: 1 at the
    /// target pair of configurations, ½ at the start, 0 elsewhere.
    #[test]
    fn the_pair_search_moves_two_fingers_that_one_at_a_time_cannot() {
        let model = HandModel::two_finger();
        let constraints = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
        let grid = FingerGrid { model: &model, constraints: &constraints, flexion_steps: 4 };
        let (c0, c1) = (grid.configs(0), grid.configs(1));
        assert_eq!((c0.len(), c1.len()), (48, 48), "3 abductions × 4 × 4 flexions");
        let (start, target) = ((c0[0], c1[0]), (c0[17], c1[30]));
        let mut x = DVector::zeros(model.layout().dim());
        grid.set(&mut x, 0, start.0);
        grid.set(&mut x, 1, start.1);
        let score = |x: &[f64]| {
            let x = DVector::from_column_slice(x);
            let now = (grid.get(&x, 0), grid.get(&x, 1));
            if now == target {
                1.0
            } else if now == start {
                0.5
            } else {
                0.0
            }
        };
        let mut one = x.clone();
        assert_eq!(grid.search(&mut one, score), 0.5);
        assert_eq!((grid.get(&one, 0), grid.get(&one, 1)), start, "one finger at a time stays");
        assert_eq!(grid.search_pairs(&mut x, score), 1.0);
        assert_eq!((grid.get(&x, 0), grid.get(&x, 1)), target);
    }
}
