//! # handfit-vision
//!
//! From a PNG silhouette to the features the hand tracker observes (DESIGN.md §8):
//!
//! 1. [`load_png`] / [`decode_png`]: any PNG (gray, gray + alpha, RGB, RGBA, 8 or 16 bit)
//!    into a luminance plane and an optional alpha plane, under size and allocation
//!    limits ([`MAX_WIDTH`], [`MAX_HEIGHT`], [`MAX_ALLOC_BYTES`]; a header that claims a
//!    huge image is an error before anything is allocated) and a minimum size
//!    ([`MIN_WIDTH`] × [`MIN_HEIGHT`]).
//! 2. [`mask_from_image`]: threshold (Otsu or a given level; alpha when it carries the
//!    mask; bright, dark or automatic polarity) or, for colour frames, background
//!    difference or skin colour ([`mask::Segment`]; a [`mask::Segmenter`] carries the
//!    background and the adapting skin model over a sequence), clean-up, the largest
//!    connected component, holes filled → a [`Mask`]. [`load_silhouette`] does 1 and 2.
//! 3. [`features_from_mask`]: the outer [`Contour`](features::Contour), the palm
//!    ([`Palm`], the largest inscribed circle), the [`Wrist`] (the narrowing between palm
//!    and forearm where a forearm enters the image, else a documented fallback), the
//!    [`Protrusion`]s (finger candidates with tip, base, width, length and a
//!    total-least-squares axis (α, ρ) with its uncertainty) and the [`PalmEdge`]s.
//!    [`fit_axis_between`] fits the axis of the silhouette between any two points, for
//!    per-segment finger axes once the segments' cut points are known.
//! 4. [`rough::rough_pose`]: from the tracker's prediction, candidate poses rendered and
//!    matched against the silhouette; the best fixes which protrusion is which finger and
//!    where each finger is cut into segments ([`rough::Correspondence`]).
//! 5. [`assemble::observation_from_features`]: the observation record of DESIGN §4
//!    (wrist, fingertips, per-segment axes, palm lines) with per-entry stds; what is not
//!    found is missing.
//! 6. [`pipeline::Pipeline`]: all of it per frame with the tracker, streamed
//!    ([`pipeline::observe`] for one image, [`pipeline::track_pngs`] for files).
//!
//! [`render`] draws the model's silhouette (projected box palm, capsule links, optional
//! forearm) for the rough stage and for synthetic sequences ([`synthetic`]).
//!
//! ## Conventions
//! Image coordinates as DESIGN.md §2: origin at the top-left corner of the top-left
//! pixel, u to the right, v down, pixel (i, j) covering [i, i+1) × [j, j+1), so pixel
//! centres are at (i + 0.5, j + 0.5). Points are [`nalgebra::Point2`] with `x` = u and
//! `y` = v, in px; angles in radians. Lines are directed and given as (α, ρ) exactly as
//! DESIGN.md §4: α = atan2(z_v, z_u) of the direction z, ρ = (z_v p_u − z_u p_v) / |z|
//! for a point p on the line ([`LineParams`]).
//!
//! ## Example
//! A mask drawn in code — a round palm, three fingers pointing up, a forearm leaving the
//! bottom of the image — and its features:
//! ```
//! use handfit_vision::{features_from_mask, FeatureConfig, Mask, WristSource};
//!
//! let mask = Mask::from_fn(160, 120, |i, j| {
//!     let (u, v) = (f64::from(i) + 0.5, f64::from(j) + 0.5);
//!     let palm = (u - 80.0).powi(2) + (v - 70.0).powi(2) < 20.0f64.powi(2);
//!     let finger = |c: f64| (u - c).abs() < 4.0 && (20.0..60.0).contains(&v);
//!     let forearm = (u - 80.0).abs() < 14.0 && v > 80.0;
//!     palm || finger(66.0) || finger(80.0) || finger(94.0) || forearm
//! });
//! let features = features_from_mask(&mask, &FeatureConfig::default())?;
//!
//! // The palm: the largest inscribed circle, radius about 20 px around (80, 70).
//! assert!((features.palm.radius - 20.0).abs() < 1.0);
//! assert!((features.palm.centre.x - 80.0).abs() < 1.0);
//!
//! // Three fingers, left to right as seen from the wrist, each pointing up (α = −π/2)
//! // with its tip at v = 20.
//! assert_eq!(features.protrusions.len(), 3);
//! for (finger, u) in features.protrusions.iter().zip([66.0, 80.0, 94.0]) {
//!     assert!((finger.tip.x - u).abs() < 1.0 && (finger.tip.y - 20.0).abs() < 1.0);
//!     assert!((finger.axis.alpha + std::f64::consts::FRAC_PI_2).abs() < 0.02);
//!     assert!((finger.width - 8.0).abs() < 1.0);
//! }
//!
//! // The wrist: where the palm narrows into the 28 px forearm (v ≈ 84), not where the
//! // forearm is cut by the image border (v = 120).
//! let wrist = features.wrist.expect("a forearm enters the image");
//! assert_eq!(wrist.source, WristSource::ForearmNarrowing);
//! assert!((wrist.point.x - 80.0).abs() < 1.0 && (wrist.point.y - 84.0).abs() < 2.0);
//! # Ok::<(), handfit_vision::VisionError>(())
//! ```
//!
//! ## Errors
//! One error type, [`VisionError`]; every variant that concerns an input names it (the
//! file path, or [`MEMORY_ORIGIN`]) and carries the offending values.
#![forbid(unsafe_code)]
#![deny(missing_docs)]
// Library code returns errors and logs through `log`; unit tests may unwrap and print.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]
#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout))]

pub mod assemble;
mod error;
pub mod features;
pub mod fit;
pub mod geometry;
pub mod guided;
mod load;
pub mod mask;
pub mod outline;
pub mod pipeline;
pub mod render;
pub mod rough;
pub mod sketch;
pub mod stream;
pub mod synthetic;
// The mask strategies of this crate's tests (also included by `tests/properties.rs`).
#[cfg(test)]
#[allow(dead_code)]
mod testing;

pub use error::{Result, VisionError};
pub use features::{
    features_from_mask, fit_axis_between, FeatureConfig, Features, ForearmCut, Palm, PalmEdge, Protrusion, Side, Wrist,
    WristSource,
};
pub use fit::{fit_line, LineFit, LineParams};
pub use load::{
    check_frame_sizes, check_image_size, decode_png, load_png, png_file_size, BitDepth, DecodedImage, MAX_ALLOC_BYTES,
    MAX_FILE_BYTES, MAX_HEIGHT, MAX_WIDTH, MEMORY_ORIGIN, MIN_HEIGHT, MIN_WIDTH,
};
pub use mask::{load_silhouette, mask_from_image, Mask, MaskConfig};
