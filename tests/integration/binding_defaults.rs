//! The defaults the interfaces show are the Rust ones. pyo3 takes each Python default
//! from its Rust constant, but the signature `help()` prints (`text_signature`) must be a
//! string literal, and the CLI's help and the docstrings are prose; this reads those texts
//! from the sources and holds every default they show to the constant it stands for. (The
//! stubs, `_handfit.pyi`, are held to the text signatures by `mypy.stubtest`.)

use std::path::{Path, PathBuf};

use handfit::core::observation::ObsNoise;
use handfit::core::prior::RoughPrior;
use handfit::core::sim::{MotionConfig, SimConfig};
use handfit::core::tracker::{ProcessNoise, SmootherConfig, TrackerConfig, UpdateMethod};
use handfit::core::truncation::DEFAULT_SKIP;
use handfit::vision::mask::{BackgroundConfig, Segment};
use handfit::vision::pipeline::{ObserveConfig, PipelineConfig, RecoveryConfig, TracksConfig};

fn source(rel: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn binding_sources() -> Vec<(PathBuf, String)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/handfit-py/src");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    files.into_iter().map(|p| (p.clone(), std::fs::read_to_string(&p).unwrap())).collect()
}

/// One `text_signature` literal: its first three parameter names (which say whose it is)
/// and every `name=default` pair.
struct Signature {
    key: String,
    defaults: Vec<(String, String)>,
}

fn text_signatures() -> Vec<Signature> {
    let mut out = Vec::new();
    for (_, text) in binding_sources() {
        for (i, _) in text.match_indices("text_signature = \"") {
            let rest = &text[i + "text_signature = \"".len()..];
            let literal = &rest[..rest.find('"').expect("a closed string literal")];
            // A `\` at a line's end continues the literal without the newline and the next
            // line's leading white space.
            let joined: String = literal.split("\\\n").map(str::trim_start).collect();
            let inner = joined.trim_start_matches('(').trim_end_matches(')');
            let params: Vec<&str> = inner.split(',').map(str::trim).filter(|p| !p.is_empty() && *p != "*").collect();
            let key = params.iter().take(3).map(|p| p.split('=').next().unwrap_or(p)).collect::<Vec<_>>().join(",");
            let defaults = params
                .iter()
                .filter_map(|p| p.split_once('='))
                .map(|(n, v)| (n.trim().to_string(), v.trim().to_string()))
                .collect();
            out.push(Signature { key, defaults });
        }
    }
    out
}

/// A default as Python prints it: a number, a bool or a quoted string.
#[derive(Debug, Clone, PartialEq)]
enum Shown {
    Number(f64),
    Bool(bool),
    Text(String),
}

fn parse_shown(v: &str) -> Option<Shown> {
    match v {
        "None" => None,
        "True" => Some(Shown::Bool(true)),
        "False" => Some(Shown::Bool(false)),
        _ if v.starts_with('\'') => Some(Shown::Text(v.trim_matches('\'').to_string())),
        _ => Some(Shown::Number(v.parse().unwrap_or_else(|e| panic!("default {v:?}: {e}")))),
    }
}

/// Whether `shown` (as written: `literal`) is the Rust default, to the decimals written
/// (5° in radians is shown as 0.0872664626).
fn same(shown: &Shown, literal: &str, rust: &Shown) -> bool {
    match (shown, rust) {
        (Shown::Number(a), Shown::Number(b)) if !literal.contains(['e', 'E']) => {
            let decimals = literal.split_once('.').map_or(0, |(_, d)| d.len());
            format!("{b:.decimals$}").parse::<f64>() == Ok(*a)
        }
        _ => shown == rust,
    }
}

fn n(v: impl Into<f64>) -> Shown {
    Shown::Number(v.into())
}

