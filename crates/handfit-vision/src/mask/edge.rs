//! Soft edges of background difference: the boundary band classified by how much of each
//! pixel is hand.
//!
//! A lens (and anti-aliasing, motion blur) mixes the hand's colour `F` and the background's
//! `B` in the pixels along the edge: `c ≈ a F + (1 − a) B` with `a` the fraction of the
//! pixel the hand covers. The noise test of [`foreground_by_difference`] marks a pixel as
//! hand as soon as `c` differs from `B` beyond the noise, so against a contrasted
//! background a pixel only 10–20 % hand is hand, and the mask gains a rim. Here each pixel
//! of the mask's outer [`EDGE_BAND`] layers is tested again by its mixing fraction `a`, and
//! is hand iff `a ≥` [`MIXED_HAND_FRACTION`]:
//!
//! ```text
//! c ≈ α F + β B  (least squares),  a = 1 − β        where B has a part across F;
//! a = ((c − B) · (F − B)) / |F − B|²                 otherwise (F and B of one hue).
//! ```
//!
//! `B` is the pixel's background colour under the local lighting (the mean brightness
//! ratio of the background pixels around it, which follows the hand's shadow) and `F` the
//! mean colour of the confident hand pixels around it (mask pixels inside the band). A
//! hand is darker toward its rim (its surface turns away from the light), so its colour at
//! the edge is `s F` with `s` below 1, which the projection reads as part background: on
//! the fixtures' light hand over stained tissue it took 0.3 px off the edge (0.6 px at an
//! edge blur of 0.8 px). The two-colour fit leaves the hand's brightness free (`α = a s`)
//! and reads `a` from the background's part alone. It needs the background's colour to have
//! a part across the hand's of at least the test's detection limit (`|B⊥F|`, so that the
//! noise moves `β` by about a quarter at most). A background of the hand's hue falls back
//! to the projection where the contrast is large enough for the rim's shading
//! ([`RIM_SHADING`]; a black background, a dark hand on a light one). Elsewhere, and where
//! `F` cannot be told from `B` at all (fewer than [`MIN_HAND_PIXELS`] hand pixels near, or
//! `|F − B|` below the detection limit), the pixel keeps the noise test's answer.
//!
//! [`foreground_by_difference`]: super::background::foreground_by_difference

use super::Mask;

/// A pixel at least half covered by the hand is hand: the boundary then lies on the
/// edge itself (a symmetric blur crosses half coverage at the edge), with no rim of
/// mostly-background pixels and no bite out of the hand.
pub const MIXED_HAND_FRACTION: f64 = 0.5;
/// Layers of the mask's boundary tested, px: behind an edge blurred by σ = 1 px, a hand
/// 30 times the detection limit brighter than the background still shows 3 % of itself
/// two pixels out, so the noise test can take three pixels outside the edge.
pub const EDGE_BAND: u8 = 3;
/// Radius of the window that gives a band pixel its local hand colour and lighting, px
/// (the band and two pixels of confident hand beyond it).
pub const EDGE_WINDOW: i32 = EDGE_BAND as i32 + 2;
/// How much darker than its inside a hand's rim may be, as a fraction of its colour (its
/// surface turns away from the light; 17 % in `fixtures/camera`). Where hand and
/// background differ only in brightness, the projection is used only if a rim this much
/// darker still reads as more than half hand: `|F − B| ≥ 2 · RIM_SHADING · |F|`.
pub const RIM_SHADING: f64 = 0.2;
/// Fewest confident hand pixels in the window for a local hand colour.
pub const MIN_HAND_PIXELS: usize = 3;

/// What [`refine_soft_edges`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct SoftEdges {
    /// Pixels of the band tested.
    pub band: usize,
    /// Pixels of the band turned to background (less than half hand).
    pub dropped: usize,
}

/// The 4-neighbours of pixel `k` in a `w × h` image that lie inside it.
fn neighbours(k: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    let (i, j) = (k % w, k / w);
    [(i > 0).then(|| k - 1), (i + 1 < w).then(|| k + 1), (j > 0).then(|| k - w), (j + 1 < h).then(|| k + w)]
        .into_iter()
        .flatten()
}

/// Each mask pixel's boundary layer: 1 for a pixel with a background 4-neighbour, 2 for
/// one next to layer 1, … up to [`EDGE_BAND`]; 0 for background and for deeper pixels.
/// The image border is no boundary (a hand that leaves the frame is cut, not blurred).
fn boundary_layers(raw: &Mask) -> Vec<u8> {
    let (w, h) = (raw.width() as usize, raw.height() as usize);
    let data = raw.as_slice();
    let mut layer = vec![0u8; data.len()];
    for depth in 1..=EDGE_BAND {
        for k in 0..data.len() {
            if !data[k] || layer[k] != 0 {
                continue;
            }
            let touches = |n: usize| if depth == 1 { !data[n] } else { layer[n] == depth - 1 };
            if neighbours(k, w, h).any(touches) {
                layer[k] = depth;
            }
        }
    }
    layer
}

