//! The JSON Lines records the CLI writes and reads: one `track` record per frame
//! (`handfit track`) and one `truth` record per frame (`handfit synth`).
//!
//! Maps keyed by state name keep the state order of DESIGN.md §3 when written
//! ([`Named`]); readers accept any order.

use std::fmt;

use handfit::core::layout::StateLayout;
use handfit::core::observation::{LineObs, Observation, PointObs};
use handfit::core::tracker::Estimate;
use nalgebra::DVector;
use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// An ordered `{name: value}` map (written in insertion order, read in file order).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Named<T>(pub Vec<(String, T)>);

impl<T> Named<T> {
    /// The value of `name`, if present.
    pub fn get(&self, name: &str) -> Option<&T> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }
}

impl Named<f64> {
    /// Every entry of `values`, named by `layout`.
    pub fn from_state(layout: &StateLayout, values: &DVector<f64>) -> Self {
        Named(layout.names().into_iter().zip(values.iter().copied()).collect())
    }
}

impl<T: Serialize> Serialize for Named<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            map.serialize_entry(k, v)?;
        }
        map.end()
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Named<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<T>(std::marker::PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for V<T> {
            type Value = Named<T>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a map from state names to values")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Named<T>, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = map.next_entry::<String, T>()? {
                    out.push((k, v));
                }
                Ok(Named(out))
            }
        }
        d.deserialize_map(V(std::marker::PhantomData))
    }
}

/// One hypothesis of a track record.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct HypothesisRecord {
    /// Normalised weight (all hypotheses of a frame sum to 1).
    pub weight: f64,
    /// Mean state by name.
    pub mean: Named<f64>,
}

/// The noise a line entry claims: α's and ρ's std and their covariance, each only when
/// the vision stage gave it (else the tracker's default applies).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LineStdRecord {
    /// Std of α (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    /// Std of ρ (px).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rho: Option<f64>,
    /// Covariance of α and ρ (rad·px).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cov_alpha_rho: Option<f64>,
}

impl LineStdRecord {
    fn of(l: &LineObs) -> Option<Self> {
        let r = LineStdRecord { alpha: l.std_alpha, rho: l.std_rho, cov_alpha_rho: l.cov_alpha_rho };
        (r != LineStdRecord::default()).then_some(r)
    }
}

/// The observation a frame produced, in image coordinates (px, rad).
///
/// Values and their claimed noise sit in parallel fields of the same shape: `joints[f][j]`
/// and `joints_std[f][j]`, `axes[f][j]` and `axes_std[f][j]`, and so on; a std entry is
/// null where the value is missing or claims no noise of its own (the tracker's default
/// applies). The std fields arrived with record schema 2 and are empty in older records.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ObservedRecord {
    /// Wrist point `[u, v]`.
    pub wrist: Option<[f64; 2]>,
    /// Fingertip (joint 3) of each finger, `[u, v]`.
    pub tips: Vec<Option<[f64; 2]>>,
    /// Every joint point `joints[f][j]`, j = 0 (knuckle) .. 3 (tip).
    pub joints: Vec<[Option<[f64; 2]>; 4]>,
    /// Segment axes `axes[f][j]` as `[alpha, rho]`.
    pub axes: Vec<[Option<[f64; 2]>; 4]>,
    /// The palm's two long edges as `[alpha, rho]`.
    pub palm_lines: [Option<[f64; 2]>; 2],
    /// Std (px, per coordinate) of the wrist point.
    #[serde(default)]
    pub wrist_std: Option<f64>,
    /// Std (px, per coordinate) of each joint point, `joints_std[f][j]`.
    #[serde(default)]
    pub joints_std: Vec<[Option<f64>; 4]>,
    /// Noise of each segment axis, `axes_std[f][j]`.
    #[serde(default)]
    pub axes_std: Vec<[Option<LineStdRecord>; 4]>,
    /// Noise of each palm edge.
    #[serde(default)]
    pub palm_lines_std: [Option<LineStdRecord>; 2],
}

