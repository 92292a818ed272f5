//! Why do the reported bands not narrow? The default path reports, for the lengths, the
//! tracks' median with a band that combines the tracks' median variance with their spread
//! (`TrackReport::Median`). This experiment tracks every sequence with truth as `handfit
//! track` does (the default pipeline, or `--config`) and, at every frame, reads every
//! track's own estimate as well as the reported one. Per model it prints, over the links
//! `r_f_k` (not the palm), sequences and starts:
//!
//! - each track's own mean s·r std at its first and last frame, and their ratio;
//! - the tracks' spread (the std of the tracks' s·r about their mean) at the first and last
//!   frame;
//! - each track's own ±2σ coverage of the truth's s·r over frames 10 on, its mean
//!   (e/σ)² at the last frame, and its worst final |e|;
//! - the reported estimate's std at the first and last frame, its coverage and (e/σ)².
//!
//! Each track is scored in the labelling (the two-finger mirror, DESIGN.md §7) that gives it
//! the smaller worst final error, the reported estimate likewise, as `handfit bench` does.
//!
//!   cargo run --release --example track_spread -- fixtures/foreign/*/ --starts 0,10,20
//!   cargo run --release --example track_spread -- fixtures/foreign/two_0* --config T.toml --frames

use clap::Parser;
use handfit::core::model::HandModel;
use handfit::core::tracker::Estimate;
use handfit::vision::pipeline::{Pipeline, PipelineConfig};
use std::path::{Path, PathBuf};

/// Frames before this (counted from the start) are left out of the coverage, as in `handfit
/// bench` (the start-up transient).
const COVERAGE_FROM_FRAME: usize = 10;

#[derive(Parser)]
struct Args {
    /// Sequence folders, each with `frame_*.png` and `truth.jsonl`.
    #[arg(required = true)]
    seqs: Vec<PathBuf>,
    /// A pipeline configuration (TOML, as `handfit track --config`); default the defaults.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Start frames: each sequence is tracked from each (a later start is another start
    /// from an arbitrary pose).
    #[arg(long, value_delimiter = ',', default_value = "0")]
    starts: Vec<usize>,
    /// Print each run's line, not only the summaries.
    #[arg(long)]
    frames: bool,
}

type Json = serde_json::Value;

/// One frame's truth: `s · r` per link name.
struct Truth {
    scale_free: Vec<(String, f64)>,
}

fn read_truth(dir: &Path) -> Vec<Truth> {
    let text = std::fs::read_to_string(dir.join("truth.jsonl")).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Json = serde_json::from_str(l).expect("a truth record");
            let sf = v["scale_free"].as_object().expect("scale_free");
            Truth { scale_free: sf.iter().map(|(k, x)| (k.clone(), x.as_f64().expect("a number"))).collect() }
        })
        .collect()
}

/// The link names `r_f_k` of a model.
fn links(model: &HandModel) -> Vec<String> {
    model.layout().names().iter().filter(|n| n.starts_with("r_")).map(|n| n.to_string()).collect()
}

/// `name` in the other finger's labelling of the two-finger mirror (`r_0_k` ↔ `r_1_k`).
fn mirrored(name: &str) -> String {
    if let Some(rest) = name.strip_prefix("r_0_") {
        format!("r_1_{rest}")
    } else if let Some(rest) = name.strip_prefix("r_1_") {
        format!("r_0_{rest}")
    } else {
        name.to_string()
    }
}

/// s·r and its std per link of an estimate.
fn lengths(e: &Estimate, names: &[String]) -> Vec<(f64, f64)> {
    names
        .iter()
        .map(|n| {
            let l = e.scale_free.iter().find(|l| &l.name == n).expect("a scale-free length");
            (l.value, l.std)
        })
        .collect()
}

/// The truth's s·r per link, in the labelling `mirror`.
fn truth_lengths(t: &Truth, names: &[String], mirror: bool) -> Vec<f64> {
    names
        .iter()
        .map(|n| {
            let key = if mirror { mirrored(n) } else { n.clone() };
            t.scale_free.iter().find(|(k, _)| *k == key).map(|(_, v)| *v).expect("the truth's length")
        })
        .collect()
}

/// One series of estimates (a track's, or the reported one): (s·r, std) per link per frame.
type Series = Vec<Vec<(f64, f64)>>;

/// Scores of one series against the truth, in the labelling with the smaller worst final
/// error.
struct Scored {
    std_first: f64,
    std_last: f64,
    covered: usize,
    counted: usize,
    z2_last: f64,
    worst_last: f64,
}

