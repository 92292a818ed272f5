//! Vision on sequences drawn by the crate's own renderer (320 × 240) from the simulator's
//! true states of the two-finger and five-finger models, clean and degraded (1-px
//! boundary noise, salt specks, small holes, a forearm leaving the bottom border, fingers
//! 4–6 px wide).
//!
//! Each frame's prediction is the truth perturbed by N(0, P) with P a tracker-like
//! covariance (2 px, 0.01 per quaternion component, 3° per angle, 3 px per length), P
//! given as the prediction's covariance. Thresholds: median fingertip error
//! ≤ 1.5 px, median segment-axis angle error ≤ 1.5°, wrist error ≤ 3 px (median; the
//! maximum is printed), finger correspondence right on ≥ 95 % of frames.
//!
//! `cargo test -p handfit-vision --test rendered_sequences -- --nocapture` prints the
//! figures. The `rendered_sequences` example runs the same sequences
//! (`cargo run --release -p handfit-vision --example rendered_sequences -- --help`): it
//! prints the frames with large errors (`--tips`, `--axes`, `--correspondence`, `--wrist`),
//! writes each frame as a PNG (`--dump-dir DIR`), and prints every entry kind's signed error
//! and z-score (`biases`).

mod common;
mod rendered;

use rendered::{degraded, five_finger, run, two_finger, Show};

#[test]
fn two_finger_clean() {
    let seq = two_finger("two-finger clean", None, false, 1);
    let s = run(&seq, &Show::default());
    s.print(seq.name);
    s.assert_thresholds(seq.name);
}

#[test]
fn two_finger_degraded() {
    let seq = two_finger("two-finger degraded", degraded(11), false, 2);
    let s = run(&seq, &Show::default());
    s.print(seq.name);
    s.assert_thresholds(seq.name);
}

#[test]
fn two_finger_thin_degraded() {
    let seq = two_finger("two-finger 4-6 px degraded", degraded(12), true, 3);
    let s = run(&seq, &Show::default());
    s.print(seq.name);
    s.assert_thresholds(seq.name);
}

#[test]
fn five_finger_degraded() {
    let seq = five_finger("five-finger degraded", degraded(13), 4);
    let s = run(&seq, &Show::default());
    s.print(seq.name);
    s.assert_thresholds(seq.name);
}