/// Turns to background the band pixels of `raw` that are less than half hand (module
/// docs). `frame` and `background` are RGB on the 0–255 scale, `ratios` each pixel's
/// brightness ratio against the background, `detection` the noise test's residual limit
/// (levels): a hand colour closer to the background than that is not told from it.
/// Slices of another length than the mask's leave it unchanged.
pub(crate) fn refine_soft_edges(
    raw: &mut Mask,
    frame: &[[f32; 3]],
    background: &[[f32; 3]],
    ratios: &[f64],
    detection: f64,
) -> SoftEdges {
    let n = raw.as_slice().len();
    if frame.len() != n || background.len() != n || ratios.len() != n {
        return SoftEdges::default();
    }
    let (w, h) = (raw.width() as i32, raw.height() as i32);
    let layer = boundary_layers(raw);
    let data = raw.as_slice();
    let mut drop = Vec::new();
    let mut band = 0;
    for (k, &depth) in layer.iter().enumerate() {
        if depth == 0 {
            continue;
        }
        band += 1;
        let (i, j) = ((k % w as usize) as i32, (k / w as usize) as i32);
        let (mut hand, mut hand_count) = ([0.0f64; 3], 0usize);
        let (mut light, mut light_count) = (0.0f64, 0usize);
        for jj in (j - EDGE_WINDOW).max(0)..=(j + EDGE_WINDOW).min(h - 1) {
            for ii in (i - EDGE_WINDOW).max(0)..=(i + EDGE_WINDOW).min(w - 1) {
                let m = jj as usize * w as usize + ii as usize;
                if data[m] && layer[m] == 0 {
                    for (s, v) in hand.iter_mut().zip(frame[m]) {
                        *s += f64::from(v);
                    }
                    hand_count += 1;
                } else if !data[m] {
                    light += ratios[m];
                    light_count += 1;
                }
            }
        }
        if hand_count < MIN_HAND_PIXELS || light_count == 0 {
            continue;
        }
        let gain = light / light_count as f64;
        let b = background[k].map(|v| gain * f64::from(v));
        let f = hand.map(|s| s / hand_count as f64);
        let c = frame[k].map(f64::from);
        let d = [f[0] - b[0], f[1] - b[1], f[2] - b[2]];
        let contrast = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        if contrast <= detection * detection {
            continue;
        }
        let dot = |x: [f64; 3], y: [f64; 3]| x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
        let (ff, fb, bb) = (dot(f, f), dot(f, b), dot(b, b));
        let det = ff * bb - fb * fb;
        let a = if ff > 0.0 && det / ff >= detection * detection {
            // c ≈ α F + β B: the hand's part free in brightness (its shading), a = 1 − β.
            1.0 - (ff * dot(b, c) - fb * dot(f, c)) / det
        } else if contrast >= (2.0 * RIM_SHADING).powi(2) * ff {
            ((c[0] - b[0]) * d[0] + (c[1] - b[1]) * d[1] + (c[2] - b[2]) * d[2]) / contrast
        } else {
            // One hue, and a contrast the rim's shading could span: not told apart.
            continue;
        };
        if a < MIXED_HAND_FRACTION {
            drop.push(k);
        }
    }
    let dropped = drop.len();
    let mask = raw.data_mut();
    for k in drop {
        mask[k] = false;
    }
    SoftEdges { band, dropped }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A disc of radius `r` centred at (cx, cy) as its coverage per pixel, blurred by a
    /// Gaussian of `sigma` px (supersampled 8 × 8, then blurred on the pixel grid).
    fn disc_coverage(w: usize, h: usize, cx: f64, cy: f64, r: f64, sigma: f64) -> Vec<f64> {
        let mut cover = vec![0.0; w * h];
        for j in 0..h {
            for i in 0..w {
                let mut inside = 0;
                for sj in 0..8 {
                    for si in 0..8 {
                        let (x, y) = (i as f64 + (si as f64 + 0.5) / 8.0, j as f64 + (sj as f64 + 0.5) / 8.0);
                        inside += usize::from((x - cx).powi(2) + (y - cy).powi(2) < r * r);
                    }
                }
                cover[j * w + i] = inside as f64 / 64.0;
            }
        }
        if sigma <= 0.0 {
            return cover;
        }
        let reach = (3.0 * sigma).ceil() as i64;
        let kernel: Vec<f64> = (-reach..=reach).map(|t| (-(t as f64).powi(2) / (2.0 * sigma * sigma)).exp()).collect();
        let total: f64 = kernel.iter().sum();
        let blur = |src: &[f64], horizontal: bool| -> Vec<f64> {
            let mut out = vec![0.0; w * h];
            for j in 0..h as i64 {
                for i in 0..w as i64 {
                    let mut s = 0.0;
                    for (t, kv) in (-reach..=reach).zip(&kernel) {
                        let (ii, jj) = if horizontal { (i + t, j) } else { (i, j + t) };
                        let (ii, jj) = (ii.clamp(0, w as i64 - 1), jj.clamp(0, h as i64 - 1));
                        s += kv * src[jj as usize * w + ii as usize];
                    }
                    out[j as usize * w + i as usize] = s / total;
                }
            }
            out
        };
        blur(&blur(&cover, true), false)
    }

    /// A frame of a skin-coloured disc with the given coverage over a dark, textured
    /// background, the background, and the brightness ratios.
    fn scene(cover: &[f64], w: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<f64>) {
        let background = |k: usize| [40.0 + (k % w % 7) as f32 * 3.0, 60.0, 50.0 + (k / w % 5) as f32 * 4.0];
        scene_with(cover, &vec![1.0; cover.len()], background)
    }

    /// As [`scene`], with the hand's colour scaled by `shade` per pixel and the background
    /// `background(k)`.
    fn scene_with(
        cover: &[f64],
        shade: &[f64],
        background: impl Fn(usize) -> [f32; 3],
    ) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<f64>) {
        let background: Vec<[f32; 3]> = (0..cover.len()).map(background).collect();
        let hand = [200.0f32, 140.0, 115.0];
        let frame: Vec<[f32; 3]> = (0..cover.len())
            .map(|k| {
                let (a, s) = (cover[k] as f32, shade[k] as f32);
                std::array::from_fn(|ch| (a * s * hand[ch] + (1.0 - a) * background[k][ch]).round())
            })
            .collect();
        let dot = |x: &[f32; 3], y: &[f32; 3]| f64::from(x[0] * y[0] + x[1] * y[1] + x[2] * y[2]);
        let ratios = frame.iter().zip(&background).map(|(i, e)| dot(i, e) / dot(e, e)).collect();
        (frame, background, ratios)
    }

    /// The noise test at a limit of 6 levels: the pixels that differ from the background by more.
    fn differing(frame: &[[f32; 3]], background: &[[f32; 3]], w: usize, h: usize) -> Mask {
        Mask::from_fn(w as u32, h as u32, |i, j| {
            let k = j as usize * w + i as usize;
            (0..3).map(|ch| (frame[k][ch] - background[k][ch]).powi(2)).sum::<f32>().sqrt() > 6.0
        })
    }

    /// Mean signed displacement of `mask`'s edge from the disc's, px: the area the mask
    /// adds minus the area it misses, over the disc's circumference.
    fn edge_bias(mask: &Mask, truth: &[f64], r: f64) -> f64 {
        let area: f64 = mask.as_slice().iter().zip(truth).map(|(&m, &t)| f64::from(u8::from(m)) - t).sum();
        area / (2.0 * std::f64::consts::PI * r)
    }

    #[test]
    fn a_blurred_disc_loses_its_rim_and_keeps_its_edge() {
        let (w, h, r) = (48usize, 40usize, 12.3);
        let truth = disc_coverage(w, h, 23.6, 19.2, r, 0.0);
        for sigma in [0.5, 1.0] {
            let cover = disc_coverage(w, h, 23.6, 19.2, r, sigma);
            let (frame, background, ratios) = scene(&cover, w);
            let mut raw = differing(&frame, &background, w, h);
            let before = edge_bias(&raw, &truth, r);
            eprintln!("σ {sigma}: edge bias of the noise test {before:.3} px");
            let edges = refine_soft_edges(&mut raw, &frame, &background, &ratios, 6.0);
            let after = edge_bias(&raw, &truth, r);
            eprintln!("σ {sigma}: edge bias after {after:.3} px, {edges:?}");
            assert!(before > 0.4, "σ {sigma}: the noise test's rim, {before:.2} px");
            assert!(after.abs() < 0.15, "σ {sigma}: edge bias {after:.3} px (before {before:.2}), {edges:?}");
            assert!(edges.dropped > 0 && edges.dropped < edges.band, "{edges:?}");
            // Exactly the pixels at least half hand stay, up to the rounding of the colours.
            let wrong = (0..w * h).filter(|&k| raw.as_slice()[k] != (cover[k] >= MIXED_HAND_FRACTION)).count();
            let near_half = (0..w * h).filter(|&k| (cover[k] - 0.5).abs() < 0.02).count();
            assert!(wrong <= near_half, "σ {sigma}: {wrong} pixels off (within 2 % of half: {near_half})");
        }
    }

    #[test]
    fn a_hand_darker_toward_its_rim_keeps_the_pixels_mostly_hand() {
        // The rim at 80 % of the hand's brightness, over a darker background of another hue:
        // projected on F − B a rim pixel 70 % hand reads as 46 %; the two-colour fit reads 70 %.
        let (w, h, r, (cx, cy)) = (48usize, 40usize, 12.3, (23.6, 19.2));
        let truth = disc_coverage(w, h, cx, cy, r, 0.0);
        let cover = disc_coverage(w, h, cx, cy, r, 0.7);
        let shade: Vec<f64> = (0..w * h)
            .map(|k| {
                let (x, y) = ((k % w) as f64 + 0.5 - cx, (k / w) as f64 + 0.5 - cy);
                0.8 + 0.2 * ((r - x.hypot(y)) / 4.0).clamp(0.0, 1.0)
            })
            .collect();
        let (frame, background, ratios) = scene_with(&cover, &shade, |k| [90.0 + (k % 5) as f32 * 3.0, 110.0, 100.0]);
        let mut raw = differing(&frame, &background, w, h);
        let before = edge_bias(&raw, &truth, r);
        let edges = refine_soft_edges(&mut raw, &frame, &background, &ratios, 6.0);
        let after = edge_bias(&raw, &truth, r);
        assert!(before > 0.4 && after.abs() < 0.15, "edge bias {before:.3} -> {after:.3} px, {edges:?}");
        let wrong = (0..w * h).filter(|&k| raw.as_slice()[k] != (cover[k] >= MIXED_HAND_FRACTION)).count();
        let near_half = (0..w * h).filter(|&k| (cover[k] - 0.5).abs() < 0.02).count();
        assert!(wrong <= near_half, "{wrong} pixels off (within 2 % of half: {near_half})");
    }

    #[test]
    fn a_hard_edge_and_a_colour_like_the_background_stay_as_they_are() {
        let (w, h, r) = (40usize, 40usize, 10.0);
        let cover = disc_coverage(w, h, 20.0, 20.0, r, 0.0);
        let hard: Vec<f64> = cover.iter().map(|&a| if a >= 0.5 { 1.0 } else { 0.0 }).collect();
        let (frame, background, ratios) = scene(&hard, w);
        let mut raw = Mask::from_fn(w as u32, h as u32, |i, j| hard[j as usize * w + i as usize] > 0.5);
        let kept = raw.clone();
        let edges = refine_soft_edges(&mut raw, &frame, &background, &ratios, 6.0);
        assert_eq!(raw, kept, "{edges:?}");
        assert!(edges.band > 0);
        // A detection limit above the hand's contrast: nothing is told apart, nothing changes.
        let soft = disc_coverage(w, h, 20.0, 20.0, r, 1.0);
        let (frame, background, ratios) = scene(&soft, w);
        let mut raw = Mask::from_fn(w as u32, h as u32, |i, j| soft[j as usize * w + i as usize] > 0.01);
        let kept = raw.clone();
        assert_eq!(refine_soft_edges(&mut raw, &frame, &background, &ratios, 400.0).dropped, 0);
        assert_eq!(raw, kept);
        // Slices of the wrong length: unchanged, no panic.
        assert_eq!(refine_soft_edges(&mut raw, &frame[1..], &background, &ratios, 6.0), SoftEdges::default());
        assert_eq!(raw, kept);
    }

    #[test]
    fn layers_count_from_the_boundary_and_the_image_border_is_none() {
        let raw = Mask::from_rows(&["######", "######", "######", "##....", "######"]);
        let layer = boundary_layers(&raw);
        let row = |j: usize| layer[j * 6..j * 6 + 6].to_vec();
        assert_eq!(EDGE_BAND, 3, "the rows below are three layers deep");
        assert_eq!(row(0), [0, 0, 3, 3, 3, 3]);
        assert_eq!(row(1), [0, 3, 2, 2, 2, 2]);
        assert_eq!(row(2), [3, 2, 1, 1, 1, 1]);
        assert_eq!(row(3), [2, 1, 0, 0, 0, 0]);
        assert_eq!(row(4), [3, 2, 1, 1, 1, 1]);
    }
}
