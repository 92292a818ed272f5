//! Consistency over many seeded sequences, the consistency criterion: mean NEES of the shape block inside its
//! two-sided 95 % χ² interval and ±2σ coverage of every shape entry ≥ 90 %.

use crate::common::*;
use handfit::core::tracker::{FixedLagSmoother, SmootherConfig};
use nalgebra::{DMatrix, DVector};

/// Squared normalised error of `mean`'s entries `range` against `truth` under `cov` (∞ when
/// that block of `cov` is not positive definite).
pub fn block_nees(mean: &DVector<f64>, cov: &DMatrix<f64>, truth: &DVector<f64>, range: std::ops::Range<usize>) -> f64 {
    let n = range.len();
    let err = DVector::from_iterator(n, range.clone().map(|i| mean[i] - truth[i]));
    let p = DMatrix::from_fn(n, n, |a, b| cov[(range.start + a, range.start + b)]);
    p.cholesky().map(|c| err.dot(&c.solve(&err))).unwrap_or(f64::INFINITY)
}

/// The diagnostics' setup: the consistency test's (seed `1000 + seed`, true noise, shape drawn
/// from the prior) over `frames` frames, with [`diagnostic_switches`] applied.
fn diagnostic_setup(seed: u64, frames: usize) -> Setup {
    let mut s = Setup::paper(37.5, false);
    s.seed = 1000 + seed;
    s.frames = frames;
    s.variance_factor = 1.0;
    s.shape_from_prior = true;
    diagnostic_switches(&mut s);
    s
}

pub struct Consistency {
    pub mean_nees: f64,
    pub median_nees: f64,
    pub interval: (f64, f64),
    pub coverage: Vec<f64>,
    /// ±2σ coverage of the scale s and of each scale-free length s·r.
    pub scale_coverage: f64,
    pub scale_free_coverage: Vec<f64>,
}

/// Shape-block NEES at the final frame over `seeds` sequences of `frames` frames, with the
/// true shape drawn from the prior and the filter using the true noise.
pub fn measure(seeds: u64, frames: usize, fixed_scale: bool, variance_factor: f64) -> Consistency {
    measure_with(seeds, frames, fixed_scale, variance_factor, |_| {})
}

/// [`measure`] with the setup adjusted by `adjust` before each run.
pub fn measure_with(
    seeds: u64,
    frames: usize,
    fixed_scale: bool,
    variance_factor: f64,
    adjust: impl Fn(&mut Setup),
) -> Consistency {
    let mut nees = Vec::new();
    let mut cover = [0.0; 9];
    let mut count = 0.0;
    let mut scale_in = 0.0;
    let mut sf_in = [0.0; 9];
    for seed in 0..seeds {
        let mut s = Setup::paper(37.5, fixed_scale);
        s.seed = 1000 + seed;
        s.frames = frames;
        s.variance_factor = variance_factor;
        s.shape_from_prior = true;
        adjust(&mut s);
        let run = run(&s);
        let l = run.tracker.layout();
        let sh = l.shape();
        let e = run.estimates.last().unwrap();
        let t = run.truths.last().unwrap();
        nees.push(block_nees(&e.mean, &e.cov, t, sh.clone()));
        if std::env::var_os("DIAG_PER_SEED").is_some() {
            // Per-sequence coverage of each shape entry from frame 5, and the final NEES.
            let cov: Vec<String> = sh
                .clone()
                .map(|i| {
                    let inside = (5..frames)
                        .filter(|&k| {
                            (run.estimates[k].mean[i] - run.truths[k][i]).abs()
                                <= 2.0 * run.estimates[k].cov[(i, i)].sqrt()
                        })
                        .count();
                    format!("{:.2}", inside as f64 / (frames - 5) as f64)
                })
                .collect();
            println!("seed {}: final NEES {:.2}, coverage [{}]", s.seed, nees.last().unwrap(), cov.join(" "));
        }
        for k in 5..frames {
            for (n, i) in sh.clone().enumerate() {
                let (m, v) = (run.estimates[k].mean[i], run.estimates[k].cov[(i, i)]);
                if (m - run.truths[k][i]).abs() <= 2.0 * v.sqrt() {
                    cover[n] += 1.0;
                }
            }
            count += 1.0;
            let e = &run.estimates[k];
            let t = &run.truths[k];
            let st: f64 = l.quaternion().map(|q| t[q] * t[q]).sum();
            scale_in += ((e.scale - st).abs() <= 2.0 * e.scale_std) as u8 as f64;
            for (n, i) in sh.clone().enumerate() {
                let sf = &e.scale_free[n];
                sf_in[n] += ((sf.value - st * t[i]).abs() <= 2.0 * sf.std) as u8 as f64;
            }
        }
    }
    let n = seeds as f64;
    let dof = 9.0 * n;
    // Wilson–Hilferty approximation of the χ² quantiles.
    let q = |z: f64| dof * (1.0 - 2.0 / (9.0 * dof) + z * (2.0 / (9.0 * dof)).sqrt()).powi(3) / n;
    let mut sorted = nees.clone();
    sorted.sort_by(f64::total_cmp);
    Consistency {
        mean_nees: nees.iter().sum::<f64>() / n,
        median_nees: sorted[sorted.len() / 2],
        interval: (q(-1.959964), q(1.959964)),
        coverage: cover.iter().map(|c| c / count).collect(),
        scale_coverage: scale_in / count,
        scale_free_coverage: sf_in.iter().map(|c| c / count).collect(),
    }
}