/// (signature key, parameter, the Rust default it shows). Every number and bool shown in
/// a text signature must be listed here; strings are checked where listed.
fn rust_defaults() -> Vec<(&'static str, &'static str, Shown)> {
    let tracker = TrackerConfig::default();
    let (iterations, tolerance) = match UpdateMethod::default() {
        UpdateMethod::Iterated { max_iterations, tolerance } => (max_iterations, tolerance),
        UpdateMethod::Ekf => (1, 0.0),
    };
    let smoother = SmootherConfig::default();
    let (obs, process, prior) = (ObsNoise::default(), ProcessNoise::default(), RoughPrior::default());
    let (sim, motion) = (SimConfig::default(), MotionConfig::default());
    let recovery = RecoveryConfig::default();
    let t = "model,constraints,mean";
    vec![
        ("mean,cov,phi", "skip", n(DEFAULT_SKIP)),
        (t, "skip", n(tracker.skip)),
        (t, "max_hypotheses", n(tracker.max_hypotheses as f64)),
        (t, "max_iterations", n(iterations as f64)),
        (t, "tolerance", n(tolerance)),
        (t, "ambiguity_threshold", n(tracker.ambiguity_threshold)),
        (t, "reject_threshold", n(tracker.reject_threshold)),
        (t, "merge_distance", n(tracker.merge_distance)),
        (t, "prune_weight", n(tracker.prune_weight)),
        (t, "robust_threshold", n(tracker.robust_threshold.unwrap_or(f64::NAN))),
        (t, "pose_limits", Shown::Text(tracker.pose_limits.name().to_string())),
        (t, "curvature_inflation", Shown::Text(tracker.curvature_inflation.name().to_string())),
        (t, "fold_correction", Shown::Bool(tracker.fold_correction)),
        ("tracker,mean,cov", "lag", n(smoother.lag as f64)),
        ("tracker,mean,cov", "max_iterations", n(smoother.max_iterations as f64)),
        ("tracker,mean,cov", "scale_invariant_motion", Shown::Bool(smoother.scale_invariant_motion)),
        ("tracker,mean,cov", "constrained", Shown::Bool(smoother.constrained)),
        ("tracker,mean,cov", "truncate_reported", Shown::Bool(smoother.truncate_reported)),
        ("tracker,mean,cov", "curvature_inflation", Shown::Bool(smoother.curvature_inflation)),
        ("position,angle,offset", "position", n(obs.position)),
        ("position,angle,offset", "angle", n(obs.angle)),
        ("position,angle,offset", "offset", n(obs.offset)),
        ("translation,quaternion,angle", "translation", n(process.translation)),
        ("translation,quaternion,angle", "quaternion", n(process.quaternion)),
        ("translation,quaternion,angle", "angle", n(process.angle)),
        ("translation,quaternion,angle", "shape", n(process.shape)),
        ("translation,quaternion,angle", "shape_floor", n(process.shape_floor)),
        ("translation_std,quaternion_std,angle_std", "translation_std", n(prior.translation_std)),
        ("translation_std,quaternion_std,angle_std", "quaternion_std", n(prior.quaternion_std)),
        ("translation_std,quaternion_std,angle_std", "angle_std", n(prior.angle_std)),
        ("translation_std,quaternion_std,angle_std", "translation_velocity_std", n(prior.translation_velocity_std)),
        ("translation_std,quaternion_std,angle_std", "quaternion_velocity_std", n(prior.quaternion_velocity_std)),
        ("translation_std,quaternion_std,angle_std", "angle_velocity_std", n(prior.angle_velocity_std)),
        ("model,constraints,shape", "seed", n(sim.seed as f64)),
        ("model,constraints,shape", "min_segment_px", n(sim.min_segment_px)),
        ("model,constraints,shape", "scale", n(motion.scale)),
        ("model,constraints,shape", "scale_amplitude", n(motion.scale_amplitude)),
        ("model,constraints,shape", "translation_amplitude", n(motion.translation_amplitude)),
        ("paths,model,constraints", "max_hypotheses", n(tracker.max_hypotheses as f64)),
        ("paths,model,constraints", "recover_below", n(recovery.min_iou)),
        ("paths,model,constraints", "recover_drift_below", n(recovery.min_prediction_ratio)),
        ("paths,model,constraints", "outline", Shown::Bool(ObserveConfig::default().outline.is_some())),
        ("paths,model,constraints", "segment", Shown::Text(Segment::default().name().to_string())),
        ("paths,model,constraints", "background_frames", n(BackgroundConfig::default().frames as f64)),
        ("paths,model,constraints", "tracks", n(TracksConfig::default().count as f64)),
        ("paths,model,constraints", "track_report", Shown::Text(TracksConfig::default().report.name().to_string())),
        ("paths,model,constraints", "image_scale", n(PipelineConfig::default().image_scale.0)),
    ]
}

