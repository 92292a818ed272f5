//! `handfit track`: a PNG sequence → one JSON record per frame.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Result};
use clap::Args;
use handfit::core::constraints::ConstraintSet;
use handfit::core::model::HandModel;
use handfit::core::tracker::Estimate;
use handfit::vision::pipeline::{PipelineConfig, PngInput};
use handfit::vision::Mask;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::frames::{check_frames, collect_frames, BACKGROUND_FILE};
use super::interrupt;
use super::output::{ensure_dir, refuse_input_folders, refuse_inputs, Sink, StagedDir};
use super::overlay::overlay_png;
use super::record::{FrameFlags, TrackRecord};
use super::setup::{init_prior, load_constraints, load_model, ModelArgs};
use super::stage::{FrameStage, StageOutput};
use super::stream::track_stream;
use super::tracking::{default_config_toml, TrackingArgs};

/// Folder (under the current directory) of the default output: `handfit-out/<NAME>/track.jsonl`
/// where NAME is the input folder's name (or the first frame's folder's name).
pub const DEFAULT_OUT_ROOT: &str = "handfit-out";

/// Track hand pose and shape through a sequence of silhouette PNGs.
///
/// Frames: one folder (its *.png files in natural order, frame_2.png before
/// frame_10.png; other files and a background.png are ignored), PNG files in the order
/// given, or `-`: a stream of concatenated PNGs on standard input (what `ffmpeg -i
/// video.mp4 -f image2pipe -vcodec png -` writes), each frame tracked as it arrives and its
/// record flushed (to standard output, a FIFO or a device as it comes; a file still appears
/// whole). All frames must be PNGs of one size. Each frame: PNG → silhouette mask →
/// features → rough pose → observation → constrained EKF step.
///
/// Colour frames from a camera: --segment background with --background PATH.png (a frame
/// of the scene without the hand; a folder's background.png is taken as such and is not
/// a frame) or --background-frames N (the median of the first N frames), or --segment skin
/// (skin colour, adapted to the tracked hand). --masks DIR writes the silhouettes used. A frame where no hand is found is a pure
/// prediction recorded with "no_hand": true, and tracking goes on.
///
/// Output: JSON Lines, one record per frame (see the README for the fields), to --out
/// (default handfit-out/<folder name>/track.jsonl; `-` = standard output). A file
/// appears only when the run is complete (written under a temporary name beside it,
/// renamed at the end; through a symbolic link to its target); a character device or a
/// FIFO is written straight into, record by record. An output that is one of the inputs
/// (or an overlay folder that holds them) is refused before anything is written.
/// SIGINT or SIGTERM stops the run after the current frame, removes the temporaries and
/// exits with 130 or 143; on a stream (`-`) it ends the input instead: the frame being
/// read is dropped, the records of the frames tracked so far are kept (the outputs are
/// completed), their number is reported, and the exit status is the same. A stream on
/// standard input that ends inside a frame keeps
/// the track of the whole frames before it (the output is completed), names the cut
/// frame's index and byte offset, and exits with 3. With --background-frames N the
/// stream's first N frames make the background (they are held until then, and tracked). Stream records name their frame
/// `<stdin> frame N (byte OFFSET)`; the default output is handfit-out/stdin/track.jsonl. A summary (frames, fps, final shape ±2σ)
/// goes to standard error, with a progress bar when that is a terminal.
///
/// Initial belief (default): made by the vision pipeline from the first frame with a
/// hand: wrist, heading and palm size give pose guesses over a set of palm rolls, the
/// rough stage refines each, and the best becomes the pose of handfit_core's RoughPrior
/// (every shape entry at the centre of its constrained range, std = range/4). With
/// --init FILE: RoughPrior around a pose at the image centre (identity rotation, scale
/// 1), overridden by the file's entries (give tx, ty, q0..q3 for a real start).
///
/// Example:
///   handfit track fixtures/two_finger
///   handfit track frames/ --model five-finger --out run.jsonl --overlay run_overlays
///   handfit track a.png b.png c.png --fixed-scale 0.8 --out -
///   ffmpeg -i video.mp4 -f image2pipe -vcodec png - | handfit track - --out run.jsonl
///   handfit track camera/ --segment background --background empty_scene.png --masks run_masks
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct TrackArgs {
    /// A folder of PNG frames, PNG files, or `-` (a PNG stream on standard input).
    #[arg(required_unless_present = "print_config", value_name = "DIR | FILE... | -")]
    pub inputs: Vec<PathBuf>,
    #[command(flatten)]
    pub setup: ModelArgs,
    /// Output JSON Lines file, `-` for standard output.
    #[arg(long, value_name = "PATH")]
    pub out: Option<PathBuf>,
    /// Write an overlay PNG per frame into this folder: the silhouette, the estimate
    /// (links blue, joints red), other hypotheses (orange), observed axes and points (green).
    /// They are written into a temporary folder beside it (.DIR.XXXXXX.partial) and moved
    /// into place when the run is complete; a failed or interrupted run removes them and
    /// leaves the folder as it was. It may not be the folder of the input frames.
    #[arg(long, value_name = "DIR")]
    pub overlay: Option<PathBuf>,
    /// Background difference against this frame of the scene without the hand (implies
    /// `--segment background` under `auto`).
    #[arg(long, value_name = "PATH.png")]
    pub background: Option<PathBuf>,
    /// Write the silhouette used for each frame into this folder (PNG, white hand, one per
    /// frame with the frame's name; all black where no hand was found), staged like
    /// `--overlay`. It may not be the folder of the input frames.
    #[arg(long, value_name = "DIR")]
    pub masks: Option<PathBuf>,
    /// Write the default pipeline configuration (the `--config` format) as TOML to
    /// standard output and exit.
    #[arg(long)]
    pub print_config: bool,
    #[command(flatten)]
    pub tracking: TrackingArgs,
}