/// The consistency criterion's test, on the fixed-lag smoother (default settings: lag 10, the
/// scale orbit's marginal mode). Measured: mean NEES 9.09 in 7.24–10.95, ±2σ coverage 0.906
/// (palm_w) … 1.00. The filter alone: NEES 12.65, coverage 0.83 (palm_w), 0.89 (r_0_2),
/// 0.92–1.00 (the `baseline` line of `consistency_under_other_settings`); the smoother
/// reporting its plain window MAP: NEES 9.13, coverage 0.88 (r_1_2).
#[test]
fn shape_nees_and_coverage_over_twenty_sequences() {
    let c = measure_with(20, 80, false, 1.0, |s| s.smoother = Some(SmootherConfig::default()));
    println!("scale coverage {:.2}, scale-free coverage {:.2?}", c.scale_coverage, c.scale_free_coverage);
    println!(
        "NEES mean {:.2} median {:.2} in [{:.2}, {:.2}] coverage {:?}",
        c.mean_nees, c.median_nees, c.interval.0, c.interval.1, c.coverage
    );
    assert!(c.mean_nees > c.interval.0 && c.mean_nees < c.interval.1);
    assert!(c.coverage.iter().all(|&v| v >= 0.9));
}

/// The consistency test's measurement on another 20 seeds (`DIAG_SEED_BASE`, default 2000,
/// instead of 1000), for the smoother (`DIAG_SMOOTHER` lag, default 10) and the filter: is the
/// test's outcome particular to its seeds?
#[test]
#[ignore = "diagnostic: the consistency measurement on other seeds, smoother and filter"]
fn consistency_on_other_seeds() {
    let base: u64 = std::env::var("DIAG_SEED_BASE").ok().and_then(|v| v.parse().ok()).unwrap_or(2000);
    let lag = std::env::var("DIAG_SMOOTHER").ok().and_then(|v| v.parse().ok()).unwrap_or(10);
    for (name, smoother) in [("smoother", Some(SmootherConfig { lag, ..SmootherConfig::default() })), ("filter", None)]
    {
        let c = measure_with(20, 80, false, 1.0, |s| {
            s.seed = s.seed - 1000 + base;
            s.smoother = smoother;
        });
        println!(
            "seeds {base}..{}: {name:>8}: NEES mean {:.2} (median {:.2}) in [{:.2}, {:.2}], coverage {:.3?}",
            base + 20,
            c.mean_nees,
            c.median_nees,
            c.interval.0,
            c.interval.1,
            c.coverage
        );
    }
}

/// The consistency measurement with the scale fixed (the paper's real-image mode): the
/// filter's shape block is over-confident (mean NEES 18.88, median 11.54), the fixed-lag
/// smoother's, every window frame holding the scale, is consistent. Measured: smoother mean
/// NEES 8.87 (median 7.90; the 95 % interval is 7.24–10.95), every entry's ±2σ coverage
/// 0.967–1.000 (the filter: 0.773–1.000); without the kept constraints 10.86 (median 8.80),
/// 0.921–1.000. Keeping the fixed scale's pseudo-observations in
/// the marginalised prior instead (a stale radial pin that turns into a pinned rotation)
/// gave 26.94, worse than the filter.
#[test]
fn fixed_scale_smoother_is_consistent_where_the_filter_is_not() {
    let smoother = measure_with(20, 80, true, 1.0, |s| s.smoother = Some(SmootherConfig::default()));
    let filter = measure(20, 80, true, 1.0);
    println!(
        "fixed scale: smoother NEES mean {:.2} median {:.2}, coverage {:.3?}; filter mean {:.2} median {:.2}, coverage {:.3?}",
        smoother.mean_nees,
        smoother.median_nees,
        smoother.coverage,
        filter.mean_nees,
        filter.median_nees,
        filter.coverage
    );
    assert!(smoother.mean_nees < 0.7 * filter.mean_nees);
    assert!(smoother.median_nees > smoother.interval.0 && smoother.median_nees < smoother.interval.1);
    assert!(smoother.coverage.iter().all(|&c| c >= 0.9), "{:?}", smoother.coverage);
}

