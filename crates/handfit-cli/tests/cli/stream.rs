//! `handfit track -`: frames as a PNG stream on standard input (the committed streams of
//! fixtures/stream, cut ones, bad ones), tracked as they arrive.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, Output, Stdio};
use std::time::Duration;

use serde_json::Value;

use super::run::{
    assert_failure, fixture, fixture_frames, handfit, partials, read_jsonl, send_signal, stderr, stdout_records,
    wait_for,
};

fn frame_bytes() -> Vec<Vec<u8>> {
    fixture_frames("two_finger").iter().map(|p| std::fs::read(p).unwrap()).collect()
}

/// `handfit track - ARGS…` started with piped standard input and output.
fn spawn_track_stdin(args: &[&str], stderr: Stdio) -> Child {
    handfit()
        .args(["track", "-"])
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(stderr)
        .spawn()
        .unwrap()
}

/// `handfit track - ARGS…` with `input` on standard input.
fn track_stdin(input: &[u8], args: &[&str]) -> Output {
    let mut child = spawn_track_stdin(args, Stdio::piped());
    let mut stdin = child.stdin.take().unwrap();
    let bytes = input.to_vec();
    // A writer thread, so a full stdout pipe cannot block the write.
    let writer = std::thread::spawn(move || {
        let _ = stdin.write_all(&bytes);
    });
    let o = child.wait_with_output().unwrap();
    writer.join().unwrap();
    o
}

/// The records' estimates (everything but the frame's name and the timings).
fn estimates(records: &[Value]) -> Vec<(Value, Value)> {
    records.iter().map(|r| (r["mean"].clone(), r["std"].clone())).collect()
}

#[test]
fn the_committed_streams_are_the_fixture_frames_concatenated() {
    let frames = frame_bytes();
    assert_eq!(frames.len(), 40);
    let stream = std::fs::read(fixture("stream/two_finger.pngs")).unwrap();
    assert_eq!(stream, frames.concat(), "regenerate with bash fixtures/stream/make.sh");
    let cut = std::fs::read(fixture("stream/two_finger_cut.pngs")).unwrap();
    let mut want = frames[..12].concat();
    want.extend_from_slice(&frames[12][..1000]);
    assert_eq!(cut, want, "regenerate with bash fixtures/stream/make.sh");
}

#[test]
fn a_stream_on_stdin_tracks_as_the_folder_does() {
    let stream = std::fs::read(fixture("stream/two_finger.pngs")).unwrap();
    let o = track_stdin(&stream, &["--out", "-"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let from_stdin = stdout_records(&o);
    let folder = handfit().args(["track", &fixture("two_finger"), "--out", "-"]).output().unwrap();
    assert!(folder.status.success(), "{}", stderr(&folder));
    let from_folder = stdout_records(&folder);
    assert_eq!(from_stdin.len(), 40);
    assert_eq!(estimates(&from_stdin), estimates(&from_folder));
    let mut offset = 0;
    for (i, (rec, bytes)) in from_stdin.iter().zip(frame_bytes()).enumerate() {
        assert_eq!(rec["frame"], i);
        assert_eq!(rec["file"], format!("<stdin> frame {i} (byte {offset})"));
        offset += bytes.len();
    }
}

#[test]
fn a_cut_stream_keeps_the_track_of_its_whole_frames_and_exits_3() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cut.jsonl");
    let cut = std::fs::read(fixture("stream/two_finger_cut.pngs")).unwrap();
    let o = track_stdin(&cut, &["--out", out.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    let offset: usize = frame_bytes()[..12].iter().map(Vec::len).sum();
    for needle in ["frame 12", &format!("byte {offset}"), "1000 bytes of it arrived", "12 whole frames", "cut.jsonl"] {
        assert!(err.contains(needle), "{needle:?} in {err}");
    }
    let kept = read_jsonl(&out);
    assert_eq!(kept.len(), 12);
    let whole = std::fs::read(fixture("stream/two_finger.pngs")).unwrap();
    let full = track_stdin(&whole, &["--out", "-"]);
    assert_eq!(estimates(&kept), estimates(&stdout_records(&full)[..12]));
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left, ["cut.jsonl"], "no temporaries left");
}

#[test]
fn records_leave_as_their_frames_arrive() {
    let frames = frame_bytes();
    let mut child = spawn_track_stdin(&["--out", "-"], Stdio::null());
    let mut stdin = child.stdin.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let stdout = child.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            if tx.send(line.unwrap()).is_err() {
                break;
            }
        }
    });
    // Frame k's record arrives while the stream is still open (frame k + 1 not yet sent).
    for (k, f) in frames.iter().take(3).enumerate() {
        stdin.write_all(f).unwrap();
        stdin.flush().unwrap();
        let line = rx.recv_timeout(Duration::from_secs(60)).expect("a record before the stream ends");
        let rec: Value = serde_json::from_str(&line).unwrap();
        assert_eq!(rec["frame"], k);
    }
    drop(stdin);
    assert!(child.wait().unwrap().success());
    assert!(rx.recv_timeout(Duration::from_secs(5)).is_err(), "no records beyond the frames sent");
}

