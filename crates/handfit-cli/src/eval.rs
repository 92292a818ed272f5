//! `handfit eval`: an estimated track against the truth of a synthetic sequence.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{anyhow, Result};
use clap::Args;
use serde::Serialize;

use super::output::read_json_lines;
use super::record::{TrackRecord, TruthRecord};

/// Compare a track (`handfit track`) with the truth of its sequence (`handfit synth`).
///
/// For every state entry: the final error (estimate − truth at the last common frame),
/// the RMSE over all common frames, the fraction of frames whose truth lies inside the
/// ±2σ band, and the mean normalised error squared (e/σ)². The same for the scale
/// `s = |q|²` and the scale-free lengths `s·r` (the lengths as seen, the only ones one
/// camera can observe; truth `s·r` from the truth's own scale). The shape block's NEES
/// is the *diagonal* NEES Σ (e_k/σ_k)² over the shape entries (the track keeps only
/// per-entry std), averaged over frames; a consistent filter gives about n = 3F + 3.
///
/// Example:
///   handfit eval track.jsonl fixtures/two_finger/truth.jsonl
///   handfit eval track.jsonl fixtures/two_finger/truth.jsonl --json > eval.json
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct EvalArgs {
    /// The track (JSON Lines from `handfit track`).
    pub track: PathBuf,
    /// The truth (JSON Lines from `handfit synth`, usually `DIR/truth.jsonl`).
    pub truth: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Show every state entry in the table (pose and velocity too), not only shape and scale.
    #[arg(long)]
    pub all: bool,
}

/// Error statistics of one quantity over the common frames.
#[derive(Debug, Clone, Serialize)]
pub struct ParamStats {
    /// State name (`r_0_3`), `scale`, or the shape name of a scale-free length.
    pub name: String,
    /// Estimate at the last common frame.
    pub final_estimate: f64,
    /// Its std.
    pub final_std: f64,
    /// Truth at the last common frame.
    pub final_truth: f64,
    /// `final_estimate − final_truth`.
    pub final_error: f64,
    /// Root mean square error over the common frames.
    pub rmse: f64,
    /// Fraction of frames with |error| ≤ 2σ.
    pub coverage_2sigma: f64,
    /// Mean of (error/σ)² over the frames.
    pub mean_nees: f64,
}

/// The mean diagonal NEES of the shape block.
#[derive(Debug, Clone, Serialize)]
pub struct BlockNees {
    /// Entries in the block (3F + 3); the expected NEES of a consistent filter.
    pub dim: usize,
    /// Mean over frames of Σ_k (e_k/σ_k)² for the absolute lengths.
    pub absolute: f64,
    /// The same for the scale-free lengths `s·r`.
    pub scale_free: f64,
    /// Always "diagonal": the track stores per-entry std, not the covariance.
    pub kind: &'static str,
}

/// The whole evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct Evaluation {
    /// Frames present in both files.
    pub frames: usize,
    /// Shape entries (absolute lengths, px at unit scale).
    pub shape: Vec<ParamStats>,
    /// The scale `s = |q|²`.
    pub scale: ParamStats,
    /// Scale-free lengths `s·r` (px as seen).
    pub scale_free: Vec<ParamStats>,
    /// Pose and velocity entries.
    pub pose: Vec<ParamStats>,
    /// Shape-block NEES.
    pub shape_nees: BlockNees,
}

#[derive(Default)]
struct Acc {
    n: usize,
    sq: f64,
    covered: usize,
    nees: f64,
    last: (f64, f64, f64),
}

impl Acc {
    fn push(&mut self, est: f64, std: f64, truth: f64) -> f64 {
        let e = est - truth;
        self.n += 1;
        self.sq += e * e;
        if e.abs() <= 2.0 * std {
            self.covered += 1;
        }
        let z = if std > 0.0 { (e / std).powi(2) } else { f64::INFINITY };
        self.nees += z;
        self.last = (est, std, truth);
        z
    }
    fn stats(&self, name: &str) -> ParamStats {
        let n = self.n.max(1) as f64;
        ParamStats {
            name: name.to_string(),
            final_estimate: self.last.0,
            final_std: self.last.1,
            final_truth: self.last.2,
            final_error: self.last.0 - self.last.2,
            rmse: (self.sq / n).sqrt(),
            coverage_2sigma: self.covered as f64 / n,
            mean_nees: self.nees / n,
        }
    }
}

