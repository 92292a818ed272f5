//! Multiple hypotheses (paper §5): spawning depth-mirrored poses, rejection, survivor
//! truncation, weighting, merging, pruning and the cap.

use super::ambiguity::{segment_ambiguity, SegmentAmbiguity, MIN_MIRROR_ANGLE};
use super::{fixed_scale, update, Hypothesis, HypothesisEvent, LimitFeedback, Tracker};
use crate::error::Result;
use crate::measurement::Residuals;
use crate::model::HandModel;
use crate::observation::Observation;

/// The most ambiguous observed segment of a hypothesis, if any is below `threshold`.
fn most_ambiguous(model: &HandModel, x: &[f64], obs: &Observation, threshold: f64) -> Option<SegmentAmbiguity> {
    let mut best: Option<SegmentAmbiguity> = None;
    for f in 0..model.finger_count() {
        for j in 1..=3 {
            let seen =
                obs.joints.get(f).is_some_and(|js| js[j].is_some()) || obs.axes.get(f).is_some_and(|a| a[j].is_some());
            if !seen {
                continue;
            }
            if let Some(a) = segment_ambiguity(model, x, f, j) {
                if a.kappa < threshold
                    && a.mirror_delta.abs() >= MIN_MIRROR_ANGLE
                    && best.is_none_or(|b| a.kappa < b.kappa)
                {
                    best = Some(a);
                }
            }
        }
    }
    best
}

/// Largest per-entry difference between two means in pooled standard deviations.
fn normalised_distance(a: &Hypothesis, b: &Hypothesis) -> f64 {
    let mut worst = 0.0f64;
    for i in 0..a.mean.len() {
        let pooled = (0.5 * (a.cov[(i, i)] + b.cov[(i, i)])).max(f64::MIN_POSITIVE).sqrt();
        worst = worst.max((a.mean[i] - b.mean[i]).abs() / pooled);
    }
    worst
}

impl Tracker {
    fn spawn_from(&mut self, parent: usize) -> Hypothesis {
        let id = self.next_id;
        self.next_id += 1;
        let mut h = match self.spare.pop() {
            Some(mut h) => {
                h.copy_from(&self.hyps[parent]);
                h
            }
            None => self.hyps[parent].clone(),
        };
        h.id = id;
        h
    }

    fn retire(&mut self, index: usize) {
        let h = self.hyps.swap_remove(index);
        self.spare.push(h);
    }

    pub(super) fn update_hypotheses(&mut self, obs: &Observation, extra: Option<&dyn Residuals>) -> Result<()> {
        let cfg = self.config;
        let l = self.layout;
        if cfg.max_hypotheses > 1 {
            let n = self.hyps.len();
            for hi in 0..n {
                if self.hyps.len() >= cfg.max_hypotheses {
                    break;
                }
                let Some(amb) =
                    most_ambiguous(&self.model, self.hyps[hi].mean.as_slice(), obs, cfg.ambiguity_threshold)
                else {
                    continue;
                };
                let mut child = self.spawn_from(hi);
                let ti = l.theta(amb.finger, amb.joint);
                child.mean[ti] += amb.mirror_delta;
                child.mean[l.vel(ti)] = -child.mean[l.vel(ti)];
                if self.hyps.iter().any(|h| normalised_distance(h, &child) < cfg.merge_distance) {
                    self.spare.push(child);
                    continue;
                }
                child.prior_mean.copy_from(&child.mean);
                self.events.push(HypothesisEvent::Created {
                    parent: self.hyps[hi].id,
                    child: child.id,
                    finger: amb.finger,
                    joint: amb.joint,
                });
                self.hyps.push(child);
            }
        }
        for hi in 0..self.hyps.len() {
            self.linearisation_point(hi)?;
            let h = &mut self.hyps[hi];
            let out = update::ekf_update(
                &self.model,
                obs,
                extra,
                &cfg.obs_noise,
                cfg.update,
                cfg.robust_threshold,
                &self.lin_mean,
                &mut h.mean,
                &mut h.cov,
                &mut self.upd_ws,
                cfg.fixed_scale.is_none(),
                cfg.curvature_inflation,
                &self.folds,
                cfg.skip,
            )?;
            if let Some(s0) = cfg.fixed_scale {
                fixed_scale::enforce_fixed_scale(&mut h.mean, &mut h.cov, &l, s0);
            }
            h.log_weight += out.log_likelihood;
            h.log_likelihood = out.log_likelihood;
            h.skipped = out.skipped;
            h.iterations = out.iterations;
        }
        if self.hyps.len() > 1 {
            self.reject_violators();
            for h in &mut self.hyps {
                // Survivors are cut like predictions: every frame by `every`, and by the
                // constraints their mean violates.
                let violated = (cfg.pose_limits != LimitFeedback::EveryFrame).then_some(&self.violated);
                super::cut_recursion(
                    h,
                    true,
                    &self.every,
                    violated,
                    cfg.pose_limits == LimitFeedback::WhenMostlyOutside,
                    cfg.skip,
                    &mut self.trunc_ws,
                    &mut self.scratch_acted,
                    cfg.fixed_scale.is_none().then_some(&l),
                    &mut self.upd_ws,
                )?;
                for a in &h.acted_after {
                    h.log_weight += crate::truncnorm::log_normal_mass(a.alpha, a.beta);
                }
            }
            self.merge_prune_cap();
        }
        self.normalise_weights();
        Ok(())
    }

