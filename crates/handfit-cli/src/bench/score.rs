//! The scale-free length figures of one tracked sequence against its truth, the choice of
//! labelling (identity or mirrored truth, DESIGN.md §7), and the summary over a model's
//! sequences.

use handfit::core::measurement::project;
use handfit::core::mirror::{mirror_pairing, mirror_state};
use handfit::core::model::HandModel;
use handfit::core::observation::{Observation, PointObs};
use serde::Serialize;

use crate::record::{TrackRecord, TruthRecord};

/// Frames before this index are left out of the ±2σ coverage (the start-up transient);
/// a sequence of fewer than twice as many frames starts at its half instead.
pub const COVERAGE_FROM_FRAME: usize = 10;

/// A final worst error at most this (px) counts as "within" in the summary.
pub const GOOD_WORST_PX: f64 = 3.0;

/// A final worst error beyond this (px) counts as "beyond" in the summary.
pub const BAD_WORST_PX: f64 = 10.0;

/// Every projected joint of the estimate (wrist, knuckles, finger joints, tips) within this
/// distance (px) of the truth's projection counts as an accurate frame. The target it
/// measures: the first-frame search puts every projected joint within 10 px of the truth
/// (about a finger's width at the scales of the fixtures, so no joint is on a neighbouring
/// finger or off the hand), or the track gets there within [`ACCURATE_BY_FRAME`] frames.
pub const ACCURATE_JOINT_PX: f64 = 10.0;

/// The last frame (0-based) at which an accurate frame still counts: the target allows the
/// track five frames after the first-frame search to settle, fewer than the
/// [`COVERAGE_FROM_FRAME`] of start-up transient the coverage leaves out.
pub const ACCURATE_BY_FRAME: usize = 5;

/// How the truth's fingers are matched with the track's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Labelling {
    /// Finger f of the track is finger f of the truth.
    Identity,
    /// The truth mirrored (`handfit_core::mirror::mirror_state`): finger f of the track is
    /// the truth's mirror partner of f.
    Mirrored,
}

impl Labelling {
    /// The truth finger compared with track finger `f` (`pair` from [`mirror_pairing`]).
    pub fn truth_finger(self, f: usize, pair: Option<&[usize]>) -> usize {
        match (self, pair) {
            (Labelling::Mirrored, Some(p)) => p[f],
            _ => f,
        }
    }
    /// The name used in tables.
    pub fn name(self) -> &'static str {
        match self {
            Labelling::Identity => "identity",
            Labelling::Mirrored => "mirrored",
        }
    }
}

/// How a sequence's labelling is chosen (`--labelling`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum LabellingRule {
    /// The labelling with the smaller final worst link-length error.
    Lengths,
    /// The labelling whose projected truth the observed fingertips (or, with none, the
    /// axes' angles) lie nearer, by their median error over the sequence.
    Observations,
}

/// The scale-free link-length figures of one sequence (px as seen, `s·r`).
#[derive(Debug, Clone, Serialize)]
pub struct LengthScore {
    /// The labelling every figure of the sequence uses (the one with the smaller
    /// `final_worst_px`; always identity for a model without mirror).
    pub labelling: Labelling,
    /// Largest |s·r − truth s·r| over the link lengths r_f_k (not the palm) at the last frame.
    pub final_worst_px: f64,
    /// Mean of the same.
    pub final_mean_px: f64,
    /// The signed errors s·r − truth s·r at the last frame, link by link (`r_0_1`, `r_0_2`,
    /// `r_0_3`, `r_1_1`, …; the truth's fingers relabelled as `labelling` says): where
    /// the worst error is a bias of one kind of link, the sign shows it.
    pub final_signed_px: Vec<f64>,
    /// The final worst error under the labelling not chosen (NaN for a model without
    /// mirror): close to `final_worst_px` when the truth's mirrored fingers have nearly the
    /// same lengths, and then the choice says little about which finger is which.
    pub other_labelling_worst_px: f64,
    /// First frame of the coverage: [`COVERAGE_FROM_FRAME`], or half the frames of a
    /// shorter sequence.
    pub coverage_from_frame: usize,
    /// Link-length entries with |error| ≤ 2σ over frames ≥ `coverage_from_frame` (pooled
    /// over links and frames).
    pub covered: usize,
    /// Entries counted for `covered`.
    pub coverage_entries: usize,
    /// `covered / coverage_entries`.
    pub coverage_2sigma: f64,
    /// Mean over the links of the std of s·r at the first frame (px).
    pub std_first_px: f64,
    /// The same at the last frame (px).
    pub std_last_px: f64,
    /// `std_last_px / std_first_px`.
    pub std_ratio: f64,
}

