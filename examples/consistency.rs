//! Consistency of the shape estimate over many seeded sequences of the paper's setup (true
//! shape drawn from the prior, the filter given the true noise, seeds `1000 + k`): the
//! measurement of the consistency tests (`tests/integration/consistency.rs`) on other seeds
//! and settings, and the diagnostics behind docs/findings/consistency.md.
//!
//!   cargo run --release --example consistency -- --seeds 20 --smoother 10
//!   cargo run --release --example consistency -- --seed-base 2000           # the filter on other seeds
//!   cargo run --release --example consistency -- --fixed pose               # one of the diagnostics
//!   cargo run --release --example consistency -- --help                     # every switch and command

mod setup;

use clap::{Parser, Subcommand};
use handfit::core::tracker::{FixedLagSmoother, SmootherConfig};
use nalgebra::{DMatrix, DVector};
use setup::common::*;
use setup::Switches;

#[derive(Parser)]
struct Args {
    /// Sequences (seeds `seed-base + k`, k = 0..SEEDS).
    #[arg(long, default_value_t = 20, global = true)]
    seeds: u64,
    /// The first seed (the consistency tests use 1000).
    #[arg(long, default_value_t = 1000, global = true)]
    seed_base: u64,
    /// Frames per sequence (default: the command's own, 80 unless said).
    #[arg(long, global = true)]
    frames: Option<usize>,
    #[command(flatten)]
    switches: Switches,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Shape NEES at the final frame (mean, median, its 95 % interval) and the ±2σ coverage of
    /// every shape entry, the scale and the scale-free lengths from frame 5 (the default).
    Measure {
        /// One line per sequence: its final NEES and each entry's coverage.
        #[arg(long)]
        per_seed: bool,
    },
    /// Coverage of the shape block by frame range (80 frames).
    ByFrameRange {
        /// Only the N-th shape entry (0..9, 6 = palm_w).
        #[arg(long, value_name = "N")]
        entry: Option<usize>,
    },
    /// Size of the second-order (Hessian) innovation-variance term against R (one sequence).
    SecondOrder,
    /// NEES and coverage under settings other than the default (the switches do not apply).
    Settings,
    /// Per-entry bias and squared normalised error of the shape block at the final frame.
    PerEntry,
    /// Pose and velocity NEES per group over frames 10..80.
    Pose,
    /// One sequence's trace of one state entry.
    Trace {
        /// The sequence (seed `seed-base + SEED`).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The state entry (6 = theta_0_0).
        #[arg(long, default_value_t = 6)]
        index: usize,
    },
    /// Shape NEES of the batch MAP (Laplace) against the filter's (default 20 frames).
    BatchMap,
    /// The filter started from the batch MAP of the first INIT frames: final shape NEES and
    /// coverage against the plain filter.
    BatchStart {
        #[arg(long, default_value_t = 5)]
        init: usize,
    },
}

impl Args {
    fn frames(&self, default: usize) -> usize {
        self.frames.unwrap_or(default)
    }

    /// The consistency tests' setup of sequence `k` over `frames` frames, with the switches.
    fn setup(&self, k: u64, frames: usize) -> Setup {
        let mut s = Setup::paper(37.5, false);
        s.seed = self.seed_base + k;
        s.frames = frames;
        s.variance_factor = 1.0;
        s.shape_from_prior = true;
        self.switches.apply(&mut s);
        s
    }

    /// [`Args::setup`], run.
    fn run(&self, k: u64, frames: usize) -> Run {
        self.switches.run(&self.setup(k, frames))
    }
}

fn main() {
    let a = Args::parse();
    match a.command {
        None => measurement(&a, false),
        Some(Command::Measure { per_seed }) => measurement(&a, per_seed),
        Some(Command::ByFrameRange { entry }) => coverage_by_frame_range(&a, entry),
        Some(Command::SecondOrder) => second_order_term_size(),
        Some(Command::Settings) => consistency_under_other_settings(&a),
        Some(Command::PerEntry) => per_entry_bias_and_spread(&a),
        Some(Command::Pose) => pose_consistency(&a),
        Some(Command::Trace { seed, index }) => trace_one_angle(&a, seed, index),
        Some(Command::BatchMap) => batch_map_reference(&a),
        Some(Command::BatchStart { init }) => batch_initialised_filter(&a, init),
    }
}

