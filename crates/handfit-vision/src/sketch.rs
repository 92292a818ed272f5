//! Procedurally drawn hand silhouettes with known truth, for tests and benchmarks.
//!
//! The style is deliberately unlike the model renderer's boxes and capsules: a
//! superelliptic palm, fingers that taper to rounded tips at given angles, an optional
//! thumb, an optional forearm that widens away from the wrist and leaves the image —
//! so features are not tuned to the renderer's own shapes. [`degrade`] adds the usual
//! damage (boundary noise, specks, small holes). Pixel (i, j) is foreground when its
//! centre (i + 0.5, j + 0.5) lies in the shape.

use nalgebra::{Point2, Vector2};

use crate::fit::LineParams;
use crate::geometry::perp;
use crate::load::{DecodedImage, MEMORY_ORIGIN};
use crate::mask::Mask;
use crate::Result;

/// One finger, in the hand frame of its [`HandSketch`] (x from the palm centre toward
/// the knuckles, z across, toward the viewer's right looking along x on screen).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerSketch {
    /// Base point along x from the palm centre, px (inside the palm, so the finger grows
    /// out of it).
    pub base_x: f64,
    /// Base point along z, px.
    pub base_z: f64,
    /// Direction relative to the hand's x axis, rad, positive toward +z.
    pub angle: f64,
    /// From the base point to the tip of the rounded cap, px.
    pub length: f64,
    /// Width at the base point, px.
    pub base_width: f64,
    /// Width at the cap (the cap's diameter), px.
    pub tip_width: f64,
}

/// A forearm below the palm, along −x, leaving the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForearmSketch {
    /// Width at the wrist (the narrowest place), px; less than the palm's width.
    pub wrist_width: f64,
    /// Width gained per px of distance from the wrist.
    pub widening: f64,
}

/// A hand drawn from a superelliptic palm, tapering fingers and an optional forearm.
#[derive(Debug, Clone, PartialEq)]
pub struct HandSketch {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Palm centre (u, v), px.
    pub centre: Point2<f64>,
    /// Image direction of the hand's x axis (wrist → knuckles), rad, `atan2(v, u)`.
    pub angle: f64,
    /// Palm half-length along x, px.
    pub half_length: f64,
    /// Palm half-width along z, px; at most `half_length`, so the palm radius is this.
    pub half_width: f64,
    /// Superellipse exponent of the palm outline (2: ellipse; larger: squarer).
    pub exponent: f64,
    /// Fingers (and thumb).
    pub fingers: Vec<FingerSketch>,
    /// Optional forearm.
    pub forearm: Option<ForearmSketch>,
}

/// What a [`HandSketch`] really is.
#[derive(Debug, Clone, PartialEq)]
pub struct SketchTruth {
    /// Palm centre, px.
    pub palm_centre: Point2<f64>,
    /// Palm radius (the palm's half-width), px.
    pub palm_radius: f64,
    /// Fingertips (the caps' far ends), in the order of [`HandSketch::fingers`].
    pub fingertips: Vec<Point2<f64>>,
    /// Finger axes, directed base → tip.
    pub finger_axes: Vec<LineParams>,
    /// The wrist: centre of the narrowest cross-section, with a forearm.
    pub wrist: Option<Point2<f64>>,
    /// The palm's long edges (the tangents at z = ∓half_width), left then right, directed
    /// along x.
    pub palm_edges: [LineParams; 2],
}

impl HandSketch {
    /// An open right-or-left hand (it is a silhouette) with four spread fingers, an
    /// optional thumb on the −z side and an optional forearm, its size set by
    /// `palm_radius` (px; the fingers are about 0.42 of it wide).
    pub fn open_hand(
        width: u32,
        height: u32,
        centre: Point2<f64>,
        angle: f64,
        palm_radius: f64,
        thumb: bool,
        forearm: bool,
    ) -> Self {
        let k = palm_radius / 34.0;
        let b = palm_radius;
        let a = 1.24 * b;
        let mut fingers: Vec<FingerSketch> = [
            (-0.66, -14.0, 52.0, 15.0, 11.0),
            (-0.22, -4.0, 60.0, 15.5, 11.5),
            (0.22, 5.0, 57.0, 15.0, 11.0),
            (0.66, 15.0, 45.0, 13.0, 9.5),
        ]
        .iter()
        .map(|&(z, deg, len, bw, tw)| FingerSketch {
            base_x: 0.8 * a,
            base_z: z * b,
            angle: f64::to_radians(deg),
            length: len * k,
            base_width: bw * k,
            tip_width: tw * k,
        })
        .collect();
        if thumb {
            fingers.insert(
                0,
                FingerSketch {
                    base_x: -0.15 * a,
                    base_z: -0.8 * b,
                    angle: f64::to_radians(-58.0),
                    length: 50.0 * k,
                    base_width: 20.0 * k,
                    tip_width: 14.0 * k,
                },
            );
        }
        Self {
            width,
            height,
            centre,
            angle,
            half_length: a,
            half_width: b,
            exponent: 4.0,
            fingers,
            forearm: forearm.then_some(ForearmSketch { wrist_width: 1.56 * b, widening: 0.08 }),
        }
    }

