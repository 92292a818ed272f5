//! The tracking flags `handfit track` and `handfit bench` share, and the vision
//! [`PipelineConfig`] they make: a `--config` TOML (partial files fill the rest with the
//! defaults) with the flags given on the command line applied on top.

use std::path::PathBuf;

use anyhow::{anyhow, Result};
use clap::Args;
use handfit::core::tracker::{LimitFeedback, SmootherConfig};
use handfit::vision::mask::Segment;
use handfit::vision::outline::OutlineConfig;
use handfit::vision::pipeline::{ImageScale, PipelineConfig, TrackReport};

/// Tracking flags. Each one given overrides the `--config` file's value; each one left out
/// keeps the file's (or the default) value.
#[derive(Debug, Args)]
pub struct TrackingArgs {
    /// Vision pipeline settings, TOML of the vision crate's PipelineConfig (`[mask]`,
    /// `[observe.features]`, `[observe.rough]`, `[observe.assemble]`, `[observe.outline]`, `[tracker]`, `[init]`,
    /// `[recovery]`, `[smoother]`); keys left out keep their defaults, unknown keys are
    /// errors. `handfit track --print-config` writes the defaults.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Known weak-perspective scale s = |q|², held fixed (default: estimated).
    #[arg(long, value_name = "S")]
    pub fixed_scale: Option<f64>,
    /// Maximum number of depth hypotheses (1 disables them; default 4).
    #[arg(long, value_name = "N")]
    pub max_hypotheses: Option<usize>,
    /// How joint limits act on the recursion: `when-violated` (the default: cut it only when
    /// its mean leaves the limits; the limits always shape the linearisation point and the
    /// output), `every-frame` (the paper's: cut every prediction) or `when-mostly-outside`
    /// (also cut when a limit's range holds less than half the belief: a belief grown wider
    /// than a joint's range over frames without entries; opt-in).
    #[arg(long, value_parser = ["when-violated", "every-frame", "when-mostly-outside"])]
    pub pose_limits: Option<String>,
    /// Track-loss recovery: when the rough stage's best match of the prediction overlaps
    /// the silhouette by less than this IoU, the tracker restarts from a search of the
    /// frame, as at the first frame (default 0.6; 0 disables; a followed hand matches with
    /// 0.83–0.95).
    #[arg(long, value_name = "IOU")]
    pub recover_below: Option<f64>,
    /// Drift recovery: when the tracker's own prediction overlaps the silhouette by less
    /// than this fraction of the rough stage's best match's IoU, the tracker restarts
    /// around that match (default 0.6; 0 disables; a followed track's prediction reaches
    /// 0.68–1.0).
    #[arg(long, value_name = "RATIO")]
    pub recover_drift_below: Option<f64>,
    /// Report a fixed-lag smoother's estimates over the last LAG frames (every frame
    /// relinearised, started from the filter's trajectory) instead of the filter's: honest
    /// ±2σ bands at milliseconds per frame. With `--fixed-scale` every window frame holds
    /// that scale.
    #[arg(long, value_name = "LAG", value_parser = clap::value_parser!(u32).range(1..))]
    pub smooth: Option<u32>,
    /// Measure the whole silhouette outline in each update, both ways (model to silhouette
    /// and silhouette to model), beside the feature record (the default; with a `--config`
    /// that turns it off, this turns it on with its default settings). Settings under
    /// `[observe.outline]` in `--config`. With `--smooth` the window keeps each frame's
    /// outline (wider, better-covering bands at about 0.1 s per frame).
    #[arg(long, conflicts_with = "no_outline")]
    pub outline: bool,
    /// The feature record alone, without the outline measurement (`outline = false` under
    /// `[observe]` in `--config`): faster, more restarts and larger errors on silhouettes of
    /// other renderers.
    #[arg(long)]
    pub no_outline: bool,
    /// Track the sequence K times from different starts (default 5: the first frame's
    /// search's K best distinct guesses; with `--init`, its prior and K − 1 starts drawn
    /// from it) and report at each frame the pose of the track whose outline has fitted the
    /// silhouettes best so far (a track that lost a finger falls behind), with the tracks'
    /// median lengths (`--track-report`). K times the cost of one track (`--tracks 1` is the
    /// fastest). Settings under `[tracks]` in `--config` (`count`, `seed`, `report`, `rough_every`).
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u32).range(1..=16))]
    pub tracks: Option<u32>,
    /// What a frame of several tracks reports: `median` (the default: the best-fitting
    /// track's pose, with each length and the scale the tracks' median and a band that
    /// holds their spread, unmoved by a minority of lost tracks), `mixture` (the same pose,
    /// with the tracks' equal-weight mixture: wider bands, and a lost track counts as much
    /// as the others) or `best_fit` (the best-fitting track's estimate, with its own,
    /// narrower bands).
    #[arg(long, value_parser = TrackReport::NAMES)]
    pub track_report: Option<String>,
    /// The hand is K times as large in the image, in pixels, as in 320 × 240 frames framed
    /// like the bundled sequences (e.g. 2 for 640 × 480 frames of the same view): every
    /// pixel setting (gates, windows, spacings, clean-up radius, noise stds) × K
    /// (`image_scale = K` at the top of `--config`). Default 1.
    #[arg(long, value_name = "K")]
    pub image_scale: Option<f64>,
    /// How the hand is told from the rest of each frame: `threshold` (luminance or alpha;
    /// silhouettes, a hand on a plain background), `background` (difference from a frame
    /// without the hand: `--background` (track), the median of `--background-frames`, or a
    /// `background.png` beside the frames (track DIR, bench, batch); a fixed camera, any background), `skin`
    /// (skin colour, adapted to the tracked hand; a background without skin-coloured
    /// regions) or `auto` (the default: 2-level images are silhouettes; background difference
    /// when a background is given; else the threshold).
    #[arg(long, value_parser = Segment::NAMES)]
    pub segment: Option<String>,
    /// Background difference against the per-pixel median of the first N frames (they are
    /// tracked too; the hand must leave each pixel free in more than half of them).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub background_frames: Option<u64>,
}

