//! Does the outline prefer the truth? For every frame of a sequence with `truth.jsonl`,
//! the outline's fit at the true state and at a track's mean: the mean of the truncated
//! squared distances, model to silhouette and silhouette to model, both ways without the
//! one-sided selection (every visible model outline point, every boundary point; each
//! distance truncated at the gate), with each state's link radii measured from the
//! silhouette across its own links. Where the track fits better than the truth, the
//! outline measurement prefers a wrong hand (the model's shapes differ from the
//! silhouette's); where the truth fits better, the tracker missed a better optimum. With
//! `--frames`, each frame's figures and the IoU of each state's rendered silhouette (capsule
//! links at `--width-scale`, no forearm) with the silhouette.
//!
//!   handfit track fixtures/foreign/two_05 --model two-finger --outline > /tmp/t.jsonl
//!   cargo run --release --example outline_at_truth -- fixtures/foreign/two_05 /tmp/t.jsonl

use clap::Parser;
use handfit::core::model::HandModel;
use handfit::vision::outline::outline_fit_on_mask;
use handfit::vision::render::{render_silhouette_with, RenderConfig};
use handfit::vision::{load_silhouette, Mask, MaskConfig};
use std::collections::HashMap;
use std::path::PathBuf;

#[derive(Parser)]
struct Args {
    /// Sequence folder: frames and truth.jsonl.
    seq: PathBuf,
    /// A track of it (`handfit track` JSONL).
    track: PathBuf,
    /// Model: two-finger or five-finger.
    #[arg(long, default_value = "two-finger")]
    model: String,
    /// Distances beyond this are counted as this (px).
    #[arg(long, default_value_t = 10.0)]
    gate: f64,
    /// The width scale the links' radii are calibrated at before they are measured (the
    /// rough stage's `width_scale`; the measurement searches within a factor of 2 of it).
    #[arg(long, default_value_t = 1.0)]
    width_scale: f64,
    /// Print every frame, not only the summary.
    #[arg(long)]
    frames: bool,
}

type Json = serde_json::Value;

/// The IoU of two masks of the same size.
fn overlap(a: &Mask, b: &Mask) -> f64 {
    let (mut inter, mut union) = (0usize, 0usize);
    for j in 0..a.height() as i32 {
        for i in 0..a.width() as i32 {
            let (p, q) = (a.get(i, j), b.get(i, j));
            inter += usize::from(p && q);
            union += usize::from(p || q);
        }
    }
    inter as f64 / union.max(1) as f64
}

fn state_of(model: &HandModel, named: &Json) -> Option<Vec<f64>> {
    model.layout().names().iter().map(|n| named.get(n)?.as_f64()).collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let model = match args.model.as_str() {
        "five-finger" => HandModel::five_finger(),
        _ => HandModel::two_finger(),
    };
    let mut truth: HashMap<String, Vec<f64>> = HashMap::new();
    for line in std::fs::read_to_string(args.seq.join("truth.jsonl"))?.lines() {
        let r: Json = serde_json::from_str(line)?;
        let file = r["file"].as_str().unwrap_or_default().rsplit('/').next().unwrap_or_default().to_string();
        if let Some(x) = state_of(&model, &r["truth"]) {
            truth.insert(file, x);
        }
    }
    let (mut better_truth, mut frames, mut sum_truth, mut sum_track) = (0usize, 0usize, 0.0, 0.0);
    for line in std::fs::read_to_string(&args.track)?.lines() {
        let r: Json = serde_json::from_str(line)?;
        let file = r["file"].as_str().unwrap_or_default().rsplit('/').next().unwrap_or_default().to_string();
        let (Some(xt), Some(xe)) = (truth.get(&file), state_of(&model, &r["mean"])) else { continue };
        let mask = load_silhouette(args.seq.join(&file), &MaskConfig::default())?;
        let fit = |x: &[f64]| {
            outline_fit_on_mask(&model, &mask, x, args.width_scale, args.gate).map(|f| f.unwrap_or(f64::INFINITY))
        };
        let (ct, ce) = (fit(xt)?, fit(&xe)?);
        let iou = |x: &[f64]| -> Result<f64, Box<dyn std::error::Error>> {
            let config = RenderConfig { width_scale: args.width_scale, ..RenderConfig::default() };
            Ok(overlap(&mask, &render_silhouette_with(&model, x, mask.width(), mask.height(), &config)?))
        };
        let (it, ie) = (iou(xt)?, iou(&xe)?);
        frames += 1;
        better_truth += usize::from(ct < ce);
        sum_truth += ct;
        sum_track += ce;
        if args.frames {
            println!("{file} truth {ct:.2} track {ce:.2} px², IoU truth {it:.3} track {ie:.3}");
        }
    }
    let n = frames.max(1) as f64;
    println!(
        "{}: {frames} frames, mean truncated squared distance at the truth {:.2} px², at the track {:.2} px²; \
         the truth fits better in {better_truth}",
        args.seq.display(),
        sum_truth / n,
        sum_track / n
    );
    Ok(())
}