/// Checks that the records' frame indices strictly increase (no duplicate, no reordering).
fn check_frame_order(what: &str, frames: impl Iterator<Item = usize>) -> Result<()> {
    let mut prev: Option<(usize, usize)> = None;
    for (i, f) in frames.enumerate() {
        if let Some((j, p)) = prev {
            if f == p {
                return Err(anyhow!("{what}: frame {f} appears twice (records {} and {})", j + 1, i + 1));
            }
            if f < p {
                return Err(anyhow!(
                    "{what}: frame {f} (record {}) comes after frame {p}; records must be in frame order",
                    i + 1
                ));
            }
        }
        prev = Some((i, f));
    }
    Ok(())
}

/// The number of fingers whose abduction `theta_{f}_0` a name list holds.
fn fingers_named<'a>(names: impl Iterator<Item = &'a String> + Clone) -> usize {
    (0..).take_while(|f| names.clone().any(|n| *n == format!("theta_{f}_0"))).count()
}

/// Checks that a track record is complete for the truth's state names and that every std it
/// holds is a non-negative number.
fn check_record(rec: &TrackRecord, truth_names: &[String], shape_names: &[String]) -> Result<()> {
    for name in truth_names {
        if rec.mean.get(name).is_none() || rec.std.get(name).is_none() {
            return Err(anyhow!(
                "frame {}: the track has no {name:?} (mean or std) although the truth has it",
                rec.frame
            ));
        }
    }
    for name in shape_names {
        if rec.scale_free.get(name).is_none() {
            return Err(anyhow!("frame {}: the track has no scale-free {name:?} although the truth has it", rec.frame));
        }
    }
    let stds = rec
        .std
        .0
        .iter()
        .map(|(n, s)| (n.as_str(), *s))
        .chain(std::iter::once(("scale", rec.scale[1])))
        .chain(rec.scale_free.0.iter().map(|(n, v)| (n.as_str(), v[1])));
    for (name, s) in stds {
        if !(s >= 0.0 && s.is_finite()) {
            return Err(anyhow!(
                "frame {}: the std of {name:?} is {s}; a std must be a non-negative number",
                rec.frame
            ));
        }
    }
    Ok(())
}

