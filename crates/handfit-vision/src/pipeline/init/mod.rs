//! The first frame: pose guesses from the features, the full rough search, and the prior
//! around the chosen pose.

mod grid;
mod palm;
mod shape;

use std::sync::Arc;

use handfit_core::gaussian::Gaussian;
use handfit_core::model::HandModel;
use handfit_core::prior::RoughPrior;
use nalgebra::{DMatrix, DVector, UnitQuaternion, Vector3};

use crate::error::{Result, VisionError};
use crate::features::{hand_sizes_from_features, Features};
use crate::mask::Mask;
use crate::outline::{outline_fit, SilhouetteField, OUTLINE_FIT_REACH};
use crate::rough::{rough_pose, RoughConfig, RoughResult, RoughWorkspace};
use rayon::prelude::*;

use super::{GridScore, Pipeline};
use grid::FingerGrid;
use palm::{PalmSearch, PALM_ROUNDS};
use shape::SilhouetteBounds;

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
        let centres =
            RoughPrior::default().build(&self.model, &self.constraints, q_unit.as_slice(), &fallback).map_err(core)?;
        // The opt-in shape prior cut by the silhouette's sizes: the first frame's search only
        // (a restart's start is set, and its shape stays as it was).
        let bounds = (init.shape_from_silhouette && self.start.is_none()).then(|| {
            let max_tilt = init.pitches.iter().fold(0.0f64, |m, p| m.max(p.abs()));
            let sizes = hand_sizes_from_features(
                mask,
                features,
                shape::base_fraction(&self.model),
                shape::off_line(&self.model),
            );
            SilhouetteBounds::new(&self.model, &sizes, max_tilt)
        });
        let (model, constraints) = (self.model.clone(), self.constraints.clone());
        let shape_at = |scale: f64| match &bounds {
            Some(b) => b.cut(&model, &constraints, &centres, scale),
            None => centres.clone(),
        };
        let shape_mean = &centres.mean;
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
                let mut mean = if bounds.is_some() { shape_at(scale).mean } else { shape_mean.clone() };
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
                        let cov = self.search_cov(&shape_at(scale).cov, scale);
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
            self.finger_grids(&mut guesses, width_scale.unwrap_or(1.0));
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
        let fit = self.fit_settings();
        let gate = fit.max_distance_px;
        let field = (init.finger_grid && init.grid_score == GridScore::Outline)
            .then(|| Arc::new(SilhouetteField::from_mask(mask, fit.spacing_px, OUTLINE_FIT_REACH * gate)));
        if let Some(field) = &field {
            let ws = width_scale.unwrap_or(1.0);
            for g in &mut guesses {
                g.0 = -outline_fit(&self.model, field, g.1.as_slice(), ws, gate)?.unwrap_or(f64::INFINITY);
            }
            guesses.sort_by(|a, b| b.0.total_cmp(&a.0));
            for g in &mut guesses[..first] {
                g.0 = -self.finger_grid_outline(&mut g.1, field, ws);
            }
            guesses[..first].sort_by(|a, b| b.0.total_cmp(&a.0));
        }
        if init.finger_grid && init.palm_search {
            let ws = width_scale.unwrap_or(1.0);
            for g in &mut guesses[..first] {
                g.0 = self.palm_search(&mut g.1, field.as_ref(), ws)?;
                g.2 = (layout.quaternion().map(|i| g.1[i] * g.1[i]).sum::<f64>()).clamp(0.05, 20.0);
            }
            guesses[..first].sort_by(|a, b| b.0.total_cmp(&a.0));
        }
        let mut guesses = guesses.into_iter();
        let starts: Vec<(DVector<f64>, DMatrix<f64>)> = guesses
            .by_ref()
            .take(refined)
            .map(|(_, mean, scale)| {
                let cov = self.search_cov(&shape_at(scale).cov, scale);
                (mean, cov)
            })
            .collect();
        let mut results = self.rough_poses(mask, features, &starts, &full)?;
        // Stable: of equal costs the first guess wins, as it did.
        results.sort_by(|a, b| a.best().cost.total_cmp(&b.best().cost));
        // The other tracks need distinct starts: refined guesses whose beliefs project onto
        // one pose (or its mirror) would be one track run twice. Further guesses are refined,
        // up to DISTINCT_SEARCH_FACTOR times the plain search's, until there are enough.
        let mut beliefs = results
            .iter()
            .map(|r| self.first_belief(&r.best().state, bounds.as_ref()))
            .collect::<Result<Vec<Gaussian>>>()?;
        let mut distinct = self.distinct_states(beliefs.iter().map(|b| &b.mean), avoid)?;
        if (wanted > 1 || !avoid.is_empty()) && init.finger_grid {
            let mut budget = refined * (DISTINCT_SEARCH_FACTOR - 1);
            while distinct.len() < wanted && budget > 0 {
                let Some((_, mean, scale)) = guesses.next() else { break };
                budget -= 1;
                let cov = self.search_cov(&shape_at(scale).cov, scale);
                let r = rough_pose(mask, features, &self.model, &mean, &cov, &full, &mut self.workspace)?;
                let belief = self.first_belief(&r.best().state, bounds.as_ref())?;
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

    /// [`Pipeline::belief_around`] `state`; with `bounds` (the first frame's opt-in
    /// [`InitConfig::shape_from_silhouette`]) its shape cut by the silhouette's sizes at
    /// `state`'s scale.
    fn first_belief(&self, state: &DVector<f64>, bounds: Option<&SilhouetteBounds>) -> Result<Gaussian> {
        let belief = self.belief_around(state)?;
        Ok(match bounds {
            Some(b) => {
                let scale: f64 = self.model.layout().quaternion().map(|i| state[i] * state[i]).sum();
                b.cut(&self.model, &self.constraints, &belief, scale)
            }
            None => belief,
        })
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

    /// The rough stage from each of `starts` (mean, covariance), in their order, in parallel
    /// on the calling rayon pool: the last on this pipeline's workspace, which it leaves
    /// prepared for `mask` as a run one after another would, the others each on a copy of
    /// it. Every call prepares its workspace for the mask afresh, so the results are those of
    /// the calls one after another.
    ///
    /// # Errors
    /// [`rough_pose`]'s.
    fn rough_poses(
        &mut self,
        mask: &Mask,
        features: &Features,
        starts: &[(DVector<f64>, DMatrix<f64>)],
        config: &RoughConfig,
    ) -> Result<Vec<RoughResult>> {
        let Some(((last_mean, last_cov), rest)) = starts.split_last() else { return Ok(Vec::new()) };
        let Self { model, workspace, .. } = self;
        let model: &HandModel = model;
        let copy: RoughWorkspace = workspace.clone();
        let (results, last) = rayon::join(
            || {
                rest.par_iter()
                    .with_max_len(1)
                    .map_init(
                        || copy.clone(),
                        |own, (mean, cov)| rough_pose(mask, features, model, mean, cov, config, own),
                    )
                    .collect::<Result<Vec<RoughResult>>>()
            },
            || rough_pose(mask, features, model, last_mean, last_cov, config, workspace),
        );
        // The first failure in the order of `starts`, as one after another would stop at.
        let mut results = results?;
        results.push(last?);
        Ok(results)
    }

    /// [`Pipeline::finger_grid`] of every guess, in parallel on the calling rayon pool, each
    /// task with its own copy of the workspace as the last rough-stage call prepared it for
    /// this mask. A guess's grid reads only the prepared silhouette (the scorer's scratch
    /// buffers and its evaluation count, which every rough-stage call resets, do not enter
    /// an overlap), so the guesses end as they do one after another on one workspace.
    fn finger_grids(&mut self, guesses: &mut [(f64, DVector<f64>, f64)], width_scale: f64) {
        let Self { model, constraints, config, workspace, .. } = self;
        let grid = FingerGrid { model, constraints, flexion_steps: config.init.flexion_steps };
        let prepared: &RoughWorkspace = workspace;
        guesses.par_iter_mut().with_max_len(1).for_each_init(
            || prepared.clone(),
            |own, g| g.0 = grid.search(&mut g.1, |x| own.iou_of(model, x, width_scale).unwrap_or(0.0)),
        );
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
        let gate = self.fit_settings().max_distance_px;
        let fit = |x: &[f64]| outline_fit(&self.model, field, x, width_scale, gate).ok().flatten();
        -grid.search(x, |x| fit(x).map_or(f64::NEG_INFINITY, |f| -f))
    }

    /// [`InitConfig::palm_search`] on `x`: [`PALM_ROUNDS`] rounds of the palm's coordinate
    /// moves, each followed by the finger grid from the moved palm, scored as the grid is
    /// ([`GridScore`]: the overlap of the last rough-stage call's silhouette, or, with
    /// `field`, minus the outline fit). Returns the final score.
    pub(super) fn palm_search(
        &mut self,
        x: &mut DVector<f64>,
        field: Option<&Arc<SilhouetteField>>,
        width_scale: f64,
    ) -> Result<f64> {
        let gate = self.fit_settings().max_distance_px;
        let mut best = f64::NEG_INFINITY;
        for round in 0..PALM_ROUNDS {
            let search = PalmSearch { layout: self.model.layout(), constraints: &self.constraints };
            match field {
                Some(field) => {
                    let fit = |x: &[f64]| outline_fit(&self.model, field, x, width_scale, gate).ok().flatten();
                    search.round(x, round, |x| fit(x).map_or(f64::NEG_INFINITY, |f| -f))?;
                    best = -self.finger_grid_outline(x, field, width_scale);
                }
                None => {
                    let Self { model, workspace, .. } = self;
                    search.round(x, round, |x| workspace.iou_of(model, x, width_scale).unwrap_or(0.0))?;
                    best = self.finger_grid(x, width_scale);
                }
            }
        }
        Ok(best)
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
