//! Vision on sequences drawn by the crate's own renderer (320 × 240) from the simulator's
//! true states of the two-finger and five-finger models, clean and degraded (1-px
//! boundary noise, salt specks, small holes, a forearm leaving the bottom border, fingers
//! 4–6 px wide).
//!
//! Each frame's prediction is the truth perturbed by N(0, P) with P a tracker-like
//! covariance (2 px, 0.01 per quaternion component, 3° per angle, 3 px per length), P
//! given as the prediction's covariance. Thresholds: median fingertip error
//! ≤ 1.5 px, median segment-axis angle error ≤ 1.5°, wrist error ≤ 3 px (median; the
//! maximum is printed), finger correspondence right on ≥ 95 % of frames.
//!
//! `cargo test -p handfit-vision --test rendered_sequences -- --nocapture` prints the
//! figures; `DUMP_DIR=/tmp/frames` also writes each frame as a PNG, and `PRINT_TIPS`,
//! `PRINT_AXES`, `PRINT_CORR`, `PRINT_WRIST` print the frames with large errors.
//! `entry_biases` (ignored) prints every entry kind's signed error and z-score.

mod common;

use handfit_core::constraints::ConstraintSet;
use handfit_core::measurement::project;
use handfit_core::model::HandModel;
use handfit_core::sim::{paper_hand_shape, SimConfig, Simulator};
use handfit_vision::assemble::{observation_from_features, AssembleConfig};
use handfit_vision::fit::wrap_angle;
use handfit_vision::render::{HandShapes, RenderConfig};
use handfit_vision::rough::{rough_pose, RoughConfig, RoughWorkspace};
use handfit_vision::sketch::{Degradation, SplitMix64};
use handfit_vision::synthetic::{png_from_mask, upright_motion, SyntheticConfig, SyntheticSequence};
use handfit_vision::{features_from_mask, FeatureConfig};
use nalgebra::{DMatrix, DVector};

use common::median;

#[derive(Debug, Default)]
struct Stats {
    frames: usize,
    tip_px: Vec<f64>,
    axis_deg: Vec<f64>,
    wrist_px: Vec<f64>,
    palm_deg: Vec<f64>,
    palm_rho_px: Vec<f64>,
    correspondence_ok: usize,
    fingers_seen: usize,
    fingers_expected: usize,
    evaluations: Vec<f64>,
    iou: Vec<f64>,
}

impl Stats {
    fn print(&self, name: &str) {
        let q = |v: &[f64], p: f64| {
            let mut s = v.to_vec();
            s.sort_by(f64::total_cmp);
            if s.is_empty() {
                f64::NAN
            } else {
                s[((s.len() - 1) as f64 * p).round() as usize]
            }
        };
        println!(
            "{name:<26} frames {:3}  tip med {:.2} p90 {:.2} px (n {})  axis med {:.2}° p90 {:.2}° (n {})  wrist med {:.2} max {:.2} px  palm α med {:.2}° ρ med {:.2} px  corr {:.1} %  fingers {}/{}  evals {:.0}  IoU {:.4}",
            self.frames,
            median(&self.tip_px),
            q(&self.tip_px, 0.9),
            self.tip_px.len(),
            median(&self.axis_deg),
            q(&self.axis_deg, 0.9),
            self.axis_deg.len(),
            median(&self.wrist_px),
            q(&self.wrist_px, 1.0),
            median(&self.palm_deg),
            median(&self.palm_rho_px),
            100.0 * self.correspondence_ok as f64 / self.frames as f64,
            self.fingers_seen,
            self.fingers_expected,
            median(&self.evaluations),
            median(&self.iou),
        );
    }

    fn assert_thresholds(&self, name: &str) {
        assert!(median(&self.tip_px) <= 1.5, "{name}: median fingertip error {:.3} px", median(&self.tip_px));
        assert!(median(&self.axis_deg) <= 1.5, "{name}: median axis error {:.3}°", median(&self.axis_deg));
        assert!(median(&self.wrist_px) <= 3.0, "{name}: median wrist error {:.3} px", median(&self.wrist_px));
        let rate = self.correspondence_ok as f64 / self.frames as f64;
        assert!(rate >= 0.95, "{name}: correspondence right on {:.1} % of frames", 100.0 * rate);
        // Enough is observed for the medians to mean something.
        assert!(2 * self.tip_px.len() >= self.frames, "{name}: only {} fingertips", self.tip_px.len());
        assert!(self.axis_deg.len() >= self.frames, "{name}: only {} axes", self.axis_deg.len());
    }
}

