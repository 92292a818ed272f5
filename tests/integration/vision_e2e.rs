//! End to end: a two-finger sequence drawn by the renderer through the whole image path to
//! the tracker, 60 frames (`vision_setup`), on the paper's path (the feature record alone,
//! one track: `PipelineConfig::record_only`) and, in the last test, on the default path (the
//! outline measurement, five tracks). The tracker is set up as in the paper's experiment
//! (`common`): Table 1, the rough prior, process noise 0.2 / 0.002 / 0.06, observation noise
//! twice the paper's variance for entries without their own std (the vision gives every entry
//! one).
//!
//! The acceptance is a statistic over many sequences, not a single seed: the per-seed
//! figures are chaotic (the rough stage's discrete choices feed on the tracker's
//! prediction), so a rounding-level change of the update moves single seeds by tens of px
//! (`--perturb-noise 2e-13` of the `vision_sweep` example: seed 9 scale free from 2.4 to
//! 59.2 px, seed 14 from 41.4 to 3.0 px). Over seeds 1–20 ([`SWEEP`]) the tests bound the
//! median of the worst final link-length error and the seeds beyond 15 px, with the scale
//! free, fixed, and fixed on degraded silhouettes; no seed loses the hand; drift recovery
//! restarts. The bounds are today's level with margin (see the constants); the target, a
//! median within 3 px over seeds 1–60, is not met by the record path
//! (docs/findings/image-path.md, "How far a rounding-level change moves the figures"); the
//! default path meets it, and a test holds it.
//!
//! `cargo test --release --test integration vision_e2e -- --nocapture` prints every seed's
//! worst error and restarts. The experiments on this setup are the `vision_sweep` example
//! (`cargo run --release --example vision_sweep -- --help`): other seeds and the sweep
//! variants, one seed with a line per frame (`one-seed --trace`), the fixed-lag smoother,
//! rounding-level changes of the update, and the same motion without the vision.
//!
//! Measured over seeds 1–60 (`cargo run --release --example vision_sweep -- --to 60`,
//! largest |error| of the six lengths, 2026-12-24): scale free median 5.13 px, 14 of 60
//! within 3 px; scale fixed median 3.16 px, 28 of 60 within 3 px. Where a finger is straight
//! or curled out of sight the record holds no joint position along it, so `palm_h`,
//! `r_f1..3` and the flexion in depth trade off, and the vision's record is sparser than the
//! simulator's.

use crate::vision_setup::*;

/// The seeds of the CI sweeps: fixed, consecutive, as many as CI's time allows (each
/// sweep is 20 runs of 60 frames, about 6 s on two cores).
const SWEEP: std::ops::RangeInclusive<u64> = 1..=20;

/// The sweeps, each run once and shared by the tests that bound it.
fn free_sweep() -> &'static [SeedRun] {
    static RUNS: std::sync::OnceLock<Vec<SeedRun>> = std::sync::OnceLock::new();
    RUNS.get_or_init(|| sweep(SWEEP, false, |_| None, |_| {}))
}

fn fixed_sweep() -> &'static [SeedRun] {
    static RUNS: std::sync::OnceLock<Vec<SeedRun>> = std::sync::OnceLock::new();
    RUNS.get_or_init(|| sweep(SWEEP, true, |_| None, |_| {}))
}

// The bounds below: today's level with margin, bounds on regressions, not the target
// (a median within 3 px over seeds 1–60, not met: the module docs). Measured on 2026-12-24
// with `cargo run --release --example vision_sweep -- --variants --perturb-noise e` for
// e = 0, ±1e-13, 2e-13, 3e-13 (five rounding-level changes of the update): median worst and seeds beyond FAR_PX of 20, scale
// free 3.66–6.27 px and 1–4; scale fixed 2.85–3.66 px and 0; degraded, scale fixed
// 3.28–3.64 px and 0.

