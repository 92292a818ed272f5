//! The opt-in palm search of the first frame ([`InitConfig::palm_search`]): from a guess
//! with its fingers on the grid, coordinate moves of the palm's rotation, the scale, the
//! palm's three sizes and the fingers' lengths, each kept where it raises the score,
//! coarse to fine.
//!
//! The guesses hold the shape at the constraints' range centres and the scale from the
//! palm circle's width under that shape, so a hand whose palm is longer, narrower or
//! thinner than the centres (or whose fingers are shorter) is guessed at a wrong scale and
//! roll even where the features place the wrist and the heading well
//! (`docs/findings/image-path.md`, "First frames: the palm").
//!
//! [`InitConfig::palm_search`]: super::super::InitConfig::palm_search

use handfit_core::constraints::ConstraintSet;
use handfit_core::layout::StateLayout;
use nalgebra::{DVector, Quaternion, UnitQuaternion, Vector3};

use crate::error::{Result, VisionError};

/// The first round's rotation step, rad (7.5°): half the spacing of the default roll and
/// tilt guesses (15°), so the rotation a guess stands for lies within one step of it.
pub(super) const PALM_ANGLE_STEP: f64 = 7.5 * std::f64::consts::PI / 180.0;

/// The first round's factor step on the scale, the palm's sizes and the fingers' lengths
/// (10 %): a step the score resolves, as a 10 % larger palm moves its outline by a tenth of
/// its radius, 2–4 px on 20–40 px palm circles, beyond a pixel's quantisation of the
/// boundary; the later rounds go below that, to the rough stage's refinement.
pub(super) const PALM_FACTOR_STEP: f64 = 1.1;

/// Rounds of moves, each halving the steps (the factor's in the log): 7.5°, 3.75°, 1.9° and
/// 10 %, 4.9 %, 2.4 %; the last is within the rough stage's refinement, which follows.
pub(super) const PALM_ROUNDS: usize = 3;

/// Steps one move may take in one direction within a round: with
/// [`PALM_FACTOR_STEP`], up to 1.1⁴ = 1.46 in the first round, the half-width of the
/// constraints' palm ranges about their centres (40–120 px about 80 px: × 1.5); with
/// [`PALM_ANGLE_STEP`], 30°, the spacing of the tilt guesses.
pub(super) const PALM_MAX_STEPS: usize = 4;

/// One coordinate of the palm search.
#[derive(Debug, Clone, Copy)]
enum PalmMove {
    /// A rotation about the camera's optical axis (the palm's heading in the image).
    Heading,
    /// A rotation about hand axis 0 (x: roll), 1 (y) or 2 (z).
    Hand(usize),
    /// The scale `|q|²`.
    Scale,
    /// One shape entry (a palm size).
    Size(usize),
    /// All three lengths of one finger.
    Finger(usize),
    /// Every finger's lengths together (constraints that tie the fingers' lengths to each
    /// other block the one-finger moves).
    Fingers,
}

/// The coordinate moves of [`InitConfig::palm_search`](super::super::InitConfig::palm_search).
pub(super) struct PalmSearch<'a> {
    /// The model's state layout.
    pub(super) layout: StateLayout,
    /// The constraints: a move may not raise the shape's violation of them.
    pub(super) constraints: &'a ConstraintSet,
}