struct Sequence {
    name: &'static str,
    model: HandModel,
    /// Constraints the simulator's motion stays within.
    sim_constraints: ConstraintSet,
    shape: Vec<f64>,
    roll_deg: f64,
    render: RenderConfig,
    damage: Option<Degradation>,
    frames: usize,
    seed: u64,
}

fn gaussian(rng: &mut SplitMix64) -> f64 {
    let (u1, u2) = (rng.next_f64().max(1e-300), rng.next_f64());
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The tracker-like prediction covariance of the module docs.
fn prediction_cov(model: &HandModel) -> DMatrix<f64> {
    let l = model.layout();
    let mut cov = DMatrix::zeros(l.dim(), l.dim());
    for i in 0..l.dim() {
        let s = match i {
            0 | 1 => 2.0,
            2..=5 => 0.01,
            i if i < l.pose_dim() => 3f64.to_radians(),
            i if i < 2 * l.pose_dim() => 0.1,
            _ => 3.0,
        };
        cov[(i, i)] = s * s;
    }
    cov
}

fn run(seq: &Sequence) -> Stats {
    let model = &seq.model;
    let l = model.layout();
    let motion = upright_motion(320, 240, model, &seq.shape, seq.roll_deg);
    let sim = Simulator::new(
        model,
        &seq.sim_constraints,
        &seq.shape,
        SimConfig { seed: seq.seed, motion, ..SimConfig::default() },
    )
    .expect("simulator");
    let config = SyntheticConfig { width: 320, height: 240, render: seq.render, damage: seq.damage };
    let frames = SyntheticSequence::new(model.clone(), sim, config).expect("sequence");
    let cov = prediction_cov(model);
    let sd: Vec<f64> = (0..l.dim()).map(|i| cov[(i, i)].sqrt()).collect();
    let mut rng = SplitMix64::new(seq.seed ^ 0x5151);
    let mut ws = RoughWorkspace::default();
    let mut stats = Stats::default();
    let dump = std::env::var_os("DUMP_DIR");
    for frame in frames.frames(seq.frames) {
        let frame = frame.expect("frame");
        if let Some(dir) = &dump {
            let path = std::path::Path::new(dir).join(format!("{}_{:03}.png", seq.name.replace(' ', "_"), frame.frame));
            std::fs::write(path, png_from_mask(&frame.mask).expect("png")).expect("write");
        }
        let truth = &frame.truth;
        let mean = DVector::from_iterator(l.dim(), (0..l.dim()).map(|i| truth[i] + sd[i] * gaussian(&mut rng)));
        let features = features_from_mask(&frame.mask, &FeatureConfig::default()).expect("features");
        let rough =
            rough_pose(&frame.mask, &features, model, &mean, &cov, &RoughConfig::default(), &mut ws).expect("rough");
        let obs = observation_from_features(&frame.mask, &features, model, &rough, &AssembleConfig::default())
            .expect("observation");
        let exact = project(model, truth.as_slice()).expect("projection");
        stats.frames += 1;
        stats.evaluations.push(rough.evaluations as f64);
        stats.iou.push(rough.best().score);
        // Correspondence truth: a protrusion is the finger whose rendered links its tip
        // lies on (within 2 px of a capsule; the nearest if several). Right when every
        // assigned protrusion is its finger's and no finger with a protrusion of its own
        // is left unassigned.
        let shapes = HandShapes::new(model, truth.as_slice(), &seq.render).expect("shapes");
        let owner: Vec<Option<usize>> = features
            .protrusions
            .iter()
            .map(|pr| {
                (0..l.fingers())
                    .map(|f| {
                        let tip = features.contour.point(pr.tip_index);
                        let d = shapes.links[f]
                            .iter()
                            .map(|c| c.segment_distance(tip) - c.radius)
                            .fold(f64::INFINITY, f64::min);
                        (f, d, shapes.palm.distance(tip))
                    })
                    .filter(|&(_, d, dp)| d <= 2.0 && d < dp)
                    .map(|(f, d, _)| (f, d))
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|(f, _)| f)
            })
            .collect();
        let mut ok = true;
        for f in 0..l.fingers() {
            let got = rough.correspondence.fingers[f].protrusion;
            let owns = owner.contains(&Some(f));
            stats.fingers_expected += usize::from(owns);
            stats.fingers_seen += usize::from(got.is_some());
            ok &= match got {
                Some(k) => owner[k] == Some(f),
                None => !owns,
            };
            if let (Some(o), Some(t)) = (obs.joints[f][3], exact.joints[f][3]) {
                let e = (o.u - t.u).hypot(o.v - t.v);
                if e > 3.0 && std::env::var_os("PRINT_TIPS").is_some() {
                    let m = &rough.correspondence.fingers[f];
                    println!(
                        "{} frame {} finger {f}: tip err {e:.1} obs ({:.1}, {:.1}) truth ({:.1}, {:.1}) std {:?} axis3 {} cand p3 ({:.1}, {:.1}) theta {:?}",
                        seq.name, frame.frame, o.u, o.v, t.u, t.v, o.std, obs.axes[f][3].is_some(), m.joints[3].x, m.joints[3].y,
                        (0..4).map(|j| truth[l.theta(f, j)].to_degrees().round()).collect::<Vec<_>>()
                    );
                }
                stats.tip_px.push(e);
            }
            for j in 1..=3 {
                if let (Some(o), Some(t)) = (obs.axes[f][j], exact.axes[f][j]) {
                    let e = wrap_angle(o.alpha - t.alpha).abs().to_degrees();
                    if e > 4.0 && std::env::var_os("PRINT_AXES").is_some() {
                        let m = &rough.correspondence.fingers[f];
                        let tj = HandShapes::new(model, truth.as_slice(), &RenderConfig::default()).unwrap();
                        let seg = (tj.geometry.joints[f][j] - tj.geometry.joints[f][j - 1]).norm();
                        println!(
                            "{} frame {} finger {f} seg {j}: err {e:.1}° std {:.2}° seg len {seg:.1} cut err {:.1}/{:.1} theta {:?}",
                            seq.name, frame.frame, o.std_alpha.unwrap_or(0.0).to_degrees(),
                            (m.joints[j - 1] - nalgebra::Point2::from(tj.geometry.joints[f][j - 1])).norm(),
                            (m.joints[j] - nalgebra::Point2::from(tj.geometry.joints[f][j])).norm(),
                            (0..4).map(|j| truth[l.theta(f, j)].to_degrees().round()).collect::<Vec<_>>()
                        );
                    }
                    stats.axis_deg.push(e);
                }
            }
        }
        if !ok && std::env::var_os("PRINT_CORR").is_some() {
            for pr in &features.protrusions {
                println!(
                    "   protrusion tip ({:.1}, {:.1}) link dists {:?} palm dist {:.2}",
                    pr.tip.x,
                    pr.tip.y,
                    (0..l.fingers())
                        .map(|f| format!(
                            "{:.2}",
                            shapes.links[f]
                                .iter()
                                .map(|c| c.segment_distance(pr.tip) - c.radius)
                                .fold(f64::INFINITY, f64::min)
                        ))
                        .collect::<Vec<_>>(),
                    shapes.palm.distance(pr.tip)
                );
            }
            println!(
                "{} frame {}: owner {:?} got {:?} tips {:?} views tip {:?} clear {:?} IoU {:.3}",
                seq.name,
                frame.frame,
                owner,
                rough.correspondence.protrusions(),
                features.protrusions.iter().map(|p| (p.tip.x.round(), p.tip.y.round())).collect::<Vec<_>>(),
                rough.correspondence.fingers.iter().map(|f| (f.tip.x.round(), f.tip.y.round())).collect::<Vec<_>>(),
                rough.correspondence.fingers.iter().map(|f| f.clear_of_palm).collect::<Vec<_>>(),
                rough.best().score,
            );
        }
        stats.correspondence_ok += usize::from(ok);
        if let (Some(o), Some(t)) = (obs.wrist, exact.wrist) {
            if std::env::var_os("PRINT_WRIST").is_some() {
                println!(
                    "{} frame {} wrist obs ({:.1}, {:.1}) truth ({:.1}, {:.1}) err {:.2} source {:?}",
                    seq.name,
                    frame.frame,
                    o.u,
                    o.v,
                    t.u,
                    t.v,
                    (o.u - t.u).hypot(o.v - t.v),
                    features.wrist.map(|w| w.source)
                );
            }
            stats.wrist_px.push((o.u - t.u).hypot(o.v - t.v));
        }
        for e in 0..2 {
            if let (Some(o), Some(t)) = (obs.palm_lines[e], exact.palm_lines[e]) {
                stats.palm_deg.push(wrap_angle(o.alpha - t.alpha).abs().to_degrees());
                stats.palm_rho_px.push((o.rho - t.rho).abs());
            }
        }
    }
    stats
}

