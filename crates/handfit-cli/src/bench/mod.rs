//! `handfit bench`: the tracking pipeline over many sequences with truth, scored per
//! sequence and per model.

pub mod attribution;
mod run;
pub mod score;

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{anyhow, Result};
use clap::Args;
use handfit::vision::pipeline::PipelineConfig;
use serde::Serialize;

use super::sequences::{find_sequences, run_parallel, SequenceDir, SequenceKind};
use super::tracking::TrackingArgs;
use attribution::{attribution_table, Attribution, KindReport};
use run::{run_sequence, SequenceRun, Start};
use score::{summarise, EarlyAccuracy, LabellingRule, LengthScore, ModelSummary, SummaryInput};

/// Track every sequence with truth below the given folders and score the tracks.
///
/// A sequence is any folder at or below ROOT that holds a `truth.jsonl` (the `handfit
/// synth` format) beside PNG frames; frames are matched with their truth record by file
/// name. A `background.png` in the folder is the sequence's background for background
/// difference (`--segment`), not a frame. Each runs through the same pipeline as `handfit track` (in this process, with the
/// same tracking flags and `--config`), starting from the pipeline's own first-frame
/// initialisation.
///
/// Per sequence, over the scale-free link lengths s·r of r_f_k (px as seen; not the
/// palm): the worst and mean final |error| at the last frame, the ±2σ coverage over frames
/// 10 on (pooled over links and frames; from the middle frame in sequences shorter than 20), the mean s·r std at the first and the last frame
/// and their ratio, restarts (frames where the tracker restarted), frames without hand, and
/// the pipeline's frames per second. A two-finger track is compared with its truth up to
/// the model's mirror relabelling (DESIGN.md §7), chosen once per sequence: the labelling
/// with the smaller final worst error (or with `--labelling observations` the one the
/// observed fingertips follow), used for every figure of that sequence.
///
/// Early accuracy per sequence: the first frame of 0–5 at which every projected joint of
/// the estimate (wrist, knuckles, finger joints, tips; DESIGN.md §4) lies within 10 px of
/// the truth's projection ("-" if none), each frame up to the mirror relabelling on its own
/// (the labelling nearer the estimate at that frame).
///
/// Summary per model: median and mean final worst error, sequences within 3 px and
/// beyond 10 px, pooled coverage, mean restarts per sequence, mean std ratio, sequences
/// accurate at frame 0 and by frame 5.
///
/// Example:
///   handfit bench fixtures/foreign
///   handfit bench fixtures/foreign --frames 15 --json > bench.json
///   handfit bench runs/ --config measure.toml --jobs 2
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct BenchArgs {
    /// Folders to search for sequences (a folder holding truth.jsonl and PNG frames).
    #[arg(required = true, value_name = "ROOT")]
    pub roots: Vec<PathBuf>,
    /// Model of every sequence: `auto` (by the fingers in the truth's state names:
    /// theta_4_0 present → five-finger, else two-finger), `two-finger`, `five-finger` or
    /// a model TOML file. Constraints: the model's own default set.
    #[arg(long, default_value = "auto")]
    pub model: String,
    /// Track only the first N frames of each sequence.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub frames: Option<u64>,
    /// Track each sequence once from each of these frames (comma-separated indices into its
    /// frames, default 0): a later start is another start from an arbitrary pose, so a set
    /// gives more runs for its statistics. A run from frame N > 0 is named `NAME@N`; `--frames`
    /// counts from its start.
    #[arg(long, value_name = "N,…", value_delimiter = ',', default_value = "0")]
    pub starts: Vec<usize>,
    /// Sequences tracked at once (threads). The figures do not depend on it; the frame
    /// rates do (default 1, for comparable timing).
    #[arg(long, default_value_t = 1, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub jobs: u64,
    /// Print a JSON document instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// How each two-finger sequence's labelling (identity or mirrored truth) is chosen:
    /// `lengths`, the smaller final worst link-length error; or `observations`, the truth
    /// whose projection the observed fingertips lie nearer (median over the sequence).
    /// Where the two fingers' true lengths are close the length rule can pick the labelling
    /// opposite to the one the observations follow.
    #[arg(long, value_enum, default_value = "lengths")]
    pub labelling: LabellingRule,
    /// Initial belief of every sequence instead of the first-frame search, as `handfit
    /// track --init`: JSON {"mean": {name: value}, "std": {name: value}} (partial,
    /// overriding RoughPrior around the image centre) or {"mean": …, "cov": [[…]]}.
    #[arg(long, value_name = "PATH.json")]
    pub init: Option<PathBuf>,
    /// Start every sequence from its own truth instead of the first-frame search: `pose`,
    /// the truth's first pose with the first-frame prior's stds and the shape at the prior
    /// (what tracking and shape learning lose, given a right start); `all`, the first pose
    /// and the true shape ([`TRUTH_START_SHAPE_REL_STD`] of each entry: what tracking loses
    /// of a shape already right). Measures where the errors come from; not with `--init`.
    #[arg(long, value_enum, value_name = "WHAT", conflicts_with = "init")]
    pub start_from_truth: Option<TruthStart>,
    #[command(flatten)]
    pub tracking: TrackingArgs,
}

