//! Silhouette matching: the symmetric difference between a rendered candidate and the
//! input, counted over the region that the model can explain.

use handfit_core::model::HandModel;
use nalgebra::{Point2, Vector2};

use crate::mask::Mask;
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

/// Compares rendered candidates with the input without drawing them.
///
/// Pixels behind the wrist line (the forearm side of the line through the wrist
/// perpendicular to its direction, when a forearm was found) are left out of both masks:
/// the forearm is not part of the model. A candidate's shapes are rasterised into row
/// spans (`HandShapes::for_each_row_batch`, the pixels [`HandShapes::draw`] would set),
/// collected per row; each row's union of spans is counted against the input's per-row
/// prefix sums. So one comparison costs O(rows × shapes), not O(pixels), and writes no
/// image.
#[derive(Debug, Clone)]
pub(crate) struct Scorer {
    counter: Counter,
    /// The shapes of the last candidate [`Scorer::evaluate`] rendered: their buffers are
    /// reused, so a comparison allocates nothing once they hold the model's fingers. Beside
    /// the counter rather than in it, so that a candidate's shapes are rebuilt in place and
    /// lent to the counter: moving them out and back (a `HandShapes` with its geometry is
    /// several hundred bytes) cost two copies per candidate, 0.22 M instructions of a
    /// tracked frame of `fixtures/two_finger` (35.87 → 35.65 M).
    shapes: HandShapes,
}

impl Scorer {
    /// A scorer for `image`; with `cut = Some((point, direction))` the half-plane
    /// `(p − point) · direction < 0` is left out.
    pub fn new(image: &Mask, cut: Option<(Point2<f64>, Vector2<f64>)>) -> Self {
        Self { counter: Counter::new(image, cut), shapes: HandShapes::empty() }
    }

    /// Re-targets the scorer at a new image of any size, reusing its buffers.
    pub fn reset(&mut self, image: &Mask, cut: Option<(Point2<f64>, Vector2<f64>)>) {
        self.counter.reset(image, cut);
    }

    /// Number of comparisons made since the last reset.
    pub fn evaluations(&self) -> usize {
        self.counter.evaluations
    }

    /// Foreground pixels of the input in the counted region.
    #[cfg(test)]
    pub fn observed(&self) -> u32 {
        self.counter.observed
    }

    /// Renders `x` and compares; `None` if `x` does not fit the model.
    pub fn evaluate(&mut self, model: &HandModel, x: &[f64], render: &RenderConfig) -> Option<Match> {
        self.shapes.set_from_state(model, x, render).ok()?;
        Some(self.counter.evaluate_shapes(&self.shapes))
    }

    /// Compares already built shapes.
    pub fn evaluate_shapes(&mut self, shapes: &HandShapes) -> Match {
        self.counter.evaluate_shapes(shapes)
    }
}

/// The input's side of the comparison (its per-row prefix sums and counted columns) and the
/// buffers a candidate's spans are collected in.
#[derive(Debug, Clone)]
struct Counter {
    width: u32,
    height: u32,
    /// `prefix[j * (width + 1) + i]`: foreground pixels of row j left of column i.
    prefix: Vec<u32>,
    /// Per row, the inclusive column range counted (`lo > hi`: none).
    rows: Vec<(i32, i32)>,
    observed: u32,
    /// Spans of the current candidate, a record of `span_stride` words per row: row j's
    /// record `spans[j * span_stride..]` holds its number of spans `n` first, then the
    /// spans in increasing order, each `i0 << 32 | i1` (pixels `i0..=i1`; so by first
    /// column, equal first columns by last, which the union does not see). Every `n` is 0
    /// between comparisons.
    spans: Vec<u64>,
    span_stride: usize,
    /// Number of comparisons made.
    evaluations: usize,
}

impl Counter {
    fn new(image: &Mask, cut: Option<(Point2<f64>, Vector2<f64>)>) -> Self {
        let mut s = Self {
            width: 0,
            height: 0,
            prefix: Vec::new(),
            rows: Vec::new(),
            observed: 0,
            spans: Vec::new(),
            span_stride: 1,
            evaluations: 0,
        };
        s.reset(image, cut);
        s
    }