/// Median worst error of the scale-free sweep (px).
const FREE_MEDIAN_PX: f64 = 9.0;
/// Seeds of the scale-free sweep allowed beyond [`FAR_PX`].
const FREE_FAR_MAX: usize = 7;
/// Median worst error of the scale-fixed sweep (px).
const FIXED_MEDIAN_PX: f64 = 5.0;
/// Seeds of the scale-fixed sweep allowed beyond [`FAR_PX`].
const FIXED_FAR_MAX: usize = 2;
/// Median worst error of the degraded scale-fixed sweep (px).
const DEGRADED_MEDIAN_PX: f64 = 5.0;
/// Seeds of the degraded scale-fixed sweep allowed beyond [`FAR_PX`].
const DEGRADED_FAR_MAX: usize = 2;

/// Seeds far off that drift recovery may add to the sweep without it: over the five
/// rounding-level changes above it added none (far off with and without: 3/5, 3/4, 1/1,
/// 4/4, 1/4), and single seeds move either way.
const DRIFT_FAR_SLACK: usize = 2;

/// Over the sweep with the scale free, the median worst |s·r| error and the seeds far off
/// are bounded.
#[test]
fn own_renderer_sweep_scale_free() {
    let s = stats(free_sweep(), FAR_PX);
    println!("scale free: median worst {:.2} px, {} of {} beyond {FAR_PX} px", s.median_px, s.beyond, SWEEP.count());
    assert!(s.median_px <= FREE_MEDIAN_PX, "median worst |s·r error| {:.2} px > {FREE_MEDIAN_PX}", s.median_px);
    assert!(s.beyond <= FREE_FAR_MAX, "{} seeds beyond {FAR_PX} px: {:?}", s.beyond, free_sweep());
}

/// Over the sweep with the scale fixed at its true value, the median worst |r| error and
/// the seeds far off are bounded.
#[test]
fn own_renderer_sweep_scale_fixed() {
    let s = stats(fixed_sweep(), FAR_PX);
    println!("scale fixed: median worst {:.2} px, {} of {} beyond {FAR_PX} px", s.median_px, s.beyond, SWEEP.count());
    assert!(s.median_px <= FIXED_MEDIAN_PX, "median worst |r error| {:.2} px > {FIXED_MEDIAN_PX}", s.median_px);
    assert!(s.beyond <= FIXED_FAR_MAX, "{} seeds beyond {FAR_PX} px: {:?}", s.beyond, fixed_sweep());
}

/// Degraded silhouettes (1-px boundary noise, specks, holes), scale fixed: the median and
/// the seeds far off are bounded as on clean ones.
#[test]
fn degraded_silhouettes_scale_fixed() {
    let runs = sweep(SWEEP, true, degraded, |_| {});
    let s = stats(&runs, FAR_PX);
    println!("degraded, scale fixed: median worst {:.2} px, {} beyond {FAR_PX} px", s.median_px, s.beyond);
    assert!(s.median_px <= DEGRADED_MEDIAN_PX, "median worst |r error| {:.2} px > {DEGRADED_MEDIAN_PX}", s.median_px);
    assert!(s.beyond <= DEGRADED_FAR_MAX, "{} seeds beyond {FAR_PX} px: {runs:?}", s.beyond);
}

/// With the pipeline's recovery (the default) the runs of the two sweeps (40) lose the hand
/// at most [`LOST_MAX`] times. A lost track ends hundreds of px off (a single update doubled
/// the scale and the constant-velocity model carried it on); with recovery off 0–2 of the 20
/// scale-free runs do so under the rounding-level changes above (`vision_sweep --variants`).
/// With recovery one run in about 120 still does: seed 13 with the scale free ends at 131 px
/// without a restart when the vision crate's angle wrapping rounds as the core's does
/// (`vision_sweep --to 60`: 1 of 60 scale-free runs, 0 of 60 fixed), 0 of 120 with the
/// earlier rounding. So a bound of 0 flips with rounding; at one lost run in 120, two or more
/// in 40 runs has a probability of about 4.5 % (Poisson).
#[test]
fn lost_tracks_are_recovered() {
    let lost = |runs: &[SeedRun]| stats(runs, LOST_PX).beyond;
    let (free, fixed) = (lost(free_sweep()), lost(fixed_sweep()));
    println!("beyond {LOST_PX} px: free {free}, fixed {fixed}");
    assert!(
        free + fixed <= LOST_MAX,
        "lost tracks: {free} scale free {:?}, {fixed} fixed {:?}",
        free_sweep(),
        fixed_sweep()
    );
}