    /// Rejects hypotheses whose mean lies more than `reject_threshold` std outside a
    /// constraint, as long as at least one hypothesis survives.
    fn reject_violators(&mut self) {
        let c_rej = self.config.reject_threshold;
        let worst_violation = |h: &Hypothesis| -> Option<(usize, f64)> {
            let mut worst: Option<(usize, f64)> = None;
            for (k, c) in self.dynamic.set.iter().enumerate().map(|(k, c)| (self.dynamic.index[k], c)) {
                let mut var = 0.0;
                for (i, a) in c.terms() {
                    for (j, b) in c.terms() {
                        var += a * b * h.cov[(i, j)];
                    }
                }
                let sigma = var.max(f64::MIN_POSITIVE).sqrt();
                let v = c.value(h.mean.as_slice());
                let out = ((c.lower - v) / sigma).max((v - c.upper) / sigma);
                if out > c_rej && worst.is_none_or(|w| out > w.1) {
                    worst = Some((k, out));
                }
            }
            worst
        };
        let verdicts: Vec<Option<(usize, f64)>> = self.hyps.iter().map(worst_violation).collect();
        if verdicts.iter().all(Option::is_some) {
            return;
        }
        for i in (0..self.hyps.len()).rev() {
            if let Some((k, _)) = verdicts[i] {
                self.events.push(HypothesisEvent::Rejected { id: self.hyps[i].id, constraint: k });
                self.retire(i);
            }
        }
    }

    fn merge_prune_cap(&mut self) {
        let cfg = self.config;
        self.sort_by_weight();
        // Merge near-duplicates into the more probable one, by moment matching.
        let mut i = 0;
        while i < self.hyps.len() {
            let mut j = i + 1;
            while j < self.hyps.len() {
                if normalised_distance(&self.hyps[i], &self.hyps[j]) < cfg.merge_distance {
                    let (kept, absorbed) = (self.hyps[i].id, self.hyps[j].id);
                    let (lo, hi) = self.hyps.split_at_mut(j);
                    merge_into(&mut lo[i], &hi[0]);
                    self.events.push(HypothesisEvent::Merged { kept, absorbed });
                    let h = self.hyps.remove(j);
                    self.spare.push(h);
                } else {
                    j += 1;
                }
            }
            i += 1;
        }
        self.normalise_weights();
        let total: f64 = self.hyps.iter().map(|h| h.log_weight.exp()).sum();
        let mut k = self.hyps.len();
        while k > 1 {
            k -= 1;
            if k >= cfg.max_hypotheses || self.hyps[k].log_weight.exp() / total < cfg.prune_weight {
                self.events.push(HypothesisEvent::Dropped { id: self.hyps[k].id });
                let h = self.hyps.remove(k);
                self.spare.push(h);
            }
        }
    }

    fn sort_by_weight(&mut self) {
        self.hyps.sort_unstable_by(|a, b| b.log_weight.total_cmp(&a.log_weight));
    }

    fn normalise_weights(&mut self) {
        self.sort_by_weight();
        let top = self.hyps[0].log_weight;
        if top.is_finite() {
            for h in &mut self.hyps {
                h.log_weight -= top;
            }
        }
    }
}

/// Moment-matched merge of `b` into `a` (weights from their log weights).
fn merge_into(a: &mut Hypothesis, b: &Hypothesis) {
    let top = a.log_weight.max(b.log_weight);
    let (wa, wb) = ((a.log_weight - top).exp(), (b.log_weight - top).exp());
    let w = wa + wb;
    let (fa, fb) = (wa / w, wb / w);
    let d = a.mean.len();
    let diff = &a.mean - &b.mean;
    for j in 0..d {
        for i in 0..d {
            a.cov[(i, j)] = fa * a.cov[(i, j)] + fb * b.cov[(i, j)] + fa * fb * diff[i] * diff[j];
        }
    }
    a.mean = &a.mean * fa + &b.mean * fb;
    a.log_weight = top + w.ln();
}
