//! handfit-vision (under construction)
#![forbid(unsafe_code)]
#![deny(missing_docs)]

mod error;
pub mod features;
pub mod fit;
pub mod geometry;
mod load;
pub mod mask;
pub mod sketch;

pub use error::{Result, VisionError};
pub use features::{
    features_from_mask, fit_axis_between, FeatureConfig, Features, Palm, PalmEdge, Protrusion, Side, Wrist, WristSource,
};
pub use fit::{fit_line, LineFit, LineParams};
pub use load::{
    decode_png, load_png, BitDepth, DecodedImage, MAX_ALLOC_BYTES, MAX_FILE_BYTES, MAX_HEIGHT, MAX_WIDTH,
    MEMORY_ORIGIN, MIN_HEIGHT, MIN_WIDTH,
};
pub use mask::{load_silhouette, mask_from_image, Mask, MaskConfig};
