//! Per-stage attribution: every observed entry of every frame against the projection of
//! the true state (DESIGN.md §4), after the sequence's labelling, grouped by entry kind.
//!
//! Errors: points by their distance (px), line angles α by their wrapped difference
//! (degrees in reports), offsets ρ by their difference (px). Normalised errors divide by the
//! std the entry claims (the tracker's default noise where it claims none): the point
//! distance by its per-coordinate std (a consistent point gives a Rayleigh radius, median
//! 1.18), α and ρ by their own marginal stds (median 0.67 for a consistent entry).

use handfit::core::observation::{wrap_angle, LineObs, ObsNoise, Observation, PointObs};
use serde::Serialize;

use super::score::quantile;

/// An error beyond this counts as gross: px for points and offsets, degrees for angles.
pub const GROSS_ERROR: f64 = 10.0;

/// The kinds of observed entry, in report order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntryKind {
    /// The wrist point.
    Wrist,
    /// Fingertips, joint points j = 3.
    Tips,
    /// Joint points j = 0..2.
    Joints,
    /// Segment axes' angle α.
    AxisAlpha,
    /// Segment axes' offset ρ.
    AxisRho,
    /// Palm lines' angle α.
    PalmAlpha,
    /// Palm lines' offset ρ.
    PalmRho,
}

impl EntryKind {
    /// Every kind, in report order.
    pub const ALL: [EntryKind; 7] = [
        EntryKind::Wrist,
        EntryKind::Tips,
        EntryKind::Joints,
        EntryKind::AxisAlpha,
        EntryKind::AxisRho,
        EntryKind::PalmAlpha,
        EntryKind::PalmRho,
    ];
    /// Name in tables and JSON.
    pub fn name(self) -> &'static str {
        match self {
            EntryKind::Wrist => "wrist",
            EntryKind::Tips => "tips",
            EntryKind::Joints => "joints",
            EntryKind::AxisAlpha => "axis_alpha",
            EntryKind::AxisRho => "axis_rho",
            EntryKind::PalmAlpha => "palm_alpha",
            EntryKind::PalmRho => "palm_rho",
        }
    }
    fn unit(self) -> &'static str {
        if self.is_angle() {
            "deg"
        } else {
            "px"
        }
    }
    fn is_angle(self) -> bool {
        matches!(self, EntryKind::AxisAlpha | EntryKind::PalmAlpha)
    }
    fn per_finger(self) -> bool {
        matches!(self, EntryKind::Tips | EntryKind::Joints | EntryKind::AxisAlpha | EntryKind::AxisRho)
    }
}

/// The samples of one kind.
#[derive(Debug, Clone, Default)]
struct KindSamples {
    possible: usize,
    errors: Vec<f64>,
    normalised: Vec<f64>,
    nearer_other: usize,
}

impl KindSamples {
    fn push(&mut self, error: f64, std: f64, nearer_other: bool) {
        self.errors.push(error);
        self.normalised.push(error / std);
        self.nearer_other += usize::from(nearer_other);
    }
}

/// Error samples of every entry kind, added frame by frame.
#[derive(Debug, Clone, Default)]
pub struct Attribution {
    kinds: [KindSamples; 7],
}

/// The figures of one entry kind.
#[derive(Debug, Clone, Serialize)]
pub struct KindReport {
    /// Entry kind ([`EntryKind::name`]).
    pub kind: &'static str,
    /// Unit of the errors: "px" or "deg".
    pub unit: &'static str,
    /// Entries the truth's projection has over the frames.
    pub possible: usize,
    /// Entries observed.
    pub present: usize,
    /// `present / possible`.
    pub present_fraction: f64,
    /// Median |error|.
    pub median_error: f64,
    /// 95th percentile of |error|.
    pub p95_error: f64,
    /// Fraction of observed entries with |error| > [`GROSS_ERROR`] (px or degrees).
    pub beyond_10: f64,
    /// Median |error| / claimed std.
    pub median_normalised: f64,
    /// 95th percentile of |error| / claimed std.
    pub p95_normalised: f64,
    /// Per-finger kinds: fraction of observed entries nearer another finger's projected
    /// truth (same joint or segment) than their own.
    pub nearer_other_finger: Option<f64>,
}

fn point_distance(a: &PointObs, b: &PointObs) -> f64 {
    (a.u - b.u).hypot(a.v - b.v)
}

/// The (α, ρ) errors of an observed line against a true one (α wrapped, rad).
fn line_errors(o: &LineObs, t: &LineObs) -> (f64, f64) {
    (wrap_angle(o.alpha - t.alpha).abs(), (o.rho - t.rho).abs())
}

