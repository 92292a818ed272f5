//! The paper's experiment (§6–7, DESIGN.md §9) over many draws and under other settings:
//! the figures of docs/findings/paper-experiment.md, including the paper's single-draw
//! criteria that the data do not meet (`single-draw`), beside the CI tests of
//! `tests/integration/paper.rs`.
//!
//!   cargo run --release --example paper_draws -- single-draw
//!   cargo run --release --example paper_draws -- --smoother 10 scale-free
//!   cargo run --release --example paper_draws -- --known-shape 0.01 fixed-coverage
//!   cargo run --release --example paper_draws -- --help

mod setup;

use clap::{Parser, Subcommand};
use handfit::core::layout::StateLayout;
use setup::common::*;
use setup::Switches;

#[derive(Parser)]
struct Args {
    /// Draws per hand (seeds 7..7 + DRAWS) for the commands over draws.
    #[arg(long, default_value_t = 20, global = true)]
    draws: u64,
    /// The hand (its r_0_3, px) of the one-hand commands.
    #[arg(long, default_value_t = 40.0, global = true)]
    r03: f64,
    /// The seed of the one-draw commands.
    #[arg(long, default_value_t = 7, global = true)]
    seed: u64,
    #[command(flatten)]
    switches: Switches,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The paper's single-draw criteria on seed 7, both hands: scale fixed, every length
    /// within 2 px and inside ±2σ on ≥ 95 % of the frames from 5, all angles' RMSE below 2°;
    /// scale free, every s·r within 1 px and the absolute lengths covered on ≥ 90 %.
    SingleDraw,
    /// Scale fixed, over the draws: r_0_3 within 1 px and the flexion RMSE below 2°.
    FixedOverDraws,
    /// Scale fixed, over the draws: every length's coverage, the abduction RMSE against its
    /// own std, all angles' RMSE.
    FixedCoverage,
    /// Scale free, over the draws: the final scale-free errors, their z, the absolute
    /// lengths' coverage against the orbit oracle.
    ScaleFree,
    /// One hand and seed: every length's error and std per frame.
    LengthTrace {
        /// Also the truth, error and std (degrees) of this state entry.
        #[arg(long, value_name = "I")]
        index: Option<usize>,
    },
    /// One hand and seed: every angle's RMSE over frames 10..
    AngleRmse,
    /// Both hands, one seed: the orbit oracle's absolute lengths against the estimate's.
    Oracle,
}

impl Args {
    /// The paper setup of hand `r03` on `--seed`, scale free unless the switches fix it.
    fn setup(&self, r03: f64) -> Setup {
        let mut s = Setup::paper(r03, false);
        s.seed = self.seed;
        self.switches.apply(&mut s);
        s
    }

    /// The runs of hand `r03` over the draws, with the switches.
    fn draws(&self, r03: f64, fixed_scale: bool) -> impl Iterator<Item = (u64, Run)> + '_ {
        draws_by(r03, fixed_scale, self.draws, |s| self.switches.apply(s), |s| self.switches.run(s))
    }
}

fn main() {
    let a = Args::parse();
    match a.command {
        Command::SingleDraw => {
            single_draw_fixed(&a);
            single_draw_scale_free(&a);
        }
        Command::FixedOverDraws => fixed_scale_over_draws(&a),
        Command::FixedCoverage => fixed_scale_coverage_over_draws(&a),
        Command::ScaleFree => paper_scale_free_over_draws(&a),
        Command::LengthTrace { index } => paper_length_trace(&a, index),
        Command::AngleRmse => paper_angle_rmse_per_joint(&a),
        Command::Oracle => orbit_oracle_against_estimate(&a),
    }
}