    /// Re-targets the scorer at a new image of any size, reusing its buffers.
    ///
    /// The prefix sums are accumulated over the image's bounding box only: left of it a
    /// row's sums are 0, right of it its total, and a row outside it is all 0 (written as
    /// one fill). The same sums as accumulating every pixel, for a fraction of the work:
    /// a hand fills a third to a half of a frame's width (own instructions per tracked frame
    /// of `fixtures/two_finger` 0.87 → 0.47 M).
    fn reset(&mut self, image: &Mask, cut: Option<(Point2<f64>, Vector2<f64>)>) {
        let (w, h) = (image.width(), image.height());
        self.width = w;
        self.height = h;
        self.rows.clear();
        let w1 = w as usize + 1;
        // Every row is written in full below, so the buffer is not cleared first (a frame's
        // 300 kB written once instead of twice).
        self.prefix.resize(w1 * h as usize, 0);
        self.observed = 0;
        self.evaluations = 0;
        let data = image.as_slice();
        let bb = image.bounding_box();
        for j in 0..h {
            let v = f64::from(j) + 0.5;
            let (lo, hi) = match cut {
                None => (0, w as i32 - 1),
                Some((p, d)) => half_plane_row(p, d, v, w),
            };
            self.rows.push((lo, hi));
            let prefix = &mut self.prefix[j as usize * w1..(j as usize + 1) * w1];
            if let Some(bb) = bb.filter(|bb| (bb.j_min..=bb.j_max).contains(&j)) {
                let (i0, i1) = (bb.i_min as usize, bb.i_max as usize);
                let row = &data[j as usize * w as usize + i0..=j as usize * w as usize + i1];
                prefix[..=i0].fill(0);
                let mut acc = 0u32;
                for (out, &b) in prefix[i0 + 1..=i1 + 1].iter_mut().zip(row) {
                    acc += u32::from(b);
                    *out = acc;
                }
                prefix[i1 + 2..].fill(acc);
            } else {
                prefix.fill(0);
            }
            if lo <= hi {
                self.observed += prefix[hi as usize + 1] - prefix[lo as usize];
            }
        }
        if self.spans.len() != h as usize * self.span_stride {
            self.lay_out_spans(self.span_stride);
        }
    }

    /// Empty span records of `stride` words for every row (once per image size and model:
    /// between comparisons every record is empty already).
    fn lay_out_spans(&mut self, stride: usize) {
        self.span_stride = stride;
        self.spans.clear();
        self.spans.resize(self.height as usize * stride, 0);
    }

    /// Compares already built shapes.
    fn evaluate_shapes(&mut self, shapes: &HandShapes) -> Match {
        self.evaluations += 1;
        // The count and at most one span per shape and row.
        let stride = 2 + usize::from(shapes.forearm.is_some()) + 3 * shapes.links.len();
        if stride > self.span_stride {
            self.lay_out_spans(stride);
        }
        let stride = self.span_stride;
        let spans = &mut self.spans;
        let (mut j_min, mut j_max) = (u32::MAX, 0);
        shapes.for_each_row_batch(self.width, self.height, |j0, first, last| {
            let (start, n) = (j0 as usize, first.len());
            let rows = &mut spans[start * stride..(start + n) * stride];
            for ((&i0, &i1), row) in first.iter().zip(last).zip(rows.chunks_exact_mut(stride)) {
                if i0 <= i1 {
                    // Inserted in order: a row's spans come mostly in order already (the
                    // shapes of a hand are drawn in a fixed order), so this rarely moves one.
                    let span = u64::from(i0 as u32) << 32 | u64::from(i1 as u32);
                    let mut k = row[0] as usize + 1;
                    row[0] += 1;
                    while k > 1 && row[k - 1] > span {
                        row[k] = row[k - 1];
                        k -= 1;
                    }
                    row[k] = span;
                }
            }
            // The batch's rows, drawn or not: the count loop below skips empty rows.
            j_min = j_min.min(j0);
            j_max = j_max.max(j0 + n as u32 - 1);
        });
        let mut m = Match { observed: self.observed, ..Match::default() };
        if j_min <= j_max {
            (m.rendered, m.intersection) = self.count_rows(j_min as usize, j_max as usize + 1);
        }
        m.xor = m.observed + m.rendered - 2 * m.intersection;
        m
    }