/// Link names `r_f_k` of a model, finger by finger.
fn link(f: usize, k: usize) -> String {
    format!("r_{f}_{k}")
}

fn sf_of(rec: &TrackRecord, name: &str) -> Option<[f64; 2]> {
    rec.scale_free.get(name).copied()
}

fn truth_sf(t: &TruthRecord, name: &str) -> Option<f64> {
    t.scale_free.get(name).copied()
}

/// Final-frame signed errors s·r − truth of every link under `labelling`, finger by finger.
fn final_errors(
    model: &HandModel,
    pair: Option<&[usize]>,
    track: &[TrackRecord],
    truth: &[TruthRecord],
    labelling: Labelling,
) -> Option<Vec<f64>> {
    let (rec, t) = (track.last()?, truth.last()?);
    let mut out = Vec::new();
    for f in 0..model.finger_count() {
        let g = labelling.truth_finger(f, pair);
        for k in 1..=3 {
            out.push(sf_of(rec, &link(f, k))?[0] - truth_sf(t, &link(g, k))?);
        }
    }
    Some(out)
}

/// Scores `track` against `truth` (the truth record of each track frame, same order) in
/// the labelling `forced`, or with `None` in the labelling with the smaller final worst
/// error. `None` if a link length is missing from a record.
pub fn score_lengths(
    model: &HandModel,
    track: &[TrackRecord],
    truth: &[TruthRecord],
    forced: Option<Labelling>,
) -> Option<LengthScore> {
    let pair = mirror_pairing(model);
    let pair = pair.as_deref();
    let worst = |e: &[f64]| e.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let mut labelling = Labelling::Identity;
    let mut errors = final_errors(model, pair, track, truth, Labelling::Identity)?;
    let mut other_labelling_worst_px = f64::NAN;
    if pair.is_some() {
        let mirrored = final_errors(model, pair, track, truth, Labelling::Mirrored)?;
        other_labelling_worst_px = worst(&mirrored);
        let mirror = match forced {
            Some(l) => l == Labelling::Mirrored,
            None => worst(&mirrored) < worst(&errors),
        };
        if mirror {
            labelling = Labelling::Mirrored;
            other_labelling_worst_px = worst(&errors);
            errors = mirrored;
        }
    }
    let (mut covered, mut entries) = (0, 0);
    let coverage_from_frame = COVERAGE_FROM_FRAME.min(track.len() / 2);
    for (rec, t) in track.iter().zip(truth).skip(coverage_from_frame) {
        for f in 0..model.finger_count() {
            let g = labelling.truth_finger(f, pair);
            for k in 1..=3 {
                let [m, s] = sf_of(rec, &link(f, k))?;
                let x = truth_sf(t, &link(g, k))?;
                entries += 1;
                covered += usize::from((m - x).abs() <= 2.0 * s);
            }
        }
    }
    let mean_std = |rec: &TrackRecord| -> Option<f64> {
        let mut sum = 0.0;
        let mut n = 0;
        for f in 0..model.finger_count() {
            for k in 1..=3 {
                sum += sf_of(rec, &link(f, k))?[1];
                n += 1;
            }
        }
        Some(sum / f64::from(n.max(1)))
    };
    let std_first_px = mean_std(track.first()?)?;
    let std_last_px = mean_std(track.last()?)?;
    Some(LengthScore {
        labelling,
        final_worst_px: worst(&errors),
        final_mean_px: errors.iter().map(|v| v.abs()).sum::<f64>() / errors.len().max(1) as f64,
        final_signed_px: errors,
        other_labelling_worst_px,
        coverage_from_frame,
        covered,
        coverage_entries: entries,
        coverage_2sigma: covered as f64 / entries as f64,
        std_first_px,
        std_last_px,
        std_ratio: std_last_px / std_first_px,
    })
}

