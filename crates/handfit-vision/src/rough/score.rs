//! Silhouette matching: the symmetric difference between a rendered candidate and the
//! input, counted over the region that the model can explain.

use handfit_core::geometry::HandGeometry;
use handfit_core::model::HandModel;
use nalgebra::{Point2, Vector2};

use crate::mask::{Mask, PixelRect};
use crate::render::{HandShapes, RenderConfig};

/// How well one rendered candidate matches the input.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Match {
    /// Pixels foreground in exactly one of the two (the symmetric difference).
    pub xor: u32,
    /// Pixels foreground in both.
    pub intersection: u32,
    /// Foreground pixels of the rendering.
    pub rendered: u32,
    /// Foreground pixels of the input.
    pub observed: u32,
}

impl Match {
    /// Intersection over union, in [0, 1] (1 for two empty masks).
    pub fn iou(&self) -> f64 {
        let union = self.rendered + self.observed - self.intersection;
        if union == 0 {
            1.0
        } else {
            f64::from(self.intersection) / f64::from(union)
        }
    }
}

/// Renders candidates into a reused buffer and compares them with the input.
///
/// Pixels behind the wrist line (the forearm side of the line through the wrist
/// perpendicular to its direction, when a forearm was found) are left out of both masks:
/// the forearm is not part of the model. Image foreground is counted per row with prefix
/// sums, so one comparison costs the rendered rectangle only.
#[derive(Debug, Clone)]
pub(crate) struct Scorer {
    width: u32,
    height: u32,
    image: Vec<bool>,
    /// `prefix[j * (width + 1) + i]`: foreground pixels of row j left of column i.
    prefix: Vec<u32>,
    /// Per row, the inclusive column range counted (`lo > hi`: none).
    rows: Vec<(i32, i32)>,
    observed: u32,
    buffer: Mask,
    drawn: Option<PixelRect>,
    /// Number of comparisons made.
    pub evaluations: usize,
}

impl Scorer {
    /// A scorer for `image`; with `cut = Some((point, direction))` the half-plane
    /// `(p − point) · direction < 0` is left out.
    pub fn new(image: &Mask, cut: Option<(Point2<f64>, Vector2<f64>)>) -> Self {
        let (w, h) = (image.width(), image.height());
        let mut s = Self {
            width: w,
            height: h,
            image: Vec::new(),
            prefix: Vec::new(),
            rows: Vec::new(),
            observed: 0,
            buffer: Mask::new(w, h),
            drawn: None,
            evaluations: 0,
        };
        s.reset(image, cut);
        s
    }

    /// Re-targets the scorer at a new image of any size, reusing its buffers.
    pub fn reset(&mut self, image: &Mask, cut: Option<(Point2<f64>, Vector2<f64>)>) {
        let (w, h) = (image.width(), image.height());
        if (w, h) != (self.width, self.height) {
            self.buffer = Mask::new(w, h);
            self.drawn = None;
        }
        self.width = w;
        self.height = h;
        self.image.clear();
        self.image.extend_from_slice(image.as_slice());
        self.rows.clear();
        self.prefix.clear();
        self.prefix.reserve((w as usize + 1) * h as usize);
        self.observed = 0;
        self.evaluations = 0;
        for j in 0..h {
            let v = f64::from(j) + 0.5;
            let (lo, hi) = match cut {
                None => (0, w as i32 - 1),
                Some((p, d)) => half_plane_row(p, d, v, w),
            };
            self.rows.push((lo, hi));
            let row = &self.image[j as usize * w as usize..(j as usize + 1) * w as usize];
            let mut acc = 0u32;
            self.prefix.push(0);
            for &b in row {
                acc += u32::from(b);
                self.prefix.push(acc);
            }
            if lo <= hi {
                let base = j as usize * (w as usize + 1);
                self.observed += self.prefix[base + hi as usize + 1] - self.prefix[base + lo as usize];
            }
        }
    }

    /// Foreground pixels of the input in the counted region.
    #[cfg(test)]
    pub fn observed(&self) -> u32 {
        self.observed
    }