fn default_out(inputs: &[PathBuf]) -> PathBuf {
    let dir = if inputs.len() == 1 && inputs[0].is_dir() {
        inputs[0].clone()
    } else {
        inputs[0].parent().map(Path::to_path_buf).unwrap_or_default()
    };
    let name = std::fs::canonicalize(&dir)
        .ok()
        .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "frames".into());
    Path::new(DEFAULT_OUT_ROOT).join(name).join("track.jsonl")
}

fn progress(n: usize) -> ProgressBar {
    if std::io::stderr().is_terminal() {
        let bar = ProgressBar::with_draw_target(Some(n as u64), ProgressDrawTarget::stderr());
        if let Ok(style) = ProgressStyle::with_template("{bar:40} {pos}/{len} frames {per_sec} eta {eta}") {
            bar.set_style(style);
        }
        bar
    } else {
        ProgressBar::hidden()
    }
}

/// The run's summary for standard error: frames, frame rate, the final shape ±2σ, where
/// the records went. With several `tracks` a line says which column is whose: the absolute
/// lengths are the reported track's own, the scale and the scale-free lengths the tracks'.
pub fn summary(est: &Estimate, tracks: usize, frames: usize, no_hand: usize, seconds: f64, out: &str) -> String {
    let mut s = format!(
        "tracked {frames} frames ({no_hand} without hand) in {seconds:.2} s, {:.1} fps\n",
        frames as f64 / seconds.max(1e-9)
    );
    s += &format!("final scale s = {:.4} ± {:.4} (2σ)\n", est.scale, 2.0 * est.scale_std);
    s += &format!("{:<8} {:>20} {:>22}\n", "shape", "absolute ±2σ (px)", "scale-free s·r ±2σ");
    let std = est.std();
    for (k, sf) in est.layout.shape().zip(&est.scale_free) {
        s += &format!(
            "{:<8} {:>10.2} ± {:<7.2} {:>12.2} ± {:<7.2}\n",
            sf.name,
            est.mean[k],
            2.0 * std[k],
            sf.value,
            2.0 * sf.std
        );
    }
    if tracks > 1 {
        s += &format!(
            "(absolute: the reported track's own; the scale and s·r: the {tracks} tracks' answer, --track-report)\n"
        );
    }
    s += &format!("records written to {out}");
    s
}

/// The name of standard input among the inputs, and in messages.
pub const STDIN_INPUT: &str = "-";
/// Standard input's name in messages and records (`<stdin> frame 3 (byte 7128)`).
pub const STDIN_NAME: &str = "<stdin>";

/// The frame loop of one sequence: each frame through the stage, its record into the
/// output (and its overlay), notes on standard error.
pub struct FrameLoop<'a> {
    model: &'a HandModel,
    size: (u32, u32),
    stage: FrameStage,
    outputs: Outputs,
    bar: ProgressBar,
    /// Flush the output after every record (a stream's records leave as its frames arrive).
    flush_each: bool,
    frames: usize,
    no_hand: usize,
    last: Option<Estimate>,
    started: Instant,
}

/// Where a [`FrameLoop`] writes: the records, and the overlays and masks if asked for.
pub struct Outputs {
    /// The records.
    pub sink: Sink,
    /// One overlay PNG per frame (`--overlay`).
    pub overlays: Option<StagedDir>,
    /// The silhouette used, one PNG per frame (`--masks`).
    pub masks: Option<StagedDir>,
}

