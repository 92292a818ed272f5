//! The paper's experiment (§6–7, DESIGN.md §9).

use crate::common::*;

#[test]
fn print_paper_metrics() {
    for fixed in [true, false] {
        for r03 in [35.0, 40.0] {
            let run = run(&Setup::paper(r03, fixed));
            let l = run.tracker.layout();
            let last = run.estimates.last().unwrap();
            let truth = run.truths.last().unwrap();
            print!("fixed={fixed} r03={r03}: ");
            for f in 0..2 {
                for k in 1..=3 {
                    let i = l.r(f, k);
                    let sf = &last.scale_free[i - l.shape().start];
                    let s_true: f64 = l.quaternion().map(|q| truth[q] * truth[q]).sum();
                    print!("r{f}{k} err {:+.2} (2σ {:.2}, cov {:.2}) sr err {:+.2} (2σ {:.2}); ", last.mean[i] - truth[i], 2.0 * last.cov[(i, i)].sqrt(), coverage(&run, i, 5), sf.value - s_true * truth[i], 2.0 * sf.std);
                }
            }
            let mut se = 0.0;
            let mut n = 0;
            for k in 10..run.estimates.len() {
                for f in 0..2 {
                    for j in 0..4 {
                        let i = l.theta(f, j);
                        se += (run.estimates[k].mean[i] - run.truths[k][i]).powi(2);
                        n += 1;
                    }
                }
            }
            println!("angle rmse {:.3} deg, scale {:.4}±{:.4}", (se / n as f64).sqrt().to_degrees(), last.scale, last.scale_std);
        }
    }
}

#[test]
fn debug_trace() {
    let mut s = Setup::paper(35.0, true);
    s.variance_factor = 1.0;
    let run = run(&s);
    let l = run.tracker.layout();
    for (k, e) in run.estimates.iter().enumerate() {
        let t = &run.truths[k];
        let th: Vec<String> = (0..4).map(|j| format!("{:+.1}", (e.mean[l.theta(0, j)] - t[l.theta(0, j)]).to_degrees())).collect();
        println!(
            "k {k:2} nis {:6.1}/{} r01 {:+.2} r03 {:+.2} th0 {:?} hyps {} acted {} it {} q {:+.3} {:+.3}",
            e.diagnostics.nis,
            e.diagnostics.entries.len(),
            e.mean[l.r(0, 1)] - t[l.r(0, 1)],
            e.mean[l.r(0, 3)] - t[l.r(0, 3)],
            th,
            e.hypotheses.len(),
            e.diagnostics.acted.len(),
            e.diagnostics.iterations,
            e.mean[l.q(0)] - t[l.q(0)],
            e.mean[l.q(1)] - t[l.q(1)],
        );
    }
}

#[test]
fn debug_exact_start() {
    use handfit::core::constraints::ConstraintSet;
    use handfit::core::model::HandModel;
    use handfit::core::sim::{paper_hand_shape, SimConfig, Simulator};
    use handfit::core::tracker::{ObsNoise, Tracker, TrackerConfig};
    use nalgebra::DMatrix;
    let model = HandModel::two_finger();
    let l = model.layout();
    let cons = ConstraintSet::paper_table1(&l).unwrap();
    let shape = paper_hand_shape(35.0);
    let tiny = ObsNoise { position: 1e-3, angle: 1e-5, offset: 1e-3 };
    let mut sim = Simulator::new(&model, &cons, &shape, SimConfig { noise: tiny, ..SimConfig::default() }).unwrap();
    let x0 = sim.truth_at(0);
    let cov = DMatrix::identity(l.dim(), l.dim()) * 1e-4;
    let config = TrackerConfig { obs_noise: ObsNoise { position: 0.1, angle: 0.001, offset: 0.1 }, process_noise: process_noise(), fixed_scale: std::env::var("FIXED").ok().map(|_| 1.0), ..TrackerConfig::default() };
    let mut tr = Tracker::new(model, ConstraintSet::new(l.dim()), x0, cov, config).unwrap();
    sim.next_frame();
    for k in 1..56 {
        let f = sim.next_frame();
        let e = tr.step(&f.observation).unwrap();
        let err = (&e.mean - &f.truth).amax();
        let worst = (0..l.dim()).max_by(|&a, &b| (e.mean[a] - f.truth[a]).abs().total_cmp(&(e.mean[b] - f.truth[b]).abs())).unwrap();
        println!("k {k} nis {:.1} max err {err:.4} at {}", e.diagnostics.nis, l.name(worst).unwrap());
    }
}

#[test]
fn debug_accel() {
    use handfit::core::constraints::ConstraintSet;
    use handfit::core::model::HandModel;
    use handfit::core::sim::{paper_hand_shape, SimConfig, Simulator};
    let model = HandModel::two_finger();
    let l = model.layout();
    let cons = ConstraintSet::paper_table1(&l).unwrap();
    let sim = Simulator::new(&model, &cons, &paper_hand_shape(35.0), SimConfig::default()).unwrap();
    let mut worst = vec![0.0f64; l.pose_dim()];
    let mut rms = vec![0.0f64; l.pose_dim()];
    for k in 1..200 {
        let (a, b, c) = (sim.truth_at(k - 1), sim.truth_at(k), sim.truth_at(k + 1));
        for i in 0..l.pose_dim() {
            let acc = a[i] - 2.0 * b[i] + c[i];
            worst[i] = worst[i].max(acc.abs());
            rms[i] += acc * acc / 199.0;
        }
    }
    for i in 0..l.pose_dim() {
        println!("{} max {:.4} rms {:.4}", l.name(i).unwrap(), worst[i], rms[i].sqrt());
    }
}

#[test]
fn debug_seeds() {
    for ekf in [false, true] {
        let mut z = vec![Vec::new(); 6];
        let mut rm = 0.0;
        for seed in 1..13 {
            let mut s = Setup::paper(35.0, true);
            s.seed = seed;
            s.variance_factor = 1.0;
            if ekf {
                s.config.update = handfit::core::tracker::UpdateMethod::Ekf;
            }
            let run = run(&s);
            let l = run.tracker.layout();
            let e = run.estimates.last().unwrap();
            let t = run.truths.last().unwrap();
            for f in 0..2 {
                for k in 1..=3 {
                    let i = l.r(f, k);
                    z[f * 3 + k - 1].push((e.mean[i] - t[i]) / e.cov[(i, i)].sqrt());
                }
            }
            let mut se = 0.0;
            for k in 10..run.estimates.len() {
                for f in 0..2 {
                    for j in 1..4 {
                        let i = l.theta(f, j);
                        se += (run.estimates[k].mean[i] - run.truths[k][i]).powi(2);
                    }
                }
            }
            rm += (se / (46.0 * 6.0)).sqrt().to_degrees() / 12.0;
        }
        for (n, zz) in z.iter().enumerate() {
            let mean: f64 = zz.iter().sum::<f64>() / zz.len() as f64;
            let ms: f64 = zz.iter().map(|v| v * v).sum::<f64>() / zz.len() as f64;
            println!("ekf={ekf} r{} z mean {mean:+.2} z rms {:.2}", n, ms.sqrt());
        }
        println!("ekf={ekf} flexion rmse mean {rm:.2} deg");
    }
}