/// Evaluates `track` against `truth` (frames matched by their index).
///
/// # Errors
/// Empty inputs, records not in strictly increasing frame order, a track of another model
/// than the truth (other state names), a track record missing an entry the truth has, a
/// negative or non-finite std, no frame in common.
pub fn evaluate(track: &[TrackRecord], truth: &[TruthRecord]) -> Result<Evaluation> {
    check_frame_order("the track", track.iter().map(|r| r.frame))?;
    check_frame_order("the truth", truth.iter().map(|t| t.frame))?;
    let by_frame: BTreeMap<usize, &TruthRecord> = truth.iter().map(|t| (t.frame, t)).collect();
    let first = track.first().ok_or_else(|| anyhow!("the track has no records"))?;
    let first_truth = truth.first().ok_or_else(|| anyhow!("the truth has no records"))?;
    let names: Vec<String> = first.mean.0.iter().map(|(n, _)| n.clone()).collect();
    let truth_names: Vec<String> = first_truth.truth.0.iter().map(|(n, _)| n.clone()).collect();
    let (track_fingers, truth_fingers) = (fingers_named(names.iter()), fingers_named(truth_names.iter()));
    if track_fingers != truth_fingers {
        return Err(anyhow!(
            "the track is of a {track_fingers}-finger model but the truth of a {truth_fingers}-finger one"
        ));
    }
    if let Some(extra) = names.iter().find(|n| !truth_names.contains(n)) {
        return Err(anyhow!("the track has a state {extra:?} that the truth does not have"));
    }
    let shape_names: Vec<String> = first_truth.scale_free.0.iter().map(|(n, _)| n.clone()).collect();
    for rec in track {
        check_record(rec, &truth_names, &shape_names)?;
    }
    let names = truth_names;
    let mut accs: Vec<Acc> = names.iter().map(|_| Acc::default()).collect();
    let mut sf_accs: Vec<Acc> = shape_names.iter().map(|_| Acc::default()).collect();
    let mut scale_acc = Acc::default();
    let (mut nees_abs, mut nees_sf, mut frames) = (0.0, 0.0, 0usize);
    for rec in track {
        let Some(t) = by_frame.get(&rec.frame) else { continue };
        frames += 1;
        for (name, acc) in names.iter().zip(accs.iter_mut()) {
            let (Some(m), Some(s), Some(x)) = (rec.mean.get(name), rec.std.get(name), t.truth.get(name)) else {
                return Err(anyhow!("frame {}: state {name:?} missing from the track or the truth", rec.frame));
            };
            let z = acc.push(*m, *s, *x);
            if shape_names.contains(name) {
                nees_abs += z;
            }
        }
        for (name, acc) in shape_names.iter().zip(sf_accs.iter_mut()) {
            let (Some([m, s]), Some(x)) = (rec.scale_free.get(name), t.truth.get(name)) else {
                return Err(anyhow!("frame {}: scale-free {name:?} missing from the track or the truth", rec.frame));
            };
            nees_sf += acc.push(*m, *s, t.scale * x);
        }
        scale_acc.push(rec.scale[0], rec.scale[1], t.scale);
    }
    if frames == 0 {
        return Err(anyhow!("the track and the truth have no frame index in common"));
    }
    let mut shape = Vec::new();
    let mut pose = Vec::new();
    for (name, acc) in names.iter().zip(&accs) {
        if shape_names.contains(name) {
            shape.push(acc.stats(name));
        } else {
            pose.push(acc.stats(name));
        }
    }
    Ok(Evaluation {
        frames,
        shape,
        scale: scale_acc.stats("scale"),
        scale_free: shape_names.iter().zip(&sf_accs).map(|(n, a)| a.stats(n)).collect(),
        pose,
        shape_nees: BlockNees {
            dim: shape_names.len(),
            absolute: nees_abs / frames as f64,
            scale_free: nees_sf / frames as f64,
            kind: "diagonal",
        },
    })
}

fn table(rows: &[ParamStats], title: &str) -> String {
    let mut s = format!(
        "{title}\n{:<16} {:>10} {:>9} {:>10} {:>9} {:>9} {:>8} {:>8}\n",
        "name", "estimate", "±2σ", "truth", "error", "rmse", "cov2σ", "nees"
    );
    for r in rows {
        s += &format!(
            "{:<16} {:>10.3} {:>9.3} {:>10.3} {:>9.3} {:>9.3} {:>8.2} {:>8.2}\n",
            r.name,
            r.final_estimate,
            2.0 * r.final_std,
            r.final_truth,
            r.final_error,
            r.rmse,
            r.coverage_2sigma,
            r.mean_nees
        );
    }
    s
}

/// Runs `handfit eval`.
pub fn run(args: &EvalArgs) -> Result<()> {
    let track: Vec<TrackRecord> = read_json_lines(&args.track)?;
    let truth: Vec<TruthRecord> = read_json_lines(&args.truth)?;
    let ev = evaluate(&track, &truth)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&ev)?);
        return Ok(());
    }
    let mut out = format!(
        "{} frames compared ({} vs {}); final values at the last frame, statistics over all frames\n\n",
        ev.frames,
        args.track.display(),
        args.truth.display()
    );
    out += &table(&ev.shape, "absolute lengths (px at unit scale)");
    out += "\n";
    out += &table(std::slice::from_ref(&ev.scale), "scale s = |q|²");
    out += "\n";
    out += &table(&ev.scale_free, "scale-free lengths s·r (px as seen)");
    if args.all {
        out += "\n";
        out += &table(&ev.pose, "pose and velocity");
    }
    out += &format!(
        "\nshape block, mean diagonal NEES over frames (consistent ≈ {}): absolute {:.2}, scale-free {:.2}\n",
        ev.shape_nees.dim, ev.shape_nees.absolute, ev.shape_nees.scale_free
    );
    let worst = ev.scale_free.iter().map(|r| r.final_error.abs()).fold(0.0, f64::max);
    out += &format!("largest final scale-free error: {worst:.3} px\n");
    print!("{out}");
    Ok(())
}