impl Outputs {
    /// Records only.
    pub fn records(sink: Sink) -> Self {
        Outputs { sink, overlays: None, masks: None }
    }
}

/// What a finished [`FrameLoop`] tracked.
pub struct LoopSummary {
    /// The last frame's estimate.
    pub estimate: Estimate,
    /// Tracks of the pipeline.
    pub tracks: usize,
    /// Frames tracked.
    pub frames: usize,
    /// Frames without hand.
    pub no_hand: usize,
    /// Wall-clock seconds from the loop's start.
    pub seconds: f64,
    /// Where the records went.
    pub out: String,
}

impl LoopSummary {
    /// The summary printed to standard error: frames, fps, the final shape ±2σ ([`summary`]).
    pub fn report(&self) -> String {
        summary(&self.estimate, self.tracks, self.frames, self.no_hand, self.seconds, &self.out)
    }
}

impl<'a> FrameLoop<'a> {
    /// A loop for frames of `size` through `stage`, writing into `outputs`.
    pub fn new(model: &'a HandModel, stage: FrameStage, size: (u32, u32), outputs: Outputs, bar: ProgressBar) -> Self {
        FrameLoop {
            model,
            size,
            stage,
            outputs,
            bar,
            flush_each: false,
            frames: 0,
            no_hand: 0,
            last: None,
            started: Instant::now(),
        }
    }

    /// Flushes the output after every record, so that a stream's records leave as its frames
    /// arrive.
    pub fn flushing_each_record(mut self) -> Self {
        self.flush_each = true;
        self
    }

    /// Tracks one frame, named `label` in messages and records, `name` in the overlay and
    /// mask folders.
    ///
    /// # Errors
    /// A SIGINT or SIGTERM, a frame that cannot be decoded, a tracker failure, an output
    /// that cannot be written.
    pub fn push(&mut self, input: PngInput<'_>, label: &str, name: &Path) -> Result<()> {
        interrupt::check()?;
        let i = self.frames;
        let StageOutput { estimate: est, observation: obs, no_hand, no_hand_reason, reinitialised, track, timing } =
            self.stage.process(input, label)?;
        if let Some(reason) = no_hand_reason {
            self.bar.suspend(|| eprintln!("note: {label}: no hand found, prediction only ({reason})"));
        }
        if reinitialised {
            self.bar.suspend(|| eprintln!("note: {label}: track lost or drifting, restarted from this frame"));
        }
        self.no_hand += usize::from(no_hand);
        let rec =
            TrackRecord::new(i, label.to_string(), &est, &obs, FrameFlags { no_hand, reinitialised, track }, timing);
        if let Some(dir) = &self.outputs.overlays {
            let others: Vec<&[f64]> = est.hypotheses.iter().skip(1).map(|h| h.mean.as_slice()).collect();
            let png = overlay_png(
                self.stage.silhouette(),
                self.size,
                self.model,
                est.mean.as_slice(),
                &others,
                &rec.observed,
            )
            .map_err(|e| anyhow!("{}: {e}", dir.target().join(name).display()))?;
            dir.write(name, &png)?;
        }
        if let Some(dir) = &self.outputs.masks {
            let mask = self.stage.silhouette().cloned().unwrap_or_else(|| Mask::new(self.size.0, self.size.1));
            let mut png = Vec::new();
            mask.to_gray_image()
                .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
                .map_err(|e| anyhow!("{}: {e}", dir.target().join(name).display()))?;
            dir.write(name, &png)?;
        }
        self.outputs.sink.write_json_line(&rec)?;
        if self.flush_each {
            self.outputs.sink.flush()?;
        }
        self.bar.inc(1);
        self.frames += 1;
        self.last = Some(est);
        Ok(())
    }

    /// Commits the overlays, the masks and the output.
    ///
    /// # Errors
    /// No frame was tracked; the outputs cannot be finished (or a signal arrived).
    pub fn finish(self) -> Result<LoopSummary> {
        self.bar.finish_and_clear();
        let Outputs { sink, overlays, masks } = self.outputs;
        let out = sink.describe();
        for dir in [overlays, masks].into_iter().flatten() {
            dir.commit()?;
        }
        sink.commit()?;
        let estimate = self.last.ok_or_else(|| anyhow!("no frames"))?;
        let seconds = self.started.elapsed().as_secs_f64();
        let tracks = self.stage.tracks();
        Ok(LoopSummary { estimate, tracks, frames: self.frames, no_hand: self.no_hand, seconds, out })
    }
}