    /// Renders `x` and compares; `None` if `x` does not fit the model.
    pub fn evaluate(&mut self, model: &HandModel, x: &[f64], render: &RenderConfig) -> Option<Match> {
        let geometry = HandGeometry::from_state(model, x).ok()?;
        let shapes = HandShapes::from_geometry(model, geometry, render);
        Some(self.evaluate_shapes(&shapes))
    }

    /// Compares already built shapes.
    pub fn evaluate_shapes(&mut self, shapes: &HandShapes) -> Match {
        self.evaluations += 1;
        let w = self.width as usize;
        if let Some(r) = self.drawn.take() {
            let data = self.buffer.data_mut();
            for j in r.j_min..=r.j_max {
                let row = j as usize * w;
                data[row + r.i_min as usize..=row + r.i_max as usize].fill(false);
            }
        }
        self.drawn = shapes.draw(&mut self.buffer);
        let mut m = Match { observed: self.observed, ..Match::default() };
        let Some(r) = self.drawn else {
            m.xor = self.observed;
            return m;
        };
        let rendered = self.buffer.as_slice();
        for j in r.j_min..=r.j_max {
            let (lo, hi) = self.rows[j as usize];
            let (a, b) = (lo.max(r.i_min as i32), hi.min(r.i_max as i32));
            if a > b {
                continue;
            }
            let row = j as usize * w;
            let (a, b) = (row + a as usize, row + b as usize);
            for (&p, &q) in rendered[a..=b].iter().zip(&self.image[a..=b]) {
                m.rendered += u32::from(p);
                m.intersection += u32::from(p & q);
            }
        }
        m.xor = m.observed + m.rendered - 2 * m.intersection;
        m
    }
}

/// Columns of row `v` (pixel centres) with `(p − point) · d ≥ 0`, clipped to `0..width`.
fn half_plane_row(point: Point2<f64>, d: Vector2<f64>, v: f64, width: u32) -> (i32, i32) {
    let w = width as i32;
    // d.x (u − p.x) + d.y (v − p.y) ≥ 0 at u = i + 0.5.
    let rest = d.y * (v - point.y);
    if d.x.abs() < 1e-12 {
        return if rest >= 0.0 { (0, w - 1) } else { (0, -1) };
    }
    let u0 = point.x - rest / d.x;
    let (lo, hi) = if d.x > 0.0 {
        ((u0 - 0.5).ceil().max(0.0), f64::from(w) - 1.0)
    } else {
        (0.0, (u0 - 0.5).floor().min(f64::from(w) - 1.0))
    };
    if lo > hi {
        (0, -1)
    } else {
        (lo as i32, hi as i32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_match_a_direct_comparison() {
        let image = Mask::from_fn(60, 40, |i, j| (10..30).contains(&i) && (5..35).contains(&j));
        let mut s = Scorer::new(&image, Some((Point2::new(0.0, 20.0), Vector2::new(0.0, -1.0))));
        // Rows 0..20 counted (centres v < 20): the image has 20 × 15 there.
        assert_eq!(s.observed(), 300);
        let model = HandModel::two_finger();
        let l = model.layout();
        let mut x = vec![0.0; l.dim()];
        x[l.q(0)] = 1.0;
        x[l.tx()] = 15.0;
        x[l.ty()] = 10.0;
        x[l.palm_w()] = 10.0;
        x[l.palm_h()] = 20.0;
        x[l.palm_d()] = 8.0;
        let m = s.evaluate(&model, &x, &RenderConfig::default()).expect("fits");
        let mut rendered = Mask::new(60, 40);
        crate::render::render_into(&mut rendered, &model, &x, &RenderConfig::default()).expect("render");
        let (mut xor, mut inter, mut r) = (0, 0, 0);
        for j in 0..20 {
            for i in 0..60 {
                let (a, b) = (rendered.get(i, j), image.get(i, j));
                xor += u32::from(a != b);
                inter += u32::from(a && b);
                r += u32::from(a);
            }
        }
        assert_eq!((m.xor, m.intersection, m.rendered), (xor, inter, r));
        // A second evaluation clears the first.
        x[l.tx()] = 40.0;
        let m2 = s.evaluate(&model, &x, &RenderConfig::default()).expect("fits");
        assert!(m2.intersection < m.intersection);
        assert!(m.iou() > 0.0 && m.iou() <= 1.0);
    }
}