#[test]
fn text_signatures_show_the_rust_defaults() {
    let table = rust_defaults();
    let mut seen = vec![false; table.len()];
    let signatures = text_signatures();
    assert!(signatures.len() >= 8, "{} text signatures found", signatures.len());
    for sig in &signatures {
        for (name, value) in &sig.defaults {
            let Some(shown) = parse_shown(value) else { continue };
            let row = table.iter().position(|(k, p, _)| *k == sig.key && p == name);
            match row {
                Some(r) => {
                    seen[r] = true;
                    assert!(
                        same(&shown, value, &table[r].2),
                        "({}) {name}={value}: the Rust default is {:?}",
                        sig.key,
                        table[r].2
                    );
                }
                None if matches!(shown, Shown::Text(_)) => {}
                None => panic!("({}) {name}={value}: no Rust default listed for it in rust_defaults()", sig.key),
            }
        }
    }
    let missing: Vec<_> = table.iter().zip(&seen).filter(|(_, s)| !**s).map(|(r, _)| (r.0, r.1)).collect();
    assert!(missing.is_empty(), "listed but not in any text signature: {missing:?}");
}

/// The number after the first `default ` that follows `anchor` in `text`.
fn default_after(text: &str, anchor: &str, file: &str) -> f64 {
    let at = text.find(anchor).unwrap_or_else(|| panic!("{file}: {anchor:?} not found"));
    let rest = &text[at..];
    let d = rest.find("default ").unwrap_or_else(|| panic!("{file}: no default after {anchor:?}")) + "default ".len();
    let number: String = rest[d..].chars().take_while(|c| c.is_ascii_digit() || matches!(c, '.' | 'e' | '-')).collect();
    number.parse().unwrap_or_else(|e| panic!("{file}: default after {anchor:?} = {number:?}: {e}"))
}

#[test]
fn help_texts_and_docstrings_show_the_rust_defaults() {
    let recovery = RecoveryConfig::default();
    let max_hypotheses = TrackerConfig::default().max_hypotheses as f64;
    let (obs, process) = (ObsNoise::default(), ProcessNoise::default());
    let cli = "crates/handfit-cli/src/tracking.rs";
    let py = "crates/handfit-py/src/vision.rs";
    let noise = "crates/handfit-py/src/noise.rs";
    let sim = "crates/handfit-py/src/sim.rs";
    for (file, anchor, rust) in [
        (cli, "/// Track-loss recovery:", recovery.min_iou),
        (cli, "/// Drift recovery:", recovery.min_prediction_ratio),
        (cli, "/// Maximum number of depth hypotheses", max_hypotheses),
        (py, "///     recover_below:", recovery.min_iou),
        (py, "///     recover_drift_below:", recovery.min_prediction_ratio),
        (noise, "///     position: Image positions", obs.position),
        (noise, "///     angle: Line angles", obs.angle),
        (noise, "///     offset: Line offsets", obs.offset),
        (noise, "///     translation: Wrist translation", process.translation),
        (noise, "///     quaternion: Quaternion components", process.quaternion),
        (noise, "///     angle: Joint angles", process.angle),
        (noise, "///     shape: Shape random walk", process.shape),
        (noise, "///     shape_floor:", process.shape_floor),
        (sim, "///     translation_amplitude:", MotionConfig::default().translation_amplitude),
    ] {
        let shown = default_after(&source(file), anchor, file);
        assert_eq!(shown, rust, "{file}: {anchor:?} shows default {shown}, the Rust default is {rust}");
    }
}
