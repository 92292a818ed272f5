//! How honest are the pose bands where one view cannot tell flexion toward the camera from
//! flexion away from it?
//!
//! The sequences are the tracker tests' depth-ambiguity setup: the two-finger model with the
//! palm facing the camera (the hand turned 90° about its x axis, turning only slightly) while
//! the fingers flex through their range, so flexion moves the fingertips in depth; the scale
//! fixed, the paper's noise (the filter's variance twice the true one) and the tests' process
//! noise, the rough prior around the first true pose. A frame is *ambiguous* when some true
//! finger segment points out of the image plane by more than 10°: there the depth branch
//! shows. Over those frames of every sequence it reports, for the filter and for the
//! fixed-lag smoother:
//! - per flexion angle `theta_f_j` (j = 1..3): the mean (e/σ)², the ±2σ coverage and the RMSE;
//! - the whole-state NEES per dimension (each sequence's mean over its ambiguous frames, then
//!   the median over the sequences), over the whole state and over the fixed scale's tangent
//!   space (`Estimate::fixed_scale_tangent_nees`, d − 2 dimensions: the consistency figure
//!   of a fixed-scale belief, `docs/findings/honest-bands.md`), and with the rotation as a
//!   3-D error-state rotation error and every other entry as it is
//!   (`Estimate::rotation_error_state_nees`, d − 1 dimensions), and with the rotation's
//!   velocity as a 3-D body rate as well (`Estimate::rate_error_state_nees`, d − 2);
//! - the branch fraction: ambiguous frames whose every out-of-plane segment points to the
//!   true side in depth;
//! - the seed spread of the angles' RMSE: each sequence's RMSE, their mean, sd and the
//!   standard error of the mean.
//!
//! With `--elsewhere` the same runs use the simulator's default motion (random two-finger
//! sequences, the palm turned 40°) and report over every frame.
//!
//! The candidates for a band that does not over-claim are flags: `--curvature`,
//! `--finger-curvature` and `--finger-curvature-damped` (`TrackerConfig::curvature_inflation`), `--fold`
//! (`TrackerConfig::fold_correction`), `--fold-finger` (the same restricted to the corrected
//! finger's block, `TrackerConfig::fold_scope`) and `--mixture` (the moments of all the filter's
//! hypotheses as its band); `--known-shape` starts from the true shape (a diagnostic); the smoother's earlier forms: `--scale-pins`
//! (`SmootherConfig::fixed_scale_pins`) and `--smoother-no-curvature`; `--radial-rate` splits
//! the error-state χ² at the velocity's radial direction (`radial_rate.rs`, a diagnostic).
//! Figures: `docs/findings/honest-bands.md`.
//!
//! Run: `cargo run --release --example depth_ambiguity -- --sequences 20`

mod limits;
mod radial_rate;
#[path = "../setup/mod.rs"]
mod setup;

use clap::Parser;
use handfit::core::gaussian::Gaussian;
use handfit::core::geometry::HandGeometry;
use handfit::core::layout::StateLayout;
use handfit::core::model::HandModel;
use handfit::core::sim::MotionConfig;
use handfit::core::tracker::{
    CurvatureInflation, Estimate, FixedLagSmoother, FoldScope, SmootherConfig, Tracker, UpdateMethod,
};
use limits::LimitBands;
use nalgebra::DVector;
use radial_rate::RadialRate;
use setup::common::{facing_camera_motion, start_at_truth, AtTruth};

