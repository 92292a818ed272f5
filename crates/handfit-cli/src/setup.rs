//! Model, constraints and initial belief from the command line.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Result};
use handfit::core::constraints::ConstraintSet;
use handfit::core::gaussian::Gaussian;
use handfit::core::model::HandModel;
use nalgebra::DMatrix;
use serde::Deserialize;

use super::record::Named;

/// The model flags of `track` and `batch`: the model, its constraints and the initial belief.
#[derive(Debug, clap::Args)]
pub struct ModelArgs {
    /// Model: `two-finger`, `five-finger` or a model TOML file.
    #[arg(long, default_value = "two-finger")]
    pub model: String,
    /// Constraints TOML (default: the model's own set, Table 1 for two fingers).
    #[arg(long)]
    pub constraints: Option<PathBuf>,
    /// Initial belief, JSON: {"mean": {name: value}, "std": {name: value}} (partial,
    /// overriding the default prior) or {"mean": …, "cov": [[…]]} (full, state order).
    #[arg(long, value_name = "PATH.json")]
    pub init: Option<PathBuf>,
}

/// Parses `--model`: a preset name (`two-finger`, `five-finger`) or a model TOML file.
pub fn load_model(spec: &str) -> Result<HandModel> {
    if let Some(m) = HandModel::preset(spec) {
        return Ok(m);
    }
    let path = Path::new(spec);
    if !path.exists() {
        return Err(anyhow!("--model {spec}: neither a preset (two-finger, five-finger) nor an existing TOML file"));
    }
    HandModel::from_toml_file(path).map_err(|e| anyhow!("{}: cannot load model: {e}", path.display()))
}

/// The constraint set: from `--constraints FILE`, else the model's default (Table 1 for two
/// fingers, the five-finger default for five).
pub fn load_constraints(model: &HandModel, path: Option<&PathBuf>) -> Result<ConstraintSet> {
    let l = model.layout();
    match path {
        Some(p) => {
            ConstraintSet::from_toml_file(p, &l).map_err(|e| anyhow!("{}: cannot load constraints: {e}", p.display()))
        }
        None => model.default_constraints().map_err(|e| anyhow!("default constraints of model {:?}: {e}", model.name)),
    }
}

/// A generic shape (px at unit scale) for shape entries that the constraints leave open:
/// links 60/40/35 per finger, palm 80 × 90 × 20.
pub fn fallback_shape(model: &HandModel) -> Vec<f64> {
    let mut s: Vec<f64> = (0..model.finger_count()).flat_map(|_| [60.0, 40.0, 35.0]).collect();
    s.extend([80.0, 90.0, 20.0]);
    s
}

/// The `--init` file: `{"mean": {name: value}, "std": {name: value}}` (each optional and
/// partial, overriding the default prior entry by entry), or `"cov": [[…]]`, a full
/// covariance in state order replacing the default one (then `std` is not allowed).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitFile {
    /// Mean entries by state name.
    #[serde(default)]
    pub mean: Named<f64>,
    /// Standard deviations by state name.
    #[serde(default)]
    pub std: Named<f64>,
    /// Full covariance (state order).
    #[serde(default)]
    pub cov: Option<Vec<Vec<f64>>>,
}

/// Applies an `--init` file to the default prior.
pub fn apply_init(model: &HandModel, path: &Path, prior: &mut Gaussian) -> Result<()> {
    let Gaussian { mean, cov } = prior;
    let text = std::fs::read_to_string(path).map_err(|e| anyhow!("{}: cannot read: {e}", path.display()))?;
    let init: InitFile = serde_json::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let l = model.layout();
    let d = l.dim();
    let index = |name: &str| {
        l.index_of(name)
            .ok_or_else(|| anyhow!("{}: unknown state name {name:?} for model {:?}", path.display(), model.name))
    };
    for (name, v) in &init.mean.0 {
        mean[index(name)?] = *v;
    }
    if let Some(rows) = &init.cov {
        if !init.std.0.is_empty() {
            return Err(anyhow!("{}: give either \"std\" or \"cov\", not both", path.display()));
        }
        if rows.len() != d || rows.iter().any(|r| r.len() != d) {
            return Err(anyhow!(
                "{}: \"cov\" must be {d}x{d} (the state dimension of {:?})",
                path.display(),
                model.name
            ));
        }
        *cov = DMatrix::from_fn(d, d, |i, j| rows[i][j]);
    }
    for (name, s) in &init.std.0 {
        if !(s.is_finite() && *s > 0.0) {
            return Err(anyhow!("{}: std of {name:?} must be positive, got {s}", path.display()));
        }
        let i = index(name)?;
        for j in 0..d {
            cov[(i, j)] = 0.0;
            cov[(j, i)] = 0.0;
        }
        cov[(i, i)] = s * s;
    }
    Ok(())
}

/// The initial belief of an `--init` file (`None` without one): RoughPrior around a pose
/// at the image centre of frames of `size` (identity rotation, scale 1), overridden entry
/// by entry by the file ([`apply_init`]).
///
/// # Errors
/// The prior cannot be built, or the file cannot be read or does not fit the model.
pub fn init_prior(
    init: Option<&Path>,
    model: &HandModel,
    cons: &ConstraintSet,
    size: (u32, u32),
) -> Result<Option<Gaussian>> {
    let Some(p) = init else { return Ok(None) };
    let centre = super::stage::FrameStage::centre_pose(model, size);
    let mut prior = handfit::core::prior::RoughPrior::default()
        .build(model, cons, centre.as_slice(), &fallback_shape(model))
        .map_err(|e| anyhow!("initial prior: {e}"))?;
    apply_init(model, p, &mut prior)?;
    Ok(Some(prior))
}
