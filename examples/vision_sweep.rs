//! The image path end to end (`tests/integration/vision_setup.rs`: a rendered two-finger
//! sequence → PNG → silhouette → features → rough pose → record → tracker, 60 frames) over
//! other seeds and settings than the CI sweeps of `tests/integration/vision_e2e.rs`: the
//! figures of docs/findings/image-path.md and docs/findings/vision-robustness.md.
//!
//!   cargo run --release --example vision_sweep -- --to 60                  # seeds 1–60
//!   cargo run --release --example vision_sweep -- --variants --perturb-noise 1e-13
//!   cargo run --release --example vision_sweep -- one-seed --seed 9 --trace
//!   cargo run --release --example vision_sweep -- no-vision
//!   cargo run --release --example vision_sweep -- --to 60 --outline --tracks 5

mod setup;

use clap::{Parser, Subcommand};
use handfit::core::model::HandModel;
use handfit::vision::pipeline::{FrameResult, PipelineConfig};
use nalgebra::DVector;
use setup::common::lengths;
use setup::vision_setup::*;

#[derive(Parser)]
struct Args {
    /// The first seed of the sweep.
    #[arg(long, default_value_t = 1)]
    from: u64,
    /// The last seed of the sweep.
    #[arg(long, default_value_t = 20)]
    to: u64,
    /// Also the CI tests' other sweeps: degraded silhouettes with the scale fixed, and the
    /// scale free without drift recovery and without any recovery.
    #[arg(long)]
    variants: bool,
    /// Scale the angle process noise by 1 + E: with E about 1e-13 a rounding-level change of
    /// the update, to see how far single seeds and the statistics move with one.
    #[arg(long, value_name = "E", default_value_t = 0.0, global = true)]
    perturb_noise: f64,
    /// The recovery's least rough-stage IoU (`RecoveryConfig::min_iou`).
    #[arg(long, value_name = "IOU", global = true)]
    min_iou: Option<f64>,
    /// The recovery's drift ratio (`RecoveryConfig::min_prediction_ratio`).
    #[arg(long, value_name = "RATIO", global = true)]
    drift_ratio: Option<f64>,
    /// With the scale free, estimate with a fixed-lag smoother of this lag.
    #[arg(long, value_name = "LAG", global = true)]
    smoother: Option<usize>,
    /// Measure the silhouette outline in the update (`observe.outline`, its defaults).
    #[arg(long, global = true)]
    outline: bool,
    /// Several tracks (`tracks.count`), reported by their outline fit.
    #[arg(long, value_name = "K", default_value_t = 1, global = true)]
    tracks: usize,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// One seed: the final error of every length (with --trace one line per frame).
    OneSeed {
        #[arg(long, default_value_t = 7)]
        seed: u64,
        /// The scale fixed at its true value.
        #[arg(long)]
        fixed: bool,
        /// One line per frame: estimate errors and the observation's errors.
        #[arg(long)]
        trace: bool,
    },
    /// The same motion and tracker on the simulator's own noisy records (no vision):
    /// separates the tracker's behaviour on this motion from the vision's.
    NoVision {
        #[arg(long, default_value_t = 7)]
        seed: u64,
    },
}

impl Args {
    /// The flags' changes to the pipeline's configuration.
    fn adjust(&self, c: &mut PipelineConfig) {
        c.tracker.process_noise.angle *= 1.0 + self.perturb_noise;
        if let Some(v) = self.min_iou {
            c.recovery.min_iou = v;
        }
        if let Some(v) = self.drift_ratio {
            c.recovery.min_prediction_ratio = v;
        }
        if self.outline {
            c.observe.outline = Some(handfit::vision::outline::OutlineConfig::default());
        }
        c.tracks.count = self.tracks;
        if let Some(lag) = self.smoother.filter(|_| c.tracker.fixed_scale.is_none()) {
            c.smoother = Some(handfit::core::tracker::SmootherConfig { lag, ..Default::default() });
        }
    }
}

