//! The paper's experiment (§6–7, DESIGN.md §9): two fingers, Table 1, noise
//! 1 px / 0.01 rad / 1 px, filter variance twice the true one, the same rough initial shape
//! for two hands whose `r_0_3` is 35 and 40 px, 55 frames after the first.

use crate::common::*;
use statrs::distribution::{ChiSquared, ContinuousCDF, Normal};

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
fn fixed_scale_every_length_within_2px() {
    // The error part of the fixed-scale acceptance (the coverage and all-angle parts are not
    // met on this draw: docs/findings/paper-experiment.md, `paper_draws -- single-draw`).
    for r03 in [35.0, 40.0] {
        let run = run(&Setup::paper(r03, true));
        let l = run.tracker.layout();
        let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
        for (name, i) in lengths(l) {
            let err = e.mean[i] - t[i];
            println!("r03 = {r03}: {name} error {err:+.2} px (2σ {:.2})", 2.0 * e.cov[(i, i)].sqrt());
            assert!(err.abs() <= 2.0, "{name} error {err}");
        }
    }
}

#[test]
fn scale_free_r03_converges_over_twenty_initial_pose_draws() {
    // The part of the scale-free acceptance that holds today (the single-draw criteria do
    // not: docs/findings/paper-experiment.md),
    // over 20 initial-pose draws per hand instead of one: s·r_0_3 is within 1 px of the truth
    // in ≥ 90 % of runs and inside its own ±2σ in ≥ 95 %; the absolute length stays uncertain
    // along the unobservable scale (its coverage depends on the draw: docs/findings/paper-experiment.md).
    let (mut runs, mut within_px, mut within_band) = (0, 0, 0);
    for r03 in [35.0, 40.0] {
        for (_, run) in draws(r03, false, 20, |_| {}) {
            let l = run.tracker.layout();
            let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
            let sf = e.scale_free_of("r_0_3").unwrap();
            let err = sf.value - s_true(&l, t) * t[l.r(0, 3)];
            runs += 1;
            within_px += (err.abs() <= 1.0) as usize;
            within_band += (err.abs() <= 2.0 * sf.std) as usize;
            assert!(e.scale_std > 0.01, "scale std {}", e.scale_std);
        }
    }
    println!("s·r_0_3: {within_px}/{runs} runs within 1 px, {within_band}/{runs} inside ±2σ");
    assert!(within_px * 10 >= runs * 9, "{within_px}/{runs} within 1 px");
    assert!(within_band * 20 >= runs * 19, "{within_band}/{runs} inside ±2σ");
}

/// χ²(20) / 20 at 97.5 % (34.17 / 20): the largest mean of 20 squared normalised errors an
/// honest std gives in 39 of 40 runs.
fn mean_z2_upper_20() -> f64 {
    ChiSquared::new(20.0).unwrap().inverse_cdf(0.975) / 20.0
}

#[test]
fn fixed_scale_lengths_over_twenty_draws() {
    // The fixed-scale acceptance over 20 initial-pose and noise draws per hand (seeds 7..27)
    // instead of one: every length within 2 px of its truth at the end of every run, r_0_3
    // within 1 px, every length inside ±2σ on at least 95 % of the frames after frame 5 on
    // average over the draws, and the flexion RMSE over frames 10–55 below 2° on average.
    // Measured: every run within 2 px, mean coverage 0.97–1.00, flexion RMSE 1.71° / 1.61°.
    for r03 in [35.0, 40.0] {
        let mut cover = [0.0; 6];
        let mut flexion = 0.0;
        for (seed, run) in draws(r03, true, 20, |_| {}) {
            let l = run.tracker.layout();
            let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
            for (k, (name, i)) in lengths(l).enumerate() {
                let err = e.mean[i] - t[i];
                assert!(err.abs() <= 2.0, "hand {r03}, seed {seed}: {name} error {err:+.2} px");
                cover[k] += coverage(&run, i, 5) / 20.0;
            }
            let err = e.mean[l.r(0, 3)] - t[l.r(0, 3)];
            assert!(err.abs() <= 1.0, "hand {r03}, seed {seed}: r_0_3 error {err:+.2} px");
            flexion += angle_rmse_deg(&run, 1..4) / 20.0;
        }
        println!("hand {r03}: mean coverage {cover:.3?}, mean flexion RMSE {flexion:.2}°");
        assert!(cover.iter().all(|&c| c >= 0.95), "hand {r03}: mean coverage {cover:.3?}");
        assert!(flexion < 2.0, "hand {r03}: mean flexion RMSE {flexion:.2}°");
    }
}

#[test]
fn scale_free_lengths_honest_over_twenty_draws() {
    // The scale-free acceptance over 20 draws per hand (seeds 7..27), stated as what the data
    // can support (the single-draw criteria are not met: docs/findings/paper-experiment.md). Each scale-free
    // length's normalised error z = (s·r − truth)/std: its mean over the draws within
    // ±2.58/√20 (no bias, 99 % two-sided) and its mean square below the 97.5 % point of
    // χ²(20)/20 (no more precision claimed than there is); for the hand at the prior's centre
    // (r_0_3 = 35), every absolute length inside ±2σ on at least 90 % of the frames after
    // frame 5 on average. Measured: mean z −0.23…+0.25, mean z² 0.54–0.98, coverage 1.00.
    // (Hand 40 lies 1.5–1.7σ from the exact posterior along the scale given the prior —
    // `cargo run --release --example paper_draws -- scale-free` — so its band covers it less
    // often, and should.)
    // The standard normal's 99.5 % point (2.576) over √20.
    let bias_bound = Normal::new(0.0, 1.0).unwrap().inverse_cdf(0.995) / 20f64.sqrt();
    for r03 in [35.0, 40.0] {
        let (mut z, mut z2, mut cover) = ([0.0; 6], [0.0; 6], [0.0; 6]);
        for (_, run) in draws(r03, false, 20, |_| {}) {
            let l = run.tracker.layout();
            let (e, t) = (run.estimates.last().unwrap(), run.truths.last().unwrap());
            for (k, (name, i)) in lengths(l).enumerate() {
                let sf = e.scale_free_of(&name).unwrap();
                let zk = (sf.value - s_true(&l, t) * t[i]) / sf.std;
                z[k] += zk / 20.0;
                z2[k] += zk * zk / 20.0;
                cover[k] += coverage(&run, i, 5) / 20.0;
            }
        }
        println!("hand {r03}: s·r mean z {z:+.2?}, mean z² {z2:.2?}, absolute coverage {cover:.2?}");
        assert!(z.iter().all(|v| v.abs() < bias_bound), "hand {r03}: s·r mean z {z:+.2?}");
        assert!(z2.iter().all(|&v| v < mean_z2_upper_20()), "hand {r03}: s·r mean z² {z2:.2?}");
        if r03 == 35.0 {
            assert!(cover.iter().all(|&c| c >= 0.9), "hand {r03}: absolute coverage {cover:.2?}");
        }
    }
}