/// Records (lines) in the staged outputs (`.NAME.*.partial`) of the folder `dir`.
fn staged_records(dir: &std::path::Path) -> usize {
    partials(dir)
        .iter()
        .map(|n| std::fs::read(dir.join(n)).map_or(0, |b| b.iter().filter(|&&c| c == b'\n').count()))
        .sum()
}

#[test]
fn a_signal_on_a_live_stream_keeps_the_track_so_far_and_exits_130() {
    let frames = frame_bytes();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("live.jsonl");
    let mut child = spawn_track_stdin(&["--out", out.to_str().unwrap()], Stdio::piped());
    let mut stdin = child.stdin.take().unwrap();
    // A live stream: three frames, then half of the fourth, and the pipe stays open.
    let sent = 3;
    for f in &frames[..sent] {
        stdin.write_all(f).unwrap();
    }
    stdin.write_all(&frames[sent][..frames[sent].len() / 2]).unwrap();
    stdin.flush().unwrap();
    wait_for("the records of the frames sent", || staged_records(dir.path()) >= sent);
    send_signal(&child, "INT");
    // A regression that ignores the signal while the pipe stays open must fail, not hang.
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while child.try_wait().unwrap().is_none() {
        if std::time::Instant::now() > deadline {
            child.kill().ok();
            panic!("handfit did not stop within 60 s of SIGINT on a live stream");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let o = child.wait_with_output().unwrap();
    drop(stdin);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(130), "{err}");
    for needle in ["interrupted by SIGINT", &format!("the {sent} frames tracked before it are kept"), "live.jsonl"] {
        assert!(err.contains(needle), "{needle:?} in {err}");
    }
    let kept = read_jsonl(&out);
    assert!(kept.len() >= sent, "{} records kept of {sent} frames seen", kept.len());
    assert_eq!(kept.len(), sent, "the half frame is dropped");
    let whole = std::fs::read(fixture("stream/two_finger.pngs")).unwrap();
    assert_eq!(estimates(&kept), estimates(&stdout_records(&track_stdin(&whole, &["--out", "-"]))[..sent]));
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left, ["live.jsonl"], "no temporaries left");
}

#[test]
fn bad_streams_name_the_frame() {
    let frames = frame_bytes();
    let garbage = [&frames[0][..], b"GIF89a and then some"].concat();
    assert_failure(&track_stdin(&garbage, &["--out", "-"]), &["<stdin> frame 1 (byte", "not a PNG", "GIF"]);
    let empty = track_stdin(&[], &["--out", "-"]);
    assert_failure(&empty, &["no frames"]);
    let early_cut = track_stdin(&frames[0][..100], &["--out", "-"]);
    assert_failure(&early_cut, &["frame 0", "no whole frame arrived, nothing written"]);
    let other = std::fs::read(fixture("bench/mask_640x480.png")).unwrap();
    let sizes = track_stdin(&[&frames[0][..], &other[..]].concat(), &["--out", "-"]);
    assert_failure(&sizes, &["frame 1", "640x480", "320x240"]);
    let mixed = handfit().args(["track", "-", &fixture("two_finger")]).output().unwrap();
    assert_failure(&mixed, &["must be the only input"]);
}

#[test]
fn background_frames_on_a_stream_are_its_first_frames() {
    let frames: Vec<Vec<u8>> = fixture_frames("camera/bg_median").iter().map(|p| std::fs::read(p).unwrap()).collect();
    let flags = ["--segment", "background", "--background-frames", "3", "--out", "-"];
    let o = track_stdin(&frames.concat(), &flags);
    assert!(o.status.success(), "{}", stderr(&o));
    let folder = handfit().args(["track", &fixture("camera/bg_median")]).args(flags).output().unwrap();
    assert!(folder.status.success(), "{}", stderr(&folder));
    let (from_stdin, from_folder) = (stdout_records(&o), stdout_records(&folder));
    assert_eq!(from_stdin.len(), frames.len());
    assert_eq!(estimates(&from_stdin), estimates(&from_folder), "the held frames are tracked too, in order");
    let few = track_stdin(&frames[..2].concat(), &flags);
    assert_failure(&few, &["ended after 2 whole frames", "--background-frames asks for 3"]);
}