fn two_finger(name: &'static str, damage: Option<Degradation>, thin: bool, seed: u64) -> Sequence {
    let mut model = HandModel::two_finger();
    let shape = paper_hand_shape(35.0).expect("a finite r_0_3");
    let motion = upright_motion(320, 240, &model, &shape, 65.0);
    if thin {
        // 6, 5 and 4 px as seen.
        for f in &mut model.fingers {
            f.widths = [6.0 / motion.scale, 5.0 / motion.scale, 4.0 / motion.scale];
        }
    }
    let sim_constraints = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    Sequence {
        name,
        model,
        sim_constraints,
        shape,
        roll_deg: 65.0,
        render: RenderConfig::with_forearm(),
        damage,
        frames: 60,
        seed,
    }
}

/// A five-finger hand; the simulated abductions keep the fingers apart (the default
/// constraints allow neighbours to cross, which no correspondence can untangle).
fn five_finger(name: &'static str, damage: Option<Degradation>, seed: u64) -> Sequence {
    let model = HandModel::five_finger();
    let l = model.layout();
    let mut sim_constraints = model.default_constraints().expect("constraints");
    for (f, lo, hi) in [(0, -20.0, -8.0), (1, -6.0, 2.0), (2, -2.0, 6.0), (3, 8.0, 20.0), (4, -25.0, 0.0)] {
        sim_constraints
            .bound(&l, &format!("theta_{f}_0"), Some(f64::to_radians(lo)), Some(f64::to_radians(hi)))
            .expect("bound");
    }
    let shape = vec![
        55.0, 35.0, 28.0, 60.0, 38.0, 30.0, 57.0, 36.0, 28.0, 45.0, 28.0, 24.0, 50.0, 35.0, 30.0, 80.0, 85.0, 22.0,
    ];
    Sequence {
        name,
        model,
        sim_constraints,
        shape,
        roll_deg: 90.0,
        render: RenderConfig { width_scale: 0.75, ..RenderConfig::with_forearm() },
        damage,
        frames: 40,
        seed,
    }
}