#[derive(Parser)]
struct Args {
    /// Sequences (seeds 0..N).
    #[arg(long, default_value_t = 20)]
    sequences: u64,
    /// Frames per sequence.
    #[arg(long, default_value_t = 60)]
    frames: usize,
    /// Leave each sequence's first N frames out of the figures (the start from the rough prior).
    #[arg(long, default_value_t = 0)]
    skip: usize,
    /// The smoother's lag (frames).
    #[arg(long, default_value_t = 10)]
    lag: usize,
    /// Filter only (the smoother costs most of the run).
    #[arg(long)]
    no_smoother: bool,
    /// The simulator's default motion instead of the palm facing the camera; every frame counts.
    #[arg(long)]
    elsewhere: bool,
    /// Diagnostics: the plain EKF update instead of the iterated one.
    #[arg(long)]
    ekf: bool,
    /// Report every pose entry, not only the flexion angles.
    #[arg(long)]
    all_pose: bool,
    /// Candidate: report the filter's band as the moments of the mixture of all its
    /// hypotheses (weights, means, covariances) instead of the most probable one's.
    #[arg(long)]
    mixture: bool,
    /// Candidate: inflate each entry's noise by the curvature of h over the prior's spread
    /// (`TrackerConfig::curvature_inflation`).
    #[arg(long)]
    curvature: bool,
    /// Candidate: the same, each finger's entries along its joint angles' block only
    /// (`CurvatureInflation::Fingers`).
    #[arg(long)]
    finger_curvature: bool,
    /// Candidate: the finger blocks with each direction's secant over the spread the entry's
    /// own update leaves (`CurvatureInflation::FingersDamped`).
    #[arg(long)]
    finger_curvature_damped: bool,
    /// The smoother's earlier fixed-scale form: pins at every window frame
    /// (`SmootherConfig::fixed_scale_pins`) instead of the projection.
    #[arg(long)]
    scale_pins: bool,
    /// The smoother without its curvature inflation (`SmootherConfig::curvature_inflation`,
    /// default on): each frame's entries inflated by their curvature over the filter's belief.
    #[arg(long)]
    smoother_no_curvature: bool,
    /// Diagnostics: the filter's bands by where the truth lies against the joint limits
    /// (`limits.rs`): ±2σ, the truncated marginal's central and highest-density 95 % intervals,
    /// and the prediction's band.
    #[arg(long)]
    limits: bool,
    /// The filter's joint-angle process noise (`ProcessNoise::angle`, rad/frame²) instead of
    /// the tests' 0.06 (the simulated flexions' acceleration RMS is 0.013).
    #[arg(long)]
    angle_noise: Option<f64>,
    /// Diagnostics: the prior's shape at the truth with a std of 0.01 px and no correlation
    /// with the rest, so that a segment's projected length `r cos θ` tells the flexion alone.
    #[arg(long)]
    known_shape: bool,
    /// Candidate: each flexion near a joint limit gets its exact posterior's moments along the
    /// update's regression line (`TrackerConfig::fold_correction`).
    #[arg(long)]
    fold: bool,
    /// Diagnostics: the velocity's radial direction's part of the error-state χ² and its band
    /// against the truth's error there (`radial_rate.rs`).
    #[arg(long)]
    radial_rate: bool,
    /// Candidate: the fold correction restricted to the corrected finger's block
    /// (`TrackerConfig::fold_scope = FoldScope::Finger`; implies `--fold`).
    #[arg(long)]
    fold_finger: bool,
    /// Candidate: the fold correction restricted to the pose without the scale
    /// (`TrackerConfig::fold_scope = FoldScope::Pose`; implies `--fold`).
    #[arg(long)]
    fold_pose: bool,
    /// Candidate: the fold correction along the whole line but the scale
    /// (`TrackerConfig::fold_scope = FoldScope::AllButScale`; implies `--fold`).
    #[arg(long)]
    fold_no_scale: bool,
}

/// The prior's shape std with `--known-shape` (px): well below any length's effect on a
/// projection.
const KNOWN_SHAPE_STD: f64 = 0.01;

/// The sequences' fixed scale `s₀ = |q|²`.
const FIXED_SCALE: f64 = 1.0;

/// The sine of the out-of-plane angle beyond which a segment's depth side counts.
const OUT_OF_PLANE: f64 = 0.173_648_177_666_930_35; // sin 10°