impl ObservedRecord {
    /// The record of `obs` for a model with `fingers` fingers (missing fingers are null).
    pub fn from_observation(obs: &Observation, fingers: usize) -> Self {
        let point = |p: &Option<PointObs>| p.map(|p| [p.u, p.v]);
        let line = |l: &Option<LineObs>| l.map(|l| [l.alpha, l.rho]);
        let point_std = |p: &Option<PointObs>| p.and_then(|p| p.std);
        let line_std = |l: &Option<LineObs>| l.as_ref().and_then(LineStdRecord::of);
        let joints: Vec<[Option<[f64; 2]>; 4]> =
            (0..fingers).map(|f| obs.joints.get(f).map(|js| js.each_ref().map(point)).unwrap_or([None; 4])).collect();
        ObservedRecord {
            wrist: point(&obs.wrist),
            tips: joints.iter().map(|j| j[3]).collect(),
            joints,
            axes: (0..fingers)
                .map(|f| obs.axes.get(f).map(|ls| ls.each_ref().map(line)).unwrap_or([None; 4]))
                .collect(),
            palm_lines: obs.palm_lines.each_ref().map(line),
            wrist_std: point_std(&obs.wrist),
            joints_std: (0..fingers)
                .map(|f| obs.joints.get(f).map(|js| js.each_ref().map(point_std)).unwrap_or([None; 4]))
                .collect(),
            axes_std: (0..fingers)
                .map(|f| obs.axes.get(f).map(|ls| ls.each_ref().map(line_std)).unwrap_or([None; 4]))
                .collect(),
            palm_lines_std: obs.palm_lines.each_ref().map(line_std),
        }
    }
}

/// Per-stage wall-clock times of one frame (µs).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct TimingRecord {
    /// Reading and decoding the PNG.
    pub decode: u64,
    /// Mask and features.
    pub vision: u64,
    /// Rough pose and observation assembly.
    pub rough: u64,
    /// The tracker step.
    pub filter: u64,
}

/// The schema version `track` writes: 2 added `schema` itself and the observed entries'
/// stds ([`ObservedRecord`]); 3 added the mixture flag and the mixture's angle bands
/// ([`TrackRecord::mixture`], [`TrackRecord::mixture_angles`]); 4 added which of several
/// tracks a frame reports ([`TrackRecord::track`]); records without `schema` are version 1.
pub const TRACK_SCHEMA: u32 = 4;

fn schema_1() -> u32 {
    1
}

/// One line of `track.jsonl`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrackRecord {
    /// Record schema version ([`TRACK_SCHEMA`]; 1 when absent).
    #[serde(default = "schema_1")]
    pub schema: u32,
    /// Frame index (0-based, in the order the frames were tracked).
    pub frame: usize,
    /// The frame's file as given on the command line (or found in the folder).
    pub file: String,
    /// Mean of the most probable hypothesis, every state name of DESIGN.md §3.
    pub mean: Named<f64>,
    /// Its standard deviations (square roots of the covariance diagonal).
    pub std: Named<f64>,
    /// Weak-perspective scale `s = |q|²` as `[value, std]`.
    pub scale: [f64; 2],
    /// Scale-free lengths `s·r` (px as seen) of every shape entry as `[value, std]`.
    pub scale_free: Named<[f64; 2]>,
    /// Every hypothesis, most probable first.
    pub hypotheses: Vec<HypothesisRecord>,
    /// True when more than one hypothesis carries weight: `mean` and `std` are then the
    /// most probable component's band of a mixture, and `mixture_angles` the whole
    /// mixture's ([`Estimate::is_mixture`]). False in records before schema 3.
    #[serde(default)]
    pub mixture: bool,
    /// Every joint angle's `[mean, std]` (rad) from the moments of the mixture of all the
    /// hypotheses ([`Estimate::mixture_angles`]); equal to `mean` and `std` when `mixture`
    /// is false. Empty in records before schema 3.
    #[serde(default)]
    pub mixture_angles: Named<[f64; 2]>,
    /// What the vision stage observed (all null when no hand was found).
    pub observed: ObservedRecord,
    /// True when no hand was found: the estimate is a pure prediction.
    pub no_hand: bool,
    /// True when the tracker restarted at this frame because the track was lost or
    /// drifting (the vision pipeline's recovery); absent in records of older versions.
    #[serde(default)]
    pub reinitialised: bool,
    /// Which of several tracks (`--tracks K`) the estimate is: 0 to K − 1, the track whose
    /// outline has fitted best so far; 0 with one track and in records before schema 4.
    #[serde(default)]
    pub track: usize,
    /// Stage timings.
    pub timing_us: TimingRecord,
}

/// What a frame's record says beside the estimate and the observation.
#[derive(Debug, Clone, Copy, Default)]
pub struct FrameFlags {
    /// No hand was found ([`TrackRecord::no_hand`]).
    pub no_hand: bool,
    /// The track restarted at this frame ([`TrackRecord::reinitialised`]).
    pub reinitialised: bool,
    /// The track reported ([`TrackRecord::track`]).
    pub track: usize,
}

