//! The pipeline's settings: what it observes in a frame ([`ObserveConfig`]), how it starts
//! ([`InitConfig`]) and recovers ([`RecoveryConfig`]), all of it ([`PipelineConfig`]), and
//! their validation.

use handfit_core::constraints::ConstraintSet;
use handfit_core::model::HandModel;
use handfit_core::prior::RoughPrior;
use handfit_core::tracker::{SmootherConfig, TrackerConfig};

use crate::assemble::AssembleConfig;
use crate::error::{Result, VisionError};
use crate::features::FeatureConfig;
use crate::guided::GuidedConfig;
use crate::mask::MaskConfig;
use crate::outline::OutlineConfig;
use crate::rough::{RoughConfig, RoughEvery};

use super::NoiseAdaptationConfig;

/// Settings of [`observe`](super::observe): features, rough stage, assembly.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObserveConfig {
    /// Feature extraction.
    pub features: FeatureConfig,
    /// Rough pose stage.
    pub rough: RoughConfig,
    /// Observation assembly.
    pub assemble: AssembleConfig,
    /// Measure the fingers along the prediction ([`observation_guided`](crate::guided::observation_guided)) instead of from
    /// the rough stage's correspondence (default `None`: the feature path). The wrist and
    /// palm lines still come from the feature path.
    pub guided: Option<GuidedConfig>,
    /// Drop every entry block whose innovation at the prediction lies beyond the χ²₂
    /// quantile of this probability ([`gate_observation`](crate::guided::gate_observation); default `None`: no gate).
    pub gate_probability: Option<f64>,
    /// A whole-silhouette anchor: the rough stage's best match (the pose whose rendering
    /// overlaps the silhouette best near the prediction) enters the record as its
    /// projected wrist and joints, each with this std (px), wherever the measurement left
    /// that entry out (default `None`: no anchor).
    pub anchor_std_px: Option<f64>,
    /// Measure the whole silhouette outline in the update ([`crate::outline`]): distance
    /// residuals between the model's outline and the silhouette's boundary, both ways,
    /// beside the record's entries that [`OutlineConfig::record`] keeps (default: on, with
    /// [`OutlineConfig::default`]; `None`, the record alone). In TOML a table
    /// `[observe.outline]` with its settings, `outline = true` for the defaults, or
    /// `outline = false` for the record alone.
    #[serde(with = "outline_switch")]
    pub outline: Option<OutlineConfig>,
    /// Learn each entry kind's noise from the sequence's own innovations at the prediction
    /// and scale the record's stds by it ([`NoiseAdaptationConfig`]; default `None`: the
    /// record's stds as assembled).
    pub noise_adaptation: Option<NoiseAdaptationConfig>,
}

/// The default observation: the feature record with the outline measurement
/// ([`OutlineConfig::default`]). Over 42 foreign and 64 own-renderer runs, with five tracks,
/// the outline ends fewer tracks lost and smaller length errors than the record alone on
/// both models (docs/findings/image-path.md, "The default path").
impl Default for ObserveConfig {
    fn default() -> Self {
        Self {
            features: FeatureConfig::default(),
            rough: RoughConfig::default(),
            assemble: AssembleConfig::default(),
            guided: None,
            gate_probability: None,
            anchor_std_px: None,
            outline: Some(OutlineConfig::default()),
            noise_adaptation: None,
        }
    }
}

/// `ObserveConfig::outline` in a configuration file: a table of settings, or a boolean
/// (`true` the default settings, `false` no outline). TOML has no null, so a boolean is how
/// a file turns off what is on by default.
mod outline_switch {
    use serde::de::{self, MapAccess, Visitor};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::outline::OutlineConfig;

    pub(super) fn serialize<S: Serializer>(value: &Option<OutlineConfig>, s: S) -> Result<S::Ok, S::Error> {
        match value {
            Some(c) => c.serialize(s),
            None => s.serialize_bool(false),
        }
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<OutlineConfig>, D::Error> {
        struct Switch;
        impl<'de> Visitor<'de> for Switch {
            type Value = Option<OutlineConfig>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a table of outline settings, or true / false")
            }
            fn visit_bool<E: de::Error>(self, on: bool) -> Result<Self::Value, E> {
                Ok(on.then(OutlineConfig::default))
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
                OutlineConfig::deserialize(de::value::MapAccessDeserializer::new(map)).map(Some)
            }
        }
        d.deserialize_any(Switch)
    }
}

