//! The first frame: pose guesses from the features, the full rough search, and the prior
//! around the chosen pose.

use std::sync::Arc;

use handfit_core::constraints::ConstraintSet;
use handfit_core::gaussian::Gaussian;
use handfit_core::model::HandModel;
use handfit_core::prior::RoughPrior;
use nalgebra::{DMatrix, DVector, UnitQuaternion, Vector3};

use crate::error::{Result, VisionError};
use crate::features::Features;
use crate::mask::Mask;
use crate::outline::{outline_fit, OutlineConfig, SilhouetteField, OUTLINE_FIT_REACH};
use crate::rough::{rough_pose, RoughConfig, RoughResult};

use super::{GridScore, Pipeline};

/// How many times the plain search's refined guesses the first frame may refine to find a
/// distinct start for every track ([`TracksConfig`](super::TracksConfig)): it bounds the
/// first frame's cost at that multiple of a one-track search's refinements.
const DISTINCT_SEARCH_FACTOR: usize = 2;

impl Pipeline {
    /// The search of a frame without a usable prediction (the first frame, or a lost
    /// track's): a pose guessed from the features (wrist, direction, palm size) for each
    /// configured roll, refined by the rough stage with broad stds; the best match, and the
    /// [`RoughPrior`] made around its pose (shape from the constraints' ranges).
    pub(super) fn search_frame(&mut self, mask: &Mask, features: &Features) -> Result<(RoughResult, Gaussian)> {
        self.search_avoiding(mask, features, &[])?.ok_or(VisionError::InvalidConfig {
            field: "init.rolls",
            value: "[]".into(),
            reason: "at least one roll is needed to initialise from a frame",
        })
    }

