//! `handfit synth`: a rendered synthetic sequence with its truth.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Result};
use clap::Args;
use handfit::core::gaussian::Gaussian;
use handfit::core::geometry::HandGeometry;
use handfit::core::model::HandModel;
use handfit::core::prior::RoughPrior;
use handfit::core::sim::{paper_hand_shape, SimConfig, Simulator};
use handfit::vision::render::{render_silhouette_with, RenderConfig};
use handfit::vision::Mask;
use image::GrayImage;
use nalgebra::DVector;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use super::interrupt;
use super::output::{refuse_inputs, StagedDir};
use super::record::{Named, ProjectedRecord, TruthRecord};
use super::setup::{fallback_shape, load_constraints, load_model};

/// Gray levels of the rendered silhouette before degradations.
const FOREGROUND_GRAY: f64 = 210.0;
const BACKGROUND_GRAY: f64 = 40.0;
/// Fraction of the image width the hand spans at the default scale (wrist to straight fingertip).
const HAND_SPAN_OF_WIDTH: f64 = 0.55;
/// Radius range of the random blobs of `--blobs` (px).
const BLOB_RADIUS: (f64, f64) = (1.5, 4.0);

/// Render a synthetic sequence: PNG frames and their truth.
///
/// True states come from the seeded simulator (smooth motions sweeping the joint limits,
/// a slowly turning palm), masks from the silhouette renderer (palm box, capsule links),
/// then optional degradations. Writes DIR/frame_0000.png … and DIR/truth.jsonl (one
/// record per frame: the true state by name, the true scale s, the true scale-free
/// lengths s·r, the projected wrist and fingertips) and DIR/README.md (the command).
/// The files are written into a temporary folder beside DIR (.DIR.XXXXXX.partial) and
/// moved into place when all are done: a failed or interrupted run (SIGINT, SIGTERM)
/// leaves DIR as it was.
///
/// Example:
///   handfit synth --model two-finger --frames 40 --out seq --seed 3 --noise 0.002 --gray-noise 12 --blobs 3
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct SynthArgs {
    /// Model: `two-finger`, `five-finger` or a model TOML file.
    #[arg(long, default_value = "two-finger")]
    pub model: String,
    /// Constraints TOML (default: the model's own set); the motion respects them.
    #[arg(long)]
    pub constraints: Option<PathBuf>,
    /// Number of frames.
    #[arg(long, default_value_t = 40)]
    pub frames: usize,
    /// Output folder (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// Random seed (motion and degradations).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Image size as WIDTHxHEIGHT.
    #[arg(long, default_value = "320x240", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Weak-perspective scale s (default: the hand spans 55 % of the width).
    #[arg(long)]
    pub scale: Option<f64>,
    /// Relative amplitude of the scale's slow variation (ignored with --fixed-scale).
    #[arg(long, default_value_t = 0.05)]
    pub scale_amplitude: f64,
    /// Hold the scale constant (the true scale is in truth.jsonl either way).
    #[arg(long)]
    pub fixed_scale: bool,
    /// True r_0_3 of the two-finger model: 35 or 40 px selects the paper's hand B or C.
    #[arg(long, default_value_t = 35.0)]
    pub r03: f64,
    /// Degradation: probability that a pixel is flipped (salt and pepper).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Degradation: std of Gaussian gray-level noise (0–255 scale).
    #[arg(long, default_value_t = 0.0)]
    pub gray_noise: f64,
    /// Degradation: this many random small blobs per frame, half holes, half specks.
    #[arg(long, default_value_t = 0)]
    pub blobs: usize,
    /// Dark hand on a bright background.
    #[arg(long)]
    pub invert: bool,
    /// Draw no forearm (by default a forearm enters from beyond the image border, so the
    /// wrist is the narrowing between forearm and palm as in a real view).
    #[arg(long)]
    pub no_forearm: bool,
}