impl ObserveConfig {
    /// Checks the documented ranges of every part.
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        self.features.validate()?;
        self.rough.validate()?;
        self.assemble.validate()?;
        if let Some(g) = &self.guided {
            g.validate()?;
        }
        if let Some(o) = &self.outline {
            o.validate()?;
        }
        if let Some(n) = &self.noise_adaptation {
            n.validate()?;
        }
        if let Some(p) = self.gate_probability {
            if !(p > 0.0 && p < 1.0) {
                return Err(VisionError::InvalidConfig {
                    field: "observe.gate_probability",
                    value: p.to_string(),
                    reason: "must be in (0, 1)",
                });
            }
        }
        if let Some(s) = self.anchor_std_px {
            if !(s.is_finite() && s > 0.0) {
                return Err(VisionError::InvalidConfig {
                    field: "observe.anchor_std_px",
                    value: s.to_string(),
                    reason: "must be finite and > 0",
                });
            }
        }
        Ok(())
    }
}

/// How the first frame's belief is made when no prior is given ([`Pipeline::new`](super::Pipeline::new)).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitConfig {
    /// Palm rolls about the hand's long axis tried, rad (default −165°, −150°, …, 180°
    /// in 15° steps; 0° puts the flexion plane in the image plane, ±90° the palm facing
    /// or turned away from the camera). Near the edge-on view the silhouette's width
    /// changes fast with the roll and with it the scale guessed from the palm's width, so
    /// 30° steps can leave every guess outside the rough stage's reach
    /// (`docs/findings/settings.md`).
    pub rolls: Vec<f64>,
    /// Tilts of the hand's long axis toward (+) or away from the camera tried with each
    /// roll, rad (default −30°, 0°, 30°): motions start from arbitrary poses, and a palm
    /// pointing at the camera shortens in the image by cos(tilt) — 13 % at 30°, which the
    /// rough stage's scale search still reaches; the steps leave no tilt in [−45°, 45°]
    /// farther than 15° from a guess.
    pub pitches: Vec<f64>,
    /// Finger configurations tried with each roll and tilt: every finger's flexions and
    /// abduction on a grid over its joint ranges ([`InitConfig::flexion_steps`] values of
    /// the proximal flexion × as many of the two distal ones, held equal, × 3 abductions),
    /// one finger at a time, twice over the fingers, and the best
    /// [`InitConfig::refine_guesses`] of all rolls and tilts refined by the rough stage
    /// (default true; false: every roll and tilt refined by the rough stage from the
    /// joints' range centres). The rough stage's own search moves each joint by its std
    /// about the prior's range centre, which does not reach a finger bent far from it
    /// (measured in `docs/findings/settings.md`).
    pub finger_grid: bool,
    /// Values per flexion range in the finger grid (default 4: 0°, 30°, 60°, 90° on the
    /// 0–90° ranges, so no flexion is more than 15° from a grid value, within the rough
    /// stage's refinement).
    pub flexion_steps: usize,
    /// Palm guesses (rolls × tilts, fingers straight) given the finger grid, best overlap
    /// first (default 72: all of the default 24 rolls × 3 tilts). The grid costs 48
    /// renderings per finger and pass; fewer guesses measured no better than no grid
    /// (`docs/findings/settings.md`).
    pub grid_guesses: usize,
    /// Guesses refined by the rough stage after the finger grid (default 3).
    pub refine_guesses: usize,
    /// How the finger grid scores a configuration ([`GridScore`]; default
    /// [`GridScore::Overlap`]).
    pub grid_score: GridScore,
    /// After the finger grid, on the guesses the rough stage refines
    /// ([`InitConfig::refine_guesses`], at least one per track): each pair of neighbouring
    /// fingers set jointly to the pair of grid configurations that best overlaps the
    /// silhouette, once over the pairs (default false). One finger at a time cannot swap two
    /// fingers that each sit on the other's silhouette finger: moving either alone uncovers
    /// pixels the other does not cover. Costs (48)² = 2304 renderings per pair and refined
    /// guess with the default grid (four pairs for five fingers), against 480 per guess of
    /// the finger grid.
    pub grid_pairs: bool,
    /// After the finger grid (and the opt-in searches above), on the guesses the rough
    /// stage refines ([`InitConfig::refine_guesses`], at least one per track): coordinate
    /// moves of the palm's rotation (about the camera's axis and the hand's three), the
    /// scale, the palm's width, length and thickness and the fingers' lengths (one finger
    /// and all together), each kept where it raises the grid's score ([`GridScore`]) without
    /// pushing the shape out of the constraints, in three rounds of halving steps (7.5° and
    /// 10 % first), the finger grid again after each (default false). The guesses hold the
    /// shape at the constraints' range centres and take the scale from the palm circle
    /// under that shape, so a palm longer, narrower or thinner than the centres is guessed
    /// at a wrong scale and roll. Costs about three finger grids per refined guess; no gain
    /// on the foreign first frames, so off (`docs/findings/settings.md`).
    pub palm_search: bool,
    /// On the first frame only (restarts keep their shape as before): the guesses' shape, the
    /// rough stage's refinement of them and the tracker's initial belief take the constraints'
    /// range-centre prior cut by the sizes the silhouette shows at each guess's scale (default
    /// false). The palm's length (wrist to the finger bases) bounds `palm_h` from above (by
    /// the largest tilt of [`InitConfig::pitches`] and the knuckle's cap) and, with the
    /// protrusions' lengths, from below (by the longest finger the constraints allow), and
    /// straight protrusions bound the fingers' lengths from below (foreshortening and flexion
    /// toward the camera only shorten them); each bound widened by twice the length's own
    /// noise, the constraints still applied (`pipeline/init/shape.rs`). The bounds hold the
    /// truth on every foreign first frame but are one-sided, and no gain, so off
    /// (`docs/findings/image-path.md`).
    pub shape_from_silhouette: bool,
    /// Std of the wrist position in the search, px (default 8).
    pub search_translation_std: f64,
    /// Std of each quaternion component in the search (default 0.08).
    pub search_quaternion_std: f64,
    /// Std of each joint angle in the search, rad (default 25°).
    pub search_angle_std: f64,
    /// The tracker's prior around the chosen pose (default [`RoughPrior::default`]'s stds).
    pub translation_std: f64,
    /// See [`InitConfig::translation_std`].
    pub quaternion_std: f64,
    /// See [`InitConfig::translation_std`], rad.
    pub angle_std: f64,
}