#[test]
fn unobserved_palm_depth_keeps_an_honest_band() {
    // palm_d never enters h: its band must come from the prior and the bounds alone, cut once,
    // not shrink frame after frame (the paper's repeated-truncation over-confidence, §7).
    let c = measure(6, 60, false, 2.0);
    let palm_d = c.coverage[8];
    assert!(palm_d >= 0.95, "palm_d coverage {palm_d}");
}

#[test]
#[ignore = "diagnostic: coverage of the shape block (or entry DIAG_ENTRY) by frame range, with the switches of diagnostic_switches"]
fn coverage_by_frame_range() {
    let ranges = [(1usize, 5usize), (5, 20), (20, 40), (40, 80)];
    let mut inside = vec![0.0; ranges.len()];
    let mut total = vec![0.0; ranges.len()];
    for seed in 0..20u64 {
        let s = diagnostic_setup(seed, 80);
        let run = run(&s);
        let l = run.tracker.layout();
        for (b, &(a, z)) in ranges.iter().enumerate() {
            for k in a..z {
                // DIAG_ENTRY = n: only the n-th shape entry (0..9, 6 = palm_w).
                let only: Option<usize> = std::env::var("DIAG_ENTRY").ok().and_then(|v| v.parse().ok());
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

#[test]
#[ignore = "diagnostic: size of the second-order (Hessian) innovation-variance term vs R"]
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

#[test]
#[ignore = "diagnostic: NEES and coverage of the shape block under settings other than the default"]
fn consistency_under_other_settings() {
    use handfit::core::tracker::UpdateMethod;
    let show = |name: &str, c: Consistency| {
        println!(
            "{name:>28}: NEES {:6.2} (med {:5.2}) cov {:.2?} scale {:.2} sf {:.2?}",
            c.mean_nees, c.median_nees, c.coverage, c.scale_coverage, c.scale_free_coverage
        )
    };
    show("baseline", measure(20, 80, false, 1.0));
    show("ekf", measure_with(20, 80, false, 1.0, |s| s.config.update = UpdateMethod::Ekf));
    show("one hypothesis", measure_with(20, 80, false, 1.0, |s| s.config.max_hypotheses = 1));
    show(
        "pn x3",
        measure_with(20, 80, false, 1.0, |s| {
            s.process_noise.translation *= 3.0;
            s.process_noise.quaternion *= 3.0;
            s.process_noise.angle *= 3.0;
        }),
    );
    show("no huber", measure_with(20, 80, false, 1.0, |s| s.config.robust_threshold = None));
    show("fixed", measure(20, 80, true, 1.0));
    // The paper's experiment (§7) gives the filter twice the true observation variance; the
    // consistency test uses the true one.
    show("filter variance x2 (paper)", measure(20, 80, false, 2.0));
}

#[test]
#[ignore = "diagnostic: per-entry bias and squared normalised error of the shape block at the final frame (DIAG_SEEDS, DIAG_FRAMES, and the switches of diagnostic_switches)"]
fn per_entry_bias_and_spread() {
    let frames = std::env::var("DIAG_FRAMES").ok().and_then(|s| s.parse().ok()).unwrap_or(80);
    let seeds = std::env::var("DIAG_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(20u64);
    let mut z = [0.0; 9];
    let mut z2 = [0.0; 9];
    let mut sfz = [0.0; 9];
    let mut sfz2 = [0.0; 9];
    let mut nees = Vec::new();
    for seed in 0..seeds {
        let s = diagnostic_setup(seed, frames);
        let run = run(&s);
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

#[test]
#[ignore = "diagnostic: pose and velocity NEES per group over frames 10.. (env DIAG_SEEDS, and the switches of diagnostic_switches)"]
fn pose_consistency() {
    let seeds = std::env::var("DIAG_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(20u64);
    let (mut sum_pose, mut sum_vel, mut count) = (0.0, 0.0, 0.0);
    let mut group = [0.0; 6];
    let mut per_theta = [0.0; 8];
    let mut shape_nees = 0.0;
    let (mut by_dist, mut by_dist_n) = ([0.0; 3], [0.0; 3]);
    let mut abs_err = [0.0; 8];
    let (mut iterations, mut at_cap, mut updates) = (0.0, 0.0, 0.0);
    let mut cap = 0;
    for seed in 0..seeds {
        let s = diagnostic_setup(seed, 80);
        cap = match s.config.update {
            handfit::core::tracker::UpdateMethod::Iterated { max_iterations, .. } => max_iterations,
            _ => 1,
        };
        let run = run(&s);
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
const LAYOUT_POSE_DIM: usize = handfit::core::layout::StateLayout::new(2).pose_dim();

#[test]
#[ignore = "diagnostic: one seed's trace of one state entry (DIAG_SEED, DIAG_INDEX, and the switches of diagnostic_switches)"]
fn trace_one_angle() {
    let seed: u64 = std::env::var("DIAG_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(0);
    let idx: usize = std::env::var("DIAG_INDEX").ok().and_then(|v| v.parse().ok()).unwrap_or(6);
    let s = diagnostic_setup(seed, 80);
    let run = run(&s);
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

/// The diagnostics' environment switches, applied to a setup:
/// - `DIAG_PN=f`: the filter's pose process noise × f;
/// - `DIAG_EKF`: one linearisation; `DIAG_ITERS=n`: n linearisations at tolerance 0.001;
/// - `DIAG_ONE`: one hypothesis; `DIAG_AMB=a`: ambiguity threshold a;
/// - `DIAG_HUBER=k`: Huber threshold k (0 = off);
/// - `DIAG_ALL`: every entry observed; `DIAG_OBS=jjjjaaaa`: 0/1 flags for joints 0..3 and
///   axes 0..3 (wrist and palm lines stay on);
/// - `DIAG_KNOWN=sd`: start at the true shape with std sd, scale fixed;
/// - `DIAG_NOISE=v`: true and filter observation variance × v;
/// - `DIAG_CV=f`: the truth follows the filter's own constant-velocity model, with the
///   process noise × f for both;
/// - `DIAG_FIXED`: scale fixed;
/// - `DIAG_SHAPECONS=bounds|none`: Table 1 without its shape couplings / shape constraints;
/// - `DIAG_SHAPE=sd`: a shape random walk of std sd px per frame in the filter (the truth's
///   shape stays constant);
/// - `DIAG_SMOOTHER=lag`: estimate with a `FixedLagSmoother` of that lag around the filter;
/// - `DIAG_VF=v`: the filter's observation variance v × the true one;
/// - `DIAG_TRUNC` (with `DIAG_SMOOTHER`): the smoother reports its truncated moments.
pub fn diagnostic_switches(s: &mut Setup) {
    let f: f64 = std::env::var("DIAG_PN").ok().and_then(|v| v.parse().ok()).unwrap_or(1.0);
    s.process_noise.translation *= f;
    s.process_noise.quaternion *= f;
    s.process_noise.angle *= f;
    if let Some(lag) = std::env::var("DIAG_SMOOTHER").ok().and_then(|v| v.parse().ok()) {
        s.smoother = Some(SmootherConfig { lag, ..SmootherConfig::default() });
    }
    if let Some(v) = std::env::var("DIAG_SHAPE").ok().and_then(|v| v.parse().ok()) {
        s.process_noise.shape = v;
    }
    if std::env::var_os("DIAG_EKF").is_some() {
        s.config.update = handfit::core::tracker::UpdateMethod::Ekf;
    }
    if std::env::var_os("DIAG_ONE").is_some() {
        s.config.max_hypotheses = 1;
    }
    if std::env::var_os("DIAG_ALL").is_some() {
        s.observed = handfit::core::sim::ObservedEntries::all();
    }
    if let Ok(v) = std::env::var("DIAG_OBS") {
        // Eight 0/1 flags: joints 0..3, axes 0..3 (wrist and palm lines stay on).
        let f: Vec<bool> = v.chars().map(|c| c == '1').collect();
        if f.len() == 8 {
            s.observed.joints = [f[0], f[1], f[2], f[3]];
            s.observed.axes = [f[4], f[5], f[6], f[7]];
        }
    }
    if let Some(n) = std::env::var("DIAG_ITERS").ok().and_then(|v| v.parse().ok()) {
        s.config.update = handfit::core::tracker::UpdateMethod::Iterated { max_iterations: n, tolerance: 0.001 };
    }
    if let Some(sd) = std::env::var("DIAG_KNOWN").ok().and_then(|v| v.parse().ok()) {
        s.known_shape_std = Some(sd);
        s.fixed_scale = true;
    }
    if let Some(v) = std::env::var("DIAG_NOISE").ok().and_then(|v| v.parse().ok()) {
        s.noise_variance_scale = v;
    }
    if let Some(f) = std::env::var("DIAG_CV").ok().and_then(|v| v.parse::<f64>().ok()) {
        // The truth follows the filter's own motion model, with process noise × f.
        s.cv_truth = true;
        s.process_noise.translation *= f;
        s.process_noise.quaternion *= f;
        s.process_noise.angle *= f;
    }
    if std::env::var_os("DIAG_FIXED").is_some() {
        s.fixed_scale = true;
    }
    match std::env::var("DIAG_SHAPECONS").as_deref() {
        Ok("bounds") => s.shape_constraints = ShapeConstraints::BoundsOnly,
        Ok("none") => s.shape_constraints = ShapeConstraints::None,
        _ => {}
    }
    if let Some(a) = std::env::var("DIAG_AMB").ok().and_then(|v| v.parse().ok()) {
        s.config.ambiguity_threshold = a;
    }
    if let (Some(sc), Some(_)) = (s.smoother.as_mut(), std::env::var_os("DIAG_TRUNC")) {
        sc.truncate_reported = true;
    }
    if let Some(v) = std::env::var("DIAG_VF").ok().and_then(|v| v.parse().ok()) {
        s.variance_factor = v;
    }
    if let Some(k) = std::env::var("DIAG_HUBER").ok().and_then(|v| v.parse().ok()) {
        s.config.robust_threshold = if k > 0.0 { Some(k) } else { None };
    }
}

/// The batch reference for one run: the Gauss–Newton MAP over frames `0..frames` of the whole
/// problem (initial state, per-frame white accelerations of the constant-velocity model, every
/// frame's observation; constraints left out) and its Laplace covariance, i.e. a
/// [`FixedLagSmoother`] whose window never fills; its state at the last frame.
fn batch_map(run: &Run, frames: usize) -> BatchMap {
    let t = &run.tracker;
    // The plain MAP (not the orbit's marginal mode): the reference as measured before.
    let config = SmootherConfig { lag: frames + 1, orbit_mean: false, constrained: false, ..SmootherConfig::default() };
    let (mean, cov) = run.prior.clone();
    let mut s =
        FixedLagSmoother::new(t.model().clone(), t.constraints().clone(), mean, cov, *t.config(), config).unwrap();
    let mut last = None;
    for o in &run.observations[..frames] {
        last = Some(s.step(o).unwrap());
    }
    let e = last.expect("at least one frame");
    BatchMap { state: e.mean, cov: e.cov, iterations: s.last_iterations() }
}

/// The batch MAP's state at its last frame, with its Laplace covariance.
struct BatchMap {
    state: DVector<f64>,
    cov: DMatrix<f64>,
    iterations: usize,
}

#[test]
#[ignore = "diagnostic: shape NEES of the batch MAP (Laplace) against the filter's, over DIAG_SEEDS runs of DIAG_FRAMES frames"]
fn batch_map_reference() {
    let frames = std::env::var("DIAG_FRAMES").ok().and_then(|s| s.parse().ok()).unwrap_or(20);
    let seeds = std::env::var("DIAG_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(20u64);
    let (mut batch, mut filter) = (Vec::new(), Vec::new());
    for seed in 0..seeds {
        let s = diagnostic_setup(seed, frames);
        let run = run(&s);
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

#[test]
#[ignore = "diagnostic: the filter started from the batch MAP of the first DIAG_INIT frames (default 5): final shape NEES and coverage against the plain filter"]
fn batch_initialised_filter() {
    let init = std::env::var("DIAG_INIT").ok().and_then(|s| s.parse().ok()).unwrap_or(5usize);
    let frames = std::env::var("DIAG_FRAMES").ok().and_then(|s| s.parse().ok()).unwrap_or(80usize);
    let seeds = std::env::var("DIAG_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(20u64);
    let (mut plain, mut started) = (Vec::new(), Vec::new());
    let (mut cover_plain, mut cover_started, mut count) = ([0.0; 9], [0.0; 9], 0.0);
    let nees =
        |e: &handfit::core::tracker::Estimate, t: &DVector<f64>| block_nees(&e.mean, &e.cov, t, e.layout.shape());
    for seed in 0..seeds {
        let s = diagnostic_setup(seed, frames);
        let run = run(&s);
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