impl TrackRecord {
    /// The record of an estimate.
    pub fn new(
        frame: usize,
        file: String,
        est: &Estimate,
        obs: &Observation,
        FrameFlags { no_hand, reinitialised, track }: FrameFlags,
        timing_us: TimingRecord,
    ) -> Self {
        let l = &est.layout;
        TrackRecord {
            schema: TRACK_SCHEMA,
            frame,
            file,
            mean: Named::from_state(l, &est.mean),
            std: Named::from_state(l, &est.std()),
            scale: [est.scale, est.scale_std],
            scale_free: Named(est.scale_free.iter().map(|s| (s.name.clone(), [s.value, s.std])).collect()),
            hypotheses: est
                .hypotheses
                .iter()
                .map(|h| HypothesisRecord { weight: h.weight, mean: Named::from_state(l, &h.mean) })
                .collect(),
            mixture: est.is_mixture(),
            mixture_angles: Named(est.mixture_angles().into_iter().map(|b| (b.name, [b.mean, b.std])).collect()),
            observed: ObservedRecord::from_observation(obs, l.fingers()),
            no_hand,
            reinitialised,
            track,
            timing_us,
        }
    }
}

/// The projected points of a true state (px).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ProjectedRecord {
    /// Wrist `[u, v]`.
    pub wrist: [f64; 2],
    /// Fingertip of each finger `[u, v]`.
    pub tips: Vec<[f64; 2]>,
}

/// One line of `truth.jsonl`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TruthRecord {
    /// Frame index.
    pub frame: usize,
    /// The frame's PNG (file name, relative to the truth file's folder).
    pub file: String,
    /// The true state, every state name of DESIGN.md §3.
    pub truth: Named<f64>,
    /// The true weak-perspective scale `s = |q|²`.
    pub scale: f64,
    /// The true scale-free lengths `s·r` (px).
    pub scale_free: Named<f64>,
    /// Projected wrist and fingertips.
    pub projected: ProjectedRecord,
}

#[cfg(test)]
mod tests {
    use super::*;
    use handfit::core::constraints::ConstraintSet;
    use handfit::core::tracker::{HypothesisSummary, Tracker, TrackerConfig};
    use nalgebra::{DMatrix, DVector};

    #[test]
    fn a_record_of_two_weighted_hypotheses_flags_the_mixture_and_gives_its_angle_bands() {
        let (model, x) = handfit::core::testing::straight_two_finger();
        let l = model.layout();
        let (mean, cov) = (DVector::from_vec(x), DMatrix::identity(l.dim(), l.dim()) * 0.01);
        let cons = ConstraintSet::for_layout(&l);
        let tracker = Tracker::new(model, cons, mean, cov, TrackerConfig::default()).unwrap();
        let mut est = tracker.estimate();
        let mut other = est.hypotheses[0].clone();
        let i = l.theta(1, 2);
        other.mean[i] += 0.5;
        est.hypotheses = vec![
            HypothesisSummary { weight: 0.75, ..est.hypotheses[0].clone() },
            HypothesisSummary { id: 1, weight: 0.25, ..other },
        ];
        let record = |est: &Estimate| {
            let r = TrackRecord::new(
                0,
                "f.png".into(),
                est,
                &Observation::empty(),
                FrameFlags::default(),
                TimingRecord::default(),
            );
            serde_json::to_value(&r).unwrap()
        };
        let r = record(&est);
        assert_eq!(r["schema"], TRACK_SCHEMA);
        assert_eq!(r["mixture"], true);
        // The main band stays the most probable hypothesis'; the mixture's spans both.
        assert_eq!(r["std"]["theta_1_2"], 0.1);
        let band = r["mixture_angles"]["theta_1_2"].as_array().unwrap();
        let (mu, var) = (0.25 * 0.5, 0.01 + 0.75 * 0.25 * 0.5f64.powi(2));
        assert!(
            (band[0].as_f64().unwrap() - mu).abs() < 1e-12 && (band[1].as_f64().unwrap() - var.sqrt()).abs() < 1e-12
        );
        assert_eq!(r["mixture_angles"]["theta_0_2"], serde_json::json!([0.0, 0.1]));
        // One hypothesis: no mixture.
        est.hypotheses.truncate(1);
        assert_eq!(record(&est)["mixture"], false);
    }
}