/// Lost runs allowed in [`lost_tracks_are_recovered`]'s 40 (see there).
const LOST_MAX: usize = 1;

/// Drift recovery (`RecoveryConfig::min_prediction_ratio`) restarts tracks whose
/// prediction drifts off the silhouette while the rough stage still matches the hand, and
/// the restarts do not leave more seeds far off than without it (up to
/// [`DRIFT_FAR_SLACK`]).
#[test]
fn drifting_tracks_are_restarted() {
    let off = sweep(SWEEP, false, |_| None, |c| c.recovery.min_prediction_ratio = 0.0);
    let (on, off) = (stats(free_sweep(), FAR_PX), stats(&off, FAR_PX));
    println!(
        "with drift recovery: median {:.2} px, {} beyond {FAR_PX} px, {} restarts; without: {:.2} px, {}, {}",
        on.median_px, on.beyond, on.restarts, off.median_px, off.beyond, off.restarts
    );
    assert!(on.restarts > off.restarts, "drift restarts: {} with, {} without", on.restarts, off.restarts);
    assert!(
        on.beyond <= off.beyond + DRIFT_FAR_SLACK,
        "beyond {FAR_PX} px: {} with drift recovery, {} without",
        on.beyond,
        off.beyond
    );
}

/// The target of the own-renderer sweep: a median worst error within 3 px with the scale
/// free and with it fixed. The record path misses it (module docs); the default path (the
/// outline measurement, five tracks) meets it: over seeds 1–60 (`vision_sweep -- --to 60
/// --outline --tracks 5`) 1.25 px free (55 of 60 within 3 px, none beyond 15 px) and 1.40 px
/// fixed (55 of 60, none beyond 15 px); with one track 1.27 / 1.40 px.
const TARGET_MEDIAN_PX: f64 = 3.0;

/// Seeds of one sweep of the default path allowed beyond [`FAR_PX`]: none of its 120 runs
/// of seeds 1–60 was (the worst 5.94 px), nor with one track, whose worst came within 0.1 px
/// of it (14.94 px, scale free), so a rounding-level change may send one across
/// (docs/findings/image-path.md, "The own renderer's sweep with the outline").
const OUTLINE_FAR_MAX: usize = 1;

/// On the default path (the outline measurement, five tracks) the own renderer's sweep
/// reaches the target, with the scale free and fixed, and no seed loses the hand.
#[test]
fn own_renderer_sweep_with_the_outline_reaches_3px() {
    let outline = |c: &mut handfit::vision::pipeline::PipelineConfig| {
        c.observe = handfit::vision::pipeline::ObserveConfig::default();
        c.tracks = handfit::vision::pipeline::TracksConfig::default();
    };
    for fixed in [false, true] {
        let runs = sweep(SWEEP, fixed, |_| None, outline);
        let s = stats(&runs, FAR_PX);
        let label = if fixed { "scale fixed" } else { "scale free" };
        println!("outline, {label}: median worst {:.2} px, {} beyond {FAR_PX} px", s.median_px, s.beyond);
        assert!(s.median_px <= TARGET_MEDIAN_PX, "{label}: median worst {:.2} px > {TARGET_MEDIAN_PX}", s.median_px);
        assert!(s.beyond <= OUTLINE_FAR_MAX, "{label}: {} seeds beyond {FAR_PX} px: {runs:?}", s.beyond);
        assert_eq!(stats(&runs, LOST_PX).beyond, 0, "{label}: a seed lost the hand: {runs:?}");
    }
}