/// The median of `v` (NaN when empty).
pub fn median(v: &[f64]) -> f64 {
    quantile(v, 0.5)
}

/// The `p` quantile of `v` (linear between order statistics; NaN when empty).
pub fn quantile(v: &[f64], p: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let pos = p.clamp(0.0, 1.0) * (s.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    s[lo] + (s[hi] - s[lo]) * (pos - lo as f64)
}

/// How soon a track is accurate: frames 0 to [`ACCURATE_BY_FRAME`] (as far as tracked)
/// scored by the largest distance between a projected joint of the estimate and of the
/// truth.
#[derive(Debug, Clone, Serialize)]
pub struct EarlyAccuracy {
    /// The first of those frames at which every projected joint lies within
    /// [`ACCURATE_JOINT_PX`] of the truth's projection; `None` if none does.
    pub accurate_frame: Option<usize>,
    /// Per frame from 0: the largest joint distance (px), in the labelling nearer the
    /// estimate at that frame (DESIGN.md §7: each silhouette is explained exactly by either).
    pub early_joint_px: Vec<f64>,
}

impl EarlyAccuracy {
    /// The figures of the per-frame largest joint distances `worst` (frame 0 first; only
    /// frames up to [`ACCURATE_BY_FRAME`] are kept).
    pub fn from_worst(worst: &[f64]) -> Self {
        let early_joint_px: Vec<f64> = worst.iter().copied().take(ACCURATE_BY_FRAME + 1).collect();
        let accurate_frame = early_joint_px.iter().position(|w| *w <= ACCURATE_JOINT_PX);
        EarlyAccuracy { accurate_frame, early_joint_px }
    }
}

/// The per-frame largest joint distances of the first frames of a track, in both
/// labellings, before the sequence's labelling is chosen.
#[derive(Debug, Clone, Default)]
pub struct EarlyJoints {
    /// Per frame: the largest joint distance against the truth as it is.
    pub identity: Vec<f64>,
    /// Per frame: the same against the mirrored truth (empty for a model without mirror).
    pub mirrored: Vec<f64>,
}

impl EarlyJoints {
    /// Adds one frame (only frames up to [`ACCURATE_BY_FRAME`] are kept): the estimate's
    /// state `estimate` against the truth's state `truth`, both in the layout of `model`.
    ///
    /// # Errors
    /// A state of the wrong size or one that cannot be projected.
    pub fn push(&mut self, model: &HandModel, estimate: &[f64], truth: &[f64]) -> anyhow::Result<()> {
        if self.identity.len() > ACCURATE_BY_FRAME {
            return Ok(());
        }
        self.identity.push(joint_distance(model, estimate, truth, Labelling::Identity)?);
        if mirror_pairing(model).is_some() {
            self.mirrored.push(joint_distance(model, estimate, truth, Labelling::Mirrored)?);
        }
        Ok(())
    }

    /// The early accuracy, each frame in the labelling nearer the estimate there (identity
    /// for a model without mirror). Not the sequence's labelling, which the final frame
    /// chooses: a track may settle on the other one later (through a restart or a jump),
    /// and where the two fingers' lengths are alike the final lengths choose it arbitrarily,
    /// while how soon the first frames found the hand is a property of those frames.
    pub fn accuracy(&self) -> EarlyAccuracy {
        if self.mirrored.is_empty() {
            return EarlyAccuracy::from_worst(&self.identity);
        }
        let nearer: Vec<f64> = self.identity.iter().zip(&self.mirrored).map(|(a, b)| a.min(*b)).collect();
        EarlyAccuracy::from_worst(&nearer)
    }
}

/// The largest distance (px) between a projected joint (wrist, knuckles, finger joints,
/// tips; DESIGN.md §4) of the state `estimate` and of the state `truth` in `labelling`
/// (the truth mirrored with `handfit_core::mirror::mirror_state` for
/// [`Labelling::Mirrored`]).
///
/// # Errors
/// A state of the wrong size, a mirrored labelling for a model without mirror, a state
/// that cannot be projected.
pub fn joint_distance(model: &HandModel, estimate: &[f64], truth: &[f64], labelling: Labelling) -> anyhow::Result<f64> {
    let truth = match labelling {
        Labelling::Identity => truth.to_vec(),
        Labelling::Mirrored => mirror_state(model, truth)?,
    };
    Ok(worst_joint_distance(&project(model, estimate)?, &project(model, &truth)?))
}

/// The largest distance (px) between corresponding projected points (wrist, every joint of
/// every finger) of two projections of the same model; infinite if one lacks a point the
/// other has.
pub fn worst_joint_distance(a: &Observation, b: &Observation) -> f64 {
    let dist = |p: Option<PointObs>, q: Option<PointObs>| match (p, q) {
        (Some(p), Some(q)) => (p.u - q.u).hypot(p.v - q.v),
        (None, None) => 0.0,
        _ => f64::INFINITY,
    };
    let mut worst = dist(a.wrist, b.wrist);
    for (ja, jb) in a.joints.iter().zip(&b.joints) {
        for (p, q) in ja.iter().zip(jb) {
            worst = worst.max(dist(*p, *q));
        }
    }
    if a.joints.len() != b.joints.len() {
        worst = f64::INFINITY;
    }
    worst
}

/// What the summary needs of one sequence.
#[derive(Debug, Clone, Copy)]
pub struct SummaryInput<'a> {
    /// Its length figures.
    pub lengths: &'a LengthScore,
    /// Frames with a restart.
    pub restarts: usize,
    /// Its first accurate frame ([`EarlyAccuracy::accurate_frame`]).
    pub accurate_frame: Option<usize>,
}