/// The depth side of every true segment clearly out of the image plane: `None` if none is,
/// else whether `est` puts each of them on the same side.
fn branch(model: &HandModel, est: &DVector<f64>, truth: &DVector<f64>) -> Option<bool> {
    let ge = HandGeometry::from_state(model, est.as_slice()).ok()?;
    let gt = HandGeometry::from_state(model, truth.as_slice()).ok()?;
    let mut any = false;
    let mut all = true;
    for f in 0..model.finger_count() {
        for j in 1..4 {
            let dt = gt.joints_camera[f][j] - gt.joints_camera[f][j - 1];
            let de = ge.joints_camera[f][j] - ge.joints_camera[f][j - 1];
            if (dt.z / dt.norm()).abs() > OUT_OF_PLANE {
                any = true;
                all &= dt.z.signum() == de.z.signum();
            }
        }
    }
    any.then_some(all)
}

/// Sums over the counted frames of one method.
struct Tally {
    /// The entries reported one by one.
    angles: Vec<usize>,
    /// Per flexion angle: Σ (e/σ)², Σ [|e| ≤ 2σ], Σ e².
    z2: Vec<f64>,
    covered: Vec<f64>,
    e2: Vec<f64>,
    frames: usize,
    right_branch: usize,
    /// Each sequence's mean NEES per dimension.
    nees: Vec<f64>,
    /// Each sequence's RMSE of the reported angles over its counted frames (rad).
    rmse: Vec<f64>,
    /// Each sequence's mean NEES per dimension of the pose, velocity and shape blocks alone,
    /// of the whole state over the fixed scale's tangent space (d − 2 dimensions, without its
    /// two radial directions; `Estimate::fixed_scale_tangent_nees`), and of the whole state
    /// with their second-order error's variance added ([`with_radial_second_moments`]), and
    /// of the whole state with the rotation as a 3-D error (d − 1 dimensions,
    /// `Estimate::rotation_error_state_nees`: the quaternion's 4-D difference holds a
    /// second-order component along q that the belief gives only a placeholder variance), and
    /// with the rotation and its rate as 3-D errors (d − 2 dimensions,
    /// `Estimate::rate_error_state_nees`: the velocity's 4-D difference holds the same along q).
    blocks: [Vec<f64>; 7],
    /// The velocity's radial direction's split of the error-state χ² (`--radial-rate`).
    radial: Option<RadialRate>,
}

/// `cov` with the variance of the fixed scale's second-order error added along its two radial
/// directions at `mean` (a diagnostic; neither the filter nor the smoother reports it): the
/// mean and the truth both satisfy `|q|² = s₀` and `q·q̇ = 0`, so along the mean's radial unit
/// `u` the error is `|e_t|²/(2√s₀)` in q and `e_t·e_q̇/√s₀` in q̇ (e_t the tangential q
/// error), whose second moments under `cov` are `((tr Pₜ)² + 2 tr Pₜ²)/(4 s₀)` and
/// `((tr Cₜᵥ)² + tr(Pₜ P_q̇) + tr(Cₜᵥ Cₜᵥ))/s₀` (Isserlis), Pₜ the tangential block of q,
/// Cₜᵥ its cross block with q̇.
fn with_radial_second_moments(
    l: &StateLayout,
    mean: &DVector<f64>,
    cov: &nalgebra::DMatrix<f64>,
) -> nalgebra::DMatrix<f64> {
    use nalgebra::{Matrix4, Vector4};
    let (q0, m) = (l.quaternion().start, l.pose_dim());
    let q = Vector4::from_fn(|a, _| mean[q0 + a]);
    let s0 = q.norm_squared();
    let u = q / s0.sqrt();
    let proj = Matrix4::identity() - u * u.transpose();
    let block = |r: usize, c: usize| Matrix4::from_fn(|a, b| cov[(r + a, c + b)]);
    let pt = proj * block(q0, q0) * proj;
    let ctv = proj * block(q0, q0 + m);
    let pv = block(q0 + m, q0 + m);
    let vq = (pt.trace().powi(2) + 2.0 * (pt * pt).trace()) / (4.0 * s0);
    let vv = (ctv.trace().powi(2) + (pt * pv).trace() + (ctv * ctv).trace()) / s0;
    let mut out = cov.clone();
    for a in 0..4 {
        for b in 0..4 {
            out[(q0 + a, q0 + b)] += vq * u[a] * u[b];
            out[(q0 + m + a, q0 + m + b)] += vv * u[a] * u[b];
        }
    }
    out
}