/// The consistency tests' measurement ([`measure_by`]) on `a`'s seeds, frames and switches.
fn measurement(a: &Args, per_seed: bool) {
    let frames = a.frames(80);
    let c = measure_by(
        a.seeds,
        frames,
        false,
        1.0,
        |s| {
            s.seed = s.seed - 1000 + a.seed_base;
            a.switches.apply(s);
        },
        |s| {
            let run = a.switches.run(s);
            if per_seed {
                let e = run.estimates.last().unwrap();
                let l = e.layout;
                let nees = block_nees(&e.mean, &e.cov, run.truths.last().unwrap(), l.shape());
                let cov: Vec<String> = l.shape().map(|i| format!("{:.2}", coverage(&run, i, 5))).collect();
                println!("seed {}: final NEES {nees:.2}, coverage [{}]", s.seed, cov.join(" "));
            }
            run
        },
    );
    let who = match a.switches.smoother {
        Some(lag) => format!("smoother (lag {lag})"),
        None => "filter".into(),
    };
    println!(
        "seeds {}..{}, {frames} frames, {who}: NEES mean {:.2} (median {:.2}) in [{:.2}, {:.2}], coverage {:.3?}; scale coverage {:.2}, scale-free coverage {:.2?}",
        a.seed_base,
        a.seed_base + a.seeds,
        c.mean_nees,
        c.median_nees,
        c.interval.0,
        c.interval.1,
        c.coverage,
        c.scale_coverage,
        c.scale_free_coverage
    );
}

fn coverage_by_frame_range(a: &Args, only: Option<usize>) {
    let ranges = [(1usize, 5usize), (5, 20), (20, 40), (40, 80)];
    let mut inside = vec![0.0; ranges.len()];
    let mut total = vec![0.0; ranges.len()];
    for seed in 0..a.seeds {
        let run = a.run(seed, 80);
        let l = run.tracker.layout();
        for (b, &(a, z)) in ranges.iter().enumerate() {
            for k in a..z {
                for (n, i) in l.shape().enumerate() {
                    if only.is_some_and(|o| o != n) {
                        continue;
                    }
                    let (m, v) = (run.estimates[k].mean[i], run.estimates[k].cov[(i, i)]);
                    inside[b] += ((m - run.truths[k][i]).abs() <= 2.0 * v.sqrt()) as u8 as f64;
                    total[b] += 1.0;
                }
            }
        }
    }
    for (b, r) in ranges.iter().enumerate() {
        println!("frames {:?}: coverage {:.3}", r, inside[b] / total[b]);
    }
}

fn second_order_term_size() {
    use handfit::core::measurement::predict_entries;
    let mut s = Setup::paper(37.5, false);
    s.seed = 1003;
    s.frames = 40;
    s.variance_factor = 1.0;
    s.shape_from_prior = true;
    let run = run(&s);
    let model = run.tracker.model().clone();
    let e = run.estimates.last().unwrap();
    let x = e.mean.clone();
    let p = &e.cov;
    // Use the last frame's observation pattern: the full paper set at the estimate.
    let mut sim_obs = handfit::core::measurement::project(&model, x.as_slice()).unwrap();
    sim_obs.joints.iter_mut().for_each(|j| {
        j[0] = None;
        j[1] = None;
        j[2] = None;
    });
    sim_obs.axes.iter_mut().for_each(|a| a[0] = None);
    let d = x.len();
    let h0 = predict_entries(&model, x.as_slice(), &sim_obs).unwrap();
    let k = h0.len();
    let eps = 1e-4;
    let mut hess = vec![nalgebra::DMatrix::<f64>::zeros(d, d); k];
    let pe = |dx: &[(usize, f64)]| {
        let mut y = x.clone();
        for &(i, v) in dx {
            y[i] += v;
        }
        predict_entries(&model, y.as_slice(), &sim_obs).unwrap()
    };
    for a in 0..d {
        for b in a..d {
            let v = (pe(&[(a, eps), (b, eps)]) - pe(&[(a, eps), (b, -eps)]) - pe(&[(a, -eps), (b, eps)])
                + pe(&[(a, -eps), (b, -eps)]))
                / (4.0 * eps * eps);
            for i in 0..k {
                hess[i][(a, b)] = v[i];
                hess[i][(b, a)] = v[i];
            }
        }
    }
    let mut ent = Vec::new();
    handfit::core::measurement::linearize_into(&model, x.as_slice(), &sim_obs, &mut ent).unwrap();
    let noise = TRUE_NOISE;
    for (i, h) in hess.iter().enumerate() {
        let hp = h * p;
        let term = 0.5 * (&hp * &hp).trace();
        let r = noise.std_for(&ent[i].id).powi(2);
        println!("{:>18}: second-order variance / R = {:.3}", ent[i].id.label(), term / r);
    }
}

