//! Consistency over many seeded sequences (issue: mean NEES of the shape block inside its
//! two-sided 95 % χ² interval; ±2σ coverage of every shape entry ≥ 90 %).

use crate::common::*;
use nalgebra::{DMatrix, DVector};

pub struct Consistency {
    pub mean_nees: f64,
    pub interval: (f64, f64),
    pub coverage: Vec<f64>,
}

/// Shape-block NEES at the final frame averaged over `seeds` sequences of `frames` frames.
pub fn measure(seeds: u64, frames: usize, fixed_scale: bool, variance_factor: f64) -> Consistency {
    let mut nees = Vec::new();
    let mut cover = vec![0.0; 9];
    let mut count = 0.0;
    for seed in 0..seeds {
        let mut s = Setup::paper(37.5, fixed_scale);
        s.seed = 1000 + seed;
        s.frames = frames;
        s.variance_factor = variance_factor;
        s.shape_from_prior = true;
        let run = run(&s);
        let l = run.tracker.layout();
        let sh = l.shape();
        let e = run.estimates.last().unwrap();
        let t = run.truths.last().unwrap();
        let err = DVector::from_iterator(9, sh.clone().map(|i| e.mean[i] - t[i]));
        let p = DMatrix::from_fn(9, 9, |a, b| e.cov[(sh.start + a, sh.start + b)]);
        nees.push(err.dot(&p.cholesky().unwrap().solve(&err)));
        for k in 5..frames {
            for (n, i) in sh.clone().enumerate() {
                let (m, v) = (run.estimates[k].mean[i], run.estimates[k].cov[(i, i)]);
                if (m - run.truths[k][i]).abs() <= 2.0 * v.sqrt() {
                    cover[n] += 1.0;
                }
            }
            count += 1.0;
        }
    }
    let n = seeds as f64;
    let dof = 9.0 * n;
    // Wilson–Hilferty approximation of the χ² quantiles.
    let q = |z: f64| dof * (1.0 - 2.0 / (9.0 * dof) + z * (2.0 / (9.0 * dof)).sqrt()).powi(3) / n;
    Consistency { mean_nees: nees.iter().sum::<f64>() / n, interval: (q(-1.959964), q(1.959964)), coverage: cover.iter().map(|c| c / count).collect() }
}

#[test]
fn print_consistency() {
    for (fixed, factor) in [(false, 1.0), (false, 2.0), (true, 1.0)] {
        let c = measure(20, 80, fixed, factor);
        println!("fixed={fixed} factor={factor}: NEES {:.2} in [{:.2}, {:.2}] coverage {:?}", c.mean_nees, c.interval.0, c.interval.1, c.coverage.iter().map(|v| format!("{v:.2}")).collect::<Vec<_>>());
    }
}