impl Attribution {
    fn kind(&mut self, k: EntryKind) -> &mut KindSamples {
        &mut self.kinds[k as usize]
    }

    /// Adds one frame: `obs` the observation given to the tracker, `truth` the projection
    /// of the true state in the track's labelling, `noise` the tracker's defaults for
    /// entries without their own std.
    pub fn add_frame(&mut self, obs: &Observation, truth: &Observation, noise: &ObsNoise) {
        if let (Some(t), o) = (truth.wrist, obs.wrist) {
            self.kind(EntryKind::Wrist).possible += 1;
            if let Some(o) = o {
                self.kind(EntryKind::Wrist).push(point_distance(&o, &t), o.std.unwrap_or(noise.position), false);
            }
        }
        let fingers = truth.joints.len();
        for f in 0..fingers {
            for j in 0..4 {
                let kind = if j == 3 { EntryKind::Tips } else { EntryKind::Joints };
                if let Some(t) = truth.joints[f][j] {
                    self.kind(kind).possible += 1;
                    if let Some(o) = obs.joints.get(f).and_then(|js| js[j]) {
                        let e = point_distance(&o, &t);
                        let nearer = (0..fingers)
                            .filter(|&g| g != f)
                            .filter_map(|g| truth.joints[g][j])
                            .any(|tg| point_distance(&o, &tg) < e);
                        self.kind(kind).push(e, o.std.unwrap_or(noise.position), nearer);
                    }
                }
                let Some(t) = truth.axes.get(f).and_then(|a| a[j]) else { continue };
                self.kind(EntryKind::AxisAlpha).possible += 1;
                self.kind(EntryKind::AxisRho).possible += 1;
                let Some(o) = obs.axes.get(f).and_then(|a| a[j]) else { continue };
                let (ea, er) = line_errors(&o, &t);
                let others: Vec<(f64, f64)> = (0..fingers)
                    .filter(|&g| g != f)
                    .filter_map(|g| truth.axes.get(g).and_then(|a| a[j]))
                    .map(|tg| line_errors(&o, &tg))
                    .collect();
                let nearer_a = others.iter().any(|(a, _)| *a < ea);
                let nearer_r = others.iter().any(|(_, r)| *r < er);
                self.kind(EntryKind::AxisAlpha).push(
                    ea.to_degrees(),
                    o.std_alpha.unwrap_or(noise.angle).to_degrees(),
                    nearer_a,
                );
                self.kind(EntryKind::AxisRho).push(er, o.std_rho.unwrap_or(noise.offset), nearer_r);
            }
        }
        for e in 0..2 {
            let Some(t) = truth.palm_lines[e] else { continue };
            self.kind(EntryKind::PalmAlpha).possible += 1;
            self.kind(EntryKind::PalmRho).possible += 1;
            let Some(o) = obs.palm_lines[e] else { continue };
            let (ea, er) = line_errors(&o, &t);
            self.kind(EntryKind::PalmAlpha).push(
                ea.to_degrees(),
                o.std_alpha.unwrap_or(noise.angle).to_degrees(),
                false,
            );
            self.kind(EntryKind::PalmRho).push(er, o.std_rho.unwrap_or(noise.offset), false);
        }
    }

    /// How far the observations lie from this truth: the median error of the observed
    /// fingertips (px), or with none the median error of the axes' α (deg); `None` with
    /// neither. The smaller of two labellings' is the one the observations follow.
    pub fn observation_distance(&self) -> Option<f64> {
        [EntryKind::Tips, EntryKind::AxisAlpha]
            .iter()
            .map(|&k| &self.kinds[k as usize].errors)
            .find(|e| !e.is_empty())
            .map(|e| quantile(e, 0.5))
    }

    /// Adds another attribution's samples (pooling sequences).
    pub fn merge(&mut self, other: &Attribution) {
        for (a, b) in self.kinds.iter_mut().zip(&other.kinds) {
            a.possible += b.possible;
            a.errors.extend_from_slice(&b.errors);
            a.normalised.extend_from_slice(&b.normalised);
            a.nearer_other += b.nearer_other;
        }
    }

    /// The figures of every kind, in [`EntryKind::ALL`] order.
    pub fn report(&self) -> Vec<KindReport> {
        EntryKind::ALL
            .iter()
            .map(|&k| {
                let s = &self.kinds[k as usize];
                let n = s.errors.len();
                let frac = |c: usize| if n == 0 { f64::NAN } else { c as f64 / n as f64 };
                KindReport {
                    kind: k.name(),
                    unit: k.unit(),
                    possible: s.possible,
                    present: n,
                    present_fraction: if s.possible == 0 { f64::NAN } else { n as f64 / s.possible as f64 },
                    median_error: quantile(&s.errors, 0.5),
                    p95_error: quantile(&s.errors, 0.95),
                    beyond_10: frac(s.errors.iter().filter(|e| **e > GROSS_ERROR).count()),
                    median_normalised: quantile(&s.normalised, 0.5),
                    p95_normalised: quantile(&s.normalised, 0.95),
                    nearer_other_finger: k.per_finger().then(|| frac(s.nearer_other)),
                }
            })
            .collect()
    }
}

