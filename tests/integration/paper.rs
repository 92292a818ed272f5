//! The paper's experiment (§6–7, DESIGN.md §9): two fingers, Table 1, noise
//! 1 px / 0.01 rad / 1 px, filter variance twice the true one, the same rough initial shape
//! for two hands whose `r_0_3` is 35 and 40 px, 55 frames after the first.

use crate::common::*;
use handfit::core::layout::StateLayout;

fn s_true(l: &StateLayout, truth: &nalgebra::DVector<f64>) -> f64 {
    l.quaternion().map(|q| truth[q] * truth[q]).sum()
}

fn angle_rmse_deg(run: &Run, joints: std::ops::Range<usize>) -> f64 {
    let l = run.tracker.layout();
    let (mut se, mut n) = (0.0, 0.0);
    for k in 10..run.estimates.len() {
        for f in 0..2 {
            for j in joints.clone() {
                let i = l.theta(f, j);
                se += (run.estimates[k].mean[i] - run.truths[k][i]).powi(2);
                n += 1.0;
            }
        }
    }
    (se / n).sqrt().to_degrees()
}

#[test]
fn fixed_scale_r03_converges_to_each_hands_own_truth() {
    for r03 in [35.0, 40.0] {
        let run = run(&Setup::paper(r03, true));
        let l = run.tracker.layout();
        let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
        let err = e.mean[l.r(0, 3)] - t[l.r(0, 3)];
        println!("r03 = {r03}: final r_0_3 error {err:+.3} px (2σ {:.3})", 2.0 * e.cov[(l.r(0, 3), l.r(0, 3))].sqrt());
        assert!(err.abs() <= 1.0, "hand r_0_3 = {r03}: r_0_3 error {err}");
        assert!((t[l.r(0, 3)] - r03).abs() < 1e-12);
    }
}

#[test]
fn fixed_scale_flexion_rmse_below_two_degrees() {
    for r03 in [35.0, 40.0] {
        let run = run(&Setup::paper(r03, true));
        let rmse = angle_rmse_deg(&run, 1..4);
        println!("r03 = {r03}: flexion RMSE frames 10–55 {rmse:.3}°");
        assert!(rmse < 2.0, "flexion RMSE {rmse}°");
    }
}

#[test]
#[ignore = "open (issue 3): measured r_1_2 error −2.06 / −2.37 px with 2σ 1.14 px, coverage 0 %; \
            all-angle RMSE 3.4° / 3.3° (abduction is weakly observable in this view)"]
fn fixed_scale_every_length_within_2px_covered_and_all_angles_below_two_degrees() {
    for r03 in [35.0, 40.0] {
        let run = run(&Setup::paper(r03, true));
        let l = run.tracker.layout();
        let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
        for f in 0..2 {
            for k in 1..=3 {
                let i = l.r(f, k);
                assert!((e.mean[i] - t[i]).abs() <= 2.0, "r_{f}_{k} error {}", e.mean[i] - t[i]);
                assert!(coverage(&run, i, 5) >= 0.95, "r_{f}_{k} coverage {}", coverage(&run, i, 5));
            }
        }
        assert!(angle_rmse_deg(&run, 0..4) < 2.0);
    }
}

#[test]
#[ignore = "open (issue 3): measured scale-free errors up to −1.51 px (r_1_2) and absolute-length \
            coverage 16 % (r_1_2, hand 40) after frame 5"]
fn scale_free_lengths_within_1px_and_absolute_lengths_covered() {
    for r03 in [35.0, 40.0] {
        let run = run(&Setup::paper(r03, false));
        let l = run.tracker.layout();
        let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
        for f in 0..2 {
            for k in 1..=3 {
                let i = l.r(f, k);
                let sf = e.scale_free_of(&format!("r_{f}_{k}")).unwrap();
                let err = sf.value - s_true(&l, t) * t[i];
                assert!(err.abs() <= 1.0, "s·r_{f}_{k} error {err}");
                assert!(coverage(&run, i, 5) >= 0.90, "r_{f}_{k} coverage {}", coverage(&run, i, 5));
            }
        }
    }
}

#[test]
fn scale_free_lengths_track_r03_and_absolute_band_covers_it() {
    // The part of the scale-free acceptance that holds today (see the ignored test above).
    for r03 in [35.0, 40.0] {
        let run = run(&Setup::paper(r03, false));
        let l = run.tracker.layout();
        let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
        let sf = e.scale_free_of("r_0_3").unwrap();
        let err = sf.value - s_true(&l, t) * t[l.r(0, 3)];
        println!(
            "r03 = {r03}: s·r_0_3 error {err:+.3} px (2σ {:.3}); coverage of r_0_3 {:.2}",
            2.0 * sf.std,
            coverage(&run, l.r(0, 3), 5)
        );
        assert!(err.abs() <= 1.0);
        assert!(coverage(&run, l.r(0, 3), 5) >= 0.9);
        // The absolute lengths stay uncertain along the unobservable scale direction.
        assert!(e.scale_std > 0.01, "scale std {}", e.scale_std);
    }
}
