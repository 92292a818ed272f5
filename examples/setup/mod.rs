//! The experiments' setup, shared by the `consistency`, `paper_draws` and `vision_sweep`
//! examples: the integration tests' own setup (the paper's experiment, `common`, and the
//! image path's sequences, `vision_setup`, read from `tests/integration/` so that the
//! experiments measure exactly what the tests bound), and the [`Switches`] that change it —
//! settings no test uses.

// Each example uses part of the shared setup.
#![allow(dead_code)]

#[path = "../../tests/integration/common.rs"]
pub mod common;
#[path = "../../tests/integration/vision_setup.rs"]
pub mod vision_setup;

use common::{finish, prepare_with, Run, Setup, TRUE_NOISE};
use handfit::core::constraints::{Constraint, ConstraintSet};
use handfit::core::layout::StateLayout;
use handfit::core::sim::ObservedEntries;
use handfit::core::tracker::{SmootherConfig, UpdateMethod};
use nalgebra::DVector;
use rand_distr::{Distribution, Normal};

/// Which of Table 1's constraints on the shape the truth and the tracker obey (the prior is
/// always built from the whole table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ShapeConstraints {
    /// The whole table.
    All,
    /// Single-entry bounds only (no couplings between lengths).
    Bounds,
    /// None: only the pose constraints.
    None,
}

/// Changes to the paper setup of [`common::Setup`], as flags.
#[derive(Debug, Clone, clap::Args)]
pub struct Switches {
    /// The filter's pose process noise × F.
    #[arg(long, value_name = "F", default_value_t = 1.0)]
    pub pn: f64,
    /// Estimate with a fixed-lag smoother of this lag around the filter.
    #[arg(long, value_name = "LAG")]
    pub smoother: Option<usize>,
    /// With --smoother: the smoother reports its truncated moments.
    #[arg(long)]
    pub truncate_reported: bool,
    /// A shape random walk of SD px per frame in the filter (the truth's shape stays constant).
    #[arg(long, value_name = "SD")]
    pub shape_walk: Option<f64>,
    /// One linearisation per update (plain EKF).
    #[arg(long)]
    pub ekf: bool,
    /// N linearisations per update at tolerance 0.001.
    #[arg(long, value_name = "N")]
    pub iters: Option<usize>,
    /// One hypothesis.
    #[arg(long)]
    pub one_hypothesis: bool,
    /// The ambiguity threshold.
    #[arg(long, value_name = "A")]
    pub ambiguity: Option<f64>,
    /// The Huber threshold (0: off).
    #[arg(long, value_name = "K")]
    pub huber: Option<f64>,
    /// Every entry observed.
    #[arg(long)]
    pub all_observed: bool,
    /// Eight 0/1 flags: joints 0..3, axes 0..3 observed (wrist and palm lines stay on).
    #[arg(long, value_name = "JJJJAAAA")]
    pub observed: Option<String>,
    /// Start at the true shape with std SD px, the scale fixed at the truth, so that only the
    /// pose is estimated.
    #[arg(long, value_name = "SD")]
    pub known_shape: Option<f64>,
    /// True and filter observation variance × V.
    #[arg(long, value_name = "V", default_value_t = 1.0)]
    pub noise: f64,
    /// The truth follows the filter's own constant-velocity model (white acceleration, drawn
    /// per frame; trajectories that leave the constraints are redrawn), starting at rest at
    /// the simulator's first pose, with the process noise × F for both.
    #[arg(long, value_name = "F")]
    pub cv_truth: Option<f64>,
    /// The scale fixed at the truth.
    #[arg(long)]
    pub fixed: bool,
    /// Which shape constraints of Table 1 the truth and the tracker obey.
    #[arg(long, value_enum, default_value_t = ShapeConstraints::All)]
    pub shape_constraints: ShapeConstraints,
    /// The filter's observation variance V × the true one (default: the experiment's own).
    #[arg(long, value_name = "V")]
    pub variance_factor: Option<f64>,
    /// Scale the angle process noise by 1 + E: with E about 1e-13 a rounding-level change of
    /// the update, to see how far a figure moves with one.
    #[arg(long, value_name = "E", default_value_t = 0.0)]
    pub perturb_noise: f64,
}

