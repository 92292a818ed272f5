//! The vision crate's rendered sequences (`tests/rendered_sequences.rs`: the renderer's
//! frames of the two- and five-finger models, each frame's features, rough stage and record
//! from the truth perturbed by a tracker-like draw) with what the tests do not print.
//!
//!   cargo run --release -p handfit-vision --example rendered_sequences -- --tips --axes
//!   cargo run --release -p handfit-vision --example rendered_sequences -- --dump-dir /tmp/frames
//!   cargo run --release -p handfit-vision --example rendered_sequences -- biases --degraded

#[path = "../tests/common/mod.rs"]
mod common;
#[path = "../tests/rendered/mod.rs"]
#[allow(dead_code)] // the tests assert on more of it than the example prints
mod rendered;

use clap::{Parser, Subcommand};
use handfit_core::sim::{SimConfig, Simulator};
use handfit_vision::assemble::{observation_from_features, AssembleConfig};
use handfit_vision::fit::wrap_angle;
use handfit_vision::rough::{rough_pose, RoughConfig, RoughWorkspace};
use handfit_vision::sketch::SplitMix64;
use handfit_vision::synthetic::{png_from_mask, upright_motion, SyntheticConfig, SyntheticSequence};
use handfit_vision::{features_from_mask, FeatureConfig};
use nalgebra::DVector;
use rendered::{degraded, five_finger, gaussian, prediction_cov, run, two_finger, Show};

#[derive(Parser)]
struct Args {
    /// Print the frames whose fingertip is more than 3 px off.
    #[arg(long)]
    tips: bool,
    /// Print the frames whose segment axis is more than 4° off.
    #[arg(long)]
    axes: bool,
    /// Print the frames whose finger correspondence is wrong.
    #[arg(long)]
    correspondence: bool,
    /// Print every frame's wrist.
    #[arg(long)]
    wrist: bool,
    /// Write each frame as a PNG into this folder.
    #[arg(long, value_name = "DIR", global = true)]
    dump_dir: Option<std::path::PathBuf>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Signed errors (biases) and z-scores of every observed entry kind on the two-finger
    /// sequence of seed 7.
    Biases {
        /// Degraded silhouettes (degradation seed 21).
        #[arg(long)]
        degraded: bool,
    },
}

fn main() {
    let a = Args::parse();
    match a.command {
        Some(Command::Biases { degraded }) => entry_biases(degraded, a.dump_dir.as_deref()),
        None => {
            let show = Show {
                tips: a.tips,
                axes: a.axes,
                correspondence: a.correspondence,
                wrist: a.wrist,
                dump_dir: a.dump_dir.clone(),
            };
            for seq in [
                two_finger("two-finger clean", None, false, 1),
                two_finger("two-finger degraded", degraded(11), false, 2),
                two_finger("two-finger 4-6 px degraded", degraded(12), true, 3),
                five_finger("five-finger degraded", degraded(13), 4),
            ] {
                run(&seq, &show).print(seq.name);
            }
        }
    }
}

