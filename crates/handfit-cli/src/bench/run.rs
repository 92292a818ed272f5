//! Tracking one benchmark sequence in-process: the frames, the model chosen from the
//! truth, the `handfit track` stage, the records and observations it produced.

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use anyhow::{anyhow, Result};
use handfit::core::constraints::ConstraintSet;
use handfit::core::gaussian::Gaussian;
use handfit::core::measurement::project;
use handfit::core::mirror::{mirror_pairing, mirror_state};
use handfit::core::model::HandModel;
use handfit::core::observation::Observation;
use handfit::core::prior::RoughPrior;
use handfit::vision::pipeline::PipelineConfig;

use super::attribution::Attribution;
use super::score::{score_lengths, EarlyAccuracy, EarlyJoints, Labelling, LabellingRule, LengthScore};
use super::{TruthStart, TRUTH_START_SHAPE_REL_STD};
use crate::frames::{check_frames, collect_frames, BACKGROUND_FILE};
use crate::output::read_json_lines;
use crate::record::{FrameFlags, TrackRecord, TruthRecord};
use crate::sequences::SequenceDir;
use crate::setup::{fallback_shape, init_prior, load_constraints, load_model};
use crate::stage::FrameStage;

/// One tracked sequence.
pub struct SequenceRun {
    /// The model it was tracked with.
    pub model: HandModel,
    /// One record per frame, as `handfit track` writes them.
    pub records: Vec<TrackRecord>,
    /// Wall-clock seconds of the pipeline (frames only, not the scoring).
    pub seconds: f64,
    /// The scale-free length figures.
    pub lengths: LengthScore,
    /// Every observed entry against the truth's projection, in the chosen labelling.
    pub attribution: Attribution,
    /// How soon every projected joint is near the truth's.
    pub early: EarlyAccuracy,
}

impl SequenceRun {
    /// Frames per second of the pipeline.
    pub fn fps(&self) -> f64 {
        self.records.len() as f64 / self.seconds.max(1e-9)
    }
}

/// The number of fingers named in a truth record's states (`theta_{f}_0`).
fn truth_fingers(t: &TruthRecord) -> usize {
    (0..).take_while(|f| t.truth.get(&format!("theta_{f}_0")).is_some()).count()
}

/// The model of a sequence: `spec` (a preset name or a TOML file), or with `auto` the
/// preset whose finger count the truth names.
fn sequence_model(spec: &str, truth: &TruthRecord, truth_path: &Path) -> Result<HandModel> {
    if spec != "auto" {
        return load_model(spec);
    }
    match truth_fingers(truth) {
        2 => Ok(HandModel::two_finger()),
        5 => Ok(HandModel::five_finger()),
        n => Err(anyhow!(
            "{}: the truth names {n} fingers; --model auto knows two and five, give --model",
            truth_path.display()
        )),
    }
}

/// Where a sequence's track starts.
#[derive(Debug, Clone, Copy)]
pub enum Start<'a> {
    /// The pipeline's first-frame search.
    Search,
    /// The `--init` file's belief.
    Init(&'a Path),
    /// The truth's first record (`--start-from-truth`).
    Truth(TruthStart),
}