/// What `--start-from-truth` takes from the truth's first record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TruthStart {
    /// The pose (velocities zero); the shape at the prior, as after the first-frame search.
    Pose,
    /// The pose and the shape.
    All,
}

/// Relative std of each shape entry under `--start-from-truth all` (1 %: half a pixel on a
/// 50 px link, well inside what a frame measures, so the start is right and held loosely
/// enough for the data to move it).
pub const TRUTH_START_SHAPE_REL_STD: f64 = 0.01;

/// One sequence's figures.
#[derive(Debug, Clone, Serialize)]
pub struct SequenceReport {
    /// Its folder relative to its root (the root's own name if the root is the sequence).
    pub name: String,
    /// Its folder as found.
    pub path: String,
    /// Model name.
    pub model: String,
    /// Frames tracked.
    pub frames: usize,
    /// Scale-free length figures.
    #[serde(flatten)]
    pub lengths: LengthScore,
    /// Frames where the tracker restarted (records with `reinitialised`).
    pub restarts: usize,
    /// Frames without hand.
    pub no_hand: usize,
    /// Wall-clock seconds of the pipeline over the sequence.
    pub seconds: f64,
    /// Frames per second.
    pub fps: f64,
    /// How soon every projected joint is near the truth's.
    #[serde(flatten)]
    pub early: EarlyAccuracy,
    /// Observed entries against the truth's projection, per entry kind.
    pub attribution: Vec<KindReport>,
}

/// The whole benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// How the labellings were chosen (`--labelling`).
    pub labelling_rule: LabellingRule,
    /// Every sequence, in path order.
    pub sequences: Vec<SequenceReport>,
    /// One entry per model, by model name.
    pub summary: Vec<ModelSummary>,
    /// Observed entries against the truth's projection, pooled over each model's sequences.
    pub attribution: Vec<ModelAttribution>,
}

/// The attribution of one model's sequences.
#[derive(Debug, Clone, Serialize)]
pub struct ModelAttribution {
    /// Model name.
    pub model: String,
    /// Sequences pooled.
    pub sequences: usize,
    /// Per entry kind.
    pub kinds: Vec<KindReport>,
}

/// Runs the sequences on `jobs` threads; results in the order of `seqs`.
fn run_all(
    seqs: &[SequenceDir],
    args: &BenchArgs,
    config: &PipelineConfig,
    jobs: usize,
) -> Result<Vec<Result<SequenceRun>>> {
    let frames = args.frames.map(|n| usize::try_from(n).unwrap_or(usize::MAX));
    run_parallel(seqs, jobs, |seq| {
        let start = match (&args.init, args.start_from_truth) {
            (_, Some(t)) => Start::Truth(t),
            (Some(p), None) => Start::Init(p),
            (None, None) => Start::Search,
        };
        let r = run_sequence(seq, &args.model, config, frames, args.labelling, start);
        match &r {
            Ok(run) => eprintln!(
                "bench: {} ({}, {} frames): worst {:.2} px, {:.1} fps",
                seq.name,
                run.model.name,
                run.records.len(),
                run.lengths.final_worst_px,
                run.fps()
            ),
            Err(e) => eprintln!("bench: {}: failed: {e}", seq.name),
        }
        r
    })
}

fn report(seq: &SequenceDir, run: &SequenceRun) -> SequenceReport {
    SequenceReport {
        name: seq.name.clone(),
        path: seq.dir.display().to_string(),
        model: run.model.name.clone(),
        frames: run.records.len(),
        lengths: run.lengths.clone(),
        restarts: run.records.iter().filter(|r| r.reinitialised).count(),
        no_hand: run.records.iter().filter(|r| r.no_hand).count(),
        seconds: run.seconds,
        fps: run.fps(),
        early: run.early.clone(),
        attribution: run.attribution.report(),
    }
}