fn consistency_under_other_settings(a: &Args) {
    use handfit::core::tracker::UpdateMethod;
    let show = |name: &str, c: Consistency| {
        println!(
            "{name:>28}: NEES {:6.2} (med {:5.2}) cov {:.2?} scale {:.2} sf {:.2?}",
            c.mean_nees, c.median_nees, c.coverage, c.scale_coverage, c.scale_free_coverage
        )
    };
    show("baseline", measure(a.seeds, a.frames(80), false, 1.0));
    show("ekf", measure_with(a.seeds, a.frames(80), false, 1.0, |s| s.config.update = UpdateMethod::Ekf));
    show("one hypothesis", measure_with(a.seeds, a.frames(80), false, 1.0, |s| s.config.max_hypotheses = 1));
    show(
        "pn x3",
        measure_with(a.seeds, a.frames(80), false, 1.0, |s| {
            s.process_noise.translation *= 3.0;
            s.process_noise.quaternion *= 3.0;
            s.process_noise.angle *= 3.0;
        }),
    );
    show("no huber", measure_with(a.seeds, a.frames(80), false, 1.0, |s| s.config.robust_threshold = None));
    show("fixed", measure(a.seeds, a.frames(80), true, 1.0));
    // The paper's experiment (§7) gives the filter twice the true observation variance; the
    // consistency test uses the true one.
    show("filter variance x2 (paper)", measure(a.seeds, a.frames(80), false, 2.0));
}

fn per_entry_bias_and_spread(a: &Args) {
    let (seeds, frames) = (a.seeds, a.frames(80));
    let mut z = [0.0; 9];
    let mut z2 = [0.0; 9];
    let mut sfz = [0.0; 9];
    let mut sfz2 = [0.0; 9];
    let mut nees = Vec::new();
    for seed in 0..seeds {
        let run = a.run(seed, frames);
        let l = run.tracker.layout();
        let e = run.estimates.last().unwrap();
        let t = run.truths.last().unwrap();
        let st: f64 = l.quaternion().map(|q| t[q] * t[q]).sum();
        let mut row = Vec::new();
        for (n, i) in l.shape().enumerate() {
            let zi = (e.mean[i] - t[i]) / e.cov[(i, i)].sqrt();
            z[n] += zi;
            z2[n] += zi * zi;
            let sf = &e.scale_free[n];
            let zs = (sf.value - st * t[i]) / sf.std;
            sfz[n] += zs;
            sfz2[n] += zs * zs;
            row.push(format!("{zi:+.1}"));
        }
        let v = block_nees(&e.mean, &e.cov, t, l.shape());
        nees.push(v);
        println!(
            "seed {seed:2}: NEES {v:6.2} scale err {:+.4} (std {:.4}) z [{}]",
            e.scale - st,
            e.scale_std,
            row.join(" ")
        );
    }
    let n = seeds as f64;
    println!("mean NEES {:.2}", nees.iter().sum::<f64>() / n);
    let names = ["r_0_1", "r_0_2", "r_0_3", "r_1_1", "r_1_2", "r_1_3", "palm_w", "palm_h", "palm_d"];
    for k in 0..9 {
        println!(
            "{:>7}: mean z {:+.2}  mean z² {:.2}   scale-free: mean z {:+.2} mean z² {:.2}",
            names[k],
            z[k] / n,
            z2[k] / n,
            sfz[k] / n,
            sfz2[k] / n
        );
    }
}