fn parse_size(s: &str) -> std::result::Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("{s:?}: expected WIDTHxHEIGHT, e.g. 320x240"))?;
    let w: u32 = w.trim().parse().map_err(|_| format!("{s:?}: bad width"))?;
    let h: u32 = h.trim().parse().map_err(|_| format!("{s:?}: bad height"))?;
    if !(16..=4096).contains(&w) || !(16..=4096).contains(&h) {
        return Err(format!("{s:?}: width and height must be in 16..=4096"));
    }
    Ok((w, h))
}

/// The true shape: the paper's hand for two fingers, else the centre of each constrained
/// range (the generic shape where open).
fn true_shape(model: &HandModel, cons: &handfit::core::constraints::ConstraintSet, r03: f64) -> Result<Vec<f64>> {
    if model.finger_count() == 2 {
        return Ok(paper_hand_shape(r03)?);
    }
    let l = model.layout();
    let mut pose = vec![0.0; l.dim()];
    pose[l.q(0)] = 1.0;
    let Gaussian { mean, cov: _ } = RoughPrior::default().build(model, cons, &pose, &fallback_shape(model))?;
    Ok(l.shape().map(|i| mean[i]).collect())
}

/// Applies the degradations to a mask and returns the 8-bit frame.
fn degrade(mask: &Mask, args: &SynthArgs, rng: &mut StdRng) -> GrayImage {
    let (w, h) = (mask.width(), mask.height());
    let mut fg: Vec<bool> = mask.as_slice().to_vec();
    for b in 0..args.blobs {
        let (cu, cv) = (rng.random_range(0.0..f64::from(w)), rng.random_range(0.0..f64::from(h)));
        let r = rng.random_range(BLOB_RADIUS.0..BLOB_RADIUS.1);
        let value = b % 2 == 1;
        for j in ((cv - r).max(0.0) as u32)..((cv + r).min(f64::from(h)) as u32) {
            for i in ((cu - r).max(0.0) as u32)..((cu + r).min(f64::from(w)) as u32) {
                if (f64::from(i) + 0.5 - cu).powi(2) + (f64::from(j) + 0.5 - cv).powi(2) <= r * r {
                    fg[(j * w + i) as usize] = value;
                }
            }
        }
    }
    if args.noise > 0.0 {
        for p in fg.iter_mut() {
            if rng.random_bool(args.noise) {
                *p = !*p;
            }
        }
    }
    let gauss = Normal::new(0.0, args.gray_noise.max(1e-12)).ok();
    let mut img = GrayImage::new(w, h);
    for (k, p) in img.pixels_mut().enumerate() {
        let (hi, lo) =
            if args.invert { (BACKGROUND_GRAY, FOREGROUND_GRAY) } else { (FOREGROUND_GRAY, BACKGROUND_GRAY) };
        let mut g = if fg[k] { hi } else { lo };
        if args.gray_noise > 0.0 {
            if let Some(d) = &gauss {
                g += d.sample(rng);
            }
        }
        p.0[0] = g.round().clamp(0.0, 255.0) as u8;
    }
    img
}

/// The file name of frame `frame`.
fn frame_name(frame: usize) -> String {
    format!("frame_{frame:04}.png")
}

/// True for the name of a file `handfit synth` writes with `frames` frames.
fn is_output_name(name: &str, frames: usize) -> bool {
    let frame = name
        .strip_prefix("frame_")
        .and_then(|n| n.strip_suffix(".png"))
        .and_then(|n| n.parse::<usize>().ok())
        .is_some_and(|n| n < frames && frame_name(n) == name);
    frame || name == "truth.jsonl" || name == "README.md"
}