/// The attribution table of one model.
pub fn attribution_table(model: &str, rows: &[KindReport]) -> String {
    let mut s = format!(
        "{model}: observed entries against the truth's projection\n{:<11} {:>4} {:>8} {:>8} {:>8} {:>7} {:>8} {:>8} {:>8}\n",
        "entry", "unit", "present", "median", "p95", ">10", "med e/σ", "p95 e/σ", "nearer"
    );
    for r in rows {
        let nearer = r.nearer_other_finger.map_or_else(|| "-".to_string(), |v| format!("{v:.3}"));
        s += &format!(
            "{:<11} {:>4} {:>8.3} {:>8.2} {:>8.2} {:>7.3} {:>8.2} {:>8.2} {:>8}\n",
            r.kind,
            r.unit,
            r.present_fraction,
            r.median_error,
            r.p95_error,
            r.beyond_10,
            r.median_normalised,
            r.p95_normalised,
            nearer
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use handfit::core::measurement::project;
    use handfit::core::model::HandModel;

    /// A two-finger state with the fingers spread apart (abductions ±0.3, bent a little),
    /// the palm facing the camera (a quarter turn about the hand's x axis).
    fn spread_state() -> Vec<f64> {
        // The shared straight hand (its links and palm), placed, turned and bent.
        let (model, mut x) = handfit::core::testing::straight_two_finger();
        let l = model.layout();
        x[l.tx()] = 160.0;
        x[l.ty()] = 200.0;
        x[l.q(0)] = 0.55;
        x[l.q(1)] = 0.55;
        for (f, a) in [(0, -0.3), (1, 0.3)] {
            x[l.theta(f, 0)] = a;
            x[l.theta(f, 1)] = 0.2;
        }
        x
    }

    fn row<'a>(rows: &'a [KindReport], kind: &str) -> &'a KindReport {
        rows.iter().find(|r| r.kind == kind).unwrap()
    }

    #[test]
    fn the_truth_itself_has_no_error_and_swapped_fingers_are_nearer_the_other() {
        let model = HandModel::two_finger();
        let truth = project(&model, &spread_state()).unwrap();
        let mut exact = Attribution::default();
        exact.add_frame(&truth, &truth, &ObsNoise::default());
        let rows = exact.report();
        for r in &rows {
            assert_eq!(r.present_fraction, 1.0, "{}", r.kind);
            assert!(r.p95_error < 1e-9, "{}", r.kind);
            assert!(r.nearer_other_finger.is_none_or(|v| v == 0.0), "{}", r.kind);
        }
        assert_eq!(row(&rows, "tips").possible, 2);
        assert_eq!(row(&rows, "joints").possible, 6);

        let mut swapped = truth.clone();
        swapped.joints.swap(0, 1);
        swapped.axes.swap(0, 1);
        let mut att = Attribution::default();
        att.add_frame(&swapped, &truth, &ObsNoise::default());
        let rows = att.report();
        assert_eq!(row(&rows, "tips").nearer_other_finger, Some(1.0));
        assert_eq!(row(&rows, "joints").nearer_other_finger, Some(1.0));
        assert_eq!(row(&rows, "axis_alpha").nearer_other_finger, Some(1.0));
        assert!(row(&rows, "tips").median_error > 10.0);
        assert!(row(&rows, "wrist").p95_error < 1e-9);
    }

    #[test]
    fn missing_entries_lower_the_present_fraction_and_stds_normalise() {
        let model = HandModel::two_finger();
        let truth = project(&model, &spread_state()).unwrap();
        let mut obs = truth.clone();
        obs.joints[1][3] = None;
        if let Some(p) = obs.joints[0][3].as_mut() {
            p.u += 3.0;
            p.std = Some(2.0);
        }
        let mut att = Attribution::default();
        att.add_frame(&obs, &truth, &ObsNoise::default());
        let tips = att.report().into_iter().find(|r| r.kind == "tips").unwrap();
        assert_eq!(tips.present_fraction, 0.5);
        assert!((tips.median_error - 3.0).abs() < 1e-9);
        assert!((tips.median_normalised - 1.5).abs() < 1e-9);
    }
}