fn degraded(seed: u64) -> Option<Degradation> {
    Some(Degradation { seed, ..Degradation::default() })
}

#[test]
fn two_finger_clean() {
    let seq = two_finger("two-finger clean", None, false, 1);
    let s = run(&seq);
    s.print(seq.name);
    s.assert_thresholds(seq.name);
}

#[test]
fn two_finger_degraded() {
    let seq = two_finger("two-finger degraded", degraded(11), false, 2);
    let s = run(&seq);
    s.print(seq.name);
    s.assert_thresholds(seq.name);
}

#[test]
fn two_finger_thin_degraded() {
    let seq = two_finger("two-finger 4-6 px degraded", degraded(12), true, 3);
    let s = run(&seq);
    s.print(seq.name);
    s.assert_thresholds(seq.name);
}

#[test]
fn five_finger_degraded() {
    let seq = five_finger("five-finger degraded", degraded(13), 4);
    let s = run(&seq);
    s.print(seq.name);
    s.assert_thresholds(seq.name);
}

/// Signed errors (biases) and z-scores of every observed entry on the end-to-end sequence.
#[test]
#[ignore = "diagnostics"]
fn entry_biases() {
    use handfit_vision::fit::LineParams;
    let mut seq = two_finger("bias", None, false, 7);
    if std::env::var_os("DEGRADED").is_some() {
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
        if let Some(dir) = std::env::var_os("DUMP_DIR") {
            let path = std::path::Path::new(&dir).join(format!("bias_{:03}.png", frame.frame));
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
                    push(
                        format!("axis{j} alpha"),
                        wrap_angle(a.alpha - truth_line.alpha).to_degrees(),
                        a.std_alpha.unwrap().to_degrees(),
                    );
                    let line = LineParams { alpha: a.alpha, rho: a.rho };
                    push(
                        format!("axis{j} offset@p{j}"),
                        line.signed_distance(nalgebra::Point2::from(p[j])),
                        a.std_rho.unwrap(),
                    );
                }
            }
        }
        for e in 0..2 {
            if let Some(pl) = obs.palm_lines[e] {
                let [a, b] = g.palm_edges[e];
                let truth_line = LineParams::through(nalgebra::Point2::from(a), b - a);
                push(
                    format!("palm{e} alpha"),
                    wrap_angle(pl.alpha - truth_line.alpha).to_degrees(),
                    pl.std_alpha.unwrap().to_degrees(),
                );
                let line = LineParams { alpha: pl.alpha, rho: pl.rho };
                push(
                    format!("palm{e} offset@mid"),
                    line.signed_distance(nalgebra::Point2::from((a + b) * 0.5)),
                    pl.std_rho.unwrap(),
                );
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
