//! The first frame: pose guesses from the features, the full rough search, and the prior
//! around the chosen pose.

use handfit_core::gaussian::Gaussian;
use handfit_core::prior::RoughPrior;
use nalgebra::{DMatrix, DVector, UnitQuaternion, Vector3};

use crate::error::{Result, VisionError};
use crate::features::Features;
use crate::mask::Mask;
use crate::rough::{rough_pose, RoughConfig, RoughResult};

use super::Pipeline;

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
        let mut distinct = self.distinct_states(beliefs.iter().map(|b| &b.mean))?;
        if wanted > 1 && init.finger_grid {
            let mut budget = refined * (DISTINCT_SEARCH_FACTOR - 1);
            while distinct.len() < wanted && budget > 0 {
                let Some((_, mean, scale)) = guesses.next() else { break };
                budget -= 1;
                let cov = self.search_cov(&shape_cov, scale);
                let r = rough_pose(mask, features, &self.model, &mean, &cov, &full, &mut self.workspace)?;
                let belief = self.belief_around(&r.best().state)?;
                let kept: Vec<&DVector<f64>> = distinct.iter().map(|&k| &beliefs[k].mean).collect();
                if self.is_distinct(&belief.mean, &kept)? {
                    distinct.push(results.len());
                }
                results.push(r);
                beliefs.push(belief);
            }
        }
        let best_index = distinct.first().copied().ok_or(VisionError::InvalidConfig {
            field: "init.rolls",
            value: "[]".into(),
            reason: "at least one roll is needed to initialise from a frame",
        })?;
        if tracks > 1 && self.start.is_none() {
            // The best distinct ones, in order of cost.
            let mut others: Vec<usize> = distinct[1..].to_vec();
            others.sort_by(|&a, &b| results[a].best().cost.total_cmp(&results[b].best().cost));
            self.candidates = others.into_iter().take(tracks - 1).map(|k| beliefs[k].clone()).collect();
        }
        Ok((results.swap_remove(best_index), beliefs.swap_remove(best_index)))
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
        let layout = self.model.layout();
        let steps = self.config.init.flexion_steps.max(2);
        let values = |i: usize, n: usize, fallback: (f64, f64)| -> Vec<f64> {
            let (mut lo, mut hi) = self.constraints.entry_bounds(i);
            if !(lo.is_finite() && hi.is_finite()) {
                (lo, hi) = fallback;
            }
            (0..n).map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64).collect()
        };
        let mut best = self.workspace.iou_of(&self.model, x.as_slice(), width_scale).unwrap_or(0.0);
        for _ in 0..2 {
            for f in 0..layout.fingers() {
                let (i0, i1, i2, i3) = (layout.theta(f, 0), layout.theta(f, 1), layout.theta(f, 2), layout.theta(f, 3));
                let flex = (0.0, std::f64::consts::FRAC_PI_2);
                let abd = values(i0, 3, (-15f64.to_radians(), 15f64.to_radians()));
                let prox = values(i1, steps, flex);
                let dist = values(i2, steps, flex);
                let keep = [x[i0], x[i1], x[i2], x[i3]];
                let mut chosen = keep;
                for &a in &abd {
                    for &p in &prox {
                        for &d in &dist {
                            x[i0] = a;
                            x[i1] = p;
                            x[i2] = d;
                            x[i3] = d;
                            let iou = self.workspace.iou_of(&self.model, x.as_slice(), width_scale).unwrap_or(0.0);
                            if iou > best {
                                best = iou;
                                chosen = [a, p, d, d];
                            }
                        }
                    }
                }
                [x[i0], x[i1], x[i2], x[i3]] = chosen;
            }
        }
        best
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
