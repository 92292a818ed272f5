//! Colour frames (`fixtures/camera`, made by `fixtures/camera/make_camera.py`): the masks
//! of background difference and skin colour against the rendered silhouettes, skin
//! adaptation on a drifting tone, tracks from colour frames against tracks from the
//! silhouettes, and the background's errors.

use std::path::{Path, PathBuf};

use handfit::vision::{load_silhouette, Mask, MaskConfig};
use serde_json::Value;

use super::bench::bench_json;
use super::run::{assert_failure, fixture, median, run, stderr};

/// The sequences meant for background difference, and for skin colour.
const BACKGROUND_SEQUENCES: [&str; 6] =
    ["bg_coffee", "bg_rocket", "bg_hubble", "bg_median", "skin_brick", "skin_drift"];
const SKIN_SEQUENCES: [&str; 2] = ["skin_brick", "skin_drift"];
/// The frames of `bg_median` without the hand, the ones its median background is made of.
const MEDIAN_FRAMES: &str = "3";
/// The acceptance bound of a mask's IoU against the rendered silhouette.
const MIN_IOU: f64 = 0.95;

fn iou(a: &Mask, b: &Mask) -> f64 {
    let both = a.as_slice().iter().zip(b.as_slice()).filter(|(x, y)| **x && **y).count();
    let either = a.as_slice().iter().zip(b.as_slice()).filter(|(x, y)| **x || **y).count();
    if either == 0 {
        1.0
    } else {
        both as f64 / either as f64
    }
}

/// One frame's mask against the rendered silhouette.
struct FrameMask {
    /// Frame file name.
    name: String,
    /// Intersection over union.
    iou: f64,
    /// Pixels in exactly one of the two.
    differing: usize,
}