fn score(series: &Series, truth: &[&Truth], names: &[String], mirror_model: bool) -> Scored {
    let last = series.len() - 1;
    let worst_in = |mirror: bool| {
        let t = truth_lengths(truth[last], names, mirror);
        series[last].iter().zip(&t).map(|((v, _), t)| (v - t).abs()).fold(0.0, f64::max)
    };
    let mirror = mirror_model && worst_in(true) < worst_in(false);
    let mean_std = |k: usize| series[k].iter().map(|(_, s)| s).sum::<f64>() / names.len() as f64;
    let (mut covered, mut counted) = (0, 0);
    for (k, frame) in series.iter().enumerate().skip(COVERAGE_FROM_FRAME.min(series.len() / 2)) {
        let t = truth_lengths(truth[k], names, mirror);
        for ((v, s), t) in frame.iter().zip(&t) {
            counted += 1;
            covered += usize::from((v - t).abs() <= 2.0 * s);
        }
    }
    let t = truth_lengths(truth[last], names, mirror);
    let z2_last =
        series[last].iter().zip(&t).map(|((v, s), t)| ((v - t) / s).powi(2)).sum::<f64>() / names.len() as f64;
    Scored { std_first: mean_std(0), std_last: mean_std(last), covered, counted, z2_last, worst_last: worst_in(mirror) }
}