    fn axes(&self) -> (Vector2<f64>, Vector2<f64>) {
        let x = Vector2::new(self.angle.cos(), self.angle.sin());
        (x, perp(x))
    }

    fn finger_frame(&self, f: &FingerSketch) -> (Point2<f64>, Vector2<f64>) {
        let (x, z) = self.axes();
        let base = self.centre + x * f.base_x + z * f.base_z;
        (base, x * f.angle.cos() + z * f.angle.sin())
    }

    /// Where the palm's half-width equals half the wrist width (x < 0), px from the centre.
    fn wrist_x(&self, arm: &ForearmSketch) -> f64 {
        let ratio = (0.5 * arm.wrist_width / self.half_width).clamp(0.0, 1.0);
        -self.half_length * (1.0 - ratio.powf(self.exponent)).powf(1.0 / self.exponent)
    }

    /// Whether the point `p` (u, v) lies in the hand.
    pub fn contains(&self, p: Point2<f64>) -> bool {
        let (xa, za) = self.axes();
        let d = p - self.centre;
        let (x, z) = (d.dot(&xa), d.dot(&za));
        let e = self.exponent;
        if (x / self.half_length).abs().powf(e) + (z / self.half_width).abs().powf(e) <= 1.0 {
            return true;
        }
        if let Some(arm) = &self.forearm {
            let xw = self.wrist_x(arm);
            if x <= xw && z.abs() <= 0.5 * arm.wrist_width + 0.5 * arm.widening * (xw - x) {
                return true;
            }
        }
        self.fingers.iter().any(|f| {
            let (base, u) = self.finger_frame(f);
            let cap_centre = f.length - 0.5 * f.tip_width;
            let q = p - base;
            let (t, o) = (q.dot(&u), q.dot(&perp(u)));
            let w = f.base_width + (f.tip_width - f.base_width) * (t / cap_centre);
            ((0.0..=cap_centre).contains(&t) && o.abs() <= 0.5 * w) || (q - u * cap_centre).norm() <= 0.5 * f.tip_width
        })
    }

    /// The sketch as a mask.
    pub fn mask(&self) -> Mask {
        Mask::from_fn(self.width, self.height, |i, j| {
            self.contains(Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5))
        })
    }

    /// The truth.
    pub fn truth(&self) -> SketchTruth {
        let (x, z) = self.axes();
        let mut fingertips = Vec::new();
        let mut finger_axes = Vec::new();
        for f in &self.fingers {
            let (base, u) = self.finger_frame(f);
            fingertips.push(base + u * f.length);
            finger_axes.push(LineParams::through(base, u));
        }
        SketchTruth {
            palm_centre: self.centre,
            palm_radius: self.half_width,
            fingertips,
            finger_axes,
            wrist: self.forearm.as_ref().map(|arm| self.centre + x * self.wrist_x(arm)),
            palm_edges: [
                LineParams::through(self.centre - z * self.half_width, x),
                LineParams::through(self.centre + z * self.half_width, x),
            ],
        }
    }
}

/// Damage applied by [`degrade`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Degradation {
    /// Probability that a boundary pixel (one with a 4-neighbour of the other value) flips.
    pub boundary_flip: f64,
    /// Number of isolated foreground specks scattered over the background.
    pub specks: usize,
    /// Number of small holes punched into the foreground (away from its edge).
    pub holes: usize,
    /// Hole radius, px.
    pub hole_radius: f64,
    /// Random seed.
    pub seed: u64,
}

impl Default for Degradation {
    fn default() -> Self {
        Self { boundary_flip: 0.3, specks: 25, holes: 4, hole_radius: 1.5, seed: 1 }
    }
}