impl Default for InitConfig {
    fn default() -> Self {
        let p = RoughPrior::default();
        Self {
            rolls: (-11..=12).map(|k| f64::from(k * 15).to_radians()).collect(),
            pitches: [-30.0f64, 0.0, 30.0].iter().map(|d| d.to_radians()).collect(),
            finger_grid: true,
            flexion_steps: 4,
            grid_guesses: 72,
            refine_guesses: 3,
            grid_score: GridScore::Overlap,
            grid_pairs: false,
            palm_search: false,
            shape_from_silhouette: false,
            search_translation_std: 8.0,
            search_quaternion_std: 0.08,
            search_angle_std: 25f64.to_radians(),
            translation_std: p.translation_std,
            quaternion_std: p.quaternion_std,
            angle_std: p.angle_std,
        }
    }
}

/// How the first-frame finger grid ([`InitConfig::finger_grid`]) scores a finger
/// configuration.
///
/// The overlap counts a silhouette pixel as explained by whichever model shape covers it.
/// Neighbouring fingers overlap in the image, so a finger laid over its neighbour's pixels
/// (or the palm's) costs the overlap almost nothing, and the grid, moving one finger at a
/// time, can leave it there. The outline fit ([`outline_fit`](crate::outline::outline_fit))
/// also counts every stretch of the model's visible outline that lies off the silhouette's
/// boundary, and every boundary stretch no model outline explains: a finger inside its
/// neighbour's silhouette puts its sides inside the silhouette and leaves its own finger's
/// boundary unexplained, which costs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GridScore {
    /// The grid on every palm guess by the overlap (IoU) of the whole rendering (default).
    #[default]
    Overlap,
    /// The grid by the overlap as [`GridScore::Overlap`]; then every palm guess ranked by
    /// the outline fit of its grid configuration (gated at
    /// [`OutlineConfig::max_distance_px`](crate::outline::OutlineConfig::max_distance_px)'s
    /// default, as the tracks' fit), and on the best as many as the rough stage refines
    /// ([`InitConfig::refine_guesses`], at least one per track) the grid again from there,
    /// scored by the outline fit, twice over the fingers. One outline fit costs about as
    /// much as 15–30 of the scorer's overlaps (0.12–0.26 ms against about 8 µs), so only
    /// the refined guesses are searched with it: 480 fits per guess for five fingers.
    Outline,
}