/// The std of the tracks' s·r about their mean at frame `k`, averaged over the links.
fn spread(tracks: &[Series], k: usize, n_links: usize) -> f64 {
    let present: Vec<&Series> = tracks.iter().filter(|s| s.len() > k).collect();
    if present.len() < 2 {
        return f64::NAN;
    }
    let n = present.len() as f64;
    (0..n_links)
        .map(|l| {
            let mean = present.iter().map(|s| s[k][l].0).sum::<f64>() / n;
            (present.iter().map(|s| (s[k][l].0 - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        })
        .sum::<f64>()
        / n_links as f64
}

/// One run's figures.
struct Run {
    model: &'static str,
    tracks: Vec<Scored>,
    reported: Scored,
    spread_first: f64,
    spread_last: f64,
}

fn run(dir: &Path, start: usize, base: &PipelineConfig) -> Option<Run> {
    let truth_all = read_truth(dir);
    let five = truth_all.first()?.scale_free.iter().any(|(k, _)| k.starts_with("r_4_"));
    let model = if five { HandModel::five_finger() } else { HandModel::two_finger() };
    let names = links(&model);
    let cons = model.default_constraints().expect("the model's constraints");
    let mut pipeline = Pipeline::new(model, cons, base.clone()).expect("a pipeline");
    let mut frames: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("a sequence folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("frame_") && n.ends_with(".png"))
        })
        .collect();
    frames.sort();
    let mut tracks: Vec<Series> = Vec::new();
    let mut reported: Series = Vec::new();
    let mut truth = Vec::new();
    for (k, path) in frames.iter().enumerate().skip(start) {
        let png = std::fs::read(path).expect("a frame");
        let result = pipeline.step_png(png.as_slice()).expect("a pipeline step");
        reported.push(lengths(&result.estimate, &names));
        for (i, e) in pipeline.track_estimates().iter().enumerate() {
            if tracks.len() <= i {
                tracks.push(Vec::new());
            }
            tracks[i].push(lengths(e, &names));
        }
        truth.push(&truth_all[k]);
    }
    if reported.is_empty() || tracks.iter().any(|s| s.len() != reported.len()) {
        return None;
    }
    let last = reported.len() - 1;
    Some(Run {
        model: if five { "five" } else { "two" },
        tracks: tracks.iter().map(|s| score(s, &truth, &names, !five)).collect(),
        reported: score(&reported, &truth, &names, !five),
        spread_first: spread(&tracks, 0, names.len()),
        spread_last: spread(&tracks, last, names.len()),
    })
}

/// The median of the finite values of `v`, NaN when there are none.
fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    handfit::core::stats::median_in_place(&mut v).unwrap_or(f64::NAN)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn main() {
    let args = Args::parse();
    let config = match &args.config {
        Some(p) => {
            toml::from_str(&std::fs::read_to_string(p).expect("the configuration")).expect("a pipeline configuration")
        }
        None => PipelineConfig::default(),
    };
    let mut runs = Vec::new();
    for dir in &args.seqs {
        for &start in &args.starts {
            let Some(r) = run(dir, start, &config) else {
                eprintln!("{}: from {start}: a track without every frame, left out", dir.display());
                continue;
            };
            if args.frames {
                let own: Vec<String> = r
                    .tracks
                    .iter()
                    .map(|t| format!("{:.1}/{:.2}/{:.1}", t.worst_last, t.std_last / t.std_first, t.z2_last))
                    .collect();
                println!(
                    "{} from {start}: reported worst {:.2} std {:.2} → {:.2} z² {:.1}; spread {:.2} → {:.2}; tracks (worst/std ratio/z²) {}",
                    dir.display(),
                    r.reported.worst_last,
                    r.reported.std_first,
                    r.reported.std_last,
                    r.reported.z2_last,
                    r.spread_first,
                    r.spread_last,
                    own.join(" ")
                );
            }
            runs.push(r);
        }
    }
    println!(
        "model runs | track: std first, last, ratio of means; coverage; median (e/σ)² last; median worst | \
         spread first, last | reported: std first, last, ratio; coverage; median (e/σ)² last"
    );
    for model in ["two", "five"] {
        let rs: Vec<&Run> = runs.iter().filter(|r| r.model == model).collect();
        if rs.is_empty() {
            continue;
        }
        let all: Vec<&Scored> = rs.iter().flat_map(|r| r.tracks.iter()).collect();
        let first = mean(&all.iter().map(|t| t.std_first).collect::<Vec<_>>());
        let last = mean(&all.iter().map(|t| t.std_last).collect::<Vec<_>>());
        let cov = all.iter().map(|t| t.covered).sum::<usize>() as f64
            / all.iter().map(|t| t.counted).sum::<usize>().max(1) as f64;
        let rep: Vec<&Scored> = rs.iter().map(|r| &r.reported).collect();
        let rfirst = mean(&rep.iter().map(|t| t.std_first).collect::<Vec<_>>());
        let rlast = mean(&rep.iter().map(|t| t.std_last).collect::<Vec<_>>());
        let rcov = rep.iter().map(|t| t.covered).sum::<usize>() as f64
            / rep.iter().map(|t| t.counted).sum::<usize>().max(1) as f64;
        println!(
            "{model} {} | {first:.2} {last:.2} {:.2}; {cov:.2}; {:.1}; {:.2} | {:.2} {:.2} | {rfirst:.2} {rlast:.2} {:.2}; {rcov:.2}; {:.1}",
            rs.len(),
            last / first,
            median(all.iter().map(|t| t.z2_last).collect()),
            median(all.iter().map(|t| t.worst_last).collect()),
            mean(&rs.iter().map(|r| r.spread_first).collect::<Vec<_>>()),
            mean(&rs.iter().map(|r| r.spread_last).collect::<Vec<_>>()),
            rlast / rfirst,
            median(rep.iter().map(|t| t.z2_last).collect()),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth(pairs: &[(&str, f64)]) -> Truth {
        Truth { scale_free: pairs.iter().map(|(k, v)| (k.to_string(), *v)).collect() }
    }

    #[test]
    fn the_mirror_swaps_the_two_fingers_only() {
        assert_eq!(mirrored("r_0_2"), "r_1_2");
        assert_eq!(mirrored("r_1_3"), "r_0_3");
        assert_eq!(mirrored("r_2_1"), "r_2_1");
        assert_eq!(mirrored("palm_w"), "palm_w");
    }

    #[test]
    fn a_track_on_the_mirrored_labelling_is_scored_in_it() {
        let names = vec!["r_0_1".to_string(), "r_1_1".to_string()];
        let t = truth(&[("r_0_1", 30.0), ("r_1_1", 40.0)]);
        let frames: Vec<&Truth> = vec![&t; 24];
        // The track holds finger 1's length where the truth has finger 0's, within 1 px.
        let series: Series = vec![vec![(40.5, 1.0), (29.5, 1.0)]; 24];
        let mirrored = score(&series, &frames, &names, true);
        assert!((mirrored.worst_last - 0.5).abs() < 1e-12);
        assert_eq!((mirrored.covered, mirrored.counted), (28, 28), "frames 10 to 23, two links each");
        assert!((mirrored.z2_last - 0.25).abs() < 1e-12);
        // A model without the mirror scores it as it stands.
        let plain = score(&series, &frames, &names, false);
        assert!((plain.worst_last - 10.5).abs() < 1e-12);
        assert_eq!(plain.covered, 0);
    }

    #[test]
    fn the_spread_is_the_tracks_sample_std() {
        let a: Series = vec![vec![(10.0, 1.0)]];
        let b: Series = vec![vec![(12.0, 1.0)]];
        assert_eq!(spread(&[a.clone(), a.clone()], 0, 1), 0.0);
        assert!((spread(&[a.clone(), b], 0, 1) - 2f64.sqrt()).abs() < 1e-12);
        assert!(spread(&[a], 0, 1).is_nan(), "one track has no spread");
    }
}
