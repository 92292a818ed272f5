//! The foreign silhouettes (`fixtures/foreign`: 10 two-finger and 4 five-finger sequences
//! of 60 frames drawn by a renderer that is not the project's), scored by `handfit bench`
//! once (`--jobs 2 --json`) and shared by every test here.
//!
//! Regression guards, per model: the figures of the bench summary at today's level with a
//! margin wider than what a rounding-level change of the update moves them by, so an
//! improvement passes and a regression fails. The image path's targets, which the set does
//! not meet today, are measured results in docs/findings/image-path.md ("The targets,
//! measured"), not tests.
//!
//! How far the figures move with a rounding-level change: `handfit bench fixtures/foreign
//! --jobs 2 --json --config C.toml` with C one process-noise value changed by a relative
//! 1e-13 (docs/findings/image-path.md, "Tests over many sequences").

use std::sync::OnceLock;

use serde_json::Value;

use super::run::{fixture, run, stderr};

/// The bench report of the whole set.
fn report() -> &'static Value {
    static REPORT: OnceLock<Value> = OnceLock::new();
    REPORT.get_or_init(|| {
        let o = run(&["bench", &fixture("foreign"), "--jobs", "2", "--json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice(&o.stdout).expect("bench --json prints one JSON document")
    })
}

/// The summary figures of `model` (`two_finger` or `five_finger`).
fn summary(model: &str) -> &'static Value {
    let m = report()["summary"].as_array().expect("summary").iter().find(|m| m["model"] == model);
    m.unwrap_or_else(|| panic!("no summary of {model}: {}", report()["summary"]))
}

fn figure(model: &str, key: &str) -> f64 {
    summary(model)[key].as_f64().unwrap_or_else(|| panic!("{model}: {key} missing: {}", summary(model)))
}

fn count(model: &str, key: &str) -> u64 {
    summary(model)[key].as_u64().unwrap_or_else(|| panic!("{model}: {key} missing: {}", summary(model)))
}

/// Median over the sequences of `model` of frame 0's largest distance between a projected
/// joint of the estimate and of the truth (px): how well the first-frame search places
/// the hand.
fn frame0_joint_median(model: &str) -> f64 {
    let v: Vec<f64> = report()["sequences"]
        .as_array()
        .expect("sequences")
        .iter()
        .filter(|s| s["model"] == model)
        .map(|s| s["early_joint_px"][0].as_f64().unwrap_or(f64::INFINITY))
        .collect();
    assert!(!v.is_empty(), "no {model} sequence");
    super::run::median(&v)
}

/// Today's level with margin, per model: what a regression must not cross.
struct Guard {
    model: &'static str,
    /// Bound on the median final worst |s·r − truth| over the link lengths (px).
    median_worst_px: f64,
    /// Bound on the sequences beyond 10 px (`None`: no bound that rounding-level changes
    /// leave short of the sequence count).
    beyond_10px: Option<u64>,
    /// Floor of the pooled ±2σ coverage of s·r over frames 10+.
    coverage: f64,
    /// Bound on the mean restarts per sequence.
    restarts: f64,
    /// Bound on the mean final/first s·r std ratio.
    std_ratio: f64,
    /// Bound on the median frame-0 largest joint distance (px).
    frame0_joint_px: f64,
}

fn check(g: &Guard) {
    let m = g.model;
    println!("{m}: {}", summary(m));
    let mut failures = Vec::new();
    let (median, beyond) = (figure(m, "median_worst_px"), count(m, "beyond_10px"));
    let (coverage, restarts, ratio) =
        (figure(m, "coverage_2sigma"), figure(m, "mean_restarts"), figure(m, "mean_std_ratio"));
    let frame0 = frame0_joint_median(m);
    if !(median <= g.median_worst_px) {
        failures.push(format!("median worst {median:.2} px > {}", g.median_worst_px));
    }
    if let Some(b) = g.beyond_10px.filter(|&b| beyond > b) {
        failures.push(format!("{beyond} sequences beyond 10 px > {b}"));
    }
    if !(coverage >= g.coverage) {
        failures.push(format!("coverage {coverage:.3} < {}", g.coverage));
    }
    if !(restarts <= g.restarts) {
        failures.push(format!("{restarts:.2} restarts per sequence > {}", g.restarts));
    }
    if !(ratio <= g.std_ratio) {
        failures.push(format!("std ratio {ratio:.2} > {}", g.std_ratio));
    }
    if !(frame0 <= g.frame0_joint_px) {
        failures.push(format!("median frame-0 joint distance {frame0:.1} px > {}", g.frame0_joint_px));
    }
    assert!(failures.is_empty(), "{m} regressed on the foreign set: {failures:?}");
}