/// Track-loss detection and recovery.
///
/// The rough stage matches candidates around the tracker's prediction; when even its best
/// candidate overlaps the silhouette by less than `min_iou`, the prediction has left the
/// hand (typically after one bad update, the constant-velocity model carries the scale or
/// the pose away while few features are observed). The pipeline then searches the frame as
/// it does the first one ([`InitConfig`]) and restarts the tracker from the result (pose
/// and shape, as at the first frame) if it matches better than the lost prediction. A
/// lost track's shape is not trusted: a run that lost the hand had also pushed palm_w to
/// its bound. A given prior that misses the first frame is caught the same way.
///
/// A track can also drift while the rough stage still finds the hand: with few features
/// observed (fingers bent out of view, only the palm edges), the filter's scale and
/// out-of-plane rotation trade off, and the constant-velocity model carries the scale
/// away while the rough search, free to move from the prediction, keeps matching the
/// silhouette. So the tracker's own prediction is scored too: when it overlaps the
/// silhouette far less than the rough stage's best match does (`min_prediction_ratio`)
/// for `drift_frames` frames in a row, the tracker restarts around the rough stage's best
/// candidate's pose, with the first frame's prior (shape from the constraints' ranges, as
/// after a lost track).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecoveryConfig {
    /// IoU of the rough stage's best candidate below which the track counts as lost
    /// (default 0.6; 0 disables recovery), well below a followed hand's match
    /// (`docs/findings/settings.md`).
    pub min_iou: f64,
    /// The track counts as drifting when its prediction (the mean, rendered with the rough
    /// stage's widths) overlaps the silhouette by less than this fraction of the rough
    /// stage's best match's IoU (default 0.6; 0 disables). Relative, so that a frame every
    /// candidate fits poorly does not count. The default lies between followed and drifting
    /// tracks' ratios (`docs/findings/settings.md`).
    pub min_prediction_ratio: f64,
    /// Consecutive frames below `min_prediction_ratio` before a drifting track restarts
    /// (default 3, at least 1): a prediction can dip for a frame or two and come back by
    /// itself (the bundled fixture's frames 31–32 at 0.49 and 0.54, back at 0.66 and 0.79),
    /// while a drift stays down.
    pub drift_frames: usize,
    /// A restart keeps the tracker's shape belief instead of resetting it to the prior:
    /// the scale-free lengths `s·r` are kept (the absolute lengths rescaled to the
    /// restart's scale) and the shape covariance is inflated by this factor, each variance
    /// capped at the prior's (default `None`: the prior's shape, as at the first frame).
    /// The shape is time-invariant, so what earlier frames measured stays true after the
    /// pose was lost — unless bad measurements had gone into it.
    pub keep_shape: Option<f64>,
}

impl Default for RecoveryConfig {
    fn default() -> Self {
        RecoveryConfig { min_iou: 0.6, min_prediction_ratio: 0.6, drift_frames: 3, keep_shape: None }
    }
}

/// Settings of a [`Pipeline`](super::Pipeline).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// Silhouette extraction.
    pub mask: MaskConfig,
    /// Features, rough stage, assembly.
    pub observe: ObserveConfig,
    /// The tracker.
    pub tracker: TrackerConfig,
    /// First-frame initialisation (when no prior is given), also used to recover a lost track.
    pub init: InitConfig,
    /// Track-loss detection and recovery.
    pub recovery: RecoveryConfig,
    /// Report a fixed-lag smoother's estimate ([`SmoothingWindow`](handfit_core::tracker::SmoothingWindow), fed with the tracker's
    /// steps) instead of the tracker's: honest uncertainty at milliseconds per frame.
    /// `None` (the default): the tracker's estimate. With a fixed scale every window frame
    /// holds it.
    pub smoother: Option<SmootherConfig>,
    /// Several tracks of the sequence from different starts, the output the best-fitting
    /// one's pose with the tracks' median shape (default: [`DEFAULT_TRACKS`] tracks).
    pub tracks: TracksConfig,
    /// The hand's size in the image against the one the pixel settings are stated for
    /// ([`ImageScale`]; default 1: the settings as they are). In TOML a top-level
    /// `image_scale = 2.0`, before the first table.
    pub image_scale: ImageScale,
}

