//! Overlay images: a frame's silhouette with the estimated model drawn over it.

use anyhow::{Context, Result};
use handfit::core::geometry::HandGeometry;
use handfit::core::model::HandModel;
use handfit::vision::Mask;
use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_hollow_circle_mut, draw_line_segment_mut};
use nalgebra::Vector2;

use super::record::ObservedRecord;

/// Colour of the silhouette (foreground) and background.
const FOREGROUND: Rgb<u8> = Rgb([200, 200, 200]);
const BACKGROUND: Rgb<u8> = Rgb([40, 40, 40]);
/// The most probable hypothesis: palm and links, joints.
const BEST_LINK: Rgb<u8> = Rgb([0, 160, 255]);
const BEST_JOINT: Rgb<u8> = Rgb([255, 60, 60]);
/// Other hypotheses.
const OTHER: Rgb<u8> = Rgb([255, 190, 0]);
/// The observation: axes (as lines through the observed segment) and points.
const OBSERVED: Rgb<u8> = Rgb([40, 220, 90]);
/// Half-length (px) of a drawn observed axis line.
const AXIS_HALF_LENGTH: f32 = 25.0;

fn line(img: &mut RgbImage, a: Vector2<f64>, b: Vector2<f64>, c: Rgb<u8>) {
    draw_line_segment_mut(img, (a.x as f32, a.y as f32), (b.x as f32, b.y as f32), c);
}

fn draw_hand(img: &mut RgbImage, g: &HandGeometry, link: Rgb<u8>, joint: Option<Rgb<u8>>) {
    // Palm: the mid-plane outline (two long edges and the wrist/knuckle ends).
    let [e0, e1] = g.palm_edges;
    line(img, e0[0], e0[1], link);
    line(img, e1[0], e1[1], link);
    line(img, e0[0], e1[0], link);
    line(img, e0[1], e1[1], link);
    for js in &g.joints {
        for j in 1..4 {
            line(img, js[j - 1], js[j], link);
        }
        line(img, g.wrist, js[0], link);
        if let Some(c) = joint {
            for p in js {
                draw_filled_circle_mut(img, (p.x as i32, p.y as i32), 2, c);
            }
        }
    }
    if let Some(c) = joint {
        draw_filled_circle_mut(img, (g.wrist.x as i32, g.wrist.y as i32), 3, c);
    }
}

/// Draws the overlay of one frame and encodes it as a PNG.
///
/// `best` is the reported estimate, `others` the other hypotheses' means.
pub fn overlay_png(
    mask: Option<&Mask>,
    size: (u32, u32),
    model: &HandModel,
    best: &[f64],
    others: &[&[f64]],
    observed: &ObservedRecord,
) -> Result<Vec<u8>> {
    let (w, h) = size;
    let mut img = RgbImage::from_pixel(w, h, BACKGROUND);
    if let Some(m) = mask {
        for j in 0..h.min(m.height()) {
            for i in 0..w.min(m.width()) {
                if m.get(i as i32, j as i32) {
                    img.put_pixel(i, j, FOREGROUND);
                }
            }
        }
    }
    for x in others {
        if let Ok(g) = HandGeometry::from_state(model, x) {
            draw_hand(&mut img, &g, OTHER, None);
        }
    }
    let geometry = HandGeometry::from_state(model, best).ok();
    if let Some(g) = &geometry {
        draw_hand(&mut img, g, BEST_LINK, Some(BEST_JOINT));
    }
    // Observed axes (α, ρ): a short line along α through the foot of the estimated
    // segment's midpoint on the observed line (n = (sin α, −cos α), n·p = ρ).
    if let Some(g) = &geometry {
        for (f, axes) in observed.axes.iter().enumerate() {
            for (j, axis) in axes.iter().enumerate() {
                let (Some([alpha, rho]), Some(js)) = (axis, g.joints.get(f)) else { continue };
                let start = if j == 0 { g.wrist } else { js[j - 1] };
                let mid = 0.5 * (start + js[j]);
                let (s, c) = alpha.sin_cos();
                let n = Vector2::new(s, -c);
                let foot = mid - (n.dot(&mid) - rho) * n;
                let z = Vector2::new(c, s) * f64::from(AXIS_HALF_LENGTH);
                line(&mut img, foot - z, foot + z, OBSERVED);
            }
        }
    }
    for p in observed.wrist.iter().chain(observed.tips.iter().flatten()) {
        draw_hollow_circle_mut(&mut img, (p[0] as i32, p[1] as i32), 4, OBSERVED);
    }
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).context("encoding PNG")?;
    Ok(png)
}
