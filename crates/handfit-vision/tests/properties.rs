//! Property tests: random masks, images and bytes never panic, and what comes out keeps
//! its invariants.

use handfit_vision::geometry::{is_closed_chain, signed_area2};
use handfit_vision::{
    decode_png, features_from_mask, mask_from_image, DecodedImage, FeatureConfig, Mask, MaskConfig, VisionError,
};
use nalgebra::Point2;
use proptest::prelude::*;

// The mask strategies, shared with the crate's unit tests.
#[path = "../src/testing.rs"]
#[allow(dead_code)]
mod testing;

fn finite(p: Point2<f64>) -> bool {
    p.x.is_finite() && p.y.is_finite()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 160, ..ProptestConfig::default() })]

    #[test]
    fn features_of_random_masks_keep_their_invariants(mask in testing::masks(testing::MaskSpace::scenes())) {
        let (w, h) = (f64::from(mask.width()), f64::from(mask.height()));
        match features_from_mask(&mask, &FeatureConfig::default()) {
            Err(VisionError::NoForeground { .. } | VisionError::PalmTooSmall { .. }) => {}
            Err(other) => prop_assert!(false, "unexpected error {other}"),
            Ok(f) => {
                let c = f.contour.pixels();
                prop_assert!(!c.is_empty());
                prop_assert!(is_closed_chain(c), "contour not closed");
                prop_assert!(signed_area2(c) >= 0, "contour not clockwise");
                prop_assert!(c.iter().all(|&p| mask.at(p)), "contour off the mask");
                prop_assert!(f.hull.windows(2).all(|k| k[0] < k[1]) && f.hull.iter().all(|&k| k < c.len()));
                prop_assert!(f.valleys.iter().all(|d| d.depth > 0.0 && d.far < c.len()));
                prop_assert!(f.palm.radius >= 0.0 && f.palm.radius.is_finite());
                prop_assert!(mask.contains(f.palm.centre), "palm centre off the mask: {:?}", f.palm);
                for p in &f.protrusions {
                    prop_assert!(finite(p.tip) && finite(p.base));
                    prop_assert!((-1.0..=w + 1.0).contains(&p.tip.x) && (-1.0..=h + 1.0).contains(&p.tip.y));
                    prop_assert!(p.width > 0.0 && p.length >= 0.0 && p.length.is_finite());
                    prop_assert!(p.axis.alpha > -std::f64::consts::PI && p.axis.alpha <= std::f64::consts::PI);
                    prop_assert!(p.axis.sigma_alpha.is_finite() && p.axis.sigma_alpha >= 0.0);
                    prop_assert!(p.axis.sigma_rho.is_finite() && p.axis.sigma_rho >= 0.0);
                    prop_assert!(p.direction().dot(&(p.tip - p.base)) >= -1e-9, "axis not directed base → tip");
                    prop_assert!(p.base_sample <= p.samples.len());
                }
                if let Some(wr) = &f.wrist {
                    prop_assert!(finite(wr.point) && (wr.direction.norm() - 1.0).abs() < 1e-9);
                }
                for e in &f.palm_edges {
                    prop_assert!(e.line.sigma_alpha.is_finite() && finite(e.from) && finite(e.to));
                }
            }
        }
    }

    #[test]
    fn masks_from_random_images_do_not_panic(
        w in 16u32..64, h in 16u32..64, seed in any::<u64>(), levels in 1u16..256, alpha in any::<bool>(),
    ) {
        let mut rng = handfit_vision::sketch::SplitMix64::new(seed);
        let n = (w * h) as usize;
        let luma: Vec<u16> = (0..n).map(|_| rng.below(u32::from(levels)) as u16).collect();
        let a = alpha.then(|| (0..n).map(|_| rng.below(256) as u16).collect());
        let img = DecodedImage::new("random", w, h, handfit_vision::BitDepth::Eight, luma, a).expect("valid");
        match mask_from_image(&img, &MaskConfig::default()) {
            Ok(m) => prop_assert!(m.count() > 0 && m.count() < n),
            Err(e) => prop_assert!(matches!(e, VisionError::NoForeground { .. } | VisionError::AllForeground { .. }), "{e}"),
        }
    }

    #[test]
    fn random_bytes_never_panic_the_decoder(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let _ = decode_png(&bytes);
    }

    #[test]
    fn corrupted_pngs_never_panic_the_pipeline(flips in prop::collection::vec((0usize..400, any::<u8>()), 1..6)) {
        let mut bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/vision/two_thin_fingers.png"))
            .expect("golden fixture");
        for (at, v) in flips {
            let k = at % bytes.len();
            bytes[k] ^= v;
        }
        if let Ok(img) = decode_png(&bytes) {
            if let Ok(m) = mask_from_image(&img, &MaskConfig::default()) {
                let _ = features_from_mask(&m, &FeatureConfig::default());
            }
        }
    }
}
