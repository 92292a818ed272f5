//! Consistency over many seeded sequences (issue 3): mean NEES of the shape block inside its
//! two-sided 95 % χ² interval and ±2σ coverage of every shape entry ≥ 90 %.

use crate::common::*;
use nalgebra::{DMatrix, DVector};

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
        let err = DVector::from_iterator(9, sh.clone().map(|i| e.mean[i] - t[i]));
        let p = DMatrix::from_fn(9, 9, |a, b| e.cov[(sh.start + a, sh.start + b)]);
        nees.push(p.cholesky().map(|c| err.dot(&c.solve(&err))).unwrap_or(f64::INFINITY));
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

#[test]
#[ignore = "open (issue 3): measured mean NEES 12.65 (95 % interval 7.2–11.0; 23.0 with pose_limits = EveryFrame), \
            ±2σ coverage 0.83 (palm_w), 0.89 (r_0_2), the other seven 0.92–1.00; run with --ignored --nocapture for \
            the figures"]
fn shape_nees_and_coverage_over_twenty_sequences() {
    let c = measure(20, 80, false, 1.0);
    println!("scale coverage {:.2}, scale-free coverage {:.2?}", c.scale_coverage, c.scale_free_coverage);
    println!(
        "NEES mean {:.2} median {:.2} in [{:.2}, {:.2}] coverage {:?}",
        c.mean_nees, c.median_nees, c.interval.0, c.interval.1, c.coverage
    );
    assert!(c.mean_nees > c.interval.0 && c.mean_nees < c.interval.1);
    assert!(c.coverage.iter().all(|&v| v >= 0.9));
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
#[ignore = "diagnostic: coverage of the shape block by frame range"]
fn coverage_by_frame_range() {
    let ranges = [(1usize, 5usize), (5, 20), (20, 40), (40, 80)];
    let mut inside = vec![0.0; ranges.len()];
    let mut total = vec![0.0; ranges.len()];
    for seed in 0..20u64 {
        let mut s = Setup::paper(37.5, false);
        s.seed = 1000 + seed;
        s.frames = 80;
        s.variance_factor = 1.0;
        s.shape_from_prior = true;
        let run = run(&s);
        let l = run.tracker.layout();
        for (b, &(a, z)) in ranges.iter().enumerate() {
            for k in a..z {
                for i in l.shape() {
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
}