    /// [`Pipeline::search_frame`] for a belief distinct ([`Pipeline::is_distinct`]) from
    /// every state of `avoid`: the best refined guess that is, refining further guesses as
    /// for the other tracks' starts; `None` if none is.
    pub(super) fn search_avoiding(
        &mut self,
        mask: &Mask,
        features: &Features,
        avoid: &[&DVector<f64>],
    ) -> Result<Option<(RoughResult, Gaussian)>> {
        let layout = self.model.layout();
        let init = self.config.init.clone();
        let full = self.full_rough();
        let core = |source| VisionError::Core { context: "pipeline: first-frame prior", source };
        let zero = DVector::zeros(layout.dim());
        // Shape: the constraints' range centres (RoughPrior), pose from the guesses below.
        let fallback: Vec<f64> = (0..layout.shape_dim()).map(|_| 50.0).collect();
        let mut q_unit = DVector::zeros(layout.dim());
        q_unit[layout.q(0)] = 1.0;
        let Gaussian { mean: shape_mean, cov: shape_cov } =
            RoughPrior::default().build(&self.model, &self.constraints, q_unit.as_slice(), &fallback).map_err(core)?;
        let (origin, toward) = match features.wrist {
            Some(w) => (w.point, w.direction),
            None => (features.palm.centre, nalgebra::Vector2::new(0.0, -1.0)),
        };
        let heading = toward.y.atan2(toward.x);
        let palm_w = shape_mean[layout.palm_w()];
        let palm_d = shape_mean[layout.palm_d()];
        let pitches: &[f64] = if init.pitches.is_empty() { &[0.0] } else { &init.pitches };
        let mut guesses: Vec<(f64, DVector<f64>, f64)> = Vec::new();
        let mut width_scale = None;
        for &roll in &init.rolls {
            for &pitch in pitches {
                let across = palm_w * roll.sin().abs() + palm_d * roll.cos().abs();
                let scale = (2.0 * features.palm.radius / across.max(1e-6)).clamp(0.05, 20.0);
                let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading)
                    * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch)
                    * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll);
                let q = rot.quaternion() * scale.sqrt();
                let mut mean = shape_mean.clone();
                for i in layout.pose().chain(layout.velocity()) {
                    mean[i] = zero[i];
                }
                mean[layout.tx()] = origin.x;
                mean[layout.ty()] = origin.y;
                for (k, v) in [q.w, q.i, q.j, q.k].into_iter().enumerate() {
                    mean[layout.q(k)] = v;
                }
                if !init.finger_grid {
                    guesses.push((0.0, mean, scale));
                    continue;
                }
                let ws = match width_scale {
                    Some(w) => w,
                    None => {
                        // The first guess prepares the scorer for this mask and calibrates the
                        // link widths to the protrusions.
                        let cov = self.search_cov(&shape_cov, scale);
                        let r = rough_pose(mask, features, &self.model, &mean, &cov, &full, &mut self.workspace)?;
                        *width_scale.insert(r.width_scale)
                    }
                };
                let iou = self.workspace.iou_of(&self.model, mean.as_slice(), ws).unwrap_or(0.0);
                guesses.push((iou, mean, scale));
            }
        }
        if init.finger_grid {
            // The palm's pose decides most of the overlap: the grid refines the best few.
            guesses.sort_by(|a, b| b.0.total_cmp(&a.0));
            guesses.truncate(init.grid_guesses.max(1));
            let ws = width_scale.unwrap_or(1.0);
            for g in &mut guesses {
                g.0 = self.finger_grid(&mut g.1, ws);
            }
        }
        // Several tracks start from the first frame's next-best guesses: as many refined as
        // there are tracks. A restart's search (the start is set) wants its best only.
        let tracks = self.config.tracks.count;
        let wanted = if self.start.is_none() { tracks } else { 1 };
        let refined = if init.finger_grid {
            guesses.sort_by(|a, b| b.0.total_cmp(&a.0));
            init.refine_guesses.max(wanted).max(1)
        } else {
            guesses.len()
        };
        // The opt-in searches below work on the guesses to be refined, kept first in order of
        // their score; the rest stay behind them for the distinct starts.
        let first = refined.min(guesses.len());
        if init.finger_grid && init.grid_pairs {
            let ws = width_scale.unwrap_or(1.0);
            for g in &mut guesses[..first] {
                g.0 = self.finger_pairs(&mut g.1, ws);
            }
            guesses[..first].sort_by(|a, b| b.0.total_cmp(&a.0));
        }
        if init.finger_grid && init.grid_score == GridScore::Outline {
            let gate = OutlineConfig::default().max_distance_px;
            let field = Arc::new(SilhouetteField::from_mask(
                mask,
                OutlineConfig::default().spacing_px,
                OUTLINE_FIT_REACH * gate,
            ));
            let ws = width_scale.unwrap_or(1.0);
            for g in &mut guesses {
                g.0 = -outline_fit(&self.model, &field, g.1.as_slice(), ws, gate)?.unwrap_or(f64::INFINITY);
            }
            guesses.sort_by(|a, b| b.0.total_cmp(&a.0));
            for g in &mut guesses[..first] {
                g.0 = -self.finger_grid_outline(&mut g.1, &field, ws);
            }
            guesses[..first].sort_by(|a, b| b.0.total_cmp(&a.0));
        }
        let mut results: Vec<RoughResult> = Vec::new();
        let mut guesses = guesses.into_iter();
        for (_, mean, scale) in guesses.by_ref().take(refined) {
            let cov = self.search_cov(&shape_cov, scale);
            results.push(rough_pose(mask, features, &self.model, &mean, &cov, &full, &mut self.workspace)?);
        }
        // Stable: of equal costs the first guess wins, as it did.
        results.sort_by(|a, b| a.best().cost.total_cmp(&b.best().cost));
        // The other tracks need distinct starts: refined guesses whose beliefs project onto
        // one pose (or its mirror) would be one track run twice. Further guesses are refined,
        // up to DISTINCT_SEARCH_FACTOR times the plain search's, until there are enough.
        let mut beliefs =
            results.iter().map(|r| self.belief_around(&r.best().state)).collect::<Result<Vec<Gaussian>>>()?;
        let mut distinct = self.distinct_states(beliefs.iter().map(|b| &b.mean), avoid)?;
        if (wanted > 1 || !avoid.is_empty()) && init.finger_grid {
            let mut budget = refined * (DISTINCT_SEARCH_FACTOR - 1);
            while distinct.len() < wanted && budget > 0 {
                let Some((_, mean, scale)) = guesses.next() else { break };
                budget -= 1;
                let cov = self.search_cov(&shape_cov, scale);
                let r = rough_pose(mask, features, &self.model, &mean, &cov, &full, &mut self.workspace)?;
                let belief = self.belief_around(&r.best().state)?;
                let kept: Vec<&DVector<f64>> =
                    avoid.iter().copied().chain(distinct.iter().map(|&k| &beliefs[k].mean)).collect();
                if self.is_distinct(&belief.mean, &kept)? {
                    distinct.push(results.len());
                }
                results.push(r);
                beliefs.push(belief);
            }
        }
        let Some(best_index) = distinct.first().copied() else { return Ok(None) };
        if tracks > 1 && self.start.is_none() {
            // The best distinct ones, in order of cost.
            let mut others: Vec<usize> = distinct[1..].to_vec();
            others.sort_by(|&a, &b| results[a].best().cost.total_cmp(&results[b].best().cost));
            self.candidates = others.into_iter().take(tracks - 1).map(|k| beliefs[k].clone()).collect();
        }
        Ok(Some((results.swap_remove(best_index), beliefs.swap_remove(best_index))))
    }

    /// The search covariance of [`InitConfig`] around a guess of scale `scale`: its pose
    /// stds, the shape of `shape_cov`.
    pub(super) fn search_cov(&self, shape_cov: &DMatrix<f64>, scale: f64) -> DMatrix<f64> {
        let init = &self.config.init;
        let layout = self.model.layout();
        let mut cov = shape_cov.clone();
        for i in layout.pose() {
            let s = match i {
                0 | 1 => init.search_translation_std,
                2..=5 => init.search_quaternion_std * scale.sqrt(),
                _ => init.search_angle_std,
            };
            cov[(i, i)] = s * s;
        }
        cov
    }

    /// Sets each finger of `x` to the configuration of the grid ([`InitConfig::finger_grid`])
    /// that best overlaps the silhouette of the last rough-stage call, one finger at a time,
    /// twice over the fingers; returns the best IoU.
    pub(super) fn finger_grid(&mut self, x: &mut DVector<f64>, width_scale: f64) -> f64 {
        let Self { model, constraints, config, workspace, .. } = self;
        let grid = FingerGrid { model, constraints, flexion_steps: config.init.flexion_steps };
        grid.search(x, |x| workspace.iou_of(model, x, width_scale).unwrap_or(0.0))
    }

    /// [`InitConfig::grid_pairs`]: each pair of neighbouring fingers of `x` set to the pair
    /// of grid configurations that best overlaps the silhouette of the last rough-stage
    /// call; returns the best IoU.
    pub(super) fn finger_pairs(&mut self, x: &mut DVector<f64>, width_scale: f64) -> f64 {
        let Self { model, constraints, config, workspace, .. } = self;
        let grid = FingerGrid { model, constraints, flexion_steps: config.init.flexion_steps };
        grid.search_pairs(x, |x| workspace.iou_of(model, x, width_scale).unwrap_or(0.0))
    }

    /// [`Pipeline::finger_grid`] scored by the outline fit of `field`
    /// ([`GridScore::Outline`]), from the configuration in `x`; returns the least fit (px²,
    /// `∞` where none could be measured).
    pub(super) fn finger_grid_outline(
        &self,
        x: &mut DVector<f64>,
        field: &Arc<SilhouetteField>,
        width_scale: f64,
    ) -> f64 {
        let grid = FingerGrid {
            model: &self.model,
            constraints: &self.constraints,
            flexion_steps: self.config.init.flexion_steps,
        };
        let gate = OutlineConfig::default().max_distance_px;
        let fit = |x: &[f64]| outline_fit(&self.model, field, x, width_scale, gate).ok().flatten();
        -grid.search(x, |x| fit(x).map_or(f64::NEG_INFINITY, |f| -f))
    }

    /// The rough stage's settings without the reduced stage ([`RoughConfig::prediction_iou`]):
    /// a search of the frame and a restart's first match run the full stage.
    pub(super) fn full_rough(&self) -> RoughConfig {
        RoughConfig { prediction_iou: None, ..self.config.observe.rough.clone() }
    }

    /// The first frame's prior spread ([`InitConfig`]'s stds, shape from the constraints'
    /// ranges) around the pose and shape of `state`.
    pub(super) fn belief_around(&self, state: &DVector<f64>) -> Result<Gaussian> {
        let init = &self.config.init;
        let core = |source| VisionError::Core { context: "pipeline: first-frame prior", source };
        let prior = RoughPrior {
            translation_std: init.translation_std,
            quaternion_std: init.quaternion_std,
            angle_std: init.angle_std,
            ..RoughPrior::default()
        };
        let shape: Vec<f64> = state.as_slice()[self.model.layout().shape()].to_vec();
        prior.build(&self.model, &self.constraints, state.as_slice(), &shape).map_err(core)
    }
}

/// The finger grid of [`InitConfig::finger_grid`] over a model's fingers.
struct FingerGrid<'a> {
    model: &'a HandModel,
    constraints: &'a ConstraintSet,
    flexion_steps: usize,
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
    fn search(&self, x: &mut DVector<f64>, mut score: impl FnMut(&[f64]) -> f64) -> f64 {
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
    fn search_pairs(&self, x: &mut DVector<f64>, mut score: impl FnMut(&[f64]) -> f64) -> f64 {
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
