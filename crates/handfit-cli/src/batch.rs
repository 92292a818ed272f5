//! `handfit batch`: every sequence folder below the roots tracked in parallel, one output
//! per folder.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Result};
use clap::Args;
use handfit::core::constraints::ConstraintSet;
use handfit::core::model::HandModel;
use handfit::vision::pipeline::PipelineConfig;
use indicatif::ProgressBar;

use super::frames::{check_frames, collect_frames, BACKGROUND_FILE};
use super::interrupt::{self, Interrupted};
use super::output::{ensure_dir, Sink};
use super::sequences::{find_sequences, run_parallel, SequenceKind};
use super::setup::{load_constraints, load_model, ModelArgs};
use super::track::{new_stage, overlay_name, FrameLoop, LoopSummary, Outputs};
use super::tracking::TrackingArgs;

/// The file name of each sequence's output in its folder under `--out-dir`.
pub const OUTPUT_NAME: &str = "track.jsonl";

/// Track every sequence folder below the roots, in parallel, one output per folder.
///
/// A sequence is any folder at or below a ROOT that holds PNG frames; its frames are its
/// *.png files in natural order, as `handfit track DIR` takes them: a `background.png`
/// is not a frame but the sequence's background for `--segment background` (unless
/// `--background-frames` or the `--config` file names one for all). Each runs through the same
/// pipeline as `handfit track` with the same tracking flags, `--model`, `--constraints` and
/// `--init` for every sequence.
///
/// Output: OUT/<the folder's path relative to its root>/track.jsonl (`handfit track`'s
/// records), so `a/seq` and `b/seq` below one root do not collide; a root that is itself
/// a sequence writes OUT/<the root's name>/track.jsonl. Two sequences that would write the
/// same output (two roots holding the same relative path, e.g. `x/runs` and `y/runs`, each
/// with a `seq`) are refused before anything is tracked: give them separate --out-dir runs.
/// A folder named by two overlapping roots is tracked once, under the first.
///
/// A sequence that fails (a bad frame, a size change, a tracker failure) is reported on
/// standard error and leaves no output; the others go on. A summary line ends the run; the
/// exit status is 1 if any sequence failed. Each output is written as `handfit track
/// --out` writes a file: complete or not at all. SIGINT or SIGTERM stops every sequence
/// after its current frame, removes the unfinished outputs and exits with 130 or 143.
///
/// Example:
///   handfit batch recordings/ --jobs 2 --out-dir tracks
///   handfit batch lab_a/ lab_b/ --out-dir tracks --model five-finger --smooth 8
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct BatchArgs {
    /// Folders to search for sequences (folders holding PNG frames).
    #[arg(required = true, value_name = "ROOT")]
    pub roots: Vec<PathBuf>,
    /// Folder of the outputs (created if missing).
    #[arg(long, value_name = "OUT")]
    pub out_dir: PathBuf,
    /// Sequences tracked at once (threads; default: the number of CPUs).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub jobs: Option<u64>,
    #[command(flatten)]
    pub setup: ModelArgs,
    #[command(flatten)]
    pub tracking: TrackingArgs,
}

/// One sequence of a batch and where its output goes.
#[derive(Debug, Clone)]
pub struct BatchSequence {
    /// Its folder relative to its root (the root's name if the root is the sequence).
    pub name: String,
    /// The folder.
    pub dir: PathBuf,
    /// Its output file.
    pub out: PathBuf,
    /// The sequence's `background.png` beside its frames, if it has one: never tracked as
    /// a frame, and its background for `--segment background` unless `--background-frames`
    /// (or the `--config` file) names one for every sequence.
    pub background: Option<PathBuf>,
}

/// The sequences below `roots` and their outputs under `out_dir`.
///
/// # Errors
/// A root that is not a folder; no sequence; two sequences with one output.
pub fn plan(roots: &[PathBuf], out_dir: &Path) -> Result<Vec<BatchSequence>> {
    let found = find_sequences(roots, SequenceKind::Frames)?;
    if found.is_empty() {
        let roots: Vec<String> = roots.iter().map(|r| r.display().to_string()).collect();
        return Err(anyhow!("{}: no sequence found (a folder holding PNG frames)", roots.join(", ")));
    }
    let mut by_out: HashMap<PathBuf, &Path> = HashMap::new();
    let mut seqs = Vec::with_capacity(found.len());
    for seq in &found {
        let out = out_dir.join(&seq.name).join(OUTPUT_NAME);
        if let Some(other) = by_out.insert(out.clone(), &seq.dir) {
            return Err(anyhow!(
                "{} and {} would both write {} (the same path relative to their roots); \
                 track them with separate --out-dir runs (nothing tracked)",
                other.display(),
                seq.dir.display(),
                out.display()
            ));
        }
        let background = Some(seq.dir.join(BACKGROUND_FILE)).filter(|p| p.is_file());
        seqs.push(BatchSequence { name: seq.name.clone(), dir: seq.dir.clone(), out, background });
    }
    Ok(seqs)
}

