//! The rendered sequences shared by `tests/rendered_sequences.rs` and the
//! `rendered_sequences` example: the sequences, the open-loop run of each and its statistics.

use super::common::median;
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

/// What [`run`] prints or writes beside its statistics (the tests: nothing).
#[derive(Debug, Default)]
pub struct Show {
    /// Frames whose fingertip is more than 3 px off.
    pub tips: bool,
    /// Frames whose segment axis is more than 4° off.
    pub axes: bool,
    /// Frames whose correspondence is wrong.
    pub correspondence: bool,
    /// Every frame's wrist.
    pub wrist: bool,
    /// Write each frame as a PNG into this folder.
    pub dump_dir: Option<std::path::PathBuf>,
}

#[derive(Debug, Default)]
pub struct Stats {
    pub frames: usize,
    pub tip_px: Vec<f64>,
    pub axis_deg: Vec<f64>,
    pub wrist_px: Vec<f64>,
    pub palm_deg: Vec<f64>,
    pub palm_rho_px: Vec<f64>,
    pub correspondence_ok: usize,
    pub fingers_seen: usize,
    pub fingers_expected: usize,
    pub evaluations: Vec<f64>,
    pub iou: Vec<f64>,
}

impl Stats {
    pub fn print(&self, name: &str) {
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

    pub fn assert_thresholds(&self, name: &str) {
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

pub struct Sequence {
    pub name: &'static str,
    pub model: HandModel,
    /// Constraints the simulator's motion stays within.
    pub sim_constraints: ConstraintSet,
    pub shape: Vec<f64>,
    pub roll_deg: f64,
    pub render: RenderConfig,
    pub damage: Option<Degradation>,
    pub frames: usize,
    pub seed: u64,
}

pub fn gaussian(rng: &mut SplitMix64) -> f64 {
    let (u1, u2) = (rng.next_f64().max(1e-300), rng.next_f64());
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The tracker-like prediction covariance of the module docs.
pub fn prediction_cov(model: &HandModel) -> DMatrix<f64> {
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

/// Runs `seq` open loop (features, rough stage and record of every frame from the
/// perturbed truth) and gathers its [`Stats`]; `show` prints the frames with large errors.
pub fn run(seq: &Sequence, show: &Show) -> Stats {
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
    let dump = show.dump_dir.as_ref();
    for frame in frames.frames(seq.frames) {
        let frame = frame.expect("frame");
        if let Some(dir) = dump {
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
                if e > 3.0 && show.tips {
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
                    if e > 4.0 && show.axes {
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
        if !ok && show.correspondence {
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
            if show.wrist {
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

pub fn two_finger(name: &'static str, damage: Option<Degradation>, thin: bool, seed: u64) -> Sequence {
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
pub fn five_finger(name: &'static str, damage: Option<Degradation>, seed: u64) -> Sequence {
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

pub fn degraded(seed: u64) -> Option<Degradation> {
    Some(Degradation { seed, ..Degradation::default() })
}