/// How many times larger the hand is in the image, in pixels, than on the images the
/// pipeline's pixel settings are stated for: the bundled sequences and the project's own
/// renderer's at 320 × 240 ([`PipelineConfig::image_scale`], applied by
/// [`PipelineConfig::at_image_scale`]; default 1).
///
/// Every length the settings give in pixels (gates, search windows, sample spacings,
/// correlation lengths, floors, noise stds, the motion's translation noise) was chosen on
/// hands of one size in the image. The same hand seen nearer, or by a camera of more
/// pixels, shows every length `k` times longer; settings stated in pixels do not follow on
/// their own. Measured on the foreign sequences enlarged twice (every pixel replicated),
/// the defaults end farther off than on the originals, and `image_scale = 2` brings the
/// five-finger sequences back near the originals' figures (docs/findings/image-scale.md).
/// It is not measured from the images: the silhouette's palm radius in one frame changes
/// with the pose by a factor of three or more on hands of one size (same page).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(transparent)]
pub struct ImageScale(pub f64);

impl Default for ImageScale {
    fn default() -> Self {
        ImageScale(1.0)
    }
}

impl PipelineConfig {
    /// These settings for an image whose hand is `k` times the size (in pixels) of the one
    /// they are stated for ([`ImageScale`]): every pixel length × `k` — the mask clean-up's
    /// radius (rounded to whole pixels, at least 1 where it was on), the features'
    /// pixel floors and tolerances, the rough stage's pixel gates, the assembly's pixel
    /// floors, gates and stds, the outline's spacing, boundary std, correlation length,
    /// gate and window cap, the anchor's std, the tracker's position and offset noise and
    /// its translation process noise, the first frame search's translation std. The
    /// quaternion's process noise and search std × √k (its norm is √s, and s grows with
    /// `k`); the rough stage's prior weight × k² (its cost counts pixels of area). Angles,
    /// ratios, probabilities and counts stay; so do the absolute shape's settings (the
    /// scale absorbs `k`). `image_scale` becomes 1 (applied). The image's own pixel noise
    /// (about a pixel at any size) is scaled too: for a sharper image of a nearer hand the
    /// boundary's std is then over-stated, which widens the bands rather than narrowing
    /// them.
    pub fn at_image_scale(&self, k: f64) -> Self {
        let mut c = self.clone();
        let root = k.sqrt();
        // The clean-up's structuring element, rounded to whole pixels (at least the given
        // radius's 0 or 1 where it rounds to nothing: a clean-up asked for stays on).
        let radius = f64::from(c.mask.cleanup_radius) * k;
        c.mask.cleanup_radius =
            if c.mask.cleanup_radius == 0 { 0 } else { radius.round().clamp(1.0, f64::from(u8::MAX)) as u8 };
        let f = &mut c.observe.features;
        f.min_palm_radius_px *= k;
        f.palm_plateau_px *= k;
        f.min_defect_depth_px *= k;
        f.wrist_width_tolerance_px *= k;
        let r = &mut c.observe.rough;
        r.link_gate_px *= k;
        r.tip_gate_px *= k;
        r.prior_weight *= k * k;
        let a = &mut c.observe.assemble;
        a.min_segment_px *= k;
        a.occlusion_clearance_px *= k;
        a.position_floor_px *= k;
        a.offset_floor_px *= k;
        a.wrist_std_px *= k;
        a.border_cut_wrist_std_px = a.border_cut_wrist_std_px.map(|v| v * k);
        a.fallback_wrist_std_px = a.fallback_wrist_std_px.map(|v| v * k);
        a.palm_line_gate_px *= k;
        a.palm_line_agreement_px *= k;
        c.observe.outline = c.observe.outline.map(|o| o.at_image_scale(k));
        c.observe.anchor_std_px = c.observe.anchor_std_px.map(|v| v * k);
        let t = &mut c.tracker;
        t.process_noise.translation *= k;
        t.process_noise.quaternion *= root;
        t.obs_noise.position *= k;
        t.obs_noise.offset *= k;
        c.init.search_translation_std *= k;
        c.init.search_quaternion_std *= root;
        c.image_scale = ImageScale::default();
        c
    }