/// Guards of the two-finger sequences on the default path (the outline measurement, five
/// tracks, their median). Measured (`handfit bench fixtures/foreign --jobs 2 --json`, and the
/// same runs with the angle process noise × (1 + 1e-13), the start-0 runs of
/// docs/findings/image-path.md's seventh round): median worst 4.42 / 4.32 px, 1 / 2 of 10
/// beyond 10 px, coverage 0.839 / 0.804, 0.10 / 0.20 restarts per sequence, std ratio 1.01 /
/// 1.19, median frame-0 joint distance 22.4 px. Each bound lies beyond by more than the
/// record path's rounding spread at its level (6.8–13.0 px, 3–7, 0.44–0.60 over nine
/// changes): the record alone (`PipelineConfig::record_only`) measured 6.77 px, 4 beyond
/// 10 px, coverage 0.515, 3.80 restarts and std ratio 1.04, and fails the restart and
/// coverage bounds.
#[test]
fn foreign_two_finger_does_not_regress() {
    check(&Guard {
        model: "two_finger",
        median_worst_px: 8.0,
        beyond_10px: Some(5),
        coverage: 0.6,
        restarts: 1.5,
        std_ratio: 2.0,
        frame0_joint_px: 45.0,
    });
}

/// Guards of the five-finger sequences, as [`foreign_two_finger_does_not_regress`].
/// Measured: median worst 6.32 / 6.96 px, 1 / 1 of 4 beyond 10 px (no bound: 0–3 of 4 under
/// rounding on the record path), coverage 0.927 / 0.944, 1.00 / 0.25 restarts per sequence,
/// std ratio 1.25 / 1.53, median frame-0 joint distance 41.1 px; the record alone 7.17 px,
/// coverage 0.762, 3.25 restarts, std ratio 1.40, 44.0 px.
#[test]
fn foreign_five_finger_does_not_regress() {
    check(&Guard {
        model: "five_finger",
        median_worst_px: 14.0,
        beyond_10px: None,
        coverage: 0.7,
        restarts: 2.5,
        std_ratio: 2.5,
        frame0_joint_px: 60.0,
    });
}

/// The pooled median of `|error| / claimed std` of an entry kind against the truth's
/// projection, per model, from a `--labelling observations` bench report.
fn normalised(rep: &Value, model: &str, kind: &str) -> f64 {
    let m = rep["attribution"].as_array().expect("attribution").iter().find(|m| m["model"] == model).expect("model");
    let k = m["kinds"].as_array().expect("kinds").iter().find(|k| k["kind"] == kind).expect("kind");
    k["median_normalised"].as_f64().unwrap_or_else(|| panic!("{model} {kind}: no entries: {k}"))
}

/// On the foreign silhouettes the palm lines err about twice what the record claims (the
/// project's box palm against a rounded one); the noise adaptation learns that from the
/// innovations and scales the claimed stds, so the records come out calibrated where the
/// assembled ones are not. On the record path (one track, no outline), where the record is
/// all the filter sees.
#[test]
fn the_noise_adaptation_calibrates_the_palm_lines_of_foreign_silhouettes() {
    let dir = tempfile::tempdir().unwrap();
    let (record, config) = (dir.path().join("record.toml"), dir.path().join("adapt.toml"));
    let record_path = "[observe]\noutline = false\n[tracks]\ncount = 1\n";
    std::fs::write(&record, record_path).unwrap();
    std::fs::write(&config, format!("{record_path}[observe.noise_adaptation]\n")).unwrap();
    let bench = |extra: &[&str]| {
        let mut args = vec!["bench", "--json", "--jobs", "2", "--labelling", "observations"];
        let root = fixture("foreign");
        args.push(&root);
        args.extend_from_slice(extra);
        let o = run(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice::<Value>(&o.stdout).expect("bench --json prints one JSON document")
    };
    let plain = bench(&["--config", record.to_str().unwrap()]);
    let adapted = bench(&["--config", config.to_str().unwrap()]);
    for model in ["two_finger", "five_finger"] {
        for kind in ["palm_alpha", "palm_rho"] {
            let (before, after) = (normalised(&plain, model, kind), normalised(&adapted, model, kind));
            // A calibrated Gaussian entry has a median |z| of 0.67.
            assert!(before > 1.5, "{model} {kind}: the assembled record is calibrated already ({before:.2})");
            assert!(after < 0.65 * before, "{model} {kind}: median |e|/σ {before:.2} → {after:.2}");
        }
    }
}

/// The `handfit bench --json` report of `args` (roots and flags) with the settings `toml`.
fn bench_with_config(toml: &str, args: &[&str]) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("config.toml");
    std::fs::write(&config, toml).unwrap();
    let config = config.to_string_lossy().into_owned();
    let mut all = vec!["bench"];
    all.extend_from_slice(args);
    all.extend(["--json", "--config", &config]);
    let o = run(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).expect("bench --json prints one JSON document")
}