    /// The rendered pixels and those also in the input, of the spans collected on rows
    /// `j0..j1` (each row's union of spans, clipped to its counted columns), clearing the
    /// rows' span counts for the next candidate.
    ///
    /// The rows' records, counted columns and prefix sums are walked together (no index
    /// per row, so no bounds check per row), the sums in locals. A row's spans, in order
    /// of first column, are merged into runs as they come ([`merge_runs`]), and only each
    /// run is clipped and looked up in the prefix sums. Not inlined into
    /// [`Counter::evaluate_shapes`], so that the span collection there is compiled on its
    /// own.
    #[inline(never)]
    fn count_rows(&mut self, j0: usize, j1: usize) -> (u32, u32) {
        let (stride, w1) = (self.span_stride, self.width as usize + 1);
        let rows = self.spans[j0 * stride..j1 * stride].chunks_exact_mut(stride);
        let prefixes = self.prefix[j0 * w1..j1 * w1].chunks_exact(w1);
        let counted = &self.rows[j0..j1];
        let (mut rendered, mut intersection) = (0u32, 0u32);
        for ((record, &(lo, hi)), prefix) in rows.zip(counted).zip(prefixes) {
            let n = std::mem::take(&mut record[0]) as usize;
            if n == 0 || lo > hi {
                continue;
            }
            let (lo, hi) = (lo as u32, hi as u32);
            merge_runs(&record[1..=n], |s, e| {
                let (a, b) = (s.max(lo), e.min(hi));
                if a <= b {
                    rendered += b - a + 1;
                    intersection += prefix[b as usize + 1] - prefix[a as usize];
                }
            });
        }
        (rendered, intersection)
    }
}