/// What every sequence of a batch is tracked with.
struct Setup<'a> {
    model: HandModel,
    constraints: ConstraintSet,
    config: PipelineConfig,
    init: Option<&'a Path>,
}

/// Tracks one sequence into its output.
fn track_sequence(seq: &BatchSequence, setup: &Setup<'_>) -> Result<LoopSummary> {
    // After a signal the sequences not yet started do not start (no output folder made).
    interrupt::check()?;
    let frames = collect_frames(std::slice::from_ref(&seq.dir))?;
    let size = check_frames(&frames)?;
    let mut config = setup.config.clone();
    if let Some(background) = &seq.background {
        if !config.mask.background.is_configured() {
            config.mask.background.path = Some(background.clone());
        }
    }
    if let Some(dir) = seq.out.parent() {
        ensure_dir(dir)?;
    }
    let sink = Sink::open(&seq.out)?;
    let mut stage = new_stage(setup.init, &setup.model, &setup.constraints, config, size)?;
    stage.prepare_background(&frames)?;
    let mut lp = FrameLoop::new(&setup.model, stage, size, Outputs::records(sink), ProgressBar::hidden());
    for (i, path) in frames.iter().enumerate() {
        lp.push(path.into(), &path.display().to_string(), &overlay_name(Some(path), i))?;
    }
    lp.finish()
}

/// Runs `handfit batch`.
///
/// # Errors
/// Bad flags, roots or model (before any sequence); a signal; any sequence's failure
/// (after all have run).
pub fn run(args: &BatchArgs) -> Result<()> {
    super::flags::check_track_flags(&args.tracking)?;
    interrupt::install()?;
    let seqs = plan(&args.roots, &args.out_dir)?;
    let model = load_model(&args.setup.model)?;
    let constraints = load_constraints(&model, args.setup.constraints.as_ref())?;
    let config = args.tracking.pipeline_config()?;
    if let Some(p) = &args.setup.init {
        // Refused once here rather than once per sequence.
        std::fs::metadata(p).map_err(|e| anyhow!("{}: cannot read: {e}", p.display()))?;
    }
    let setup = Setup { model, constraints, config, init: args.setup.init.as_deref() };
    let jobs = match args.jobs {
        Some(n) => usize::try_from(n).unwrap_or(usize::MAX),
        None => std::thread::available_parallelism().map_or(1, usize::from),
    };
    let started = Instant::now();
    let results = run_parallel(&seqs, jobs, |seq| {
        let r = track_sequence(seq, &setup);
        match &r {
            Ok(s) => eprintln!(
                "batch: {}: {} frames, {:.1} fps -> {}",
                seq.name,
                s.frames,
                s.frames as f64 / s.seconds.max(1e-9),
                s.out
            ),
            Err(e) if e.downcast_ref::<Interrupted>().is_some() => {}
            Err(e) => eprintln!("batch: {}: failed: {e:#}", seq.name),
        }
        r
    })?;
    let seconds = started.elapsed().as_secs_f64();
    // A signal stopped the sequences still running: the run is interrupted, not failed.
    interrupt::check()?;
    let failed: Vec<&str> =
        seqs.iter().zip(&results).filter(|(_, r)| r.is_err()).map(|(s, _)| s.name.as_str()).collect();
    let frames: usize = results.iter().flatten().map(|s| s.frames).sum();
    let tracked = seqs.len() - failed.len();
    eprintln!(
        "batch: {tracked} of {} sequences tracked ({frames} frames) in {seconds:.2} s, {:.2} sequences/s on {} jobs; {} failed",
        seqs.len(),
        tracked as f64 / seconds.max(1e-9),
        jobs.min(seqs.len()),
        failed.len()
    );
    if failed.is_empty() {
        Ok(())
    } else {
        Err(anyhow!("{} of {} sequences failed: {}", failed.len(), seqs.len(), failed.join(", ")))
    }
}