/// Two-finger sequences of the set whose track, with the outline and five tracks started
/// from the search's best guesses, has every projected joint within 10 px of the truth by
/// frame 5 (each frame up to the mirror relabelling), at least: 7 of 10 under the defaults
/// and with the angle process noise × (1 ± 1e-13); one track gives 2. The target is 12 of
/// the 14 sequences of both models; the five-finger ones reach it on none today
/// (docs/findings/image-path.md, "The targets, measured").
const FIRST_FRAMES_TWO_FINGER_MIN: u64 = 5;

/// The s·r coverage target: the share of ±2σ bands over frames 10+ that hold the truth, per
/// model. The tracks' mixture report reaches 0.86–0.88 on the two-finger sequences from
/// frame 0 and 0.97–0.98 on the five-finger ones, under the defaults and rounding-level
/// changes (the best-fitting track alone: 0.26 and 0.31).
const COVERAGE_MIN: f64 = 0.85;

/// Floor of the s·r coverage of the tracks' median report (the default path), per model: measured 0.80–0.84 on the two-finger sequences from frame 0 and
/// 0.93–0.94 on the five-finger ones, under the defaults and the angle process noise ×
/// (1 + 1e-13); the floor lies below by about the rounding spread, and far above the
/// best-fitting track's 0.26–0.31.
const MEDIAN_COVERAGE_MIN: f64 = 0.7;

/// The per-model summaries of a bench report: (model, accurate by frame 5, sequences,
/// coverage).
fn tracks_summary(rep: &Value) -> Vec<(String, u64, u64, f64)> {
    rep["summary"]
        .as_array()
        .expect("summary")
        .iter()
        .map(|m| {
            let n = |k: &str| m[k].as_u64().unwrap_or_else(|| panic!("{k} missing: {m}"));
            let coverage = m["coverage_2sigma"].as_f64().expect("coverage");
            (m["model"].as_str().unwrap_or("?").to_string(), n("accurate_by_frame_5"), n("sequences"), coverage)
        })
        .collect()
}

/// The first frames, counted: how many sequences the first-frame search and the first five
/// frames place within 10 px, with several tracks; and the bands of the tracks' median (the
/// default report) and mixture. The report changes the lengths' answer, not the pose, so
/// the first frames are the best-fitting track's with either.
#[test]
fn several_tracks_find_the_hand_early_and_their_median_and_mixture_cover_the_lengths() {
    // The default path: the outline, five tracks, their median (the guards' shared report).
    let median = tracks_summary(report());
    println!("median report (model, accurate by frame 5, sequences, coverage): {median:?}; target 12 of 14");
    let two = median.iter().find(|c| c.0 == "two_finger").expect("two-finger summary");
    assert!(two.1 >= FIRST_FRAMES_TWO_FINGER_MIN, "two-finger accurate by frame 5: {} of {}", two.1, two.2);
    for (model, _, _, coverage) in &median {
        assert!(*coverage >= MEDIAN_COVERAGE_MIN, "{model}: the median's bands cover {coverage:.3}");
    }
    let mixture = tracks_summary(&bench_with_config(
        "[observe.outline]\n[tracks]\ncount = 5\nreport = \"mixture\"\n",
        &[&fixture("foreign"), "--jobs", "2"],
    ));
    println!("mixture report: {mixture:?} (coverage target {COVERAGE_MIN})");
    for (model, _, _, coverage) in &mixture {
        assert!(*coverage >= COVERAGE_MIN, "{model}: the mixture's bands cover {coverage:.3}");
    }
}