fn pose_consistency(a: &Args) {
    let seeds = a.seeds;
    let (mut sum_pose, mut sum_vel, mut count) = (0.0, 0.0, 0.0);
    let mut group = [0.0; 6];
    let mut per_theta = [0.0; 8];
    let mut shape_nees = 0.0;
    let (mut by_dist, mut by_dist_n) = ([0.0; 3], [0.0; 3]);
    let mut abs_err = [0.0; 8];
    let (mut iterations, mut at_cap, mut updates) = (0.0, 0.0, 0.0);
    let mut cap = 0;
    for seed in 0..seeds {
        let s = a.setup(seed, 80);
        cap = match s.config.update {
            handfit::core::tracker::UpdateMethod::Iterated { max_iterations, .. } => max_iterations,
            _ => 1,
        };
        let run = a.switches.run(&s);
        let l = run.tracker.layout();
        let e = run.estimates.last().unwrap();
        let t = run.truths.last().unwrap();
        shape_nees += block_nees(&e.mean, &e.cov, t, l.shape());
        for e in &run.estimates[1..] {
            iterations += e.diagnostics.iterations as f64;
            at_cap += f64::from(u8::from(e.diagnostics.iterations >= cap));
            updates += 1.0;
        }
        for k in 10..80 {
            let e = &run.estimates[k];
            let t = &run.truths[k];
            let block = |r: std::ops::Range<usize>| block_nees(&e.mean, &e.cov, t, r);
            sum_pose += block(l.pose());
            sum_vel += block(l.velocity());
            let m = l.pose_dim();
            group[0] += block(0..2) / 2.0;
            group[1] += block(2..6) / 4.0;
            group[2] += block(6..m) / (m - 6) as f64;
            group[3] += block(m..m + 2) / 2.0;
            group[4] += block(m + 2..m + 6) / 4.0;
            group[5] += block(m + 6..2 * m) / (m - 6) as f64;
            for (n, i) in (6..m).enumerate() {
                let z2 = (e.mean[i] - t[i]).powi(2) / e.cov[(i, i)];
                let (lo, hi) = if n % 4 == 0 {
                    if n == 0 {
                        (-20f64, 0f64)
                    } else {
                        (0.0, 20.0)
                    }
                } else {
                    (0.0, 90.0)
                };
                let dist = (t[i].to_degrees() - lo).min(hi - t[i].to_degrees());
                let bin = if dist < 2.0 {
                    0
                } else if dist < 5.0 {
                    1
                } else {
                    2
                };
                by_dist[bin] += z2;
                by_dist_n[bin] += 1.0;
                per_theta[n] += z2;
                let tr = (e.mean[i] - t[i]).abs();
                if k >= 40 {
                    abs_err[n] += tr;
                }
            }
            count += 1.0;
        }
    }
    println!("shape NEES (final frame, mean) {:.2}", shape_nees / seeds as f64);
    println!(
        "linearisations per update {:.2}, {:.0} % of updates at the cap of {cap}",
        iterations / updates,
        100.0 * at_cap / updates
    );
    println!(
        "angle z² by the truth's distance to its nearest Table 1 bound: < 2° {:.2} ({:.0} %), 2–5° {:.2} ({:.0} %), ≥ 5° {:.2}",
        by_dist[0] / by_dist_n[0],
        100.0 * by_dist_n[0] / by_dist_n.iter().sum::<f64>(),
        by_dist[1] / by_dist_n[1],
        100.0 * by_dist_n[1] / by_dist_n.iter().sum::<f64>(),
        by_dist[2] / by_dist_n[2]
    );
    println!("per joint z²: {:.2?}", per_theta.map(|v| v / count));
    println!(
        "per joint mean |err| (deg, frames 40..): {:.2?}",
        abs_err.map(|v| (v / (count * 40.0 / 70.0)).to_degrees())
    );
    let m = LAYOUT_POSE_DIM as f64;
    println!("pose NEES/dim {:.2}, velocity NEES/dim {:.2}", sum_pose / count / m, sum_vel / count / m);
    println!(
        "per dim: t {:.2} q {:.2} theta {:.2} | vt {:.2} vq {:.2} vtheta {:.2}",
        group[0] / count,
        group[1] / count,
        group[2] / count,
        group[3] / count,
        group[4] / count,
        group[5] / count
    );
}

fn trace_one_angle(a: &Args, seed: u64, idx: usize) {
    let run = a.run(seed, a.frames(80));
    // Angles in degrees, the rest in their own units.
    let unit = if run.tracker.layout().is_angular(idx) { 1f64.to_degrees() } else { 1.0 };
    for (k, (e, t)) in run.estimates.iter().zip(&run.truths).enumerate() {
        let sd = e.cov[(idx, idx)].sqrt();
        println!(
            "frame {k:2}: truth {:+7.2} mean {:+7.2} std {:5.2} z {:+6.2} hyps {}",
            t[idx] * unit,
            e.mean[idx] * unit,
            sd * unit,
            (e.mean[idx] - t[idx]) / sd,
            e.hypotheses.len()
        );
    }
}