/// Runs `handfit synth`.
pub fn run(args: &SynthArgs) -> Result<()> {
    interrupt::install()?;
    if args.frames == 0 {
        return Err(anyhow!("--frames must be at least 1"));
    }
    if !(0.0..=0.5).contains(&args.noise) {
        return Err(anyhow!("--noise {}: a flip probability must be in [0, 0.5]", args.noise));
    }
    if !(args.gray_noise >= 0.0) {
        return Err(anyhow!("--gray-noise {}: must be ≥ 0", args.gray_noise));
    }
    let model = load_model(&args.model)?;
    let cons = load_constraints(&model, args.constraints.as_ref())?;
    let l = model.layout();
    let shape = true_shape(&model, &cons, args.r03)?;
    let (w, h) = args.size;
    let span = shape[l.palm_h() - l.shape().start] + (1..=3).map(|k| shape[l.r(0, k) - l.shape().start]).sum::<f64>();
    let scale = args.scale.unwrap_or(HAND_SPAN_OF_WIDTH * f64::from(w) / span);
    if !(scale > 0.0 && scale.is_finite()) {
        return Err(anyhow!("--scale {scale}: must be positive"));
    }
    let mut config = SimConfig { seed: args.seed, ..SimConfig::default() };
    config.motion.centre = [0.3 * f64::from(w), 0.5 * f64::from(h)];
    config.motion.translation_amplitude = 0.04 * f64::from(w);
    config.motion.scale = scale;
    config.motion.scale_amplitude = if args.fixed_scale { 0.0 } else { args.scale_amplitude };
    let sim = Simulator::new(&model, &cons, &shape, config).map_err(|e| anyhow!("simulator: {e}"))?;
    let inputs: Vec<&Path> =
        args.constraints.iter().map(PathBuf::as_path).chain(std::iter::once(Path::new(&args.model))).collect();
    // Only what is already in the folder can be an input: check the entries it would replace.
    if let Ok(entries) = std::fs::read_dir(&args.out) {
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if is_output_name(&name, args.frames) {
                refuse_inputs("--out", &entry.path(), inputs.iter().copied())?;
            }
        }
    }
    let out = StagedDir::create(&args.out)?;
    let mut rng = StdRng::seed_from_u64(args.seed ^ 0x005e_ed0f_de9a_da7e);
    let render = if args.no_forearm { RenderConfig::default() } else { RenderConfig::with_forearm() };
    let truth_path = out.staged(Path::new("truth.jsonl"));
    let truth_error = |e: std::io::Error| anyhow!("{}: {e}", args.out.join("truth.jsonl").display());
    let mut truth = BufWriter::new(std::fs::File::create(&truth_path).map_err(truth_error)?);
    for frame in 0..args.frames {
        interrupt::check()?;
        let x: DVector<f64> = sim.truth_at(frame);
        let mask = render_silhouette_with(&model, x.as_slice(), w, h, &render)
            .map_err(|e| anyhow!("frame {frame}: rendering: {e}"))?;
        let img = degrade(&mask, args, &mut rng);
        let file = frame_name(frame);
        let mut png = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
        out.write(Path::new(&file), &png)?;
        let g = HandGeometry::from_state(&model, x.as_slice()).map_err(|e| anyhow!("frame {frame}: {e}"))?;
        let s = g.scale;
        let rec = TruthRecord {
            frame,
            file,
            truth: Named::from_state(&l, &x),
            scale: s,
            scale_free: Named(l.shape().map(|i| (l.name(i).unwrap_or_default(), s * x[i])).collect()),
            projected: ProjectedRecord {
                wrist: [g.wrist.x, g.wrist.y],
                tips: g.joints.iter().map(|js| [js[3].x, js[3].y]).collect(),
            },
        };
        serde_json::to_writer(&mut truth, &rec)?;
        truth.write_all(b"\n").map_err(truth_error)?;
    }
    truth.into_inner().map_err(|e| truth_error(e.into_error()))?;
    let command: Vec<String> = std::iter::once("handfit".to_string()).chain(std::env::args().skip(1)).collect();
    let readme = format!(
        "Synthetic {} sequence, {} frames of {w}x{h}, made by `handfit synth` (seed {}):\n\n    {}\n",
        model.name,
        args.frames,
        args.seed,
        command.join(" ")
    );
    out.write(Path::new("README.md"), readme.as_bytes())?;
    out.commit()?;
    eprintln!("synth: {} frames and truth.jsonl written to {} (scale {scale:.4})", args.frames, args.out.display());
    Ok(())
}