/// Reads a `--config` file: a partial or complete [`PipelineConfig`] as TOML.
///
/// # Errors
/// The file cannot be read, is not TOML, or holds an unknown key or a value of the wrong type.
pub fn read_config(path: &std::path::Path) -> Result<PipelineConfig> {
    let text = std::fs::read_to_string(path).map_err(|e| anyhow!("{}: cannot read: {e}", path.display()))?;
    toml::from_str(&text).map_err(|e| anyhow!("{}: not a pipeline configuration: {e}", path.display()))
}

/// The default [`PipelineConfig`] as TOML (`handfit track --print-config`).
///
/// # Errors
/// Serialisation failure (a value TOML cannot hold).
pub fn default_config_toml() -> Result<String> {
    toml::to_string(&PipelineConfig::default()).map_err(|e| anyhow!("cannot write the default configuration: {e}"))
}

impl TrackingArgs {
    /// The pipeline configuration: the `--config` file (or the defaults) with the flags
    /// given on the command line applied.
    ///
    /// # Errors
    /// An unreadable or invalid `--config` file, a non-positive `--fixed-scale`.
    pub fn pipeline_config(&self) -> Result<PipelineConfig> {
        let mut config = match &self.config {
            Some(p) => read_config(p)?,
            None => PipelineConfig::default(),
        };
        if let Some(s) = self.fixed_scale {
            if !(s.is_finite() && s > 0.0) {
                return Err(anyhow!("--fixed-scale {s}: must be positive"));
            }
            config.tracker.fixed_scale = Some(s);
        }
        if let Some(n) = self.max_hypotheses {
            config.tracker.max_hypotheses = n;
        }
        if let Some(p) = &self.pose_limits {
            config.tracker.pose_limits = LimitFeedback::parse(p)?;
        }
        if let Some(v) = self.recover_below {
            config.recovery.min_iou = v;
        }
        if let Some(v) = self.recover_drift_below {
            config.recovery.min_prediction_ratio = v;
        }
        if let Some(lag) = self.smooth {
            config.smoother = Some(SmootherConfig { lag: lag as usize, ..config.smoother.unwrap_or_default() });
        }
        if let Some(k) = self.tracks {
            config.tracks.count = k as usize;
        }
        if let Some(report) = &self.track_report {
            config.tracks.report = TrackReport::parse(report)?;
        }
        if let Some(k) = self.image_scale {
            config.image_scale = ImageScale(k);
        }
        if self.outline && config.observe.outline.is_none() {
            config.observe.outline = Some(OutlineConfig::default());
        }
        if self.no_outline {
            config.observe.outline = None;
        }
        if let Some(segment) = &self.segment {
            config.mask.segment = Segment::parse(segment)?;
        }
        if let Some(n) = self.background_frames {
            config.mask.background.frames = usize::try_from(n).unwrap_or(usize::MAX);
        }
        Ok(config)
    }
}