/// NEES per dimension of the entries `idx` of `e` under `cov` (None if not positive definite).
fn block_nees(e: &DVector<f64>, cov: &nalgebra::DMatrix<f64>, idx: &[usize]) -> Option<f64> {
    let c = cov.select_rows(idx).select_columns(idx);
    let eb = DVector::from_iterator(idx.len(), idx.iter().map(|&i| e[i]));
    c.cholesky().map(|ch| eb.dot(&ch.solve(&eb)) / idx.len() as f64)
}

impl Tally {
    fn new(angles: Vec<usize>, radial_rate: bool) -> Self {
        Tally {
            angles,
            z2: Vec::new(),
            covered: Vec::new(),
            e2: Vec::new(),
            frames: 0,
            right_branch: 0,
            nees: Vec::new(),
            rmse: Vec::new(),
            blocks: Default::default(),
            radial: radial_rate.then(RadialRate::default),
        }
    }

    fn add_sequence(&mut self, l: &StateLayout, model: &HandModel, run: &[(Estimate, DVector<f64>)], all: bool) {
        let angles = self.angles.clone();
        self.z2.resize(angles.len(), 0.0);
        self.covered.resize(angles.len(), 0.0);
        self.e2.resize(angles.len(), 0.0);
        let (mut nees, mut n) = (0.0, 0);
        let groups: [Vec<usize>; 3] = [l.pose().collect(), l.velocity().collect(), l.shape().collect()];
        let mut sums = [(0.0, 0usize); 7];
        let (mut se, mut counted) = (0.0, 0usize);
        for (est, truth) in run {
            let side = branch(model, &est.mean, truth);
            if !all && side.is_none() {
                continue;
            }
            self.frames += 1;
            self.right_branch += usize::from(side.unwrap_or(true));
            for (a, &i) in angles.iter().enumerate() {
                let e = est.mean[i] - truth[i];
                let var = est.cov[(i, i)];
                self.z2[a] += e * e / var;
                self.covered[a] += f64::from(u8::from(e.abs() <= 2.0 * var.sqrt()));
                self.e2[a] += e * e;
                if l.is_angular(i) {
                    se += e * e;
                    counted += 1;
                }
            }
            let e = &est.mean - truth;
            for (g, idx) in groups.iter().enumerate() {
                if let Some(v) = block_nees(&e, &est.cov, idx) {
                    sums[g].0 += v;
                    sums[g].1 += 1;
                }
            }
            if let Ok(v) = est.fixed_scale_tangent_nees(truth) {
                sums[3].0 += v / (l.dim() - 2) as f64;
                sums[3].1 += 1;
            }
            if let Ok(v) = est.rotation_error_state_nees(truth) {
                sums[5].0 += v / (l.dim() - 1) as f64;
                sums[5].1 += 1;
            }
            if let Ok(v) = est.rate_error_state_nees(truth) {
                sums[6].0 += v / (l.dim() - 2) as f64;
                sums[6].1 += 1;
            }
            if let Some(r) = self.radial.as_mut() {
                r.add(l, est, truth);
            }
            let wide = with_radial_second_moments(l, &est.mean, &est.cov);
            if let Some(c) = wide.cholesky() {
                sums[4].0 += e.dot(&c.solve(&e)) / l.dim() as f64;
                sums[4].1 += 1;
            }
            if let Some(c) = est.cov.clone().cholesky() {
                nees += e.dot(&c.solve(&e)) / l.dim() as f64;
                n += 1;
            }
        }
        if n > 0 {
            self.nees.push(nees / n as f64);
        }
        if let Some(r) = self.radial.as_mut() {
            r.end_sequence();
        }
        if counted > 0 {
            self.rmse.push((se / counted as f64).sqrt());
        }
        for (g, (s, c)) in sums.iter().enumerate() {
            if *c > 0 {
                self.blocks[g].push(s / *c as f64);
            }
        }
    }

