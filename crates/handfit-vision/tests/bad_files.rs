//! Every error path of loading, on the real bad files in `fixtures/bad/` (regenerate them
//! with `python3 fixtures/bad/make_bad.py`).

use std::path::PathBuf;

use handfit_vision::{load_png, load_silhouette, MaskConfig, VisionError};

fn bad(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/bad").join(name)
}

/// Loads `name` as a silhouette, expects an error naming the file, and returns it.
fn error_of(name: &str) -> VisionError {
    let path = bad(name);
    let err = load_silhouette(&path, &MaskConfig::default()).expect_err(name);
    let message = err.to_string();
    assert!(message.contains(name), "the message names the file: {message}");
    println!("{name}: {message}");
    err
}

#[test]
fn empty_file() {
    assert!(matches!(error_of("empty.png"), VisionError::EmptyFile { .. }));
}

#[test]
fn truncated_png() {
    assert!(matches!(error_of("truncated.png"), VisionError::Truncated { .. }));
}

#[test]
fn jpeg_renamed_png() {
    assert!(matches!(error_of("jpeg_renamed.png"), VisionError::NotPng { kind: Some("JPEG"), .. }));
}

#[test]
fn one_pixel_image() {
    assert!(matches!(error_of("tiny_1x1.png"), VisionError::TooSmall { width: 1, height: 1, .. }));
}

#[test]
fn all_black_image() {
    // It decodes; there is just no hand in it.
    assert!(load_png(bad("all_black.png")).is_ok());
    assert!(matches!(error_of("all_black.png"), VisionError::NoForeground { .. }));
}

#[test]
fn all_white_image() {
    assert!(matches!(error_of("all_white.png"), VisionError::AllForeground { .. }));
}

#[test]
fn header_claiming_100000_squared_is_refused_before_allocating() {
    match error_of("huge_header.png") {
        VisionError::TooLarge { width, height, max_width, max_height, .. } => {
            assert_eq!((width, height), (100_000, 100_000));
            assert!(max_width < width && max_height < height);
        }
        other => panic!("expected TooLarge, got {other:?}"),
    }
}

#[test]
fn missing_file() {
    let err = load_png(bad("no_such_file.png")).expect_err("missing");
    assert!(matches!(err, VisionError::Io { .. }));
    assert!(err.to_string().contains("no_such_file.png"), "{err}");
}

#[test]
fn header_within_the_size_limit_but_too_big_to_decode() {
    // 8000 x 8000 RGBA at 16 bit would take 512 MB: the decoder's allocation limit stops it.
    match error_of("alloc_limit.png") {
        VisionError::AllocationLimit { width: 8000, height: 8000, limit, .. } => {
            assert_eq!(limit, handfit_vision::MAX_ALLOC_BYTES);
        }
        other => panic!("expected AllocationLimit, got {other:?}"),
    }
}