/// Tracks one sequence (at most `max_frames` frames; from `start`), chooses its labelling
/// by `rule` and scores it. A [`BACKGROUND_FILE`] in the sequence's folder is its
/// background unless the settings name a file (a median of the first frames is asked for
/// the sequences without one).
///
/// # Errors
/// Unreadable frames, truth or `init`, a frame without a truth record, a model that does
/// not fit the truth, a pipeline failure.
pub fn run_sequence(
    seq: &SequenceDir,
    model_spec: &str,
    config: &PipelineConfig,
    max_frames: Option<usize>,
    rule: LabellingRule,
    start: Start<'_>,
) -> Result<SequenceRun> {
    let name = &seq.name;
    let mut frames = collect_frames(std::slice::from_ref(&seq.dir))?;
    if seq.start >= frames.len() {
        return Err(anyhow!("{name}: start frame {} but the sequence has {} frames", seq.start, frames.len()));
    }
    frames.drain(..seq.start);
    if let Some(n) = max_frames {
        frames.truncate(n);
    }
    let size = check_frames(&frames)?;
    let truth_path = seq.dir.join("truth.jsonl");
    let truth_all: Vec<TruthRecord> = read_json_lines(&truth_path)?;
    let model = sequence_model(model_spec, &truth_all[0], &truth_path)?;
    if truth_fingers(&truth_all[0]) != model.finger_count() {
        return Err(anyhow!(
            "{}: the truth names {} fingers, model {:?} has {}",
            truth_path.display(),
            truth_fingers(&truth_all[0]),
            model.name,
            model.finger_count()
        ));
    }
    let by_file: HashMap<&str, &TruthRecord> = truth_all.iter().map(|t| (t.file.as_str(), t)).collect();
    let mut truth = Vec::with_capacity(frames.len());
    for p in &frames {
        let file = p.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
        let t = by_file
            .get(file.as_str())
            .ok_or_else(|| anyhow!("{}: frame {file} has no record in truth.jsonl", seq.dir.display()))?;
        truth.push((*t).clone());
    }
    let cons = load_constraints(&model, None)?;
    let prior = match start {
        Start::Search => None,
        Start::Init(p) => init_prior(Some(p), &model, &cons, size)?,
        Start::Truth(what) => Some(truth_start(&model, &cons, &truth[0], what)?),
    };
    let mut config = config.clone();
    let background = seq.dir.join(BACKGROUND_FILE);
    if config.mask.background.path.is_none() && background.is_file() {
        config.mask.background.path = Some(background);
    }
    let config = &config;
    let mut stage = FrameStage::new(&model, &cons, config.clone(), size, prior).map_err(|e| anyhow!("{name}: {e}"))?;
    stage.prepare_background(&frames).map_err(|e| anyhow!("{name}: {e}"))?;
    let mut early = EarlyJoints::default();
    let mut records = Vec::with_capacity(frames.len());
    let mut observations = Vec::with_capacity(frames.len());
    let started = Instant::now();
    for (i, path) in frames.iter().enumerate() {
        let out = stage.process(path.into(), &path.display().to_string())?;
        let t = &truth[i];
        early
            .push(&model, out.estimate.mean.as_slice(), &truth_state(&model, t)?)
            .map_err(|e| anyhow!("{}: frame {}: {e}", truth_path.display(), t.frame))?;
        records.push(TrackRecord::new(
            i,
            path.display().to_string(),
            &out.estimate,
            &out.observation,
            FrameFlags { no_hand: out.no_hand, reinitialised: out.reinitialised, track: out.track },
            out.timing,
        ));
        observations.push(out.observation);
    }
    let seconds = started.elapsed().as_secs_f64();
    let attribute = |labelling: Labelling| -> Result<Attribution> {
        let mut attribution = Attribution::default();
        for (obs, t) in observations.iter().zip(&truth) {
            let projected = truth_projection(&model, t, labelling)
                .map_err(|e| anyhow!("{}: frame {}: {e}", truth_path.display(), t.frame))?;
            attribution.add_frame(obs, &projected, &config.tracker.obs_noise);
        }
        Ok(attribution)
    };
    let identity = attribute(Labelling::Identity)?;
    let mirrored = if mirror_pairing(&model).is_some() { Some(attribute(Labelling::Mirrored)?) } else { None };
    let forced = match (rule, &mirrored) {
        (LabellingRule::Observations, Some(m)) => match (identity.observation_distance(), m.observation_distance()) {
            (Some(i), Some(m)) if m < i => Some(Labelling::Mirrored),
            (Some(_), Some(_)) => Some(Labelling::Identity),
            _ => None,
        },
        _ => None,
    };
    let lengths = score_lengths(&model, &records, &truth, forced)
        .ok_or_else(|| anyhow!("{}: a link length is missing from the track or the truth", seq.dir.display()))?;
    let attribution = match (lengths.labelling, mirrored) {
        (Labelling::Mirrored, Some(m)) => m,
        _ => identity,
    };
    let early = early.accuracy();
    Ok(SequenceRun { model, records, seconds, lengths, attribution, early })
}

/// A truth record's state in the layout of `model`.
/// The `--start-from-truth` belief of a sequence from its first truth record `t`: the
/// first-frame prior ([`RoughPrior`]'s stds) around the truth's pose, velocities zero, and
/// the prior's shape or ([`TruthStart::All`]) the true shape at
/// [`TRUTH_START_SHAPE_REL_STD`].
fn truth_start(model: &HandModel, cons: &ConstraintSet, t: &TruthRecord, what: TruthStart) -> Result<Gaussian> {
    let l = model.layout();
    let mut x = truth_state(model, t)?;
    for i in l.velocity() {
        x[i] = 0.0;
    }
    let shape = match what {
        TruthStart::Pose => fallback_shape(model),
        TruthStart::All => x[l.shape()].to_vec(),
    };
    let mut prior = RoughPrior::default().build(model, cons, &x, &shape).map_err(|e| anyhow!("truth start: {e}"))?;
    if what == TruthStart::All {
        for i in l.shape() {
            for j in l.shape() {
                prior.cov[(i, j)] = 0.0;
            }
            prior.cov[(i, i)] = (TRUTH_START_SHAPE_REL_STD * x[i]).powi(2);
        }
    }
    Ok(prior)
}

fn truth_state(model: &HandModel, t: &TruthRecord) -> Result<Vec<f64>> {
    let mut x = Vec::with_capacity(model.state_dim());
    for name in model.state_names() {
        x.push(*t.truth.get(&name).ok_or_else(|| anyhow!("frame {}: state {name:?} missing from the truth", t.frame))?);
    }
    Ok(x)
}

/// The projection (DESIGN.md §4) of a truth record's state in the track's labelling.
fn truth_projection(model: &HandModel, t: &TruthRecord, labelling: Labelling) -> Result<Observation> {
    let mut x = truth_state(model, t)?;
    if labelling == Labelling::Mirrored {
        x = mirror_state(model, &x)?;
    }
    Ok(project(model, &x)?)
}