/// `handfit track` of a camera sequence with `extra` flags, its masks written to a
/// temporary folder; each frame's mask against the silhouette the binary path makes of the
/// rendered mask (the same clean-up, so holes closed alike), for the frames with a hand.
fn frame_masks(seq: &str, extra: &[&str]) -> Vec<FrameMask> {
    let tmp = tempfile::tempdir().unwrap();
    let masks = tmp.path().join("masks");
    let out = tmp.path().join("track.jsonl");
    let dir = fixture(&format!("camera/{seq}"));
    let mut args = vec!["track", &dir, "--out", out.to_str().unwrap(), "--masks", masks.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = run(&args);
    assert!(o.status.success(), "{seq}: {}", stderr(&o));
    let truth_dir = PathBuf::from(&dir).join("masks");
    let mut names: Vec<String> = std::fs::read_dir(&truth_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png"))
        .collect();
    names.sort();
    names
        .into_iter()
        .filter_map(|name| {
            let truth = load_silhouette(truth_dir.join(&name), &MaskConfig::default()).ok()?;
            let used = load_silhouette(masks.join(&name), &MaskConfig::default())
                .unwrap_or_else(|_| Mask::new(truth.width(), truth.height()));
            let differing = used.as_slice().iter().zip(truth.as_slice()).filter(|(a, b)| a != b).count();
            Some(FrameMask { iou: iou(&used, &truth), differing, name })
        })
        .collect()
}

fn mask_ious(seq: &str, extra: &[&str]) -> Vec<f64> {
    frame_masks(seq, extra).iter().map(|f| f.iou).collect()
}

fn background_flags(seq: &str) -> Vec<String> {
    if seq == "bg_median" {
        vec!["--segment".into(), "background".into(), "--background-frames".into(), MEDIAN_FRAMES.into()]
    } else {
        let bg = fixture(&format!("camera/{seq}/background.png"));
        vec!["--segment".into(), "background".into(), "--background".into(), bg]
    }
}

#[test]
fn background_difference_masks_match_the_rendered_silhouettes() {
    for seq in BACKGROUND_SEQUENCES {
        let flags = background_flags(seq);
        let flags: Vec<&str> = flags.iter().map(String::as_str).collect();
        let ious = mask_ious(seq, &flags);
        let worst = ious.iter().copied().fold(1.0, f64::min);
        eprintln!("background {seq}: IoU median {:.4}, min {worst:.4} over {} frames", median(&ious), ious.len());
        assert!(ious.len() >= 8, "{seq}: {} frames with a hand", ious.len());
        assert!(worst >= MIN_IOU, "{seq}: IoU {ious:?}");
    }
}

#[test]
fn skin_masks_match_the_rendered_silhouettes_and_adaptation_follows_a_drifting_tone() {
    for seq in SKIN_SEQUENCES {
        let ious = mask_ious(seq, &["--segment", "skin"]);
        let worst = ious.iter().copied().fold(1.0, f64::min);
        eprintln!("skin {seq}: IoU median {:.4}, min {worst:.4} over {} frames", median(&ious), ious.len());
        assert!(worst >= MIN_IOU, "{seq}: IoU {ious:?}");
    }
    // Without adaptation the default model loses the hand as its tone leaves it.
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("fixed_skin.toml");
    std::fs::write(&config, "[mask.skin]\nadapt = false\n").unwrap();
    let fixed = mask_ious("skin_drift", &["--segment", "skin", "--config", config.to_str().unwrap()]);
    let last = *fixed.last().unwrap();
    eprintln!("skin skin_drift without adaptation: IoU first {:.4}, last {last:.4}", fixed[0]);
    assert!(fixed[0] >= MIN_IOU && last < MIN_IOU, "IoU without adaptation {fixed:?}");
}

/// The final worst s·r error (px) of every sequence of a `bench --json` report, by name.
fn final_worst(report: &Value) -> Vec<(String, f64)> {
    report["sequences"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (s["name"].as_str().unwrap().to_string(), s["final_worst_px"].as_f64().unwrap()))
        .collect()
}

/// A copy of a sequence's rendered silhouettes (`masks/` and their truth) into `dst` with,
/// in each frame, as many boundary pixels turned to background as `differing` names for it
/// (frames not named keep theirs), chosen by a seeded hash: the binary path's own track
/// under silhouette errors of the colour path's size, at random places.
fn perturbed_silhouettes(seq: &str, dst: &Path, differing: &[(String, usize)], seed: u64) {
    let src = PathBuf::from(fixture(&format!("camera/{seq}/masks")));
    std::fs::create_dir_all(dst).unwrap();
    std::fs::copy(src.join("truth.jsonl"), dst.join("truth.jsonl")).unwrap();
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if !name.ends_with(".png") {
            continue;
        }
        let count = differing.iter().find(|(n, _)| *n == name).map_or(0, |(_, c)| *c);
        let mut mask = Mask::from_gray_image(&image::open(&path).unwrap().to_luma8());
        let boundary: Vec<(u32, u32)> = (0..mask.height())
            .flat_map(|j| (0..mask.width()).map(move |i| (i, j)))
            .filter(|&(i, j)| {
                let (i, j) = (i as i32, j as i32);
                mask.get(i, j) && [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|(di, dj)| !mask.get(i + di, j + dj))
            })
            .collect();
        let mut state = seed.wrapping_add(boundary.len() as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        for _ in 0..count.min(boundary.len()) {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            let (i, j) = boundary[(state >> 33) as usize % boundary.len()];
            mask.set(i, j, false);
        }
        mask.to_gray_image().save(dst.join(&name)).unwrap();
    }
}

#[test]
fn tracks_from_colour_frames_end_near_tracks_from_the_silhouettes() {
    // `bench` finds each colour sequence (its background.png makes `auto` background
    // difference; bg_median has none, and takes the median that `--background-frames`
    // asks for) and its `masks/` (2-level: thresholded).
    let root = fixture("camera");
    let report = bench_json(&[root.as_str(), "--background-frames", MEDIAN_FRAMES]);
    let worst = final_worst(&report);
    let of = |name: &str| worst.iter().find(|(n, _)| n == name).map(|(_, w)| *w).unwrap();
    let colour: Vec<f64> = BACKGROUND_SEQUENCES.iter().map(|s| (of(s) - of(&format!("{s}/masks"))).abs()).collect();
    // The binary path's own sensitivity: in each frame as many boundary pixels removed as
    // the colour path's mask differs by, at random places; two draws.
    let tmp = tempfile::tempdir().unwrap();
    let mut own = Vec::new();
    for seed in [1, 2] {
        for seq in BACKGROUND_SEQUENCES {
            let flags = background_flags(seq);
            let flags: Vec<&str> = flags.iter().map(String::as_str).collect();
            let frames = frame_masks(seq, &flags);
            // The allowance grows with the masks' errors: it holds only for masks within the
            // acceptance bound.
            assert!(frames.iter().all(|f| f.iou >= MIN_IOU), "{seq}: a mask below IoU {MIN_IOU}");
            let differing: Vec<(String, usize)> = frames.into_iter().map(|f| (f.name, f.differing)).collect();
            perturbed_silhouettes(seq, &tmp.path().join(format!("draw{seed}")).join(seq), &differing, seed);
        }
        let perturbed = final_worst(&bench_json(&[tmp.path().join(format!("draw{seed}")).to_str().unwrap()]));
        own.extend(perturbed.iter().map(|(n, w)| (w - of(&format!("{n}/masks"))).abs()));
    }
    let (own_median, own_max) = (median(&own), own.iter().copied().fold(0.0, f64::max));
    let (m, max) = (median(&colour), colour.iter().copied().fold(0.0, f64::max));
    eprintln!(
        "colour vs silhouettes: |Δ final worst s·r| median {m:.2} px, max {max:.2} px ({colour:.2?}); \
         the same number of random boundary pixels: median {own_median:.2} px, max {own_max:.2} px ({own:.2?})"
    );
    // The acceptance bounds: median 1 px, none beyond 3 px. The track's own spread under
    // silhouette errors of the same size at random places is in the message, to tell a
    // colour-path fault from the tracker's own sensitivity.
    assert!(m <= 1.0, "median |Δ| {m:.2} px, own spread {own_median:.2} px: {colour:?}");
    assert!(max <= 3.0, "largest |Δ| {max:.2} px, own spread {own_max:.2} px: {colour:?}");
}

#[test]
fn background_errors_name_the_file_and_the_sizes() {
    let seq = fixture("camera/bg_rocket");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("t.jsonl");
    let out = out.to_str().unwrap();
    let missing = tmp.path().join("nothing.png");
    let o = run(&["track", &seq, "--out", out, "--segment", "background", "--background", missing.to_str().unwrap()]);
    assert_failure(&o, &["background", "nothing.png"]);
    let small = fixture("two_finger/frame_0000.png");
    let other = tmp.path().join("small.png");
    image::GrayImage::new(64, 48).save(&other).unwrap();
    let o = run(&["track", &seq, "--out", out, "--background", other.to_str().unwrap()]);
    assert_failure(&o, &["64x48", "320x240"]);
    let o = run(&["track", &small, "--out", out, "--segment", "background", "--background-frames", "3"]);
    assert_failure(&o, &["median of the first 3 frames", "only 1"]);
    let o = run(&["track", &small, "--out", out, "--segment", "background"]);
    assert_failure(&o, &["needs a background"]);
}
