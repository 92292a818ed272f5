//! Bytes → PNG decode → silhouette mask → features: any input is an `Ok` or a typed
//! `VisionError`, never a panic, an abort or an unbounded allocation.
#![no_main]

use handfit_vision::{decode_png, features_from_mask, mask_from_image, FeatureConfig, MaskConfig};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(image) = decode_png(data) else { return };
    let Ok(mask) = mask_from_image(&image, &MaskConfig::default()) else { return };
    let _ = features_from_mask(&mask, &FeatureConfig::default());
});