    /// The fastest path: the feature record alone (no outline measurement) and one track,
    /// the paper's path from a silhouette to the tracker, every other setting at its
    /// default. A fifth to a third of the default's time per frame (criterion 3.04 against
    /// 14.70 ms, the bundled sequence 0.22 against 0.74 s; BENCHMARKS.md), with more restarts and
    /// larger errors on silhouettes of other renderers (docs/findings/image-path.md, "The
    /// default path"). In TOML: `[observe] outline = false` and `[tracks] count = 1`.
    pub fn record_only() -> Self {
        Self {
            observe: ObserveConfig { outline: None, ..ObserveConfig::default() },
            tracks: TracksConfig { count: 1, ..TracksConfig::default() },
            ..Self::default()
        }
    }
}

/// The most tracks a pipeline runs ([`TracksConfig::count`]): each costs a whole track.
pub const MAX_TRACKS: usize = 16;

/// Several tracks of one sequence ([`PipelineConfig::tracks`]). The image loop settles in
/// one optimum and seldom leaves it, and which one depends on where it starts: track 0
/// starts from the first frame's prior (the search's, or the one given). Every other track
/// starts from the first frame search's next-best refined guess, as many refined as there
/// are tracks ([`InitConfig::refine_guesses`] at least), each with the prior's spread
/// around it: other palm tilts and rolls, which is where the search errs. With a given
/// prior, or fewer guesses than tracks, the rest start from the prior with their means drawn
/// from the prior itself (seeded). The starts are distinct: a guess whose belief projects
/// within the outline's gate of a kept one's is passed over. Every track takes every frame;
/// the best-fitting track is the one with the least mean outline fit so far
/// ([`outline_fit`](crate::outline::outline_fit) at its estimate: how much of the silhouette
/// its model leaves unexplained and how much of its model lies off the silhouette), which
/// needs no truth and is lowest where a track has not lost a limb; each frame reports its
/// estimate, or its pose with the tracks' mixture as the shape ([`TracksConfig::report`]). A
/// track that merges with another (projected within the record's position noise) restarts
/// from a search of the frame for a distinct pose, at most once per ten frames.
///
/// Tracks 1.. take each frame in parallel on the calling rayon pool (the global pool, or
/// the one a caller installs; `RAYON_NUM_THREADS` sets the global pool's size) after track
/// 0: every track steps its own state on the shared mask, so the results do not depend on
/// the number of threads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TracksConfig {
    /// Tracks (default [`DEFAULT_TRACKS`], at most [`MAX_TRACKS`]).
    pub count: usize,
    /// Seed of the drawn starts (default 0; the search's guesses are not drawn).
    pub seed: u64,
    /// What a frame reports of its tracks (default [`TrackReport::Median`]).
    pub report: TrackReport,
    /// The rough stage's schedule of tracks 1.. ([`RoughConfig::every`] of their pipelines;
    /// `None`, the default: the pipeline's own, `[observe.rough] every`). Track 0 keeps the
    /// pipeline's. TOML: `rough_every = "when_needed"`. Opt-in: with `when_needed` a
    /// tracked frame of the bundled two-finger fixture costs 0.7 of the instructions (149 M
    /// against 209 M), but over 42 foreign and 64 own runs the accuracy left today's spread
    /// in three of the four groups (docs/findings/speed.md, "The default path's frame").
    pub rough_every: Option<RoughEvery>,
}

/// Tracks of the default pipeline: 5. A median of five holds against two lost tracks, of
/// three against one; over 42 foreign and 64 own-renderer runs with the outline, five
/// tracks' median covered the lengths 0.85–0.93 of the time against 0.80–0.88 for three,
/// at about twice three's cost (docs/findings/settings.md, "Several tracks").
pub const DEFAULT_TRACKS: usize = 5;

impl Default for TracksConfig {
    fn default() -> Self {
        Self { count: DEFAULT_TRACKS, seed: 0, report: TrackReport::default(), rough_every: None }
    }
}

