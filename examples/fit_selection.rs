//! Several tracks of one sequence, and the one whose outline fits the silhouettes best. The
//! vision loop is chaotic: one process-noise value changed by 1e-13 of itself sends a
//! sequence to another optimum. This runs the outline pipeline on each sequence `runs`
//! times (run 0 with the defaults, the others with the angle or the translation process
//! noise scaled by 1 ± 1e-13), scores each run's final worst |s·r − truth s·r| over the link
//! lengths (up to the two-finger mirror), and picks per sequence the run with the least
//! mean outline fit over its frames (`outline_fit`: the two-sided truncated distance at the
//! estimate's mean), which needs no truth. Prints the per-sequence figures and, per model,
//! the median worst error and the runs beyond 10 px of each run alone, of the pick, and of
//! the best run (which only the truth can pick).
//!
//!   cargo run --release --example fit_selection -- fixtures/foreign/two_0* --model two-finger
//!   cargo run --release --example fit_selection -- fixtures/foreign/five_0* --model five-finger

use clap::Parser;
use handfit::core::mirror::mirror_pairing;
use handfit::core::model::HandModel;
use handfit::vision::outline::outline_fit_on_mask;
use handfit::vision::outline::OutlineConfig;
use handfit::vision::pipeline::{Pipeline, PipelineConfig};
use handfit::vision::{load_silhouette, MaskConfig};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

#[derive(Parser)]
struct Args {
    /// Sequence folders: PNG frames and truth.jsonl.
    seqs: Vec<PathBuf>,
    /// Model: two-finger or five-finger.
    #[arg(long, default_value = "two-finger")]
    model: String,
    /// Tracks per sequence (at most 5: the defaults, angle noise × (1 ± 1e-13), translation
    /// noise × (1 ± 1e-13)).
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// The width scale the fit's link radii are calibrated at before they are measured.
    #[arg(long, default_value_t = 1.8)]
    width_scale: f64,
    /// Distances beyond this count as this in the fit (px).
    #[arg(long, default_value_t = 10.0)]
    gate: f64,
    /// Start each track at this frame (later frames only).
    #[arg(long, default_value_t = 0)]
    start: usize,
    /// Where the tracks differ: `noise`, the process noise × (1 ± 1e-13) (the rounding
    /// spread); `draws`, run 0's first-frame prior with its mean drawn from itself (seeded),
    /// the same settings for all; `guesses`, one pipeline of `runs` tracks
    /// (`tracks.count`), started from the first frame's search's best guesses, "picked"
    /// being the track it reports.
    #[arg(long, value_enum, default_value_t = Diversity::Noise)]
    diversity: Diversity,
}

/// Where the tracks of one sequence differ (`--diversity`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Diversity {
    Noise,
    Draws,
    Guesses,
}

type Json = serde_json::Value;

/// The truth's scale-free lengths by frame file name.
fn truth_of(seq: &Path) -> Result<HashMap<String, HashMap<String, f64>>, Box<dyn std::error::Error>> {
    let mut out = HashMap::new();
    for line in std::fs::read_to_string(seq.join("truth.jsonl"))?.lines() {
        let r: Json = serde_json::from_str(line)?;
        let file = r["file"].as_str().unwrap_or_default().rsplit('/').next().unwrap_or_default().to_string();
        let sf =
            r["scale_free"].as_object().map(|m| m.iter().filter_map(|(k, v)| Some((k.clone(), v.as_f64()?))).collect());
        out.insert(file, sf.unwrap_or_default());
    }
    Ok(out)
}

/// The pipeline configuration of run `k`.
fn config_of(k: usize) -> PipelineConfig {
    let mut c = PipelineConfig::record_only();
    c.observe.outline = Some(OutlineConfig::default());
    let e = 1e-13;
    let pn = &mut c.tracker.process_noise;
    match k {
        1 => pn.angle *= 1.0 + e,
        2 => pn.angle *= 1.0 - e,
        3 => pn.translation *= 1.0 + e,
        4 => pn.translation *= 1.0 - e,
        _ => {}
    }
    c
}

