//! Long runs with the scale free: does the filter's belief about the scale and the absolute
//! lengths stay honest over tens of thousands of frames?
//!
//! The setup is the paper's experiment as the Python recipe writes it: the two-finger model,
//! Table 1, the default simulator (motion, noise, the paper's observed entries),
//! `paper_hand_shape(35)`, the rough prior around the first true pose and the default tracker.
//! At the last frame (and every `--every` frames) it prints the scale and `r_0_3` with their z,
//! the scale-free `s·r_0_3`'s z, and the NEES of (scale, every absolute length) against its
//! 99 % χ² interval.
//!
//! Run: `cargo run --release --example long_run -- --frames 20000 --seeds 11,12,13,14,15`
//! (the diagnostics flags change one setting at a time).

use clap::Parser;
use handfit::core::constraints::ConstraintSet;
use handfit::core::gaussian::Gaussian;
use handfit::core::model::HandModel;
use handfit::core::sim::{paper_hand_shape, RoughPrior, SimConfig, Simulator};
use handfit::core::tracker::{FixedLagSmoother, FoldScope, SmootherConfig, Tracker, TrackerConfig, UpdateMethod};
use statrs::distribution::{ChiSquared, ContinuousCDF};

#[derive(Parser)]
struct Args {
    /// Frames per run.
    #[arg(long, default_value_t = 20_000)]
    frames: usize,
    /// Simulator seeds, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "11,12,13,14,15")]
    seeds: Vec<u64>,
    /// Hold the scale fixed at its true value 1.
    #[arg(long)]
    fixed_scale: bool,
    /// Print a line every this many frames (0: only the last).
    #[arg(long, default_value_t = 0)]
    every: usize,
    /// Report the fixed-lag smoother's estimate (lag 10) instead of the filter's.
    #[arg(long)]
    smoother: bool,
    /// Also print every length's z, absolute and scale-free.
    #[arg(long)]
    detail: bool,
    /// Diagnostics: the plain EKF update instead of the iterated one.
    #[arg(long)]
    ekf: bool,
    /// Diagnostics: linearisations of the iterated update and its tolerance.
    #[arg(long, num_args = 2, value_names = ["N", "TOL"])]
    iterated: Option<Vec<f64>>,
    /// Diagnostics: no Huber weighting.
    #[arg(long)]
    no_robust: bool,
    /// Diagnostics: most hypotheses kept.
    #[arg(long, default_value_t = 4)]
    max_hypotheses: usize,
    /// Diagnostics: the shape's random-walk std (px per frame; default the tracker's).
    #[arg(long)]
    shape_noise: Option<f64>,
    /// Diagnostics: the joint angles' process noise std (rad per frame²).
    #[arg(long)]
    angle_noise: Option<f64>,
    /// Diagnostics: the quaternion's process noise std (per frame²).
    #[arg(long)]
    quaternion_noise: Option<f64>,
    /// Diagnostics: the filter's observation variance relative to the true one.
    #[arg(long, default_value_t = 1.0)]
    variance_factor: f64,
    /// Candidate: the fold correction (`TrackerConfig::fold_correction`), along the whole
    /// regression line or with `--fold-scope` (`state`, `finger`, `pose`, `all_but_scale`).
    #[arg(long)]
    fold: bool,
    /// The fold correction's scope (implies `--fold`).
    #[arg(long)]
    fold_scope: Option<String>,
}