/// The first frames of the `count` runs of bench report `rep`: how many have every projected
/// joint within 10 px of the truth by frame 5, and the median frame-0 largest joint
/// distance (px; a run without a frame-0 figure counts as infinitely far).
fn first_frames(rep: &Value, count: usize) -> (usize, f64) {
    let runs = rep["sequences"].as_array().expect("sequences");
    assert_eq!(runs.len(), count, "runs of the bench");
    let frame0: Vec<f64> = runs.iter().map(|s| s["early_joint_px"][0].as_f64().unwrap_or(f64::INFINITY)).collect();
    let accurate = runs.iter().filter(|s| s["accurate_frame"].as_u64().is_some_and(|f| f <= 5)).count();
    (accurate, super::run::median(&frame0))
}

/// Bound on the median frame-0 largest joint distance of the five-finger runs with the
/// outline-scored finger grid (px): measured 45.3 px, the same with the angle process noise
/// × (1 + 1e-13) (frame 0 is searched before the process noise acts); the bound lies a third
/// above, as the default's guard (65 against 44 px) does.
const FIVE_FINGER_OUTLINE_GRID_FRAME0_PX: f64 = 60.0;

/// The five-finger first frames with the finger grid scored by the outline fit
/// (`[init] grid_score = "outline"`), counted over 24 runs: the four sequences from frames
/// 0, 10, …, 50, six frames each, with the outline and five tracks. The outline score is no
/// gain over the overlap here (docs/findings/image-path.md, "First frames: five fingers"):
/// accurate by frame 5 on 1 of 24 (0 with the angle process noise × (1 + 1e-13)) against 0
/// of 24 with the overlap; median frame-0 largest joint distance 45.3 px against 33.8 px.
/// So this counts and guards the switch (the median stays below
/// [`FIVE_FINGER_OUTLINE_GRID_FRAME0_PX`]) rather than asserting a gain the data do not
/// show.
#[test]
fn the_outline_scored_finger_grid_is_counted_on_five_finger_first_frames() {
    let roots = ["five_00", "five_01", "five_02", "five_03"].map(|s| fixture(&format!("foreign/{s}")));
    let mut args: Vec<&str> = roots.iter().map(String::as_str).collect();
    args.extend(["--frames", "6", "--starts", "0,10,20,30,40,50", "--jobs", "2"]);
    let rep = bench_with_config("[observe.outline]\n[tracks]\ncount = 5\n[init]\ngrid_score = \"outline\"\n", &args);
    let (accurate, median) = first_frames(&rep, 24);
    println!("five-finger, outline-scored grid: accurate by frame 5 on {accurate} of 24, median frame-0 joint {median:.1} px");
    assert!(
        median <= FIVE_FINGER_OUTLINE_GRID_FRAME0_PX,
        "median frame-0 joint distance {median:.1} px > {FIVE_FINGER_OUTLINE_GRID_FRAME0_PX}"
    );
}

/// The ten two-finger sequences from frames 0, 20 and 40 (30 six-frame runs) with the outline,
/// five tracks and the `[init]` line `init`: how many are accurate by frame 5 and the median
/// frame-0 largest joint distance (px), printed under `label`.
fn two_finger_first_frames_with(init: &str, label: &str) -> (usize, f64) {
    let roots: Vec<String> = (0..10).map(|k| fixture(&format!("foreign/two_{k:02}"))).collect();
    let mut args: Vec<&str> = roots.iter().map(String::as_str).collect();
    args.extend(["--frames", "6", "--starts", "0,20,40", "--jobs", "2"]);
    let rep = bench_with_config(&format!("[observe.outline]\n[tracks]\ncount = 5\n[init]\n{init}\n"), &args);
    let (accurate, median) = first_frames(&rep, 30);
    println!("two-finger, {label}: accurate by frame 5 on {accurate} of 30, median frame-0 joint {median:.1} px");
    (accurate, median)
}

