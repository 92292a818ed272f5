//! `handfit bench` end to end: sequences found below a root, per-sequence and summary
//! figures, the mirror relabelling, `--jobs`, `--config`.

use std::path::Path;

use handfit::core::mirror::mirror_state;
use handfit::core::model::HandModel;
use serde_json::Value;

use super::run::{assert_failure, fixture, read_jsonl, run, stderr};

fn synth(out: &Path, seed: &str, frames: &str) {
    let o = run(&["synth", "--frames", frames, "--seed", seed, "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
}

pub(crate) fn bench_json(args: &[&str]) -> Value {
    let mut all = vec!["bench", "--json"];
    all.extend_from_slice(args);
    let o = run(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).expect("bench --json prints one JSON document")
}

/// Copies the first `count` frames of a fixture sequence and its truth.jsonl into `dst`.
fn copy_sequence(src: &str, dst: &Path, count: usize) {
    std::fs::create_dir_all(dst).unwrap();
    let src = Path::new(src);
    for i in 0..count {
        let name = format!("frame_{i:04}.png");
        std::fs::copy(src.join(&name), dst.join(&name)).unwrap();
    }
    std::fs::copy(src.join("truth.jsonl"), dst.join("truth.jsonl")).unwrap();
}

/// The figures of a report that do not depend on timing.
fn figures(rep: &Value) -> Vec<Value> {
    rep["sequences"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            let mut s = s.clone();
            let o = s.as_object_mut().unwrap();
            o.remove("fps");
            o.remove("seconds");
            s
        })
        .collect()
}

#[test]
fn bench_scores_every_sequence_below_a_root_and_summarises() {
    let dir = tempfile::tempdir().unwrap();
    synth(&dir.path().join("a"), "1", "8");
    synth(&dir.path().join("nested").join("b"), "2", "8");
    std::fs::create_dir_all(dir.path().join("empty")).unwrap();
    let root = dir.path().to_str().unwrap();
    let o = run(&["bench", root]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.lines().any(|l| l.starts_with("a ")), "{text}");
    assert!(text.lines().any(|l| l.starts_with("nested/b ")), "{text}");
    assert!(text.contains("median worst"), "summary table: {text}");

    let rep = bench_json(&[root]);
    let seqs = rep["sequences"].as_array().unwrap();
    assert_eq!(seqs.len(), 2, "the empty folder is not a sequence");
    for s in seqs {
        assert_eq!(s["frames"], 8);
        assert_eq!(s["model"], "two_finger");
        for k in
            ["final_worst_px", "final_mean_px", "coverage_2sigma", "std_first_px", "std_last_px", "std_ratio", "fps"]
        {
            assert!(s[k].as_f64().is_some_and(f64::is_finite), "{k}: {s}");
        }
        assert!(s["final_mean_px"].as_f64() <= s["final_worst_px"].as_f64());
        // One signed error per link (two fingers × three links): the worst is the largest
        // magnitude, the mean the mean magnitude.
        let signed: Vec<f64> = s["final_signed_px"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(signed.len(), 6, "{s}");
        let worst = signed.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let mean = signed.iter().map(|v| v.abs()).sum::<f64>() / 6.0;
        assert!((worst - s["final_worst_px"].as_f64().unwrap()).abs() < 1e-12, "{signed:?}");
        assert!((mean - s["final_mean_px"].as_f64().unwrap()).abs() < 1e-12, "{signed:?}");
        assert!(["identity", "mirrored"].contains(&s["labelling"].as_str().unwrap()));
        assert!(s["restarts"].is_u64() && s["no_hand"].is_u64());
    }
    let summary = rep["summary"].as_array().unwrap();
    assert_eq!(summary.len(), 1);
    let m = &summary[0];
    assert_eq!(m["sequences"], 2);
    let worst: Vec<f64> = seqs.iter().map(|s| s["final_worst_px"].as_f64().unwrap()).collect();
    assert!((m["mean_worst_px"].as_f64().unwrap() - (worst[0] + worst[1]) / 2.0).abs() < 1e-9);
    assert!((m["median_worst_px"].as_f64().unwrap() - (worst[0] + worst[1]) / 2.0).abs() < 1e-9);
    for k in ["within_3px", "beyond_10px"] {
        assert!(m[k].as_u64().unwrap() <= 2);
    }

    // Parallel sequences give the serial figures.
    let parallel = bench_json(&[root, "--jobs", "2"]);
    assert_eq!(figures(&rep), figures(&parallel));

    // Overlapping roots (the root again, a sequence below it with a trailing slash) count
    // each sequence once.
    let nested = format!("{}/", dir.path().join("nested").join("b").display());
    let overlapping = bench_json(&[root, &nested, root]);
    assert_eq!(overlapping["sequences"].as_array().unwrap().len(), 2);
    assert_eq!(overlapping["summary"][0]["sequences"], 2);
}

#[test]
fn bench_runs_the_foreign_two_finger_fixture_briefly() {
    let rep = bench_json(&[&fixture("foreign/two_00"), &fixture("foreign/two_01"), "--frames", "15"]);
    let seqs = rep["sequences"].as_array().unwrap();
    assert_eq!(seqs.len(), 2);
    for s in seqs {
        assert_eq!(s["frames"], 15);
        assert_eq!(s["model"], "two_finger", "auto model from the truth's names");
        assert!(s["final_worst_px"].as_f64().is_some_and(f64::is_finite));
    }
}

#[test]
fn bench_with_the_truth_mirrored_gives_the_same_worst_error() {
    let dir = tempfile::tempdir().unwrap();
    let (orig, mirr) = (dir.path().join("orig"), dir.path().join("mirrored"));
    copy_sequence(&fixture("foreign/two_02"), &orig, 10);
    copy_sequence(&fixture("foreign/two_02"), &mirr, 10);
    let model = HandModel::two_finger();
    let l = model.layout();
    let names = model.state_names();
    let mut lines = Vec::new();
    for mut rec in read_jsonl(&orig.join("truth.jsonl")) {
        let x: Vec<f64> = names.iter().map(|n| rec["truth"][n].as_f64().unwrap()).collect();
        let y = mirror_state(&model, &x).unwrap();
        let scale = rec["scale"].as_f64().unwrap();
        for (i, n) in names.iter().enumerate() {
            rec["truth"][n] = y[i].into();
            if l.shape().contains(&i) {
                rec["scale_free"][n] = (scale * y[i]).into();
            }
        }
        let tips = rec["projected"]["tips"].as_array_mut().unwrap();
        tips.swap(0, 1);
        lines.push(rec.to_string());
    }
    std::fs::write(mirr.join("truth.jsonl"), lines.join("\n") + "\n").unwrap();
    for rule in ["lengths", "observations"] {
        let a = bench_json(&[orig.to_str().unwrap(), "--labelling", rule]);
        let b = bench_json(&[mirr.to_str().unwrap(), "--labelling", rule]);
        assert_eq!(a["labelling_rule"], rule);
        let (a, b) = (&a["sequences"][0], &b["sequences"][0]);
        for k in ["final_worst_px", "final_mean_px", "coverage_2sigma"] {
            assert!((a[k].as_f64().unwrap() - b[k].as_f64().unwrap()).abs() < 1e-6, "{rule} {k}: {a} vs {b}");
        }
        // Where both labellings fit equally (a tie the rule breaks toward "identity" for both
        // files) there is nothing to tell apart; otherwise the choice flips with the truth.
        let tie =
            (a["final_worst_px"].as_f64().unwrap() - a["other_labelling_worst_px"].as_f64().unwrap()).abs() < 1e-9;
        if !tie {
            assert_ne!(a["labelling"], b["labelling"], "{rule}: the mirrored truth is matched the other way round");
        }
        let tips = |s: &Value| s["attribution"][1]["median_error"].as_f64();
        assert_eq!(tips(a).is_some(), tips(b).is_some());
        if let (Some(x), Some(y)) = (tips(a), tips(b)) {
            assert!((x - y).abs() < 1e-6, "{rule}: the attribution follows the labelling ({x} vs {y})");
        }
    }
}

#[test]
fn track_config_file_round_trips_and_rejects_unknown_keys() {
    let dir = tempfile::tempdir().unwrap();
    let printed = run(&["track", "--print-config"]);
    assert!(printed.status.success(), "{}", stderr(&printed));
    let cfg = dir.path().join("default.toml");
    std::fs::write(&cfg, &printed.stdout).unwrap();
    let seq = fixture("two_finger");
    let (plain, with_cfg) = (dir.path().join("plain.jsonl"), dir.path().join("cfg.jsonl"));
    let o = run(&["track", &seq, "--out", plain.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&["track", &seq, "--config", cfg.to_str().unwrap(), "--out", with_cfg.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let means = |p: &Path| read_jsonl(p).iter().map(|r| r["mean"].clone()).collect::<Vec<_>>();
    assert_eq!(means(&plain), means(&with_cfg), "the printed defaults are the defaults");

    // A partial file changes what it names, and a flag given overrides the file.
    let partial = dir.path().join("partial.toml");
    std::fs::write(&partial, "[tracker]\nmax_hypotheses = 1\n[tracks]\ncount = 1\n").unwrap();
    let (one, flag) = (dir.path().join("one.jsonl"), dir.path().join("flag.jsonl"));
    let o = run(&["track", &seq, "--config", partial.to_str().unwrap(), "--out", one.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(read_jsonl(&one).iter().all(|r| r["hypotheses"].as_array().unwrap().len() == 1));
    let o = run(&[
        "track",
        &seq,
        "--config",
        partial.to_str().unwrap(),
        "--max-hypotheses",
        "4",
        "--tracks",
        "5",
        "--out",
        flag.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(means(&plain), means(&flag));

    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[tracker]\nmax_hypothesis = 1\n").unwrap();
    assert_failure(&run(&["track", &seq, "--config", bad.to_str().unwrap()]), &["bad.toml", "max_hypothesis"]);
    assert_failure(&run(&["bench", &fixture("foreign/two_00"), "--config", bad.to_str().unwrap()]), &["bad.toml"]);
}

#[test]
fn bench_attribution_finds_the_project_renderer_tips_where_the_truth_projects_them() {
    // Sequences of `handfit synth` (the project's own renderer: the bundled one, seed 1, and
    // seeds 2-5 made as it was), on the record path: the attribution scores the record's
    // entries, which the outline does not make. The record path alone loses the hand on some
    // of these (restarts), and where it does its tips are far off; so the figures are taken
    // per sequence and their median asserted, not one sequence's (one sequence's figures flip
    // with a rounding-level change of the update). The labelling is the one the observed
    // tips follow (`--labelling observations`): the two fingers' lengths are alike, so the
    // final lengths' labelling is arbitrary for the entries.
    let dir = tempfile::tempdir().unwrap();
    copy_sequence(&fixture("two_finger"), &dir.path().join("seed_1"), 40);
    for seed in ["2", "3", "4", "5"] {
        let out = dir.path().join(format!("seed_{seed}"));
        let o = run(&[
            "synth",
            "--model",
            "two-finger",
            "--frames",
            "40",
            "--seed",
            seed,
            "--noise",
            "0.001",
            "--blobs",
            "4",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let rep = bench_json(&[
        dir.path().to_str().unwrap(),
        "--no-outline",
        "--tracks",
        "1",
        "--labelling",
        "observations",
        "--jobs",
        "2",
    ]);
    let pooled = &rep["attribution"][0];
    assert_eq!(pooled["model"], "two_finger");
    assert_eq!(pooled["sequences"], 5);
    let kinds = pooled["kinds"].as_array().unwrap();
    let names: Vec<&str> = kinds.iter().map(|k| k["kind"].as_str().unwrap()).collect();
    assert_eq!(names, ["wrist", "tips", "joints", "axis_alpha", "axis_rho", "palm_alpha", "palm_rho"]);
    assert!(kinds[0]["nearer_other_finger"].is_null(), "the wrist belongs to no finger");
    let sequences = rep["sequences"].as_array().unwrap();
    assert_eq!(sequences.len(), 5);
    let tips: Vec<&Value> = sequences
        .iter()
        .map(|s| {
            let per_seq = s["attribution"].as_array().unwrap();
            assert_eq!(per_seq.len(), 7);
            &per_seq[1]
        })
        .collect();
    // The median over the sequences that have the figure (a finger-frame fraction is null
    // where no tip was present).
    let figure = |key: &str| {
        let v: Vec<f64> = tips.iter().filter_map(|t| t[key].as_f64()).filter(|x| x.is_finite()).collect();
        handfit::core::stats::median(&v)
    };
    // The motions bend the fingers, so a tip shows on 0.2-0.6 of the finger-frames
    // (measured); a path that never assembles a tip gives 0.
    let present = figure("present_fraction").unwrap();
    assert!(present > 0.15, "tips present on {present} of the finger-frames (median over sequences)");
    // Where the track holds, the tips lie within a fifth of a pixel to half a pixel of the
    // truth's projection (measured); a tip assigned to the other finger is tens of px off.
    let median = figure("median_error").unwrap();
    assert!(median < 1.0, "tips' median error {median} px on the project's own renderer (median over sequences)");
    let nearer = figure("nearer_other_finger").unwrap_or(0.0);
    assert!(nearer < 0.5, "tips nearer the other finger's truth: {nearer} (median over sequences)");
}

#[test]
fn bench_reports_early_accuracy_and_uses_an_init_prior() {
    let seqs = [fixture("foreign/two_00"), fixture("foreign/two_01")];
    let rep = bench_json(&[&seqs[0], &seqs[1], "--frames", "3"]);
    let sequences = rep["sequences"].as_array().unwrap();
    let mut accurate = (0, 0);
    for s in sequences {
        let early: Vec<f64> = s["early_joint_px"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(early.len(), 3, "one distance per tracked frame: {s}");
        // The first frame whose every joint is within 10 px, if any.
        let first = early.iter().position(|&w| w <= 10.0);
        assert_eq!(s["accurate_frame"].as_u64().map(|k| k as usize), first, "{s}");
        accurate.0 += usize::from(first == Some(0));
        accurate.1 += usize::from(first.is_some());
    }
    let m = &rep["summary"][0];
    assert_eq!(
        (m["accurate_at_frame_0"].as_u64(), m["accurate_by_frame_5"].as_u64()),
        (Some(accurate.0 as u64), Some(accurate.1 as u64))
    );

    // A prior in the image's corner is frame 0's belief: frame 0's joints are far off.
    let dir = tempfile::tempdir().unwrap();
    let init = dir.path().join("init.json");
    std::fs::write(&init, r#"{"mean": {"tx": 20.0, "ty": 20.0}}"#).unwrap();
    let with = bench_json(&[&seqs[0], "--frames", "1", "--init", init.to_str().unwrap()]);
    let far = with["sequences"][0]["early_joint_px"][0].as_f64().unwrap();
    let searched = sequences[0]["early_joint_px"][0].as_f64().unwrap();
    assert!(far > searched + 50.0, "frame 0 from the --init prior {far:.1} px, from the search {searched:.1} px");
    assert_failure(
        &run(&["bench", &seqs[0], "--init", dir.path().join("missing.json").to_str().unwrap()]),
        &["missing.json"],
    );
}

/// `--start-from-truth`: `all` starts at the truth (frame 0's joints within a few px, the
/// shape's first std about 1 % of a length); `pose` keeps the prior's shape (a wider first
/// band); neither goes with `--init`.
#[test]
fn bench_starts_from_the_truth_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("s");
    synth(&seq, "3", "4");
    let seq = seq.to_str().unwrap();
    // The two fingers' true lengths are close, so the length rule may score against the
    // mirrored truth; the observations rule follows the fingertips.
    let all = bench_json(&[seq, "--start-from-truth", "all", "--labelling", "observations"]);
    let pose = bench_json(&[seq, "--start-from-truth", "pose", "--labelling", "observations"]);
    let (a, p) = (&all["sequences"][0], &pose["sequences"][0]);
    let joint0 = |s: &Value| s["early_joint_px"][0].as_f64().unwrap();
    assert!(joint0(a) < 3.0, "frame 0 from the true pose and shape: {:.2} px", joint0(a));
    assert_eq!(a["accurate_frame"], 0);
    let std0 = |s: &Value| s["std_first_px"].as_f64().unwrap();
    assert!(std0(a) < 1.0, "the true shape's band: {:.2} px", std0(a));
    assert!(std0(p) > 2.0 * std0(a), "the prior's shape band {:.2} px against the truth's {:.2}", std0(p), std0(a));
    let init = dir.path().join("init.json");
    std::fs::write(&init, r#"{"mean": {"tx": 20.0}}"#).unwrap();
    let both = run(&["bench", seq, "--start-from-truth", "pose", "--init", init.to_str().unwrap()]);
    assert_eq!(both.status.code(), Some(2), "{}", stderr(&both));
}

/// `--starts`: one run per start frame, the later ones named `NAME@N` with the frames from
/// there on; the run from frame 0 is the plain run; a start past the end is an error.
#[test]
fn bench_runs_each_sequence_from_each_start() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("s");
    synth(&seq, "4", "8");
    let seq = seq.to_str().unwrap();
    let plain = bench_json(&[seq]);
    let rep = bench_json(&[seq, "--starts", "0,5"]);
    let runs = rep["sequences"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!((runs[0]["name"].as_str(), runs[1]["name"].as_str()), (Some("s"), Some("s@5")));
    assert_eq!((runs[0]["frames"].as_u64(), runs[1]["frames"].as_u64()), (Some(8), Some(3)));
    assert_eq!(figures(&plain)[0], figures(&rep)[0], "the run from frame 0 is the plain run");
    assert_eq!(rep["summary"][0]["sequences"], 2);
    let past = run(&["bench", seq, "--starts", "8"]);
    assert!(!past.status.success());
    assert!(stderr(&past).contains("start frame 8 but the sequence has 8 frames"), "{}", stderr(&past));
}