fn single_draw_fixed(a: &Args) {
    let mut failures = Vec::new();
    for r03 in [35.0, 40.0] {
        let mut setup = a.setup(r03);
        setup.fixed_scale = true;
        let run = a.switches.run(&setup);
        let l = run.tracker.layout();
        let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
        for (name, i) in lengths(l) {
            let (err, cov) = (e.mean[i] - t[i], coverage(&run, i, 5));
            println!("r03 = {r03}: {name} error {err:+.2} px, ±2σ coverage {cov:.2}");
            if err.abs() > 2.0 || cov < 0.95 {
                failures.push(format!("r03 {r03} {name}: error {err:+.2}, coverage {cov:.2}"));
            }
        }
        let rmse = angle_rmse_deg(&run, 0..4);
        println!("r03 = {r03}: RMSE of all angles {rmse:.2}°");
        if rmse >= 2.0 {
            failures.push(format!("r03 {r03}: angle RMSE {rmse:.2}°"));
        }
    }
    println!("criteria not met: {failures:?}");
}

fn single_draw_scale_free(a: &Args) {
    let mut failures = Vec::new();
    for r03 in [35.0, 40.0] {
        let run = a.switches.run(&a.setup(r03));
        let l = run.tracker.layout();
        let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
        for (name, i) in lengths(l) {
            let sf = e.scale_free_of(&name).unwrap();
            let err = sf.value - s_true(&l, t) * t[i];
            let cov = coverage(&run, i, 5);
            println!(
                "r03 = {r03}: s·{name} error {err:+.2} px (2σ {:.2}), absolute {name} ±2σ coverage {cov:.2}",
                2.0 * sf.std
            );
            if err.abs() > 1.0 || cov < 0.90 {
                failures.push(format!("r03 {r03} {name}: s·r error {err:+.2}, coverage {cov:.2}"));
            }
        }
    }
    println!("criteria not met: {failures:?}");
}

fn fixed_scale_over_draws(a: &Args) {
    for r03 in [35.0, 40.0] {
        let (mut worst_r03, mut worst_rmse, mut n_r03, mut n_rmse) = (0.0f64, 0.0f64, 0, 0);
        for (_, run) in a.draws(r03, true) {
            let l = run.tracker.layout();
            let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
            let err = (e.mean[l.r(0, 3)] - t[l.r(0, 3)]).abs();
            let rmse = angle_rmse_deg(&run, 1..4);
            worst_r03 = worst_r03.max(err);
            worst_rmse = worst_rmse.max(rmse);
            n_r03 += (err <= 1.0) as usize;
            n_rmse += (rmse < 2.0) as usize;
        }
        println!(
            "r03 {r03}: r_0_3 within 1 px {n_r03}/{n} (worst {worst_r03:.2}); flexion RMSE < 2° {n_rmse}/{n} (worst {worst_rmse:.2})",
            n = a.draws
        );
    }
}

fn paper_length_trace(a: &Args, index: Option<usize>) {
    let run = a.switches.run(&a.setup(a.r03));
    let l = run.tracker.layout();
    for (k, (e, t)) in run.estimates.iter().zip(&run.truths).enumerate() {
        let row: Vec<String> =
            lengths(l).map(|(_, i)| format!("{:+5.2}/{:4.2}", e.mean[i] - t[i], e.cov[(i, i)].sqrt())).collect();
        let extra = index.map_or(String::new(), |i| {
            format!(
                " [{i}: truth {:+.2}° err {:+.2}° std {:.2}°]",
                t[i].to_degrees(),
                (e.mean[i] - t[i]).to_degrees(),
                e.cov[(i, i)].sqrt().to_degrees()
            )
        });
        println!("frame {k:2}: s {:.4} (truth {:.4}) err/std {}{extra}", e.scale, s_true(&l, t), row.join(" "));
    }
}

fn paper_angle_rmse_per_joint(a: &Args) {
    let run = a.switches.run(&a.setup(a.r03));
    for f in 0..2 {
        for j in 0..4 {
            println!("theta_{f}_{j}: RMSE {:.2}°", angle_rmse_deg_one(&run, f, j));
        }
    }
}