/// Two-finger runs of the palm search's count below that every projected joint is within
/// 10 px of the truth by frame 5, at least: measured 21 of 30 with the switch (20 of 30
/// without, the same with the angle process noise × (1 + 1e-13)); the bound lies 30 % below,
/// as [`FIRST_FRAMES_TWO_FINGER_MIN`] (5) does below its 7 of 10.
const PALM_SEARCH_TWO_FINGER_ACCURATE_MIN: usize = 15;

/// Bound on the median frame-0 largest joint distance of the palm search's two-finger runs
/// (px): measured 14.7 px (15.4 px without the switch); the bound lies a third above, as
/// [`FIVE_FINGER_OUTLINE_GRID_FRAME0_PX`] does.
const PALM_SEARCH_TWO_FINGER_FRAME0_PX: f64 = 20.0;

/// The two-finger first frames with the palm search (`[init] palm_search = true`), counted
/// over 30 runs: the ten sequences from frames 0, 20 and 40, six frames each, with the
/// outline and five tracks. The palm search is no gain over the guesses it starts from
/// (docs/findings/image-path.md, "First frames: the palm"): over the 60 runs from frames 0,
/// 10, …, 50 accurate at frame 0 on 23 against 22 and by frame 5 on 44 against 42, the
/// median frame-0 joint distance 13.2 px against 11.7 px; on the 24 five-finger runs 1
/// against 0 by frame 5. So this counts and guards the switch rather than asserting a gain
/// the data do not show.
#[test]
fn the_palm_search_is_counted_on_two_finger_first_frames() {
    let (accurate, median) = two_finger_first_frames_with("palm_search = true", "palm search");
    assert!(
        accurate >= PALM_SEARCH_TWO_FINGER_ACCURATE_MIN,
        "accurate by frame 5 on {accurate} of 30 < {PALM_SEARCH_TWO_FINGER_ACCURATE_MIN}"
    );
    assert!(
        median <= PALM_SEARCH_TWO_FINGER_FRAME0_PX,
        "median frame-0 joint distance {median:.1} px > {PALM_SEARCH_TWO_FINGER_FRAME0_PX}"
    );
}

/// Two-finger runs of the shape-from-silhouette prior's count below that every projected
/// joint is within 10 px of the truth by frame 5, at least: measured 16 of 30 with the switch
/// (20 of 30 without); the bound lies 30 % below, as [`PALM_SEARCH_TWO_FINGER_ACCURATE_MIN`]
/// does.
const SILHOUETTE_SHAPE_TWO_FINGER_ACCURATE_MIN: usize = 11;

/// Bound on the median frame-0 largest joint distance of the shape-from-silhouette prior's
/// two-finger runs (px): measured 16.3 px (15.4 px without the switch); the bound lies a
/// third above, as [`PALM_SEARCH_TWO_FINGER_FRAME0_PX`] does.
const SILHOUETTE_SHAPE_TWO_FINGER_FRAME0_PX: f64 = 22.0;

/// The two-finger first frames with the shape prior cut by the silhouette's sizes (`[init]
/// shape_from_silhouette = true`), counted over 30 runs: the ten sequences from frames 0, 20
/// and 40, six frames each, with the outline and five tracks. The cut is no gain
/// (docs/findings/image-path.md, "First frames: the shape measured from the silhouette"): its
/// bounds hold the truth on every foreign first frame but are one-sided, and the one that
/// binds (the palm's length from above) pulls `palm_h` further from the truth, which lies
/// above the range centre. So this counts and guards the switch rather than asserting a gain
/// the data do not show.
#[test]
fn the_silhouette_shape_prior_is_counted_on_two_finger_first_frames() {
    let (accurate, median) = two_finger_first_frames_with("shape_from_silhouette = true", "silhouette shape");
    assert!(
        accurate >= SILHOUETTE_SHAPE_TWO_FINGER_ACCURATE_MIN,
        "accurate by frame 5 on {accurate} of 30 < {SILHOUETTE_SHAPE_TWO_FINGER_ACCURATE_MIN}"
    );
    assert!(
        median <= SILHOUETTE_SHAPE_TWO_FINGER_FRAME0_PX,
        "median frame-0 joint distance {median:.1} px > {SILHOUETTE_SHAPE_TWO_FINGER_FRAME0_PX}"
    );
}