    fn print(&self, name: &str, l: &StateLayout) {
        let n = self.frames.max(1) as f64;
        println!("{name}: {} counted frames", self.frames);
        println!("  entry      mean (e/σ)²   ±2σ coverage   RMSE (° for angles)");
        for (a, &i) in self.angles.iter().enumerate() {
            println!(
                "  {:<9} {:>12.2} {:>14.3} {:>12.2}",
                l.name(i).unwrap_or_default(),
                self.z2[a] / n,
                self.covered[a] / n,
                if l.is_angular(i) { (self.e2[a] / n).sqrt().to_degrees() } else { (self.e2[a] / n).sqrt() }
            );
        }
        let mut nees = self.nees.clone();
        nees.sort_by(f64::total_cmp);
        let median = if nees.is_empty() { f64::NAN } else { nees[nees.len() / 2] };
        let range = nees.first().zip(nees.last()).map_or((f64::NAN, f64::NAN), |(a, b)| (*a, *b));
        println!(
            "  whole-state NEES per dimension: median {median:.3e} over {} sequences (range {:.3e} to {:.3e})",
            nees.len(),
            range.0,
            range.1
        );
        for (g, name) in [
            "pose block alone",
            "velocity block alone",
            "shape block alone",
            "over the tangent space (d - 2 dimensions, without the fixed scale's 2 directions)",
            "with their second-order error's variance",
            "with the rotation as a 3-D error (d - 1 dimensions, the error-state rotation)",
            "with the rotation and its rate as 3-D errors (d - 2 dimensions, the error-state rotation and body rate)",
        ]
        .iter()
        .enumerate()
        {
            let mut v = self.blocks[g].clone();
            v.sort_by(f64::total_cmp);
            let median = if v.is_empty() { f64::NAN } else { v[v.len() / 2] };
            println!("    {name}: median {median:.3e}");
        }
        if let Some(r) = &self.radial {
            r.print(FIXED_SCALE);
        }
        println!("  branch fraction: {:.3}", self.right_branch as f64 / n);
        // The seed spread: how far the mean of the sequences' RMSEs moves between seed sets.
        let k = self.rmse.len() as f64;
        let mean = self.rmse.iter().sum::<f64>() / k;
        let sd = (self.rmse.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (k - 1.0)).sqrt();
        println!(
            "  the sequences' RMSE over the angles above: mean {:.3}, sd {:.3}, standard error of the mean {:.3} (°)",
            mean.to_degrees(),
            sd.to_degrees(),
            (sd / k.sqrt()).to_degrees()
        );
    }
}

/// The entries reported one by one: the flexion angles, or with `all_pose` every pose entry.
fn reported_entries(l: &StateLayout, all_pose: bool) -> Vec<usize> {
    if all_pose {
        return l.pose().collect();
    }
    (0..2).flat_map(|f| (1..4).map(move |j| l.theta(f, j))).collect()
}

