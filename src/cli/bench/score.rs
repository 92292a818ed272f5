//! The scale-free length figures of one tracked sequence against its truth, the choice of
//! labelling (identity or mirrored truth, DESIGN.md §7), and the summary over a model's
//! sequences.

use handfit::core::mirror::mirror_pairing;
use handfit::core::model::HandModel;
use serde::Serialize;

use crate::cli::record::{TrackRecord, TruthRecord};

/// Frames before this index are left out of the ±2σ coverage (the start-up transient);
/// a sequence of fewer than twice as many frames starts at its half instead.
pub const COVERAGE_FROM_FRAME: usize = 10;

/// A final worst error at most this (px) counts as "within" in the summary.
pub const GOOD_WORST_PX: f64 = 3.0;

/// A final worst error beyond this (px) counts as "beyond" in the summary.
pub const BAD_WORST_PX: f64 = 10.0;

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

/// Final-frame errors |s·r − truth| of every link under `labelling`.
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
            out.push((sf_of(rec, &link(f, k))?[0] - truth_sf(t, &link(g, k))?).abs());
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
    let worst = |e: &[f64]| e.iter().copied().fold(0.0, f64::max);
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
        final_mean_px: errors.iter().sum::<f64>() / errors.len().max(1) as f64,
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

/// What the summary needs of one sequence.
#[derive(Debug, Clone, Copy)]
pub struct SummaryInput<'a> {
    /// Its length figures.
    pub lengths: &'a LengthScore,
    /// Frames with a restart.
    pub restarts: usize,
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
}