fn angle_rmse_deg_one(run: &Run, f: usize, j: usize) -> f64 {
    let i = run.tracker.layout().theta(f, j);
    let n = run.estimates.len() - 10;
    let se: f64 = (10..run.estimates.len()).map(|k| (run.estimates[k].mean[i] - run.truths[k][i]).powi(2)).sum();
    (se / n as f64).sqrt().to_degrees()
}

fn orbit_oracle(run: &Run) -> Vec<(f64, f64)> {
    let l = run.tracker.layout();
    let handfit::core::gaussian::Gaussian { mean, cov } = &run.prior;
    let info = cov.clone().cholesky().unwrap().inverse();
    let truth = &run.truths[0];
    let cons = run.tracker.constraints();
    let shape_only: Vec<_> = cons.iter().filter(|c| c.indices.iter().all(|i| l.shape().contains(i))).collect();
    let power = 4.0 - l.shape_dim() as f64 - 1.0;
    let grid: Vec<f64> = (0..=30000).map(|k| 0.5 + 1.5 * k as f64 / 30000.0).collect();
    let mut log_w = Vec::with_capacity(grid.len());
    for &c in &grid {
        let mut x = truth.clone();
        for i in l.quaternion() {
            x[i] *= c.sqrt();
            x[l.vel(i)] *= c.sqrt();
        }
        for i in l.shape() {
            x[i] /= c;
        }
        let feasible = shape_only.iter().all(|k| {
            let v = k.value(x.as_slice());
            v >= k.lower - 1e-9 && v <= k.upper + 1e-9
        });
        let dx = &x - mean;
        log_w.push(if feasible { -0.5 * dx.dot(&(&info * &dx)) + power * c.ln() } else { f64::NEG_INFINITY });
    }
    let top = log_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let w: Vec<f64> = log_w.iter().map(|v| (v - top).exp()).collect();
    let total: f64 = w.iter().sum();
    lengths(l)
        .map(|(_, i)| {
            let r = run.truths.last().unwrap()[i];
            let m = grid.iter().zip(&w).map(|(c, w)| w * r / c).sum::<f64>() / total;
            let v = grid.iter().zip(&w).map(|(c, w)| w * (r / c - m).powi(2)).sum::<f64>() / total;
            (m, v.sqrt())
        })
        .collect()
}

fn orbit_oracle_against_estimate(a: &Args) {
    for r03 in [35.0, 40.0] {
        let run = a.switches.run(&a.setup(r03));
        let l = run.tracker.layout();
        let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
        for ((name, i), (m, sd)) in lengths(l).zip(orbit_oracle(&run)) {
            println!(
                "r03 {r03}: {name}: truth {:.2}, oracle {m:.2} ± {sd:.2} (truth z {:+.2}), estimate {:.2} ± {:.2} (truth z {:+.2})",
                t[i],
                (t[i] - m) / sd,
                e.mean[i],
                e.cov[(i, i)].sqrt(),
                (t[i] - e.mean[i]) / e.cov[(i, i)].sqrt()
            );
        }
    }
}