/// The overlay file name of a frame: the frame's own file name, else `frame_NNNN.png`.
pub fn overlay_name(path: Option<&Path>, i: usize) -> PathBuf {
    path.and_then(Path::file_name).map(PathBuf::from).unwrap_or_else(|| format!("frame_{i:04}.png").into())
}

/// Runs `handfit track`.
pub fn run(args: &TrackArgs) -> Result<()> {
    if args.print_config {
        print!("{}", default_config_toml()?);
        return Ok(());
    }
    super::flags::check_track_flags(&args.tracking)?;
    interrupt::install()?;
    let from_stdin = args.inputs.iter().any(|p| p.as_os_str() == STDIN_INPUT);
    if from_stdin && args.inputs.len() > 1 {
        return Err(anyhow!("`-` (frames on standard input) must be the only input"));
    }
    if from_stdin && std::io::stdin().is_terminal() {
        return Err(anyhow!(
            "`-`: standard input is a terminal; pipe a PNG stream into it (ffmpeg -i video.mp4 -f image2pipe -vcodec png - | handfit track -)"
        ));
    }
    let frames = if from_stdin { Vec::new() } else { collect_frames(&args.inputs)? };
    let size = if from_stdin { None } else { Some(check_frames(&frames)?) };
    let model = load_model(&args.setup.model)?;
    let cons = load_constraints(&model, args.setup.constraints.as_ref())?;
    let files = if from_stdin { &[][..] } else { &args.inputs[..] };
    let inputs: Vec<&Path> = files
        .iter()
        .chain(&frames)
        .chain(&args.setup.init)
        .chain(&args.setup.constraints)
        .chain(&args.background)
        .map(PathBuf::as_path)
        .chain(std::iter::once(Path::new(&args.setup.model)))
        .collect();
    let out_path = match &args.out {
        Some(p) => p.clone(),
        None if from_stdin => Path::new(DEFAULT_OUT_ROOT).join("stdin").join("track.jsonl"),
        None => default_out(&args.inputs),
    };
    if out_path.as_os_str() != "-" {
        refuse_inputs("--out", &out_path, inputs.iter().copied())?;
    }
    for (flag, dir) in [("--overlay", &args.overlay), ("--masks", &args.masks)] {
        let Some(dir) = dir else { continue };
        refuse_inputs(flag, dir, inputs.iter().copied())?;
        refuse_input_folders(flag, dir, frames.iter().map(PathBuf::as_path))?;
    }
    if args.out.is_none() {
        if let Some(dir) = out_path.parent() {
            ensure_dir(dir)?;
        }
    }
    let sink = Sink::open(&out_path)?;
    let overlays = args.overlay.as_deref().map(StagedDir::create).transpose()?;
    let masks = args.masks.as_deref().map(StagedDir::create).transpose()?;
    let mut config = args.tracking.pipeline_config()?;
    if let Some(p) = &args.background {
        config.mask.background.path = Some(p.clone());
    }
    if let [dir] = args.inputs.as_slice() {
        let beside = dir.join(BACKGROUND_FILE);
        if dir.is_dir() && !config.mask.background.is_configured() && beside.is_file() {
            log::info!("background difference against {}", beside.display());
            config.mask.background.path = Some(beside);
        }
    }
    let outputs = Outputs { sink, overlays, masks };
    let summary = match size {
        Some(size) => {
            let mut stage = new_stage(args.setup.init.as_deref(), &model, &cons, config, size)?;
            stage.prepare_background(&frames)?;
            let mut lp = FrameLoop::new(&model, stage, size, outputs, progress(frames.len()));
            for (i, path) in frames.iter().enumerate() {
                lp.push(path.into(), &path.display().to_string(), &overlay_name(Some(path), i))?;
            }
            lp.finish()?
        }
        None => track_stream(args, &model, &cons, config, outputs)?,
    };
    eprintln!("{}", summary.report());
    if let Some(dir) = &args.overlay {
        eprintln!("overlays written to {}", dir.display());
    }
    if let Some(dir) = &args.masks {
        eprintln!("masks written to {}", dir.display());
    }
    Ok(())
}

/// The stage of a sequence of frames of `size`, from an `--init` file or the first-frame
/// search.
///
/// # Errors
/// An unreadable or unfitting `init` file; a pipeline that cannot start.
pub fn new_stage(
    init: Option<&Path>,
    model: &HandModel,
    cons: &ConstraintSet,
    config: PipelineConfig,
    size: (u32, u32),
) -> Result<FrameStage> {
    let prior = init_prior(init, model, cons, size)?;
    FrameStage::new(model, cons, config, size, prior).map_err(|e| match init {
        Some(p) => anyhow!("{}: {e}", p.display()),
        None => e,
    })
}