impl PalmSearch<'_> {
    /// The moves, in order: the rotations, the scale, the palm's sizes, the fingers.
    fn moves(&self) -> Vec<PalmMove> {
        let l = &self.layout;
        let mut out = vec![PalmMove::Heading, PalmMove::Hand(0), PalmMove::Hand(1), PalmMove::Hand(2), PalmMove::Scale];
        out.extend([l.palm_w(), l.palm_h(), l.palm_d()].map(PalmMove::Size));
        out.extend((0..l.fingers()).map(PalmMove::Finger));
        out.push(PalmMove::Fingers);
        out
    }

    /// `x` moved one step of round `round` in direction `dir` (±1).
    fn apply(&self, x: &mut DVector<f64>, m: PalmMove, round: usize, dir: f64) {
        let l = &self.layout;
        let shrink = f64::from(1u32 << round.min(16));
        let angle = dir * PALM_ANGLE_STEP / shrink;
        let factor = (dir * PALM_FACTOR_STEP.ln() / shrink).exp();
        let rotate = |x: &mut DVector<f64>, axis: Option<usize>| {
            let q = Quaternion::new(x[l.q(0)], x[l.q(1)], x[l.q(2)], x[l.q(3)]);
            let q = match axis {
                None => UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle).into_inner() * q,
                Some(a) => {
                    let axis = [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()][a.min(2)];
                    q * UnitQuaternion::from_axis_angle(&axis, angle).into_inner()
                }
            };
            for (k, v) in [q.w, q.i, q.j, q.k].into_iter().enumerate() {
                x[l.q(k)] = v;
            }
        };
        match m {
            PalmMove::Heading => rotate(x, None),
            PalmMove::Hand(a) => rotate(x, Some(a)),
            PalmMove::Scale => {
                for i in l.quaternion() {
                    x[i] *= factor.sqrt();
                }
            }
            PalmMove::Size(i) => x[i] *= factor,
            PalmMove::Finger(f) => {
                for k in 1..=3 {
                    x[l.r(f, k)] *= factor;
                }
            }
            PalmMove::Fingers => {
                for f in 0..l.fingers() {
                    for k in 1..=3 {
                        x[l.r(f, k)] *= factor;
                    }
                }
            }
        }
    }

    /// The largest violation of the constraints on the shape alone (those whose every term
    /// is a shape entry), px: the moves must not push the shape out of its ranges, while
    /// the pose's constraints are the finger grid's business.
    fn shape_violation(&self, x: &DVector<f64>) -> f64 {
        let shape = self.layout.shape();
        self.constraints
            .iter()
            .filter(|c| c.indices.iter().all(|i| shape.contains(i)))
            .map(|c| {
                let v = c.value(x.as_slice());
                (c.lower - v).max(v - c.upper).max(0.0)
            })
            .fold(0.0, f64::max)
    }

    /// One round of moves on `x`, scored by `score` (higher is better, of the whole
    /// state): each move stepped in each direction, up to [`PALM_MAX_STEPS`] times while
    /// the score rises and the shape's violation does not. Returns the score of the result.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] if `round` is not below [`PALM_ROUNDS`].
    pub(super) fn round(
        &self,
        x: &mut DVector<f64>,
        round: usize,
        mut score: impl FnMut(&[f64]) -> f64,
    ) -> Result<f64> {
        if round >= PALM_ROUNDS {
            return Err(VisionError::InvalidConfig {
                field: "init.palm_search",
                value: round.to_string(),
                reason: "a round of the palm search beyond its last",
            });
        }
        let mut best = score(x.as_slice());
        let mut violation = self.shape_violation(x);
        let mut trial = x.clone();
        for m in self.moves() {
            for dir in [1.0, -1.0] {
                for _ in 0..PALM_MAX_STEPS {
                    trial.copy_from(x);
                    self.apply(&mut trial, m, round, dir);
                    let v = self.shape_violation(&trial);
                    if v > violation + 1e-9 {
                        break;
                    }
                    let s = score(trial.as_slice());
                    if s <= best {
                        break;
                    }
                    best = s;
                    violation = v;
                    x.copy_from(&trial);
                }
            }
        }
        Ok(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handfit_core::model::HandModel;

    /// A score peaked at a known palm (scale, roll, palm length and finger lengths off the
    /// start's): the rounds reach it within their last steps.
    #[test]
    fn the_palm_search_climbs_to_a_peak_of_scale_roll_and_sizes() {
        let model = HandModel::five_finger();
        let layout = model.layout();
        let constraints = model.default_constraints().expect("constraints");
        let search = PalmSearch { layout, constraints: &constraints };
        let mut start = DVector::zeros(layout.dim());
        start[layout.q(0)] = 0.8;
        for i in layout.shape() {
            let (lo, hi) = constraints.entry_bounds(i);
            start[i] = if lo.is_finite() && hi.is_finite() { 0.5 * (lo + hi) } else { 50.0 };
        }
        let mut target = start.clone();
        let roll = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 20f64.to_radians());
        let q = roll.into_inner() * 0.8 * 1.15f64.sqrt();
        for (k, v) in [q.w, q.i, q.j, q.k].into_iter().enumerate() {
            target[layout.q(k)] = v;
        }
        target[layout.palm_h()] *= 0.8;
        for f in 0..layout.fingers() {
            for k in 1..=3 {
                target[layout.r(f, k)] *= 0.9;
            }
        }
        assert!(search.shape_violation(&target) < 1e-9, "the peak lies inside the shape's ranges");
        let watched: Vec<usize> =
            layout.quaternion().chain([layout.palm_h(), layout.r(0, 1), layout.r(4, 2)]).collect();
        let score =
            |x: &[f64]| -watched.iter().map(|&i| ((x[i] - target[i]) / target[i].abs().max(0.1)).powi(2)).sum::<f64>();
        let mut x = start.clone();
        let before = score(x.as_slice());
        let mut after = before;
        for round in 0..PALM_ROUNDS {
            after = search.round(&mut x, round, score).expect("round");
        }
        assert!(after > before);
        for &i in &watched {
            let rel = (x[i] - target[i]).abs() / target[i].abs().max(0.1);
            assert!(rel < 0.05, "entry {i}: {} against the peak's {}", x[i], target[i]);
        }
        assert!(search.round(&mut x, PALM_ROUNDS, score).is_err());
    }
}