/// Signed errors (biases) and z-scores of every observed entry on the end-to-end sequence.
fn entry_biases(degrade: bool, dump_dir: Option<&std::path::Path>) {
    use handfit_vision::fit::LineParams;
    let mut seq = two_finger("bias", None, false, 7);
    if degrade {
        seq.damage = degraded(21);
    }
    let model = &seq.model;
    let l = model.layout();
    let motion = upright_motion(320, 240, model, &seq.shape, seq.roll_deg);
    let sim =
        Simulator::new(model, &seq.sim_constraints, &seq.shape, SimConfig { seed: 7, motion, ..SimConfig::default() })
            .unwrap();
    let frames = SyntheticSequence::new(
        model.clone(),
        sim,
        SyntheticConfig { width: 320, height: 240, render: seq.render, damage: seq.damage },
    )
    .unwrap();
    let cov = prediction_cov(model);
    let sd: Vec<f64> = (0..l.dim()).map(|i| cov[(i, i)].sqrt()).collect();
    let mut rng = SplitMix64::new(99);
    let mut ws = RoughWorkspace::default();
    let mut acc: std::collections::BTreeMap<String, Vec<(f64, f64)>> = Default::default();
    let mut push = |k: String, e: f64, std: f64| acc.entry(k).or_default().push((e, e / std));
    for frame in frames.frames(60) {
        let frame = frame.unwrap();
        if let Some(dir) = dump_dir {
            let path = dir.join(format!("bias_{:03}.png", frame.frame));
            std::fs::write(path, png_from_mask(&frame.mask).unwrap()).unwrap();
        }
        let truth = &frame.truth;
        let mean = DVector::from_iterator(l.dim(), (0..l.dim()).map(|i| truth[i] + sd[i] * gaussian(&mut rng)));
        let features = features_from_mask(&frame.mask, &FeatureConfig::default()).unwrap();
        let rough = rough_pose(&frame.mask, &features, model, &mean, &cov, &RoughConfig::default(), &mut ws).unwrap();
        let obs = observation_from_features(&frame.mask, &features, model, &rough, &AssembleConfig::default()).unwrap();
        let g = handfit_core::geometry::HandGeometry::from_state(model, truth.as_slice()).unwrap();
        let x_img =
            ((g.palm_edges[0][1] + g.palm_edges[1][1] - g.palm_edges[0][0] - g.palm_edges[1][0]) * 0.5).normalize();
        if let Some(w) = obs.wrist {
            let d = nalgebra::Vector2::new(w.u, w.v) - g.wrist;
            push("wrist along".into(), d.dot(&x_img), w.std.unwrap());
            push("wrist across".into(), d.dot(&nalgebra::Vector2::new(-x_img.y, x_img.x)), w.std.unwrap());
        }
        for f in 0..2 {
            let p = g.joints[f];
            if let Some(t) = obs.joints[f][3] {
                let d3 = (p[3] - p[2]).normalize();
                let d = nalgebra::Vector2::new(t.u, t.v) - p[3];
                push(format!("tip along f{f}"), d.dot(&d3), t.std.unwrap());
                push(format!("tip across f{f}"), d.dot(&nalgebra::Vector2::new(-d3.y, d3.x)), t.std.unwrap());
            }
            for j in 1..=3 {
                if let Some(a) = obs.axes[f][j] {
                    let truth_line = LineParams::through(nalgebra::Point2::from(p[j]), p[j] - p[j - 1]);
                    let at = nalgebra::Point2::from(p[j]);
                    for (k, e, std) in line_errors(&a, &truth_line, at) {
                        push(
                            format!("axis{j} {}", if k == 0 { "alpha".into() } else { format!("offset@p{j}") }),
                            e,
                            std,
                        );
                    }
                }
            }
        }
        for e in 0..2 {
            if let Some(pl) = obs.palm_lines[e] {
                let [a, b] = g.palm_edges[e];
                let truth_line = LineParams::through(nalgebra::Point2::from(a), b - a);
                for (k, err, std) in line_errors(&pl, &truth_line, nalgebra::Point2::from((a + b) * 0.5)) {
                    push(format!("palm{e} {}", if k == 0 { "alpha" } else { "offset@mid" }), err, std);
                }
            }
        }
    }
    for (k, v) in &acc {
        let n = v.len() as f64;
        let mean = v.iter().map(|x| x.0).sum::<f64>() / n;
        let rms = (v.iter().map(|x| x.0 * x.0).sum::<f64>() / n).sqrt();
        let zrms = (v.iter().map(|x| x.1 * x.1).sum::<f64>() / n).sqrt();
        let zmean = v.iter().map(|x| x.1).sum::<f64>() / n;
        println!("{k:<18} n {:3}  mean {mean:+.3}  rms {rms:.3}  z mean {zmean:+.2} z rms {zrms:.2}", v.len());
    }
}

/// A line observation's errors against the true line with their stds: (0, angle error°,
/// std°) and (1, signed offset at `at` px, std px).
fn line_errors(
    obs: &handfit_core::observation::LineObs,
    truth: &handfit_vision::fit::LineParams,
    at: nalgebra::Point2<f64>,
) -> [(usize, f64, f64); 2] {
    let line = handfit_vision::fit::LineParams { alpha: obs.alpha, rho: obs.rho };
    [
        (0, wrap_angle(obs.alpha - truth.alpha).to_degrees(), obs.std_alpha.unwrap().to_degrees()),
        (1, line.signed_distance(at), obs.std_rho.unwrap()),
    ]
}