/// The worst |s·r − truth| over the link lengths of `est` against the truth's scale-free
/// lengths `t`, up to the mirror relabelling `pair` where the model has one.
fn final_worst(
    est: &handfit::core::tracker::Estimate,
    t: &HashMap<String, f64>,
    fingers: usize,
    pair: Option<&Vec<usize>>,
) -> f64 {
    let worst = |perm: &dyn Fn(usize) -> usize| -> f64 {
        let mut w: f64 = 0.0;
        for f in 0..fingers {
            for j in 1..=3 {
                let e = est.scale_free_of(&format!("r_{f}_{j}")).map_or(f64::NAN, |s| s.value);
                let x = t.get(&format!("r_{}_{j}", perm(f))).copied().unwrap_or(f64::NAN);
                w = w.max((e - x).abs());
            }
        }
        w
    };
    let w = worst(&|f| f);
    pair.map_or(w, |p| w.min(worst(&|f| p[f])))
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        0.5 * (v[(v.len() - 1) / 2] + v[v.len() / 2])
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let model = match args.model.as_str() {
        "five-finger" => HandModel::five_finger(),
        _ => HandModel::two_finger(),
    };
    let constraints = model.default_constraints()?;
    let runs = args.runs.clamp(1, 5);
    let pair = mirror_pairing(&model);
    let fingers = model.finger_count();
    // Per sequence: each run's final worst error and mean fit.
    let mut table: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for seq in &args.seqs {
        let truth = truth_of(seq)?;
        let mut frames: Vec<PathBuf> = std::fs::read_dir(seq)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().is_some_and(|x| x == "png") && p.file_name().is_some_and(|n| n != "background.png")
            })
            .collect();
        frames.sort();
        let frames = &frames[args.start.min(frames.len())..];
        let mut per_run = Vec::new();
        if args.diversity == Diversity::Guesses {
            let mut c = config_of(0);
            c.tracks.count = runs;
            let mut pipeline = Pipeline::new(model.clone(), constraints.clone(), c)?;
            let mut reported = 0;
            let mut last_name = String::new();
            for path in frames {
                reported = pipeline.step_png(path.as_path())?.track;
                last_name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
            }
            let t = truth.get(&last_name).ok_or("a frame without truth")?;
            for (k, est) in pipeline.track_estimates().iter().enumerate() {
                let w = final_worst(est, t, fingers, pair.as_ref());
                // The reported track gets the least "fit", so the pick below is it.
                per_run.push((w, if k == reported { 0.0 } else { 1.0 }));
            }
            let name = seq.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
            let cells: Vec<String> = per_run.iter().map(|(w, _)| format!("{w:.2} px")).collect();
            println!("{name}: reported track {reported}; {}", cells.join(", "));
            table.push((name, per_run));
            continue;
        }
        let mut first_prior: Option<handfit::core::gaussian::Gaussian> = None;
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        for k in 0..runs {
            let mut pipeline = match (args.diversity, first_prior.as_ref()) {
                (Diversity::Draws, Some(g)) if k > 0 => {
                    let l = g.cov.clone().cholesky().ok_or("a prior that is not positive definite")?.l();
                    let z = nalgebra::DVector::from_fn(g.mean.len(), |_, _| rng.sample::<f64, _>(StandardNormal));
                    let mean = &g.mean + l * z;
                    Pipeline::with_prior(model.clone(), constraints.clone(), mean, g.cov.clone(), config_of(0))?
                }
                (Diversity::Draws, _) => Pipeline::new(model.clone(), constraints.clone(), config_of(0))?,
                (Diversity::Noise | Diversity::Guesses, _) => {
                    Pipeline::new(model.clone(), constraints.clone(), config_of(k))?
                }
            };
            let (mut fit_sum, mut n, mut last) = (0.0, 0usize, None);
            for path in frames {
                let r = pipeline.step_png(path.as_path())?;
                let mask = load_silhouette(path, &MaskConfig::default())?;
                fit_sum += outline_fit_on_mask(&model, &mask, r.estimate.mean.as_slice(), args.width_scale, args.gate)?
                    .unwrap_or(f64::INFINITY);
                n += 1;
                last = Some((path.clone(), r.estimate));
                if first_prior.is_none() {
                    first_prior = pipeline.initial_prior().cloned();
                }
            }
            let Some((path, est)) = last else { continue };
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
            let t = truth.get(&name).ok_or("a frame without truth")?;
            let w = final_worst(&est, t, fingers, pair.as_ref());
            per_run.push((w, fit_sum / n.max(1) as f64));
        }
        let name = seq.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        let cells: Vec<String> = per_run.iter().map(|(w, c)| format!("{w:.2} px / fit {c:.2}")).collect();
        println!("{name}: {}", cells.join(", "));
        table.push((name, per_run));
    }
    let count = |v: &[f64]| v.iter().filter(|w| **w > 10.0).count();
    for k in 0..runs {
        let mut w: Vec<f64> = table.iter().filter_map(|(_, r)| r.get(k).map(|x| x.0)).collect();
        let beyond = count(&w);
        println!("run {k} alone: median worst {:.2} px, {beyond} beyond 10 px", median(&mut w));
    }
    let pick = |r: &[(f64, f64)]| r.iter().min_by(|a, b| a.1.total_cmp(&b.1)).map_or(f64::NAN, |x| x.0);
    let best = |r: &[(f64, f64)]| r.iter().map(|x| x.0).fold(f64::INFINITY, f64::min);
    let mut picked: Vec<f64> = table.iter().map(|(_, r)| pick(r)).collect();
    let mut oracle: Vec<f64> = table.iter().map(|(_, r)| best(r)).collect();
    let (bp, bo) = (count(&picked), count(&oracle));
    println!("picked by the fit: median worst {:.2} px, {bp} beyond 10 px", median(&mut picked));
    println!("best run (by the truth): median worst {:.2} px, {bo} beyond 10 px", median(&mut oracle));
    Ok(())
}
