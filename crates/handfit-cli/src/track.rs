//! `handfit track`: a PNG sequence → one JSON record per frame.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Result};
use clap::Args;
use handfit::core::tracker::Estimate;
use handfit::vision::Mask;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::frames::{check_frames, collect_frames, BACKGROUND_FILE};
use super::interrupt;
use super::output::{ensure_dir, refuse_input_folders, refuse_inputs, Sink, StagedDir};
use super::overlay::overlay_png;
use super::record::TrackRecord;
use super::setup::{init_prior, load_constraints, load_model};
use super::stage::{FrameStage, StageOutput};
use super::tracking::{default_config_toml, TrackingArgs};

/// Folder (under the current directory) of the default output: `handfit-out/<NAME>/track.jsonl`
/// where NAME is the input folder's name (or the first frame's folder's name).
pub const DEFAULT_OUT_ROOT: &str = "handfit-out";

/// Track hand pose and shape through a sequence of silhouette PNGs.
///
/// Frames: one folder (its *.png files in natural order, frame_2.png before
/// frame_10.png; other files are ignored) or PNG files in the order given. All frames
/// must be PNGs of one size. Each frame: PNG → silhouette mask → features → rough pose
/// → observation → constrained EKF step.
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
/// exits with 130 or 143. A summary (frames, fps, final shape ±2σ)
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
///   handfit track camera/ --segment background --background empty_scene.png --masks run_masks
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct TrackArgs {
    /// A folder of PNG frames, or PNG files.
    #[arg(required_unless_present = "print_config", value_name = "DIR | FILE...")]
    pub inputs: Vec<PathBuf>,
    /// Model: `two-finger`, `five-finger` or a model TOML file.
    #[arg(long, default_value = "two-finger")]
    pub model: String,
    /// Constraints TOML (default: the model's own set, Table 1 for two fingers).
    #[arg(long)]
    pub constraints: Option<PathBuf>,
    /// Initial belief, JSON: {"mean": {name: value}, "std": {name: value}} (partial,
    /// overriding the default prior) or {"mean": …, "cov": [[…]]} (full, state order).
    #[arg(long, value_name = "PATH.json")]
    pub init: Option<PathBuf>,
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

fn summary(est: &Estimate, frames: usize, no_hand: usize, seconds: f64, out: &str) -> String {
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
    s += &format!("records written to {out}");
    s
}

/// Runs `handfit track`.
pub fn run(args: &TrackArgs) -> Result<()> {
    if args.print_config {
        print!("{}", default_config_toml()?);
        return Ok(());
    }
    super::flags::check_track_flags(&args.tracking)?;
    interrupt::install()?;
    let frames = collect_frames(&args.inputs)?;
    let size = check_frames(&frames)?;
    let model = load_model(&args.model)?;
    let cons = load_constraints(&model, args.constraints.as_ref())?;
    let inputs: Vec<&Path> = args
        .inputs
        .iter()
        .chain(&frames)
        .chain(&args.init)
        .chain(&args.constraints)
        .chain(&args.background)
        .map(PathBuf::as_path)
        .chain(std::iter::once(Path::new(&args.model)))
        .collect();
    let out_path = match &args.out {
        Some(p) => p.clone(),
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
    let mut sink = Sink::open(&out_path)?;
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
    let prior = init_prior(args.init.as_deref(), &model, &cons, size)?;
    let mut stage = FrameStage::new(&model, &cons, config, size, prior).map_err(|e| match &args.init {
        Some(p) => anyhow!("{}: {e}", p.display()),
        None => e,
    })?;
    stage.prepare_background(&frames)?;
    let bar = progress(frames.len());
    let started = Instant::now();
    let mut last = None;
    let mut no_hand_count = 0;
    for (i, path) in frames.iter().enumerate() {
        interrupt::check()?;
        let StageOutput { estimate: est, observation: obs, no_hand, no_hand_reason, reinitialised, timing } =
            stage.process(path)?;
        if let Some(reason) = no_hand_reason {
            bar.suspend(|| eprintln!("note: {}: no hand found, prediction only ({reason})", path.display()));
        }
        if reinitialised {
            bar.suspend(|| eprintln!("note: {}: track lost or drifting, restarted from this frame", path.display()));
        }
        no_hand_count += usize::from(no_hand);
        let rec = TrackRecord::new(i, path.display().to_string(), &est, &obs, no_hand, reinitialised, timing);
        let name = path.file_name().map(PathBuf::from).unwrap_or_else(|| format!("frame_{i:04}.png").into());
        if let Some(dir) = &overlays {
            let others: Vec<&[f64]> = est.hypotheses.iter().skip(1).map(|h| h.mean.as_slice()).collect();
            let png = overlay_png(stage.silhouette(), size, &model, est.mean.as_slice(), &others, &rec.observed)
                .map_err(|e| anyhow!("{}: {e}", dir.target().join(&name).display()))?;
            dir.write(&name, &png)?;
        }
        if let Some(dir) = &masks {
            let mask = stage.silhouette().cloned().unwrap_or_else(|| Mask::new(size.0, size.1));
            let mut png = Vec::new();
            mask.to_gray_image()
                .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
                .map_err(|e| anyhow!("{}: {e}", dir.target().join(&name).display()))?;
            dir.write(&name, &png)?;
        }
        sink.write_json_line(&rec)?;
        bar.inc(1);
        last = Some(est);
    }
    bar.finish_and_clear();
    let out = sink.describe();
    for dir in [overlays, masks].into_iter().flatten() {
        dir.commit()?;
    }
    sink.commit()?;
    let est = last.ok_or_else(|| anyhow!("no frames"))?;
    eprintln!("{}", summary(&est, frames.len(), no_hand_count, started.elapsed().as_secs_f64(), &out));
    if let Some(dir) = &args.overlay {
        eprintln!("overlays written to {}", dir.display());
    }
    if let Some(dir) = &args.masks {
        eprintln!("masks written to {}", dir.display());
    }
    Ok(())
}
