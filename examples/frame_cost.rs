//! Where a frame's time goes: a sequence of PNG frames tracked by `Pipeline::step_png`, and
//! per stage the median over the tracked frames (frame 0 and restarts left out) of the
//! pipeline's own timers, with the rough stage's renderings and how often it searched.
//! Criterion (`cargo bench --bench handfit -- pipeline`) times whole frames; this splits them.
//!
//!   cargo run --release --example frame_cost -- fixtures/two_finger
//!   cargo run --release --example frame_cost -- fixtures/foreign/five_00 --five --outline --when-needed

use std::path::PathBuf;
use std::time::Duration;

use clap::Parser;
use handfit::core::model::HandModel;
use handfit::vision::outline::OutlineConfig;
use handfit::vision::pipeline::{Pipeline, PipelineConfig, Timings};
use handfit::vision::rough::RoughEvery;

#[derive(Parser)]
struct Args {
    /// A folder of PNG frames.
    dir: PathBuf,
    /// The five-finger model (default two fingers).
    #[arg(long)]
    five: bool,
    /// With the outline measurement (`observe.outline`, its defaults).
    #[arg(long)]
    outline: bool,
    /// The rough stage only where needed (`observe.rough.every = "when_needed"`).
    #[arg(long)]
    when_needed: bool,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let model = if args.five { HandModel::five_finger() } else { HandModel::two_finger() };
    let cons = model.default_constraints()?;
    let mut config = PipelineConfig::default();
    if args.outline {
        config.observe.outline = Some(OutlineConfig::default());
    }
    if args.when_needed {
        config.observe.rough.every = RoughEvery::WhenNeeded;
    }
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&args.dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png") && p.file_stem().is_some_and(|s| s != "background"))
        .collect();
    frames.sort();
    let mut pipeline = Pipeline::new(model, cons, config)?;
    let (mut timings, mut renderings, mut searched, mut restarts) = (Vec::new(), Vec::new(), 0, 0);
    for (k, path) in frames.iter().enumerate() {
        let r = pipeline.step_png(path.as_path())?;
        restarts += usize::from(r.reinitialised);
        if k == 0 || r.reinitialised {
            continue;
        }
        searched += usize::from(!r.rough.reduced);
        renderings.push(r.rough.evaluations as f64);
        timings.push(r.timings);
    }
    if timings.is_empty() {
        return Err("no tracked frame".into());
    }
    let stages: [(&str, Stage); 8] = [
        ("decode", |t| t.decode),
        ("mask", |t| t.mask),
        ("features", |t| t.features),
        ("predict", |t| t.predict),
        ("rough", |t| t.rough),
        ("assemble", |t| t.assemble),
        ("update", |t| t.update),
        ("total", |t| t.total),
    ];
    let total = median(timings.iter().map(|t| t.total.as_secs_f64()).collect());
    print!("{}: {} tracked frames, {restarts} restarts, searched {searched};", args.dir.display(), timings.len());
    for (name, stage) in stages {
        let m = median(timings.iter().map(|t| stage(t).as_secs_f64()).collect());
        print!(" {name} {:.3} ms ({:.0} %)", m * 1e3, 100.0 * m / total);
    }
    let parts = median(
        timings
            .iter()
            .map(|t| {
                (t.total - t.decode - t.mask - t.features - t.predict - t.rough - t.assemble - t.update).as_secs_f64()
            })
            .collect(),
    );
    println!("; untimed {:.3} ms; renderings {:.0}", parts * 1e3, median(renderings));
    Ok(())
}

/// One stage's timer of a frame.
type Stage = fn(&Timings) -> Duration;

/// The median (the upper one of an even count).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