fn paper_scale_free_over_draws(a: &Args) {
    let seeds = a.draws;
    for r03 in [35.0, 40.0] {
        let (mut err, mut z, mut z2, mut within) = ([0.0; 6], [0.0; 6], [0.0; 6], [0usize; 6]);
        let mut absolute = [0.0; 6];
        let mut se = [0.0; 6];
        let (mut oracle_z, mut oracle_in, mut final_z) = ([0.0; 6], [0usize; 6], [0.0; 6]);
        let mut all_within = 0;
        for (_, run) in a.draws(r03, false) {
            let l = run.tracker.layout();
            let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
            let mut ok = true;
            for (k, (name, i)) in lengths(l).enumerate() {
                let sf = e.scale_free_of(&name).unwrap();
                let d = sf.value - s_true(&l, t) * t[i];
                err[k] += d;
                se[k] += d * d;
                z[k] += d / sf.std;
                z2[k] += (d / sf.std).powi(2);
                within[k] += (d.abs() <= 1.0) as usize;
                ok &= d.abs() <= 1.0;
                absolute[k] += coverage(&run, i, 5);
            }
            for (k, ((name, i), (m, sd))) in lengths(l).zip(orbit_oracle(&run)).enumerate() {
                // The oracle's orbit spread together with the estimate's own scale-free
                // spread (in absolute units): what a calibrated estimator's band can be.
                let sf = e.scale_free_of(&name).unwrap().std / e.scale;
                let zo = (t[i] - m) / (sd * sd + sf * sf).sqrt();
                oracle_z[k] += zo;
                oracle_in[k] += (zo.abs() <= 2.0) as usize;
                final_z[k] += (t[i] - e.mean[i]) / e.cov[(i, i)].sqrt();
            }
            all_within += ok as usize;
        }
        let n = seeds as f64;
        for (k, (name, _)) in lengths(StateLayout::new(2)).enumerate() {
            println!(
                "r03 {r03}: s·{name}: mean error {:+.2} px, rms {:.2} px, mean z {:+.2}, mean z² {:.2}, within 1 px {}/{seeds}; absolute {name} mean ±2σ coverage {:.2} (orbit oracle with the estimate's scale-free std: truth z {:+.2} on average, inside ±2σ at the end in {}/{seeds}; the estimate's final truth z {:+.2} on average)",
                err[k] / n,
                (se[k] / n).sqrt(),
                z[k] / n,
                z2[k] / n,
                within[k],
                absolute[k] / n,
                oracle_z[k] / n,
                oracle_in[k],
                final_z[k] / n
            );
        }
        println!("r03 {r03}: every s·r within 1 px in {all_within}/{seeds} draws");
    }
}

fn fixed_scale_coverage_over_draws(a: &Args) {
    let seeds = a.draws;
    for r03 in [35.0, 40.0] {
        let mut cover = [0.0; 6];
        let mut above = [0usize; 6];
        let (mut within2, mut flexion_below, mut flexion_sum) = ([0usize; 6], 0, 0.0);
        let (mut ab_se, mut ab_var, mut ab_n, mut rmse_all, mut rmse_below) = (0.0, 0.0, 0.0, 0.0, 0);
        for (_, run) in a.draws(r03, true) {
            let l = run.tracker.layout();
            for (k, (_, i)) in lengths(l).enumerate() {
                let c = coverage(&run, i, 5);
                cover[k] += c;
                above[k] += (c >= 0.95) as usize;
                let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
                within2[k] += ((e.mean[i] - t[i]).abs() <= 2.0) as usize;
            }
            let fl = angle_rmse_deg(&run, 1..4);
            flexion_below += (fl < 2.0) as usize;
            flexion_sum += fl;
            for k in 10..run.estimates.len() {
                for f in 0..2 {
                    let i = l.theta(f, 0);
                    ab_se += (run.estimates[k].mean[i] - run.truths[k][i]).powi(2);
                    ab_var += run.estimates[k].cov[(i, i)];
                    ab_n += 1.0;
                }
            }
            let r = angle_rmse_deg(&run, 0..4);
            rmse_all += r;
            rmse_below += (r < 2.0) as usize;
        }
        let n = seeds as f64;
        for (k, (name, _)) in lengths(StateLayout::new(2)).enumerate() {
            println!(
                "r03 {r03}: {name}: mean ±2σ coverage {:.2}, ≥ 95 % in {}/{seeds} draws, final error within 2 px in {}/{seeds}",
                cover[k] / n,
                above[k],
                within2[k]
            );
        }
        println!("r03 {r03}: flexion RMSE mean {:.2}°, below 2° in {flexion_below}/{seeds}", flexion_sum / n);
        println!(
            "r03 {r03}: abduction RMSE {:.2}° against its rms std {:.2}°; RMSE of all angles: mean {:.2}°, below 2° in {rmse_below}/{seeds}",
            (ab_se / ab_n).sqrt().to_degrees(),
            (ab_var / ab_n).sqrt().to_degrees(),
            rmse_all / n
        );
    }
}