fn tables(rep: &BenchReport) -> String {
    let mut s = format!(
        "{:<24} {:<12} {:>6} {:<9} {:>8} {:>8} {:>8} {:>6} {:>7} {:>7} {:>6} {:>8} {:>7} {:>6} {:>6} {:>6}\n",
        "sequence",
        "model",
        "frames",
        "label",
        "worst",
        "other",
        "mean",
        "cov2σ",
        "std0",
        "stdN",
        "ratio",
        "restarts",
        "no_hand",
        "fps",
        "joint0",
        "acc@"
    );
    for r in &rep.sequences {
        let l = &r.lengths;
        s += &format!(
            "{:<24} {:<12} {:>6} {:<9} {:>8.2} {:>8.2} {:>8.2} {:>6.2} {:>7.2} {:>7.2} {:>6.2} {:>8} {:>7} {:>6.1} {:>6.1} {:>6}\n",
            r.name,
            r.model,
            r.frames,
            l.labelling.name(),
            l.final_worst_px,
            l.other_labelling_worst_px,
            l.final_mean_px,
            l.coverage_2sigma,
            l.std_first_px,
            l.std_last_px,
            l.std_ratio,
            r.restarts,
            r.no_hand,
            r.fps,
            r.early.early_joint_px.first().copied().unwrap_or(f64::NAN),
            r.early.accurate_frame.map_or_else(|| "-".to_string(), |k| k.to_string())
        );
    }
    s += "\nworst, mean: final |s·r − truth| over the link lengths r_f_k (px) in the chosen labelling; \
          other: worst in the other labelling; cov2σ: frames ≥ 10 (the second half if shorter than 20); \
          std0, stdN: mean s·r std at the first and last frame (px); joint0: frame 0's largest distance of a \
          projected joint from the truth's (px); acc@: the first frame ≤ 5 with every joint within 10 px; \
          acc@0, acc≤5: sequences so accurate at frame 0 and by frame 5, of the model's\n\n";
    s += &format!(
        "{:<12} {:>5} {:>13} {:>11} {:>6} {:>6} {:>6} {:>13} {:>10} {:>6} {:>6}\n",
        "model",
        "seqs",
        "median worst",
        "mean worst",
        "≤3px",
        ">10px",
        "cov2σ",
        "restarts/seq",
        "std ratio",
        "acc@0",
        "acc≤5"
    );
    for m in &rep.summary {
        s += &format!(
            "{:<12} {:>5} {:>13.2} {:>11.2} {:>6} {:>6} {:>6.2} {:>13.2} {:>10.2} {:>6} {:>6}\n",
            m.model,
            m.sequences,
            m.median_worst_px,
            m.mean_worst_px,
            m.within_3px,
            m.beyond_10px,
            m.coverage_2sigma,
            m.mean_restarts,
            m.mean_std_ratio,
            format!("{}/{}", m.accurate_at_frame_0, m.sequences),
            format!("{}/{}", m.accurate_by_frame_5, m.sequences)
        );
    }
    for a in &rep.attribution {
        s += "\n";
        s += &attribution_table(&a.model, &a.kinds);
    }
    s += "\npresent: fraction of the truth's entries observed; errors: points by distance, α wrapped (deg), ρ (px); \
          e/σ: |error| / the entry's claimed std; nearer: fraction nearer another finger's truth than its own\n";
    s
}

/// Tracks and scores every sequence below `args.roots` (`handfit bench` without the output).
///
/// # Errors
/// A root that is not a folder, no sequence found, a bad `--config` or `--init`, any
/// sequence's failure.
pub fn bench(args: &BenchArgs) -> Result<BenchReport> {
    let seqs = find_sequences(&args.roots, SequenceKind::WithTruth)?;
    let mut starts = args.starts.clone();
    starts.sort_unstable();
    starts.dedup();
    let seqs: Vec<SequenceDir> = seqs
        .into_iter()
        .flat_map(|seq| {
            starts.iter().map(move |&start| SequenceDir {
                name: if start == 0 { seq.name.clone() } else { format!("{}@{start}", seq.name) },
                dir: seq.dir.clone(),
                start,
            })
        })
        .collect();
    if seqs.is_empty() {
        let roots: Vec<String> = args.roots.iter().map(|r| r.display().to_string()).collect();
        return Err(anyhow!("{}: no sequence found (a folder with truth.jsonl and PNG frames)", roots.join(", ")));
    }
    let config = args.tracking.pipeline_config()?;
    if let Some(p) = &args.init {
        // Refused once here rather than once per sequence.
        std::fs::metadata(p).map_err(|e| anyhow!("{}: cannot read: {e}", p.display()))?;
    }
    let jobs = usize::try_from(args.jobs).unwrap_or(1);
    let runs = run_all(&seqs, args, &config, jobs)?;
    let mut sequences = Vec::new();
    let mut by_model: BTreeMap<String, Vec<SummaryInput<'_>>> = BTreeMap::new();
    let mut pooled: BTreeMap<String, (usize, Attribution)> = BTreeMap::new();
    let mut ok = Vec::new();
    for (seq, r) in seqs.iter().zip(&runs) {
        match r {
            Ok(run) => ok.push((seq, run)),
            Err(e) => return Err(anyhow!("{e}")),
        }
    }
    for (seq, run) in &ok {
        let rep = report(seq, run);
        by_model.entry(run.model.name.clone()).or_default().push(SummaryInput {
            lengths: &run.lengths,
            restarts: rep.restarts,
            accurate_frame: run.early.accurate_frame,
        });
        let entry = pooled.entry(run.model.name.clone()).or_default();
        entry.0 += 1;
        entry.1.merge(&run.attribution);
        sequences.push(rep);
    }
    let summary = by_model.iter().map(|(m, s)| summarise(m, s)).collect();
    let attribution =
        pooled.into_iter().map(|(model, (n, a))| ModelAttribution { model, sequences: n, kinds: a.report() }).collect();
    Ok(BenchReport { labelling_rule: args.labelling, sequences, summary, attribution })
}

/// Runs `handfit bench`.
pub fn run(args: &BenchArgs) -> Result<()> {
    let rep = bench(args)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rep)?);
    } else {
        print!("{}", tables(&rep));
    }
    Ok(())
}