impl Args {
    fn config(&self) -> handfit::core::Result<TrackerConfig> {
        let mut c = TrackerConfig {
            fixed_scale: self.fixed_scale.then_some(1.0),
            max_hypotheses: self.max_hypotheses,
            ..TrackerConfig::default()
        };
        if self.ekf {
            c.update = UpdateMethod::Ekf;
        }
        if let Some(it) = &self.iterated {
            c.update = UpdateMethod::Iterated { max_iterations: it[0] as usize, tolerance: it[1] };
        }
        if self.no_robust {
            c.robust_threshold = None;
        }
        let n = &mut c.process_noise;
        n.shape = self.shape_noise.unwrap_or(n.shape);
        n.angle = self.angle_noise.unwrap_or(n.angle);
        n.quaternion = self.quaternion_noise.unwrap_or(n.quaternion);
        c.obs_noise = c.obs_noise.scaled_variance(self.variance_factor);
        c.fold_correction = self.fold || self.fold_scope.is_some();
        if let Some(scope) = &self.fold_scope {
            c.fold_scope = FoldScope::parse(scope)?;
        }
        Ok(c)
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let model = HandModel::two_finger();
    let l = model.layout();
    let cons = ConstraintSet::paper_table1(&l)?;
    let shape = paper_hand_shape(35.0)?;
    let dim = 1 + l.shape_dim();
    let chi = ChiSquared::new(dim as f64)?;
    let (lo, hi) = (chi.inverse_cdf(0.005), chi.inverse_cdf(0.995));
    let r03 = l.r(0, 3);
    let mut inside = 0;
    for &seed in &args.seeds {
        let mut sim = Simulator::new(&model, &cons, &shape, SimConfig { seed, ..SimConfig::default() })?;
        let truth0 = sim.truth_at(0);
        let Gaussian { mean, cov } = RoughPrior::default().build(&model, &cons, truth0.as_slice(), &shape)?;
        let mut smoother = args
            .smoother
            .then(|| {
                let (c, m, p) = (cons.clone(), mean.clone(), cov.clone());
                FixedLagSmoother::new(model.clone(), c, m, p, args.config()?, SmootherConfig::default())
            })
            .transpose()?;
        let mut tracker = Tracker::new(model.clone(), cons.clone(), mean, cov, args.config()?)?;
        for k in 1..=args.frames {
            let f = sim.next_frame();
            let est = match smoother.as_mut() {
                Some(s) => Some(s.step(&f.observation)?),
                None => {
                    tracker.advance(&f.observation)?;
                    None
                }
            };
            if k != args.frames && (args.every == 0 || k % args.every != 0) {
                continue;
            }
            let est = est.unwrap_or_else(|| tracker.estimate());
            let nees = est.scale_length_nees(&f.truth)?;
            let s_true: f64 = l.quaternion().map(|i| f.truth[i] * f.truth[i]).sum();
            let z = |v: f64, truth: f64, std: f64| (v - truth) / std;
            let sf = &est.scale_free[r03 - l.shape().start];
            let ok = (lo..=hi).contains(&nees);
            inside += usize::from(ok && k == args.frames);
            println!(
                "seed {seed:>3} frame {k:>6}: scale {:.4} ± {:.4} (z {:+.1})  r_0_3 {:.2} ± {:.2} (z {:+.1})  \
                 s·r_0_3 z {:+.1}  NEES {nees:.1} [{lo:.1}, {hi:.1}] {}",
                est.scale,
                est.scale_std,
                z(est.scale, s_true, est.scale_std),
                est.mean[r03],
                est.cov[(r03, r03)].sqrt(),
                z(est.mean[r03], f.truth[r03], est.cov[(r03, r03)].sqrt()),
                z(sf.value, s_true * f.truth[r03], sf.std),
                if ok { "inside" } else { "OUTSIDE" },
            );
            if args.detail {
                for (a, i) in l.shape().enumerate() {
                    let sf = &est.scale_free[a];
                    let std = est.cov[(i, i)].sqrt();
                    println!(
                        "    {:<7} {:8.3} ± {:6.3} (z {:+5.1})   s·r {:8.3} ± {:6.3} (z {:+5.1})",
                        sf.name,
                        est.mean[i],
                        std,
                        z(est.mean[i], f.truth[i], std),
                        sf.value,
                        sf.std,
                        z(sf.value, s_true * f.truth[i], sf.std)
                    );
                }
            }
        }
    }
    println!("{inside} of {} seeds inside the 99 % interval at frame {}", args.seeds.len(), args.frames);
    Ok(())
}