impl Switches {
    /// Applies the switches that are settings of `s` (the rest act in [`Switches::run`]).
    pub fn apply(&self, s: &mut Setup) {
        s.process_noise.angle *= 1.0 + self.perturb_noise;
        let mut scale_pn = |f: f64| {
            s.process_noise.translation *= f;
            s.process_noise.quaternion *= f;
            s.process_noise.angle *= f;
        };
        scale_pn(self.pn);
        if let Some(f) = self.cv_truth {
            scale_pn(f);
        }
        if let Some(lag) = self.smoother {
            s.smoother =
                Some(SmootherConfig { lag, truncate_reported: self.truncate_reported, ..SmootherConfig::default() });
        }
        if let Some(v) = self.shape_walk {
            s.process_noise.shape = v;
        }
        if self.ekf {
            s.config.update = UpdateMethod::Ekf;
        }
        if let Some(n) = self.iters {
            s.config.update = UpdateMethod::Iterated { max_iterations: n, tolerance: 0.001 };
        }
        if self.one_hypothesis {
            s.config.max_hypotheses = 1;
        }
        if let Some(a) = self.ambiguity {
            s.config.ambiguity_threshold = a;
        }
        if let Some(k) = self.huber {
            s.config.robust_threshold = (k > 0.0).then_some(k);
        }
        if self.all_observed {
            s.observed = ObservedEntries::all();
        }
        if let Some(v) = &self.observed {
            let f: Vec<bool> = v.chars().map(|c| c == '1').collect();
            if f.len() == 8 {
                s.observed.joints = [f[0], f[1], f[2], f[3]];
                s.observed.axes = [f[4], f[5], f[6], f[7]];
            }
        }
        if self.fixed || self.known_shape.is_some() {
            s.fixed_scale = true;
        }
        if let Some(v) = self.variance_factor {
            s.variance_factor = v;
        }
    }

    /// Runs `s` (already through [`Switches::apply`]) with the switches that change the
    /// truth or the prior: the shape constraints, the noise scale, the known shape and the
    /// constant-velocity truth.
    pub fn run(&self, s: &Setup) -> Run {
        let keep = self.shape_constraints;
        let mut p = prepare_with(
            s,
            |c| if keep == ShapeConstraints::All { c } else { filtered(&c, keep) },
            TRUE_NOISE.scaled_variance(self.noise),
        );
        let l = p.model.layout();
        if let Some(sd) = self.known_shape {
            for (n, i) in l.shape().enumerate() {
                p.mean[i] = p.shape[n];
                for j in 0..l.dim() {
                    p.cov[(i, j)] = 0.0;
                    p.cov[(j, i)] = 0.0;
                }
                p.cov[(i, i)] = sd * sd;
            }
        }
        if self.cv_truth.is_some() {
            let truths = cv_truths(s, &mut p);
            for i in l.velocity() {
                p.mean[i] = truths[0][i] + Normal::new(0.0, p.cov[(i, i)].sqrt()).unwrap().sample(&mut p.rng);
            }
            p.truths = Some(truths);
        }
        finish(s, p)
    }
}

/// The two-finger Table 1 reduced to `keep`'s shape constraints.
fn filtered(cons: &ConstraintSet, keep: ShapeConstraints) -> ConstraintSet {
    let l = StateLayout::new(2);
    let mut out = ConstraintSet::for_layout(&l);
    for c in cons.iter() {
        let shape = c.indices.iter().any(|&i| i >= 2 * l.pose_dim());
        let kept = match keep {
            ShapeConstraints::All => true,
            ShapeConstraints::Bounds => !shape || c.indices.len() == 1,
            ShapeConstraints::None => !shape,
        };
        if kept {
            out.push(Constraint {
                label: c.label.to_string(),
                terms: c.terms().collect(),
                lower: c.lower.is_finite().then_some(c.lower),
                upper: c.upper.is_finite().then_some(c.upper),
            })
            .unwrap();
        }
    }
    out
}

/// A true pose trajectory of `s.frames` frames from the filter's own constant-velocity model
/// with its process noise, starting at rest at the simulator's first pose, redrawn until it
/// stays inside the constraints (with the scale fixed, `|q|²` is held at the truth's).
fn cv_truths(s: &Setup, p: &mut common::Prepared) -> Vec<DVector<f64>> {
    let l = p.model.layout();
    let m = l.pose_dim();
    let truth0 = p.sim.truth_at(0);
    let std_of = |i: usize| s.process_noise.pose_std(&l, i);
    for _ in 0..10_000 {
        let mut x = truth0.clone();
        for i in l.velocity() {
            x[i] = 0.0;
        }
        let mut out = vec![x.clone()];
        for _ in 1..s.frames {
            for i in 0..m {
                let a = Normal::new(0.0, std_of(i)).unwrap().sample(&mut p.rng);
                x[i] += x[i + m] + 0.5 * a;
                x[i + m] += a;
            }
            if s.fixed_scale {
                // Keep |q|² at the scale held fixed, and q̇ tangent to that sphere.
                let s0 = p.sim_config.motion.scale;
                let n2: f64 = l.quaternion().map(|i| x[i] * x[i]).sum();
                let k = (s0 / n2).sqrt();
                l.quaternion().for_each(|i| x[i] *= k);
                let dot: f64 = l.quaternion().map(|i| x[i] * x[i + m]).sum();
                l.quaternion().for_each(|i| x[i + m] -= dot / s0 * x[i]);
            }
            if p.cons.max_violation(x.as_slice()).unwrap() > 0.0 {
                break;
            }
            out.push(x.clone());
        }
        if out.len() == s.frames {
            return out;
        }
    }
    panic!("--cv-truth: no trajectory of {} frames inside the constraints in 10000 draws", s.frames)
}