fn batch_map(run: &Run, frames: usize) -> BatchMap {
    let t = &run.tracker;
    // The plain MAP (not the orbit's marginal mode): the reference as measured before.
    let config = SmootherConfig { lag: frames + 1, orbit_mean: false, constrained: false, ..SmootherConfig::default() };
    let handfit::core::gaussian::Gaussian { mean, cov } = run.prior.clone();
    let mut s =
        FixedLagSmoother::new(t.model().clone(), t.constraints().clone(), mean, cov, *t.config(), config).unwrap();
    let mut last = None;
    for o in &run.observations[..frames] {
        last = Some(s.step(o).unwrap());
    }
    let e = last.expect("at least one frame");
    BatchMap { state: e.mean, cov: e.cov, iterations: s.last_iterations() }
}
struct BatchMap {
    state: DVector<f64>,
    cov: DMatrix<f64>,
    iterations: usize,
}

fn batch_map_reference(a: &Args) {
    let (seeds, frames) = (a.seeds, a.frames(20));
    let (mut batch, mut filter) = (Vec::new(), Vec::new());
    for seed in 0..seeds {
        let run = a.run(seed, frames);
        let e = run.estimates.last().unwrap();
        let f = block_nees(&e.mean, &e.cov, run.truths.last().unwrap(), e.layout.shape());
        let bm = batch_map(&run, frames);
        let (b, it) = (block_nees(&bm.state, &bm.cov, &run.truths[frames - 1], e.layout.shape()), bm.iterations);
        println!("seed {seed:2}: shape NEES filter {f:7.2} batch {b:7.2} ({it} Gauss–Newton steps)");
        batch.push(b);
        filter.push(f);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!(
        "mean shape NEES over {seeds} runs of {frames} frames: filter {:.2}, batch MAP {:.2}",
        mean(&filter),
        mean(&batch)
    );
}

fn batch_initialised_filter(a: &Args, init: usize) {
    let (seeds, frames) = (a.seeds, a.frames(80));
    let (mut plain, mut started) = (Vec::new(), Vec::new());
    let (mut cover_plain, mut cover_started, mut count) = ([0.0; 9], [0.0; 9], 0.0);
    let nees =
        |e: &handfit::core::tracker::Estimate, t: &DVector<f64>| block_nees(&e.mean, &e.cov, t, e.layout.shape());
    for seed in 0..seeds {
        let run = a.run(seed, frames);
        let b = batch_map(&run, init);
        let mut tracker = handfit::core::tracker::Tracker::new(
            run.tracker.model().clone(),
            run.tracker.constraints().clone(),
            b.state.clone(),
            b.cov.clone(),
            *run.tracker.config(),
        )
        .unwrap();
        let mut last = tracker.estimate();
        for k in init..frames {
            last = tracker.step(&run.observations[k]).unwrap();
            let l = last.layout;
            if k >= 5 {
                for (n, i) in l.shape().enumerate() {
                    let t = run.truths[k][i];
                    let inside =
                        |e: &handfit::core::tracker::Estimate| (e.mean[i] - t).abs() <= 2.0 * e.cov[(i, i)].sqrt();
                    cover_started[n] += f64::from(u8::from(inside(&last)));
                    cover_plain[n] += f64::from(u8::from(inside(&run.estimates[k])));
                }
                count += 1.0;
            }
        }
        let t = run.truths.last().unwrap();
        let (p, q) = (nees(run.estimates.last().unwrap(), t), nees(&last, t));
        println!("seed {seed:2}: final shape NEES plain {p:7.2}, batch-started {q:7.2}");
        plain.push(p);
        started.push(q);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!(
        "mean final shape NEES over {seeds} runs of {frames} frames: plain {:.2}, started from the batch MAP of {init} frames {:.2}",
        mean(&plain),
        mean(&started)
    );
    println!("coverage from frame 5, plain:   {:.2?}", cover_plain.map(|c| c / count));
    println!("coverage from frame 5, started: {:.2?}", cover_started.map(|c| c / count));
}

const LAYOUT_POSE_DIM: usize = handfit::core::layout::StateLayout::new(2).pose_dim();