/// Calls `run(s, e)` for each maximal run of columns `s..=e` covered by `spans` (at least
/// one, in order of first column, each `i0 << 32 | i1` with `i0 ≤ i1 < 2^32 − 1`): a span
/// that starts at most one column past the current run's end extends it, any other starts
/// the next run. The runs are disjoint, in increasing order, and their union is the spans'
/// union, so a count over the runs (clipped to a range) is the count of the same pixels as
/// a sweep over the spans that counts each span's part not yet counted (what the count did
/// before, `sweep_reference` in the tests): integer sums of the same set, the same `u32`.
/// The prefix sums are then looked up and the clip to the counted columns made once per run
/// instead of once per span (spans overlap where a finger's links meet at a joint and where
/// a finger's base lies on the palm).
#[inline]
fn merge_runs(spans: &[u64], mut run: impl FnMut(u32, u32)) {
    let split = |span: u64| ((span >> 32) as u32, span as u32);
    let (mut s, mut e) = split(spans[0]);
    for &span in &spans[1..] {
        let (a, b) = split(span);
        if a > e + 1 {
            run(s, e);
            (s, e) = (a, b);
        } else {
            e = e.max(b);
        }
    }
    run(s, e);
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

    /// The counts of a direct pixel comparison of the drawn candidate with the image.
    fn direct(image: &Mask, drawn: &Mask, rows: &[(i32, i32)]) -> (u32, u32, u32) {
        let (mut xor, mut inter, mut r) = (0, 0, 0);
        for j in 0..image.height() as i32 {
            let (lo, hi) = rows[j as usize];
            for i in lo.max(0)..=hi.min(image.width() as i32 - 1) {
                let (a, b) = (drawn.get(i, j), image.get(i, j));
                xor += u32::from(a != b);
                inter += u32::from(a && b);
                r += u32::from(a);
            }
        }
        (xor, inter, r)
    }

    /// The count's former sweep over a row's sorted spans: each span's part right of the
    /// columns already counted, clipped to `lo..=hi`.
    fn sweep_reference(spans: &[u64], lo: u32, hi: u32, prefix: &[u32]) -> (u32, u32) {
        let (mut rendered, mut intersection) = (0, 0);
        let mut covered_to = lo;
        for &span in spans {
            let a = ((span >> 32) as u32).max(covered_to);
            let b = (span as u32).min(hi);
            if a > b {
                continue;
            }
            rendered += b - a + 1;
            intersection += prefix[b as usize + 1] - prefix[a as usize];
            covered_to = b + 1;
        }
        (rendered, intersection)
    }

    #[test]
    fn merged_runs_count_as_the_sweep_over_spans() {
        use crate::sketch::SplitMix64;
        let mut rng = SplitMix64::new(12);
        let w = 40u32;
        for trial in 0..20_000 {
            // A ragged row of the input and its prefix sums.
            let row: Vec<u32> = (0..w).map(|_| u32::from(rng.next_f64() < 0.5)).collect();
            let prefix: Vec<u32> = std::iter::once(0)
                .chain(row.iter().scan(0, |acc, &b| {
                    *acc += b;
                    Some(*acc)
                }))
                .collect();
            // 1 to 8 spans, nested, touching, overlapping and apart, sorted as the records are.
            let n = 1 + trial % 8;
            let mut spans: Vec<u64> = (0..n)
                .map(|_| {
                    let i0 = (rng.next_f64() * f64::from(w)) as u32;
                    let len = (rng.next_f64() * if trial % 3 == 0 { 3.0 } else { 15.0 }) as u32;
                    u64::from(i0) << 32 | u64::from((i0 + len).min(w - 1))
                })
                .collect();
            spans.sort_unstable();
            let lo = (rng.next_f64() * f64::from(w) * 0.5) as u32;
            let hi = if trial % 4 == 0 { w - 1 } else { lo + (rng.next_f64() * f64::from(w - lo)) as u32 };
            let (mut rendered, mut intersection, mut runs) = (0, 0, Vec::new());
            merge_runs(&spans, |s, e| {
                runs.push((s, e));
                let (a, b) = (s.max(lo), e.min(hi));
                if a <= b {
                    rendered += b - a + 1;
                    intersection += prefix[b as usize + 1] - prefix[a as usize];
                }
            });
            assert_eq!((rendered, intersection), sweep_reference(&spans, lo, hi, &prefix), "trial {trial}: {spans:?}");
            // The runs are disjoint, apart by at least one column, and cover exactly the spans.
            assert!(runs.windows(2).all(|p| p[0].1 + 1 < p[1].0), "trial {trial}: {runs:?}");
            for i in 0..w {
                let in_spans = spans.iter().any(|&s| ((s >> 32) as u32..=s as u32).contains(&i));
                let in_runs = runs.iter().any(|&(s, e)| (s..=e).contains(&i));
                assert_eq!(in_spans, in_runs, "trial {trial}, column {i}");
            }
        }
    }

    #[test]
    fn span_counts_equal_drawn_pixels_on_random_hands() {
        use crate::sketch::SplitMix64;
        let mut rng = SplitMix64::new(99);
        for model in [HandModel::two_finger(), HandModel::five_finger()] {
            let l = model.layout();
            // A ragged image: a blob, noise, one row fully set.
            let image = Mask::from_fn(90, 70, |i, j| {
                let blob = (f64::from(i) - 45.0).powi(2) / 500.0 + (f64::from(j) - 35.0).powi(2) / 300.0 < 1.0;
                blob ^ ((i * 7 + j * 13) % 11 == 0) || j == 3
            });
            for cut in [None, Some((Point2::new(40.0, 50.0), Vector2::new(0.3, -1.0).normalize()))] {
                let mut s = Scorer::new(&image, cut);
                for trial in 0..60 {
                    let mut x = vec![0.0; l.dim()];
                    let q = [1.0, 0.0, 0.0, 0.0].map(|v: f64| v + 0.6 * (rng.next_f64() - 0.5));
                    for (k, v) in q.into_iter().enumerate() {
                        x[l.q(k)] = v;
                    }
                    x[l.tx()] = 10.0 + 70.0 * rng.next_f64();
                    x[l.ty()] = 10.0 + 50.0 * rng.next_f64();
                    for f in 0..l.fingers() {
                        for j in 0..4 {
                            x[l.theta(f, j)] = rng.next_f64() - 0.3;
                        }
                        for k in 1..=3 {
                            x[l.r(f, k)] = 5.0 + 20.0 * rng.next_f64();
                        }
                    }
                    x[l.palm_w()] = 10.0 + 20.0 * rng.next_f64();
                    x[l.palm_h()] = 10.0 + 20.0 * rng.next_f64();
                    x[l.palm_d()] = 3.0 + 10.0 * rng.next_f64();
                    let render = RenderConfig {
                        width_scale: 0.5 + rng.next_f64(),
                        forearm: (trial % 3 == 0).then(crate::render::ForearmConfig::default),
                        held_scale: (trial % 4 == 1).then(|| 0.3 + rng.next_f64()),
                    };
                    let m = s.evaluate(&model, &x, &render).expect("fits");
                    let mut drawn = Mask::new(90, 70);
                    crate::render::render_into(&mut drawn, &model, &x, &render).expect("render");
                    let (xor, inter, r) = direct(&image, &drawn, &s.counter.rows);
                    assert_eq!((m.xor, m.intersection, m.rendered), (xor, inter, r), "trial {trial}");
                    assert_eq!(m.observed, s.observed());
                }
            }
        }
    }
}