/// `est` with its mean and covariance replaced by the moments of the mixture of its
/// hypotheses ([`Estimate::mixture`]).
fn mixture_moments(mut est: Estimate) -> Estimate {
    let Gaussian { mean, cov } = est.mixture();
    est.mean = mean;
    est.cov = cov;
    est
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let motion = if args.elsewhere { MotionConfig::default() } else { facing_camera_motion() };
    let model = HandModel::two_finger();
    let l = model.layout();
    let angles = reported_entries(&l, args.all_pose);
    let (mut filter, mut smoothed) =
        (Tally::new(angles.clone(), args.radial_rate), Tally::new(angles.clone(), args.radial_rate));
    let mut limits = LimitBands::new(angles);
    for seed in 0..args.sequences {
        let AtTruth { model, cons, mut sim, mut mean, mut cov, mut config } = start_at_truth(seed, motion);
        if args.known_shape {
            let truth0 = sim.truth_at(0);
            for i in l.shape() {
                mean[i] = truth0[i];
                for k in 0..l.dim() {
                    cov[(i, k)] = 0.0;
                    cov[(k, i)] = 0.0;
                }
                cov[(i, i)] = KNOWN_SHAPE_STD * KNOWN_SHAPE_STD;
            }
        }
        config.fixed_scale = Some(FIXED_SCALE);
        if let Some(a) = args.angle_noise {
            config.process_noise.angle = a;
        }
        if args.ekf {
            config.update = UpdateMethod::Ekf;
        }
        config.fold_correction = args.fold || args.fold_finger || args.fold_pose || args.fold_no_scale;
        if args.fold_finger {
            config.fold_scope = FoldScope::Finger;
        } else if args.fold_pose {
            config.fold_scope = FoldScope::Pose;
        } else if args.fold_no_scale {
            config.fold_scope = FoldScope::AllButScale;
        }
        config.curvature_inflation = match (args.curvature, args.finger_curvature, args.finger_curvature_damped) {
            (true, _, _) => CurvatureInflation::Full,
            (false, true, _) => CurvatureInflation::Fingers,
            (false, false, true) => CurvatureInflation::FingersDamped,
            (false, false, false) => CurvatureInflation::Off,
        };
        let mut tracker = Tracker::new(model.clone(), cons.clone(), mean.clone(), cov.clone(), config)?;
        let sc = SmootherConfig {
            lag: args.lag,
            fixed_scale_pins: args.scale_pins,
            curvature_inflation: !args.smoother_no_curvature,
            ..SmootherConfig::default()
        };
        let mut smoother = (!args.no_smoother)
            .then(|| FixedLagSmoother::new(model.clone(), cons.clone(), mean, cov, config, sc))
            .transpose()?;
        let (mut fr, mut sr) = (Vec::new(), Vec::new());
        for k in 0..args.frames {
            let f = sim.next_frame();
            // The prediction's band, from a copy (the step itself stays the one the figures use).
            let prior = (args.limits && k > 0)
                .then(|| {
                    let mut probe = tracker.clone();
                    probe.predict().and_then(|()| probe.truncate()).map(|()| probe.estimate())
                })
                .transpose()?;
            let est = if k == 0 {
                tracker.update(&f.observation)?;
                tracker.estimate()
            } else {
                tracker.step(&f.observation)?
            };
            if let Some(prior) = &prior {
                if k >= args.skip && (args.elsewhere || branch(&model, &est.mean, &f.truth).is_some()) {
                    limits.add(&cons, prior, &est, &f.truth);
                }
            }
            fr.push((if args.mixture { mixture_moments(est) } else { est }, f.truth.clone()));
            if let Some(s) = smoother.as_mut() {
                sr.push((s.step(&f.observation)?, f.truth));
            }
        }
        filter.add_sequence(&l, &model, fr.get(args.skip..).unwrap_or_default(), args.elsewhere);
        smoothed.add_sequence(&l, &model, sr.get(args.skip..).unwrap_or_default(), args.elsewhere);
    }
    filter.print("filter", &l);
    if args.limits {
        limits.print(&l);
    }
    if !args.no_smoother {
        smoothed.print(&format!("fixed-lag smoother (lag {})", args.lag), &l);
    }
    Ok(())
}
