//! Golden fixtures: PNG files in `fixtures/vision/` with their truth in JSON beside them,
//! through the whole path `load_silhouette` → `features_from_mask`.
//!
//! Tolerances: the right number of fingers in left-to-right order, every fingertip within
//! 1.5 px, every axis angle within 1.5°, the wrist (when a forearm shows) within 3 px.
//!
//! Regenerate the files (drawn by `handfit_vision::sketch`) with
//! `REGENERATE=1 cargo test -p handfit-vision --test golden`.

mod common;

use std::path::PathBuf;

use common::{angle_error_deg, Scenario};
use handfit_vision::sketch::gray_from_mask;
use handfit_vision::{features_from_mask, load_silhouette, FeatureConfig, MaskConfig};
use nalgebra::Point2;
use serde_json::{json, Value};

/// How a fixture's pixels are written.
#[derive(Clone, Copy)]
enum Encoding {
    /// 8-bit gray, bright hand.
    Gray8,
    /// 16-bit gray, dark hand on a bright background.
    Gray16Dark,
    /// 8-bit RGB, skin-coloured hand on a blue background.
    Rgb8,
}

fn fixtures() -> Vec<(&'static str, Scenario, Encoding)> {
    vec![
        ("five_fingers_forearm", Scenario::open("", -80.0, 30.0, true, true, Some(7)), Encoding::Gray8),
        ("four_fingers_no_arm", Scenario::open("", -95.0, 28.0, false, false, None), Encoding::Gray16Dark),
        ("two_thin_fingers", Scenario::thin("", -100.0, 5.0, Some(8)), Encoding::Rgb8),
    ]
}

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/vision")
}

fn write_fixture(name: &str, scenario: &Scenario, encoding: Encoding) {
    let mask = match &scenario.damage {
        Some(d) => handfit_vision::sketch::degrade(&scenario.sketch.mask(), d),
        None => scenario.sketch.mask(),
    };
    let (w, h) = (mask.width(), mask.height());
    let gray = gray_from_mask(&mask, 205, 45, 25, 11).expect("gray");
    let path = dir().join(format!("{name}.png"));
    match encoding {
        Encoding::Gray8 => {
            let raw: Vec<u8> = gray.luma().iter().map(|&v| v as u8).collect();
            image::GrayImage::from_raw(w, h, raw).expect("size").save(&path).expect("write png");
        }
        Encoding::Gray16Dark => {
            let raw: Vec<u16> = gray.luma().iter().map(|&v| (255 - v) * 257).collect();
            image::ImageBuffer::<image::Luma<u16>, _>::from_raw(w, h, raw)
                .expect("size")
                .save(&path)
                .expect("write png");
        }
        Encoding::Rgb8 => {
            let img = image::RgbImage::from_fn(w, h, |i, j| {
                let v = gray.luma()[(j * w + i) as usize] as f64 / 255.0;
                let mix = |a: f64, b: f64| (a + (b - a) * v).round().clamp(0.0, 255.0) as u8;
                image::Rgb([mix(30.0, 235.0), mix(60.0, 190.0), mix(150.0, 160.0)])
            });
            img.save(&path).expect("write png");
        }
    }
    let t = scenario.sketch.truth();
    let p = |q: Point2<f64>| json!([q.x, q.y]);
    let truth = json!({
        "generator": "crates/handfit-vision/tests/golden.rs (REGENERATE=1)",
        "width": w,
        "height": h,
        "palm_centre": p(t.palm_centre),
        "palm_radius": t.palm_radius,
        "fingertips": t.fingertips.iter().map(|&q| p(q)).collect::<Vec<_>>(),
        "finger_axes": t.finger_axes.iter().map(|a| json!({"alpha": a.alpha, "rho": a.rho})).collect::<Vec<_>>(),
        "wrist": t.wrist.map(p),
        "palm_edges": t.palm_edges.iter().map(|a| json!({"alpha": a.alpha, "rho": a.rho})).collect::<Vec<_>>(),
    });
    let text = serde_json::to_string_pretty(&truth).expect("json") + "\n";
    std::fs::write(dir().join(format!("{name}.json")), text).expect("write json");
}

fn point(v: &Value) -> Point2<f64> {
    Point2::new(v[0].as_f64().expect("u"), v[1].as_f64().expect("v"))
}

#[test]
fn golden_fixtures_through_the_whole_path() {
    let regenerate = std::env::var("REGENERATE").is_ok_and(|v| v == "1");
    for (name, scenario, encoding) in fixtures() {
        if regenerate {
            write_fixture(name, &scenario, encoding);
        }
        let truth: Value =
            serde_json::from_str(&std::fs::read_to_string(dir().join(format!("{name}.json"))).expect("truth json"))
                .expect("valid json");
        let mask = load_silhouette(dir().join(format!("{name}.png")), &MaskConfig::default()).expect("silhouette");
        let f = features_from_mask(&mask, &FeatureConfig::default()).expect("features");
        let tips: Vec<Point2<f64>> = truth["fingertips"].as_array().expect("tips").iter().map(point).collect();
        assert_eq!(f.protrusions.len(), tips.len(), "{name}: fingers");
        for (k, (prot, tip)) in f.protrusions.iter().zip(&tips).enumerate() {
            let err = (prot.tip - tip).norm();
            let alpha = truth["finger_axes"][k]["alpha"].as_f64().expect("alpha");
            let angle = angle_error_deg(prot.axis.alpha, alpha);
            println!("{name} finger {k}: tip {err:.2} px, angle {angle:.2}°");
            assert!(err <= 1.5, "{name} finger {k}: tip error {err}");
            assert!(angle <= 1.5, "{name} finger {k}: angle error {angle}");
        }
        if let Some(w) = truth["wrist"].as_array() {
            let w = point(&Value::Array(w.clone()));
            let found = f.wrist.expect("wrist");
            let err = (found.point - w).norm();
            println!("{name} wrist: {err:.2} px ({:?})", found.source);
            assert!(err <= 3.0, "{name}: wrist error {err}");
        }
    }
}
