//! The `handfit` binary end to end: help, usage errors, synth → track → eval →
//! plot on the committed fixtures, and every bad input with its exit status and message.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

pub(crate) fn handfit() -> Command {
    Command::new(env!("CARGO_BIN_EXE_handfit"))
}

pub(crate) fn run(args: &[&str]) -> Output {
    handfit().args(args).output().expect("the handfit binary runs")
}

/// The repository's root (this crate is crates/handfit-cli).
pub(crate) fn root() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    root.canonicalize().unwrap_or(root)
}

pub(crate) fn fixture(rel: &str) -> String {
    root().join("fixtures").join(rel).display().to_string()
}

pub(crate) fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit status 1 and a one-line `error: …` message containing every `needle`.
pub(crate) fn assert_failure(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "expected exit 1, stderr: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected: {err:?}");
    assert!(lines[0].starts_with("error: "), "{err}");
    for n in needles {
        assert!(err.contains(n), "message {err:?} should contain {n:?}");
    }
}

pub(crate) fn read_jsonl(path: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines().filter(|l| !l.trim().is_empty()).map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// The median of `v` (the mean of the middle two for an even count; NaN if empty).
pub(crate) fn median(v: &[f64]) -> f64 {
    handfit::core::stats::median(v).unwrap_or(f64::NAN)
}

/// The PNG frames of a fixture, in file name order.
pub(crate) fn fixture_frames(fixture_dir: &str) -> Vec<PathBuf> {
    let mut frames: Vec<PathBuf> = std::fs::read_dir(fixture(fixture_dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    frames.sort();
    frames
}

/// Copies the first `count` PNG frames of a fixture into `dir` (created).
pub(crate) fn copy_frames_into(dir: &Path, fixture_dir: &str, count: usize) {
    std::fs::create_dir_all(dir).unwrap();
    for p in fixture_frames(fixture_dir).iter().take(count) {
        std::fs::copy(p, dir.join(p.file_name().unwrap())).unwrap();
    }
}

/// Copies the PNG frames of a fixture into a fresh folder (to add bad files to).
fn copy_frames(fixture_dir: &str, count: usize) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    copy_frames_into(dir.path(), fixture_dir, count);
    dir
}

fn two_finger_names() -> Vec<String> {
    handfit::core::model::HandModel::two_finger().state_names()
}

#[test]
fn help_explains_every_subcommand() {
    let top = run(&["--help"]);
    assert!(top.status.success());
    let text = String::from_utf8_lossy(&top.stdout);
    for sub in ["track", "batch", "synth", "eval", "plot", "bench"] {
        assert!(text.contains(sub), "top-level help lists {sub}");
        let o = run(&[sub, "--help"]);
        assert!(o.status.success(), "{sub} --help");
        let t = String::from_utf8_lossy(&o.stdout);
        assert!(t.contains("Example"), "{sub} --help shows an example:\n{t}");
        assert!(t.contains(&format!("handfit {sub}")), "{sub} --help example runs {sub}");
    }
}

#[test]
fn usage_errors_exit_2() {
    for args in
        [&["track"][..], &["eval", "a.jsonl"], &["plot", "t.jsonl"], &["track", "x", "--bogus"], &["frobnicate"]]
    {
        let o = run(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    }
    let o = run(&["synth", "--out", "x", "--size", "12by4"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn synth_writes_frames_truth_and_readme() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("seq");
    let o = run(&[
        "synth",
        "--model",
        "five-finger",
        "--frames",
        "3",
        "--size",
        "160x120",
        "--seed",
        "5",
        "--blobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["frame_0000.png", "frame_0001.png", "frame_0002.png", "truth.jsonl", "README.md"] {
        assert!(out.join(f).is_file(), "{f} written");
    }
    let truth = read_jsonl(&out.join("truth.jsonl"));
    assert_eq!(truth.len(), 3);
    let names = handfit::core::model::HandModel::five_finger().state_names();
    for (i, rec) in truth.iter().enumerate() {
        assert_eq!(rec["frame"], i);
        for n in &names {
            assert!(rec["truth"][n].is_f64(), "truth.{n}");
        }
        assert!(rec["scale"].as_f64().unwrap() > 0.0);
        assert_eq!(rec["projected"]["tips"].as_array().unwrap().len(), 5);
        let sf = rec["scale_free"]["r_4_3"].as_f64().unwrap();
        let r = rec["truth"]["r_4_3"].as_f64().unwrap();
        assert!((sf - rec["scale"].as_f64().unwrap() * r).abs() < 1e-9);
    }
    let readme = std::fs::read_to_string(out.join("README.md")).unwrap();
    assert!(readme.contains("handfit synth --model five-finger --frames 3"), "{readme}");
    // Only finished files are left: no temporaries.
    assert!(std::fs::read_dir(&out).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().ends_with(".partial")));
}

#[test]
fn synth_reports_an_unwritable_folder() {
    let dir = tempfile::tempdir().unwrap();
    let blocker = dir.path().join("a_file");
    std::fs::write(&blocker, b"x").unwrap();
    let out = blocker.join("seq");
    let o = run(&["synth", "--frames", "2", "--out", out.to_str().unwrap()]);
    assert_failure(&o, &[out.to_str().unwrap()]);
}

/// A schema-1 "track" whose mean is the truth of each frame (std 1, scale-free std 0.5).
fn truth_as_track(truth_path: &Path) -> Vec<Value> {
    read_jsonl(truth_path)
        .into_iter()
        .map(|t| {
            let mean = t["truth"].clone();
            let std: serde_json::Map<String, Value> =
                mean.as_object().unwrap().keys().map(|k| (k.clone(), Value::from(1.0))).collect();
            let sf: serde_json::Map<String, Value> = t["scale_free"]
                .as_object()
                .unwrap()
                .iter()
                .map(|(k, v)| (k.clone(), serde_json::json!([v.as_f64().unwrap(), 0.5])))
                .collect();
            serde_json::json!({
                "frame": t["frame"], "file": t["file"], "mean": mean, "std": std, "scale": [t["scale"], 0.01],
                "scale_free": sf, "hypotheses": [], "observed": {"wrist": null, "tips": [], "joints": [], "axes": [],
                "palm_lines": [null, null]}, "no_hand": false,
                "timing_us": {"decode": 0, "vision": 0, "rough": 0, "filter": 0}
            })
        })
        .collect()
}

fn write_jsonl(path: &Path, records: &[Value]) {
    let text: String = records.iter().map(|r| format!("{r}\n")).collect();
    std::fs::write(path, text).unwrap();
}

#[test]
fn eval_of_the_truth_itself_is_exact() {
    // A "track" whose mean is the truth (std 1): zero error, full coverage.
    let truth_path = PathBuf::from(fixture("two_finger/truth.jsonl"));
    let dir = tempfile::tempdir().unwrap();
    let track_path = dir.path().join("track.jsonl");
    write_jsonl(&track_path, &truth_as_track(&truth_path));
    let o = run(&["eval", track_path.to_str().unwrap(), truth_path.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ev: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(ev["shape_nees"]["kind"], "diagonal");
    for block in ["shape", "scale_free", "pose"] {
        for row in ev[block].as_array().unwrap() {
            assert!(row["final_error"].as_f64().unwrap().abs() < 1e-9, "{row}");
            assert_eq!(row["coverage_2sigma"].as_f64().unwrap(), 1.0, "{row}");
        }
    }
    let table = run(&["eval", track_path.to_str().unwrap(), truth_path.to_str().unwrap()]);
    assert!(table.status.success());
    let t = String::from_utf8_lossy(&table.stdout);
    assert!(t.contains("scale-free lengths") && t.contains("r_0_3") && t.contains("NEES"), "{t}");
}

/// Writes `records` as a track and runs `eval` of it against `truth`.
fn eval_of(records: &[Value], truth: &str) -> Output {
    let dir = tempfile::tempdir().unwrap();
    let track = dir.path().join("track.jsonl");
    write_jsonl(&track, records);
    run(&["eval", track.to_str().unwrap(), truth])
}

#[test]
fn eval_refuses_a_track_of_another_model() {
    let two = truth_as_track(Path::new(&fixture("two_finger/truth.jsonl")));
    let o = eval_of(&two, &fixture("five_finger/truth.jsonl"));
    assert_failure(&o, &["2-finger", "5-finger"]);
    let five = truth_as_track(Path::new(&fixture("five_finger/truth.jsonl")));
    assert_failure(&eval_of(&five, &fixture("two_finger/truth.jsonl")), &["5-finger", "2-finger"]);
}

#[test]
fn eval_refuses_a_track_missing_a_state_entry() {
    let truth = fixture("two_finger/truth.jsonl");
    let mut recs = truth_as_track(Path::new(&truth));
    for r in &mut recs {
        r["mean"].as_object_mut().unwrap().remove("r_0_3");
        r["std"].as_object_mut().unwrap().remove("r_0_3");
    }
    assert_failure(&eval_of(&recs, &truth), &["frame 0", "\"r_0_3\""]);
    let mut recs = truth_as_track(Path::new(&truth));
    recs[4]["scale_free"].as_object_mut().unwrap().remove("palm_w");
    assert_failure(&eval_of(&recs, &truth), &["frame 4", "\"palm_w\""]);
}

#[test]
fn eval_refuses_duplicated_or_unordered_frames() {
    let truth = fixture("two_finger/truth.jsonl");
    let recs = truth_as_track(Path::new(&truth));
    let mut dup = recs.clone();
    dup.insert(3, recs[2].clone());
    assert_failure(&eval_of(&dup, &truth), &["the track", "frame 2 appears twice", "records 3 and 4"]);
    let reversed: Vec<Value> = recs.iter().rev().cloned().collect();
    assert_failure(&eval_of(&reversed, &truth), &["the track", "frame order"]);
    // The truth is checked the same way.
    let dir = tempfile::tempdir().unwrap();
    let truth_rev = dir.path().join("truth.jsonl");
    let truth_recs: Vec<Value> = read_jsonl(Path::new(&truth)).into_iter().rev().collect();
    write_jsonl(&truth_rev, &truth_recs);
    assert_failure(&eval_of(&recs, truth_rev.to_str().unwrap()), &["the truth", "frame order"]);
}

#[test]
fn eval_refuses_a_negative_std() {
    let truth = fixture("two_finger/truth.jsonl");
    let mut recs = truth_as_track(Path::new(&truth));
    recs[5]["std"]["r_0_1"] = Value::from(-1.0);
    assert_failure(&eval_of(&recs, &truth), &["frame 5", "\"r_0_1\"", "-1"]);
    let mut recs = truth_as_track(Path::new(&truth));
    recs[6]["scale_free"]["r_1_2"] = serde_json::json!([30.0, -0.5]);
    assert_failure(&eval_of(&recs, &truth), &["frame 6", "\"r_1_2\"", "-0.5"]);
}

#[test]
fn track_records_schema_4_with_the_observed_stds_and_the_mixture_and_eval_reads_older_schemas() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("track.jsonl");
    let frames: Vec<String> = (0..6).map(|i| fixture(&format!("two_finger/frame_{i:04}.png"))).collect();
    let mut args = vec!["track"];
    args.extend(frames.iter().map(String::as_str));
    // One track: its own hypotheses are the record's (the default's five tracks are below).
    args.extend(["--tracks", "1", "--out", out.to_str().unwrap()]);
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let recs = read_jsonl(&out);
    // The default, five tracks reported by their median: the tracks are the hypotheses,
    // and the band is theirs.
    let five = dir.path().join("five.jsonl");
    let mut args5 = vec!["track"];
    args5.extend(frames.iter().map(String::as_str));
    args5.extend(["--out", five.to_str().unwrap()]);
    let o = run(&args5);
    assert!(o.status.success(), "{}", stderr(&o));
    for r in read_jsonl(&five) {
        assert_eq!(r["hypotheses"].as_array().unwrap().len(), 5, "{}", r["hypotheses"]);
        assert_eq!(r["mixture"], true);
        assert!(r["track"].as_u64().is_some_and(|t| t < 5), "{}", r["track"]);
    }
    let mut stds_seen = 0;
    for r in &recs {
        assert_eq!(r["schema"], 4);
        assert_eq!(r["track"], 0, "one track");
        // One hypothesis on these frames: no mixture, and its angle bands are the main band.
        assert_eq!(r["hypotheses"].as_array().unwrap().len(), 1);
        assert_eq!(r["mixture"], false);
        let angles = r["mixture_angles"].as_object().unwrap();
        assert_eq!(angles.len(), 8);
        for (name, band) in angles {
            assert!(name.starts_with("theta_"), "{name}");
            assert_eq!(band[0], r["mean"][name]);
            assert_eq!(band[1], r["std"][name]);
        }
        let obs = &r["observed"];
        for (vals, stds) in [("joints", "joints_std"), ("axes", "axes_std")] {
            let (v, s) = (obs[vals].as_array().unwrap(), obs[stds].as_array().unwrap());
            assert_eq!(v.len(), s.len(), "{stds} parallels {vals}");
            for (vf, sf) in v.iter().zip(s) {
                for (ve, se) in vf.as_array().unwrap().iter().zip(sf.as_array().unwrap()) {
                    assert!(ve.is_null() <= se.is_null(), "a std only where a value is: {ve} {se}");
                    if !se.is_null() {
                        stds_seen += 1;
                        let x = if se.is_object() { se["rho"].as_f64() } else { se.as_f64() };
                        assert!(x.is_some_and(|x| x > 0.0), "{se}");
                    }
                }
            }
        }
    }
    assert!(stds_seen > 0, "the vision stage claims stds for its entries");
    let truth = fixture("two_finger/truth.jsonl");
    let direct = run(&["eval", out.to_str().unwrap(), &truth]);
    assert!(direct.status.success(), "{}", stderr(&direct));
    // The same records without the schema-2, -3 and -4 fields are schema 1, and read the same
    // (both rewritten through serde_json values, whose float parsing may move the last digit).
    let a = eval_of(&recs, &truth);
    assert!(a.status.success(), "{}", stderr(&a));
    let old: Vec<Value> = recs
        .iter()
        .map(|r| {
            let mut r = r.clone();
            for k in ["schema", "mixture", "mixture_angles", "track"] {
                r.as_object_mut().unwrap().remove(k);
            }
            let obs = r["observed"].as_object_mut().unwrap();
            for k in ["wrist_std", "joints_std", "axes_std", "palm_lines_std"] {
                obs.remove(k);
            }
            r
        })
        .collect();
    let b = eval_of(&old, &truth);
    assert!(b.status.success(), "{}", stderr(&b));
    // Past the first line, which names the (temporary) files.
    let body = |o: &Output| String::from_utf8_lossy(&o.stdout).lines().skip(1).collect::<Vec<_>>().join("\n");
    assert!(body(&a).contains("r_0_3"));
    assert_eq!(body(&a), body(&b));
}

#[test]
fn eval_and_plot_report_bad_files() {
    let missing = "/nonexistent/track.jsonl";
    assert_failure(&run(&["eval", missing, &fixture("two_finger/truth.jsonl")]), &[missing, "cannot open"]);
    let dir = tempfile::tempdir().unwrap();
    let garbage = dir.path().join("garbage.jsonl");
    std::fs::write(&garbage, "{\"frame\": 0}\nnot json\n").unwrap();
    assert_failure(&run(&["eval", garbage.to_str().unwrap(), &fixture("two_finger/truth.jsonl")]), &["line 1"]);
    let out = dir.path().join("p.png");
    assert_failure(&run(&["plot", missing, "--param", "r_0_3", "--out", out.to_str().unwrap()]), &[missing]);
    assert!(!out.exists());
}

#[test]
fn track_reports_each_bad_input() {
    // Missing path, empty folder.
    assert_failure(&run(&["track", "/nonexistent/frames"]), &["/nonexistent/frames", "no such file"]);
    let empty = tempfile::tempdir().unwrap();
    assert_failure(&run(&["track", empty.path().to_str().unwrap()]), &[empty.path().to_str().unwrap(), "no PNG"]);
    // Each bad file alone: it is named, with the cause.
    for (file, cause) in [
        ("empty.png", "empty"),
        ("jpeg_renamed.png", "not a PNG"),
        ("truncated.png", "truncated.png"),
        ("tiny_1x1.png", "tiny_1x1.png"),
        ("huge_header.png", "huge_header.png"),
    ] {
        let out = empty.path().join("t.jsonl");
        let o = run(&["track", &fixture(&format!("bad/{file}")), "--out", out.to_str().unwrap()]);
        assert_failure(&o, &[file, cause]);
        assert!(!out.exists(), "{file}: no output left behind");
    }
    // A non-PNG among the frames, and frames of different sizes.
    let seq = copy_frames("two_finger", 3);
    std::fs::copy(fixture("bad/jpeg_renamed.png"), seq.path().join("frame_0001b.png")).unwrap();
    let out = seq.path().join("t.jsonl");
    assert_failure(
        &run(&["track", seq.path().to_str().unwrap(), "--out", out.to_str().unwrap()]),
        &["frame_0001b.png"],
    );
    std::fs::remove_file(seq.path().join("frame_0001b.png")).unwrap();
    std::fs::copy(fixture("bad/all_black.png"), seq.path().join("frame_0002b.png")).unwrap();
    assert_failure(
        &run(&["track", seq.path().to_str().unwrap(), "--out", out.to_str().unwrap()]),
        &["frame_0002b.png", "64x64", "320x240"],
    );
    assert!(!out.exists());
    std::fs::remove_file(seq.path().join("frame_0002b.png")).unwrap();
    // A file that is not a .png among explicit files.
    let txt = seq.path().join("notes.txt");
    std::fs::write(&txt, "x").unwrap();
    assert_failure(&run(&["track", txt.to_str().unwrap()]), &["notes.txt", ".png"]);
    // Unreadable model and constraint files.
    let bad_toml = seq.path().join("bad.toml");
    std::fs::write(&bad_toml, "[[finger]]\nbx = 'one'\n").unwrap();
    assert_failure(
        &run(&["track", seq.path().to_str().unwrap(), "--model", bad_toml.to_str().unwrap()]),
        &["bad.toml"],
    );
    assert_failure(
        &run(&["track", seq.path().to_str().unwrap(), "--model", "/nonexistent/model.toml"]),
        &["/nonexistent/model.toml"],
    );
    assert_failure(
        &run(&["track", seq.path().to_str().unwrap(), "--constraints", bad_toml.to_str().unwrap(), "--out", "-"]),
        &["bad.toml", "constraints"],
    );
    // An output folder that does not exist / cannot be written.
    assert_failure(
        &run(&["track", seq.path().to_str().unwrap(), "--out", "/nonexistent/dir/track.jsonl"]),
        &["/nonexistent/dir"],
    );
    let blocker = seq.path().join("blocker");
    std::fs::write(&blocker, "x").unwrap();
    let overlay = blocker.join("overlays");
    assert_failure(
        &run(&["track", seq.path().to_str().unwrap(), "--out", "-", "--overlay", overlay.to_str().unwrap()]),
        &[overlay.to_str().unwrap()],
    );
}

/// Runs `handfit track` on `dir` with `extra` arguments; returns the records.
fn track(dir: &str, extra: &[&str]) -> (Vec<Value>, tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("track.jsonl");
    let mut args = vec!["track", dir, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = run(&args);
    assert!(o.status.success(), "track {dir}: {}", stderr(&o));
    assert!(stderr(&o).contains(out.to_str().unwrap()), "the summary says where the output went: {}", stderr(&o));
    (read_jsonl(&out), tmp, out)
}

fn check_record(rec: &Value, i: usize, names: &[String], fingers: usize) {
    assert_eq!(rec["frame"], i);
    assert!(rec["file"].as_str().unwrap().ends_with(".png"));
    for n in names {
        assert!(rec["mean"][n].is_f64(), "frame {i}: mean.{n}");
        assert!(rec["std"][n].as_f64().unwrap() >= 0.0, "frame {i}: std.{n}");
    }
    assert_eq!(rec["observed"]["tips"].as_array().unwrap().len(), fingers);
    assert!(rec["no_hand"].is_boolean());
    assert!(!rec["hypotheses"].as_array().unwrap().is_empty());
    let w: f64 = rec["hypotheses"].as_array().unwrap().iter().map(|h| h["weight"].as_f64().unwrap()).sum();
    assert!((w - 1.0).abs() < 1e-6, "hypothesis weights sum to 1: {w}");
    for k in ["decode", "vision", "rough", "filter"] {
        assert!(rec["timing_us"][k].is_u64(), "timing_us.{k}");
    }
    assert!(rec["scale_free"]["r_0_3"].as_array().unwrap().len() == 2);
}

#[test]
fn track_five_finger_fixture_writes_every_record() {
    let (recs, _tmp, _) = track(&fixture("five_finger"), &["--model", "five-finger"]);
    let truth = read_jsonl(Path::new(&fixture("five_finger/truth.jsonl")));
    assert_eq!(recs.len(), truth.len());
    let names = handfit::core::model::HandModel::five_finger().state_names();
    for (i, rec) in recs.iter().enumerate() {
        check_record(rec, i, &names, 5);
    }
}

#[test]
fn track_goes_on_through_a_frame_without_hand_and_sorts_naturally() {
    let seq = copy_frames("two_finger", 6);
    // Rename into frame_<n>.png without zero padding (natural order 2 < 10), and blank frame 3.
    let mut files: Vec<PathBuf> = std::fs::read_dir(seq.path()).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    for (k, p) in files.iter().enumerate() {
        std::fs::rename(p, seq.path().join(format!("frame_{}.png", [1, 2, 3, 10, 11, 20][k]))).unwrap();
    }
    image::GrayImage::new(320, 240).save(seq.path().join("frame_10.png")).unwrap();
    let overlays = seq.path().join("overlays");
    let (recs, _tmp, _) = track(seq.path().to_str().unwrap(), &["--overlay", overlays.to_str().unwrap()]);
    let order: Vec<&str> = recs.iter().map(|r| r["file"].as_str().unwrap().rsplit('/').next().unwrap()).collect();
    assert_eq!(order, ["frame_1.png", "frame_2.png", "frame_3.png", "frame_10.png", "frame_11.png", "frame_20.png"]);
    let names = two_finger_names();
    for (i, rec) in recs.iter().enumerate() {
        check_record(rec, i, &names, 2);
    }
    assert_eq!(recs[3]["no_hand"], true, "the blank frame is a pure prediction");
    assert!(recs[3]["observed"]["wrist"].is_null());
    // A prediction, not a restart: the previous estimate carried one frame by its velocity,
    // less certain. The report is the belief cut by the pose limits (`--pose-limits`), and the
    // cut of the other entries moves tx and ty through their correlations, so the carried mean
    // is not the report's to the digit: it lies inside the blank frame's own band. (That an
    // empty record is exactly the prediction is the core's test
    // `empty_observation_is_a_pure_prediction`.)
    let (prev, blank) = (&recs[2], &recs[3]);
    assert_eq!(blank["reinitialised"], false, "a blank frame does not restart the track");
    for name in ["tx", "ty"] {
        let moved = blank["mean"][name].as_f64().unwrap() - prev["mean"][name].as_f64().unwrap();
        let velocity = prev["mean"][format!("{name}_dot")].as_f64().unwrap();
        let std = blank["std"][name].as_f64().unwrap();
        assert!(
            (moved - velocity).abs() < 2.0 * std,
            "{name}: moved {moved:.3} px, velocity {velocity:.3} px/frame, std {std:.3} px"
        );
        assert!(std > prev["std"][name].as_f64().unwrap(), "{name}: std grows");
    }
    assert_eq!(recs[4]["no_hand"], false, "tracking goes on");
    for name in &order {
        assert!(overlays.join(name).is_file(), "overlay of {name}");
    }
}

/// `handfit track DIR --out - EXTRA…`: the records go to standard output.
fn track_stdout(dir: &Path, extra: &[&str]) -> Output {
    let mut a = vec!["track", dir.to_str().unwrap(), "--out", "-"];
    a.extend_from_slice(extra);
    run(&a)
}

/// The JSON Lines records a run wrote to standard output.
pub(crate) fn stdout_records(o: &Output) -> Vec<Value> {
    String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str::<Value>(l).unwrap()).collect()
}

#[test]
fn track_writes_to_stdout_with_dash() {
    let seq = copy_frames("two_finger", 2);
    let o = track_stdout(seq.path(), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(stdout_records(&o).len(), 2);
}

/// Track the two-finger fixture, evaluate it and plot a length with its truth: a record per
/// truth frame, `eval --json` lists the final error of the scale-free `s·r_f_k` of both
/// fingers, and the plot is a PNG. The command line's accuracy criterion (every `s·r_f_k`
/// within 3 px of truth at the last frame) is not met on this fixture (largest 3.69 px,
/// `s·r_1_1`): a measured result in docs/findings/vision-robustness.md, not a test.
#[test]
fn track_then_eval_and_plot_the_two_finger_fixture() {
    let (recs, tmp, out) = track(&fixture("two_finger"), &[]);
    let truth_path = fixture("two_finger/truth.jsonl");
    assert_eq!(recs.len(), read_jsonl(Path::new(&truth_path)).len());
    let names = two_finger_names();
    for (i, rec) in recs.iter().enumerate() {
        check_record(rec, i, &names, 2);
    }
    let o = run(&["eval", out.to_str().unwrap(), &truth_path, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ev: Value = serde_json::from_slice(&o.stdout).unwrap();
    let plot = tmp.path().join("plot.png");
    let p = run(&[
        "plot",
        out.to_str().unwrap(),
        "--param",
        "r_0_3",
        "--param",
        "sf:r_0_3",
        "--truth",
        &truth_path,
        "--out",
        plot.to_str().unwrap(),
    ]);
    assert!(p.status.success(), "{}", stderr(&p));
    assert!(image::open(&plot).is_ok(), "plot.png is a PNG");
    let errors: Vec<(String, f64)> = ev["scale_free"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (r["name"].as_str().unwrap().to_string(), r["final_error"].as_f64().unwrap()))
        .filter(|(name, _)| name.starts_with("r_"))
        .collect();
    assert_eq!(errors.len(), 6, "s·r_f_k of both fingers: {errors:?}");
    println!("final scale-free errors: {errors:.2?}");
}

#[test]
fn track_accepts_the_pose_limit_modes_and_rejects_others() {
    let seq = copy_frames("two_finger", 3);
    let mut finals = Vec::new();
    for mode in ["every-frame", "when-violated", "when-mostly-outside"] {
        let o = run(&["track", seq.path().to_str().unwrap(), "--out", "-", "--pose-limits", mode]);
        assert!(o.status.success(), "{mode}: {}", stderr(&o));
        finals.push(String::from_utf8_lossy(&o.stdout).lines().last().unwrap().to_string());
    }
    // The flag reaches the tracker: the rough prior's wide band meets the joint limits, so
    // the two modes give different estimates.
    assert_ne!(finals[0], finals[1]);
    let o = run(&["track", seq.path().to_str().unwrap(), "--out", "-", "--pose-limits", "sometimes"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("pose-limits"), "{}", stderr(&o));
}

#[test]
fn track_recovers_from_an_initial_belief_that_misses_the_hand() {
    let seq = copy_frames("two_finger", 3);
    let init = seq.path().join("init.json");
    std::fs::write(&init, r#"{"mean": {"tx": 20.0, "ty": 20.0}}"#).unwrap();
    let go = |extra: &[&str]| {
        let mut a = vec!["track", seq.path().to_str().unwrap(), "--out", "-", "--init", init.to_str().unwrap()];
        a.extend_from_slice(extra);
        run(&a)
    };
    let restarted = |o: &std::process::Output| -> Vec<bool> {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .map(|l| serde_json::from_str::<Value>(l).unwrap()["reinitialised"].as_bool().unwrap())
            .collect()
    };
    // A belief in the image's corner overlaps nothing. The given prior is frame 0's belief
    // (kept, not replaced by a search: frame 0 differs from a run without --init); the
    // next frame finds the track lost and restarts from a search.
    let o = go(&[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = restarted(&o);
    assert_eq!(r.len(), 3);
    assert!(!r[0] && r[1..].iter().any(|&x| x), "restarts: {r:?}");
    assert!(stderr(&o).contains("track lost"), "{}", stderr(&o));
    let plain = run(&["track", seq.path().to_str().unwrap(), "--out", "-"]);
    let first = |o: &std::process::Output| String::from_utf8_lossy(&o.stdout).lines().next().map(str::to_owned);
    let mean_tx =
        |l: Option<String>| serde_json::from_str::<Value>(&l.unwrap()).unwrap()["mean"]["tx"].as_f64().unwrap();
    assert_ne!(mean_tx(first(&o)), mean_tx(first(&plain)), "the --init prior was discarded at frame 0");
    // Recovery off: never restarted.
    let o = go(&["--recover-below", "0", "--recover-drift-below", "0"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(restarted(&o).iter().all(|&x| !x));
    // Outside [0, 1]: an error naming the flag.
    let o = go(&["--recover-below", "1.5"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--recover-below 1.5"), "{}", stderr(&o));
    let o = go(&["--recover-drift-below", "1.5"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--recover-drift-below 1.5"), "{}", stderr(&o));
}

#[test]
fn track_with_a_smoother_reports_its_bands() {
    let seq = copy_frames("two_finger", 6);
    let go = |extra: &[&str]| track_stdout(seq.path(), extra);
    let records = stdout_records;
    let plain = go(&[]);
    let smooth = go(&["--smooth", "4"]);
    assert!(plain.status.success() && smooth.status.success(), "{}", stderr(&smooth));
    let (p, s) = (records(&plain), records(&smooth));
    assert_eq!((p.len(), s.len()), (6, 6));
    // Later frames report the window's belief, not the filter's.
    let std_of = |r: &Value, n: &str| r["std"][n].as_f64().unwrap();
    let mean_of = |r: &Value, n: &str| r["mean"][n].as_f64().unwrap();
    assert!(s.iter().all(|r| std_of(r, "r_0_3").is_finite() && std_of(r, "r_0_3") > 0.0));
    assert!((1..6).any(|k| (mean_of(&s[k], "r_0_3") - mean_of(&p[k], "r_0_3")).abs() > 1e-9), "smoothed estimates");
    // With the scale fixed every window frame holds it: the reported scale is the fixed one.
    let o = go(&["--smooth", "4", "--fixed-scale", "0.75"]);
    assert!(o.status.success(), "{}", stderr(&o));
    for r in records(&o) {
        let s = r["scale"][0].as_f64().unwrap();
        assert!((s - 0.75).abs() < 1e-4, "scale {s}");
    }
    let o = go(&["--smooth", "0"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn track_with_the_outline_measures_it_with_or_without_the_smoother() {
    let seq = copy_frames("two_finger", 6);
    let go = |extra: &[&str]| track_stdout(seq.path(), extra);
    let records = stdout_records;
    // One track each, so that the runs differ only by the outline.
    let plain = go(&["--no-outline", "--tracks", "1"]);
    let outline = go(&["--tracks", "1"]);
    assert!(plain.status.success() && outline.status.success(), "{}", stderr(&outline));
    let (p, o) = (records(&plain), records(&outline));
    assert_eq!((p.len(), o.len()), (6, 6));
    let mean_of = |r: &Value, n: &str| r["mean"][n].as_f64().unwrap();
    assert!((0..6).any(|k| (mean_of(&o[k], "r_0_3") - mean_of(&p[k], "r_0_3")).abs() > 1e-9), "the outline was used");
    let means = |r: &[Value]| r.iter().map(|r| r["mean"].clone()).collect::<Vec<_>>();
    assert!(means(&records(&go(&["--outline", "--tracks", "1"]))) == means(&o), "--outline is the default");
    // The same through the configuration file: a setting of its own, the default's values;
    // `outline = false` turns it off, and `--outline` back on over the file.
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("outline.toml");
    std::fs::write(&cfg, "[observe.outline]\nspacing_px = 4.0\n[tracks]\ncount = 1\n").unwrap();
    let file = go(&["--config", cfg.to_str().unwrap()]);
    assert!(file.status.success(), "{}", stderr(&file));
    assert!(means(&records(&file)) == means(&o), "the default [observe.outline]");
    let off = dir.path().join("off.toml");
    std::fs::write(&off, "[observe]\noutline = false\n[tracks]\ncount = 1\n").unwrap();
    let file_off = go(&["--config", off.to_str().unwrap()]);
    assert!(file_off.status.success(), "{}", stderr(&file_off));
    assert!(means(&records(&file_off)) == means(&p), "outline = false is --no-outline");
    let on_again = go(&["--config", off.to_str().unwrap(), "--outline"]);
    assert!(means(&records(&on_again)) == means(&o), "--outline over a file's outline = false");
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[observe]\noutline = 3\n").unwrap();
    assert_failure(&go(&["--config", bad.to_str().unwrap()]), &["bad.toml", "true / false"]);
    let o2 = go(&["--outline", "--no-outline"]);
    assert_eq!(o2.status.code(), Some(2), "--outline and --no-outline conflict: {}", stderr(&o2));
    // The smoother keeps each frame's outline in its window: its estimates differ from the
    // filter's and from the smoother's on the records alone.
    let both = go(&["--tracks", "1", "--smooth", "3"]);
    let smoothed = go(&["--no-outline", "--tracks", "1", "--smooth", "3"]);
    assert!(both.status.success() && smoothed.status.success(), "{}", stderr(&both));
    let (b, s) = (records(&both), records(&smoothed));
    assert_eq!(b.len(), 6);
    assert!((1..6).any(|k| (mean_of(&b[k], "r_0_3") - mean_of(&o[k], "r_0_3")).abs() > 1e-9), "the window smoothed");
    assert!((1..6).any(|k| (mean_of(&b[k], "r_0_3") - mean_of(&s[k], "r_0_3")).abs() > 1e-9), "the outline was kept");
}

// ---- Outputs and data loss: special files, outputs onto inputs, interrupted runs. ----

/// Every entry of `dir` whose name ends in `.partial` (temporary files and folders).
pub(crate) fn partials(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".partial"))
        .collect()
}

/// Makes a FIFO at `path` with `mkfifo`.
fn mkfifo(path: &Path) {
    let o = Command::new("mkfifo").arg(path).output().expect("mkfifo runs");
    assert!(o.status.success(), "mkfifo: {}", stderr(&o));
}

/// A reader of a FIFO (`cat`) whose bytes are collected once the writer is done.
struct FifoReader(std::process::Child);

impl FifoReader {
    fn start(fifo: &Path) -> Self {
        let child = Command::new("cat").arg(fifo).stdout(std::process::Stdio::piped()).spawn().expect("cat runs");
        FifoReader(child)
    }
    /// The bytes read; a reader still waiting 10 s after the writer ended (the FIFO was
    /// replaced and never opened) is killed and has read nothing.
    fn finish(mut self) -> Vec<u8> {
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while self.0.try_wait().unwrap().is_none() && std::time::Instant::now() < deadline {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let _ = self.0.kill();
        self.0.wait_with_output().unwrap().stdout
    }
}

#[cfg(unix)]
fn is_fifo(p: &Path) -> bool {
    use std::os::unix::fs::FileTypeExt;
    std::fs::symlink_metadata(p).is_ok_and(|m| m.file_type().is_fifo())
}

#[cfg(unix)]
fn is_char_device(p: &Path) -> bool {
    use std::os::unix::fs::FileTypeExt;
    std::fs::symlink_metadata(p).is_ok_and(|m| m.file_type().is_char_device())
}

/// A character device node `major:minor` at `path` (`mknod`), or `None` with a message
/// when this machine does not allow one (no permission, or a `nodev` file system).
#[cfg(unix)]
fn mknod(path: &Path, major: u32, minor: u32) -> Option<()> {
    let o = Command::new("mknod").arg(path).args(["c", &major.to_string(), &minor.to_string()]).output().ok()?;
    if !o.status.success() {
        eprintln!("skipping the device-node part: mknod {} failed: {}", path.display(), stderr(&o).trim());
        return None;
    }
    if let Err(e) = std::fs::OpenOptions::new().write(true).open(path) {
        eprintln!("skipping the device-node part: {} cannot be opened: {e}", path.display());
        return None;
    }
    Some(())
}

#[cfg(unix)]
#[test]
fn track_writes_into_fifos_and_devices_and_through_links() {
    let seq = copy_frames("two_finger", 4);
    let dir = tempfile::tempdir().unwrap();
    // A FIFO: its reader gets every record, and it stays a FIFO.
    let fifo = dir.path().join("records.fifo");
    mkfifo(&fifo);
    let reader = FifoReader::start(&fifo);
    let o = run(&["track", seq.path().to_str().unwrap(), "--out", fifo.to_str().unwrap()]);
    let got = reader.finish();
    assert!(o.status.success(), "{}", stderr(&o));
    let lines: Vec<Value> = String::from_utf8_lossy(&got).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 4, "the FIFO's reader gets every record");
    assert!(is_fifo(&fifo), "the FIFO is still a FIFO");
    // A symbolic link: the target gets the records, the link stays a link.
    let target = dir.path().join("target.jsonl");
    let link = dir.path().join("link.jsonl");
    std::os::unix::fs::symlink("target.jsonl", &link).unwrap();
    let o = run(&["track", seq.path().to_str().unwrap(), "--out", link.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link is kept");
    assert_eq!(read_jsonl(&target).len(), 4, "the link's target holds the records");
    assert!(partials(dir.path()).is_empty());
    // Device nodes made here (never the system's own): a null device takes the records
    // and stays a device; a full device fails the run and stays a device.
    let null = dir.path().join("null");
    if mknod(&null, 1, 3).is_some() {
        let o = run(&["track", seq.path().to_str().unwrap(), "--out", null.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(is_char_device(&null), "the null device is still a character device");
        let full = dir.path().join("full");
        if mknod(&full, 1, 7).is_some() {
            let o = run(&["track", seq.path().to_str().unwrap(), "--out", full.to_str().unwrap()]);
            assert_failure(&o, &[full.to_str().unwrap()]);
            assert!(is_char_device(&full), "the full device is still a character device");
        }
    }
    assert!(partials(dir.path()).is_empty());
}

#[cfg(unix)]
#[test]
fn plot_and_synth_write_into_fifos() {
    let dir = tempfile::tempdir().unwrap();
    // plot --out FIFO: the reader gets the whole PNG.
    let fifo = dir.path().join("plot.fifo");
    mkfifo(&fifo);
    let track_path = dir.path().join("t.jsonl");
    let seq = copy_frames("two_finger", 3);
    assert!(run(&["track", seq.path().to_str().unwrap(), "--out", track_path.to_str().unwrap()]).status.success());
    let reader = FifoReader::start(&fifo);
    let o = run(&["plot", track_path.to_str().unwrap(), "--param", "r_0_3", "--out", fifo.to_str().unwrap()]);
    let got = reader.finish();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(image::load_from_memory(&got).is_ok(), "the reader got a whole PNG ({} bytes)", got.len());
    assert!(is_fifo(&fifo));
    // synth into a folder whose truth.jsonl is a FIFO: the reader gets every record.
    let out = dir.path().join("seq");
    std::fs::create_dir(&out).unwrap();
    let truth = out.join("truth.jsonl");
    mkfifo(&truth);
    let reader = FifoReader::start(&truth);
    let o = run(&["synth", "--frames", "3", "--size", "64x48", "--out", out.to_str().unwrap()]);
    let got = reader.finish();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(String::from_utf8_lossy(&got).lines().count(), 3, "the truth FIFO's reader gets every record");
    assert!(is_fifo(&truth));
    assert!(out.join("frame_0002.png").is_file());
    assert!(partials(dir.path()).is_empty() && partials(&out).is_empty());
}

/// The bytes of every file under `dir`, by relative path (to see that nothing changed).
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let meta = std::fs::symlink_metadata(&p).unwrap();
        if meta.is_dir() {
            out.extend(snapshot(&p).into_iter().map(|(q, b)| (Path::new(p.file_name().unwrap()).join(q), b)));
        } else if meta.is_file() {
            out.push((PathBuf::from(p.file_name().unwrap()), std::fs::read(&p).unwrap()));
        } else {
            out.push((PathBuf::from(p.file_name().unwrap()), b"<special>".to_vec()));
        }
    }
    out.sort();
    out
}

#[test]
fn outputs_onto_inputs_are_refused() {
    let base = tempfile::tempdir().unwrap();
    let seq_dir = base.path().join("seq");
    std::fs::create_dir(&seq_dir).unwrap();
    for e in std::fs::read_dir(copy_frames("two_finger", 3).path()).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, seq_dir.join(p.file_name().unwrap())).unwrap();
    }
    let track_path = base.path().join("t.jsonl");
    let seq = seq_dir.to_str().unwrap();
    assert!(run(&["track", seq, "--out", track_path.to_str().unwrap()]).status.success());
    let frame = seq_dir.join("frame_0001.png");
    let frame_s = frame.to_str().unwrap();
    let dotted = format!("{}/../seq", seq);
    let here = format!("{}/./", seq);
    let mut cases: Vec<Vec<String>> = vec![
        // The input folder as the overlay folder, spelled three ways.
        vec!["track".into(), seq.into(), "--out".into(), "-".into(), "--overlay".into(), seq.into()],
        vec!["track".into(), seq.into(), "--out".into(), "-".into(), "--overlay".into(), dotted],
        vec!["track".into(), seq.into(), "--out".into(), "-".into(), "--overlay".into(), here],
        // The folder of input files as the overlay folder.
        vec!["track".into(), frame_s.into(), "--out".into(), "-".into(), "--overlay".into(), seq.into()],
        // An input frame as the output.
        vec!["track".into(), frame_s.into(), "--out".into(), frame_s.into()],
        vec!["track".into(), seq.into(), "--out".into(), frame_s.into()],
        // The track as the plot.
        vec!["plot".into(), track_path.to_str().unwrap().into(), "--param".into(), "r_0_3".into(), "--out".into()],
    ];
    cases[6].push(track_path.to_str().unwrap().into());
    #[cfg(unix)]
    {
        // A link to an input, as the output and as the overlay folder.
        let link = base.path().join("link.png");
        std::os::unix::fs::symlink(&frame, &link).unwrap();
        cases.push(vec!["track".into(), frame_s.into(), "--out".into(), link.to_str().unwrap().into()]);
        let dir_link = base.path().join("seq_link");
        std::os::unix::fs::symlink(&seq_dir, &dir_link).unwrap();
        cases.push(vec!["track".into(), seq.into(), "--overlay".into(), dir_link.to_str().unwrap().into()]);
    }
    let before = snapshot(base.path());
    for args in &cases {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = run(&a);
        assert_failure(&o, &["refusing to overwrite"]);
        assert!(o.stdout.is_empty(), "{a:?}: nothing written to standard output");
        assert_eq!(snapshot(base.path()), before, "{a:?}: nothing changed");
    }
    // synth's constraints file where it would write its README.
    let model = handfit::core::model::HandModel::two_finger();
    let l = model.layout();
    let constraints = handfit::core::constraints::ConstraintSet::paper_table1(&l).unwrap().to_toml_string(&l);
    let synth_dir = base.path().join("synth");
    std::fs::create_dir(&synth_dir).unwrap();
    std::fs::write(synth_dir.join("README.md"), &constraints).unwrap();
    let synth_before = snapshot(&synth_dir);
    let readme = synth_dir.join("README.md");
    let o = run(&[
        "synth",
        "--frames",
        "2",
        "--constraints",
        readme.to_str().unwrap(),
        "--out",
        synth_dir.to_str().unwrap(),
    ]);
    assert_failure(&o, &["refusing to overwrite", "README.md"]);
    assert_eq!(snapshot(&synth_dir), synth_before, "synth wrote nothing");
    assert!(partials(base.path()).is_empty());
    // An output beside the inputs that is none of them is fine.
    let o = run(&["track", frame_s, "--out", seq_dir.join("track.jsonl").to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Copies the first `count` frames of the two-finger fixture into a fresh folder, the
/// frame at `bad` cut after its header: it passes the size check, then fails to decode.
fn frames_with_a_broken_one(count: usize, bad: usize) -> tempfile::TempDir {
    let seq = copy_frames("two_finger", count);
    let mut files: Vec<PathBuf> = std::fs::read_dir(seq.path()).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    let bytes = std::fs::read(&files[bad]).unwrap();
    std::fs::write(&files[bad], &bytes[..64]).unwrap();
    seq
}

#[test]
fn track_checks_its_output_path_before_any_frame() {
    // Frame 0 fails to decode: an error about the output shows it was checked first.
    let seq = frames_with_a_broken_one(3, 0);
    let dir = tempfile::tempdir().unwrap();
    let o = run(&["track", seq.path().to_str().unwrap(), "--out", dir.path().to_str().unwrap()]);
    assert_failure(&o, &[dir.path().to_str().unwrap(), "is a folder"]);
    let orphan = dir.path().join("missing").join("t.jsonl");
    let o = run(&["track", seq.path().to_str().unwrap(), "--out", orphan.to_str().unwrap()]);
    assert_failure(&o, &["missing", "does not exist"]);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing written");
}

#[test]
fn a_failed_track_leaves_no_overlays_and_keeps_the_old_ones() {
    let seq = frames_with_a_broken_one(5, 3);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.jsonl");
    let overlays = dir.path().join("new").join("overlays");
    let o = run(&[
        "track",
        seq.path().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--overlay",
        overlays.to_str().unwrap(),
    ]);
    assert_failure(&o, &["frame_0003.png"]);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "no overlays, no temporaries, no made folders");
    // An existing overlay folder keeps what it had.
    let kept = dir.path().join("kept");
    std::fs::create_dir(&kept).unwrap();
    std::fs::write(kept.join("frame_0000.png"), b"an earlier overlay").unwrap();
    let o = run(&["track", seq.path().to_str().unwrap(), "--out", "-", "--overlay", kept.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert_eq!(snapshot(&kept), vec![(PathBuf::from("frame_0000.png"), b"an earlier overlay".to_vec())]);
    assert!(partials(dir.path()).is_empty());
}

/// Polls until `ready` holds (10 ms steps, 60 s at most).
pub(crate) fn wait_for(what: &str, ready: impl Fn() -> bool) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !ready() {
        assert!(std::time::Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// Sends `signal` (`INT`, `TERM`) to `child` with `kill`.
pub(crate) fn send_signal(child: &std::process::Child, signal: &str) {
    let o = Command::new("kill").arg(format!("-{signal}")).arg(child.id().to_string()).output().expect("kill runs");
    assert!(o.status.success(), "kill -{signal}: {}", stderr(&o));
}

/// True when a first file was written into the folder `target` or into a staging folder
/// `.NAME.*.partial` beside it.
fn first_file_written(target: &Path) -> bool {
    let parent = target.parent().unwrap();
    let non_empty = |d: &Path| std::fs::read_dir(d).is_ok_and(|mut d| d.next().is_some());
    non_empty(target) || partials(parent).iter().any(|n| non_empty(&parent.join(n)))
}

#[test]
fn track_shows_what_a_renamed_image_looks_like() {
    // The library's header check diagnoses the file; the CLI shows its diagnosis.
    let dir = tempfile::tempdir().unwrap();
    let gif = dir.path().join("anim.png");
    std::fs::write(&gif, b"GIF89a\x01\x00\x01\x00\x00\x00\x00;").unwrap();
    for (path, kind) in
        [(fixture("bad/jpeg_renamed.png"), "looks like JPEG"), (gif.display().to_string(), "looks like GIF")]
    {
        assert_failure(&run(&["track", &path, "--out", "-"]), &[&path, "not a PNG", kind]);
    }
}

#[cfg(unix)]
#[test]
fn signals_stop_track_and_synth_and_remove_their_temporaries() {
    let dir = tempfile::tempdir().unwrap();
    // A sequence long enough to be interrupted (the signal goes at its first overlay).
    let seq = dir.path().join("long");
    let o = run(&["synth", "--frames", "600", "--size", "96x72", "--out", seq.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    for (signal, status, name) in [("INT", 130, "SIGINT"), ("TERM", 143, "SIGTERM")] {
        let work = tempfile::tempdir().unwrap();
        let out = work.path().join("t.jsonl");
        let overlays = work.path().join("overlays");
        let child = handfit()
            .args(["track", seq.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .args(["--overlay", overlays.to_str().unwrap()])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        wait_for("the first overlay", || first_file_written(&overlays));
        send_signal(&child, signal);
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(status), "track, SIG{signal}: {}", stderr(&o));
        assert!(stderr(&o).contains(name), "{}", stderr(&o));
        assert_eq!(std::fs::read_dir(work.path()).unwrap().count(), 0, "no partial output left after {name}");
    }
    // synth: its temporary folder goes too, and the target folder is not made.
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("seq");
    let child = handfit()
        .args(["synth", "--frames", "1000000", "--size", "64x48", "--out", out.to_str().unwrap()])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    wait_for("the first synthetic frame", || first_file_written(&out));
    send_signal(&child, "TERM");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(143), "synth: {}", stderr(&o));
    assert_eq!(std::fs::read_dir(work.path()).unwrap().count(), 0, "no partial output left by synth");
}

#[test]
fn track_with_a_smoother_of_one_to_three_frames_runs_every_frame() {
    // A window of one frame marginalises the only frame it holds: every lag from 1 up runs
    // the whole sequence, each record with a finite mean and a positive std everywhere.
    let seq = copy_frames("two_finger", 6);
    let names = two_finger_names();
    for lag in ["1", "2", "3"] {
        let o = run(&["track", seq.path().to_str().unwrap(), "--out", "-", "--smooth", lag]);
        assert_eq!(o.status.code(), Some(0), "--smooth {lag}: {}", stderr(&o));
        let recs: Vec<Value> =
            String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(recs.len(), 6, "--smooth {lag}");
        for (i, r) in recs.iter().enumerate() {
            check_record(r, i, &names, 2);
            for n in &names {
                let (m, s) = (r["mean"][n].as_f64().unwrap(), r["std"][n].as_f64().unwrap());
                assert!(m.is_finite() && s.is_finite() && s > 0.0, "--smooth {lag}, frame {i}: {n} = {m} ± {s}");
            }
        }
    }
}

#[test]
fn a_model_above_the_finger_limit_is_refused_naming_the_limit() {
    // One finger more than MAX_FINGERS: `track` and `synth` exit 1 with one line naming the
    // file and the limit, before any frame is read or written.
    use handfit::core::model::{FingerSpec, HandModel, MAX_FINGERS};
    let n = MAX_FINGERS + 1;
    let model = HandModel {
        name: "too_many".into(),
        fingers: (0..n).map(|f| FingerSpec::new(&format!("f{f}"), 1.0, f as f64 / n as f64 - 0.5)).collect(),
    };
    let tmp = tempfile::tempdir().unwrap();
    let toml = tmp.path().join("too_many.toml");
    std::fs::write(&toml, model.to_toml_string()).unwrap();
    let limit = format!("MAX_FINGERS = {MAX_FINGERS}");
    let out = tmp.path().join("t.jsonl");
    let o = run(&["track", &fixture("two_finger"), "--model", toml.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_failure(&o, &["too_many.toml", &format!("{n} fingers"), &limit]);
    assert!(!out.exists());
    let seq = tmp.path().join("seq");
    let o = run(&["synth", "--model", toml.to_str().unwrap(), "--frames", "2", "--out", seq.to_str().unwrap()]);
    assert_failure(&o, &["too_many.toml", &limit]);
}

#[cfg(unix)]
#[test]
fn track_reports_broken_links_and_link_loops() {
    use std::os::unix::fs::symlink;
    let seq = copy_frames("two_finger", 2);
    let out = seq.path().join("t.jsonl");
    let dir = seq.path().to_str().unwrap().to_string();
    // A dangling `*.png` link in the folder is an error, not silently skipped.
    let dangling = seq.path().join("frame_0001b.png");
    symlink(seq.path().join("gone.png"), &dangling).unwrap();
    assert_failure(
        &run(&["track", &dir, "--out", out.to_str().unwrap()]),
        &["frame_0001b.png", "broken symbolic link", "gone.png"],
    );
    assert_failure(&run(&["track", dangling.to_str().unwrap()]), &["frame_0001b.png", "broken symbolic link"]);
    std::fs::remove_file(&dangling).unwrap();
    // A loop, in the folder and given explicitly: said as a loop, not "no such file".
    let (a, b) = (seq.path().join("loop_a.png"), seq.path().join("loop_b.png"));
    symlink(&b, &a).unwrap();
    symlink(&a, &b).unwrap();
    assert_failure(&run(&["track", &dir, "--out", out.to_str().unwrap()]), &["symbolic link loop"]);
    let o = run(&["track", a.to_str().unwrap()]);
    assert_failure(&o, &["loop_a.png", "symbolic link loop"]);
    assert!(!stderr(&o).contains("no such file"), "{}", stderr(&o));
    assert!(!out.exists());
}

#[test]
fn track_reports_bad_settings_against_their_flags_before_reading_frames() {
    let seq = fixture("two_finger");
    for (flags, needles) in [
        (&["--fixed-scale", "1e308"][..], &["--fixed-scale 1e308", "at most 1e24"][..]),
        (&["--fixed-scale", "inf"], &["--fixed-scale inf", "finite", "at most 1e24"]),
        (&["--max-hypotheses", "0"], &["--max-hypotheses 0", "at least 1"]),
        (&["--recover-below", "2"], &["--recover-below 2", "[0, 1]"]),
        (&["--recover-drift-below=-0.5"], &["--recover-drift-below -0.5"]),
    ] {
        let mut args = vec!["track", seq.as_str(), "--out", "-"];
        args.extend_from_slice(flags);
        let o = run(&args);
        assert_failure(&o, needles);
        let err = stderr(&o);
        assert!(!err.contains("frame_0000") && !err.contains("recovery.") && !err.contains("index 76"), "{err}");
        assert!(err.len() < 200, "{err}");
    }
    // Checked before the frames: a missing folder is not reached.
    assert_failure(&run(&["track", "/nonexistent/frames", "--max-hypotheses", "0"]), &["--max-hypotheses"]);
}

#[test]
fn track_names_the_constraints_file_of_an_equality() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("equal.toml");
    std::fs::write(&path, "[[constraint]]\nentry = \"r_0_1\"\nlower = 60.0\nupper = 60.0\n").unwrap();
    let o = run(&["track", &fixture("two_finger"), "--constraints", path.to_str().unwrap(), "--out", "-"]);
    assert_failure(&o, &["equal.toml", "r_0_1", "equality"]);
    assert!(!stderr(&o).contains("frame_0000"), "{}", stderr(&o));
}

#[test]
fn track_refuses_an_init_prior_beyond_the_magnitude_bound_naming_the_entry() {
    let dir = tempfile::tempdir().unwrap();
    let d = handfit::core::model::HandModel::two_finger().layout().dim();
    let far = dir.path().join("far.json");
    std::fs::write(&far, r#"{"mean": {"tx": 1e308}}"#).unwrap();
    let wide = dir.path().join("wide.json");
    let rows: Vec<Vec<f64>> = (0..d).map(|i| (0..d).map(|j| if i == j { 1e300 } else { 0.0 }).collect()).collect();
    std::fs::write(&wide, serde_json::json!({ "cov": rows }).to_string()).unwrap();
    let wide_std = dir.path().join("wide_std.json");
    std::fs::write(&wide_std, r#"{"std": {"palm_w": 1e150}}"#).unwrap();
    for (init, expected) in [
        (&far, &["far.json", "mean entry", "tx", "1e12", "1e308"][..]),
        (&wide, &["wide.json", "covariance", "(tx)", "1e24", "1e300"]),
        (&wide_std, &["wide_std.json", "covariance", "palm_w", "1e24"]),
    ] {
        let o = run(&["track", &fixture("two_finger"), "--init", init.to_str().unwrap(), "--out", "-"]);
        assert_failure(&o, expected);
        assert!(!stderr(&o).contains("frame_0000"), "{}", stderr(&o));
    }
}

#[test]
fn track_with_several_tracks_runs_and_refuses_a_bad_count() {
    let seq = copy_frames("two_finger", 5);
    let o = track_stdout(seq.path(), &["--tracks", "3", "--outline"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let records = stdout_records(&o);
    assert_eq!(records.len(), 5);
    assert!(records.iter().all(|r| r["mean"]["r_0_3"].as_f64().is_some_and(f64::is_finite)));
    assert!(records.iter().all(|r| r["track"].as_u64().is_some_and(|k| k < 3)), "each record names its track");
    for bad in ["0", "17"] {
        let o = track_stdout(seq.path(), &["--tracks", bad]);
        assert_eq!(o.status.code(), Some(2), "--tracks {bad}: {}", stderr(&o));
    }
    // Through the configuration file, the pipeline's own check names the setting.
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("tracks.toml");
    std::fs::write(&config, "[tracks]\ncount = 0\n").unwrap();
    let o = track_stdout(seq.path(), &["--config", config.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("tracks.count"), "{}", stderr(&o));
}