fn main() {
    let a = Args::parse();
    match a.command {
        None => other_seeds(&a),
        Some(Command::OneSeed { seed, fixed, trace: per_frame }) => {
            let mut observed = (0, 0);
            let outcome = run_with(
                fixed,
                None,
                seed,
                |c| a.adjust(c),
                |result, truth| {
                    observed.0 += result.observation.joints.iter().filter(|j| j[3].is_some()).count();
                    observed.1 += result.observation.axes.iter().flatten().filter(|a| a.is_some()).count();
                    if per_frame {
                        trace(result, truth);
                    }
                },
            );
            let failures = check(&outcome, observed, fixed, if fixed { "scale fixed" } else { "scale free" });
            println!("seed {seed}: {} lengths beyond 3 px: {failures:?}", failures.len());
        }
        Some(Command::NoVision { seed }) => same_motion_without_vision(&a, seed),
    }
}

fn other_seeds(a: &Args) {
    let seeds = a.from..=a.to;
    let show = |label: &str, runs: &[SeedRun]| {
        let (s3, s10) = (stats(runs, 3.0), stats(runs, 10.0));
        println!(
            "{label}: median worst |error| {:.2} px, {}/{} seeds within 3 px, {} beyond 10 px, {} beyond {FAR_PX} px, {} beyond {LOST_PX} px, {} restarts",
            s3.median_px,
            runs.len() - s3.beyond,
            runs.len(),
            s10.beyond,
            stats(runs, FAR_PX).beyond,
            stats(runs, LOST_PX).beyond,
            s3.restarts
        );
    };
    show("free", &sweep(seeds.clone(), false, |_| None, |c| a.adjust(c)));
    show("fixed", &sweep(seeds.clone(), true, |_| None, |c| a.adjust(c)));
    if a.variants {
        show("degraded fixed", &sweep(seeds.clone(), true, degraded, |c| a.adjust(c)));
        show(
            "free, no drift recovery",
            &sweep(
                seeds.clone(),
                false,
                |_| None,
                |c| {
                    a.adjust(c);
                    c.recovery.min_prediction_ratio = 0.0;
                },
            ),
        );
        show(
            "free, no recovery",
            &sweep(
                seeds,
                false,
                |_| None,
                |c| {
                    a.adjust(c);
                    c.recovery.min_iou = 0.0;
                    c.recovery.min_prediction_ratio = 0.0;
                },
            ),
        );
    }
}