/// A small deterministic generator (SplitMix64, Steele, Lea & Flood 2014), the stream of
/// every seeded degradation and noisy gray image here.
///
/// Kept rather than `rand`'s: the committed benchmark silhouettes (`fixtures/bench`, checked
/// pixel for pixel against [`degrade`]'s output by the benchmark's setup) and the golden
/// fixtures (`fixtures/vision`, drawn by [`degrade`] and [`gray_from_mask`]) are this stream's
/// products, and `rand`'s `StdRng` and `SmallRng` are documented as not reproducible across
/// `rand` releases, so they could not back stored files; the reproducible generator `rand`
/// recommends instead (`rand_chacha`'s) would redraw every degraded frame and so every one of
/// those fixtures.
/// Criterion: `sketch::tests::split_mix64_is_the_reference_stream` (the reference
/// algorithm's first outputs for seed 0).
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in 0..n (0 for n = 0).
    pub fn below(&mut self, n: u32) -> u32 {
        if n == 0 {
            0
        } else {
            (self.next_u64() % u64::from(n)) as u32
        }
    }
}

/// `mask` with boundary noise, specks and holes (see [`Degradation`]).
pub fn degrade(mask: &Mask, d: &Degradation) -> Mask {
    let (w, h) = (mask.width(), mask.height());
    let mut rng = SplitMix64::new(d.seed);
    let mut out = mask.clone();
    for j in 0..h as i32 {
        for i in 0..w as i32 {
            let v = mask.get(i, j);
            let inside = |a: i32, b: i32| a >= 0 && b >= 0 && a < w as i32 && b < h as i32;
            let boundary = [(1, 0), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .any(|&(di, dj)| inside(i + di, j + dj) && mask.get(i + di, j + dj) != v);
            if boundary && rng.next_f64() < d.boundary_flip {
                out.set(i as u32, j as u32, !v);
            }
        }
    }
    let mut placed = 0;
    for _ in 0..d.specks * 20 {
        if placed == d.specks {
            break;
        }
        let (i, j) = (rng.below(w) as i32, rng.below(h) as i32);
        let clear = (-3..=3).all(|a| (-3..=3).all(|b| !mask.get(i + a, j + b)));
        if clear {
            out.set(i as u32, j as u32, true);
            placed += 1;
        }
    }
    let r = d.hole_radius;
    let reach = r.ceil() as i32 + 3;
    placed = 0;
    for _ in 0..d.holes * 200 {
        if placed == d.holes {
            break;
        }
        let (i, j) = (rng.below(w) as i32, rng.below(h) as i32);
        let deep = (-reach..=reach).all(|a| (-reach..=reach).all(|b| mask.get(i + a, j + b)));
        if !deep {
            continue;
        }
        for a in -reach..=reach {
            for b in -reach..=reach {
                if f64::from(a * a + b * b) <= r * r {
                    out.set((i + a) as u32, (j + b) as u32, false);
                }
            }
        }
        placed += 1;
    }
    out
}

/// An 8-bit gray image of `mask`: foreground `fg`, background `bg`, each pixel plus
/// uniform noise in ±`noise` (clamped to 0..=255).
///
/// # Errors
/// As [`DecodedImage::new`] (the mask is too small or too large for an image).
pub fn gray_from_mask(mask: &Mask, fg: u8, bg: u8, noise: u8, seed: u64) -> Result<DecodedImage> {
    let mut rng = SplitMix64::new(seed);
    let span = 2 * u32::from(noise) + 1;
    let data: Vec<u8> = mask
        .as_slice()
        .iter()
        .map(|&v| {
            let base = i32::from(if v { fg } else { bg });
            (base + rng.below(span) as i32 - i32::from(noise)).clamp(0, 255) as u8
        })
        .collect();
    DecodedImage::from_gray8(MEMORY_ORIGIN, mask.width(), mask.height(), &data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_mix64_is_the_reference_stream() {
        // The reference implementation's (splitmix64.c) first outputs from state 0.
        let mut rng = SplitMix64::new(0);
        assert_eq!(
            [rng.next_u64(), rng.next_u64(), rng.next_u64()],
            [0xE220_A839_7B1D_CDAF, 0x6E78_9E6A_A1B9_65F4, 0x06C4_5D18_8009_454F]
        );
        // Uniforms are the top 53 bits.
        let mut a = SplitMix64::new(7);
        let mut b = SplitMix64::new(7);
        assert_eq!(a.next_f64(), (b.next_u64() >> 11) as f64 / (1u64 << 53) as f64);
    }
}
