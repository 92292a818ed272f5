//! Consistency over many seeded sequences, the consistency criterion: mean NEES of the shape block inside its
//! two-sided 95 % χ² interval and ±2σ coverage of every shape entry ≥ 90 %.

use crate::common::*;
use handfit::core::tracker::SmootherConfig;

/// The consistency criterion's test, on the fixed-lag smoother (default settings: lag 10, the
/// scale orbit's marginal mode). Measured: mean NEES 9.09 in 7.24–10.95, ±2σ coverage 0.906
/// (palm_w) … 1.00. The filter alone: NEES 12.65, coverage 0.83 (palm_w), 0.89 (r_0_2),
/// 0.92–1.00 (the `baseline` line of `cargo run --release --example consistency -- settings`); the smoother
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