/// What a frame of several tracks reports ([`TracksConfig::report`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackReport {
    /// The estimate of the track with the least mean outline fit so far. On foreign
    /// silhouettes its bands are its own and cover the truth's lengths a third of the time
    /// (s·r coverage 0.28–0.36), where the tracks end apart.
    BestFit,
    /// The best-fitting track's pose (`mean`, `cov`), with the shape answer of all tracks:
    /// `scale`, `scale_std` and `scale_free` are the moments of the tracks' equal-weight
    /// mixture, and `hypotheses` lists the tracks (so [`Estimate::mixture`] is their
    /// mixture). Every track estimates the same time-invariant shape from the same frames,
    /// and where the outline fit cannot tell which track is right their spread is
    /// uncertainty the pick would hide. Each track is first put in the best track's finger
    /// labelling (the two-finger mirror, DESIGN §7) and quaternion sign. Equal weights give
    /// a lost track as much say as the others, and the outline fit does not flag one whose
    /// lengths are off in depth (on the bundled two-finger fixture one of five tracks ends
    /// 45 px off and the mixture 11 px; docs/findings/image-path.md).
    ///
    /// [`Estimate::mixture`]: handfit_core::tracker::Estimate::mixture
    Mixture,
    /// As [`TrackReport::Mixture`], with robust moments (the default): each of `scale` and
    /// `scale_free` is the tracks' median, and its std combines the tracks' median variance
    /// with their spread measured by the median absolute deviation (corrected for the
    /// number of tracks). A minority of lost tracks moves neither, however far they end,
    /// where each lost track moves the mixture's mean by its share of the error. Over 42
    /// foreign and 64 own runs with 5 tracks its lengths are as accurate as the mixture's
    /// or better, and its bands cover 0.83–0.93 of the truths, a little less than the
    /// mixture's and narrower (docs/findings/image-path.md, seventh round).
    #[default]
    Median,
}

impl TrackReport {
    /// The names [`TrackReport::parse`] takes, as in a configuration file.
    pub const NAMES: [&'static str; 3] = ["best_fit", "mixture", "median"];

    /// This report's name, as [`TrackReport::parse`] takes it.
    pub fn name(self) -> &'static str {
        match self {
            TrackReport::BestFit => "best_fit",
            TrackReport::Mixture => "mixture",
            TrackReport::Median => "median",
        }
    }

    /// The report of one of [`TrackReport::NAMES`].
    ///
    /// # Errors
    /// [`VisionError::InvalidConfig`] for any other name.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "best_fit" => Ok(TrackReport::BestFit),
            "mixture" => Ok(TrackReport::Mixture),
            "median" => Ok(TrackReport::Median),
            other => Err(VisionError::InvalidConfig {
                field: "tracks.report",
                value: other.to_string(),
                reason: "must be best_fit, mixture or median",
            }),
        }
    }
}

pub(super) fn validate(model: &HandModel, constraints: &ConstraintSet, config: &PipelineConfig) -> Result<()> {
    let core = |source| VisionError::Core { context: "pipeline: model and constraints", source };
    model.validate().map_err(core)?;
    if constraints.dim() != model.state_dim() {
        return Err(core(handfit_core::CoreError::DimensionMismatch {
            what: "constraint set".into(),
            expected: model.state_dim(),
            got: constraints.dim(),
        }));
    }
    config.mask.validate()?;
    config.observe.validate()?;
    let ImageScale(k) = config.image_scale;
    if !(k.is_finite() && k > 0.0) {
        return Err(VisionError::InvalidConfig {
            field: "image_scale",
            value: handfit_core::error::format_number(k),
            reason: "must be finite and > 0",
        });
    }
    if !(1..=MAX_TRACKS).contains(&config.tracks.count) {
        return Err(VisionError::InvalidConfig {
            field: "tracks.count",
            value: config.tracks.count.to_string(),
            reason: "must be 1 to MAX_TRACKS (16)",
        });
    }
    if let Some(sc) = config.smoother {
        for (field, v) in [("smoother.lag", sc.lag), ("smoother.max_iterations", sc.max_iterations)] {
            if v == 0 {
                return Err(VisionError::InvalidConfig { field, value: "0".into(), reason: "must be at least 1" });
            }
        }
    }
    let recovery = config.recovery;
    if let Some(k) = recovery.keep_shape {
        if !(k.is_finite() && k >= 1.0) {
            return Err(VisionError::InvalidConfig {
                field: "recovery.keep_shape",
                value: k.to_string(),
                reason: "must be finite and >= 1 (an inflation of the shape covariance)",
            });
        }
    }
    for (field, v) in
        [("recovery.min_iou", recovery.min_iou), ("recovery.min_prediction_ratio", recovery.min_prediction_ratio)]
    {
        if !(0.0..=1.0).contains(&v) {
            return Err(VisionError::InvalidConfig {
                field,
                value: handfit_core::error::format_number(v),
                reason: "must be in [0, 1]",
            });
        }
    }
    if config.init.rolls.is_empty() {
        return Err(VisionError::InvalidConfig {
            field: "init.rolls",
            value: "[]".into(),
            reason: "at least one roll is needed to initialise from a frame",
        });
    }
    Ok(())
}