fn trace(result: &FrameResult, truth: &DVector<f64>) {
    use handfit::core::measurement::project;
    use handfit::core::observation::wrap_angle;
    let e = &result.estimate;
    let l = e.layout;
    let model = HandModel::two_finger();
    let exact = project(&model, truth.as_slice()).unwrap();
    let o = &result.observation;
    let mut parts = Vec::new();
    if let (Some(a), Some(b)) = (o.wrist, exact.wrist) {
        let raw = result.features.wrist.map(|w| (w.point.x - b.u, w.point.y - b.v));
        parts.push(format!(
            "w ({:+.1},{:+.1}) raw {:?}",
            a.u - b.u,
            a.v - b.v,
            raw.map(|(x, y)| format!("({x:+.1},{y:+.1})"))
        ));
    }
    for f in 0..2 {
        if let (Some(a), Some(b)) = (o.joints[f][3], exact.joints[f][3]) {
            let g = handfit::core::geometry::HandGeometry::from_state(&model, truth.as_slice()).unwrap();
            let d3 = (g.joints[f][3] - g.joints[f][2]).normalize();
            let along = (a.u - b.u) * d3.x + (a.v - b.v) * d3.y;
            parts.push(format!("t{f} {:.1}/{:+.1}", (a.u - b.u).hypot(a.v - b.v), along));
        }
        for j in 1..=3 {
            if let (Some(a), Some(b)) = (o.axes[f][j], exact.axes[f][j]) {
                parts.push(format!("a{f}{j} {:+.1}", wrap_angle(a.alpha - b.alpha).to_degrees()));
            }
        }
    }
    for k in 0..2 {
        if let (Some(a), Some(b)) = (o.palm_lines[k], exact.palm_lines[k]) {
            parts.push(format!("p{k} {:+.1}°/{:+.1}", wrap_angle(a.alpha - b.alpha).to_degrees(), a.rho - b.rho));
        }
    }
    let s_true = scale_of(&l, truth);
    let sr: Vec<String> = lengths(l)
        .map(|(name, i)| format!("{:+.1}", e.scale_free_of(&name).unwrap().value - s_true * truth[i]))
        .collect();
    let pose: Vec<String> = (0..2)
        .flat_map(|f| (0..4).map(move |j| (f, j)))
        .map(|(f, j)| format!("{:+.0}", (e.mean[l.theta(f, j)] - truth[l.theta(f, j)]).to_degrees()))
        .collect();
    println!(
        "frame {:2}{} iou {:.3} nis {:.0}/{} s {:+.3} t ({:+.1},{:+.1}) palm s·w/h/d {:+.1}/{:+.1}/{:+.1} sr [{}] th [{}] hyps {} corr {:?} | obs {}",
        result.frame,
        if result.reinitialised { " RESTART" } else { "" },
        result.rough.best().score,
        e.diagnostics.nis,
        e.diagnostics.entries.len(),
        e.scale - s_true,
        e.mean[0] - truth[0],
        e.mean[1] - truth[1],
        e.scale * e.mean[l.palm_w()] - s_true * truth[l.palm_w()],
        e.scale * e.mean[l.palm_h()] - s_true * truth[l.palm_h()],
        e.scale * e.mean[l.palm_d()] - s_true * truth[l.palm_d()],
        sr.join(" "),
        pose.join(" "),
        e.hypotheses.len(),
        result.rough.correspondence.protrusions(),
        parts.join(" ")
    );
}

fn check(outcome: &Outcome, observed: (usize, usize), fixed_scale: bool, label: &str) -> Vec<String> {
    let e = &outcome.last;
    let l = e.layout;
    let s_true = scale_of(&l, &outcome.truth);
    println!(
        "{label}: {} fingertips and {} segment axes observed in {FRAMES} frames; scale {:.4} (truth {:.4})",
        observed.0, observed.1, e.scale, s_true
    );
    let mut failures = Vec::new();
    for (name, i) in lengths(l) {
        let truth = outcome.truth[i];
        let sf = e.scale_free_of(&name).unwrap();
        let sf_err = sf.value - s_true * truth;
        let abs_err = e.mean[i] - truth;
        println!(
            "  {name}: s·r error {sf_err:+.2} px (std {:.2}), r error {abs_err:+.2} px (std {:.2})",
            sf.std,
            e.cov[(i, i)].sqrt()
        );
        let err = if fixed_scale { abs_err } else { sf_err };
        if err.abs() > 3.0 {
            failures.push(format!("{name}: {err:+.2} px"));
        }
    }
    failures
}

fn same_motion_without_vision(a: &Args, seed: u64) {
    for fixed in [false, true] {
        let Sequence { model, cons, mut sim, mean, cov, mut tracker } = sequence(fixed, seed);
        tracker.process_noise.angle *= 1.0 + a.perturb_noise;
        let mut tracker = handfit::core::tracker::Tracker::new(model, cons, mean, cov, tracker).unwrap();
        let mut last = None;
        let mut truth = None;
        for k in 0..FRAMES {
            let f = sim.next_frame();
            if k == 0 {
                tracker.update(&f.observation).unwrap();
                last = Some(tracker.estimate());
            } else {
                last = Some(tracker.step(&f.observation).unwrap());
            }
            truth = Some(f.truth);
        }
        let outcome = Outcome { last: last.unwrap(), truth: truth.unwrap(), restarts: 0 };
        check(&outcome, (0, 0), fixed, if fixed { "no vision, fixed" } else { "no vision, free" });
    }
}
