//! `handfit batch`: sequence folders below roots tracked in parallel, one output per
//! folder named by its relative path, a bad folder reported without stopping the others.

use std::path::Path;
use std::process::Output;

use serde_json::Value;

use super::run::{
    assert_failure, copy_frames_into, fixture, fixture_frames, handfit, partials, read_jsonl, run, send_signal, stderr,
    stdout_records, wait_for,
};

fn batch(args: &[&str]) -> Output {
    let mut a = vec!["batch"];
    a.extend_from_slice(args);
    run(&a)
}

fn estimates(records: &[Value]) -> Vec<(Value, Value)> {
    records.iter().map(|r| (r["mean"].clone(), r["std"].clone())).collect()
}

/// `handfit track DIR` of one folder, to standard output.
fn tracked(dir: &Path, extra: &[&str]) -> Vec<Value> {
    let mut a = vec!["track", dir.to_str().unwrap(), "--out", "-"];
    a.extend_from_slice(extra);
    let o = run(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    stdout_records(&o)
}

#[test]
fn every_folder_is_tracked_into_its_relative_path_and_a_bad_one_does_not_stop_the_others() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("data");
    copy_frames_into(&root.join("a/seq"), "two_finger", 6);
    copy_frames_into(&root.join("b/seq"), "two_finger", 9);
    copy_frames_into(&root.join("b/seq/deeper"), "two_finger", 4);
    copy_frames_into(&root.join("bad"), "two_finger", 5);
    std::fs::write(root.join("bad/frame_0002.png"), b"not a png").unwrap();
    std::fs::create_dir_all(root.join("no_frames")).unwrap();
    let out = tmp.path().join("out");
    let o = batch(&[root.to_str().unwrap(), "--jobs", "2", "--out-dir", out.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("batch: bad: failed:") && err.contains("frame_0002.png: not a PNG"), "{err}");
    assert!(err.contains("3 of 4 sequences tracked (19 frames)") && err.contains("1 failed"), "{err}");
    assert!(err.lines().last().unwrap().starts_with("error: 1 of 4 sequences failed: bad"), "{err}");
    for (rel, frames) in [("a/seq", 6), ("b/seq", 9), ("b/seq/deeper", 4)] {
        let records = read_jsonl(&out.join(rel).join("track.jsonl"));
        assert_eq!(records.len(), frames, "{rel}");
        assert_eq!(estimates(&records), estimates(&tracked(&root.join(rel), &[])), "{rel}: as handfit track");
    }
    assert!(!out.join("bad").join("track.jsonl").exists(), "a failed sequence leaves no output");
    let again = tmp.path().join("again");
    let serial = batch(&[root.to_str().unwrap(), "--jobs", "1", "--out-dir", again.to_str().unwrap()]);
    assert_eq!(serial.status.code(), Some(1), "{}", stderr(&serial));
    for rel in ["a/seq", "b/seq", "b/seq/deeper"] {
        let (one, two) =
            (read_jsonl(&again.join(rel).join("track.jsonl")), read_jsonl(&out.join(rel).join("track.jsonl")));
        assert_eq!(estimates(&one), estimates(&two), "{rel}: --jobs 1 and 2");
    }
}

#[test]
fn the_same_relative_path_under_two_roots_is_refused_before_any_tracking() {
    let tmp = tempfile::tempdir().unwrap();
    let (x, y) = (tmp.path().join("x/runs"), tmp.path().join("y/runs"));
    copy_frames_into(&x.join("seq"), "two_finger", 3);
    copy_frames_into(&y.join("seq"), "two_finger", 3);
    let out = tmp.path().join("out");
    let o = batch(&[x.to_str().unwrap(), y.to_str().unwrap(), "--out-dir", out.to_str().unwrap()]);
    assert_failure(&o, &["x/runs/seq", "y/runs/seq", "would both write", "nothing tracked"]);
    assert!(!out.exists(), "nothing written");
    // Overlapping roots name one folder twice: it is tracked once, under the first root.
    let both = batch(&[x.to_str().unwrap(), x.join("seq").to_str().unwrap(), "--out-dir", out.to_str().unwrap()]);
    assert!(both.status.success(), "{}", stderr(&both));
    assert!(stderr(&both).contains("1 of 1 sequences tracked"), "{}", stderr(&both));
    assert_eq!(read_jsonl(&out.join("seq/track.jsonl")).len(), 3);
}

#[test]
fn a_root_that_is_a_sequence_writes_under_its_name_and_its_background_is_no_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = tmp.path().join("take_1");
    copy_frames_into(&seq, "two_finger", 4);
    std::fs::copy(fixture("two_finger/frame_0000.png"), seq.join("background.png")).unwrap();
    let out = tmp.path().join("out");
    let o = batch(&[seq.to_str().unwrap(), "--out-dir", out.to_str().unwrap(), "--fixed-scale", "0.8"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let records = read_jsonl(&out.join("take_1/track.jsonl"));
    assert_eq!(records.len(), 4, "background.png is not tracked");
    assert!(records.iter().all(|r| !r["file"].as_str().unwrap().ends_with("background.png")));
    for r in &records {
        let m = &r["mean"];
        let s: f64 = ["q0", "q1", "q2", "q3"].iter().map(|q| m[q].as_f64().unwrap().powi(2)).sum();
        assert!((s - 0.8).abs() < 1e-3, "--fixed-scale reaches every sequence: s = {s}");
    }
}

#[test]
fn bad_roots_and_flags_fail_up_front() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let missing = tmp.path().join("missing");
    assert_failure(&batch(&[missing.to_str().unwrap(), "--out-dir", out.to_str().unwrap()]), &["not a folder"]);
    assert_failure(&batch(&[tmp.path().to_str().unwrap(), "--out-dir", out.to_str().unwrap()]), &["no sequence found"]);
    copy_frames_into(&tmp.path().join("s"), "two_finger", 2);
    let flag = batch(&[tmp.path().to_str().unwrap(), "--out-dir", out.to_str().unwrap(), "--recover-below", "2"]);
    assert_failure(&flag, &["--recover-below 2"]);
    assert_eq!(batch(&[tmp.path().to_str().unwrap()]).status.code(), Some(2), "--out-dir is required");
    assert!(!out.exists());
}

#[test]
fn a_signal_keeps_the_finished_sequences_and_starts_no_more() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("data");
    copy_frames_into(&root.join("a_short"), "two_finger", 3);
    let long = root.join("b_long");
    let o = run(&["synth", "--frames", "1500", "--size", "96x72", "--out", long.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    copy_frames_into(&root.join("c_after"), "two_finger", 3);
    let out = tmp.path().join("out");
    let child = handfit()
        .args(["batch", root.to_str().unwrap(), "--jobs", "1", "--out-dir", out.to_str().unwrap()])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    wait_for("the long sequence's temporary", || {
        out.join("b_long").is_dir() && !partials(&out.join("b_long")).is_empty()
    });
    send_signal(&child, "INT");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert_eq!(read_jsonl(&out.join("a_short/track.jsonl")).len(), 3, "a finished sequence is kept");
    assert_eq!(std::fs::read_dir(out.join("b_long")).unwrap().count(), 0, "no partial output");
    assert!(!out.join("c_after").exists(), "no sequence starts after the signal");
}

#[test]
fn a_background_png_beside_the_frames_is_each_sequences_background() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    // The fixture's frames and background.png (not its masks/ folder, a sequence of its own).
    let seq = tmp.path().join("data/bg_coffee");
    copy_frames_into(&seq, "camera/bg_coffee", usize::MAX);
    assert!(seq.join("background.png").is_file());
    let o = batch(&[seq.to_str().unwrap(), "--out-dir", out.to_str().unwrap(), "--segment", "background"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let records = read_jsonl(&out.join("bg_coffee/track.jsonl"));
    let frames = fixture_frames("camera/bg_coffee")
        .iter()
        .filter(|p| p.file_name().is_some_and(|n| n != "background.png"))
        .count();
    assert_eq!(records.len(), frames, "background.png is no frame");
    assert_eq!(estimates(&records), estimates(&tracked(&seq, &["--segment", "background"])));
    assert!(records.iter().all(|r| !r["no_hand"].as_bool().unwrap()), "every frame segmented");
}
