//! `-v`/`--quiet`: the libraries' log messages reach standard error only when asked for.

use super::run::{fixture, run, stderr};

#[test]
fn verbose_flags_show_the_pipeline_debug_messages_and_quiet_conflicts_with_them() {
    let seq = fixture("two_finger");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("track.jsonl");
    let out = out.to_str().unwrap();
    let default = run(&["track", &seq, "--out", out]);
    assert!(default.status.success(), "{}", stderr(&default));
    assert!(!stderr(&default).contains("[DEBUG]"), "{}", stderr(&default));
    let debug = run(&["-vv", "track", &seq, "--out", out]);
    assert!(debug.status.success(), "{}", stderr(&debug));
    let lines = stderr(&debug).lines().filter(|l| l.starts_with("[DEBUG] rough:")).count();
    assert!(lines >= 40, "one rough-stage line per frame expected, got {lines}: {}", stderr(&debug));
    let quiet = run(&["track", "--quiet", &seq, "--out", out]);
    assert!(quiet.status.success(), "{}", stderr(&quiet));
    let both = run(&["-v", "--quiet", "track", &seq, "--out", out]);
    assert_eq!(both.status.code(), Some(2), "{}", stderr(&both));
}