/// The figures of one model over its sequences.
#[derive(Debug, Clone, Serialize)]
pub struct ModelSummary {
    /// Model name.
    pub model: String,
    /// Sequences of this model.
    pub sequences: usize,
    /// Median over the sequences of the final worst link error (px).
    pub median_worst_px: f64,
    /// Mean of the same (px).
    pub mean_worst_px: f64,
    /// Sequences whose final worst error is at most [`GOOD_WORST_PX`].
    pub within_3px: usize,
    /// Sequences whose final worst error is beyond [`BAD_WORST_PX`].
    pub beyond_10px: usize,
    /// ±2σ coverage pooled over the sequences' links and frames ≥ [`COVERAGE_FROM_FRAME`].
    pub coverage_2sigma: f64,
    /// Mean number of restarts per sequence.
    pub mean_restarts: f64,
    /// Mean over the sequences of the final/first std ratio.
    pub mean_std_ratio: f64,
    /// Sequences whose frame 0 is accurate (every projected joint within
    /// [`ACCURATE_JOINT_PX`] of the truth's).
    pub accurate_at_frame_0: usize,
    /// Sequences accurate at some frame up to [`ACCURATE_BY_FRAME`].
    pub accurate_by_frame_5: usize,
}

/// Summarises the sequences of one model.
pub fn summarise(model: &str, seqs: &[SummaryInput<'_>]) -> ModelSummary {
    let worst: Vec<f64> = seqs.iter().map(|s| s.lengths.final_worst_px).collect();
    let n = seqs.len().max(1) as f64;
    let covered: usize = seqs.iter().map(|s| s.lengths.covered).sum();
    let entries: usize = seqs.iter().map(|s| s.lengths.coverage_entries).sum();
    ModelSummary {
        model: model.to_string(),
        sequences: seqs.len(),
        median_worst_px: median(&worst),
        mean_worst_px: worst.iter().sum::<f64>() / n,
        within_3px: worst.iter().filter(|w| **w <= GOOD_WORST_PX).count(),
        beyond_10px: worst.iter().filter(|w| **w > BAD_WORST_PX).count(),
        coverage_2sigma: covered as f64 / entries as f64,
        mean_restarts: seqs.iter().map(|s| s.restarts as f64).sum::<f64>() / n,
        mean_std_ratio: seqs.iter().map(|s| s.lengths.std_ratio).sum::<f64>() / n,
        accurate_at_frame_0: seqs.iter().filter(|s| s.accurate_frame == Some(0)).count(),
        accurate_by_frame_5: seqs.iter().filter(|s| s.accurate_frame.is_some()).count(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(quantile(&[0.0, 10.0], 0.95), 9.5);
        assert!(median(&[]).is_nan());
    }

    /// A two-finger state at the image centre, fingers bent differently so that the
    /// mirrored labelling differs from the identity.
    fn two_finger_state() -> (HandModel, Vec<f64>) {
        let model = HandModel::two_finger();
        let l = model.layout();
        let mut x = vec![0.0; l.dim()];
        x[l.tx()] = 160.0;
        x[l.ty()] = 150.0;
        x[l.q(0)] = 0.8f64.sqrt();
        for (f, angles) in [(0, [0.2, 0.3, 0.5, 0.2]), (1, [-0.05, 0.9, 0.2, 0.6])] {
            for (j, a) in angles.into_iter().enumerate() {
                x[l.theta(f, j)] = a;
            }
        }
        let shape = handfit::core::sim::paper_hand_shape(35.0).expect("shape");
        for (i, v) in l.shape().zip(shape) {
            x[i] = v;
        }
        (model, x)
    }

    #[test]
    fn a_track_on_the_truth_is_accurate_at_frame_0_and_one_shifted_past_the_bound_never() {
        let (model, truth) = two_finger_state();
        let l = model.layout();
        let shifted = |dx: f64, dy: f64| {
            let mut x = truth.clone();
            x[l.tx()] += dx;
            x[l.ty()] += dy;
            x
        };
        let mut on = EarlyJoints::default();
        let mut off = EarlyJoints::default();
        let mut near = EarlyJoints::default();
        for _ in 0..=ACCURATE_BY_FRAME + 2 {
            on.push(&model, &truth, &truth).expect("frame");
            off.push(&model, &shifted(0.0, ACCURATE_JOINT_PX + 1.0), &truth).expect("frame");
            near.push(&model, &shifted(0.6 * ACCURATE_JOINT_PX, 0.6 * ACCURATE_JOINT_PX), &truth).expect("frame");
        }
        let a = on.accuracy();
        assert_eq!(a.accurate_frame, Some(0));
        assert_eq!(a.early_joint_px.len(), ACCURATE_BY_FRAME + 1, "frames beyond the last allowed are not kept");
        assert!(a.early_joint_px.iter().all(|&w| w < 1e-9), "{:?}", a.early_joint_px);
        // A shift moves every projected point by it: 11 px is out, 0.6·√2 of the bound in.
        let a = off.accuracy();
        assert_eq!(a.accurate_frame, None);
        assert!(a.early_joint_px.iter().all(|&w| (w - ACCURATE_JOINT_PX - 1.0).abs() < 1e-9));
        assert_eq!(near.accuracy().accurate_frame, Some(0));
        // A track that gets there at frame 3 counts at frame 3; one that gets there after
        // the last allowed frame does not count.
        let mut late = EarlyJoints::default();
        for k in 0..=ACCURATE_BY_FRAME + 1 {
            let x = if k >= 3 { truth.clone() } else { shifted(3.0 * ACCURATE_JOINT_PX, 0.0) };
            late.push(&model, &x, &truth).expect("frame");
        }
        assert_eq!(late.accuracy().accurate_frame, Some(3));
        let mut too_late = EarlyJoints::default();
        for k in 0..=ACCURATE_BY_FRAME + 1 {
            let x = if k > ACCURATE_BY_FRAME { truth.clone() } else { shifted(3.0 * ACCURATE_JOINT_PX, 0.0) };
            too_late.push(&model, &x, &truth).expect("frame");
        }
        assert_eq!(too_late.accuracy().accurate_frame, None);
    }

    #[test]
    fn each_early_frame_is_scored_in_the_labelling_nearer_the_estimate() {
        let (model, truth) = two_finger_state();
        let mirrored = mirror_state(&model, &truth).expect("mirror");
        // Frame 0 on the mirrored truth, frame 1 on the truth itself: both accurate.
        let mut early = EarlyJoints::default();
        early.push(&model, &mirrored, &truth).expect("frame");
        early.push(&model, &truth, &truth).expect("frame");
        assert!(early.identity[0] > ACCURATE_JOINT_PX, "the fingers differ: {:?}", early.identity);
        assert!(early.mirrored[1] > ACCURATE_JOINT_PX, "the fingers differ: {:?}", early.mirrored);
        let a = early.accuracy();
        assert_eq!(a.accurate_frame, Some(0));
        assert!(a.early_joint_px.iter().all(|d| *d < 1e-6), "{:?}", a.early_joint_px);
        // Off by more than the bound in both labellings is not accurate.
        let mut shifted = mirrored.clone();
        shifted[model.layout().tx()] += 2.0 * ACCURATE_JOINT_PX;
        let mut off = EarlyJoints::default();
        off.push(&model, &shifted, &truth).expect("frame");
        assert_eq!(off.accuracy().accurate_frame, None);
        // A model without mirror has one labelling; the mirrored one is refused.
        let five = HandModel::five_finger();
        let x = vec![0.0; five.layout().dim()];
        assert!(joint_distance(&five, &x, &x, Labelling::Mirrored).is_err());
    }

    #[test]
    fn the_summary_counts_sequences_accurate_at_frame_0_and_by_the_last_allowed_frame() {
        let lengths = LengthScore {
            labelling: Labelling::Identity,
            final_worst_px: 1.0,
            final_mean_px: 1.0,
            final_signed_px: vec![1.0],
            other_labelling_worst_px: f64::NAN,
            coverage_from_frame: COVERAGE_FROM_FRAME,
            covered: 1,
            coverage_entries: 1,
            coverage_2sigma: 1.0,
            std_first_px: 1.0,
            std_last_px: 1.0,
            std_ratio: 1.0,
        };
        let frames = [Some(0), Some(2), None, Some(0), Some(ACCURATE_BY_FRAME)];
        let seqs: Vec<SummaryInput<'_>> = frames
            .iter()
            .map(|&accurate_frame| SummaryInput { lengths: &lengths, restarts: 0, accurate_frame })
            .collect();
        let m = summarise("two_finger", &seqs);
        assert_eq!((m.accurate_at_frame_0, m.accurate_by_frame_5), (2, 4));
    }

    #[test]
    fn the_first_frame_within_the_bound_counts_and_only_up_to_the_last_allowed() {
        let bound = ACCURATE_JOINT_PX;
        let a = EarlyAccuracy::from_worst(&[bound + 5.0, bound + 0.1, bound, 1.0]);
        assert_eq!(a.accurate_frame, Some(2), "the bound itself is within");
        assert_eq!(EarlyAccuracy::from_worst(&[1.0, 50.0]).accurate_frame, Some(0));
        let mut late = vec![bound * 2.0; ACCURATE_BY_FRAME + 1];
        late.push(0.0);
        let a = EarlyAccuracy::from_worst(&late);
        assert_eq!(a.accurate_frame, None, "a frame after the last allowed does not count");
        assert_eq!(a.early_joint_px.len(), ACCURATE_BY_FRAME + 1);
        assert_eq!(EarlyAccuracy::from_worst(&[f64::NAN]).accurate_frame, None);
    }
}
