//! Proptest strategies for masks, shared by this crate's unit tests (`crate::testing`) and
//! its property tests (`tests/properties.rs` includes this file): blobs (ellipses and thick
//! segments) with salt-and-pepper noise.
//!
//! The file names only `super::Mask`, which both includers provide.

use std::ops::Range;

use proptest::prelude::*;

use super::Mask;

/// A blob: an ellipse (centre, semi-axes, angle) or a thick segment.
#[derive(Debug, Clone)]
pub enum Blob {
    /// Centre `c`, semi-axes `a` (along `angle`) and `b`, px.
    Ellipse { c: (f64, f64), a: f64, b: f64, angle: f64 },
    /// The points within `half_width` of the segment `p`–`q`, px.
    Bar { p: (f64, f64), q: (f64, f64), half_width: f64 },
}

impl Blob {
    /// Whether the point `(u, v)` is inside.
    pub fn contains(&self, u: f64, v: f64) -> bool {
        match *self {
            Blob::Ellipse { c, a, b, angle } => {
                let (s, co) = angle.sin_cos();
                let (du, dv) = (u - c.0, v - c.1);
                let (x, y) = (co * du + s * dv, -s * du + co * dv);
                (x / a).powi(2) + (y / b).powi(2) <= 1.0
            }
            Blob::Bar { p, q, half_width } => {
                let (dx, dy) = (q.0 - p.0, q.1 - p.1);
                let len2 = (dx * dx + dy * dy).max(1e-9);
                let t = (((u - p.0) * dx + (v - p.1) * dy) / len2).clamp(0.0, 1.0);
                let (ex, ey) = (u - p.0 - t * dx, v - p.1 - t * dy);
                ex * ex + ey * ey <= half_width * half_width
            }
        }
    }
}

/// Strategy: a blob on a `w × h` px image (centres and ends on the image, semi-axes up to
/// half its size, bars 1–12 px thick).
pub fn blob(w: f64, h: f64) -> impl Strategy<Value = Blob> {
    let (aw, ah) = ((w / 2.0).max(1.5), (h / 2.0).max(1.5));
    prop_oneof![
        (0.0..w, 0.0..h, 1.0..aw, 1.0..ah, -3.2..3.2f64).prop_map(|(u, v, a, b, angle)| Blob::Ellipse {
            c: (u, v),
            a,
            b,
            angle
        }),
        (0.0..w, 0.0..h, 0.0..w, 0.0..h, 0.5..6.0f64).prop_map(|(pu, pv, qu, qv, half_width)| Blob::Bar {
            p: (pu, pv),
            q: (qu, qv),
            half_width
        }),
    ]
}

/// Which masks [`masks`] draws.
#[derive(Debug, Clone)]
pub struct MaskSpace {
    /// Width range (px).
    pub width: Range<u32>,
    /// Height range (px).
    pub height: Range<u32>,
    /// How many blobs.
    pub blobs: Range<usize>,
    /// The probability that a pixel is flipped.
    pub noise: Range<f64>,
}

impl MaskSpace {
    /// Hand-sized scenes for the features: 16–95 px, 1–5 blobs, up to 8 % of the pixels
    /// flipped.
    pub fn scenes() -> Self {
        MaskSpace { width: 16..96, height: 16..96, blobs: 1..6, noise: 0.0..0.08 }
    }

    /// Small masks for the mask passes' criteria: 1–40 × 1–30 px, 0–2 blobs, up to half
    /// the pixels flipped.
    pub fn small() -> Self {
        MaskSpace { width: 1..41, height: 1..31, blobs: 0..3, noise: 0.0..0.5 }
    }
}

/// Strategy: masks of `space`, each pixel (centre) inside a blob, flipped with the drawn
/// probability.
pub fn masks(space: MaskSpace) -> impl Strategy<Value = Mask> {
    let MaskSpace { width, height, blobs, noise } = space;
    (width, height, noise)
        .prop_flat_map(move |(w, h, p)| {
            let n = (w * h) as usize;
            (
                Just((w, h)),
                prop::collection::vec(blob(f64::from(w), f64::from(h)), blobs.clone()),
                prop::collection::vec(prop::bool::weighted(p), n),
            )
        })
        .prop_map(|((w, h), blobs, flips)| {
            Mask::from_fn(w, h, |i, j| {
                let (u, v) = (f64::from(i) + 0.5, f64::from(j) + 0.5);
                blobs.iter().any(|b| b.contains(u, v)) ^ flips[(j * w + i) as usize]
            })
        })
}

/// Strategy: [`MaskSpace::small`] masks, and now and then an empty or a full one.
pub fn small_masks() -> impl Strategy<Value = Mask> {
    prop_oneof![
        1 => Just(Mask::new(7, 5)),
        1 => Just(Mask::from_fn(7, 5, |_, _| true)),
        10 => masks(MaskSpace::small()),
    ]
}
